"""The README's JSON schemas (design.json, evaluate --json, yield.json, verify --json) against
the documents the commands write: every key the README lists is there, and every key there is
in the README (a newcomer's review found design.json's solver without start and nlp_objective
on an infeasible verdict, and notes printed on stderr but kept in no JSON)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from rcc_opt.design.record import FIXED_SUPPORT_NOTE, design_record
from rcc_opt.design.solve import design
from rcc_opt.evaluate import evaluate_spec, past_depth_note
from rcc_opt.numfmt import num
from rcc_opt.spec import load_spec
from specs import NO_SUPPORT_SPEC, readme_schema, schema_problems, spec_toml

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
# keys the README documents in its prose, present only where they apply
DESIGN_EXTRA = {"solver": {"relaxed", "tilt_rows"}}


def _paper(**values):
    spec = load_spec(PROBLEMS / "design_paper.toml")
    for k, v in values.items():
        spec = spec.with_value(k, v)
    return spec


@pytest.mark.parametrize("case", ["optimal", "infeasible, precheck", "infeasible, search",
                                  "infeasible, force limit"])
def test_design_json_has_the_readme_keys_for_every_verdict(case):
    spec = {"optimal": lambda: _paper(),
            "infeasible, precheck": lambda: load_spec(PROBLEMS / "design_infeasible.toml"),
            "infeasible, search": lambda: spec_toml(NO_SUPPORT_SPEC),
            "infeasible, force limit": lambda: _paper(**{"limits.max_contact_force": "1 N"}),
            }[case]()
    r = design(spec)
    assert r.status == case.split(",")[0], r.message
    doc = json.loads(json.dumps(design_record(r)))  # as written (tuples become lists)
    assert schema_problems(doc, readme_schema("design.json"), extra=DESIGN_EXTRA) == []
    assert ("relaxed" in doc["solver"]) == (case == "infeasible, force limit")
    assert doc["notes"] == []
    if case != "optimal":
        assert doc["solver"]["start"] is None and doc["solver"]["nlp_objective"] is None


def test_design_json_keeps_the_notes_printed_on_stderr(tmp_path):
    """An angle without a unit and a fixed support: both notes were printed only."""
    text = (PROBLEMS / "whitney1982_lg1.toml").read_text()
    assert '[errors]\nlateral = "1.35 mm"\nangular = "0 deg"' in text
    spec = tmp_path / "bare.toml"
    spec.write_text(text.replace('angular = "0 deg"', 'angular = "0.001"', 1))  # [errors]'s
    p = subprocess.run([sys.executable, "-m", "rcc_opt", "design", str(spec), "--format", "md",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "o" / "design.json").read_text())
    assert len(doc["notes"]) == 2 and doc["notes"][1] == FIXED_SUPPORT_NOTE, doc["notes"]
    assert doc["notes"][0].startswith("errors.angular") and "rad" in doc["notes"][0]
    for n in doc["notes"]:
        assert p.stderr.count(n) == 1, (n, p.stderr)
    md = (tmp_path / "o" / "report.md").read_text()
    assert "\n## Notes\n" in md and "is fixed in the spec: nothing to choose" in md, md[:2000]


def test_evaluate_json_has_the_readme_keys_and_marks_l2p_past_depth(tmp_path):
    """design_uncertain's spec support: an l2' past the 30 mm hole (marked in the console and
    the report only, before)."""
    ev = evaluate_spec(load_spec(PROBLEMS / "design_uncertain.toml"))
    doc = json.loads(json.dumps(ev.record()))
    assert schema_problems(doc, readme_schema("evaluate --json")) == []
    depth = doc["depth_mm"]
    flags = [c["l2p_past_depth"] for c in doc["cases"]]
    assert flags == [c["l2p_mm"] is not None and c["l2p_mm"] > depth for c in doc["cases"]]
    assert any(flags) and not all(flags)
    note = past_depth_note(f"{num(depth)} mm")  # the digits of the console and the report
    assert doc["notes"][-1] == note and doc["notes"][:-1] == list(ev.notes)
    p = subprocess.run([sys.executable, "-m", "rcc_opt", "evaluate",
                        str(PROBLEMS / "design_uncertain.toml"), "--json", "--format", "none",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout) == doc
    for n in doc["notes"]:  # each on stderr once
        assert p.stderr.count(n) == 1, (n, p.stderr)


def test_yield_json_has_the_readme_keys():
    from rcc_opt.study.mc import estimate_yield

    res = estimate_yield(load_spec(PROBLEMS / "yield_paper.toml"), samples=2000, figure=False)
    doc = json.loads(json.dumps(res.doc))
    assert schema_problems(doc, readme_schema("yield.json")) == []


def test_verify_json_has_the_readme_keys():
    from rcc_opt.verify import verify_spec

    rows = verify_spec(load_spec(PROBLEMS / "whitney1982_lg1.toml"))
    assert rows and schema_problems(json.loads(json.dumps(rows)), readme_schema("verify --json")) == []


def _bare_angle(name: str, tmp_path, value: str) -> Path:
    """problems/<name>.toml with its [errors] angular given without a unit (a parse note)."""
    text = (PROBLEMS / f"{name}.toml").read_text()
    i = text.index("[errors]")
    j = text.index("angular = ", i)
    k = text.index("\n", j)
    p = tmp_path / f"{name}.toml"
    p.write_text(text[:j] + f'angular = "{value}"' + text[k:])
    return p


def _run(*args, cwd):
    return subprocess.run([sys.executable, "-m", "rcc_opt", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_evaluate_and_yield_print_each_note_once_and_keep_it(tmp_path):
    """The parse note (printed as the spec is read), the evaluation's notes and the past-depth
    note: each once on the console, each in the JSON (a review's mutants printed one twice
    and dropped the parse note from yield.json unnoticed)."""
    spec = _bare_angle("design_uncertain", tmp_path, "0.0035")
    p = _run("evaluate", str(spec), "--format", "none", "--out", str(tmp_path / "e"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "e" / "evaluation.json").read_text())
    assert doc["notes"][0].startswith("errors.angular") and doc["notes"][-1].startswith("l2'")
    for n in doc["notes"]:
        assert (p.stdout + p.stderr).count(n) == 1, (n, p.stdout, p.stderr)
    spec = _bare_angle("yield_paper", tmp_path, "0.0017")
    p = _run("yield", str(spec), "--samples", "2000", "--format", "none", "--out",
             str(tmp_path / "y"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "y" / "yield.json").read_text())
    assert doc["notes"][0].startswith("errors.angular") and "rad" in doc["notes"][0]
    for n in doc["notes"]:
        assert (p.stdout + p.stderr).count(n) == 1, (n, p.stdout, p.stderr)


def test_the_readme_s_complete_spec_is_problems_design_paper():
    """The README's example spec (under "The spec") is problems/design_paper.toml's TOML, so
    the example a newcomer copies is one that designs."""
    import re
    import tomllib

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("## The spec"):readme.index("## Nomenclature")]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    assert tomllib.loads(block) == tomllib.loads((PROBLEMS / "design_paper.toml").read_text())
