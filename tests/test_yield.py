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
    printed = capsys.readouterr().out
    assert "yield" in printed
    # the failure counts may overlap, and the console says so
    assert ("failures (count, fraction; a sample that crosses the chamfer can count in "
            "several): ") in printed, printed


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


def test_report_command_adds_the_yield_of_a_spec_with_a_distribution(tmp_path, capsys):
    """`report` on a spec with [errors.distribution]: the evaluation or design report and, in
    yield/, the same yield.json the yield command writes (default samples and seed); it prints
    the yield line `yield` prints (it printed only "Monte Carlo yield") and counts every file."""
    from rcc_opt.study.mc import yield_line

    p = tmp_path / "fixed_dist.toml"
    p.write_text(BASE.replace('name = "yield_test"', 'name = "fixed_dist"')
                 .replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}', '"53000 N*mm/rad"')
                 .replace('{min = "0 mm", max = "100 mm"}', '"45 mm"')
                 + '[errors.distribution]\nkind = "uniform"\n')
    assert main(["report", str(p), "--out", str(tmp_path / "rep"), "--format", "md"]) == 0
    rep = tmp_path / "rep" / "fixed_dist"
    assert (rep / "evaluation.json").exists() and (rep / "report.md").exists()
    doc = json.loads((rep / "yield" / "yield.json").read_text())
    cap = capsys.readouterr()
    assert f"fixed_dist: {yield_line(doc)}" in cap.err.splitlines(), cap.err
    n = sum(1 for f in (tmp_path / "rep").rglob("*") if f.is_file())
    assert f"wrote {n} files under" in cap.out, (n, cap.out)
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


CLEARANCE_SIGMA = {"kind": "normal", "lateral_sigma": "0.6 mm", "angular_sigma": "0.2 deg",
                   "clearance_sigma": "5 um"}


def test_clearance_sigma_around_fixed_diameters_is_inside_at_least_the_nominal_clearance():
    """clearance_sigma with fixed peg and hole diameters draws the hole around the fixed one,
    so no sample had exactly the certified diameters: inside_box.fraction was 0 (of 20000) and
    the check on the certificate said nothing.  Inside now means the errors and friction in
    range and at least the certified (nominal) clearance; the samples with more clearance are
    each checked against the same sample at the nominal clearance."""
    from rcc_opt.study.mc import sample

    s = spec_with(CLEARANCE_SIGMA)
    assert s.peg_diameter.fixed and s.hole_diameter.fixed and s.friction.fixed
    r = design(s)
    assert r.status == "optimal" and s.objective == "peak_contact_force"
    doc = estimate_yield(s, samples=20000, seed=5, designed=r, figure=False).doc
    box = doc["inside_box"]
    sc = sample(s, 20000, 5)[0]
    le, ae, R0 = s.lateral_error, s.angular_error, s.hole_diameter.lo / 2
    errs = (sc.eps0 >= le.lo) & (sc.eps0 <= le.hi) & (sc.theta0 >= ae.lo) & (sc.theta0 <= ae.hi)
    expect = errs & (sc.R >= R0)
    assert box["fraction"] == pytest.approx(expect.mean(), abs=1e-12)
    assert 0.2 < box["fraction"] < 0.6 and box["fraction"] < errs.mean() - 0.1
    assert box["clearance_rule"] == "at_least_nominal"
    chk = box["clearance_check"]
    assert chk["nominal_clearance_mm"] == pytest.approx(0.5002 * 25.4 - 0.4989 * 25.4)
    assert chk["hole_diameter_mm"] == s.hole_diameter.lo
    assert chk["fraction_less_clearance"] == pytest.approx((errs & ~(sc.R >= R0)).mean(), abs=1e-12)
    assert chk["n_raised"] == 0 and chk["n_compared"] == box["n_crossed"] > 1000
    assert chk["max_raise_N"] <= 0
    # the check on the certificate now has samples, and they stay under the certified worst case
    assert box["peak_contact_force_max_N"] <= r.objective * (1 + 1e-6)
    note = [n for n in doc["notes"] if "nominal diametral clearance" in n]
    assert len(note) == 1 and "certified at the nominal diametral clearance 0.03302 mm only" in note[0]
    assert f"each of the {chk['n_compared']} inside samples with more clearance" in note[0]
    # a fixed hole with a peg band (the peg at its mean): the same rule, not 0 % either
    raw = tomllib.loads(BASE)
    raw["peg"]["diameter"] = {"min": "12.668 mm", "max": "12.676 mm"}
    raw["errors"]["distribution"] = CLEARANCE_SIGMA
    b = estimate_yield(parse_spec(raw), samples=5000, seed=5, support=r.support, figure=False).doc
    assert b["inside_box"]["clearance_rule"] == "at_least_nominal"
    assert 0.2 < b["inside_box"]["fraction"] < 0.6
    # a given support (nothing certified), the clearance with the peg at its mean 12.672 mm
    assert any("support is meant for that hole only (the nominal diametral clearance 0.03308 mm "
               "with the peg at its mean)" in n for n in b["notes"])


