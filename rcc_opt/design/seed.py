"""Convex seed of the RCC design NLP: a geometric programme (GP) in K_x, K_theta, L_g.

The design NLP (CasADi/IPOPT) minimises the exact worst-case peak force of the closed-form model
(:mod:`rcc_opt.model.cases`) over the error box.  This module gives it a starting point: every
force and success condition is replaced by a *posynomial upper bound* built from Whitney's
(1982) approximations, evaluated at the worst corner of the box, and the resulting GP is solved
globally by cvxpy (``gp=True``, Clarabel).

Worst corner (each choice is monotone in the bounds below):
  e0 = max |eps0|, t0 = max |theta0| (largest errors), mu = mu_hi (A/B, mu K_x u and c/mu are all
  worse for larger mu), the smallest radial clearance cR = (D_lo - d_hi)/2 with c = cR/R_lo
  (larger eps0', larger two-point forces ~ 1/cD, tighter wedging limit c/mu), the largest peg
  radius r (the destabilising term K_x L_g r A of the chamfer denominator).

Payload sag (linear springs, so it adds to the initial errors exactly): a lateral load F
(F = W sin(orientation), W = m g, or F = m a_lat; kg * mm/s^2 / 1000 = N) acting at a = com_distance
above the compliance centre is a force F plus a moment F a at the centre, whose stiffness matrix
is diagonal [Whitney 1982, Fig. 2].  The centre shifts by F/K_x and the peg tilts by F a/K_theta
(top toward F); the tip, L_g below the centre, moves back by L_g F a/K_theta, so the exact tip
shift is F/K_x - L_g F a/K_theta (:func:`payload_sag`).  The GP uses |shift| <= F/K_x +
L_g F a/K_theta and tilt F a/K_theta added to e0 and t0 (conservative: the sag may point either
way relative to the errors).  The axial weight component is not modelled (rigid axially).

Bounds (e = e0 + se, t = t0 + st, eps0' = max(e0 - cR, 0) + se, eps0'' = e0 + cR + se with the
sag se = F/K_x + L_g F a/K_theta, st = F a/K_theta):

* Chamfer crossing, normal force at the chamfer bottom (s = eps0'), [8], [74]:
  f_N = K_x K_theta eps0' / [(K_x L_g^2 + K_theta) B - K_x L_g r A]
      <= K_x eps0' / [B (1 - delta)],  delta = K_x L_g r A / (K_theta B)
  (dropping the stabilising K_x L_g^2 B; exact when K_theta >> K_x L_g^2).  With the constraint
  delta <= delta_max < 1 ("chamfer_model"), 1/(1 - delta) <= 1 + delta/(1 - delta_max), so
  f_N <= (K_x eps0'/B) (1 + delta/(1 - delta_max)), and F_z = A f_N [74].
* One-point and line contact [10]-[11], [75]: in lip contact u = eps0' + L_g theta0 - (L_g - l)
  theta with theta >= 0 and l theta <= cD, so u <= eps0'' + L_g theta0; in tip contact
  u = K_theta eps0' / (K_x L_g (L_g - mu r) + K_theta) <= eps0' (1 + 2q), q = K_x (mu r)^2 /
  (4 K_theta) <= 1/2 ("model_validity", the condition of [10]).  Normal force
  f1 <= K_x (eps0'' + L_g t) + 2 q K_x eps0', F_z = mu f1 [75].
* Two-point contact [76]-[78]: F_x <= 0 on [l2, l2'] (F_x = f2 - f1 = -f1 at l2 where f2 = 0, and
  F_x decreases with l), so f1 = (M + mu r F_x)/l <= M/l and F_z <= 2 mu M/l.  With
  M = Dd (theta_e - cD/l), theta_e = theta0 + K_x L_g eps0''/Dd, Dd = K_x L_g^2 + K_theta,
  max_l M/l = Dd theta_e^2 / (4 cD) (at l = 2 cD/theta_e, i.e. [84] with theta_e), hence
  f <= Q = [Dd t^2 + 2 t K_x L_g eps0'' + (K_x L_g eps0'')^2 / K_theta] / (4 cD)
  (1/Dd <= 1/K_theta) and F_z <= 2 mu Q.
* Reverse two-point contact (opposed errors, a case the paper does not derive; the mirror of
  [76]-[78], entered from one-point tip contact): the near tip corner pushes with
  f2 = F_x + f1, F_x <= K_x eps0' (1 + 2q) (the tilt cD/l stays below |theta1| [12]),
  f1 <= Dd t^2/(4 cD) + mu r F_x / l, 1/l <= (t + 2 K_x mu r eps0'/K_theta)/cD;
  F_z = mu (2 f1 + F_x).
  Its theta_e is smaller than t, but F_x > 0 here, so the aligned bound alone is not enough.

The objective is the epigraph tau >= each phase bound of the chosen force (plus 1e-3 times their
sum to make the seed unique where the max is flat).  Constraints:

* chamfer_crossing [51]: e0 + se <= w + cR (eps0' < w; w -> 0 when tan(alpha) <= mu: the chamfer
  locks, so the tip must miss it);
* no_wedging [53], [54]: t + (K_x L_g/K_theta) e <= c/mu.  s = L_g/(L_g^2 + K_theta/K_x) <=
  K_x L_g/K_theta (the K_x L_g^2 dropped from the denominator only makes s larger), so this is
  sufficient for the simplified criterion;
* machine_force: every F_z bound <= max_insertion_force; contact_force_limit: every normal-force
  bound <= max_contact_force (if given);
* chamfer_model (delta <= delta_max), model_validity (q <= 1/2), bounds (monomial inequalities).

Accuracy: the GP objective is an *upper bound* of the small-angle closed-form worst case over the
box under the conditions above, so it errs high: GP/exact = 1.04 (contact) and 1.000 (insertion)
at the seed of Whitney's case, 1.31 at the payload seed, 1.30 at Whitney's own support
(K_theta >> K_x L_g^2 only roughly holds there), and over 200 random feasible designs of random
specs: median 1.02 (contact) / 1.04 (insertion), 99th percentile 1.5 / 2.6, largest 2.0 / 3.7
(tests/test_seed.py).  It is not a bound on the exact-geometry solver.  Largest terms of the
error: the dropped K_x L_g^2 of the chamfer denominator and 1/Dd <= 1/K_theta in the two-point
bound (both loose when K_x L_g^2 >> K_theta, so the seed leans toward stiffer K_theta or
smaller L_g than the NLP optimum), and the reverse two-point term kept where it cannot occur.

Speed: problems are parametrised (cvxpy DPP) and cached by structure; the first solve of a
structure takes ~0.1-0.2 s (cvxpy's reduction), re-solves ~10 ms.  The infeasibility diagnosis
compiles one problem per dropped group (~1 s the first time).
"""
from __future__ import annotations

