"""Evaluate a support on many insertion cases: summaries and depth histories.

This is the model layer's public face: plain numbers in (N, mm, rad), arrays of results out.
It never sees a spec; :mod:`rcc_opt.evaluate` maps a spec onto it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import configurations as cf
from . import insertion as ins
from .configurations import FORCE_KEYS, TWO, TWO_REV, Frame


@dataclass(frozen=True)
class CaseResults:
    """Results for N cases (every array has shape (N,); units N, mm, rad).

    sigma: mirror sign of each case (the frame has e = sigma eps0 >= 0).
    l2, l2p, theta2: onset and end depth of the first two-point contact and its tilt
      theta2 = +-cD/l2 (real frame), nan where none [21]-[24], [14].
    lstar: depth of the two-point peak insertion force [82], clamped to [l2, min(l2', depth)].
    peak_insertion_force, peak_insertion_depth, peak_contact_force, peak_contact_depth: exact
      maxima over the whole insertion, chamfer included (normal forces).
    chamfer_crossed: [51] (eps0' < w, chamfer not locked).
    wedging: the paper's criterion, two-point contact beginning shallower than mu d [49]-[52].
    wedging_exact: the friction-cone test theta2 + atan(l2/D) < atan(mu) (see :func:`cone_wedge`).
    jamming: the insertion force needed somewhere exceeds the machine's force [55], [56]
      (False where no machine force is given).
    wobble_ok: |theta2| < theta_m = sqrt(2c) [15] (small-angle two-point geometry exists).
    jamming_angle: largest insertion-force direction error that still slides [69].
    max_tilt: largest |theta| at the ends of the configurations (first contact, the chamfer
      bottom, every transition, the hole depth), rad: see the tilt note above _first_two_point.
    model_valid: the one-point denominator of [10]-[11] stays positive (K_theta > K_x (mu r)^2/4),
      the sequence closed within the segment budget, and max_tilt < theta_m = sqrt(2c) [15]
      (a departure from the paper, see the tilt note).
    """

    frame: Frame
    sigma: np.ndarray
    depth: np.ndarray
    max_insertion_force: np.ndarray
    segments: ins.Segments
    l2: np.ndarray
    l2p: np.ndarray
    theta2: np.ndarray
    lstar: np.ndarray
    peak_insertion_force: np.ndarray
    peak_insertion_depth: np.ndarray
    peak_contact_force: np.ndarray
    peak_contact_depth: np.ndarray
    chamfer_crossed: np.ndarray
    wedging: np.ndarray
    wedging_exact: np.ndarray
    jamming: np.ndarray
    wobble_ok: np.ndarray
    jamming_angle: np.ndarray
    max_tilt: np.ndarray
    model_valid: np.ndarray

    def __len__(self):
        return self.sigma.shape[0]

    def take(self, idx) -> "CaseResults":
        """The results of cases ``idx`` (an index array or a slice): each case's results do
        not depend on the other cases evaluated with it (tests/test_design.py,
        test_the_screen_gives_each_start_its_own_evaluation)."""
        return ins.take_cases(self, idx)

    @property
    def eps0(self):
        return self.sigma * self.frame.e

    @property
    def theta0(self):
        return self.sigma * self.frame.th0

    def configurations(self, i: int) -> list[str]:
        return self.segments.names(i)

    def success(self):
        """Chamfer crossed, no wedging (paper criterion) and no jamming."""
        return self.chamfer_crossed & ~self.wedging & ~self.jamming & self.model_valid


def cone_wedge(l2, theta2, D, mu):
    """Exact friction-cone wedging test at two-point onset (a departure from [49], derived here).

    The contacts are the lip (R, 0) and the far tip corner (-R, -l2); the line joining them is
    inclined atan(l2/D) below the horizontal.  The far-wall normal is horizontal, the lip normal
    is perpendicular to the tilted peg side, i.e. raised by theta2.  The two forces can point
    along that line at each other (a wedge) when it lies inside both friction cones:
    atan(l2/D) + |theta2| <= atan(mu).  With theta2 -> 0 this is l2 < mu D, the paper's
    l_w = mu d [49].  (EQUATIONS.md prints the inequality the other way round; the geometry of
    Fig. 12, the far contact on its cone's edge and the lip inside, gives this one.)
    """
    return np.arctan(l2 / D) + np.abs(theta2) < np.arctan(mu)


# The tilt test of model_valid: max_tilt, the largest |theta| (rad) of each case at the ends of
# its configurations, below theta_m.  It comes from the peaks' own evaluations (Peaks.end_tilt).
# Not in the paper: its closed forms are small-angle, and a support soft in rotation for its
# lateral stiffness (the chamfer denominator of [7], [8], [74] near zero) can give tilts far
# outside that range while every success test passes: K_x = 7 N/mm, K_theta = 50 N mm/rad,
# L_g = 1 mm gave -16.6 rad at the chamfer bottom and 'success', while the exact-geometry
# solver wedges at 0.67 rad.  A peg tilted by theta >= theta_m = sqrt(2c) [15] cannot lie in
# the hole with both sides crossing the hole top (exact geometry: l sin(theta) + d =
# D cos(theta) has no solution beyond acos(d/D) = theta_m (1 + O(c))); at shallow depth, with
# the far bottom corner still above the top, a one-point state can (l < about d tan(theta)).
# So ``model_valid`` requiring max_tilt < theta_m is a conservative proxy for the closed
# forms' range, not a proof: of 25 random cases failing on tilt alone at 1-1.5 theta_m, the
# exact solver inserted within 5 % in 8 (review of ee22dcb); it catches disagreements of up
# to 130x.  theta is linear in the chamfer travel and monotone in two-point contact (cD/l
# [14]), constant in tip contact and zero in line contact; inside a one-point lip state it
# can peak between the ends ([10], a ratio of a linear to a quadratic in l), above theta_m
# only where l < R sqrt(2c) (beyond, l |theta| <= cD keeps it below).  Such an interior peak
# above theta_m with both ends below occurred in about 30 of 800,000 random cases, all with
# |theta0| > theta_m / 2, and the exact solver agreed with 30 of 32 of them within 2 % (the
# review): the ends are what is tested.


def _first_two_point(seg: ins.Segments):
    N, K = seg.code.shape
    is2 = (seg.code == TWO) | (seg.code == TWO_REV)
    has = is2.any(axis=1)
    k = np.argmax(is2, axis=1)
    ar = np.arange(N)
    return has, k, seg.code[ar, k]


def evaluate_cases(*, r, R, chamfer_width, chamfer_angle, depth, mu, Kx, Kt, Lg, eps0, theta0,
                   max_insertion_force=None) -> CaseResults:
    """Evaluate N insertion cases (all arguments broadcast; N, mm, rad)."""
    Fmax = np.nan if max_insertion_force is None else max_insertion_force
    r, R, chamfer_width, chamfer_angle, depth, mu, Kx, Kt, Lg, eps0, theta0, Fmax = (
        np.atleast_1d(a).ravel() for a in np.broadcast_arrays(*(np.asarray(v, float) for v in (
            r, R, chamfer_width, chamfer_angle, depth, mu, Kx, Kt, Lg, eps0, theta0, Fmax))))
    p, sigma = ins.make_frame(r=r, R=R, chamfer_width=chamfer_width, chamfer_angle=chamfer_angle,
                              mu=mu, Kx=Kx, Kt=Kt, Lg=Lg, eps0=eps0, theta0=theta0)
    depth, Fmax = depth.copy(), Fmax.copy()
    N = sigma.shape[0]
    seg = ins.sequence(p, depth)
    pk = ins.peaks(p, seg)
    has2, k2, c2 = _first_two_point(seg)
    ar = np.arange(N)
    l2 = np.where(has2, seg.start[ar, k2], np.nan)
    l2p = np.where(has2, seg.exit[ar, k2], np.nan)
    sense = np.where(c2 == TWO, 1.0, -1.0)
    theta2 = np.where(has2, sigma * sense * p.cD / l2, np.nan)  # [14]
    # l* [82] of the sense that occurs, clamped to the two-point interval and the hole depth
    with np.errstate(divide="ignore", invalid="ignore"):
        ls = np.where(c2 == TWO, ins.lstar_eq82(p), ins.lstar_eq82(p.mirrored()))
        ls = np.where(ls > 0, ls, np.inf)
    lstar = np.where(has2, np.clip(ls, l2, np.minimum(l2p, depth)), np.nan)
    # wedging: any two-point contact that begins shallower than l_w = mu d [49]
    is2 = (seg.code == TWO) | (seg.code == TWO_REV)
    starts = np.where(is2, seg.start, np.inf)
    wedging = (starts < (p.mu * p.d)[:, None]).any(axis=1)
    th2_all = np.where(is2, p.cD[:, None] / np.where(is2, seg.start, 1.0), 0.0)
    wedging_exact = (is2 & cone_wedge(np.where(is2, seg.start, 1.0), th2_all,
                                      (2 * p.R)[:, None], p.mu[:, None])).any(axis=1)
    crossed = ins.chamfer_crossable(p) | (p.e <= p.cR)
    jamming = np.where(np.isfinite(Fmax), pk.insertion_force > Fmax, False)
    theta_m = ins.wobble_limit(p.c)  # [15]
    wobble_ok = ~has2 | (np.abs(theta2) < theta_m)
    tilt = pk.end_tilt  # the tilt note above
    valid = (p.Kt > p.Kx * (p.mu * p.r) ** 2 / 4) & seg.complete & (tilt < theta_m)
    return CaseResults(
        frame=p, sigma=sigma, depth=depth, max_insertion_force=Fmax, segments=seg, l2=l2, l2p=l2p,
        theta2=theta2, lstar=lstar,
        peak_insertion_force=np.where(crossed, pk.insertion_force, np.nan),
        peak_insertion_depth=np.where(crossed, pk.insertion_depth, np.nan),
        peak_contact_force=np.where(crossed, pk.contact_force, np.nan),
        peak_contact_depth=np.where(crossed, pk.contact_depth, np.nan),
        chamfer_crossed=crossed, wedging=wedging & crossed, wedging_exact=wedging_exact & crossed,
        jamming=jamming & crossed, wobble_ok=wobble_ok,
        jamming_angle=ins.jamming_angle(p.Lg, p.r, p.mu), max_tilt=tilt, model_valid=valid)


def default_depths(res: CaseResults, i: int, n: int = 401) -> np.ndarray:
    """A depth grid for case i: the chamfer phase, then 0..depth, with every transition."""
    seg = res.segments
    k = seg.code[i] >= 0
    lo = float(np.nanmin(seg.start[i][k])) if k.any() else 0.0
    lo = min(lo, 0.0)
    hi = float(res.depth[i])
    chamfer = np.linspace(lo, 0.0, 41) if lo < 0 else np.array([])
    body = np.linspace(0.0, hi, n)
    marks = np.concatenate([seg.start[i][k], seg.end[i][k]])
    return np.unique(np.concatenate([chamfer, body, marks[np.isfinite(marks)]]))


def history(res: CaseResults, i: int, depths=None):
    """Depth history of case i as a pandas DataFrame (real frame; N, mm, rad).

    Columns: depth, configuration, active_contacts, theta, U, F_z, F_x, M, the normal forces
    f_chamfer, f_near_lip, f_near_tip, f_far_lip, f_far_tip ("near" = the wall on the side of
    the initial error), contact_force (largest normal force) and jamming_margin (machine force
    minus the insertion force needed, N; nan without a machine force).  At a transition depth
    the history has two rows, the configuration that ends and the one that begins (so the jump
    at the chamfer bottom shows).
    """
    import pandas as pd

    seg = res.segments
    grid = np.asarray(default_depths(res, i) if depths is None else depths, float)
    ls, cs = [], []
    used = np.flatnonzero(seg.code[i] >= 0)
    lo, hi = seg.start[i, used[0]], min(seg.end[i, used[-1]], res.depth[i])
    before = grid[grid < lo]
    ls.append(before), cs.append(np.full(before.shape, cf.FREE))
    for k in used:
        a, b = seg.start[i, k], seg.end[i, k]
        inside = grid[(grid >= a) & (grid <= b)]
        ls.append(inside), cs.append(np.full(inside.shape, seg.code[i, k]))
    after = grid[grid > hi]
    ls.append(after), cs.append(np.full(after.shape, cf.FREE if seg.code[i, used[-1]] != cf.BLOCKED
                                        else cf.BLOCKED))
    l, named = np.concatenate(ls), np.concatenate(cs).astype(int)
    code = np.where(named == cf.BLOCKED, cf.FREE, named)  # a blocked peg stands on the top face
    rows = np.full(l.shape, i)
    st = ins.evaluate_codes(code, l, res.frame, rows)
    s = res.sigma[i]
    p = res.frame
    U0 = p.e[i] + p.Lg[i] * p.th0[i]  # [1]
    df = pd.DataFrame({
        "depth": l,
        "configuration": [cf.NAMES[int(c)] for c in named],
        "active_contacts": [cf.CONTACTS[int(c)] for c in named],
        "theta": s * st["theta"],
        "U": s * (U0 - st["u"]),
        "F_z": st["Fz"],
        "F_x": s * st["Fx"],
        "M": s * st["M"],
        **{k: st[k] for k in FORCE_KEYS},
    })
    df["contact_force"] = df[list(FORCE_KEYS)].max(axis=1)
    df["jamming_margin"] = res.max_insertion_force[i] - df["F_z"]
    # a zero force times the mirror sign -1 is -0.0, printed "-0.0" in the history CSV
    floats = df.select_dtypes("float").columns
    df[floats] = df[floats] + 0.0
    return df


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else x


def case_record(res: CaseResults, i: int) -> dict:
    """The JSON record of case i (field names are the `evaluate --json` contract)."""
    return {
        "eps0_mm": _num(res.eps0[i]),
        "theta0_rad": _num(res.theta0[i]),
        "mu": _num(res.frame.mu[i]),
        "clearance_ratio": _num(res.frame.c[i]),  # [4]
        "configurations": res.configurations(i),
        "l2_mm": _num(res.l2[i]),
        "l2p_mm": _num(res.l2p[i]),
        "theta2_rad": _num(res.theta2[i]),
        "lstar_mm": _num(res.lstar[i]),
        "peak_insertion_force_N": _num(res.peak_insertion_force[i]),
        "peak_insertion_depth_mm": _num(res.peak_insertion_depth[i]),
        "peak_contact_force_N": _num(res.peak_contact_force[i]),
        "peak_contact_depth_mm": _num(res.peak_contact_depth[i]),
        "wedging": bool(res.wedging[i]),
        "wedging_exact": bool(res.wedging_exact[i]),
        "jamming": bool(res.jamming[i]),
        "chamfer_crossed": bool(res.chamfer_crossed[i]),
        "wobble_ok": bool(res.wobble_ok[i]),
        "jamming_angle_rad": _num(res.jamming_angle[i]),
        "max_tilt_rad": _num(res.max_tilt[i]),
        "model_valid": bool(res.model_valid[i]),
    }


def grid_states(res: CaseResults, depths) -> dict:
    """States of every case at every depth: dict of (N, D) arrays (normalised frame).

    Vectorised numpy over the whole (case x depth) grid; keys as in :mod:`configurations` plus
    ``code`` (the configuration code at each point).
    """
    seg = res.segments
    N = len(res)
    l = np.broadcast_to(np.asarray(depths, float), (N, np.size(depths)))
    rows = np.broadcast_to(np.arange(N)[:, None], l.shape)
    start = np.where(seg.code >= 0, seg.start, np.inf)
    idx = np.clip((start[:, None, :] <= l[..., None]).sum(-1) - 1, 0, None)
    code = seg.code[rows, idx]
    code = np.where((l >= seg.start[:, :1]) & (l <= res.depth[:, None]) & (code >= 0), code,
                    cf.FREE)
    st = ins.evaluate_codes(code, np.ascontiguousarray(l), res.frame, np.ascontiguousarray(rows))
    st["code"] = code
    return st