def test_clearance_sigma_with_a_hole_band_keeps_the_band_rule(designed):
    """A hole band: the drawn hole is checked against its band, as before (values unchanged);
    the added keys say so."""
    from rcc_opt.study.mc import sample

    raw = tomllib.loads(BASE)
    raw["hole"]["diameter"] = {"min": "12.701 mm", "max": "12.709 mm"}
    raw["errors"]["distribution"] = CLEARANCE_SIGMA
    s = parse_spec(raw)
    box = estimate_yield(s, samples=5000, seed=2, support=designed, figure=False).doc["inside_box"]
    sc = sample(s, 5000, 2)[0]
    le, ae, h = s.lateral_error, s.angular_error, s.hole_diameter
    expect = ((sc.eps0 >= le.lo) & (sc.eps0 <= le.hi) & (sc.theta0 >= ae.lo) & (sc.theta0 <= ae.hi)
              & (sc.R >= h.lo / 2) & (sc.R <= h.hi / 2))
    assert box["fraction"] == pytest.approx(expect.mean(), abs=1e-12)
    assert box["clearance_rule"] == "bands" and box["clearance_check"] is None


def test_more_clearance_never_raises_the_peak_contact_force():
    """What the at-least-nominal rule rests on: with the peg unchanged, a larger hole never
    raises a case's peak contact force nor makes a crossing case miss the chamfer or fail, over
    supports, errors and friction well beyond the catalogue's (the chamfer crossing is shorter
    with the same force at each depth; one-point and line contact deflect the support with
    eps0' = eps0 - cR; in two-point contact d(l f1)/dcR <= 0 wherever f2 >= 0 and the model is
    valid, K_theta > K_x (mu r)^2 / 4)."""
    from rcc_opt.model.cases import evaluate_cases

    rng = np.random.default_rng(11)
    n = 100000
    r, R0 = 0.4989 * 12.7, 0.5002 * 12.7
    k = dict(Kx=10 ** rng.uniform(-1, 3, n), Kt=10 ** rng.uniform(2, 7, n),
             Lg=rng.uniform(0, 100, n), eps0=rng.uniform(-2, 2, n),
             theta0=rng.uniform(-0.03, 0.03, n), mu=rng.uniform(0.05, 0.25, n))

    def run(R):
        return evaluate_cases(r=r, R=R, chamfer_width=2.0, chamfer_angle=np.pi / 4, depth=42.0,
                              max_insertion_force=100.0, **k)

    a, b = run(R0), run(r + rng.uniform(1, 5, n) * (R0 - r))
    m = a.chamfer_crossed & a.model_valid & b.model_valid
    assert m.sum() > 0.5 * n
    assert not np.any(a.chamfer_crossed & ~b.chamfer_crossed)
    assert not np.any(a.success() & ~b.success())
    fa, fb = a.peak_contact_force[m], b.peak_contact_force[m]
    assert np.all(fb <= fa * (1 + 1e-9) + 1e-12), np.max(fb - fa)


def fixed_support_toml(name="fixed_cs"):
    return (BASE.replace('name = "yield_test"', f'name = "{name}"')
            .replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}', '"53000 N*mm/rad"')
            .replace('{min = "0 mm", max = "100 mm"}', '"45 mm"')
            + '[errors.distribution]\nkind = "normal"\nlateral_sigma = "0.6 mm"\n'
              'angular_sigma = "0.2 deg"\nclearance_sigma = "5 um"\n')


