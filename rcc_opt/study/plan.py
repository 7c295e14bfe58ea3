"""The [study] table of a spec: validation and the plan (points, warm-start chains, chunks).

Spec format (every key below is checked; unknown keys are errors)::

    [study]
    mode = "sweep"              # "sweep" (default) or "pareto"
    combine = "one_at_a_time"   # sweep mode, several keys: "one_at_a_time" (default) or "factorial"
    chunk = 4                   # optional: most points per task (a warm-start chain piece), >= 1

    [[study.sweep]]             # sweep mode: one or more
    key = "errors.lateral"      # a numeric dotted spec key: errors.lateral, errors.angular,
                                # contact.friction(.min/.max), hole.chamfer_width, hole.depth,
                                # support.compliance_center.max, payload.mass, machine.*, ...
    values = ["0.5 mm", "1.0 mm", "1.5 mm"]     # explicit list (unit strings or bare base-unit
                                                # numbers), OR
    # range = {start = "0.5 mm", stop = "1.5 mm", count = 5, scale = "linear"}  # or "log"

    [study.pareto]              # mode = "pareto": the objective against an epsilon quantity
    key = "support.lateral_stiffness.min"
    range = {start = "1 N/mm", stop = "30 N/mm", count = 8, scale = "log"}   # or values = [...]
    sense = "maximize"          # optional: which way the epsilon quantity is better; default
                                # "minimize" for keys ending in ".max", else "maximize"

Every point is the base spec with the point's values applied by
:func:`rcc_opt.spec.with_value` (explicit values are kept as written, so unit strings go through
the spec's own unit parsing; range values are bare numbers in the key's base unit), and every
point spec is validated when the plan is made, so a bad value fails before any solve, naming
``study.sweep[i].values[j]`` (or ``.range``).

Points, in a deterministic order: one-at-a-time, the first key's values in the order given
(the other keys at the base spec), then the second key's, ...; factorial, the Cartesian product
with the last key varying fastest; pareto, the values in order.  A *chain* is a run of
neighbours (one key's values in one-at-a-time mode, one run of the last key in factorial mode,
the whole range in pareto mode), each point warm-started from the one before.  Chains are cut
into *chunks* of at most ``chunk`` points (as equal as possible); the first point of a chunk
starts cold.  The chunking depends only on the spec, never on the executor or the worker count,
so every executor solves the same chains and gives the same table.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import Any

from ..spec import SpecError, Spec, bare_angle_note, with_value
from ..units import base_unit, to_base

MODES = ("sweep", "pareto")
COMBINES = ("one_at_a_time", "factorial")
SCALES = ("linear", "log")
SENSES = ("maximize", "minimize")
DEFAULT_CHUNK = 4

_STUDY_KEYS = ("mode", "combine", "chunk", "sweep", "pareto")
_SWEEP_KEYS = ("key", "values", "range")
_PARETO_KEYS = ("key", "values", "range", "sense")
_RANGE_KEYS = ("start", "stop", "count", "scale")


@dataclass(frozen=True)
class Axis:
    """One swept key: the values as applied (raw) and in base units."""

    key: str
    kind: str
    raw: tuple  # values handed to with_value
    base: tuple  # floats, base units
    path: str  # "study.sweep[0]" or "study.pareto"
    from_range: bool = False
    notes: tuple = ()  # an angle value without a unit, read in rad

    @property
    def shown(self) -> tuple[str, float]:
        """(unit, factor from base units) in which reports and the console show this key: the
        base unit, but angles in deg (a designer reads 0.5 deg, not 0.008727 rad); study.csv,
        study.parquet and the point records keep base units."""
        if self.kind == "angle":
            return "deg", 180.0 / math.pi
        u = base_unit(self.kind)
        return ("" if u == "1" else u.replace("*", " ")), 1.0


@dataclass(frozen=True)
class Point:
    index: int
    sweep: str  # the key varied (one-at-a-time, pareto) or "factorial"
    chain: int
    assign: tuple  # ((key, raw value), ...)
    inputs: dict = field(hash=False)  # key -> base-unit value (every study key)


@dataclass(frozen=True)
class Plan:
    mode: str
    combine: str
    axes: tuple  # Axis
    points: tuple  # Point
    chunks: tuple  # tuple of tuples of point indices (contiguous runs of a chain)
    chunk_size: int
    sense: str | None  # pareto mode
    n_grid: int
    study_hash: str
    notes: tuple = ()  # what planning assumed (an angle value without a unit)
    # one-at-a-time points that repeat an earlier point (the base spec, where several sweeps
    # include their key's base value): index -> the earlier index; solved once, in no chunk
    same_as: dict = field(default_factory=dict, hash=False)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes)


# ------------------------------------------------------------------------------ key kinds

def key_kind(dotted: str, path: str) -> str:
    """Quantity kind of a numeric dotted spec key (for to_base), or a SpecError at ``path``."""
    from .. import spec as S

    fix = ('use a numeric spec key such as "errors.lateral", "contact.friction", '
           '"hole.chamfer_width", "support.compliance_center.max" or "payload.mass"')
    if not isinstance(dotted, str) or not dotted:
        raise SpecError(path, dotted, "must be a dotted spec key (a string)", fix, show_value=True)
    parts = dotted.split(".")
    bound = None
    if len(parts) >= 3 and parts[-1] in ("min", "max"):
        bound = parts[-1]
        parts = parts[:-1]
    if len(parts) == 3 and parts[:2] == ["errors", "distribution"]:
        table, key = "distribution", parts[2]
    elif len(parts) == 2:
        table, key = parts
        if table == "distribution":
            table = "?"
    else:
        raise SpecError(path, dotted, "not a numeric spec key", fix, show_value=True)
    tbl = S._SCHEMA.get(table)
    if tbl is None or key not in tbl:
        valid = sorted((f"errors.distribution.{k}" if t == "distribution" else f"{t}.{k}")
                       for t, keys in S._SCHEMA.items() for k in keys)
        raise SpecError(path, dotted, f"not a numeric spec key; {S._suggest(dotted, valid)}; "
                        "a range's bound adds .min or .max", fix, show_value=True)
    spec_key = tbl[key]
    if bound is not None and spec_key.interval == "no":
        raise SpecError(path, dotted, f"{'.'.join(parts)} takes a single value, not a {{min, max}} "
                                      f"range", f"sweep {'.'.join(parts)} itself", show_value=True)
    return spec_key.kind


def base_value(spec: Spec, key: str, kind: str) -> float:
    """The base spec's value of ``key`` in base units (nan when it is a range or absent)."""
    node: Any = spec.raw
    parts = key.split(".")
    for i, p in enumerate(parts):
        if isinstance(node, dict) and p in node:
            node = node[p]
        elif i == len(parts) - 1 and p in ("min", "max") and not isinstance(node, dict):
            break  # a fixed value addressed as .min/.max: the value itself
        else:
            return math.nan
    if isinstance(node, dict):
        return math.nan
    try:
        value = to_base(node, kind, key)
    except SpecError:
        return math.nan
    if parts[0] == "errors" and parts[1] in ("lateral", "angular") and parts[-1] == "min" \
            and len(parts) == 3 and not isinstance(spec.raw["errors"][parts[1]], dict):
        # a half-width h is the box [-h, h]: its minimum is -h (a review: the study table showed
        # errors.lateral.min = +h on the other sweeps' rows)
        return -value
    return value


