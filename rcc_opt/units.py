"""Unit handling for spec files: one lazily built pint registry and ``to_base``.

Every physical quantity in ``rcc_opt`` is a plain ``float`` in the project's
base units:

==================  ==============  ===========================================
kind                base unit       accepted input (examples)
==================  ==============  ===========================================
``length``          mm              "12.672 mm", "0.5002 in", "25 um"
``angle``           rad             "0.5 deg", "0.01 rad", "30 arcmin"
``force``           N               "100 N", "3 lbf", "2 kN"
``lateral_stiffness``  N/mm         "7 N/mm", "7000 N/m"
``angular_stiffness``  N*mm/rad     "53000 N*mm/rad", "53 N*m/rad",
                                    "925 N*mm/deg", "53000 N*mm"
``mass``            kg              "0.5 kg", "500 g"
``acceleration``    mm/s^2          "2 m/s^2", "9.81 m/s**2"
``dimensionless``   1               0.1, "0.1", "10 percent"
==================  ==============  ===========================================

A bare number (``int``/``float``, never ``bool``) means the kind's base unit.
pint treats angles as dimensionless; ``to_base`` is stricter than pint: an
angle key needs an angle unit (or a bare number), and an angle unit is
rejected where no angle is expected (e.g. friction ``"5 deg"`` or a length
``"3 mm*rad"``).  Only the angular stiffness may carry ``1/rad`` (or omit it).

pint is imported inside :func:`registry`, the first time a string has to be
parsed, because importing it is slow; the plain "<number> <unit>" strings of the
common units (``_FAST_UNITS``) are converted without it, to the same values.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

from .caches import remember

__all__ = [
    "SpecError",
    "KINDS",
    "base_unit",
    "registry",
    "to_base",
    "format_value",
]


# ---------------------------------------------------------------------------
# The one exception class of spec handling (re-exported by rcc_opt.spec).
# ---------------------------------------------------------------------------

_NO_VALUE = object()


def format_value(value: Any, limit: int = 80) -> str:
    """TOML-like rendering of a value for error messages (truncated to ``limit``)."""
    text = _fmt(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return repr(value)
    if isinstance(value, dict):
        inner = ", ".join(f"{_fmt_key(k)} = {_fmt(v)}" for k, v in value.items())
        return "{" + inner + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return repr(value)


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _fmt_key(key: Any) -> str:
    key = str(key)
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


class SpecError(ValueError):
    """An invalid insertion spec.

    Attributes
    ----------
    key:
        Dotted path of the offending key, e.g. ``"hole.chamfer_angle"`` or
        ``"errors.case[2].lateral"``; for file-level problems the file path.
    value:
        The offending value as written (``None`` when the key is missing or
        the problem is not about one value).
    rule:
        The rule that was broken, in words.
    fix:
        A suggestion how to fix it (may be empty).

    ``str(err)`` is one readable line::

        hole.chamfer_angle = "95 deg": must be strictly between 0 and 90 deg; fix: ...
    """

    def __init__(self, key: str, value: Any = None, rule: str = "invalid", fix: str = "", *,
                 show_value: bool | None = None):
        self.key = str(key)
        self.value = value
        self.rule = str(rule)
        self.fix = str(fix or "")
        self._show_value = (value is not None) if show_value is None else bool(show_value)
        self.source: str | None = None  # the spec file, when the error is about one of its keys
        # errors of further specs checked together (``report`` validates every spec it is given
        # first): printed after this one, so that one run lists every spec to fix
        self.others: list = []
        super().__init__(self._message())

    def _message(self) -> str:
        head = self.key
        if self._show_value:
            head += f" = {format_value(self.value)}"
        msg = f"{head}: {self.rule}"
        if self.fix:
            msg += f"; fix: {self.fix}"
        return msg

    def __str__(self) -> str:  # keep str stable even if args are altered
        return self._message()

    def located(self) -> str:
        """The message with the spec file in front (``file: key = value: rule; fix: ...``)."""
        if self.source and self.source != self.key:
            return f"{self.source}: {self}"
        return str(self)

    def __reduce__(self):  # picklable (e.g. across worker processes)
        return (_rebuild_spec_error, (self.key, self.value, self.rule, self.fix, self._show_value,
                                      self.source, self.others))


def _rebuild_spec_error(key, value, rule, fix, show_value, source=None, others=()):
    err = SpecError(key, value, rule, fix, show_value=show_value)
    err.source = source
    err.others = list(others)
    return err


# ---------------------------------------------------------------------------
# Kinds of quantity
# ---------------------------------------------------------------------------

#: kind -> (base unit as pint string, allowed exponents of radian, example)
KINDS: dict[str, tuple[str, frozenset[int], str]] = {
    "length": ("mm", frozenset({0}), '"12.7 mm" or "0.5 in"'),
    "angle": ("rad", frozenset({1}), '"0.5 deg" or "0.01 rad"'),
    "force": ("N", frozenset({0}), '"100 N" or "3 lbf"'),
    "lateral_stiffness": ("N/mm", frozenset({0}), '"7 N/mm" or "7000 N/m"'),
    "angular_stiffness": ("N*mm/rad", frozenset({0, -1}), '"53000 N*mm/rad" or "53 N*m/rad"'),
    "mass": ("kg", frozenset({0}), '"0.5 kg" or "500 g"'),
    "acceleration": ("mm/s^2", frozenset({0}), '"9810 mm/s^2" or "2 m/s^2"'),
    "dimensionless": ("dimensionless", frozenset({0}), '0.1 or "10 percent"'),
}

_DISPLAY_UNIT = {
    "length": "mm",
    "angle": "rad",
    "force": "N",
    "lateral_stiffness": "N/mm",
    "angular_stiffness": "N*mm/rad",
    "mass": "kg",
    "acceleration": "mm/s^2",
    "dimensionless": "1",
}

_DIMENSION_WORD = {
    "length": "a length",
    "angle": "an angle",
    "force": "a force",
    "lateral_stiffness": "a lateral (force/length) stiffness",
    "angular_stiffness": "an angular (torque/angle) stiffness",
    "mass": "a mass",
    "acceleration": "an acceleration",
    "dimensionless": "a dimensionless number",
}


def base_unit(kind: str) -> str:
    """Name of the base unit of ``kind`` ("mm", "rad", "N", "N/mm", "N*mm/rad", "kg", "mm/s^2", "1")."""
    try:
        return _DISPLAY_UNIT[kind]
    except KeyError:
        raise KeyError(f"unknown quantity kind {kind!r}; known: {sorted(KINDS)}") from None


_REGISTRY = None


def registry():
    """The project's single pint ``UnitRegistry`` (built on first use, then cached)."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = _new_registry()
    return _REGISTRY