import functools
import math
import operator
import time
from dataclasses import dataclass, field
from typing import Any

from ..caches import PerThread

__all__ = ["SeedResult", "solve_seed", "WorstCorner", "worst_corner", "payload_force",
           "payload_sag", "bound_terms", "G_MM_S2", "LG_FLOOR_MM"]

G_MM_S2 = 9806.65  #: standard gravity, mm/s^2
LG_FLOOR_MM = 1e-3  #: smallest L_g the GP uses (a GP variable must be positive), mm
DELTA_MAX = 0.5  #: cap on delta = K_x L_g r A / (K_theta B) ("chamfer_model")
Q_MAX = 0.5  #: cap on q = K_x (mu r)^2 / (4 K_theta) ("model_validity")
TIE_BREAK = 1e-3  #: weight of the sum of phase bounds added to the objective

#: cvxpy statuses that count as a solution.
_SOLVED = ("optimal", "optimal_inaccurate")

BOUND_TEXT = ("upper bound on the worst-case peak {what} of the closed-form model over the "
              "error box, so it errs high (seed value / closed-form worst 1.00-1.31 at the "
              "tested seeds, up to 3.7 at random feasible designs, loosest where K_x L_g^2 >> "
              "K_theta); it bounds the small-angle closed forms, not the exact geometry")