def test_cli_json_and_report_agree_on_the_clearance_rule(tmp_path, capsys):
    """The console line, yield.json and the report say that inside means at least the
    nominal clearance, and the note why (a fixed support: 'meant for', nothing certified)."""
    p = tmp_path / "fixed_cs.toml"
    p.write_text(fixed_support_toml())
    out = tmp_path / "out"
    assert main(["yield", str(p), "--samples", "5000", "--seed", "3", "--out", str(out),
                 "--format", "md"]) == 0
    text = capsys.readouterr().out
    doc = json.loads((out / "yield.json").read_text())
    box = doc["inside_box"]
    assert box["clearance_rule"] == "at_least_nominal" and box["fraction"] > 0.2
    from rcc_opt.report.fmt import num

    assert (f"inside the spec's box and ranges, clearance at least the nominal 0.03302 mm (see "
            f"the note): {num(100 * box['fraction'], 4)} % of the samples, peak contact force "
            f"max {num(box['peak_contact_force_max_N'], 4)} N\n") in text
    note = [n for n in doc["notes"] if "nominal diametral clearance" in n]
    assert len(note) == 1 and "meant for the nominal diametral clearance 0.03302 mm only" in note[0]
    assert f"note: {note[0]}" in text
    md = (out / "report.md").read_text().replace("\\_", "_")
    # the friction is fixed here: "its friction", not "its friction range"
    assert "its friction with at least the nominal diametral clearance of 0.03302 mm" in md
    assert "the hole diameter is fixed, so the support is meant for that clearance only" in md
    assert f"checked on each of the {box['clearance_check']['n_compared']} inside samples" in md
    assert "Note: " + note[0] in md
    assert "the hole checked against its own band" not in md


def test_a_raised_clearance_check_is_reported_not_hidden(tmp_path, capsys, monkeypatch):
    """Were a sample with more clearance above its peak at the nominal clearance, the console,
    the note and the report would say so instead of claiming the check passed."""
    import rcc_opt.study.mc as mc

    real = mc._clearance_check

    def raised(*a, **k):
        return dict(real(*a, **k), n_raised=3, max_raise_N=0.25)

    monkeypatch.setattr(mc, "_clearance_check", raised)
    p = tmp_path / "fixed_cs.toml"
    p.write_text(fixed_support_toml())
    out = tmp_path / "out"
    assert main(["yield", str(p), "--samples", "2000", "--out", str(out), "--format", "md"]) == 0
    text = capsys.readouterr().out
    doc = json.loads((out / "yield.json").read_text())
    n = doc["inside_box"]["clearance_check"]["n_compared"]
    assert "; 3 of them above their peak at the nominal clearance" in text
    note = [x for x in doc["notes"] if "nominal diametral clearance" in x][0]
    assert f"3 of the {n} inside samples with more clearance had a higher" in note
    assert "0.25 N" in note and "checked here: each" not in note
    md = (out / "report.md").read_text().replace("\\_", "_")
    assert f"but 3 of the {n} inside samples with more clearance have a higher peak" in md
    assert "was checked on each" not in md


def test_friction_sigma_around_a_fixed_friction_says_the_box_check_has_no_samples(designed):
    """friction_sigma around a fixed friction: no sample has the certified friction, so
    inside_box had 0 samples and the console said nothing about it.  Friction has no side that
    could count as covered (the peak is not monotone in it, below), so a note says why and how
    to get the check (a friction range)."""
    from rcc_opt.study.mc import FRICTION_NOTE

    s = spec_with({"kind": "normal", "lateral_sigma": "0.4 mm", "angular_sigma": "0.1 deg",
                   "friction_sigma": 0.02})
    assert s.friction.fixed
    doc = estimate_yield(s, samples=4000, seed=1, support=designed, figure=False).doc
    assert doc["inside_box"]["fraction"] == 0.0 and doc["inside_box"]["n_crossed"] == 0
    assert FRICTION_NOTE.format(mu=s.friction.lo) in doc["notes"]
    # a friction range: the band rule counts samples inside, and no such note
    raw = tomllib.loads(BASE)
    raw["contact"]["friction"] = {"min": 0.08, "max": 0.12}
    raw["errors"]["distribution"] = {"kind": "normal", "lateral_sigma": "0.4 mm",
                                     "angular_sigma": "0.1 deg", "friction_sigma": 0.02}
    band = estimate_yield(parse_spec(raw), samples=4000, seed=1, support=designed,
                          figure=False).doc
    assert band["inside_box"]["fraction"] > 0.3
    assert not any("friction_sigma draws it" in n for n in band["notes"])


