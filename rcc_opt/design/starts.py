"""The multi-start list of a design (:func:`design_starts`): the warm start, the GP seed, the
bound midpoint, the best points of the screened support grid, zoomed grid points, and the edge,
dip and boundary starts sampled between grid points (rcc_opt.design.solve runs them)."""
from __future__ import annotations

import numpy as np

from .problem import VARIABLES, RobustProblem, Scenarios
from .screen import (RESTORE_GRID, SCREEN_GRID, _bounded_screen, _robust_eval, _robust_reduce,
                     _same_support, _screen, midpoint, support_grid)

def design_starts(problem: RobustProblem, seed_support: dict | None = None,
                  warm_start: dict | None = None,
                  evaluated: dict | None = None) -> list[tuple[str, dict]]:
    """The multi-start list, in order: warm start, GP seed, bound midpoint, and the best points
    of distinct L_g regions of a coarse support grid screened on the corner scenarios (the
    robust objective is not convex in (K_x, K_theta, L_g); the best certified design wins),
    and, where that grid's feasible supports cover at most half the L_g range, the best points
    of a second grid over their L_g band (:func:`_zoomed_starts`), and, where a grid step from a
    picked grid point, from one of the EDGE_ROWS best feasible grid points or from the best
    feasible grid point of an L_g or a K_theta level, to an infeasible neighbour (and, for the
    picked, any neighbour; for the others, any L_g neighbour) holds a support better than
    every start before it, that support, else possibly a dip below its step's grid point
    ("dip point") and a sample on the feasible region's boundary near the best start's value
    ("boundary point", :func:`_edge_starts`).  A warm start is moved onto the support bounds
    first.

    evaluated: if given, filled with start name -> CaseResults of that start on the corner
    scenarios.  The named starts are evaluated in the screen's vectorised call, and each run's
    first evaluation is its start's (RobustProblem.prime): one call instead of one per start,
    whose fixed cost (about 5 ms for 8 scenarios) is most of an evaluation this small."""
    starts = []
    if warm_start is not None:
        # onto the bounds: a study's neighbour may lie outside this point's bounds (a sweep of
        # a bound, or of a fixed K_x), and a run that stops at its start kept it there: a fuzz
        # spec with K_x fixed at 27.5 N/mm, warm-started at 21.5 N/mm, ended 'failed' at the
        # out-of-bounds start, which beat every in-bounds design on the certification
        starts.append(("warm start", problem.clip(warm_start)))
    if seed_support:
        starts.append(("seed", dict(seed_support)))
    starts.append(("bound midpoint", {v: float(x) for v, x in midpoint(problem).items()}))
    sup = support_grid(problem, SCREEN_GRID)
    corners = problem.corner_scenarios()
    worst, marg, res, row = _screen(problem, sup, [x for _, x in starts], corners)
    feas = marg >= 0
    order = np.argsort(np.where(feas, worst, np.inf)) if feas.any() else np.argsort(-marg)
    picked = _distinct_lg_rows(problem, sup, order, 2)
    grid = [(f"grid point {k + 1}", x) for k, (_, x) in enumerate(picked)]
    zoom = _zoomed_starts(problem, sup, feas, corners, [x for _, x in starts + grid])
    grid += [(f"zoomed grid point {k + 1}", x) for k, x in enumerate(zoom)]
    if not feas.any():
        grid += [(f"fine grid point {k + 1}", x) for k, x in
                 enumerate(_fine_starts(problem, corners, [x for _, x in starts + grid]))]
    if feas.any():
        # the best value on the corners of a feasible start so far: the named ones, the grid's
        nw, nm = _robust_reduce(problem, res, [x for _, x in starts],
                                [row[("start", j)] for j in range(len(starts))], len(corners))
        bar = min([float(np.min(worst[feas]))] + [float(w) for w, m in zip(nw, nm) if m >= 0])
        best = [int(i) for i in order[:EDGE_ROWS] if feas[i]]
        # and the best feasible support of every L_g level: where many supports tie (K_x fixed,
        # a flat L_g = 0 column), the EDGE_ROWS best can all lie at one level (rich seed 89,
        # case 27: 1.35 % above brute force, the basin beside a feasible K_theta = 1e6,
        # L_g = 50 mm and its infeasible neighbour; 279 of 280 fuzz designs unchanged)
        levels = _level_best(sup, order, feas, "Lg")
        # and the L_g steps, both ways, of the best feasible support of every K_theta level: a
        # valley along a kink in L_g can fall toward a K_theta bound away from the best grid
        # supports (plain seed 29, case 14: every start ended 1.0375 N at L_g = 100 mm while
        # the kink's other end, K_theta = 5000, L_g = 13.2 mm, gives 1.0281 N; the K_theta =
        # 5000 level's best grid support, L_g = 0, is 1.0518 N, its neighbour at 16.7 mm lies
        # past the kink)
        kt_levels = _level_best(sup, order, feas, "Kt")
        # the L_g levels' best too: a basin can lie between an L_g level's best and its
        # feasible neighbour one level up (plain seed 241, case 6: every start ended at L_g = 0,
        # 1.6279 N, 0.74 % above brute force's 1.6160 N at K_theta 29000 N mm/rad, L_g 28 mm
        # against infeasibility; the 16.7 mm level's best, K_theta = 70711, has a feasible
        # neighbour at 33.3 mm, and the sample at 24 mm, 1.626 N, leads to 1.6158 N; 1 of 400
        # fuzz designs changed, 0.28 % lower)
        # and every step of the picked grid points, along each axis both ways: a valley of
        # kinks can end at a bound between a picked point and a feasible neighbour (plain seed
        # 271, case 6: along L_g = 100 mm the value falls from 1.1109 N at the picked K_theta =
        # 70711 to 1.0904 N near 60000 and jumps past the kink, 1.649 N at 45471; that run
        # stayed at its start, and every other start ended at the valley's far end, 1.0962 N
        # at K_theta = 5000, L_g = 33.6 mm; now 1.0896 N; 400 fuzz designs unchanged)
        picked_rows = [i for i, _ in picked if feas[i]]
        edge = _edge_starts(problem, sup, feas, corners,
                            picked_rows + best + levels + kt_levels, bar, worst,
                            lg_rows=best + levels + kt_levels, all_rows=picked_rows)
        grid += [(name, x) for name, x, _ in edge]
        if evaluated is not None:
            evaluated.update((name, r) for name, _, r in edge)
    if evaluated is not None:
        m = len(corners)
        rows = [row[("start", j)] for j in range(len(starts))] + [row.get(i) for i, _ in picked]
        for (name, _), i in zip(starts + grid, rows):
            if i is not None:  # a pick the screen found infeasible early is not evaluated
                # an index array, not a slice: copies, so the screen's arrays are not kept
                evaluated[name] = res.take(np.arange(i * m, (i + 1) * m))
    return starts + grid


