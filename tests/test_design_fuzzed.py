"""Random specs on which the design once failed (benchmarks/fuzz_design.py --rich), one per fix.

Each test names the seed and case that exposed the defect, what went wrong and checks the
design now ends as it must; where it claims a status the test checks it independently (a
support grid over the box) rather than trusting the search."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

from rcc_opt.design.problem import RobustProblem
from rcc_opt.design.solve import design
from rcc_opt.design.screen import robust_value, support_grid
from rcc_opt.design.worst import certify, violated
from specs import FREE_SUPPORT, PAPER_BOUNDS, WHITNEY_PARTS, design_toml


def grid_best(problem, n: int, n_box: int = 9):
    """Least worst objective over the feasible points of an n-per-axis support grid, judged on an
    n_box x n_box grid of the box (a subset of the certification's scenarios, so a lower bound on
    each grid support's certified value), and how many grid supports are feasible there."""
    sup, sc = support_grid(problem, n), problem.grid_scenarios(n_box)
    parts = [robust_value(problem, {v: a[i:i + 500] for v, a in sup.items()}, sc)
             for i in range(0, len(sup["Kx"]), 500)]
    w, m = (np.concatenate([p[k] for p in parts]) for k in (0, 1))
    ok = m >= 0
    return (float(w[ok].min()) if ok.any() else None), int(ok.sum())


# rich seed 3, case 72: the force-direction limit binds (L_g <= r (2 mu + cot phi), [69]); IPOPT
# met its row to its tolerance, 1.1e-9 rad over, the certification called that a violation and
# the exchange loop solved the same NLP 15 times per run (19.6 s) before reporting "failed"
DIRECTION_SPEC = """
name = "force_direction_binds"
[peg]
diameter = {min = "6.906849339567307 mm", max = "6.90739406911184 mm"}
[hole]
diameter = {min = "6.911376152070247 mm", max = "6.91192088161478 mm"}
chamfer_width = "0.965561433428918 mm"
chamfer_angle = "56.4544578647236 deg"
depth = "8.706688928343645 mm"
[contact]
friction = {min = 0.11478523643947582, max = 0.33414730055039793}
[errors]
lateral = {min = "-0.243339215389884 mm", max = "0.35997057779374075 mm"}
angular = {min = "-0.016910024141293636 deg", max = "0.01504688185791929 deg"}
""" + PAPER_BOUNDS + """\
force_direction_error = "7.134725958036375 deg"
[payload]
mass = "0.08616991369915944 kg"
com_distance = "45.60701615097986 mm"
orientation = "119.3525444232316 deg"
[limits]
max_contact_force = "22.6092844779333 N"
"""


def test_binding_force_direction_limit_is_met_exactly():
    r = design_toml(DIRECTION_SPEC)
    assert r.status == "optimal", r.message
    lmax = r.problem.lg_max_force_direction
    assert r.support["Lg"] <= lmax
    assert r.support["Lg"] == pytest.approx(lmax, rel=1e-6)  # it binds
    assert r.worst.margins["force_direction"][0] >= 0
    best, n = grid_best(r.problem, 12)
    assert n > 0 and r.objective <= best * (1 + 1e-6)


def test_exchange_loop_stops_when_a_solve_returns_its_own_start(monkeypatch):
    """A violation no scenario can fix (here: the NLP's force-direction bound moved 1e-6 above
    the true one) makes every solve return its start; the loop stops instead of repeating it:
    no run solves the same NLP (start, scenarios, trust radius) to the same answer three times
    in a row.  (The answer alone may repeat: an NLP solved before returns its stored solution
    from a start a line-search step moved, DesignNLP.solve.)"""
    true = RobustProblem.lg_max_force_direction.fget
    monkeypatch.setattr(RobustProblem, "lg_max_force_direction",
                        property(lambda self: true(self) * (1 + 1e-6)))
    r = design_toml(DIRECTION_SPEC)
    assert r.status == "failed"
    assert "force_direction" in r.message
    runs, run = [], []
    for e in r.history:  # one run per outer-iteration count restart
        if e.get("outer") == 1 and run:
            runs.append(run)
            run = []
        run.append(e)
    runs.append(run)
    for run in runs:
        same = [a.get("support") is not None and a.get("support") == b.get("support")
                and a.get("start") == b.get("start") and a["scenarios"] == b["scenarios"]
                and a["trust_radius"] == b["trust_radius"] for a, b in zip(run, run[1:])]
        assert not any(x and y for x, y in zip(same, same[1:])), run  # never 3 alike in a row


# rich seed 3, case 25: K_theta fixed, optimum with K_x and L_g on their lower bounds.  From that
# corner (every start ended there) IPOPT ran to L_g = 100 mm and stopped "Infeasible_Problem_
# Detected", though the start satisfies every scenario; the design failed and was reported
# "infeasible" ("every IPOPT solve failed")
CORNER_SPEC = """
name = "ipopt_leaves_a_feasible_corner"
[peg]
diameter = "22.427979884391753 mm"
[hole]
diameter = "22.432216461819447 mm"
chamfer_width = "0.5924905737815326 mm"
chamfer_angle = "28.97649565274333 deg"
depth = "48.73554128731467 mm"
[contact]
friction = 0.266042283120141
[errors]
lateral = "0.09139240763957746 mm"
angular = "0.02282411751477896 deg"
""" + PAPER_BOUNDS.replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}',
                           '"6715.020655837755 N*mm/rad"')


def test_failed_solve_from_a_feasible_start_retries_in_a_trust_region():
    r = design_toml(CORNER_SPEC)
    assert r.status == "optimal", r.message
    assert r.support["Kx"] == pytest.approx(1.0) and r.support["Lg"] == pytest.approx(0.0, abs=1e-6)
    assert any(e.get("status") == "Infeasible_Problem_Detected" for e in r.history)
    best, n = grid_best(r.problem, 30)
    assert n > 0 and r.objective <= best * (1 + 1e-6)


def test_all_solves_failing_on_a_feasible_support_is_failed_not_infeasible(monkeypatch):
    import rcc_opt.design.nlp as nlp_mod

    real = nlp_mod.DesignNLP.solve

    def broken(self, start, radius=np.inf, **kw):
        sol = real(self, start, radius, **kw)
        return sol.__class__(**{**sol.__dict__, "success": False, "max_violation": 1.0,
                                "status": "Infeasible_Problem_Detected"})

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", broken)
    r = design_toml(CORNER_SPEC)
    assert r.status == "failed", r.message  # the feasible start, not converged
    # with no design at all and a feasible support on the screen: a failure, not a verdict
    from rcc_opt.design.solve import _infeasible

    out = _infeasible(r.problem, r.seed, [], 0.0, [])
    assert out.status == "failed" and "every IPOPT solve failed" in out.message
    # a failed result without a support is recorded and reported like an infeasible one
    from rcc_opt.design.record import design_record
    from rcc_opt.report.content import design_document

    doc = design_record(out)
    assert doc["status"] == "failed" and doc["support"] is None and doc["exact_check"] is None
    assert design_document(out, doc)


# rich seed 3, case 114: K_theta fixed and a heavy tilted payload; only K_x in about 27-30 N/mm at
# small L_g is feasible (1 point of a 60 x 60 grid).  Every start stepped into that band once its
# templates changed, but steps from an infeasible point were taken only if feasible at once, so
# they were refused and the design "failed" with wedging violated by 0.14 mm
BAND_SPEC = """
name = "narrow_feasible_band"
[peg]
diameter = "27.148636364993852 mm"
[hole]
diameter = "27.15656422250856 mm"
chamfer_width = "0.4828903041618642 mm"
chamfer_angle = "32.932895037866395 deg"
depth = "63.88630471792807 mm"
[contact]
friction = 0.2533069024931064
[errors]
lateral = "0.2135067223227558 mm"
angular = "0.05275838393203485 deg"
""" + PAPER_BOUNDS.replace('{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}',
                           '"516714.9843053228 N*mm/rad"') + """\
[payload]
mass = "0.9564412561754461 kg"
com_distance = "17.801208762738156 mm"
orientation = "52.179209624617236 deg"
"""


def test_restoration_steps_reach_a_narrow_feasible_band():
    r = design_toml(BAND_SPEC)
    assert r.status == "optimal", r.message
    assert 25 < r.support["Kx"] < 31
    assert not violated(certify(r.problem, r.support).margins)
    best, n = grid_best(r.problem, 60)
    assert n >= 1 and r.objective <= best * (1 + 1e-6)


def test_line_search_from_an_infeasible_point_takes_a_step_that_raises_the_margin():
    from rcc_opt.design.solve import _line_search
    from rcc_opt.design.worst import _worst_margin, evaluate_worst

    r = design_toml(BAND_SPEC)
    pb, sc = r.problem, r.problem.corner_scenarios()
    x = {"Kx": 21.5, "Kt": r.support["Kt"], "Lg": 0.0}  # too soft: the payload sags it off
    wx = evaluate_worst(pb, x, sc)
    assert violated(wx.margins)
    mx = _worst_margin(pb, wx)
    step = _line_search(pb, x, r.support, wx.value, sc, mx)
    assert step is not None
    assert _worst_margin(pb, evaluate_worst(pb, step[0], sc)) > mx
    # toward a worse point (softer still) it refuses
    assert _line_search(pb, x, {**x, "Kx": 5.0}, wx.value, sc, mx) is None


# rich seed 1, case 24: no support of a 25^3 grid is feasible on a 15 x 15 grid of the box.  With
# restoration steps a run crept onto a support feasible on the 8 corners but not on the box, and
# the verdict, judged on the corners alone, became "failed"
NONE_SPEC = """
name = "corner_feasible_box_infeasible"
[peg]
diameter = "35.649635937543316 mm"
[hole]
diameter = "35.657668699821336 mm"
chamfer_width = "1.8164128811313638 mm"
chamfer_angle = "29.743235130923818 deg"
depth = "88.41319664114711 mm"
[contact]
friction = 0.28334525154130985
[errors]
lateral = {min = "-0.28579332932594387 mm", max = "1.7013384136719658 mm"}
angular = {min = "-0.036098989403838135 deg", max = "0.027054778424742826 deg"}
""" + PAPER_BOUNDS + """\
force_direction_error = "4.019199967253107 deg"
[payload]
mass = "0.34701742873866087 kg"
com_distance = "15.312746296596266 mm"
orientation = "134.29816144175533 deg"
"""


def test_infeasible_verdict_judges_the_reached_designs_on_the_box_scenarios_found():
    r = design_toml(NONE_SPEC)
    assert r.status == "infeasible", r.message
    assert "no support within the bounds satisfies every constraint" in r.message
    best, n = grid_best(r.problem, 15)
    assert n == 0


# rich seed 461, case 11 (a review's): the feasible region is thin (no support of a 25^3 grid is
# feasible on a 9 x 9 box grid), the runs' designs are feasible on the corners but not on the
# box, and no design the search reaches certifies, while the support below does (28.97 N).  A
# verdict rule that called "infeasible" what no support of the 15^3 screen meets on the box
# scenarios found said infeasible here: the search failed, and the status must say so
THIN_FEASIBLE_SPEC = """
name = "thin_feasible"
[peg]
diameter = "31.16507860707193 mm"
[hole]
diameter = "31.21985619871015 mm"
chamfer_width = "0.5035464625204881 mm"
chamfer_angle = "33.73768713385519 deg"
depth = "88.42647269556312 mm"
[contact]
friction = {min = 0.11940170651024735, max = 0.15119424005717458}
[errors]
lateral = "0.4167432204340993 mm"
angular = "0.16686561894338198 deg"
""" + PAPER_BOUNDS + """\
force_direction_error = "7.235021072435153 deg"
[payload]
mass = "0.9380259711763796 kg"
com_distance = "21.952518591855245 mm"
orientation = "154.68675381852196 deg"
[limits]
max_contact_force = "29.367353931062826 N"
"""


def test_a_thin_feasible_region_the_search_misses_is_failed_not_infeasible():
    """A spec that has a certified support is never called infeasible: where the search finds
    none, its status is failed."""
    r = design_toml(THIN_FEASIBLE_SPEC)
    x = {"Kx": 20.77272617869219, "Kt": 27333.30700726026, "Lg": 24.420787241723854}
    cert = certify(r.problem, x, 41)
    assert not violated(cert.margins) and cert.value < 29.0, cert.margins
    assert r.status != "infeasible", r.message
    if r.status == "optimal":  # a future search that finds the thin region
        assert r.objective <= cert.value * (1 + 1e-6)
        return
    # the failed message's hint: narrower support bounds around a candidate find it
    assert "or feasible only in a region too thin for the search" in r.message, r.message
    narrow = THIN_FEASIBLE_SPEC.replace(PAPER_BOUNDS, PAPER_BOUNDS.replace(
        '{min = "1 N/mm", max = "100 N/mm"}', '{min = "10 N/mm", max = "40 N/mm"}').replace(
        '{min = "5000 N*mm/rad", max = "1000000 N*mm/rad"}',
        '{min = "15000 N*mm/rad", max = "50000 N*mm/rad"}').replace(
        '{min = "0 mm", max = "100 mm"}', '{min = "10 mm", max = "40 mm"}'))
    assert narrow != THIN_FEASIBLE_SPEC
    r2 = design_toml(narrow)
    assert r2.status == "optimal" and r2.objective <= cert.value, (r2.status, r2.objective)