def _new_registry():
    """A pint ``UnitRegistry`` with pint's parsed-definitions disk cache (building the default
    registry parses pint's definitions file: 0.16 s of the 3-4 s of ``design --format md``, 0.04 s
    from the cache).  The cache folder is pint's user cache folder, or $RCC_OPT_UNIT_CACHE
    ("0": no cache; unset or empty: pint's folder).  An unusable cache (unwritable folder, a
    file another process is still writing) falls back to parsing, only slower.  Units and
    conversions are the same either way (tested); pint does not restore its lookup tables of
    compatible units from the cache, which nothing here uses."""
    import pint  # slow import: only when a string actually has to be parsed

    folder = os.environ.get("RCC_OPT_UNIT_CACHE", "") or ":auto:"
    if folder != "0":
        try:
            return pint.UnitRegistry(cache_folder=folder)
        except Exception:  # noqa: BLE001 - any cache failure: parse the definitions instead
            pass
    return pint.UnitRegistry()


# Guard against pathological expressions ("9**9**9 mm") that pint would try
# to evaluate with Python integers.
_MAX_STRING = 200
_DIGIT_COMMA = re.compile(r"\d\s*,\s*\d")
# not after a number's exponent sign: "9.84e-05" is one float token (Python's repr writes small
# floats so; a fuzz spec's "9.842212737896375e-05 deg" was refused as a leading-zero integer),
# while after a unit ending in e ("0.04 metre+02 mm") the "02" is an integer pint reads as 0
_LEADING_ZERO = re.compile(r"(?<![\w.])(?<![\d.][eE][+-])0+[1-9]\d*(?![\d.eEjJ])", re.ASCII)
_POWER = re.compile(r"\*\*|\^")
_SMALL_EXPONENT = re.compile(r"\s*\(?\s*[+-]?\s*(\d+(?:\.\d*)?(?:[eE][+-]?\d+)?)\s*\)?\s*")


# characters Python's tokenizer (pint's) cannot place, which pint's own preprocessing reads:
# the space (to_base makes every Unicode space one), the degree sign, the middle dots.  Any
# other is dropped without a word: "–0.1 mm" with an en dash read as +0.1 mm, '1.5"' as 1.5 of
# the base unit, "0.5'" as 0.5 rad
_PINT_READS = frozenset(" \u00b0\u00b7\u22c5")
_DROPPED_HINT = {'"': 'for inches write "in"', "'": 'for minutes of arc write "arcmin", for feet "ft"',
                 "\u2013": 'write the ASCII minus "-"', "\u2014": 'write the ASCII minus "-"'}