@dataclass(frozen=True)
class SeedResult:
    """Result of :func:`solve_seed`.

    support: {"Kx_N_per_mm", "Ktheta_Nmm_per_rad", "Lg_mm"}: the seed design (N/mm, N mm/rad,
      mm); when infeasible, the geometric midpoints of the bounds (a fallback start).
    objective: the GP's worst-case force bound at the seed, N (nan when infeasible).
    status: the cvxpy status string ("optimal", "infeasible", ...).
    time_s: wall time of the whole call (build + solve + diagnosis), s.
    feasible: True when the GP was solved.
    bound: what the objective bounds and in which direction it errs.
    message: a one-line summary; when infeasible it names the constraint(s) that cause it.
    terms: each phase bound at the seed, N: "chamfer_contact", "one_point_contact",
      "two_point_contact", "reverse_two_point_contact" (normal forces) and the matching
      "..._insertion" F_z bounds; empty when infeasible.
    """

    support: dict
    objective: float
    status: str
    time_s: float
    feasible: bool
    bound: str
    message: str
    terms: dict = field(default_factory=dict)


@dataclass(frozen=True)
class WorstCorner:
    """The worst corner of a spec's box used by every bound (N, mm, rad)."""

    e0: float  #: largest |eps0|, mm
    t0: float  #: largest |theta0|, rad
    mu: float  #: largest friction
    cR: float  #: smallest radial clearance (D_lo - d_hi)/2, mm
    c: float  #: smallest clearance ratio cR/R [4]
    r: float  #: largest peg radius, mm
    A: float  #: cos a + mu sin a [5]
    B: float  #: sin a - mu cos a [5]
    w_cross: float  #: largest tip offset that still crosses: w + cR (cR if the chamfer locks), mm
    F: float  #: lateral payload load, N (0 without payload)
    a: float  #: its distance above the compliance centre, mm
    Fmax: float  #: machine force, N
    Fc: float | None  #: contact-force limit, N

    @property
    def cD(self):
        return 2.0 * self.cR  # [14]


def payload_force(spec) -> float:
    """Lateral payload load F, N: W sin(orientation) with W = m g, or m a_lat (kg mm/s^2 -> N)."""
    p = getattr(spec, "payload", None)
    if p is None:
        return 0.0
    if getattr(p, "lateral_acceleration", None) is not None:
        return abs(p.mass * p.lateral_acceleration) / 1000.0
    return abs(p.mass * G_MM_S2 * math.sin(p.orientation)) / 1000.0


def payload_sag(spec, Kx, Kt, Lg):
    """Exact (linear-spring) sag of the peg under the lateral payload load, for F toward +x.

    Returns (dx_tip, dtheta): dx_tip = F/K_x - L_g F a/K_theta (mm), dtheta = F a/K_theta (rad).
    The load at a above the compliance centre is F plus the moment F a at the centre; the tilt
    (top toward +x) swings the tip, L_g below the centre, back toward -x.
    """
    F = payload_force(spec)
    a = spec.payload.com_distance if F else 0.0
    return F / Kx - Lg * F * a / Kt, F * a / Kt


def worst_corner(spec) -> WorstCorner:
    """Worst-corner constants of ``spec`` (see the module docstring for each choice)."""
    hole, peg = spec.hole_diameter, spec.peg_diameter
    cR = 0.5 * (hole.lo - peg.hi)
    mu = spec.friction.hi
    al = spec.chamfer_angle
    A, B = math.cos(al) + mu * math.sin(al), math.sin(al) - mu * math.cos(al)
    w = spec.chamfer_width if B > 0 else 0.0  # a chamfer with tan(alpha) <= mu locks [5]
    F = payload_force(spec)
    lat, ang = spec.lateral_error, spec.angular_error
    return WorstCorner(e0=max(abs(lat.lo), abs(lat.hi)), t0=max(abs(ang.lo), abs(ang.hi)), mu=mu,
                       cR=cR, c=cR / (0.5 * hole.lo), r=0.5 * peg.hi, A=A, B=B, w_cross=w + cR,
                       F=F, a=spec.payload.com_distance if F else 0.0,
                       Fmax=spec.max_insertion_force, Fc=spec.max_contact_force)


