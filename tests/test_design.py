"""Robust design: optimality against brute force, certification, seed direction, CLI contract."""
import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rcc_opt.design.brute import brute_force
from rcc_opt.design.problem import build_problem
from rcc_opt.design.nlp import FORCE_BACKOFF
from rcc_opt.design.solve import design
from rcc_opt.design.worst import certify, violated
from rcc_opt.spec import load_spec
from specs import (NO_SUPPORT_SPEC, PAPER_BOUNDS, assert_same_cases, case_arrays, design_toml,
                   widened_spec)

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted(p for p in (ROOT / "problems").glob("design_*.toml") if "infeasible" not in p.name)


@pytest.fixture(scope="module")
def results():
    return {p.stem: design(load_spec(p)) for p in SPECS}


def test_there_are_at_least_six_design_specs():
    assert len(SPECS) >= 6


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_design_is_certified_and_beats_brute_force(results, path):
    r = results[path.stem]
    assert r.status == "optimal", r.message
    assert not violated(r.worst.margins)
    assert r.worst.grid == "41x41" and r.worst.n >= 41 * 41
    pb = build_problem(load_spec(path))
    x, cert = brute_force(pb, n=17, keep=3, zooms=3, screen_grid=5)
    assert cert is not None
    # at least as good as the grid search (same certification), within 0.5 %
    assert r.objective <= cert.value * 1.005, (r.support, x, r.objective, cert.value)


@pytest.mark.parametrize("name", [p.stem for p in SPECS])
def test_no_better_feasible_neighbour(results, name):
    """Perturb the optimum within its bounds: no feasible neighbour is better beyond tolerance."""
    r = results[name]
    pb = r.problem
    rng = np.random.default_rng(7)
    feasible = 0
    for _ in range(12):
        x = {}
        for v, val in r.support.items():
            lo, hi = pb.bounds[v]
            if lo == hi:
                x[v] = lo
            elif v == "Lg":
                x[v] = float(np.clip(val + rng.normal(0, 0.03 * (hi - lo)), lo, hi))
            else:
                x[v] = float(np.clip(val * np.exp(rng.normal(0, 0.05)), lo, hi))
        c = certify(pb, x)
        if not violated(c.margins):
            feasible += 1
            assert c.value >= r.objective * (1 - 1e-3), (x, c.value, r.objective)
    assert feasible >= 2, f"only {feasible} of 12 neighbours feasible: the test checked too little"


def test_seed_bounds_the_nlp_from_above(results):
    """The GP seed's objective is an upper bound on the closed-form worst case at the seed
    support (documented in seed.py), and the NLP improves on the seed support."""
    seeded = 0
    for name, r in results.items():
        s = r.seed
        if s.get("support_internal") is None:
            continue
        seeded += 1
        exact_at_seed = certify(r.problem, s["support_internal"]).value
        assert s["objective"] >= exact_at_seed * (1 - 1e-6), name
        assert r.objective <= exact_at_seed * (1 + 1e-6), name
    assert seeded == len(results)  # every design spec here has a feasible GP seed


def test_payload_optimum_is_interior(results):
    r = results["design_horizontal_payload"]
    lo, hi = r.problem.bounds["Kx"]
    assert lo * 1.01 < r.support["Kx"] < hi * 0.99
    act = [c["name"] for c in r.constraints if c["active"]]
    assert "chamfer_crossed" in act


def test_no_rcc_costs_force(results):
    assert results["design_no_rcc"].objective > results["design_paper"].objective * 1.5


def test_infeasible_spec_names_the_constraint():
    r = design(load_spec(ROOT / "problems" / "design_infeasible.toml"))
    assert r.status == "infeasible"
    assert r.constraints[0]["name"] == "chamfer_crossed"
    assert "2.5 mm" in r.message and "chamfer width 2 mm" in r.message


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "rcc_opt", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def test_cli_design_contract(tmp_path):
    out = tmp_path / "d"
    p = _cli("design", str(ROOT / "problems" / "design_paper.toml"), "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads((out / "design.json").read_text())
    assert set(doc) >= {"status", "support", "objective", "worst_case", "constraints", "seed",
                        "solver", "certification", "spec_sha256", "version"}
    assert set(doc["support"]) == {"Kx_N_per_mm", "Ktheta_Nmm_per_rad", "Lg_mm"}
    assert set(doc["objective"]) == {"name", "value", "unit"}
    assert set(doc["worst_case"]) >= {"eps0_mm", "theta0_rad", "mu", "clearance_ratio",
                                      "peak_contact_force_N", "peak_insertion_force_N",
                                      "configurations"}
    for c in doc["constraints"]:
        assert set(c) >= {"name", "margin", "unit", "active", "sensitivity"}
    assert set(doc["seed"]) >= {"support", "objective", "status", "time_s"}
    assert set(doc["solver"]) >= {"status", "iterations", "outer_iterations", "scenarios", "time_s"}
    assert set(doc["certification"]) >= {"grid", "worst_peak_contact_force_N", "violations"}
    assert doc["status"] == "optimal" and doc["certification"]["violations"] == []
    assert doc["spec_sha256"] == load_spec(ROOT / "problems" / "design_paper.toml").sha256
    xc = doc["exact_check"]
    assert set(xc) == {"same_sequence", "sequence", "stop_reason", "peak_contact_force_closed_N",
                       "peak_contact_force_exact_N", "peak_contact_force_rel",
                       "peak_insertion_force_closed_N", "peak_insertion_force_exact_N",
                       "peak_insertion_force_rel", "warning"}
    assert xc["stop_reason"] == "depth" and xc["warning"] is None
    assert xc["peak_contact_force_closed_N"] == pytest.approx(
        doc["worst_case"]["peak_contact_force_N"], rel=1e-9)
    assert xc["peak_contact_force_rel"] < 0.01
    assert "warning" not in p.stdout


def test_cli_design_exit_codes(tmp_path):
    p = _cli("design", str(ROOT / "problems" / "design_infeasible.toml"), "--out", str(tmp_path / "i"),
             cwd=tmp_path)
    assert p.returncode == 3
    assert json.loads((tmp_path / "i" / "design.json").read_text())["status"] == "infeasible"
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "problems" / "design_paper.toml").read_text().replace(
        'chamfer_angle = "45 deg"', 'chamfer_angle = "95 deg"'))
    p = _cli("design", str(bad), "--out", str(tmp_path / "b"), cwd=tmp_path)
    assert p.returncode == 2
    assert "hole.chamfer_angle" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "b").exists()


def test_insertion_force_objective_and_limits():
    base = load_spec(ROOT / "problems" / "design_paper.toml")
    spec = base.with_value("objective.minimize", "peak_insertion_force")
    r = design(spec)
    assert r.status == "optimal"
    res = r.problem.evaluate(r.support, r.problem.grid_scenarios(41))
    assert r.objective >= np.nanmax(res.peak_insertion_force) - 1e-9
    # a contact-force limit below what any support can reach: infeasible, with the constraint
    tight = base.with_value("limits.max_contact_force", "0.5 N")
    r2 = design(tight)
    assert r2.status == "infeasible", r2.message
    assert "contact_force_limit" in r2.message


def test_infeasible_force_limit_names_the_least_force_found_and_the_fix():
    base = load_spec(ROOT / "problems" / "design_paper.toml")
    free = design(base)  # the least worst-case peak contact force, no limit
    r = design(base.with_value("limits.max_contact_force", "1 N"))
    assert r.status == "infeasible" and r.support is None and r.objective is None
    assert "meets contact_force_limit (limits.max_contact_force = 1 N)" in r.message, r.message
    fix = float(re.search(r"raise limits.max_contact_force to at least ([0-9.]+) N",
                          r.message).group(1))
    assert free.objective <= fix <= free.objective * (1 + 1e-3)  # rounded up: it admits it
    m = {c["name"]: c["margin"] for c in r.constraints}
    # the margins are the certification's at the design without the limit: 1 N - 2.058 N
    assert m["contact_force_limit"] == pytest.approx(1.0 - free.objective, rel=1e-6)
    assert all(v >= -1e-9 for k, v in m.items() if k != "contact_force_limit")
    assert r.worst.value == pytest.approx(free.objective, rel=1e-9)
    rel = r.solver["relaxed"]
    assert rel["limits"] == ["limits.max_contact_force"] and rel["status"] == "optimal"
    assert rel["value"] == pytest.approx(free.objective, rel=1e-9)
    # the worst case and margins are the original spec's certification at that support
    x = {"Kx": rel["support"]["Kx_N_per_mm"], "Kt": rel["support"]["Ktheta_Nmm_per_rad"],
         "Lg": rel["support"]["Lg_mm"]}
    assert r.worst.margins == certify(r.problem, x).margins
    # without the explanation: the search's own verdict at its least-violated support; the
    # explained verdict keeps that search's solver record
    r3 = design(base.with_value("limits.max_contact_force", "1 N"), explain=False)
    assert r3.status == "infeasible" and "least-violated design found" in r3.message
    assert "relaxed" not in r3.solver
    assert {k: v for k, v in r.solver.items() if k not in ("relaxed", "time_s")} == {
        k: v for k, v in r3.solver.items() if k != "time_s"}
    # the machine's force: the least worst-case peak insertion force found
    least = design(base.with_value("objective.minimize", "peak_insertion_force"))
    r2 = design(base.with_value("machine.max_insertion_force", "0.5 N"))
    assert r2.status == "infeasible"
    fix2 = float(re.search(r"machine.max_insertion_force to at least ([0-9.]+) N",
                           r2.message).group(1))
    assert least.objective <= fix2 <= least.objective * (1 + 1e-3)
    m2 = {c["name"]: c["margin"] for c in r2.constraints}
    assert m2["insertion_force"] == pytest.approx(0.5 - least.objective, rel=1e-6)
    # its worst case is the spec's objective (contact force) at that design, not the insertion
    # force the relaxed design minimised
    s2 = r2.solver["relaxed"]["support"]
    c2 = certify(r2.problem, {"Kx": s2["Kx_N_per_mm"], "Kt": s2["Ktheta_Nmm_per_rad"],
                              "Lg": s2["Lg_mm"]})
    assert r2.worst.value == pytest.approx(c2.value, rel=1e-12)
    assert abs(r2.worst.value - r2.solver["relaxed"]["value"]) > 0.1


