"""The worst case of one support over the error box: a scenario set's worst objective and
margins, the local polish around a grid point, the box search (dense grid plus polish) and the
certification of a design (rcc_opt.design.solve's exchange loop and its result use them)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import UNIT_OF, RobustProblem, Scenarios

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


def _margin_scale(problem: RobustProblem) -> dict:
    """Per unit, what a constraint margin is divided by to compare constraints (robust_value)."""
    return {"mm": problem.w, "N": problem.max_insertion_force, "rad": 1.0, "-": 1.0}


def _worst_margin(problem: RobustProblem, w: Worst) -> float:
    """Smallest constraint margin of a certification, normalised as in robust_value."""
    scale = _margin_scale(problem)
    return min(m / scale[UNIT_OF[k]] for k, (m, _) in w.margins.items())


def certify(problem: RobustProblem, support: dict, n: int = 41) -> Worst:
    """Dense-grid certification (n x n over (eps0, theta0), friction and clearance extremes)."""
    w, _ = search_worst(problem, support, n)
    return w