# ------------------------------------------------------------------------------ validation

def _choice(tbl, key, path, valid, default):
    v = tbl.get(key, default)
    if v not in valid:
        listing = ", ".join(f'"{x}"' for x in valid)
        raise SpecError(f"{path}.{key}", v, f"must be one of {listing}", f"use one of {listing}",
                        show_value=True)
    return v


def _unknown(tbl: dict, path: str, valid) -> None:
    for k, v in tbl.items():
        if k not in valid:
            import difflib

            close = difflib.get_close_matches(str(k), list(valid), n=1, cutoff=0.6)
            hint = f"did you mean '{close[0]}'?" if close else "valid keys: " + ", ".join(
                f"'{x}'" for x in valid)
            raise SpecError(f"{path}.{k}", v, f"unknown key; {hint}",
                            "remove it or correct the spelling", show_value=False)


def _as_table(v, path, example):
    if not isinstance(v, dict):
        raise SpecError(path, v, "must be a table", f"write it as {example}", show_value=True)
    return v


def _range_values(rng, path, key, kind):
    rng = _as_table(rng, path, '{start = "0.5 mm", stop = "1.5 mm", count = 5, scale = "linear"}')
    _unknown(rng, path, _RANGE_KEYS)
    for k in ("start", "stop", "count"):
        if k not in rng:
            raise SpecError(f"{path}.{k}", None, "missing required key",
                            f'write {path.rsplit(".", 1)[-1]} = {{start = ..., stop = ..., count = 5}}')
    start = to_base(rng["start"], kind, f"{path}.start")
    stop = to_base(rng["stop"], kind, f"{path}.stop")
    count = rng["count"]
    if isinstance(count, bool) or not isinstance(count, int) or count < 1 or count > 10000:
        raise SpecError(f"{path}.count", count, "must be an integer from 1 to 10000",
                        "give the number of points, e.g. count = 5", show_value=True)
    scale = _choice(rng, "scale", path, SCALES, "linear")
    if scale == "log" and (start <= 0 or stop <= 0):
        raise SpecError(path, rng, "a log range needs start and stop > 0",
                        'use scale = "linear" or positive bounds', show_value=True)
    if count == 1:
        return [start]
    if scale == "linear":
        return [start + (stop - start) * i / (count - 1) for i in range(count)]
    a, b = math.log(start), math.log(stop)
    mid = [math.exp(a + (b - a) * i / (count - 1)) for i in range(1, count - 1)]
    return [start, *mid, stop]


