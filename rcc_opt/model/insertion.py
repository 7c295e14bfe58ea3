"""The insertion of many cases at once: configuration sequence, peaks and success conditions.

Numeric (numpy), vectorised over cases.  For each case the sequence of contact configurations
is built event by event: every configuration of :mod:`configurations` is valid while its
contact forces are >= 0 and no other contact is penetrated, and each of those margins is an
analytic function of depth, so its exit depth is a closed-form root (listed per configuration
below).  The exits are Whitney's own transition depths where the paper has them (l2, l2' [23],
[24]) and the derived ones elsewhere (line onset, tip-corner to reverse two-point onset).

Peaks over depth are exact: on each segment the insertion force and each normal force are
either monotone (chamfer, line), constant (tip, line F_z), a ratio of a linear to a quadratic
polynomial in l (one-point lip, [75]) or a quadratic in 1/l (two-point, [78]); their maxima lie
at a segment end or at a closed-form stationary point (l* [82] for the two-point F_z).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass

import numpy as np

from . import configurations as cf
from .configurations import (BLOCKED, CHAMFER, FORCE_KEYS, FREE, LINE, LINE_FAR, LIP, LIP_FAR, TIP,
                             TIP_FAR, TWO, TWO_REV, Frame)

MAX_SEGMENTS = 12
_REL = 1e-9  # a root must lie this far (relative) beyond the entry depth to count as an exit


def make_frame(*, r, R, chamfer_width, chamfer_angle, mu, Kx, Kt, Lg, eps0, theta0):
    """Broadcast the parameters of N cases to (N,) arrays and mirror-normalise them.

    Returns (frame, sigma): sigma = sign(eps0), or sign(theta0) where eps0 = 0, else +1, so that
    e = sigma eps0 >= 0 in the frame (EQUATIONS.md: mirror symmetry may be used).
    """
    arrs = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                 (r, R, chamfer_width, chamfer_angle, mu, Kx, Kt, Lg, eps0, theta0)))
    r, R, w, alpha, mu, Kx, Kt, Lg, eps0, theta0 = (np.atleast_1d(a).ravel().copy() for a in arrs)
    sigma = np.where(eps0 != 0, np.sign(eps0), np.where(theta0 != 0, np.sign(theta0), 1.0))
    return Frame(r=r, R=R, w=w, alpha=alpha, mu=mu, Kx=Kx, Kt=Kt, Lg=Lg, e=sigma * eps0,
                 th0=sigma * theta0), sigma


FRAME_FIELDS = ("r", "R", "w", "alpha", "mu", "Kx", "Kt", "Lg", "e", "th0")


def _take(p: Frame, idx) -> Frame:
    return Frame(**{k: getattr(p, k)[idx] for k in FRAME_FIELDS})


def take_cases(obj, idx):
    """A dataclass of per-case arrays (a Frame, Segments, CaseResults: nested ones too) at the
    cases ``idx`` (an index array or a slice)."""
    return type(obj)(**{f.name: take_cases(v, idx) if is_dataclass(v) else v[idx]
                        for f in fields(obj) for v in (getattr(obj, f.name),)})


def codes_in(code) -> list[int]:
    """The distinct configuration codes of an integer array (-1: no segment), ascending: the
    values np.unique gives, from a bincount (the codes are small; np.unique's sort or hash was
    a tenth of a vectorised evaluation)."""
    c = np.asarray(code).ravel()
    if c.size == 0:
        return []
    if not np.issubdtype(c.dtype, np.integer) or c.min() < -1:
        return np.unique(c).tolist()
    return (np.flatnonzero(np.bincount(c.astype(np.int64) + 1)) - 1).tolist()


def quadratic_roots(a, b, c):
    """Real roots of a x^2 + b x + c = 0 (nan where none), stable for small a."""
    a, b, c = np.broadcast_arrays(*(np.asarray(v, float) for v in (a, b, c)))
    disc = b * b - 4 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    q = -0.5 * (b + np.where(b >= 0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        x1 = np.where(a != 0, q / a, np.where(b != 0, -c / b, np.nan))
        x2 = np.where(q != 0, c / q, np.nan)
    return x1, x2


def _entry_tol(a):
    """How far (mm) beyond the entry depth a a root must lie to count as an exit."""
    return _REL * np.maximum(np.abs(a), 1.0)


def _beyond(x, lim):
    """The root x where it is finite and strictly beyond the limit lim, else inf."""
    return np.where(np.isfinite(x) & (x > lim), x, np.inf)



# --- exits of each configuration, in its own (possibly mirrored) frame -----------------------
# The depths are the shared closed forms of :mod:`configurations` (the NLP uses the same ones);
# here each is kept only where it is a real root of its margin.

def lip_roots(p: Frame):
    """l2 <= l2': real roots of a l^2 - b l + g = 0, Whitney (1982) [21]-[24] (nan if none)."""
    a, b, g = cf.two_point_quadratic(p)
    x1, x2 = quadratic_roots(a, -b, g)
    return np.fmin(x1, x2), np.fmax(x1, x2)


