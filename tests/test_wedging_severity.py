"""Tests of rcc_opt.model.wedging: Hertz contact (Harris 1966) and Whitney (1982) Table 1."""

import numpy as np
import pytest

from rcc_opt.model.wedging import (
    LBF_TO_N_PAPER,
    PAPER_DELTA_FACTOR,
    TABLE1,
    TABLE1_INPUTS,
    hertz_coefficients,
    hertz_point_contact,
    wedging_severity,
)

STEEL = {"E": 207000.0, "nu": 0.3}
GEOMETRY = {k: TABLE1_INPUTS[k] for k in ("mu", "r", "R", "beta", "theta")}
FZ_TABLE = LBF_TO_N_PAPER * np.array(TABLE1["Fz_lbf"])  # the paper's conversion, 4.45 N/lbf


def e_star(E, nu):
    """Contact modulus of two equal bodies, E* = E / (2 (1 - nu^2))."""
    return E / (2.0 * (1.0 - nu**2))


# --- Harris procedure against closed-form Hertz (exact: tolerance at round-off) -------------

@pytest.mark.parametrize("Q", [1.0, 37.5, 1000.0])
@pytest.mark.parametrize("Rs", [0.5, 6.35, 100.0])
def test_sphere_on_flat_matches_closed_form_hertz(Q, Rs):
    out = hertz_point_contact(Q, 1.0 / Rs, 1.0 / Rs, 0.0, 0.0, **STEEL)
    Es = e_star(**STEEL)
    delta = (9.0 * Q**2 / (16.0 * Es**2 * Rs)) ** (1.0 / 3.0)
    a = (3.0 * Q * Rs / (4.0 * Es)) ** (1.0 / 3.0)
    assert out["F_rho"] == pytest.approx(0.0, abs=1e-15)
    assert out["delta"] == pytest.approx(delta, rel=1e-12)
    assert out["a"] == pytest.approx(a, rel=1e-12)
    assert out["b"] == pytest.approx(a, rel=1e-12)
    assert out["p_max"] == pytest.approx(3.0 * Q / (2.0 * np.pi * a**2), rel=1e-12)


def test_two_spheres_use_the_combined_radius():
    R1, R2, Q = 4.0, 12.0, 250.0
    Rr = R1 * R2 / (R1 + R2)
    out = hertz_point_contact(Q, 1 / R1, 1 / R1, 1 / R2, 1 / R2, E=70000.0, nu=0.33)
    Es = e_star(70000.0, 0.33)
    assert out["delta"] == pytest.approx((9 * Q**2 / (16 * Es**2 * Rr)) ** (1 / 3), rel=1e-12)


def test_crossed_equal_cylinders_are_a_sphere_on_flat():
    # The plane pairing matters: crossed cylinders (1/R, 0) x (0, 1/R) give F(rho) = 0 and a
    # circular contact equal to a sphere of radius R on a flat.
    Rc, Q = 5.0, 80.0
    out = hertz_point_contact(Q, 1 / Rc, 0.0, 0.0, 1 / Rc, **STEEL)
    sphere = hertz_point_contact(Q, 1 / Rc, 1 / Rc, 0.0, 0.0, **STEEL)
    assert out["delta"] == pytest.approx(sphere["delta"], rel=1e-12)


def test_parallel_cylinders_are_rejected_as_line_contact():
    with pytest.raises(ValueError, match="line contact"):
        hertz_point_contact(10.0, 1 / 5.0, 0.0, 1 / 5.0, 0.0, **STEEL)


def test_concave_body_tighter_than_convex_is_rejected():
    with pytest.raises(ValueError, match="do not form a point contact"):
        hertz_point_contact(10.0, 1 / 6.4, 1 / 0.06, -1 / 6.35, 0.0, **STEEL)


def test_harris_steel_constants_in_newton_mm():
    # Harris: for steel a = 0.0236 a* (Q/S)^(1/3), delta = 2.79e-4 delta* Q^(2/3) S^(1/3)
    # (constants printed to 3 figures, hence rel=2e-3).
    Q = 500.0
    out = hertz_point_contact(Q, 1 / 3.0, 1 / 3.0, 1 / 20.0, -1 / 3.2, **STEEL)
    S = out["sum_rho"]
    assert out["a"] == pytest.approx(0.0236 * out["a_star"] * (Q / S) ** (1 / 3), rel=2e-3)
    assert out["delta"] == pytest.approx(
        2.79e-4 * out["delta_star"] * Q ** (2 / 3) * S ** (1 / 3), rel=2e-3)