MINUS_SIGN = "\u2212"  # typographic minus: unambiguous, read as "-"
_SPACES = re.compile(r"\s")  # any Unicode whitespace


# unit names whose meaning an engineer cannot be sure of: pint's "mil" is an angle of pi/32000
# rad (9.8e-5 rad: neither the NATO mil, 2 pi/6400 rad, nor the milliradian), while a
# machinist's mil is a thousandth of an inch; with an SI prefix too ("kmil": 0.29 rad to pint)
_AMBIGUOUS_NAME = re.compile(r"^(?:[yzafpnumcdhkMGTPEZY]|da|\u00b5|\u03bc)?mils?$")


def _ambiguous(name: str) -> tuple[str, str]:
    return (f"the unit {name!r} is ambiguous (pint reads mil as an angle of pi/32000 rad; a "
            f"thousandth of an inch to a machinist; a NATO mil is 2 pi/6400 rad)",
            "for a thousandth of an inch write \"thou\" or \"0.001 in\"; for an angle write "
            "\"mrad\" or \"deg\"")


def _numbers_only(toks, i: int) -> bool:
    """Whether the bracket opened at toks[i] holds no unit name (numbers and operators)."""
    import tokenize

    depth = 0
    for t in toks[i:]:
        if t.string == "(":
            depth += 1
        elif t.string == ")":
            depth -= 1
            if depth == 0:
                return True
        elif t.type == tokenize.NAME or t.string == "\u00b0":
            return False
    return True


def _token_problem(text: str) -> tuple[str, str] | None:
    """(rule, fix) when pint would misread ``text`` without an error, else None: a character
    its tokenizer drops; two numbers side by side, which it multiplies ("1 500 N" is 500 N,
    "2 000 um" 0 um, "1 5/8 in" 0.625 in, "1..35 mm" 0.35 mm); a number, or a bracket of
    numbers, after a unit, the degree sign or a bracket (the same product: "12 mm 5" is 60 mm);
    an ambiguous unit name (mil)."""
    import io
    import tokenize

    try:
        toks = [t for t in tokenize.generate_tokens(io.StringIO(text).readline)
                if t.type not in (tokenize.NEWLINE, tokenize.NL, tokenize.ENDMARKER)]
    except (tokenize.TokenError, SyntaxError, IndentationError):
        return None  # pint raises on these itself
    prev = None
    for i, t in enumerate(toks):
        if t.type == tokenize.ERRORTOKEN and not set(t.string) <= _PINT_READS:
            ch = t.string.strip()[:1]  # not empty: a token of spaces only is in _PINT_READS
            hint = _DROPPED_HINT.get(ch, "write the quantity with ASCII characters and a unit name")
            return (f"the character {ch!r} (U+{ord(ch):04X}) is not part of a quantity: pint "
                    f"would drop it", hint)
        if t.type == tokenize.ERRORTOKEN and not t.string.strip():
            continue  # spaces (pint reads them as nothing, or as a product: see below)
        if t.type == tokenize.NUMBER and prev is not None and prev.type == tokenize.NUMBER:
            return (f"two numbers side by side ({prev.string!r} {t.string!r}): pint would "
                    f"multiply them", "write one number, without spaces or thousands "
                    "separators (1500, or 1_500), or a fraction as 1.625 or (13/8)")
        if t.type == tokenize.NAME and _AMBIGUOUS_NAME.match(t.string):
            return _ambiguous(t.string)
        # after a unit name, the degree sign or a closing bracket, a number is a factor to
        # pint ("12 mm 5" is 60 mm, "1\u00b0 30" is 30 deg); an exponent is written after ^ or
        # ** ("mm^2"), so it does not follow the unit directly
        after = (None if prev is None else "a unit" if prev.type == tokenize.NAME
                 or prev.string == "\u00b0" else "a closing bracket" if prev.string == ")"
                 else None)
        if t.type == tokenize.NUMBER and after:
            return (f"a number after {after} ({prev.string!r} {t.string!r}): pint would "
                    f"multiply them", "write the number once, before its unit (e.g. "
                    "\"12 mm\"); for a product write * between the factors")
        # a bracket of numbers only after a number, a unit or a bracket: the same product
        # ("5 mm (3)" is 15 mm, "1 (1/2) in" 12.7 mm); "2 (mm)" and "(1/2) in" are fine
        if (t.string == "(" and prev is not None and (after or prev.type == tokenize.NUMBER)
                and _numbers_only(toks, i)):
            return (f"a bracketed number after {after or 'a number'} ({prev.string!r} "
                    f"'(...)'): pint would multiply them", "write one number (1.5, not "
                    "1 (1/2)); for a product write * between the factors")
        prev = t
    return None


