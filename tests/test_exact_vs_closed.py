"""Closed forms (small angles, Whitney 1982) against the independent exact-geometry solver.

Criteria of the model issue: identical configuration sequences, l2 and l2' within 1 %, peak
F_z and peak normal force within 5 %, and differences that shrink in proportion as eps0 and
R - r (and with them the angles) are scaled down together: the remaining differences are the
small-angle approximation, of order theta/mu (EQUATIONS.md, "Exact geometry versus small angles").
"""
import itertools

import numpy as np
import pytest

from rcc_opt.exact import simulate_exact
from rcc_opt.model.cases import evaluate_cases
from rcc_opt.verify import compare_case

R_PEG = 6.336
ERRORS = [(1.2, 0.0), (1.0, 0.005), (0.8, -0.004), (-0.9, 0.003), (0.5, -0.012),
          (0.005, 0.004), (0.01, -0.004)]  # aligned, opposed, mirrored, |eps0| <= cR both signs
GRID = [dict(eps0=e, theta0=t, Lg=Lg, mu=mu, c=0.0026)
        for (e, t), Lg, mu in itertools.product(ERRORS, [0.3, 5.0, 45.0], [0.1, 0.3])]
GRID += [dict(eps0=e, theta0=t, Lg=8.0, mu=0.2, c=0.01) for e, t in ERRORS]


def run(eps0, theta0, Lg, mu, c, scale=1.0):
    cR = scale * c * R_PEG / (1 - c)
    kw = dict(r=R_PEG, R=R_PEG + cR, chamfer_width=2.0, chamfer_angle=np.radians(45), depth=40.0,
              mu=mu, Kx=7.0, Kt=53000.0, Lg=Lg, eps0=scale * eps0, theta0=scale * theta0)
    return compare_case(evaluate_cases(**kw), 0, simulate_exact(**kw))


@pytest.fixture(scope="module")
def grid_rows():
    return [(g, run(**g)) for g in GRID]


def test_grid_covers_every_family(grid_rows):
    seqs = {s for _, row in grid_rows for s in row["sequence"].split(" | ")[0].split(" > ")}
    assert {"chamfer", "one_point_lip", "one_point_tip", "line", "two_point", "two_point_reverse",
            "free", "one_point_lip_far"} <= seqs


def test_same_configuration_sequences(grid_rows):
    bad = [(g, row["sequence"]) for g, row in grid_rows if not row["same_sequence"]]
    assert not bad


def test_transition_depths_within_one_percent(grid_rows):
    for g, row in grid_rows:
        for key in ("l2_rel", "l2p_rel"):
            if row[key] is not None:
                assert row[key] < 0.01, (g, key, row[key])


def test_peak_forces_within_five_percent(grid_rows):
    for g, row in grid_rows:
        assert row["peak_Fz_rel"] < 0.05, (g, row)
        assert row["peak_f_rel"] < 0.05, (g, row)


@pytest.mark.parametrize("case", [dict(eps0=1.0, theta0=0.005, Lg=45.0, mu=0.1, c=0.0026),
                                  dict(eps0=0.5, theta0=-0.012, Lg=5.0, mu=0.1, c=0.0026)])
def test_differences_shrink_with_the_angles(case):
    d = [run(**case, scale=k)["peak_Fz_rel"] for k in (1.0, 0.5, 0.25)]
    assert d[0] > 1e-3  # a real small-angle difference to begin with
    for a, b in zip(d, d[1:]):
        assert b / a == pytest.approx(0.5, abs=0.1)
