"""Robust design: prechecks, GP seed, exchange (cutting-plane) loop over the NLP, certification.

design(spec) -> DesignResult.  The worst case over the box is handled by a finite scenario set
inside an exchange loop: solve the NLP on the set, search the whole box at the new design (dense
vectorised grid plus local polish), add the worst points, re-solve, until the worst case found
exceeds the scenario worst by less than ``rel_tol``.  The configuration templates of the NLP are
re-identified at every outer iteration.  The design is then certified on a dense grid; the
reported worst case is that certified value, and any violated constraint fails the design.

Multi-start (the robust objective is not convex in the support): the starts of
:func:`design_starts` each run the loop on the corner scenarios only (phase 1); the best go on
to the full loop with the box search (phase 2), until one certifies.  Inside the loop a step
that changes a template is globalised by the true worst (accept / backtrack / shrink the trust
region, :func:`_line_search`); phase-1 runs that meet an earlier run's path reuse its result.
If no phase-2 run certifies, a restoration screens a finer support grid on every scenario the
runs reached and runs phase 2 from its feasible points (up to RESTORE_ROUNDS rounds).  A spec on
which no start is feasible even on the corners and whose best design fails certification is
reported infeasible with its most-violated constraint at the least-violated support found; when
a force limit is among the constraints violated there, a design without that limit gives the
least force found and the limit that would admit it (:func:`_explain_force_limit`).
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..model.insertion import wobble_limit
from .nlp import MAX_ITER, PHASE1_MAX_ITER, DesignNLP, identify_templates
from .problem import SPEC_KEY, UNIT_OF, UNITS, VARIABLES, RobustProblem, Scenarios, build_problem

SCREEN_GRID = 7  # per axis: the coarse support grid screened for starts
REL_TOL = 1e-3  # exchange-loop tolerance on the worst case (relative)
ABS_TOL_N = 1e-6  # and its absolute floor (N): a worst case of 0 N (no contact) is consistent
MARGIN_TOL = {"mm": 1e-6, "N": 1e-6, "rad": 1e-9, "-": 0.0}


@dataclass(frozen=True)
class Worst:
    """Worst case of a design over a scenario set (certification or search)."""

    value: float
    index: int
    scenario: dict
    margins: dict  # constraint -> (min margin, scenario index)
    grid: str
    n: int
    wedging_exact: int = 0  # grid points where the exact friction-cone test finds a wedge


@dataclass(frozen=True)
class DesignResult:
    """Outcome of a robust design (base units N, mm, rad)."""

    status: str  # "optimal" | "infeasible" | "failed"
    message: str
    problem: RobustProblem
    support: dict | None
    objective: float | None
    worst: Worst | None
    constraints: list
    seed: dict
    solver: dict
    sensitivities: list = field(default_factory=list)
    history: list = field(default_factory=list)

    @property
    def certified(self) -> bool:
        """A support whose certification found no violation: status optimal, or failed only
        because the exchange loop did not converge.  A failed design that violates the box is
        the best support found, not a certified one, and its texts say so (rcc_opt/report)."""
        return self.support is not None and self.worst is not None \
            and not violated(self.worst.margins)


def _scenario_record(sc: Scenarios, i: int) -> dict:
    return {"eps0": float(sc.eps0[i]), "theta0": float(sc.theta0[i]), "mu": float(sc.mu[i]),
            "r": float(sc.r[i]), "R": float(sc.R[i])}


def evaluate_worst(problem: RobustProblem, support: dict, sc: Scenarios, grid: str = "") -> Worst:
    res = problem.evaluate(support, sc)
    obj = problem.objective_values(res)
    finite = np.where(np.isfinite(obj), obj, -np.inf)
    i = int(np.argmax(finite))
    margins = {k: (float(np.min(v)), int(np.argmin(v))) for k, v in problem.margins(res, support).items()}
    return Worst(value=float(obj[i]) if np.isfinite(obj[i]) else float("nan"), index=i,
                 scenario=_scenario_record(sc, i), margins=margins, grid=grid, n=len(sc),
                 wedging_exact=int(np.sum(res.wedging_exact)))


def violated(margins: dict) -> dict:
    return {k: v for k, v in margins.items() if v[0] < -MARGIN_TOL[UNIT_OF[k]]}


def polish(problem: RobustProblem, support: dict, sc: Scenarios, i: int, steps, rounds=2,
           key=None, found: list | None = None) -> Scenarios:
    """Local refinement around scenario i of a grid: finer grids in (eps0, theta0) around it,
    maximising the objective (key=None) or minimising a constraint margin (key=name).
    found: if given, the best scenario's CaseResults (of the last round) is appended to it."""
    best = sc.take([i])
    res = None
    de, dt = steps
    for _ in range(rounds):
        e = np.clip(best.eps0[0] + np.linspace(-de, de, 9), *problem.lateral)
        t = np.clip(best.theta0[0] + np.linspace(-dt, dt, 9), *problem.angular)
        E, T = np.meshgrid(e, t, indexing="ij")
        n = E.size
        cand = Scenarios(E.ravel(), T.ravel(), np.full(n, best.mu[0]), np.full(n, best.r[0]),
                         np.full(n, best.R[0]))
        res = problem.evaluate(support, cand)
        if key is None:
            v = problem.objective_values(res)
            j = int(np.nanargmax(np.where(np.isfinite(v), v, -np.inf)))
        else:
            j = int(np.argmin(problem.margins(res, support)[key]))
        best = cand.take([j])
        de, dt = de / 4, dt / 4
    if found is not None and res is not None:
        found.append(res.take([j]))
    return best


