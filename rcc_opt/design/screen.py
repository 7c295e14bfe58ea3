"""Many supports at once on a scenario set: support grids, the vectorised robust value (worst
objective and worst normalised margin of each support) and the screen with its prefilter,
used by the multi-start (rcc_opt.design.starts), the restoration (rcc_opt.design.solve) and
the brute-force baseline (rcc_opt.design.brute)."""
from __future__ import annotations

import itertools

import numpy as np

from .problem import UNIT_OF, VARIABLES, RobustProblem, Scenarios
from .worst import _margin_scale

SCREEN_GRID = 7  # per axis: the coarse support grid screened for starts
# support grid per axis of the restoration screen (rcc_opt.design.solve) and of the fine grid
# starts (rcc_opt.design.starts): finer than SCREEN_GRID, for a thin feasible region
# (tests/test_design.py's THIN_SPEC, which needed the restoration until the NLP's no-wedging
# row was exact, has no feasible support on a 7^3 grid, 2 on 15^3)
RESTORE_GRID = 15


def support_grid(problem: RobustProblem, n: int, lg: tuple | None = None) -> dict:
    """An n^3 grid over the support bounds: log-spaced stiffnesses, linear L_g over
    RobustProblem.lg_range
    (a random spec with a force-direction bound of 15.2 mm on a 0-100 mm range had 2 of 9 L_g
    values below it, and every start ended at L_g = 0, 2.9 % above the optimum at 15.2 mm)."""
    axes = []
    for v in VARIABLES:
        lo, hi = (lg or problem.lg_range()) if v == "Lg" else problem.bounds[v]
        if lo == hi:
            axes.append(np.array([lo]))
        elif v == "Lg":
            axes.append(np.linspace(lo, hi, n))
        else:
            axes.append(np.geomspace(lo, hi, n))
    pts = np.array(list(itertools.product(*axes)))
    return {v: pts[:, k] for k, v in enumerate(VARIABLES)}


def robust_value(problem: RobustProblem, supports: dict, sc: Scenarios) -> tuple[np.ndarray, np.ndarray]:
    """Worst objective and worst normalised constraint margin of many supports over ``sc``."""
    return _robust_eval(problem, supports, sc)[:2]


def _robust_eval(problem: RobustProblem, supports: dict, sc: Scenarios):
    """:func:`robust_value` and the CaseResults of every (support, scenario), support-major."""
    n = len(supports["Kx"])
    m = len(sc)
    rep = {k: np.repeat(v, m) for k, v in supports.items()}
    tiled = Scenarios(*(np.tile(getattr(sc, f), n) for f in ("eps0", "theta0", "mu", "r", "R")))
    res = problem.evaluate(rep, tiled)
    worst, mm = _reduce(problem, res, rep, n, m)
    return worst, mm, res


def _reduce(problem: RobustProblem, res, rep: dict, n: int, m: int):
    """:func:`robust_value` of the CaseResults ``res`` of n supports (``rep``, repeated per
    case) on m scenarios each, support-major."""
    obj = problem.objective_values(res).reshape(n, m)
    worst = np.where(np.isfinite(obj), obj, np.inf).max(axis=1)
    marg = problem.margins(res, rep)
    scale = _margin_scale(problem)
    mm = np.min(np.stack([v.reshape(n, m).min(axis=1) / scale[UNIT_OF[k]]
                          for k, v in marg.items()]), axis=0)
    return worst, mm


def _robust_reduce(problem: RobustProblem, res, supports: list, blocks: list, m: int):
    """:func:`robust_value` of ``supports``, evaluated in row blocks ``blocks`` (m rows each)
    of a support-major evaluation ``res`` (:func:`_robust_eval`)."""
    if not blocks:
        return np.zeros(0), np.zeros(0)
    idx = np.concatenate([np.arange(i * m, (i + 1) * m) for i in blocks])
    rep = {v: np.repeat([float(x[v]) for x in supports], m) for v in VARIABLES}
    return _reduce(problem, res.take(idx), rep, len(blocks), m)


def midpoint(problem: RobustProblem) -> dict:
    out = {}
    for v in VARIABLES:
        lo, hi = problem.bounds[v]
        out[v] = np.sqrt(lo * hi) if v != "Lg" and lo > 0 else 0.5 * (lo + hi)
    return out


def _same_support(problem, a: dict, b: dict, tol: float = 1e-7) -> bool:
    """Equal in the NLP's scaling (log K, L_g / L_ref) to within tol."""
    Lref = max(problem.bounds["Lg"][1], 1.0)
    return (abs(a["Lg"] - b["Lg"]) <= tol * Lref
            and all(abs(np.log(a[v]) - np.log(b[v])) <= tol for v in ("Kx", "Kt")))


# a screen on more corner scenarios than this first evaluates the grid on those at the largest
# friction and the smallest clearance, and the rest only where those are met (see _screen)
SCREEN_SPLIT = 8


