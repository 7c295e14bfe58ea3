"""One function computed in a forked child process while the caller goes on (the CLI only).

``design`` on the command line is a chain of steps of which some need nothing from each other:
the GP seed (importing cvxpy alone takes 0.7 s) does not need matplotlib, which the report
needs; the exact-geometry check of the certified worst case (0.3 s) does not need the figures.
On a machine with two cores the CLI runs the first of such a pair in a child process.

A :class:`Background` is a convenience, never a second code path for the answer: the child
runs the same function on the same (inherited) arguments and returns its value through a
pipe.  Where the child cannot (no ``os.fork`` on this platform, ``RCC_OPT_SERIAL=1`` in the
environment, the child crashed or its value does not pickle), :meth:`Background.result` runs
the function in this process instead, so the value is the same either way; an exception the
function raises in the child is raised again from the in-process run, with its traceback.
"""
from __future__ import annotations

import os
import pickle
import sys

_OK = b"o"


def _can_fork() -> bool:
    """Fork only on Linux and only from a process without other Python threads (a Dask client
    or worker has some, and a lock one of them holds would stay held in the child)."""
    import threading

    return (hasattr(os, "fork") and sys.platform.startswith("linux")
            and os.environ.get("RCC_OPT_SERIAL", "0") in ("", "0")
            and threading.active_count() == 1)


class Background:
    """``fn(*args)`` in a forked child; :meth:`result` waits for it (or computes it here)."""

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args
        self.pid = None
        self.forked = False  # True once the value came from the child
        self._done = False
        if not _can_fork():
            return
        sys.stdout.flush()
        sys.stderr.flush()  # the child must not write the parent's buffered output again
        r, w = os.pipe()
        try:
            pid = os.fork()
        except OSError:
            os.close(r)
            os.close(w)
            return
        if pid == 0:  # the child: compute, send, leave without running the parent's exit code
            os.close(r)
            code = 1
            try:
                data = _OK + pickle.dumps(fn(*args), protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(w, "wb") as f:
                    f.write(data)
                code = 0
            except BaseException:  # noqa: BLE001 - the parent recomputes (and raises) itself
                pass
            finally:
                os._exit(code)
        os.close(w)
        self.pid, self._read = pid, r

    def result(self):
        """The function's value: the child's, else computed in this process (once)."""
        if not self._done:
            self._value = self._result()
            self._done = True
        return self._value

    def _result(self):
        if self.pid is not None:
            data = b""
            try:
                with os.fdopen(self._read, "rb") as f:
                    data = f.read()
            finally:
                _, status = os.waitpid(self.pid, 0)
                self.pid = None
            if status == 0 and data.startswith(_OK):
                try:
                    value = pickle.loads(data[len(_OK):])
                except Exception:  # noqa: BLE001 - fall through to the in-process run
                    pass
                else:
                    self.forked = True
                    return value
        return self.fn(*self.args)

    def cancel(self) -> None:
        """Stop a child whose value is not wanted (idempotent)."""
        if self.pid is None:
            return
        import signal

        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.close(self._read)
        os.waitpid(self.pid, 0)
        self.pid = None