def line_onset(p: Frame):
    """Depth where theta of [10] falls to zero (lip -> line contact), inf where it never does."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(p.eps0p + p.Lg * p.th0 > 0, cf.onset_line(p), np.inf)


def _exit_candidates(base: int, q: Frame):
    """(next configuration, depth) pairs of every margin of ``base`` that can reach zero."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if base == FREE:
            return [(LIP, np.where(q.th0 > 0, cf.first_lip_contact(q), np.nan)),
                    (LIP_FAR, np.where(q.th0 < 0, cf.first_lip_contact(q.mirrored()), np.nan))]
        if base == LIP:
            l2, l2p = lip_roots(q)
            return [(TWO, l2), (TWO, l2p), (LINE, line_onset(q)),
                    (FREE, np.where(q.th0 != 0, cf.lip_release(q), np.nan))]
        if base == TIP:
            return [(TWO_REV, np.where(cf.tip_tilt(q) < 0, cf.onset_reverse_two_point(q), np.nan))]
        if base == TWO:
            l2, l2p = lip_roots(q)  # f2 = 0 exactly where l theta_lip = cD
            return [(LIP, l2), (LIP, l2p), (TIP_FAR, cf.two_point_lip_release(q))]
    return []


def _exit(base: int, q: Frame, a, at, prev):
    """First exit beyond the entry depth a: (depth, next code); (inf, base) if none.

    at (bool per case): a root at the entry depth itself counts, except that of ``prev`` (the
    configuration just left, in this frame), whose boundary is always a root at the entry."""
    l_exit = np.full(np.shape(a), np.inf)
    nxt = np.full(np.shape(a), base)
    lim = a + _entry_tol(a)  # an exit lies beyond this
    a_at = a - 2 * _entry_tol(a)
    lim_at = a_at + _entry_tol(a_at)  # where a root at the entry counts: x = a lies beyond it
    cands = _exit_candidates(base, q)
    with np.errstate(invalid="ignore"):
        # two-point contact may begin at the entry only if it lasts: its other root (l2') lies
        # beyond the entry (a double root l2 = l2' is a touch, not a contact interval)
        two = [x for n, x in cands if n == TWO]
        two_lasts = np.fmax.reduce(two) > lim if two else True
    for n, x in cands:
        relax = at & (prev != n) & (two_lasts if n == TWO else True)
        x = _beyond(x, np.where(relax, lim_at, lim))
        better = x < l_exit
        l_exit, nxt = np.where(better, x, l_exit), np.where(better, n, nxt)
    return l_exit, nxt


def chamfer_crossable(p: Frame):
    """Chamfer crossed [51], in its exact form eps0' < w, with a chamfer that does not lock
    (B > 0, i.e. tan(alpha) > mu [5]) and a positive denominator of [7]-[8]."""
    den = p.Dd * p.B - p.Kx * p.Lg * p.r * p.A
    return (p.eps0p < p.w) & (p.B > 0) & (den > 0)


