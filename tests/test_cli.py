"""The command line as a user scripts it: subcommands, JSON contract, exit codes, files."""
import csv
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from rcc_opt.units import format_value
from specs import DRAPER_4B_SUPPORT, WHITNEY_PARTS, spec_toml

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = sorted((ROOT / "problems").glob("*.toml"))


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "rcc_opt", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_help_lists_subcommands(tmp_path):
    p = cli("--help", cwd=tmp_path)
    assert p.returncode == 0
    for c in ("design", "evaluate", "verify", "report"):
        assert c in p.stdout


def test_evaluate_json_contract_and_paper_values(tmp_path):
    p = cli("evaluate", str(ROOT / "problems" / "whitney1982_lg45.toml"), "--json", "--format", "none",
            cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert set(doc["support"]) == {"Kx_N_per_mm", "Ktheta_Nmm_per_rad", "Lg_mm"}
    keys = {"eps0_mm", "theta0_rad", "mu", "configurations", "l2_mm", "l2p_mm", "theta2_rad",
            "lstar_mm", "peak_insertion_force_N", "peak_insertion_depth_mm", "peak_contact_force_N",
            "peak_contact_depth_mm", "wedging", "jamming", "chamfer_crossed"}
    assert all(keys <= set(c) for c in doc["cases"])
    c = doc["cases"][0]
    assert c["eps0_mm"] == 1.35 and c["configurations"][:3] == ["chamfer", "one_point_lip", "two_point"]
    assert c["l2_mm"] == pytest.approx(5.83, abs=0.01)  # 0.5002 in = 12.70508 mm: l2 = 5.836
    assert c["peak_insertion_force_N"] == pytest.approx(9.34, abs=0.01)
    lg1 = json.loads(cli("evaluate", str(ROOT / "problems" / "whitney1982_lg1.toml"), "--json",
                         "--format", "none", cwd=tmp_path).stdout)
    assert lg1["cases"][0]["l2_mm"] is None and "line" in lg1["cases"][0]["configurations"]


def test_evaluate_history_csv(tmp_path):
    p = cli("evaluate", "--history", str(tmp_path / "h"), "--format", "none", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    files = sorted((tmp_path / "h").glob("case_*.csv"))
    assert files
    rows = list(csv.DictReader(files[0].open()))
    assert {"depth", "configuration", "theta", "U", "F_z", "F_x", "M", "f_near_lip",
            "jamming_margin"} <= set(rows[0])
    # no negative zeros (a zero force in the mirrored frame): "-0.0" reads as a sign error
    text = "\n".join(f.read_text() for f in files)
    assert not re.search(r"(^|,)-0\.0(,|$)", text, re.M)
    assert re.search(r"(^|,)0\.0(,|$)", text, re.M)  # the zeros are there, unsigned


@pytest.mark.parametrize("path", PROBLEMS, ids=lambda p: p.stem)
def test_every_problem_spec_evaluates(tmp_path, path):
    p = cli("evaluate", str(path), "--json", "--format", "none", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["cases"]


@pytest.mark.parametrize("edit,key", [
    (('chamfer_angle = "45 deg"', 'chamfer_angle = "95 deg"'), "hole.chamfer_angle"),
    (('diameter = "0.4989 in"', 'diameter = "0.6 in"'), "peg.diameter"),
    (('friction = 0.1', 'friction = -0.1'), "contact.friction"),
    (('lateral_stiffness = "7 N/mm"', 'lateral_stiffness = "7 N"'), "support.lateral_stiffness"),
    (('[machine]', '[machine]\ncolour = "red"'), "machine.colour"),
])
def test_bad_spec_exit_2_with_key_and_nothing_written(tmp_path, edit, key):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "problems" / "whitney1982_lg45.toml").read_text().replace(*edit, 1))
    for cmd in ("evaluate", "design"):
        out = tmp_path / f"out_{cmd}"
        p = cli(cmd, str(bad), "--out", str(out), cwd=tmp_path)
        assert p.returncode == 2, (cmd, p.stdout, p.stderr)
        assert key in p.stderr and "Traceback" not in p.stderr
        assert not out.exists()


def test_missing_spec_file(tmp_path):
    p = cli("evaluate", "nope.toml", cwd=tmp_path)
    assert p.returncode == 2 and "nope.toml" in p.stderr and "Traceback" not in p.stderr


def test_verify_prints_differences(tmp_path):
    p = cli("verify", str(ROOT / "problems" / "whitney1982_lg1.toml"), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)
    assert all(r["same_sequence"] for r in rows)
    assert all(r["peak_Fz_rel"] < 0.05 and r["peak_f_rel"] < 0.05 for r in rows)


def test_format_none_writes_the_json_only(tmp_path):
    """--format none: evaluate and report still write evaluation.json / design.json, no report."""
    lg1 = str(ROOT / "problems" / "whitney1982_lg1.toml")
    p = cli("evaluate", lg1, "--format", "none", "--out", str(tmp_path / "ev"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in (tmp_path / "ev").iterdir()) == ["evaluation.json"]
    p = cli("report", lg1, str(ROOT / "problems" / "design_infeasible.toml"), "--format", "none",
            "--out", str(tmp_path / "rep"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    files = sorted(str(f.relative_to(tmp_path / "rep")) for f in (tmp_path / "rep").rglob("*")
                   if f.is_file())
    assert files == ["design_infeasible/design.json", "whitney1982_lg1/evaluation.json"]


def test_help_of_every_subcommand_and_version(tmp_path):
    for c in ("design", "evaluate", "verify", "report", "trade", "yield"):
        p = cli(c, "--help", cwd=tmp_path)
        assert p.returncode == 0 and "usage:" in p.stdout, c
    p = cli("--version", cwd=tmp_path)
    assert p.returncode == 0 and p.stdout.startswith("rcc_opt ")


def test_infeasible_summary_states_the_reason_once(tmp_path):
    p = cli("design", str(ROOT / "problems" / "design_infeasible.toml"), "--format", "none",
            "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.returncode == 3
    assert p.stdout.count("chamfer width") == 1 and "cannot be met: chamfer_crossed" in p.stdout
    assert "IPOPT" not in p.stdout  # no solver line when no solver ran


@pytest.mark.parametrize("cmd, spec", [("design", "design_paper"), ("evaluate", "whitney1982_lg1"),
                                       ("yield", "yield_paper"), ("trade", "study_pareto")])
def test_unusable_out_is_refused_before_any_work(tmp_path, cmd, spec):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out in (afile, afile / "sub"):
        p = cli(cmd, str(ROOT / "problems" / f"{spec}.toml"), "--out", str(out), cwd=tmp_path)
        assert p.returncode == 2, (cmd, p.stdout, p.stderr)
        # a long path is shortened in the message as every shown value is (format_value)
        assert p.stderr.startswith(f"error: --out = {format_value(str(out))}: cannot be an "
                                   "output folder")
        assert "fix:" in p.stderr and "Traceback" not in p.stderr
    assert sorted(f.name for f in tmp_path.iterdir()) == ["afile"]


def test_unusable_history_folder_writes_nothing(tmp_path):
    (tmp_path / "afile").write_text("x")
    p = cli("evaluate", str(ROOT / "problems" / "whitney1982_lg1.toml"), "--history",
            str(tmp_path / "afile"), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.returncode == 2 and "--history" in p.stderr and not (tmp_path / "o").exists()


def test_evaluate_json_and_verify_say_which_support_a_range_gave(tmp_path):
    spec = str(ROOT / "problems" / "design_paper.toml")  # its support is three ranges
    p = cli("evaluate", spec, "--json", "--format", "none", "--out", str(tmp_path / "e"),
            cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)  # stdout stays one JSON document; the notes also on stderr
    # the three ranges' midpoints, then what the l2' mark of a case past the hole depth means
    assert len(doc["notes"]) == 4 and all("midpoint" in n for n in doc["notes"][:3])
    assert doc["notes"][3].startswith("l2' past depth") and any(
        c["l2p_past_depth"] for c in doc["cases"])
    assert [f"note: {n}" for n in doc["notes"]] == p.stderr.splitlines()
    saved = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    assert saved["notes"] == doc["notes"]
    v = cli("verify", spec, cwd=tmp_path)
    assert v.returncode == 0, v.stderr
    head = v.stdout.splitlines()
    assert head[0].endswith("at K_x = 10 N/mm, K_theta = 70711 N mm/rad, L_g = 50 mm"), head[0]
    assert head[1].startswith("note: support.lateral_stiffness is a range")


def test_evaluate_after_design_in_one_folder_says_the_report_changes(tmp_path):
    spec = str(ROOT / "problems" / "whitney1982_lg45.toml")  # fixed support: a quick design
    first = cli("evaluate", spec, "--out", "o", "--format", "md", cwd=tmp_path)
    assert first.returncode == 0 and "note: o holds" not in first.stderr
    d = cli("design", spec, "--out", "o", "--format", "md", "--quiet", cwd=tmp_path)
    assert d.returncode == 0
    assert "note: o holds evaluation.json from an earlier run" in d.stderr
    e = cli("evaluate", spec, "--out", "o", "--format", "md", cwd=tmp_path)
    assert e.returncode == 0
    assert ("note: o holds design.json from an earlier run; the report there is now this "
            "evaluation's, while design.json and the figures this evaluation does not draw stay "
            "from that run (give each command its own --out to keep the two apart)") in e.stderr


BAND_SPEC = """
name = "band"
[peg]
diameter = {min = "12.60 mm", max = "12.699 mm"}
[hole]
diameter = "12.700 mm"
chamfer_width = "2 mm"
chamfer_angle = "45 deg"
depth = "30 mm"
[contact]
friction = 0.3
[errors]
lateral = "1 mm"
angular = "0.2 deg"
""" + DRAPER_4B_SUPPORT


def _band_specs(tmp_path):
    """The band spec, and the same with the peg fixed at each end of its band."""
    paths = {}
    for name, peg in (("band", None), ("tight", '"12.699 mm"'), ("loose", '"12.60 mm"')):
        text = BAND_SPEC if peg is None else BAND_SPEC.replace(
            'diameter = {min = "12.60 mm", max = "12.699 mm"}', f"diameter = {peg}")
        paths[name] = tmp_path / f"{name}.toml"
        paths[name].write_text(text)
    return paths


def test_evaluate_covers_both_clearance_extremes_of_a_diameter_band(tmp_path):
    """A peg band: every case at the largest peg (smallest clearance) and the smallest peg, as
    design certifies them; it had been evaluated at the mid-band clearance only, where all 9
    cases pass, while the tight end wedges."""
    from rcc_opt.design.problem import build_problem
    from rcc_opt.evaluate import evaluate_spec
    from rcc_opt.spec import load_spec
    from rcc_opt.verify import verify_spec

    paths = _band_specs(tmp_path)
    specs = {k: load_spec(p) for k, p in paths.items()}
    band = evaluate_spec(specs["band"])
    assert build_problem(specs["band"]).radii == specs["band"].clearance_radii
    cases = band.record()["cases"]
    assert len(cases) == 18 and band.notes[0].startswith(
        "the peg diameter is a tolerance band: every case is evaluated at the smallest clearance "
        "(peg 12.699 mm in hole 12.7 mm, c = 7.874e-05) and at the largest (peg 12.6 mm")
    for end, sl in (("tight", slice(0, None, 2)), ("loose", slice(1, None, 2))):
        alone = evaluate_spec(specs[end])
        assert len(alone.cases) == 9 and not any("tolerance band" in n for n in alone.notes)
        assert cases[sl] == alone.record()["cases"]  # case-major, then the clearance extremes
    assert band.summary()["wedging"] == 8  # the tight end wedges; the mid band did not
    rows = verify_spec(specs["band"], band)
    tight = verify_spec(specs["tight"])
    assert rows[0::2] == tight  # the exact solver runs at each case's own clearance
    assert rows[0]["clearance_ratio"] == pytest.approx((12.7 - 12.699) / 12.7)


def test_evaluate_prints_a_verdict_and_check_exits_3_when_a_case_fails(tmp_path):
    paths = _band_specs(tmp_path)
    p = cli("evaluate", str(paths["band"]), "--format", "none", "--out", "o", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "band: 18 cases, 8 failing (8 wedging, 6 jamming); worst peak contact force 1072 N" \
        in p.stdout.splitlines()
    assert re.search(r"^eps0 mm +theta0 deg +mu +c +l2 mm", p.stdout, re.M)  # the c column
    c = cli("evaluate", str(paths["band"]), "--format", "none", "--out", "c", "--check", "--json",
            cwd=tmp_path)
    assert c.returncode == 3, c.stderr
    doc = json.loads(c.stdout)
    assert doc["summary"] == json.loads((tmp_path / "c" / "evaluation.json").read_text())["summary"]
    keys = ("cases", "failing", "chamfer_not_crossed", "wedging", "model_invalid", "jamming")
    assert {k: doc["summary"][k] for k in keys} == {
        "cases": 18, "failing": 8, "chamfer_not_crossed": 0, "wedging": 8, "jamming": 6,
        "model_invalid": 0}
    ok = cli("evaluate", str(paths["loose"]), "--format", "none", "--out", "l", "--check",
             cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert "band: 9 cases, 0 failing; worst peak contact force 11.33 N" in ok.stdout
    assert not re.search(r"^eps0 mm +theta0 deg +mu +c ", ok.stdout, re.M)  # one clearance


def test_report_checks_every_spec_first_and_names_every_bad_file(tmp_path):
    folder = tmp_path / "specs"
    folder.mkdir()
    lg1 = (ROOT / "problems" / "whitney1982_lg1.toml").read_text()
    (folder / "a_good.toml").write_text(lg1)
    (folder / "b_bad.toml").write_text(lg1.replace("chamfer_width", "chamfer_widht"))
    assert 'friction = 0.1' in lg1
    (folder / "c_bad.toml").write_text(lg1.replace("friction = 0.1", "friction = 2.5"))
    sweep = (ROOT / "problems" / "study_sweep.toml").read_text()
    assert 'key = "errors.lateral"' in sweep  # a [study] table is checked first too
    (folder / "d_bad_study.toml").write_text(sweep.replace('key = "errors.lateral"',
                                                           'key = "errors.lateal"'))
    p = cli("report", str(folder), "--out", str(tmp_path / "rep"), "--format", "none", cwd=tmp_path)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 3, p.stderr
    assert lines[0].startswith(f"error: {folder / 'b_bad.toml'}: hole.chamfer_widht")
    assert lines[1].startswith(f"error: {folder / 'c_bad.toml'}: contact.friction = 2.5")
    assert lines[2].startswith(f"error: {folder / 'd_bad_study.toml'}: study.sweep[0].key"), lines[2]
    assert not (tmp_path / "rep").exists()  # the good spec was not run either


def test_report_prints_each_status(tmp_path):
    p = cli("report", str(ROOT / "problems" / "design_infeasible.toml"), "--out",
            str(tmp_path / "rep"), "--format", "none", cwd=tmp_path)
    assert p.returncode == 0 and "design_infeasible: infeasible - lateral error" in p.stderr


def test_closed_stdout_keeps_the_exit_status_and_the_files(tmp_path):
    """`design ... | head -1`: the reader goes away; the design still finishes, writes its JSON
    and exits with its own status (0: optimal), without a traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "rcc_opt", "design", "--format", "none",
                             "--out", str(tmp_path / "o")], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the design prints anything
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=600) == 0, err
    assert "Traceback" not in err and (tmp_path / "o" / "design.json").is_file()
    for args in (["verify", str(ROOT / "problems" / "whitney1982_lg1.toml")],  # a printed table
                 ["evaluate", "--json", "--format", "none", "--out", str(tmp_path / "e")]):
        proc = subprocess.Popen([sys.executable, "-m", "rcc_opt", *args], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        proc.stdout.close()
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=600) == 0 and err == "", (args, err)


def test_fixed_support_design_says_there_is_nothing_to_choose(tmp_path):
    p = cli("design", str(ROOT / "problems" / "whitney1982_lg1.toml"), "--format", "none",
            "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.returncode == 0 and "nothing to choose" in p.stderr and "`evaluate`" in p.stderr


def test_unreachable_scheduler_is_a_clear_error_and_writes_nothing(tmp_path, monkeypatch):
    from rcc_opt.spec import SpecError
    from rcc_opt.study import run as study_run

    monkeypatch.setattr(study_run, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(SpecError) as ei:
        study_run.run_study(ROOT / "problems" / "study_pareto.toml", tmp_path / "o",
                            scheduler="tcp://127.0.0.1:1")
    assert ei.value.key == "--scheduler" and "no Dask scheduler answered" in ei.value.rule
    assert not (tmp_path / "o").exists()


def test_closed_stdout_file_descriptor(tmp_path):
    """`... >&-` (no stdout at all): the job runs, writes its files and exits 0."""
    p = subprocess.run(["bash", "-c", f'"{sys.executable}" -m rcc_opt evaluate --format none '
                        f'--out "{tmp_path / "o"}" >&-'], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert (tmp_path / "o" / "evaluation.json").is_file()


def test_malformed_scheduler_address_is_a_clear_error(tmp_path):
    from rcc_opt.spec import SpecError
    from rcc_opt.study.run import run_study

    with pytest.raises(SpecError) as ei:
        run_study(ROOT / "problems" / "study_pareto.toml", tmp_path / "o", scheduler="nonsense")
    assert ei.value.key == "--scheduler" and not (tmp_path / "o").exists()
    # said as malformed, at once (it read "no Dask scheduler answered within 30s" after 1 s)
    assert "is not a Dask scheduler address" in str(ei.value), str(ei.value)
    assert "answered" not in str(ei.value) and "tcp://127.0.0.1:8786" in str(ei.value)
    with pytest.raises(SpecError, match="port 99999 is not 1 to 65535"):  # waited 30 s
        run_study(ROOT / "problems" / "study_pareto.toml", tmp_path / "o",
                  scheduler="tcp://127.0.0.1:99999")
    assert not (tmp_path / "o").exists()


def test_help_names_the_console_script_and_yield_states_its_sample_limit(tmp_path):
    """`rcc_opt --help` showed "usage: python -m rcc_opt"; yield --help gave no maximum."""
    script = Path(sys.executable).with_name("rcc_opt")
    assert script.exists(), "pip install -e . installs the rcc_opt console script"
    p = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.startswith("usage: rcc_opt "), p.stdout
    p = cli("yield", "--help", cwd=tmp_path)
    assert p.returncode == 0 and p.stdout.startswith("usage: python -m rcc_opt yield"), p.stdout
    assert "at most 2000000" in " ".join(p.stdout.split())


def test_verdict_of_one_case_is_singular():
    from rcc_opt.evaluate import evaluate_spec

    text = (ROOT / "problems" / "whitney1982_lg1.toml").read_text()
    one = text.replace('[[errors.case]]\nlateral = "0.83 mm"\nangular = "0 deg"\n', "")
    assert one != text
    v = evaluate_spec(spec_toml(one)).verdict()
    assert v.startswith("1 case, 0 failing;"), v


def test_report_runs_a_spec_given_twice_once(tmp_path):
    lg1 = str(ROOT / "problems" / "whitney1982_lg1.toml")
    p = cli("report", lg1, lg1, "--format", "none", "--out", str(tmp_path / "rep"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stderr.count("whitney1982_lg1: evaluate") == 1


def test_dangling_symlink_is_not_an_output_folder(tmp_path):
    from rcc_opt.io import check_output_dir
    from rcc_opt.spec import SpecError

    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nowhere" / "d")
    for p in (link, link / "sub"):
        with pytest.raises(SpecError) as ei:
            check_output_dir(p)
        assert "dangling symbolic link" in ei.value.rule


def test_invalid_study_value_names_the_spec_file(tmp_path):
    text = (ROOT / "problems" / "study_sweep.toml").read_text()
    bad = tmp_path / "bad_sweep.toml"
    import re

    bad.write_text(re.sub(r'key = "contact.friction"\s*\nvalues = \[[^\]]*\]',
                          'key = "contact.friction"\nvalues = [0.05, 3.0]', text))
    assert bad.read_text() != text
    p = cli("trade", str(bad), "--format", "none", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.startswith(f"error: {bad}: "), p.stderr


def test_finish_ends_without_teardown_unless_other_threads_run(tmp_path):
    """cli.finish (the end of `python -m rcc_opt`): the streams are flushed and the status
    kept; atexit handlers are skipped, except while another thread runs (a Dask client's)."""
    script = textwrap.dedent("""
        import atexit, sys, threading
        from rcc_opt.cli import finish
        atexit.register(lambda: print("atexit ran"))
        if sys.argv[1] == "thread":  # alive until the process ends (a daemon never joined)
            threading.Thread(target=threading.Event().wait, daemon=True).start()
        print("x" * 100000)  # more than a pipe buffer, still buffered in sys.stdout
        print("to stderr", file=sys.stderr)
        finish(3)
    """)
    for mode, ran in (("alone", False), ("thread", True)):
        p = subprocess.run([sys.executable, "-c", script, mode], capture_output=True, text=True,
                           cwd=tmp_path, timeout=60)
        assert p.returncode == 3 and p.stderr == "to stderr\n", (mode, p.stderr)
        assert p.stdout.startswith("x" * 100000 + "\n")
        assert ("atexit ran" in p.stdout) is ran, mode


def test_design_json_survives_a_failure_while_the_figures_are_built(tmp_path, monkeypatch):
    """The report's figures are built after the design (while the exact check runs in a
    child); an interrupt there still leaves the finished design's design.json."""
    from rcc_opt import cli as cli_mod
    from rcc_opt.report import physics

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(physics, "box_map", interrupted)
    out = tmp_path / "o"
    assert cli_mod.main(["design", "--format", "md", "--out", str(out), "--quiet"]) == 1
    doc = json.loads((out / "design.json").read_text())
    assert doc["status"] == "optimal" and doc["exact_check"] is not None
    assert not (out / "report.md").exists()


def _paper_design(out, *extra):
    from rcc_opt import cli as cli_mod

    return cli_mod.main(["design", str(ROOT / "problems" / "design_paper.toml"), "--out",
                         str(out), "--quiet", *extra])


def test_an_interrupted_report_leaves_no_earlier_report_beside_the_new_design_json(
        tmp_path, monkeypatch, capsys):
    """A second design into a folder, interrupted after design.json: the first run's report
    files (report.md, report.pdf, fig_*.png) would describe another design, so they are
    removed and the folder holds the new design.json alone; the user's files stay (one named
    as a figure too)."""
    import os

    import rcc_opt.report

    out = tmp_path / "o"
    assert _paper_design(out, "--format", "md") == 0
    old = sorted(p.name for p in out.iterdir())
    assert "report.md" in old and any(n.startswith("fig_") for n in old), old
    for p in out.iterdir():  # an hour older, as an earlier run's files are
        os.utime(p, (p.stat().st_atime - 3600, p.stat().st_mtime - 3600))
    (out / "notes.txt").write_text("mine")
    (out / "fig_my_sketch.png").write_bytes(b"mine")  # not a design report's figure
    os.utime(out / "fig_my_sketch.png", (1, 1))

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(rcc_opt.report, "write_design_report", interrupted)
    capsys.readouterr()
    assert _paper_design(out, "--format", "md", "--grid", "43") == 1
    assert sorted(p.name for p in out.iterdir()) == ["design.json", "fig_my_sketch.png",
                                                     "notes.txt"]
    assert json.loads((out / "design.json").read_text())["certification"]["grid"].startswith(
        "43x43")
    err = capsys.readouterr().err
    assert "the report files of an earlier run beside it were removed (" in err, err


def test_a_sigterm_while_the_report_is_written_exits_143_and_leaves_no_temporary_folder(
        tmp_path, monkeypatch, capsys):
    """SIGTERM unwinds like a Ctrl-C: the report's temporary folder is removed, the exit
    status is 143 and the handler is the one before the command afterwards.  The signal is
    stood in for by calling the installed handler where the PDF is compiled."""
    import signal

    from rcc_opt import cli as cli_mod
    from rcc_opt.report import write

    before = signal.getsignal(signal.SIGTERM)
    seen = []

    def terminated(*a, **k):
        handler = signal.getsignal(signal.SIGTERM)
        seen.append(handler)
        handler(signal.SIGTERM, None)  # raises (SIG_DFL is not callable: the test fails)

    monkeypatch.setattr(write, "compile_typst", terminated)
    out = tmp_path / "o"
    assert _paper_design(out, "--format", "md,pdf") == cli_mod.EXIT_TERMINATED == 143
    assert seen and seen[0] is not before
    assert [p.name for p in out.iterdir()] == ["design.json"]  # no .report-*/ left
    assert signal.getsignal(signal.SIGTERM) is before
    assert "terminated" in capsys.readouterr().err


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux's /proc")
def test_out_where_no_file_can_be_created_names_the_folder_tried(tmp_path):
    """/proc exists but takes no files (even for root, where chmod would not stop a write)."""
    p = cli("design", "--out", "/proc/forbidden", "--format", "none", cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.startswith('error: --out = "/proc/forbidden": no file can be created in its '
                               'nearest existing folder /proc (the system says: '), p.stderr
    assert "fix: give a folder you can write to" in p.stderr


@pytest.mark.parametrize("cmd", ["design", "trade"])
def test_a_huge_grid_is_refused_before_any_work(cmd, tmp_path):
    """--grid 10000000 ran out of memory with a numpy traceback (exit 1)."""
    spec = ROOT / "problems" / ("study_sweep.toml" if cmd == "trade" else "design_paper.toml")
    p = cli(cmd, str(spec), "--grid", "10000000", "--out", "o", cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.startswith("error: --grid = 10000000: the certification grid must be 41 to "
                               "801 per axis"), p.stderr
    assert not (tmp_path / "o").exists()


def test_frictionless_and_contact_free_designs_are_optimal(tmp_path):
    """friction 0 (the documented range is [0, 2)) raised ZeroDivisionError in the precheck and
    put an infinite model-validity row in the NLP; a peg that never touches (worst case 0 N)
    was 'failed' by a relative-only consistency test (IPOPT's value -1e-8)."""
    paper = (ROOT / "problems" / "design_paper.toml").read_text()
    assert "friction = 0.1\n" in paper and 'diameter = "0.4989 in"' in paper
    for name, text in (("mu0", paper.replace("friction = 0.1\n", "friction = 0\n")),
                       ("free", paper.replace('diameter = "0.4989 in"', 'diameter = "12.0 mm"')
                        .replace('lateral = "1.4 mm"', 'lateral = "0.2 mm"'))):
        (tmp_path / f"{name}.toml").write_text(text)
        p = cli("design", f"{name}.toml", "--format", "none", "--out", name, "--quiet",
                cwd=tmp_path)
        assert p.returncode == 0 and "Traceback" not in p.stderr, p.stdout + p.stderr
        doc = json.loads((tmp_path / name / "design.json").read_text())
        assert doc["status"] == "optimal" and doc["solver"]["status"] == "Solve_Succeeded"
        if name == "free":
            assert doc["objective"]["value"] == 0.0


def test_a_case_outside_the_model_fails_the_evaluate_verdict(tmp_path):
    """A support soft in rotation (K_theta = 50 N mm/rad, L_g = 1 mm) tilts the peg by radians
    by the closed forms: the case crosses, does not wedge or jam, and still fails (outside the
    model)."""
    paper = (ROOT / "problems" / "whitney1982_lg45.toml").read_text()
    assert 'angular_stiffness = "53000 N*mm/rad"' in paper
    (tmp_path / "soft.toml").write_text(
        paper.replace('angular_stiffness = "53000 N*mm/rad"', 'angular_stiffness = "50 N*mm/rad"')
        .replace('compliance_center = "45 mm"', 'compliance_center = "1 mm"')
        .replace('max_insertion_force = "100 N"', 'max_insertion_force = "100000 N"'))
    p = cli("evaluate", "soft.toml", "--json", "--format", "none", "--out", "o", "--check",
            cwd=tmp_path)
    assert p.returncode == 3, p.stdout + p.stderr
    doc = json.loads(p.stdout)
    assert doc["summary"]["model_invalid"] >= 1 and doc["summary"]["failing"] >= 1
    c = [c for c in doc["cases"] if not c["model_valid"]][0]
    assert c["chamfer_crossed"] and not c["wedging"] and not c["jamming"]
    assert c["max_tilt_rad"] > 1.0
    t = cli("evaluate", "soft.toml", "--format", "none", "--out", "o", cwd=tmp_path)
    assert "outside the model's validity" in t.stdout
    row = [ln for ln in t.stdout.splitlines() if ln.lstrip().startswith("1.35")][0]
    assert re.search(r"\s(yes|no)\s+chamfer >", row).group(1) == "no"  # the ok column


def test_an_angular_error_beyond_the_wobble_limit_is_infeasible_at_once(tmp_path):
    """Every case starts at the box's largest tilt, so with theta0 >= theta_m no support is
    inside the model; both searches ran (3 s) and the message said 'model_validity by 1 -'."""
    paper = (ROOT / "problems" / "design_paper.toml").read_text()
    assert 'angular = "0.1 deg"' in paper
    (tmp_path / "tilt.toml").write_text(paper.replace('angular = "0.1 deg"', 'angular = "5 deg"'))
    p = cli("design", "tilt.toml", "--format", "none", "--out", "o", "--quiet", cwd=tmp_path)
    assert p.returncode == 3, p.stdout + p.stderr
    assert ("angular error 5 deg is not below the wobble limit theta_m = sqrt(2c) = 4.131 deg "
            "[15]") in p.stdout
    doc = json.loads((tmp_path / "o" / "design.json").read_text())
    assert doc["solver"]["status"] == "not run" and doc["constraints"][0]["name"] == "model_validity"


WHITNEY_EVALUATE = 'name = "w"\n' + WHITNEY_PARTS + """\
[errors]
lateral = "1.35 mm"
angular = "0 deg"
""" + DRAPER_4B_SUPPORT


def test_evaluate_marks_an_l2_prime_past_the_hole_depth(tmp_path):
    """l2' [24] past the hole depth is where the two-point contact would end in a deeper hole:
    the console and the report mark it (a review found 869 mm printed for a 30 mm hole), the
    JSON keeps the closed-form value; the paper's 42 mm hole has no mark."""
    from rcc_opt.evaluate import evaluate_spec
    from rcc_opt.spec import load_spec

    text = WHITNEY_EVALUATE.replace('depth = "42 mm"', 'depth = "10 mm"')
    (tmp_path / "shallow.toml").write_text(text.replace('name = "w"', 'name = "shallow"'))
    (tmp_path / "paper.toml").write_text(WHITNEY_EVALUATE)
    p = cli("evaluate", "shallow.toml", "--format", "md", "--out", "s", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    l2p = [c["l2p_mm"] for c in evaluate_spec(load_spec(tmp_path / "shallow.toml")).record()["cases"]]
    past = [v for v in l2p if v is not None and v > 10]
    assert past and p.stdout.count("(past depth)") == len(past)
    assert "l2' past depth: the two-point contact lasts to the hole depth 10 mm" in p.stdout
    md = next((tmp_path / "s").glob("*.md")).read_text()
    assert md.count("(past depth)") == len(past) and "l2' past depth" in md
    q = cli("evaluate", "paper.toml", "--format", "md", "--out", "p", cwd=tmp_path)
    assert q.returncode == 0 and "past depth" not in q.stdout
    assert "past depth" not in next((tmp_path / "p").glob("*.md")).read_text()


def test_a_run_with_fewer_formats_leaves_no_report_file_of_an_earlier_run(tmp_path):
    """A run into a folder that holds an earlier run's report removes the report files it does
    not write itself (a review found another spec's report.pdf beside a new report.md, and with
    --format none a whole earlier report beside a new design.json), as the folder's manifest
    lists that run's files; other files stay, and so does another command's report."""
    import tomllib

    from rcc_opt.io import REPORT_MANIFEST
    from specs import DESIGN_REPORT_FILES, EVALUATE_REPORT_FILES, YIELD_REPORT_FILES

    spec = ROOT / "problems" / "whitney1982_lg45.toml"  # fixed support: quick runs
    o = tmp_path / "o"

    def earlier(folder, names, json_name, kind):  # an earlier run's JSON, report and manifest
        folder.mkdir(parents=True, exist_ok=True)
        for n in (*names, "mine.txt", json_name):
            (folder / n).write_text("earlier run")
        (folder / REPORT_MANIFEST).write_text(json.dumps({"command": kind, "files": list(names)}))

    # a folder that holds no design.json is no earlier design's: a user's report.md stays
    u = tmp_path / "u"
    u.mkdir()
    (u / "report.md").write_text("my notes")
    d = cli("design", str(spec), "--out", "u", "--format", "none", "--quiet", cwd=tmp_path)
    assert d.returncode == 0 and (u / "report.md").read_text() == "my notes", d.stderr
    e = cli("evaluate", str(spec), "--out", "u", "--format", "none", cwd=tmp_path)
    assert e.returncode == 0 and (u / "report.md").read_text() == "my notes", e.stderr

    earlier(o, DESIGN_REPORT_FILES, "design.json", "design")
    d = cli("design", str(spec), "--out", "o", "--format", "md", "--quiet", cwd=tmp_path)
    assert d.returncode == 0, d.stderr
    assert not (o / "report.pdf").exists()
    assert "beside it were removed (report.pdf)" in d.stderr, d.stderr
    for n in DESIGN_REPORT_FILES[:1] + DESIGN_REPORT_FILES[2:]:  # this run's: md and figures
        assert (o / n).read_bytes() != b"earlier run", n
    d = cli("design", str(spec), "--out", "o", "--format", "none", "--quiet", cwd=tmp_path)
    assert d.returncode == 0, d.stderr
    assert sorted(p.name for p in o.iterdir()) == ["design.json", "mine.txt"]
    assert (o / "mine.txt").read_text() == "earlier run"
    assert "fig_error_box.png" in d.stderr and "report.md)" in d.stderr, d.stderr

    (o / "fig_error_box.png").write_text("a design's")
    earlier(o, EVALUATE_REPORT_FILES, "evaluation.json", "evaluate")
    e = cli("evaluate", str(spec), "--out", "o", "--format", "none", cwd=tmp_path)
    assert e.returncode == 0, e.stderr
    # evaluate draws no error-box figure: that one stays, as its note on a shared folder says
    assert sorted(p.name for p in o.iterdir()) == ["design.json", "evaluation.json",
                                                   "fig_error_box.png", "mine.txt"]
    assert set(EVALUATE_REPORT_FILES) == set(DESIGN_REPORT_FILES) - {"fig_error_box.png"}

    # a folder design and evaluate share (a review): the later evaluate's report is not an
    # earlier design's, so a design with fewer formats leaves it (and the reverse)
    s = tmp_path / "s"
    for cmd, fmt in (("design", "md"), ("evaluate", "md"), ("design", "none")):
        r = cli(cmd, str(spec), "--out", "s", "--format", fmt, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert {"report.md", "fig_history.png", "evaluation.json", "design.json"} <= {
        f.name for f in s.iterdir()}
    assert "# RCC evaluation" in (s / "report.md").read_text().splitlines()[0], (
        (s / "report.md").read_text()[:80])

    y = tmp_path / "y"
    earlier(y, YIELD_REPORT_FILES, "yield.json", "yield")
    p = cli("yield", str(spec), "--samples", "1000", "--out", "y", "--format", "md", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in y.iterdir()) == [REPORT_MANIFEST, "fig_yield_histogram.png",
                                                   "mine.txt", "report.md", "yield.json"]
    assert (y / "report.md").read_text() != "earlier run"

    name = tomllib.loads(spec.read_text())["name"]
    r = tmp_path / "rep" / name
    earlier(r, EVALUATE_REPORT_FILES, "evaluation.json", "evaluate")  # `report` evaluates it
    p = cli("report", str(spec), "--out", "rep", "--format", "none", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in r.iterdir()) == ["evaluation.json", "mine.txt"]
    assert f"{name}: note: removed an earlier run's report.md, report.pdf" in p.stderr, p.stderr
    # a file stem that is no folder name is refused (a review: "...toml" named "..", and the
    # report went to the folder above --out)
    dots = tmp_path / "...toml"
    dots.write_text("\n".join(ln for ln in spec.read_text().splitlines()
                              if not ln.startswith("name = ")))
    p = cli("report", str(dots), "--out", "rep", "--format", "none", cwd=tmp_path)
    assert p.returncode == 2 and 'name = "..": (from the file name)' in p.stderr, p.stderr

    # `report` of a designed spec with a yield: a run with fewer formats removes the design's
    # and the yield's report files of its earlier run
    y = ROOT / "problems" / "yield_paper.toml"
    yname = tomllib.loads(y.read_text())["name"]
    assert cli("report", str(y), "--out", "rep2", "--format", "md", cwd=tmp_path).returncode == 0
    r2 = tmp_path / "rep2" / yname
    assert (r2 / "report.md").is_file() and (r2 / "yield" / "report.md").is_file()
    p = cli("report", str(y), "--out", "rep2", "--format", "none", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in r2.iterdir()) == ["design.json", "yield"]
    assert sorted(f.name for f in (r2 / "yield").iterdir()) == ["yield.json"]
    # the same spec name with its support fixed and no distribution: `report` evaluates it, and
    # the earlier design's design.json, error-box figure and yield go (they are of another spec)
    fixed = tmp_path / "fixed_now.toml"
    text = y.read_text()
    text = re.sub(r"^lateral_stiffness = .*$", 'lateral_stiffness = "1 N/mm"', text, flags=re.M)
    text = re.sub(r"^angular_stiffness = .*$", 'angular_stiffness = "5000 N*mm/rad"', text,
                  flags=re.M)
    text = re.sub(r"^compliance_center = .*$", 'compliance_center = "20 mm"', text, flags=re.M)
    text = re.sub(r"\[errors\.distribution\][^\[]*", "", text)
    fixed.write_text(text)
    assert "[errors.distribution]" not in text and 'compliance_center = "20 mm"' in text
    assert cli("report", str(fixed), "--out", "rep2", "--format", "md", cwd=tmp_path).returncode == 0
    names = sorted(f.name for f in r2.iterdir())
    assert "design.json" not in names and "fig_error_box.png" not in names, names
    assert "evaluation.json" in names and "yield" not in names or not any(
        (r2 / "yield").iterdir()), names


def test_an_unknown_option_gets_the_subcommands_usage_and_the_nearest_option(tmp_path, capsys):
    from rcc_opt.cli import main

    with pytest.raises(SystemExit) as ei:
        main(["design", str(ROOT / "problems" / "design_paper.toml"), "--ouput", "x"])
    assert ei.value.code == 2
    err = capsys.readouterr().err
    assert "usage: " in err and " design [-h] [--out DIR]" in err, err
    assert "design: error: unrecognized arguments: --ouput x (--ouput: did you mean --out?)" in err
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit):
        main(["evaluate", "--jsno"])
    assert "(--jsno: did you mean --json?)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["yield", "--sampels=10"])  # --opt=value: the option's name is matched
    assert "(--sampels=10: did you mean --samples?)" in capsys.readouterr().err


def test_evaluate_and_yield_take_the_support_of_a_design_json(tmp_path, capsys):
    """--support DESIGN_JSON (a review: evaluating or rating the designed support meant copying
    K_x, K_theta and L_g into a spec by hand): the support is the file's; evaluated on its own
    spec's cases, no case exceeds the certified worst case; a file of another spec says so; a
    file without a support, or not JSON, is a clear error with nothing written."""
    from rcc_opt.cli import main

    spec = str(ROOT / "problems" / "design_paper.toml")
    d = tmp_path / "d"
    assert main(["design", spec, "--out", str(d), "--format", "none", "--quiet"]) == 0
    design = json.loads((d / "design.json").read_text())
    capsys.readouterr()
    assert main(["evaluate", spec, "--support", str(d / "design.json"), "--out",
                 str(tmp_path / "e"), "--format", "none"]) == 0
    ev = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    assert ev["support"] == design["support"]
    assert any(n.startswith(f"the support is that of {d / 'design.json'} (status 'optimal')")
               for n in ev["notes"]), ev["notes"]
    worst = max(c["peak_contact_force_N"] for c in ev["cases"] if c["chamfer_crossed"])
    assert worst <= design["objective"]["value"] * (1 + 1e-9)
    assert not any("written for another spec" in n for n in ev["notes"])
    capsys.readouterr()
    assert main(["verify", spec, "--support", str(d / "design.json"), "--json"]) == 0
    cap = capsys.readouterr()
    rows = json.loads(cap.out)
    assert len(rows) == len(ev["cases"]) and f"note: the support is that of {d / 'design.json'}" \
        in cap.err
    assert main(["yield", spec, "--support", str(d / "design.json"), "--samples", "2000",
                 "--out", str(tmp_path / "y"), "--format", "none"]) == 0
    y = json.loads((tmp_path / "y" / "yield.json").read_text())
    assert y["support"] == design["support"] and y["support_source"] == f"of {d / 'design.json'}"
    assert y["design"]["objective"] == design["objective"]["value"]  # this spec's, certified
    other = str(ROOT / "problems" / "design_tight_fit.toml")
    assert main(["evaluate", other, "--support", str(d / "design.json"), "--json",
                 "--format", "none", "--out", str(tmp_path / "o")]) == 0
    cap = capsys.readouterr()
    assert f"note: {d / 'design.json'} was written for another spec" in cap.err
    assert main(["yield", other, "--support", str(d / "design.json"), "--samples", "500",
                 "--out", str(tmp_path / "oy"), "--format", "none"]) == 0
    assert json.loads((tmp_path / "oy" / "yield.json").read_text())["design"] is None
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    for text, rule in (('{"status": "infeasible", "support": null}', "holds no support"),
                       ("not json", "is not JSON"),
                       ('{"support": {"Kx_N_per_mm": -1, "Ktheta_Nmm_per_rad": 5000, '
                        '"Lg_mm": 1}}', "support.Kx_N_per_mm = -1 must be a finite number (> 0)"),
                       ('{"support": {"Kx_N_per_mm": 1' + "0" * 400 + ', "Ktheta_Nmm_per_rad": '
                        '5000, "Lg_mm": 1}}', "support.Kx_N_per_mm = 1000000000"),
                       ('{"support": {"Kx": 1, "Kt": 5000, "Lg": 1}}',
                        "support.Kx_N_per_mm is missing")):
        bad.write_text(text)
        for cmd in ("evaluate", "yield"):
            out = tmp_path / f"x_{cmd}"
            assert main([cmd, spec, "--support", str(bad), "--out", str(out),
                         "--format", "none"]) == 2
            err = capsys.readouterr().err
            # (a long path is shortened as every shown value is: format_value)
            assert f"error: --support = {format_value(str(bad))}: {rule}" in err, err
            assert "fix: give the design.json" in err
            assert not out.exists() or not any(out.iterdir())
    assert main(["evaluate", spec, "--support", str(tmp_path / "none.json"), "--format", "none",
                 "--out", str(tmp_path / "n")]) == 2
    assert "cannot be read" in capsys.readouterr().err
