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
