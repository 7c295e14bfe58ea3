"""Closed-form contact configurations of Whitney (1982), written once for numpy and CasADi.

Every function here takes the insertion depth ``l`` (mm, zero at the chamfer bottom, positive
into the hole) and a :class:`Frame` and returns a dict of the peg's state and forces.  They are
pure expressions: the same code evaluates a (case x depth) grid in numpy and builds the CasADi
graph of the design NLP (see :mod:`rcc_opt.model.backend`).

Conventions (EQUATIONS.md "Symbols and units"): the hole axis is x = 0; the frame is
*mirror-normalised* so that the initial lateral error points to +x (the "near" wall is x = +R,
the "far" wall x = -R); theta > 0 tilts the top of the peg toward +x.  The support applies
F_x = -K_x u and M = K_x L_g u - K_theta (theta - theta0) about the tip [6b], where
u = U0 - U is the lateral spring deflection at the compliance centre and U0 = eps0 + L_g theta0
[1].  F_x, F_z and M are the contact resultant on the peg in Whitney's sign convention
(F_z > 0 is the insertion force the support must push with; M > 0 turns the top toward -x).
Friction mu N acts at every contact, opposing the downward slide of the peg.

The "far" configurations are the mirror images of the near ones: Whitney (1982) derives only
one sign case ("the others are similar", sec. 3.3); the mirror (eps0, theta0) -> (-eps0, -theta0)
maps the near family onto the far family exactly, so :func:`mirrored` serves all of them.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from .backend import xp

# Contact normal-force keys every configuration returns (zero where the contact is open).
FORCE_KEYS = ("f_chamfer", "f_near_lip", "f_near_tip", "f_far_lip", "f_far_tip")


@dataclass(frozen=True)
class Frame:
    """Parameters of one insertion (or arrays / CasADi symbols of many), mirror-normalised.

    r, R : peg and hole radius, mm.  w, alpha: chamfer width (mm) and angle from horizontal (rad).
    mu : friction coefficient.  Kx (N/mm), Kt (N mm/rad), Lg (mm): the support [Fig. 2].
    e, th0 : initial lateral error (mm) and tilt (rad) in the normalised frame.
    """

    r: Any
    R: Any
    w: Any
    alpha: Any
    mu: Any
    Kx: Any
    Kt: Any
    Lg: Any
    e: Any
    th0: Any

    # Derived quantities, each with its equation.
    @property
    def cR(self):
        """Radial clearance R - r = cR, with c = (R - r)/R [4]."""
        return self.R - self.r

    @property
    def c(self):
        return (self.R - self.r) / self.R  # [4]

    @property
    def cD(self):
        """Diametral clearance cD = 2(R - r) [14]."""
        return 2.0 * (self.R - self.r)

    @property
    def d(self):
        return 2.0 * self.r

    @property
    def eps0p(self):
        return self.e - self.cR  # eps0' [3]

    @property
    def eps0pp(self):
        return self.e + self.cR  # eps0'' [18]

    @property
    def A(self):
        X = xp(self.alpha, self.mu)
        return X.cos(self.alpha) + self.mu * X.sin(self.alpha)  # [5]

    @property
    def B(self):
        X = xp(self.alpha, self.mu)
        return X.sin(self.alpha) - self.mu * X.cos(self.alpha)  # [5]

    @property
    def tana(self):
        return xp(self.alpha).tan(self.alpha)

    @property
    def Dd(self):
        """D = K_x L_g^2 + K_theta [79] (called Dd to keep D for the hole diameter)."""
        return self.Kx * self.Lg**2 + self.Kt

    def mirrored(self) -> "Frame":
        """The mirror image (eps0, theta0) -> (-eps0, -theta0): near and far walls swap."""
        return replace(self, e=-self.e, th0=-self.th0)


def _zero_like(v):
    return 0.0 * v


def _state(X, l, *, theta, u, x_tip, Fx, Fz, M, **forces):
    z = _zero_like(l + 0.0 * theta)
    out = {"theta": theta + z, "u": u + z, "x_tip": x_tip + z, "Fx": Fx + z, "Fz": Fz + z, "M": M + z}
    for k in FORCE_KEYS:
        out[k] = forces.get(k, z) + z
    return out


def safe_div(X, num, den, eps=1e-300):
    """num/den with den kept away from zero (the configurations never use it where den ~ 0)."""
    return num / X.where(X.abs(den) > eps, den, eps)


def free(l, p: Frame):
    """Approach and free fall: no contact, springs relaxed; theta = theta0, x_tip = eps0."""
    X = xp(l, p.e)
    return _state(X, l, theta=p.th0, u=0.0, x_tip=p.e, Fx=0.0, Fz=0.0, M=0.0)


def chamfer(l, p: Frame):
    """Chamfer crossing, Whitney (1982) eqs. [2]-[8], [74].

    Geometry [2]: the near tip corner slides on the chamfer face; with z = l + eps0' tan(alpha)
    the vertical travel since first contact and s = z / tan(alpha) the lateral travel,
    x_tip = eps0 - s, U = x_tip + L_g theta.
    Forces [5], [6a]: the face pushes with normal f_N and friction mu f_N up the face:
    F_x = -f_N B, F_z = f_N A, M = f_N A r, with A = cos a + mu sin a, B = sin a - mu cos a.
    Balance with [6b] and u = s - L_g (theta - theta0) gives
    theta - theta0 = K_x s (L_g B - r A) / den [7],  u = K_theta s B / den [8],
    F_z = K_x K_theta A s / den [74],  den = (K_x L_g^2 + K_theta) B - K_x L_g r A.
    Valid while f_N >= 0 (den > 0, B > 0): a chamfer with tan(alpha) <= mu locks.
    """
    X = xp(l, p.e)
    s = p.eps0p + l / p.tana
    den = p.Dd * p.B - p.Kx * p.Lg * p.r * p.A
    phi = p.Kx * s * (p.Lg * p.B - p.r * p.A) / den  # [7]
    u = p.Kt * s * p.B / den  # [8]
    fN = p.Kx * u / p.B  # from F_x = -K_x u = -f_N B  [5], [6]
    Fz = p.Kx * p.Kt * p.A * s / den  # [74]
    return _state(X, l, theta=p.th0 + phi, u=u, x_tip=p.e - s, Fx=-p.Kx * u, Fz=Fz,
                  M=fN * p.A * p.r, f_chamfer=fN)


def one_point_lip(l, p: Frame):
    """One-point contact, near lip on the peg side: Whitney (1982) eqs. [9]-[11], [75].

    Geometry [9]: the lip (x = R, depth 0) touches the peg side at height l above the tip:
    x_tip = cR - l theta, so u = eps0' + L_g theta0 - (L_g - l) theta.
    Forces: normal f1 toward -x at height l, friction mu f1 up: F_x = -f1, F_z = mu f1,
    M = f1 (l + mu r).  With [6b]: f1 = K_x u and C u = K_theta (theta - theta0),
    C = K_x (L_g - l - mu r), hence
    theta = [C (eps0' + L_g theta0) + K_theta theta0] / [C (L_g - l) + K_theta]   [10]
    u = K_theta (eps0' + l theta0) / [C (L_g - l) + K_theta]                      [11]
    F_z = mu K_x u                                                               [75]
    Valid while f1 >= 0, theta >= 0 (else the tip corner is the contact) and l theta <= cD
    (else the far tip corner touches: two-point contact [14]); the denominator must stay > 0,
    which holds for every l when K_theta > K_x (mu r)^2 / 4.
    """
    X = xp(l, p.e)
    C = p.Kx * (p.Lg - l - p.mu * p.r)
    den = C * (p.Lg - l) + p.Kt
    theta = (C * (p.eps0p + p.Lg * p.th0) + p.Kt * p.th0) / den  # [10]
    u = p.Kt * (p.eps0p + l * p.th0) / den  # [11]
    f1 = p.Kx * u
    return _state(X, l, theta=theta, u=u, x_tip=p.cR - l * theta, Fx=-f1, Fz=p.mu * f1,  # [75]
                  M=f1 * (l + p.mu * p.r), f_near_lip=f1)


def tip_tilt(p: Frame):
    """theta1, the tilt at the end of the chamfer [12] = [10] at l = 0."""
    return p.th0 + p.Kx * (p.Lg - p.mu * p.r) * p.eps0p / (p.Kx * p.Lg * (p.Lg - p.mu * p.r) + p.Kt)


def one_point_tip(l, p: Frame):
    """One-point contact, near tip corner riding down the near wall (a case the paper omits).

    Geometry: the corner (r, 0) of the tip sits on the wall: x_tip = cR for every depth, so
    u = eps0' + L_g (theta0 - theta).  Forces: normal f toward -x at the tip, friction mu f up:
    F_x = -f, F_z = mu f, M = mu r f.  With [6b]: f = K_x u, K_x u (L_g - mu r) = K_theta
    (theta - theta0): the balance of [10] at l = 0, so theta stays at theta1 [12] and
    u = K_theta eps0' / (K_x L_g (L_g - mu r) + K_theta), constant.
    Valid while f >= 0, theta <= 0 (else the lip touches the side) and l |theta| <= cD (else the
    far lip touches the far side: two-point contact of the reverse sense).
    """
    X = xp(l, p.e)
    theta = tip_tilt(p)
    u = p.Kt * p.eps0p / (p.Kx * p.Lg * (p.Lg - p.mu * p.r) + p.Kt)
    f = p.Kx * u
    return _state(X, l, theta=theta, u=u, x_tip=p.cR, Fx=-f, Fz=p.mu * f, M=p.mu * p.r * f,
                  f_near_tip=f)


def line(l, p: Frame):
    """Line contact: the peg side flush on the near wall, theta = 0 (EQUATIONS.md, sec. 2 of
    the paper mentions it, sec. 5.2 for K_theta = 0).

    Geometry: theta = 0, x_tip = cR, so u = eps0' + L_g theta0.  Statically the flush side is the
    lip contact f_lip at height l plus the tip-corner contact f_tip, both normal toward -x with
    friction up: F_x = -(f_lip + f_tip), F_z = mu (f_lip + f_tip),
    M = f_lip (l + mu r) + f_tip mu r.  With [6b] at theta = 0: f_lip + f_tip = K_x u and
    M = K_x L_g u + K_theta theta0, so f_lip = (M - mu r K_x u) / l.
    The resultant acts at h = L_g - mu r + K_theta theta0 / (K_x u); valid while 0 <= h <= l,
    i.e. both forces >= 0.  It begins where theta of [10] falls to 0:
    l_line = L_g - mu r + K_theta theta0 / (K_x (eps0' + L_g theta0)); F_z is then constant.
    """
    X = xp(l, p.e)
    u = p.eps0p + p.Lg * p.th0
    N = p.Kx * u
    M = p.Kx * p.Lg * u + p.Kt * p.th0
    f_lip = safe_div(X, M - p.mu * p.r * N, l)
    return _state(X, l, theta=0.0, u=u, x_tip=p.cR, Fx=-N, Fz=p.mu * N, M=M,
                  f_near_lip=f_lip, f_near_tip=N - f_lip)


def two_point_coefficients(p: Frame):
    """Coefficients of the two-point forces as polynomials in t = 1/l, from [76]-[78].

    With theta = cD t [14]: F_x = a0 + a1 t [76], M = m0 + m1 t [77];
    f1 = (M + mu r F_x) t (near lip), f2 = F_x + f1 (far tip) [25']-[27'];
    F_z = mu (f1 + f2) = mu [a0 + (a1 + 2 k0) t + 2 k1 t^2] [78], k0 = m0 + mu r a0,
    k1 = m1 + mu r a1.  Returned as a dict of the coefficient expressions.
    """
    a0 = -p.Kx * (p.Lg * p.th0 + p.eps0pp)
    a1 = p.Kx * p.Lg * p.cD
    m0 = p.Dd * p.th0 + p.Kx * p.Lg * p.eps0pp
    m1 = -p.Dd * p.cD
    k0 = m0 + p.mu * p.r * a0
    k1 = m1 + p.mu * p.r * a1
    return {"a0": a0, "a1": a1, "m0": m0, "m1": m1, "k0": k0, "k1": k1}


def two_point(l, p: Frame):
    """Two-point contact, near lip on the near side and far tip corner on the far wall:
    Whitney (1982) eqs. [13]-[14], [76]-[78], [25']-[27'].

    Geometry [14]: l theta = cD, x_tip = -cR, so u = eps0'' + L_g (theta0 - theta) [17].
    F_x = -K_x L_g (theta0 - cD/l) - K_x eps0''                      [76]
    M = (K_x L_g^2 + K_theta)(theta0 - cD/l) + K_x L_g eps0''         [77]
    Forces: near-lip f1 toward -x at height l and far-tip f2 toward +x at the tip, friction up at
    both: F_z = mu (f1 + f2) [25'], F_x = f2 - f1 [26'], M = f1 l - mu r (f2 - f1) [27'], so
    f1 = (M + mu r F_x)/l, f2 = F_x + f1 and F_z = (2 mu/l) M + mu (1 + mu d/l) F_x [78].
    Valid while f1 >= 0 and f2 >= 0; f2 = 0 at l2 and l2' [23], [24].
    """
    X = xp(l, p.e)
    theta = p.cD / l  # [14]
    dth = p.th0 - theta
    Fx = -p.Kx * p.Lg * dth - p.Kx * p.eps0pp  # [76]
    M = p.Dd * dth + p.Kx * p.Lg * p.eps0pp  # [77]
    f1 = (M + p.mu * p.r * Fx) / l  # [27'] with [26']
    f2 = Fx + f1  # [26']
    Fz = p.mu * (f1 + f2)  # [25'] == [78]
    return _state(X, l, theta=theta, u=-Fx / p.Kx, x_tip=-p.cR, Fx=Fx, Fz=Fz, M=M,
                  f_near_lip=f1, f_far_tip=f2)


def mirrored(fn):
    """The far-side configuration of ``fn``: evaluate in the mirror frame, map back.

    Mirror symmetry (EQUATIONS.md, "Cases the paper does not derive"): theta, u, x_tip, F_x and M
    change sign, F_z does not; near and far contact forces swap.
    """

    def far(l, p: Frame):
        s = fn(l, p.mirrored())
        out = {k: -s[k] for k in ("theta", "u", "x_tip", "Fx", "M")}
        out["Fz"] = s["Fz"]
        out["f_chamfer"] = s["f_chamfer"]
        out["f_near_lip"], out["f_far_lip"] = s["f_far_lip"], s["f_near_lip"]
        out["f_near_tip"], out["f_far_tip"] = s["f_far_tip"], s["f_near_tip"]
        return out

    far.__name__ = fn.__name__ + "_far"
    far.__doc__ = f"Mirror image of :func:`{fn.__name__}` (far wall)."
    return far


# Configuration codes: base type + 10 for the mirrored (far) family.
FREE, CHAMFER, LIP, TIP, LINE, TWO, BLOCKED = 0, 1, 2, 3, 4, 5, 9
LIP_FAR, TIP_FAR, LINE_FAR, TWO_REV = 12, 13, 14, 15

NAMES = {
    FREE: "free",
    CHAMFER: "chamfer",
    LIP: "one_point_lip",
    TIP: "one_point_tip",
    LINE: "line",
    TWO: "two_point",
    LIP_FAR: "one_point_lip_far",
    TIP_FAR: "one_point_tip_far",
    LINE_FAR: "line_far",
    TWO_REV: "two_point_reverse",
    BLOCKED: "blocked",
}
CODES = {v: k for k, v in NAMES.items()}

CONTACTS = {
    FREE: "none",
    CHAMFER: "near chamfer",
    LIP: "near lip",
    TIP: "near tip",
    LINE: "near lip + near tip (flush)",
    TWO: "near lip + far tip",
    LIP_FAR: "far lip",
    TIP_FAR: "far tip",
    LINE_FAR: "far lip + far tip (flush)",
    TWO_REV: "far lip + near tip",
    BLOCKED: "blocked",
}

FUNCTIONS = {
    FREE: free,
    CHAMFER: chamfer,
    LIP: one_point_lip,
    TIP: one_point_tip,
    LINE: line,
    TWO: two_point,
    LIP_FAR: mirrored(one_point_lip),
    TIP_FAR: mirrored(one_point_tip),
    LINE_FAR: mirrored(line),
    TWO_REV: mirrored(two_point),
}


def mirror_code(code: int) -> int:
    """Code of the mirror-image configuration (near <-> far)."""
    if code in (FREE, CHAMFER, BLOCKED):
        return code
    return code - 10 if code >= 10 else code + 10


def mirror_codes(codes):
    """:func:`mirror_code` of an int array; negative entries (no configuration) stay."""
    import numpy as np  # numeric path only (this module's formulas also take CasADi symbols)

    codes = np.asarray(codes)
    same = (codes < 0) | np.isin(codes, (FREE, CHAMFER, BLOCKED))
    return np.where(same, codes, np.where(codes >= 10, codes - 10, codes + 10))


def evaluate(code: int, l, p: Frame):
    """State of configuration ``code`` at depth ``l`` (numpy or CasADi)."""
    return FUNCTIONS[code](l, p)


def is_two_point(code) -> bool:
    return code in (TWO, TWO_REV)


# --- transition depths and stationary points (numpy or CasADi) -------------------------------

def _sqrt_clipped(X, disc, ref):
    """sqrt(max(disc, 0)), floored at 1e-12 ref so that its derivative stays finite (a clipped
    zero under the root would give inf * 0 = nan in the NLP Jacobian); the floor moves a root
    by about 1e-6 of its size, far below the model's accuracy."""
    return X.sqrt(X.fmax(disc, 1e-12 * ref))


def smaller_root(X, a, b, g):
    """Smaller root of a l^2 - b l + g = 0 (b, g > 0), in the stable form 2g / (b + sqrt(disc)).

    The discriminant is clipped at zero: with no real root the value is the vertex, a real
    depth of the segment, so a candidate built from it never overstates a peak.
    """
    sq = _sqrt_clipped(X, b * b - 4 * a * g, b * b)
    return 2 * g / (b + sq)


def larger_root(X, a, b, g):
    """Larger root of a l^2 - b l + g = 0, (b + sqrt(disc)) / (2a) (discriminant clipped)."""
    sq = _sqrt_clipped(X, b * b - 4 * a * g, b * b)
    return (b + sq) / (2 * a)


def two_point_quadratic(p: Frame):
    """a, b, g of a l^2 - b l + g = 0, whose roots are l2 and l2' [21]-[24]."""
    a = p.Kx * (p.eps0pp + p.Lg * p.th0)  # [22]
    b = (p.Lg - p.mu * p.r) * a + p.Kx * p.Lg * p.cD + p.Kt * p.th0  # [22]
    g = p.cD * (p.Kx * p.Lg**2 + p.Kt - p.Kx * p.Lg * p.mu * p.r)  # [22]
    return a, b, g


def onset_l2(p: Frame):
    """l2, onset of two-point contact from one-point lip contact [23]."""
    X = xp(p.Kx, p.e)
    return smaller_root(X, *two_point_quadratic(p))


def end_l2p(p: Frame):
    """l2', end of two-point contact, one-point lip contact resumes [24]."""
    X = xp(p.Kx, p.e)
    return larger_root(X, *two_point_quadratic(p))


def onset_line(p: Frame):
    """l_line: theta of [10] reaches 0 (EQUATIONS.md, lip-to-line transition)."""
    return p.Lg - p.mu * p.r + p.Kt * p.th0 / (p.Kx * (p.eps0p + p.Lg * p.th0))


def onset_reverse_two_point(p: Frame):
    """Tip corner riding the wall at theta1 < 0 meets the far lip: l |theta1| = cD [14], [12]."""
    return -p.cD / tip_tilt(p)


def lip_release(p: Frame):
    """Depth where the one-point lip force of [11] falls to zero: eps0' + l theta0 = 0."""
    return -p.eps0p / p.th0


def two_point_lip_release(p: Frame):
    """Depth where the two-point lip force f1 = (k0 + k1/l)/l falls to zero (-> far tip alone)."""
    k = two_point_coefficients(p)
    return -k["k1"] / k["k0"]


def first_lip_contact(p: Frame):
    """Tip entering free (|eps0| <= cR): the near lip meets the side at (cR - eps0)/theta0."""
    return (p.cR - p.e) / p.th0


# Each base configuration's possible exits: (next configuration in its own frame, depth).
TRANSITIONS = {
    FREE: ((LIP, first_lip_contact),),
    LIP: ((TWO, onset_l2), (LINE, onset_line), (FREE, lip_release)),
    TIP: ((TWO_REV, onset_reverse_two_point),),
    LINE: (),
    TWO: ((LIP, end_l2p), (TIP_FAR, two_point_lip_release)),
}


def boundary(code: int, nxt: int, p: Frame):
    """Depth of the transition ``code`` -> ``nxt`` (numpy or CasADi); mirrored codes handled."""
    if code == CHAMFER:
        return 0.0 * p.e
    if code == FREE and nxt == LIP_FAR:
        return first_lip_contact(p.mirrored())
    far = code >= 10
    base, q = (code - 10, p.mirrored()) if far else (code, p)
    want = mirror_code(nxt) if far else nxt
    for n, fn in TRANSITIONS[base]:
        if n == want:
            return fn(q)
    raise KeyError(f"no transition {NAMES[code]} -> {NAMES[nxt]}")


def stationary_depths(code: int, p: Frame) -> list:
    """Interior stationary depths of F_z and the normal forces of configuration ``code``.

    One-point lip [75]: F_z = mu K_x K_theta n(l)/den(l) with n = eps0' + l theta0 linear and den
    quadratic; d/dl = 0 gives, with y = L_g - l and P = eps0' + L_g theta0,
    -theta0 K_x y^2 + 2 K_x P y + (theta0 K_theta - K_x mu r P) = 0 (f1 = F_z/mu, same points).
    Two-point [78]: F_z, f1 and f2 are quadratics in t = 1/l; their vertices (the F_z vertex is
    l* of [82]).  Chamfer, tip, line: monotone or constant, ends only.  Roots with a negative
    discriminant fall back to the vertex (a real depth); callers clip to the segment.
    """
    base, q = (code - 10, p.mirrored()) if code >= 10 else (code, p)
    X = xp(q.Kx, q.e)
    if base == LIP:
        P = q.eps0p + q.Lg * q.th0
        A2, B2, C2 = -q.th0 * q.Kx, 2 * q.Kx * P, q.th0 * q.Kt - q.Kx * q.mu * q.r * P
        sq = _sqrt_clipped(X, B2 * B2 - 4 * A2 * C2, B2 * B2)
        # y = (-B2 -+ sq) / (2 A2), written without dividing by A2 (theta0 may be 0):
        # y1 = 2 C2 / (-B2 - sq) is the root that stays finite as A2 -> 0 (at theta0 = 0 it
        # gives y = mu r / 2)
        y1 = 2 * C2 / (-B2 - sq)
        return [q.Lg - y1]
    if base == TWO:
        k = two_point_coefficients(q)
        return [-4 * k["k1"] / (k["a1"] + 2 * k["k0"]),  # F_z vertex: l* [82]
                -2 * k["k1"] / k["k0"],  # f1 vertex
                -2 * k["k1"] / (k["a1"] + k["k0"])]  # f2 vertex
    return []