def _too_complex(text: str) -> bool:
    """True for strings pint might take very long to evaluate (long, or big/nested powers)."""
    if len(text) > _MAX_STRING:
        return True
    powers = list(_POWER.finditer(text))
    if len(powers) > 3:
        return True
    for m in powers:
        e = _SMALL_EXPONENT.match(text, m.end())
        if e is None or float(e.group(1)) > 12:
            return True
        if _POWER.match(text, e.end()):  # chained power (right-associative): 9**9**9
            return True
    return False


# successful conversions of quantity strings, by (text, kind): pint's parser costs about 0.6 ms a
# string, and a study converts the same strings again at every point (a 200-point study spent
# 0.8 s planning and another 2 s in its points' specs on them).  Failures are not kept (their
# error names the key).  Bounded (caches.remember); a value is a float, safe to share between
# threads.
_CONVERTED: dict = {}
_CONVERTED_SIZE = 4096


# The plain "<number> <unit>" strings specs are mostly written in, converted without pint: its
# import is 0.6 s of every command on a 2 GHz core (rcc_opt design: 0.47 s of 5.4 s reading the
# built-in spec).  Each factor gives bitwise pint's value (value * factor, tested over a sweep of
# values per entry); any other string, and every error, goes through pint as before.
_FAST_UNITS: dict[str, dict[str, float]] = {
    "length": {"mm": 1.0, "m": 1000.0, "cm": 10.0, "um": 1e-3, "in": 25.4},
    "angle": {"rad": 1.0, "deg": math.pi / 180},
    "force": {"N": 1.0, "kN": 1000.0},
    "lateral_stiffness": {"N/mm": 1.0, "N/m": 1e-3},
    "angular_stiffness": {"N*mm/rad": 1.0, "N*m/rad": 1000.0, "N*mm/deg": 180 / math.pi,
                          "N*mm": 1.0},
    "mass": {"kg": 1.0, "g": 1e-3},
    "acceleration": {"mm/s^2": 1.0, "m/s^2": 1000.0},
}
# ASCII digits and plain spaces only (str patterns match any Unicode digit, and float() reads
# them: "\u0663 mm" would be 3 mm here and an error from pint)
_FAST = re.compile(r"(-?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?) *([A-Za-z][A-Za-z*/^0-9]*)",
                   re.ASCII)


def _fast_to_base(text: str, kind: str) -> float | None:
    """``text`` in base units if it is a number and a unit of _FAST_UNITS[kind], else None (a
    non-finite value too: pint's path reports it)."""
    m = _FAST.fullmatch(text)
    if m is None:
        return None
    factor = _FAST_UNITS.get(kind, {}).get(m.group(2))
    if factor is None:
        return None
    num = m.group(1)
    # an integer is an int for pint ("-0 mm" is 0, not -0.0), a decimal a float
    value = float(int(num)) if num.lstrip("-").isdigit() else float(num)
    out = value * factor
    return out if math.isfinite(out) else None


# a digit before any letter: "mm" or "mm**1" (a digit only in an exponent) is no number
_LEADING_NUMBER = re.compile(r"^[^A-Za-z]*\d")
# numbers written without digits ("nan mm", "inf mm"): refused later, as not finite
_NON_FINITE = re.compile(r"^[+-]?(nan|inf(inity)?)\b", re.I)


