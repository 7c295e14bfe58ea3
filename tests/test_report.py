"""Reports: every file written, numbers equal to design.json, PDF text, labelled figures,
atomic failure.  The built-in design problem is solved once (module fixture)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import pytest

from rcc_opt import __version__
from rcc_opt.report import design_document, evaluate_document, fmt, write_design_report
from rcc_opt.report import write as report_write
from rcc_opt.report.doc import Figure, math_to_text, render_markdown, render_typst, Para, Table
from rcc_opt.report.fmt import SOFT_BREAK, num, typst_text

ROOT = Path(__file__).resolve().parents[1]

UNIT = re.compile(r"\((N|mm|rad|deg|N mm|-|1/mm)\)$")
DESIGN_SECTIONS = ["Summary", "Specification", "Constraints and margins",
                   "Active constraints and sensitivities", "Seed versus NLP", "Certification",
                   "Certified worst case", "Reference supports on the same box",
                   "Equations at the certified worst case", "Insertion at the worst cases"]
FIGURES = ["fig_error_box", "fig_history", "fig_lifecycle", "fig_jamming"]


@pytest.fixture(scope="module")
def designed():
    from rcc_opt.design.record import design_record
    from rcc_opt.design.solve import design
    from rcc_opt.spec import builtin_spec

    result = design(builtin_spec("design"))
    assert result.status == "optimal", result.message
    return result, design_record(result)


@pytest.fixture(scope="module")
def report_dir(designed, tmp_path_factory):
    result, doc = designed
    out = tmp_path_factory.mktemp("design_report")
    paths = write_design_report(result, doc, out, ("md", "pdf"))
    return out, paths


@pytest.fixture(scope="module")
def evaluation():
    from rcc_opt.evaluate import evaluate_spec
    from rcc_opt.spec import load_spec

    root = Path(__file__).resolve().parents[1]
    return evaluate_spec(load_spec(root / "problems" / "whitney1982_lg45.toml"))


# -------------------------------------------------------------------------------- formatting

@pytest.mark.parametrize("x, text", [(1.0, "1"), (5000.0, "5000"), (53000.0, "53000"),
                                     (3.858665825382155, "3.859"), (0.008726646, "0.008727"),
                                     (-1.35, "-1.35"), (7.694e-4, "7.694e-4"), (1.3e-10, "1.3e-10"),
                                     (None, "-"), (float("nan"), "-"), (0.0, "0")])
def test_num(x, text):
    assert num(x) == text


def test_fmt_units():
    assert fmt(3.8587, "mm") == "3.859 mm"
    assert fmt(None, "mm") == "-"


def test_typst_escaping_roundtrips_through_the_compiler(tmp_path):
    import pypdf
    import typst

    nasty = "a #b $c$ *d* _e_ @f <g> [h] `i` ~j // k \\ l = m - n + o 'p' \"q\" {r}"
    src = tmp_path / "t.typ"
    src.write_text(render_typst([Para(nasty), Table(["#", "$"], [[nasty, "x_1"]])]))
    pdf = tmp_path / "t.pdf"
    typst.compile(str(src), output=str(pdf), ignore_system_fonts=True)
    text = pypdf.PdfReader(str(pdf)).pages[0].extract_text()
    assert "#b" in text and "@f" in text and "<g>" in text and "[h]" in text
    assert typst_text("#") == "\\#"


def test_math_to_text():
    assert math_to_text('theta_m = sqrt(2 c) = 0.07 "rad"') == "θ_m = √(2 c) = 0.07 rad"


# -------------------------------------------------------------------------------- design report

def test_every_report_file_exists(report_dir):
    out, paths = report_dir
    names = {p.name for p in paths}
    assert names == {"report.md", "report.pdf", *(f + ".png" for f in FIGURES)}
    from specs import DESIGN_REPORT_FILES  # the stale-file tests' staged earlier runs

    assert names == set(DESIGN_REPORT_FILES)
    for p in paths:
        assert p.exists() and p.stat().st_size > 1000, p
        assert p.parent == out
    assert not list(out.glob(".report-*")), "temporary folder left behind"
    assert not list(out.glob("*.svg")) and not list(out.glob("*.typ"))


def test_markdown_numbers_equal_design_json(designed, report_dir):
    result, doc = designed
    md = (report_dir[0] / "report.md").read_text()
    s = doc["support"]
    for text in (fmt(s["Kx_N_per_mm"], "N/mm"), fmt(s["Ktheta_Nmm_per_rad"], "N mm/rad"),
                 fmt(s["Lg_mm"], "mm"), fmt(doc["objective"]["value"], "N"),
                 fmt(doc["worst_case"]["peak_insertion_force_N"], "N"),
                 fmt(doc["seed"]["objective"], "N"), fmt(doc["seed"]["gap"], "N")):
        assert text in md, text
    rows = {r.split("|")[1].strip(): r.split("|")[2].strip()
            for r in md.splitlines() if r.startswith("| ") and r.count("|") == 3}
    assert rows["lateral stiffness K\\_x"] == fmt(s["Kx_N_per_mm"], "N/mm")
    assert rows["compliance-centre distance L\\_g (above the peg tip)"] == fmt(s["Lg_mm"], "mm")
    assert rows["certified worst-case peak contact force"] == fmt(doc["objective"]["value"], "N")
    # spec, hash and version named
    spec = result.problem.spec
    assert spec.sha256 in md and __version__ in md and spec.name.replace("_", "\\_") in md
    for sens in doc["sensitivities"]:
        assert sens["text"] in md
    assert "raising the minimum lateral stiffness K\\_x by 1 N/mm costs" in md
    # relative figure links that resolve
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert not Path(link).is_absolute() and (report_dir[0] / link).exists()
    for sec in DESIGN_SECTIONS:
        assert f"## {sec}" in md, sec


def test_pdf_text_holds_the_design(designed, report_dir):
    import pypdf

    result, doc = designed
    reader = pypdf.PdfReader(str(report_dir[0] / "report.pdf"))
    text = "\n".join(p.extract_text() for p in reader.pages)
    flat = re.sub(r"\s+", " ", text)
    s = doc["support"]
    for value in (num(s["Kx_N_per_mm"]), num(s["Ktheta_Nmm_per_rad"]), num(s["Lg_mm"]),
                  num(doc["objective"]["value"]), doc["spec_sha256"][:16]):
        assert value in flat, value
    for sec in DESIGN_SECTIONS:
        assert sec in flat, sec
    assert f"1 / {len(reader.pages)}" in flat  # page numbers
    assert "(1)" in flat and "Figure 1" in flat  # numbered equations and figure captions


def test_no_unit_of_several_words_carries_an_exponent(designed, evaluation):
    """typst sets `179.3 "N mm"^2` as "179.3N mm²" (the attachment drops the space before the
    text, and reads as (N mm)²): a unit with an exponent is written `"N" "mm"^2`."""
    from rcc_opt.report.doc import Equations

    result, doc = designed
    maths = [e.math for blocks in (design_document(result, doc), evaluate_document(evaluation))
             for b in blocks if isinstance(b, Equations) for e in b.items]
    assert any('"mm"^2' in m for m in maths)  # the [22] coefficients are among them
    bad = [m for m in maths if re.search(r'"[^"]* [^"]*"\^', m)]
    assert not bad, bad


def test_seed_notes_explain_an_inaccurate_status_and_the_lg_floor(designed):
    """The seed table's cvxpy status optimal_inaccurate and an L_g of 0.001 mm against a bound
    of 0 are explained beside it, and only when they occur."""
    import copy

    result, doc = designed

    def notes(status, lg):
        d = copy.deepcopy(doc)
        d["seed"]["status"] = status
        d["seed"]["support"]["Lg_mm"] = lg
        return [b.text for b in design_document(result, d)
                if isinstance(b, Para) and b.text.startswith("Note: ") and "GP" in b.text]

    both = notes("optimal_inaccurate", 0.0010000000711369657)
    assert len(both) == 1 and "AlmostSolved" in both[0] and "floor" in both[0]
    assert notes("optimal", 12.5) == []
    only = notes("optimal", 0.001)
    assert len(only) == 1 and "floor" in only[0] and "AlmostSolved" not in only[0]
    assert "lower bound of 0 mm" in only[0]
    # an L_g bound at or above the floor: the seed's 0.001 mm is then no floor to explain
    pb = result.problem
    lo, hi = pb.bounds["Lg"]
    try:
        pb.bounds["Lg"] = (0.001, hi)
        assert notes("optimal", 0.001) == []
    finally:
        pb.bounds["Lg"] = (lo, hi)


def test_reference_supports_compared(designed, report_dir):
    md = (report_dir[0] / "report.md").read_text()
    table = md.split("## Reference supports on the same box")[1].split("## ")[0]
    for name in ("chosen", "GP seed", "bound midpoint", "no RCC", "Draper 4B"):
        assert name in table
    # every row's worst values are the maxima over the 41 x 41 grid, computed here from the
    # problem's evaluation (a min, a mean or another grid in the report would differ); the
    # chosen support's is no worse than its certified value (grid plus polish)
    result, doc = designed
    pb = result.problem
    grid = pb.grid_scenarios(41)
    rows = {r.split("|")[1].strip().replace("\\_", "_"): r.split("|")
            for r in table.splitlines() if r.startswith("| ")}
    from rcc_opt.report.physics import reference_supports

    checked = 0
    for name, sup, _ in reference_supports(result):
        if sup is None:
            continue
        res = pb.evaluate(sup, grid)
        obj = pb.objective_values(res)
        row = rows[name]
        assert float(row[5].split()[0]) == pytest.approx(float(np.nanmax(obj)), rel=6e-4), name
        assert float(row[6].split()[0]) == pytest.approx(
            float(np.nanmax(res.peak_insertion_force)), rel=6e-4), name
        checked += 1
    assert checked >= 4
    chosen = rows["chosen (certified design)"]
    assert float(chosen[5].split()[0]) <= doc["objective"]["value"] * (1 + 1e-9)


def test_figures_have_labelled_axes_with_units(designed):
    result, doc = designed
    figs = [b for b in design_document(result, doc) if isinstance(b, Figure)]
    assert [f.stem for f in figs] == FIGURES
    for f in figs:
        axes = f.figure().get_axes()
        assert axes, f.stem
        for ax in axes:
            assert UNIT.search(ax.get_ylabel()), (f.stem, ax.get_ylabel())
            if ax.get_label() == "<colorbar>":
                continue
            shared = ax.get_shared_x_axes().get_siblings(ax)
            xl = [a.get_xlabel() for a in shared if a.get_xlabel()]
            assert xl and all(UNIT.search(x) for x in xl), (f.stem, xl)
        assert f.caption


def test_error_box_colour_bar_fits_and_the_map_ends_at_the_box(designed):
    """The colour bar, its ticks and its label inside the figure (the one-panel layout cut them
    off), and the heat map's cells end on the box's outline (they spilled half a cell past)."""
    from matplotlib.collections import QuadMesh

    result, doc = designed
    fig = next(b for b in design_document(result, doc)
               if isinstance(b, Figure) and b.stem == "fig_error_box").figure()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer, page = canvas.get_renderer(), fig.bbox
    for ax in fig.get_axes():
        bb = ax.get_tightbbox(renderer)
        assert page.x0 - 1 <= bb.x0 and bb.x1 <= page.x1 + 1, (ax.get_label(), bb, page)
        assert page.y0 - 1 <= bb.y0 and bb.y1 <= page.y1 + 1, (ax.get_label(), bb, page)
    panels = [ax for ax in fig.get_axes() if ax.get_label() != "<colorbar>"]
    assert len(panels) < len(fig.get_axes())  # a colour bar is drawn
    for ax in panels:
        xy = next(c for c in ax.collections if isinstance(c, QuadMesh)).get_coordinates()
        outline = ax.lines[0]  # the error box, drawn first
        for k, data in enumerate((outline.get_xdata(), outline.get_ydata())):
            assert xy[..., k].min() == pytest.approx(min(data), abs=1e-12)
            assert xy[..., k].max() == pytest.approx(max(data), abs=1e-12)


def test_wedging_lines_of_one_friction_share_a_colour_and_variants_are_hatched(designed):
    """Life-cycle plot: the wedging angle and depth of each friction in that friction's colour,
    one colour per friction (all the depths were grey, alike); history: a configuration's
    variants (tip contact, reverse two-point) hatched beside the plain ones' shades."""
    from matplotlib.colors import to_hex

    from rcc_opt.report.figures import CONFIG_HATCH

    result, doc = designed
    figs = {b.stem: b for b in design_document(result, doc) if isinstance(b, Figure)}
    ax = figs["fig_lifecycle"].figure().get_axes()[0]
    col = {}
    for ln in ax.get_lines():
        m = re.search(r"^wedging (angle|depth) .*\(mu = ([0-9.]+)\)$", ln.get_label())
        if m:
            col.setdefault(m.group(2), set()).add(to_hex(ln.get_color()))
    assert len(col) == 2, col  # the built-in problem's friction range: two extremes
    assert all(len(c) == 1 for c in col.values()) and len(set.union(*col.values())) == 2
    leg = figs["fig_history"].figure().legends[0]
    hatch = {t.get_text(): getattr(h, "get_hatch", lambda: None)()
             for t, h in zip(leg.get_texts(), leg.legend_handles)}
    variants = {n.replace("_", " ") for n in CONFIG_HATCH}
    assert variants & set(hatch), hatch  # the built-in cases have tip and reverse segments
    assert {k for k, v in hatch.items() if v} == variants & set(hatch), hatch