def search_worst(problem: RobustProblem, support: dict, n: int = 41):
    """Worst objective and most-violated constraints at ``support``: grid + local polish.

    Returns (worst over grid and polish, scenarios to add to the exchange set)."""
    grid = problem.grid_scenarios(n)
    w = evaluate_worst(problem, support, grid, grid=f"{n}x{n}")
    steps = ((problem.lateral[1] - problem.lateral[0]) / (n - 1),
             (problem.angular[1] - problem.angular[0]) / (n - 1))
    found: list = []
    adds = [polish(problem, support, grid, w.index, steps, found=found)]
    for k, (m, i) in violated(w.margins).items():
        adds.append(polish(problem, support, grid, i, steps, key=k))
    extra = Scenarios.concat(*adds)
    if len(adds) == 1 and found:  # the one polished scenario was evaluated there: no second
        problem.prime(support, extra, found[0])
    wx = evaluate_worst(problem, support, extra)
    if np.isfinite(wx.value) and wx.value > w.value:
        w = Worst(value=wx.value, index=-1, scenario=wx.scenario, margins=w.margins, grid=w.grid,
                  n=w.n + len(extra), wedging_exact=w.wedging_exact)
    margins = dict(w.margins)
    for k, (m, i) in wx.margins.items():
        if m < margins[k][0]:
            margins[k] = (m, -1)
    w = Worst(value=w.value, index=w.index, scenario=w.scenario, margins=margins, grid=w.grid,
              n=w.n + len(extra), wedging_exact=w.wedging_exact + wx.wedging_exact)
    return w, extra


def precheck(problem: RobustProblem) -> list[tuple[str, str]]:
    """What no support within the bounds can fix, with the numbers (empty if nothing found)."""
    out = []
    lo, hi = problem.lateral
    cR_min = min(R - r for r, R in problem.radii)
    reach = max(abs(lo), abs(hi)) if problem.payload_force == 0 else 0.5 * (hi - lo)
    if reach - cR_min >= problem.w:
        out.append(("chamfer_crossed",
                    f"lateral error {reach:.4g} mm minus the radial clearance {cR_min:.4g} mm "
                    f"is not less than the chamfer width {problem.w:.4g} mm: the tip lands beside "
                    f"the chamfer whatever the support ([51]); widen the chamfer or reduce the "
                    f"lateral error"))
    mu_hi = max(problem.mu)
    if np.tan(problem.alpha) <= mu_hi:
        out.append(("chamfer_crossed",
                    f"tan(chamfer angle) = {np.tan(problem.alpha):.4g} <= friction {mu_hi:.4g}: the "
                    f"chamfer locks (B = sin a - mu cos a <= 0 [5]); use a steeper chamfer"))
    phi = problem.force_direction_error
    if phi is not None and np.tan(phi) >= 1 / mu_hi:
        out.append(("force_direction",
                    f"force direction error {np.degrees(phi):.4g} deg exceeds atan(1/mu) = "
                    f"{np.degrees(np.arctan(1 / mu_hi)):.4g} deg, the most any L_g allows [61]"))
    lmax = problem.lg_max_force_direction
    if lmax is not None:
        # [69] (lambda = 1): sliding needs L_g <= r (2 mu + cot(phi)); L_g is bounded below
        if problem.bounds["Lg"][0] > lmax:
            out.append(("force_direction",
                        f"force direction error {np.degrees(phi):.4g} deg needs L_g <= "
                        f"r (2 mu + cot phi) = {lmax:.4g} mm ([66], [69]), but "
                        f"support.compliance_center.min = {problem.bounds['Lg'][0]:.4g} mm; lower "
                        f"the compliance centre or align the insertion force better"))
    lmin = problem.lg_min_force_direction
    if lmin is not None and problem.bounds["Lg"][1] < lmin:
        out.append(("force_direction",
                    f"force direction error {np.degrees(phi):.4g} deg needs L_g >= "
                    f"r (2 mu - cot phi) = {lmin:.4g} mm ([60], [66]), but "
                    f"support.compliance_center.max = {problem.bounds['Lg'][1]:.4g} mm; raise "
                    f"the compliance centre or align the insertion force better"))
    c_min = min((R - r) / R for r, R in problem.radii)
    t_max = max(abs(a) for a in problem.angular)
    theta_m = float(wobble_limit(c_min))  # [15]
    if problem.payload_force == 0 and t_max >= theta_m:
        # the tilt test of model_valid (model/cases.py, max_tilt) at the box's largest angular
        # error, which every case starts from whatever the support (no payload sag)
        out.append(("model_validity",
                    f"angular error {np.degrees(t_max):.4g} deg is not below the wobble limit "
                    f"theta_m = sqrt(2c) = {np.degrees(theta_m):.4g} deg [15] at the "
                    f"smallest clearance c = {c_min:.4g}: a peg tilted so far is outside the "
                    f"closed forms' range for every support; reduce the angular error or "
                    f"increase the clearance"))
    if mu_hi > 0 and t_max >= c_min / mu_hi:  # without friction nothing wedges [50]
        # [53] at eps0 = 0: the paper's simplified condition is independent of the support; in
        # the full model a very soft K_theta can escape, so confirm it over the support bounds.
        sup = support_grid(problem, SCREEN_GRID)
        r, R = min(problem.radii, key=lambda x: (x[1] - x[0]) / x[1])
        from ..model.cases import evaluate_cases

        wedged = np.ones(len(sup["Kx"]), bool)
        for t0 in {t_max, -t_max}:
            res = evaluate_cases(r=r, R=R, chamfer_width=problem.w, chamfer_angle=problem.alpha,
                                 depth=problem.depth, mu=mu_hi, Kx=sup["Kx"], Kt=sup["Kt"],
                                 Lg=sup["Lg"], eps0=0.0, theta0=t0)
            wedged &= res.wedging | ~res.model_valid
        if wedged.all():
            out.append(("no_wedging",
                        f"angular error {np.degrees(t_max):.4g} deg alone is not below the wedging "
                        f"angle c/mu = {np.degrees(c_min / mu_hi):.4g} deg ([50], [53] with "
                        f"eps0 = 0; every support of a {SCREEN_GRID}^3 grid over the bounds "
                        f"wedges); reduce the angular error or increase the clearance"))
    return out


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


def _margin_scale(problem: RobustProblem) -> dict:
    """Per unit, what a constraint margin is divided by to compare constraints (robust_value)."""
    return {"mm": problem.w, "N": problem.max_insertion_force, "rad": 1.0, "-": 1.0}


def midpoint(problem: RobustProblem) -> dict:
    out = {}
    for v in VARIABLES:
        lo, hi = problem.bounds[v]
        out[v] = np.sqrt(lo * hi) if v != "Lg" and lo > 0 else 0.5 * (lo + hi)
    return out


LINE_STEPS = (0.5, 0.25, 0.125, 0.0625)


