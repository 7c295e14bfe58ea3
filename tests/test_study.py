"""Trade studies: identical tables on every executor, resume, a killed worker, monotonicity,
[study] validation."""
import json
import re
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import tomllib
from pathlib import Path

import pandas as pd
import pytest

from rcc_opt.cli import main
from rcc_opt.spec import SpecError, load_spec, parse_spec
from rcc_opt.study import plan_study
from rcc_opt.study.run import read_point
from specs import FREE_SUPPORT, PAPER_BOUNDS, WHITNEY_PARTS, errors

ROOT = Path(__file__).resolve().parents[1]

BASE = ('name = "study_test"\n' + WHITNEY_PARTS + errors("1.0 mm", "0.1 deg")
        + FREE_SUPPORT)

STUDY = """
[study]
mode = "sweep"
chunk = 2
[[study.sweep]]
key = "errors.lateral"
values = ["0.4 mm", "0.8 mm", "1.2 mm", "1.6 mm"]
"""

VOLATILE = ["solve_time_s"]  # the only column that depends on the run


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("spec") / "study_test.toml"
    p.write_text(BASE + STUDY)
    return p


@pytest.fixture(scope="module")
def serial(spec_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    assert main(["trade", str(spec_path), "--workers", "1", "--out", str(out), "--format", "md"]) == 0
    return out, pd.read_parquet(out / "study.parquet")


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", memory_limit=0) as lc, Client(lc) as client:
        yield lc, client


def same(a: pd.DataFrame, b: pd.DataFrame):
    pd.testing.assert_frame_equal(a.drop(columns=VOLATILE), b.drop(columns=VOLATILE),
                                  check_exact=True)


def test_report_of_a_study_counts_every_file_it_writes(spec_path, tmp_path, capsys):
    """`report` of a study spec: "wrote N files" counts study.json and the point files too (it
    said 2 files with --format none where it wrote study.json, the table and 4 points)."""
    assert main(["report", str(spec_path), "--format", "none", "--out", str(tmp_path / "r")]) == 0
    files = {f for f in (tmp_path / "r").rglob("*") if f.is_file()}
    names = {str(f.relative_to(tmp_path / "r" / "study_test")) for f in files}
    assert names == {"study.json", "study.csv", "study.parquet",
                     *(f"points/{i:04d}.json" for i in range(4))}, names
    assert f"wrote {len(files)} files under" in capsys.readouterr().out


def test_plan_chunks_do_not_depend_on_workers(spec_path):
    plan = plan_study(load_spec(spec_path))
    assert [p.index for p in plan.points] == [0, 1, 2, 3]
    assert plan.chunks == ((0, 1), (2, 3))


def test_serial_table_and_files(serial):
    out, df = serial
    assert list(df["errors.lateral"]) == [0.4, 0.8, 1.2, 1.6]
    for col in ["status", "Kx", "Ktheta", "Lg", "objective", "worst_eps0", "worst_theta0",
                "worst_mu", "active", "iterations", "solve_time_s", "message"]:
        assert col in df.columns
    assert any(c.startswith("margin.") for c in df.columns)
    assert (df["status"] == "optimal").all(), df["message"].tolist()
    assert (df["Kx"] == 2.0).all()
    csv = pd.read_csv(out / "study.csv")
    assert len(csv) == 4 and list(csv.columns) == list(df.columns)
    assert sorted(p.name for p in (out / "points").iterdir()) == [f"000{i}.json" for i in range(4)]
    assert (out / "report.md").exists() and (out / "fig_sweep_0.png").exists()


def test_lateral_sweep_is_monotone(serial):
    obj = serial[1]["objective"].to_numpy()
    for a, b in zip(obj[:-1], obj[1:]):
        assert b >= a * (1 - 1e-3), obj


def test_processes_give_the_same_table(spec_path, serial, tmp_path):
    assert main(["trade", str(spec_path), "--workers", "2", "--out", str(tmp_path), "--format",
                 "none"]) == 0
    same(pd.read_parquet(tmp_path / "study.parquet"), serial[1])


def test_scheduler_gives_the_same_table(spec_path, serial, cluster, tmp_path):
    lc, _ = cluster
    assert main(["trade", str(spec_path), "--scheduler", lc.scheduler_address, "--out",
                 str(tmp_path), "--format", "none"]) == 0
    same(pd.read_parquet(tmp_path / "study.parquet"), serial[1])


# a Dask worker preload that makes package PKG unimportable: a worker environment without it
NO_PACKAGE = textwrap.dedent("""
    import sys

    class Block:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "PKG":
                raise ModuleNotFoundError(f"No module named {name!r}")

    for m in [m for m in sys.modules if m.split(".")[0] == "PKG"]:
        del sys.modules[m]
    sys.meta_path.insert(0, Block())
""")


@pytest.mark.parametrize("missing", ["rcc_opt", "casadi"])
def test_scheduler_whose_workers_lack_rcc_opt_is_refused_before_any_file(spec_path, tmp_path,
                                                                          capsys, missing):
    """A task the workers cannot unpickle was never answered (the study hung, silently), and a
    worker without CasADi stored every point as failed: the workers are asked first, and the
    command exits 2 naming --scheduler, the worker's error and the fix, with nothing written."""
    import dask
    from distributed import LocalCluster

    block = tmp_path / "no_package.py"
    block.write_text(NO_PACKAGE.replace("PKG", missing))
    with dask.config.set({"distributed.worker.preload": [str(block)]}), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", memory_limit=0) as lc:
        box = {}  # in a thread: without the check the command never returns
        th = threading.Thread(target=lambda: box.setdefault("code", main(
            ["trade", str(spec_path), "--scheduler", lc.scheduler_address, "--out",
             str(tmp_path / "o"), "--format", "none"])), daemon=True)
        th.start()
        th.join(120)
        assert not th.is_alive(), "trade --scheduler hung on workers without rcc_opt"
    err = capsys.readouterr().err
    assert box["code"] == 2, err
    assert err.startswith(f'error: --scheduler = "{lc.scheduler_address}": 1 of the cluster\'s 1 '
                          f'workers cannot import rcc_opt and its solver stack (tcp://'), err
    assert f"ModuleNotFoundError: No module named '{missing}'" in err
    assert "fix: install rcc_opt" in err and not (tmp_path / "o").exists()


# a Dask worker preload: the worker dies at point 3 (exit status 9), every time
DIES_AT_3 = textwrap.dedent("""
    import os
    import rcc_opt.study.run as run

    if not getattr(run, "_dies_at_3", False):  # a preload may run twice in one process
        run._dies_at_3, solve = True, run.solve_point

        def solve_point(base, p, *args):
            if p["index"] == 3:
                os._exit(9)
            return solve(base, p, *args)

        run.solve_point = solve_point
""")


def test_a_chunk_the_dask_cluster_gives_up_on_is_an_error_not_a_traceback(spec_path, tmp_path,
                                                                         capsys):
    """KilledWorker (every worker that ran chunk 1 died) came out as a traceback; now the
    other chunk is solved and the command exits 1 with the chunk, Dask's reason and the
    --resume command, the finished points kept."""
    import dask
    from distributed import LocalCluster

    dies = tmp_path / "dies_at_3.py"
    dies.write_text(DIES_AT_3)
    with dask.config.set({"distributed.worker.preload": [str(dies)],
                          "distributed.scheduler.allowed-failures": 1}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", memory_limit=0) as lc:
        code = main(["trade", str(spec_path), "--scheduler", lc.scheduler_address, "--out",
                     str(tmp_path / "o"), "--format", "none"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith("error: the Dask cluster gave up on chunk 1 (points 2-3), KilledWorker: "
                          "Attempted to run task "), err
    assert "every other chunk is solved" in err and "Traceback" not in err
    assert f"--out {tmp_path / 'o'} --resume --workers 1" in err
    assert sorted(f.name for f in (tmp_path / "o" / "points").glob("*.json")) == [
        "0000.json", "0001.json", "0002.json"]


def test_scheduler_whose_workers_run_another_version_is_refused(spec_path, cluster, tmp_path,
                                                                monkeypatch, capsys):
    import rcc_opt

    lc, _ = cluster
    theirs = rcc_opt.__version__
    monkeypatch.setattr(rcc_opt, "__version__", "9.9.9")  # this command's version, not theirs
    code = main(["trade", str(spec_path), "--scheduler", lc.scheduler_address, "--out",
                 str(tmp_path / "o"), "--format", "none"])
    err = capsys.readouterr().err
    assert code == 2 and f"2 of the cluster's 2 workers run rcc_opt {theirs} (tcp://" in err, err
    assert "this command 9.9.9" in err and not (tmp_path / "o").exists()


def test_resume_recomputes_only_missing_points(spec_path, serial, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(serial[0], out)
    kept = json.loads((out / "points" / "0002.json").read_text())
    (out / "points" / "0001.json").unlink()  # warm-started from point 0 in its chunk
    (out / "points" / "0003.json").unlink()
    from rcc_opt.study import run_study

    res = run_study(spec_path, out, workers=1, resume=True, formats=())
    assert res.computed == 2
    same(res.table, serial[1])
    df = pd.read_parquet(out / "study.parquet")
    assert df.loc[2, "solve_time_s"] == kept["solve_time_s"]  # not recomputed
    assert df.loc[0, "solve_time_s"] == serial[1].loc[0, "solve_time_s"]


def test_resume_of_another_study_is_refused(spec_path, serial, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(serial[0], out)
    other = tmp_path / "other.toml"
    other.write_text(BASE + STUDY.replace('"1.6 mm"', '"1.7 mm"'))
    assert main(["trade", str(other), "--resume", "--out", str(out), "--format", "none",
                 "--workers", "1"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert len(list((out / "points").glob("*.json"))) == 4  # untouched


def test_killed_worker_loses_no_point(spec_path, serial, tmp_path):
    from distributed import Client, LocalCluster

    from rcc_opt.study import run_study

    plan = plan_study(load_spec(spec_path))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", memory_limit=0) as lc, Client(lc) as client:
        box = {}

        def run():
            try:
                box["res"] = run_study(spec_path, tmp_path, scheduler=lc.scheduler_address,
                                       formats=())
            except BaseException as exc:  # noqa: BLE001
                box["exc"] = exc

        th = threading.Thread(target=run)
        th.start()
        pdir = tmp_path / "points"
        deadline = time.time() + 600
        first = None
        while time.time() < deadline and th.is_alive():
            done = sorted(pdir.glob("*.json")) if pdir.is_dir() else []
            if done:
                first = done[0]
                break
            time.sleep(0.05)
        assert first is not None, box
        before = {p.name: p.read_text() for p in pdir.glob("*.json")}
        idx = int(first.stem)
        chunk = next(k for k, c in enumerate(plan.chunks) if idx in c)
        processing = client.processing()
        victim = next((w for w, keys in processing.items()
                       if any(f"chunk{chunk:04d}" in str(k) for k in keys)), None)
        if victim is None:  # that chunk already finished: kill the busy one
            victim = next((w for w, keys in processing.items() if keys), None)
        killed = False
        if victim is not None:
            pid = client.run(os.getpid, workers=[victim])[victim]
            os.kill(pid, signal.SIGKILL)
            killed = True
        th.join(900)
        assert not th.is_alive()
        assert "exc" not in box, box.get("exc")
        assert killed
    res = box["res"]
    same(res.table, serial[1])
    for name, text in before.items():  # the finished points were kept, not recomputed
        assert (pdir / name).read_text() == text


# In a fresh interpreter (no thread: the pool forks, and the forked workers inherit the patch).
# A worker kills itself (exit status 9) at a point as many times as KILLS[how] says, each time
# logged in kills_<index>.  "once": point 1, after saving the file of point 0 (the chunk's point
# already finished) as it was.  "always": point 3 every time, while point 1 of the other chunk
# sleeps 2 s first (that chunk is still running when chunk 1 is given up).  "progress": point 0
# once and point 1 twice (the chunk progresses between its deaths).
DYING = textwrap.dedent("""
    import os, shutil, sys, time
    from pathlib import Path
    import rcc_opt.study.run as run
    parent, solve, how, out = os.getpid(), run.solve_point, sys.argv[1], Path(sys.argv[3])
    KILLS = {"once": {1: 1}, "always": {3: 10**6}, "progress": {0: 1, 1: 2}}[how]

    def solve_point(base, p, *args):
        i = p["index"]
        log = out.parent / f"kills_{i}"
        if os.getpid() != parent and i in KILLS:
            done = len(log.read_text()) if log.exists() else 0
            if done < KILLS[i]:
                if how == "once":
                    shutil.copy(out / "points" / "0000.json", out.parent / "point0_then")
                with open(log, "a") as f:
                    f.write("x")
                os._exit(9)
        if how == "always" and i == 1:
            time.sleep(2.0)
        return solve(base, p, *args)

    run.solve_point = solve_point
    from rcc_opt.cli import main

    code = main(["trade", sys.argv[2], "--workers", "2", "--out", str(out), "--format", "none"])
    print("exit", code)
""")


def _dying(how, spec_path, tmp_path):
    """`trade --workers 2` with the DYING patch: (exit status, stdout, stderr, kills per point)."""
    p = subprocess.run([sys.executable, "-c", DYING, how, str(spec_path), str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and "exit" in p.stdout, p.stderr
    kills = {int(f.name.split("_")[1]): len(f.read_text()) for f in tmp_path.glob("kills_*")}
    return int(p.stdout.split()[-1]), p.stdout, p.stderr, kills


FORKED = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers must be forked")


@FORKED
def test_killed_local_process_loses_no_point(spec_path, serial, tmp_path):
    """A local worker that dies mid-chunk is replaced; the chunk's finished point is reused,
    not solved again, and the table is the serial one."""
    code, stdout, stderr, kills = _dying("once", spec_path, tmp_path)
    assert code == 0 and "(2 local processes)" in stdout, stdout + stderr
    assert kills == {1: 1}
    assert (tmp_path / "o" / "points" / "0000.json").read_text() == (
        tmp_path / "point0_then").read_text()
    same(pd.read_parquet(tmp_path / "o" / "study.parquet"), serial[1])


@FORKED
def test_a_chunk_whose_worker_dies_after_progress_is_tried_again(spec_path, serial, tmp_path):
    """Three deaths in one chunk, each after a new finished point: never given up."""
    code, stdout, stderr, kills = _dying("progress", spec_path, tmp_path)
    assert code == 0, stdout + stderr
    assert kills == {0: 1, 1: 2}
    same(pd.read_parquet(tmp_path / "o" / "study.parquet"), serial[1])


@FORKED
def test_a_chunk_that_kills_its_worker_every_time_is_given_up(spec_path, tmp_path):
    from rcc_opt.study.run import CHUNK_TRIES

    code, stdout, stderr, kills = _dying("always", spec_path, tmp_path)
    assert code == 1, stdout + stderr  # an error, not a traceback
    assert kills == {3: CHUNK_TRIES}  # tried CHUNK_TRIES times in all
    assert stderr.startswith("error: a local worker process died") and "Traceback" not in stderr
    assert (f"died {CHUNK_TRIES} times without finishing a point in between on chunk 1 "
            f"(points 2-3, exit status 9); every other chunk is solved" in stderr), stderr
    assert f"--out {tmp_path / 'o'} --resume --workers 1" in stderr
    # the other chunk was finished meanwhile; of chunk 1 the point before the fatal one is kept
    assert sorted(f.name for f in (tmp_path / "o" / "points").glob("*.json")) == [
        "0000.json", "0001.json", "0002.json"]


# In a fresh interpreter (the pool forks; the workers inherit the patch): point 3 (chunk 1)
# sleeps 1.5 s first; prepare_table logs which point files exist each time it is called.
DRAINED = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import rcc_opt.study.run as run
    solve, prepare, out = run.solve_point, run.prepare_table, Path(sys.argv[2])

    def solve_point(base, p, *args):
        if p["index"] == 3:  # chunk 1's last point waits for chunk 0 (a 1.5 s sleep lost the
            t0 = time.time()  # race on a loaded machine), then leaves the drain time to run
            while not (out / "points" / "0001.json").exists() and time.time() - t0 < 120:
                time.sleep(0.02)
            time.sleep(1.5)
        return solve(base, p, *args)

    def prepare_table():
        with open(out.parent / "drained", "a") as f:
            f.write(",".join(sorted(x.stem for x in (out / "points").glob("*.json"))) + "\\n")
        prepare()

    run.solve_point, run.prepare_table = solve_point, prepare_table
    from rcc_opt.cli import main

    print("exit", main(["trade", sys.argv[1], "--workers", "2", "--out", str(out), "--format",
                        "none"]))
""")


@FORKED
def test_table_libraries_are_imported_while_the_last_chunk_runs(spec_path, serial, tmp_path):
    """Once no chunk is left to start and a worker is idle, the parent imports pandas
    (prepare_table) while the other worker solves, not after the last point: once, before
    chunk 1's last point exists; the table is the serial one."""
    p = subprocess.run([sys.executable, "-c", DRAINED, str(spec_path), str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and "exit 0" in p.stdout, p.stdout + p.stderr
    calls = (tmp_path / "drained").read_text().splitlines()
    assert len(calls) == 1, calls
    # after chunk 0 returned (its points are there), before chunk 1's last point
    assert {"0000", "0001"} <= set(calls[0].split(",")) and "0003" not in calls[0], calls
    same(pd.read_parquet(tmp_path / "o" / "study.parquet"), serial[1])


class _FakeFuture:
    """What _run_dask uses of a distributed Future: a chunk's points as its result."""

    def __init__(self, job):
        self.job = job

    def result(self):
        return [{"index": p["index"]} for p in self.job["points"]]

    def release(self):
        pass

    def cancelled(self):
        return False


def _fake_jobs(n: int, size: int = 2) -> list[dict]:
    """n chunks of `size` points each, as _jobs makes them (the fields _run_dask reads)."""
    return [{"chunk": c, "points": [{"index": size * c + i} for i in range(size)]}
            for c in range(n)]


class _FakeClient:
    def __init__(self, threads):
        self.threads, self.cancelled = threads, []

    def submit(self, fn, job, **kw):
        return _FakeFuture(job)

    def nthreads(self):
        return self.threads

    def cancel(self, futures):
        self.cancelled += [f.job["chunk"] for f in futures]


def test_dask_executor_prepares_the_table_when_a_worker_thread_is_idle(monkeypatch):
    """_run_dask calls on_drain once, as soon as fewer chunks are pending than the cluster has
    worker threads, and not before (a fake client whose chunks finish one at a time)."""
    import distributed

    from rcc_opt.study import run as run_mod

    def wait(pending, timeout, return_when):  # one chunk finishes per call, lowest first
        first = min(pending, key=lambda f: f.job["chunk"])
        return {first}, set(pending) - {first}

    monkeypatch.setattr(distributed, "wait", wait)
    events = []
    jobs = _fake_jobs(5)
    run_mod._run_dask(jobs, lambda rec: events.append(rec["index"]),
                      _FakeClient({"tcp://a": 1, "tcp://b": 2}),
                      on_drain=lambda: events.append("drain"))
    # pending 5, 4, 3 (= 3 threads): no drain; once 2 are pending, one drain (not again at 1)
    assert events == [0, 1, 2, 3, 4, 5, "drain", 6, 7, 8, 9]


def test_spawned_processes_give_the_same_table(spec_path, serial, tmp_path, monkeypatch):
    """Where forking is unsafe (other threads, not Linux) the pool spawns its workers."""
    import rcc_opt.background
    from rcc_opt.study import run_study

    import multiprocessing

    asked, get_context = [], multiprocessing.get_context

    def recorded(method=None):
        asked.append(method)
        return get_context(method)

    monkeypatch.setattr(rcc_opt.background, "fork_is_safe", lambda: False)
    monkeypatch.setattr(multiprocessing, "get_context", recorded)
    res = run_study(spec_path, tmp_path, workers=2, progress=False, formats=())
    assert res.executor == "2 local processes" and asked == ["spawn"]
    same(res.table, serial[1])


BAD = [
    ({"foo": 1, "sweep": [{"key": "errors.lateral", "values": ["1 mm"]}]}, "study.foo"),
    ({"mode": "grid", "sweep": [{"key": "errors.lateral", "values": ["1 mm"]}]}, "study.mode"),
    ({"mode": "sweep"}, "study.sweep"),
    ({"sweep": [{"values": ["1 mm"]}]}, "study.sweep[0].key"),
    ({"sweep": [{"key": "errors.bogus", "values": ["1 mm"]}]}, "study.sweep[0].key"),
    ({"sweep": [{"key": "errors.lateral", "values": ["1 mm"], "range": {}}]}, "study.sweep[0]"),
    ({"sweep": [{"key": "errors.lateral", "values": ["1 mm", "-1 mm"]}]}, "study.sweep[0].values[1]"),
    ({"sweep": [{"key": "contact.friction", "values": ["1 mm"]}]}, "study.sweep[0].values[0]"),
    ({"sweep": [{"key": "errors.lateral", "values": []}]}, "study.sweep[0].values"),
    ({"sweep": [{"key": "errors.lateral", "range": {"start": "0 mm", "stop": "1 mm", "count": 0}}]},
     "study.sweep[0].range.count"),
    ({"sweep": [{"key": "errors.lateral", "range": {"start": "0 mm", "stop": "1 mm", "count": 3,
                                                     "scale": "log"}}]}, "study.sweep[0].range"),
    ({"sweep": [{"key": "errors.lateral", "range": {"start": "0.1 mm", "stop": "1 mm", "count": 3,
                                                     "step": 1}}]}, "study.sweep[0].range.step"),
    ({"sweep": [{"key": "errors.lateral", "values": ["1 mm"]}], "combine": "all"}, "study.combine"),
    ({"sweep": [{"key": "errors.lateral", "values": ["1 mm"]},
                {"key": "contact.friction", "values": [0.1]}, {"key": "errors.lateral", "values": ["2 mm"]}]},
     "study.sweep[2].key"),
    ({"mode": "pareto"}, "study.pareto"),
    ({"mode": "pareto", "pareto": {"key": "support.lateral_stiffness.min", "values": ["1 N/mm"],
                                   "sense": "up"}}, "study.pareto.sense"),
    ({"sweep": [{"key": "hole.depth.max", "values": ["1 mm"]}]}, "study.sweep[0].key"),
    ({"chunk": 0, "sweep": [{"key": "errors.lateral", "values": ["1 mm"]}]}, "study.chunk"),
]


@pytest.mark.parametrize("study,key", BAD, ids=[k for _, k in BAD])
def test_bad_study_tables_name_the_key(study, key):
    import tomllib

    raw = tomllib.loads(BASE)
    raw["study"] = study
    with pytest.raises(SpecError) as e:
        plan_study(parse_spec(raw))
    assert e.value.key == key, str(e.value)
    assert "fix:" in str(e.value)


def test_cli_bad_study_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(BASE + '[study]\nmode = "sweep"\n[[study.sweep]]\nkey = "errors.lateral"\n'
                        'values = ["1 kg"]\n')
    assert main(["trade", str(p), "--out", str(tmp_path / "o"), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "study.sweep[0].values[0]" in err and "Traceback" not in err


def test_cli_no_study_exits_2(tmp_path, capsys):
    p = tmp_path / "nostudy.toml"
    p.write_text(BASE)
    assert main(["trade", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "study" in capsys.readouterr().err


def test_factorial_and_pareto_plans():
    import tomllib

    raw = tomllib.loads(BASE)
    raw["study"] = {"combine": "factorial", "chunk": 2, "sweep": [
        {"key": "errors.lateral", "values": ["0.5 mm", "1 mm"]},
        {"key": "contact.friction", "range": {"start": 0.05, "stop": 0.2, "count": 3}}]}
    plan = plan_study(parse_spec(raw))
    assert len(plan.points) == 6
    assert [p.inputs["contact.friction"] for p in plan.points[:3]] == pytest.approx([0.05, 0.125, 0.2])
    assert plan.chunks == ((0, 1), (2,), (3, 4), (5,))
    raw["study"] = {"mode": "pareto", "pareto": {"key": "support.angular_stiffness.max",
                                                 "range": {"start": "1e4 N*mm/rad",
                                                           "stop": "1e6 N*mm/rad", "count": 3,
                                                           "scale": "log"}}}
    plan = plan_study(parse_spec(raw))
    assert plan.sense == "minimize"
    assert [p.inputs["support.angular_stiffness.max"] for p in plan.points] == pytest.approx([1e4, 1e5, 1e6])


def test_pareto_mask():
    import numpy as np

    from rcc_opt.study.run import pareto_mask

    q = np.array([1.0, 2.0, 3.0, 4.0])
    obj = np.array([1.0, 0.9, 2.0, 1.5])
    ok = np.array([True, True, True, True])
    assert pareto_mask(q, obj, ok, "maximize").tolist() == [False, True, False, True]
    assert pareto_mask(q, obj, ok, "minimize").tolist() == [True, True, False, False]
    # objectives equal to solver precision are a tie, decided by q: a review's front kept an
    # inactive 20 N limit over a 5 N one on a 6e-12 N lower objective (minimize: smaller q)
    q, obj = np.array([5.0, 20.0]), np.array([3.2, 3.2 - 6e-12])
    assert pareto_mask(q, obj, ok[:2], "minimize").tolist() == [True, False]
    assert pareto_mask(q, obj + np.array([0.0, 1e-3]), ok[:2], "minimize").tolist() == [True, False]
    assert pareto_mask(q, obj - np.array([0.0, 1e-3]), ok[:2], "minimize").tolist() == [True, True]


def test_problem_study_specs_plan():
    specs = sorted((ROOT / "problems").glob("study_*.toml"))
    assert len(specs) >= 2
    modes = {plan_study(load_spec(p)).mode for p in specs}
    assert modes == {"sweep", "pareto"}


def test_report_command_runs_the_study_of_a_study_spec(spec_path, serial, tmp_path):
    """`report` on a spec with [study] writes the study (not a design of its base spec)."""
    assert main(["report", str(spec_path), "--out", str(tmp_path), "--format", "md"]) == 0
    out = tmp_path / "study_test"
    assert not (out / "design.json").exists()
    df = pd.read_parquet(out / "study.parquet").drop(columns=VOLATILE)
    pd.testing.assert_frame_equal(df, serial[1].drop(columns=VOLATILE))
    assert "trade study" in (out / "report.md").read_text()


def test_progress_bar_on_a_tty_only():
    import io

    from rcc_opt.study.progress import Progress, _dur

    class Tty(io.StringIO):
        def isatty(self):
            return True

    quiet = io.StringIO()
    bar = Progress(4, stream=quiet, label="s")
    bar.update(2)
    bar.close()
    assert quiet.getvalue() == ""  # not a terminal: silent
    tty = Tty()
    bar = Progress(4, done=1, stream=tty, label="s")
    bar.update(1)
    bar.close()
    text = tty.getvalue()
    assert "2/4 pt" in text and "pt/s" in text and "ETA" in text and text.endswith("\n")
    assert _dur(59) == "59s" and _dur(61) == "1m01s" and _dur(3700) == "1h01m"
    assert _dur(float("nan")) == "?"


def test_infeasible_and_failed_points_are_recorded_and_the_study_goes_on(tmp_path, monkeypatch,
                                                                         capsys):
    import rcc_opt.design.solve as solve

    spec = tmp_path / "study_bad_points.toml"
    spec.write_text(BASE.replace('name = "study_test"', 'name = "study_bad_points"') + """
[study]
mode = "sweep"
[[study.sweep]]
key = "hole.chamfer_width"
values = ["0.8 mm", "2 mm", "3 mm"]
""")
    real = solve.design

    def flaky(s, **kw):  # the 3 mm chamfer point: a solver crash, recorded as failed
        if abs(s.chamfer_width - 3.0) < 1e-9:
            raise RuntimeError("simulated solver crash")
        return real(s, **kw)

    monkeypatch.setattr(solve, "design", flaky)
    assert main(["trade", str(spec), "--workers", "1", "--out", str(tmp_path / "o"),
                 "--format", "none"]) == 0
    df = pd.read_csv(tmp_path / "o" / "study.csv")
    assert list(df["status"]) == ["infeasible", "optimal", "failed"]
    assert "chamfer" in df["message"][0] and "simulated solver crash" in df["message"][2]
    assert df["objective"].isna().tolist() == [True, False, True]
    out = capsys.readouterr().out.splitlines()  # the console says why, under the table
    assert [ln for ln in out if ln.startswith("point ")] == [
        f"point 0: infeasible: {df['message'][0]}", f"point 2: failed: {df['message'][2]}"]


def _worker_env():
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


PRELOADED = ("casadi", "cvxpy", "rcc_opt.design.solve", "rcc_opt.study.preload")


def _worker_modules():
    return [m for m in PRELOADED if m in sys.modules]


def test_local_workers_keep_glibc_malloc_thresholds(monkeypatch):
    """The recommended Dask config (WORKER_CONFIG) removes the nanny's MALLOC_TRIM_THRESHOLD_
    (it slows every design by about 14 %), which the default config sets, and its workers have
    the solver stack imported before their first task (rcc_opt.study.preload); a default
    worker has not."""
    import dask
    from distributed import Client, LocalCluster

    from rcc_opt.study.run import WORKER_CONFIG

    # a nanny also sets the variable in its own process: the clusters of earlier tests leaked it
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with dask.config.set(WORKER_CONFIG), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", memory_limit=0) as lc, Client(lc) as client:
        assert list(client.run(_worker_env).values()) == [None]
        assert list(client.run(_worker_modules).values()) == [list(PRELOADED)]
    # Dask's defaults but for the preload (a user's own config file may name one)
    with dask.config.set({"distributed.worker.preload": []}), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", memory_limit=0) as lc, Client(lc) as client:
        default = dask.config.get("distributed.nanny.pre-spawn-environ").get("MALLOC_TRIM_THRESHOLD_")
        assert list(client.run(_worker_env).values()) == [None if default is None else str(default)]
        assert list(client.run(_worker_modules).values()) == [[]]


def test_a_preload_that_fails_warns_and_lets_the_worker_start(monkeypatch, caplog):
    """rcc_opt.study.preload: the imports are an optimisation, so one that fails is a warning
    (the worker starts; its first task reports the error), not an exception."""
    import casadi

    from rcc_opt.study import preload

    assert preload.PRELOADED is True
    monkeypatch.setattr(casadi, "load_nlpsol", lambda name: (_ for _ in ()).throw(
        RuntimeError("no plugin ipopt")))
    with caplog.at_level("WARNING", logger="rcc_opt.study.preload"):
        assert preload.preload() is False
    assert "did not import (RuntimeError: no plugin ipopt)" in caplog.text


def test_a_lost_scheduler_ends_the_study_with_an_error_naming_the_unfinished_chunks(monkeypatch):
    """A client that loses its scheduler has its futures cancelled and wait() raises a
    CancelledError (a traceback before: wait() was outside any handler); now a StudyError with
    Dask's reason, and the futures not yet cancelled (a partial cancellation) are cancelled."""
    import distributed
    from distributed.client import (CancelledFuturesGroup, FutureCancelledError,
                                    FuturesCancelledError)

    from rcc_opt.study import run as run_mod

    calls = []

    def wait(pending, timeout, return_when):  # chunk 0 returns, then the scheduler is gone
        calls.append(len(pending))
        if len(calls) == 1:
            first = min(pending, key=lambda f: f.job["chunk"])
            return {first}, set(pending) - {first}
        why = "scheduler-connection-lost"
        raise FuturesCancelledError([CancelledFuturesGroup(
            [FutureCancelledError(f"k{f.job['chunk']}", why) for f in pending], why)])

    monkeypatch.setattr(distributed, "wait", wait)
    got = []
    jobs = _fake_jobs(3)
    client = _FakeClient({"a": 1})
    with pytest.raises(run_mod.StudyError) as ei:
        run_mod._run_dask(jobs, lambda rec: got.append(rec["index"]), client)
    assert got == [0, 1] and sorted(client.cancelled) == [1, 2]
    assert str(ei.value) == ("the Dask cluster cancelled the study's 2 unfinished chunks (1, 2; "
                             "reason: scheduler-connection-lost)")
    assert ei.value.rerun.startswith("--resume --scheduler ADDRESS` solves the rest once")


def test_a_task_that_raises_on_a_worker_is_named_with_its_frame(monkeypatch):
    import distributed

    from rcc_opt.study import run as run_mod

    class Raising(_FakeFuture):
        def result(self):
            if self.job["chunk"] == 1:
                raise ValueError("bad warm start. Expected a dict")
            return super().result()

    class Client(_FakeClient):
        def submit(self, fn, job, **kw):
            return Raising(job)

    monkeypatch.setattr(distributed, "wait", lambda pending, timeout, return_when: (
        set(pending), set()))
    got = []
    with pytest.raises(run_mod.StudyError) as ei:
        run_mod._run_dask(_fake_jobs(3), lambda rec: got.append(rec["index"]), Client({"a": 1}))
    assert sorted(got) == [0, 1, 4, 5]  # the other chunks are kept
    msg = str(ei.value)
    assert msg.startswith("chunk 1 (points 2-3) raised ValueError: bad warm start. Expected a "
                          "dict at ") and "test_study.py:" in msg and " in result on a Dask " in msg


def test_a_worker_that_does_not_answer_the_probe_is_refused(monkeypatch):
    import threading as th

    from rcc_opt.study import run as run_mod

    class Client:
        def run(self, *a, **kw):
            th.Event().wait(5)  # a paused worker

    monkeypatch.setattr(run_mod, "PROBE_TIMEOUT_S", 0.2)
    with pytest.raises(SpecError) as ei:
        run_mod.check_workers(Client(), "tcp://x:8786")
    assert ei.value.key == "--scheduler" and "did not answer within 0.2 s" in ei.value.rule


def test_a_worker_that_joins_and_cannot_run_the_study_stops_it(monkeypatch):
    """Workers that join during the study are checked too: a refused one cancels the pending
    chunks and ends the study with the check's error (a bad late joiner hung the study)."""
    import distributed

    from rcc_opt.study import run as run_mod

    class Client(_FakeClient):
        def nthreads(self):  # a second worker has joined after the first look
            self.looks = getattr(self, "looks", 0) + 1
            return self.threads if self.looks <= 2 else {**self.threads, "tcp://new": 1}

    def check(workers):
        assert workers == {"tcp://new"}
        raise SpecError("--scheduler", "tcp://x:8786", "1 of the cluster's 1 workers cannot "
                        "import rcc_opt", "install it")

    def wait(pending, timeout, return_when):
        first = min(pending, key=lambda f: f.job["chunk"])
        return {first}, set(pending) - {first}

    monkeypatch.setattr(distributed, "wait", wait)
    monkeypatch.setattr(run_mod, "CHECK_JOINED_S", -1.0)
    client = Client({"tcp://a": 1})
    with pytest.raises(SpecError):
        run_mod._run_dask(_fake_jobs(3, 1), lambda rec: None,
                          client, check=check, checked={"tcp://a"})
    assert sorted(client.cancelled) == [1, 2]


def test_a_cluster_without_workers_gets_one_note(monkeypatch, capsys):
    """The study waits for workers (an adaptive cluster may start some) but says so, once; a
    worker without rcc_opt that joins leaves at once (Dask stops a worker that cannot
    unpickle its task), so the note names that cause."""
    import distributed

    from rcc_opt.study import run as run_mod

    calls = []

    def wait(pending, timeout, return_when):  # three idle seconds, then everything at once
        calls.append(1)
        if len(calls) < 4:
            raise TimeoutError
        return set(pending), set()

    monkeypatch.setattr(distributed, "wait", wait)
    monkeypatch.setattr(run_mod, "CHECK_JOINED_S", -1.0)
    monkeypatch.setattr(run_mod, "NO_WORKERS_NOTE_S", -1.0)
    run_mod._run_dask(_fake_jobs(2), lambda rec: None, _FakeClient({}), check=lambda ws: ws)
    err = capsys.readouterr().err
    assert err.count("note: the Dask cluster has had no worker for -1 s; the study waits") == 1
    assert "a worker without rcc_opt leaves as soon as it gets a task" in err


def test_readme_dask_config_file_sets_every_worker_config_key():
    """The README's etc/dask/rcc.yaml for one's own cluster says what WORKER_CONFIG says."""
    import re

    import yaml

    from rcc_opt.study.run import WORKER_CONFIG

    text = (ROOT / "README.md").read_text()
    block = re.search(r"`etc/dask/rcc.yaml`.*? holding\n\n```yaml\n(.*?)```", text, re.S)
    assert block, "the README's Dask config block is gone"
    conf = yaml.safe_load(block.group(1))
    for key, value in WORKER_CONFIG.items():
        got = conf
        for part in key.split("."):
            got = got[part]
        assert got == value, (key, got, value)


def test_bad_sweep_key_suggests_and_lists_the_keys():
    raw = tomllib_loads(BASE + '[study]\n[[study.sweep]]\nkey = "errors.lateal"\nvalues = [1]\n')
    with pytest.raises(SpecError) as ei:
        plan_study(parse_spec(raw))
    assert "did you mean 'errors.lateral'?" in ei.value.rule and "payload.mass" in ei.value.rule


def tomllib_loads(text):
    import tomllib

    return tomllib.loads(text)


def test_range_point_out_of_bounds_reads_in_the_users_terms(tmp_path):
    """A range point outside a key's bounds: the message gives the point in rad and deg, names
    the spec file, and does not claim the value was written without a unit."""
    from rcc_opt.spec import SpecError, load_spec
    from rcc_opt.study.plan import plan_study

    text = (Path(__file__).resolve().parents[1] / "problems" / "study_sweep.toml").read_text()
    text = text.replace('key = "hole.chamfer_width"\nvalues = ["0.8 mm", "1.2 mm", "2 mm", "3 mm"]',
                        'key = "hole.chamfer_angle"\nrange = {start = "20 deg", stop = "95 deg", count = 3}')
    assert "95 deg" in text
    f = tmp_path / "angle_sweep.toml"
    f.write_text(text)
    with pytest.raises(SpecError) as ei:
        plan_study(load_spec(f))
    msg = ei.value.located()
    assert msg.startswith(f"{f}: study.sweep[2].range (point 2: 1.65806 rad = 95 deg)")
    assert "without a unit" not in msg and "must be strictly between 0 and 90 deg" in msg


def test_angle_sweep_is_shown_in_degrees_and_stored_in_rad(tmp_path, capsys):
    """Reports and the console show a swept angle in deg; study.csv keeps base units (rad)."""
    import math

    spec = tmp_path / "angle_study.toml"
    spec.write_text(BASE + '\n[study]\nmode = "sweep"\n[[study.sweep]]\nkey = "errors.angular"\n'
                    'values = ["0.05 deg", "0.2 deg"]\n')
    out = tmp_path / "out"
    assert main(["trade", str(spec), "--workers", "1", "--out", str(out), "--format", "md"]) == 0
    console = capsys.readouterr().out
    assert "errors.angular deg" in console
    rows = [ln.split() for ln in console.splitlines() if ln.split()[:1] in (["0"], ["1"])]
    assert [r[1] for r in rows] == ["0.05", "0.2"]
    df = pd.read_csv(out / "study.csv")
    assert df["errors.angular"].tolist() == pytest.approx([math.radians(0.05), math.radians(0.2)])
    md = (out / "report.md").read_text()
    assert "| errors.angular | deg | 0.05, 0.2 (study.csv: rad) |" in md
    assert "| errors.angular (deg) |" in md and "| 0 | 0.05 | optimal" in md


def test_log_axis_labels_plain_numbers_and_minor_ticks_only_when_decades_are_few():
    """Sweep figure: log-axis labels are plain numbers (matplotlib's minor labels are large
    mathtext); minor ticks are labelled only when fewer than two decades are marked in view."""
    from matplotlib.ticker import NullFormatter

    from rcc_opt.study.plan import Axis
    from rcc_opt.study.report import sweep_figure

    df = pd.DataFrame({"errors.lateral": [0.4, 0.8, 1.2], "status": ["optimal"] * 3,
                       "Kx": [1.0, 1.0, 1.0], "Ktheta": [5000.0, 5400.0, 5800.0],
                       "Lg": [10.0, 20.0, 30.0], "objective": [1.0, 2.0, 3.0],
                       "sweep": ["errors.lateral"] * 3, "chain": [0, 0, 0]})
    ax_kx, ax_kt = sweep_figure(df, Axis("errors.lateral", "length", (), (), "study.sweep[0]")).axes[:2]
    assert ax_kt.get_yscale() == "log"
    assert not isinstance(ax_kt.yaxis.get_minor_formatter(), NullFormatter)
    assert ax_kt.yaxis.get_minor_formatter()(5400.0, 0) == "5400"
    # K_x = 1 throughout: a flat view of 0.8 to 1.25 (_flat_view), its minor ticks labelled
    assert ax_kx.get_ylim() == pytest.approx((0.8, 1.25))
    assert ax_kx.yaxis.get_major_formatter()(1.0, 0) == "1"
    # many decades in view: no minor labels
    df2 = df.assign(Ktheta=[5000.0, 5e5, 5e7])
    ax_many = sweep_figure(df2, Axis("errors.lateral", "length", (), (), "study.sweep[0]")).axes[1]
    assert isinstance(ax_many.yaxis.get_minor_formatter(), NullFormatter)
    # one decade mark in view (5000 to 60000): minor labels at 2 and 5 times a power of ten only
    df["Ktheta"] = [5000.0, 15000.0, 60000.0]
    ax_kt = sweep_figure(df, Axis("errors.lateral", "length", (), (), "study.sweep[0]")).axes[1]
    f = ax_kt.yaxis.get_minor_formatter()
    assert [f(v, 0) for v in (5000.0, 20000.0, 30000.0, 50000.0)] == ["5000", "20000", "", "50000"]
    assert ax_kt.yaxis.get_major_formatter()(10000.0, 0) == "10000"


def test_points_without_a_design_are_marked_on_the_x_axis_not_at_a_value():
    """An infeasible point has no K_x ... objective: its marker sits on the x axis (axes
    coordinates), not at a y that reads as a design (it was drawn at the lowest optimal value);
    the objective axis names the objective; the Pareto figure draws each design once."""
    from rcc_opt.study.plan import Axis
    from rcc_opt.study.report import pareto_figure, sweep_figure

    nan = float("nan")
    df = pd.DataFrame({"errors.lateral": [0.4, 0.8, 1.2], "status": ["optimal", "optimal", "infeasible"],
                       "Kx": [1.0, 2.0, nan], "Ktheta": [5000.0, 5400.0, nan],
                       "Lg": [10.0, 20.0, nan], "objective": [1.0, 2.0, nan],
                       "sweep": ["errors.lateral"] * 3, "chain": [0, 0, 0],
                       "pareto": [True, False, False]})
    axis = Axis("errors.lateral", "length", (), (), "study.sweep[0]")
    fig = sweep_figure(df, axis, "peak_contact_force")
    for ax in fig.axes:
        marks = [ln for ln in ax.get_lines() if ln.get_label() == "infeasible (no design)"]
        assert len(marks) == 1
        m = marks[0]
        assert list(m.get_xdata()) == [1.2] and list(m.get_ydata()) == [0.0]
        # y in axes coordinates: the bottom edge whatever the data or the log scale
        assert m.get_transform() == ax.get_xaxis_transform()
        assert ax.get_ylim()[0] > 0 or ax.get_yscale() == "linear"
    assert fig.axes[3].get_ylabel() == "worst-case peak contact force (N)"
    ax = pareto_figure(df, axis, "minimize", "peak_insertion_force").axes[0]
    labels = {ln.get_label(): ln for ln in ax.get_lines()}
    assert list(labels["dominated designs"].get_xdata()) == [0.8]  # the front's point not twice
    assert list(labels["Pareto front (non-dominated)"].get_xdata()) == [0.4]
    assert "infeasible (no design)" in labels
    assert ax.get_ylabel() == "certified worst-case peak insertion force (N)"


def test_pareto_log_axis_reads_as_the_tables_print_numbers():
    """A log x axis of the Pareto figure is labelled 1, 10 as the sweep figures are (it read
    10^0, 10^1)."""
    from rcc_opt.study.plan import Axis
    from rcc_opt.study.report import pareto_figure

    df = pd.DataFrame({"limits.max_contact_force": [1.0, 3.0, 10.0, 30.0],
                       "status": ["optimal"] * 4, "objective": [4.0, 3.0, 2.0, 1.0],
                       "pareto": [True] * 4})
    axis = Axis("limits.max_contact_force", "force", (), (), "study.pareto", from_range=True)
    ax = pareto_figure(df, axis, "minimize", "peak_insertion_force").axes[0]
    assert ax.get_xscale() == "log"
    assert ax.xaxis.get_major_formatter()(10.0, 0) == "10"


def test_a_swept_key_the_base_spec_gives_as_a_range_has_a_null_input(tmp_path):
    """Two one-at-a-time sweeps, one over a key the base spec gives as a range (friction) or
    not at all (a limit): the other sweep's points have no base value for it.  It was nan in
    the point records, and `trade` died on JSON ("Out of range float values"), exit 1."""
    base = BASE.replace("friction = 0.1", "friction = {min = 0.1, max = 0.3}")
    spec = tmp_path / "ranges.toml"
    spec.write_text(base + '\n[study]\n[[study.sweep]]\nkey = "errors.lateral"\n'
                    'values = ["0.5 mm", "1 mm"]\n[[study.sweep]]\nkey = "contact.friction"\n'
                    'values = [0.1, 0.2]\n[[study.sweep]]\nkey = "limits.max_contact_force"\n'
                    'values = ["50 N"]\n')
    out = tmp_path / "out"
    assert main(["trade", str(spec), "--workers", "1", "--out", str(out), "--format", "none"]) == 0
    df = pd.read_csv(out / "study.csv")
    assert len(df) == 5 and (df["status"] == "optimal").all()
    assert df["contact.friction"].isna().tolist() == [True, True, False, False, True]
    assert df["limits.max_contact_force"].isna().tolist() == [True] * 4 + [False]
    rec = json.loads((out / "points" / "0000.json").read_text())
    assert rec["inputs"]["contact.friction"] is None and rec["inputs"]["errors.lateral"] == 0.5


def test_a_swept_angle_without_a_unit_gets_the_spec_s_note(tmp_path, capsys):
    """`evaluate` and `design` note an angle written without a unit (read in rad); a sweep's
    values and range ends did not."""
    spec = tmp_path / "bare_angle.toml"
    spec.write_text(BASE + '\n[study]\n[[study.sweep]]\nkey = "errors.angular"\n'
                    'values = [0.001, "0.1 deg"]\n[[study.sweep]]\nkey = "hole.chamfer_angle"\n'
                    'range = {start = 0.6, stop = "50 deg", count = 2}\n')
    assert main(["trade", str(spec), "--workers", "1", "--out", str(tmp_path / "o"),
                 "--format", "none"]) == 0
    err = capsys.readouterr().err
    assert ("note: study.sweep[0].values[0] = 0.001 has no unit: read as 0.001 rad (0.0572958 "
            "deg)") in err
    assert "note: study.sweep[1].range.start = 0.6 has no unit" in err
    assert "values[1]" not in err and "range.stop" not in err


# a review's study (tight fit, payload, L_g bound swept): point 7's L_g sits 2.2e-8 mm above
# its bound, and its last digits differed between --workers 1 and --workers 2
F_TIGHT = """\
name = "f_tight"
[peg]
diameter = "12.694 mm"
[hole]
diameter = "12.700 mm"
chamfer_width = "1 mm"
chamfer_angle = "45 deg"
depth = "20 mm"
[contact]
friction = 0.1
""" + errors("0.5 mm", "0.01 deg") + PAPER_BOUNDS.replace('"100 N"', '"200 N"') + """[study]
combine = "factorial"
[[study.sweep]]
key = "errors.angular"
values = ["0.005 deg", "0.02 deg"]
[[study.sweep]]
key = "support.compliance_center.max"
values = ["3 mm", "15 mm", "100 mm"]
[[study.sweep]]
key = "payload.mass"
values = ["0.2 kg", "1 kg"]
[payload]
mass = "0.5 kg"
com_distance = "60 mm"
lateral_acceleration = "-3 m/s^2"
"""


def test_cached_nlps_give_a_chunk_bitwise_its_fresh_results():
    """The cause of the executor difference (README, trade): the chunk of point 7 designed on
    fresh NLPs and again on the NLPs the first run cached.  An NLP without objective rows (every
    scenario blocked on the chamfer) had its cached objective-row mask overwritten by the
    working-set selection (DesignNLP._near), so its second use started IPOPT elsewhere and
    point 7's L_g (2.2e-8 mm above its bound) came out ...75337e-08 instead of ...69861e-08;
    now every field but the solve time is the same."""
    import tomllib

    from rcc_opt.design.nlp import clear_nlp_cache
    from rcc_opt.spec import parse_spec
    from rcc_opt.study.plan import plan_study
    from rcc_opt.study.run import _jobs, solve_chunk

    spec = parse_spec(tomllib.loads(F_TIGHT))
    plan = plan_study(spec)
    job = next(j for j in _jobs(spec, plan, {}, None) if any(p["index"] == 7 for p in j["points"]))
    clear_nlp_cache()
    first, again = solve_chunk(job), solve_chunk(job)
    assert len(first) == len(again) == len(job["points"])
    for a, b in zip(first, again):
        assert a["status"] == b["status"] == "optimal"
        a, b = dict(a), dict(b)
        a.pop("solve_time_s"), b.pop("solve_time_s")
        assert a == b
    lg = [r["support"]["Lg"] for r in first if r["index"] == 7][0]
    assert 0 < lg < 1e-7  # the value at its bound that used to differ


def test_a_column_the_sweep_does_not_move_is_drawn_flat_with_plain_ticks():
    """A review's L_g, constant to 1e-13 mm over a sweep, had the axis "1e-13+2.923729964" with
    ticks 57.003 to 62.004: such a column is viewed +-5 % around its value (log: a factor
    1.25), and linear axes carry no offset."""
    from rcc_opt.study.plan import Axis
    from rcc_opt.study.report import sweep_figure

    lg = 2.923729964
    df = pd.DataFrame({"errors.lateral": [0.4, 0.8, 1.2], "status": ["optimal"] * 3,
                       "Kx": [1.0, 1.0 + 1e-13, 1.0], "Ktheta": [5000.0, 5400.0, 5800.0],
                       "Lg": [lg, lg + 1e-13, lg - 1e-13], "objective": [1.2, 1.5, 1.9],
                       "sweep": ["errors.lateral"] * 3, "chain": [0, 0, 0]})
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = sweep_figure(df, Axis("errors.lateral", "length", (), (), "study.sweep[0]"))
    FigureCanvasAgg(fig).draw()  # (the figure's own canvas draws nothing: no offset text)
    ax_kx, ax_kt, ax_lg, ax_obj = fig.axes[:4]
    assert ax_lg.get_ylim() == pytest.approx((0.95 * lg, 1.05 * lg), rel=1e-12)
    assert ax_kx.get_yscale() == "log"
    assert ax_kx.get_ylim() == pytest.approx((1 / 1.25, 1.25), rel=1e-9)
    for ax in (ax_lg, ax_obj):
        assert ax.yaxis.get_offset_text().get_text() == ""
        labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        assert labels and all(len(t) <= 6 for t in labels), labels
    lo, hi = ax_lg.get_ylim()
    ticks = [t for t in ax_lg.get_yticks() if lo <= t <= hi]
    assert min(ticks) > 2.7 and max(ticks) < 3.1, ticks
    # a column that moves keeps matplotlib's view
    assert ax_kt.get_ylim()[0] <= 5000.0 and ax_kt.get_ylim()[1] >= 5800.0
    assert ax_kt.get_ylim()[1] / ax_kt.get_ylim()[0] < 1.25 * 1.25
    # a flat log column off a decade still gets labels (they were set up for the view before
    # the flat one: reports/study_sweep's K_theta = 5000 panel had none)
    df["Ktheta"] = [5000.0, 5000.0, 5000.0]
    fig = sweep_figure(df, Axis("errors.lateral", "length", (), (), "study.sweep[0]"))
    FigureCanvasAgg(fig).draw()
    ax = fig.axes[1]
    lo, hi = ax.get_ylim()
    shown = [t.get_text() for t in ax.get_yticklabels(minor=True) + ax.get_yticklabels()
             if t.get_text() and lo <= t.get_position()[1] <= hi]
    assert "5000" in shown, shown
    # a change of 1e-5 (relative) is a change, not a flat column, and its ticks carry no
    # offset (matplotlib's would be "+1e3" beside 0.000 ... 0.010); all zeros view -1 to 1
    df["Lg"] = [0.0, 0.0, 0.0]
    df["objective"] = [1000.0, 1000.005, 1000.01]
    fig = sweep_figure(df, Axis("errors.lateral", "length", (), (), "study.sweep[0]"))
    FigureCanvasAgg(fig).draw()
    assert fig.axes[2].get_ylim() == pytest.approx((-1.0, 1.0))
    lo, hi = fig.axes[3].get_ylim()
    assert hi - lo < 0.1 and lo <= 1000.0 and hi >= 1000.01
    assert fig.axes[3].yaxis.get_offset_text().get_text() == ""
    assert "1000.000" in [t.get_text() for t in fig.axes[3].get_yticklabels()]


def test_every_bad_value_of_a_sweep_is_named_in_one_run(tmp_path, capsys):
    """A review's sweep with two bad values was told of one: each value that gives an invalid
    spec is named (after the values with a wrong unit, which are checked first), by `trade`
    and by `report` beside another spec's error."""
    from rcc_opt.study.plan import plan_study

    text = BASE + STUDY.replace('["0.4 mm", "0.8 mm", "1.2 mm", "1.6 mm"]',
                                '["0.4 mm", "-1 mm", "1.2 mm", "-2 mm"]')
    with pytest.raises(SpecError) as ei:
        plan_study(parse_spec(tomllib.loads(text)))
    keys = [e.key for e in (ei.value, *ei.value.others)]
    assert keys == ["study.sweep[0].values[1]", "study.sweep[0].values[3]"], keys
    units = BASE + STUDY.replace('["0.4 mm", "0.8 mm", "1.2 mm", "1.6 mm"]',
                                 '["7 N", "-1 mm", "2 deg"]')
    with pytest.raises(SpecError) as ei:
        plan_study(parse_spec(tomllib.loads(units)))
    assert [e.key for e in (ei.value, *ei.value.others)] == ["study.sweep[0].values[0]",
                                                             "study.sweep[0].values[2]"]
    # and every sweep's, not the first's alone
    two = units + ('[[study.sweep]]\nkey = "errors.angular"\nvalues = ["0.05 N", "0.1 deg"]\n')
    with pytest.raises(SpecError) as ei:
        plan_study(parse_spec(tomllib.loads(two)))
    assert [e.key for e in (ei.value, *ei.value.others)] == [
        "study.sweep[0].values[0]", "study.sweep[0].values[2]", "study.sweep[1].values[0]"]
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(text)
    b.write_text(text.replace('name = "study_test"', 'name = "other"').replace(
        "friction = 0.1", "friction = 2.5"))
    assert main(["report", str(a), str(b), "--out", str(tmp_path / "r")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error: ")]
    assert len(err) == 3, err
    assert "values[1]" in err[0] and "values[3]" in err[1] and "contact.friction" in err[2]
    assert not (tmp_path / "r").exists()


def test_a_point_that_repeats_the_base_spec_is_solved_once(tmp_path):
    """Two one-at-a-time sweeps that both include their key's base value give the base spec
    twice (a review: points 2 and 6, apart in the 11th digit): the repeat is in no chunk and
    copies the first's design; the report says so."""
    from rcc_opt.design.solve import design
    from rcc_opt.study.plan import plan_study

    study = """
[study]
mode = "sweep"
[[study.sweep]]
key = "errors.lateral"
values = ["0.4 mm", "1 mm", "1.6 mm"]
[[study.sweep]]
key = "errors.angular"
values = ["0.05 deg", "0.1 deg"]
"""
    text = BASE + study
    spec = parse_spec(tomllib.loads(text))
    plan = plan_study(spec)
    assert plan.same_as == {4: 1}
    assert all(4 not in c for c in plan.chunks) and sorted(i for c in plan.chunks for i in c) == [
        0, 1, 2, 3]
    p = tmp_path / "twice.toml"
    p.write_text(text)
    out = tmp_path / "o"
    assert main(["trade", str(p), "--workers", "1", "--out", str(out), "--format", "md"]) == 0
    df = pd.read_csv(out / "study.csv")
    for col in ("status", "Kx", "Ktheta", "Lg", "objective"):
        assert df.loc[4, col] == df.loc[1, col], col
    assert df.loc[4, "sweep"] == "errors.angular" and df.loc[1, "sweep"] == "errors.lateral"
    rec = json.loads((out / "points" / "0004.json").read_text())
    first = json.loads((out / "points" / "0001.json").read_text())
    assert rec["same_as"] == 1 and rec["solve_time_s"] == 0.0 and rec["iterations"] == 0
    assert rec["message"] == first["message"] + " (the same spec as point 1: its result, not " \
                             "solved again)"
    assert rec["chain"] == 1 and rec["assign"] == [["errors.angular", "0.1 deg"]]
    assert rec["support"] == first["support"] and rec["warm_start"] is False
    from rcc_opt.study.plan import point_spec

    assert rec["spec_sha256"] == point_spec(spec, plan.points[4], plan.axes).sha256
    assert json.loads((out / "study.json").read_text())["same_as"] == {"4": 1}
    # the copied design is the base spec's own (to the exchange loop's tolerance: row 1 was
    # warm-started from row 0)
    ref = design(spec)
    assert df.loc[1, "objective"] == pytest.approx(ref.objective, rel=1e-3)
    md = (out / "report.md").read_text()
    assert "point 4 is the same spec as point 1" in md
    lo = float(re.search(r"design time per point ([0-9.e-]+) s", md).group(1))
    assert lo > 0  # the copy's 0 s is not a design time
    # the progress counts the points solved, not the repeat (a review: the bar overshot)
    import rcc_opt.study.run as run_mod

    seen = {}

    class Bar:
        def __init__(self, total, done=0, **k):
            seen.update(total=total, done=done, updates=0)

        def update(self, n):
            seen["updates"] += n

        def close(self):
            pass

    for f in ("0001.json", "0002.json", "0003.json"):  # two chunks to solve: the pool polls
        (out / "points" / f).unlink()
    (out / "mine.txt").write_text("mine")
    (out / "fig_sweep_draft.png").write_text("mine")  # a user's, by the figures' name pattern
    (out / "points" / "my_data.json").write_text("{}")
    assert (out / "report.md").is_file() and list(out.glob("fig_sweep_*.png"))
    orig = run_mod.Progress
    run_mod.Progress = Bar
    try:
        assert main(["trade", str(p), "--workers", "2", "--out", str(out), "--format", "none",
                     "--resume"]) == 0
    finally:
        run_mod.Progress = orig
    assert seen == {"total": 4, "done": 1, "updates": 3}, seen
    # that run, with fewer formats, removed the earlier study's report files; a user's stay
    assert not (out / "report.md").exists() and not list(out.glob("fig_sweep_[0-9]*.png"))
    assert (out / "mine.txt").is_file() and (out / "fig_sweep_draft.png").is_file()
    # a fresh run (no --resume) removes the earlier study's point files, not a user's
    assert main(["trade", str(p), "--workers", "1", "--out", str(out), "--format", "none"]) == 0
    assert (out / "points" / "my_data.json").is_file()
    # an axis whose one value is its base value: an empty chain, no empty chunk
    one = BASE + study.replace('values = ["0.05 deg", "0.1 deg"]', 'values = ["0.1 deg"]')
    pl = plan_study(parse_spec(tomllib.loads(one)))
    assert pl.same_as == {3: 1} and all(pl.chunks) and len(pl.chunks) == 1


def test_a_repeat_is_the_same_parsed_spec_not_the_same_swept_values():
    """errors.lateral.min of a half-width h is -h (a review: +h, so a point of the angular
    sweep was called the same spec as the lateral.min = +h point, whose box is [h, h]); a
    repeat is decided on the parsed specs."""
    from rcc_opt.study.plan import plan_study

    study = """
[study]
mode = "sweep"
[[study.sweep]]
key = "errors.lateral.min"
values = ["-1 mm", "0 mm", "1 mm"]
[[study.sweep]]
key = "errors.angular"
values = ["0.05 deg", "0.1 deg"]
"""
    plan = plan_study(parse_spec(tomllib.loads(BASE + study)))
    assert [p.inputs["errors.lateral.min"] for p in plan.points] == [-1.0, 0.0, 1.0, -1.0, -1.0]
    assert plan.same_as == {4: 0}  # lateral.min = -1 mm is the base box [-1, 1]