# --- elliptic-integral coefficients -------------------------------------------------------

@pytest.mark.parametrize("F", [1e-6, 0.1, 0.5, 0.9, 0.99, 0.9995, 0.99998, 1 - 1e-9])
def test_coefficients_solve_the_elliptic_equation(F):
    special = pytest.importorskip("scipy.special")
    c = hertz_coefficients(F)
    k = c["kappa"]
    K = special.ellipkm1(1.0 / k**2)  # K(m) with 1 - m = 1/kappa^2
    E = special.ellipe(1.0 - 1.0 / k**2)
    assert c["K"] == pytest.approx(K, rel=1e-12)
    assert c["E"] == pytest.approx(E, rel=1e-12)
    # 1 - F(rho) = 2 (K - E) / ((kappa^2 - 1) E); compare 1 - F, not F, near F = 1.
    assert 2 * (K - E) / ((k**2 - 1) * E) == pytest.approx(1.0 - F, rel=1e-7)
    assert c["a_star"] == pytest.approx((2 * k**2 * E / np.pi) ** (1 / 3), rel=1e-12)
    assert c["b_star"] == pytest.approx((2 * E / (np.pi * k)) ** (1 / 3), rel=1e-12)
    assert c["delta_star"] == pytest.approx(
        2 * K / np.pi * (np.pi / (2 * k**2 * E)) ** (1 / 3), rel=1e-12)


def test_coefficients_are_monotone_and_vectorised():
    F = np.array([0.0, 0.3, 0.6, 0.9, 0.99, 0.9999])
    c = hertz_coefficients(F)
    assert c["kappa"][0] == 1.0 and c["a_star"][0] == pytest.approx(1.0, rel=1e-14)
    assert np.all(np.diff(c["kappa"]) > 0)
    assert np.all(np.diff(c["a_star"]) > 0)
    assert np.all(np.diff(c["b_star"]) < 0)
    assert np.all(np.diff(c["delta_star"]) < 0)
    for i, f in enumerate(F):
        assert hertz_coefficients(f)["kappa"] == pytest.approx(c["kappa"][i], rel=1e-13)


@pytest.mark.parametrize("bad", [-0.1, 1.0, np.nan])
def test_coefficients_reject_bad_curvature_difference(bad):
    with pytest.raises(ValueError, match=r"F\(rho\) must lie in \[0, 1\)"):
        hertz_coefficients(bad)


# --- scaling --------------------------------------------------------------------------------

def test_approach_scales_as_load_to_two_thirds():
    Fz = np.array([10.0, 50.0, 100.0, 500.0, 1000.0, 1e4])
    out = wedging_severity(Fz, **GEOMETRY)
    ratio = out["Q"] / out["Q"][0]
    np.testing.assert_allclose(out["delta"] / out["delta"][0], ratio ** (2 / 3), rtol=1e-12)
    np.testing.assert_allclose(out["a"] / out["a"][0], ratio ** (1 / 3), rtol=1e-12)
    np.testing.assert_allclose(out["p_max"] / out["p_max"][0], ratio ** (1 / 3), rtol=1e-12)


def test_table1_delta_column_follows_load_to_two_thirds():
    # A property of the paper's data: theta * Delta follows Q^(2/3) within 1.1 %
    # (the delta column itself only within 3.5 %: two of its cells disagree with Delta).
    Q = np.array(TABLE1["Fz_lbf"])
    shape = (Q / Q[0]) ** (2 / 3)
    Delta = np.array(TABLE1["Delta_mm"])
    delta = np.array(TABLE1["delta_mm"])
    np.testing.assert_allclose(Delta / Delta[0], shape, rtol=1.1e-2)
    np.testing.assert_allclose(delta / delta[0], shape, rtol=3.5e-2)


def test_advance_is_approach_over_tilt():
    out = wedging_severity([100.0, 2000.0], **GEOMETRY)
    np.testing.assert_allclose(out["Delta"], out["delta"] / GEOMETRY["theta"], rtol=1e-15)


