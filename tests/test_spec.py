"""Tests for rcc_opt.spec / rcc_opt.units: parsing, units, error messages, edits."""

from __future__ import annotations

import copy
import datetime as _dt
import json
import math
import re
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rcc_opt.spec import (
    DESIGN_VARIABLES,
    OBJECTIVES,
    Interval,
    Payload,
    Spec,
    SpecError,
    builtin_spec,
    load_spec,
    parse_spec,
    spec_to_dict,
    with_value,
)
from rcc_opt.units import registry, to_base
from specs import DRAPER_4B_SUPPORT, WHITNEY_PARTS

DEG = math.pi / 180.0
IN = 25.4

WHITNEY_TOML = 'name = "Whitney 1982 experiment"\n' + WHITNEY_PARTS + """\
[errors]
lateral = "1.35 mm"
angular = "0 deg"
[[errors.case]]
lateral = "1.35 mm"
angular = "0 deg"
""" + DRAPER_4B_SUPPORT

MINIMAL = {
    "peg": {"diameter": "0.4989 in"},
    "hole": {"diameter": "0.5002 in", "chamfer_width": "2 mm", "chamfer_angle": "45 deg",
             "depth": "42 mm"},
    "contact": {"friction": 0.1},
    "errors": {"lateral": "1.35 mm", "angular": "0 deg"},
    "support": {"lateral_stiffness": "7 N/mm", "angular_stiffness": "53000 N*mm/rad",
                "compliance_center": "45 mm"},
    "machine": {"max_insertion_force": "100 N"},
}

FULL = {
    "name": "full",
    "description": "every optional table",
    "peg": {"diameter": {"min": "12.66 mm", "max": "12.672 mm"}},
    "hole": {"diameter": {"min": "0.5 in", "max": "0.5002 in"}, "chamfer_width": "2 mm",
             "chamfer_angle": "45 deg", "depth": "42 mm"},
    "contact": {"friction": {"min": 0.05, "max": 0.2}},
    "errors": {
        "lateral": "1.35 mm",
        "angular": {"min": "-0.5 deg", "max": "1 deg"},
        "case": [{"lateral": "1.35 mm", "angular": "0 deg"},
                 {"lateral": "-0.5 mm", "angular": "0.2 deg"}],
        "distribution": {"kind": "normal", "lateral_sigma": "0.3 mm", "angular_sigma": "0.1 deg",
                         "friction_sigma": 0.02, "clearance_sigma": "5 um"},
    },
    "support": {"lateral_stiffness": {"min": "1 N/mm", "max": "100 N/mm"},
                "angular_stiffness": "53 N*m/rad",
                "compliance_center": {"min": "0 mm", "max": "80 mm"}},
    "machine": {"max_insertion_force": "100 N", "force_direction_error": "2 deg"},
    "objective": {"minimize": "peak_insertion_force"},
    "limits": {"max_contact_force": "50 N"},
    "payload": {"mass": "500 g", "com_distance": "30 mm", "orientation": "90 deg"},
    "study": {"sweep": {"key": "errors.lateral", "values": [0.5, 1.0]}, "when": _dt.date(2026, 1, 1)},
}


def edit(raw: dict, dotted: str, value=..., *, delete: bool = False) -> dict:
    """Deep copy of ``raw`` with ``dotted`` (plain keys and [i]) set or deleted."""
    out = copy.deepcopy(raw)
    parts = []
    for p in dotted.split("."):
        if "[" in p:
            name, idx = p[:-1].split("[")
            parts += [name, int(idx)]
        else:
            parts.append(p)
    node = out
    for p in parts[:-1]:
        if isinstance(p, str) and p not in node:
            node[p] = {}
        node = node[p]
    if delete:
        del node[parts[-1]]
    else:
        node[parts[-1]] = value
    return out


@pytest.fixture()
def whitney_file(tmp_path):
    p = tmp_path / "whitney.toml"
    p.write_text(WHITNEY_TOML)
    return p


# ---------------------------------------------------------------------------
# Parsing a valid spec
# ---------------------------------------------------------------------------

def test_load_whitney(whitney_file):
    s = load_spec(whitney_file)
    assert isinstance(s, Spec)
    assert s.name == "Whitney 1982 experiment"
    assert s.description == ""
    assert s.hole_diameter == Interval(0.5002 * IN, 0.5002 * IN)
    assert s.hole_diameter.lo == pytest.approx(12.70508)
    assert s.peg_diameter.lo == pytest.approx(0.4989 * IN)
    assert s.chamfer_width == 2.0
    assert s.chamfer_angle == pytest.approx(math.pi / 4)
    assert s.depth == 42.0
    assert s.friction == Interval(0.1, 0.1)
    assert s.lateral_error == Interval(-1.35, 1.35)
    assert s.angular_error == Interval(0.0, 0.0)
    assert s.cases == ((1.35, 0.0),)
    assert s.distribution is None
    assert s.lateral_stiffness.fixed and s.lateral_stiffness.lo == 7.0
    assert s.angular_stiffness.lo == pytest.approx(53000.0)
    assert s.compliance_center == Interval(45.0, 45.0)
    assert s.max_insertion_force == 100.0
    assert s.force_direction_error is None
    assert s.objective == "peak_contact_force"
    assert s.max_contact_force is None and s.payload is None and s.study is None
    assert s.design_variables == ()
    assert s.source == str(whitney_file)
    import hashlib
    assert s.sha256 == hashlib.sha256(whitney_file.read_bytes()).hexdigest()
    assert s.raw["hole"]["diameter"] == "0.5002 in"
    # Whitney eq. 4: c = (R - r) / R
    c = (0.5002 - 0.4989) / 0.5002
    assert s.clearance_ratio.lo == pytest.approx(c) and s.clearance_ratio.fixed
    assert s.r_nominal == pytest.approx(0.4989 * IN / 2)
    assert s.R_nominal == pytest.approx(0.5002 * IN / 2)


def test_name_defaults_to_file_stem(tmp_path):
    p = tmp_path / "my_part.toml"
    p.write_text(WHITNEY_TOML.replace('name = "Whitney 1982 experiment"\n', ""))
    assert load_spec(p).name == "my_part"
    assert parse_spec(MINIMAL).name == "spec"
    assert parse_spec(MINIMAL, name="given").name == "given"
    assert parse_spec(MINIMAL, source="/x/abc.toml").name == "abc"


def test_full_spec():
    s = parse_spec(FULL, source="full.toml")
    assert s.peg_diameter == Interval(12.66, 12.672)
    assert tuple(s.hole_diameter) == pytest.approx((12.7, 12.70508))
    assert s.friction == Interval(0.05, 0.2)
    assert s.angular_error.lo == pytest.approx(-0.5 * DEG)
    assert s.angular_error.hi == pytest.approx(1 * DEG)
    assert s.cases[1] == (pytest.approx(-0.5), pytest.approx(0.2 * DEG))
    assert s.distribution == {"kind": "normal", "lateral_sigma": pytest.approx(0.3),
                              "angular_sigma": pytest.approx(0.1 * DEG), "friction_sigma": 0.02,
                              "clearance_sigma": pytest.approx(0.005)}
    assert tuple(s.angular_stiffness) == pytest.approx((53000, 53000))
    assert s.design_variables == ("lateral_stiffness", "compliance_center")
    assert s.lateral_stiffness.geomid == pytest.approx(10.0)
    assert s.force_direction_error == pytest.approx(2 * DEG)
    assert s.objective == "peak_insertion_force"
    assert s.max_contact_force == 50.0
    assert s.payload == Payload(mass=0.5, com_distance=30.0, orientation=pytest.approx(math.pi / 2),
                                lateral_acceleration=None)
    assert s.study["sweep"]["values"] == [0.5, 1.0]
    c = s.clearance_ratio
    assert c.lo == pytest.approx((12.7 - 12.672) / 12.7)
    assert c.hi == pytest.approx((12.70508 - 12.66) / 12.70508)
    # raw and study are copies
    s.raw["hole"]["depth"] = "1 mm"
    assert FULL["hole"]["depth"] == "42 mm"
    d = spec_to_dict(s)
    text = json.dumps(d)  # JSON-able
    assert d["lateral_stiffness"] == {"min": 1.0, "max": 100.0, "unit": "N/mm"}
    assert d["payload"]["mass"] == {"value": 0.5, "unit": "kg"}
    assert d["derived"]["design_variables"] == ["lateral_stiffness", "compliance_center"]
    assert "2026-01-01" in text


