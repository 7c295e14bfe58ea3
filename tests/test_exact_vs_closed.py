"""Closed forms (small angles, Whitney 1982) against the independent exact-geometry solver.

Criteria of the model issue: identical configuration sequences, l2 and l2' within 1 %, peak
F_z and peak normal force within 5 %, and differences that shrink in proportion as eps0 and
R - r (and with them the angles) are scaled down together: the remaining differences are the
small-angle approximation, of order theta/mu (EQUATIONS.md, "Exact geometry versus small angles").
"""
import itertools
from pathlib import Path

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
    ex = simulate_exact(**kw)
    return {**compare_case(evaluate_cases(**kw), 0, ex), "stop_reason": ex.stop_reason}


@pytest.fixture(scope="module")
def grid_rows():
    return [(g, run(**g)) for g in GRID]


def test_grid_covers_every_family(grid_rows):
    seqs = {s for _, row in grid_rows for s in row["sequence"].split(" | ")[0].split(" > ")}
    assert {"chamfer", "one_point_lip", "one_point_tip", "line", "two_point", "two_point_reverse",
            "free", "one_point_lip_far"} <= seqs


def test_exact_runs_reach_the_hole_depth(grid_rows):
    """Every grid case of the comparison is a full insertion, not an early stop."""
    for g, row in grid_rows:
        assert row["stop_reason"] == "depth", (g, row["stop_reason"])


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


@pytest.mark.parametrize("eps0, theta0, Lg", [(1.0, 0.005, 45.0), (0.8, -0.004, 5.0),
                                              (0.5, -0.012, 5.0), (1.2, 0.0, 0.3)])
def test_mirrored_errors_against_the_exact_solver(eps0, theta0, Lg):
    """The closed forms mirror-normalise (-eps0, -theta0) onto (eps0, theta0) and flip the signs
    back; the exact solver does not (it models both walls), so its history at (-eps0, -theta0)
    checks the flipped theta, F_x, M and the near/far contact forces, signs included."""
    from rcc_opt.model.cases import history

    cR = 0.0026 * R_PEG / (1 - 0.0026)
    kw = dict(r=R_PEG, R=R_PEG + cR, chamfer_width=2.0, chamfer_angle=np.radians(45), depth=40.0,
              mu=0.1, Kx=7.0, Kt=53000.0, Lg=Lg, eps0=-eps0, theta0=-theta0)
    ex, res = simulate_exact(**kw), evaluate_cases(**kw)
    assert ex.stop_reason == "depth"
    h = ex.history
    d = h["depth"].to_numpy()
    ends = np.array([b for s in ex.segments for b in s[1:]])
    keep = (d > 0.5) & (d < 39.5) & (np.abs(d[:, None] - ends[None, :]).min(axis=1) > 0.3)
    hc = history(res, 0, d[keep])
    assert len(hc) == keep.sum() > 100
    for ke, kc, tol in (("theta", "theta", 0.01), ("Fx", "F_x", 0.01), ("M", "M", 0.01),
                        ("Fz", "F_z", 0.05)):
        a, b = h[ke].to_numpy()[keep], hc[kc].to_numpy()
        scale = np.abs(a).max()
        assert np.abs(a - b).max() <= tol * scale, (ke, np.abs(a - b).max() / scale)
        big = np.abs(a) > 0.05 * scale
        assert (np.sign(a[big]) == np.sign(b[big])).all(), ke
    cols = ["f_near_lip", "f_near_tip", "f_far_lip", "f_far_tip"]
    scale = h[cols].to_numpy()[keep].max()
    for k in cols:
        assert np.abs(h[k].to_numpy()[keep] - hc[k].to_numpy()).max() <= 0.02 * scale, k
    if ex.theta2 is not None:
        assert res.theta2[0] == pytest.approx(ex.theta2, rel=0.01)  # the sign of [14] too


