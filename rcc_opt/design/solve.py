"""Robust design: prechecks, GP seed, exchange (cutting-plane) loop over the NLP, certification.

design(spec) -> DesignResult.  The worst case over the box is handled by a finite scenario set
inside an exchange loop: solve the NLP on the set, search the whole box at the new design (dense
vectorised grid plus local polish), add the worst points, re-solve, until the worst case found
exceeds the scenario worst by less than ``rel_tol``.  The configuration templates of the NLP are
re-identified at every outer iteration.  The design is then certified on a dense grid; the
reported worst case is that certified value, and any violated constraint fails the design.

Multi-start (the robust objective is not convex in the support): the starts of
:func:`rcc_opt.design.starts.design_starts` each run the loop on the corner scenarios only
(phase 1); the best go on to the full loop with the box search (phase 2), until one certifies.  Inside the loop a step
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

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..model.insertion import wobble_limit
from ..numfmt import plain
from .nlp import MAX_ITER, PHASE1_MAX_ITER, DesignNLP, identify_templates
from .problem import SPEC_KEY, UNIT_OF, UNITS, VARIABLES, RobustProblem, Scenarios, build_problem
from .screen import RESTORE_GRID, SCREEN_GRID, _same_support, robust_value, support_grid
from .starts import EXPLORING_STARTS, _best_feasible, design_starts
from .worst import Worst, _worst_margin, certify, evaluate_worst, search_worst, violated

REL_TOL = 1e-3  # exchange-loop tolerance on the worst case (relative)
ABS_TOL_N = 1e-6  # and its absolute floor (N): a worst case of 0 N (no contact) is consistent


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


RESTORE_ROUNDS = 3  # screen-and-run rounds of the restoration


def _screen_starts(problem: RobustProblem, sc: Scenarios, avoid: list, rnd: int = 1,
                   k: int = 2) -> tuple[list, int]:
    """Up to k supports of a RESTORE_GRID^3 support grid feasible on ``sc``, best first, in
    distinct L_g regions and not at a support in ``avoid``; named by restoration round rnd.
    Also how many supports of the grid are feasible on ``sc`` (those in ``avoid`` too)."""
    picks, n_ok = _best_feasible(problem, support_grid(problem, RESTORE_GRID), sc, k, avoid)
    return [(f"restoration {rnd}, grid point {j + 1}", x) for j, x in enumerate(picks)], n_ok


# an edge point that explores (see _design) lies at least this far, in the unit box of the free
# variables (log K, linear L_g), from every design a phase-1 run reached that is feasible on the
# corners: half a step of the start grid.  Nearer, it lies in that design's basin, and its own
# solves cost 7-17 % of the design time for the same design (on the 8 problems/ specs with an
# edge point, at 0.0015-0.031 from a design reached); rich fuzz seed 503, case 11's is 0.167 away
EDGE_FAR = 0.5 / (SCREEN_GRID - 1)


def _unit(problem: RobustProblem, x: dict) -> np.ndarray:
    """``x`` in the unit box of the free variables (log K_x, log K_theta, linear L_g)."""
    out = []
    for v in VARIABLES:
        lo, hi = problem.bounds[v]
        if lo < hi:
            out.append(math.log(x[v] / lo) / math.log(hi / lo) if v != "Lg"
                       else (x[v] - lo) / (hi - lo))
    return np.array(out)


def _no_better(problem: RobustProblem, start: dict, corners: Scenarios, phase1: list) -> bool:
    """Whether ``start``, feasible on the corners, is no better there than the best design
    feasible there among the phase-1 results ``phase1`` ((infeasible, value, name, design, ...)
    entries of _design; none feasible: False), and at least EDGE_FAR from each of those
    designs (nearer, its run would end at that design)."""
    feasible = [(v, x) for bad, v, _, x, *_ in phase1 if not bad]
    if not feasible:
        return False
    u = _unit(problem, start)
    if min(float(np.max(np.abs(u - _unit(problem, x)), initial=0.0)) for _, x in feasible) \
            < EDGE_FAR:
        return False
    w = evaluate_worst(problem, start, corners)  # the run's first evaluation (primed, memoised)
    return not violated(w.margins) and w.value >= min(v for v, _ in feasible) * (1 - 1e-9)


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
    if (res.worst is not None and "model_validity" in violated(res.worst.margins)
            and spec.design_variables):  # (a given support's verdict is its certification)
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
        # (and an edge point's where it is no better than a design a run has reached: it beat
        # the starts, not their runs' designs, so the NLP that such a run solved, with the same
        # templates, is no worse than it and would be returned; on rich fuzz seed 503, case 11
        # the edge point at L_g = 16.7 mm, 30.24 N on the corners, then ended at the L_g = 0
        # design, 30.239 N, while its own solves reach the basin at L_g = 25 mm, 30.05 N.  Where
        # it beats them no stored solution is taken and its run reuses them: EDGE_DIP's note;
        # and only away from those designs: EDGE_FAR)
        dip = name in EXPLORING_STARTS or (name == "edge point" and _no_better(
            problem, start, corners, phase1))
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
    if not problem.spec.design_variables and (best is None or violated(best[2].margins)):
        return _fixed_verdict(problem, seed, log, elapsed, n_grid, len(aug))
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
        if screened_out and problem.spec.design_variables:  # (a fixed support: no bounds)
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
        # a given support's are its certifications on the grown boxes, with or without an NLP
        # solution (see sensitivities)
        sensitivities=(sensitivities(problem, sens_sol, sc) if sens_sol is not None else [])
        if problem.spec.design_variables else
        (sensitivities(problem, None, None, xn, n_grid, cert.value) if feasible else []),
        history=log)


def _fallbacks(log: list) -> int:
    """Exact-Hessian second tries after unconverged quasi-Newton solves, over all runs."""
    return sum(e.get("fallbacks", 0) for e in log)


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


# a sensitivity's text states the change of a step of about this fraction of the box's
# half-width (of the largest friction), rounded to 1, 2 or 5 times a power of ten.  The rate is
# first order: a review's design_paper-like spec read "allowing 0.1 deg more angular error costs
# 115 N" at 0.5 deg, where 0.6 deg is infeasible (its insertion force over the machine's); at
# 0.01 deg the rate predicted 11.5 N and a new design cost 12.2 N
SENS_STEP = 0.02


def _nice_step(x: float) -> float:
    """1, 2 or 5 times a power of ten nearest to x (in log)."""
    if not x > 0 or not math.isfinite(x):
        raise ValueError(f"a sensitivity step must be positive and finite, not {x!r}")
    e = math.floor(math.log10(x))
    m = x / 10 ** e
    c = min((1.0, 2.0, 5.0, 10.0), key=lambda k: abs(math.log(m / k)))
    return float(f"{c * 10 ** e:.12g}")


def _widened(problem: RobustProblem, parameter: str, step: float) -> RobustProblem:
    """``problem`` with its box grown by ``step`` (base units) as a sensitivity states it: the
    upper end of an asymmetric box, both ends of a symmetric one; friction: its largest value
    (a fixed friction moves: the rate is that of every scenario's friction)."""
    if parameter == "contact.friction.max":
        lo, hi = min(problem.mu), max(problem.mu)
        return replace(problem, mu=(lo + step if lo == hi else lo, hi + step))
    name = "lateral" if parameter == "errors.lateral" else "angular"
    lo, hi = getattr(problem, name)
    return replace(problem, **{name: (lo - step if lo == -hi else lo, hi + step)})


def _steps(problem: RobustProblem) -> list[tuple]:
    """(parameter, unit of its rate, step, the change in words) of each sensitivity: SENS_STEP
    of the box's half-width (of a box of one value, of that value; of the largest friction),
    rounded to 1, 2 or 5 times a power of ten."""
    out = []
    (e0, e1), (t0, t1) = problem.lateral, problem.angular
    if e1 > 0:
        half = e1 if e0 == -e1 else (e1 - e0) / 2
        h = _nice_step(SENS_STEP * (half if half > 0 else e1))
        out.append(("errors.lateral", "N per mm", h, f"allowing {plain(h)} mm more lateral error"))
    if t1 > 0:
        half = t1 if t0 == -t1 else (t1 - t0) / 2
        h = _nice_step(SENS_STEP * math.degrees(half if half > 0 else t1))
        out.append(("errors.angular", "N per deg", h, f"allowing {plain(h)} deg more angular error"))
    mu_hi = max(problem.mu)
    h = _nice_step(SENS_STEP * mu_hi) if mu_hi > 0 else 0.001
    out.append(("contact.friction.max", "N per unit friction", h, f"{plain(h)} more friction"))
    return out


def _moves(change: str, dj: float, how: str) -> str:
    if dj == 0:
        return f"{change} leaves the objective as it is ({how})"
    return f"{change} {cost_verb(dj)} {abs(dj):.3g} N of the objective ({how})"


def sensitivities(problem: RobustProblem, sol, sc: Scenarios | None, support: dict | None = None,
                  n_grid: int = 41, base: float | None = None) -> list:
    """d(objective)/d(box size) from the Lagrangian gradient w.r.t. the scenario data.

    Scenario eps0 values scale with the lateral half-width (symmetric box) and theta0 with the
    angular one, so dJ/dh = sum_j dL/deps0_j * eps0_j / h; friction: the scenarios at mu_max.
    Each entry's text states the first-order change of its step (``step``, :func:`_steps`).

    support: the given support where every value is fixed (``sol`` and ``sc`` are then not
    used).  It cannot adapt, and a constraint active at it may break at once (a review's given
    support, chamfer_crossed and no_wedging at 3e-5 and 6.8e-4 mm, read "0.1 mm more lateral
    error costs 3.94 N", while 0.1 mm more made it infeasible): it is certified on the box
    grown by each step, and the entry gives that certified change (``value`` its difference
    quotient) or the constraints that break (``breaks``; ``value`` None).  base: the support's
    certified value on the spec's own box, where the caller has it.
    """
    steps = _steps(problem)
    if support is None:
        d = sol.d_scenarios
        (e0, e1), (t0, t1) = problem.lateral, problem.angular
        rate = {"contact.friction.max": float(np.sum(d[2] * (sc.mu == max(problem.mu))))}
        if e1 > 0:
            rate["errors.lateral"] = (float(np.sum(d[0] * sc.eps0) / e1) if e0 == -e1
                                      else float(np.sum(d[0] * (sc.eps0 == e1))))
        if t1 > 0:
            rate["errors.angular"] = math.radians(
                float(np.sum(d[1] * sc.theta0) / t1) if t0 == -t1
                else float(np.sum(d[1] * (sc.theta0 == t1))))  # per rad -> per deg
        return [{"parameter": par, "unit": unit, "value": rate[par], "step": h,
                 "text": _moves(change, h * rate[par], "first order")}
                for par, unit, h, change in steps]
    if base is None:
        base = certify(problem, support, n_grid).value
    out = []
    for par, unit, h, change in steps:
        cert = certify(_widened(problem, par, math.radians(h) if par == "errors.angular" else h),
                       support, n_grid)
        bad = sorted(violated(cert.margins), key=lambda k: cert.margins[k][0])
        dj = cert.value - base
        out.append({"parameter": par, "unit": unit, "value": None if bad else dj / h, "step": h,
                    "breaks": bad,
                    "text": (f"{change} breaks {', '.join(bad)} at the given support (its values "
                             f"are fixed, so it cannot adapt)" if bad else
                             _moves(change, dj, "certified at the given support"))})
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
                        seed=seed, solver=_verdict_solver(log, len(sc), elapsed))