def test_lifecycle_depth_axis_starts_just_below_what_it_draws(designed):
    """The log depth axis was fixed at 0.01 mm: an empty decade below the histories (0.1 mm)."""
    result, doc = designed
    figs = {b.stem: b for b in design_document(result, doc) if isinstance(b, Figure)}
    ax = figs["fig_lifecycle"].figure().get_axes()[0]
    least = min(min(x for x in ln.get_xdata() if x > 0) for ln in ax.get_lines()
                if len(ln.get_xdata()) > 2)  # curves (axvline's data is 2 points in axes units)
    least = min([least] + [ln.get_xdata()[0] for ln in ax.get_lines()
                           if ln.get_label().startswith("wedging depth")])
    lo, hi = ax.get_xlim()
    assert 0.5 * least <= lo < least and hi / lo >= 10, (lo, least, hi)
    # the legend below the axes, not over the curves' start (that decade was its room)
    assert ax.get_legend() is None and len(ax.figure.legends) == 1


def test_failed_pdf_leaves_no_report_files(designed, tmp_path, monkeypatch):
    result, doc = designed

    def boom(path):
        raise RuntimeError("typst failed")

    monkeypatch.setattr(report_write, "compile_typst", boom)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="typst failed"):
        write_design_report(result, doc, out, ("md", "pdf"))
    assert list(out.iterdir()) == []


