"""Benchmark harness of rcc_opt: design, model throughput, study throughput, start-up.

    python benchmarks/run.py            # full run, writes benchmarks/results.md
    python benchmarks/run.py --quick    # 1 repeat, one spec, 20-point study (a fast check)

Every section is a plain function returning table rows (list of dicts), so the smoke test
(tests/test_benchmarks_smoke.py) runs the same code with tiny sizes.  Timings are wall-clock
(time.perf_counter); the machine may be shared, so the load average is recorded beside them.
See benchmarks/README.md for what each figure means and the targets.
"""
from __future__ import annotations

import argparse
import contextlib
import cProfile
import datetime as _dt
import importlib.metadata
import importlib.util
import io
import os
import platform
import pstats
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
RESULTS = Path(__file__).resolve().parent / "results.md"
QUICK_SPECS = ("design_paper",)
SKIP_SPECS = ("design_infeasible",)  # no design to time (precheck returns at once)
HEAVY = ("cvxpy", "matplotlib", "pandas", "typst", "dask", "distributed", "casadi", "pint",
         "scipy")
SLSQP_EPS = 1.4901161193847656e-08  # scipy's default finite-difference step
REL_TOL = 1e-4  # "equal or better" objective: within this relative tolerance

# targets of the issue
T_DESIGN_S = 0.3
T_BRUTE_X = 20.0
T_SLSQP_X = 5.0
T_STUDY_S = 60.0
T_STUDY_SPEEDUP = 1.6
T_HELP_S = 0.5
T_DESIGN_CLI_S = 4.0


# ------------------------------------------------------------------------------ environment

def machine_info() -> dict:
    cpu = platform.processor() or "?"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    mem = "?"
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 1024 ** 2:.1f} GiB"
                break
    return {"nproc": os.cpu_count(), "cpu": cpu, "memory": mem,
            "platform": platform.platform(), "load_average": load_average(),
            "reference_ms": reference_speed()}


