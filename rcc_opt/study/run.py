"""Run a study: every point a full robust design, chunk by chunk, on any executor; resumable.

Executors (identical tables: the chunks, hence the warm-start chains, depend only on the spec):

* serial (``workers=1``, or fewer than two chunks to run): in this process;
* local processes (``workers=N``): N worker processes of this module's own (multiprocessing,
  one pipe each), forked from this process where that is safe, else spawned (a script that
  calls run_study then needs the ``if __name__ == "__main__":`` guard); no Dask needed;
* an existing Dask cluster (``scheduler="tcp://host:8786"``, or a ``client``).

A task is one chunk: the base spec as a plain dict (never a solver object), the chunk's points
and the records already known.  The worker builds its own problems and solvers.  Each finished
point is written atomically as ``points/NNNN.json``: by the worker itself when the output folder
is visible to it (local processes, or a cluster on this machine; a worker killed mid-chunk loses
none of the points it finished, and the retried task reuses them), and by the client when the
chunk's result arrives.
``resume=True`` keeps the point files of an interrupted run of the same study (same spec
contents, grid and version: ``study.json`` holds the hash) and solves only the missing points,
warm-started from the stored neighbour exactly as in an uninterrupted run.

Point file (``points/NNNN.json``)::

    {"index", "study_hash", "sweep", "chain", "assign": [[key, raw value], ...],
     "inputs": {key: base-unit value}, "status": "optimal"|"infeasible"|"failed", "message",
     "support": {"Kx", "Kt", "Lg"} | null, "objective": N | null,
     "worst": {"eps0", "theta0", "mu"} | null,
     "constraints": [{"name", "margin", "unit", "active"}], "iterations", "solve_time_s",
     "warm_start": bool, "spec_sha256"}
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..io import (REPORT_MANIFEST, replace_report, report_files, write_bytes_atomic,
                  write_json_atomic)
from ..spec import SpecError, Spec, parse_spec
from .plan import Plan, Point, plan_study, point_spec
from .progress import Progress

POINT_DIR = "points"
CONNECT_TIMEOUT = "30s"  # to an existing Dask scheduler (--scheduler)

# Dask settings recommended for a Dask cluster of this machine's cores (README; the benchmark's
# pre-started LocalCluster uses them; rcc_opt's own local processes need no Dask).
# * The solves hold the GIL; every periodic callback of a worker's event loop (the 10 ms
#   statistical profiler, the 20 ms tick monitor, the 0.5 s system monitor) must take it from
#   the solving thread.  On the 200-point benchmark sweep with 2 workers these three settings
#   cut the summed design time from 44.4 s to 40.6 s (serial: 37.3 s).
# * The nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, which turns off glibc's dynamic
#   malloc thresholds; the many small numpy and CasADi allocations of a design then run 14 %
#   slower (design_paper: 0.200 s against 0.175 s per design in a plain process).  None unsets it
#   (a nanny also sets the variable in the process that runs it, so a default LocalCluster
#   started earlier in the same process leaks it to later ones).
# * Preload (rcc_opt/study/preload.py): each worker imports the solver stack as it starts
#   (about 0.9 s), not in the first task of a study.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.worker.preload": ["rcc_opt.study.preload"],
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s",
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


# ------------------------------------------------------------------------------ one point

def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _point_record(p: dict, r, elapsed: float, warm: bool, study_hash: str, sha: str) -> dict:
    support = None if r.support is None else {k: float(r.support[k]) for k in ("Kx", "Kt", "Lg")}
    worst = None
    if r.worst is not None:
        worst = {k: float(r.worst.scenario[k]) for k in ("eps0", "theta0", "mu")}
    cons = [{"name": c["name"], "margin": _f(c.get("margin")), "unit": c.get("unit"),
             "active": bool(c.get("active"))} for c in r.constraints]
    return {"index": p["index"], "study_hash": study_hash, "sweep": p["sweep"], "chain": p["chain"],
            "assign": [list(a) for a in p["assign"]], "inputs": p["inputs"], "status": r.status,
            "message": r.message, "support": support,
            "objective": _f(r.objective) if r.status == "optimal" else None,
            "worst": worst, "constraints": cons, "iterations": int(r.solver.get("iterations") or 0),
            "solve_time_s": elapsed, "warm_start": warm, "spec_sha256": sha}


def solve_point(base: Spec, p: dict, warm: dict | None, n_grid: int, study_hash: str) -> dict:
    """Design one point; a failure of any kind is a record (status "failed"), never a raise."""
    from ..design.solve import design

    t0 = time.perf_counter()
    sha = ""
    try:
        spec = point_spec(base, tuple(tuple(a) for a in p["assign"]))
        sha = spec.sha256
        r = design(spec, n_grid=n_grid, warm_start=warm)
        rec = _point_record(p, r, time.perf_counter() - t0, warm is not None, study_hash, sha)
    except Exception as exc:  # noqa: BLE001 - recorded, the study goes on
        rec = {"index": p["index"], "study_hash": study_hash, "sweep": p["sweep"],
               "chain": p["chain"], "assign": [list(a) for a in p["assign"]],
               "inputs": p["inputs"], "status": "failed",
               "message": f"{type(exc).__name__}: {exc}", "support": None, "objective": None,
               "worst": None, "constraints": [], "iterations": 0,
               "solve_time_s": time.perf_counter() - t0, "warm_start": warm is not None,
               "spec_sha256": sha}
    return json.loads(json.dumps(rec, allow_nan=False))  # exactly what a point file holds


def point_path(points_dir, index: int) -> Path:
    return Path(points_dir) / f"{index:04d}.json"


def read_point(points_dir, index: int, study_hash: str) -> dict | None:
    """A stored point record of this study, or None (absent, unreadable or another study)."""
    try:
        rec = json.loads(point_path(points_dir, index).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("study_hash") != study_hash or rec.get("index") != index:
        return None
    return rec


def write_point(points_dir, rec: dict) -> None:
    write_json_atomic(point_path(points_dir, rec["index"]), rec)


def _warm(rec: dict | None) -> dict | None:
    return rec["support"] if rec is not None and rec["status"] == "optimal" else None


def solve_chunk(job: dict) -> list[dict]:
    """Task body: solve a chunk's points in order, each warm-started from the one before.

    job: {"raw", "name", "source", "points": [point dicts], "known": {index: record},
    "n_grid", "study_hash", "points_dir"}.  Runs in a worker: builds everything from the dict.
    """
    base = parse_spec(job["raw"], name=job["name"], source=job["source"])
    pdir = job.get("points_dir")
    shared = bool(pdir) and os.path.isdir(pdir)
    known = {int(k): v for k, v in (job.get("known") or {}).items()}
    out, prev = [], None
    for p in job["points"]:
        i = p["index"]
        rec = known.get(i)
        if rec is None and shared:  # a retry after a worker died: reuse what it finished
            rec = read_point(pdir, i, job["study_hash"])
        if rec is None:
            rec = solve_point(base, p, _warm(prev), job["n_grid"], job["study_hash"])
            if shared:
                try:
                    write_point(pdir, rec)
                except OSError:
                    pass
        out.append(rec)
        prev = rec
    return out


# ------------------------------------------------------------------------------ the table

def _margin_name(name: str) -> str:
    # support bound records are named by their nearest side; one column per variable
    if name.startswith("support.") and name.rsplit(".", 1)[-1] in ("min", "max"):
        name = name.rsplit(".", 1)[0]
    return f"margin.{name}"


def prepare_table() -> None:
    """Import what :func:`study_table` needs (pandas: about 0.6 s).  The parallel executors call
    it once their workers run out of chunks to start, so the import runs on a core that the
    last chunks leave idle instead of after the last point (``on_drain`` of _run_pool and
    _run_dask); the serial executor leaves it to study_table."""
    import pandas  # noqa: F401


def study_table(plan: Plan, records: list[dict]):
    """The study DataFrame, one row per point in point order (see :func:`run_study`)."""
    import numpy as np
    import pandas as pd

    rows, margin_cols = [], []
    for rec in sorted(records, key=lambda r: r["index"]):
        row = {"point": rec["index"], "sweep": rec["sweep"], "chain": rec["chain"]}
        for k in plan.keys:
            v = rec["inputs"].get(k)
            row[k] = np.nan if v is None else float(v)
        s = rec["support"] or {}
        w = rec["worst"] or {}
        row.update({"status": rec["status"], "Kx": s.get("Kx", np.nan), "Ktheta": s.get("Kt", np.nan),
                    "Lg": s.get("Lg", np.nan),
                    "objective": np.nan if rec["objective"] is None else rec["objective"],
                    "worst_eps0": w.get("eps0", np.nan), "worst_theta0": w.get("theta0", np.nan),
                    "worst_mu": w.get("mu", np.nan)})
        for c in rec["constraints"]:
            col = _margin_name(c["name"])
            if col not in margin_cols:
                margin_cols.append(col)
            row[col] = np.nan if c["margin"] is None else c["margin"]
        row["active"] = ";".join(c["name"] for c in rec["constraints"] if c["active"])
        row.update({"iterations": rec["iterations"], "solve_time_s": rec["solve_time_s"],
                    "message": rec["message"]})
        rows.append(row)
    head = ["point", "sweep", "chain", *plan.keys, "status", "Kx", "Ktheta", "Lg", "objective",
            "worst_eps0", "worst_theta0", "worst_mu"]
    cols = head + margin_cols + ["active", "iterations", "solve_time_s", "message"]
    df = pd.DataFrame(rows).reindex(columns=cols)
    for c in ["Kx", "Ktheta", "Lg", "objective", "worst_eps0", "worst_theta0", "worst_mu",
              *plan.keys, *margin_cols, "solve_time_s"]:
        df[c] = df[c].astype(float)
    df["point"] = df["point"].astype(int)
    df["chain"] = df["chain"].astype(int)
    df["iterations"] = df["iterations"].astype(int)
    if plan.mode == "pareto":
        df.insert(df.columns.get_loc("objective") + 1, "pareto",
                  pareto_mask(df[plan.keys[0]].to_numpy(), df["objective"].to_numpy(),
                              df["status"].to_numpy() == "optimal", plan.sense))
    return df


# objectives closer than this (relative, plus 1e-9 N) are equal for the Pareto front: a review
# found a point with an inactive limit on the front over one with a tighter limit because its
# objective was 6e-12 N lower, and a point off it by 2e-16
PARETO_TIE = 1e-6


def pareto_mask(q, obj, ok, sense: str):
    """Non-dominated points: objective smaller is better (by more than PARETO_TIE); q better
    when larger ("maximize")."""
    import numpy as np

    q = np.asarray(q, float) * (1.0 if sense == "maximize" else -1.0)
    obj = np.asarray(obj, float)
    out = np.zeros(len(q), bool)
    for i in np.flatnonzero(ok):
        tol = PARETO_TIE * abs(obj[i]) + 1e-9
        dom = (ok & (obj <= obj[i] + tol) & (q >= q[i])
               & ((obj < obj[i] - tol) | (q > q[i])))
        out[i] = not dom.any()
    return out


# ------------------------------------------------------------------------------ executors

def _jobs(spec: Spec, plan: Plan, known: dict, points_dir: str | None) -> list[dict]:
    jobs = []
    for cid, chunk in enumerate(plan.chunks):
        if all(i in known for i in chunk):
            continue
        pts = []
        for i in chunk:
            p: Point = plan.points[i]
            pts.append({"index": p.index, "sweep": p.sweep, "chain": p.chain,
                        "assign": [list(a) for a in p.assign],
                        # a key the base spec gives as a range, or not at all, has no base value
                        # (nan): null, as JSON needs (a two-sweep study over a friction range
                        # raised "Out of range float values are not JSON compliant", exit 1)
                        "inputs": {k: _f(v) for k, v in p.inputs.items()}})
        jobs.append({"chunk": cid, "raw": spec.raw, "name": spec.name, "source": spec.source,
                     "points": pts, "known": {str(i): known[i] for i in chunk if i in known},
                     "n_grid": plan.n_grid, "study_hash": plan.study_hash,
                     "points_dir": points_dir})
    return jobs


def _run_serial(jobs, on_point):
    for job in jobs:
        # point by point, so the progress bar and the point files follow each design
        known = dict(job["known"])
        for p in job["points"]:
            if str(p["index"]) in known:
                continue
            sub = dict(job, points=[q for q in job["points"] if q["index"] <= p["index"]],
                       known=known, points_dir=None)
            rec = solve_chunk(sub)[-1]
            known[str(p["index"])] = rec
            on_point(rec)


# a chunk whose worker dies (killed, out of memory, a crash in a solver's C code) is tried again
# on a new worker; once its workers have died this many times with no new point of it finished
# in between (a death after progress counts as the first), it is given up and the study raises:
# a chunk that kills its worker every time must not start workers for ever.  Tried 3 times in all
CHUNK_TRIES = 3


class StudyError(RuntimeError):
    """Points of a study could not be solved (their worker processes failed or kept dying);
    the points finished are kept.  The CLI prints it as an error, exit status 1.  ``rerun``:
    how to go on, when not the default one-process ``--resume --workers 1`` (which shows the
    error of a point that fails)."""

    def __init__(self, message: str, rerun: str | None = None):
        super().__init__(message)
        self.rerun = rerun


def _pool_worker(conn, parent: int) -> None:
    """A local worker process: solve the chunks sent on ``conn`` until None (or the pipe
    closes); die with the study's process (a killed ``trade`` leaves no worker behind)."""
    from ..background import die_with_parent

    # the default action, not the command line's handler (rcc_opt/cli.py) inherited by the
    # fork: a worker killed alone dies, and another takes its chunk (_run_pool); with the
    # handler its Terminated came back as the chunk's "error" and stopped the study
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    die_with_parent(parent)
    while True:
        try:
            job = conn.recv()
        except (EOFError, KeyboardInterrupt):  # the study ended, or Ctrl-C while idle
            return
        if job is None:
            return
        try:
            out = ("ok", solve_chunk(job))
        except KeyboardInterrupt:  # Ctrl-C: the parent stops too
            out = ("interrupt", None)
        except BaseException as exc:  # noqa: BLE001 - raised in the parent as a StudyError
            out = ("error", f"{type(exc).__name__}: {exc}")
        conn.send(out)


