"""Insertion spec: parse and validate a TOML file into a frozen :class:`Spec`.

The rest of ``rcc_opt`` never sees TOML or unit strings: every quantity in a
:class:`Spec` is a ``float`` in base units

    length mm, angle rad, force N, lateral stiffness N/mm,
    angular stiffness N*mm/rad, mass kg, acceleration mm/s^2.

Quantities that may carry a tolerance band or be design variables are
:class:`Interval` objects (a fixed value is an interval with ``lo == hi``).

Public API
----------
``Interval``, ``Payload``, ``Spec``, ``SpecError``,
``load_spec(path)``, ``parse_spec(raw, *, name=None, source=None, sha256=None)``,
``builtin_spec(which="evaluate"|"design")``, ``with_value(spec, dotted_key, value)``,
``spec_to_dict(spec)``, ``OBJECTIVES``, ``DESIGN_VARIABLES``.

File format (see ``rcc_opt/data/whitney1982.toml``)::

    name = "optional display name"          # default: file stem
    description = "optional free text"
    [peg]
    diameter = "12.672 mm"                  # value or {min = ..., max = ...}
    [hole]
    diameter = "0.5002 in"                  # value or {min, max}
    chamfer_width = "2 mm"                  # >= 0
    chamfer_angle = "45 deg"                # strictly inside (0, 90) deg
    depth = "42 mm"                         # > 0
    [contact]
    friction = 0.1                          # value or {min, max}; in [0, 2)
    [errors]
    lateral = "1.35 mm"                     # half-width h >= 0 -> [-h, h], or {min, max}
    angular = "0.5 deg"                     # same, angle (|theta| < 90 deg)
    [[errors.case]]                         # optional explicit (signed) cases
    lateral = "1.35 mm"
    angular = "0 deg"
    [errors.distribution]                   # optional (Monte Carlo)
    kind = "normal"                         # "normal" | "uniform"
    lateral_sigma = "0.3 mm"                # required for normal, not allowed for uniform
    angular_sigma = "0.1 deg"               # required for normal, not allowed for uniform
    friction_sigma = 0.02                   # optional
    clearance_sigma = "5 um"                # optional: sigma of the diametral clearance (length)
    [support]
    lateral_stiffness = "7 N/mm"            # value (fixed) or {min, max} (design variable); > 0
    angular_stiffness = "53000 N*mm/rad"    # > 0
    compliance_center = "45 mm"             # L_g above the peg tip; >= 0
    [machine]
    max_insertion_force = "100 N"           # > 0
    force_direction_error = "2 deg"         # optional, [0, 90) deg
    [objective]
    minimize = "peak_contact_force"         # or "peak_insertion_force"
    [limits]
    max_contact_force = "50 N"              # optional, > 0
    [payload]                               # optional
    mass = "0.5 kg"                         # > 0
    com_distance = "30 mm"                  # >= 0, from the compliance centre toward the robot
    orientation = "90 deg"                  # [0, 180] deg, OR
    lateral_acceleration = "2 m/s^2"        # (exactly one of the two)
    [study]                                 # optional, free-form (validated elsewhere)
"""

from __future__ import annotations

import contextvars
import copy
import dataclasses
import difflib
import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from rcc_opt.numfmt import plain
from rcc_opt.units import MINUS_SIGN, SpecError, base_unit, format_value, to_base

# notes collected while one spec is parsed (parse_spec sets a fresh list; per thread/task)
_NOTES: contextvars.ContextVar = contextvars.ContextVar("rcc_opt_spec_notes", default=None)

__all__ = [
    "SpecError",
    "Interval",
    "Payload",
    "Spec",
    "load_spec",
    "parse_spec",
    "builtin_spec",
    "with_value",
    "spec_to_dict",
    "OBJECTIVES",
    "DESIGN_VARIABLES",
    "DISTRIBUTION_KINDS",
]

#: Valid values of ``objective.minimize`` (the first is the default).
OBJECTIVES: tuple[str, ...] = ("peak_contact_force", "peak_insertion_force")
#: Support parameters that become design variables when given as {min, max}.
DESIGN_VARIABLES: tuple[str, ...] = ("lateral_stiffness", "angular_stiffness", "compliance_center")
#: Valid values of ``errors.distribution.kind``.
DISTRIBUTION_KINDS: tuple[str, ...] = ("normal", "uniform")

_DEG = math.pi / 180.0


# ---------------------------------------------------------------------------
# Value types
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Interval:
    """Closed interval ``[lo, hi]`` of a quantity in base units (``lo <= hi``).

    A fixed value is an interval with ``lo == hi``.
    """

    lo: float  #: lower bound, base units of the quantity
    hi: float  #: upper bound, base units of the quantity

    def __post_init__(self):
        lo, hi = float(self.lo), float(self.hi)
        if math.isnan(lo) or math.isnan(hi):
            raise ValueError(f"Interval bounds must not be NaN: ({lo}, {hi})")
        if lo > hi:
            raise ValueError(f"Interval needs lo <= hi, got ({lo}, {hi})")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def point(cls, x: float) -> "Interval":
        """The fixed interval ``[x, x]``."""
        return cls(x, x)

    @property
    def fixed(self) -> bool:
        """True when ``lo == hi`` (a fixed value, not a range)."""
        return self.lo == self.hi

    @property
    def mid(self) -> float:
        """Arithmetic midpoint ``(lo + hi) / 2``."""
        return 0.5 * (self.lo + self.hi)

    @property
    def geomid(self) -> float:
        """Geometric mean ``sqrt(lo * hi)``; only for positive intervals (stiffness ranges)."""
        if self.lo <= 0.0:
            raise ValueError(f"geomid needs a positive interval, got [{self.lo}, {self.hi}]")
        return math.sqrt(self.lo * self.hi)

    @property
    def width(self) -> float:
        """``hi - lo``."""
        return self.hi - self.lo

    def contains(self, x: float, tol: float = 0.0) -> bool:
        """True when ``lo - tol <= x <= hi + tol``."""
        return self.lo - tol <= x <= self.hi + tol

    def as_tuple(self) -> tuple[float, float]:
        return (self.lo, self.hi)

    def __iter__(self):
        yield self.lo
        yield self.hi