def _zoomed_starts(problem: RobustProblem, sup: dict, feas, corners: Scenarios,
                   avoid: list) -> list[dict]:
    """Up to two more starts from a second screen whose L_g axis spans only the L_g levels of
    the first screen's feasible supports (one level more each way), when those cover at most
    half the L_g range: the first screen's L_g steps (a sixth of the range) can step over a
    basin as narrow as the feasible band.  On a fuzz spec feasible only at L_g < 10 mm of
    0-100 mm every start ended at L_g = 0 (29.05 N), while 28.82 N lies at L_g = 6.1 mm."""
    lv = np.unique(sup["Lg"])
    if not feas.any() or len(lv) < 3:
        return []
    step = lv[1] - lv[0]
    fl = sup["Lg"][feas]
    a, b = max(lv[0], fl.min() - step), min(lv[-1], fl.max() + step)
    if b - a > 0.5 * (lv[-1] - lv[0]):
        return []
    zs = support_grid(problem, SCREEN_GRID, (a, b))
    return _best_feasible(problem, zs, corners, 2, avoid, spacing=0.2 * (b - a))[0]


def _best_feasible(problem: RobustProblem, sup: dict, sc: Scenarios, k: int, avoid=(),
                   spacing: float | None = None) -> tuple[list[dict], int]:
    """Up to k supports of the grid ``sup`` feasible on ``sc``, best first, in distinct L_g
    regions and not at a support in ``avoid`` (:func:`_distinct_lg`), and how many supports of
    the grid are feasible on ``sc`` (those in ``avoid`` too); screened with the start screen's
    prefilter (:func:`rcc_opt.design.screen._screen`: the same feasible supports and values)."""
    worst, marg, _, _ = _screen(problem, sup, [], sc)
    ok = marg >= 0
    order = np.argsort(np.where(ok, worst, np.inf))
    order = order[ok[order]]  # feasible on sc, best first
    return _distinct_lg(problem, sup, order, k, avoid, spacing), len(order)