def test_the_peak_contact_force_is_not_monotone_in_friction():
    """The claim behind FRICTION_NOTE (and the README's figures): design_paper's support at its
    worst case (eps0 = -1.4 mm, theta0 = -0.1 deg) peaks at 2.134 N with mu = 0.02, 2.058 N at
    0.1 and 2.690 N at 0.3."""
    from pathlib import Path

    from rcc_opt.design.problem import Scenarios, build_problem
    from rcc_opt.spec import load_spec

    pb = build_problem(load_spec(Path(__file__).resolve().parents[1] / "problems"
                                 / "design_paper.toml"))
    mu = np.array([0.02, 0.1, 0.3])
    r, R = 0.4989 * 25.4 / 2, 0.5002 * 25.4 / 2
    res = pb.evaluate({"Kx": 1.0, "Kt": 5000.0, "Lg": 21.068},
                      Scenarios(np.full(3, -1.4), np.full(3, -np.radians(0.1)), mu,
                                np.full(3, r), np.full(3, R)))
    f = res.peak_contact_force
    assert f == pytest.approx([2.134, 2.058, 2.690], abs=6e-4)
    assert f[0] > f[1] * 1.03 and f[2] > f[1] * 1.3


def test_a_clearance_check_with_nothing_to_compare_says_so(designed):
    """friction_sigma around a fixed friction and clearance_sigma around a fixed hole: no
    sample is inside, so the clearance check compared none; the note said "each of the 0
    inside samples ... had a peak contact force no higher" and the console "none crossing the
    chamfer" (a review: 99.94 % crossed)."""
    from rcc_opt.study.mc import clearance_note

    s = spec_with({"kind": "normal", "lateral_sigma": "0.4 mm", "angular_sigma": "0.1 deg",
                   "friction_sigma": 0.02, "clearance_sigma": "5 um"})
    doc = estimate_yield(s, samples=3000, seed=1, support=designed, figure=False).doc
    chk = doc["inside_box"]["clearance_check"]
    assert doc["inside_box"]["fraction"] == 0.0 and chk["n_compared"] == 0
    note = clearance_note(chk, certified=False)
    assert note.endswith("nothing to check here") and "each of the 0" not in note
    assert note in doc["notes"]


UNCONVERGED = "the exchange loop did not converge; the design is certified but not proven optimal"


@pytest.fixture(scope="module")
def failed_designs():
    """A designed result made "failed" two ways: certified but not converged (its support is
    rated), and with a violated box margin (nothing to rate)."""
    from dataclasses import replace

    r = design(spec_with({"kind": "uniform"}))
    assert r.status == "optimal" and r.certified, r.message
    unconverged = replace(r, status="failed", message=UNCONVERGED)
    margins = dict(r.worst.margins)
    margins["no_wedging"] = (-0.5, 0)
    violating = replace(unconverged, message="certification found violations: no_wedging by 0.5 mm",
                        worst=replace(r.worst, margins=margins))
    assert unconverged.certified and not violating.certified
    return r, unconverged, violating


def test_a_certified_design_not_proven_optimal_is_sampled_and_says_so(failed_designs):
    from rcc_opt.study.mc import DesignUnavailable

    r, unconverged, violating = failed_designs
    s = spec_with({"kind": "uniform"})
    ok = estimate_yield(s, samples=2000, seed=1, designed=r, figure=False).doc
    doc = estimate_yield(s, samples=2000, seed=1, designed=unconverged, figure=False).doc
    assert doc["support_source"] == "the certified design of the spec, not proven optimal"
    assert doc["design"] == {"status": "failed", "objective": r.objective, "message": UNCONVERGED}
    assert ok["support_source"] == "the robust design of the spec"
    assert doc["support"] == ok["support"] and doc["yield"] == ok["yield"]
    with pytest.raises(DesignUnavailable) as exc:
        estimate_yield(s, samples=2000, seed=1, designed=violating, figure=False)
    assert exc.value.status == "failed" and "no_wedging" in exc.value.message