def test_a_force_limit_is_explained_beside_other_violations_and_together(monkeypatch):
    import rcc_opt.design.solve as solve

    # a payload: the search's least-violated support also fails the chamfer condition, while
    # the design without the contact-force limit meets it
    hp = load_spec(ROOT / "problems" / "design_horizontal_payload.toml")
    r = design(hp.with_value("limits.max_contact_force", "17 N"))
    free = design(hp)
    assert r.status == "infeasible" and "relaxed" in r.solver, r.message
    assert f"found is {free.objective:.5g} N" in r.message, (r.message, free.objective)
    # both limits too tight: when no single limit explains it (faked: each relaxed alone
    # "fails"), both are relaxed together and each gets its fix
    both = load_spec(ROOT / "problems" / "design_paper.toml").with_value(
        "machine.max_insertion_force", "1.3 N").with_value("limits.max_contact_force", "1.5 N")
    real = solve._design

    def single_fails(s, **kw):
        out = real(s, **kw)
        one_off = (s.max_contact_force is None) != (s.max_insertion_force > 1e5)
        return dataclasses.replace(out, status="failed") if one_off else out

    monkeypatch.setattr(solve, "_design", single_fails)
    r = design(both)
    assert r.status == "infeasible" and "together" in r.message, r.message
    assert r.solver["relaxed"]["limits"] == ["limits.max_contact_force",
                                             "machine.max_insertion_force"]
    need = {n: lim - r.worst.margins[n][0] for n, lim in (("contact_force_limit", 1.5),
                                                           ("insertion_force", 1.3))}
    for key, n in (("limits.max_contact_force", "contact_force_limit"),
                   ("machine.max_insertion_force", "insertion_force")):
        fix = float(re.search(key + r" to at least ([0-9.]+) N", r.message).group(1))
        assert need[n] <= fix <= need[n] * (1 + 1e-3)
    # a relaxed design that fails another constraint on the original spec (faked: its
    # certification finds a wedge) explains nothing
    monkeypatch.setattr(solve, "_design", real)
    cert = solve.certify

    def wedged(pb, x, n=41):
        w = cert(pb, x, n)
        return dataclasses.replace(w, margins={**w.margins, "no_wedging": (-0.01, 0)})

    monkeypatch.setattr(solve, "certify", wedged)
    r = design(hp.with_value("limits.max_contact_force", "17 N"))
    assert r.status == "infeasible" and "relaxed" not in r.solver, r.message
    monkeypatch.setattr(solve, "certify", cert)
    # and when no relaxed design is certified, the search's own verdict stands
    monkeypatch.setattr(solve, "_design", lambda s, **kw: (
        dataclasses.replace(real(s, **kw), status="failed")
        if s.max_contact_force is None or s.max_insertion_force > 1e5 else real(s, **kw)))
    r = design(both)
    assert r.status == "infeasible" and "least-violated design found" in r.message
    assert "relaxed" not in r.solver


def test_an_infeasible_verdict_the_relaxed_design_refutes_is_designed_again(monkeypatch):
    import rcc_opt.design.solve as solve

    base = load_spec(ROOT / "problems" / "design_paper.toml")
    wrong = solve._design(base.with_value("limits.max_contact_force", "1 N"), n_grid=41,
                          progress=None, warm_start=None, use_seed=True)
    assert wrong.status == "infeasible"
    spec = base.with_value("limits.max_contact_force", "2.1 N")  # 2.058 N is reachable
    real, calls = solve._design, []

    def fake(s, *, always, **kw):  # the search says "infeasible" for the 2.1 N spec
        calls.append((s.max_contact_force, kw["warm_start"]))
        if s.max_contact_force == 2.1 and (always or len(calls) == 1):
            return dataclasses.replace(wrong, problem=build_problem(s))
        return real(s, **kw)

    monkeypatch.setattr(solve, "_design", lambda s, **kw: fake(s, always=False, **kw))
    r = design(spec)
    # the design without the limit meets 2.1 N, so the spec is designed again from it
    assert [c[0] for c in calls] == [2.1, None, 2.1] and calls[2][1] is not None
    assert r.status == "optimal" and not violated(certify(r.problem, r.support).margins)
    assert r.objective <= 2.1
    calls.clear()
    monkeypatch.setattr(solve, "_design", lambda s, **kw: fake(s, always=True, **kw))
    r = design(spec)  # and if that search too says infeasible, the search failed
    assert r.status == "failed" and "meets every constraint" in r.message, r.message
    assert r.support is not None and not violated(certify(r.problem, r.support).margins)


def test_force_direction_error_limits_compliance_centre():
    base = load_spec(ROOT / "problems" / "design_paper.toml")
    free = design(base)
    spec = base.with_value("machine.force_direction_error", "20 deg")
    r = design(spec)
    # [69]: tan(phi) = 1/(L_g/r - 2 mu) >= tan(20 deg) -> L_g <= r (2 mu + cot 20 deg) = 18.7 mm
    r_min = min(rr for rr, _ in r.problem.radii)
    lmax = r_min * (2 * 0.1 + 1 / np.tan(np.radians(20)))
    assert free.support["Lg"] > lmax  # the limit binds
    assert r.status == "optimal"
    assert r.support["Lg"] <= lmax * (1 + 1e-6)
    assert r.worst.margins["force_direction"][0] >= -1e-9
    assert r.objective >= free.objective * (1 - 1e-3)
    # with L_g confined to 60-100 mm no support slides at 7 deg: infeasible before solving
    far = load_spec(ROOT / "problems" / "design_no_rcc.toml").with_value(
        "machine.force_direction_error", "7 deg")
    r3 = design(far)
    assert r3.status == "infeasible" and r3.constraints[0]["name"] == "force_direction"


@pytest.mark.parametrize("name", ["design_uncertain", "design_loose_fit"])
def test_working_set_solution_solves_the_full_nlp(name):
    """DesignNLP.solve gives IPOPT only the rows near binding; its answer must be the answer
    of the NLP with every row (same objective, every row feasible, zero multipliers off-set)."""
    from rcc_opt.design.nlp import DesignNLP, identify_templates
    from rcc_opt.design.screen import midpoint
    from rcc_opt.design.worst import evaluate_worst

    pb = build_problem(load_spec(ROOT / "problems" / f"{name}.toml"))
    sc = pb.corner_scenarios()
    x = midpoint(pb)
    tpl = identify_templates(pb, x, sc)
    nlp = DesignNLP(pb, sc, tpl, scale=evaluate_worst(pb, x, sc).value)
    sol = nlp.solve(x)
    assert sol.success and sol.max_violation <= 1e-8
    lbg, ubg = np.array(nlp.lbg), np.array(nlp.ubg)
    everything = nlp._solver(np.ones(len(lbg), bool))
    z0 = nlp.z_of(x, nlp.start_t(x) * 1.01 + 1e-6)
    full = everything(x0=z0, p=nlp.p_all, lbx=nlp.lbx, ubx=nlp.ubx, lbg=lbg, ubg=ubg)
    assert everything.stats()["success"]
    assert sol.objective == pytest.approx(float(full["f"]) * nlp.scale, rel=1e-6)
    z, lam = nlp._last
    g = np.array(nlp.gfun(z, nlp.p_all)).ravel()
    slack = np.minimum(g - lbg, ubg - g)
    assert np.all(np.abs(lam[slack > 1e-4]) < 1e-6)  # inactive rows carry no multiplier
    assert np.count_nonzero(lam) < len(lam) // 2  # exact zeros: rows left out of the set


@pytest.mark.parametrize("name, change", [
    ("design_paper", {}), ("design_uncertain", {}), ("design_tight_fit", {}),
    ("design_horizontal_payload", {}),
    ("design_paper", {"max_contact_force": 3.0, "objective": "peak_insertion_force"})])