def test_markdown_only(designed, tmp_path):
    result, doc = designed
    paths = write_design_report(result, doc, tmp_path, ("md",))
    assert {p.name for p in paths} == {"report.md", *(f + ".png" for f in FIGURES)}
    with pytest.raises(ValueError):
        write_design_report(result, doc, tmp_path, ("html",))


# -------------------------------------------------------------------------------- evaluate report

def test_evaluate_report(evaluation, tmp_path):
    import pypdf

    paths = report_write.write_evaluate_report(evaluation, tmp_path, ("md", "pdf"))
    assert {p.name for p in paths} == {"report.md", "report.pdf", "fig_history.png",
                                       "fig_lifecycle.png", "fig_jamming.png"}
    from specs import EVALUATE_REPORT_FILES  # the stale-file tests' staged earlier runs

    assert {p.name for p in paths} == set(EVALUATE_REPORT_FILES)
    md = (tmp_path / "report.md").read_text()
    rec = evaluation.record()
    for c in rec["cases"]:
        for key, unit in (("peak_insertion_force_N", "N"), ("peak_contact_force_N", "N"),
                          ("l2_mm", "mm"), ("lstar_mm", "mm")):
            assert fmt(c[key], unit) in md, key
    # the paper's worked example: l2 = 5.83 mm, l* = 10.3 mm, peak F_z 9.34 N (EQUATIONS.md)
    assert "5.836 mm" in md and "10.3 mm" in md and "9.341 N" in md
    assert evaluation.spec.sha256 in md
    text = " ".join(p.extract_text() for p in pypdf.PdfReader(str(tmp_path / "report.pdf")).pages)
    assert "Cases" in text and "Support" in text and "53000" in text
    for f in (b for b in evaluate_document(evaluation) if isinstance(b, Figure)):
        for ax in f.figure().get_axes():
            assert UNIT.search(ax.get_ylabel()), (f.stem, ax.get_ylabel())