class _Worker:
    """One local worker process and the chunk it is solving (None: idle)."""

    def __init__(self, ctx):
        from ..background import flush_std_streams

        flush_std_streams()
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_pool_worker, args=(child, os.getpid()), daemon=True)
        # no SIGTERM between the fork and the worker's own handler (see Background)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
        try:
            self.proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        child.close()
        self.job = None


def _stop(pool: list) -> None:
    """End the workers: each is asked to leave (an idle one does at once); those still busy
    after one shared second are terminated, and killed if that fails."""
    for w in pool:
        with contextlib.suppress(OSError):
            w.conn.send(None)
    end = time.monotonic() + 1.0
    for sig in ("terminate", "kill"):
        for w in pool:
            w.proc.join(max(0.0, end - time.monotonic()))
        alive = [w for w in pool if w.proc.is_alive()]
        if not alive:
            break
        for w in alive:
            getattr(w.proc, sig)()
        end = time.monotonic() + 5.0
    for w in pool:
        w.conn.close()


def _finished(job: dict) -> int:
    """How many of a chunk's points have a point file (written by the worker as it goes)."""
    return sum(read_point(job["points_dir"], p["index"], job["study_hash"]) is not None
               for p in job["points"])


def _run_pool(jobs, on_point, n: int, poll=None, on_drain=None):
    """Solve the chunks on ``n`` local worker processes, one chunk at a time per worker.

    The workers write their point files themselves (the folder is local), so ``poll()`` moves
    the progress bar point by point, and a worker that dies loses none of the points it
    finished: a new worker takes its place and the chunk is tried again, reusing its finished
    points from disk (solve_chunk), until CHUNK_TRIES deaths without progress; the other
    workers go on meanwhile, and a chunk given up is raised once every other one is done.

    Workers are forked from this process where that is safe (Linux, no other Python thread;
    this loop starts none): they start at once, with rcc_opt, NumPy and CasADi imported.  A
    replacement forked after ``on_drain`` also inherits pandas, whose pyarrow runs a native
    jemalloc thread; jemalloc (like OpenBLAS, whose threads NumPy starts) keeps its locks
    consistent across fork, and a review ran such a replacement to the serial table.
    Elsewhere they are spawned.  A Dask LocalCluster served here before; on the 200-point
    benchmark sweep its start-up (Dask's import, a scheduler, two nannies, the workers' own
    imports: about 1.5 s before the first point) and its event loops (each design about 14 %
    slower: heartbeats and the worker's threads take the GIL from the solving thread) cost the
    time of about 40 designs (benchmarks/README.md).  ``on_drain()`` is called once, in this
    loop, when no chunk is left to start and a worker is idle."""
    import multiprocessing
    from collections import deque
    from multiprocessing.connection import wait

    from ..background import fork_is_safe

    method = "fork" if fork_is_safe() else "spawn"
    if method == "fork":
        from ..design import solve  # noqa: F401 - imported once here, inherited by the workers
    ctx = multiprocessing.get_context(method)
    queue, size = deque(jobs), min(n, len(jobs))
    fails = {}  # chunk -> (deaths counted, points finished at the last death)
    lost, pool = [], []  # chunks given up; the live workers
    try:
        while True:
            # started as needed, and after a death (not while an idle worker can take the chunk)
            while len(queue) > sum(w.job is None for w in pool) and len(pool) < size:
                pool.append(_Worker(ctx))
            for w in pool:
                if w.job is None and queue:
                    w.job = queue.popleft()
                    # a worker that died since its last result: the sentinel below tells
                    with contextlib.suppress(OSError):
                        w.conn.send(w.job)
            busy = [w for w in pool if w.job is not None]
            if not busy:
                break
            if on_drain is not None and not queue and len(busy) < len(pool):
                on_drain()
                on_drain = None
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], 1.0))
            for w in busy:
                if not ready & {w.conn, w.proc.sentinel}:
                    continue
                try:
                    kind, value = w.conn.recv()
                except (EOFError, OSError):  # the worker died: the chunk again, on a new one
                    job, w.job = w.job, None
                    pool.remove(w)
                    _stop([w])
                    got = _finished(job)
                    tries, before = fails.get(job["chunk"], (0, -1))
                    tries = 1 if got > before else tries + 1  # a death after progress: 1
                    fails[job["chunk"]] = (tries, got)
                    if tries < CHUNK_TRIES:
                        queue.appendleft(job)
                    else:
                        lost.append((job, w.proc.exitcode))
                    continue
                if kind == "interrupt":  # Ctrl-C reached the worker first
                    raise KeyboardInterrupt
                if kind != "ok":  # solve_point records a design's failure: this is worse
                    raise StudyError(f"a local worker process failed on chunk {w.job['chunk']} "
                                     f"(points {_points(w.job)}): {value}")
                w.job = None
                for rec in value:
                    on_point(rec)
            if poll is not None:
                poll()
    finally:
        _stop(pool)
    if lost:
        what = "; ".join(f"chunk {job['chunk']} (points {_points(job)}, {_death(code)})"
                         for job, code in lost)
        raise StudyError(f"a local worker process died {CHUNK_TRIES} times without finishing "
                         f"a point in between on {what}; every other chunk is solved")