# rich seed 311, case 12 (K_theta fixed): the peg wedges inside the error box, at no corner; a
# run's design is feasible on the corners, and no support of the restoration screen meets the
# scenarios found: "failed", with that evidence in the message
INTERIOR_WEDGE_SPEC = """
name = "interior_wedge"
[peg]
diameter = "24.15949308402408 mm"
[hole]
diameter = "24.16310145915248 mm"
chamfer_width = "0.44955626202788457 mm"
chamfer_angle = "33.64280480881862 deg"
depth = "31.583173863189188 mm"
[contact]
friction = 0.14225696548340447
[errors]
lateral = "0.3811290438513808 mm"
angular = "0.013930181601763673 deg"
[support]
lateral_stiffness = {min = "1 N/mm", max = "100 N/mm"}
angular_stiffness = "325053.5140005801 N*mm/rad"
compliance_center = {min = "0 mm", max = "100 mm"}
[machine]
max_insertion_force = "100 N"
force_direction_error = "4.14973787177141 deg"
[payload]
mass = "0.47608854225681496 kg"
com_distance = "58.37032997837195 mm"
orientation = "84.097220241044 deg"
"""


@pytest.fixture(scope="module")
def interior_wedge():
    return design_toml(INTERIOR_WEDGE_SPEC)


def test_a_spec_feasible_on_the_corners_only_fails_saying_it_may_be_infeasible(interior_wedge):
    """The message gives the violation and the screen's evidence; a dense check agrees that no
    support is feasible on the box: none of a 40 x 41 grid over (K_x, L_g) on a 21 x 21 grid
    of the box, while 4 are on the corners."""
    r = interior_wedge
    assert r.status == "failed", r.message
    assert r.message.startswith("certification found violations: no_wedging by"), r.message
    assert "the spec may be infeasible inside the error box" in r.message, r.message
    pb = r.problem
    kx, lg = np.meshgrid(np.geomspace(1, 100, 40), np.linspace(0, 100, 41), indexing="ij")
    sup = {"Kx": kx.ravel(), "Kt": np.full(kx.size, pb.bounds["Kt"][0]), "Lg": lg.ravel()}
    assert (robust_value(pb, sup, pb.corner_scenarios())[1] >= 0).any()
    assert not (robust_value(pb, sup, pb.grid_scenarios(21))[1] >= 0).any()


def _report_texts(blocks, figures) -> list[str]:
    """Every text of a design report: its blocks' and its drawn figures' (labels, legends)."""
    import matplotlib.text
    from rcc_opt.report.content import figure_drawings
    from rcc_opt.report.doc import Bullets, Figure, Heading, Para, Table

    out = []
    for b in blocks:
        if isinstance(b, (Heading, Para)):
            out.append(b.text)
        elif isinstance(b, Bullets):
            out += b.items
        elif isinstance(b, Table):
            out += [b.caption, *b.header] + [c for row in b.rows for c in row]
        elif isinstance(b, Figure):
            out.append(b.caption)
    for d in figure_drawings(figures):
        out += [t.get_text() for t in d.figure().findobj(matplotlib.text.Text)]
    return out


NOT_CERTIFIED_WORDS = re.compile(r"(?<!not )certified|chosen")


def test_a_failed_design_that_violates_the_box_is_not_called_certified(interior_wedge, capsys):
    """Its report (every text, the figures' labels and legends too) and its summary call it the
    support found and its worst case the worst case found, "certified" only as "not
    certified", and it has no sensitivities (the NLP whose multipliers they would be misses the
    box scenarios it violates); also with an exact-geometry warning and an inaccurate GP seed,
    whose texts say "certified" of an optimal design.  The optimal counterpart's words are
    checked in tests/test_report.py (sections "Certified worst case", row "certified worst-case
    ...")."""
    import copy

    from rcc_opt.cli import print_design_summary
    from rcc_opt.design.record import design_record
    from rcc_opt.report import design_document
    from rcc_opt.report.content import design_figures
    from rcc_opt.report.doc import Heading, Para, Table

    r = interior_wedge
    assert r.status == "failed" and not r.certified
    assert r.sensitivities == [] and all(c["sensitivity"] is None for c in r.constraints)
    doc = design_record(r)
    assert doc["sensitivities"] == [] and doc["certification"]["violations"]
    doc["exact_check"]["warning"] = "the exact geometry disagrees (a stand-in warning)"
    doc["seed"]["status"] = "optimal_inaccurate"  # its note says where the design is checked
    figs = design_figures(r)
    blocks = design_document(r, doc, figs)
    texts = _report_texts(blocks, figs)
    assert not [t for t in texts if NOT_CERTIFIED_WORDS.search(t)]
    assert sum("not certified" in t for t in texts) >= 5
    heads = [b.text for b in blocks if isinstance(b, Heading)]
    assert "Worst case found (not certified)" in heads and "Certified worst case" not in heads
    assert "Equations at the worst case found" in heads
    paras = [b.text for b in blocks if isinstance(b, Para)]
    assert "Warning: at the worst case found the exact geometry disagrees (a stand-in " \
           "warning). Details under \"Worst case found\"." in paras
    assert any("the design is the NLP's and is checked on the grid" in t for t in paras)
    tables = [b for b in blocks if isinstance(b, Table)]
    assert tables[0].caption.startswith("The best support found, not certified")
    assert tables[0].rows[-1][0] == "worst-case peak contact force (not certified)"
    refs = next(t for t in tables if t.caption.startswith("Reference supports"))
    assert refs.rows[0][0] == "found (not certified)" and refs.rows[0][6] == "no wedging"
    assert "the value of the support found may sit slightly below its worst case found" \
        in refs.caption
    legend = [t for t in texts if t in ("worst case found", "certified worst case")]
    assert legend == ["worst case found"]  # the error-box figure's star
    print_design_summary(doc, r.problem.spec)
    out = capsys.readouterr().out
    assert "  worst case found (not certified): peak contact force " in out, out
    assert "  warning: at the worst case found the exact geometry disagrees" in out, out
    assert "certified worst" not in out and "sensitivity:" not in out, out
    # the exact-geometry warning's own text does not call the value certified
    from rcc_opt.verify import exact_disagreement

    assert "treat the closed forms' value with care" in exact_disagreement(
        {"stop_reason": "wedged"})
    differ = {"stop_reason": "depth", "peak_contact_force_rel": 0.2,
              "peak_contact_force_closed_N": 10.0, "peak_contact_force_exact_N": 12.5,
              "peak_insertion_force_rel": 0.0, "peak_insertion_force_closed_N": 5.0,
              "peak_insertion_force_exact_N": 5.0}
    assert "treat the closed forms' value with care" in exact_disagreement(differ)


def test_a_fixed_support_that_fails_is_the_given_support_with_no_hint_about_bounds(
        interior_wedge):
    """INTERIOR_WEDGE_SPEC with every support value fixed at its failed design: infeasible (no
    search ran; a given support that fails is no solver failure), the message gives every
    violation of the given support's certification without the search's hint about a grid
    over the bounds (there are none), and the report calls the support the given one."""
    from rcc_opt.design.record import design_record
    from rcc_opt.report import design_document
    from rcc_opt.report.doc import Table

    x = interior_wedge.support
    text = INTERIOR_WEDGE_SPEC.replace(
        'lateral_stiffness = {min = "1 N/mm", max = "100 N/mm"}',
        f'lateral_stiffness = "{x["Kx"]!r} N/mm"').replace(
        'compliance_center = {min = "0 mm", max = "100 mm"}',
        f'compliance_center = "{x["Lg"]!r} mm"')
    assert text.count(" N/mm\"") == 1 and "{min" not in text
    r = design_toml(text)
    assert r.status == "infeasible" and not r.certified, r.message
    assert r.support == {"Kx": x["Kx"], "Kt": r.problem.bounds["Kt"][0], "Lg": x["Lg"]}
    cert = certify(r.problem, r.support, 41)  # independently: what the message must list
    bad = violated(cert.margins)
    assert set(bad) == {"no_wedging"} and r.worst.margins == cert.margins
    assert r.message.startswith("the given support (K_x = ") and (
        f"violates no_wedging by {-bad['no_wedging'][0]:.4g} mm inside the error box" in r.message)
    assert "grid" not in r.message and "bounds" not in r.message, r.message
    blocks = design_document(r, design_record(r))
    tables = [b for b in blocks if isinstance(b, Table)]
    assert tables[0].caption.startswith("The given support (every value fixed in the spec), "
                                        "not certified")
    refs = next(t for t in tables if t.caption.startswith("Reference supports"))
    assert refs.rows[0][0] == "given (not certified)"


# rich seed 4, case 83: theta0 = 3.7 deg against c = 0.0046 and mu = 0.054 (theta0/mu = 1.2).
# The closed forms had certified 202 N at a support where the peg tilts beyond theta_m; the
# exact geometry at that worst case met an unnamed contact pair (the far corner still on the
# far chamfer) and wedged at 4e8 N.  With the tilt test of the model's validity (max_tilt <
# theta_m, in the NLP and the certification) the design avoids that region, and the exact
# geometry agrees with it
LARGE_TILT_SPEC = """
name = "large_tilt_tight_fit"
[peg]
diameter = "16.519972348029864 mm"
[hole]
diameter = "16.59553736344733 mm"
chamfer_width = "2.255074153119163 mm"
chamfer_angle = "55.46686848361593 deg"
depth = "27.959664328453485 mm"
[contact]
friction = {min = 0.04332306357271098, max = 0.053643696305035585}
[errors]
lateral = "1.9946323401559085 mm"
angular = "3.7146505519281723 deg"
""" + PAPER_BOUNDS + """\
[payload]
mass = "0.9950577109289539 kg"
com_distance = "27.630516569506145 mm"
orientation = "35.454651154932144 deg"
"""


def test_a_large_tilt_spec_is_designed_inside_the_model_validity():
    from rcc_opt.design.record import design_record
    from rcc_opt.model import insertion as ins

    r = design_toml(LARGE_TILT_SPEC)
    assert r.status == "optimal", r.message
    assert r.solver["tilt_rows"] and r.problem.tilt_rows  # found by the second search
    res = r.problem.evaluate(r.support, r.problem.grid_scenarios(41))
    assert np.all(res.max_tilt < ins.wobble_limit(res.frame.c)) and res.model_valid.all()
    xc = design_record(r)["exact_check"]
    assert xc["stop_reason"] == "depth" and xc["warning"] is None
    assert xc["peak_insertion_force_rel"] < 0.05 and xc["peak_contact_force_rel"] < 0.05


def test_exact_disagreement_is_flagged_in_the_record_and_the_summary(capsys):
    """The warning path, with the exact check of the design's worst case run at a support
    outside the model's validity (a corner of the support box, K_x = 100 N/mm, K_theta =
    5000 N mm/rad, L_g = 0: the peg tilts 0.2 rad by the closed forms), where the exact geometry
    disagrees: design.json, the summary and the report must say so."""
    from dataclasses import replace

    from rcc_opt.cli import print_design_summary
    from rcc_opt.design.record import design_record, exact_check_record

    r = design_toml(LARGE_TILT_SPEC)
    assert r.status == "optimal", r.message
    corner = {"Kx": 100.0, "Kt": 5000.0, "Lg": 0.0}
    doc = design_record(r, exact=lambda res: exact_check_record(replace(res, support=corner)))
    xc = doc["exact_check"]
    assert xc["stop_reason"] == "depth"
    assert xc["peak_insertion_force_exact_N"] > 100 * xc["peak_insertion_force_closed_N"]
    assert xc["warning"].startswith("the closed forms and the exact geometry differ in the peak "
                                    "contact force by")
    assert "needs more than the machine's 100 N" in xc["warning"]
    assert "times the closed value" in xc["warning"]  # not only "by 100 %"
    from rcc_opt.report.content import design_document
    from rcc_opt.report.doc import Para

    paras = [b.text for b in design_document(r, doc) if isinstance(b, Para)]
    at_top = [t for t in paras[:3] if t.startswith("Warning: at the certified worst case")]
    assert at_top and xc["warning"] in at_top[0]  # the summary says it, not only section 7
    print_design_summary(doc, r.problem.spec)
    assert "warning: at the certified worst case the closed forms and the exact geometry" in \
        capsys.readouterr().out


# rich seed 7, case 85 (found by a review): the solve that ended the search had stopped on its
# trust region (radius 0.1668, step 0.1668), and the design was called optimal at 2.76293 N; a
# warm start from it reached 2.76073 N and a 40^3 grid point certifies at 2.76103 N
TRUST_SPEC = """
name = "trust_region_bound"
[peg]
diameter = "34.061357578577265 mm"
[hole]
diameter = "34.068708323893915 mm"
chamfer_width = "2.2015540226355177 mm"
chamfer_angle = "50.59756105882623 deg"
depth = "88.46741039740074 mm"
[contact]
friction = {min = 0.03596583231058887, max = 0.09854240199643291}
[errors]
lateral = "1.9672044285462111 mm"
angular = "0.02774009143574548 deg"
""" + PAPER_BOUNDS