@dataclass(frozen=True)
class Segments:
    """Configuration sequence of N cases: code[i, k] on depths [start[i, k], end[i, k]]."""

    code: np.ndarray  # (N, K) int, -1 where unused
    start: np.ndarray  # (N, K) mm
    end: np.ndarray  # (N, K) mm (clipped to the hole depth)
    exit: np.ndarray  # (N, K) mm: where the configuration would end, beyond the hole depth too
    complete: np.ndarray  # (N,) bool: the sequence reached the hole depth within K segments

    def names(self, i: int) -> list[str]:
        return [cf.NAMES[int(c)] for c in self.code[i] if c >= 0]


def sequence(p: Frame, depth) -> Segments:
    """Event-driven configuration sequence of every case down to the hole depth."""
    N = p.e.shape[0]
    depth = np.broadcast_to(np.asarray(depth, float), (N,))
    code = np.full((N, MAX_SEGMENTS), -1, dtype=int)
    start = np.full((N, MAX_SEGMENTS), np.nan)
    end = np.full((N, MAX_SEGMENTS), np.nan)
    ext = np.full((N, MAX_SEGMENTS), np.nan)
    touches = p.e > p.cR
    crossable = chamfer_crossable(p)
    cur = np.where(touches, np.where(crossable, CHAMFER, BLOCKED), FREE)
    a = np.where(touches, -p.eps0p * p.tana, 0.0)  # first chamfer contact at z = 0 [2]
    active = np.ones(N, bool)
    prev = np.full(N, -1)  # configuration each case left at its current entry (-1: none)
    for k in range(MAX_SEGMENTS):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        code[idx, k] = cur[idx]
        start[idx, k] = a[idx]
        l_exit = np.full(idx.size, np.inf)
        nxt = np.full(idx.size, BLOCKED)
        c_now = cur[idx]
        for c in codes_in(c_now):
            sel = c_now == c
            sub = idx[sel]
            if c == BLOCKED:
                l_exit[sel] = a[sub]
                continue
            q = _take(p, sub)
            if c == CHAMFER:
                th1 = cf.tip_tilt(q)  # [12]: which contact takes over at the chamfer bottom
                l_exit[sel] = 0.0
                # theta1 = 0 exactly goes to the tip state, the limit of both sides (the line
                # state at l = 0 would divide its lip force by l = 0; the lip state would skip
                # its line-onset root at l = 0, the boundary just crossed)
                nxt[sel] = np.where(th1 > 0, LIP, TIP)
                continue
            base, far = (c - 10, True) if c >= 10 else (c, False)
            # a root at the entry depth itself counts at the hole top (free, k = 0) and on the
            # first contact after free flight: |eps0| = cR (to ~1e-11 mm) puts the near tip on
            # its wall, so the near lip touches at l = 0 (theta0 > 0), or two-point contact
            # begins where the far lip is reached (theta0 < 0).  Elsewhere an exit must lie
            # strictly beyond the entry (the boundary just crossed is a root there)
            at = (c == FREE and k == 0) | (prev[sub] == FREE)
            pv = cf.mirror_codes(prev[sub]) if far else prev[sub]
            le, nx = _exit(base, q.mirrored() if far else q, a[sub], at, pv)
            if far:
                nx = cf.mirror_codes(nx)
            l_exit[sel], nxt[sel] = le, nx
        finished = (l_exit >= depth[idx]) | (cur[idx] == BLOCKED)
        end[idx, k] = np.where(cur[idx] == BLOCKED, a[idx], np.minimum(l_exit, depth[idx]))
        ext[idx, k] = l_exit
        still = idx[~finished]
        a[still] = l_exit[~finished]
        prev[still] = cur[still]
        cur[still] = nxt[~finished]
        active[:] = False
        active[still] = True
    return Segments(code=code, start=start, end=end, exit=ext, complete=~active)


# --- evaluation of states --------------------------------------------------------------------