def test_small_angle_error_bound_over_design_supports():
    """Supports drawn over typical design bounds (K_x 1-100 N/mm, K_theta 5e3-5e5 N mm/rad,
    L_g 0-60 mm) and errors over a box: same sequences, the exact solver reaches the depth,
    and the peak-force differences stay within 2.5 max|theta|/mu (the small-angle error is of
    order theta/mu; the largest ratio seen in 30 draws of seed 1 was 1.94)."""
    rng = np.random.default_rng(1)
    worst_ratio = 0.0
    for _ in range(30):
        Kx = float(np.exp(rng.uniform(0, np.log(100))))
        Kt = float(np.exp(rng.uniform(np.log(5e3), np.log(5e5))))
        Lg, mu = float(rng.uniform(0, 60)), float(rng.choice([0.1, 0.2, 0.3]))
        c = float(rng.choice([0.0013, 0.0026]))
        kw = dict(r=R_PEG, R=R_PEG + c * R_PEG / (1 - c), chamfer_width=2.0,
                  chamfer_angle=np.radians(45), depth=40.0, mu=mu, Kx=Kx, Kt=Kt, Lg=Lg,
                  eps0=float(rng.uniform(-1.4, 1.4)), theta0=float(rng.uniform(-0.008, 0.008)))
        ex = simulate_exact(**kw)
        row = compare_case(evaluate_cases(**kw), 0, ex)
        assert ex.stop_reason == "depth" and row["same_sequence"], (kw, row["sequence"])
        bound = np.abs(ex.history["theta"]).max() / mu
        ratio = max(row["peak_Fz_rel"], row["peak_f_rel"]) / bound
        worst_ratio = max(worst_ratio, ratio)
        assert ratio <= 2.5, (kw, row)
    assert worst_ratio > 0.5  # the bound is not vacuous: some draws come near it


def test_exact_check_of_the_certified_worst_case():
    """design reports the certified worst case re-run with exact geometry (report, 'Certified
    worst case'); on design_paper the two agree closely."""
    from pathlib import Path

    from rcc_opt.design.solve import design
    from rcc_opt.spec import load_spec
    from rcc_opt.verify import exact_check

    r = design(load_spec(Path(__file__).resolve().parents[1] / "problems" / "design_paper.toml"))
    xc = exact_check(r.problem, r.support, r.worst.scenario)
    assert xc["same_sequence"] and xc["stop_reason"] == "depth"
    assert xc["peak_contact_force_closed_N"] == pytest.approx(r.objective, rel=1e-6)
    assert xc["peak_contact_force_rel"] < 0.01


def test_one_sided_transition_depth_counts_as_a_full_difference():
    from rcc_opt.verify import _rel

    assert _rel(None, None) is None and _rel(5.0, None) == 1.0 and _rel(None, 5.0) == 1.0
    assert _rel(5.0, 4.0) == pytest.approx(0.25)


def test_l2p_beyond_the_hole_on_both_sides_is_not_compared():
    """Where both two-point contacts would end below the hole (closed l2' 54.9 mm in a 42 mm
    hole on design_paper), l2' is not reached: its difference is None ("-"), not 0 (clipping
    both to the depth had printed a perfect agreement)."""
    from rcc_opt.evaluate import evaluate_spec
    from rcc_opt.spec import load_spec
    from rcc_opt.verify import verify_spec

    spec = load_spec(Path(__file__).resolve().parents[1] / "problems" / "design_paper.toml")
    ev = evaluate_spec(spec)
    rows = verify_spec(spec, ev)
    l2p = [c["l2p_mm"] for c in ev.record()["cases"]]
    beyond = [r for r, x in zip(rows, l2p) if x is not None and x > spec.depth]
    inside = [r for r, x in zip(rows, l2p) if x is not None and x < spec.depth]
    assert beyond and inside
    assert all(r["l2p_rel"] is None and r["l2_rel"] is not None for r in beyond)
    assert all(0 < r["l2p_rel"] < 1e-3 for r in inside)