def to_base(value: Any, kind: str, key: str) -> float:
    """Convert ``value`` (number or pint string) of quantity ``kind`` to a float in base units.

    ``key`` is the dotted spec path used in the :class:`SpecError` raised for a
    wrong type, an unparseable string, a wrong dimension or a non-finite value.
    """
    if kind not in KINDS:
        raise KeyError(f"unknown quantity kind {kind!r}; known: {sorted(KINDS)}")
    unit, rad_exponents, example = KINDS[kind]
    fix = f"give {_DIMENSION_WORD[kind]} such as {example}"
    if kind != "dimensionless":
        fix += f" (a bare number means {base_unit(kind)})"

    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise SpecError(key, value,
                        f"must be a number or a quantity string, not {_type_word(value)}", fix,
                        show_value=True)
    if isinstance(value, (int, float)):
        try:
            out = float(value)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            raise SpecError(key, value, "must be a finite number", fix, show_value=True)
        return out

    # Unicode spaces (thin, narrow no-break: SI typesetting) as plain ones, the typographic
    # minus as "-": the tokenizer check below refused the spaces with a crash (a review)
    text = _SPACES.sub(" ", value.strip()).replace(MINUS_SIGN, "-")
    hit = _CONVERTED.get((text, kind))
    if hit is not None:
        return hit
    if not text:
        raise SpecError(key, value, "empty quantity string", fix, show_value=True)
    if not _LEADING_NUMBER.match(text) and not _NON_FINITE.match(text):
        # pint reads a unit alone as 1 of it: "mm" would be 1 mm, "kN" 1000 N
        raise SpecError(key, value, "has no number (a unit alone would be read as 1 of it)", fix,
                        show_value=True)
    if _too_complex(text):
        raise SpecError(key, value, "cannot parse quantity (expression too long or complex)", fix,
                        show_value=True)
    if _DIGIT_COMMA.search(text):
        # pint drops the comma: "1,4 mm" would read as 14 mm, "0,1 deg" as 0 deg
        raise SpecError(key, value, "a comma between digits is neither a decimal point nor a "
                        "thousands separator here", f'write "{text.replace(",", ".")}" for a '
                        "decimal comma, or the number without separators", show_value=True)
    lead = _LEADING_ZERO.search(text)
    if lead:
        # Python's tokenizer, which pint uses, splits "007" into "00" and "7": 0 * 7 = 0
        n = lead.group(0).lstrip("0")
        raise SpecError(key, value, f"an integer with leading zeros ({lead.group(0)!r}) is read by "
                        f"pint as 0", f"write {n} without the leading zeros", show_value=True)
    bad = _token_problem(text)
    if bad:
        raise SpecError(key, value, bad[0], bad[1], show_value=True)
    fast = _fast_to_base(text, kind)
    if fast is not None:
        return remember(_CONVERTED, (text, kind), fast, _CONVERTED_SIZE)
    ureg = registry()
    try:
        q = ureg.Quantity(text)
    except Exception as exc:  # pint raises many kinds (UndefinedUnitError, TokenError, ...)
        detail = str(exc).strip() or type(exc).__name__
        raise SpecError(key, value, f"cannot parse quantity ({detail})", fix, show_value=True) from None

    if not isinstance(q, ureg.Quantity):  # defensive: pint may return a bare number
        q = ureg.Quantity(q)
    magnitude = q.magnitude
    if isinstance(magnitude, bool) or not isinstance(magnitude, (int, float)):
        raise SpecError(key, value, "cannot parse quantity (magnitude is not a real number)", fix,
                        show_value=True)

    bare = len(q._units) == 0  # "3": a number written as a string -> base unit
    try:
        root = q.to_root_units()
        rad_exp = dict(root._units).get("radian", 0)
        dims_ok = q.dimensionality == ureg.Quantity(1, unit).dimensionality
    except Exception as exc:
        raise SpecError(key, value, f"cannot interpret quantity ({exc})", fix, show_value=True) from None

    if bare:
        ok = True
    else:
        ok = dims_ok and rad_exp in rad_exponents
    if not ok:
        have = _describe_units(q)
        raise SpecError(
            key, value,
            f"wrong dimension: expected {_DIMENSION_WORD[kind]} ({base_unit(kind)}), got {have}",
            fix, show_value=True)

    try:
        if bare:
            out = float(magnitude)
        else:
            out = float(q.to(unit).magnitude)
    except OverflowError:
        out = math.inf
    except Exception as exc:  # e.g. offset units (degC) in a product
        raise SpecError(key, value, f"cannot convert to {base_unit(kind)} ({exc})", fix,
                        show_value=True) from None
    if not math.isfinite(out):
        raise SpecError(key, value, "must be a finite number", fix, show_value=True)
    return remember(_CONVERTED, (text, kind), out, _CONVERTED_SIZE)


def _describe_units(q) -> str:
    try:
        dims = str(q.dimensionality)
    except Exception:  # pragma: no cover
        dims = "?"
    try:
        units = f"{q.units:~}" or str(q.units)
    except Exception:  # pragma: no cover
        units = str(q.units)
    if dims == "dimensionless":
        dims = "an angle" if "radian" in dict(q.to_root_units()._units) else "dimensionless"
    return f"'{units}' ({dims})"


def _type_word(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "an array"
    return f"a {type(value).__name__}"
