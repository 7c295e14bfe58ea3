"""Tests for rcc_opt.design.seed: the geometric-programme seed of the design NLP.

The GP objective is claimed to be an upper bound (errs high) on the exact worst-case peak force of
the closed-form model (rcc_opt.model.cases.evaluate_cases) over the error box.  These tests
compare it with that worst case on the box corners (and on a denser grid), at the seed and at
random designs that satisfy the GP's constraints.
"""
from __future__ import annotations

import copy
import itertools
import math
import time
from pathlib import Path

import numpy as np
import pytest

from rcc_opt.design.seed import (G_MM_S2, LG_FLOOR_MM, SeedResult, _bounds, bound_terms,
                                 payload_force, payload_sag, solve_seed, worst_corner)
from rcc_opt.model.cases import evaluate_cases
from rcc_opt.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]

# Whitney (1982) experiment (sec. 6): D = 12.705 mm, d = 12.672 mm, 2 mm x 45 deg chamfer,
# mu = 0.1, errors 1.35 mm and 0.5 deg; support ranges of the design study.
PAPER = {
    "peg": {"diameter": "12.672 mm"},
    "hole": {"diameter": "12.705 mm", "chamfer_width": "2 mm", "chamfer_angle": "45 deg",
             "depth": "42 mm"},
    "contact": {"friction": 0.1},
    "errors": {"lateral": "1.35 mm", "angular": "0.5 deg"},
    "support": {"lateral_stiffness": {"min": "1 N/mm", "max": "100 N/mm"},
                "angular_stiffness": {"min": "1e3 N*mm/rad", "max": "1e6 N*mm/rad"},
                "compliance_center": {"min": "0 mm", "max": "100 mm"}},
    "machine": {"max_insertion_force": "100 N"},
}
PAYLOAD = {"mass": "0.5 kg", "com_distance": "30 mm", "orientation": "90 deg"}
REL = 1e-6  # solver tolerance on "bound >= exact" where the bound is tight (chamfer term)


def spec_of(**edits):
    raw = copy.deepcopy(PAPER)
    for dotted, value in edits.items():
        *path, key = dotted.split("__")
        tbl = raw
        for p in path:
            tbl = tbl.setdefault(p, {})
        tbl[key] = value
    return parse_spec(raw)


def exact_worst(spec, Kx, Kt, Lg, n=2):
    """Exact worst case of the closed-form model: max peak contact / insertion force over an
    n x n grid of (eps0, theta0) (n = 2: the corners) times the friction, peg and hole corners,
    with the payload sag added for a load of either sign.  Also returns flags over all cases."""
    lat, ang = spec.lateral_error, spec.angular_error
    g = np.array(list(itertools.product(np.linspace(lat.lo, lat.hi, n),
                                        np.linspace(ang.lo, ang.hi, n), spec.friction,
                                        spec.peg_diameter, spec.hole_diameter)))
    dx, dth = payload_sag(spec, Kx, Kt, Lg) if spec.payload else (0.0, 0.0)
    res = [evaluate_cases(r=g[:, 3] / 2, R=g[:, 4] / 2, chamfer_width=spec.chamfer_width,
                          chamfer_angle=spec.chamfer_angle, depth=spec.depth, mu=g[:, 2], Kx=Kx,
                          Kt=Kt, Lg=Lg, eps0=g[:, 0] + sg * dx, theta0=g[:, 1] + sg * dth,
                          max_insertion_force=spec.max_insertion_force)
           for sg in (1.0, -1.0)]
    top = lambda x: float(np.max(np.nan_to_num(x, nan=-np.inf)))  # noqa: E731 (nan: not crossed)
    return {
        "contact": max(top(r.peak_contact_force) for r in res),
        "insertion": max(top(r.peak_insertion_force) for r in res),
        "wedging": any(r.wedging.any() for r in res),
        "crossed": all(r.chamfer_crossed.all() for r in res),
        "jamming": any(r.jamming.any() for r in res),
        "valid": all(r.model_valid.all() for r in res),
    }


def design(res: SeedResult):
    s = res.support
    return s["Kx_N_per_mm"], s["Ktheta_Nmm_per_rad"], s["Lg_mm"]