def _line_search(problem, x: dict, xn: dict, fx: float, sc: Scenarios, mx: float | None = None):
    """Backtracking on the segment x -> xn (log K, linear L_g) with the numeric model.

    The NLP step was computed with the configuration sequences of x; where a sequence changes
    on the way the step may overshoot, but up to that change the fixed-template model is the
    true model, so a fraction of the step improves the true scenario worst whenever the step
    is a descent direction.  All fractions are evaluated in one vectorised call; the largest
    that is feasible on the scenarios and improves the worst is returned as (support, worst,
    fraction), else None (the caller then shrinks the trust region and re-solves).

    mx: the worst normalised margin of an infeasible x (None: x is feasible).  From an
    infeasible x the worst value means little, so the largest fraction (the whole step
    included) that raises the margin is taken: a restoration step.  On a random spec the
    feasible band of K_x was 10 % wide and every start stepped into it once its templates
    changed; requiring feasibility at once rejected those steps and the design failed.
    """
    a = np.array(LINE_STEPS if mx is None else (1.0, *LINE_STEPS))
    cand = {}
    for v in VARIABLES:
        if v == "Lg" or x[v] <= 0 or xn[v] <= 0:
            cand[v] = x[v] + a * (xn[v] - x[v])
        else:
            cand[v] = np.exp(np.log(x[v]) + a * (np.log(xn[v]) - np.log(x[v])))
    worst, marg = robust_value(problem, cand, sc)
    ok = marg > mx + 1e-9 if mx is not None else (marg >= 0) & (worst < fx * (1 - 1e-9))
    hit = np.flatnonzero(ok)
    if not hit.size:
        return None
    k = hit[0]  # the largest fraction that qualifies
    return {v: float(cand[v][k]) for v in VARIABLES}, float(worst[k]), float(a[k])


def _same_support(problem, a: dict, b: dict, tol: float = 1e-7) -> bool:
    """Equal in the NLP's scaling (log K, L_g / L_ref) to within tol."""
    Lref = max(problem.bounds["Lg"][1], 1.0)
    return (abs(a["Lg"] - b["Lg"]) <= tol * Lref
            and all(abs(np.log(a[v]) - np.log(b[v])) <= tol for v in ("Kx", "Kt")))


def _exchange(problem, start, scenarios, log, n_grid, max_outer=15, paths=None, known=None,
              reuse=True):
    """Exchange loop from one start; returns (support, nlp solution, scenarios, worst, info).

    A trust region guards the fixed templates: a step after which a scenario's configuration
    sequence differs is accepted only if the true (numeric) scenario worst improves; otherwise
    the region shrinks and the step is retried from the same point.

    paths: a list shared by the runs of one design on the same scenario set.  The loop is
    deterministic in (current support, trust radius), so a run that reaches a point another run
    passed through with the same radius would retrace that run: it returns that run's result
    (info "joined": the other run's start) instead of solving the same NLPs again.

    known: (solution, templates, scenario data) of a converged solve without trust region that
    ended at ``start`` on these same scenarios (a phase-1 run's last solve, info "solved").  The
    first solve here would be that NLP again (the same templates: the phase-1 run ended because
    they did not change), started from its own converged solution, so that solution is taken.
    Solving again is not always a no-op: from t 1 % above the optimum, with its own working set,
    IPOPT can wander along a flat direction (60 iterations on a random spec, ending 0.005 %
    higher); a review over 214 designs (problems/ and 200 random specs) found the same statuses,
    that objective lower, the problems/ objectives equal to 1e-12.

    reuse: passed to DesignNLP.solve (False: IPOPT from this run's own points, not another
    start's solution of the same NLP).
    """
    mine: list = []
    out = _exchange_loop(problem, start, scenarios, log, n_grid, max_outer, paths, mine, known,
                         reuse)
    if paths is not None and out[0] is not None and not out[4].get("joined"):
        paths.extend((x, r, out) for x, r in mine)
    return out