def test_nlp_rows_are_the_numeric_models_values(name, change):
    """The NLP's rows at a support on its own templates (nlp.rows_function, one map call per
    template) give the numeric model's worst force per scenario and its peak insertion and
    contact forces over the limits, each scenario's objective rows attributed to it."""
    from rcc_opt.design.nlp import DesignNLP, identify_templates
    from rcc_opt.design.screen import midpoint, support_grid

    spec = dataclasses.replace(load_spec(ROOT / "problems" / f"{name}.toml"), **change)
    pb = build_problem(spec)
    assert (pb.max_contact_force is not None) == ("max_contact_force" in change)
    grid = support_grid(pb, 3)
    sc = pb.corner_scenarios()
    checked = []
    for x in [midpoint(pb)] + [{v: float(grid[v][i]) for v in grid} for i in (0, 13, 26)]:
        res = pb.evaluate(x, sc)
        if not res.model_valid.all() or not res.chamfer_crossed.all():
            continue
        nlp = DesignNLP(pb, sc, identify_templates(pb, x, sc), scale=7.0)
        g, name_of = nlp.g_at(x), np.array(nlp.gname)
        assert set(name_of) >= {"objective", "insertion_force", "no_wedging", "model_validity"}
        for kind, (lo, hi) in {"objective": (0, np.inf),
                               "insertion_force": (-np.inf, 1 - FORCE_BACKOFF),
                               "no_wedging": (0, np.inf)}.items():
            assert np.all(np.array(nlp.lbg)[name_of == kind] == lo), kind
            assert np.all(np.array(nlp.ubg)[name_of == kind] == hi), kind
        # t = 0: an objective row is -F / scale; the largest of a scenario is its peak force
        obj = pb.objective_values(res)
        for j in range(len(sc)):
            mine = (name_of == "objective") & (nlp.gscen == j)
            assert mine.any()
            assert -g[mine].min() * 7.0 == pytest.approx(obj[j], rel=1e-9, abs=1e-12)
        Fz = g[name_of == "insertion_force"].max() * pb.max_insertion_force
        assert Fz == pytest.approx(np.max(res.peak_insertion_force), rel=1e-9)
        if pb.max_contact_force is not None:
            fc = g[name_of == "contact_force_limit"].max() * pb.max_contact_force
            assert fc == pytest.approx(np.max(res.peak_contact_force), rel=1e-9)
        checked.append(x)
    assert len(checked) >= 3


def test_line_search_only_accepts_feasible_improvements():
    from rcc_opt.design.solve import _line_search
    from rcc_opt.design.screen import midpoint
    from rcc_opt.design.worst import evaluate_worst

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    sc = pb.corner_scenarios()
    x = midpoint(pb)
    fx = evaluate_worst(pb, x, sc).value
    for xn in ({"Kx": 1.0, "Kt": 5000.0, "Lg": 21.0}, {"Kx": 100.0, "Kt": 1e6, "Lg": 100.0}):
        step = _line_search(pb, x, xn, fx, sc)
        if step is not None:
            s, f, a = step
            w = evaluate_worst(pb, s, sc)
            assert w.value == pytest.approx(f) and f < fx and not violated(w.margins)
            assert 0 < a < 1
    # a step toward a better region is taken in part; one toward a worse is refused
    assert _line_search(pb, x, {"Kx": 1.0, "Kt": 5000.0, "Lg": 21.0}, fx, sc) is not None
    assert _line_search(pb, x, {"Kx": 100.0, "Kt": 1e6, "Lg": 100.0}, fx, sc) is None


def test_evaluation_memo_is_keyed_by_support_and_scenarios():
    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    sc = pb.corner_scenarios()
    x = {"Kx": 2.0, "Kt": 2e4, "Lg": 30.0}
    a = pb.evaluate(x, sc)
    assert pb.evaluate(dict(x), sc) is a
    b = pb.evaluate({**x, "Lg": 31.0}, sc)
    assert b is not a and not np.allclose(a.peak_contact_force, b.peak_contact_force)
    c = pb.evaluate(x, sc.take(np.arange(len(sc) - 1)))
    assert c is not a and len(c.peak_contact_force) == len(sc) - 1



@pytest.mark.parametrize("name", ["design_paper", "design_uncertain",
                                  "design_horizontal_payload"])
def test_the_screen_gives_each_start_its_own_evaluation(name):
    """design_starts evaluates the named starts in the screen's vectorised call, and a run's
    first evaluation is its start's rows of it (RobustProblem.prime): those rows must be
    bitwise the results of evaluating the start alone, for every start, every field."""
    from rcc_opt.design.screen import midpoint
    from rcc_opt.design.starts import design_starts

    pb = build_problem(load_spec(ROOT / "problems" / f"{name}.toml"))
    mid = midpoint(pb)
    warm = {"Kx": mid["Kx"] * 1.7, "Kt": mid["Kt"] / 2.3, "Lg": mid["Lg"] * 0.9}
    seed = {"Kx": mid["Kx"] / 3.1, "Kt": mid["Kt"] * 1.9, "Lg": mid["Lg"] * 1.1}
    evaluated = {}
    starts = design_starts(pb, seed, warm, evaluated)
    assert [n for n, _ in starts][:3] == ["warm start", "seed", "bound midpoint"]
    # (an edge point, where one is found, is primed from the evaluation that found it)
    assert set(evaluated) == {n for n, _ in starts}
    assert len(starts) == 5 + sum(n in ("edge point", "dip point", "boundary point")
                                  for n, _ in starts)
    sc = pb.corner_scenarios()
    for n, x in starts:
        assert_same_cases(pb._evaluate(x["Kx"], x["Kt"], x["Lg"], sc), evaluated[n], n)
    # the screen picks the grid points of one evaluation of the whole grid on every corner
    from rcc_opt.design.screen import SCREEN_GRID, _screen, robust_value, support_grid
    from rcc_opt.design.starts import _distinct_lg

    for change in ({}, {"max_insertion_force": 1e-3}):  # the second: nothing feasible
        p2 = build_problem(dataclasses.replace(pb.spec, **change))
        grid = support_grid(p2, SCREEN_GRID)
        w, m = robust_value(p2, grid, sc)
        order = np.argsort(np.where(m >= 0, w, np.inf)) if (m >= 0).any() else np.argsort(-m)
        assert (m >= 0).any() != bool(change)
        ws, ms, _, _ = _screen(p2, grid, [], sc)  # split in two on design_uncertain
        assert np.array_equal(ms >= 0, m >= 0)
        assert np.array_equal(np.where(ms >= 0, ws, np.inf), np.where(m >= 0, w, np.inf))
        picks = [x for n, x in design_starts(p2, seed, warm) if n.startswith("grid point")]
        assert picks == _distinct_lg(p2, grid, order, 2) and len(picks) == 2
    # the box search's polished scenario is memoised from the polish's own evaluation: bitwise
    # the evaluation of that scenario alone
    from rcc_opt.design.worst import search_worst

    calls = []
    real = pb._evaluate
    object.__setattr__(pb, "_evaluate", lambda *a: calls.append(1) or real(*a))
    w, extra = search_worst(pb, mid, 11)
    object.__delattr__(pb, "_evaluate")
    assert len(extra) == 1 or violated(w.margins)
    if len(extra) == 1:
        assert len(calls) == 3  # the grid and two polish rounds: the polished point not again
        memo = pb.evaluate(mid, extra)
        alone = case_arrays(pb._evaluate(mid["Kx"], mid["Kt"], mid["Lg"], extra))
        assert all(np.array_equal(a, case_arrays(memo)[k], equal_nan=True)
                   for k, a in alone.items())
    # primed, the run's first evaluation is that object, and it is the support's own
    x = starts[3][1]
    pb.prime(x, sc, evaluated[starts[3][0]])
    assert pb.evaluate(dict(x), sc) is evaluated[starts[3][0]]
    assert pb.evaluate(starts[4][1], sc) is not evaluated[starts[3][0]]

def test_built_nlps_die_with_their_problem():
    """A finished design leaves its problem (and the solutions its NLPs found) behind, and the
    shared cache of built NLPs stays bounded (a study of many designs in one worker must not
    accumulate old NLPs)."""
    import gc
    import weakref

    from rcc_opt.design import nlp as nlp_mod

    spec = load_spec(ROOT / "problems" / "design_paper.toml")
    r = design(spec)
    assert r.problem._nlps, "the design built NLPs"
    assert nlp_mod._nlps()
    ref = weakref.ref(r.problem)
    del r
    gc.collect()
    assert ref() is None
    for k in range(nlp_mod.NLP_SHARED_SIZE + 5):  # other structures push the oldest out
        pb = dataclasses.replace(build_problem(spec), max_insertion_force=100.0 + k)
        sc = pb.corner_scenarios()
        x = {"Kx": 7.0, "Kt": 53000.0, "Lg": 45.0}
        nlp_mod.DesignNLP(pb, sc, nlp_mod.identify_templates(pb, x, sc), 1.0)
    assert len(nlp_mod._nlps()) == nlp_mod.NLP_SHARED_SIZE