def _axis(tbl, path, valid_keys) -> Axis:
    tbl = _as_table(tbl, path, '{key = "errors.lateral", values = ["0.5 mm", "1 mm"]}')
    _unknown(tbl, path, valid_keys)
    if "key" not in tbl:
        raise SpecError(f"{path}.key", None, "missing required key",
                        f'add key = "errors.lateral" (the dotted spec key to vary) under {path}')
    key = tbl["key"]
    kind = key_kind(key, f"{path}.key")
    has_v, has_r = "values" in tbl, "range" in tbl
    if has_v == has_r:
        raise SpecError(path, None, "give exactly one of values and range "
                                    f"({'both are given' if has_v else 'neither is given'})",
                        'add values = ["0.5 mm", "1 mm"] or range = {start = ..., stop = ..., '
                        'count = ...}')
    if has_v:
        vals = tbl["values"]
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"{path}.values", vals, "must be a non-empty array of values",
                            'write e.g. values = ["0.5 mm", "1 mm"]', show_value=True)
        raw = []
        for j, v in enumerate(vals):
            if isinstance(v, (dict, list)) or isinstance(v, bool):
                raise SpecError(f"{path}.values[{j}]", v, "must be a single number or quantity "
                                                          "string", 'write e.g. "1 mm"', show_value=True)
            raw.append(v)
        base, errors = [], []  # every bad value named in one run (a review saw only the last)
        for j, v in enumerate(raw):
            try:
                base.append(to_base(v, kind, f"{path}.values[{j}]"))
            except SpecError as exc:
                errors.append(exc)
        _raise_all(errors)
        notes = [bare_angle_note(f"{path}.values[{j}]", v, kind, x)
                 for j, (v, x) in enumerate(zip(raw, base))]
    else:
        base = _range_values(tbl["range"], f"{path}.range", key, kind)
        raw = list(base)
        rng = tbl["range"] if isinstance(tbl["range"], dict) else {}
        ends = {"start": base[0], "stop": base[-1]} if len(base) > 1 else {"start": base[0]}
        notes = [bare_angle_note(f"{path}.range.{k}", rng[k], kind, x)
                 for k, x in ends.items() if k in rng]
    if len(set(base)) != len(base):
        raise SpecError(f"{path}.{'values' if has_v else 'range'}", tbl.get("values", tbl.get("range")),
                        "values must be distinct", "remove the repeated values", show_value=True)
    return Axis(key=key, kind=kind, raw=tuple(raw), base=tuple(base), path=path, from_range=has_r,
                notes=tuple(n for n in notes if n))


#: the Spec fields that do not change a design (names, texts, the study, the file)
_NOT_DESIGN = ("name", "description", "study", "raw", "source", "sha256", "notes")


def _same_design(a: Spec, b: Spec) -> bool:
    """The two specs pose the same design problem (every parsed field but _NOT_DESIGN equal)."""
    import dataclasses

    return all(getattr(a, f.name) == getattr(b, f.name) for f in dataclasses.fields(a)
               if f.name not in _NOT_DESIGN)