# --- posynomial arithmetic with None for an identically zero term (cvxpy's DGP rejects 0) ----
def _add(*xs):
    xs = [x for x in xs if x is not None]
    return functools.reduce(operator.add, xs) if xs else None


def _mul(*xs):
    return None if any(x is None for x in xs) else functools.reduce(operator.mul, xs)


def _float_k(name: str, v: float):
    """Coefficient factory for numeric evaluation: None for zero, else the float."""
    return None if v == 0 else float(v)


def _bounds(wc: WorstCorner, X, T, L, k=_float_k) -> tuple[dict, dict]:
    """Phase bounds (dict of posynomials, N) and constraints (name -> [(lhs, rhs)], lhs <= rhs).

    X, T, L are K_x, K_theta, L_g: floats or cvxpy positive variables / parameters.  Every
    spec-dependent coefficient goes through ``k(name, value)`` (None for zero), so the same code
    gives floats or a parametrised cvxpy problem.  None stands for an identically zero term.
    """
    mu, r = wc.mu, wc.r
    se = _add(_mul(k("F", wc.F), 1 / X), _mul(k("Fa", wc.F * wc.a), L, 1 / T))  # tip sag, mm
    st = _mul(k("Fa", wc.F * wc.a), 1 / T)  # tilt sag, rad
    e = _add(k("e0", wc.e0), se)
    t = _add(k("t0", wc.t0), st)
    ep = _add(k("ep0", max(wc.e0 - wc.cR, 0.0)), se)  # eps0' [3]
    epp = _add(k("epp0", wc.e0 + wc.cR), se)  # eps0'' [18]

    cons: dict[str, list] = {"chamfer_crossing": [], "no_wedging": [], "machine_force": [],
                             "contact_force_limit": [], "chamfer_model": [], "model_validity": []}
    terms = {}
    # Chamfer bottom, [8], [74], with 1/(1 - delta) <= 1 + delta/(1 - delta_max)
    if ep is not None and wc.B > 0:
        rab = wc.r * wc.A / wc.B
        dmax = DELTA_MAX
        if wc.e0 > 0 and mu > 0:  # the wedge constraint already caps K_x L_g/K_theta
            dmax = min(dmax, rab * (wc.c / mu) / wc.e0)
        delta = _mul(X, L, k("rAB", rab), 1 / T)
        cons["chamfer_model"].append((delta, k("dmax", dmax)))
        fN = _mul(X, ep, k("1/B", 1.0 / wc.B), _add(1.0, _mul(delta, k("1/(1-dmax)", 1 / (1 - dmax)))))
        terms["chamfer_contact"], terms["chamfer_insertion"] = fN, _mul(k("A", wc.A), fN)
    # One-point lip / tip and line contact, [10]-[12], [75]
    q = _mul(X, k("(mu r)^2/4", (mu * r) ** 2 / 4), 1 / T)
    if q is not None:
        cons["model_validity"].append((q, Q_MAX))
    f1 = _add(_mul(X, epp), _mul(X, L, t), _mul(2.0, q, X, ep))
    terms["one_point_contact"] = f1
    terms["one_point_insertion"] = _mul(k("mu", mu), f1)
    # Two-point contact, [76]-[78], [84]: max_l M/l with theta_e, 1/Dd <= 1/K_theta
    m = _mul(X, L, epp)
    Q = _mul(_add(_mul(_add(X * L ** 2, T), _mul(t, t)), _mul(2.0, t, m), _mul(m, m, 1 / T)),
             k("1/(4cD)", 1 / (4 * wc.cD)))
    terms["two_point_contact"] = Q
    terms["two_point_insertion"] = _mul(k("2mu", 2 * mu), Q)
    # Reverse two-point contact (opposed errors: tip corner on the near wall, then far lip),
    # in the mirror frame of [76]-[78]: F_x <= K_x eps0' (1 + 2q) (the tilt |theta| = cD/l only
    # falls below |theta1| [12]), f1 <= Dd t^2/(4 cD) + mu r F_x / l with
    # 1/l <= |theta1|/cD <= (t + 2 K_x mu r eps0'/K_theta)/cD, and the tip force f2 = F_x + f1.
    fx = _mul(X, ep, _add(1.0, _mul(2.0, q)))
    inv_l = _mul(_add(t, _mul(X, k("2mu r", 2 * mu * r), ep, 1 / T)), k("1/cD", 1 / wc.cD))
    f1r = _add(_mul(_add(X * L ** 2, T), _mul(t, t), k("1/(4cD)", 1 / (4 * wc.cD))),
               _mul(k("mu r", mu * r), fx, inv_l))
    terms["reverse_two_point_contact"] = _add(fx, f1r)
    terms["reverse_two_point_insertion"] = _mul(k("mu", mu), _add(_mul(2.0, f1r), fx))

    cons["chamfer_crossing"].append((e, k("w+cR", wc.w_cross)))
    if mu > 0:
        cons["no_wedging"].append((_add(t, _mul(X, L, 1 / T, e)), k("c/mu", wc.c / mu)))  # [53]
    for name, v in terms.items():
        if v is None:
            continue
        if name.endswith("_insertion"):
            cons["machine_force"].append((v, k("Fmax", wc.Fmax)))
        elif wc.Fc is not None:
            cons["contact_force_limit"].append((v, k("Fc", wc.Fc)))
    return {n: v for n, v in terms.items() if v is not None}, cons


