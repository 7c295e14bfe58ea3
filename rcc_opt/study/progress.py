"""A one-line progress bar with rate and ETA on stderr; silent when stderr is not a terminal."""
from __future__ import annotations

import sys
import time


def _dur(s: float) -> str:
    if s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (
        f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class Progress:
    """``Progress(total, done=already_done)``; ``update(n)`` after n more items; ``close()``.

    enabled: None (default) = only when the stream is a TTY.  The rate and the ETA count only
    the items done in this run (resumed items are shown but not timed)."""

    def __init__(self, total: int, done: int = 0, *, enabled: bool | None = None, label: str = "",
                 stream=None, unit: str = "pt"):
        self.stream = stream or sys.stderr
        self.enabled = (getattr(self.stream, "isatty", lambda: False)() if enabled is None
                        else bool(enabled))
        self.total, self.done, self.start_done = total, done, done
        self.label, self.unit = label, unit
        self.t0 = time.perf_counter()
        self._draw()

    def update(self, n: int = 1) -> None:
        self.done += n
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        new = self.done - self.start_done
        rate = new / el if el > 0 and new else 0.0
        eta = (self.total - self.done) / rate if rate else float("nan")
        w = 24
        fill = int(w * self.done / self.total) if self.total else w
        bar = "#" * fill + "." * (w - fill)
        msg = (f"\r{self.label} [{bar}] {self.done}/{self.total} {self.unit}  "
               f"{rate:.2f} {self.unit}/s  ETA {_dur(eta) if self.done < self.total else '0s'}  "
               f"elapsed {_dur(el)} ")
        self.stream.write(msg)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