def _fine_starts(problem: RobustProblem, corners: Scenarios, avoid: list) -> list[dict]:
    """Up to two more starts where no support of the start grid (SCREEN_GRID^3) is feasible on
    the corners: the best feasible supports of a RESTORE_GRID^3 grid there, in distinct L_g
    regions.  The start grid's picks are then its least infeasible supports, and a thin
    feasible region can lie between its points: on a fuzz spec (rich seed 503, case 19) only
    the GP seed's run was feasible on the corners, and it ended at L_g = 0, 93.69 N, 19.7 %
    above brute force's 78.27 N at L_g = 25.5 mm; 36 supports of the 15^3 grid are feasible
    there, none of the 7^3 grid.  The screen is run only then (a 15^3 screen costs about ten
    times the 7^3 one)."""
    return _best_feasible(problem, support_grid(problem, RESTORE_GRID), corners, 2, avoid)[0]


EDGE_SAMPLES = 16  # a grid step sampled by the edge start is sampled at its sixteenths
# the best feasible grid supports whose steps are sampled too, besides the picked ones: toward
# an infeasible neighbour along any axis, and both ways along L_g (340 fuzz specs of 6 seeds:
# 10 designs better by 0.01-3.9 %, none worse)
EDGE_ROWS = 4
# the steps whose boundary interval the edge start samples again: last feasible value at most
# this much (relative) above the best start so far (see _edge_starts)
EDGE_REFINE = 0.05
# where no sample beats the best start, a sample this much (relative) below its own step's
# feasible grid support, and within EDGE_REFINE of that best, is a start, "dip point" (see
# _edge_starts)
EDGE_DIP = 0.01
# where no sample beats the best start, the best sample of a step's interval sampled again that
# has an infeasible neighbour there and lies at most this much (relative) above that best is a
# start too, "boundary point" (see _edge_starts)
EDGE_BOUNDARY = 0.005
# the edge starts whose phase-1 runs solve their own NLPs and join no other run's path (_design)
EXPLORING_STARTS = ("dip point", "boundary point")