@dataclass(frozen=True)
class Payload:
    """Payload carried below the compliance centre (gravity / inertial loading).

    Exactly one of ``orientation`` and ``lateral_acceleration`` is not None.
    """

    mass: float  #: kg, > 0
    com_distance: float  #: mm, >= 0: centre of mass distance from the compliance centre, toward the robot
    orientation: float | None = None  #: rad in [0, pi]: angle between insertion axis and gravity
    lateral_acceleration: float | None = None  #: mm/s^2, lateral acceleration acting on the payload


@dataclass(frozen=True)
class Spec:
    """A validated insertion spec; every quantity in base units (N, mm, rad).

    Interval fields hold tolerance bands / design ranges; a fixed value has
    ``lo == hi``.  ``raw`` is the parsed TOML (for :func:`with_value`).
    """

    name: str  #: display name (default: the file stem)
    description: str  #: free text ("" when absent)
    peg_diameter: Interval  #: mm, peg diameter 2r (tolerance band)
    hole_diameter: Interval  #: mm, hole diameter 2R (tolerance band)
    chamfer_width: float  #: mm, >= 0 (0 = no chamfer)
    chamfer_angle: float  #: rad, in (0, pi/2), measured from the horizontal
    depth: float  #: mm, > 0: insertion depth past the chamfer bottom
    friction: Interval  #: dimensionless coefficient of friction mu, in [0, 2)
    lateral_error: Interval  #: mm, initial lateral error eps0 box (half-width h -> [-h, h])
    angular_error: Interval  #: rad, initial angular error theta0 box
    cases: tuple[tuple[float, float], ...]  #: explicit (eps0 mm, theta0 rad) cases; () if none
    distribution: dict | None = field(hash=False)  #: Monte Carlo distribution in base units, or None
    lateral_stiffness: Interval  #: N/mm, K_x (> 0); a range makes it a design variable
    angular_stiffness: Interval  #: N*mm/rad, K_theta (> 0)
    compliance_center: Interval  #: mm, L_g: compliance centre height above the peg tip (>= 0)
    max_insertion_force: float  #: N, > 0: the machine's force limit
    force_direction_error: float | None = None  #: rad in [0, pi/2), or None
    objective: str = OBJECTIVES[0]  #: one of OBJECTIVES
    max_contact_force: float | None = None  #: N, > 0, or None
    payload: Payload | None = None  #: payload loading, or None
    study: dict | None = field(default=None, hash=False)  #: free-form [study] table (plain dict) or None
    raw: dict = field(default_factory=dict, hash=False, repr=False)  #: the parsed TOML
    source: str | None = None  #: path of the file it was loaded from, or None
    sha256: str = ""  #: of the file bytes, or of a canonical JSON dump of ``raw``
    #: what parsing assumed that the user may not have meant (an angle without a unit)
    notes: tuple[str, ...] = field(default=(), compare=False)

    # -- derived ---------------------------------------------------------
    @property
    def r_nominal(self) -> float:
        """Nominal peg radius r (mm), from the diameter interval's midpoint."""
        return 0.5 * self.peg_diameter.mid

    @property
    def R_nominal(self) -> float:
        """Nominal hole radius R (mm), from the diameter interval's midpoint."""
        return 0.5 * self.hole_diameter.mid

    @property
    def clearance_radii(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """(r, R) in mm at the clearance extremes of the tolerance bands: the largest peg in the
        smallest hole, then the smallest peg in the largest hole (the same pair twice when both
        diameters are fixed)."""
        p, h = self.peg_diameter, self.hole_diameter
        return ((p.hi / 2, h.lo / 2), (p.lo / 2, h.hi / 2))

    @property
    def clearance_ratio(self) -> Interval:
        """Clearance ratio c = (R - r) / R [Whitney 1982, eq. 4] over the tolerance bands.

        lo: smallest hole with the largest peg; hi: largest hole with the smallest peg.
        """
        h, p = self.hole_diameter, self.peg_diameter
        return Interval((h.lo - p.hi) / h.lo, (h.hi - p.lo) / h.hi)

    @property
    def design_variables(self) -> tuple[str, ...]:
        """Names among DESIGN_VARIABLES whose interval is not fixed."""
        return tuple(n for n in DESIGN_VARIABLES if not getattr(self, n).fixed)

    def with_value(self, dotted_key: str, value: Any) -> "Spec":
        """Shorthand for :func:`with_value`."""
        return with_value(self, dotted_key, value)

    def to_dict(self) -> dict:
        """Shorthand for :func:`spec_to_dict`."""
        return spec_to_dict(self)


# ---------------------------------------------------------------------------
# Schema
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Range:
    """Allowed range of a value, stated in display units (``scale`` base units each)."""

    lo: float | None = None
    lo_open: bool = False
    hi: float | None = None
    hi_open: bool = False
    unit: str = ""
    scale: float = 1.0

    def ok(self, x: float) -> bool:
        if self.lo is not None:
            lo = self.lo * self.scale
            if x < lo or (self.lo_open and x == lo):
                return False
        if self.hi is not None:
            hi = self.hi * self.scale
            if x > hi or (self.hi_open and x == hi):
                return False
        return True

    def text(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        lo, hi = _num(self.lo), _num(self.hi)
        if self.lo is not None and self.hi is not None:
            if self.lo_open and self.hi_open:
                return f"must be strictly between {lo} and {hi}{u}"
            if not self.lo_open and not self.hi_open:
                return f"must be between {lo} and {hi}{u} (inclusive)"
            return (f"must be in {'(' if self.lo_open else '['}{lo}, {hi}"
                    f"{')' if self.hi_open else ']'}{u}")
        if self.lo is not None:
            return f"must be {'>' if self.lo_open else '>='} {lo}{u}"
        if self.hi is not None:
            return f"must be {'<' if self.hi_open else '<='} {hi}{u}"
        return "must be finite"


_num = plain  # x as %g with a plain exponent: 1e9, 1e-6 (not 1e+09, 1e-06)


_ANY = _Range()


@dataclass(frozen=True)
class _Key:
    kind: str  #: quantity kind for rcc_opt.units.to_base
    example: str  #: example value as written in TOML
    fix: str  #: what to do when the value is out of range
    rng: _Range = _ANY  #: range of a single value
    interval: str = "no"  #: "no" | "yes" ({min,max} allowed) | "halfwidth" (value h -> [-h, h])
    bound_rng: _Range | None = None  #: range of {min,max} bounds (default: rng)
    required: bool = True


# Plausibility windows, wide enough for a 0.1 mm pin on a 1 N/m flexure (K_theta ~ 1e-4 N mm/rad)
# and for an 11 m pile stabbed into a sleeve from a crane (L_g 20 m, 800 t): lengths up to 100 m
# (diameters from 0.1 um), K_x 1e-9 to 1e12 N/mm, K_theta 1e-9 to 1e15 N mm/rad, forces 1e-9 to
# 1e12 N, a payload up to 1e7 kg and 1e4 m/s^2.  Values far outside (a fuzz review's K_x =
# 1e-300 N/mm, 1e300 mm diameters, a 1e300 m/s^2 acceleration) overflowed deep in the model (NaN
# in design.json, exit 4) instead of failing here, at the key.  The corners of these windows
# evaluate and design with finite results (tests/test_spec.py).
LEN_MAX_MM = 1e5
_DEPTH_MM = _Range(lo=1e-6, hi=LEN_MAX_MM, unit="mm")
_NONNEG_MM = _Range(lo=0, hi=LEN_MAX_MM, unit="mm")
_SIGNED_MM = _Range(lo=-LEN_MAX_MM, hi=LEN_MAX_MM, unit="mm")
_DIAMETER_MM = _Range(lo=1e-4, hi=LEN_MAX_MM, unit="mm")
_FORCE_N = _Range(1e-9, False, 1e12, unit="N")

_SCHEMA: dict[str, dict[str, _Key]] = {
    "peg": {
        "diameter": _Key("length", '"12.672 mm"', 'give the peg diameter, 0.1 um to 100 m, e.g. "12.672 mm"',
                         _DIAMETER_MM, "yes"),
    },
    "hole": {
        "diameter": _Key("length", '"0.5002 in"', 'give the hole diameter, 0.1 um to 100 m, e.g. "0.5002 in"',
                         _DIAMETER_MM, "yes"),
        "chamfer_width": _Key("length", '"2 mm"',
                              'give the chamfer width (0 for no chamfer), e.g. "2 mm"', _NONNEG_MM),
        "chamfer_angle": _Key("angle", '"45 deg"',
                              'give the chamfer angle measured from the horizontal, e.g. "45 deg"',
                              _Range(0, True, 90, True, "deg", _DEG)),
        "depth": _Key("length", '"42 mm"',
                      'give how far the peg must go in past the chamfer bottom, e.g. "42 mm"', _DEPTH_MM),
    },
    "contact": {
        "friction": _Key("dimensionless", "0.1",
                         "give a coefficient of friction in [0, 2) as a plain number, e.g. 0.1",
                         _Range(0, False, 2, True), "yes"),
    },
    "errors": {
        "lateral": _Key("length", '"1.35 mm"',
                        'give the half-width h of the lateral error box [-h, h], e.g. "1.35 mm", '
                        'or signed bounds {min = "-1 mm", max = "1 mm"}',
                        _NONNEG_MM, "halfwidth", _SIGNED_MM),
        "angular": _Key("angle", '"0.5 deg"',
                        'give the half-width h of the angular error box [-h, h], e.g. "0.5 deg", '
                        'or signed bounds {min = "-0.5 deg", max = "0.5 deg"}',
                        _Range(0, False, 90, True, "deg", _DEG), "halfwidth",
                        _Range(-90, True, 90, True, "deg", _DEG)),
    },
    "support": {
        "lateral_stiffness": _Key("lateral_stiffness", '"7 N/mm"',
                                  'give a stiffness of 1e-9 to 1e12 N/mm, e.g. "7 N/mm" or '
                                  '{min = "1 N/mm", max = "50 N/mm"}',
                                  _Range(1e-9, False, 1e12, unit="N/mm"), "yes"),
        "angular_stiffness": _Key("angular_stiffness", '"53000 N*mm/rad"',
                                  'give a stiffness of 1e-9 to 1e15 N*mm/rad, e.g. "53000 N*mm/rad" '
                                  'or "53 N*m/rad"',
                                  _Range(1e-9, False, 1e15, unit="N*mm/rad"), "yes"),
        "compliance_center": _Key("length", '"45 mm"',
                                  'give the compliance centre height above the peg tip, e.g. "45 mm"',
                                  _NONNEG_MM, "yes"),
    },
    "machine": {
        "max_insertion_force": _Key("force", '"100 N"',
                                    'give a force of 1e-9 to 1e12 N, e.g. "100 N"', _FORCE_N),
        "force_direction_error": _Key("angle", '"2 deg"',
                                      'give the angle between applied force and insertion axis, e.g. "2 deg"',
                                      _Range(0, False, 90, True, "deg", _DEG), required=False),
    },
    "limits": {
        "max_contact_force": _Key("force", '"50 N"',
                                  'give a force of 1e-9 to 1e12 N, e.g. "50 N"', _FORCE_N,
                                  required=False),
    },
    "payload": {
        "mass": _Key("mass", '"0.5 kg"', 'give a positive mass up to 1e7 kg, e.g. "0.5 kg"',
                     _Range(0, True, 1e7, unit="kg")),
        "com_distance": _Key("length", '"30 mm"',
                             "give the distance of the centre of mass from the compliance centre "
                             'toward the robot, e.g. "30 mm"', _NONNEG_MM),
        "orientation": _Key("angle", '"90 deg"',
                            'give the angle between insertion axis and gravity, e.g. "90 deg"',
                            _Range(0, False, 180, False, "deg", _DEG), required=False),
        "lateral_acceleration": _Key("acceleration", '"2 m/s^2"',
                                     'give an acceleration of at most 1e4 m/s^2 either way, e.g. "2 m/s^2"',
                                     _Range(-1e4, False, 1e4, False, "m/s^2", 1000.0),
                                     required=False),
    },
    "distribution": {
        "lateral_sigma": _Key("length", '"0.3 mm"', 'give a standard deviation >= 0, e.g. "0.3 mm"',
                              _NONNEG_MM, required=False),
        "angular_sigma": _Key("angle", '"0.1 deg"', 'give a standard deviation >= 0, e.g. "0.1 deg"',
                              _Range(0, False, 90, False, "deg", _DEG), required=False),
        "friction_sigma": _Key("dimensionless", "0.02", "give a standard deviation in [0, 2], e.g. 0.02",
                               _Range(0, False, 2), required=False),
        "clearance_sigma": _Key("length", '"5 um"',
                                'give the standard deviation of the diametral clearance, e.g. "5 um"',
                                _NONNEG_MM, required=False),
    },
}

_CASE_KEYS = {
    "lateral": _Key("length", '"1.35 mm"', 'give the signed lateral error, e.g. "1.35 mm"',
                    _SIGNED_MM),
    "angular": _Key("angle", '"0 deg"', 'give the signed angular error, e.g. "0.5 deg"',
                    _Range(-90, True, 90, True, "deg", _DEG)),
}

_TOP_KEYS = ("name", "description", "peg", "hole", "contact", "errors", "support", "machine",
             "objective", "limits", "payload", "study")
_REQUIRED_TABLES = ("peg", "hole", "contact", "errors", "support", "machine")
_TABLE_KEYS: dict[str, tuple[str, ...]] = {
    "peg": tuple(_SCHEMA["peg"]),
    "hole": tuple(_SCHEMA["hole"]),
    "contact": tuple(_SCHEMA["contact"]),
    "errors": tuple(_SCHEMA["errors"]) + ("case", "distribution"),
    "support": tuple(_SCHEMA["support"]),
    "machine": tuple(_SCHEMA["machine"]),
    "objective": ("minimize",),
    "limits": tuple(_SCHEMA["limits"]),
    "payload": tuple(_SCHEMA["payload"]),
    "distribution": ("kind",) + tuple(_SCHEMA["distribution"]),
}

# field name in Spec -> dotted raw key (used by with_value and spec_to_dict)
_FIELD_OF_KEY: dict[str, str] = {
    "peg.diameter": "peg_diameter",
    "hole.diameter": "hole_diameter",
    "contact.friction": "friction",
    "errors.lateral": "lateral_error",
    "errors.angular": "angular_error",
    "support.lateral_stiffness": "lateral_stiffness",
    "support.angular_stiffness": "angular_stiffness",
    "support.compliance_center": "compliance_center",
}


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _join(path: str, key: Any) -> str:
    key = str(key)
    part = key if _BARE.match(key) else json.dumps(key, ensure_ascii=False)
    return f"{path}.{part}" if path else part


def _suggest(key: Any, valid: tuple[str, ...] | list[str]) -> str:
    close = difflib.get_close_matches(str(key), list(valid), n=1, cutoff=0.6)
    listing = "valid keys: " + ", ".join(f"'{v}'" for v in valid)
    if close:
        return f"did you mean '{close[0]}'? ({listing})"
    return listing


def _home_table(key: str, here: str) -> str | None:
    for tbl, keys in _TABLE_KEYS.items():
        if tbl != here and key in keys and tbl != "distribution":
            return tbl
    return None


def _check_unknown(table: Mapping, path: str, valid: tuple[str, ...], what: str = "key",
                   home: bool = True) -> None:
    for k, v in table.items():
        if not isinstance(k, str) or k not in valid:
            hint = _suggest(k, valid)
            where = _home_table(str(k), path) if home and isinstance(k, str) else None
            fix = (f"move it to [{where}]" if where
                   else "remove it or correct the spelling")
            raise SpecError(_join(path, k), v, f"unknown {what}; {hint}", fix, show_value=False)


def _table(parent: Mapping, key: str, path: str, *, required: bool, first_required: str = "") -> dict | None:
    full = _join(path, key)
    if key not in parent:
        if required:
            inner = _join(full, first_required) if first_required else full
            raise SpecError(inner, None, f"missing required key (table [{full}] is absent)",
                            f"add a [{full}] table with {first_required} = ...")
        return None
    tbl = parent[key]
    if not isinstance(tbl, dict):
        raise SpecError(full, tbl, f"must be a table [{full}], not {_type_word(tbl)}",
                        f"write it as a [{full}] section with its keys", show_value=True)
    return tbl


def _type_word(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (int, float)):
        return "a number"
    return f"a {type(value).__name__}"


def _missing(path: str, tbl_path: str, key: str, spec: _Key) -> SpecError:
    """A required key that is absent: the error names its valid range as a bad value's does."""
    rule = "" if spec.rng is _ANY else f", which {spec.rng.text()}"
    return SpecError(path, None, f"missing required key{rule}",
                     f"add {key} = {spec.example} under [{tbl_path}]")


def bare_angle_note(path: str, value: Any, kind: str, x: float) -> str | None:
    """The note for an angle written without a unit (read in rad), or None."""
    bare = not isinstance(value, str) or _unitless(value)
    if kind != "angle" or x == 0 or not bare:
        return None
    return (f"{path} = {format_value(value)} has no unit: read as {x:.6g} rad "
            f"({math.degrees(x):.6g} deg); write the unit, e.g. \"{value} deg\", "
            f"if degrees were meant")


def _checked(value: Any, spec: _Key, path: str, rng: _Range) -> float:
    x = to_base(value, spec.kind, path)
    bare = not isinstance(value, str) or _unitless(value)  # read in the base unit
    notes = _NOTES.get()
    note = bare_angle_note(path, value, spec.kind, x)
    if notes is not None and note:
        notes.append(note)
    if not rng.ok(x):
        rule = rng.text()
        if rng.scale != 1.0 and bare:
            # a bare number is in base units: restate it in the rule's unit
            base = base_unit(spec.kind)
            rule += (f" (got {x / rng.scale:.6g} {rng.unit}): a number without a unit is in "
                     f"{base}; write the unit, e.g. {spec.example}")
        raise SpecError(path, value, rule, spec.fix, show_value=True)
    return x


def _unitless(text: str) -> bool:
    try:
        float(text.replace(MINUS_SIGN, "-"))
    except ValueError:
        return False
    return True


def _scalar(tbl: Mapping, key: str, tbl_path: str, spec: _Key) -> float | None:
    path = _join(tbl_path, key)
    if key not in tbl:
        if spec.required:
            raise _missing(path, tbl_path, key, spec)
        return None
    value = tbl[key]
    if isinstance(value, dict):
        raise SpecError(path, value, "must be a single value ({min, max} ranges are not allowed here)",
                        f"give one value, e.g. {spec.example}", show_value=True)
    return _checked(value, spec, path, spec.rng)


def _interval(tbl: Mapping, key: str, tbl_path: str, spec: _Key) -> Interval | None:
    path = _join(tbl_path, key)
    if key not in tbl:
        if spec.required:
            raise _missing(path, tbl_path, key, spec)
        return None
    value = tbl[key]
    if isinstance(value, dict):
        _check_unknown(value, path, ("min", "max"), "key in a {min, max} table", home=False)
        bound_rng = spec.bound_rng if spec.bound_rng is not None else spec.rng
        bounds = []
        for b in ("min", "max"):
            if b not in value:
                raise SpecError(_join(path, b), None,
                                "missing required key (a range table needs both min and max)",
                                f"write {key} = {{min = ..., max = ...}} or a single value like {spec.example}")
            bounds.append(_checked(value[b], spec, _join(path, b), bound_rng))
        lo, hi = bounds
        if lo > hi:
            u = base_unit(spec.kind)
            u = "" if u == "1" else f" {u}"
            raise SpecError(path, value, f"min ({lo:g}{u}) must not exceed max ({hi:g}{u})",
                            "swap min and max", show_value=True)
        return Interval(lo, hi)
    try:
        x = _checked(value, spec, path, spec.rng)
    except SpecError as exc:
        if spec.interval == "halfwidth" and exc.rule.startswith("must be "):
            exc = SpecError(exc.key, exc.value, "as a half-width h of the box [-h, h], " + exc.rule,
                            exc.fix, show_value=True)
        raise exc from None
    if spec.interval == "halfwidth":
        return Interval(-x if x else 0.0, x)
    return Interval(x, x)


NAME_MAX = 100  #: characters of a spec name (it names the default folder reports/<name>/)


def _check_name(name: str) -> None:
    """The spec name is the default output folder's name (reports/<name>/): one folder name,
    so that a design never writes outside reports/ (a name "../x" or "/tmp/x" did) or fails
    after the work (a NUL or 300 characters did, exit 1)."""
    bad = ("is empty" if not name.strip() else
           "contains a path separator" if "/" in name or "\\" in name else
           "contains a control character" if any(ord(ch) < 32 for ch in name) else
           "is '.' or '..'" if name.strip() in (".", "..") else
           f"is longer than {NAME_MAX} characters" if len(name) > NAME_MAX else
           "is longer than 255 bytes in UTF-8 (a folder name's limit)"
           if len(name.encode("utf-8", "surrogatepass")) > 255 else None)
    if bad:
        raise SpecError("name", name, f"{bad}; it names the default output folder "
                        f"reports/<name>/", "give a short name of letters, digits, '_' or '-', "
                        "e.g. name = \"press_fit_a\"",
                        show_value=True)


def _string(tbl: Mapping, key: str, path: str) -> str | None:
    if key not in tbl:
        return None
    v = tbl[key]
    if not isinstance(v, str):
        raise SpecError(_join(path, key), v, f"must be a string, not {_type_word(v)}",
                        f'write it in quotes, e.g. {key} = "..."', show_value=True)
    return v


def _choice(tbl: Mapping, key: str, path: str, valid: tuple[str, ...], what: str) -> str | None:
    v = _string(tbl, key, path)
    if v is None or v in valid:
        return v
    close = difflib.get_close_matches(v, list(valid), n=1, cutoff=0.6)
    hint = f"did you mean '{close[0]}'? " if close else ""
    listing = ", ".join(f'"{x}"' for x in valid)
    raise SpecError(_join(path, key), v, f"unknown {what}; {hint}valid: {listing}",
                    f"use one of {listing}", show_value=True)


def _canonical_sha256(raw: Any) -> str:
    text = json.dumps(_jsonable(raw), sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else str(obj)
    if isinstance(obj, Interval):
        return {"min": obj.lo, "max": obj.hi}
    return str(obj)  # datetimes etc.


# ---------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------

def parse_spec(raw: dict, *, name: str | None = None, source: str | None = None,
               sha256: str | None = None) -> Spec:
    """Validate a parsed TOML document (a dict) and build a :class:`Spec`.

    ``name`` is the default display name used when ``raw`` has no ``name``
    (falls back to the stem of ``source``, then ``"spec"``).  ``sha256``
    defaults to the hash of a canonical JSON dump of ``raw``.  Raises
    :class:`SpecError` for every problem.
    """
    token = _NOTES.set([])
    try:
        spec = _parse_spec(raw, name=name, source=source, sha256=sha256)
        return dataclasses.replace(spec, notes=tuple(dict.fromkeys(_NOTES.get())))
    except SpecError as exc:
        if source is not None and exc.source is None:
            exc.source = str(source)
        raise
    finally:
        _NOTES.reset(token)


def _parse_spec(raw: dict, *, name, source, sha256) -> Spec:
    if not isinstance(raw, dict):
        raise SpecError("spec", raw, f"must be a table of top-level keys, not {_type_word(raw)}",
                        "pass the dict returned by tomllib", show_value=True)
    _check_unknown(raw, "", _TOP_KEYS, "top-level key or table")

    disp = _string(raw, "name", "")
    if disp is not None:
        _check_name(disp)
    else:
        disp = name if name is not None else (Path(str(source)).stem if source else "spec")
        try:  # a file stem names the folder too (a review: "...toml" gave "..", outside --out)
            _check_name(disp)
        except SpecError as exc:
            raise SpecError("name", disp, f"(from the file name) {exc.rule}",
                            "rename the file, or give name = \"press_fit_a\" in it",
                            show_value=True) from None
    description = _string(raw, "description", "") or ""

    tables: dict[str, dict | None] = {}
    for t in _TOP_KEYS[2:]:
        if t == "study":
            continue
        tbl = _table(raw, t, "", required=t in _REQUIRED_TABLES,
                     first_required=next(iter(_SCHEMA.get(t, {"": None})), ""))
        if tbl is not None:
            _check_unknown(tbl, t, _TABLE_KEYS[t])
        tables[t] = tbl

    S = _SCHEMA
    peg, hole, contact = tables["peg"], tables["hole"], tables["contact"]
    errors, support, machine = tables["errors"], tables["support"], tables["machine"]

    peg_d = _interval(peg, "diameter", "peg", S["peg"]["diameter"])
    hole_d = _interval(hole, "diameter", "hole", S["hole"]["diameter"])
    chamfer_width = _scalar(hole, "chamfer_width", "hole", S["hole"]["chamfer_width"])
    chamfer_angle = _scalar(hole, "chamfer_angle", "hole", S["hole"]["chamfer_angle"])
    depth = _scalar(hole, "depth", "hole", S["hole"]["depth"])
    if not peg_d.hi < hole_d.lo:
        # either key may be the one mistyped: the rule quotes the other as written
        hole_txt = format_value(hole.get("diameter"))
        if peg_d.fixed and hole_d.fixed:
            rule = (f"peg must be narrower than the hole, hole.diameter = {hole_txt} (peg "
                    f"{peg_d.hi:.6g} mm >= hole {hole_d.lo:.6g} mm)")
        else:
            rule = (f"peg must be narrower than the hole, hole.diameter = {hole_txt}, over the "
                    f"whole tolerance bands (peg max {peg_d.hi:.6g} mm >= hole min "
                    f"{hole_d.lo:.6g} mm)")
        raise SpecError("peg.diameter", peg.get("diameter"), rule,
                        "make peg.diameter (max) smaller than hole.diameter (min); check both "
                        "values and their units", show_value=True)

    friction = _interval(contact, "friction", "contact", S["contact"]["friction"])

    lateral = _interval(errors, "lateral", "errors", S["errors"]["lateral"])
    angular = _interval(errors, "angular", "errors", S["errors"]["angular"])
    cases = _parse_cases(errors)
    distribution = _parse_distribution(errors)

    kx = _interval(support, "lateral_stiffness", "support", S["support"]["lateral_stiffness"])
    kth = _interval(support, "angular_stiffness", "support", S["support"]["angular_stiffness"])
    lg = _interval(support, "compliance_center", "support", S["support"]["compliance_center"])

    fmax = _scalar(machine, "max_insertion_force", "machine", S["machine"]["max_insertion_force"])
    fdir = _scalar(machine, "force_direction_error", "machine", S["machine"]["force_direction_error"])

    objective = OBJECTIVES[0]
    if tables["objective"] is not None:
        objective = _choice(tables["objective"], "minimize", "objective", OBJECTIVES,
                            "objective") or OBJECTIVES[0]

    max_contact = None
    if tables["limits"] is not None:
        max_contact = _scalar(tables["limits"], "max_contact_force", "limits",
                              S["limits"]["max_contact_force"])

    payload = _parse_payload(tables["payload"]) if tables["payload"] is not None else None

    study = None
    if "study" in raw:
        st = raw["study"]
        if not isinstance(st, dict):
            raise SpecError("study", st, f"must be a table [study], not {_type_word(st)}",
                            "write it as a [study] section", show_value=True)
        study = copy.deepcopy(st)

    raw_copy = copy.deepcopy(raw)
    return Spec(
        name=disp,
        description=description,
        peg_diameter=peg_d,
        hole_diameter=hole_d,
        chamfer_width=chamfer_width,
        chamfer_angle=chamfer_angle,
        depth=depth,
        friction=friction,
        lateral_error=lateral,
        angular_error=angular,
        cases=cases,
        distribution=distribution,
        lateral_stiffness=kx,
        angular_stiffness=kth,
        compliance_center=lg,
        max_insertion_force=fmax,
        force_direction_error=fdir,
        objective=objective,
        max_contact_force=max_contact,
        payload=payload,
        study=study,
        raw=raw_copy,
        source=None if source is None else str(source),
        sha256=sha256 if sha256 is not None else _canonical_sha256(raw),
    )


def _parse_cases(errors: Mapping) -> tuple[tuple[float, float], ...]:
    if "case" not in errors:
        return ()
    arr = errors["case"]
    if isinstance(arr, dict):
        raise SpecError("errors.case", arr,
                        "must be an array of tables ([[errors.case]]), not a single table",
                        "write each case as [[errors.case]] with lateral and angular", show_value=True)
    if not isinstance(arr, list):
        raise SpecError("errors.case", arr, f"must be an array of tables, not {_type_word(arr)}",
                        "write each case as [[errors.case]] with lateral and angular", show_value=True)
    out = []
    for i, case in enumerate(arr):
        path = f"errors.case[{i}]"
        if not isinstance(case, dict):
            raise SpecError(path, case, f"must be a table with lateral and angular, not {_type_word(case)}",
                            'write e.g. {lateral = "1.35 mm", angular = "0 deg"}', show_value=True)
        _check_unknown(case, path, tuple(_CASE_KEYS))
        vals = []
        for k, spec in _CASE_KEYS.items():
            p = f"{path}.{k}"
            if k not in case:
                raise SpecError(p, None, "missing required key",
                                f"add {k} = {spec.example} to this [[errors.case]]")
            if isinstance(case[k], dict):
                raise SpecError(p, case[k], "must be a single signed value, not a table",
                                f"give one value, e.g. {spec.example}", show_value=True)
            vals.append(_checked(case[k], spec, p, spec.rng))
        out.append((vals[0], vals[1]))
    return tuple(out)


def _parse_distribution(errors: Mapping) -> dict | None:
    if "distribution" not in errors:
        return None
    d = _table(errors, "distribution", "errors", required=False)
    path = "errors.distribution"
    _check_unknown(d, path, _TABLE_KEYS["distribution"])
    if "kind" not in d:
        raise SpecError(f"{path}.kind", None, "missing required key",
                        f'add kind = "normal" or kind = "uniform" under [{path}]')
    kind = _choice(d, "kind", path, DISTRIBUTION_KINDS, "distribution kind")
    out: dict[str, Any] = {"kind": kind}
    for k, spec in _SCHEMA["distribution"].items():
        out[k] = _scalar(d, k, path, spec)
    for k in ("lateral_sigma", "angular_sigma"):
        if kind == "normal" and out[k] is None:
            spec = _SCHEMA["distribution"][k]
            raise SpecError(f"{path}.{k}", None, 'missing required key (needed for kind = "normal")',
                            f"add {k} = {spec.example} under [{path}]")
        if kind == "uniform" and out[k] is not None:
            raise SpecError(f"{path}.{k}", d[k],
                            'only used with kind = "normal" (a uniform distribution samples '
                            "the [errors] box)", "remove it or use kind = \"normal\"", show_value=True)
    return out


def _parse_payload(p: Mapping) -> Payload:
    S = _SCHEMA["payload"]
    mass = _scalar(p, "mass", "payload", S["mass"])
    com = _scalar(p, "com_distance", "payload", S["com_distance"])
    has_o, has_a = "orientation" in p, "lateral_acceleration" in p
    if has_o == has_a:
        which = "both are given" if has_o else "neither is given"
        fix = ('keep only one of them' if has_o else
               'add orientation = "90 deg" (gravity) or lateral_acceleration = "2 m/s^2"')
        raise SpecError("payload", p if has_o else None,
                        f"give exactly one of orientation and lateral_acceleration ({which})",
                        fix, show_value=has_o)
    orient = _scalar(p, "orientation", "payload", S["orientation"])
    acc = _scalar(p, "lateral_acceleration", "payload", S["lateral_acceleration"])
    return Payload(mass=mass, com_distance=com, orientation=orient, lateral_acceleration=acc)


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------

def _parse_bytes(data: bytes, *, source: str, name: str) -> Spec:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(source, None, f"not valid UTF-8 ({exc})", "save the file as UTF-8 text") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(source, None, f"TOML syntax error: {exc}",
                        "correct the TOML syntax at the given line") from None
    return parse_spec(raw, name=name, source=source, sha256=hashlib.sha256(data).hexdigest())


def load_spec(path: str | Path) -> Spec:
    """Read, parse and validate a TOML spec file (``sha256`` of the file bytes)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise SpecError(str(path), None, "file not found",
                        "check the path (relative paths are relative to the working directory)") from None
    except IsADirectoryError:
        raise SpecError(str(path), None, "is a directory, not a spec file", "give the path of a .toml file") from None
    except OSError as exc:
        raise SpecError(str(path), None, f"cannot read file ({exc.strerror or exc})",
                        "check the path and its permissions") from None
    return _parse_bytes(data, source=str(path), name=p.stem)


_BUILTIN = {"evaluate": "whitney1982.toml", "design": "design_builtin.toml"}


def builtin_spec(which: str = "evaluate") -> Spec:
    """A spec shipped with the package.

    ``"evaluate"``: ``rcc_opt/data/whitney1982.toml`` (Whitney's experiment);
    ``"design"``: ``rcc_opt/data/design_builtin.toml`` (support parameters as ranges).
    """
    if which not in _BUILTIN:
        raise SpecError("builtin_spec", which, f"unknown built-in spec; valid: {', '.join(map(repr, _BUILTIN))}",
                        'use "evaluate" or "design"', show_value=True)
    from importlib.resources import files

    res = files("rcc_opt").joinpath("data", _BUILTIN[which])
    try:
        data = res.read_bytes()
    except FileNotFoundError:
        raise SpecError(str(res), None, "file not found (built-in spec missing from the package)",
                        "reinstall rcc_opt") from None
    return _parse_bytes(data, source=str(res), name=Path(_BUILTIN[which]).stem)


# ---------------------------------------------------------------------------
# Edits
# ---------------------------------------------------------------------------

_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _split_key(dotted: str) -> list[str | int]:
    if not isinstance(dotted, str) or not dotted:
        raise SpecError(str(dotted), dotted, "not a dotted key", 'write e.g. "support.compliance_center.max"')
    parts: list[str | int] = []
    pos = 0
    for m in _TOKEN.finditer(dotted):
        gap = dotted[pos:m.start()]
        if gap not in ("", ".") or (gap == "" and pos and m.group(1) is not None):
            raise SpecError(dotted, None, "malformed dotted key",
                            'write e.g. "hole.depth" or "errors.case[0].lateral"')
        parts.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if pos != len(dotted) or not parts or not isinstance(parts[0], str):
        raise SpecError(dotted, None, "malformed dotted key",
                        'write e.g. "hole.depth" or "errors.case[0].lateral"')
    return parts


def with_value(spec: Spec, dotted_key: str, value: Any) -> Spec:
    """A new, re-validated :class:`Spec` with one key of ``spec.raw`` replaced.

    ``dotted_key`` addresses the raw TOML, e.g. ``"errors.lateral"``,
    ``"payload.mass"``, ``"errors.case[0].angular"`` or
    ``"support.compliance_center.max"``.  Missing tables are created.
    Addressing ``.min``/``.max`` of a fixed value first turns it into a
    ``{min, max}`` table equal to its current interval (in base units; for
    ``errors.*`` a half-width h becomes ``{min = -h, max = h}``).  ``value``
    ``None`` deletes the key.  The result's ``sha256`` is that of the new raw
    dict; ``name`` and ``source`` are kept.
    """
    parts = _split_key(dotted_key)
    raw = copy.deepcopy(spec.raw)
    node: Any = raw
    walked: list[str] = []
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        here = ".".join(map(str, walked + [str(part)])) if isinstance(part, str) else None
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise SpecError(dotted_key, value, f"index [{part}] does not exist",
                                "address an existing entry", show_value=True)
            node = node[part]
            walked[-1] = f"{walked[-1]}[{part}]"
            continue
        if not isinstance(node, dict):
            raise SpecError(dotted_key, value, "path goes through a value that is not a table",
                            "check the dotted key", show_value=True)
        child = node.get(part)
        if child is None:
            child = [] if isinstance(nxt, int) else {}
            node[part] = child
        elif nxt in ("min", "max") and not isinstance(child, (dict, list)):
            # fixed value -> {min, max} table equal to the current interval
            fname = _FIELD_OF_KEY.get(here)
            if fname is None:
                raise SpecError(here, child, "is a single value and cannot take a range",
                                f"set {here} itself", show_value=True)
            iv: Interval = getattr(spec, fname)
            child = {"min": iv.lo, "max": iv.hi}
            node[part] = child
        node = child
        walked.append(str(part))
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise SpecError(dotted_key, value, f"index [{last}] does not exist",
                            "address an existing entry", show_value=True)
        if value is None:
            del node[last]
        else:
            node[last] = value
    else:
        if not isinstance(node, dict):
            raise SpecError(dotted_key, value, "path goes through a value that is not a table",
                            "check the dotted key", show_value=True)
        if value is None:
            node.pop(last, None)
        else:
            node[last] = copy.deepcopy(value)
    return parse_spec(raw, name=spec.name if "name" not in raw else None, source=spec.source)


# ---------------------------------------------------------------------------
# Report restatement
# ---------------------------------------------------------------------------

def _iv(iv: Interval, unit: str) -> dict:
    return {"min": iv.lo, "max": iv.hi, "unit": unit}


def _sc(x: float | None, unit: str) -> dict | None:
    return None if x is None else {"value": x, "unit": unit}


def spec_to_dict(spec: Spec) -> dict:
    """JSON-able restatement of ``spec`` in base units, each quantity with its unit name."""
    dist = None
    if spec.distribution is not None:
        units = {"lateral_sigma": "mm", "angular_sigma": "rad", "friction_sigma": "1",
                 "clearance_sigma": "mm"}
        dist = {"kind": spec.distribution["kind"]}
        for k, u in units.items():
            dist[k] = _sc(spec.distribution.get(k), u)
    payload = None
    if spec.payload is not None:
        p = spec.payload
        payload = {
            "mass": _sc(p.mass, "kg"),
            "com_distance": _sc(p.com_distance, "mm"),
            "orientation": _sc(p.orientation, "rad"),
            "lateral_acceleration": _sc(p.lateral_acceleration, "mm/s^2"),
        }
    return {
        "name": spec.name,
        "description": spec.description,
        "source": spec.source,
        "sha256": spec.sha256,
        "peg_diameter": _iv(spec.peg_diameter, "mm"),
        "hole_diameter": _iv(spec.hole_diameter, "mm"),
        "chamfer_width": _sc(spec.chamfer_width, "mm"),
        "chamfer_angle": _sc(spec.chamfer_angle, "rad"),
        "depth": _sc(spec.depth, "mm"),
        "friction": _iv(spec.friction, "1"),
        "lateral_error": _iv(spec.lateral_error, "mm"),
        "angular_error": _iv(spec.angular_error, "rad"),
        "cases": {"units": ["mm", "rad"], "values": [list(c) for c in spec.cases]},
        "distribution": dist,
        "lateral_stiffness": _iv(spec.lateral_stiffness, "N/mm"),
        "angular_stiffness": _iv(spec.angular_stiffness, "N*mm/rad"),
        "compliance_center": _iv(spec.compliance_center, "mm"),
        "max_insertion_force": _sc(spec.max_insertion_force, "N"),
        "force_direction_error": _sc(spec.force_direction_error, "rad"),
        "objective": spec.objective,
        "max_contact_force": _sc(spec.max_contact_force, "N"),
        "payload": payload,
        "study": _jsonable(spec.study) if spec.study is not None else None,
        "derived": {
            "r_nominal": _sc(spec.r_nominal, "mm"),
            "R_nominal": _sc(spec.R_nominal, "mm"),
            "clearance_ratio": _iv(spec.clearance_ratio, "1"),
            "design_variables": list(spec.design_variables),
        },
    }