def _screen(problem: RobustProblem, sup: dict, extra: list, sc: Scenarios):
    """:func:`robust_value` of the support grid ``sup`` on ``sc``, as the start screen needs
    it, and the CaseResults of the supports ``extra`` and of the feasible grid supports.

    Returns (worst, margin, results, row): worst and margin per grid support (for a support
    ruled out by the first pass below, its margin there: negative, and no lower than the true
    one; its worst is inf), results of a vectorised evaluation on ``sc`` and row: ("start", j)
    -> the row block of extra[j], grid index -> that of a grid support (feasible ones, at
    least).

    With more than SCREEN_SPLIT scenarios the grid is first evaluated on the scenarios at the
    largest friction and smallest clearance only (where the constraints mostly bind, though not
    always: tests/test_design_fuzzed.py has a spec that wedges at the least friction only).  A
    support that violates a constraint there is infeasible on ``sc`` too (a margin over more
    scenarios is a minimum over more), so only the others are evaluated on all of ``sc``.
    The screen's order, infeasible supports last at an infinite worst value, is then the same
    as from one evaluation of everything, and so are the starts picked from it (the values of
    a support do not depend on the supports evaluated with it).  Only when no
    support is feasible does the order use the infeasible supports' margins, and then the
    grid is evaluated on all of ``sc``.  On design_uncertain (32 scenarios) 72 of 343 grid
    supports are feasible on the first 8 scenarios and on all 32: the 10976 cases of the grid
    become 2744 + 2304 (and 32 per named start)."""
    n = len(sup["Kx"])
    xs = {v: np.array([float(x[v]) for x in extra]) for v in VARIABLES}

    def on_all(idx):
        """Grid supports ``idx`` and the extra supports on all of ``sc``: (worst, margin) of the
        grid ones, the results, and their rows."""
        both = {v: np.append(sup[v][idx], xs[v]) for v in VARIABLES}
        w, m, res = _robust_eval(problem, both, sc)
        row = {int(i): j for j, i in enumerate(idx)}
        row.update({("start", j): len(idx) + j for j in range(len(extra))})
        return w[:len(idx)], m[:len(idx)], res, row

    first = _first_scenarios(problem, sc)
    if first is not None:
        _, m1, _ = _robust_eval(problem, sup, sc.take(first))
        keep = np.flatnonzero(m1 >= 0)
        w2, m2, res, row = on_all(keep)
        if (m2 >= 0).any():
            worst, marg = np.full(n, np.inf), m1.copy()
            worst[keep], marg[keep] = w2, m2
            return worst, marg, res, row
    return on_all(np.arange(n))


def _first_scenarios(problem: RobustProblem, sc: Scenarios):
    """Indices into ``sc`` of the scenarios the screen's first pass evaluates (at the largest
    friction and the smallest clearance, see :func:`_screen`), or None where ``sc`` has at most
    SCREEN_SPLIT scenarios or those are all of ``sc`` or none of it."""
    if len(sc) <= SCREEN_SPLIT:
        return None
    tight = min(problem.radii, key=lambda rR: rR[1] - rR[0])
    first = np.flatnonzero((sc.mu == max(problem.mu)) & (sc.r == tight[0]) & (sc.R == tight[1]))
    return first if 0 < len(first) < len(sc) else None


def _bounded_screen(problem: RobustProblem, pts: dict, sc: Scenarios, bound: float):
    """:func:`_screen` of the supports ``pts`` on ``sc`` for a caller that needs the worst value
    only below ``bound``: a support that meets the constraints on the first pass's scenarios
    with a worst value there of ``bound`` or more is not evaluated on the others.  Its worst on
    ``sc`` is then ``bound`` or more too (a maximum over more scenarios), but its feasibility
    is unknown.

    Returns (worst, margin, results, row, open): as :func:`_screen`'s, except that for a
    support marked in ``open`` worst is inf and margin its first pass's (>= 0); ``row`` maps
    the supports evaluated on all of ``sc`` to their blocks of ``results`` (None if there are
    none).  Without a first pass (:func:`_first_scenarios`) every support is evaluated."""
    n = len(pts["Kx"])
    first = _first_scenarios(problem, sc)
    if first is None:
        w, m, res = _robust_eval(problem, pts, sc)
        return w, m, res, {i: i for i in range(n)}, np.zeros(n, bool)
    w1, m1, _ = _robust_eval(problem, pts, sc.take(first))
    low = np.flatnonzero((m1 >= 0) & (w1 < bound))
    worst, marg = np.full(n, np.inf), m1.copy()
    res, row = None, {}
    if len(low):
        worst[low], marg[low], res = _robust_eval(problem, {v: pts[v][low] for v in VARIABLES}, sc)
        row = {int(i): j for j, i in enumerate(low)}
    return worst, marg, res, row, (m1 >= 0) & (w1 >= bound)