def test_payload_lateral_acceleration_and_uniform():
    raw = edit(FULL, "payload", {"mass": 1, "com_distance": 0, "lateral_acceleration": "2 m/s^2"})
    raw = edit(raw, "errors.distribution", {"kind": "uniform", "friction_sigma": 0.01})
    s = parse_spec(raw)
    assert s.payload.lateral_acceleration == pytest.approx(2000.0)
    assert s.payload.orientation is None
    assert s.distribution["kind"] == "uniform"
    assert s.distribution["lateral_sigma"] is None


def test_sha256_of_dict_is_canonical():
    a = parse_spec(MINIMAL)
    reordered = dict(reversed(list(copy.deepcopy(MINIMAL).items())))
    assert parse_spec(reordered).sha256 == a.sha256
    assert parse_spec(edit(MINIMAL, "hole.depth", "43 mm")).sha256 != a.sha256
    assert parse_spec(MINIMAL, sha256="abc").sha256 == "abc"


def test_min_equal_max_is_fixed():
    s = parse_spec(edit(MINIMAL, "support.compliance_center", {"min": "45 mm", "max": "45 mm"}))
    assert s.compliance_center.fixed
    assert s.design_variables == ()


def test_spec_is_frozen_and_hashable():
    s = parse_spec(MINIMAL)
    with pytest.raises(AttributeError):
        s.depth = 3.0
    hash(s)


# ---------------------------------------------------------------------------
# Units
# ---------------------------------------------------------------------------

@pytest.mark.parametrize(
    "key, value, field, expected",
    [
        ("hole.diameter", "0.5002 in", "hole_diameter", 12.70508),
        ("hole.depth", "25 um", "depth", 0.025),
        ("hole.depth", 42, "depth", 42.0),
        ("hole.depth", 4.5, "depth", 4.5),
        ("hole.depth", "0.042 m", "depth", 42.0),
        ("hole.chamfer_angle", "0.5 deg", "chamfer_angle", 0.00872665),
        ("hole.chamfer_angle", 0.5, "chamfer_angle", 0.5),
        ("hole.chamfer_angle", "0.5 rad", "chamfer_angle", 0.5),
        ("hole.chamfer_angle", "30 arcmin", "chamfer_angle", 0.5 * DEG),
        ("contact.friction", "0.1", "friction", 0.1),
        ("contact.friction", "10 percent", "friction", 0.1),
        ("support.lateral_stiffness", "7 N/m", "lateral_stiffness", 0.007),
        ("support.lateral_stiffness", 7, "lateral_stiffness", 7.0),
        ("support.angular_stiffness", "53 N*m/rad", "angular_stiffness", 53000.0),
        ("support.angular_stiffness", "53000 N*mm/rad", "angular_stiffness", 53000.0),
        ("support.angular_stiffness", "53000 N*mm", "angular_stiffness", 53000.0),
        ("support.angular_stiffness", "1 N*mm/deg", "angular_stiffness", 180 / math.pi),
        ("support.angular_stiffness", 53000, "angular_stiffness", 53000.0),
        ("machine.max_insertion_force", "3 lbf", "max_insertion_force", 13.3446648),
        ("machine.max_insertion_force", "0.1 kN", "max_insertion_force", 100.0),
        # an exponent with a leading zero, as Python's repr writes small floats: once refused
        # as a leading-zero integer (a fuzz spec's angular error)
        ("hole.chamfer_angle", "9.842212737896375e-05 deg", "chamfer_angle",
         9.842212737896375e-05 * DEG),
        ("hole.depth", "1e-05 m", "depth", 0.01),
        ("hole.depth", "2.5E+01 mm", "depth", 25.0),
    ],
)
def test_conversions(key, value, field, expected):
    s = parse_spec(edit(MINIMAL, key, value))
    got = getattr(s, field)
    if isinstance(got, Interval):
        assert got.fixed
        got = got.lo
    assert got == pytest.approx(expected, rel=1e-6)


def test_payload_units():
    raw = edit(MINIMAL, "payload", {"mass": "500 g", "com_distance": "3 cm",
                                    "lateral_acceleration": "2 m/s^2"})
    p = parse_spec(raw).payload
    assert p.mass == pytest.approx(0.5)
    assert p.com_distance == pytest.approx(30.0)
    assert p.lateral_acceleration == pytest.approx(2000.0)


def test_to_base_direct():
    assert to_base("0.5002 in", "length", "k") == pytest.approx(12.70508)
    assert to_base("0.5 deg", "angle", "k") == pytest.approx(0.00872665, rel=1e-6)
    assert to_base(3, "force", "k") == 3.0
    assert to_base("500 g", "mass", "k") == pytest.approx(0.5)
    assert to_base("9.81 m/s**2", "acceleration", "k") == pytest.approx(9810.0)
    with pytest.raises(SpecError, match=r"^a\.b = \"3 mm\": wrong dimension: expected an angle"):
        to_base("3 mm", "angle", "a.b")
    with pytest.raises(SpecError, match=r"^a\.b = true: must be a number or a quantity string"):
        to_base(True, "length", "a.b")
    with pytest.raises(SpecError, match=r"^a\.b = nan: must be a finite number"):
        to_base(float("nan"), "length", "a.b")
    with pytest.raises(SpecError, match=r"^a\.b = \"inf mm\": must be a finite number"):
        to_base("inf mm", "length", "a.b")
    with pytest.raises(SpecError, match=r"cannot parse quantity"):
        to_base("9**9**9**9 mm", "length", "a.b")
    assert registry() is registry()


def test_converted_strings_are_kept_per_kind_and_failures_are_not(monkeypatch):
    """A study converts the same strings at every point: a converted string is kept by (text,
    kind) and not parsed again; the same text of another kind is judged afresh, and a failure
    raises again with the key of each call."""
    import rcc_opt.units as U

    U._CONVERTED.clear()
    assert to_base(" 7 N/mm ", "lateral_stiffness", "a") == 7.0
    monkeypatch.setattr(U, "registry", lambda: pytest.fail("parsed again"))
    assert to_base("7 N/mm", "lateral_stiffness", "b") == 7.0
    monkeypatch.undo()
    for key in ("x.y", "z.w"):
        with pytest.raises(SpecError, match=rf"^{re.escape(key)} = \"7 N/mm\": wrong dimension"):
            to_base("7 N/mm", "length", key)
    assert ("7 N/mm", "length") not in U._CONVERTED
    monkeypatch.setattr(U, "_CONVERTED_SIZE", 2)
    to_base("1 mm", "length", "k")
    to_base("2 mm", "length", "k")
    assert len(U._CONVERTED) <= 2 and to_base("3 mm", "length", "k") == 3.0


UNIT_SAMPLES = ["12.672 mm", "0.5002 in", "30 arcmin", "3 lbf", "7000 N/m", "53 N*m/rad",
                "925 N*mm/deg", "500 g", "9.81 m/s**2", "10 percent"]


def _unit_values(ureg):
    return [ureg.Quantity(t).to_base_units().magnitude for t in UNIT_SAMPLES]