def _points(job: dict) -> str:
    ix = [p["index"] for p in job["points"]]
    return str(ix[0]) if len(ix) == 1 else f"{ix[0]}-{ix[-1]}"


def _death(code) -> str:
    return f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"


CHECK_JOINED_S = 2.0  # how often _run_dask looks for workers that joined (one scheduler call)
NO_WORKERS_NOTE_S = 10.0  # a cluster without workers this long gets a note on stderr


def _run_dask(jobs, on_point, client, poll=None, on_drain=None, check=None, checked=()):
    """Submit one task per chunk; hand each point to ``on_point`` as its chunk returns (and,
    between returns, ``poll()`` picks up the point files the workers have written, so the
    progress bar moves point by point on a shared folder).  ``on_drain()`` is called at most
    once, when fewer chunks are pending than the cluster had worker threads at submission (so
    one is idle).  It is an optimisation only: on an adaptive cluster with no worker yet it is
    not called (the table's import then follows the last point), and on one that shrinks it may
    come early.

    A chunk whose task fails (Dask gives up on it with KilledWorker once its workers died
    ``distributed.scheduler.allowed-failures`` + 1 times, or the task raised) does not stop
    the others: once every other chunk is solved a StudyError names it, as in _run_pool.  A
    client that loses its scheduler has every pending future cancelled, and wait() raises a
    CancelledError: a StudyError too, the finished points kept.  ``check(workers)``: called
    with the workers not in ``checked`` (those check_workers passed before the submission) as
    they appear (looked for at most every CHECK_JOINED_S), to refuse one that cannot run the
    study; the pending chunks are then cancelled.  A cluster that has had no worker for
    NO_WORKERS_NOTE_S gets one note on stderr: the study waits (an adaptive cluster may still
    start some), and a worker without rcc_opt that joins leaves at once, before any check, as
    Dask stops a worker that cannot unpickle its task."""
    import uuid

    from distributed import wait
    from distributed.utils import CancelledError

    tag = uuid.uuid4().hex[:8]
    job_of = {client.submit(solve_chunk, job, key=f"rcc-study-{tag}-chunk{job['chunk']:04d}",
                            pure=False, retries=2): job for job in jobs}
    pending, failed = set(job_of), []
    threads, seen, looked = sum(client.nthreads().values()), set(checked), -math.inf
    since, noted = time.monotonic(), False  # the last time a worker was seen
    while pending:
        if on_drain is not None and len(pending) < threads:
            on_drain()
            on_drain = None
        if check is not None and time.monotonic() - looked > CHECK_JOINED_S:
            looked, now = time.monotonic(), set(client.nthreads())
            joined = now - seen
            if now:
                since = looked
            elif not noted and looked - since > NO_WORKERS_NOTE_S:
                noted = True
                print(f"note: the Dask cluster has had no worker for {NO_WORKERS_NOTE_S:g} s; "
                      f"the study waits for one (a worker without rcc_opt leaves as soon as it "
                      f"gets a task: see the workers' logs)", file=sys.stderr, flush=True)
            if joined:
                try:
                    seen |= check(joined)
                except SpecError:
                    client.cancel(list(pending))
                    raise
        try:
            done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:  # distributed.wait raises rather than returning an empty set
            done = set()
        except CancelledError as exc:  # e.g. the scheduler went away
            if poll is not None:
                poll()
            live = [f for f in pending if not f.cancelled()]
            if live:  # a partial cancellation: the rest must not run on (a caller's own client)
                client.cancel(live)
            lost = sorted(job_of[f]["chunk"] for f in pending)
            why = sorted({getattr(g, "reason", "?") for g in getattr(exc, "error_groups", [])}
                         | ({exc.reason} if getattr(exc, "reason", None) else set()))
            raise StudyError(f"the Dask cluster cancelled the study's {len(lost)} unfinished "
                             f"chunk{'' if len(lost) == 1 else 's'} ({', '.join(map(str, lost))}; "
                             f"reason: {', '.join(why) or type(exc).__name__})",
                             rerun="--resume --scheduler ADDRESS` solves the rest once the "
                                   "cluster answers again (or `--resume --workers N` on this "
                                   "machine)") from None
        for fut in done:
            try:
                recs = fut.result()
            except Exception as exc:  # noqa: BLE001 - reported with its chunk below
                failed.append((job_of[fut], exc))
                recs = []
            for rec in recs:
                on_point(rec)
            fut.release()
        if poll is not None and (pending or failed):
            poll()  # a failed chunk's finished points are on disk
    if failed:
        raise StudyError("; ".join(_task_failure(job, exc) for job, exc in
                                   sorted(failed, key=lambda f: f[0]["chunk"]))
                         + "; every other chunk is solved")