def _exchange_loop(problem, start, scenarios, log, n_grid, max_outer, paths, mine, known=None,
                   reuse=True):
    x = dict(start)
    sc = scenarios
    last = None
    total_iter = 0
    radius = np.inf
    fx = evaluate_worst(problem, x, sc).value
    stalled = False
    for outer in range(1, max_outer + 1):
        if stalled:
            break
        if paths is not None:
            for xk, rk, res in paths:
                if rk == radius and _same_support(problem, x, xk):
                    log.append({"outer": outer, "joined": True, "support": dict(x)})
                    return (*res[:4], dict(res[4], joined=True))
            mine.append((dict(x), radius))
        tpl = identify_templates(problem, x, sc)
        nlp = DesignNLP(problem, sc, tpl, scale=fx if np.isfinite(fx) and fx > 0 else 1.0)
        # the exact-Hessian second try after an unconverged solve only in phase 2 (n_grid set):
        # a phase-1 solve from a far start that runs out of iterations is mostly wandering where
        # its templates no longer hold, and the second try there cost 0.1-0.3 s on the
        # built-in problem for nothing; phase 1 only ranks the starts
        if (outer == 1 and known is not None and known[1] == tpl and radius == np.inf
                and known[2] == nlp.pval.tobytes()
                and _same_support(problem, known[0].support, x, tol=0.0)):
            sol = known[0]  # this NLP converged at x already (phase 1): no second solve
        else:
            sol = nlp.solve(x, radius, second_try=n_grid is not None,
                            max_iter=MAX_ITER if n_grid is not None else PHASE1_MAX_ITER,
                            reuse=reuse)
        total_iter += sol.iterations  # a reused solve: the iterations that found this point
        # phase 1 only ranks the starts: a run whose solve did not converge (its iteration cap,
        # PHASE1_MAX_ITER) stops at the step's outcome, and phase 2 goes on from there if it
        # ranks (the trust-region retry below is then phase 2's only: a phase-1 run that
        # would retry ends at its start).  design_tight_fit's bound-midpoint run went on through 7 outer iterations and
        # 298 IPOPT iterations (0.19 s of a 0.29 s design) to a basin it did not win with; over
        # 280 random specs every design's status and objective were the same to 1e-9, in
        # 7-25 % less time (problems/: design_paper from another start, the same design)
        stalled = n_grid is None and not sol.success
        if not sol.success and sol.max_violation > 1e-6:
            log.append({"outer": outer, "status": sol.status, "iterations": sol.iterations,
                        "fallbacks": sol.fallbacks, "scenarios": len(sc), "trust_radius": radius})
            shrunk = 0.5 * min(radius, nlp.distance(x, sol.support))
            if shrunk >= 1e-7 and not violated(evaluate_worst(problem, x, sc).margins):
                # the start satisfies every scenario, so the NLP on its templates is feasible
                # there: IPOPT ran off to where the templates do not hold and its restoration
                # failed.  Retry inside a trust region, like a rejected step.  On a random spec
                # every start ended on one such point (K_x and L_g at their lower bounds, IPOPT
                # "Infeasible_Problem_Detected" at L_g = 100 mm) and the design failed; within
                # half that distance IPOPT converges in 5 iterations.
                radius = shrunk
                continue
            if last is None:
                return None, sol, sc, None, {"outer": outer, "iterations": total_iter}
            break
        xn = sol.support
        fxn = evaluate_worst(problem, xn, sc).value
        tpl_new = identify_templates(problem, xn, sc)
        entry = {"outer": outer, "status": sol.status, "iterations": sol.iterations,
                 "fallbacks": sol.fallbacks,
                 "scenarios": len(sc), "objective_nlp": sol.objective,
                 "objective_scenarios": fxn, "templates_changed": tpl_new != tpl,
                 "trust_radius": radius, "start": dict(x), "support": dict(xn)}
        if tpl_new != tpl:
            ok_xn = not violated(evaluate_worst(problem, xn, sc).margins)
            if ok_xn and fxn < fx * (1 - 1e-9):
                x, fx = xn, fxn  # the true worst improved: accept the step
            else:
                wx = evaluate_worst(problem, x, sc)
                mx = _worst_margin(problem, wx) if violated(wx.margins) else None
                step = _line_search(problem, x, xn, fx, sc, mx)
                if step is not None:  # part of the step improves the true worst: take it
                    entry["line_search"] = step[2]
                    x, fx = step[0], step[1]
                else:
                    radius = 0.5 * min(radius, nlp.distance(x, xn))
            log.append(entry)
            if radius < 1e-7:
                break
            continue
        if n_grid is None:  # phase 1: the scenario set only, no search of the box
            log.append(entry)
            w = evaluate_worst(problem, xn, sc)
            info = {"outer": outer, "iterations": total_iter}
            if sol.success and radius == np.inf:
                info["solved"] = (sol, tpl, nlp.pval.tobytes())  # phase 2 from xn, same scenarios
            return xn, sol, sc, w, info
        w, extra = search_worst(problem, xn, n_grid)
        entry["objective_grid"] = w.value
        log.append(entry)
        last = (xn, sol, sc, w, {"outer": outer, "iterations": total_iter})
        # an absolute floor too: where no case touches (worst case 0 N) IPOPT's value is -1e-8,
        # and a relative test alone called such a design 'not converged' (exit 4)
        consistent = abs(sol.objective - fxn) <= REL_TOL * max(fxn, 1e-9) + ABS_TOL_N
        # a solve that ended on its trust region is the best point of the region, not an
        # optimum: the loop goes on from it without the region (a review found random specs
        # called optimal 0.002-0.08 % above the optimum this way)
        bounded = np.isfinite(radius) and nlp.distance(x, xn) >= radius * (1 - 1e-6)
        if bounded:
            entry["trust_bound"] = True
        # only a converged IPOPT solve ends the loop (a design is never called optimal on a
        # solve that stopped early); otherwise the next iteration solves again from xn
        if (sol.success and consistent and not bounded and w.value <= fxn * (1 + REL_TOL) + 1e-9
                and not violated(w.margins)):
            return last
        grown = Scenarios.concat(sc, extra).unique()
        if len(grown) == len(sc) and radius == np.inf and _same_support(problem, x, xn):
            # nothing new to add and the solve returned its start: the next solve would be this
            # one again (IPOPT is deterministic), so stop, not converged (a random spec repeated
            # one solve 15 times, 19 s, on a scenario-free violation)
            break
        sc = grown
        x = xn
        fx = evaluate_worst(problem, x, sc).value
        radius = np.inf
    if last is None:
        w = (evaluate_worst(problem, x, sc) if n_grid is None else search_worst(problem, x, n_grid)[0])
        last = (x, sol, sc, w, {"outer": max_outer, "iterations": total_iter})
    last[4]["not_converged"] = True
    return last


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
    worst, marg, _, _ = _screen(problem, zs, [], corners)  # with the first screen's prefilter
    ok = marg >= 0
    if not ok.any():
        return []
    order = np.argsort(np.where(ok, worst, np.inf))
    return _distinct_lg(problem, zs, order[ok[order]], 2, avoid, spacing=0.2 * (b - a))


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


# support grid per axis of the restoration screen: finer than SCREEN_GRID, since it runs where
# the feasible region is thin (tests/test_design.py's THIN_SPEC, which needed the restoration
# until the NLP's no-wedging row was exact, has no feasible support on a 7^3 grid, 2 on 15^3)
RESTORE_GRID = 15
RESTORE_ROUNDS = 3  # screen-and-run rounds of the restoration


def _screen_starts(problem: RobustProblem, sc: Scenarios, avoid: list, rnd: int = 1,
                   k: int = 2) -> tuple[list, int]:
    """Up to k supports of a RESTORE_GRID^3 support grid feasible on ``sc``, best first, in
    distinct L_g regions and not at a support in ``avoid``; named by restoration round rnd.
    Also how many supports of the grid are feasible on ``sc`` (those in ``avoid`` too)."""
    sup = support_grid(problem, RESTORE_GRID)
    worst, marg = robust_value(problem, sup, sc)
    order = np.argsort(np.where(marg >= 0, worst, np.inf))
    order = order[marg[order] >= 0]  # feasible on sc, best first
    return ([(f"restoration {rnd}, grid point {j + 1}", x)
             for j, x in enumerate(_distinct_lg(problem, sup, order, k, avoid))], len(order))


