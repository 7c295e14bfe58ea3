"""Thin array-module dispatch so each configuration is written once.

The closed forms in :mod:`rcc_opt.model.configurations` call ``xp(...)`` on their inputs and use
only the functions below.  With floats or numpy arrays they run as vectorised numpy; with CasADi
symbols (SX/MX/DM) they build the symbolic graph that the design NLP differentiates.  This is the
AeroSandbox habit: one model, two uses, so the NLP and the report can never disagree.
"""
from __future__ import annotations

import numpy as np


class _Numpy:
    name = "numpy"
    sqrt = staticmethod(np.sqrt)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    tan = staticmethod(np.tan)
    arctan = staticmethod(np.arctan)
    abs = staticmethod(np.abs)
    fmax = staticmethod(np.maximum)
    fmin = staticmethod(np.minimum)

    @staticmethod
    def where(cond, a, b):
        return np.where(cond, a, b)

    @staticmethod
    def sign(x):
        return np.sign(x)


class _Casadi:
    name = "casadi"

    def __init__(self):
        import casadi as ca

        self.ca = ca
        self.sqrt = ca.sqrt
        self.sin = ca.sin
        self.cos = ca.cos
        self.tan = ca.tan
        self.arctan = ca.atan
        self.abs = ca.fabs
        self.fmax = ca.fmax
        self.fmin = ca.fmin
        self.sign = ca.sign

    def where(self, cond, a, b):
        return self.ca.if_else(cond, a, b)


NUMPY = _Numpy()
_CASADI: _Casadi | None = None


def _is_casadi(x) -> bool:
    mod = type(x).__module__
    return mod.startswith("casadi")


def xp(*args):
    """Return the array namespace for ``args``: CasADi if any is a CasADi object, else numpy."""
    global _CASADI
    if any(_is_casadi(a) for a in args):
        if _CASADI is None:
            _CASADI = _Casadi()
        return _CASADI
    return NUMPY
