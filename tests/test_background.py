"""rcc_opt.background: a value computed in a forked child is the value computed here, and every
way the child can fail falls back to computing it here (or raising here)."""
import json
import os
import subprocess
import sys
import textwrap

import pytest

# run in a fresh interpreter: Background forks only from a process without other Python threads,
# and a test session may hold some (a Dask cluster of another test)
SCRIPT = textwrap.dedent("""
    import os, pickle, threading, time
    from rcc_opt.background import Background

    parent = os.getpid()

    def square(x):
        return {"x": x * x, "pid": os.getpid()}

    def crash_in_child(x):
        if os.getpid() != parent:
            os._exit(5)
        return x + 1

    def raises(x):
        raise ValueError(f"bad {x}")

    def unpicklable(x):
        return lambda: x

    def sleep_long(x):
        time.sleep(30)
        return x

    out = {}
    j = Background(square, 7)
    v = j.result()
    out["forked"] = [j.forked, v["x"], v["pid"] != parent, j.result() is v]
    j = Background(crash_in_child, 1)
    out["crash"] = [j.result(), j.forked]
    j = Background(raises, 3)
    try:
        j.result()
        out["raises"] = "no error"
    except ValueError as e:
        out["raises"] = str(e)

    def raises_in_child_only(x):  # the child's error is raised here; the function not rerun
        if os.getpid() != parent:
            raise ValueError(f"child {x}")
        return "ran again here"

    j = Background(raises_in_child_only, 5)
    try:
        out["child_error"] = [j.result()]
    except ValueError as e:
        out["child_error"] = [str(e), j.forked,
                              any("raised in a child" in n and "raises_in_child_only" in n
                                  for n in getattr(e, "__notes__", []))]

    import signal
    saved_int = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as under nohup
    j = Background(lambda x: signal.getsignal(signal.SIGINT) is signal.SIG_IGN, 0)
    out["sigint_ignored"] = [j.result(), j.forked]
    signal.signal(signal.SIGINT, saved_int)
    j = Background(unpicklable, 4)
    f = j.result()
    out["unpicklable"] = [f(), j.forked]
    t = time.perf_counter()
    j = Background(sleep_long, 1)
    j.cancel()
    j.cancel()  # idempotent
    out["cancel_s"] = time.perf_counter() - t
    ev = threading.Event()
    th = threading.Thread(target=ev.wait)
    th.start()
    j = Background(square, 2)
    out["with_thread"] = [j.pid is None, j.result()["x"], j.forked]
    ev.set()
    th.join()
    def slow_in_child(x):
        if os.getpid() != parent:
            time.sleep(30)
        return x * 10

    t = time.perf_counter()
    j = Background(slow_in_child, 3, timeout=0.5)
    out["timeout"] = [j.result(), j.forked, time.perf_counter() - t < 5]

    def slowish(x):  # answers after the 0.5 s that time the child above out
        time.sleep(1.0)
        return x * 3

    j = Background(slowish, 4, timeout=None)  # no limit: waits for the child's answer
    out["no_timeout"] = [j.result(), j.forked]

    import select
    real_select = select.select

    def interrupted(*a):  # Ctrl-C while waiting for the child (the wait is in select)
        raise KeyboardInterrupt

    j = Background(sleep_long, 1)
    if j.pid is None:  # RCC_OPT_SERIAL=1: no child to wait for (sleep_long would run here)
        out["interrupt"] = "no child"
    else:
        select.select = interrupted
        try:
            j.result()
            out["interrupt"] = "no interrupt"
        except KeyboardInterrupt:
            out["interrupt"] = "raised"
        finally:
            select.select = real_select
    j.cancel()  # after the interrupted wait: no error, the child is reaped
    try:
        os.waitpid(-1, os.WNOHANG)
        out["children_left"] = True
    except ChildProcessError:
        out["children_left"] = False

    import sys
    saved, sys.stdout = sys.stdout, None  # library use with no stdout
    try:
        with Background(square, 5) as j:
            out["no_stdout"] = j.result()["x"]
    finally:
        sys.stdout = saved
    print("RESULT" + __import__("json").dumps(out))
""")


def _run(env=None):
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                       env={**os.environ, **(env or {})}, timeout=120)
    assert p.returncode == 0, p.stderr
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")][0]
    return json.loads(line[len("RESULT"):])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")
def test_background_value_fallbacks_and_cancel():
    out = _run()
    assert out["forked"] == [True, 49, True, True]  # computed in the child, same value, once
    assert out["crash"] == [2, False]  # the child died: computed here
    assert out["raises"] == "bad 3"  # the function's own error, raised here
    # raised in the child: raised here with the child's traceback, not computed again
    assert out["child_error"] == ["child 5", True, True]
    assert out["sigint_ignored"] == [True, True]  # a parent ignoring SIGINT: so does the child
    assert out["unpicklable"] == [4, False]  # the value does not pickle: computed here
    assert out["cancel_s"] < 5  # a 30 s child is killed, not waited for
    assert out["with_thread"] == [True, 4, False]  # another thread: no fork
    assert out["timeout"] == [30, False, True]  # a child that does not answer: killed, here
    assert out["no_timeout"] == [12, True]  # timeout=None: the child's value, however late
    assert out["interrupt"] == "raised" and out["children_left"] is False
    assert out["no_stdout"] == 25