def _phase2(problem, x1, scenarios, log, n_grid, name, best, tried, known=None):
    """One phase-2 exchange run from x1 on ``scenarios``; returns (best so far, done), best as
    (good, exchange result, certification); done when the best is good (converged, certified).
    known: the converged phase-1 solve that ended at x1 on the same scenarios (see _exchange)."""
    out = _exchange(problem, x1, scenarios, log, n_grid, known=known)
    tried.append((dict(x1), out))
    xn, sol, sc, w, info = out
    if xn is None:
        return best, False
    info["start"] = name
    # the exchange loop's last box search is the certification at this design (same grid,
    # same polish); rerun it only if the loop stopped early
    cert = w if (w is not None and w.grid == f"{n_grid}x{n_grid}") else certify(problem, xn, n_grid)
    feasible = not violated(cert.margins)
    good = feasible and not info.get("not_converged")
    if best is None:
        return (good, out, cert), good
    # a certified design beats an uncertified one; between certified ones the lower objective
    # wins, and a converged run (good) wins a tie with one that stopped early; between
    # uncertified ones the less violated (worst normalised margin) wins
    b_feasible, b_value = not violated(best[2].margins), best[2].value
    if feasible:
        better = (not b_feasible or cert.value < b_value - 1e-9
                  or (good and not best[0] and cert.value <= b_value * (1 + REL_TOL) + 1e-9))
    else:
        better = not b_feasible and _worst_margin(problem, cert) > _worst_margin(problem, best[2])
    if better:
        best = (good, out, cert)
    # done only when the best design is converged and certified: a converged run that loses to
    # a lower certified but unconverged design does not end the search
    return best, best[0]


def _worst_margin(problem: RobustProblem, w: Worst) -> float:
    """Smallest constraint margin of a certification, normalised as in robust_value."""
    scale = _margin_scale(problem)
    return min(m / scale[UNIT_OF[k]] for k, (m, _) in w.margins.items())


def design(spec, *, n_grid: int = 41, progress=None, warm_start: dict | None = None,
           use_seed: bool = True, explain: bool = True) -> DesignResult:
    """Choose K_x, K_theta, L_g for the spec's whole error box (see module docstring).

    warm_start: a support {"Kx", "Kt", "Lg"} (e.g. a study's neighbouring point) tried first.
    use_seed: start from the GP seed (False: bound midpoint and grid starts only; benchmarks).
    explain: an infeasible verdict with a force limit among its violated constraints is
    explained by a design without that limit (:func:`_explain_force_limit`).
    """
    res = _design(spec, n_grid=n_grid, progress=progress, warm_start=warm_start,
                  use_seed=use_seed)
    if res.worst is not None and "model_validity" in violated(res.worst.margins):
        # the certification found the tilt test of the model's validity violated (max_tilt >=
        # theta_m, model/cases.py), which the NLP leaves out by default: search again with it
        # (on tests/test_design_fuzzed.py's large-tilt spec the first search ended 'failed' on
        # it; the second finds a design inside the model, where the exact geometry agrees)
        say = progress or (lambda msg: None)
        say("the design breaks model_validity: searching again with the tilt rows in the NLP")
        again = _design(spec, n_grid=n_grid, progress=progress, warm_start=warm_start,
                        use_seed=use_seed, tilt_rows=True)
        # time_s covers both searches; iterations, scenarios and the history are the second's
        res = replace(again, solver={**again.solver, "tilt_rows": True,
                                     "time_s": again.solver["time_s"] + res.solver["time_s"]})
    if explain and res.status == "infeasible" and res.support is None and res.worst is not None:
        res = _explain_force_limit(spec, res, n_grid=n_grid, progress=progress,
                                   use_seed=use_seed)
    return res