def test_shared_nlps_only_between_problems_of_one_structure():
    """A built NLP is shared by problems whose graph constants agree (here: another lateral
    error, which enters as scenario data), never by one with another constant in its graph
    (the machine's force, a support bound); the solutions found stay with their problem."""
    from rcc_opt.design.nlp import DesignNLP, identify_templates

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    x = {"Kx": 7.0, "Kt": 53000.0, "Lg": 45.0}
    sc = pb.corner_scenarios()
    tpl = identify_templates(pb, x, sc)

    def built(p):  # the same scenarios and templates on another problem
        return DesignNLP(p, sc, tpl, 1.0)

    a = built(pb)
    lo, hi = pb.lateral
    same = built(dataclasses.replace(pb, lateral=(lo, 0.9 * hi)))
    assert same.gfun is a.gfun and same._solvers is a._solvers
    assert same._solved is not a._solved  # per problem
    a.solve(x)
    assert a._solved and not same._solved
    for other in (dataclasses.replace(pb, max_insertion_force=pb.max_insertion_force / 2),
                  dataclasses.replace(pb, bounds={**pb.bounds, "Lg": (0.0, 80.0)})):
        b = built(other)
        assert b.gfun is not a.gfun
        # and the graph holds the new constant: the insertion-force rows scale with 1 / F_max
        ga, gb = a.g_at(x), b.g_at(x)
        rows = np.array(a.gname) == "insertion_force"
        if other.max_insertion_force != pb.max_insertion_force:
            assert np.allclose(gb[rows], 2 * ga[rows])
    # another thread has its own cache (a solver's stats are read after its call)
    import threading

    got = []
    t = threading.Thread(target=lambda: got.append(built(pb).gfun))
    t.start()
    t.join()
    assert got and got[0] is not a.gfun and built(pb).gfun is a.gfun


def _perturbed_problems(pb):
    """(field, problem) pairs: ``pb`` with one field of RobustProblem changed, every field."""
    lo, hi = pb.mu
    (r0, R0), *rest = pb.radii
    b = pb.bounds
    out = [
        ("bounds Lg", {"bounds": {**b, "Lg": (b["Lg"][0], 0.8 * b["Lg"][1])}}),
        ("bounds Kx", {"bounds": {**b, "Kx": (2.0 * b["Kx"][0], b["Kx"][1])}}),
        ("bounds Kt fixed", {"bounds": {**b, "Kt": (53000.0, 53000.0)}}),
        ("lateral", {"lateral": (pb.lateral[0], 0.9 * pb.lateral[1])}),
        ("angular", {"angular": (pb.angular[0], 2.0 * pb.angular[1])}),
        ("mu both", {"mu": (0.9 * lo, 1.5 * hi)}),
        ("mu low", {"mu": (0.5 * lo, hi)}),
        ("radii r", {"radii": ((r0 * (1 + 1e-5), R0), *rest)}),
        ("radii R", {"radii": ((r0, R0 * (1 + 1e-4)), *rest)}),
        ("w", {"w": 1.1 * pb.w}), ("alpha", {"alpha": 1.1 * pb.alpha}),
        ("depth", {"depth": 0.7 * pb.depth}),
        ("max_insertion_force", {"max_insertion_force": 0.6 * pb.max_insertion_force}),
        ("max_contact_force", {"max_contact_force": 50.0}),
        ("force_direction_error", {"force_direction_error": 0.03}),
        ("objective", {"objective": "peak_insertion_force"}),
        ("payload_force", {"payload_force": 2.0}),
        ("payload_arm", {"payload_force": 2.0, "payload_arm": 40.0}),
        ("notes", {"notes": ("another note",)}),
        ("tilt_rows", {"tilt_rows": True}),
    ]
    fields = {f.name for f in dataclasses.fields(pb) if f.init} - {"spec"}
    assert fields <= {k for _, kw in out for k in kw}, "a field of RobustProblem is not perturbed"
    return [(name, dataclasses.replace(pb, **kw)) for name, kw in out]


def test_every_problem_field_shares_an_nlp_only_when_it_is_the_same():
    """Sharing never changes an NLP: for every field of RobustProblem, the NLP that a problem
    with that field changed gets after the original problem filled the cache is the NLP built
    for it from scratch (rows, bounds, values at several supports), and the error box, which
    enters through the scenario data only, does share the built NLP."""
    from rcc_opt.design.nlp import DesignNLP, clear_nlp_cache, identify_templates

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    x = {"Kx": 7.0, "Kt": 53000.0, "Lg": 45.0}
    sc = pb.corner_scenarios()
    tpl = identify_templates(pb, x, sc)
    xs = [x, {"Kx": 2.0, "Kt": 53000.0, "Lg": 5.0}, {"Kx": 50.0, "Kt": 53000.0, "Lg": 20.0}]

    def summary(n):
        return (n.names, n.Lref, n.gname, list(n.lbx), list(n.ubx), list(n.lbg), list(n.ubg),
                [n.g_at(y).tolist() for y in xs])

    shared_with = {}
    for name, other in _perturbed_problems(pb):
        clear_nlp_cache()
        fresh = summary(DesignNLP(other, sc, tpl, 1.0))
        clear_nlp_cache()
        first = DesignNLP(pb, sc, tpl, 1.0)
        got = DesignNLP(other, sc, tpl, 1.0)
        assert summary(got) == fresh, name
        shared_with[name] = got.gfun is first.gfun
    assert shared_with["lateral"] and shared_with["angular"] and shared_with["notes"]
    for name in ("w", "alpha", "depth", "max_insertion_force", "max_contact_force", "objective",
                 "payload_force", "payload_arm", "bounds Lg", "bounds Kx", "bounds Kt fixed",
                 "mu both", "radii r", "tilt_rows"):
        assert not shared_with[name], name  # each of these is a constant of the graph


@pytest.mark.parametrize("name", ["design_paper", "design_uncertain"])
def test_design_with_shared_nlps_equals_a_fresh_one(monkeypatch, name, tmp_path):
    """A design whose NLPs and IPOPT solvers come from the shared cache (built by an earlier
    design of the spec, or of a spec with another lateral error: a study's neighbour) is bitwise
    the design with every NLP built anew, and it builds fewer solvers."""
    import casadi as ca

    from rcc_opt.design.nlp import clear_nlp_cache

    built = []
    real = ca.nlpsol
    monkeypatch.setattr(ca, "nlpsol", lambda *a, **k: built.append(1) or real(*a, **k))
    text = (ROOT / "problems" / f"{name}.toml").read_text()
    spec = load_spec(ROOT / "problems" / f"{name}.toml")
    other = tmp_path / "other.toml"  # the same structure: only the lateral error differs
    lateral = re.search(r'(?m)^lateral = "([0-9.]+) mm"$', text)
    other.write_text(text.replace(lateral.group(0),
                                  f'lateral = "{0.95 * float(lateral.group(1))} mm"'))
    neighbour = load_spec(other)
    design(spec)  # every other cache (templates, GP seed, units) warm
    design(neighbour)
    clear_nlp_cache()
    built.clear()
    fresh = design(spec)
    n_fresh = len(built)
    built.clear()
    shared = design(spec)
    assert n_fresh > 0 and not built  # every NLP and solver came from the cache
    assert shared.support == fresh.support and shared.objective == fresh.objective
    assert shared.history == fresh.history
    assert shared.solver["iterations"] == fresh.solver["iterations"]
    clear_nlp_cache()
    built.clear()
    alone = design(neighbour)
    n_alone = len(built)
    clear_nlp_cache()
    design(spec)
    built.clear()
    after = design(neighbour)  # NLPs of spec's design in the cache
    assert len(built) < n_alone, "the neighbour took none of the spec's NLPs"
    assert after.support == alone.support and after.objective == alone.objective
    assert after.history == alone.history


@pytest.mark.parametrize("shortcut", ["join paths", "reuse NLP solutions"])
def test_multistart_shortcuts_give_the_same_design(monkeypatch, results, shortcut):
    """Two shortcuts of the multi-start: a start that reaches a point of an earlier start's path
    returns that path's result, and an NLP already solved (same templates and scenarios, no
    trust radius) returns its solution when that is no worse than the start.  Without either,
    the design is the same."""
    import rcc_opt.design.nlp as nlp_mod
    import rcc_opt.design.solve as solve

    r = results["design_uncertain"]
    if shortcut == "join paths":
        assert any(e.get("joined") for e in r.history)  # the shortcut is taken on this spec
        monkeypatch.setattr(solve, "_same_support", lambda *a, **k: False)
    else:
        real = nlp_mod.DesignNLP.solve

        def forgetful(self, start, radius=np.inf, **kw):
            self._solved.clear()
            return real(self, start, radius, **kw)

        monkeypatch.setattr(nlp_mod.DesignNLP, "solve", forgetful)
    r2 = design(load_spec(ROOT / "problems" / "design_uncertain.toml"))
    if shortcut == "join paths":
        assert not any(e.get("joined") for e in r2.history)
    assert r2.status == r.status == "optimal"
    assert r2.objective == pytest.approx(r.objective, rel=1e-6)
    for v in ("Kx", "Kt", "Lg"):
        assert r2.support[v] == pytest.approx(r.support[v], rel=1e-4, abs=1e-6)