def reference_speed() -> str:
    """Single-core speed of this machine in two fixed loops, so that runs on different machines
    of one class can be compared (rcc_opt's designs took 2.5-2.9x longer on a 2 GHz AMD EPYC
    than on the Intel Xeon of earlier runs, benchmarks/README.md).  Best of 5, ms."""
    import timeit

    py = min(timeit.repeat("sum(range(10**6))", number=1, repeat=5)) * 1e3
    x = np.linspace(0.0, 1.0, 8)
    small = min(timeit.repeat("np.sqrt(x) + x * x", globals={"np": np, "x": x}, number=10_000,
                              repeat=5)) * 1e3
    return f"Python sum(range(10**6)): {py:.1f}; 10,000 small numpy expressions: {small:.1f}"


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def versions() -> dict:
    out = {"python": platform.python_version()}
    for pkg in ("numpy", "casadi", "cvxpy", "scipy", "rcc_opt", "dask", "distributed"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    out["rcc_opt commit"] = _commit()
    return out


def _commit() -> str:
    """The checkout's commit (short hash; "+ changes" if the code, rcc_opt/ or the benchmark
    scripts, differs from it; a results.md not yet committed does not count), or "unknown"
    outside a git checkout."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True, timeout=10)
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "rcc_opt", "benchmarks/*.py"],
                               cwd=root, capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + (" + changes" if dirty.returncode == 1 else "")


def design_specs(quick: bool = False, names=None) -> list[Path]:
    paths = sorted(p for p in PROBLEMS.glob("design_*.toml") if p.stem not in SKIP_SPECS)
    if names:
        paths = [p for p in paths if p.stem in names]
    elif quick:
        paths = [p for p in paths if p.stem in QUICK_SPECS]
    return paths


# ------------------------------------------------------------------------------ 1. design

def _timed(fn, repeat: int, setup=None):
    """(median s, all times, last result) of ``repeat`` calls of fn(); setup() before each call,
    not timed."""
    times, out = [], None
    for _ in range(max(1, repeat)):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def slsqp_design(problem, start: dict, *, n_scen: int = 41, maxiter: int = 100, ftol: float = 1e-6,
                 eps: float = SLSQP_EPS):
    """scipy SLSQP (finite-difference gradients) on the robust objective over a scenario grid.

    Variables scaled as rcc_opt's NLP: z = (log K_x, log K_theta, L_g / L_ref), L_ref =
    max(L_g upper bound, 1 mm); fixed variables stay out of z.  Objective: the worst objective
    over ``problem.grid_scenarios(n_scen)`` (an n x n grid at the friction and clearance
    extremes), divided by its value at the start; one inequality constraint: the worst
    normalised margin of every constraint (``robust_value``) >= 0.  A case that does not cross
    the chamfer has an infinite objective; SLSQP needs finite values, so it is capped at
    10 x the machine force (the constraint is violated there anyway).
    Returns (support dict, scipy OptimizeResult).
    """
    from scipy.optimize import minimize

    from rcc_opt.design.problem import VARIABLES
    from rcc_opt.design.screen import robust_value

    sc = problem.grid_scenarios(n_scen)
    free = problem.design_variables
    Lref = max(problem.bounds["Lg"][1], 1.0)

    def support(z) -> dict:
        x = {}
        for v in VARIABLES:
            lo, hi = problem.bounds[v]
            if v in free:
                zi = z[free.index(v)]
                x[v] = float(np.clip(zi * Lref if v == "Lg" else np.exp(zi), lo, hi))
            else:
                x[v] = lo
        return x

    cache = {}

    def values(z):
        key = tuple(np.round(z, 15))
        if key not in cache:
            x = support(z)
            w, m = robust_value(problem, {v: np.array([x[v]]) for v in VARIABLES}, sc)
            cache.clear()
            cache[key] = (float(w[0]), float(m[0]))
        return cache[key]

    cap = 10.0 * problem.max_insertion_force
    z0 = np.array([start[v] / Lref if v == "Lg" else np.log(start[v]) for v in free])
    f0 = values(z0)[0]
    scale = f0 if np.isfinite(f0) and f0 > 0 else 1.0
    bounds = [((problem.bounds[v][0] / Lref, problem.bounds[v][1] / Lref) if v == "Lg"
               else (np.log(problem.bounds[v][0]), np.log(problem.bounds[v][1]))) for v in free]
    res = minimize(lambda z: min(values(z)[0], cap) / scale, z0, method="SLSQP", bounds=bounds,
                   constraints=[{"type": "ineq", "fun": lambda z: values(z)[1]}],
                   options={"maxiter": maxiter, "ftol": ftol, "eps": eps})
    return support(res.x), res


CHEAP_REPEAT = 7  # runs of each short design timing (see bench_design)


def bench_design(spec_path, *, repeat: int = 3, brute_kw: dict | None = None,
                 slsqp_kw: dict | None = None, n_cert: int = 41) -> list[dict]:
    """One row per method on one spec: median time, certified objective, ratios vs rcc_opt."""
    from rcc_opt.design.brute import brute_force
    from rcc_opt.design.problem import build_problem
    from rcc_opt.design.solve import design, run_seed
    from rcc_opt.design.screen import midpoint
    from rcc_opt.design.worst import certify, violated
    from rcc_opt.spec import load_spec

    spec = load_spec(spec_path)
    problem = build_problem(spec)
    name = Path(spec_path).stem
    rows = []

    def row(method, med, times, obj, feasible, note=""):
        rows.append({"spec": name, "method": method, "median_s": med,
                     "times_s": " ".join(f"{t:.3g}" for t in times), "objective_N": obj,
                     "certified_feasible": feasible, "note": note})

    # the short runs (rcc_opt's, single-start SLSQP: 0.1-4 s) at least CHEAP_REPEAT times: their
    # medians of 3 moved by 30-50 % between runs on a busy 2-core VM (one of 0.42/0.32/0.29 s)
    cheap = max(repeat, CHEAP_REPEAT) if repeat > 1 else repeat
    med, times, r = _timed(lambda: design(spec), cheap)
    row("rcc_opt", med, times, r.objective, r.status == "optimal",
        f"{r.status}; start {r.solver.get('start')}; seed {r.seed.get('status')}")

    # every NLP built anew (as the one design of a CLI run builds them): the shared cache of
    # built NLPs (rcc_opt/design/nlp.py) cleared before each run, untimed
    from rcc_opt.design.nlp import clear_nlp_cache

    med, times, r1 = _timed(lambda: design(spec), cheap, setup=clear_nlp_cache)
    row("rcc_opt, new NLPs", med, times, r1.objective, r1.status == "optimal",
        "shared NLP cache cleared before each run")

    med, times, r2 = _timed(lambda: design(spec, use_seed=False), cheap)
    row("rcc_opt, no seed", med, times, r2.objective, r2.status == "optimal",
        f"{r2.status}; start {r2.solver.get('start')}")

    kw = dict(brute_kw or {})
    med, times, (bs, bw) = _timed(lambda: brute_force(problem, n_cert=n_cert, **kw), repeat)
    row("brute force", med, times, bw.value if bw is not None else None, bw is not None,
        "grid " + ", ".join(f"{k}={v}" for k, v in
                            {"n": 25, "keep": 4, "zooms": 3, "screen_grid": 9, **kw}.items()))

    # SLSQP: the start rcc_opt's GP seed gives (its solve is not timed), else the bound midpoint
    seed = run_seed(spec, problem)
    start = seed.get("support_internal")
    start_name = "GP seed" if start else "bound midpoint"
    start = start or midpoint(problem)
    skw = dict(slsqp_kw or {})

    def run_slsqp():
        x, res = slsqp_design(problem, start, **skw)
        return x, res, certify(problem, x, n_cert)

    med, times, (sx, sres, scert) = _timed(run_slsqp, cheap)
    ok = not violated(scert.margins)
    row("scipy SLSQP", med, times, scert.value, ok,
        f"start {start_name}; {sres.nit} it, {sres.nfev} f-evals; {'ok' if sres.success else sres.message}"
        + ("" if ok else "; certification violated: " + ", ".join(violated(scert.margins))))

    # SLSQP from every start rcc_opt's multi-start uses (seed, bound midpoint, screened grid
    # points; the screening is timed, the seed's solve is not): the like-for-like comparison
    from rcc_opt.design.starts import design_starts

    def run_slsqp_multi():
        best, nit = None, 0
        for sname, x0 in design_starts(problem, seed.get("support_internal")):
            x, res = slsqp_design(problem, x0, **skw)
            nit += res.nit
            c = certify(problem, x, n_cert)
            if not violated(c.margins) and (best is None or c.value < best[1].value):
                best = (sname, c)
        return best, nit

    med, times, (mbest, mnit) = _timed(run_slsqp_multi, repeat)
    row("scipy SLSQP, multi-start", med, times, mbest[1].value if mbest else None,
        mbest is not None, f"rcc_opt's starts; best from {mbest[0] if mbest else '-'}; {mnit} it in all")

    ref_t, ref_o = rows[0]["median_s"], rows[0]["objective_N"]
    for x in rows:
        x["time_ratio"] = x["median_s"] / ref_t if ref_t else None
        x["objective_ratio"] = (x["objective_N"] / ref_o
                                if x["objective_N"] is not None and ref_o else None)
    return rows


def profile_design(spec_path, top: int = 25) -> str:
    """cProfile of one design() (after a warm-up call): top functions by cumulative and own time."""
    from rcc_opt.design.solve import design
    from rcc_opt.spec import load_spec

    spec = load_spec(spec_path)
    design(spec)
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    design(spec)
    pr.disable()
    wall = time.perf_counter() - t0
    out = io.StringIO()
    out.write(f"design({Path(spec_path).stem}) under cProfile: {wall:.3f} s wall\n\n")
    for key in ("cumulative", "tottime"):
        out.write(f"--- top {top} by {key}\n")
        s = pstats.Stats(pr, stream=out)
        s.strip_dirs().sort_stats(key).print_stats(top)
    text = out.getvalue()
    return re.sub(r"\n{3,}", "\n\n", text)


# ------------------------------------------------------------------------------ 2. model

def _random_cases(n: int, rng):
    from rcc_opt.spec import builtin_spec

    s = builtin_spec("evaluate")
    h = max(abs(x) for x in s.lateral_error.as_tuple())
    a = max(abs(x) for x in s.angular_error.as_tuple())
    return s, dict(r=s.peg_diameter.lo / 2, R=s.hole_diameter.hi / 2, chamfer_width=s.chamfer_width,
                   chamfer_angle=s.chamfer_angle, depth=s.depth, mu=s.friction.hi,
                   Kx=s.lateral_stiffness.lo, Kt=s.angular_stiffness.lo, Lg=s.compliance_center.lo,
                   eps0=rng.uniform(-h, h, n), theta0=rng.uniform(-a, a, n),
                   max_insertion_force=s.max_insertion_force)


def bench_model(*, n_cases: int = 500, n_depths: int = 400, n_casadi: int = 200_000,
                repeat: int = 3) -> list[dict]:
    """(depth x case) points per second: numeric path and CasADi path."""
    from rcc_opt.model.cases import evaluate_cases, grid_states

    rng = np.random.default_rng(0)
    spec, kw = _random_cases(n_cases, rng)
    depths = np.linspace(-spec.chamfer_width, spec.depth, n_depths)
    npts = n_cases * n_depths
    rows = []
    t_ev, _, res = _timed(lambda: evaluate_cases(**kw), repeat)
    t_gs, _, st = _timed(lambda: grid_states(res, depths), repeat)
    assert st["Fz"].shape == (n_cases, n_depths)
    rows.append({"path": "numeric: evaluate_cases", "points": n_cases, "median_s": t_ev,
                 "points_per_s": n_cases / t_ev,
                 "note": f"{n_cases} cases (sequence, peaks, summaries)"})
    rows.append({"path": "numeric: grid_states", "points": npts, "median_s": t_gs,
                 "points_per_s": npts / t_gs, "note": f"{n_cases} cases x {n_depths} depths"})
    rows.append({"path": "numeric: evaluate_cases + grid_states", "points": npts,
                 "median_s": t_ev + t_gs, "points_per_s": npts / (t_ev + t_gs),
                 "note": "the (depth x case) path end to end"})

    import casadi as ca

    from rcc_opt.model import configurations as cf

    t0 = time.perf_counter()
    names = ("r", "R", "w", "alpha", "mu", "Kx", "Kt", "Lg", "e", "th0")
    P = ca.SX.sym("p", len(names))
    l = ca.SX.sym("l")
    p = cf.Frame(**{k: P[i] for i, k in enumerate(names)})
    keys = ("theta", "u", "Fx", "Fz", "M") + cf.FORCE_KEYS
    out = []
    for fn in (cf.two_point, cf.one_point_lip):
        s = fn(l, p)
        out += [s[k] for k in keys]
    f = ca.Function("configs", [l, P], [ca.vertcat(*out)])
    fm = f.map(n_casadi)
    t_build = time.perf_counter() - t0
    # numeric data: the random cases, cycled, at depths inside the two-point range
    idx = np.arange(n_casadi) % n_cases
    th0 = kw["theta0"][idx]
    e = kw["eps0"][idx]
    pdata = np.stack([np.full(n_casadi, kw["r"]), np.full(n_casadi, kw["R"]),
                      np.full(n_casadi, kw["chamfer_width"]), np.full(n_casadi, kw["chamfer_angle"]),
                      np.full(n_casadi, kw["mu"]), np.full(n_casadi, kw["Kx"]),
                      np.full(n_casadi, kw["Kt"]), np.full(n_casadi, kw["Lg"]),
                      np.abs(e), np.sign(e) * th0])
    ldata = rng.uniform(1.0, spec.depth, (1, n_casadi))
    t_ev, _, val = _timed(lambda: fm(ldata, pdata), repeat)
    assert np.asarray(val).shape == (2 * len(keys), n_casadi)
    rows.append({"path": "CasADi: two_point + one_point_lip, Function.map", "points": n_casadi,
                 "median_s": t_ev, "points_per_s": n_casadi / t_ev,
                 "note": f"SX graph with symbolic depth and 10 parameters, {2 * len(keys)} outputs, "
                         f"serial map; build + map {t_build:.3g} s (not counted)"})
    return rows


# ------------------------------------------------------------------------------ 3. study

def study_available() -> tuple[str | None, str]:
    """How the study can be run: ("cli", ...) when rcc_opt.study and the ``trade`` command exist,
    ("function", ...) when only ``rcc_opt.study.run.run_study`` does, (None, why) otherwise."""
    if importlib.util.find_spec("rcc_opt.study") is None:
        return None, "rcc_opt.study is not importable"
    try:
        from rcc_opt.study.run import run_study  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means "not available"
        return None, f"rcc_opt.study.run fails to import: {type(exc).__name__}: {exc}"
    try:
        from rcc_opt.cli import COMMANDS
    except Exception as exc:  # noqa: BLE001
        return "function", f"rcc_opt.cli fails to import ({exc}): run_study called in-process"
    if "trade" not in COMMANDS:
        return "function", "no `trade` CLI command yet: rcc_opt.study.run.run_study called in-process"
    return "cli", "python -m rcc_opt trade"


STUDY_TABLE = """
[study]
mode = "sweep"

[[study.sweep]]
key = "errors.lateral"
range = {{start = "0.5 mm", stop = "1.4 mm", count = {n}, scale = "linear"}}
"""


def study_spec_text(n_points: int) -> str:
    """problems/design_paper.toml renamed, with a [study] sweeping its lateral error."""
    base = (PROBLEMS / "design_paper.toml").read_text()
    base = re.sub(r'(?m)^name = ".*"$', 'name = "bench_study"', base)
    return (f"# generated by benchmarks/run.py: a {n_points}-point sweep of design_paper's "
            f"lateral error\n" + base + STUDY_TABLE.format(n=n_points))


def _study_once(mode, how, why, spec, out, nw, timeout) -> tuple:
    """(wall s or None, ok, status) of one run of the study in ``mode`` (bench_study)."""
    cluster, sched = None, None
    if mode.startswith("Dask"):
        try:
            import logging

            import dask
            from distributed import LocalCluster

            from rcc_opt.study.run import WORKER_CONFIG

            # configured as the README recommends for a Dask cluster of one's own (a user's
            # cluster is theirs to configure; rcc_opt's own local processes are not Dask)
            with dask.config.set(WORKER_CONFIG):
                cluster = LocalCluster(n_workers=nw, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None, memory_limit=0,
                                       silence_logs=logging.ERROR)
            sched = cluster.scheduler_address
        except Exception as exc:  # noqa: BLE001
            return None, False, f"no LocalCluster: {exc}"
    try:
        t0 = time.perf_counter()
        if how == "cli":
            args = [sys.executable, "-m", "rcc_opt", "trade", str(spec), "--workers", str(nw),
                    "--out", str(out), "--format", "none"]
            if sched:
                args += ["--scheduler", sched]
            p = subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                               cwd=spec.parent)
            ok = p.returncode == 0
            status = "ok (trade CLI)" if ok else (
                f"exit {p.returncode}: "
                + ((p.stderr.strip() or p.stdout.strip()).splitlines() or ["?"])[-1][:200])
        else:
            from rcc_opt.study.run import run_study

            try:
                r = run_study(spec, out, workers=nw, scheduler=sched, progress=False, formats=())
                ok, status = True, f"ok ({r.executor}; {why})"
            except Exception as exc:  # noqa: BLE001
                ok, status = False, f"error: {type(exc).__name__}: {exc}"[:200]
        return time.perf_counter() - t0, ok, status
    finally:
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()


def bench_study(*, n_points: int = 200, workers: int = 2, timeout: float = 3600,
                rounds: int = 1) -> list[dict]:
    """Points per second of an n-point sweep (each point a full robust design): serially,
    with `workers` local processes, and on a Dask LocalCluster of `workers` workers started
    beforehand (its start-up not timed).  Via ``python -m rcc_opt trade`` when that command
    exists (wall time of the subprocess, import included); else via run_study in-process.

    rounds: the three modes run one after the other, ``rounds`` times over (interleaved, so a
    slow spell of the VM slows every mode of a round alike); each row gives the median wall time
    and every run.  Single rounds of the 200-point sweep gave 1.60x one day and 1.50x the next,
    while a hand A/B minutes later showed no slowdown from the code changed in between."""
    how, why = study_available()
    modes = ("serial", f"{workers} local processes", f"Dask LocalCluster, {workers} workers")
    if how is None:
        return [{"mode": m, "points": n_points, "wall_s": None, "points_per_s": None,
                 "status": f"not available: {why}"} for m in modes]
    rows, runs = [], {}
    tmp = Path(tempfile.mkdtemp(prefix="rcc_bench_study_"))
    try:
        spec = tmp / "bench_study.toml"
        spec.write_text(study_spec_text(n_points))
        for _ in range(max(1, rounds)):
            for mode in modes:
                runs.setdefault(mode, []).append(
                    _study_once(mode, how, why, spec, tmp / re.sub(r"\W+", "_", mode),
                                1 if mode == "serial" else workers, timeout))
        for mode in modes:
            # a mode with any failed run gets no rate (its status says why): a median over
            # the runs that happened to succeed would hide the failure
            got = runs.get(mode, [])
            bad = [st for w, ok, st in got if not ok]
            walls = [w for w, ok, _ in got if ok and w is not None]
            wall = statistics.median(walls) if walls and not bad else None
            status = bad[0] if bad else got[-1][2] if got else "not run"
            rows.append({"mode": mode, "points": n_points, "wall_s": wall,
                         "points_per_s": n_points / wall if wall else None,
                         "runs_s": " ".join(f"{w:.3g}" + ("" if ok else " (failed)")
                                            for w, ok, _ in got if w is not None),
                         "status": status})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    serial = rows[0]["points_per_s"] if rows and rows[0]["mode"] == "serial" else None
    for r in rows:
        r["speedup_vs_serial"] = (r["points_per_s"] / serial
                                  if serial and r["points_per_s"] else None)
    return rows


# ------------------------------------------------------------------------------ 4. start-up

def _cli(args, repeat, cwd):
    times, last = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        last = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, last


def imported_packages(args, cwd) -> tuple[set, float]:
    """Top-level packages imported by ``python -X importtime ARGS`` and the total import time."""
    p = subprocess.run([sys.executable, "-X", "importtime", *args], capture_output=True,
                       text=True, cwd=cwd)
    pkgs, total = set(), 0
    for line in p.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|(\s*)(\S+)", line)
        if m:
            pkgs.add(m.group(4).split(".")[0])
            if len(m.group(3)) <= 1:  # a top-level import: its cumulative time
                total += int(m.group(2))
    return pkgs, total / 1e6


def bench_startup(*, repeat: int = 3, with_design: bool = True) -> tuple[list[dict], dict]:
    """Wall time of ``--help`` and of ``design --format md --out <tmp>`` (built-in problem), and
    which heavy packages each imports."""
    rows, imports = [], {}
    tmp = Path(tempfile.mkdtemp(prefix="rcc_bench_startup_"))
    try:
        med, times, p = _cli(["-m", "rcc_opt", "--help"], repeat, tmp)
        pk, t_imp = imported_packages(["-m", "rcc_opt", "--help"], tmp)
        imports["--help"] = sorted(h for h in HEAVY if h in pk)
        rows.append({"command": "python -m rcc_opt --help", "median_s": med,
                     "times_s": " ".join(f"{t:.3g}" for t in times), "exit": p.returncode,
                     "imports_s": t_imp, "heavy_imports": ", ".join(imports["--help"]) or "none",
                     "target_s": T_HELP_S})
        if with_design:
            args = ["-m", "rcc_opt", "design", "--format", "md", "--out", str(tmp / "out")]
            med, times, p = _cli(args, repeat, tmp)
            pk, t_imp = imported_packages(args, tmp)
            imports["design"] = sorted(h for h in HEAVY if h in pk)
            rows.append({"command": "python -m rcc_opt design --format md --out <tmp>",
                         "median_s": med, "times_s": " ".join(f"{t:.3g}" for t in times),
                         "exit": p.returncode, "imports_s": t_imp,
                         "heavy_imports": ", ".join(imports["design"]) or "none",
                         "target_s": T_DESIGN_CLI_S})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rows, imports


# ------------------------------------------------------------------------------ targets

def targets(design_rows, study_rows, startup_rows) -> list[dict]:
    out = []

    def add(name, met, detail):
        out.append({"target": name, "status": ("met" if met else "NOT met") if met is not None
                    else "not measured", "detail": detail})

    by = {}
    for r in design_rows:
        by.setdefault(r["spec"], {})[r["method"]] = r
    if by:
        t = {s: m["rcc_opt"]["median_s"] for s, m in by.items()}
        tc = {s: m["rcc_opt, new NLPs"]["median_s"] for s, m in by.items()
              if "rcc_opt, new NLPs" in m}
        add(f"design median < {T_DESIGN_S} s per spec (after import; also with every NLP built "
            "anew)", all(v < T_DESIGN_S for v in (*t.values(), *tc.values())),
            ", ".join(f"{s}: {v:.3g} s" + (f" ({tc[s]:.3g} s new NLPs)" if s in tc else "")
                      for s, v in t.items()))

        def faster(method, factor):
            ok, parts = True, []
            for s, m in by.items():
                a, b = m["rcc_opt"], m[method]
                x = b["median_s"] / a["median_s"]
                same = (a["objective_N"] is not None and (
                    b["objective_N"] is None or not b["certified_feasible"]
                    or a["objective_N"] <= b["objective_N"] * (1 + REL_TOL)))
                ok &= x >= factor and same
                parts.append(f"{s}: {x:.3g}x" + ("" if same else " (worse objective)"))
            return ok, ", ".join(parts)

        ok, d = faster("brute force", T_BRUTE_X)
        add(f">= {T_BRUTE_X:g}x faster than brute force at equal or better certified objective", ok, d)
        ok, d = faster("scipy SLSQP", T_SLSQP_X)
        add(f">= {T_SLSQP_X:g}x faster than SLSQP (one start: the GP seed)", ok, d)
        ok, d = faster("scipy SLSQP, multi-start", T_SLSQP_X)
        add(f">= {T_SLSQP_X:g}x faster than SLSQP from rcc_opt's starts", ok, d)
        worse = []
        for s, m in by.items():
            a = m["rcc_opt"]["objective_N"]
            for meth in ("brute force", "scipy SLSQP", "scipy SLSQP, multi-start"):
                b = m[meth]
                if b["certified_feasible"] and b["objective_N"] is not None and (
                        a is None or a > b["objective_N"] * (1 + REL_TOL)):
                    worse.append(f"{s}: {meth} {b['objective_N']:.5g} N < rcc_opt "
                                 f"{a if a is None else f'{a:.5g}'} N")
        add("never a worse certified objective than brute force or SLSQP "
            f"(relative tolerance {REL_TOL:g})", not worse, "; ".join(worse) or "never worse")
    st = {r["mode"]: r for r in study_rows}
    ser = next((r for m, r in st.items() if m == "serial"), None)
    par = [r for m, r in st.items() if m != "serial"]
    if ser is None or ser["points_per_s"] is None or not any(r["points_per_s"] for r in par):
        why = (study_rows[0]["status"] if study_rows else "not run")
        add(f"study < {T_STUDY_S:g} s with 2 workers and >= {T_STUDY_SPEEDUP}x the serial rate",
            None, why)
    else:
        # judged on every 2-worker row: one that failed fails the target
        ok = all(r["points_per_s"] and r["wall_s"] < T_STUDY_S
                 and r["speedup_vs_serial"] >= T_STUDY_SPEEDUP for r in par)
        add(f"{ser['points']}-point study < {T_STUDY_S:g} s with 2 workers and >= "
            f"{T_STUDY_SPEEDUP}x the serial rate", ok,
            "; ".join(f"{r['mode']}: {r['wall_s']:.3g} s, {r['speedup_vs_serial']:.3g}x"
                      if r["points_per_s"] else f"{r['mode']}: failed ({r['status']})"
                      for r in par))
    for r in startup_rows:
        add(f"`{r['command']}` < {r['target_s']:g} s", r["median_s"] < r["target_s"],
            f"median {r['median_s']:.3g} s")
    return out


# ------------------------------------------------------------------------------ output

def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return str(x)
        return f"{x:.{nd}g}"
    return str(x)


def md_table(rows, columns) -> str:
    if not rows:
        return "(no rows)\n"
    lines = ["| " + " | ".join(h for _, h in columns) + " |",
             "|" + "|".join("---" for _ in columns) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)).replace("|", "/") for k, _ in columns) + " |")
    return "\n".join(lines) + "\n"


def text_table(rows, columns) -> str:
    cells = [[_fmt(r.get(k)) for k, _ in columns] for r in rows]
    w = [max([len(h)] + [len(c[j]) for c in cells]) for j, (_, h) in enumerate(columns)]
    out = ["  ".join(h.ljust(x) for (_, h), x in zip(columns, w))]
    out += ["  ".join(v.ljust(x) for v, x in zip(c, w)) for c in cells]
    return "\n".join(out) + "\n"


DESIGN_COLS = [("spec", "spec"), ("method", "method"), ("median_s", "median s"),
               ("times_s", "runs s"), ("objective_N", "certified objective N"),
               ("certified_feasible", "feasible"), ("time_ratio", "time / rcc_opt"),
               ("objective_ratio", "objective / rcc_opt"), ("note", "note")]
MODEL_COLS = [("path", "path"), ("points", "points"), ("median_s", "median s"),
              ("points_per_s", "points/s"), ("note", "note")]
STUDY_COLS = [("mode", "mode"), ("points", "points"), ("wall_s", "wall s"), ("runs_s", "runs s"),
              ("points_per_s", "points/s"), ("speedup_vs_serial", "x serial"), ("status", "status")]
STARTUP_COLS = [("command", "command"), ("median_s", "median s"), ("times_s", "runs s"),
                ("exit", "exit"), ("imports_s", "import time s"),
                ("heavy_imports", "heavy packages imported")]
TARGET_COLS = [("target", "target"), ("status", "status"), ("detail", "detail")]


def write_results(path: Path, data: dict) -> None:
    m, v = data["machine"], data["versions"]
    parts = [
        "# rcc_opt benchmarks\n",
        f"Generated by `python benchmarks/run.py{' ' + data['argv'] if data['argv'] else ''}` on "
        f"{data['date']} ({data['wall_s']:.0f} s in all).\n",
        "Timings are wall-clock on a virtual machine and vary by about 10-30 % between runs "
        f"(load average {data['load_start']} at the start, {data['load_end']} at the end, 1/5/15 "
        f"min, on {m['nproc']} cores; the benchmark's own processes count in it). A ratio close "
        "to its target may fall either side of it on another run.\n",
        "## Machine and versions\n",
        md_table([{"k": "nproc", "v": m["nproc"]}, {"k": "CPU", "v": m["cpu"]},
                  {"k": "memory", "v": m["memory"]}, {"k": "platform", "v": m["platform"]},
                  {"k": "single-core reference (ms, best of 5), at the start",
                   "v": m.get("reference_ms", "?")},
                  {"k": "the same at the end", "v": data.get("reference_end", "?")},
                  {"k": "load average (start / end)", "v": f"{data['load_start']} / {data['load_end']}"}]
                 + [{"k": k, "v": x} for k, x in v.items()], [("k", "item"), ("v", "value")]),
        "## Targets\n",
        md_table(data["targets"], TARGET_COLS),
        "## 1. Design\n",
        "Median wall time of repeated in-process runs (after import; the first run of each method "
        "also pays its one-off caches, see 'runs s'; 'rcc_opt, new NLPs' clears the shared cache "
        "of built NLPs before each run, as a CLI run's one design builds them; rcc_opt's rows and "
        "single-start SLSQP at "
        f"least {CHEAP_REPEAT} runs, brute force and multi-start SLSQP --repeat). Every objective is the certified worst case "
        "(`certify(problem, x, 41)`: 41 x 41 grid over (eps0, theta0) at the friction and "
        "clearance extremes, plus local polish); 'feasible' is the certification's verdict. "
        "SLSQP starts from rcc_opt's GP seed when that is feasible, else from the bound midpoint "
        "(the note says which); the seed's own solve is not in SLSQP's time. SLSQP minimises the "
        "worst objective over the certification's 41 x 41 grid at the friction/clearance extremes "
        "(the same robust objective, without the polish) with the worst "
        "normalised margin >= 0 as its constraint, in rcc_opt's scaling (log K, L_g / L_ref), "
        "finite-difference gradients. Ratios > 1 mean rcc_opt is faster / better.\n",
        md_table(data["design"], DESIGN_COLS),
        "## 2. Model throughput\n",
        "Points of (case x depth) evaluated per second. The numeric path finds each case's "
        "configuration sequence (`evaluate_cases`) and then evaluates the state at every depth "
        "(`grid_states`); the CasADi path evaluates two configurations (`two_point` and "
        "`one_point_lip`, all forces) at every point through `Function.map`, with no sequence "
        "logic, so the two are not the same work.\n",
        md_table(data["model"], MODEL_COLS),
        "## 3. Study throughput\n",
        md_table(data["study"], STUDY_COLS),
        "## 4. Start-up\n",
        "Subprocess wall time (median), the import time from `python -X importtime` (a separate "
        "run) and which heavy packages (" + ", ".join(HEAVY) + ") each command imports.\n",
        md_table(data["startup"], STARTUP_COLS),
        "## Profile of rcc_opt's design on the slowest spec\n",
        "```\n" + data["profile"].strip() + "\n```\n" if data.get("profile") else "(not run)\n",
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(parts))
    os.replace(tmp, path)


def run(*, quick=False, repeat=3, specs=None, out=RESULTS, study_points=None, study_rounds=None,
        brute_kw=None,
        slsqp_kw=None, model_kw=None, startup_design=True, profile=True, argv="",
        say=print) -> dict:
    t0 = time.perf_counter()
    data = {"date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "machine": machine_info(), "versions": versions(), "load_start": load_average(),
            "argv": argv}
    if quick:
        repeat = 1
    paths = design_specs(quick, specs)
    data["design"] = []
    for p in paths:
        say(f"design: {p.stem} ...")
        data["design"] += bench_design(p, repeat=repeat, brute_kw=brute_kw, slsqp_kw=slsqp_kw)
    say(text_table(data["design"], DESIGN_COLS[:-1]))
    say("model throughput ...")
    data["model"] = bench_model(repeat=repeat, **(model_kw or {}))
    say(text_table(data["model"], MODEL_COLS[:-1]))
    n = study_points or (20 if quick else 200)
    rounds = study_rounds or (1 if quick else 3)
    say(f"study ({n} points, {rounds} round{'s' if rounds > 1 else ''}) ...")
    data["study"] = bench_study(n_points=n, rounds=rounds)
    say(text_table(data["study"], STUDY_COLS))
    say("start-up ...")
    data["startup"], data["imports"] = bench_startup(repeat=1 if quick else 3,
                                                     with_design=startup_design)
    say(text_table(data["startup"], STARTUP_COLS))
    data["profile"] = ""
    if profile and data["design"]:
        rcc = [r for r in data["design"] if r["method"] == "rcc_opt"]
        slow = max(rcc, key=lambda r: r["median_s"])["spec"]
        say(f"profile: {slow} ...")
        data["profile"] = profile_design(PROBLEMS / f"{slow}.toml")
    data["targets"] = targets(data["design"], data["study"], data["startup"])
    say(text_table(data["targets"], TARGET_COLS))
    data["load_end"] = load_average()
    data["reference_end"] = reference_speed()  # the host's speed drifts (benchmarks/README.md)
    data["wall_s"] = time.perf_counter() - t0
    write_results(Path(out), data)
    say(f"wrote {out}")
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="1 repeat, the design_paper spec only, a 20-point study")
    ap.add_argument("--repeat", type=int, default=3, help="runs per design timing (median; default 3)")
    ap.add_argument("--spec", action="append", metavar="NAME",
                    help="only this problems/ design spec (stem; repeatable)")
    ap.add_argument("--study-points", type=int, help="study size (default 200, --quick 20)")
    ap.add_argument("--study-rounds", type=int,
                    help="runs of each study mode, interleaved, median (default 3, --quick 1)")
    ap.add_argument("--out", default=str(RESULTS), help="results file (default benchmarks/results.md)")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile of design")
    args = ap.parse_args(argv)
    run(quick=args.quick, repeat=args.repeat, specs=args.spec, out=Path(args.out),
        study_points=args.study_points, study_rounds=args.study_rounds,
        profile=not args.no_profile,
        argv=" ".join(sys.argv[1:] if argv is None else argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
