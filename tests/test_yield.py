"""Monte Carlo yield: 1 inside the certified box, falling with the spread; Wilson interval; CLI."""
import json
import tomllib

import numpy as np
import pytest

from rcc_opt.cli import main
from rcc_opt.design.solve import design
from rcc_opt.spec import SpecError, parse_spec
from rcc_opt.study.mc import estimate_yield, wilson
from specs import FREE_SUPPORT, WHITNEY_PARTS, errors

BASE = ('name = "yield_test"\n' + WHITNEY_PARTS + errors("1.0 mm", "0.3 deg")
        + FREE_SUPPORT)


def spec_with(dist=None, **support):
    raw = tomllib.loads(BASE)
    if dist is not None:
        raw["errors"]["distribution"] = dist
    for k, v in support.items():
        raw["support"][k] = v
    return parse_spec(raw)


@pytest.fixture(scope="module")
def designed():
    r = design(spec_with())
    assert r.status == "optimal", r.message
    return r.support


def test_wilson():
    lo, hi = wilson(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)
    lo, hi = wilson(100, 100)
    assert hi == 1.0 and lo == pytest.approx(0.963, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0


def test_yield_is_one_inside_the_certified_box(designed):
    res = estimate_yield(spec_with({"kind": "uniform"}), samples=20000, seed=1, support=designed,
                         figure=False)
    y = res.doc["yield"]
    assert y["fraction"] == 1.0 and y["successes"] == 20000
    assert y["ci95"][1] == 1.0 and y["ci95"][0] > 0.999
    pk = res.doc["peak_contact_force_N"]
    assert pk["n"] == 20000 and pk["p50"] <= pk["p95"] <= pk["p99"] <= pk["max"]


def test_samples_inside_the_box_stay_under_the_certified_worst_case():
    """Normal draws leave the box; those inside it (the certified region) never exceed the
    certified worst-case peak contact force, those outside may.  Uniform draws are all inside."""
    s = spec_with({"kind": "normal", "lateral_sigma": "0.8 mm", "angular_sigma": "0.2 deg"})
    r = design(s)
    assert r.status == "optimal" and s.objective == "peak_contact_force"
    doc = estimate_yield(s, samples=20000, seed=5, designed=r, figure=False).doc
    box = doc["inside_box"]
    le, ae = s.lateral_error, s.angular_error
    # independent count: both errors inside their intervals (friction and diameters fixed here)
    assert s.friction.fixed and s.peg_diameter.fixed and s.hole_diameter.fixed
    from rcc_opt.study.mc import sample

    sc = sample(s, 20000, 5)[0]
    expect = np.mean((sc.eps0 >= le.lo) & (sc.eps0 <= le.hi) & (sc.theta0 >= ae.lo)
                     & (sc.theta0 <= ae.hi))
    assert box["fraction"] == pytest.approx(expect, abs=1e-12) and 0.3 < box["fraction"] < 0.95
    assert box["peak_contact_force_max_N"] <= r.objective * (1 + 1e-6)
    assert doc["peak_contact_force_N"]["max"] >= box["peak_contact_force_max_N"]
    u = estimate_yield(spec_with({"kind": "uniform"}), samples=2000, seed=1, designed=None,
                       support=r.support, figure=False).doc["inside_box"]
    assert u["fraction"] == 1.0
    # the histogram marks both, so the reader sees the certificate against the samples
    fig = estimate_yield(s, samples=20000, seed=5, designed=r).figure
    lines = {ln.get_label().split(" = ")[0]: ln.get_xdata()[0] for ln in fig.axes[0].get_lines()}
    assert lines["certified worst case"] == r.objective
    assert lines["largest inside the error box"] == box["peak_contact_force_max_N"]
    fixed = estimate_yield(s, samples=2000, seed=5, support=r.support).figure
    labels = [ln.get_label() for ln in fixed.axes[0].get_lines()]
    assert not any(x.startswith("certified") for x in labels)  # no design: nothing certified


def test_inside_box_counts_friction_and_diameter_bands(designed):
    """With a friction interval and diameter bands, inside means all five draws in their ranges
    (a count that checked the errors alone would call 0.886 of yield_paper-like draws inside)."""
    from rcc_opt.study.mc import sample

    raw = tomllib.loads(BASE)
    raw["contact"]["friction"] = {"min": 0.08, "max": 0.12}
    raw["peg"]["diameter"] = {"min": "12.668 mm", "max": "12.676 mm"}
    raw["hole"]["diameter"] = {"min": "12.701 mm", "max": "12.709 mm"}
    raw["errors"]["distribution"] = {"kind": "normal", "lateral_sigma": "0.6 mm",
                                     "angular_sigma": "0.06 deg", "friction_sigma": 0.02}
    s = parse_spec(raw)
    doc = estimate_yield(s, samples=20000, seed=7, support=designed, figure=False).doc
    sc = sample(s, 20000, 7)[0]

    def inside(x, iv, f=1.0):
        return (x >= iv.lo * f) & (x <= iv.hi * f)

    errors_only = inside(sc.eps0, s.lateral_error) & inside(sc.theta0, s.angular_error)
    all5 = (errors_only & inside(sc.mu, s.friction) & inside(sc.r, s.peg_diameter, 0.5)
            & inside(sc.R, s.hole_diameter, 0.5))
    assert doc["inside_box"]["fraction"] == pytest.approx(all5.mean(), abs=1e-12)
    assert all5.mean() < errors_only.mean() - 0.05  # the friction draws leave the interval
    u = dict(raw, errors=dict(raw["errors"], distribution={"kind": "uniform"}))
    assert estimate_yield(parse_spec(u), samples=5000, seed=1, support=designed,
                          figure=False).doc["inside_box"]["fraction"] == 1.0


def test_yield_falls_as_sigma_grows(designed):
    ys = []
    for lat, ang in [("0.2 mm", "0.05 deg"), ("0.8 mm", "0.3 deg"), ("1.6 mm", "0.8 deg"),
                     ("3 mm", "1.5 deg")]:
        s = spec_with({"kind": "normal", "lateral_sigma": lat, "angular_sigma": ang})
        ys.append(estimate_yield(s, samples=20000, seed=2, support=designed,
                                 figure=False).doc["yield"]["fraction"])
    assert ys[0] > 0.999
    assert all(b <= a for a, b in zip(ys, ys[1:])), ys
    assert ys[-1] < 0.9 * ys[0], ys


def test_samples_are_reproducible(designed):
    s = spec_with({"kind": "normal", "lateral_sigma": "1 mm", "angular_sigma": "0.5 deg",
                   "friction_sigma": 0.03, "clearance_sigma": "5 um"})
    a = estimate_yield(s, samples=5000, seed=3, support=designed, figure=False).doc
    b = estimate_yield(s, samples=5000, seed=3, support=designed, figure=False).doc
    c = estimate_yield(s, samples=5000, seed=4, support=designed, figure=False).doc
    assert a == b and a["yield"] != c["yield"]


def test_cli_yield_fixed_support(tmp_path, capsys):
    p = tmp_path / "fixed.toml"
    p.write_text(BASE.replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}', '"53000 N*mm/rad"')
                 .replace('{min = "0 mm", max = "100 mm"}', '"45 mm"')
                 + '[errors.distribution]\nkind = "normal"\nlateral_sigma = "0.5 mm"\n'
                   'angular_sigma = "0.2 deg"\n')
    out = tmp_path / "out"
    assert main(["yield", str(p), "--samples", "2000", "--seed", "5", "--out", str(out),
                 "--format", "md"]) == 0
    doc = json.loads((out / "yield.json").read_text())
    assert doc["samples"] == 2000 and doc["seed"] == 5 and doc["support_source"] == "the spec's"
    assert 0 <= doc["yield"]["ci95"][0] <= doc["yield"]["fraction"] <= doc["yield"]["ci95"][1] <= 1
    assert sum(doc["histogram"]["counts"]) == doc["peak_contact_force_N"]["n"]
    assert (out / "report.md").exists() and (out / "fig_yield_histogram.png").exists()
    assert "yield" in capsys.readouterr().out