def test_report_specs_evaluates_a_fixed_spec(tmp_path):
    import json

    root = Path(__file__).resolve().parents[1]
    paths = report_write.report_specs([root / "problems" / "whitney1982_lg1.toml"], tmp_path, ("md",))
    out = tmp_path / "whitney1982_lg1"
    assert out / "evaluation.json" in paths and (out / "report.md").exists()
    doc = json.loads((out / "evaluation.json").read_text())
    assert fmt(doc["support"]["Lg_mm"], "mm") in (out / "report.md").read_text()
    assert not (out / "design.json").exists()


def test_markdown_render_is_plain_text_safe():
    md = render_markdown([Table(["a|b"], [["x_y*z"]])])
    assert "a\\|b" in md and "x\\_y\\*z" in md
    # a soft break (where the PDF may wrap a dotted key) is not in the markdown: a key copied
    # from it is the key
    md = render_markdown([Table([f"errors.{SOFT_BREAK}lateral (mm)"], [["1"]])])
    assert "| errors.lateral (mm) |" in md and SOFT_BREAK not in md
    assert SOFT_BREAK in render_typst([Table([f"errors.{SOFT_BREAK}lateral"], [["1"]])])


def test_a_built_in_spec_is_named_as_in_the_package():
    from rcc_opt.report.content import title_block
    from rcc_opt.spec import builtin_spec, load_spec

    assert title_block("design", builtin_spec("design")).lines[-3] == (
        "spec: built-in (rcc_opt/data/design_builtin.toml)")
    path = str(ROOT / "problems" / "design_paper.toml")
    assert title_block("design", load_spec(path)).lines[-3] == f"spec: {path}"