def _edge_starts(problem: RobustProblem, sup: dict, feas, sc: Scenarios, rows: list,
                 bar: float, values, lg_rows: list = (),
                 all_rows: list = ()) -> list[tuple[str, dict, object]]:
    """One more start (its name, "edge point" or "dip point", the support and its CaseResults
    on ``sc``, for RobustProblem.prime; and possibly a "boundary point") between the
    screen's picked grid supports (grid indices ``rows`` of ``sup``, feasibility ``feas`` on
    ``sc`` from :func:`_screen`, worst values ``values``) and their infeasible grid neighbours,
    or, for the supports in ``lg_rows``, their L_g neighbours, and for those in ``all_rows``
    every neighbour, if that holds a support better
    on ``sc`` than ``bar`` (the best feasible start so far: the named starts and the grid);
    else none.

    A constrained optimum often lies on the edge of the feasible region, and the grid samples
    its values one step (a sixth of an axis) apart: where a neighbour of a picked support (one
    step along one axis: log K, linear L_g) is infeasible, the objective between them is not
    sampled, and the region there can be a basin the picked support's own run does not reach
    (a ridge between).  Each such step is sampled at its sixteenths (one vectorised
    evaluation), and the best feasible sample is a start if it beats every start listed so far
    (one no better would cost a phase-1 run for what those cover: on
    problems/design_horizontal_payload.toml a sample 1 % above the seed's value added a fifth
    to the design time for the same design).  On a fuzz spec (plain seed 11, case 79) every
    start ended in the L_g = 0 basin at 3.1342 N while brute force certified 3.1171 N at
    L_g = 12.8 mm against the wedging limit, between the grid's L_g levels 0 and 16.7 mm and
    behind a ridge at 4 mm; the sample at L_g = 8.3 mm above grid point 1 (3.1325 N on the
    corners) leads there (3.1170 N).  The picked supports lie at distinct L_g levels, so the
    caller adds the EDGE_ROWS best feasible grid supports to ``rows``: on plain seed 23, case
    39, the third best (L_g = 16.7 mm, beside the picked L_g = 0) has an infeasible neighbour at
    33.3 mm, and the basin between, a kink where two scenarios' peaks cross at L_g = 23.7 mm,
    gives 1.1933 N against the picked starts' 1.2313 N (brute force 1.1936 N).  Such a kink can
    also lie between two feasible L_g levels (plain seed 29, case 26: 0.3558 N at L_g = 27 mm
    between 16.7 and 33.3 mm, against 0.3701 N at L_g = 0), so the steps of ``lg_rows`` along
    L_g are sampled whatever their neighbours.  Where no sample beats ``bar``, the interval of
    a step before its first infeasible sample is sampled again (see the comment below; a step
    infeasible at its first sample is judged by its grid support's value in ``values``), and
    where still none does, the best sample more than EDGE_DIP below its step's grid support (a
    dip) within EDGE_REFINE of ``bar`` is the start, "dip point" (see the comment there); and
    the best sample of those intervals next to an infeasible one within EDGE_BOUNDARY of
    ``bar``, "boundary point", is one more (see the comment there): up to two starts then."""
    if not feas.any() or not rows or (feas.all() and not lg_rows and not all_rows):
        return []
    axes = [np.unique(sup[v]) for v in VARIABLES]
    shape = tuple(len(a) for a in axes)
    if int(np.prod(shape)) != len(feas):  # not a full product grid
        return []
    ends, seen = [], set()  # (feasible support, neighbour) grid index pairs, each step once
    # (a row given twice, or two rows that are neighbours, adds a step once)
    for i in rows:
        at = np.unravel_index(i, shape)
        for ax in range(len(shape)):
            for d in (-1, 1):
                if 0 <= at[ax] + d < shape[ax]:
                    j = int(np.ravel_multi_index(tuple(a + d * (k == ax) for k, a in enumerate(at)),
                                                 shape))
                    step = frozenset((i, j))
                    along = i in all_rows or (i in lg_rows and VARIABLES[ax] == "Lg")
                    if (not feas[j] or along) and step not in seen:
                        seen.add(step)
                        ends.append((i, j))
    if not ends:
        return []
    f, g = (np.array(e) for e in zip(*ends))
    k = EDGE_SAMPLES - 1  # samples per step
    frac = np.arange(1, EDGE_SAMPLES) / EDGE_SAMPLES
    pts = _step_points(sup, f, g, np.zeros(len(ends)), np.ones(len(ends)), frac)
    # evaluated as the screen's grid, with its prefilter on more than SCREEN_SPLIT scenarios,
    # and only the samples below ``thr`` there are evaluated on the rest (_bounded_screen): a
    # sample is a start only below ``bar`` (an edge point) or ``thr`` (a dip point), and the
    # others matter only by where a step turns infeasible, which is settled below where it
    # counts (design_uncertain, 32 scenarios: of 465 samples 310 pass the prefilter and 13 of
    # those lie below ``thr``)
    thr = bar * (1 + EDGE_REFINE)
    # (the argument needs thr >= bar, as for every objective, a force; else all are evaluated)
    bound = thr if bar >= 0 else np.inf
    w, m, res, row, unk = _bounded_screen(problem, pts, sc, bound)
    found = np.where(m >= 0, w, np.inf) < bar * (1 - 1e-9)  # samples better than every start
    # each step's first infeasible sample (k: none) and the interval before it, from the last
    # feasible sample (or the grid support) to it (or the infeasible far end), sampled at its
    # sixteenths again: where the objective falls toward the infeasible side the best support
    # of a step lies at the boundary, and a sixteenth of a K step (4.9 % in K_x on 1-100 N/mm)
    # is more than a start's whole gain can be (rich seed 163, case 8: the objective is about
    # proportional to K_x, whose least feasible value, set by the chamfer crossing under the
    # payload's sag, falls from 30.0 N/mm at L_g = 0 to 28.8 N/mm at 46.5 mm; the samples
    # nearest that edge, 30.1 N/mm at L_g = 33.3 mm, were no better than the L_g = 0 starts,
    # which all ended at 55.373 N, 3.9 % above brute force's 53.283 N).  Only where no sample
    # beats ``bar`` (else that sample is the start, and its run moves to the boundary itself),
    # and only the steps whose last feasible value is within EDGE_REFINE of ``bar``: the
    # interval can improve on it by about one sample's change.  Each evaluation has a fixed
    # cost of a few ms, and the second one, where the first finds a start, a phase-1 run (in a
    # review's 199 fuzz designs it then ended bitwise where they did without it)
    settled = None if found.any() else _settle(problem, pts, sc, thr, values[f], feas[g],
                                                w, m, unk, k)
    bad, cut = _boundary_steps(w, m, values[f], feas[g], k, thr)
    n = len(sc)
    blocks = [(res, row)]  # sample index -> (results, block) of the evaluations on all of sc
    boundary = None
    if cut.any() and not found.any():
        lo, hi = bad[cut] / EDGE_SAMPLES, (bad[cut] + 1) / EDGE_SAMPLES
        p2 = _step_points(sup, f[cut], g[cut], lo, hi, frac)
        w2, m2, res2, row2, _ = _bounded_screen(problem, p2, sc, bound)
        blocks.append((res2, {len(w) + i: j for i, j in row2.items()}))
        # a sample of this interval next to an infeasible one (the next sample, or for the last
        # the step's first infeasible sample or its infeasible far end) lies on the feasible
        # region's boundary: a constrained optimum's valley can run along it across a grid
        # cell, between the steps, and a run started on it follows it down, while a run from a
        # grid support jumps to another basin.  Rich fuzz seed 347, case 28 (peak insertion
        # force, against the wedging limit): every start ended at L_g = 0, 3.9187 N, 1.24 % above
        # brute force's 3.8707 N at K_theta 16907 N mm/rad, L_g 31.6 mm; no sample beats the
        # starts and none dips 1 % below its grid support, but the boundary sample at (12091,
        # 23.6 mm), 3.9297 N on the corners (0.28 % above), leads to 3.8697 N.  Over 400 fuzz
        # specs a boundary start was added to 24 (a phase-1 run each), and one design changed,
        # 0.033 % lower.  Within EDGE_BOUNDARY of ``bar`` only: a start no better than the
        # others costs a run, and one far above rarely ends lower.  Its run is a dip's (_design)
        b = _boundary_sample(w2, m2, k, bar * (1 + EDGE_BOUNDARY))
        boundary = None if b is None else len(w) + b
        pts = {v: np.append(pts[v], p2[v]) for v in VARIABLES}
        w, m = np.append(w, w2), np.append(m, m2)
    if settled is not None:
        blocks.append(settled)
    w = np.where(m >= 0, w, np.inf)
    j = int(np.argmin(w))
    if not np.isfinite(w[j]):
        return []
    name = "edge point"
    if w[j] >= bar * (1 - 1e-9):
        # no sample beats the best start: a dip is a start all the same, the best sample more
        # than EDGE_DIP below its step's feasible grid support and within EDGE_REFINE of
        # ``bar``.  The step then falls from its grid support into a region no grid support
        # samples, and a start there can reach a basin the grid starts' runs jump over (rich
        # fuzz seed 229, case 22: the best peak insertion force lies in a sliver between the
        # wedging limit and another scenario's rise, K_theta 19000 N mm/rad and L_g 43 mm,
        # inside a grid cell; the grid support at (29240, 33.3 mm), 3.085 N on the corners, is
        # on its slope, but its run jumped to L_g = 0, where every start ended, 2.9157 N, 1.7 %
        # above brute force's 2.8675 N; the sample at (26184, 33.3 mm), 2.9237 N, 5.2 % below
        # its grid support, leads to 2.8664 N.  On 198 other fuzz specs a dip start was
        # added to 18, each a phase-1 run, and no design changed.)  Its run solves its own NLPs
        # and joins no other run's path (``reuse`` and ``paths`` in _design): an NLP it shares
        # with that grid support's run would give that run's solution (the edge point's
        # run reuses them: it beats every start, and solving its NLPs anew cost design_paper and
        # design_uncertain 5 % for the same designs)
        ref = np.repeat(values[f], k)  # each sample's step's feasible grid support's value
        if len(w) > len(ends) * k:
            ref = np.append(ref, np.repeat(values[f[cut]], k))
        dip = (w < ref * (1 - EDGE_DIP)) & (w < thr)
        j = int(np.argmin(np.where(dip, w, np.inf))) if dip.any() else None
        name = "dip point"
    picks = _edge_picks(name, j, boundary)

    def start(name: str, j: int):
        src, jj = next((r, rw[j]) for r, rw in blocks if j in rw)
        return (name, {v: float(pts[v][j]) for v in VARIABLES},
                src.take(np.arange(jj * n, (jj + 1) * n)))

    return [start(name, j) for name, j in picks]