def _design(spec, *, n_grid, progress, warm_start, use_seed, tilt_rows=False) -> DesignResult:
    t0 = time.perf_counter()
    problem = build_problem(spec, tilt_rows=tilt_rows)
    say = progress or (lambda msg: None)
    reasons = precheck(problem)
    seed = {"support": None, "objective": None, "status": "not run", "time_s": 0.0}
    if reasons:
        name, msg = reasons[0]
        return DesignResult(status="infeasible", message=msg, problem=problem, support=None,
                            objective=None, worst=None,
                            constraints=[{"name": n, "margin": None, "unit": UNIT_OF.get(n, "-"),
                                          "active": True, "sensitivity": None, "reason": m}
                                         for n, m in reasons],
                            seed=seed, solver={"status": "not run", "iterations": 0,
                                               "outer_iterations": 0, "scenarios": 0,
                                               "time_s": time.perf_counter() - t0,
                                               "start": None, "nlp_objective": None,
                                               "fallbacks": 0})
    if use_seed:
        seed = run_seed(spec, problem)
        say(f"seed: {seed['status']} in {seed['time_s']:.3f} s")
    evaluated: dict = {}
    starts = design_starts(problem, seed.get("support_internal"), warm_start, evaluated)
    corners = problem.corner_scenarios()
    log: list = []
    # phase 1: every start on the corner scenarios only (cheap); phase 2: the full exchange
    # loop with the box search from the best phase-1 designs, until one certifies
    phase1 = []
    paths: list = []
    for name, start in starts:
        if name in evaluated:  # the run's first evaluation
            problem.prime(start, corners, evaluated[name])
        # a dip start explores: its solves are its own (an NLP that another start solved
        # already would return that start's solution, not the dip's basin: EDGE_DIP), and so
        # is its path (a run retraced from another's point would take that run's NLP
        # solutions; on 35 fuzz specs with a dip, 5 dip runs joined such a path, and running
        # them on changed none of those designs)
        # (a boundary point's too: its joined path on rich seed 347, case 28 ended at L_g = 0,
        # its own at the optimum)
        dip = name in EXPLORING_STARTS
        xn, sol, sc, w, info = _exchange(problem, start, corners, log, None, max_outer=8,
                                         paths=None if dip else paths, reuse=not dip)
        if xn is None:
            continue
        if info.get("joined"):  # retraced an earlier start's path: its result is in phase1
            say(f"start {name}: joined an earlier start's path")
            continue
        ok = not violated(w.margins)
        phase1.append((not ok, w.value if np.isfinite(w.value) else np.inf, name, xn,
                       info.get("solved")))
        say(f"start {name}: {'feasible' if ok else 'infeasible'} on the corners, "
            f"{w.value:.5g} N")
    # values equal to 6 figures keep the start order (warm start, seed, midpoint, grid points,
    # zoomed grid points): a zoomed start that ties the others at 1e-9 N went first and its
    # phase 2 took 0.5 s longer on a fuzz spec for the same design
    phase1.sort(key=lambda t: (t[0], float(f"{t[1]:.6g}")))
    best = None
    tried = []  # (start, result) of the phase-2 runs
    for _, _, name, x1, known in phase1[:3]:
        best, done = _phase2(problem, x1, corners, log, n_grid, name, best, tried, known)
        if done:
            break
    # restoration: the phase-2 runs found box scenarios that their templates could not satisfy
    # (IPOPT: locally infeasible) or stopped early.  Screen a finer support grid on the corners
    # plus every scenario the runs reached (and the violators at their last designs), run phase
    # 2 from its best feasible points, and repeat with what those runs found.  On a random spec
    # (tests/test_design.py::test_restoration...) the phase-1 runs end without a solution or
    # unconverged and the one phase-2 run without a solution; the first restoration round
    # certifies a design.
    aug, done_runs = corners, 0
    screened_out = 0  # scenarios of a restoration screen that found no feasible support
    corner_feasible = any(not p[0] for p in phase1)  # some design feasible on the corners
    for rnd in range(1, RESTORE_ROUNDS + 1):
        if best is not None and best[0]:
            break
        sets = [aug]
        for _, out in tried[done_runs:]:
            if out[0] is not None:
                sets += [out[2], search_worst(problem, out[0], n_grid)[1]]
        done_runs = len(tried)
        aug = Scenarios.concat(*sets).unique()
        picks, n_ok = _screen_starts(problem, aug, [x for x, _ in tried], rnd)
        corner_feasible |= bool(picks)  # aug holds the corners
        if not picks:
            # (the failed message below says so where no grid support is feasible at all, not
            # where the feasible ones were all tried: a pick of an earlier round can be)
            screened_out = 0 if n_ok else len(aug)
            break
        for name, x1 in picks:
            best, done = _phase2(problem, x1, aug, log, n_grid, name, best, tried)
            if done:
                break
    # the designs the phase-2 runs reached do not count towards corner_feasible: each was
    # certified, so one that is not certified violates box scenarios of its own search (a run
    # can end feasible on the corners yet violate the box: on a random spec with no feasible
    # support on a 25^3 grid, a run crept onto such a point, and counting it made the verdict
    # "failed" instead of "infeasible").  The verdict rests on the phase-1 results and the
    # restoration screen (tests/test_design_fuzzed.py)
    reached = [out[0] for _, out in tried if out[0] is not None]
    elapsed = time.perf_counter() - t0
    if best is None:
        return _infeasible(problem, seed, log, elapsed, starts, also=reached, scenarios=aug)
    if violated(best[2].margins) and not corner_feasible:
        # no start and no support of the restoration screen is feasible even on the corner
        # scenarios, and no design found passes the certification: the spec is reported
        # infeasible with the constraint nearest to satisfiable, not as a solver failure (a
        # search result, not a proof; the message says "found").  Where some design was
        # feasible on the corners the search failed, and the status says so ("failed").
        return _infeasible(problem, seed, log, elapsed, starts, also=reached, scenarios=aug)
    good, (xn, sol, sc, w, info), cert = best
    if info.get("not_converged") and not _same_support(problem, sol.support, xn):
        # the loop stopped on a point other than its last NLP solution (an accepted line-search
        # step): that solution's status, multipliers and sensitivities are not this design's
        sol = None
    # multipliers are sensitivities only at a converged solve: a locally infeasible IPOPT
    # answer's gave "0.1 mm more lateral error costs 1.02e+03 N" on a 2.06 N design
    feasible = not violated(cert.margins)
    # ... and only of a certified design: the NLP of a design that violates box scenarios
    # its scenarios miss is not the robust problem, so its multipliers say nothing of what
    # more error or friction costs (rich fuzz 311/12 printed "0.1 mm more lateral error
    # costs 92.7 N" for a design that wedges)
    sens_sol = sol if sol is not None and sol.success and feasible else None
    status = "optimal" if good else "failed"
    if not feasible:
        v = violated(cert.margins)
        msg = "certification found violations: " + ", ".join(
            f"{k} by {-m:.4g} {UNIT_OF[k]}" for k, (m, _) in v.items())
        if screened_out:
            # the evidence the search has, not a verdict: a design feasible on the corners
            # fails inside the box, and no support of the restoration screen meets the
            # scenarios found (rich fuzz seeds 311/12 and 9/59: a wedge at no corner, and
            # brute force certifies none; but a feasible region can be too thin for that
            # screen, rich 461/11, so the status stays "failed")
            msg += (f"; no support of a {RESTORE_GRID}-per-axis grid over the bounds meets the "
                    f"{screened_out} scenarios checked (the corners and the box's worst found): "
                    f"the spec may be infeasible inside the error box, or feasible only in a "
                    f"region too thin for the search (narrower support bounds around a "
                    f"candidate let it look closer)")
    elif info.get("not_converged"):
        msg = "the exchange loop did not converge; the design is certified but not proven optimal"
    else:
        msg = "optimal: certified on the dense grid"
    constraints = constraint_records(problem, xn, cert, sens_sol, sc)
    return DesignResult(
        status=status, message=msg, problem=problem, support=xn, objective=cert.value,
        worst=cert, constraints=constraints, seed=seed,
        solver={"status": sol.status if sol is not None else "exchange loop not converged",
                "iterations": info["iterations"],
                "outer_iterations": info["outer"], "scenarios": len(sc), "time_s": elapsed,
                "start": info.get("start"),
                "nlp_objective": sol.objective if sol is not None else None,
                "fallbacks": _fallbacks(log)},
        sensitivities=sensitivities(problem, sens_sol, sc) if sens_sol is not None else [],
        history=log)


def _fallbacks(log: list) -> int:
    """Exact-Hessian second tries after unconverged quasi-Newton solves, over all runs."""
    return sum(e.get("fallbacks", 0) for e in log)


def certify(problem: RobustProblem, support: dict, n: int = 41) -> Worst:
    """Dense-grid certification (n x n over (eps0, theta0), friction and clearance extremes)."""
    w, _ = search_worst(problem, support, n)
    return w


def run_seed(spec, problem) -> dict:
    t0 = time.perf_counter()
    try:
        from .seed import solve_seed

        s = solve_seed(spec)
    except Exception as exc:  # the seed is an aid; the NLP has other starts
        return {"support": None, "objective": None, "status": f"error: {exc}",
                "time_s": time.perf_counter() - t0}
    sup = s.support
    internal = ({"Kx": sup["Kx_N_per_mm"], "Kt": sup["Ktheta_Nmm_per_rad"], "Lg": sup["Lg_mm"]}
                if s.feasible else None)
    return {"support": sup if s.feasible else None, "objective": s.objective if s.feasible else None,
            "status": s.status, "time_s": s.time_s, "bound": getattr(s, "bound", ""),
            "message": getattr(s, "message", ""), "support_internal": internal}