def test_the_unit_cache_gives_the_parsed_registry_and_survives_a_corrupt_cache(tmp_path, monkeypatch):
    import pint

    from rcc_opt import units

    monkeypatch.setenv("RCC_OPT_UNIT_CACHE", str(tmp_path))
    parsed = _unit_values(pint.UnitRegistry())
    first = units._new_registry()  # builds the cache
    assert list(tmp_path.iterdir()), "no cache file written"
    assert _unit_values(first) == parsed
    assert _unit_values(units._new_registry()) == parsed  # read from the cache
    for f in tmp_path.rglob("*"):
        if f.is_file():
            f.write_bytes(b"not a pickle")  # e.g. a file another process is still writing
    assert _unit_values(units._new_registry()) == parsed  # falls back to parsing
    monkeypatch.setenv("RCC_OPT_UNIT_CACHE", "0")
    assert _unit_values(units._new_registry()) == parsed
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("RCC_OPT_UNIT_CACHE", "")  # empty: pint's own folder, not "."
    ureg = units._new_registry()
    assert ureg.cache_folder is not None and ureg.cache_folder.resolve() != cwd.resolve()
    assert not list(cwd.iterdir())


def test_pint_is_imported_lazily():
    code = ("import sys, rcc_opt.spec, rcc_opt.units; "
            "assert 'pint' not in sys.modules, 'pint imported eagerly'; "
            "rcc_opt.units.to_base(3, 'length', 'k'); assert 'pint' not in sys.modules; "
            "rcc_opt.units.to_base('3 mm', 'length', 'k'); assert 'pint' not in sys.modules; "
            "rcc_opt.units.to_base('3 ft', 'length', 'k'); assert 'pint' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_fast_units_give_pints_values_bitwise():
    """Every (kind, unit) converted without pint (units._FAST_UNITS) equals pint's conversion
    exactly, over the values of problems/ and a sweep; number forms pint reads the same way."""
    import random

    from rcc_opt import units

    ureg = units.registry()
    rng = random.Random(7)
    values = ["0.4985", "0.5002", "45", "1.35", "0", "-2.5", "1e-3", "2.5E+2", ".5", "5.",
              "500000", "1.1016108330885384"] + [repr(rng.uniform(0, 1e3)) for _ in range(60)]
    for kind, table in units._FAST_UNITS.items():
        base = units.KINDS[kind][0]
        for unit in table:
            for v in values:
                for text in (f"{v} {unit}", f"{v}{unit}"):
                    want = float(ureg.Quantity(text).to(base).magnitude)
                    assert units._fast_to_base(text, kind) == want, (text, kind)
    assert units._FAST_UNITS["angle"]["deg"] == math.pi / 180


@pytest.mark.parametrize("text, kind", [
    ("3 ft", "length"), ("3 mm", "angle"), ("5 deg", "dimensionless"), ("3 N mm/rad", "angular_stiffness"),
    ("1e400 mm", "length"), ("3 mm mm", "length"), ("+3 mm", "length"), ("3 MM", "length"),
    ("\u0663 mm", "length"), ("3\tmm", "length"), ("3\nmm", "length")])
def test_other_strings_are_left_to_pint(text, kind):
    from rcc_opt import units

    assert units._fast_to_base(text, kind) is None


def _to_base_outcome(text, kind):
    from rcc_opt import units

    units._CONVERTED.clear()
    try:
        out = units.to_base(text, kind, "k")
        return ("value", out, math.copysign(1.0, out))
    except units.SpecError as exc:
        return ("error", str(exc))


def test_to_base_is_the_same_with_and_without_the_fast_path(monkeypatch):
    """Every unit of _FAST_UNITS, under every kind, in several number forms: the same value
    (sign of zero included) or the same error with the fast path as through pint alone; so a
    table entry that breaks the dimension or angle rules fails here."""
    from rcc_opt import units

    units_any = sorted({u for t in units._FAST_UNITS.values() for u in t} | {"percent", "mm*rad"})
    numbers = ["2.5", "-0", "-0.0", "0", "007", "0007.5", "1e05", "3", "1e400"]
    texts = [f"{n} {u}" for n in numbers for u in units_any]
    with_fast = {(t, k): _to_base_outcome(t, k) for t in texts for k in units.KINDS}
    monkeypatch.setattr(units, "_fast_to_base", lambda text, kind: None)
    for (t, k), got in with_fast.items():
        assert got == _to_base_outcome(t, k), (t, k)
    units._CONVERTED.clear()


@pytest.mark.parametrize("text,kind", [("mm", "length"), ("kN", "force"), (" N/mm ", "lateral_stiffness"),
                                       ("deg", "angle"), ("mm**1", "length"),
                                       ("N*mm/mm^2", "lateral_stiffness")])
def test_a_unit_without_a_number_is_refused(text, kind):
    """pint reads a unit alone as 1 of it ("mm" -> 1 mm, "kN" -> 1000 N): refused, naming it."""
    from rcc_opt import units

    with pytest.raises(units.SpecError, match=r"has no number \(a unit alone would be read as 1 "
                                              r"of it\); fix: give "):
        units.to_base(text, kind, "hole.depth")
    assert units.to_base("1 mm", "length", "k") == 1.0
    assert units.to_base("(1/2) in", "length", "k") == 12.7 and units.to_base("-3 deg", "angle", "k")


def test_an_integer_with_leading_zeros_is_refused():
    from rcc_opt import units

    with pytest.raises(units.SpecError, match="leading zeros .'007'. is read by pint as 0; fix: "
                                              "write 7"):
        units.to_base("007 mm", "length", "hole.depth")
    assert units.to_base("0007.5 mm", "length", "k") == 7.5  # a decimal: pint reads 7.5
    assert units.to_base("00 mm", "length", "k") == 0.0
    assert units.to_base("1e05 mm", "length", "k") == 1e5
    # after a unit ending in e the zero-padded integer is one pint reads as 0 (the exponent
    # exception must not let it through: "0.04 metre+02 mm" read as 40 mm)
    for text, kind in (("0.04 metre+02 mm", "length"), ("0 degree+06 arcminute", "angle"),
                       ("1 tonne+05 kg", "mass")):
        with pytest.raises(units.SpecError, match="leading zeros .'0[256]'."):
            units.to_base(text, kind, "k")
    assert units.to_base("1.5e-010 mm", "length", "k") == 1.5e-10


def test_every_problem_spec_loads_without_pint():
    code = ("import sys, glob, rcc_opt.spec as s; "
            "[s.load_spec(f) for f in sorted(glob.glob('problems/*.toml'))]; "
            "s.builtin_spec('design'); "
            "assert 'pint' not in sys.modules, 'a spec string went through pint'")
    from pathlib import Path

    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])


# ---------------------------------------------------------------------------
# Error messages (one per rule)
# ---------------------------------------------------------------------------

REQUIRED = ["peg.diameter", "hole.diameter", "hole.chamfer_width", "hole.chamfer_angle",
            "hole.depth", "contact.friction", "errors.lateral", "errors.angular",
            "support.lateral_stiffness", "support.angular_stiffness", "support.compliance_center",
            "machine.max_insertion_force"]


@pytest.mark.parametrize("key", REQUIRED)
def test_missing_required_key(key):
    with pytest.raises(SpecError, match=rf"^{re.escape(key)}: missing required key") as ei:
        parse_spec(edit(MINIMAL, key, delete=True))
    assert ei.value.key == key
    assert ei.value.value is None
    assert "add " in ei.value.fix
    # the valid range, as a bad value's error gives it (a review: hole.depth said only "add
    # depth = ..."; it must be between 1e-6 and 100000 mm)
    assert re.search(r"missing required key, which must be (between|>|>=|<|in|strictly) ",
                     str(ei.value)), str(ei.value)


@pytest.mark.parametrize("table, first", [("peg", "peg.diameter"), ("hole", "hole.diameter"),
                                          ("machine", "machine.max_insertion_force")])