def test_a_solved_nlp_returns_its_solution_without_ipopt(monkeypatch):
    """An NLP that converged once (no trust radius) answers a later solve from a start no better
    than its solution with that solution, without an IPOPT call; from a better start, or inside
    a trust region, IPOPT runs."""
    from rcc_opt.design.nlp import DesignNLP, identify_templates
    from rcc_opt.design.screen import midpoint
    from rcc_opt.design.worst import evaluate_worst

    pb = build_problem(load_spec(ROOT / "problems" / "design_uncertain.toml"))
    sc = pb.corner_scenarios()
    x = midpoint(pb)
    tpl = identify_templates(pb, x, sc)
    nlp = DesignNLP(pb, sc, tpl, scale=evaluate_worst(pb, x, sc).value)
    first = nlp.solve(x)
    assert first.success and first.iterations > 0
    calls = []
    real = nlp._solver

    def counting(*a, **kw):
        calls.append(a)
        return real(*a, **kw)

    monkeypatch.setattr(nlp, "_solver", counting)
    # another NLP object on the same templates, scenarios and problem, with another scale
    again = DesignNLP(pb, sc, tpl, scale=2.0 * nlp.scale)
    monkeypatch.setattr(again, "_solver", counting)
    worse = {**x, "Kx": x["Kx"] * 1.3}
    assert again.start_t(worse) * again.scale > first.objective
    second = again.solve(worse)
    assert not calls and second.iterations == 0 and second.success
    assert second.objective == first.objective and second.support == first.support
    # and it is this NLP's solution: its objective at that support (to IPOPT's tolerance on
    # the epigraph rows, 5e-7 relative here), every row met
    assert again.start_t(second.support) * again.scale == pytest.approx(second.objective,
                                                                         rel=1e-5)
    g = again.g_at(second.support) + again.isobj * again.start_t(second.support)
    assert np.all(g >= np.array(again.lbg) - 1e-6) and np.all(g <= np.array(again.ubg) + 1e-6)
    assert np.array_equal(np.asarray(second.d_scenarios), np.asarray(first.d_scenarios))
    again.solve(worse, radius=0.1)  # a trust region: IPOPT runs
    assert calls
    calls.clear()
    # a start better than the stored solution (the NLP need not be convex): IPOPT runs
    pb2 = build_problem(load_spec(ROOT / "problems" / "design_uncertain.toml"))
    nlp2 = DesignNLP(pb2, sc, tpl, scale=nlp.scale)
    nlp2._solved[(nlp2.pval.tobytes(), FORCE_BACKOFF)] = dataclasses.replace(first, support=x)  # a worse one
    assert nlp2.start_t(x) > nlp2.start_t(first.support)
    monkeypatch.setattr(nlp2, "_solver", counting)
    third = nlp2.solve(first.support)
    assert calls and third.objective == pytest.approx(first.objective, rel=1e-6)


def test_a_design_result_pickles_without_the_problem_caches(results):
    """The command line computes the design in a child process and pickles it back: the
    problem's caches (CasADi objects in the NLP solutions) are left out and rebuilt on use."""
    import pickle

    from rcc_opt.design.worst import evaluate_worst

    r = results["design_uncertain"]
    assert r.problem._memo and r.problem._nlps  # the design filled them
    back = pickle.loads(pickle.dumps(r))
    pb = back.problem
    assert pb == r.problem and not pb._memo and not pb._nlps
    assert (back.status, back.objective, back.support) == (r.status, r.objective, r.support)
    assert back.constraints == r.constraints and back.sensitivities == r.sensitivities
    w = evaluate_worst(pb, back.support, pb.corner_scenarios())
    assert w.value == evaluate_worst(r.problem, r.support, r.problem.corner_scenarios()).value
    assert pb._memo  # the cache works again after unpickling


def test_a_design_frees_its_problem_without_the_cycle_collector():
    """A finished design holds no reference cycle through its problem: the NLP solutions the
    problem stores keep the NLP's graph, not the DesignNLP that points back at the problem
    (with the cycle, 20 of 40 designs' problems, 2 MB each, stayed alive in a study's loop)."""
    import gc
    import weakref

    spec = load_spec(ROOT / "problems" / "design_uncertain.toml")
    gc.collect()
    gc.disable()
    try:
        r = design(spec)
        assert r.problem._nlps  # solutions were stored
        ref = weakref.ref(r.problem)
        del r
        assert ref() is None
    finally:
        gc.enable()


def test_never_optimal_when_ipopt_did_not_converge(monkeypatch):
    """If no IPOPT solve converges, the design may be certified but is not called optimal."""
    import dataclasses

    import rcc_opt.design.nlp as nlp_mod

    real = nlp_mod.DesignNLP.solve

    def unconverged(self, start, radius=np.inf, **kw):
        return dataclasses.replace(real(self, start, radius, **kw), success=False,
                                   status="Maximum_Iterations_Exceeded")

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", unconverged)
    r = design(load_spec(ROOT / "problems" / "design_paper.toml"))
    assert r.status != "optimal"
    assert r.status == "failed" and "not converge" in r.message


@pytest.mark.parametrize("first_failure", [2, 3, 6])
def test_optimal_only_on_a_converged_final_solve(monkeypatch, first_failure):
    """Solves converge until the k-th, then none does (IPOPT stopping early mid-design): the
    design is "optimal" only if the solve that ended its exchange loop converged."""
    import dataclasses

    import rcc_opt.design.nlp as nlp_mod

    real = nlp_mod.DesignNLP.solve
    calls = []

    def flaky(self, start, radius=np.inf, **kw):
        sol = real(self, start, radius, **kw)
        calls.append(sol)
        if len(calls) >= first_failure:
            sol = dataclasses.replace(sol, success=False, status="Maximum_Iterations_Exceeded")
        return sol

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", flaky)
    r = design(load_spec(ROOT / "problems" / "design_uncertain.toml"))
    assert len(calls) >= first_failure  # the failure did happen
    assert r.status in ("optimal", "failed")
    if r.status == "optimal":
        assert r.solver["status"] != "Maximum_Iterations_Exceeded"
        # the design is the answer of one of the solves that converged (a later solve that
        # failed may only have confirmed it), never of a failed one
        good = calls[:first_failure - 1]
        assert any(all(c.support[v] == r.support[v] for v in ("Kx", "Kt", "Lg")) for c in good)
    else:
        assert "not converge" in r.message or "violations" in r.message


def test_an_acceptable_level_stop_is_not_converged(monkeypatch):
    """CasADi calls IPOPT's Solved_To_Acceptable_Level a success (a stall within acceptable_tol,
    with up to 1e-2 of constraint violation by default); rcc_opt does not.  Such a first try
    gets the exact-Hessian second try in phase 2, and a design whose every solve stopped there
    is not called optimal."""
    import rcc_opt.design.nlp as nlp_mod

    assert nlp_mod.converged({"success": True, "return_status": "Solve_Succeeded"})
    for st in ("Solved_To_Acceptable_Level", "Feasible_Point_Found"):
        assert not nlp_mod.converged({"success": True, "return_status": st})
    assert not nlp_mod.converged({"success": False, "return_status": "Solve_Succeeded"})

    real = nlp_mod.DesignNLP._solver
    spec = load_spec(ROOT / "problems" / "design_paper.toml")
    ref = design(spec)

    def acceptable(which):
        def _solver(self, rows, fallback=False, **kw):
            s = real(self, rows, fallback, **kw)
            if not which(fallback):
                return s

            class Stalled:  # the solve as IPOPT ran it, its stop reported as acceptable
                def __call__(self, **kw):
                    return s(**kw)

                def stats(self):
                    return dict(s.stats(), success=True, return_status="Solved_To_Acceptable_Level")
            return Stalled()
        return _solver

    solves = []
    real_solve = nlp_mod.DesignNLP.solve

    def record(self, start, radius=np.inf, **kw):
        solves.append(real_solve(self, start, radius, **kw))
        return solves[-1]

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", record)
    monkeypatch.setattr(nlp_mod.DesignNLP, "_solver", acceptable(lambda fb: not fb))
    r = design(spec)
    assert solves and not any(s.success for s in solves if s.fallbacks == 0)
    assert sum(s.fallbacks for s in solves) > 0  # the second tries ran, and converged
    assert r.status == "optimal" and r.solver["status"] == "Solve_Succeeded"
    assert r.objective == pytest.approx(ref.objective, rel=1e-6)  # the exact Hessian's answer
    solves.clear()
    monkeypatch.setattr(nlp_mod.DesignNLP, "_solver", acceptable(lambda fb: True))
    r = design(spec)
    assert r.status == "failed" and "not converge" in r.message
    assert r.solver["status"] == "Solved_To_Acceptable_Level"


def test_sensitivity_words_follow_the_sign(results):
    seen = set()
    for r in results.values():
        for s in r.sensitivities:
            seen.add(s["value"] < 0)
            assert ("saves" in s["text"]) == (s["value"] < 0) and str(abs(s["value"]))[:1] != "-"
    assert seen == {True, False}  # both words occur on the problems/ specs


def test_reused_nlp_solution_never_replaces_a_better_start():
    """An NLP on fixed templates can have two solutions (design_loose_fit's corner scenarios at
    these templates do); a re-solve from the better one must not return the stored worse one."""
    from rcc_opt.design.nlp import DesignNLP, identify_templates
    from rcc_opt.design.worst import evaluate_worst

    pb = build_problem(load_spec(ROOT / "problems" / "design_loose_fit.toml"))
    sc = pb.corner_scenarios()
    tpl = identify_templates(pb, {"Kx": 1.0, "Kt": 18803.015465431967, "Lg": 25.0}, sc)
    nlp = DesignNLP(pb, sc, tpl, 1.0)
    good = nlp.solve({"Kx": 1.0, "Kt": 5000.0, "Lg": 0.0}).support
    nlp._solved.clear()
    nlp.solve({"Kx": 3.1622776601683795, "Kt": 265914.7948472494, "Lg": 0.0})  # stored first
    again = nlp.solve(good)
    assert (evaluate_worst(pb, again.support, sc).value
            <= evaluate_worst(pb, good, sc).value * (1 + 1e-9))