def constraint_records(problem, support, cert: Worst, sol, sc) -> list:
    """Margins of the certification, with NLP sensitivities where sol (the NLP solution at
    this support) is given; sol None: no sensitivities."""
    out = []
    lam = sol.lam if sol is not None else {}
    for name, (m, _) in cert.margins.items():
        unit = UNIT_OF[name]
        tol = {"mm": 1e-3, "N": 1e-3 * problem.max_insertion_force, "rad": 1e-6, "-": 0}[unit]
        sens = None
        # multipliers of the normalised limits e / limit <= 1: d(objective)/d(limit) =
        # -lambda * scale / limit (CasADi's lam_g > 0 on an active upper bound)
        if sol is None:
            pass
        elif name == "insertion_force":
            sens = -lam.get(name, 0.0) * sol.scale / problem.max_insertion_force
        elif name == "contact_force_limit" and problem.max_contact_force:
            sens = -lam.get(name, 0.0) * sol.scale / problem.max_contact_force
        active = bool(abs(m) <= tol)
        if sens is not None and not active:
            sens = 0.0  # complementarity: an inactive limit's multiplier is zero (not IPOPT's -0.0)
        out.append({"name": name, "margin": m, "unit": unit, "active": active,
                    "sensitivity": sens})
    for v in VARIABLES:
        lo, hi = problem.bounds[v]
        if lo == hi:
            continue
        x = support[v]
        if v == "Lg":
            rel = min(abs(x - lo), abs(hi - x)) / max(hi - lo, 1e-300)
        else:
            # the stiffnesses in log, as the NLP sees them: on a 5000-1e6 N mm/rad range a
            # linear 1e-4 called K_theta = 5064 N mm/rad (1.3 % above its bound) active
            rel = min(abs(math.log(x / lo)), abs(math.log(hi / x))) / math.log(hi / lo)
        side = "min" if abs(x - lo) <= abs(hi - x) else "max"
        active = bool(rel < 1e-4)
        out.append({"name": f"support.{SPEC_KEY[v]}.{side}", "margin": float(min(x - lo, hi - x)),
                    "unit": UNITS[v], "active": active,
                    "sensitivity": sol.bound_sensitivity.get(v) if active and sol is not None
                    else None})
    return out


def cost_verb(d_objective: float) -> str:
    """How a change that moves the objective by ``d_objective`` reads: costs or saves."""
    return "costs" if d_objective >= 0 else "saves"


def sensitivities(problem: RobustProblem, sol, sc: Scenarios) -> list:
    """d(objective)/d(box size) from the Lagrangian gradient w.r.t. the scenario data.

    Scenario eps0 values scale with the lateral half-width (symmetric box) and theta0 with the
    angular one, so dJ/dh = sum_j dL/deps0_j * eps0_j / h; friction: the scenarios at mu_max.
    """
    def cost(change: str, dj: float) -> str:
        return f"{change} {cost_verb(dj)} {abs(dj):.3g} N of the objective"

    out = []
    d = sol.d_scenarios
    (e0, e1), (t0, t1) = problem.lateral, problem.angular
    if e1 > 0:
        v = float(np.sum(d[0] * sc.eps0) / e1) if e0 == -e1 else float(np.sum(d[0] * (sc.eps0 == e1)))
        out.append({"parameter": "errors.lateral", "unit": "N per mm", "value": v,
                    "text": cost("allowing 0.1 mm more lateral error", 0.1 * v)})
    if t1 > 0:
        v = float(np.sum(d[1] * sc.theta0) / t1) if t0 == -t1 else float(np.sum(d[1] * (sc.theta0 == t1)))
        vd = v * np.pi / 180
        out.append({"parameter": "errors.angular", "unit": "N per deg", "value": vd,
                    "text": cost("allowing 0.1 deg more angular error", 0.1 * vd)})
    mu_hi = max(problem.mu)
    v = float(np.sum(d[2] * (sc.mu == mu_hi)))
    out.append({"parameter": "contact.friction.max", "unit": "N per unit friction", "value": v,
                "text": cost("0.01 more friction", 0.01 * v)})
    return out


def _infeasible(problem, seed, log, elapsed, starts, also=(), scenarios=None) -> DesignResult:
    """No design found passes the certification and none is feasible even on the corners:
    report the constraint nearest to satisfiable at the least-violated support of the
    restoration grid and of ``also`` (designs the search reached), on ``scenarios`` (the
    corners and the scenarios the search added; default the corners)."""
    sc = problem.corner_scenarios() if scenarios is None else scenarios
    sup = support_grid(problem, RESTORE_GRID)
    for x in also:
        sup = {v: np.append(sup[v], x[v]) for v in VARIABLES}
    worst, marg = robust_value(problem, sup, sc)
    i = int(np.argmax(marg))
    x = {v: float(sup[v][i]) for v in VARIABLES}
    w = evaluate_worst(problem, x, sc)
    v = violated(w.margins)
    status = "infeasible"
    if v:
        name, (m, _) = min(v.items(), key=lambda kv: kv[1][0])
        msg = (f"no support within the bounds satisfies every constraint; the least-violated "
               f"design found ({_fmt_support(x)}) still violates {name} by {-m:.4g} "
               f"{UNIT_OF[name]}")
    else:  # every NLP solve failed, yet a screened support satisfies the scenarios checked:
        # that is a solver failure, not a proof of infeasibility (a random spec was reported
        # infeasible this way)
        status = "failed"
        msg = (f"no design could be certified: every IPOPT solve failed; the support "
               f"{_fmt_support(x)} satisfies the {len(sc)} scenarios checked but was not certified")
    return DesignResult(status=status, message=msg, problem=problem, support=None,
                        objective=None, worst=w,
                        constraints=_margin_records(w),
                        seed=seed, solver={"status": log[-1]["status"] if log else "not run",
                                           "iterations": sum(e.get("iterations", 0) for e in log),
                                           "outer_iterations": len(log),
                                           "scenarios": len(sc), "time_s": elapsed,
                                           "start": None, "nlp_objective": None,
                                           "fallbacks": _fallbacks(log)})


