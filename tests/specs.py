"""Spec texts shared by the tests: Whitney's (1982, sec. 6) peg, hole and friction."""

WHITNEY_PARTS = """\
[peg]
diameter = "0.4989 in"
[hole]
diameter = "0.5002 in"
chamfer_width = "2 mm"
chamfer_angle = "45 deg"
depth = "42 mm"
[contact]
friction = 0.1
"""

# the Draper Lab 4B RCC of the paper's experiment (sec. 6) and its machine limit
DRAPER_4B_SUPPORT = """\
[support]
lateral_stiffness = "7 N/mm"
angular_stiffness = "53000 N*mm/rad"
compliance_center = "45 mm"
[machine]
max_insertion_force = "100 N"
"""

FREE_SUPPORT = """\
[support]
lateral_stiffness = "2 N/mm"
angular_stiffness = {min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}
compliance_center = {min = "0 mm", max = "100 mm"}
[machine]
max_insertion_force = "100 N"
"""


def errors(lateral: str, angular: str) -> str:
    return f'[errors]\nlateral = "{lateral}"\nangular = "{angular}"\n'


# the support bounds of problems/design_paper.toml (all three free) and its machine limit
PAPER_BOUNDS = """\
[support]
lateral_stiffness = {min = "1 N/mm", max = "100 N/mm"}
angular_stiffness = {min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}
compliance_center = {min = "0 mm", max = "100 mm"}
[machine]
max_insertion_force = "100 N"
"""


def spec_toml(text: str):
    """The parsed spec of TOML text."""
    import tomllib

    from rcc_opt.spec import parse_spec

    return parse_spec(tomllib.loads(text))


def design_toml(text: str, **kw):
    """Design a spec given as TOML text (kw: design's keywords)."""
    from rcc_opt.design.solve import design

    return design(spec_toml(text), **kw)


def case_arrays(res) -> dict:
    """Every array of a CaseResults (its frame's and segments' too), by field name."""
    import dataclasses

    import numpy as np

    out = {}
    for f in dataclasses.fields(res):
        v = getattr(res, f.name)
        if dataclasses.is_dataclass(v):
            out.update({f"{f.name}.{g.name}": np.asarray(getattr(v, g.name))
                        for g in dataclasses.fields(v)})
        else:
            out[f.name] = np.asarray(v)
    return out


def assert_same_cases(a, b, label="") -> None:
    """Two CaseResults bitwise equal, every array of every field (NaN equal to NaN)."""
    import numpy as np

    x, y = case_arrays(a), case_arrays(b)
    assert x.keys() == y.keys()
    for k, v in x.items():
        assert v.shape == y[k].shape and np.array_equal(v, y[k], equal_nan=True), (label, k)


# a random spec (benchmarks/fuzz_design.py --rich, seed 1, case 29): a tilted payload sags the
# tip off the chamfer for a soft K_x, a stiff K_x wedges, K_theta is fixed.  It came out
# "failed" (certification violations) with an NLP objective of -3e12 N (t unbounded below
# when every scenario is blocked on the chamfer)
NO_SUPPORT_SPEC = """
name = "no_support"
[peg]
diameter = "39.228746645517575 mm"
[hole]
diameter = "39.297748749124366 mm"
chamfer_width = "2.542144616314223 mm"
chamfer_angle = "38.66449081699852 deg"
depth = "68.49720842903301 mm"
[contact]
friction = {min = 0.27862536275953714, max = 0.31841619495857754}
[errors]
lateral = "0.8763158532081265 mm"
angular = "0.28077970448451994 deg"
""" + PAPER_BOUNDS.replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}',
                          '"31585.63433893295 N*mm/rad"') + """\
[payload]
mass = "0.38379490752737305 kg"
com_distance = "23.054669176974404 mm"
orientation = "42.59231890842832 deg"
[objective]
minimize = "peak_insertion_force"
"""


# ------------------------------------------------------------------ the README's JSON schemas