def _verdict_solver(log: list, n_scenarios: int, elapsed: float) -> dict:
    """The solver record of a verdict without a design of the search (no start, no NLP
    objective): the status of the last solve and the totals of the log."""
    return {"status": log[-1]["status"] if log else "not run",
            "iterations": sum(e.get("iterations", 0) for e in log), "outer_iterations": len(log),
            "scenarios": n_scenarios, "time_s": elapsed, "start": None, "nlp_objective": None,
            "fallbacks": _fallbacks(log)}


def _fixed_verdict(problem, seed, log, elapsed, n_grid, n_scenarios) -> DesignResult:
    """Every support value is fixed, and the search has no certified result (none, or one that
    fails): the verdict is the given support's certification.  A support that fails is not a
    search that found nothing (the message of :func:`_infeasible`, "no support within the
    bounds ... the least-violated design found", named one constraint of a given support that
    violated two, a review), but "infeasible" with every constraint it violates, and for a force
    limit the value that would admit it.  One that passes is certified, though every solve
    failed ("optimal": nothing to choose; no NLP multipliers, and its sensitivities are its
    certifications anyway)."""
    x = {v: problem.bounds[v][0] for v in VARIABLES}
    cert = certify(problem, x, n_grid)
    v = sorted(violated(cert.margins).items(), key=lambda kv: kv[1][0])
    solver = _verdict_solver(log, n_scenarios, elapsed)
    if not v:
        return DesignResult(
            status="optimal", message="optimal: the given support is certified on the dense grid "
            "(no NLP solve succeeded: no multipliers for the limits)", problem=problem, support=x,
            objective=cert.value, worst=cert,
            constraints=constraint_records(problem, x, cert, None, None), seed=seed,
            solver=solver, sensitivities=sensitivities(problem, None, None, x, n_grid, cert.value),
            history=log)
    limit = {"contact_force_limit": problem.max_contact_force,
             "insertion_force": problem.max_insertion_force}
    raise_ = [f"{FORCE_LIMITS[k][0]} to at least {_round_up(limit[k] - m):.4g} N"
              for k, (m, _) in v if k in FORCE_LIMITS]
    msg = ("the given support (" + _fmt_support(x) + ") violates " + ", ".join(
        f"{k} by {-m:.4g} {UNIT_OF[k]}" for k, (m, _) in v) + " inside the error box (every "
        "support value is fixed in the spec: nothing to choose; "
        + (f"raising {' and '.join(raise_)} would admit its forces; " if raise_ else "")
        + "free one, e.g. support.lateral_stiffness = {min = ..., max = ...}, to let the design "
        "choose it)")
    # the support is kept (the given one, not a design): its report shows where in the box
    # it fails, as a failed design's does, under the status no design can change
    return DesignResult(status="infeasible", message=msg, problem=problem, support=x,
                        objective=cert.value, worst=cert, constraints=_margin_records(cert),
                        seed=seed, solver=solver, history=log)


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