def test_missing_required_table(table, first):
    with pytest.raises(SpecError, match=rf"^{re.escape(first)}: missing required key"):
        parse_spec(edit(MINIMAL, table, delete=True))




ERROR_CASES = [
    # exact message from the spec's contract
    ("hole.chamfer_angle", "95 deg",
     r'^hole\.chamfer_angle = "95 deg": must be strictly between 0 and 90 deg; '
     r'fix: give the chamfer angle measured from the horizontal, e\.g\. "45 deg"$'),
    # wrong type
    ("hole.depth", True, r"^hole\.depth = true: must be a number or a quantity string, not a boolean"),
    ("hole.depth", [1, 2], r"^hole\.depth = \[1, 2\]: must be a number or a quantity string, not an array"),
    ("hole.depth", {"min": 1, "max": 2}, r"^hole\.depth = \{min = 1, max = 2\}: must be a single value"),
    ("hole.depth", _dt.date(2020, 1, 1), r"^hole\.depth = .*must be a number or a quantity string"),
    ("name", 3, r"^name = 3: must be a string"),
    ("description", ["x"], r"^description = \[\"x\"\]: must be a string"),
    ("hole", "big", r'^hole = "big": must be a table \[hole\]'),
    ("study", [1], r"^study = \[1\]: must be a table \[study\]"),
    ("errors.case", {"lateral": 1, "angular": 0}, r"^errors\.case = .*must be an array of tables"),
    ("errors.case", [1], r"^errors\.case\[0\] = 1: must be a table"),
    ("objective.minimize", 3, r"^objective\.minimize = 3: must be a string"),
    # unparseable quantity
    ("hole.depth", "42 blorps", r'^hole\.depth = "42 blorps": cannot parse quantity'),
    ("hole.depth", "4 2 mm (", r'^hole\.depth = "4 2 mm \(": cannot parse quantity'),
    ("hole.depth", "", r'^hole\.depth = "": empty quantity string'),
    ("hole.depth", "nan mm", r'^hole\.depth = "nan mm": must be a finite number'),
    ("hole.depth", float("inf"), r"^hole\.depth = inf: must be a finite number"),
    # wrong dimension
    ("hole.diameter", "3 N", r'^hole\.diameter = "3 N": wrong dimension: expected a length \(mm\)'),
    ("errors.angular", "3 mm", r'^errors\.angular = "3 mm": wrong dimension: expected an angle \(rad\)'),
    ("hole.chamfer_angle", "45 percent", r"^hole\.chamfer_angle = .*wrong dimension: expected an angle"),
    ("contact.friction", "5 deg", r'^contact\.friction = "5 deg": wrong dimension: expected a dimensionless'),
    ("hole.depth", "3 mm*rad", r"^hole\.depth = .*wrong dimension: expected a length"),
    ("support.lateral_stiffness", "7 N", r"^support\.lateral_stiffness = \"7 N\": wrong dimension"),
    ("support.angular_stiffness", "7 N/mm", r"^support\.angular_stiffness = \"7 N/mm\": wrong dimension"),
    ("support.angular_stiffness", "7 N*mm*rad", r"^support\.angular_stiffness = .*wrong dimension"),
    ("machine.max_insertion_force", "100 kg", r"^machine\.max_insertion_force = \"100 kg\": wrong dimension"),
    ("errors.case[0].lateral", "1 deg", r'^errors\.case\[0\]\.lateral = "1 deg": wrong dimension'),
    # out of range
    ("hole.chamfer_angle", "0 deg", r"^hole\.chamfer_angle = \"0 deg\": must be strictly between 0 and 90 deg"),
    ("hole.chamfer_angle", 2, r"^hole\.chamfer_angle = 2: must be strictly between 0 and 90 deg \(got 114\.592 deg\)"),
    ("hole.chamfer_width", "-1 mm", r"^hole\.chamfer_width = \"-1 mm\": must be between 0 and 100000 mm \(inclusive\)"),
    ("hole.depth", 0, r"^hole\.depth = 0: must be between 1e-6 and 100000 mm"),
    ("peg.diameter", "-1 mm", r"^peg\.diameter = \"-1 mm\": must be between 0\.0001 and 100000 mm \(inclusive\)"),
    ("contact.friction", 2, r"^contact\.friction = 2: must be in \[0, 2\)"),
    ("contact.friction", {"min": -0.1, "max": 0.1}, r"^contact\.friction\.min = -0\.1: must be in \[0, 2\)"),
    ("errors.lateral", "-1 mm", r"^errors\.lateral = \"-1 mm\": as a half-width h of the box \[-h, h\], must be between 0 and 100000 mm \(inclusive\)"),
    ("errors.angular", "90 deg", r"^errors\.angular = \"90 deg\": as a half-width .*must be in \[0, 90\) deg"),
    ("errors.angular", {"min": "-91 deg", "max": 0}, r"^errors\.angular\.min = \"-91 deg\": must be strictly between -90 and 90 deg"),
    ("support.lateral_stiffness", "0 N/mm", r"^support\.lateral_stiffness = \"0 N/mm\": must be between 1e-9 and 1e12 N/mm \(inclusive\)"),
    ("support.angular_stiffness", {"min": 0, "max": 1}, r"^support\.angular_stiffness\.min = 0: must be between 1e-9 and 1e15 N\*mm/rad \(inclusive\)"),
    ("support.compliance_center", "-1 mm", r"^support\.compliance_center = \"-1 mm\": must be between 0 and 100000 mm \(inclusive\)"),
    ("machine.max_insertion_force", "0 N", r"^machine\.max_insertion_force = \"0 N\": must be between 1e-9 and 1e12 N"),
    ("machine.force_direction_error", "90 deg", r"^machine\.force_direction_error = \"90 deg\": must be in \[0, 90\) deg"),
    ("limits.max_contact_force", "-5 N", r"^limits\.max_contact_force = \"-5 N\": must be between 1e-9 and 1e12 N"),
    ("errors.case[0].angular", "90 deg", r"^errors\.case\[0\]\.angular = \"90 deg\": must be strictly between -90 and 90 deg"),
    # min > max
    ("support.lateral_stiffness", {"min": 10, "max": 5},
     r"^support\.lateral_stiffness = \{min = 10, max = 5\}: min \(10 N/mm\) must not exceed max \(5 N/mm\); fix: swap min and max"),
    ("contact.friction", {"min": 0.3, "max": 0.1}, r"^contact\.friction = .*: min \(0\.3\) must not exceed max \(0\.1\)"),
    # {min, max} tables with missing / extra keys
    ("support.lateral_stiffness", {"min": 5},
     r"^support\.lateral_stiffness\.max: missing required key \(a range table needs both min and max\)"),
    ("peg.diameter", {"max": "12 mm"}, r"^peg\.diameter\.min: missing required key"),
    ("support.compliance_center", {"min": 1, "max": 2, "avg": 1.5},
     r"^support\.compliance_center\.avg: unknown key in a \{min, max\} table; valid keys: 'min', 'max'"),
    ("support.compliance_center", {"min": 1, "maxx": 2},
     r"^support\.compliance_center\.maxx: unknown key in a \{min, max\} table; did you mean 'max'\?"),
    # peg not narrower than hole
    ("peg.diameter", "0.6 in", r'^peg\.diameter = "0\.6 in": peg must be narrower than the hole'),
    ("peg.diameter", "0.5002 in", r"^peg\.diameter = .*peg must be narrower than the hole"),
    # the hole may be the key mistyped: it is quoted as written, and the fix names both keys
    ("hole.diameter", "0.4 in", r'^peg\.diameter = \{min = "12\.66 mm", max = "12\.672 mm"\}: '
     r'peg must be narrower than the hole, hole\.diameter = "0\.4 in", over the whole tolerance '
     r"bands \(peg max 12\.672 mm >= hole min 10\.16 mm\); fix: make peg\.diameter \(max\) "
     r"smaller than hole\.diameter \(min\)"),
    ("hole.diameter", {"min": "0.4 in", "max": "0.41 in"},
     r'hole\.diameter = \{min = "0\.4 in", max = "0\.41 in"\}, over the whole tolerance bands'),
    # unknown objective
    ("objective.minimize", "fastest",
     r'^objective\.minimize = "fastest": unknown objective; valid: "peak_contact_force", "peak_insertion_force"'),
    ("objective.minimize", "peak_contact",
     r"^objective\.minimize = .*did you mean 'peak_contact_force'\?"),
    # unknown keys / tables
    ("hole.chamfer_widht", "2 mm", r"^hole\.chamfer_widht: unknown key; did you mean 'chamfer_width'\?"),
    ("hol", {}, r"^hol: unknown top-level key or table; did you mean 'hole'\?"),
    ("peg.depth", "3 mm", r"^peg\.depth: unknown key; .*fix: move it to \[hole\]"),
    ("errors.case[0].lateal", 1, r"^errors\.case\[0\]\.lateal: unknown key; did you mean 'lateral'\?"),
    ("objective.maximize", "x", r"^objective\.maximize: unknown key; did you mean 'minimize'\?"),
    ("payload.mas", 1, r"^payload\.mas: unknown key; did you mean 'mass'\?"),
    ("errors.distribution.sigma", 1, r"^errors\.distribution\.sigma: unknown key"),
    # cases
    ("errors.case[0]", {"lateral": 1}, r"^errors\.case\[0\]\.angular: missing required key"),
    # distribution
    ("errors.distribution", {"kind": "gaussian"},
     r'^errors\.distribution\.kind = "gaussian": unknown distribution kind; valid: "normal", "uniform"'),
    ("errors.distribution", {"lateral_sigma": 1}, r"^errors\.distribution\.kind: missing required key"),
    ("errors.distribution", {"kind": "normal", "angular_sigma": 0.1},
     r"^errors\.distribution\.lateral_sigma: missing required key \(needed for kind = \"normal\"\)"),
    ("errors.distribution", {"kind": "uniform", "lateral_sigma": 0.1},
     r"^errors\.distribution\.lateral_sigma = 0\.1: only used with kind = \"normal\""),
    ("errors.distribution", {"kind": "normal", "lateral_sigma": "-1 mm", "angular_sigma": 0},
     r"^errors\.distribution\.lateral_sigma = \"-1 mm\": must be between 0 and 100000 mm \(inclusive\)"),
    # payload
    ("payload", {"mass": 1, "com_distance": 1},
     r"^payload: give exactly one of orientation and lateral_acceleration \(neither is given\)"),
    ("payload", {"mass": 1, "com_distance": 1, "orientation": 0, "lateral_acceleration": 0},
     r"^payload = .*give exactly one of orientation and lateral_acceleration \(both are given\)"),
    ("payload", {"com_distance": 1, "orientation": 0}, r"^payload\.mass: missing required key"),
    ("payload", {"mass": "0 kg", "com_distance": 1, "orientation": 0}, r"^payload\.mass = \"0 kg\": must be in \(0, 1e7\] kg"),
    ("payload", {"mass": 1, "com_distance": "-1 mm", "orientation": 0}, r"^payload\.com_distance = .*must be between 0 and 100000 mm \(inclusive\)"),
    ("payload", {"mass": 1, "com_distance": 1, "orientation": "181 deg"},
     r"^payload\.orientation = \"181 deg\": must be between 0 and 180 deg \(inclusive\)"),
    ("payload", {"mass": "1 N", "com_distance": 1, "orientation": 0}, r"^payload\.mass = \"1 N\": wrong dimension: expected a mass"),
    ("payload", {"mass": 1, "com_distance": 1, "lateral_acceleration": "2 N"},
     r"^payload\.lateral_acceleration = \"2 N\": wrong dimension: expected an acceleration"),
]