def test_a_solve_stopped_by_its_trust_region_does_not_end_the_search():
    from rcc_opt.design.solve import design

    r = design_toml(TRUST_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 2.7610  # below the 40^3 grid's best certified support
    # the final solve was not bounded by a trust region, and a warm start finds nothing better
    assert not r.history[-1].get("trust_bound")
    again = design(r.problem.spec, warm_start=r.support)
    assert again.objective >= r.objective * (1 - 1e-6)


# rich seed 3, case 2: a support can wedge at the least friction (0.247) and not at the largest
# (the full model's wedging is not monotone in friction); the start screen's first pass on the
# largest-friction, smallest-clearance corners (design/screen.py, _screen) must not call such a
# support feasible
LOW_FRICTION_WEDGE_SPEC = """
name = "wedges_at_low_friction"
[peg]
diameter = {min = "33.32095341803415 mm", max = "33.32495531178929 mm"}
[hole]
diameter = {min = "33.342802756309794 mm", max = "33.34680465006493 mm"}
chamfer_width = "2.3485047451182814 mm"
chamfer_angle = "38.78745664213173 deg"
depth = "56.656417495761346 mm"
[contact]
friction = {min = 0.24735441663493996, max = 0.3135440553998761}
[errors]
lateral = {min = "-0.25344327134650135 mm", max = "0.45111941445053955 mm"}
angular = {min = "-0.0755415286941767 deg", max = "0.030190641896332325 deg"}
""" + PAPER_BOUNDS + """\
force_direction_error = "7.59517366367346 deg"
[objective]
minimize = "peak_insertion_force"
"""


def test_start_screen_is_one_evaluation_of_every_corner():
    """The screen's two passes give the order of one evaluation on every corner scenario."""
    import tomllib

    from rcc_opt.design.problem import build_problem
    from rcc_opt.design.screen import SCREEN_GRID, _screen
    from rcc_opt.spec import parse_spec

    pb = build_problem(parse_spec(tomllib.loads(LOW_FRICTION_WEDGE_SPEC)))
    sc = pb.corner_scenarios()
    grid = support_grid(pb, SCREEN_GRID)
    w, m = robust_value(pb, grid, sc)
    first = (sc.mu == max(pb.mu)) & (sc.R - sc.r == min(R - r for r, R in pb.radii))
    _, m1 = robust_value(pb, grid, sc.take(np.flatnonzero(first)))
    assert 8 < len(sc) and ((m1 >= 0) & (m < 0)).any()  # the case this spec is here for
    ws, ms, _, _ = _screen(pb, grid, [], sc)
    assert np.array_equal(ms >= 0, m >= 0)
    assert np.array_equal(np.where(ms >= 0, ws, np.inf), np.where(m >= 0, w, np.inf))


# fuzz seed 7, case 49 (helper fuzz): a force-direction error of 9.7 deg bounds L_g by
# r (2 mu + cot phi) = 15.2 mm [69] on a 0-100 mm range; the start screen's 9 L_g values had 2
# below it and the starts' spacing was a fifth of 100 mm, so every start ended at L_g = 0,
# 1.712 N, while 1.662 N lies on the bound (brute force 1.663 N)
FORCE_DIRECTION_SPEC = """
name = "fuzz49"
[peg]
diameter = "4.99820917544596 mm"
[hole]
diameter = "5.010017059272891 mm"
chamfer_width = "1.762983036523639 mm"
chamfer_angle = "34.043254410773436 deg"
depth = "10.309826340858184 mm"
[contact]
friction = {min = 0.12583298104632268, max = 0.16372028911679776}
[errors]
lateral = "0.732075023771723 mm"
angular = "0.08990428056692089 deg"
""" + PAPER_BOUNDS + """\
force_direction_error = "9.716481560165144 deg"
[limits]
max_contact_force = "87.55972693090685 N"
"""


def test_starts_cover_the_l_g_range_the_force_direction_leaves():
    r = design_toml(FORCE_DIRECTION_SPEC)
    assert r.status == "optimal", r.message
    lo, hi = r.problem.lg_range()
    assert lo == 0.0 and hi == pytest.approx(r.problem.lg_max_force_direction) and hi < 16
    assert support_grid(r.problem, 9)["Lg"].max() == pytest.approx(hi)
    assert r.objective < 1.663 and r.support["Lg"] == pytest.approx(hi, rel=1e-6)


# review of ee22dcb: with jamming_angle's second branch, a force-direction error of 70 deg at
# mu = 0.2 needs L_g >= r (2 mu - cot phi) = 0.229 mm [60]; the NLP did not carry that bound,
# drifted to L_g = 0 and the spec was called infeasible, while L_g = 0.5 mm certifies 2.448 N
STEEP_FORCE_SPEC = 'name = "fdir70"\n' + WHITNEY_PARTS.replace("friction = 0.1", "friction = 0.2") + """\
[errors]
lateral = "1.4 mm"
angular = "0.1 deg"
""" + PAPER_BOUNDS + """\
force_direction_error = "70 deg"
"""


@pytest.mark.parametrize("lg_max", [None, "0.1 mm"])
def test_a_steep_force_direction_bounds_l_g_below(lg_max):
    text = STEEP_FORCE_SPEC if lg_max is None else STEEP_FORCE_SPEC.replace(
        'compliance_center = {min = "0 mm", max = "100 mm"}',
        f'compliance_center = {{min = "0 mm", max = "{lg_max}"}}')
    r = design_toml(text)
    lmin = r.problem.lg_min_force_direction
    assert lmin == pytest.approx(6.33603 * (0.4 - 1 / np.tan(np.radians(70))), rel=1e-4)
    if lg_max is None:
        assert r.status == "optimal", r.message
        assert r.support["Lg"] >= lmin and r.worst.margins["force_direction"][0] >= 0
        assert r.objective < 2.448
    else:  # the bounds leave no L_g that slides: the precheck says so
        assert r.status == "infeasible" and "needs L_g >= r (2 mu - cot phi)" in r.message


# rich seed 7, case 48, K_x fixed at 27.5 N/mm.  A warm start outside the bounds (K_x = 21.5
# N/mm, as a study's neighbour can be when a bound or a fixed K_x is swept) was run as given:
# its run stopped at the start, unconverged, and that out-of-bounds support (22.7 N on the
# certification) beat every in-bounds design, so the design ended "failed" at K_x = 21.5 N/mm
FIXED_KX_SPEC = """
name = "fixed_kx_warm_start"
[peg]
diameter = {min = "5.103874291793164 mm", max = "5.104370478906996 mm"}
[hole]
diameter = {min = "5.107106381399513 mm", max = "5.107602568513345 mm"}
chamfer_width = "2.0827211857461885 mm"
chamfer_angle = "43.90238879409253 deg"
depth = "7.424169638162746 mm"
[contact]
friction = 0.06701200772057628
[errors]
lateral = {min = "-0.6182085345869903 mm", max = "0.6818586605322323 mm"}
angular = {min = "-0.030040349811026188 deg", max = "0.028841182758940296 deg"}
""" + FREE_SUPPORT.replace('"2 N/mm"', '"27.53782204122537 N/mm"') + """\
[limits]
max_contact_force = "81.29503963865807 N"
"""


def test_a_warm_start_outside_the_bounds_starts_on_them():
    r = design_toml(FIXED_KX_SPEC, warm_start={"Kx": 21.5, "Kt": 12000.0, "Lg": 2.78})
    assert r.status == "optimal", r.message
    assert r.support["Kx"] == pytest.approx(27.53782204122537, rel=1e-12)
    lo, hi = r.problem.bounds["Kt"]
    assert lo <= r.support["Kt"] <= hi
    assert not violated(certify(r.problem, r.support).margins)
    assert r.problem.clip({"Kx": 1e3, "Kt": 1.0, "Lg": 50.0}) == {
        "Kx": 27.53782204122537, "Kt": 5000.0, "Lg": 50.0}


def test_a_narrow_feasible_l_g_band_is_screened_again_for_starts():
    """The same spec without a warm start: feasible only below L_g ~ 10 mm of 0-100 mm, so the
    start screen's L_g levels (0, 16.7, ...) left one feasible level, and every start ended in
    the L_g = 0 basin at 29.05 N, 0.66 % above brute force (28.857 N at L_g = 4.6 mm).  The
    zoomed screen's starts reach the basin at L_g = 6.1 mm."""
    from rcc_opt.design.starts import design_starts

    r = design_toml(FIXED_KX_SPEC)
    assert r.status == "optimal", r.message
    assert any(n.startswith("zoomed grid point") for n, _ in design_starts(r.problem))
    assert r.objective < 28.857 and 4 < r.support["Lg"] < 8  # brute force's 28.857 N beaten
    # the L_g = 0 basin the search ended in before, certified: worse
    lg0 = certify(r.problem, {"Kx": r.support["Kx"], "Kt": 14146.97, "Lg": 0.0})
    assert lg0.value == pytest.approx(29.046, abs=1e-3) and lg0.value > r.objective * 1.007
    # where the first screen's feasible supports span the L_g range there is no second screen
    from rcc_opt.design.problem import build_problem
    from rcc_opt.spec import load_spec

    root = Path(__file__).resolve().parents[1]
    paper = build_problem(load_spec(root / "problems" / "design_paper.toml"))
    assert not any(n.startswith("zoomed") for n, _ in design_starts(paper))


# plain seed 11, case 79 (benchmarks/fuzz_design.py): the optimum lies in a sliver against the
# wedging limit between the start screen's L_g levels 0 and 16.7 mm, behind a ridge at 4 mm
WEDGING_EDGE_SPEC = """
name = "wedging_edge_sliver"
[peg]
diameter = "10.223310693091697 mm"
[hole]
diameter = "10.23267464742377 mm"
chamfer_width = "1.8263413555728751 mm"
chamfer_angle = "51.560319018231326 deg"
depth = "22.957398178009655 mm"
[contact]
friction = 0.34403066232460067
[errors]
lateral = "1.789235268603084 mm"
angular = "0.08369705269085394 deg"
""" + PAPER_BOUNDS


def test_a_basin_against_a_feasibility_edge_between_the_screen_levels_is_reached():
    """Every start ended in the L_g = 0 basin at 3.1342 N, 0.55 % above brute force (3.1171 N
    at L_g = 12.8 mm, brute_force(n_cert=41)): grid point 1 (L_g = 0) has an infeasible
    neighbour at L_g = 16.7 mm (wedging), and the screen never sampled between them.  The edge
    start sampled on that step (L_g = 8.3 mm) leads to the sliver along the wedging limit."""
    r = design_toml(WEDGING_EDGE_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 3.1171  # brute force's 3.11710 N beaten
    assert 11 < r.support["Lg"] < 14 and r.support["Kx"] == pytest.approx(1.0)
    # the wedging limit forms the edge: active here (to MARGIN_TOL), violated 0.5 mm higher
    assert abs(r.worst.margins["no_wedging"][0]) < 1e-6
    above = certify(r.problem, {**r.support, "Lg": r.support["Lg"] + 0.5})
    assert "no_wedging" in violated(above.margins)
    # the L_g = 0 basin the search ended in before, certified: worse
    lg0 = certify(r.problem, {"Kx": 1.0, "Kt": 6762.5, "Lg": 0.0})
    assert lg0.value == pytest.approx(3.1342, abs=1e-4) and lg0.value > r.objective * 1.005


# plain seed 23, case 39: the same kind of basin, but the optimum is a kink of the worst case
# (two scenarios' peaks cross at L_g = 23.7 mm), not the wedging limit, and the grid support
# beside it (L_g = 16.7 mm) is not picked: picked L_g levels lie more than 20 mm apart
KINK_BASIN_SPEC = """
name = "kink_basin"
[peg]
diameter = "35.93375840750648 mm"
[hole]
diameter = "35.97282633386379 mm"
chamfer_width = "1.5844294890778412 mm"
chamfer_angle = "58.617699706497575 deg"
depth = "85.77066828837475 mm"
[contact]
friction = 0.21119052242550118
[errors]
lateral = "0.9352741220419917 mm"
angular = "0.13584926547638598 deg"
""" + PAPER_BOUNDS


def test_a_basin_beside_an_unpicked_grid_support_is_reached():
    """Every start ended at L_g = 0 with 1.2313 N, 3.2 % above brute force (1.19364 N at
    L_g = 23.6 mm, brute_force(n_cert=41)): the objective rises from L_g = 0 to a ridge at
    8-9 mm (1.249 N on K_x = 1 N/mm, K_theta = 5000 N mm/rad) and falls to a kink at 23.7 mm,
    where the peak of another scenario, rising with L_g, takes over; wedging starts near
    27.5 mm.  The screen picks distinct L_g levels (0 and 33.3 mm), so the grid support at
    L_g = 16.7 mm, third best, had its step to its infeasible neighbour (33.3 mm) unsampled:
    the edge start now also samples the steps of the best EDGE_ROWS feasible grid supports."""
    r = design_toml(KINK_BASIN_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 1.19364  # brute force's 1.19364 N beaten
    assert 22 < r.support["Lg"] < 25 and r.support["Kx"] == pytest.approx(1.0)
    # not the wedging limit: its margin is wide here
    assert r.worst.margins["no_wedging"][0] > 0.1
    # the ridge between the basins, and the L_g = 0 basin the search ended in before: worse
    x = {"Kx": 1.0, "Kt": 5000.0}
    ridge, lg0 = certify(r.problem, {**x, "Lg": 8.5}), certify(r.problem, {**x, "Lg": 0.0})
    assert lg0.value == pytest.approx(1.2313, abs=1e-4) and ridge.value > lg0.value
    assert lg0.value > r.objective * 1.03


# plain seed 29, case 26: a kink basin again, with both grid neighbours feasible: no edge
STEP_BASIN_SPEC = """
name = "step_basin"
[peg]
diameter = "29.223974435715725 mm"
[hole]
diameter = "29.235964446523777 mm"
chamfer_width = "0.8218466081453961 mm"
chamfer_angle = "42.632854363429296 deg"
depth = "44.87282746845468 mm"
[contact]
friction = 0.10391979096425122
[errors]
lateral = "0.22838304453912703 mm"
angular = "0.03895276446117705 deg"
""" + PAPER_BOUNDS


def test_a_basin_between_two_feasible_screen_levels_is_reached():
    """Every start ended at L_g = 0 with 0.37013 N, 3.8 % above brute force (0.35665 N at
    L_g = 27.8 mm): on K_x = 1 N/mm, K_theta = 5000 N mm/rad the objective rises to a ridge at
    10 mm (0.3774 N on the corners), falls to a kink near 26-27 mm and rises steeply after it,
    so the screen's levels 16.7 and 33.3 mm (0.3744, 0.4382 N), both feasible, straddle it.
    The L_g steps of the EDGE_ROWS best grid supports are sampled whatever their neighbours."""
    r = design_toml(STEP_BASIN_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 0.35665  # brute force's 0.35665 N beaten
    assert 25 < r.support["Lg"] < 29 and r.support["Kx"] == pytest.approx(1.0)
    x = {"Kx": 1.0, "Kt": 5000.0}
    for lg in (100 / 6, 200 / 6):  # both screen levels around it (7 levels on 0-100 mm)
        assert not violated(certify(r.problem, {**x, "Lg": lg}).margins)
    lg0 = certify(r.problem, {**x, "Lg": 0.0})
    assert lg0.value == pytest.approx(0.37013, abs=1e-5) and lg0.value > r.objective * 1.03


# plain seed 29, case 14: a valley along a kink in L_g that falls toward the K_theta bound
KT_VALLEY_SPEC = """
name = "kt_valley"
[peg]
diameter = "10.175611924048283 mm"
[hole]
diameter = "10.184737561124964 mm"
chamfer_width = "2.207411501785166 mm"
chamfer_angle = "54.073141358923365 deg"
depth = "11.087352910032317 mm"
[contact]
friction = 0.09883630302208192
[errors]
lateral = "0.7952422760638751 mm"
angular = "0.04162089116992774 deg"
""" + PAPER_BOUNDS


def test_a_valley_toward_the_angular_stiffness_bound_is_reached():
    """At K_x = 1 N/mm the objective falls with L_g to a kink, past which it rises steeply
    (another scenario's peak); along the kink it rises from 1.0281 N at K_theta = 5000 N mm/rad
    (L_g = 13.2 mm) to about 1.046 N near 1e5 and falls again to 1.0375 N at L_g = 100 mm.
    Every start ended at that upper end, 0.81 % above brute force (1.02918 N): the grid point
    that heads down the valley stops at its iteration cap first, and the K_theta = 5000 level's
    grid supports (L_g = 0, 1.0518 N, a local minimum; 16.7 mm, past the kink) are not among
    the best.  The edge start samples the L_g steps of every K_theta level's best support."""
    r = design_toml(KT_VALLEY_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 1.02918  # brute force's 1.02918 N beaten
    assert r.support["Kt"] == pytest.approx(5000.0) and 12.5 < r.support["Lg"] < 14
    x = {"Kx": 1.0, "Kt": 5000.0}
    lg0, past = certify(r.problem, {**x, "Lg": 0.0}), certify(r.problem, {**x, "Lg": 100 / 6})
    assert lg0.value == pytest.approx(1.0518, abs=1e-4) and past.value > 1.4
    upper = certify(r.problem, {"Kx": 1.0, "Kt": 694431.0, "Lg": 100.0})
    assert not violated(upper.margins) and upper.value > r.objective * 1.008


# rich seed 163, case 8: the least feasible K_x (the chamfer crossing under the payload's sag)
# falls with L_g, and the objective is about proportional to K_x
SAG_EDGE_SPEC = """
name = "sag_edge"
[peg]
diameter = {min = "37.36986445251798 mm", max = "37.372356299971464 mm"}
[hole]
diameter = {min = "37.38830303105993 mm", max = "37.39079487851341 mm"}
chamfer_width = "0.7484694158552392 mm"
chamfer_angle = "37.65126366052745 deg"
depth = "36.545665208886305 mm"
[contact]
friction = 0.25924309889279523
[errors]
lateral = "0.5811599875489987 mm"
angular = "0.043853385105168514 deg"
[payload]
mass = "0.6044350084224587 kg"
com_distance = "27.304961030693956 mm"
orientation = "117.46222847558295 deg"
""" + PAPER_BOUNDS


def test_a_basin_at_the_feasibility_boundary_between_edge_samples_is_reached():
    """Every start ended at L_g = 0, K_x = 30.0 N/mm with 55.373 N, 3.9 % above brute force
    (53.283 N at K_x = 29.0, L_g = 46.8 mm): along the chamfer-crossing boundary the objective
    rises from L_g = 0 and then falls to the wedging limit near 47 mm.  The screen's K_x levels
    (21.5 N/mm infeasible, 46.4 feasible) are a 2.15x step apart, and its sixteenths (4.9 % in
    K_x) missed the boundary: the sample nearest it at L_g = 33.3 mm was 30.0 N/mm, no better
    than the L_g = 0 starts.  The edge start now samples the interval before each step's first
    infeasible sample again, which puts it at 29.3 N/mm there."""
    r = design_toml(SAG_EDGE_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 53.283  # brute force's 53.283 N beaten
    assert r.solver["start"] == "edge point"
    assert 40 < r.support["Lg"] < 50 and r.support["Kx"] < 29.5
    assert r.worst.margins["chamfer_crossed"][0] < 1e-3  # on the crossing boundary
    lg0 = certify(r.problem, {"Kx": 30.007331116469732, "Kt": 421472.9665170674, "Lg": 0.0})
    assert not violated(lg0.margins) and lg0.value > r.objective * 1.04


# rich seed 89, case 1: a K_x step beside an infeasible grid neighbour whose 15 samples are all
# feasible, so the interval sampled again is the last sixteenth, up to that neighbour
LAST_SIXTEENTH_SPEC = """
name = "last_sixteenth"
[peg]
diameter = "12.819850751741637 mm"
[hole]
diameter = "12.82409901246745 mm"
chamfer_width = "2.3045434728739025 mm"
chamfer_angle = "35.39835346115757 deg"
depth = "24.170308003187213 mm"
[contact]
friction = {min = 0.13889031330701135, max = 0.14826262735448864}
[errors]
lateral = "0.9747909696243072 mm"
angular = "0.04827908827898791 deg"
[payload]
mass = "0.4330982760390428 kg"
com_distance = "6.696318238188484 mm"
orientation = "44.81187185270963 deg"
[objective]
minimize = "peak_insertion_force"
""" + PAPER_BOUNDS


def _primed_start(text: str, name: str):
    """(problem, start list, support) of the start ``name`` of ``text``'s design_starts, after
    checking that the CaseResults priming its run are bitwise those of evaluating it alone."""
    from rcc_opt.design.problem import build_problem
    from rcc_opt.design.solve import run_seed
    from rcc_opt.design.starts import design_starts
    from specs import assert_same_cases, spec_toml

    spec = spec_toml(text)
    pb = build_problem(spec)
    evaluated: dict = {}
    starts = dict(design_starts(pb, run_seed(spec, pb).get("support_internal"), None, evaluated))
    x = starts[name]
    assert_same_cases(pb._evaluate(x["Kx"], x["Kt"], x["Lg"], pb.corner_scenarios()),
                      evaluated[name])
    return pb, starts, x


@pytest.mark.parametrize("text, last", [(SAG_EDGE_SPEC, False), (LAST_SIXTEENTH_SPEC, True)])
def test_the_edge_start_from_a_step_sampled_again_has_its_own_evaluation(text, last):
    """Where no edge sample beats the other starts, the interval of a step before its first
    infeasible sample (or before an infeasible far end) is sampled at its sixteenths again:
    the edge point is then a 256th of its step, not a 16th, next to the infeasible side, and
    the CaseResults that prime its run are bitwise those of evaluating it alone."""
    from rcc_opt.design.screen import SCREEN_GRID

    pb, _, x = _primed_start(text, "edge point")
    sc = pb.corner_scenarios()
    # its step: the one variable off the screen grid's levels, between two adjacent levels
    grid = support_grid(pb, SCREEN_GRID)
    off = [v for v in ("Kx", "Kt", "Lg") if not np.isclose(np.unique(grid[v]), x[v],
                                                            rtol=1e-12).any()]
    assert len(off) == 1
    v = off[0]
    lv = np.unique(grid[v])
    i = int(np.searchsorted(lv, x[v]))
    ends = [{**x, v: float(lv[i - 1])}, {**x, v: float(lv[i])}]
    t = (np.log(x[v] / lv[i - 1]) / np.log(lv[i] / lv[i - 1]) if v != "Lg"
         else (x[v] - lv[i - 1]) / (lv[i] - lv[i - 1])) * 256
    assert abs(t - round(t)) < 1e-6 and round(t) % 16 != 0  # a 256th, not a 16th
    feas = [robust_value(pb, {u: np.array([e[u]]) for u in e}, sc)[1][0] >= 0 for e in ends]
    assert sorted(feas) == [False, True]  # a step from a feasible grid support to an infeasible one
    from_feasible = t if feas[0] else 256 - t
    if last:  # every sample feasible: the interval up to the infeasible neighbour
        assert 240 < from_feasible < 256
    else:
        assert from_feasible < 240


# a review's spec (K_x at least 90 N/mm, a payload): the insertion-force limit binds, the NLP
# met F_z <= 100 N on the corner scenario where the numeric model's peak is 100.0000049 N, and
# the design ended "failed: insertion_force by 4.927e-06 N" although brute force certifies a
# feasible support (174.93 N); the NLP now meets the force limits with FORCE_BACKOFF
BINDING_FORCE_SPEC = 'name = "binding_insertion_force"\n' + WHITNEY_PARTS + """\
[errors]
lateral = "1.0 mm"
angular = "0.1 deg"
""" + PAPER_BOUNDS.replace('min = "1 N/mm"', 'min = "90 N/mm"') + """\
[payload]
mass = "0.3 kg"
com_distance = "40 mm"
orientation = "90 deg"
"""


def test_a_binding_insertion_force_limit_is_met_by_the_certification():
    from rcc_opt.design.nlp import FORCE_BACKOFF

    r = design_toml(BINDING_FORCE_SPEC)
    assert r.status == "optimal", r.message
    margin = r.worst.margins["insertion_force"][0]
    assert 0 <= margin <= 2 * FORCE_BACKOFF * 100.0  # it binds, met with the back-off
    assert r.objective == pytest.approx(174.3168, rel=1e-5)  # brute force: 174.93 N


def test_a_force_limit_within_the_back_off_above_the_optimum_is_met(monkeypatch):
    """A contact-force limit 3.4e-7 (relative) above design_paper's unconstrained optimum:
    the NLP with the back-off is infeasible there, and the design ended "failed" with
    sensitivities from that solve (0.1 mm more lateral error "costs 1.02e+03 N").  The solve
    is tried again without the back-off (nlp.BACKOFF_RETRY): optimal, the limit met."""
    from rcc_opt.design import nlp as nlp_mod
    from rcc_opt.spec import load_spec

    root = Path(__file__).resolve().parents[1]
    text = (root / "problems" / "design_paper.toml").read_text()
    free = design(load_spec(root / "problems" / "design_paper.toml"))
    limit = free.objective * (1 + 3.4e-7)
    assert limit < free.objective * (1 + nlp_mod.FORCE_BACKOFF)  # inside the back-off
    spec = text + f'\n[limits]\nmax_contact_force = "{limit!r} N"\n'
    tries = []
    real = nlp_mod.DesignNLP._solve

    def counting(self, *a):
        out = real(self, *a)
        tries.append((a[4], out.status))  # (back-off, IPOPT status)
        return out

    monkeypatch.setattr(nlp_mod.DesignNLP, "_solve", counting)
    r = design_toml(spec)
    assert r.status == "optimal", r.message
    assert r.objective == pytest.approx(free.objective, rel=1e-7)
    m = r.worst.margins["contact_force_limit"][0]
    # the two designs are separate converged solves (IPOPT tol 1e-9): their objectives may
    # differ in the last digits (1.9e-9 N once their phase-1 runs took other paths)
    assert -1e-6 <= m <= limit - free.objective + 1e-8 * free.objective
    # the retry ran, and only after a back-off solve found its rows infeasible
    assert any(b == 0.0 for b, _ in tries)
    i = next(k for k, (b, _) in enumerate(tries) if b == 0.0)
    assert tries[i - 1] == (nlp_mod.FORCE_BACKOFF, tries[i - 1][1])
    assert tries[i - 1][1] in nlp_mod.BACKOFF_RETRY
    # its sensitivities are those of a converged solve: of the order of design_paper's own
    lat = {s["parameter"]: s["value"] for s in r.sensitivities}["errors.lateral"]
    assert 0 < lat < 10


def test_no_sensitivities_from_a_solve_that_did_not_converge(monkeypatch):
    """A design whose last NLP solve did not converge reports no multiplier sensitivities."""
    import dataclasses

    from rcc_opt.design import nlp as nlp_mod
    from rcc_opt.spec import load_spec

    real = nlp_mod.DesignNLP.solve

    def never_converged(self, *a, **k):
        return dataclasses.replace(real(self, *a, **k), success=False,
                                   status="Maximum_Iterations_Exceeded")

    monkeypatch.setattr(nlp_mod.DesignNLP, "solve", never_converged)
    root = Path(__file__).resolve().parents[1]
    r = design(load_spec(root / "problems" / "design_paper.toml"))
    assert r.status != "optimal"
    assert r.sensitivities == []
    assert all(c["sensitivity"] is None for c in r.constraints)


# rich seed 73, case 7: a heavy payload (0.69 kg at 54 mm).  The NLP's no-wedging row was
# q(l_w) >= 0 [21], which also holds when the whole two-point interval [l2, l2'] lies before
# l_w = mu d, where the peg wedges [49].  The runs converged on l2' = l_w (10.2 mm, two-point
# contact from 7.1 mm), the certification found the peg wedged at each, and after 15 outer
# iterations the design ended "failed" at 58.38 N, 1.2 % above brute force.  With q >= 0 on the
# whole lip interval the NLP next converged on min q = 0 at 8.44 mm, a two-point interval of
# 2e-3 mm, still wedged: the row keeps WEDGE_MARGIN
WEDGE_BEFORE_LW_SPEC = """
name = "two_point_interval_before_l_w"
[peg]
diameter = "30.696357059303914 mm"
[hole]
diameter = "30.77458681143767 mm"
chamfer_width = "1.300830958432835 mm"
chamfer_angle = "49.23937309078099 deg"
depth = "57.30901986225009 mm"
[contact]
friction = 0.3324245008908891
[errors]
lateral = {min = "-0.17964580441356948 mm", max = "1.2995111680111162 mm"}
angular = {min = "-0.32356372855819554 deg", max = "0.1261721803610671 deg"}
""" + PAPER_BOUNDS + """\
[payload]
mass = "0.6914143985898339 kg"
com_distance = "54.23114610054327 mm"
orientation = "158.1193296326902 deg"
"""


def test_a_two_point_interval_wholly_before_l_w_wedges_in_the_nlp_too():
    r = design_toml(WEDGE_BEFORE_LW_SPEC)
    assert r.status == "optimal", r.message
    assert not violated(certify(r.problem, r.support).margins)
    assert not violated(certify(r.problem, r.support, 61).margins)
    # rcc_opt.design.brute.brute_force(r.problem) (25^3 grid, 4 zoomed, 7 s) certifies 57.6708 N
    assert r.objective <= 57.6708


def _random_supports(problem, rng, n):
    for _ in range(n):
        yield {v: (float(rng.uniform(lo, hi)) if v == "Lg"
                   else float(np.exp(rng.uniform(np.log(lo), np.log(hi)))))
               for v, (lo, hi) in problem.bounds.items()}


@pytest.mark.parametrize("text", [WEDGE_BEFORE_LW_SPEC, "design_paper", BAND_SPEC,
                                  LOW_FRICTION_WEDGE_SPEC, WEDGING_EDGE_SPEC, KINK_BASIN_SPEC],
                         ids=["two_point_before_l_w", "design_paper", "band", "low_friction_wedge",
                              "wedging_edge", "kink_basin"])
def test_nlp_no_wedging_rows_agree_with_the_numeric_wedging_verdict(text):
    """The NLP's no_wedging rows of every scenario's template (WEDGE_MARGIN included), evaluated
    on numbers, hold exactly where the numeric model finds no two-point contact beginning
    shallower than mu d [49] (rcc_opt.model.cases), at random supports on a 9 x 9 box grid."""
    import tomllib

    from rcc_opt.design.nlp import SCENARIO_FIELDS, identify_templates, template_function
    from rcc_opt.design.problem import build_problem
    from rcc_opt.model.configurations import BLOCKED
    from rcc_opt.spec import load_spec, parse_spec

    spec = (load_spec(Path(__file__).parents[1] / "problems" / f"{text}.toml")
            if text.startswith("design_") else parse_spec(tomllib.loads(text)))
    pb = build_problem(spec)
    sc = pb.grid_scenarios(9)
    data = np.stack([getattr(sc, f) for f in SCENARIO_FIELDS], axis=1)
    counts = {"checked": 0, "wedged": 0, "row_says_free_but_wedged": 0,
              "row_says_wedged_but_free": 0}
    for x in _random_supports(pb, np.random.default_rng(7), 40):
        res = pb.evaluate(x, sc)
        for i, tpl in enumerate(identify_templates(pb, x, sc)):
            if tpl.codes[0] == BLOCKED or not res.chamfer_crossed[i]:
                continue
            fn, _ = template_function(pb, tpl)
            rows = np.asarray(fn(x["Kx"], x["Kt"], x["Lg"], data[i])[2]).ravel()
            free = bool(rows.size == 0 or rows.min() >= 0)
            wedged = bool(res.wedging[i])
            counts["checked"] += 1
            counts["wedged"] += wedged
            counts["row_says_free_but_wedged"] += free and wedged
            counts["row_says_wedged_but_free"] += not free and not wedged
    assert counts["checked"] > 500 and counts["wedged"] > 10, counts
    assert counts["row_says_free_but_wedged"] == 0, counts
    assert counts["row_says_wedged_but_free"] == 0, counts


def test_lip_q_min_is_the_minimum_of_q_over_the_lip_interval():
    """lip_q_min (the NLP row before WEDGE_MARGIN) against the least of q/g [21] on 4001 depths of
    [l0, max(l_w, l0)], on the frames of random supports and box scenarios: the convex branch
    at the clipped vertex, the concave one at an end, l0 = 0 after the chamfer and the first
    lip contact of a free entry (near and mirrored families)."""
    import tomllib

    from rcc_opt.design.nlp import lip_q_min
    from rcc_opt.design.problem import build_problem
    from rcc_opt.model import configurations as cf
    from rcc_opt.spec import parse_spec

    pb = build_problem(parse_spec(tomllib.loads(WEDGE_BEFORE_LW_SPEC)))
    sc = pb.grid_scenarios(9)
    cases = {"convex": 0, "concave": 0, "interior": 0}
    for x in _random_supports(pb, np.random.default_rng(3), 8):
        fr = pb.evaluate(x, sc).frame
        lw = fr.mu * fr.d
        for q, l0 in ((fr, 0.0 * fr.e), (fr, cf.first_lip_contact(fr)),
                      (fr.mirrored(), cf.first_lip_contact(fr.mirrored()))):
            ok = np.isfinite(l0) & (l0 >= 0)
            got = lip_q_min(np, q, l0, lw)
            a, b, g = cf.two_point_quadratic(q)
            hi = np.maximum(lw, l0)
            s = np.linspace(0, 1, 4001)[:, None]
            ls = l0 + s * (hi - l0)
            dense = (1 - (b / g) * ls + (a / g) * ls**2).min(axis=0)
            # the true minimum is at most the dense one and within its grid error of it
            assert np.all(got[ok] <= dense[ok] + 1e-12)
            step = ((hi - l0) / 4000)[ok]
            curv = np.abs(a / g)[ok]
            assert np.all(dense[ok] - got[ok] <= curv * step**2 + 1e-12)
            cases["convex"] += int((ok & (a > 0)).sum())
            cases["concave"] += int((ok & (a <= 0)).sum())
            vx = b / (2 * np.where(a > 0, a, 1.0))
            cases["interior"] += int((ok & (a > 0) & (vx > l0) & (vx < hi)).sum())
    assert min(cases.values()) > 20, cases


# rich seed 89, case 27: K_x fixed (a 7 x 7 screen in K_theta, L_g); every feasible grid support
# at L_g = 0 ties at 7.191 N, so the EDGE_ROWS best all lie there and every start ended at
# L_g = 0 (7.1913 N), 1.35 % above brute force (7.0959 N): the basin (K_theta about 6.5e5, L_g
# 63 mm) lies between the feasible grid support K_theta = 1e6, L_g = 50 mm and its infeasible
# neighbour at K_theta = 4.1e5.  The edge start also steps from the best feasible support of
# every L_g level
EDGE_LEVEL_SPEC = """
name = "edge_of_another_l_g_level"
[peg]
diameter = {min = "34.24854088248213 mm", max = "34.249941072223194 mm"}
[hole]
diameter = {min = "34.25714047306165 mm", max = "34.258540662802716 mm"}
chamfer_width = "1.7337879607317805 mm"
chamfer_angle = "35.76463487213141 deg"
depth = "34.788840483090866 mm"
[contact]
friction = 0.29541877002004496
[errors]
lateral = "0.24946017656383396 mm"
angular = "0.030378542069849412 deg"
""" + PAPER_BOUNDS.replace('{min = "1 N/mm", max = "100 N/mm"}', '"10.246831804820319 N/mm"') + """\
[objective]
minimize = "peak_insertion_force"
"""


def test_an_edge_basin_beside_a_tied_l_g_level_is_reached():
    r = design_toml(EDGE_LEVEL_SPEC)
    assert r.status == "optimal", r.message
    assert r.solver["start"] == "edge point"
    assert not violated(certify(r.problem, r.support).margins)
    # rcc_opt.design.brute.brute_force(r.problem) certifies 7.0959 N at L_g = 62.5 mm
    assert r.objective <= 7.0959 and r.support["Lg"] > 50


# rich seed 193, case 13 (a payload): the brute-force reference's 4 best screened supports all
# violate box scenarios its 9 x 9 screen does not hold
BRUTE_GROUPS_SPEC = """
name = "brute_groups"
[peg]
diameter = "32.159524071447386 mm"
[hole]
diameter = "32.19954843531441 mm"
chamfer_width = "1.125619545842949 mm"
chamfer_angle = "39.11991982271933 deg"
depth = "77.67056239807656 mm"
[contact]
friction = 0.14948078458114653
[errors]
lateral = "0.8716058106891091 mm"
angular = "0.3186426756373822 deg"
[payload]
mass = "0.37485796897143653 kg"
com_distance = "46.09094544201521 mm"
orientation = "65.50740160656024 deg"
""" + PAPER_BOUNDS


def test_brute_force_tries_the_next_candidates_when_none_certifies():
    """Brute force certified nothing on this spec (its 4 best screened grid supports, zoomed,
    all fail the certification) while the design certifies 28.611 N; it now tries the next
    groups of 4, and the second certifies 29.608 N, above the design."""
    from rcc_opt.design.brute import brute_force

    r = design_toml(BRUTE_GROUPS_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective == pytest.approx(28.611, abs=1e-3)
    assert brute_force(r.problem, batches=1) == (None, None)
    x, cert = brute_force(r.problem)
    assert x is not None and not violated(cert.margins)
    assert cert.value == pytest.approx(29.6076, abs=1e-3) and r.objective < cert.value


# rich seed 229, case 22: the least worst-case peak insertion force lies in a sliver between the
# wedging limit and another scenario's rise, inside a cell of the start screen's grid
DIP_SPEC = """
name = "dip_edge"
[peg]
diameter = "34.64201440779314 mm"
[hole]
diameter = "34.660077908990516 mm"
chamfer_width = "2.8033344202059522 mm"
chamfer_angle = "29.132861257432474 deg"
depth = "97.95074505132644 mm"
[contact]
friction = 0.05432383220898947
[errors]
lateral = "1.432579152880801 mm"
angular = "0.3893438557168888 deg"
""" + PAPER_BOUNDS + """\
force_direction_error = "7.058513620789624 deg"
[objective]
minimize = "peak_insertion_force"
[limits]
max_contact_force = "75.93859218875437 N"
"""


def _against_wedging(text, brute, start, kt, lg):
    """Design ``text``: optimal below brute force's certified ``brute`` N, won by the start
    named ``start``, with K_theta and L_g in the (lo, hi) ranges ``kt``, ``lg``, against the
    wedging limit."""
    r = design_toml(text)
    assert r.status == "optimal", r.message
    assert r.objective < brute and r.solver["start"] == start, (r.objective, r.solver["start"])
    assert kt[0] < r.support["Kt"] < kt[1] and lg[0] < r.support["Lg"] < lg[1], r.support
    m = {c["name"]: c["margin"] for c in r.constraints}
    assert 0 <= m["no_wedging"] < 1e-3
    return r


def test_a_dip_below_its_grid_support_is_an_edge_start_that_solves_its_own_nlps(monkeypatch):
    """Every start ended at L_g = 0 (2.9157 N, 1.7 % above brute force's 2.8675 N); the basin,
    K_theta 19000 N mm/rad and L_g 43 mm against the wedging limit, lies inside a grid cell.
    No edge sample beats the starts, but the one at (K_theta 26184, L_g 33.3 mm), 2.924 N on the
    corners, dips 5.2 % below its step's grid support (3.085 N) and leads there.  Both parts are
    needed: without the dip rule (and the boundary start, whose run reaches the basin as well)
    there is no edge start, and with the NLP solution of the grid support's run (the same NLP)
    the edge run ends where that run did."""
    import rcc_opt.design.solve as S
    import rcc_opt.design.starts as starts

    _against_wedging(DIP_SPEC, 2.8675, "dip point", (17000, 21000), (40, 45))
    at_zero = 2.9157 * (1 + 1e-4)
    monkeypatch.setattr(starts, "EDGE_BOUNDARY", 0.0)  # no boundary point: the dip alone
    with monkeypatch.context() as mp:
        mp.setattr(starts, "EDGE_DIP", 1.0)  # no sample is a dip
        r1 = design_toml(DIP_SPEC)
        assert r1.objective > 2.9156 and r1.objective < at_zero and r1.support["Lg"] < 1e-6
    real = S._exchange
    monkeypatch.setattr(S, "_exchange", lambda *a, **kw: real(*a, **{**kw, "reuse": True}))
    # (the same start: the dip, with the NLP solutions of the runs before it)
    r2 = design_toml(DIP_SPEC)
    assert r2.objective > 2.9156 and r2.objective < at_zero, r2.objective


# plain seed 223, case 31: a dip among the samples of a step's interval sampled again
SECOND_DIP_SPEC = """
name = "second_dip"
[peg]
diameter = "37.78971485248267 mm"
[hole]
diameter = "37.79442437744064 mm"
chamfer_width = "2.4802827515464534 mm"
chamfer_angle = "43.35328714291555 deg"
depth = "60.01303238925149 mm"
[contact]
friction = 0.29606994606870163
[errors]
lateral = "0.45316829897254696 mm"
angular = "0.018005034685236464 deg"
""" + PAPER_BOUNDS


def test_a_dip_from_a_step_sampled_again_has_its_own_evaluation():
    """The dip's CaseResults, which prime its run, are bitwise those of evaluating it alone
    when it comes from the second evaluation (a 256th of its step), as an edge point's are."""
    from rcc_opt.design.screen import SCREEN_GRID

    pb, starts, x = _primed_start(SECOND_DIP_SPEC, "dip point")
    assert "edge point" not in starts
    lv = np.unique(support_grid(pb, SCREEN_GRID)["Lg"])
    assert np.isclose(np.unique(support_grid(pb, SCREEN_GRID)["Kt"]), x["Kt"], rtol=1e-12).any()
    i = int(np.searchsorted(lv, x["Lg"]))
    t = (x["Lg"] - lv[i - 1]) / (lv[i] - lv[i - 1]) * 256
    assert abs(t - round(t)) < 1e-6 and round(t) % 16 != 0  # a 256th: the second evaluation


# plain seed 241, case 6: the least worst-case peak contact force lies against the wedging limit
# between the L_g levels 16.7 and 33.3 mm of the start screen
LG_LEVEL_SPEC = """
name = "lg_level_step"
[peg]
diameter = "23.000797626343964 mm"
[hole]
diameter = "23.00700142297364 mm"
chamfer_width = "1.494370085535442 mm"
chamfer_angle = "43.79470147362264 deg"
depth = "60.997224139050324 mm"
[contact]
friction = 0.2572992155733625
[errors]
lateral = "0.8274039365825769 mm"
angular = "0.026435301612911962 deg"
""" + PAPER_BOUNDS


def test_the_l_g_step_of_an_l_g_levels_best_is_sampled():
    """Every start ended at L_g = 0 (1.6279 N, 0.74 % above brute force's 1.6160 N); the basin,
    K_theta about 26000 N mm/rad and L_g 27.5 mm against the wedging limit, lies above the
    16.7 mm level, whose best grid support (K_theta = 70711) has a feasible neighbour at
    33.3 mm: its L_g step is sampled now, as those of the EDGE_ROWS best and the K_theta
    levels' best were."""
    r = _against_wedging(LG_LEVEL_SPEC, 1.6160, "edge point", (20000, 32000), (25, 30))
    at_zero = certify(r.problem, {"Kx": 1.0, "Kt": 10879.46, "Lg": 0.0})
    assert at_zero.value > r.objective * 1.007


# plain seed 271, case 6: a valley of kinks from K_theta = 5000 N mm/rad, L_g = 33 mm up to the
# L_g = 100 mm bound, which it meets between two K_theta levels of the start screen
KINK_AT_BOUND_SPEC = """
name = "kink_at_bound"
[peg]
diameter = "12.719484621034843 mm"
[hole]
diameter = "12.740410400617433 mm"
chamfer_width = "0.6445113317001465 mm"
chamfer_angle = "36.11842448625334 deg"
depth = "15.127757385664395 mm"
[contact]
friction = 0.17654886654378987
[errors]
lateral = "0.567944980846358 mm"
angular = "0.045886200435283936 deg"
""" + PAPER_BOUNDS


def test_every_step_of_a_picked_grid_point_is_sampled():
    """Along L_g = 100 mm the value falls from 1.1109 N at the picked grid point (K_theta =
    70711) to 1.0904 N near 60000, then jumps past a kink (1.649 N at 45471, a feasible grid
    neighbour); that run stays at its start and the others end at the valley's far end, 1.0962 N
    at K_theta = 5000, L_g = 33.6 mm, 0.54 % above brute force's 1.0904 N."""
    r = design_toml(KINK_AT_BOUND_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective < 1.0903 and r.solver["start"] == "edge point", (r.objective, r.solver)
    assert 55000 < r.support["Kt"] < 65000 and r.support["Lg"] == pytest.approx(100.0)
    far = certify(r.problem, {"Kx": 1.0, "Kt": 5000.0, "Lg": 33.556})
    assert not violated(far.margins) and far.value > r.objective * 1.005


# rich fuzz seed 107, case 11 (16 corner scenarios): of its 645 edge samples 491 meet the
# constraints on the first pass at a worst value already EDGE_REFINE above the best start, no
# sample beats that start, and where steps turn infeasible needs 24 of the 491 on all scenarios
SETTLE_SPEC = """
name = "settle"
[peg]
diameter = {min = "37.613603417063395 mm", max = "37.61846449542241 mm"}
[hole]
diameter = {min = "37.70060994919327 mm", max = "37.705471027552285 mm"}
chamfer_width = "1.4503543595359774 mm"
chamfer_angle = "33.842911293142166 deg"
depth = "70.80032767048489 mm"
[contact]
friction = 0.28700939056967295
[errors]
lateral = "1.0400306631614222 mm"
angular = "0.28133738802671077 deg"
[payload]
mass = "0.06252037008155865 kg"
com_distance = "12.75053348742152 mm"
orientation = "83.0167120585177 deg"
""" + PAPER_BOUNDS


@pytest.mark.parametrize("path", ["problems/design_uncertain.toml", SETTLE_SPEC])
def test_the_bounded_edge_screen_gives_the_starts_of_evaluating_every_sample(path, monkeypatch):
    """On more than SCREEN_SPLIT scenarios the edge samples already EDGE_REFINE above the best
    start on the first pass are not evaluated on the rest (_bounded_screen, _settle): the
    starts and the CaseResults that prime their runs are bitwise those of evaluating every
    sample on every scenario, and samples were left open (and, on SETTLE_SPEC, settled).
    Each bounded screen's values and margins are those of that full evaluation where it
    evaluated a sample, infeasible where it ruled one out, and at least its bound where it
    left one open."""
    import rcc_opt.design.solve as solve
    import rcc_opt.design.starts as starts_mod
    from rcc_opt.design.problem import build_problem
    from rcc_opt.spec import load_spec
    from specs import assert_same_cases, spec_toml

    spec = (load_spec(Path(__file__).resolve().parents[1] / path) if path.endswith(".toml")
            else spec_toml(path))
    pb = build_problem(spec)
    seed = solve.run_seed(spec, pb).get("support_internal")
    bounded, settle = starts_mod._bounded_screen, starts_mod._settle
    seen = {"open": 0, "settled": 0}

    def counting(problem, pts, sc, bound):
        out = bounded(problem, pts, sc, bound)
        w, m, _, row, unk = out
        seen["open"] += int(unk.sum())
        wf, mf, _ = starts_mod._robust_eval(problem, pts, sc)
        done = np.zeros(len(w), bool)
        done[list(row)] = True
        assert np.array_equal(w[done], wf[done]) and np.array_equal(m[done], mf[done])
        assert (m[~done & ~unk] < 0).all() and (mf[~done & ~unk] < 0).all()
        assert (wf[unk] >= bound).all()
        return out

    def every(problem, pts, sc, bound):  # every sample on every scenario
        w, m, res = starts_mod._robust_eval(problem, pts, sc)
        return w, m, res, {i: i for i in range(len(w))}, np.zeros(len(w), bool)

    def counting_settle(*args):
        out = settle(*args)
        seen["settled"] += 0 if out is None else len(out[1])
        return out

    monkeypatch.setattr(starts_mod, "_bounded_screen", counting)
    monkeypatch.setattr(starts_mod, "_settle", counting_settle)
    got: dict = {}
    starts = starts_mod.design_starts(pb, seed, None, got)
    monkeypatch.setattr(starts_mod, "_bounded_screen", every)
    full: dict = {}
    assert starts == starts_mod.design_starts(pb, seed, None, full)
    assert got.keys() == full.keys() and {"edge point", "dip point"} & got.keys()
    for name in got:
        assert_same_cases(got[name], full[name], name)
    assert seen["open"] > 0
    assert seen["settled"] > 0 or path.endswith(".toml")


def test_settled_steps_turn_infeasible_where_evaluating_every_sample_says(monkeypatch):
    """_settle with _boundary_steps against the full truth, on random steps: the samples left
    open (feasible on the first pass at a value thr or more) are evaluated where their
    feasibility can move a step's first infeasible sample that decides its interval sampled
    again, so which steps are sampled again, and from where, is what every sample's
    evaluation gives.  Counting open samples feasible without _settle gives another answer
    on some of these draws (checked below), so the test can fail."""
    import rcc_opt.design.starts as starts

    rng = np.random.default_rng(5)
    k, n_steps, thr = 6, 5, 1.0
    wrong_without = 0
    for _ in range(400):
        n = k * n_steps
        m_true = np.where(rng.random(n) < 0.3, -rng.random(n), rng.random(n))
        w_true = rng.uniform(0.3, 1.6, n)
        # the first pass: margins no lower, values no higher (fewer scenarios)
        m1 = m_true + np.where(rng.random(n) < 0.5, rng.random(n), 0.0)
        w1 = w_true - np.where(rng.random(n) < 0.5, rng.uniform(0, 0.4, n), 0.0)
        low = (m1 >= 0) & (w1 < thr)
        unk = (m1 >= 0) & (w1 >= thr)
        w, m = np.where(low, w_true, np.inf), np.where(low, m_true, m1)
        start_values = rng.uniform(0.5, 1.5, n_steps)
        far_ok = rng.random(n_steps) < 0.5
        truth = starts._boundary_steps(w_true, m_true, start_values, far_ok, k, thr)
        naive = starts._boundary_steps(w, m, start_values, far_ok, k, thr)
        monkeypatch.setattr(starts, "_robust_eval", lambda problem, sub, sc: (
            w_true[sub["Kx"].astype(int)], m_true[sub["Kx"].astype(int)], None))
        pts = {v: np.arange(n, dtype=float) for v in ("Kx", "Kt", "Lg")}
        starts._settle(None, pts, None, thr, start_values, far_ok, w, m, unk, k)
        bad, cut = starts._boundary_steps(w, m, start_values, far_ok, k, thr)
        assert np.array_equal(cut, truth[1])
        assert np.array_equal(bad[cut], truth[0][cut])
        wrong_without += not (np.array_equal(naive[1], truth[1])
                              and np.array_equal(naive[0][truth[1]], truth[0][truth[1]]))
    assert wrong_without > 0


def test_boundary_steps_find_each_steps_first_infeasible_sample_and_its_refined_interval():
    """_boundary_steps on hand-made steps of 4 samples (thr 2.5): the first infeasible sample,
    and a refined interval where there is one (or an infeasible far end) and the value before
    it, the sample's or, at the first sample, the grid support's, is below thr."""
    from rcc_opt.design.starts import _boundary_steps

    ok, no = 1.0, -1.0
    m = np.array([[ok, ok, no, ok],   # infeasible at 2, 2.0 before it: refined
                  [no, ok, ok, ok],   # infeasible at 0: the grid support's 2.0 decides
                  [ok, ok, ok, ok],   # no infeasible sample, far end feasible: none
                  [ok, ok, ok, ok],   # none, but the far end is infeasible: 2.4 before it
                  [ok, no, ok, ok]])  # infeasible at 1, 3.0 before it: not below thr
    w = np.array([[1.0, 2.0, 3.0, 4.0], [9.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0],
                  [3.0, 3.0, 3.0, 2.4], [3.0, 1.0, 1.0, 1.0]])
    start = np.array([5.0, 2.0, 1.0, 1.0, 1.0])
    far_ok = np.array([True, True, True, False, True])
    bad, cut = _boundary_steps(w.ravel(), m.ravel(), start, far_ok, 4, 2.5)
    assert bad.tolist() == [2, 0, 4, 4, 1]
    assert cut.tolist() == [True, True, False, True, False]


def test_bounded_screen_evaluates_on_every_scenario_only_what_lies_below_its_bound(monkeypatch):
    """_bounded_screen with a stand-in evaluation (one first-pass scenario of four): a sample
    feasible there below the bound gets its values and margins on all four, one infeasible
    there keeps its first-pass margin, and one feasible there at the bound or above is left
    open (inf) with its first-pass margin."""
    import rcc_opt.design.screen as screen
    from rcc_opt.design.problem import Scenarios

    # (sample 0 meets the first pass's constraints exactly: a margin of 0 is met)
    w1, m1 = np.array([1.0, 3.0, 1.0, 1.0, 2.0, 5.0]), np.array([0.0, 1.0, -1.0, 1.0, 1.0, 1.0])
    wf, mf = np.array([1.5, 4.0, 2.0, 1.2, 2.5, 6.0]), np.array([0.5, 1.0, -2.0, -0.1, 0.2, 0.3])

    def fake(problem, sub, sc):
        i = sub["Kx"].astype(int)
        return (w1[i], m1[i], None) if len(sc) == 1 else (wf[i], mf[i], "all")

    monkeypatch.setattr(screen, "_first_scenarios", lambda problem, sc: np.array([0]))
    monkeypatch.setattr(screen, "_robust_eval", fake)
    pts = {v: np.arange(6, dtype=float) for v in ("Kx", "Kt", "Lg")}
    sc = Scenarios(*(np.arange(4.0) for _ in range(5)))
    w, m, res, row, unk = screen._bounded_screen(None, pts, sc, 2.0)
    assert w.tolist() == [1.5, np.inf, np.inf, 1.2, np.inf, np.inf]
    assert m.tolist() == [0.5, 1.0, -1.0, -0.1, 1.0, 1.0]
    assert unk.tolist() == [False, True, False, False, True, True]
    assert row == {0: 0, 3: 1} and res == "all"


# rich seed 347, case 28: the least worst-case peak insertion force lies against the wedging
# limit in a valley that crosses the start screen's cell K_theta 12070-29240 N mm/rad, L_g
# 16.7-33.3 mm diagonally
BOUNDARY_SPEC = """
name = "boundary_valley"
[peg]
diameter = "18.523225629010316 mm"
[hole]
diameter = "18.54568429009735 mm"
chamfer_width = "2.178000209717588 mm"
chamfer_angle = "28.897282156684952 deg"
depth = "36.29466987998034 mm"
[contact]
friction = 0.1507615524134424
[errors]
lateral = "1.4626475659913065 mm"
angular = "0.33007199964664985 deg"
[objective]
minimize = "peak_insertion_force"
[limits]
max_contact_force = "63.06652179588719 N"
""" + PAPER_BOUNDS


def test_a_valley_along_the_wedging_limit_across_a_grid_cell_is_reached(monkeypatch):
    """Every start ended at L_g = 0 (3.9187 N, 1.24 % above brute force's 3.8707 N); no edge
    sample beats them and the dip start's run ends there too, but the boundary sample at
    (K_theta 12091, L_g 23.6 mm), 0.28 % above them on the corners, leads down the valley.
    Without the boundary start (EDGE_BOUNDARY 0) the design stays at L_g = 0."""
    import rcc_opt.design.starts as starts

    _against_wedging(BOUNDARY_SPEC, 3.8707, "boundary point", (15000, 19000), (29, 34))
    _primed_start(BOUNDARY_SPEC, "boundary point")  # its run is primed with its own evaluation
    monkeypatch.setattr(starts, "EDGE_BOUNDARY", 0.0)
    r = design_toml(BOUNDARY_SPEC)
    assert r.objective > 3.9186 and r.support["Lg"] < 1e-6, (r.objective, r.support)


def test_the_boundary_sample_is_the_best_feasible_one_next_to_an_infeasible_one():
    """_boundary_sample on three hand-made intervals of 4 samples (limit 2.5): the best of the
    feasible samples below the limit whose next sample is infeasible, an interval's last
    sample counting (its next, beyond the interval, is infeasible); the lowest sample, 0.5,
    has a feasible next one and is not taken."""
    from rcc_opt.design.starts import _boundary_sample

    ok, no, inf = 1.0, -1.0, np.inf
    m = np.array([ok, ok, no, no,  ok, no, ok, ok,  ok, ok, ok, ok])
    w = np.array([3.0, 2.0, inf, inf,  1.5, inf, 1.2, 1.1,  0.5, 0.6, 0.7, 5.0])
    assert _boundary_sample(w, m, 4, 2.5) == 7  # 1.1, the last of the second interval
    assert _boundary_sample(w, m, 4, 1.15) == 7
    assert _boundary_sample(w, m, 4, 1.1) is None  # below the limit only
    w[7] = 1.6  # now the first of that interval, next to its infeasible second
    assert _boundary_sample(w, m, 4, 2.5) == 4


def test_a_boundary_start_goes_beside_a_dip_point_or_alone_never_beside_an_edge_point():
    """_edge_picks: the boundary sample is a second start beside a dip point, the only one
    where there is neither, and none beside an edge point (one found in the intervals sampled
    again: that run moves to the boundary itself) or where it is the best sample itself.  On
    SAG_EDGE_SPEC and LAST_SIXTEENTH_SPEC the edge point of an interval sampled again is the
    boundary sample, so those specs cannot tell the edge-point rule apart."""
    from rcc_opt.design.starts import _edge_picks

    assert _edge_picks("dip point", 3, 7) == [("dip point", 3), ("boundary point", 7)]
    assert _edge_picks("dip point", None, 7) == [("boundary point", 7)]
    assert _edge_picks("edge point", 3, 7) == [("edge point", 3)]
    assert _edge_picks("dip point", 7, 7) == [("dip point", 7)]
    assert _edge_picks("edge point", 3, None) == [("edge point", 3)]
    assert _edge_picks("dip point", None, None) == []


# rich seed 503, case 19: no support of the 7^3 start grid is feasible on the corners, so its
# picks are its least infeasible supports; only the GP seed's run was feasible there, and it
# ended at L_g = 0, 93.69 N, 19.7 % above brute force's 78.27 N at L_g = 25.5 mm
FINE_GRID_SPEC = """
name = "fine_grid_starts"
[peg]
diameter = "7.8246026936911495 mm"
[hole]
diameter = "7.862562314168548 mm"
chamfer_width = "2.330391796760175 mm"
chamfer_angle = "34.18986409401649 deg"
depth = "9.610308820898158 mm"
[contact]
friction = 0.30587650042974984
[errors]
lateral = {min = "-1.4288988166110068 mm", max = "1.875678038354103 mm"}
angular = {min = "-0.28572590606581844 deg", max = "0.007371189586927901 deg"}
""" + PAPER_BOUNDS.replace('[machine]\nmax_insertion_force = "100 N"\n', """\
[machine]
max_insertion_force = "100 N"
force_direction_error = "6.8250257086073045 deg"
""") + """\
[payload]
mass = "0.6034919272662449 kg"
com_distance = "11.473584816149556 mm"
orientation = "96.25701879335531 deg"
"""


def test_where_no_start_grid_support_is_feasible_a_finer_grid_gives_starts(monkeypatch):
    """The best feasible supports of the 15^3 grid on the corners are starts ("fine grid
    point"), and the design reaches brute force's basin (at most its 78.270 N, a brute-force
    certified value); without them it stays at L_g = 0 above 93 N.  Checked independently:
    no support of the 7^3 grid is feasible on the corners, some of the 15^3 grid are."""
    import rcc_opt.design.starts as starts
    from rcc_opt.design.screen import RESTORE_GRID, SCREEN_GRID

    r = design_toml(FINE_GRID_SPEC)
    assert r.status == "optimal", r.message
    assert r.objective <= 78.2701 and r.support["Lg"] > 20, (r.objective, r.support)
    pb, corners = r.problem, r.problem.corner_scenarios()
    assert not (robust_value(pb, support_grid(pb, SCREEN_GRID), corners)[1] >= 0).any()
    assert (robust_value(pb, support_grid(pb, RESTORE_GRID), corners)[1] >= 0).any()
    named = starts.design_starts(pb, None)
    names = [n for n, _ in named]
    assert names[-2:] == ["fine grid point 1", "fine grid point 2"], names
    fine = [x for n, x in named if n.startswith("fine")]
    sup = {v: np.array([x[v] for x in fine]) for v in ("Kx", "Kt", "Lg")}
    assert (robust_value(pb, sup, corners)[1] >= 0).all()  # each feasible on the corners
    assert abs(fine[0]["Lg"] - fine[1]["Lg"]) > 0.2 * pb.lg_range()[1]  # distinct L_g regions
    assert fine[0] not in starts._fine_starts(pb, corners, [fine[0]])  # one to avoid is not
    monkeypatch.setattr(starts, "_fine_starts", lambda *a: [])
    r0 = design_toml(FINE_GRID_SPEC)
    assert r0.objective > 93.0 and r0.support["Lg"] < 1e-6, (r0.objective, r0.support)


# rich seed 503, case 11: the edge point (L_g = 16.7 mm, 30.24 N on the corners) beats the
# starts but not the L_g = 0 design their runs reached (30.239 N); with the NLP solution that
# those runs stored for the same templates its run ended there, 0.63 % above brute force's
# 30.048 N at L_g = 25 mm, behind a ridge at L_g = 10 mm
EDGE_EXPLORES_SPEC = """
name = "edge_point_explores"
[peg]
diameter = "36.82830276593981 mm"
[hole]
diameter = "36.84863641500922 mm"
chamfer_width = "0.8355828796211178 mm"
chamfer_angle = "38.80821128284687 deg"
depth = "71.20824989827727 mm"
[contact]
friction = 0.2774024720700285
[errors]
lateral = "0.4568513443438178 mm"
angular = "0.08042274516845563 deg"
""" + PAPER_BOUNDS.replace('[machine]\nmax_insertion_force = "100 N"\n', """\
[machine]
max_insertion_force = "100 N"
force_direction_error = "8.620244609727733 deg"
""") + """\
[payload]
mass = "0.6001552337580355 kg"
com_distance = "26.54240677379041 mm"
orientation = "79.02559616240973 deg"
"""


def test_an_edge_point_no_better_than_a_design_reached_explores(monkeypatch):
    """The edge point's run solves its own NLPs and reaches the L_g = 25 mm basin (at most
    brute force's 30.048 N); run as before, with the stored solutions and joined paths, it
    ends at the L_g = 0 design (30.2385 N)."""
    import rcc_opt.design.solve as S

    r = design_toml(EDGE_EXPLORES_SPEC)
    assert r.status == "optimal" and r.solver["start"] == "edge point", r.solver
    assert r.objective <= 30.048 and 20 < r.support["Lg"] < 30, (r.objective, r.support)
    monkeypatch.setattr(S, "_no_better", lambda *a: False)
    r0 = design_toml(EDGE_EXPLORES_SPEC)
    assert r0.objective > 30.238 and r0.support["Lg"] < 1e-6, (r0.objective, r0.support)


def test_no_better_compares_a_feasible_start_with_the_best_feasible_phase1_design():
    """_no_better on EDGE_EXPLORES_SPEC's corners, against hand-made phase-1 entries
    (infeasible, value, name, design): the least value of the feasible entries counts (an
    infeasible one's does not), a tie is "no better", an infeasible start never is, and nor is
    one within EDGE_FAR (half a start-grid step, in the unit box of log K and L_g) of a
    feasible entry's design."""
    from rcc_opt.design.problem import build_problem
    from rcc_opt.design.solve import EDGE_FAR, _no_better
    from rcc_opt.design.worst import evaluate_worst
    from specs import spec_toml

    pb = build_problem(spec_toml(EDGE_EXPLORES_SPEC))
    c = pb.corner_scenarios()
    x = {"Kx": 14.68, "Kt": 413519.0, "Lg": 16.67}  # the edge point, about 30.24 N
    far = {"Kx": 14.86, "Kt": 334421.0, "Lg": 0.0}  # the L_g = 0 design, 0.167 away
    w = evaluate_worst(pb, x, c)
    assert not violated(w.margins)
    v = w.value

    def entries(*pairs):
        return [(bad, value, "a start", far, None) for bad, value in pairs]

    assert not _no_better(pb, x, c, [])
    assert _no_better(pb, x, c, entries((False, v * 0.99)))
    assert _no_better(pb, x, c, entries((False, v)))  # a tie: the stored solution is taken
    assert not _no_better(pb, x, c, entries((False, v * 1.01)))
    assert _no_better(pb, x, c, entries((False, v * 1.01), (False, v * 0.99)))  # the best
    assert not _no_better(pb, x, c, entries((True, v * 0.5), (False, v * 1.01)))
    # near a design reached (L_g 0.9 EDGE_FAR away, the other variables equal): its basin
    near = {**x, "Lg": x["Lg"] + 0.9 * EDGE_FAR * 100.0}
    assert not _no_better(pb, x, c, entries((False, v * 0.99))
                          + [(False, v * 1.01, "b", near, None)])
    assert _no_better(pb, x, c, entries((False, v * 0.99))
                      + [(False, v * 1.01, "b", {**near, "Lg": x["Lg"] + 1.1 * EDGE_FAR
                                                 * 100.0}, None)])
    assert not _no_better(pb, x, c, [(False, v * 0.99, "b", near, None)]
                          + [(True, v * 0.5, "c", far, None)])
    bad = {"Kx": 14.0, "Kt": 413519.0, "Lg": 16.67}  # 19.19 N, but the chamfer is not crossed
    wb = evaluate_worst(pb, bad, c)
    assert violated(wb.margins) and 0 < wb.value < v
    assert not _no_better(pb, bad, c, entries((False, wb.value * 0.5)))


def test_no_problems_design_explores_an_edge_point_near_a_design_reached(monkeypatch):
    """On problems/design_paper.toml the edge point lies 0.002 (unit box) from the design a
    run reached, in its basin: it does not explore (its own solves cost 17 % of the design
    time there for the same design)."""
    import rcc_opt.design.solve as S
    from rcc_opt.spec import load_spec

    seen = []
    real = S._no_better
    monkeypatch.setattr(S, "_no_better", lambda *a: seen.append(real(*a)) or seen[-1])
    design(load_spec(Path(__file__).resolve().parents[1] / "problems" / "design_paper.toml"))
    assert seen == [False]


def test_the_edge_point_that_explores_solves_its_own_nlps_on_its_own_path(monkeypatch):
    """On EDGE_EXPLORES_SPEC the edge point's phase-1 run gets reuse=False and paths=None
    (its own NLP solutions and no joined path), the other starts' runs a shared path."""
    import rcc_opt.design.solve as S

    calls = []
    real = S._exchange

    def spy(problem, start, scenarios, log, n_grid, **kw):
        if n_grid is None:
            calls.append((dict(start), kw.get("paths"), kw.get("reuse", True)))
        return real(problem, start, scenarios, log, n_grid, **kw)

    monkeypatch.setattr(S, "_exchange", spy)
    names = []
    real_starts = S.design_starts

    def starts_spy(*a, **kw):
        out = real_starts(*a, **kw)
        names.extend(n for n, _ in out)
        return out

    monkeypatch.setattr(S, "design_starts", starts_spy)
    design_toml(EDGE_EXPLORES_SPEC)
    assert len(names) == len(calls) and "edge point" in names
    for name, (_, paths, reuse) in zip(names, calls):
        explores = name == "edge point"
        assert (paths is None) is explores and reuse is not explores, (name, paths, reuse)


# a review's spec: a loose 20 mm shaft, horizontal with a 2 kg payload, at a given support that
# fails at the corners too; the search's verdict had named one violation ("no support within
# the bounds ... the least-violated design found ... violates no_wedging by 1.364 mm") of two
FIXED_FAILING_SPEC = """
name = "fixed_failing"
[peg]
diameter = {min = "19.95 mm", max = "19.98 mm"}
[hole]
diameter = {min = "20.05 mm", max = "20.10 mm"}
chamfer_width = "3 mm"
chamfer_angle = "45 deg"
depth = "30 mm"
[contact]
friction = {min = 0.1, max = 0.3}
[errors]
lateral = "2 mm"
angular = "0.5 deg"
[support]
lateral_stiffness = "10 N/mm"
angular_stiffness = "316228 N*mm/rad"
compliance_center = "60 mm"
[payload]
mass = "2 kg"
com_distance = "60 mm"
orientation = "90 deg"
[machine]
max_insertion_force = "50 lbf"
force_direction_error = "1 deg"
"""


def test_a_given_support_that_fails_lists_every_violation_of_its_certification(tmp_path):
    from rcc_opt.cli import main

    r = design_toml(FIXED_FAILING_SPEC)
    cert = certify(r.problem, {"Kx": 10.0, "Kt": 316228.0, "Lg": 60.0}, 41)
    bad = sorted(violated(cert.margins).items(), key=lambda kv: kv[1][0])
    assert [k for k, _ in bad] == ["no_wedging", "chamfer_crossed"], bad
    assert r.status == "infeasible" and r.support == {"Kx": 10.0, "Kt": 316228.0, "Lg": 60.0}
    assert r.message == (
        "the given support (K_x = 10 N/mm, K_theta = 3.162e+05 N mm/rad, L_g = 60 mm) violates "
        + ", ".join(f"{k} by {-m:.4g} mm" for k, (m, _) in bad) + " inside the error box (every "
        "support value is fixed in the spec: nothing to choose; free one, e.g. "
        "support.lateral_stiffness = {min = ..., max = ...}, to let the design choose it)")
    assert {c["name"]: c["margin"] for c in r.constraints} == {
        k: m for k, (m, _) in cert.margins.items()}
    p = tmp_path / "fixed_failing.toml"
    p.write_text(FIXED_FAILING_SPEC)
    assert main(["design", str(p), "--out", str(tmp_path / "o"), "--format", "none"]) == 3
    doc = __import__("json").loads((tmp_path / "o" / "design.json").read_text())
    assert doc["status"] == "infeasible" and doc["support"]["Lg_mm"] == 60.0


def test_a_given_supports_sensitivities_are_its_certification_on_the_widened_box():
    """A given support cannot adapt: its sensitivities are its certification on the box grown
    by each step (a review's support, designed for FIXED_FAILING_SPEC's box at 2 kg and then
    fixed, read "0.1 mm more lateral error costs 3.94 N" while 0.1 mm more made it infeasible);
    and where nothing breaks, the certified change (whitney1982_lg45's support)."""
    from rcc_opt.design.problem import build_problem
    from rcc_opt.spec import load_spec
    from specs import spec_toml, widened_spec

    text = FIXED_FAILING_SPEC.replace('"10 N/mm"', '"18.730450998464402 N/mm"').replace(
        '"316228 N*mm/rad"', '"398649.11706048856 N*mm/rad"').replace(
        'compliance_center = "60 mm"', 'compliance_center = "4.1207792291495 mm"')
    assert text.count("4.1207792291495 mm") == 1 and 'com_distance = "60 mm"' in text
    r = design_toml(text)
    assert r.status == "optimal", r.message
    spec = spec_toml(text)
    assert len(r.sensitivities) == 3
    for s in r.sensitivities:
        pb = build_problem(widened_spec(spec, s["parameter"], s["step"]))
        bad = violated(certify(pb, r.support, 41).margins)
        assert bad and s["breaks"] == sorted(bad, key=lambda k: bad[k][0]), s
        assert s["value"] is None  # no rate where any step breaks a constraint
        assert s["text"].endswith(f"breaks {', '.join(s['breaks'])} at the given support (its "
                                  f"values are fixed, so it cannot adapt)"), s
    root = Path(__file__).resolve().parents[1] / "problems"
    # whitney1982_lg45's support, and design_horizontal_payload's designed one fixed (its sag
    # makes the box's two ends differ: both grow)
    payload = (root / "design_horizontal_payload.toml").read_text()
    x = design(load_spec(root / "design_horizontal_payload.toml")).support
    for k, key, unit in (("Kx", "lateral_stiffness", "N/mm"), ("Kt", "angular_stiffness",
                                                             "N*mm/rad"),
                         ("Lg", "compliance_center", "mm")):
        payload = re.sub(rf"^{key} = .*$", f'{key} = "{x[k]!r} {unit}"', payload, flags=re.M)
    # and whitney1982_lg45's with a payload toward -x: its worst case at eps0 = -1.35 mm, so
    # growing the upper end alone would leave the certified value as it is (57.58 against
    # 56.58 N for 0.02 mm)
    toward_minus = ((root / "whitney1982_lg45.toml").read_text() + '\n[payload]\nmass = "1 kg"'
                    '\ncom_distance = "50 mm"\nlateral_acceleration = "-3000 mm/s^2"\n')
    changed = 0
    for spec in (load_spec(root / "whitney1982_lg45.toml"), spec_toml(payload),
                 spec_toml(toward_minus)):
        r = design(spec)
        assert r.status == "optimal" and not spec.design_variables, r.message
        # (whitney1982_lg45 has no angular error: no angular sensitivity)
        assert len(r.sensitivities) == (2 if spec.angular_error.hi == 0 else 3)
        for s in r.sensitivities:
            c = certify(build_problem(widened_spec(spec, s["parameter"], s["step"])), r.support,
                        41)
            bad = violated(c.margins)
            assert s["breaks"] == sorted(bad, key=lambda k: bad[k][0]), s
            if bad:  # the payload design's chamfer_crossed is active: more lateral error breaks it
                assert s["value"] is None and "breaks" in s["text"]
                continue
            changed += 1
            dj = c.value - r.objective
            assert s["value"] == pytest.approx(dj / s["step"], rel=1e-9, abs=1e-12)
            assert s["text"].endswith(
                "leaves the objective as it is (certified at the given support)" if dj == 0 else
                f"{'costs' if dj > 0 else 'saves'} {abs(dj):.3g} N of the objective (certified "
                f"at the given support)"), (s, dj)
    assert changed >= 5


def test_a_given_support_over_a_force_limit_is_told_the_limit_that_admits_it():
    """A review: the given support's verdict lost the search's "raise limits.max_contact_force
    to at least ..." (whitney1982_lg45 with a 1 N contact-force limit)."""
    root = Path(__file__).resolve().parents[1] / "problems"
    text = (root / "whitney1982_lg45.toml").read_text() + '\n[limits]\nmax_contact_force = "1 N"\n'
    r = design_toml(text)
    cert = certify(r.problem, r.support, 41)
    need = 1.0 - cert.margins["contact_force_limit"][0]
    assert r.status == "infeasible" and 20 < need < 100
    up = math.ceil(need * 100) / 100  # rounded up to 4 figures
    assert (f"raising limits.max_contact_force to at least {up:.4g} N would admit its forces"
            in r.message), r.message


def test_a_given_support_is_certified_even_when_every_solve_fails(monkeypatch):
    """Every support value fixed, no NLP result at all (a review's monkeypatch): the verdict is
    the given support's certification, not "failed: every IPOPT solve failed"."""
    import rcc_opt.design.solve as solve
    from rcc_opt.spec import load_spec

    spec = load_spec(Path(__file__).resolve().parents[1] / "problems" / "whitney1982_lg45.toml")
    ref = design(spec)
    monkeypatch.setattr(solve, "_exchange", lambda *a, **k: (None, None, None, None, {}))
    r = design(spec)
    assert r.status == "optimal" and "no NLP solve succeeded" in r.message, r.message
    assert r.objective == pytest.approx(ref.objective, rel=1e-12)
    assert [s["text"] for s in r.sensitivities] == [s["text"] for s in ref.sensitivities]


def test_a_given_support_outside_the_model_is_not_searched_again_with_the_tilt_rows(
        monkeypatch):
    """The second search with the tilt rows (model_validity violated) can move a design, not a
    given support: its verdict is its certification, so it runs once (a review: twice)."""
    from dataclasses import replace

    import rcc_opt.design.solve as solve
    from rcc_opt.spec import load_spec

    root = Path(__file__).resolve().parents[1] / "problems"
    for name, runs in (("whitney1982_lg45", 1), ("design_paper", 2)):
        ref = design(load_spec(root / f"{name}.toml"))
        bad = replace(ref, worst=replace(ref.worst, margins={**ref.worst.margins,
                                                             "model_validity": (-1.0, 0)}))
        calls = []
        monkeypatch.setattr(solve, "_design", lambda *a, **k: calls.append(k) or bad)
        solve.design(load_spec(root / f"{name}.toml"), explain=False)
        assert len(calls) == runs, (name, calls)
        monkeypatch.undo()