def _raise_all(errors: list) -> None:
    """Raise the first of ``errors`` with the others attached (printed after it, as `report`
    does for several bad specs), if there are any."""
    if errors:
        errors[0].others = errors[1:]
        raise errors[0]


def _split(n: int, size: int) -> list[tuple[int, int]]:
    """Cut range(n) into ceil(n/size) contiguous pieces of (nearly) equal length."""
    k = max(1, math.ceil(n / size))
    q, r = divmod(n, k)
    out, a = [], 0
    for i in range(k):
        b = a + q + (1 if i < r else 0)
        out.append((a, b))
        a = b
    return out


def study_hash(spec: Spec, n_grid: int, points=()) -> str:
    """Identity of a study's results: spec contents, points, grid and version (for resume)."""
    from .. import __version__

    text = json.dumps({"raw": spec.raw, "n_grid": n_grid, "version": __version__,
                       "points": [list(p.assign) for p in points]},
                      sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def plan_study(spec: Spec, n_grid: int = 41) -> Plan:
    """Validate ``spec.study`` and list the points, chains and chunks (see module docstring).
    A SpecError names the spec file (``source``)."""
    try:
        return _plan_study(spec, n_grid)
    except SpecError as exc:
        if exc.source is None:
            exc.source = spec.source
        raise


def _plan_study(spec: Spec, n_grid: int) -> Plan:
    st = spec.study
    if st is None:
        raise SpecError("study", None, "missing [study] table (the trade command needs one)",
                        'add [study] with mode = "sweep" and a [[study.sweep]] key = "errors.lateral", '
                        'values = ["0.5 mm", "1 mm"]')
    st = _as_table(st, "study", '[study] mode = "sweep"')
    _unknown(st, "study", _STUDY_KEYS)
    mode = _choice(st, "mode", "study", MODES, "sweep")
    chunk = st.get("chunk", DEFAULT_CHUNK)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise SpecError("study.chunk", chunk, "must be an integer >= 1",
                        f"give the most points per task, e.g. chunk = {DEFAULT_CHUNK}", show_value=True)
    sense = None
    if mode == "sweep":
        if "pareto" in st:
            raise SpecError("study.pareto", st["pareto"], 'only used with mode = "pareto"',
                            'remove [study.pareto] or set mode = "pareto"', show_value=False)
        sw = st.get("sweep")
        if sw is None:
            raise SpecError("study.sweep", None, "missing required key (mode = \"sweep\" needs at "
                                                 "least one [[study.sweep]])",
                            'add [[study.sweep]] key = "errors.lateral", values = ["0.5 mm", "1 mm"]')
        if isinstance(sw, dict):
            sw = [sw]
        if not isinstance(sw, list) or not sw:
            raise SpecError("study.sweep", sw, "must be one or more [[study.sweep]] tables",
                            'write [[study.sweep]] key = "...", values = [...]', show_value=True)
        axes, errors = [], []  # every sweep's bad values in one run, not the first sweep's
        for i, t in enumerate(sw):
            try:
                axes.append(_axis(t, f"study.sweep[{i}]", _SWEEP_KEYS))
            except SpecError as exc:
                errors += [exc, *exc.others]
        _raise_all(errors)
        seen = {}
        for a in axes:
            if a.key in seen:
                raise SpecError(f"{a.path}.key", a.key, f"the key is swept twice (also in {seen[a.key]})",
                                "merge the two sweeps into one", show_value=True)
            seen[a.key] = a.path
        combine = _choice(st, "combine", "study", COMBINES, "one_at_a_time")
    else:
        for k in ("sweep", "combine"):
            if k in st:
                raise SpecError(f"study.{k}", st[k], 'not used with mode = "pareto"',
                                f'remove study.{k} or set mode = "sweep"', show_value=False)
        if "pareto" not in st:
            raise SpecError("study.pareto", None, 'missing required key (mode = "pareto" needs a '
                                                  '[study.pareto] table)',
                            'add [study.pareto] key = "support.lateral_stiffness.min", range = {...}')
        pt = _as_table(st["pareto"], "study.pareto", '[study.pareto] key = "...", range = {...}')
        axes = [_axis(pt, "study.pareto", _PARETO_KEYS)]
        default = "minimize" if axes[0].key.endswith(".max") else "maximize"
        sense = _choice(pt, "sense", "study.pareto", SENSES, default)
        combine = "one_at_a_time"

    bases = {a.key: base_value(spec, a.key, a.kind) for a in axes}
    points: list[Point] = []
    chains: list[list[int]] = []
    if combine == "one_at_a_time" or len(axes) == 1:
        for a in axes:
            chain = []
            for raw, b in zip(a.raw, a.base):
                inputs = dict(bases)
                inputs[a.key] = b
                chain.append(len(points))
                points.append(Point(len(points), a.key, len(chains), ((a.key, raw),), inputs))
            chains.append(chain)
    else:
        *outer, last = axes
        for combo in itertools.product(*(range(len(a.raw)) for a in outer)):
            chain = []
            for j in range(len(last.raw)):
                idx = list(combo) + [j]
                assign = tuple((a.key, a.raw[i]) for a, i in zip(axes, idx))
                inputs = {a.key: a.base[i] for a, i in zip(axes, idx)}
                chain.append(len(points))
                points.append(Point(len(points), "factorial", len(chains), assign, inputs))
            chains.append(chain)
    # validate every point spec now (no solve starts with a bad value), naming each bad value
    # once (a value of a one-at-a-time sweep is in one point; of a factorial one, in many)
    errors, seen, specs = [], set(), []
    for p in points:
        try:
            specs.append(point_spec(spec, p, axes))
        except SpecError as exc:
            if str(exc) not in seen:
                seen.add(str(exc))
                errors.append(exc)
    _raise_all(errors)
    # a one-at-a-time point that is the same spec as an earlier one (the base spec, where several
    # sweeps include their key's base value) was solved once per sweep (a review: points 2 and
    # 6 of a study, apart in the 11th digit): it is solved once, and the repeat copies that
    # record.  The same design inputs decide, compared field by field on the parsed specs (not
    # the swept keys' values alone: a review's errors.lateral.min sweep reads its base value as
    # +h, while the base spec's minimum is -h)
    same_as: dict[int, int] = {}
    if combine == "one_at_a_time" and len(axes) > 1:
        first: dict = {}
        for p, ps in zip(points, specs):
            here = tuple(sorted(p.inputs.items()))
            j = first.setdefault(here, p.index)
            if j != p.index and _same_design(specs[j], ps):
                same_as[p.index] = j
        chains = [[i for i in c if i not in same_as] for c in chains]
    chunks = []
    for chain in chains:
        for a, b in _split(len(chain), chunk):
            chunks.append(tuple(chain[a:b]))
    return Plan(mode=mode, combine=combine, axes=tuple(axes), points=tuple(points),
                chunks=tuple(c for c in chunks if c), chunk_size=chunk, sense=sense,
                n_grid=n_grid, study_hash=study_hash(spec, n_grid, points),
                notes=tuple(n for a in axes for n in a.notes), same_as=same_as)


def point_spec(base: Spec, point: Point | tuple, axes=None) -> Spec:
    """The spec of one point: the base spec with the point's values applied (re-validated)."""
    assign = point.assign if isinstance(point, Point) else point
    s = base
    for key, raw in assign:
        a = None if axes is None else next(a for a in axes if a.key == key)
        value = raw
        if a is not None and a.from_range and a.kind != "dimensionless":
            # a range point is a number in base units: say so, so that the spec's checks do
            # not take it for a number the user wrote without a unit
            value = f"{raw!r} {base_unit(a.kind)}"
        try:
            s = with_value(s, key, value)
        except SpecError as exc:
            where, show = key, True
            if a is not None:
                j = a.raw.index(raw)
                if a.from_range:
                    shown = (f"{raw:.6g} rad = {math.degrees(raw):.6g} deg" if a.kind == "angle"
                             else f"{raw:.6g} {base_unit(a.kind)}")
                    where, show = f"{a.path}.range (point {j}: {shown})", False
                else:
                    where = f"{a.path}.values[{j}]"
            err = SpecError(where, raw, f"gives an invalid spec at {exc.key}: {exc.rule}", exc.fix,
                            show_value=show)
            err.source = exc.source or base.source  # the study's spec file
            raise err from None
    return s