def _task_failure(job: dict, exc: BaseException) -> str:
    """What became of a chunk whose Dask task failed: given up (KilledWorker: its workers
    died), or the exception it raised with the worker's frame it came from."""
    import traceback

    from distributed.scheduler import KilledWorker

    where = f"chunk {job['chunk']} (points {_points(job)})"
    if isinstance(exc, KilledWorker):
        return (f"the Dask cluster gave up on {where}, KilledWorker: "
                f"{str(exc).split('. ')[0].rstrip('.')}")
    frames = traceback.extract_tb(exc.__traceback__)
    at = f" at {frames[-1].filename}:{frames[-1].lineno} in {frames[-1].name}" if frames else ""
    return f"{where} raised {type(exc).__name__}: {exc}{at} on a Dask worker"


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)


@dataclass
class StudyResult:
    plan: Plan
    table: object  # pandas DataFrame
    out: Path
    paths: list
    executor: str
    computed: int  # points solved in this run
    elapsed_s: float

    @property
    def status_counts(self) -> str:
        """How many points ended in each status: '11 optimal, 1 infeasible'."""
        counts = self.table["status"].value_counts().to_dict()
        return ", ".join(f"{v} {k}" for k, v in counts.items())


def run_study(spec: Spec | str | Path, out=None, *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, n_grid: int = 41,
              progress: bool | None = None, formats=("md", "pdf"), client=None,
              plan: Plan | None = None) -> StudyResult:
    """Run the spec's study; write points/, study.json, study.csv, study.parquet and the report.

    Table columns, one row per point in point order: ``point``, ``sweep`` (the key varied, or
    "factorial"), ``chain``, one column per study key (base units, named by the key), ``status``,
    ``Kx`` (N/mm), ``Ktheta`` (N mm/rad), ``Lg`` (mm), ``objective`` (N), [``pareto`` (bool,
    pareto mode: non-dominated)], ``worst_eps0`` (mm), ``worst_theta0`` (rad), ``worst_mu``, one
    ``margin.<constraint>`` column per constraint met (its unit: mm, N, rad or -; support bounds:
    distance to the nearer bound), ``active`` (";"-joined names of the active constraints),
    ``iterations`` (IPOPT), ``solve_time_s``, ``message``.  Every column but solve_time_s is
    independent of the executor.
    """
    from ..spec import load_spec

    t0 = time.perf_counter()
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    if plan is None or plan.n_grid != n_grid:  # plan: plan_study(spec, n_grid), if made already
        plan = plan_study(spec, n_grid)
    out = Path(out) if out is not None else Path("reports") / spec.name
    with contextlib.ExitStack() as stack:
        if client is None and scheduler:  # connect first: an unreachable cluster writes nothing
            client = stack.enter_context(_connect(scheduler))
        checked = None
        if client is not None:  # nor does one whose workers cannot run the study
            checked = check_workers(client, scheduler or "client")
        return _run_study(spec, plan, out, t0, workers=workers, scheduler=scheduler,
                          checked=checked,
                          resume=resume, n_grid=n_grid, progress=progress, formats=formats,
                          client=client)