def readme_schema(title: str):
    """The JSON schema block under the README's heading ``### `title` `` (e.g. "design.json"),
    parsed: an object is a dict key -> its schema (None for a plain value; a key marked ``?`` is
    listed in ``dict["?"]``, a set), a list [...] of one item is [item schema] ([] for ``...``)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    m = re.search(r"^### `" + re.escape(title) + r"`[^\n]*\n+```\n(.*?)\n```", text, re.S | re.M)
    assert m, f"the README has no schema block under ### `{title}`"
    toks = re.findall(r'"[^"]*"|\.\.\.|null|[{}\[\]:,|?]', m.group(1))
    pos = 0

    def peek():
        return toks[pos] if pos < len(toks) else None

    def take(expected=None):
        nonlocal pos
        t = toks[pos]
        assert expected is None or t == expected, f"README {title}: {expected} expected, {t} found"
        pos += 1
        return t

    def value():
        alts = [one()]
        while peek() == "|":
            take()
            alts.append(one())
        objs = [a for a in alts if isinstance(a, (dict, list))]
        return objs[0] if objs else None

    def one():
        t = take()
        if t == "{":
            return obj()
        if t == "[":
            items = []
            while peek() != "]":
                if peek() == ",":
                    take()
                    continue
                items.append(value())
            take("]")
            return [i for i in items if i is not None][:1]
        return None  # a string, null or ...

    def obj():
        d, optional = {}, set()
        while peek() != "}":
            t = take()
            if t == ",":
                continue
            key = t.strip('"')
            d[key] = None
            if peek() == "?":
                take()
                optional.add(key)
            if peek() == ":":
                take()
                d[key] = value()
        take("}")
        if optional:
            d["?"] = optional
        return d

    return value()


def schema_problems(doc, schema, path: str = "", extra: dict | None = None) -> list[str]:
    """Where ``doc`` (a JSON document) and a :func:`readme_schema` differ: keys missing from the
    document (unless marked ``?``) or not in the README (unless in ``extra``: path -> keys the
    README documents in its prose), recursively; [] when they agree."""
    extra = extra or {}
    out = []
    if isinstance(schema, dict) and isinstance(doc, dict):
        opt = schema.get("?", set())
        keys = set(schema) - {"?"}
        for k in sorted(keys - set(doc) - opt):
            out.append(f"{path or 'top level'}: {k!r} is in the README, not in the output")
        for k in sorted(set(doc) - keys - set(extra.get(path, ()))):
            out.append(f"{path or 'top level'}: {k!r} is in the output, not in the README")
        for k in keys & set(doc):
            out += schema_problems(doc[k], schema[k], f"{path}.{k}".lstrip("."), extra)
    elif isinstance(schema, list) and schema and isinstance(doc, list):
        for item in doc:
            out += schema_problems(item, schema[0], path + "[]", extra)
    return out


def widened_spec(spec, parameter: str, step: float):
    """The spec with its box grown as a sensitivity's step states it (by hand, from the TOML:
    both ends of a symmetric box, the upper one of an asymmetric; a fixed friction moves)."""
    import copy
    import math

    from rcc_opt.spec import parse_spec

    raw = copy.deepcopy(spec.raw)
    if parameter == "contact.friction.max":
        lo, hi = spec.friction.lo, spec.friction.hi
        raw["contact"]["friction"] = lo + step if lo == hi else {"min": lo, "max": hi + step}
        return parse_spec(raw)
    key, unit, h = (("lateral", "mm", step) if parameter == "errors.lateral"
                    else ("angular", "rad", math.radians(step)))
    rng = getattr(spec, f"{key}_error")
    lo = rng.lo - h if rng.lo == -rng.hi else rng.lo
    raw["errors"][key] = {"min": f"{lo!r} {unit}", "max": f"{rng.hi + h!r} {unit}"}
    return parse_spec(raw)


#: every file a design report writes (markdown, PDF and the markdown's figures; test_report.py
#: checks the list against a written report): the earlier runs the stale-file tests stage
DESIGN_REPORT_FILES = ("report.md", "report.pdf", "fig_error_box.png", "fig_history.png",
                       "fig_lifecycle.png", "fig_jamming.png")
#: every file an evaluate report writes (tests/test_report.py checks it as the design's)
EVALUATE_REPORT_FILES = ("report.md", "report.pdf", "fig_history.png", "fig_lifecycle.png",
                         "fig_jamming.png")
#: and a yield report (rcc_opt/study/report.py; tests/test_yield.py)
YIELD_REPORT_FILES = ("report.md", "report.pdf", "fig_yield_histogram.png")