def _fixed_payload_spec(tmp_path, Lg="0 mm", payload=True):
    text = (ROOT / "problems" / "whitney1982_lg45.toml").read_text()
    import re

    text = re.sub(r'compliance_center = "[^"]*"', f'compliance_center = "{Lg}"', text)
    if payload:
        text += '\n[payload]\nmass = "1.2 kg"\ncom_distance = "60 mm"\norientation = "30 deg"\n'
    f = tmp_path / ("payload.toml" if payload else "plain.toml")
    f.write_text(text)
    return f


def test_compliance_centre_at_the_tip_reports(tmp_path):
    """L_g = 0 is allowed: eq. [82] is written without its 1/L_g, so the reports do not divide
    by zero (they did: ZeroDivisionError in lstar_eq82)."""
    from rcc_opt.evaluate import evaluate_spec
    from rcc_opt.report import write_evaluate_report
    from rcc_opt.spec import load_spec

    ev = evaluate_spec(load_spec(_fixed_payload_spec(tmp_path, payload=False)))
    assert ev.support.Lg == 0.0
    paths = write_evaluate_report(ev, tmp_path / "out", formats=("md",))
    assert any(p.name == "report.md" for p in paths)


def test_evaluate_includes_the_payload_sag(tmp_path):
    """evaluate applies the payload's sag to the rest pose as design does, and says so."""
    from rcc_opt.design.seed import payload_sag
    from rcc_opt.evaluate import evaluate_spec
    from rcc_opt.spec import load_spec

    plain = evaluate_spec(load_spec(_fixed_payload_spec(tmp_path, "20 mm", payload=False)))
    spec = load_spec(_fixed_payload_spec(tmp_path, "20 mm"))
    loaded = evaluate_spec(spec)
    de, dt = payload_sag(spec, loaded.support.Kx, loaded.support.Kt, loaded.support.Lg)
    assert de != 0 and dt != 0
    assert np.allclose(loaded.cases.eps0, plain.cases.eps0 + de)
    assert np.allclose(loaded.cases.theta0, plain.cases.theta0 + dt)
    assert any("payload sag included" in n for n in loaded.notes)
    assert not np.allclose(loaded.cases.peak_contact_force, plain.cases.peak_contact_force)