@pytest.mark.parametrize("key, value, pattern", ERROR_CASES)
def test_error_messages(key, value, pattern):
    with pytest.raises(SpecError, match=pattern) as ei:
        parse_spec(edit(FULL, key, value))
    err = ei.value
    assert isinstance(err, ValueError)
    assert str(err).startswith(err.key)
    assert err.rule and err.rule in str(err)
    assert err.fix and f"fix: {err.fix}" in str(err)


def test_error_attributes():
    with pytest.raises(SpecError) as ei:
        parse_spec(edit(MINIMAL, "hole.chamfer_angle", "95 deg"))
    e = ei.value
    assert e.key == "hole.chamfer_angle"
    assert e.value == "95 deg"
    assert e.rule == "must be strictly between 0 and 90 deg"
    assert e.fix == 'give the chamfer angle measured from the horizontal, e.g. "45 deg"'
    import pickle
    e2 = pickle.loads(pickle.dumps(e))
    assert str(e2) == str(e) and e2.key == e.key
    assert e.others == [] and e2.others == []
    e.others = [SpecError("peg.diameter", "x", "bad")]  # further specs' errors (report)
    e3 = pickle.loads(pickle.dumps(e))
    assert [str(o) for o in e3.others] == ['peg.diameter = "x": bad']


def test_peg_range_overlapping_hole_range():
    raw = edit(MINIMAL, "peg.diameter", {"min": "12.60 mm", "max": "12.71 mm"})
    raw = edit(raw, "hole.diameter", {"min": "12.70 mm", "max": "12.72 mm"})
    with pytest.raises(SpecError, match=r"^peg\.diameter = .*peg max 12\.71 mm >= hole min 12\.7 mm"):
        parse_spec(raw)
    # narrower everywhere: fine
    parse_spec(edit(raw, "peg.diameter.max", "12.69 mm"))


def test_not_a_dict():
    with pytest.raises(SpecError, match=r"^spec = \[\]: must be a table"):
        parse_spec([])


def test_file_not_found(tmp_path):
    p = tmp_path / "nope.toml"
    with pytest.raises(SpecError, match=rf"^{re.escape(str(p))}: file not found") as ei:
        load_spec(p)
    assert ei.value.key == str(p)


def test_toml_syntax_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[peg]\ndiameter = = "3 mm"\n')
    with pytest.raises(SpecError, match=rf"^{re.escape(str(p))}: TOML syntax error: .*line 2") as ei:
        load_spec(p)
    assert "line 2" in ei.value.rule


def test_not_utf8(tmp_path):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe[peg]")
    with pytest.raises(SpecError, match=r"bin\.toml: not valid UTF-8"):
        load_spec(p)


# ---------------------------------------------------------------------------
# Interval
# ---------------------------------------------------------------------------

def test_interval():
    iv = Interval(1, 4)
    assert not iv.fixed
    assert iv.mid == 2.5
    assert iv.geomid == 2.0
    assert iv.width == 3.0
    assert iv.contains(1) and iv.contains(4) and not iv.contains(4.0001)
    assert iv.contains(4.0001, tol=1e-3)
    assert tuple(iv) == (1.0, 4.0)
    assert Interval.point(3).fixed
    with pytest.raises(ValueError):
        Interval(2, 1)
    with pytest.raises(ValueError):
        Interval(float("nan"), 1)
    with pytest.raises(ValueError):
        Interval(-1, 1).geomid


# ---------------------------------------------------------------------------
# with_value
# ---------------------------------------------------------------------------

def test_with_value_replaces_and_revalidates():
    s = parse_spec(MINIMAL, name="base", source="base.toml")
    s2 = with_value(s, "errors.lateral", "1 mm")
    assert s2.lateral_error == Interval(-1.0, 1.0)
    assert s.lateral_error == Interval(-1.35, 1.35)  # original untouched
    assert s.raw["errors"]["lateral"] == "1.35 mm"
    assert s2.name == "base" and s2.source == "base.toml"
    assert s2.sha256 != s.sha256
    with pytest.raises(SpecError, match=r"^hole\.depth = \"-3 mm\": must be between 1e-6 and 100000 mm"):
        with_value(s, "hole.depth", "-3 mm")
    assert s.with_value("hole.depth", 10).depth == 10.0