# a random spec (fuzz seed 3, case 52) on which IPOPT's quasi-Newton solves all stopped at max_iter
# near a corner optimum (K_x and L_g on their bounds): before the exact-Hessian second try the
# design came out "failed" at 1.86915 N, 0.006 % above the optimum
STALL_SPEC = """
name = "lbfgs_stall"
[peg]
diameter = "15.812873263250964 mm"
[hole]
diameter = "15.828901625649376 mm"
chamfer_width = "2.1310942921971314 mm"
chamfer_angle = "53.51186474427557 deg"
depth = "10.478994700756918 mm"
[contact]
friction = 0.1226504813944854
[errors]
lateral = "1.4504228569021675 mm"
angular = "0.04701085645955264 deg"
""" + PAPER_BOUNDS


def test_an_acceptable_second_try_is_not_taken_nor_kept():
    """At the NLP: a first try stopped at its iteration limit and a second try stopped at the
    acceptable level.  The second try's answer is not taken (the first try's status stands),
    the solve is no success and its answer is not stored for later re-solves."""
    from rcc_opt.design.nlp import DesignNLP, identify_templates

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    sc = pb.corner_scenarios()
    x = {"Kx": 10.0, "Kt": 2e4, "Lg": 30.0}
    nlp = DesignNLP(pb, sc, identify_templates(pb, x, sc), scale=1.0)
    real = DesignNLP._solver

    class Reported:  # the solve as IPOPT ran it, its stop reported as `status`
        def __init__(self, s, status):
            self.s, self.status = s, status

        def __call__(self, **kw):
            return self.s(**kw)

        def stats(self):
            return dict(self.s.stats(), success=self.status != "Maximum_Iterations_Exceeded",
                        return_status=self.status)

    nlp._solver = lambda rows, fallback=False, **kw: Reported(
        real(nlp, rows, fallback, **kw),
        "Solved_To_Acceptable_Level" if fallback else "Maximum_Iterations_Exceeded")
    nlp._solved.clear()
    sol = nlp.solve(x)
    assert sol.fallbacks >= 1 and not sol.success
    assert sol.status == "Maximum_Iterations_Exceeded"  # the first try's, not the second's
    assert not nlp._solved  # nothing kept as a converged solution
    # both tries at the acceptable level (CasADi's success flag set on both): not kept either
    nlp._solver = lambda rows, fallback=False, **kw: Reported(real(nlp, rows, fallback, **kw),
                                                         "Solved_To_Acceptable_Level")
    sol = nlp.solve(x)
    assert sol.fallbacks >= 1 and not sol.success and not nlp._solved
    del nlp._solver
    good = nlp.solve(x)
    assert good.success and good.fallbacks == 0 and len(nlp._solved) == 1


def test_fallback_solve_reaches_the_corner_optimum_where_lbfgs_stalls(monkeypatch):
    import rcc_opt.design.nlp as nlp_mod

    real = nlp_mod.DesignNLP.solve
    sols = []

    def spy(self, start, radius=np.inf, **kw):
        sols.append(real(self, start, radius, **kw))
        return sols[-1]

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", spy)
    r = design_toml(STALL_SPEC)
    assert r.status == "optimal", r.message
    assert sum(s.fallbacks for s in sols) >= 1  # a second try is made here
    assert r.support["Kx"] == pytest.approx(1.0) and r.support["Lg"] == pytest.approx(100.0)
    # no support near the answer is better: K_theta on a fine line through it (K_x, L_g bound)
    pb = r.problem
    kts = r.support["Kt"] * np.exp(np.linspace(-0.05, 0.05, 41))
    vals = [certify(pb, {"Kx": 1.0, "Kt": float(k), "Lg": 100.0}).value for k in kts]
    assert r.objective <= min(vals) * (1 + 1e-6)
    assert r.objective < 1.86915  # the stalled answer


def test_fallback_answer_only_taken_when_it_converged(monkeypatch, request):
    """Cut the quasi-Newton try short (1 iteration) near an optimum: the exact-Hessian try
    converges and its answer is a success, no worse than the reference solve; if both are cut short, the solve
    reports no success."""
    import casadi as ca

    from rcc_opt.design.nlp import DesignNLP, clear_nlp_cache, identify_templates

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    sc = pb.corner_scenarios()
    x = {"Kx": 10.0, "Kt": 2e4, "Lg": 30.0}
    tpl = identify_templates(pb, x, sc)
    ref = DesignNLP(pb, sc, tpl, scale=1.0).solve(x)
    assert ref.success and ref.fallbacks == 0
    x0 = {v: ref.support[v] * 1.01 if v != "Lg" else ref.support[v] + 0.3 for v in ref.support}
    real = ca.nlpsol
    limit = {"limited-memory": 1, "exact": 200}

    def capped(name, solver, nlp, opts):
        opts = dict(opts, **{"ipopt.max_iter": limit[opts["ipopt.hessian_approximation"]]})
        return real(name, solver, nlp, opts)

    monkeypatch.setattr(ca, "nlpsol", capped)
    clear_nlp_cache()  # build the solvers again, with the capped options
    request.addfinalizer(clear_nlp_cache)  # and leave none of them to later tests
    pb._nlps.clear()
    sol = DesignNLP(pb, sc, tpl, scale=1.0).solve(x0)
    assert sol.success and sol.fallbacks >= 1, sol.status
    assert sol.objective <= ref.objective * (1 + 1e-6)  # no worse (the NLP is not convex)
    clear_nlp_cache()
    pb._nlps.clear()
    limit["exact"] = 1
    sol = DesignNLP(pb, sc, tpl, scale=1.0).solve(x0)
    assert not sol.success and sol.fallbacks >= 1


def test_spec_no_support_satisfies_is_infeasible_not_failed():
    from rcc_opt.design.screen import robust_value, support_grid

    r = design_toml(NO_SUPPORT_SPEC)
    assert r.status == "infeasible", r.message
    assert "violates chamfer_crossed by" in r.message
    assert any(c["name"] == "chamfer_crossed" and c["margin"] < 0 for c in r.constraints)
    # the NLPs stay bounded: no epigraph value below 0 N
    assert all(e["objective_nlp"] >= -1e-9 for e in r.history if "objective_nlp" in e)
    # and it is infeasible: no support of a 30 x 30 grid (K_theta fixed) is feasible on a
    # 15 x 15 grid of the box
    pb = r.problem
    _, marg = robust_value(pb, support_grid(pb, 30), pb.grid_scenarios(15))
    assert marg.max() < 0


# a random spec (benchmarks/fuzz_design.py --rich, seed 2, case 25): clearance band, payload,
# force-direction error and contact-force limit; the phase-2 runs ended with the wedging limit
# violated by 0.0075 mm (IPOPT locally infeasible once the box search added the violators), and
# a restoration run found the certified design, 38.66778 N.  The violations came from the NLP's
# no-wedging row q(l_w) >= 0, which admits a two-point interval wholly before l_w
# (tests/test_design_fuzzed.py, WEDGE_BEFORE_LW_SPEC); with q >= 0 on the whole lip interval
# the seed's run certifies the same design
THIN_SPEC = """
name = "thin_feasible_region"
[peg]
diameter = {min = "6.523624138083086 mm", max = "6.527308801298908 mm"}
[hole]
diameter = {min = "6.542988289467927 mm", max = "6.546672952683749 mm"}
chamfer_width = "1.16728542659205 mm"
chamfer_angle = "28.36515577470772 deg"
depth = "10.407857096306117 mm"
[contact]
friction = 0.13639185805600174
[errors]
lateral = "0.844118529261578 mm"
angular = "0.8819033676108147 deg"
""" + PAPER_BOUNDS + """\
force_direction_error = "1.9372708611206821 deg"
[payload]
mass = "0.1970271536486244 kg"
com_distance = "8.595294381737514 mm"
orientation = "82.08082491596083 deg"
[limits]
max_contact_force = "59.443679430521115 N"
"""


def test_a_thin_feasible_region_is_designed_and_certified():
    r = design_toml(THIN_SPEC)
    assert r.status == "optimal", r.message
    assert not r.solver["start"].startswith("restoration ")
    # the restoration's design; WEDGE_MARGIN moves the binding two-point onset 1e-7 mm deeper
    assert r.objective == pytest.approx(38.66778, rel=1e-5)
    assert not violated(r.worst.margins)
    # the certification is independent of the search: redo it
    c = certify(r.problem, r.support)
    assert not violated(c.margins) and c.value == pytest.approx(r.objective, rel=1e-9)
    # a finer certification grid agrees that the design is feasible
    assert not violated(certify(r.problem, r.support, 61).margins)


def _fake_phase2(pb, cert, info, best):
    """_phase2 with an exchange run that returns ``cert`` as its certification (at once)."""
    import rcc_opt.design.solve as S

    out = ({"Kx": 1.0, "Kt": 5e3, "Lg": cert.value}, None, None, cert, info)
    orig = S._exchange
    S._exchange = lambda *a, **k: out
    try:
        return S._phase2(pb, {}, None, [], 41, "x", best, [])
    finally:
        S._exchange = orig


