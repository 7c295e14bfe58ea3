"""Smoke test of the benchmark harness (benchmarks/run.py): one spec, --quick, tiny sizes.

Speed is measured by the harness, never asserted here: only that every section produces its
rows and that results.md is written with them.
"""
from __future__ import annotations

import importlib.util
import sys
import time
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench():
    pytest.importorskip("scipy")
    spec = importlib.util.spec_from_file_location("rcc_benchmarks_run", ROOT / "benchmarks" / "run.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_quick_run_writes_rows_and_results(bench, tmp_path, monkeypatch):
    # a study that is never started (the full harness runs it; here it would dominate the time)
    monkeypatch.setattr(bench, "bench_study", lambda n_points, **kw: [
        {"mode": "serial", "points": n_points, "wall_s": None, "points_per_s": None,
         "status": "not run (smoke test)"}])
    out = tmp_path / "results.md"
    data = bench.run(quick=True, specs=["design_paper"], out=out,
                     brute_kw={"n": 5, "keep": 1, "zooms": 1, "screen_grid": 5},
                     slsqp_kw={"maxiter": 5}, model_kw={"n_cases": 20, "n_depths": 10,
                                                         "n_casadi": 200},
                     startup_design=False, profile=False, say=lambda *a: None)
    methods = [r["method"] for r in data["design"]]
    assert methods == ["rcc_opt", "rcc_opt, new NLPs", "rcc_opt, no seed", "brute force", "scipy SLSQP",
                       "scipy SLSQP, multi-start"]
    assert all(r["spec"] == "design_paper" and r["median_s"] > 0 for r in data["design"])
    assert data["design"][0]["objective_N"] > 0 and data["design"][0]["time_ratio"] == 1
    paths = [r["path"] for r in data["model"]]
    assert any(p.startswith("numeric") for p in paths) and any(p.startswith("CasADi") for p in paths)
    assert all(r["points_per_s"] > 0 for r in data["model"])
    assert data["startup"][0]["command"] == "python -m rcc_opt --help"
    assert data["startup"][0]["exit"] == 0
    assert {t["status"] for t in data["targets"]} <= {"met", "NOT met", "not measured"}
    text = out.read_text()
    for heading in ("## Machine and versions", "## Targets", "## 1. Design", "## 2. Model throughput",
                    "## 3. Study throughput", "## 4. Start-up", "load average", "nproc"):
        assert heading in text
    assert "| design_paper | scipy SLSQP |" in text
    assert "not run (smoke test)" in text


def test_study_rows_without_study(bench, monkeypatch):
    monkeypatch.setattr(bench, "study_available", lambda: (None, "rcc_opt.study is not importable"))
    rows = bench.bench_study(n_points=3)
    assert len(rows) == 3 and all("not available" in r["status"] for r in rows)
    t = bench.targets([], rows, [])
    assert t[0]["status"] == "not measured"


def test_a_study_mode_with_a_failed_run_has_no_rate_and_fails_the_target(bench, monkeypatch):
    """Three interleaved rounds; the 2-process mode fails in two of them: its row gets no rate
    (a median over the run that succeeded would hide the failure), its runs say which failed,
    and the study target is not met although the other 2-worker row is fast."""
    import distributed

    import rcc_opt.study.run as study_run

    class FakeCluster:  # the pre-started cluster of the Dask mode, without processes
        scheduler_address = "tcp://127.0.0.1:1"

        def __init__(self, *a, **k):
            pass

        def close(self):
            pass

    calls = []

    def fake_run_study(spec, out, *, workers, scheduler, progress, formats):
        calls.append((workers, scheduler))
        if workers == 2 and scheduler is None and len(calls) > 3:
            raise RuntimeError("worker died")
        time.sleep(0.02 if workers == 1 else 0.005)
        return types.SimpleNamespace(executor="fake")

    monkeypatch.setattr(bench, "study_available", lambda: ("function", "fake"))
    monkeypatch.setattr(study_run, "run_study", fake_run_study)
    monkeypatch.setattr(distributed, "LocalCluster", FakeCluster)
    rows = bench.bench_study(n_points=10, rounds=3)
    assert len(calls) == 9
    by = {r["mode"]: r for r in rows}
    two = by["2 local processes"]
    assert two["points_per_s"] is None and two["wall_s"] is None and two["speedup_vs_serial"] is None
    assert "worker died" in two["status"] and two["runs_s"].count("(failed)") == 2
    assert by["serial"]["points_per_s"] and by["Dask LocalCluster, 2 workers"]["speedup_vs_serial"] > 1.6
    (t,) = bench.targets([], rows, [])
    assert t["status"] == "NOT met" and "2 local processes: failed (error: RuntimeError: worker died" in t["detail"]


def test_fuzz_design_reports_statuses_and_exact_checks():
    """benchmarks/fuzz_design.py on 3 random specs: every spec accounted for, every optimal design
    exact-checked, the solver spy removed afterwards."""
    import rcc_opt.design.nlp as nlp_mod

    spec = importlib.util.spec_from_file_location("rcc_benchmarks_fuzz", ROOT / "benchmarks" / "fuzz_design.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    real = nlp_mod.DesignNLP.solve
    lines = []
    res = mod.run(3, seed=0, out=lines.append)
    assert nlp_mod.DesignNLP.solve is real
    assert sum(res["counts"].values()) == 3 and len(res["rows"]) == 3
    assert lines[0].startswith("3 random specs (seed 0): ")
    opt = [r for r in res["rows"] if r["status"] == "optimal"]
    assert opt and all("exact" in r and r["solves"] > 0 for r in opt)
    assert any(ln.startswith("exact geometry at the certified worst case: same sequence") for ln in lines)