def test_written_files_get_the_usual_mode(tmp_path):
    """Atomic writes go through mkstemp (mode 0600); the file ends with open()'s mode, 0644
    under the usual umask 022."""
    import os

    from rcc_opt.io import write_text_atomic

    mask = os.umask(0)
    os.umask(mask)
    p = write_text_atomic(tmp_path / "a.txt", "x")
    with open(tmp_path / "b.txt", "w") as f:
        f.write("x")
    assert os.stat(p).st_mode & 0o777 == os.stat(tmp_path / "b.txt").st_mode & 0o777
    assert os.stat(p).st_mode & 0o777 == 0o666 & ~mask


def test_exact_check_paragraph_and_its_warning(designed, monkeypatch):
    """The worst case re-run with exact geometry is reported; where the exact solver disagrees
    (here made to stop on the chamfer) the report says the closed forms are out of range."""
    import rcc_opt.verify as verify
    from rcc_opt.report.doc import Para

    from rcc_opt.design.record import design_record

    result, doc = designed

    def text():  # the report prints the check design.json carries
        return " ".join(b.text for b in design_document(result, design_record(result))
                        if isinstance(b, Para))

    assert "Exact-geometry check of this case" in text() and "Warning" not in text()
    real = verify.exact_check

    def blocked(*a, **k):
        return {**real(*a, **k), "stop_reason": "blocked", "same_sequence": False,
                "sequence": "chamfer > one_point_lip | chamfer > blocked"}

    monkeypatch.setattr(verify, "exact_check", blocked)
    assert "Warning: here the exact geometry disagrees (it stops: blocked)" in text()


@pytest.mark.parametrize("change, warned", [
    ({"peak_insertion_force_rel": 0.2286, "peak_insertion_force_closed_N": 10.4,
      "peak_insertion_force_exact_N": 13.48}, "the peak insertion force by 22.9 % (10.4 N "
     "closed, 13.48 N exact)"),
    ({"peak_contact_force_rel": 0.06, "peak_insertion_force_rel": 0.07,
      "peak_contact_force_closed_N": 2.0, "peak_contact_force_exact_N": 2.128,
      "peak_insertion_force_closed_N": 3.0, "peak_insertion_force_exact_N": 3.226},
     "the peak contact force by 6 % (2 N closed, 2.128 N exact) and the peak insertion force by "
     "7 % (3 N closed, 3.226 N exact)"),
    ({"peak_insertion_force_rel": 0.049}, None),
    # sequences that differ at the end of the hole with agreeing peaks: reported, not warned
    ({"same_sequence": False, "sequence": "chamfer > one_point_lip | chamfer > one_point_lip > line"}, None),
])
def test_exact_check_warns_on_large_force_differences(designed, monkeypatch, change, warned):
    """A peak force more than 5 % off the exact geometry's is warned about (the case of a random
    spec: 10.4 N closed against 13.5 N exact at theta0/mu = 1.1); a sequence difference alone is
    not."""
    import rcc_opt.verify as verify
    from rcc_opt.report.doc import Para

    from rcc_opt.design.record import design_record

    result, _ = designed
    real = verify.exact_check
    monkeypatch.setattr(verify, "exact_check", lambda *a, **k: {**real(*a, **k), **change})
    doc = design_record(result)
    assert (doc["exact_check"]["warning"] is None) == (warned is None)
    text = " ".join(b.text for b in design_document(result, doc) if isinstance(b, Para))
    assert "Exact-geometry check of this case" in text
    if warned is None:
        assert "Warning" not in text
    else:
        head = "Warning: here the closed forms and the exact geometry differ in "
        assert head in text and "(more than 5 %)" in text
        said = text.split(head)[1].split(" (more than 5 %)")[0]
        assert said == warned, said
    if "sequence" in change:
        assert "configuration sequences differ: chamfer > one_point_lip | " in text