def test_certified_design_beats_an_uncertified_one_and_converged_wins_ties():
    from rcc_opt.design.worst import Worst

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))

    def cert(value, margin):
        return Worst(value=value, index=0, scenario={}, margins={"no_wedging": (margin, 0)},
                     grid="41x41", n=1, wedging_exact=0)

    def run(value, margin, converged, best):
        return _fake_phase2(pb, cert(value, margin), {} if converged else {"not_converged": True},
                            best)

    b, done = run(10.0, -1.0, True, None)  # violates: not good
    assert not b[0] and not done
    b, done = run(12.0, 0.1, False, b)  # certified but stopped early: replaces the violating one
    assert b[2].value == 12.0 and not done
    b, done = run(13.0, 0.1, True, b)  # converged but worse: the better certified design stays,
    assert b[2].value == 12.0 and not done  # and the search goes on (the best is unconverged)
    b, done = run(12.0, 0.1, True, b)  # converged, equal: wins the tie, and the search ends
    assert b[0] and b[2].value == 12.0 and done
    b, done = run(14.0, -0.5, True, b)  # violating never replaces a certified design
    assert b[0] and b[2].value == 12.0


def test_less_violated_uncertified_design_is_kept():
    from rcc_opt.design.worst import Worst

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))

    def run(margin, best):
        return _fake_phase2(pb, Worst(value=1.0, index=0, scenario={},
                                      margins={"no_wedging": (margin, 0)}, grid="41x41", n=1,
                                      wedging_exact=0), {}, best)

    b, _ = run(-1.0, None)
    b, _ = run(-0.1, b)
    assert b[2].margins["no_wedging"][0] == -0.1
    b, _ = run(-0.5, b)
    assert b[2].margins["no_wedging"][0] == -0.1


# found by a review: rich fuzz seed 2 case 73 with the lateral error scaled by 0.996 has a
# certified design (K_x 68.59, K_theta 3.85e5, L_g 16.01: 83.26 N), but no start was feasible on
# the corners in phase 1 and the infeasible rule called it infeasible; restoration picks are
# feasible on the corners, so the search failed and the status must say so.  Its runs ended
# wedged (no_wedging violated by 1 mm at 67.78 N): the NLP's no-wedging row admitted a
# two-point interval wholly before l_w (WEDGE_BEFORE_LW_SPEC of tests/test_design_fuzzed.py).
# With the exact row the seed's run certifies 68.77 N (brute_force: 70.88 N)
SEARCH_FAILS_SPEC = """
name = "search_fails"
[peg]
diameter = {min = "27.00990104309586 mm", max = "27.01105626990435 mm"}
[hole]
diameter = {min = "27.02198934442962 mm", max = "27.023144571238113 mm"}
chamfer_width = "1.0669577656819185 mm"
chamfer_angle = "56.966448625615584 deg"
depth = "24.178411515901725 mm"
[contact]
friction = 0.28139409788006403
[errors]
lateral = {min = "-0.9794618518937012 mm", max = "1.044160892007065 mm"}
angular = {min = "-0.04583123253801772 deg", max = "0.006928900259458001 deg"}
""" + PAPER_BOUNDS + """\
force_direction_error = "2.5943668257250496 deg"
[payload]
mass = "0.3791797828398769 kg"
com_distance = "25.807076970819786 mm"
orientation = "146.48957834021567 deg"
[objective]
minimize = "peak_insertion_force"
"""


def test_spec_with_a_certified_design_is_never_called_infeasible():
    r = design_toml(SEARCH_FAILS_SPEC)
    known = {"Kx": 68.59, "Kt": 3.85e5, "Lg": 16.01}
    assert not violated(certify(r.problem, known).margins)  # the spec is feasible
    assert r.status == "optimal", r.message
    assert not violated(certify(r.problem, r.support).margins)
    assert r.objective <= 70.88  # rcc_opt.design.brute.brute_force(r.problem): 70.8848 N


# the same spec unscaled (rich fuzz seed 2, case 73): the phase-1 runs end without a
# solution or unconverged, the one phase-2 run without a solution; the first restoration
# round's run certifies (without the fine grid starts: no support of the 7^3 start grid is
# feasible on the corners, and a fine grid start's run now certifies first)
RESTORE_SPEC = SEARCH_FAILS_SPEC.replace(
    'lateral = {min = "-0.9794618518937012 mm", max = "1.044160892007065 mm"}',
    'lateral = {min = "-0.983395433628214 mm", max = "1.0483543092440413 mm"}')


def test_restoration_finds_a_certified_design_when_no_phase2_run_certifies(monkeypatch):
    import rcc_opt.design.starts as starts

    assert RESTORE_SPEC != SEARCH_FAILS_SPEC
    fine = design_toml(RESTORE_SPEC)
    assert fine.status == "optimal" and fine.solver["start"].startswith("fine grid point")
    assert fine.objective <= 81.69  # rcc_opt.design.brute.brute_force(r.problem): 81.6999 N
    monkeypatch.setattr(starts, "_fine_starts", lambda *a: [])
    r = design_toml(RESTORE_SPEC)
    assert r.status == "optimal", r.message
    assert r.solver["start"].startswith("restoration ")
    # the certification is independent of the search: redo it, and on a finer grid
    c = certify(r.problem, r.support)
    assert not violated(c.margins) and c.value == pytest.approx(r.objective, rel=1e-9)
    assert not violated(certify(r.problem, r.support, 61).margins)
    assert r.objective <= 81.69  # rcc_opt.design.brute.brute_force(r.problem): 81.6999 N


def _spy_phases(monkeypatch) -> list:
    """Record (phase, second_try) of every DesignNLP.solve of the designs that follow (an IPOPT
    solve unless the NLP returns a stored solution; phase 1: the starts on the corners; phase 2:
    the exchange loop with the box search)."""
    import rcc_opt.design.nlp as nlp_mod
    import rcc_opt.design.solve as S

    real_solve, real_loop = nlp_mod.DesignNLP.solve, S._exchange_loop
    calls, phase = [], []

    def spy(self, start, radius=np.inf, **kw):
        calls.append((phase[-1], kw.get("second_try", True)))
        return real_solve(self, start, radius, **kw)

    def loop(problem, start, scenarios, log, n_grid, *a, **k):
        phase.append(2 if n_grid is not None else 1)
        return real_loop(problem, start, scenarios, log, n_grid, *a, **k)

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", spy)
    monkeypatch.setattr(S, "_exchange_loop", loop)
    return calls


def test_second_try_only_in_phase_two(monkeypatch):
    """The exact-Hessian second try is offered to phase-2 solves (box search on) only."""
    calls = _spy_phases(monkeypatch)
    # a spec whose phase 2 solves (on the problems/ specs phase 2 reuses phase 1's last solve
    # and certifies at once: test_phase_two_reuses_the_converged_phase_one_solve)
    r = design_toml(STALL_SPEC)
    assert r.status == "optimal"
    assert {p for p, _ in calls} == {1, 2}
    assert all(second == (p == 2) for p, second in calls)


def test_phase_two_reuses_the_converged_phase_one_solve(monkeypatch):
    """A phase-2 run starts where a phase-1 run converged, on the same scenarios and templates:
    its first solve would be that NLP again from its own solution, so the phase-1 solution is
    taken (no IPOPT call in phase 2 on design_paper); there the design equals the one a second
    solve gives (on some random specs a second solve wanders along a flat direction)."""
    import rcc_opt.design.solve as S

    spec = load_spec(ROOT / "problems" / "design_paper.toml")
    calls = _spy_phases(monkeypatch)
    r = design(spec)
    phases = [p for p, _ in calls]
    assert r.status == "optimal" and phases.count(1) > 0 and phases.count(2) == 0
    assert r.solver["iterations"] > 0  # the iterations of the solve the design rests on

    real_phase2 = S._phase2
    monkeypatch.setattr(S, "_phase2", lambda *a, **k: real_phase2(*a[:8]))  # no known: solve
    import rcc_opt.design.nlp as nlp_mod

    spied = nlp_mod.DesignNLP.solve

    def forgetful(self, start, radius=np.inf, **kw):  # nor a stored solution: IPOPT solves
        self._solved.clear()
        return spied(self, start, radius, **kw)

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", forgetful)
    calls.clear()
    r2 = design(spec)
    assert [p for p, _ in calls].count(2) > 0  # without the reuse phase 2 solves
    assert r2.status == "optimal"
    assert r.objective == pytest.approx(r2.objective, rel=1e-9)
    for v in ("Kx", "Kt", "Lg"):
        assert r.support[v] == pytest.approx(r2.support[v], rel=1e-7, abs=1e-7)