def _connect(address: str):
    from distributed import Client

    try:
        port = re.search(r":(\d+)/?$", address)
        if port and not 1 <= int(port.group(1)) <= 65535:  # Dask would try it for 30 s
            raise ValueError(f"port {port.group(1)} is not 1 to 65535")
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (ValueError, TypeError) as exc:  # malformed: refused at once, before any wait
        raise SpecError("--scheduler", address, f"is not a Dask scheduler address ({exc})",
                        "give it as host:port or tcp://host:port, e.g. tcp://127.0.0.1:8786 "
                        "(the address `dask scheduler` prints), or omit --scheduler to use "
                        "local worker processes") from None
    except (OSError, TimeoutError) as exc:  # unreachable
        raise SpecError("--scheduler", address, f"no Dask scheduler answered within "
                        f"{CONNECT_TIMEOUT} ({type(exc).__name__})",
                        "check the address and that `dask scheduler` runs there, or omit "
                        "--scheduler to use local worker processes") from None


# evaluated on every worker by check_workers: the built-in eval (pickled by reference, so it
# unpickles where rcc_opt does not) runs the preload's import_stack, which imports the solver
# stack and the task body's module and returns rcc_opt's version
WORKER_PROBE = "__import__('rcc_opt.study.preload', fromlist=['_']).import_stack()"
PROBE_TIMEOUT_S = 30.0  # a worker that does not answer the probe (paused, overloaded)