def evaluate_codes(code: np.ndarray, l: np.ndarray, p: Frame, rows: np.ndarray) -> dict:
    """State at depths ``l`` for configuration codes ``code`` of cases ``rows`` (same shapes)."""
    out = {k: np.zeros(l.shape) for k in ("theta", "u", "x_tip", "Fx", "Fz", "M", *FORCE_KEYS)}
    for c in codes_in(code):
        if c < 0 or c == BLOCKED:
            continue
        m = code == c
        q = _take(p, rows[m])
        with np.errstate(divide="ignore", invalid="ignore"):
            s = cf.evaluate(int(c), l[m], q)
        for key in out:
            out[key][m] = s[key]
    return out


def contact_force(state: dict) -> np.ndarray:
    """Largest normal contact force of a state (N)."""
    out = state[FORCE_KEYS[0]]
    for k in FORCE_KEYS[1:]:
        out = np.maximum(out, state[k])  # nan propagates, as in a max over the stacked forces
    return out


def _stationary(code: int, q: Frame):
    with np.errstate(divide="ignore", invalid="ignore"):
        return [np.broadcast_to(x, q.e.shape) for x in cf.stationary_depths(code, q)]


@dataclass(frozen=True)
class Peaks:
    insertion_force: np.ndarray
    insertion_depth: np.ndarray
    contact_force: np.ndarray
    contact_depth: np.ndarray
    end_tilt: np.ndarray  # largest |theta| at the ends of the configurations (cases.max_tilt)


def peaks(p: Frame, seg: Segments) -> Peaks:
    """Exact peak insertion force and peak normal contact force of every case over its
    insertion; and, from the same evaluations, the largest |theta| at the configurations' ends."""
    N = seg.code.shape[0]
    K = int(np.count_nonzero((seg.code >= 0).any(axis=0)))  # columns in use (a prefix)
    best_F = np.full(N, -np.inf)
    best_Fl = np.full(N, np.nan)
    best_f = np.full(N, -np.inf)
    best_fl = np.full(N, np.nan)
    tilt = np.zeros(N)
    for k in range(K):
        ck = seg.code[:, k]
        for c in codes_in(ck):
            if c < 0 or c == BLOCKED:
                continue
            rows = np.flatnonzero(ck == c)
            q = _take(p, rows)
            a, b = seg.start[rows, k], seg.end[rows, k]
            cands = [a, b] + [np.clip(np.where(np.isfinite(x), x, a), a, b)
                              for x in _stationary(int(c), q)]
            L = np.stack(cands, axis=1)  # (n, m)
            # every candidate depth of a case in one broadcast evaluation: the frame as (n, 1)
            # columns against the (n, m) depths (the same elementwise arithmetic as one call per
            # depth; gathering the frame again for every candidate was a fifth of this loop)
            q2 = Frame(**{f: getattr(q, f)[:, None] for f in FRAME_FIELDS})
            with np.errstate(divide="ignore", invalid="ignore"):
                st = cf.evaluate(int(c), L, q2)
            Fz, fc = st["Fz"], contact_force(st)
            tilt[rows] = np.fmax(tilt[rows], np.fmax(np.abs(st["theta"][:, 0]),
                                                     np.abs(st["theta"][:, 1])))  # at a, b
            # the first largest candidate of each case, nan ignored (np.nanargmax, without its
            # copies and checks: a tenth of an evaluation of 8 cases)
            iF, jf = (np.argmax(np.where(np.isnan(v), -np.inf, v), axis=1) for v in (Fz, fc))
            ar = np.arange(rows.size)
            vF, vf = Fz[ar, iF], fc[ar, jf]
            upd = vF > best_F[rows]
            best_F[rows[upd]], best_Fl[rows[upd]] = vF[upd], L[ar, iF][upd]
            upd = vf > best_f[rows]
            best_f[rows[upd]], best_fl[rows[upd]] = vf[upd], L[ar, jf][upd]
    return Peaks(insertion_force=np.where(np.isfinite(best_F), best_F, np.nan),
                 insertion_depth=best_Fl,
                 contact_force=np.where(np.isfinite(best_f), best_f, np.nan),
                 contact_depth=best_fl, end_tilt=tilt)


# --- paper formulas kept literally (tests compare them with the event-driven values) ---------