#: the force limits an infeasible verdict can be explained by: constraint -> (spec key, the
#: objective that minimises the limited force, what it is called)
FORCE_LIMITS = {"contact_force_limit": ("limits.max_contact_force", "peak_contact_force",
                                        "peak contact force"),
                "insertion_force": ("machine.max_insertion_force", "peak_insertion_force",
                                    "peak insertion force")}
#: the machine's force in a spec relaxed of its insertion-force limit, times the spec's own
#: (max_insertion_force is required, and it enters the model only through that limit [55], [56])
RELAXED_FORCE = 1e6


def _relaxed_spec(spec, names: tuple, objective: str):
    """The spec without the force limits ``names`` (FORCE_LIMITS), minimising ``objective``."""
    import copy

    from ..spec import parse_spec

    raw = copy.deepcopy(spec.raw)
    for name in names:
        if name == "contact_force_limit":
            raw.get("limits", {}).pop("max_contact_force", None)
        else:
            raw["machine"]["max_insertion_force"] = (
                f"{RELAXED_FORCE * spec.max_insertion_force!r} N")
    raw.setdefault("objective", {})["minimize"] = objective
    return parse_spec(raw, name=spec.name, source=spec.source)


def _round_up(value: float, sig: int = 4) -> float:
    """``value`` rounded up to ``sig`` significant digits (a limit that admits it)."""
    e = 10.0 ** (math.floor(math.log10(value)) - sig + 1)
    return math.ceil(value / e * (1 - 1e-12)) * e


def _explain_force_limit(spec, res: DesignResult, *, n_grid, progress, use_seed) -> DesignResult:
    """An infeasible verdict with a force limit among the constraints violated at the
    least-violated support found: design the spec without that limit, minimising the force it
    limits, and name the limit that would admit that design.

    The least-violated support of :func:`_infeasible` comes from a support grid and from runs
    that did not converge: a contact-force limit of 1 N on the built-in problem 'violates
    contact_force_limit by 1.09 N', while the certified design without the limit reaches
    2.058 N (1.058 N over); with a payload (problems/design_horizontal_payload.toml, 17 N) that
    support violated the chamfer condition too, while the design without the limit meets it.
    Each violated force limit is tried alone (most violated first), then, if there are two, both
    together (minimising the spec's objective).  A try explains the verdict when its design is
    certified optimal and, on the original spec, violates the relaxed limits only (checked on
    the certification grid); the message then gives the worst-case force of each at that
    design and the limit that admits it.  Still a search result (a certified local optimum): the
    message says "found".  If a design meets every limit after all (the search missed a
    feasible support), the spec is designed again from it and the verdict is that run's.  The
    result keeps the original search's solver record; ``solver["relaxed"]`` describes the try.
    """
    from .record import support_record

    v = violated(res.worst.margins)
    forces = [n for n in sorted(v, key=lambda n: v[n][0]) if n in FORCE_LIMITS]
    if not forces:
        return res
    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    problem = res.problem
    limit = {"contact_force_limit": problem.max_contact_force,
             "insertion_force": problem.max_insertion_force}
    tries = [(n,) for n in forces] + ([tuple(forces)] if len(forces) > 1 else [])
    for names in tries:
        keys = [FORCE_LIMITS[n][0] for n in names]
        objective = FORCE_LIMITS[names[0]][1] if len(names) == 1 else problem.objective
        say(f"infeasible: designing without {' and '.join(keys)}")
        relaxed = design(_relaxed_spec(spec, names, objective), n_grid=n_grid, progress=progress,
                         use_seed=use_seed, explain=False)
        if relaxed.status != "optimal":
            continue
        x = relaxed.support
        cert = certify(problem, x, n_grid)  # the original constraints, the limits among them
        bad = violated(cert.margins)
        if not bad:  # the search missed it: design again from there
            again = design(spec, n_grid=n_grid, progress=progress, warm_start=x,
                           use_seed=use_seed, explain=False)
            if again.status != "infeasible":
                return again
            return replace(res, status="failed", support=x, objective=cert.value, worst=cert,
                           message=(f"the search found no feasible design, yet the support "
                                    f"{_fmt_support(x)} meets every constraint on the "
                                    f"certification grid ({cert.value:.4g} N); the search "
                                    f"failed"),
                           constraints=_margin_records(cert))
        if set(bad) - set(names):  # another constraint fails there too: no explanation
            continue
        # each relaxed limit's certified worst-case force at x: limit - its margin
        need = {n: limit[n] - cert.margins[n][0] for n in names}
        what = " and ".join(f"{n} ({FORCE_LIMITS[n][0]} = {limit[n]:.4g} N)" for n in names)
        if len(names) == 1:
            n = names[0]
            found = (f"the least certified worst-case {FORCE_LIMITS[n][2]} found is "
                     f"{need[n]:.5g} N ({_fmt_support(x)})")
        else:
            found = ("the certified design without them (" + _fmt_support(x) + ") has "
                     + " and ".join(f"a worst-case {FORCE_LIMITS[n][2]} of {need[n]:.5g} N"
                                    for n in names))
        fix = " and ".join(f"{FORCE_LIMITS[n][0]} to at least {_round_up(need[n]):.4g} N"
                           for n in names)
        msg = (f"no support within the bounds meets {what}{' together' if len(names) > 1 else ''}"
               f": {found}, with every other constraint met; raise {fix}, or widen the "
               f"[support] bounds")
        solver = dict(res.solver, time_s=res.solver["time_s"] + time.perf_counter() - t0,
                      relaxed={"limits": keys, "objective": objective,
                               "support": support_record(x), "status": relaxed.status,
                               "value": relaxed.objective,
                               "iterations": relaxed.solver.get("iterations")})
        return replace(res, message=msg, worst=cert, solver=solver,
                       constraints=_margin_records(cert))
    return res


def _margin_records(cert: Worst) -> list:
    """Constraint records of an infeasible verdict: the margins of ``cert`` (< 0: violated)."""
    return [{"name": k, "margin": m, "unit": UNIT_OF[k], "active": m < 0, "sensitivity": None}
            for k, (m, _) in cert.margins.items()]


def _fmt_support(x: dict) -> str:
    return f"K_x = {x['Kx']:.4g} N/mm, K_theta = {x['Kt']:.4g} N mm/rad, L_g = {x['Lg']:.4g} mm"