def check_workers(client, address: str, workers=None) -> set:
    """Refuse Dask workers that cannot import rcc_opt and its solver stack (CasADi with IPOPT,
    cvxpy), run another rcc_opt version, or do not answer within PROBE_TIMEOUT_S; return the
    addresses checked.  ``workers``: those to check (default: every worker now).

    A task that a worker cannot unpickle (no rcc_opt in its environment) is never answered: the
    worker's connection to the scheduler fails and the study waited for ever, without a message.
    A worker without CasADi stored every point as failed.  Points computed by another version
    would belong to another study (study_hash holds the version; two checkouts of one version
    are not told apart).  _run_dask checks the workers that join during the study."""
    import threading

    from .. import __version__

    box = {}

    def probe():
        try:
            box["got"] = client.run(eval, WORKER_PROBE, workers=workers, on_error="return")
        except Exception as exc:  # noqa: BLE001 - e.g. the scheduler went away
            box["exc"] = exc

    th = threading.Thread(target=probe, daemon=True)  # client.run has no timeout of its own
    th.start()
    th.join(PROBE_TIMEOUT_S)
    if "exc" in box:
        raise box["exc"]
    if th.is_alive():
        raise SpecError("--scheduler", address,
                        f"the cluster's workers did not answer within {PROBE_TIMEOUT_S:g} s "
                        f"(a paused or overloaded worker)",
                        "check the workers (`dask worker` logs), or omit --scheduler to use local "
                        "worker processes")
    got = box["got"]
    bad = {w: v for w, v in got.items() if isinstance(v, BaseException)}
    if bad:
        w, exc = sorted(bad.items())[0]
        raise SpecError("--scheduler", address,
                        f"{len(bad)} of the cluster's {len(got)} workers cannot import rcc_opt "
                        f"and its solver stack ({w}: {type(exc).__name__}: {exc})",
                        f"install rcc_opt {__version__} with its dependencies in the workers' "
                        f"Python environment (the one `dask worker` runs in), or omit "
                        f"--scheduler to use local worker processes")
    other = {w: v for w, v in got.items() if v != __version__}
    if other:
        w, v = sorted(other.items())[0]
        raise SpecError("--scheduler", address,
                        f"{len(other)} of the cluster's {len(got)} workers run rcc_opt {v} ({w}), "
                        f"this command {__version__}: their points would belong to another version",
                        f"install rcc_opt {__version__} on the workers, or omit --scheduler")
    return set(got)


