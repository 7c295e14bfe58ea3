"""Exact planar quasi-static reference solver for compliantly supported peg-in-hole insertion.

This module is the *independent* reference against which the small-angle closed forms
(Whitney 1982) are tested.  It uses only exact rigid-body geometry (no small-angle
approximation anywhere), Coulomb friction, and the two in-plane equilibrium equations
of the peg, with the active contact set found by complementarity.  No formula of the
paper is used.

Geometry (units mm, N, rad; x horizontal, z up, hole axis x = 0)
-----------------------------------------------------------------
Hole material on side ``s`` (s = +1 right, s = -1 left), written for s = +1 (mirror x -> -x):

* wall ``W``: the line x = R, z <= 0 (outward normal, into free space, (-1, 0));
* chamfer face ``C``: from the lip point (R, 0) to (R + w, h), h = w tan(alpha);
  outward normal n_C = (-sin(alpha), cos(alpha)), upward tangent t_C = (cos(alpha), sin(alpha));
* top surface ``T``: z = h for x >= R + w (normal (0, 1)).

The right material is the convex set {x >= R, z <= (x - R) tan(alpha), z <= h}.  Its two
edges (the lip and the chamfer top) are rounded with a small radius ``rho = edge_radius``:
the rounded material is the inward-offset convex set Q_s (the same three half-planes shifted
inward by rho) dilated by a disc of radius rho.  So every hole surface point is at distance
exactly rho from Q_s, and the signed distance of a point p from the rounded material is
``dist(p, Q_s) - rho``.  The arc centres are the vertices of Q_s:
lip centre (R + rho, rho (sin(alpha) - 1)/cos(alpha)) and chamfer-top centre
(R + ((h - rho) cos(alpha) + rho)/sin(alpha), h - rho).  As rho -> 0 the sharp geometry is
recovered (tests show convergence); rho only makes the corner-passes-edge phase (the peg
corner pivoting on the lip while the contact normal swings from the chamfer normal to the
peg-side normal) a smooth, well-posed contact.

Peg: rectangle of half-width r, semi-infinite upward.  Axis a = (sin th, cos th), lateral
unit vector n = (cos th, -sin th).  Tip T = midpoint of the bottom face; bottom corners
P_k = T + k r n (k = +1, -1).  The compliance centre C = T + Lg a has prescribed height
z_C (support travel s: z_C = z_C0 - s) and free horizontal position U; hence
T = (U - Lg sin th, z_C - Lg cos th).

Candidate contacts (8), each with gap g >= 0, normal force N >= 0, N g = 0:

1. corner P_k against material side s (4 contacts).  g = dist(P_k, Q_s) - rho.  The unit
   normal on the peg is e = (P_k - q*)/|P_k - q*|, q* the closest point of Q_s, i.e. the
   chamfer normal n_C on the chamfer face, (-s, 0) on the wall, (0, 1) on the top, and a
   normal swinging continuously between them while the corner is on a rounded edge.
   Contact point: P_k.
2. rounded edge (lip, or chamfer top) of side s against the peg (4 contacts).  With q the arc
   centre, g = dist(q, peg) - rho; when the closest peg feature is a side face k,
   e_out = k n and the normal on the peg is -e_out = -k n (the lip pushes the peg side
   inward); when it is the bottom face, e_out = -a.  Contact point q - rho e_out.  (If the
   closest peg feature is a corner, the contact is the same as 1. and is not counted twice.)

Friction: at every active contact the force on the peg is N (e + mu t), where t is the unit
tangent (t . e = 0) whose z-component is positive: friction opposes the peg sliding down.
On the chamfer: t_C; on a wall: (0, 1); on a peg side face: +a.  (Contacts with the flat top
surface or the peg's bottom face, whose tangent is horizontal so that "opposing the downward
slide" does not define a sense, are taken frictionless; they only serve to detect the
"blocked" end of the simulation.)

Equilibrium of the peg (unknowns U, th, N_1..N_m for an active set of m <= 2 contacts)
------------------------------------------------------------------------------------
The support acts on the peg at C with a horizontal spring force Kx (U0 - U), a spring
moment Kt (th0 - th) (in the sense of increasing th) and an unknown vertical force.  With
tau_C(p, F) = (p_z - C_z) F_x - (p_x - C_x) F_z (moment about C in the sense of increasing th):

    sum_i N_i (e_i + mu t_i)_x + Kx (U0 - U)                 = 0     (horizontal)
    sum_i N_i tau_C(p_i, e_i + mu t_i) + Kt (th0 - th)        = 0     (moment about C)
    g_i(U, th; z_C)                                           = 0     (each active contact)

solved by Newton's method (finite-difference Jacobian in U, th; exact in N).  The vertical
balance then gives the insertion force the support must push with, Fz = sum of the z
components of the contact forces.  Reported: Fx = sum of x components of the contact
forces; M = moment of the contact forces about the tip, positive when it tends to decrease
th: M = sum (p_x - T_x) F_z - (p_z - T_z) F_x.

The named configurations, written out (sharp-edge limit rho -> 0; sigma = near side,
L_s = (s R, 0) the lip points, P_k the bottom corners, u = U0 - U):

* chamfer: P_sigma on the near chamfer face.  Constraint (P_sigma - L_sigma) . n_C = 0
  with n_C = (-sigma sin(alpha), cos(alpha)), t_C = (sigma cos(alpha), sin(alpha)); force on
  the peg f_c (n_C + mu t_C) at P_sigma.  While the corner is on the rounded lip the normal
  lies between n_C and (-sigma, 0) (still "chamfer").
* one_point_lip: L_sigma on the peg's near side face.  Constraint (L_sigma - T) . n = sigma r,
  with (L_sigma - T) . a >= 0 (the lip is above the corner); force f1 (-sigma n + mu a) at
  L_sigma (its height above the tip is l_c = (L_sigma - T) . a).
* one_point_tip: P_sigma on the near wall.  Constraint x(P_sigma) = sigma R, z(P_sigma) <= 0;
  force f2 (-sigma, mu) at P_sigma.
* line: both of the above (then th = 0 exactly, the side is flush on the wall).
* two_point: L_sigma on the near side face (force f1 (-sigma n + mu a)) and P_-sigma on the
  far wall (x(P_-sigma) = -sigma R, force f2 (sigma, mu)).  The two constraints fix U and
  th; the two balances below are then linear in f1, f2.
* two_point_reverse: L_-sigma on the far side face (force f1 (sigma n + mu a)) and P_sigma on
  the near wall (force f2 (-sigma, mu)).
* the "_far" one-point/line configurations: the same with sigma -> -sigma.

For each of them the unknowns solve
    Kx u + sum_i F_i,x = 0,
    Kt (th0 - th) + sum_i [(p_i,z - C_z) F_i,x - (p_i,x - C_x) F_i,z] = 0,
and Fz = sum_i F_i,z, Fx = sum_i F_i,x (= -Kx u), M = sum_i [(p_i,x - T_x) F_i,z -
(p_i,z - T_z) F_i,x] (which equals Kx Lg cos(th) u + Lg sin(th) Fz + Kt (th0 - th) exactly).

Active-set search: the previous step's set first (continuation); if its solution violates
N >= 0, a gap >= 0 or changes the contact feature/configuration, the boundary is located by
bisection on support travel (to ``tol_travel`` = 1e-7 mm), and the new set is the first
valid one among all sets of <= 2 contacts, ordered by closeness to the old set, that the peg
can jump to: the jump, at (almost) constant support travel, may not raise the springs'
elastic energy by more than the support's work F_z * (travel change) (normal forces do no
work, friction dissipates; ``_Model.reachable``).  Without that test a peg landing flat on
the top surface beyond the chamfer (eps0' > w: chamfer missed, Whitney [51]) was put down
the hole with a spring loaded by the whole lateral error, and inserted.

Configuration names are mirror-normalised: sigma = sign(eps0) (sign(th0) if eps0 = 0, +1 if
both are 0); "near" is the side x = sigma R.  A corner on the near chamfer face or on the
rounded near lip is "chamfer"; the near lip on the peg's near side face "one_point_lip";
the near bottom corner on the near wall "one_point_tip"; both "line"; near lip + far corner
on far wall "two_point"; far lip + near corner on near wall "two_point_reverse"; the far
versions "one_point_lip_far", "one_point_tip_far", "line_far"; anything else is "blocked".
The simulation stops (``stop_reason = "blocked"``, ``chamfer_crossed = False``) when a
contact with the top surface, a chamfer-top edge or the peg's bottom face becomes active
(the chamfer is not crossed).  Other unnamed combinations, e.g. the near lip on the peg side
together with the far corner still on the FAR CHAMFER (tight clearance, large tilt), are
physically passable: they are labelled "blocked" as the naming convention requires, but the
simulation continues through them (then "blocked" appears inside ``configurations`` and
``stop_reason`` is "depth").

Snap-through: at the bottom of the chamfer the chamfer branch ends when the corner reaches
the rounded lip (no equilibrium with the corner on the edge exists for further travel: the
peg would have to rotate back up).  The peg then jumps, at constant support travel, to the
next equilibrium (one-point lip or one-point tip contact); th, Fz and the tip depth jump
there (the tip typically rises by ~1e-4 mm, so ``depth`` is not strictly monotone across
that boundary; ``travel`` is).  This is the exact counterpart of the theta/F_z jump of the
small-angle model.  When several configurations are possible after a jump, the one that
keeps the old contact (the corner sliding on down the wall) is preferred.

Limitations: planar, quasi-static, rigid; the peg is semi-infinite upward; the friction
sense is prescribed (always opposing downward sliding of the peg), not derived from the
actual slip velocity; non-penetration is checked through the 8 corner/edge distances (the
only features that can touch for a peg narrower than the hole).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd

__all__ = ["ExactResult", "simulate_exact", "CONFIGURATIONS", "modelled_chamfer_width"]

CONFIGURATIONS = (
    "free",
    "chamfer",
    "one_point_lip",
    "one_point_tip",
    "line",
    "two_point",
    "two_point_reverse",
    "one_point_lip_far",
    "one_point_tip_far",
    "line_far",
    "blocked",
)

HISTORY_COLUMNS = [
    "depth", "configuration", "theta", "x_tip", "U", "Fz", "Fx", "M",
    "f_near_lip", "f_near_tip", "f_far_lip", "f_far_tip", "f_chamfer",
]

_GOLD = (math.sqrt(5.0) - 1.0) / 2.0

#: default rounding radius of the hole edges (mm)
EDGE_RADIUS = 1e-5
#: the least chamfer the solver models, in edge radii (the rounded edges need more than 4)
CHAMFER_FLOOR_RADII = 5.0


def modelled_chamfer_width(chamfer_width, edge_radius=EDGE_RADIUS):
    """The chamfer width simulate_exact models: the given one, at least 5 edge radii."""
    return max(chamfer_width, CHAMFER_FLOOR_RADII * edge_radius)


@dataclass(frozen=True)
class ExactResult:
    """Result of :func:`simulate_exact`.

    history: one row per support step (plus rows at both sides of every located
        configuration change and at the refined peaks); columns ``HISTORY_COLUMNS`` plus
        ``travel`` (support travel, mm) and ``z_C``.
    segments: ((configuration, depth_start, depth_end), ...), consecutive duplicates merged.
    l2, l2p, theta2: start/end depth of the first two-point segment and th at its start.
    """

    history: pd.DataFrame
    segments: tuple
    configurations: tuple
    chamfer_crossed: bool
    l2: float | None
    l2p: float | None
    theta2: float | None
    peak_insertion_force: float
    peak_insertion_depth: float | None
    peak_contact_force: float
    peak_contact_depth: float | None
    stop_reason: str = "depth"
    edge_radius: float = 0.0
    n_solves: int = 0


class _State:
    """Solved pose for one active set at one support travel."""

    __slots__ = ("S", "x", "zC", "travel", "key", "label", "valid", "ok", "forces",
                 "Fx", "Fz", "M", "Tx", "Tz", "gaps", "cls", "newton_ok", "roles",
                 "wedge")

    @property
    def depth(self):
        return -self.Tz


class _Model:
    def __init__(self, r, R, w, alpha, mu, Kx, Kt, Lg, eps0, th0, rho):
        if not (0 < r < R):
            raise ValueError("need 0 < r < R")
        if not (0 < alpha < math.pi / 2):
            raise ValueError("chamfer angle must be in (0, pi/2)")
        if rho < 0 or rho >= 0.25 * min(w, R - r + w):
            raise ValueError("edge_radius out of range")
        self.r, self.R, self.w, self.alpha, self.mu = r, R, w, alpha, mu
        self.Kx, self.Kt, self.Lg, self.eps0, self.th0 = Kx, Kt, Lg, eps0, th0
        self.rho = rho
        self.h = w * math.tan(alpha)
        self.sa, self.ca = math.sin(alpha), math.cos(alpha)
        self.U0 = eps0 + Lg * math.sin(th0)
        sa, ca, h = self.sa, self.ca, self.h
        # vertices of the inward-offset convex region Q (right side, canonical)
        self.xa = R + rho
        self.za = rho * (sa - 1.0) / ca
        self.xb = R + ((h - rho) * ca + rho) / sa
        self.zb = h - rho
        self.Lc = math.hypot(self.xb - self.xa, self.zb - self.za)
        self.dCx = (self.xb - self.xa) / self.Lc
        self.dCz = (self.zb - self.za) / self.Lc
        if eps0 != 0:
            self.sigma = 1 if eps0 > 0 else -1
        elif th0 != 0:
            self.sigma = 1 if th0 > 0 else -1
        else:
            self.sigma = 1
        sg = self.sigma
        # contacts: ("corner", k, s) or ("edge", which, s); ordered near-first (mirror-invariant)
        self.contacts = [
            ("corner", sg, sg, None), ("corner", -sg, -sg, None),
            ("edge", "lip", sg, sg), ("edge", "lip", -sg, -sg),
            ("corner", -sg, sg, None), ("corner", sg, -sg, None),
            ("edge", "lip", sg, 0), ("edge", "lip", -sg, 0),
            ("edge", "top", sg, sg), ("edge", "top", -sg, -sg),
            ("edge", "top", sg, 0), ("edge", "top", -sg, 0),
        ]
        self.nc = len(self.contacts)
        self.n_solves = 0
        self.last_search_wedge = False

    # ------------------------------------------------------------------ geometry
    def _mat_dist(self, x, z):
        """Signed distance of canonical (right-side) point from Q; returns d, gx, gz, piece."""
        xa, za, xb, zb = self.xa, self.za, self.xb, self.zb
        sa, ca, R, rho = self.sa, self.ca, self.R, self.rho
        dW = xa - x
        dC = -(x - R) * sa + z * ca + rho
        dT = z - zb
        if dW <= 0.0 and dC <= 0.0 and dT <= 0.0:
            if dW >= dC and dW >= dT:
                return dW, -1.0, 0.0, "W"
            if dC >= dT:
                return dC, -sa, ca, "C"
            return dT, 0.0, 1.0, "T"
        # outside: closest point by Voronoi region of the convex polygon Q
        if z <= za and dW > 0.0:                       # wall ray below vertex a
            return dW, -1.0, 0.0, "W"
        t = (x - xa) * self.dCx + (z - za) * self.dCz
        if 0.0 < t < self.Lc and dC > 0.0:             # chamfer segment
            return dC, -sa, ca, "C"
        if x >= xb and dT > 0.0:                       # top ray right of vertex b
            return dT, 0.0, 1.0, "T"
        if t <= 0.0:
            vx, vz, piece = xa, za, "V1"                # rounded lip
        else:
            vx, vz, piece = xb, zb, "V2"                # rounded chamfer top
        d = math.hypot(x - vx, z - vz)
        if d < 1e-300:
            return 0.0, -1.0, 0.0, piece
        return d, (x - vx) / d, (z - vz) / d, piece

    def _eval_contact(self, i, Tx, Tz, sn, cs):
        """Return gap, ex, ez (unit normal force direction on peg), px, pz, cls."""
        kind, a1, s, _ = self.contacts[i]
        r, rho = self.r, self.rho
        if kind == "corner":
            k = a1
            Px = Tx + k * r * cs
            Pz = Tz - k * r * sn
            d, gx, gz, piece = self._mat_dist(s * Px, Pz)
            if piece in ("C", "V1"):
                cls = ("chamfer", s)
            elif piece == "W":
                cls = ("tip", s) if k == s else ("other",)
            else:
                cls = ("top", s)
            return d - rho, s * gx, gz, Px, Pz, cls
        # rounded edge centre q vs one fixed peg face (side face k, or bottom face)
        which, feat = a1, self.contacts[i][3]
        if which == "lip":
            qx, qz = s * self.xa, self.za
        else:
            qx, qz = s * self.xb, self.zb
        dx, dz = qx - Tx, qz - Tz
        xi = dx * cs - dz * sn          # lateral coordinate of q in the peg frame
        eta = dx * sn + dz * cs         # axial coordinate of q above the tip
        if feat != 0:                   # side face k: line xi = k r, outward normal k n
            d = feat * xi - r
            ox, oz = feat * cs, -feat * sn
            applicable = eta >= -1e-12
        else:                           # bottom face: line eta = 0, outward normal -a
            d = -eta
            ox, oz = -sn, -cs
            applicable = abs(xi) <= r
        if not applicable:
            cls = ("na",)
        elif which == "lip" and feat == s:
            cls = ("lip", s)
        elif which == "lip" and feat == 0:
            cls = ("bottom", s)
        elif which == "lip":
            cls = ("other",)
        else:
            cls = ("top", s)
        return d - rho, -ox, -oz, qx - rho * ox, qz - rho * oz, cls

    def _tangent(self, ex, ez):
        # unit tangent with positive z component
        tx, tz = ez, -ex
        if tz < 0.0 or (tz == 0.0 and tx < 0.0):
            tx, tz = -tx, -tz
        return tx, tz

    # ------------------------------------------------------------------ equations
    def _residual(self, S, U, th, N, zC):
        sn, cs = math.sin(th), math.cos(th)
        Tx = U - self.Lg * sn
        Tz = zC - self.Lg * cs
        fx = self.Kx * (self.U0 - U)
        mom = self.Kt * (self.th0 - th)
        gaps = []
        cols = []
        mu = self.mu
        for j, i in enumerate(S):
            g, ex, ez, px, pz, cls = self._eval_contact(i, Tx, Tz, sn, cs)
            tx, tz = self._tangent(ex, ez)
            m_i = 0.0 if cls[0] in ("top", "bottom") else mu
            Fx1 = ex + m_i * tx
            Fz1 = ez + m_i * tz
            tau1 = (pz - zC) * Fx1 - (px - U) * Fz1
            fx += N[j] * Fx1
            mom += N[j] * tau1
            gaps.append(g)
            cols.append((Fx1, tau1))
        return [fx, mom] + gaps, cols

    def _merit(self, F):
        fs = self.Kx * (self.R + self.w) + 1.0
        v = (F[0] / fs) ** 2 + (F[1] / (fs * (self.Lg + self.r))) ** 2
        for g in F[2:]:
            v += (g / 1e-3) ** 2
        return v

    def newton(self, S, zC, x0, maxit=40):
        """Newton's method with backtracking line search for active set S.

        Unknowns x = (U, th, N_1..N_m); residual = (horizontal balance, moment balance about
        C, gaps of the active contacts).  Jacobian: forward differences in U and th, exact
        (the residual is linear) in the N's."""
        self.n_solves += 1
        m = len(S)
        U, th = float(x0[0]), float(x0[1])
        N = [float(v) for v in x0[2:2 + m]]
        if m == 0:
            return [self.U0, self.th0], True
        hU, hT = 1e-8, 1e-9
        n = 2 + m
        J = np.zeros((n, n))
        F, cols = self._residual(S, U, th, N, zC)
        phi = self._merit(F)
        for it in range(maxit):
            FU, _ = self._residual(S, U + hU, th, N, zC)
            FT, _ = self._residual(S, U, th + hT, N, zC)
            for q in range(n):
                J[q, 0] = (FU[q] - F[q]) / hU
                J[q, 1] = (FT[q] - F[q]) / hT
            for j in range(m):
                J[0, 2 + j] = cols[j][0]
                J[1, 2 + j] = cols[j][1]
                for q in range(2, n):
                    J[q, 2 + j] = 0.0
            try:
                dx = np.linalg.solve(J, -np.asarray(F))
            except np.linalg.LinAlgError:
                return None, False
            if not np.all(np.isfinite(dx)):
                return None, False
            dU, dT = float(dx[0]), float(dx[1])
            dN = [float(v) for v in dx[2:]]
            lim = max(abs(dU) / 0.5, abs(dT) / 0.05, 1.0)
            t = 1.0 / lim
            small = (lim == 1.0 and abs(dU) < 1e-12 and abs(dT) < 1e-13
                     and all(abs(dN[j]) <= 1e-10 * (1.0 + abs(N[j])) for j in range(m)))
            while True:
                Un, thn = U + t * dU, th + t * dT
                Nn = [N[j] + t * dN[j] for j in range(m)]
                Fn, colsn = self._residual(S, Un, thn, Nn, zC)
                phin = self._merit(Fn)
                if phin <= (1.0 - 1e-4 * t) * phi or small or t < 1e-3:
                    break
                t *= 0.5
            U, th, N, F, cols, phi = Un, thn, Nn, Fn, colsn, phin
            if abs(th) > 1.0:
                return None, False
            if small:
                if self._converged(F):
                    return [U, th] + N, True
                return None, False
        if self._converged(F):
            return [U, th] + N, True
        return None, False

    def _converged(self, F):
        fs = self.Kx * (self.R + self.w) + 1.0
        return (abs(F[0]) < 1e-9 * fs and abs(F[1]) < 1e-9 * fs * (self.Lg + self.r)
                and all(abs(g) < 1e-11 for g in F[2:]))

    # ------------------------------------------------------------------ state
    def evaluate(self, S, x, zC, travel):
        st = _State()
        st.S, st.x, st.zC, st.travel = tuple(S), list(x), zC, travel
        U, th = x[0], x[1]
        sn, cs = math.sin(th), math.cos(th)
        Tx = U - self.Lg * sn
        Tz = zC - self.Lg * cs
        st.Tx, st.Tz = Tx, Tz
        mu = self.mu
        gaps, clss = [], []
        Fx = Fz = M = 0.0
        forces = {}
        ok = True
        nmax = max([abs(v) for v in x[2:]] + [1.0])
        neg, geom = False, True
        for i in range(self.nc):
            g, ex, ez, px, pz, cls = self._eval_contact(i, Tx, Tz, sn, cs)
            gaps.append(g)
            clss.append(cls)
            if i in S:
                Nv = x[2 + S.index(i)]
                if Nv < -1e-12 * nmax:
                    ok = False
                    neg = True
                if cls == ("na",) or abs(g) > 1e-8:
                    ok = False
                    geom = False
                tx, tz = self._tangent(ex, ez)
                m_i = 0.0 if cls[0] in ("top", "bottom") else mu
                fx1, fz1 = Nv * (ex + m_i * tx), Nv * (ez + m_i * tz)
                Fx += fx1
                Fz += fz1
                M += (px - Tx) * fz1 - (pz - Tz) * fx1
                forces[i] = Nv
            else:
                if cls != ("na",) and g < -1e-10:
                    ok = False
                    geom = False
        st.gaps, st.cls = gaps, clss
        st.Fx, st.Fz, st.M = Fx, Fz, M
        st.forces = forces
        st.ok = ok
        st.wedge = neg and geom and len(S) == 2
        st.label, st.roles = self._label(S, clss)
        st.key = (st.S, tuple(clss[i] for i in S))
        return st

    def _label(self, S, clss):
        sg = self.sigma
        toks = []
        roles = {}
        for i in S:
            c = clss[i]
            if c[0] in ("chamfer", "tip", "lip"):
                side = "near" if c[1] == sg else "far"
                toks.append((c[0], side))
                roles[i] = "f_chamfer" if c[0] == "chamfer" else f"f_{side}_{c[0]}"
            else:
                toks.append(("bad",))
                roles[i] = None
        ts = frozenset(toks)
        if len(toks) != len(ts):
            return "blocked", roles
        table = {
            frozenset(): "free",
            frozenset([("chamfer", "near")]): "chamfer",
            frozenset([("lip", "near")]): "one_point_lip",
            frozenset([("tip", "near")]): "one_point_tip",
            frozenset([("lip", "near"), ("tip", "near")]): "line",
            frozenset([("lip", "near"), ("tip", "far")]): "two_point",
            frozenset([("lip", "far"), ("tip", "near")]): "two_point_reverse",
            frozenset([("lip", "far")]): "one_point_lip_far",
            frozenset([("tip", "far")]): "one_point_tip_far",
            frozenset([("lip", "far"), ("tip", "far")]): "line_far",
        }
        return table.get(ts, "blocked"), roles

    def solve_set(self, S, zC, travel, prev, robust=False):
        """Solve active set S starting from state prev; returns a _State or None.

        With ``robust``, further starting guesses are tried when Newton fails from prev's
        pose, or converges to a root that is not a valid state (a negative contact force or a
        penetration): the pose translated horizontally so that the first new contact just
        touches, and the same from the rest tilt th0, then (one contact) a scan of the tilt.
        The first valid state is returned, else the first converged one.  (Before, only a
        failed Newton tried the others: at the chamfer bottom of a random case Newton from the
        chamfer's tilt -0.026 reached a line-contact root with normal forces 9096 / -8743 N,
        and the run stopped 'wedged', while the valid root at tilt 0, 110 / 220 N, matches the
        closed forms.)"""
        x0 = [prev.x[0], prev.x[1]]
        for i in S:
            x0.append(prev.x[2 + prev.S.index(i)] if i in prev.S else 0.0)
        first = None

        def attempt(start):
            nonlocal first
            x, conv = self.newton(S, zC, start)
            if not conv:
                return None
            st = self.evaluate(S, x, zC, travel)
            first = first or st
            return st if st.ok else None

        st = attempt(x0)
        if st is not None or not robust or not S:
            return st or first
        new = [i for i in S if i not in prev.S] or list(S)
        for th_try in (prev.x[1], self.th0):
            U1 = self._touch_U(new[0], zC, prev.x[0], th_try)
            if U1 is None:
                continue
            st = attempt([U1, th_try] + [v if i in prev.S else 0.0 for i, v in zip(S, x0[2:])])
            if st is not None:
                return st
        if len(S) == 1:
            x1 = self._scan_one(S[0], zC, prev)
            if x1 is not None and (st := attempt(x1)) is not None:
                return st
        return first

    def _scan_one(self, i, zC, prev, half=0.02, npts=101):
        """Robust start for a one-contact set: scan th around prev's tilt; at each th place
        the peg (U) so the contact just touches, take N from the horizontal balance and
        look for a sign change of the moment balance; refine by bisection."""
        U_guess = [prev.x[0]]

        def res(th):
            U = self._touch_U(i, zC, U_guess[0], th)
            if U is None:
                return None
            U_guess[0] = U
            sn, cs = math.sin(th), math.cos(th)
            g, ex, ez, px, pz, _ = self._eval_contact(i, U - self.Lg * sn, zC - self.Lg * cs, sn, cs)
            tx, tz = self._tangent(ex, ez)
            Fx1, Fz1 = ex + self.mu * tx, ez + self.mu * tz
            if abs(Fx1) < 1e-12:
                return None
            Nv = -self.Kx * (self.U0 - U) / Fx1
            tau1 = (pz - zC) * Fx1 - (px - U) * Fz1
            return Nv * tau1 + self.Kt * (self.th0 - th), U, Nv

        th_p = prev.x[1]
        for sgn in (1.0, -1.0):
            U_guess[0] = prev.x[0]
            last = None
            for j in range(npts):
                th = th_p + sgn * half * j / (npts - 1)
                v = res(th)
                if v is None:
                    last = None
                    continue
                if last is not None and (v[0] == 0.0 or (v[0] > 0) != (last[1][0] > 0)):
                    a, fa, b = last[0], last[1][0], th
                    vb = v
                    for _ in range(60):
                        c = 0.5 * (a + b)
                        vc = res(c)
                        if vc is None:
                            break
                        if (vc[0] > 0) == (fa > 0):
                            a, fa = c, vc[0]
                        else:
                            b, vb = c, vc
                        if abs(b - a) < 1e-15:
                            break
                    return [vb[1], b, vb[2]]
                last = (th, v)
        return None

    def _touch_U(self, i, zC, U, th):
        """U (at fixed th) for which contact i has zero gap (secant iteration) or None."""
        sn, cs = math.sin(th), math.cos(th)

        def gap(u):
            return self._eval_contact(i, u - self.Lg * sn, zC - self.Lg * cs, sn, cs)[0]

        u0, u1 = U, U + 1e-3
        g0, g1 = gap(u0), gap(u1)
        for _ in range(30):
            if g1 == g0:
                return None
            u2 = u1 - g1 * (u1 - u0) / (g1 - g0)
            u0, g0 = u1, g1
            u1, g1 = u2, gap(u2)
            if abs(g1) < 1e-13:
                return u1
        return u1 if abs(g1) < 1e-9 else None

    def energy(self, st):
        """Elastic energy stored in the support springs at state st (N mm)."""
        u, phi = self.U0 - st.x[0], st.x[1] - self.th0
        return 0.5 * self.Kx * u * u + 0.5 * self.Kt * phi * phi

    def reachable(self, prev, st):
        """Whether the jump prev -> st can happen at all: it may not raise the springs'
        energy by more than the work the support does on the peg meanwhile.

        A configuration change is a jump at (almost) constant support travel: the rigid
        contacts' normal forces do no work, Coulomb friction only dissipates, the peg starts
        and ends at rest, and the support does the work F_z * (travel change) <= max|F_z| *
        (st.travel - prev.travel) (1e-7 mm at a located boundary).  So a physical jump has
        E(st) <= E(prev) + that work.  The robust starts of solve_set (the peg translated
        until a new contact touches) can reach an equilibrium on a branch the peg cannot
        get to: a peg with theta0 = 0 landing flat on the top surface T beyond the chamfer
        (eps0' > w, the chamfer missed, Whitney [51]) was put down the hole, the near lip on
        its side face 0.48 mm away, with 0.8 N mm in a spring that was relaxed the step
        before (nothing pushes the peg toward the hole: the top's normal force is vertical,
        the spring pulls it back to U0), and it inserted; the closed forms say blocked.  A
        tilted peg beyond a missed chamfer did the same (a review's random sweep: one ran to
        the hole depth at 327 N), and a peg wedged on the chamfer was put into such a state
        and called blocked.  Such states are not reachable: over 300 random runs of that
        review the solver now agrees with the closed forms on the chamfer crossing in all (80
        disagreed before)."""
        work = max(abs(prev.Fz), abs(st.Fz)) * abs(st.travel - prev.travel)
        e0, e1 = self.energy(prev), self.energy(st)
        tol = 1e-9 * (e0 + e1) + 1e-12 * self.Kx * (self.R + self.w) ** 2
        return e1 <= e0 + work + tol

    def search(self, zC, travel, prev, exclude_key=None, near_tol=0.5):
        """Find a valid active set at zC: prev's set first, then by closeness to it.

        Sets made of contacts whose gap at ``prev`` is below ``near_tol`` are tried first,
        then all sets of at most two contacts.  A state the peg cannot jump to from prev
        (more spring energy than the support's work supplies, :meth:`reachable`) is
        skipped."""
        Sp = set(prev.S)
        tried = set()
        self.last_search_wedge = False
        for tol in (near_tol, math.inf):
            cand = [i for i in range(self.nc) if prev.gaps[i] < tol or i in Sp]
            sets = [()] + [(i,) for i in cand] + [tuple(c) for c in combinations(cand, 2)]
            sets.sort(key=lambda S: (len(Sp.symmetric_difference(S)), len(S)))
            for S in sets:
                if S in tried:
                    continue
                tried.add(S)
                st = self.solve_set(S, zC, travel, prev, robust=True)
                if (st is not None and st.ok and st.key != exclude_key
                        and self.reachable(prev, st)):
                    return st
                if st is not None and st.wedge:
                    self.last_search_wedge = True
        return None