def bound_terms(spec, Kx: float, Kt: float, Lg: float) -> dict:
    """The GP's phase bounds (N) evaluated at a given design (for checks against the model)."""
    terms, _ = _bounds(worst_corner(spec), float(Kx), float(Kt), max(float(Lg), LG_FLOOR_MM))
    return {n: float(v) for n, v in terms.items()}


def _kind(spec) -> str:
    return "insertion" if spec.objective == "peak_insertion_force" else "contact"


def _support_ranges(spec):
    """(lo, hi) of K_x, K_theta, L_g as the GP uses them (L_g floored at LG_FLOOR_MM)."""
    ivs = (spec.lateral_stiffness, spec.angular_stiffness, spec.compliance_center)
    floors = (0.0, 0.0, LG_FLOOR_MM)
    return tuple((max(iv.lo, f), max(iv.hi, f)) for iv, f in zip(ivs, floors))


class _GP:
    """A parametrised GP of one structure (zero pattern, fixed variables, objective kind).

    Every spec number is a cvxpy Parameter, so a spec of the same structure re-solves without
    recompiling (cvxpy caches the DPP reduction): the first solve of a structure costs ~0.1-0.2 s,
    later ones ~10 ms.  Parameters are set, then solved, so the cache (:func:`_gp`) is one per
    thread: two threads sharing one problem could solve with each other's numbers (a Dask
    worker of an existing cluster may run several designs in threads).
    """

    def __init__(self, wc, ranges, kind, names, drop=None):
        import cvxpy as cp

        self.params: dict[str, Any] = {}

        def k(name, v):
            if v == 0:
                return None
            if name not in self.params:
                self.params[name] = cp.Parameter(pos=True, name=name.replace("/", "_"))
            return self.params[name]

        syms, bounds = [], []
        for sym, (lo, hi) in zip(names, ranges):
            if lo == hi:
                syms.append(k(sym, lo))
            else:
                v = cp.Variable(pos=True, name=sym)
                syms.append(v)
                bounds += [v >= k(sym + "_lo", lo), v <= k(sym + "_hi", hi)]
        self.syms = syms
        self.terms, cons = _bounds(wc, *syms, k=k)
        cons["bounds"] = bounds
        self.constant = []  # (name, lhs, rhs) without variables: decided numerically
        self.groups: dict[str, list] = {}
        for name, items in cons.items():
            for it in items:
                if name == "bounds":
                    self.groups.setdefault(name, []).append(it)
                elif it[0] is None:
                    continue  # identically zero left-hand side
                elif isinstance(it[0], cp.Expression) and it[0].variables():
                    self.groups.setdefault(name, []).append(it[0] <= it[1])
                else:
                    self.constant.append((name, it[0], it[1]))
        tau = cp.Variable(pos=True, name="tau")
        # no bound of this kind (e.g. mu = 0 and the tip misses the chamfer): the force is 0
        objective = [v for n, v in self.terms.items() if n.endswith(kind)] or [1e-12]
        cost = tau + TIE_BREAK * functools.reduce(operator.add, objective)
        cc = [v <= tau for v in objective]
        cc += [c for n, g in self.groups.items() if n != drop for c in g]
        self.problem = cp.Problem(cp.Minimize(cost), cc)

    def set(self, wc, ranges, names):
        vals = {}
        _bounds(wc, *[lo for lo, _ in ranges], k=lambda n, v: vals.setdefault(n, v) or None)
        for sym, (lo, hi) in zip(names, ranges):
            vals[sym], vals[sym + "_lo"], vals[sym + "_hi"] = lo, lo, hi
        for n, p in self.params.items():
            p.value = vals[n]

    def solve(self):
        import cvxpy as cp

        import warnings

        try:
            with warnings.catch_warnings():
                # cvxpy warns "may be inaccurate" and says so in the status, which is recorded
                warnings.simplefilter("ignore", UserWarning)
                # warm_start=False: cvxpy's default (True) hands a re-solve to the Clarabel
                # solver of the previous solve, updated with the new data; its answer differed
                # from a fresh solve's by 2e-6 mm in the seed's L_g on design_uncertain, so the
                # design depended on what the process had solved before (one ULP in L_g between
                # `design` and `report problems/`).  A fresh solver costs well under 1 ms here
                self.problem.solve(gp=True, solver=cp.CLARABEL, warm_start=False)
        except cp.SolverError as exc:  # pragma: no cover - solver failure path
            return f"solver_error ({exc})"
        return self.problem.status