def _run_study(spec, plan, out, t0, *, workers, scheduler, resume, n_grid, progress, formats,
               client, checked=None) -> StudyResult:
    pdir = out / POINT_DIR
    manifest = out / "study.json"
    earlier = manifest.is_file()  # an earlier study's folder: its point files may go (below)
    if resume:
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError):
            old = None
        if old is not None and old.get("study_hash") != plan.study_hash:
            raise SpecError("--resume", str(out), "the points in this folder belong to another study "
                                                  "(the spec, the grid or the version changed)",
                            "run without --resume to start afresh, or give another --out")
    elif earlier and pdir.is_dir() and not pdir.is_symlink():
        # an earlier study's point files (NNNN.json, of this folder's study.json); any other
        # file stays (a review: every *.json in points/ went, a user's too, with no study.json)
        for f in pdir.glob("*.json"):
            if re.fullmatch(r"\d{4,}\.json", f.name) and f.is_file() and not f.is_symlink():
                f.unlink()
    pdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(manifest, {"study_hash": plan.study_hash, "spec": spec.name,
                                 "source": spec.source, "spec_sha256": spec.sha256,
                                 "mode": plan.mode, "combine": plan.combine, "keys": list(plan.keys),
                                 "n_points": len(plan.points), "chunk": plan.chunk_size,
                                 "chunks": [list(c) for c in plan.chunks], "n_grid": n_grid,
                                 # repeats of an earlier point (copied, in no chunk)
                                 "same_as": {str(i): j for i, j in plan.same_as.items()}})
    known = {}
    if resume:
        for p in plan.points:
            rec = read_point(pdir, p.index, plan.study_hash)
            if rec is not None:
                known[p.index] = rec
    jobs = _jobs(spec, plan, known, str(pdir.resolve()))
    todo = sum(1 for j in jobs for p in j["points"] if str(p["index"]) not in j["known"])
    bar = Progress(len(plan.points) - len(plan.same_as),
                   done=sum(1 for i in known if i not in plan.same_as), enabled=progress,
                   label=spec.name)
    records = {i: r for i, r in known.items() if i not in plan.same_as}

    def on_point(rec):
        i = rec["index"]
        if i in records or i in plan.same_as:  # (a repeat is copied below, not counted)
            return
        records[i] = rec
        if read_point(pdir, i, plan.study_hash) is None:
            write_point(pdir, rec)
        bar.update(1)

    def poll():
        for p in plan.points:
            if p.index not in records:
                rec = read_point(pdir, p.index, plan.study_hash)
                if rec is not None:
                    on_point(rec)

    if workers is None:
        workers = default_workers()
    try:
        if client is not None:
            executor = f"dask {scheduler or 'client'}"
            _run_dask(jobs, on_point, client, poll, on_drain=prepare_table,
                      check=lambda ws: check_workers(client, scheduler or "client", ws),
                      checked=checked or ())
        elif workers <= 1 or len(jobs) <= 1:
            executor = "serial" if workers <= 1 else (
                f"serial: {len(jobs)} chunk{'' if len(jobs) == 1 else 's'} to solve, too few "
                f"for {workers} processes")
            _run_serial(jobs, on_point)
        else:
            n = min(workers, len(jobs))
            executor = f"{n} local processes"
            _run_pool(jobs, on_point, n, poll, on_drain=prepare_table)
    except StudyError as exc:  # chunks given up by a parallel executor
        rerun = exc.rerun or ("--resume --workers 1` solves the rest in one process and shows "
                              "the error")
        raise StudyError(f"{exc}.  The points finished are kept in {pdir}: `python -m "
                         f"rcc_opt trade {spec.source or 'SPEC'} --out {out} {rerun}") from None
    finally:
        bar.close()
    for i, j in plan.same_as.items():  # a repeat of an earlier point: its record, as this one
        pt = plan.points[i]
        records[i] = {**records[j], "index": i, "sweep": pt.sweep, "chain": pt.chain,
                      "assign": [list(a) for a in pt.assign], "same_as": j,
                      "message": f"{records[j]['message']} (the same spec as point {j}: its "
                                 f"result, not solved again)",
                      "solve_time_s": 0.0, "iterations": 0, "warm_start": False,
                      "spec_sha256": point_spec(spec, pt, plan.axes).sha256}
        write_point(pdir, records[i])
    missing = [p.index for p in plan.points if p.index not in records]
    if missing:  # pragma: no cover - every chunk returns all its points
        raise RuntimeError(f"study incomplete: points {missing} missing")
    elapsed = time.perf_counter() - t0  # until every point is solved: the report and CLI's time
    df = study_table(plan, [records[p.index] for p in plan.points])
    # every file of the study (a --resume's kept point files too: the folder holds them all)
    paths = [manifest, *(point_path(pdir, p.index) for p in plan.points)]
    paths += write_outputs(spec, plan, df, out, formats=formats,
                           info={"executor": executor, "computed": todo, "elapsed_s": elapsed})
    # the report files of an earlier study here that this one did not rewrite (fewer formats,
    # fewer sweeps), as its manifest records them (rcc_opt/io.py replace_report), as design's
    gone = replace_report(out, "study", paths)
    if report_files(paths):
        paths.append(out / REPORT_MANIFEST)
    if gone:
        print(f"note: the report files of an earlier study in {out} were removed "
              f"({', '.join(g.name for g in gone)})", file=sys.stderr)
    return StudyResult(plan=plan, table=df, out=out, paths=paths, executor=executor,
                       computed=todo, elapsed_s=elapsed)


def write_outputs(spec, plan, df, out: Path, formats=("md", "pdf"), info=None) -> list[Path]:
    import io

    paths = [write_bytes_atomic(out / "study.csv", df.to_csv(index=False).encode())]
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    paths.append(write_bytes_atomic(out / "study.parquet", buf.getvalue()))
    if formats:
        from .report import write_study_report

        paths += write_study_report(spec, plan, df, out, formats=formats, info=info or {})
    return paths