def test_cli_yield_and_report_of_failed_designs(tmp_path, capsys, monkeypatch, failed_designs):
    import rcc_opt.design.solve as solve

    _, unconverged, violating = failed_designs
    p = tmp_path / "failed_dist.toml"
    p.write_text(BASE.replace('name = "yield_test"', 'name = "failed_dist"')
                 + '[errors.distribution]\nkind = "uniform"\n')
    monkeypatch.setattr(solve, "design", lambda *a, **k: violating)
    assert main(["yield", str(p), "--samples", "500", "--out", str(tmp_path / "v"),
                 "--format", "none"]) == 4
    out = capsys.readouterr().out
    assert "failed_dist: no support to sample: design failed - certification found" in out, out
    assert not (tmp_path / "v").exists() or not any((tmp_path / "v").iterdir())
    # an earlier yield's files there, of another support, are removed (as `report` does)
    (tmp_path / "v").mkdir(exist_ok=True)
    (tmp_path / "v" / "yield.json").write_text("{}")
    (tmp_path / "v" / "report.md").write_text("earlier")
    from rcc_opt.io import REPORT_MANIFEST  # what the earlier yield's report recorded

    (tmp_path / "v" / REPORT_MANIFEST).write_text('{"command": "yield", "files": ["report.md"]}')
    (tmp_path / "v" / "mine.txt").write_text("mine")
    assert main(["yield", str(p), "--samples", "500", "--out", str(tmp_path / "v"),
                 "--format", "none"]) == 4
    assert sorted(f.name for f in (tmp_path / "v").iterdir()) == ["mine.txt"]
    assert "the yield files of an earlier run in" in capsys.readouterr().err
    assert main(["report", str(p), "--out", str(tmp_path / "rv"), "--format", "none"]) == 0
    assert "failed_dist: no yield (the design is failed, not certified)" in capsys.readouterr().err
    assert not (tmp_path / "rv" / "failed_dist" / "yield").exists()

    monkeypatch.setattr(solve, "design", lambda *a, **k: unconverged)
    assert main(["yield", str(p), "--samples", "500", "--out", str(tmp_path / "u"),
                 "--format", "none"]) == 0
    doc = json.loads((tmp_path / "u" / "yield.json").read_text())
    assert doc["support_source"] == "the certified design of the spec, not proven optimal"
    assert "support (the certified design of the spec, not proven optimal)" in capsys.readouterr().out
    assert main(["report", str(p), "--out", str(tmp_path / "ru"), "--format", "none"]) == 0
    rep = json.loads((tmp_path / "ru" / "failed_dist" / "yield" / "yield.json").read_text())
    assert rep["design"]["status"] == "failed" and rep["support"] == doc["support"]


def test_yield_report_files_are_the_listed_ones(designed, tmp_path):
    """YIELD_REPORT_FILES (the staged earlier yield of the stale-file tests) is what a yield report
    writes."""
    from specs import YIELD_REPORT_FILES
    from rcc_opt.study.report import write_yield_report

    s = spec_with({"kind": "uniform"})
    res = estimate_yield(s, samples=2000, seed=1, support=designed)
    paths = write_yield_report(s, res.doc, res.figure, tmp_path, ("md", "pdf"))
    assert {p.name for p in paths} == set(YIELD_REPORT_FILES)


def test_failure_fractions_overlap_and_the_report_says_so(designed):
    """wedging, jamming and model_invalid count crossed samples and can overlap (a review
    added 42 + 56 + 14 failures against 101 failed samples); chamfer_not_crossed and
    no_clearance exclude them: the fractions add up to at least 1 - yield, and the report's
    table caption says why they can exceed it."""
    from rcc_opt.study.mc import sample
    from rcc_opt.study.report import yield_document
    from rcc_opt.report.doc import Table
    from rcc_opt.design.problem import build_problem

    s = spec_with({"kind": "normal", "lateral_sigma": "3 mm", "angular_sigma": "1.5 deg"})
    doc = estimate_yield(s, samples=20000, seed=2, support=designed, figure=False).doc
    f, y = doc["failures"], doc["yield"]["fraction"]
    # independently: the failed samples, each counted once
    sc = sample(s, 20000, 2)[0]
    res = build_problem(s).evaluate(designed, sc)
    crossed = res.chamfer_crossed & (sc.R > sc.r)
    once = np.mean(~(sc.R > sc.r)) + np.mean((sc.R > sc.r) & ~res.chamfer_crossed) + np.mean(
        crossed & (res.wedging | res.jamming | ~res.model_valid))
    assert once == pytest.approx(1 - y, abs=1e-12)
    total = sum(f.values())
    assert total >= 1 - y - 1e-12
    count = res.wedging.astype(int) + res.jamming + ~res.model_valid  # failures per sample
    extra = np.mean(np.where(crossed, np.maximum(count - 1, 0), 0))
    assert extra > 0 and total == pytest.approx(1 - y + extra, abs=1e-12), (extra, f)
    cap = next(b.caption for b in yield_document(s, doc, None) if isinstance(b, Table)
               and b.caption.startswith("Yield and failures"))
    assert "may add up to more than 1 - yield" in cap