def test_with_value_min_max():
    s = parse_spec(MINIMAL)
    s2 = with_value(s, "support.compliance_center.max", "60 mm")
    assert s2.compliance_center == Interval(45.0, 60.0)
    assert s2.design_variables == ("compliance_center",)
    s3 = with_value(s2, "support.compliance_center.min", 10)
    assert s3.compliance_center == Interval(10.0, 60.0)
    # half-width errors become signed bounds
    s4 = with_value(s, "errors.lateral.min", "-1 mm")
    assert s4.lateral_error == Interval(-1.0, 1.35)
    # min > max after an edit is caught
    with pytest.raises(SpecError, match=r"^support\.lateral_stiffness = .*must not exceed max"):
        with_value(s, "support.lateral_stiffness.max", "1 N/mm")
    # scalar-only keys cannot take a range
    with pytest.raises(SpecError, match=r"^hole\.depth = \"42 mm\": is a single value"):
        with_value(s, "hole.depth.max", 50)


def test_with_value_creates_tables_and_cases():
    s = parse_spec(MINIMAL)
    with pytest.raises(SpecError, match=r"^payload\.com_distance: missing required key"):
        with_value(s, "payload.mass", "1 kg")
    s2 = with_value(s, "payload", {"mass": 1, "com_distance": 0, "orientation": "0 deg"})
    s3 = with_value(s2, "payload.mass", "2 kg")
    assert s3.payload.mass == 2.0
    f = parse_spec(FULL)
    f2 = with_value(f, "errors.case[1].lateral", "0.25 mm")
    assert f2.cases[1][0] == pytest.approx(0.25)
    with pytest.raises(SpecError, match=r"index \[5\] does not exist"):
        with_value(f, "errors.case[5].lateral", 1)
    f3 = with_value(f, "limits.max_contact_force", None)  # None deletes
    assert f3.max_contact_force is None
    with pytest.raises(SpecError, match=r"^hole\.chamfer_widht: unknown key; did you mean"):
        with_value(s, "hole.chamfer_widht", 1)
    with pytest.raises(SpecError, match=r"malformed dotted key"):
        with_value(s, "hole..depth", 1)


# ---------------------------------------------------------------------------
# Built-in specs
# ---------------------------------------------------------------------------

def test_builtin_evaluate():
    s = builtin_spec("evaluate")
    assert s.hole_diameter.lo == pytest.approx(12.70508)
    assert s.peg_diameter.lo == pytest.approx(0.4989 * IN)
    assert s.chamfer_width == pytest.approx(2.0)
    assert s.chamfer_angle == pytest.approx(math.pi / 4)
    assert s.lateral_stiffness.lo == pytest.approx(7.0)
    assert s.angular_stiffness.lo == pytest.approx(53000.0)
    assert s.compliance_center.lo == pytest.approx(45.0)
    assert s.design_variables == ()
    assert builtin_spec() == s


def test_builtin_design():
    s = builtin_spec("design")
    assert s.design_variables
    assert set(s.design_variables) <= set(DESIGN_VARIABLES)
    with pytest.raises(SpecError, match=r"^builtin_spec = \"nope\": unknown built-in spec"):
        builtin_spec("nope")


# ---------------------------------------------------------------------------
# Property-based: mangled specs only ever raise SpecError naming the key
# ---------------------------------------------------------------------------

UNITS = ["mm", "in", "um", "m", "deg", "rad", "arcmin", "N", "lbf", "kN", "N/mm", "N/m",
         "N*mm/rad", "N*m/rad", "N*mm/deg", "N*mm", "kg", "g", "m/s^2", "s", "K", "degC",
         "percent", "", "foo", "mm*rad", "1/mm", "mm**2", "N*mm*rad", "J", "Hz"]

VALID_KEYS = ["name", "description", "peg", "hole", "contact", "errors", "support", "machine",
              "objective", "limits", "payload", "study", "diameter", "chamfer_width",
              "chamfer_angle", "depth", "friction", "lateral", "angular", "case", "distribution",
              "lateral_stiffness", "angular_stiffness", "compliance_center",
              "max_insertion_force", "force_direction_error", "minimize", "max_contact_force",
              "mass", "com_distance", "orientation", "lateral_acceleration", "kind",
              "lateral_sigma", "angular_sigma", "friction_sigma", "clearance_sigma", "min", "max"]

numbers = st.one_of(
    st.integers(-10**6, 10**6),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
)
quantity = st.builds(lambda x, u: f"{x} {u}".strip(), numbers, st.sampled_from(UNITS))
scalars = st.one_of(
    numbers,
    quantity,
    st.booleans(),
    st.text(max_size=20),
    st.sampled_from(OBJECTIVES + ("normal", "uniform", "gaussian", "")),
    st.dates(),
    st.none(),
)
values = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=3),
        st.dictionaries(st.one_of(st.sampled_from(VALID_KEYS), st.text(max_size=8)), children,
                        max_size=3),
        st.fixed_dictionaries({"min": children, "max": children}),
    ),
    max_leaves=6,
)