def inside(spec, res):
    Kx, Kt, Lg = design(res)
    tol = 1e-6
    return (spec.lateral_stiffness.contains(Kx, tol * spec.lateral_stiffness.hi)
            and spec.angular_stiffness.contains(Kt, tol * spec.angular_stiffness.hi)
            and max(spec.compliance_center.lo, LG_FLOOR_MM) * (1 - tol) <= Lg
            <= spec.compliance_center.hi * (1 + tol))


# --- the paper's case --------------------------------------------------------------------------

@pytest.mark.parametrize("objective, key, ratio_hi", [
    ("peak_contact_force", "contact", 1.10),
    ("peak_insertion_force", "insertion", 1.01),
])
def test_paper_case_seed_bounds_exact_worst_case(objective, key, ratio_hi):
    spec = spec_of(objective__minimize=objective)
    res = solve_seed(spec)
    assert res.status == "optimal" and res.feasible
    assert inside(spec, res)
    assert "L_g floored" in res.message  # the spec allows L_g = 0
    Kx, Kt, Lg = design(res)
    ex = exact_worst(spec, Kx, Kt, Lg)
    ratio = res.objective / ex[key]
    print(f"paper case {objective}: GP {res.objective:.4f} N, exact {ex[key]:.4f} N, "
          f"ratio {ratio:.4f}, seed {res.support}, {res.time_s * 1e3:.1f} ms")
    # documented direction: the GP errs high (upper bound), and not by much here
    assert 1 - REL <= ratio <= ratio_hi
    # a denser grid does not find a worse case than the corners bound
    assert res.objective >= exact_worst(spec, Kx, Kt, Lg, n=9)[key] * (1 - REL)
    # the seed satisfies the success conditions of the exact model
    assert ex["crossed"] and not ex["wedging"] and not ex["jamming"] and ex["valid"]
    # the objective is the largest phase bound of the chosen kind
    assert res.objective == pytest.approx(max(v for k, v in res.terms.items() if k.endswith(key)))


def test_whitney_support_fixed_is_an_upper_bound():
    """All three support values fixed (Whitney's Model 4B RCC, L_g = 45 mm): the GP is a pure
    evaluation; exact peaks are 20.4 N contact and 9.34 N insertion (EQUATIONS.md)."""
    spec = spec_of(support__lateral_stiffness="7 N/mm",
                   support__angular_stiffness="53000 N*mm/rad",
                   support__compliance_center="45 mm", errors__angular="0 deg")
    res = solve_seed(spec)
    assert res.feasible and design(res) == pytest.approx((7.0, 53000.0, 45.0))
    ex = exact_worst(spec, 7.0, 53000.0, 45.0)
    assert ex["contact"] == pytest.approx(20.4, abs=0.05)
    assert ex["insertion"] == pytest.approx(9.34, abs=0.01)
    ratio = res.objective / ex["contact"]
    print(f"Whitney support: GP {res.objective:.3f} N, exact {ex['contact']:.3f} N, ratio {ratio:.3f}")
    assert 1.0 <= ratio <= 1.5
    assert res.terms["chamfer_insertion"] >= ex["insertion"]


# --- payload -----------------------------------------------------------------------------------

def test_payload_forces_and_sag_sign():
    spec = spec_of(payload=dict(PAYLOAD))
    W = 0.5 * G_MM_S2 / 1000.0  # kg * mm/s^2 -> N
    assert payload_force(spec) == pytest.approx(W) and W == pytest.approx(4.903, abs=1e-3)
    acc = spec_of(payload={"mass": "0.5 kg", "com_distance": "30 mm",
                           "lateral_acceleration": "2 m/s^2"})
    assert payload_force(acc) == pytest.approx(1.0)
    # force F at a above the centre: centre moves F/Kx, tilt F a/Kt (top toward F), and the tip,
    # Lg below the centre, moves back: x_tip = U - Lg theta [1]
    dx, dth = payload_sag(spec, 10.0, 1e4, 20.0)
    assert dth == pytest.approx(W * 30.0 / 1e4)
    assert dx == pytest.approx(W / 10.0 - 20.0 * dth)
    assert payload_sag(spec_of(), 10.0, 1e4, 20.0) == (0.0, 0.0)