def _edge_picks(name: str, j: int | None, boundary: int | None) -> list[tuple[str, int]]:
    """The starts of :func:`_edge_starts` as (name, sample index): the best sample j (an "edge
    point", beating every start, or a "dip point"; None: neither), and the boundary sample
    beside a dip point or where there is neither, not where it is j: an edge point's run moves
    to the boundary itself (the boundary sample exists only where no first sample beat the
    starts, so an edge point beside it comes from the intervals sampled again)."""
    picks = [] if j is None else [(name, j)]
    if boundary is not None and boundary != j and name != "edge point":
        picks.append(("boundary point", boundary))
    return picks


def _boundary_sample(w, m, k: int, limit: float):
    """Index of the best sample of intervals sampled again (k samples each, step-major; worst
    values w, margins m) that is feasible, below ``limit`` and next to an infeasible sample:
    the next one, or for an interval's last sample the step's first infeasible sample or its
    infeasible far end, beyond the interval (always infeasible); None if there is none.  An
    open sample (_bounded_screen: inf, margin >= 0) is neither."""
    near = (m >= 0) & (w < limit)
    nxt = np.concatenate([(m < 0).reshape(-1, k)[:, 1:], np.ones((len(w) // k, 1), bool)],
                         axis=1).ravel()
    cand = np.flatnonzero(near & nxt)
    return int(cand[np.argmin(w[cand])]) if len(cand) else None


def _boundary_steps(w, m, start_values, far_ok, k: int, thr: float):
    """Per step of k samples (worst values w and margins m, step-major; its grid support's
    value start_values, its far end feasible if far_ok): the index of its first infeasible
    sample (k: none), and whether _edge_starts samples the interval before it again: where it
    has one or an infeasible far end, and the value before it (the sample's, or the grid
    support's) is below thr.  A sample _bounded_screen left open counts as feasible (inf)."""
    ok = (m >= 0).reshape(-1, k)
    bad = np.where(ok.all(axis=1), k, np.argmin(ok, axis=1))
    wk = np.where(m >= 0, w, np.inf).reshape(-1, k)
    at = np.where(bad > 0, wk[np.arange(len(bad)), np.maximum(bad - 1, 0)], start_values)
    return bad, ((bad < k) | ~far_ok) & (at < thr)


def _settle(problem: RobustProblem, pts: dict, sc: Scenarios, thr: float, start_values,
            far_ok, w, m, unk, k: int):
    """Evaluate on all of ``sc`` the samples left open by :func:`_bounded_screen` (``unk``,
    their values ``thr`` or more) whose feasibility can decide whether _edge_starts samples a
    step's boundary interval again; w, m and unk are updated in place.  Returns (results, row)
    of those samples, or None if there are none.

    ``pts`` holds k samples per step, step-major; a step's grid support has the value
    start_values[s], its far end is feasible if far_ok[s].  A step is sampled again where its
    first infeasible sample c (k: none) has c < k or an infeasible far end, and the value
    before it (sample c - 1's; the grid support's where c = 0) is below ``thr``.  The known
    infeasible samples put c at or before the first of them, b, and an open sample before b
    may be c.  Where no such candidate (nor b) has a value below ``thr`` before it, an open
    sample's being ``thr`` or more, the verdict is the same whatever the open samples are, and
    counting them feasible (as _edge_starts does) gives it; else the step's open samples
    before b are evaluated, and its c is then exact."""
    uk = unk.reshape(len(start_values), k)
    b, _ = _boundary_steps(w, m, start_values, far_ok, k, thr)  # the first known infeasible
    wk = np.where(m >= 0, w, np.inf).reshape(len(start_values), k)
    need = []
    for s in np.flatnonzero(uk.any(axis=1)):
        cands = [c for c in range(b[s]) if uk[s, c]]
        if cands and any((c < k or not far_ok[s])
                         and (start_values[s] if c == 0 else wk[s, c - 1]) < thr
                         for c in cands + [b[s]]):
            need += [s * k + c for c in cands]
    if not need:
        return None
    idx = np.array(need)
    w[idx], m[idx], res = _robust_eval(problem, {v: pts[v][idx] for v in VARIABLES}, sc)
    unk[idx] = False
    return res, {int(i): j for j, i in enumerate(idx)}


def _step_points(sup: dict, f, g, lo, hi, frac) -> dict:
    """Supports on the grid steps from ``sup``'s supports ``f`` to ``g`` (index arrays), at
    fractions lo + frac (hi - lo) of each step (lo, hi per step; frac shared), step-major:
    linear in L_g, in log K (the grid's K levels are positive: support bounds > 0)."""
    t = (lo[:, None] + np.outer(hi - lo, frac)).ravel()
    f, g = np.repeat(f, len(frac)), np.repeat(g, len(frac))
    pts = {}
    for v in VARIABLES:
        x0, x1 = sup[v][f], sup[v][g]
        x = x0 + t * (x1 - x0) if v == "Lg" else np.exp(np.log(x0) + t * np.log(x1 / x0))
        pts[v] = np.where(x0 == x1, x0, x)
    return pts


def _level_best(sup: dict, order, feas, v: str) -> list[int]:
    """Grid index of the first feasible support in ``order`` at each level of variable ``v``
    of the support grid ``sup`` (levels with no feasible support give none)."""
    out: dict = {}
    for i in order:
        if feas[i]:
            out.setdefault(float(sup[v][i]), int(i))
    return list(out.values())


def _distinct_lg(problem: RobustProblem, sup: dict, order, k: int, avoid=(),
                 spacing: float | None = None) -> list[dict]:
    """The first k supports of grid ``sup`` in ``order`` whose L_g differ pairwise by more than
    ``spacing`` (default: a fifth of the L_g range's top, RobustProblem.lg_range), skipping any
    at a support in ``avoid``."""
    return [x for _, x in _distinct_lg_rows(problem, sup, order, k, avoid, spacing)]


def _distinct_lg_rows(problem: RobustProblem, sup: dict, order, k: int, avoid=(),
                      spacing: float | None = None) -> list:
    """:func:`_distinct_lg` as (grid index, support) pairs."""
    picked: list = []
    if spacing is None:
        spacing = 0.2 * max(problem.lg_range()[1], 1e-9)
    for i in order:
        x = {v: float(sup[v][i]) for v in VARIABLES}
        if any(_same_support(problem, x, y) for y in avoid):
            continue
        if all(abs(x["Lg"] - y["Lg"]) > spacing for _, y in picked):
            picked.append((int(i), x))
        if len(picked) == k:
            break
    return picked