_NAMES = ("Kx", "Kt", "Lg")
_GPS = PerThread()  # this thread's parametrised GPs by structure


def _cache() -> dict:
    return _GPS.dict


def _structure(wc, ranges, kind, drop=None):
    """Cache key: the zero pattern of the coefficients, which variables are fixed, the objective."""
    zeros = []
    _bounds(wc, *[lo for lo, _ in ranges], k=lambda n, v: zeros.append((n, v == 0)) or _float_k(n, v))
    return (tuple(zeros), tuple(lo == hi for lo, hi in ranges), kind, wc.Fc is None, drop)


def _gp(wc, ranges, kind, drop=None) -> _GP:
    key = _structure(wc, ranges, kind, drop)
    cache = _cache()
    gp = cache.get(key)
    if gp is None:
        gp = cache[key] = _GP(wc, ranges, kind, _NAMES, drop)
    gp.set(wc, ranges, _NAMES)
    return gp


def solve_seed(spec) -> SeedResult:
    """Solve the GP seed of the design NLP for ``spec`` (a :class:`rcc_opt.spec.Spec`).

    Design variables are the support intervals that are not fixed; a fixed value enters as a
    positive parameter.  L_g is floored at LG_FLOOR_MM = 1e-3 mm (a GP variable must be
    positive), so a spec allowing L_g = 0 gets L_g >= 1e-3 mm.  Returns a :class:`SeedResult`;
    when the GP is infeasible, ``message`` names the constraint groups whose removal restores
    feasibility.  Problems are cached by structure, so repeated solves are fast.
    """
    t_start = time.perf_counter()
    wc = worst_corner(spec)
    kind = _kind(spec)
    bound = BOUND_TEXT.format(what=f"{kind} force (N)")
    ranges = _support_ranges(spec)
    notes = []
    if spec.compliance_center.lo < LG_FLOOR_MM:
        notes.append(f"L_g floored at {LG_FLOOR_MM:g} mm for the GP")
    fallback = {"Kx_N_per_mm": math.sqrt(ranges[0][0] * ranges[0][1]),
                "Ktheta_Nmm_per_rad": math.sqrt(ranges[1][0] * ranges[1][1]),
                "Lg_mm": math.sqrt(ranges[2][0] * ranges[2][1])}

    def fail(status, msg):
        return SeedResult(support=fallback, objective=math.nan, status=status,
                          time_s=time.perf_counter() - t_start, feasible=False, bound=bound,
                          message=msg + "; support = geometric midpoints of the bounds")

    if wc.cR <= 0:
        return fail("infeasible", "infeasible: clearance (the smallest hole is not larger than "
                                  "the largest peg)")
    gp = _gp(wc, ranges, kind)
    violated = []
    for name, lhs, rhs in gp.constant:  # constraints without a design variable
        lv, rv = (float(getattr(x, "value", x)) for x in (lhs, rhs))
        if lv > rv * (1 + 1e-12):
            violated.append(f"{name} ({lv:.4g} > {rv:.4g})")
    if violated:
        hint = ""
        if any(v.startswith("chamfer_crossing") for v in violated):
            hint = (" (lateral error + sag exceeds chamfer width + clearance"
                    + ("; the chamfer locks: tan(alpha) <= mu" if wc.B <= 0 else "") + ")")
        return fail("infeasible", "infeasible: " + ", ".join(violated) + hint)

    status = gp.solve()
    if status not in _SOLVED:
        culprits = [n for n in gp.groups if n != "bounds"
                    and _gp(wc, ranges, kind, drop=n).solve() in _SOLVED]
        if "bounds" in gp.groups and _gp(wc, ranges, kind, drop="bounds").solve() in _SOLVED:
            culprits.append("bounds (the support ranges)")
        which = ("no single constraint group (a combination)" if not culprits else
                 culprits[0] + " (dropping it restores feasibility)" if len(culprits) == 1 else
                 ", ".join(culprits) + " (dropping any one of these restores feasibility)")
        return fail(status, f"infeasible: {which}")

    val = lambda v: float(v.value)  # noqa: E731
    X, T, L = gp.syms
    support = {"Kx_N_per_mm": val(X), "Ktheta_Nmm_per_rad": val(T), "Lg_mm": val(L)}
    tv = {n: val(v) for n, v in gp.terms.items()}
    obj = max((tv[n] for n in tv if n.endswith(kind)), default=0.0)
    active = [n for n, g in gp.groups.items() if n != "bounds" and any(_active(c) for c in g)]
    msg = (f"GP {status}: worst-case peak {kind} force bound {obj:.4g} N at K_x = "
           f"{support['Kx_N_per_mm']:.4g} N/mm, K_theta = {support['Ktheta_Nmm_per_rad']:.4g} "
           f"N mm/rad, L_g = {support['Lg_mm']:.4g} mm; active: {', '.join(active) or 'bounds only'}")
    if notes:
        msg += "; " + "; ".join(notes)
    return SeedResult(support=support, objective=obj, status=status,
                      time_s=time.perf_counter() - t_start, feasible=True, bound=bound,
                      message=msg, terms=tv)


def _active(con) -> bool:
    """True when a GP constraint lhs <= rhs is tight at the solution (relative slack below
    1e-5).  Each side is evaluated once: a cvxpy expression's value walks its tree, and these
    evaluations were 13 of the seed's 21 ms (an earlier ``violation() > -1e-9`` test, a third
    walk, always held: an inequality's violation is max(lhs - rhs, 0))."""
    try:
        lv, rv = float(con.args[0].value), float(con.args[1].value)
    except Exception:  # pragma: no cover - a constraint without values
        return False
    return abs(lv - rv) <= 1e-5 * max(abs(rv), 1e-12)


def _geo(iv, floor=0.0) -> float:
    lo, hi = max(iv.lo, floor), max(iv.hi, floor)
    return math.sqrt(lo * hi)
