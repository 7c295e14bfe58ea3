"""Brute-force reference design: a log-spaced grid over the support bounds, refined, certified.

The independent check of the NLP (tests, benchmarks): no derivative, no template, only the
numeric closed-form model.  Screening uses a coarse scenario grid; the best few supports are
refined by zooming grids and then certified exactly like the NLP's design.
"""
from __future__ import annotations

import itertools

import numpy as np

from .problem import VARIABLES, RobustProblem
from .screen import robust_value
from .worst import certify, violated


def _axes(problem: RobustProblem, n: int, centre=None, span=None):
    axes = []
    for v in VARIABLES:
        lo, hi = problem.bounds[v]
        if lo == hi:
            axes.append(np.array([lo]))
            continue
        log = v != "Lg"
        a, b = (np.log(lo), np.log(hi)) if log else (lo, hi)
        if centre is not None:
            c = np.log(centre[v]) if log else centre[v]
            a, b = max(a, c - span[v]), min(b, c + span[v])
        x = np.linspace(a, b, n)
        axes.append(np.exp(x) if log else x)
    return axes


def _grid(axes):
    pts = np.array(list(itertools.product(*axes)))
    return {v: pts[:, k] for k, v in enumerate(VARIABLES)}


def brute_force(problem: RobustProblem, n: int = 25, keep: int = 4, zooms: int = 3,
                screen_grid: int = 9, n_cert: int = 41, batches: int = 5):
    """Best certified support of a grid search; returns (support, certified Worst) or (None, None).

    The ``keep`` best grid supports feasible on the screening scenarios are zoomed and
    certified; where none of them certifies (each violates a box scenario the screen does not
    hold), the next ``keep`` are tried, up to ``batches`` groups.  On a random spec with a
    payload (rich fuzz seed 193, case 13) the 4 best all failed the certification and brute
    force reported nothing, while the design certified 28.611 N; the next group certifies
    29.608 N."""
    sc = problem.grid_scenarios(screen_grid)
    axes = _axes(problem, n)
    step = {v: (np.log(problem.bounds[v][1] / problem.bounds[v][0]) if v != "Lg"
                else problem.bounds[v][1] - problem.bounds[v][0]) / (n - 1)
            if problem.bounds[v][0] < problem.bounds[v][1] else 0.0 for v in VARIABLES}
    sup = _grid(axes)
    worst, marg = robust_value(problem, sup, sc)
    order = np.argsort(np.where(marg >= 0, worst, np.inf))
    order = order[marg[order] >= 0][:keep * batches]
    best = (None, None)
    for k, i in enumerate(order):
        if k and k % keep == 0 and best[1] is not None:
            break  # a group certified a support: the next groups are not tried
        c = {v: float(sup[v][i]) for v in VARIABLES}
        span = dict(step)
        for _ in range(zooms):
            g = _grid(_axes(problem, 7, centre=c, span=span))
            w, m = robust_value(problem, g, sc)
            if not (m >= 0).any():
                break
            j = int(np.argmin(np.where(m >= 0, w, np.inf)))
            c = {v: float(g[v][j]) for v in VARIABLES}
            span = {v: s / 3 for v, s in span.items()}
        cert = certify(problem, c, n_cert)
        if violated(cert.margins):
            continue
        if best[1] is None or cert.value < best[1].value:
            best = (c, cert)
    return best