def _paths(node, prefix=()):
    """All addressable locations (dict keys and list indices) in a nested raw dict."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _containers(node, prefix=()):
    out = []
    if isinstance(node, dict):
        out.append(prefix)
        for k, v in node.items():
            out += _containers(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _containers(v, prefix + (i,))
    return out


def _get(node, path):
    for p in path:
        node = node[p]
    return node


def _mangle(data, raw):
    kind = data.draw(st.sampled_from(["delete", "replace", "replace", "extra", "swap", "string",
                                      "string", "near_miss"]))
    paths = _paths(raw)
    leaves = [p for p in paths if not isinstance(_get(raw, p), (dict, list))]
    if kind in ("delete", "replace", "string") and paths:
        # mostly mangle leaf values, so that value-level rules get exercised
        pool = leaves if leaves and data.draw(st.integers(0, 3)) else paths
        path = data.draw(st.sampled_from(pool))
        parent = _get(raw, path[:-1])
        if kind == "delete":
            del parent[path[-1]]
        elif kind == "replace":
            v = data.draw(values)
            if v is None:
                del parent[path[-1]]
            else:
                parent[path[-1]] = v
        else:
            parent[path[-1]] = data.draw(st.one_of(st.text(max_size=30), quantity, quantity))
    elif kind in ("extra", "near_miss"):
        where = data.draw(st.sampled_from(_containers(raw)))
        tbl = _get(raw, where)
        if kind == "extra":
            key = data.draw(st.one_of(st.text(max_size=12), st.sampled_from(VALID_KEYS)))
        else:
            base = data.draw(st.sampled_from(VALID_KEYS))
            i = data.draw(st.integers(0, len(base)))
            key = base[:i] + data.draw(st.sampled_from(["", "x", "_", "s"])) + base[i + 1:]
        v = data.draw(values)
        tbl[key] = "1 mm" if v is None else v
    elif kind == "swap":
        intervals = [p for p in paths if isinstance(_get(raw, p), dict)
                     and set(_get(raw, p)) == {"min", "max"}]
        if intervals:
            t = _get(raw, data.draw(st.sampled_from(intervals)))
            t["min"], t["max"] = t["max"], t["min"]
        else:
            sup = raw.get("support")
            if isinstance(sup, dict):
                sup["lateral_stiffness"] = {"min": "50 N/mm", "max": "5 N/mm"}


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mangled_specs_raise_only_spec_error(data):
    raw = copy.deepcopy(data.draw(st.sampled_from([MINIMAL, FULL])))
    n = data.draw(st.integers(1, 4))
    for _ in range(n):
        _mangle(data, raw)
    try:
        s = parse_spec(raw)
    except SpecError as exc:
        msg = str(exc)
        assert exc.key, msg
        assert exc.key in msg
        assert msg.startswith(exc.key)
        assert exc.rule in msg
    else:
        # whatever passed validation is consistent
        assert s.peg_diameter.hi < s.hole_diameter.lo
        for name in ("peg_diameter", "hole_diameter", "friction", "lateral_error",
                     "angular_error", "lateral_stiffness", "angular_stiffness",
                     "compliance_center"):
            iv = getattr(s, name)
            assert math.isfinite(iv.lo) and math.isfinite(iv.hi) and iv.lo <= iv.hi
        assert 0 < s.chamfer_angle < math.pi / 2
        assert s.objective in OBJECTIVES
        json.dumps(spec_to_dict(s))


@settings(max_examples=100, deadline=None)
@given(key=st.sampled_from(REQUIRED), value=values)
def test_random_values_at_required_keys(key, value):
    raw = edit(FULL, key, value)
    try:
        parse_spec(raw)
    except SpecError as exc:
        assert exc.key in str(exc)
        # the error is about this key (or the peg/hole cross-check)
        assert exc.key.startswith(key) or exc.key == "peg.diameter", str(exc)


def test_unitless_angle_says_it_was_read_in_radians():
    for v in ("45", 45):
        with pytest.raises(SpecError) as ei:
            parse_spec(edit(MINIMAL, "hole.chamfer_angle", v))
        assert "a number without a unit is in rad" in ei.value.rule and '"45 deg"' in ei.value.rule


def test_unknown_key_lists_the_valid_keys():
    with pytest.raises(SpecError) as ei:
        parse_spec(edit(MINIMAL, "hole.chamfer_lenght", "2 mm"))
    assert "valid keys:" in ei.value.rule and "'chamfer_width'" in ei.value.rule


def test_friction_out_of_range_names_key_value_range_and_fix():
    with pytest.raises(SpecError) as ei:
        parse_spec(edit(MINIMAL, "contact.friction", -0.1))
    msg = str(ei.value)
    assert msg.startswith("contact.friction = -0.1: must be in [0, 2)")
    assert "fix: give a coefficient of friction in [0, 2)" in msg


def test_an_accepted_angle_without_unit_is_noted_with_its_degrees():
    spec = parse_spec(edit(MINIMAL, "errors.angular", "0.1"))
    (note,) = [n for n in spec.notes if n.startswith("errors.angular")]
    assert "read as 0.1 rad (5.72958 deg)" in note and '"0.1 deg"' in note
    assert not parse_spec(edit(MINIMAL, "errors.angular", "0.1 deg")).notes


@pytest.mark.parametrize("text, read_by_pint", [("1,4 mm", 14.0), ("0,1 deg", 0.0),
                                                  ("1,007 mm", 1007.0)])
def test_a_decimal_comma_is_refused_not_misread(text, read_by_pint):
    ureg = registry()
    assert ureg.Quantity(text).magnitude == read_by_pint  # why: pint drops the comma
    key = "errors.lateral" if "mm" in text else "errors.angular"
    with pytest.raises(SpecError) as ei:
        parse_spec(edit(MINIMAL, key, text))
    assert ei.value.key == key and "comma" in ei.value.rule
    assert f'"{text.replace(",", ".")}"' in ei.value.fix


def test_spec_error_of_a_file_names_the_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(open(builtin_spec("design").source).read().replace("chamfer_width", "chamfer_widht"))
    with pytest.raises(SpecError) as ei:
        load_spec(f)
    assert ei.value.key == "hole.chamfer_widht"
    assert ei.value.located().startswith(f"{f}: hole.chamfer_widht")
    import pickle

    assert pickle.loads(pickle.dumps(ei.value)).located() == ei.value.located()


@pytest.mark.parametrize("name,rule", [("/tmp/x", "contains a path separator"),
                                       ("../../escape", "contains a path separator"),
                                       ("a\\b", "contains a path separator"),
                                       ("", "is empty"), ("..", "is '.' or '..'"),
                                       ("a\x00b", "contains a control character"),
                                       ("x" * 101, "is longer than 100 characters"),
                                       ("\U0001F600" * 70, "is longer than 255 bytes in UTF-8 (a folder name's limit)")])
def test_a_name_that_is_not_one_folder_name_is_refused(name, rule):
    """The name is the default output folder reports/<name>/: a path escaped reports/, a NUL or
    300 characters failed after the whole design (exit 1)."""
    from rcc_opt import units

    raw = {**MINIMAL, "name": name}
    with pytest.raises(units.SpecError, match=re.escape(f"{rule}; it names the default output "
                                                        f"folder reports/<name>/; fix: give a")):
        parse_spec(raw)
    assert parse_spec({**MINIMAL, "name": "press fit, 12 mm (v2)"}).name == "press fit, 12 mm (v2)"


# ---------------------------------------------------------------------------
# Plausibility windows: absurd magnitudes fail at their key, the windows' corners compute
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("key, value, rule", [
    ("peg.diameter", "1e300 mm", r"must be between 0\.0001 and 100000 mm"),
    ("hole.diameter", "0.00001 mm", r"must be between 0\.0001 and 100000 mm"),
    ("hole.depth", "1e300 mm", r"must be between 1e-6 and 100000 mm"),
    ("hole.chamfer_width", "101 m", r"must be between 0 and 100000 mm"),
    ("errors.lateral", {"min": "-1e300 mm", "max": "1 mm"}, r"must be between -100000 and 100000 mm"),
    ("support.lateral_stiffness", "1e-300 N/mm", r"must be between 1e-9 and 1e12 N/mm"),
    ("support.lateral_stiffness", {"min": "1 N/mm", "max": "1e300 N/mm"}, r"1e-9 and 1e12 N/mm"),
    ("support.angular_stiffness", "1e16 N*mm/rad", r"must be between 1e-9 and 1e15 N\*mm/rad"),
    ("support.compliance_center", {"min": 0, "max": "1e300 mm"}, r"must be between 0 and 100000 mm"),
    ("machine.max_insertion_force", "1e300 N", r"must be between 1e-9 and 1e12 N"),
    ("limits.max_contact_force", "2e12 N", r"must be between 1e-9 and 1e12 N"),
    ("payload", {"mass": "1e8 kg", "com_distance": 1, "orientation": 0}, r"must be in \(0, 1e7\] kg"),
    ("payload", {"mass": 1, "com_distance": 1, "lateral_acceleration": "1e300 m/s^2"},
     r"must be between -10000 and 10000 m/s\^2"),
])
def test_values_beyond_the_plausibility_windows_are_refused_at_their_key(key, value, rule):
    # before, K_x = 1e-300 N/mm or 1e300 mm diameters passed the spec and overflowed in the
    # model: NaN in design.json or exit 4 after the search
    with pytest.raises(SpecError) as ei:
        parse_spec(edit(MINIMAL, key, value))
    msg = str(ei.value)
    head = key if key != "payload" else "payload."
    assert msg.startswith(head) and re.search(rule, msg), msg
    assert "fix:" in msg


WINDOW_CORNERS = {
    "Kx low": {"support.lateral_stiffness": "1e-9 N/mm"},
    "Kx high": {"support.lateral_stiffness": "1e12 N/mm"},
    "Kt low": {"support.angular_stiffness": "1e-9 N*mm/rad"},
    "Kt high": {"support.angular_stiffness": "1e15 N*mm/rad"},
    "Lg high": {"support.compliance_center": "100 m"},
    "small parts": {"peg.diameter": "0.0001 mm", "hole.diameter": "0.0001002 mm",
                    "hole.chamfer_width": "0.00002 mm", "errors.lateral": "0.00001 mm",
                    "hole.depth": "0.0003 mm"},
    "large parts": {"peg.diameter": "99.9 m", "hole.diameter": "100 m",
                    "hole.chamfer_width": "2 m", "errors.lateral": "1 m", "hole.depth": "100 m"},
    "forces high": {"machine.max_insertion_force": "1e12 N", "limits.max_contact_force": "1e12 N"},
    "forces low": {"machine.max_insertion_force": "1e-9 N", "limits.max_contact_force": "1e-9 N"},
    "payload high": {"payload": {"mass": "1e7 kg", "com_distance": "100 m",
                                 "lateral_acceleration": "1e4 m/s^2"}},
    # a review's two ends of the range of real insertions (both refused by a narrower window)
    "micro pin": {"peg.diameter": "0.1 mm", "hole.diameter": "0.1002 mm",
                  "hole.chamfer_width": "0.01 mm", "hole.depth": "0.3 mm", "contact.friction": 0.2,
                  "errors.lateral": "5 um", "errors.angular": "0.1 deg",
                  "support.lateral_stiffness": "1 N/m", "support.angular_stiffness": "0.09 uN*m/rad",
                  "support.compliance_center": "0.3 mm", "machine.max_insertion_force": "10 mN"},
    "pile": {"peg.diameter": "11 m", "hole.diameter": "11.05 m", "hole.chamfer_width": "300 mm",
             "hole.chamfer_angle": "30 deg", "hole.depth": "12 m", "contact.friction": 0.3,
             "errors.lateral": "100 mm", "errors.angular": "0.2 deg",
             "support.lateral_stiffness": "500 N/mm", "support.angular_stiffness": "5e12 N*mm/rad",
             "support.compliance_center": "20 m", "machine.max_insertion_force": "5 MN",
             "payload": {"mass": "800 t", "com_distance": "15 m", "orientation": "0 deg"}},
}



def _finite_json(doc) -> dict:
    """doc through JSON as the CLI writes it (allow_nan=False: NaN or inf raise)."""
    return json.loads(json.dumps(doc, allow_nan=False))


@pytest.mark.parametrize("corner", WINDOW_CORNERS)
def test_the_corners_of_the_windows_evaluate_to_finite_results(corner):
    from rcc_opt.evaluate import evaluate_spec

    raw = MINIMAL
    for key, value in WINDOW_CORNERS[corner].items():
        raw = edit(raw, key, value)
    doc = _finite_json(evaluate_spec(parse_spec(raw)).record())
    assert doc["cases"] and all(c["peak_contact_force_N"] is None
                                or math.isfinite(c["peak_contact_force_N"]) for c in doc["cases"])


@pytest.mark.parametrize("corner", ["small parts", "payload high"])
def test_designs_at_the_corners_of_the_windows_are_finite(corner):
    from rcc_opt.design.record import design_record
    from rcc_opt.design.solve import design

    raw = edit(MINIMAL, "support", {"lateral_stiffness": {"min": "1 N/mm", "max": "100 N/mm"},
                                    "angular_stiffness": {"min": "5000 N*mm/rad",
                                                          "max": "1000000 N*mm/rad"},
                                    "compliance_center": {"min": "0 mm", "max": "100 mm"}})
    for key, value in WINDOW_CORNERS[corner].items():
        raw = edit(raw, key, value)
    doc = _finite_json(design_record(design(parse_spec(raw))))
    # the small parts design; the 100-tonne payload sags past the chamfer: infeasible with its
    # constraint named, not a crash or NaN
    want = "optimal" if corner == "small parts" else "infeasible"
    assert doc["status"] == want, doc["message"]
    if want == "infeasible":
        assert "chamfer_crossed" in doc["message"]


@pytest.mark.parametrize("text, kind, rule", [
    ("\u20130.1 mm", "length", r"the character '\u2013' \(U\+2013\) is not part of a quantity"),
    ('1.5"', "length", r"U\+0022.*; fix: for inches write \"in\""),
    ("0.5'", "angle", r"U\+0027.*arcmin"),
    ("1..35 mm", "length", r"two numbers side by side \('1\.' '\.35'\): pint would multiply"),
    ("1 500 N", "force", r"two numbers side by side \('1' '500'\)"),
    ("2 000 um", "length", r"two numbers side by side \('2' '000'\)"),
    ("1 5/8 in", "length", r"two numbers side by side"),
    ("12 mm 5", "length", r"a number after a unit \('mm' '5'\): pint would multiply them"),
    ("0.5 deg 2", "angle", r"a number after a unit \('deg' '2'\)"),
    ("(2 mm) 3", "length", r"a number after a closing bracket"),
    ("1 mil", "angle", r"the unit 'mil' is ambiguous.*fix: for a thousandth of an inch write"),
    ("2 mils", "length", r"the unit 'mils' is ambiguous"),
    # a review: still accepted after the first version of the rule
    ("1\u00b0 30", "angle", r"a number after a unit \('\u00b0' '30'\)"),
    ("0.5 deg (2)", "angle", r"a bracketed number after a unit \('deg'"),
    ("5 mm (3)", "length", r"a bracketed number after a unit"),
    ("1 (1/2) in", "length", r"a bracketed number after a number \('1'"),
    ("3 kmil", "angle", r"the unit 'kmil' is ambiguous"),
])
def test_strings_pint_would_misread_without_an_error_are_refused(text, kind, rule):
    """pint drops characters its tokenizer cannot place and multiplies adjacent numbers: a
    review found "1 500 N" read as 500 N, "2 000 um" as 0, "1 5/8 in" as 0.625 in, '1.5"' as
    1.5 mm and an en-dash minus dropped (the error box's lower half went missing)."""
    from rcc_opt import units

    with pytest.raises(units.SpecError, match=rule):
        units.to_base(text, kind, "k")


def test_the_typographic_minus_is_a_minus():
    from rcc_opt import units

    assert units.to_base("\u22120.1 mm", "length", "k") == -0.1
    s = parse_spec(edit(MINIMAL, "errors.lateral", {"min": "\u22120.1 mm", "max": "0.2 mm"}))
    assert s.lateral_error.as_tuple() == (-0.1, 0.2)
    # what pint's preprocessing reads stays accepted
    assert units.to_base("5 \u00b0", "angle", "k") == pytest.approx(5 * DEG)
    assert units.to_base("2 N\u00b7m/rad", "angular_stiffness", "k") == 2000.0
    assert units.to_base("0.5\u00a0mm", "length", "k") == 0.5
    assert units.to_base("1_500 N", "force", "k") == 1500.0
    # SI typesetting's thin and narrow no-break spaces: the tokenizer check crashed on them
    # (TypeError, exit 1; a review)
    assert units.to_base("3\u2009mm", "length", "k") == 3.0
    assert units.to_base("0.4989\u202fin", "length", "k") == pytest.approx(12.67206)
    # exponents and written products after a unit stay accepted
    assert units.to_base("2 N*mm^2/mm/rad", "angular_stiffness", "k") == 2.0
    assert units.to_base("2 N*mm**2/mm/rad", "angular_stiffness", "k") == 2.0
    assert units.to_base("2 mm * 3", "length", "k") == 6.0
    assert units.to_base("2 mm*(3)", "length", "k") == 6.0
    assert units.to_base("2 (mm)", "length", "k") == 2.0
    assert units.to_base("(1/2) in", "length", "k") == 12.7
    assert units.to_base("1/(1/7) N/mm", "lateral_stiffness", "k") == pytest.approx(7.0)
    assert units.to_base("5 \u00b0", "angle", "k") == pytest.approx(5 * DEG)
    assert units.to_base("2 thou", "length", "k") == pytest.approx(0.0508)
    assert units.to_base("2 mrad", "angle", "k") == pytest.approx(0.002)
