"""Thin array-module dispatch so each configuration is written once.

The closed forms in :mod:`rcc_opt.model.configurations` call ``xp(...)`` on their inputs and use
only the functions below.  With floats or numpy arrays they run as vectorised numpy; with CasADi
symbols (SX/MX/DM) they build the symbolic graph that the design NLP differentiates; with
:class:`Sym` scalars (the NLP's template graphs) the same graph, by direct SX operations.  This
is the AeroSandbox habit: one model, two uses, so the NLP and the report can never disagree.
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
_FAST: "_FastCasadi | None" = None


def _is_casadi(x) -> bool:
    mod = type(x).__module__
    return mod.startswith("casadi")


def xp(*args):
    """Return the array namespace for ``args``: CasADi if any is a CasADi object (with direct
    SX operations if any is a :class:`Sym`), else numpy."""
    global _CASADI, _FAST
    if any(type(a) is Sym for a in args):
        if _FAST is None:
            _FAST = _FastCasadi()
        return _FAST
    if any(_is_casadi(a) for a in args):
        if _CASADI is None:
            _CASADI = _Casadi()
        return _CASADI
    return NUMPY


# --- fast scalar symbols for building the NLP's template graphs ------------------------------
# A CasADi operator called from Python (SX * SX, ca.fmin) resolves its SWIG overloads each time:
# about 40 us per operation on a 2.0 GHz core, where SX.binary(op, x, y) takes about 6 us.
# Building one template's graph takes a few thousand operations (rcc_opt/design/nlp.py), so a
# fresh process spent 0.4 s of a design on them.  Sym wraps a scalar SX and makes every
# operation the model uses (arithmetic, powers, comparisons, the functions of _Casadi) one
# direct SX.unary / SX.binary call: the same SXElem operations, hence the same graph, as the
# operators (tests/test_model.py compares the serialised template functions of both).

def _op(name: str, swap: bool = False):
    """The method ``self <name> other`` (swap: ``other <name> self``) of :class:`Sym`."""
    if swap:
        return lambda self, o: _bin(_OP[name], o, self)
    return lambda self, o: _bin(_OP[name], self, o)


class Sym:
    """A scalar CasADi SX expression with direct (fast) arithmetic; ``.x`` is the SX."""

    __slots__ = ("x",)
    __array_ufunc__ = None  # numpy scalars defer to the reflected operators below

    def __init__(self, x):
        self.x = x

    def __bool__(self):
        raise TypeError("a symbolic expression has no truth value (use X.where)")

    def __eq__(self, o):  # SX == SX is a symbolic test; an identity test here would be quiet
        raise TypeError("Sym supports no == or != (the model does not compare symbols)")

    __ne__ = __eq__
    __hash__ = None

    def __neg__(self):
        return Sym(_SX.unary(_OP["neg"], self.x))

    __add__, __radd__ = _op("add"), _op("add", True)
    __sub__, __rsub__ = _op("sub"), _op("sub", True)
    __mul__, __rmul__ = _op("mul"), _op("mul", True)
    __truediv__, __rtruediv__ = _op("div"), _op("div", True)
    __pow__ = _op("pow")
    # CasADi writes a > b as b < a and a >= b as b <= a
    __lt__, __le__ = _op("lt"), _op("le")
    __gt__, __ge__ = _op("lt", True), _op("le", True)


_SX = None
_OP: dict = {}


def _sx(v):
    """The SX of an operand: a Sym's expression, else the number as an SX constant."""
    return v.x if type(v) is Sym else _SX(v)


def _bin(op, a, b):
    return Sym(_SX.binary(op, _sx(a), _sx(b)))


def sym(x) -> Sym:
    """Wrap a scalar SX (e.g. ``SX.sym``) for fast graph building; see :func:`unwrap`."""
    _init_sym()
    return Sym(x)


def unwrap(v):
    """The CasADi value of a Sym (numbers pass through)."""
    return v.x if type(v) is Sym else v


def _init_sym():
    global _SX
    if _SX is None:
        import casadi as ca

        _OP.update(add=ca.OP_ADD, sub=ca.OP_SUB, mul=ca.OP_MUL, div=ca.OP_DIV, pow=ca.OP_POW,
                   neg=ca.OP_NEG, lt=ca.OP_LT, le=ca.OP_LE,
                   # the functions, by their names in _Casadi
                   sqrt=ca.OP_SQRT, sin=ca.OP_SIN, cos=ca.OP_COS, tan=ca.OP_TAN,
                   arctan=ca.OP_ATAN, abs=ca.OP_FABS, sign=ca.OP_SIGN, fmin=ca.OP_FMIN,
                   fmax=ca.OP_FMAX)
        _SX = ca.SX


class _FastCasadi(_Casadi):
    """_Casadi for Sym operands (numbers still go through CasADi's own functions)."""

    def __init__(self):
        super().__init__()
        _init_sym()
        for name in ("sqrt", "sin", "cos", "tan", "arctan", "abs", "sign"):
            setattr(self, name, self._unary(name, getattr(self, name)))
        for name in ("fmin", "fmax"):
            setattr(self, name, self._binary(name, getattr(self, name)))

    @staticmethod
    def _unary(op, slow):
        code = _OP[op]

        def f(x):
            return Sym(_SX.unary(code, x.x)) if type(x) is Sym else slow(x)
        return f

    @staticmethod
    def _binary(op, slow):
        code = _OP[op]

        def f(a, b):
            if type(a) is Sym or type(b) is Sym:
                return _bin(code, a, b)
            return slow(a, b)
        return f

    def where(self, cond, a, b):
        if type(cond) is Sym or type(a) is Sym or type(b) is Sym:
            return Sym(self.ca.if_else(unwrap(cond), _sx(a), _sx(b)))
        return self.ca.if_else(cond, a, b)