def test_prebuilt_figures_give_the_same_report(designed):
    """design_document with figures built beforehand (the command line builds them while the
    exact check runs in a child) is the report built in one go: the same blocks, and figures
    that draw to the same bytes.  (Both paths use design_figures; that its figures are those
    of the earlier inline code was checked by hand on the change: byte-identical PNGs.)"""
    from rcc_opt.report.content import design_document, design_figures
    from rcc_opt.report.doc import Figure
    from rcc_opt.report.write import _render

    result, doc = designed
    a = design_document(result, doc)
    b = design_document(result, doc, design_figures(result))

    def plain(blocks):
        return [(type(x).__name__, {k: v for k, v in vars(x).items() if k != "fig"})
                for x in blocks]

    assert plain(a) == plain(b) and len(a) > 10
    fa, fb = ([x for x in blocks if isinstance(x, Figure)] for blocks in (a, b))
    assert sorted(f.stem for f in fa) == sorted(FIGURES)
    assert _render(fa, ["png"]) == _render(fb, ["png"])


def test_figures_drawn_beforehand_are_not_drawn_again(designed, tmp_path, monkeypatch):
    """design_figures builds no figure (Drawings build where they are drawn); render_figures
    draws them (as the command line does while the exact check runs) and writing the report
    then draws nothing, with the same files as a report drawn in one go."""
    import rcc_opt.report.write as W
    from rcc_opt.report.content import design_figures, figure_drawings

    result, doc = designed
    figs = design_figures(result)
    drawings = figure_drawings(figs)
    assert len(drawings) == len(FIGURES) and all(d._fig is None for d in drawings)
    monkeypatch.setenv("RCC_OPT_SERIAL", "1")  # count the draws in this process
    drawn = []
    real = W._figure_bytes

    def counting(fig, kind):
        drawn.append(kind)
        return real(fig, kind)

    monkeypatch.setattr(W, "_figure_bytes", counting)
    W.render_figures(drawings, ("md",))
    assert drawn == ["png"] * len(FIGURES) and all(set(d.rendered) == {"png"} for d in drawings)
    drawn.clear()
    W.write_design_report(result, doc, tmp_path / "pre", formats=("md",), figures=figs)
    assert drawn == []  # every figure's PNG was known
    W.write_design_report(result, doc, tmp_path / "inline", formats=("md",))
    assert len(drawn) == len(FIGURES)
    for name in sorted(p.name for p in (tmp_path / "inline").iterdir()):
        assert (tmp_path / "pre" / name).read_bytes() == (tmp_path / "inline" / name).read_bytes()


def test_history_figure_labels_stay_inside_the_figure_for_small_and_large_values():
    """The history figure's margins are fixed: its tick labels are short (a power of ten
    beside the axis), so every y label stays inside the figure, even for a tilt of 1e-3 rad
    (a failed design's "-0.0010" ran "tilt theta (rad)" out of it) or a moment of 1e5 N mm."""
    import pandas as pd

    from rcc_opt.report.figures import history_figure

    l = np.linspace(0, 30, 61)
    h = pd.DataFrame({"depth": l, "configuration": ["chamfer"] * 5 + ["one_point_lip"] * 56,
                      "F_z": 60 * np.exp(-l), "F_x": -28.7 + 0 * l, "M": 1.2e5 * l / 30,
                      "theta": -0.3e-3 + 1e-3 * np.sin(l / 5), "contact_force": 30 + 0 * l})
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = history_figure([h, h], ["A", "B"])
    canvas = FigureCanvasAgg(fig)  # the report's figures have no canvas until saved
    canvas.draw()
    renderer, width = canvas.get_renderer(), fig.bbox.width
    for ax in fig.axes:
        bb = ax.get_tightbbox(renderer)  # the axes with its labels, ticks and offset text
        assert 0 <= bb.x0 and bb.x1 <= width, (ax.get_ylabel(), bb)
        assert max(len(t.get_text()) for t in ax.get_yticklabels()) <= 5