def _row(model, st):
    d = {
        "depth": -st.Tz, "configuration": st.label, "theta": st.x[1], "x_tip": st.Tx,
        "U": st.x[0], "Fz": st.Fz, "Fx": st.Fx, "M": st.M,
        "f_near_lip": 0.0, "f_near_tip": 0.0, "f_far_lip": 0.0, "f_far_tip": 0.0,
        "f_chamfer": 0.0, "travel": st.travel, "z_C": st.zC,
    }
    for i, Nv in st.forces.items():
        role = st.roles.get(i)
        if role is not None:
            d[role] += Nv
    return d


def _max_force(st):
    return max(list(st.forces.values()) + [0.0])


def simulate_exact(*, r, R, chamfer_width, chamfer_angle, depth, mu, Kx, Kt, Lg, eps0, theta0,
                   max_step=0.05, edge_radius=EDGE_RADIUS, tol_travel=1e-7,
                   force_limit=1e5, max_solves=40000) -> ExactResult:
    """Simulate the quasi-static insertion with exact geometry (see module docstring).

    Parameters: peg half-width ``r`` < hole half-width ``R`` (mm); chamfer width ``w`` (mm)
    and angle ``alpha`` from the horizontal (rad); hole ``depth`` (mm, the simulation stops
    when the tip midpoint reaches it); friction ``mu``; support stiffnesses ``Kx`` (N/mm) and
    ``Kt`` (N mm/rad) about the compliance centre at ``Lg`` (mm) above the tip; rest pose
    tip x = ``eps0`` and tilt ``theta0``.  ``max_step``: largest support-travel step (mm);
    ``edge_radius``: rounding radius of the hole edges (mm); ``tol_travel``: accuracy of the
    located configuration changes (mm of support travel); ``force_limit``: the simulation
    stops (``stop_reason = "force_limit"``) when a contact force exceeds it, which happens
    when the peg wedges/jams (the exact two-point solution diverges as the friction cones
    lock).  ``stop_reason`` is "depth" (reached the hole depth), "blocked" (chamfer not
    crossed: a top-surface / chamfer-top / bottom-face contact), "force_limit" or
    "wedged" (no valid active set: the two-point set that would prevent penetration needs
    a negative normal force under the prescribed downward-sliding friction, i.e. the peg
    sticks / wedges), "no_solution" (no valid active set of <= 2 contacts found) or "budget" (more than
    ``max_solves`` Newton solves, a guard against pathological cases).
    """
    # the rounded edges need a chamfer wider than 4 rho (_Model); a narrower one, "0 for no
    # chamfer" included, is modelled 5 rho wide (5e-5 mm by default, less than any machined
    # edge): before, verify and the design's exact check crashed on it (ValueError, exit 1).
    # A peg whose corner lands within that floor, beyond the given chamfer, crosses it here
    # while the closed forms say blocked ([51]): verify labels such cases (floor_note)
    chamfer_width = modelled_chamfer_width(chamfer_width, edge_radius)
    model = _Model(r, R, chamfer_width, chamfer_angle, mu, Kx, Kt, Lg, eps0, theta0, edge_radius)
    # start with the lowest peg corner max_step above the top surface: nothing can touch
    zC0 = model.h + max_step + r * abs(math.sin(theta0)) + Lg * math.cos(theta0)

    def zC_of(s):
        return zC0 - s

    state = model.evaluate((), [model.U0, theta0], zC_of(0.0), 0.0)
    states = [state]
    s = 0.0
    boost = 1.0  # step reduction after transitions
    stop_reason = "depth"
    seg_bounds = []  # (label, travel_start) of each new state
    seg_bounds.append(state.label)

    def step_size(st):
        ds = max_step
        if st.label == "chamfer":
            ds = min(ds, 0.2 * max_step)
        return ds * boost

    guard = 0
    while True:
        guard += 1
        if guard > 200000 or model.n_solves > max_solves:
            stop_reason = "budget"
            break
        ds = step_size(state)
        s_new = s + ds
        st = model.solve_set(state.S, zC_of(s_new), s_new, state)
        # Newton failure with the same set: shrink the step first
        shrink = 0
        while st is None and shrink < 12:
            ds *= 0.5
            s_new = s + ds
            st = model.solve_set(state.S, zC_of(s_new), s_new, state)
            shrink += 1
        if st is not None and st.ok and st.key == state.key:
            if _max_force(st) > force_limit:
                states.append(st)
                stop_reason = "force_limit"
                break
            # finished?
            if st.depth >= depth:
                st = _to_depth(model, state, st, depth, zC_of)
                states.append(st)
                break
            states.append(st)
            state, s = st, s_new
            boost = min(1.0, boost * 1.5)
            continue
        # configuration change inside (s, s_new]: bisection on travel
        lo, hi, st_lo = s, s_new, state
        while hi - lo > tol_travel:
            mid = 0.5 * (lo + hi)
            t = model.solve_set(state.S, zC_of(mid), mid, st_lo)
            if t is None:
                t = model.solve_set(state.S, zC_of(mid), mid, st_lo, robust=True)
            if t is not None and t.ok and t.key == state.key:
                lo, st_lo = mid, t
            else:
                hi = mid
        if st_lo is not state:
            states.append(st_lo)
        new = model.search(zC_of(hi), hi, st_lo, exclude_key=state.key)
        if new is None:
            # the old branch may still exist (a spurious Newton failure): allow it again
            new = model.search(zC_of(hi), hi, st_lo)
            if new is not None and new.key == state.key:
                states.append(new)
                state, s = new, hi
                boost = 0.1
                continue
        if new is None:
            stop_reason = "wedged" if model.last_search_wedge else "no_solution"
            break
        states.append(new)
        state, s = new, hi
        boost = 0.1
        if _max_force(new) > force_limit:
            stop_reason = "force_limit"
            break
        if new.label == "blocked" and any(new.cls[i][0] in ("top", "bottom") for i in new.S):
            stop_reason = "blocked"
            break
        if new.depth >= depth:
            break

    # ---------------------------------------------------------------- post-processing
    states.sort(key=lambda q: q.travel)
    rows = [_row(model, q) for q in states]
    # peaks (refined by golden section within a constant-state bracket)
    pk_fz = _refine_peak(model, states, lambda q: q.Fz, zC_of)
    pk_f = _refine_peak(model, states, _max_force, zC_of)
    extra = [p[1] for p in (pk_fz, pk_f) if p[1] is not None]
    for q in extra:
        rows.append(_row(model, q))
    hist = pd.DataFrame(rows, columns=HISTORY_COLUMNS + ["travel", "z_C"])
    hist = hist.sort_values("travel", kind="stable").drop_duplicates("travel").reset_index(drop=True)

    # segments from the (sorted) state sequence
    segs = []
    for q in states:
        lab, dq = q.label, q.depth
        if segs and segs[-1][0] == lab:
            segs[-1][2] = dq
        else:
            segs.append([lab, dq, dq])
    segments = tuple((a, float(b), float(c)) for a, b, c in segs)
    configurations = tuple(sg[0] for sg in segments)
    l2 = l2p = theta2 = None
    for j, (lab, b, c) in enumerate(segments):
        if lab in ("two_point", "two_point_reverse"):
            l2 = b
            l2p = c
            first = next(q for q in states if q.label == lab and abs(q.depth - b) < 1e-12)
            theta2 = float(first.x[1])
            break
    peak_fz, peak_fz_st = pk_fz[0], pk_fz[1]
    peak_f, peak_f_st = pk_f[0], pk_f[1]
    return ExactResult(
        history=hist,
        segments=segments,
        configurations=configurations,
        chamfer_crossed=bool(stop_reason != "blocked" and states[-1].depth > 0.0
                             or stop_reason == "depth"),
        l2=l2, l2p=l2p, theta2=theta2,
        peak_insertion_force=float(peak_fz),
        peak_insertion_depth=None if peak_fz_st is None else float(peak_fz_st.depth),
        peak_contact_force=float(peak_f),
        peak_contact_depth=None if peak_f_st is None else float(peak_f_st.depth),
        stop_reason=stop_reason,
        edge_radius=edge_radius,
        n_solves=model.n_solves,
    )