def test_payload_makes_optimal_kx_interior():
    """A soft support sags out of the chamfer: 0.5 kg at 90 deg needs K_x >= W / (w + cR - e0)."""
    spec = spec_of(payload=dict(PAYLOAD))
    res = solve_seed(spec)
    assert res.status == "optimal" and res.feasible and inside(spec, res)
    Kx, Kt, Lg = design(res)
    wc = worst_corner(spec)
    kx_min = wc.F / (wc.w_cross - wc.e0)
    assert 1.5 < Kx < 90.0  # strictly inside [1, 100]
    assert Kx == pytest.approx(kx_min, rel=1e-3)
    assert "chamfer_crossing" in res.message.split("active:")[1]
    assert 1e3 * 1.5 < Kt < 1e6 / 1.5  # the tilt F a/K_theta forbids the softest K_theta
    ex = exact_worst(spec, Kx, Kt, Lg)
    ratio = res.objective / ex["contact"]
    print(f"payload case: GP {res.objective:.3f} N, exact {ex['contact']:.3f} N, ratio {ratio:.3f}, "
          f"seed {res.support}")
    assert ex["crossed"] and not ex["wedging"]
    assert 1.0 <= ratio <= 1.5
    # the paper's seed (K_x = 1 N/mm) would not cross the chamfer with this payload
    assert not exact_worst(spec, 1.0, Kt, Lg)["crossed"]


# --- infeasible specs ---------------------------------------------------------------------------

def test_lateral_error_beyond_chamfer_is_infeasible():
    res = solve_seed(spec_of(errors__lateral="2.5 mm"))
    assert not res.feasible and res.status == "infeasible"
    assert "chamfer_crossing" in res.message
    assert math.isnan(res.objective) and res.terms == {}
    assert set(res.support) == {"Kx_N_per_mm", "Ktheta_Nmm_per_rad", "Lg_mm"}


def test_payload_with_too_soft_range_names_chamfer():
    """Diagnosis by re-solving: K_x <= 5 N/mm cannot hold the 0.5 kg payload on the chamfer."""
    res = solve_seed(spec_of(payload=dict(PAYLOAD),
                             support__lateral_stiffness={"min": "1 N/mm", "max": "5 N/mm"}))
    assert not res.feasible and res.status == "infeasible"
    assert res.message.startswith("infeasible: chamfer_crossing")
    assert "no_wedging" not in res.message


@pytest.mark.parametrize("edits, name", [
    ({"errors__angular": "2 deg"}, "no_wedging"),  # t0 = 0.035 > c/mu = 0.026
    ({"limits": {"max_contact_force": "1 N"}}, "contact_force_limit"),
    ({"machine__max_insertion_force": "1 N"}, "machine_force"),
])
def test_infeasible_names_the_constraint(edits, name):
    res = solve_seed(spec_of(**edits))
    assert not res.feasible
    assert name in res.message


# --- the bound direction at other designs ------------------------------------------------------

def test_bound_errs_high_at_random_feasible_designs():
    """At random designs that satisfy the GP's constraints, for random specs (friction and peg
    tolerance bands, chamfer angles, errors, payloads), every GP bound >= the exact worst case."""
    rng = np.random.default_rng(7)
    ratios = []
    while len(ratios) < 40:
        mu = rng.uniform(0.05, 0.25)
        edits = {"contact__friction": {"min": mu, "max": mu * rng.uniform(1.0, 1.5)},
                 "errors__lateral": f"{rng.uniform(0.2, 2.2)} mm",
                 "errors__angular": f"{rng.uniform(0.0, 1.2)} deg",
                 "hole__chamfer_angle": f"{rng.uniform(25, 70)} deg",
                 "peg__diameter": {"min": "12.662 mm", "max": "12.672 mm"}}
        if rng.random() < 0.4:
            edits["payload"] = {"mass": f"{rng.uniform(0.05, 1.0)} kg",
                                "com_distance": f"{rng.uniform(0, 60)} mm",
                                "orientation": f"{rng.uniform(0, 180)} deg"}
        spec = spec_of(**edits)
        Kx, Kt, Lg = 10 ** rng.uniform(0, 2), 10 ** rng.uniform(3, 6), rng.uniform(0, 60)
        terms, cons = _bounds(worst_corner(spec), Kx, Kt, max(Lg, LG_FLOOR_MM))
        if not all(lhs is None or lhs <= rhs for n, items in cons.items() if n != "machine_force"
                   for lhs, rhs in items):
            continue
        ex = exact_worst(spec, Kx, Kt, max(Lg, LG_FLOOR_MM), n=3)
        assert ex["crossed"] and not ex["wedging"], (edits, Kx, Kt, Lg)
        b = bound_terms(spec, Kx, Kt, Lg)
        bc = max(v for k, v in b.items() if k.endswith("contact"))
        bi = max(v for k, v in b.items() if k.endswith("insertion"))
        ratios.append((bc / ex["contact"], bi / ex["insertion"]))
    r = np.array(ratios)
    print(f"random designs: contact ratio {r[:, 0].min():.3f}-{r[:, 0].max():.3f}, "
          f"insertion {r[:, 1].min():.3f}-{r[:, 1].max():.3f}")
    assert r.min() >= 1 - REL  # the documented direction: never below the exact worst case
    # loose mainly where K_x L_g^2 >> K_theta (1/Dd <= 1/K_theta, chamfer term); typically tight
    assert float(np.median(r)) <= 1.2 and r.max() <= 4.0


