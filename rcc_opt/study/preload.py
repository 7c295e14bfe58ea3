"""Dask worker preload: import the solver stack when a worker starts, not in its first task.

A design imports CasADi (with its IPOPT plugin), cvxpy with Clarabel and SciPy: about 0.9 s in
a fresh process.  A worker of a Dask cluster of one's own pays that in the first task it runs,
while the study's clock is running; named in ``distributed.worker.preload`` (the README's
config file, ``rcc_opt.study.run.WORKER_CONFIG``, or ``dask worker --preload
rcc_opt.study.preload``) it pays it as it starts, as a long-lived worker has after its first
study.  Nothing here computes: a study's answers do not depend on whether it was preloaded, so
an import that fails here is logged as a warning and the worker starts anyway (its first task
then imports again and reports the error, where it matters).  rcc_opt's own worker processes
(``trade --workers N``) need none of this: they are forked with the design modules imported, or
import them as they start.
"""
from __future__ import annotations

import logging

log = logging.getLogger(__name__)


def import_stack() -> str:
    """Import the modules a design imports and return rcc_opt's version; an import that fails
    raises.  Also the probe that rcc_opt.study.run.check_workers runs on every Dask worker."""
    import casadi
    import cvxpy  # noqa: F401 - imports its solver interfaces, Clarabel's among them

    from .. import __version__
    from ..design import seed, solve  # noqa: F401
    from ..model import cases  # noqa: F401
    from . import run  # noqa: F401 - the task body, solve_chunk

    casadi.load_nlpsol("ipopt")  # the plugin's shared libraries, loaded by the first nlpsol
    return __version__


def preload() -> bool:
    """:func:`import_stack`; False (and a warning) if one of the imports fails."""
    try:
        import_stack()
    except Exception as exc:  # noqa: BLE001 - a worker without the preload still works
        log.warning("rcc_opt.study.preload: the solver stack did not import (%s: %s); the "
                    "worker starts without it", type(exc).__name__, exc)
        return False
    return True


PRELOADED = preload()


def dask_setup(worker=None) -> None:
    """Called by Dask once the module is imported; the import above is the whole work."""