def test_the_seed_row_says_its_status_is_the_gp_solves(designed):
    """A review read the seed's "optimal" as a verdict on a support that wedges: the status is
    the GP solve's, and the caption says the seed may wedge by [49]."""
    from rcc_opt.report import design_document
    from rcc_opt.report.doc import Table

    result, doc = designed
    t = next(b for b in design_document(result, doc) if isinstance(b, Table)
             and b.caption.startswith("The GP seed against the NLP"))
    assert t.rows[0][0] == "GP seed (closed-form bound)"
    assert t.rows[0][5] == f"GP {doc['seed']['status']}"
    assert "not a certification" in t.caption and "may still wedge by [49]" in t.caption


def test_the_summary_names_the_support_values_on_their_bounds(designed):
    """At a glance: values the spec's bounds decide (active support-bound constraints)."""
    from rcc_opt.report import design_document
    from rcc_opt.report.content import on_bounds
    from rcc_opt.report.doc import Heading, Para

    result, doc = designed
    active = [c["name"] for c in doc["constraints"] if c["name"].startswith("support.")
              and c["active"]]
    blocks = design_document(result, doc)
    summary = blocks[[i for i, x in enumerate(blocks) if isinstance(x, Heading)][0]:]
    summary = summary[:[i for i, x in enumerate(summary) if isinstance(x, Heading)][1]]
    paras = [x.text for x in summary if isinstance(x, Para)]
    assert active, "the fixture's design has no support value on a bound"
    assert any(t.startswith("On the bounds: ") for t in paras), paras
    for name in active:
        assert f"({name})" in on_bounds(doc)
    one = {"support": doc["support"], "constraints": [
        {"name": "support.compliance_center.max", "active": True},
        {"name": "support.lateral_stiffness.min", "active": False}]}
    assert on_bounds(one) == (
        f"On the bounds: L_g = {fmt(doc['support']['Lg_mm'], 'mm')} at its maximum "
        "(support.compliance_center.max). The spec's bounds, not the insertion, set this value; "
        "\"Active constraints and sensitivities\" gives what moving a bound would change.")
    assert on_bounds({"support": doc["support"], "constraints": []}) == ""


def test_an_active_geometric_constraint_points_to_the_study_that_prices_it():
    """No multiplier prices chamfer_crossed, no_wedging or force_direction (a review: "chamfer
    crossed is active" left the value of a wider chamfer unsaid): the item names the trade study
    that shows it, with keys a [[study.sweep]] accepts; a precheck reason is left alone."""
    from rcc_opt.design.record import design_record
    from rcc_opt.design.solve import design
    from rcc_opt.report import design_document
    from rcc_opt.report.content import ACTIVE_HINT
    from rcc_opt.report.doc import Bullets
    from rcc_opt.spec import load_spec
    from rcc_opt.study.plan import key_kind

    for hint in ACTIVE_HINT.values():
        keys = re.findall(r"sweeping ([a-z_.]+) or ([a-z_.]+)|sweeping ([a-z_.]+)", hint)
        for k in (x for t in keys for x in t if x):
            key_kind(k, "test")  # raises for a key a study cannot sweep
    root = Path(__file__).resolve().parents[1] / "problems"
    r = design(load_spec(root / "design_horizontal_payload.toml"))
    doc = design_record(r)
    assert any(c["name"] == "chamfer_crossed" and c["active"] for c in doc["constraints"])
    items = [i for b in design_document(r, doc) if isinstance(b, Bullets) for i in b.items]
    assert ("chamfer crossed is active; no multiplier gives its price here: a trade study "
            "sweeping hole.chamfer_width shows what a wider chamfer is worth.") in items, items
    r = design(load_spec(root / "design_infeasible.toml"))  # precheck: the reason says it all
    items = [i for b in design_document(r, design_record(r)) if isinstance(b, Bullets)
             for i in b.items]
    assert not any("no multiplier" in i for i in items)
