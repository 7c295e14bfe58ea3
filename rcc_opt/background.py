"""One function computed in a forked child process while the caller goes on.

``design`` on the command line is a chain of steps of which some need nothing from each other:
the GP seed (importing cvxpy alone takes 0.7 s) does not need pandas and matplotlib, which the
exact check and the report import (rcc_opt/cli.py), and the figures of a report are drawn
independently of each other (rcc_opt/report/write.py).  On a machine with two cores one of
such a pair runs in a child process.

A :class:`Background` is a convenience, never a second code path for the answer: the child
runs the same function on the same (inherited) arguments and returns its value through a
pipe.  Where the child cannot (no ``os.fork`` or not Linux, other Python threads running,
``RCC_OPT_SERIAL=1`` in the environment, the child crashed, timed out or its value does not
pickle), :meth:`Background.result` runs the function in this process instead, so the value is
the same either way.  An exception the function raises in the child is raised here, with the
child's traceback as a note, without running the function again (a design that fails would
otherwise fail twice, its progress printed twice: a review found that).  The child dies with
this process (Linux's parent-death signal): a ``kill`` of the command leaves no design running.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys

_OK = b"o"
_ERR = b"e"  # the function raised: (exception, formatted traceback) follow
_PR_SET_PDEATHSIG = 1  # prctl(2)
# a child that has not answered after this long is killed and the value computed here (the
# children of the CLI take about a second; a deadlocked one must not hang the command)
TIMEOUT_S = 300.0


def die_with_parent(parent: int) -> None:
    """In a child: be killed when the parent dies (else a killed command would leave its
    child computing), and end now if the parent is gone already (the fork's race)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except Exception:  # noqa: BLE001 - best effort; the parent still kills it on cancel()
        pass
    if os.getppid() != parent:
        os._exit(1)


def flush_std_streams() -> None:
    """Before a fork: a child must not write this process's buffered output a second time."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()


def fork_is_safe() -> bool:
    """Fork only on Linux and only from a process without other Python threads (a Dask client
    or worker has some, and a lock one of them holds would stay held in the child)."""
    import threading

    return hasattr(os, "fork") and sys.platform.startswith("linux") and threading.active_count() == 1


def _can_fork() -> bool:
    """A Background forks where that is safe, unless ``RCC_OPT_SERIAL=1``."""
    return os.environ.get("RCC_OPT_SERIAL", "0") in ("", "0") and fork_is_safe()


class Background:
    """``fn(*args)`` in a forked child; :meth:`result` waits for it (or computes it here).
    ``timeout``: seconds after which a child that has not answered is killed (None: no limit).

    Use it as a context manager, or call :meth:`cancel` in a ``finally``: a child whose value
    is not wanted is then killed and reaped."""

    def __init__(self, fn, *args, timeout: float | None = TIMEOUT_S):
        self.fn, self.args, self.timeout = fn, args, timeout
        self.pid = None
        self._read = None
        self.forked = False  # True once the value came from the child
        self._done = False
        if not _can_fork():
            return
        flush_std_streams()
        r, w = os.pipe()
        parent = os.getpid()
        # a parent that ignores SIGINT (started with nohup or `&` from a script) keeps its child
        # ignoring it too: a Ctrl-C to the group must not kill the child alone
        ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        # no SIGINT between the fork and the bookkeeping: the parent would lose its child, the
        # child would unwind the parent's stack; the child then takes the default action (dies)
        # (nor a SIGTERM: the command line's handler raises, and raised in the interpreter's
        # at-fork hooks the exception is ignored, so a `kill` there was lost and the run went on)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            pid = os.fork()
        except OSError:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            os.close(r)
            os.close(w)
            return
        if pid == 0:  # the child: compute, send, leave without running the parent's exit code
            code = 1
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN if ignored else signal.SIG_DFL)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the command line's handler
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                os.close(r)
                die_with_parent(parent)
                try:
                    value = fn(*args)
                except Exception as exc:  # noqa: BLE001 - raised again in the parent
                    import traceback

                    data = _ERR + pickle.dumps((exc, traceback.format_exc()),
                                               protocol=pickle.HIGHEST_PROTOCOL)
                else:
                    data = _OK + pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(w, "wb") as f:
                    f.write(data)
                code = 0
            except BaseException:  # noqa: BLE001 - e.g. an unpicklable value or exception:
                pass               # the parent computes it itself
            finally:
                os._exit(code)
        self.pid, self._read = pid, r
        os.close(w)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.cancel()
        return False

    def result(self):
        """The function's value: the child's, else computed in this process (once)."""
        if not self._done:
            self._value = self._result()
            self._done = True
        return self._value

    def _receive(self) -> bytes | None:
        """The child's bytes, or None (it failed, or did not answer within the timeout)."""
        import select
        import time

        chunks, fd = [], self._read
        end = None if self.timeout is None else time.monotonic() + self.timeout
        try:
            while True:
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0 or not select.select([fd], [], [], left)[0]:
                    return None  # timed out: cancel() kills it
                b = os.read(fd, 1 << 20)
                if not b:
                    break
                chunks.append(b)
        finally:
            self._close_read()
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        data = b"".join(chunks)
        return data if status == 0 and data[:1] in (_OK, _ERR) else None

    def _result(self):
        if self.pid is not None:
            try:
                data = self._receive()
            finally:
                self.cancel()  # a child that timed out or was interrupted: kill and reap it
            if data is not None:
                try:
                    value = pickle.loads(data[1:])
                except Exception:  # noqa: BLE001 - fall through to the in-process run
                    pass
                else:
                    self.forked = True
                    if data[:1] == _ERR:
                        exc, tb = value
                        exc.add_note(f"raised in a child process (rcc_opt/background.py):\n{tb}")
                        raise exc
                    return value
        return self.fn(*self.args)

    def _close_read(self) -> None:
        if self._read is not None:
            fd, self._read = self._read, None
            os.close(fd)

    def cancel(self) -> None:
        """Stop a child whose value is not wanted, and reap it (idempotent)."""
        self._close_read()
        if self.pid is None:
            return
        pid, self.pid = self.pid, None
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.waitpid(pid, 0)
