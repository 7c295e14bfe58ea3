"""The two small cache mechanisms the model and the solvers share."""
from __future__ import annotations

import threading


def remember(cache: dict, key, value, size: int):
    """``cache[key] = value``, dropping the oldest entry once ``cache`` holds more than ``size``
    (insertion order; a caller that re-inserts on a hit gets least-recently-used order).
    Returns ``value``.  An oldest entry that another thread dropped first is no error, nor is
    another thread changing the dict while its oldest key is looked up (the drop then waits for
    the next insert)."""
    cache[key] = value
    if len(cache) > size:
        try:
            cache.pop(next(iter(cache)), None)
        except RuntimeError:  # "dictionary changed size during iteration": another thread
            pass
    return value


class PerThread(threading.local):
    """A dict of its own in every thread (``.dict``): for caches whose entries hold state a
    call leaves behind (cvxpy parameter values, an IPOPT solver's stats), which two threads
    must not share."""

    def __init__(self):
        self.dict: dict = {}