def lstar_eq82(p: Frame):
    """l*, the depth of the two-point peak insertion force, Whitney (1982) [82] as printed
    (EQUATIONS.md re-derivation), with D = K_x L_g^2 + K_theta, E = K_x L_g eps0'', F = -K_x L_g."""
    D, E, F = p.Dd, p.Kx * p.Lg * p.eps0pp, -p.Kx * p.Lg
    num = (4 * D + 2 * p.mu * p.d * F) * p.cD
    # E (2 - mu d / L_g) of [82] written as 2 E - K_x eps0'' mu d: the same, and defined at
    # L_g = 0 (compliance centre at the tip), an allowed design value
    den = 2 * D * p.th0 + 2 * E - p.Kx * p.eps0pp * p.mu * p.d + F * (p.th0 * p.mu * p.d - p.cD)
    return num / den


def lstar_eq83(p: Frame):
    """[83]: l* when L_g = mu r.

    The OCR'd [83] is garbled in its last term; substituting L_g = mu r into [82] (mu d/L_g = 2,
    so the E term drops and the K_x mu^2 r^2 terms cancel) gives exactly
    l* = 4 K_theta cD / (2 K_theta theta0 + K_x mu r cD), which is what is implemented.
    """
    return 4 * p.Kt * p.cD / (2 * p.Kt * p.th0 + p.Kx * p.mu * p.r * p.cD)


def l2_approx(p: Frame):
    """[25]: l2 ~ cD/theta0 when K_theta >> K_x L_g^2 and K_theta theta0 >> mu K_x eps0'' r."""
    return p.cD / p.th0


def l2p_approx(p: Frame):
    """[26]: l2' ~ K_theta theta0 / (K_x eps0'') - l2."""
    return p.Kt * p.th0 / (p.Kx * p.eps0pp) - l2_approx(p)


def lstar_approx(p: Frame):
    """[84]: l* ~ 2 cD / theta0 ~ 2 l2."""
    return 2 * p.cD / p.th0


def wedge_slope(p: Frame):
    """s of [54]: s = L_g / (L_g^2 + K_theta/K_x)."""
    return p.Lg / (p.Lg**2 + p.Kt / p.Kx)


def wobble_limit(c):
    """theta_m = sqrt(2c) [15]; nan where there is no clearance (c <= 0: a Monte Carlo draw of
    interference, which fails), without numpy's warning."""
    with np.errstate(invalid="ignore"):
        return np.sqrt(2 * np.asarray(c, float))


def wedging_angle(c, mu):
    """theta_w = c/mu [50]."""
    return np.asarray(c, float) / np.asarray(mu, float)


def jamming_angle(Lg, r, mu, lam=1.0):
    """Largest insertion-force direction error phi that still slides, [60], [66], [69].

    The line M/(r F_z) = -(L_g/r) F_x/F_z [59] leaves the parallelogram |M/(r F_z) + mu (1 +
    lambda) F_x/F_z| <= lambda, |F_x/F_z| <= 1/mu at |F_x/F_z| = lambda / |L_g/r - mu (1 + lambda)|
    ([60], its +-) or on the vertical sides at 1/mu [61], whichever is nearer:
    tan(phi) = min(1/mu, lambda / |L_g/r - mu (1 + lambda)|) [66].  The paper writes the branch
    L_g/r > mu (1 + lambda); below L_g/r = mu the other branch of [60] binds (tan(phi) =
    1/(2 mu - L_g/r) at lambda = 1), which an earlier version missed (it gave 1/mu there:
    78.7 deg against 68.2 deg at L_g = 0, mu = 0.2).  lambda = 1 (two-point contact at the
    wedging depth l = mu d) is the worst case [69].  Section 5 derives this for a support of
    lateral stiffness alone (K_theta = 0, [57]-[58]); rcc_opt applies it to every support, as
    the paper's RCC discussion does.
    """
    beta = np.asarray(Lg, float) / np.asarray(r, float)  # [67]
    mu = np.asarray(mu, float)
    den = np.abs(beta - mu * (1 + lam))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(den * 1.0 > lam * mu, lam / den, 1 / mu)
    return np.arctan(t)