def _to_depth(model, st_lo, st_hi, depth, zC_of):
    """Bisection/secant on travel so that the tip depth equals ``depth`` (same active set)."""
    lo, hi = st_lo, st_hi
    best = hi
    for _ in range(60):
        f_lo, f_hi = lo.depth - depth, hi.depth - depth
        if abs(f_hi) < 1e-10:
            return hi
        s = hi.travel - f_hi * (hi.travel - lo.travel) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo.travel + hi.travel)
        if not (lo.travel < s < hi.travel):
            s = 0.5 * (lo.travel + hi.travel)
        t = model.solve_set(lo.S, zC_of(s), s, lo)
        if t is None:
            return best
        best = t
        if t.depth >= depth:
            hi = t
        else:
            lo = t
        if abs(t.depth - depth) < 1e-10:
            return t
    return best


def _refine_peak(model, states, f, zC_of):
    """Maximum of f over the states, refined by golden-section search on travel."""
    vals = [f(q) for q in states]
    if not vals:
        return 0.0, None
    i = int(np.argmax(vals))
    if vals[i] <= 0.0:
        return 0.0, None
    best_v, best_st = vals[i], states[i]
    key = states[i].key
    a = states[i - 1] if i > 0 and states[i - 1].key == key else None
    b = states[i + 1] if i + 1 < len(states) and states[i + 1].key == key else None
    if a is None or b is None:
        # peak at a located boundary (or end): already accurate; still refine one-sided
        if a is None and b is None:
            return best_v, best_st
        lo_st = a if a is not None else states[i]
        hi_st = b if b is not None else states[i]
    else:
        lo_st, hi_st = a, b
    lo, hi = lo_st.travel, hi_st.travel
    S, base = states[i].S, states[i]
    cache = {}

    def g(s):
        if s not in cache:
            t = model.solve_set(S, zC_of(s), s, base)
            if t is None or not t.ok or t.key != key:
                cache[s] = (-math.inf, None)
            else:
                cache[s] = (f(t), t)
        return cache[s]

    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    g1, g2 = g(x1), g(x2)
    while hi - lo > 1e-9:
        if g1[0] >= g2[0]:
            hi, x2, g2 = x2, x1, g1
            x1 = hi - _GOLD * (hi - lo)
            g1 = g(x1)
        else:
            lo, x1, g1 = x1, x2, g2
            x2 = lo + _GOLD * (hi - lo)
            g2 = g(x2)
    for v, t in cache.values():
        if t is not None and v > best_v:
            best_v, best_st = v, t
    return best_v, best_st