# --- API details --------------------------------------------------------------------------------

def test_fixed_zero_compliance_center_is_floored():
    res = solve_seed(spec_of(support__compliance_center="0 mm"))
    assert res.feasible and design(res)[2] == pytest.approx(LG_FLOOR_MM)
    assert "floored" in res.message


def test_result_is_frozen_and_documents_direction():
    res = solve_seed(spec_of())
    with pytest.raises(Exception):
        res.objective = 0.0  # type: ignore[misc]
    assert res.bound.startswith("upper bound") and "errs high" in res.bound


def test_resolve_is_fast():
    spec = spec_of()
    solve_seed(spec)  # compile this problem structure once
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        res = solve_seed(spec)
        times.append(time.perf_counter() - t0)
    print(f"re-solve times, ms: {[round(t * 1e3, 1) for t in times]}")
    assert res.feasible and float(np.median(times)) < 0.05


def test_parametrised_gps_are_one_per_thread():
    """A cached GP is set, then solved: threads each get their own, so concurrent seeds of one
    structure (a Dask worker running designs in threads) cannot solve with each other's numbers,
    and a seed solved in a thread is the one solved here."""
    import threading

    from rcc_opt.design import seed as seed_mod

    spec = spec_of()
    here = solve_seed(spec)
    mine = dict(seed_mod._cache())
    got = []

    def other():
        got.append((solve_seed(spec), dict(seed_mod._cache())))

    t = threading.Thread(target=other)
    t.start()
    t.join()
    (there, theirs), = got
    assert theirs and set(theirs) <= set(mine)  # here: also the GPs of earlier tests
    assert all(mine[k] is not theirs[k] for k in theirs)
    # a GP's first solve and its re-solves are the same solve (a fresh Clarabel solver each
    # time, warm_start=False): the seed does not depend on what was solved before
    assert there.support == here.support and there.objective == here.objective


def test_a_seed_does_not_depend_on_what_was_solved_before():
    """Bitwise the same seed from a fresh GP, after another spec of the same structure set other
    parameters on it, and when solved again (with cvxpy's default warm start the re-solves went
    to the previous Clarabel solver updated with new data, and the seed's L_g moved by 2e-6 mm,
    the design of design_uncertain by one ULP between `design` and `report problems/`)."""
    from rcc_opt.design import seed as seed_mod
    from rcc_opt.spec import load_spec

    u = load_spec(ROOT / "problems" / "design_uncertain.toml")
    seed_mod._cache().clear()
    first = solve_seed(u)
    again = solve_seed(u)
    solve_seed(load_spec(ROOT / "problems" / "design_paper.toml"))
    after_other = solve_seed(u)
    for r in (again, after_other):
        assert r.support == first.support and r.objective == first.objective


def test_an_inaccurate_seed_value_is_still_the_bound_at_its_support():
    """The report says of an optimal_inaccurate seed that its value is the bound evaluated at
    the seed's support (so an upper bound there): the phase bounds recomputed in floats at that
    support give the same value (problems/design_paper.toml ends AlmostSolved on its corner)."""
    from rcc_opt.spec import load_spec

    spec = load_spec(ROOT / "problems" / "design_paper.toml")
    res = solve_seed(spec)
    assert res.status in ("optimal", "optimal_inaccurate") and res.feasible
    s = res.support
    terms, _ = _bounds(worst_corner(spec), s["Kx_N_per_mm"], s["Ktheta_Nmm_per_rad"], s["Lg_mm"])
    bound = max(v for n, v in terms.items() if n.endswith("contact") and v is not None)
    assert res.objective == pytest.approx(bound, rel=1e-12)