SIGTERM_AT_FORK_SCRIPT = textwrap.dedent("""
    import os, signal
    from rcc_opt import cli
    from rcc_opt.background import Background

    armed = [True]

    def hook():  # a SIGTERM that arrives while the interpreter runs its at-fork hooks
        if armed[0]:
            armed[0] = False
            os.kill(os.getpid(), signal.SIGTERM)

    os.register_at_fork(after_in_parent=hook)
    cli._on_sigterm()
    try:
        with Background(abs, -3) as job:
            print("LOST", job.result(), flush=True)
    except cli.Terminated:
        print("RAISED", flush=True)
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")
def test_a_sigterm_during_the_fork_is_raised_not_lost():
    """The command line's SIGTERM handler raises; raised inside an at-fork hook, the exception
    would be ignored and the run go on (a review's `kill` during a design was lost so).  The
    fork blocks SIGTERM as it does SIGINT, so it arrives after, where it is raised."""
    p = subprocess.run([sys.executable, "-c", SIGTERM_AT_FORK_SCRIPT], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "RAISED", (p.stdout, p.stderr)


SIGTERM_POOL_WORKER_SCRIPT = textwrap.dedent("""
    import multiprocessing, os, signal, time
    from rcc_opt import cli
    from rcc_opt.study.run import _Worker

    cli._on_sigterm()
    w = _Worker(multiprocessing.get_context("fork"))
    time.sleep(0.5)  # idle, waiting for a chunk
    os.kill(w.proc.pid, signal.SIGTERM)
    w.proc.join(20)
    print("EXIT", w.proc.exitcode, flush=True)
""")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")
def test_a_study_worker_takes_sigterm_s_default_action_not_the_command_line_s_handler():
    """A local study worker forked from the command line dies of a SIGTERM (the study gives
    its chunk to another worker) instead of raising the command line's Terminated: with it, a
    busy worker reported the chunk as an error and the study stopped, exit 1."""
    p = subprocess.run([sys.executable, "-c", SIGTERM_POOL_WORKER_SCRIPT], capture_output=True,
                       text=True, timeout=60)
    assert "EXIT -15" in p.stdout, (p.stdout, p.stderr)


ORPHAN_SCRIPT = textwrap.dedent("""
    import os, signal, time
    from rcc_opt.background import Background

    def sleep_long(x):
        time.sleep(60)
        return x

    j = Background(sleep_long, 1)
    print("CHILD", j.pid, flush=True)
    time.sleep(0.5)  # the child is past its start (there it checks that its parent lives)
    os.kill(os.getpid(), signal.SIGKILL)  # the parent killed (kill -9, a timeout): no cleanup
""")


def _alive(pid: int) -> bool:
    """Whether process pid runs (a zombie waiting to be reaped counts as dead)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks on Linux only")
def test_a_child_dies_with_its_parent():
    """A killed parent leaves no child computing (the design's child may run for minutes)."""
    import time

    p = subprocess.run([sys.executable, "-c", ORPHAN_SCRIPT], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == -9
    pid = int([x for x in p.stdout.splitlines() if x.startswith("CHILD")][0].split()[1])
    end = time.monotonic() + 10
    while _alive(pid) and time.monotonic() < end:
        time.sleep(0.05)
    alive = _alive(pid)
    if alive:  # do not leave it behind
        os.kill(pid, 9)
    assert not alive


def test_rcc_opt_serial_turns_the_child_off():
    out = _run({"RCC_OPT_SERIAL": "1"})
    assert out["forked"][:2] == [False, 49] and out["forked"][2] is False
    assert out["crash"] == [2, False]
    assert out["interrupt"] == "no child"


def test_design_cli_gives_the_same_record_with_and_without_child_processes(tmp_path):
    """The design (with its seed), the exact check and about half of the figures come from
    child processes by default; the design and the report are the same as with
    RCC_OPT_SERIAL=1 (only the times differ)."""
    def run(name, env):
        out = tmp_path / name
        p = subprocess.run([sys.executable, "-m", "rcc_opt", "design", "--format", "md",
                            "--out", str(out)], capture_output=True, text=True,
                           env={**os.environ, **env}, timeout=300)
        assert p.returncode == 0, p.stderr
        return out

    a, b = run("forked", {}), run("serial", {"RCC_OPT_SERIAL": "1"})

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if "time" not in k}
        if isinstance(d, list):
            return [strip(x) for x in d]
        return d

    da, db = (json.loads((x / "design.json").read_text()) for x in (a, b))
    assert da["status"] == "optimal" and da["seed"]["status"] == "optimal"
    assert strip(da) == strip(db)
    for png in sorted(p.name for p in b.glob("*.png")):
        assert (a / png).read_bytes() == (b / png).read_bytes(), png
    drop = lambda t: [x for x in t.splitlines() if " s |" not in x]  # noqa: E731 (time cells)
    assert drop((a / "report.md").read_text()) == drop((b / "report.md").read_text())