def test_cli_yield_bad_samples(tmp_path, capsys):
    assert main(["yield", "--samples", "0", "--out", str(tmp_path)]) == 2
    # 10^12 samples ran out of memory with a numpy traceback (exit 1)
    assert main(["yield", "--samples", "1000000000000", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--samples = 1000000000000: must be 1 to 2000000" in err and "fix:" in err
    assert not (tmp_path / "o").exists()


def test_negative_seed_is_a_clear_error_not_a_traceback(tmp_path, capsys):
    """numpy's generators refuse negative seeds; the CLI and the API say so by name."""
    out = tmp_path / "out"
    assert main(["yield", "--seed", "-1", "--samples", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--seed = -1" in err and "non-negative" in err and "fix" in err
    assert not out.exists()
    with pytest.raises(SpecError, match="--seed"):
        estimate_yield(spec_with(), samples=10, seed=-3)


def test_report_command_adds_the_yield_of_a_spec_with_a_distribution(tmp_path):
    """`report` on a spec with [errors.distribution]: the evaluation or design report and, in
    yield/, the same yield.json the yield command writes (default samples and seed)."""
    p = tmp_path / "fixed_dist.toml"
    p.write_text(BASE.replace('name = "yield_test"', 'name = "fixed_dist"')
                 .replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}', '"53000 N*mm/rad"')
                 .replace('{min = "0 mm", max = "100 mm"}', '"45 mm"')
                 + '[errors.distribution]\nkind = "uniform"\n')
    assert main(["report", str(p), "--out", str(tmp_path / "rep"), "--format", "md"]) == 0
    rep = tmp_path / "rep" / "fixed_dist"
    assert (rep / "evaluation.json").exists() and (rep / "report.md").exists()
    doc = json.loads((rep / "yield" / "yield.json").read_text())
    assert main(["yield", str(p), "--out", str(tmp_path / "y"), "--format", "none"]) == 0
    again = json.loads((tmp_path / "y" / "yield.json").read_text())
    assert doc["yield"] == again["yield"] and doc["samples"] == 100000
    assert (rep / "yield" / "report.md").exists()


def test_report_yield_of_a_designed_spec_names_the_design(tmp_path):
    p = tmp_path / "designed_dist.toml"
    p.write_text(BASE.replace('name = "yield_test"', 'name = "designed_dist"')
                 + '[errors.distribution]\nkind = "uniform"\n')
    assert main(["report", str(p), "--out", str(tmp_path / "rep"), "--format", "none"]) == 0
    rep = tmp_path / "rep" / "designed_dist"
    design_doc = json.loads((rep / "design.json").read_text())
    doc = json.loads((rep / "yield" / "yield.json").read_text())
    assert doc["support_source"] == "the robust design of the spec"
    assert doc["design"]["status"] == "optimal"
    assert doc["support"] == design_doc["support"]


def test_a_clearance_draw_of_interference_fails_with_a_note(designed):
    """clearance ~ N(mean, sigma): a draw <= 0 (the peg bigger than the hole) was clipped to
    1e-6 of the diameter and inserted (a review saw a 2356 N peak); it fails, as in the
    uniform branch, with the same note."""
    from rcc_opt.study.mc import sample

    s = spec_with({"kind": "normal", "lateral_sigma": "0.2 mm", "angular_sigma": "0.02 deg",
                   "clearance_sigma": "15 um"})  # mean clearance 33 um: about 1.4 % <= 0
    sc, _, notes = sample(s, 20000, 1)
    bad = int((sc.R <= sc.r).sum())
    assert 100 < bad < 600
    assert f"{bad} samples had no clearance (hole <= peg) and count as failures" in notes
    doc = estimate_yield(s, samples=20000, seed=1, support=designed, figure=False).doc
    assert doc["yield"]["fraction"] <= 1 - bad / 20000
    assert doc["peak_contact_force_N"]["n"] <= 20000 - bad
    # counted as their own failure, not as a chamfer missed (a review found 2719 of 2729)
    assert doc["failures"]["no_clearance"] == bad / 20000
    assert doc["failures"]["chamfer_not_crossed"] < 0.2 * bad / 20000