def test_scalar_input_gives_floats():
    out = wedging_severity(100.0, **GEOMETRY)
    assert isinstance(out["delta"], float) and isinstance(out["Q"], float)


# --- contact load [85]-[87] -----------------------------------------------------------------

def test_contact_load_exact_and_approximate():
    Fz, mu, theta = 300.0, 0.2, 5e-3
    g = dict(GEOMETRY, mu=mu, theta=theta)
    approx = wedging_severity(Fz, **g)["Q"]
    exact = wedging_severity(Fz, exact_q=True, **g)["Q"]
    assert approx == pytest.approx(Fz / (2 * mu), rel=1e-15)  # [87]
    assert exact == pytest.approx(Fz / (2 * (mu + theta / 2)), rel=1e-15)  # [85], [86]
    # the approximation overestimates Q by a relative theta / (2 mu)
    assert approx / exact - 1 == pytest.approx(theta / (2 * mu), rel=1e-12)


@pytest.mark.parametrize("theta", [1e-3, 1e-5, 1e-8])
def test_contact_load_tends_to_fz_over_two_mu_for_small_tilt(theta):
    g = dict(GEOMETRY, theta=theta)
    exact = wedging_severity(1000.0, exact_q=True, **g)["Q"]
    assert exact == pytest.approx(1000.0 / (2 * g["mu"]), rel=theta / (2 * g["mu"]) * 1.01)
    assert exact != pytest.approx(1000.0 / (2 * g["mu"]), rel=theta / (2 * g["mu"]) * 0.9)


# --- Table 1 --------------------------------------------------------------------------------

def test_table1_printed_q_cells_are_eq87_with_4p45_newton_per_lbf():
    out = wedging_severity(FZ_TABLE, **GEOMETRY, **STEEL)
    for Q_paper, Q in zip(TABLE1["Q_N"], out["Q"]):
        if Q_paper is not None:
            assert Q == pytest.approx(Q_paper, rel=1e-12)


def test_table1_paper_calibration():
    # calibration="paper" (delta x 1.467): Delta column within 1 % on every row; delta
    # column within 3.5 % (rows 2 and 5 are the cells inconsistent with their Delta).
    out = wedging_severity(FZ_TABLE, **GEOMETRY, **STEEL, calibration="paper")
    np.testing.assert_allclose(out["Delta"], TABLE1["Delta_mm"], rtol=1.0e-2)
    np.testing.assert_allclose(out["delta"], TABLE1["delta_mm"], rtol=3.5e-2)
    rows_consistent = [0, 2, 3]
    np.testing.assert_allclose(out["delta"][rows_consistent],
                               np.array(TABLE1["delta_mm"])[rows_consistent], rtol=1.0e-2)


def test_table1_textbook_harris_is_factor_1p467_below_the_paper():
    out = wedging_severity(FZ_TABLE, **GEOMETRY, **STEEL, calibration="harris")
    ratio = np.array(TABLE1["Delta_mm"]) / out["Delta"]
    assert np.all(np.abs(ratio / PAPER_DELTA_FACTOR - 1) < 1.0e-2)
    assert out["F_rho"] == pytest.approx(0.99998, abs=1e-6)
    assert out["kappa"] == pytest.approx(844.5, rel=1e-3)


def test_paper_calibration_equals_a_softer_modulus():
    # delta ~ E^(-2/3): the factor 1.467 is an effective E = 207 GPa / 1.467^1.5 ~ 116.5 GPa.
    paper = wedging_severity(FZ_TABLE, **GEOMETRY, calibration="paper")
    soft = wedging_severity(FZ_TABLE, **GEOMETRY, E=207000.0 / PAPER_DELTA_FACTOR**1.5)
    np.testing.assert_allclose(paper["delta"], soft["delta"], rtol=1e-12)


def test_wedging_severity_rejects_bad_input():
    with pytest.raises(ValueError, match="calibration must be one of"):
        wedging_severity(10.0, **GEOMETRY, calibration="chart")
    with pytest.raises(ValueError, match="R > r"):
        wedging_severity(10.0, **dict(GEOMETRY, R=6.0))
    with pytest.raises(ValueError, match="Fz must be >= 0"):
        wedging_severity(-1.0, **GEOMETRY)