INTERRUPT_SCRIPT = """
import os, signal, threading, time
import casadi as ca
from rcc_opt.design.nlp import keep_interrupts

# as in a terminal: a job started in the background (CI, nohup) inherits SIGINT ignored, and
# Python then installs no handler (nor can a Ctrl-C arrive)
signal.signal(signal.SIGINT, signal.default_int_handler)
out = []
def swallowing_solver():  # what CasADi does with a Ctrl-C during IPOPT
    try:
        signal.raise_signal(signal.SIGINT)
    except KeyboardInterrupt:
        return "NonIpopt_Exception_Thrown"
try:
    with keep_interrupts():
        status = swallowing_solver()
    out.append("not raised")
except KeyboardInterrupt:
    out.append("raised")
out.append(signal.getsignal(signal.SIGINT) is signal.default_int_handler)

# the real thing: many small IPOPT solves, a Ctrl-C 0.3 s in (it lands inside IPOPT, which
# is where the time goes); without keep_interrupts the loop runs on to its end
x = ca.SX.sym("x", 400)
s = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x - 1) + ca.sum1(ca.sin(3 * x) ** 2)},
              {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
               "ipopt.hessian_approximation": "limited-memory", "ipopt.tol": 1e-12})
threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
t = time.time()
try:
    while time.time() - t < 5:
        with keep_interrupts():
            s(x0=[1.5 + 0.01 * k for k in range(400)])
    out.append("ran on")
except KeyboardInterrupt:
    out.append("raised")
print("RESULT", out)
"""


def test_a_ctrl_c_during_ipopt_stops_the_design():
    """CasADi swallows a KeyboardInterrupt raised while IPOPT runs (the solve ends
    "NonIpopt_Exception_Thrown"); keep_interrupts raises it again after the solve."""
    p = subprocess.run([sys.executable, "-c", INTERRUPT_SCRIPT], capture_output=True, text=True,
                       timeout=60)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")]
    assert line, p.stderr
    assert line[0] == "RESULT ['raised', True, 'raised']", line[0]


SIGTERM_IPOPT_SCRIPT = """
import os, signal, threading, time
import casadi as ca
from rcc_opt import cli
from rcc_opt.design.nlp import keep_interrupts

cli._on_sigterm()  # as the command line runs: a SIGTERM raises cli.Terminated
x = ca.SX.sym("x", 400)
s = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x - 1) + ca.sum1(ca.sin(3 * x) ** 2)},
              {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
               "ipopt.hessian_approximation": "limited-memory", "ipopt.tol": 1e-12})
threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGTERM)).start()
t, out = time.time(), []
try:
    while time.time() - t < 5:
        with keep_interrupts():
            s(x0=[1.5 + 0.01 * k for k in range(400)])
    out.append("ran on")
except cli.Terminated:
    out.append("terminated")
out.append(signal.getsignal(signal.SIGTERM) is cli._terminated)
print("RESULT", out)
"""


def test_a_sigterm_during_ipopt_stops_the_design():
    """As a Ctrl-C: CasADi swallows the command line's Terminated raised while IPOPT runs
    (a review's SIGTERM 1 ms into a solve let the design finish with exit 0); keep_interrupts
    raises it again after the solve, and puts the command line's handler back."""
    p = subprocess.run([sys.executable, "-c", SIGTERM_IPOPT_SCRIPT], capture_output=True,
                       text=True, timeout=60)
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")]
    assert line, p.stderr
    assert line[0] == "RESULT ['terminated', True]", line[0]


def test_phase1_solves_stop_at_their_own_iteration_cap(monkeypatch):
    """Phase 1 (ranking the starts) caps IPOPT at PHASE1_MAX_ITER, phase 2 at MAX_ITER, and
    the cap reaches IPOPT: a solve capped at 2 iterations stops there, not converged."""
    from rcc_opt.design import nlp as nlp_mod

    assert nlp_mod.PHASE1_MAX_ITER < nlp_mod.MAX_ITER
    calls = []
    real = nlp_mod.DesignNLP.solve

    def record(self, start, radius=np.inf, second_try=True, **kw):
        calls.append((second_try, kw.get("max_iter")))
        return real(self, start, radius, second_try, **kw)

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", record)
    spec = load_spec(ROOT / "problems" / "design_paper.toml")
    assert design(spec).status == "optimal"
    assert {c for c in calls if not c[0]} == {(False, nlp_mod.PHASE1_MAX_ITER)}
    # the problems/ designs reuse their phase-1 solve in phase 2; a phase-2 run from elsewhere
    from rcc_opt.design.solve import _exchange

    pb = build_problem(spec)
    calls.clear()
    _exchange(pb, {"Kx": 10.0, "Kt": 2e4, "Lg": 30.0}, pb.corner_scenarios(), [], 41)
    assert calls and set(calls) == {(True, nlp_mod.MAX_ITER)}
    monkeypatch.undo()
    sc = pb.corner_scenarios()
    x = {"Kx": 10.0, "Kt": 2e4, "Lg": 30.0}
    nlp = nlp_mod.DesignNLP(pb, sc, nlp_mod.identify_templates(pb, x, sc), scale=1.0)
    nlp._solved.clear()
    sol = nlp.solve(x, second_try=False, max_iter=2)
    assert sol.status == "Maximum_Iterations_Exceeded" and not sol.success
    assert sol.iterations <= 2 * (nlp_mod.WORKING_ROUNDS + 1)
    assert nlp.solve(x, second_try=False).success


def test_a_stiffness_bound_is_active_in_log_terms():
    """A review saw K_theta = 5064 N mm/rad (1.3 % above its 5000 bound) listed active: 64 is
    within 1e-4 of the linear 5000-1e6 range.  The stiffnesses are judged in log, as the NLP
    sees them; L_g stays linear."""
    from rcc_opt.design.solve import constraint_records

    pb = build_problem(load_spec(ROOT / "problems" / "design_paper.toml"))
    x = {"Kx": 1.0 * (1 + 1e-6), "Kt": 5064.0, "Lg": 100.0 - 5e-3}
    recs = {r["name"]: r for r in constraint_records(pb, x, certify(pb, x), None, None)}
    assert recs["support.lateral_stiffness.min"]["active"]
    assert not recs["support.angular_stiffness.min"]["active"]
    assert recs["support.angular_stiffness.min"]["margin"] == pytest.approx(64.0)
    assert recs["support.compliance_center.max"]["active"]


@pytest.mark.parametrize("name", ["design_paper", "design_horizontal_payload", "design_uncertain"])
def test_sensitivities_predict_a_new_design_of_the_widened_box(results, name):
    """Each sensitivity's rate (the Lagrangian's gradient in the scenario data, envelope
    theorem) times its stated step predicts the certified objective of the spec designed again
    with the box grown by that step (measured at 2026-12-25 on the 6 problems/ designs: ratio
    0.96-1.02 but for one angular rate at 0.71, design_loose_fit's)."""
    r = results[name]
    assert r.status == "optimal" and len(r.sensitivities) == 3
    spec = load_spec(ROOT / "problems" / f"{name}.toml")
    for s in r.sensitivities:
        again = design(widened_spec(spec, s["parameter"], s["step"]))
        assert again.status == "optimal", again.message
        predicted = s["value"] * s["step"]
        assert again.objective - r.objective == pytest.approx(predicted, rel=0.1), s
        assert f"{s['step']:g} " in s["text"] and s["text"].endswith("(first order)")


def test_an_asymmetric_box_s_rates_predict_a_new_design_and_its_steps_are_pinned():
    """The rate of an asymmetric box is that of its upper end, its step SENS_STEP of the
    half-width (here 1 mm: 0.02 mm, not 0.05 mm of the full width); a new design of the box
    grown by the step moves as predicted."""
    from specs import design_toml, spec_toml

    text = (ROOT / "problems" / "design_paper.toml").read_text().replace(
        'lateral = "1.4 mm"', 'lateral = {min = "-0.6 mm", max = "1.4 mm"}')
    assert "-0.6 mm" in text
    r = design_toml(text)
    assert r.status == "optimal"
    spec = spec_toml(text)
    assert [s["step"] for s in r.sensitivities] == [0.02, 0.002, 0.002]
    for s in r.sensitivities:
        again = design(widened_spec(spec, s["parameter"], s["step"]))
        assert again.objective - r.objective == pytest.approx(s["value"] * s["step"], rel=0.02)


def test_sensitivity_steps_are_two_percent_of_the_box_rounded_to_1_2_5():
    from rcc_opt.design.solve import _nice_step

    assert [_nice_step(x) for x in (0.028, 0.04, 0.0035, 7.5, 1.0, 0.3, 1.6e-5)] == [
        0.02, 0.05, 0.005, 10.0, 1.0, 0.2, 2e-5]
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            _nice_step(bad)
    # design_paper: 1.4 mm, 0.1 deg, friction 0.1 -> 0.028, 0.002, 0.002
    r = design(load_spec(ROOT / "problems" / "design_paper.toml"))
    assert [s["step"] for s in r.sensitivities] == [0.02, 0.002, 0.002]
    assert r.sensitivities[0]["text"].startswith("allowing 0.02 mm more lateral error")


def test_a_box_of_one_value_gets_a_step_of_its_value_not_a_crash():
    """lateral = {min = max}: the half-width is 0 (a review: math domain error, exit 1); the
    step is SENS_STEP of the value."""
    from specs import design_toml

    text = (ROOT / "problems" / "design_paper.toml").read_text().replace(
        'lateral = "1.4 mm"', 'lateral = {min = "0.3 mm", max = "0.3 mm"}').replace(
        'angular = "0.1 deg"', 'angular = {min = "0.1 deg", max = "0.1 deg"}')
    assert text.count("0.3 mm") == 2 and text.count('"0.1 deg"') == 2
    r = design_toml(text)
    assert r.status == "optimal", r.message
    assert [s["step"] for s in r.sensitivities] == [0.005, 0.002, 0.002]
