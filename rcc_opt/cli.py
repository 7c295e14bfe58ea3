"""Command line: a table of subcommands, each a parser set-up plus a thin executor.

Exit status: 0 success, 2 bad spec or usage, 3 infeasible, 4 solver failure, 1 other error
(an interrupt too), 143 terminated (SIGTERM).
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import signal
import sys
import threading
from pathlib import Path

EXIT_OK, EXIT_ERROR, EXIT_SPEC, EXIT_INFEASIBLE, EXIT_FAILED = 0, 1, 2, 3, 4
EXIT_TERMINATED = 128 + 15  # SIGTERM, as a shell reports a process it ended


def _arg_error(option: str, value, rule: str, fix: str) -> int:
    """Print ``error: --option = value: rule; fix: fix`` on stderr; the exit status of bad input."""
    print(f"error: {option} = {value}: {rule}; fix: {fix}", file=sys.stderr)
    return EXIT_SPEC


def _load(path, which):
    """The spec of a command (its file, or the built-in problem); what parsing assumed (an
    angle without a unit) is printed as a note on stderr."""
    from .spec import builtin_spec, load_spec

    spec = builtin_spec(which) if path is None else load_spec(path)
    for n in spec.notes:
        print(f"note: {n}", file=sys.stderr)
    return spec


def _out_dir(args, spec, *sub: str) -> Path:
    """--out, or reports/<spec name>/<sub>; checked writable before any work is done."""
    from .io import check_output_dir

    return check_output_dir(Path(args.out) if args.out else Path("reports", spec.name, *sub))


def _fmt(x, nd=4):
    """A table cell: numbers as the reports print them (numfmt.num), so that the console,
    the markdown and the PDF show the same digits."""
    from .numfmt import num

    if x is None:
        return "-"
    if isinstance(x, (bool, float)):
        return num(x, nd)
    return str(x)


def _support_text(s: dict) -> str:
    """K_x, K_theta, L_g of a JSON support record, with units."""
    return (f"K_x = {_fmt(s['Kx_N_per_mm'])} N/mm, K_theta = {_fmt(s['Ktheta_Nmm_per_rad'])} "
            f"N mm/rad, L_g = {_fmt(s['Lg_mm'])} mm")


def _support_file(path: str, spec) -> tuple[dict, dict, list[str]]:
    """The support of a design.json given with --support (a review: evaluating or rating a
    designed support meant copying K_x, K_theta and L_g into a spec by hand): (support
    {Kx, Kt, Lg} in N/mm, N mm/rad, mm; the design.json document; notes on what it is)."""
    from .evaluate import RECORD_KEYS
    from .spec import SpecError

    fix = "give the design.json that `design` wrote, e.g. --support reports/<spec name>/design.json"
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise SpecError("--support", path, f"cannot be read ({exc.strerror or exc})", fix,
                        show_value=True) from None
    except ValueError as exc:
        raise SpecError("--support", path, f"is not JSON ({exc})", fix, show_value=True) from None
    rec = doc.get("support") if isinstance(doc, dict) else None
    if not isinstance(rec, dict):
        status = doc.get("status") if isinstance(doc, dict) else None
        raise SpecError("--support", path, "holds no support (a design.json's \"support\" is "
                        f"null when no design was found; status {status!r})", fix, show_value=True)
    x = {}
    for k, name in RECORD_KEYS.items():
        if name not in rec:
            raise SpecError("--support", path, f"support.{name} is missing (a design.json's "
                            f"support has {', '.join(RECORD_KEYS.values())})", fix,
                            show_value=True)
        v = rec[name]
        try:  # (a 400-digit integer overflows float: not finite, not a traceback)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(
                float(v))
        except OverflowError:
            ok = False
        if not ok or v < 0 or (k != "Lg" and v == 0):
            raise SpecError("--support", path, f"support.{name} = {str(v)[:40]} must be a finite "
                            f"number ({'>= 0' if k == 'Lg' else '> 0'})", fix, show_value=True)
        x[k] = float(v)
    notes = [f"the support is that of {path} (status {doc.get('status')!r}), not the spec's"]
    if doc.get("spec_sha256") != spec.sha256:
        notes.append(f"{path} was written for another spec (sha256 "
                     f"{str(doc.get('spec_sha256'))[:12]}..., this one's {spec.sha256[:12]}...): "
                     f"its support is taken on this spec's box, where it was not designed or "
                     f"certified")
    return x, doc, notes


def print_table(rows: list[dict], columns: list[tuple[str, str]], out=None):
    """Fixed-width table of ``rows``; ``columns`` are (key, heading) pairs (to stdout unless
    ``out``: looked up at call time, so that main's broken-pipe guard applies)."""
    out = sys.stdout if out is None else out
    cells = [[_fmt(r.get(k)) for k, _ in columns] for r in rows]
    widths = [max(len(h), *(len(c[j]) for c in cells)) if cells else len(h)
              for j, (_, h) in enumerate(columns)]
    print("  ".join(h.rjust(w) for (_, h), w in zip(columns, widths)), file=out)
    for c in cells:
        print("  ".join(v.rjust(w) for v, w in zip(c, widths)), file=out)


# ---------------------------------------------------------------- evaluate

def _formats(text: str):
    """--format md|pdf|md,pdf (or none): the report files to write."""
    if text == "none":
        return ()
    parts = tuple(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))
    bad = [x for x in parts if x not in ("md", "pdf")]
    if bad or not parts:
        raise argparse.ArgumentTypeError(
            f"--format = {text!r}: must be md, pdf, md,pdf or none; fix: e.g. --format md")
    return parts


def _add_report_options(p, what):
    p.add_argument("--out", metavar="DIR", help=f"output folder (default reports/<spec name>/) for "
                                                f"{what} and the report")
    p.add_argument("--format", type=_formats, default=("md", "pdf"), metavar="md|pdf|md,pdf|none",
                   help="report files to write (default md,pdf; 'none' for no report)")


def _setup_evaluate(p):
    p.add_argument("spec", nargs="?", help="TOML spec (default: the built-in Whitney 1982 problem)")
    p.add_argument("--json", action="store_true", help="print one JSON document to stdout")
    p.add_argument("--history", metavar="DIR", help="write each case's depth history as CSV")
    p.add_argument("--check", action="store_true",
                   help="exit 3 when any case fails (chamfer not crossed, wedging, jamming or "
                        "outside the model's validity); the files are written all the same")
    _add_support_option(p)
    _add_report_options(p, "evaluation.json")


def _add_support_option(p):
    p.add_argument("--support", metavar="DESIGN_JSON",
                   help="take the support of this design.json (as `design` wrote it) instead of "
                        "the spec's")


def _note_other_run(out: Path, other: str, what: str) -> None:
    """`design` and `evaluate` share the default folder reports/<spec name>/: say so when this
    run's report replaces the other command's in a folder that keeps the other's JSON."""
    if (out / other).exists():
        print(f"note: {out} holds {other} from an earlier run; the report there is now this "
              f"{what}'s, while {other} and the figures this {what} does not draw stay from "
              f"that run (give each command its own --out to keep the two apart)", file=sys.stderr)


def _run_evaluate(args):
    from .evaluate import l2p_text, past_depth_notes
    from .io import check_output_dir, replace_report, write_json_atomic, write_text_atomic
    from .model.cases import history

    spec = _load(args.spec, "evaluate")
    out = _out_dir(args, spec)
    if args.format:
        _note_other_run(out, "design.json", "evaluation")
    if args.history:
        check_output_dir(args.history, "--history")
    ev = _evaluated(args, spec)
    doc = ev.record()

    mine = []
    if args.format:
        from .report import write_evaluate_report

        mine = write_evaluate_report(ev, out, formats=args.format)
    # as design: the JSON even with --format none, and no report file of an earlier evaluate
    # that this one did not rewrite (rcc_opt/io.py replace_report)
    written = write_json_atomic(out / "evaluation.json", doc)
    _note_dropped(written, replace_report(out, "evaluate", mine))
    if args.history:
        hist = Path(args.history)
        for i in range(len(ev.cases)):
            write_text_atomic(hist / f"case_{i:02d}.csv", history(ev.cases, i).to_csv(index=False))
    status = EXIT_INFEASIBLE if args.check and doc["summary"]["failing"] else EXIT_OK
    past = past_depth_notes(doc["cases"], spec.depth)  # the spec's notes _load printed
    if args.json:
        for n in [*ev.notes, *past]:  # on stderr: stdout stays one JSON document ("notes")
            print("note:", n, file=sys.stderr)
        json.dump(doc, sys.stdout, indent=2)
        print()
        return status
    s = doc["support"]
    print(f"{spec.name}: {_support_text(s)}; machine force {_fmt(spec.max_insertion_force)} N")
    for n in ev.notes:
        print("note:", n)
    rows = []
    for c in doc["cases"]:
        rows.append({**c, "theta0_deg": None if c["theta0_rad"] is None else math.degrees(c["theta0_rad"]),
                     "configurations": " > ".join(c["configurations"]),
                     "l2p_text": l2p_text(c, spec.depth, _fmt(c["l2p_mm"])),
                     "ok": (c["chamfer_crossed"] and not c["wedging"] and not c["jamming"]
                            and c["model_valid"])})
    print_table(rows, [("eps0_mm", "eps0 mm"), ("theta0_deg", "theta0 deg"), ("mu", "mu"),
                       *_clearance_column(rows), ("l2_mm", "l2 mm"), ("l2p_text", "l2' mm"),
                       ("lstar_mm", "l* mm"),
                       ("peak_insertion_force_N", "Fz peak N"), ("peak_insertion_depth_mm", "at mm"),
                       ("peak_contact_force_N", "f peak N"), ("peak_contact_depth_mm", "at mm"),
                       ("chamfer_crossed", "chamfer"), ("wedging", "wedge"), ("jamming", "jam"),
                       ("ok", "ok"), ("configurations", "configurations")])
    for n in past:
        print(n)
    print(f"{spec.name}: {ev.verdict()}")
    if args.history:
        print(f"histories written to {args.history}/case_NN.csv")
    print(f"wrote {out / 'evaluation.json'}"
          + (f" and the report ({', '.join(args.format)}) in {out}" if args.format else ""))
    return status


def _clearance_column(rows) -> list:
    """The clearance-ratio column of a case table, when the cases have more than one (peg or
    hole diameter bands)."""
    from .evaluate import clearance_varies

    return [("clearance_ratio", "c")] if clearance_varies(rows) else []


# ---------------------------------------------------------------- verify

def _setup_verify(p):
    p.add_argument("spec", nargs="?", help="TOML spec (default: the built-in Whitney 1982 problem)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    _add_support_option(p)


def _evaluated(args, spec):
    """The spec's evaluation at its own support, or at that of --support's design.json (with
    the notes that say so first)."""
    import dataclasses

    from .evaluate import Support, evaluate_spec

    if not getattr(args, "support", None):
        return evaluate_spec(spec)
    x, _, notes = _support_file(args.support, spec)
    ev = evaluate_spec(spec, Support(**x))
    return dataclasses.replace(ev, notes=(*notes, *ev.notes))


def _run_verify(args):
    from .verify import verify_spec

    spec = _load(args.spec, "evaluate")
    ev = _evaluated(args, spec)
    rows = verify_spec(spec, ev)
    if args.json:
        for n in ev.notes:
            print("note:", n, file=sys.stderr)
        json.dump(rows, sys.stdout, indent=2)
        print()
        return EXIT_OK
    print(f"{spec.name}: closed forms (Whitney 1982) against the exact-geometry solver, at "
          f"{_support_text(ev.support.record())}")
    for n in ev.notes:
        print("note:", n)
    rows = [{**r, "theta0_deg": math.degrees(r["theta0_rad"])} for r in rows]
    print_table(rows, [("eps0_mm", "eps0 mm"), ("theta0_deg", "theta0 deg"), ("mu", "mu"),
                       *_clearance_column(rows), ("same_sequence", "same seq"),
                       ("l2_rel", "l2 rel"), ("l2p_rel", "l2' rel"),
                       ("peak_Fz_closed_N", "Fz closed"), ("peak_Fz_exact_N", "Fz exact"),
                       ("peak_Fz_rel", "Fz rel"), ("peak_f_closed_N", "f closed"),
                       ("peak_f_exact_N", "f exact"), ("peak_f_rel", "f rel"),
                       ("sequence", "sequence (closed | exact)")])
    for r in rows:
        if r.get("exact_note"):
            print(f"note: eps0 = {r['eps0_mm']:.4g} mm, theta0 = {r['theta0_deg']:.4g} deg: "
                  f"{r['exact_note']}")
    return EXIT_OK


# ---------------------------------------------------------------- design

def _setup_design(p):
    p.add_argument("spec", nargs="?", help="TOML spec (default: the built-in design problem)")
    _add_report_options(p, "design.json")
    p.add_argument("--grid", type=int, default=41,
                   help=f"certification grid per axis (default and least 41, at most {MAX_GRID})")
    p.add_argument("--quiet", action="store_true", help="print only the summary")


def _run_design(args):
    from .design.record import design_record, exact_check_record
    from .design.solve import design
    from .io import replace_report, write_json_atomic

    spec = _load(args.spec, "design")
    if not 41 <= args.grid <= MAX_GRID:
        return _grid_error(args.grid)
    out = _out_dir(args, spec)
    if args.format:
        _note_other_run(out, "evaluation.json", "design")
    if not spec.design_variables:
        from .design.record import FIXED_SUPPORT_NOTE

        print(f"note: {FIXED_SUPPORT_NOTE}", file=sys.stderr)
    say = (lambda m: None) if args.quiet or not sys.stderr.isatty() else (
        lambda m: print(f"  {m}", file=sys.stderr))
    from .background import Background

    # the design (its GP seed first: most of the seed is importing cvxpy, 0.7 s) in a child
    # process, while this one imports what the exact check and the report need (pandas,
    # matplotlib: 1.2 s); the same design either way (the child's value, pickled without the
    # problem's caches, or computed here where the child cannot).  Until 2026-12-18 only the seed
    # ran in the child, and the design waited for this process's imports (0.2 s longer than the
    # seed) after it
    run = functools.partial(design, n_grid=args.grid, progress=say)
    # no timeout: a design may take minutes (a fine --grid, a restoration), and a child killed
    # for it would be done again here; a Ctrl-C here kills it (leaving the block)
    with Background(run, spec, timeout=None) as job:
        _preload(report=bool(args.format))
        result = job.result()
    # the exact check of the worst case (0.25 s) in a child while this process and another
    # child build and draw the report's figures (1-1.3 s of one core), which need nothing of
    # design.json; same record and bytes either way.  design.json is written even if drawing
    # the figures fails or is interrupted: the design is finished by then (a review found it
    # lost on a Ctrl-C there)
    figures, reported, written, report_paths = None, not args.format, None, []
    try:
        with Background(exact_check_record, result) as exact_job:
            try:
                if args.format:
                    from .report.content import design_figures, figure_drawings
                    from .report.write import render_figures

                    figures = design_figures(result)
                    render_figures(figure_drawings(figures), args.format)
            finally:
                doc = design_record(result, exact=lambda r: exact_job.result())
                written = write_json_atomic(out / "design.json", doc)
        if args.format:
            from .report import write_design_report

            report_paths = write_design_report(result, doc, out, formats=args.format,
                                               figures=figures)
            reported = True
    finally:
        if not reported and written is not None:
            # interrupted after design.json: an earlier design's report files would sit beside
            # it, describing another design (a review's Ctrl-C left a 61-point design.json
            # with a 41-point report); they are removed, so the folder holds this run's
            # design.json alone (another command's report, as the manifest says, stays)
            _note_dropped(written, replace_report(out, "design", []))
    # finished: an earlier design's report files this run did not write (fewer --format)
    _note_dropped(written, replace_report(out, "design", report_paths))
    print_design_summary(doc, spec)
    print(f"wrote {out / 'design.json'}" + (f" and the report ({', '.join(args.format)})"
                                           if args.format else ""))
    return {"optimal": EXIT_OK, "infeasible": EXIT_INFEASIBLE}.get(doc["status"], EXIT_FAILED)


def _note_dropped(newer: Path, old: list) -> None:
    """Say which report files of an earlier run beside ``newer`` (this run's JSON) were removed."""
    if old:
        print(f"note: {newer} is this run's; the report files of an earlier run beside it "
              f"were removed ({', '.join(p.name for p in old)})", file=sys.stderr)


def _preload(report: bool) -> None:
    """Import the modules a design run needs after the design (the exact check's pandas; with a
    report, matplotlib and the report builders), e.g. while the seed is computed elsewhere."""
    from . import exact, verify  # noqa: F401

    if report:
        from .report import content  # noqa: F401
        from .report.figures import _mpl

        _mpl()
        import matplotlib.figure  # noqa: F401


def print_design_summary(doc: dict, spec) -> None:
    from .design.record import status_detail, worst_case_name

    print(f"{spec.name}: {doc['status']} - {status_detail(doc['status'], doc['message'])}")
    cert = doc.get("certification")
    # a failed design that violates the box is the support found, not a certified one
    ok = not (cert and cert["violations"])
    worst = worst_case_name(ok)
    s = doc["support"]
    if s:
        print(f"  support: {_support_text(s)}")
        o = doc["objective"]
        name = o["name"].replace("_", " ")
        what = f"certified worst-case {name}:" if ok else f"{worst} (not certified): {name}"
        print(f"  {what} {_fmt(o['value'])} {o['unit']}")
        w = doc["worst_case"]
        print(f"  worst case: eps0 = {_fmt(w['eps0_mm'])} mm, theta0 = "
              f"{_fmt(math.degrees(w['theta0_rad']))} "
              f"deg, mu = {w['mu']:.3g}, c = {w['clearance_ratio']:.3g}: "
              f"{' > '.join(w['configurations'])}")
    for c in doc["constraints"]:
        if c.get("reason"):  # infeasible: the constraint no support can meet
            if c["reason"] != doc["message"]:
                print(f"  cannot be met: {c['name']} ({c['reason']})")
            else:
                print(f"  cannot be met: {c['name']}")
        elif c.get("active"):
            print(f"  active: {c['name']}")
    for sens in doc.get("sensitivities", []):
        print(f"  sensitivity: {sens['text']}")
    xc = doc.get("exact_check") or {}
    if xc.get("warning"):
        print(f"  warning: at the {worst} {xc['warning']}")
    sv = doc["solver"]
    if sv.get("time_s") is not None and sv.get("status") != "not run":
        print(f"  solver: {sv['status']}, {sv['iterations']} IPOPT iterations, "
              f"{sv['outer_iterations']} outer, {sv['scenarios']} scenarios, {sv['time_s']:.2f} s")


# ---------------------------------------------------------------- report

def _setup_report(p):
    p.add_argument("paths", nargs="+", help="spec files or folders of *.toml specs")
    p.add_argument("--out", metavar="DIR", default="reports", help="output root (default reports/)")
    p.add_argument("--format", type=_formats, default=("md", "pdf"), metavar="md|pdf|md,pdf|none",
                   help="report files to write (default md,pdf; 'none': the JSON and study "
                        "tables only)")


def _run_report(args):
    from .report import report_specs

    say = lambda m: print(m, file=sys.stderr)  # noqa: E731
    written = report_specs(args.paths, Path(args.out), formats=args.format, progress=say)
    print(f"wrote {len(written)} file{'' if len(written) == 1 else 's'} under {args.out}")
    return EXIT_OK


# ---------------------------------------------------------------- trade (parametric study)

def _setup_trade(p):
    p.add_argument("spec", help="TOML spec with a [study] table")
    _add_report_options(p, "study.json, study.csv, study.parquet, points/")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: all cores; 1 = serial)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="keep the finished points of an interrupted study in --out, solve the rest")
    p.add_argument("--grid", type=int, default=41,
                   help=f"certification grid per axis (default and least 41, at most {MAX_GRID})")


MAX_GRID = 801  # certification grid per axis: 801 x 801 took 1 GB and 7 s on design_paper
MAX_SAMPLES = 2_000_000  # yield samples in one run: 10^6 took 1.5 GB and 8.5 s


def _grid_error(grid):
    return _arg_error("--grid", grid, f"the certification grid must be 41 to {MAX_GRID} per axis "
                      f"({MAX_GRID} x {MAX_GRID} takes about 1 GB of memory)",
                      f"omit --grid or give 41 to {MAX_GRID}")


def _run_trade(args):
    from .study import run_study

    if not 41 <= args.grid <= MAX_GRID:
        return _grid_error(args.grid)
    if args.workers is not None and args.workers < 1:
        return _arg_error("--workers", args.workers, "must be at least 1", "e.g. --workers 2")
    spec = _load(args.spec, "design")
    from .study.plan import plan_study

    plan = plan_study(spec, args.grid)
    for n in plan.notes:  # as _load prints the spec's own
        print(f"note: {n}", file=sys.stderr)
    res = run_study(spec, _out_dir(args, spec), workers=args.workers, scheduler=args.scheduler,
                    resume=args.resume, n_grid=args.grid, formats=args.format, plan=plan)
    df = res.table.copy()  # the console shows swept angles in deg; the table keeps rad
    print(f"{spec.name}: {len(df)} points ({res.status_counts}); "
          f"{res.computed} solved in {res.elapsed_s:.1f} s ({res.executor})")
    for a in res.plan.axes:  # swept keys as the report shows them (angles in deg)
        df[a.key] = df[a.key] * a.shown[1]
    cols = [("point", "#"), *[(a.key, f"{a.key} {a.shown[0]}".rstrip()) for a in res.plan.axes],
            ("status", "status"),
            ("Kx", "Kx N/mm"), ("Ktheta", "Ktheta Nmm/rad"), ("Lg", "Lg mm"),
            ("objective", "objective N")]
    if "pareto" in df:
        cols.append(("pareto", "front"))
    cols.append(("active", "active"))
    rows = [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()}
            for r in df.to_dict("records")]
    print_table(rows, cols)
    for r in rows:  # why a point has no design (the table's message column, in full)
        if r["status"] != "optimal":
            print(f"point {r['point']}: {r['status']}: {r['message']}")
    print(f"wrote {res.out / 'study.json'}, study.csv, study.parquet, points/"
          + (f" and the report ({', '.join(args.format)})" if args.format else ""))
    return EXIT_OK


# ---------------------------------------------------------------- yield (Monte Carlo)

def _setup_yield(p):
    p.add_argument("spec", nargs="?", help="TOML spec (default: the built-in design problem)")
    p.add_argument("--samples", type=int, default=100000, metavar="N",
                   help=f"Monte Carlo samples (default 100000, at most {MAX_SAMPLES})")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default reports/<spec name>/yield/) for yield.json and the report")
    p.add_argument("--format", type=_formats, default=("md", "pdf"), metavar="md|pdf|md,pdf|none",
                   help="report files to write (default md,pdf; 'none' for no report)")
    _add_support_option(p)


def _run_yield(args):
    from .io import replace_report, write_json_atomic
    from .study.mc import DesignUnavailable, estimate_yield, yield_line

    if not 1 <= args.samples <= MAX_SAMPLES:
        return _arg_error("--samples", args.samples, f"must be 1 to {MAX_SAMPLES} (10^6 samples "
                          f"take about 1.5 GB of memory)", "e.g. --samples 100000; for more, "
                          "run several --seed values and pool the counts")
    if args.seed < 0:
        return _arg_error("--seed", args.seed, "must be a non-negative integer", "e.g. --seed 0")
    spec = _load(args.spec, "design")
    out = _out_dir(args, spec, "yield")
    given = _support_file(args.support, spec) if args.support else None
    try:
        res = estimate_yield(spec, samples=args.samples, seed=args.seed, figure=bool(args.format),
                             support=given and given[0],
                             support_file=given and (args.support, *given[1:]))
    except DesignUnavailable as exc:
        print(f"{spec.name}: no support to sample: design {exc.status} - {exc.message}")
        # an earlier yield of another support would sit there: removed, as `report` does
        gone = replace_report(out, "yield", [], stale=[out / "yield.json"])
        if gone:
            print(f"note: the yield files of an earlier run in {out} were removed "
                  f"({', '.join(p.name for p in gone)})", file=sys.stderr)
        return EXIT_INFEASIBLE if exc.status == "infeasible" else EXIT_FAILED
    doc = res.doc
    mine = []
    if args.format:
        from .study.report import write_yield_report

        mine = write_yield_report(spec, doc, res.figure, out, formats=args.format)
    written = write_json_atomic(out / "yield.json", doc)
    _note_dropped(written, replace_report(out, "yield", mine))
    y, s, f = doc["yield"], doc["support"], doc["peak_contact_force_N"]
    print(f"{spec.name}: {yield_line(doc)}")
    print(f"  support ({doc['support_source']}): {_support_text(s)}")
    print(f"  distribution: {doc['distribution']['kind']}; failures (count, fraction; a sample "
          f"that crosses the chamfer can count in several): " + ", ".join(
        f"{k.replace('_', ' ')} {round(v * doc['samples'])} ({_fmt(v)})"
        for k, v in doc["failures"].items()))
    if f["n"]:
        print(f"  peak contact force (N), {f['n']} insertions crossing the chamfer: p50 "
              f"{_fmt(f['p50'])}, p95 {_fmt(f['p95'])}, p99 {_fmt(f['p99'])}, max {_fmt(f['max'])}")
    box = doc["inside_box"]
    chk = box.get("clearance_check")
    # with clearance_sigma around a fixed hole, inside means at least the nominal clearance
    where = ("the spec's box and ranges" if chk is None else
             f"the spec's box and ranges, clearance at least the nominal "
             f"{_fmt(chk['nominal_clearance_mm'])} mm (see the note)")
    if box["peak_contact_force_max_N"] is not None:
        print(f"  inside {where}: {_fmt(100 * box['fraction'])} % of the samples, peak "
              f"contact force max {_fmt(box['peak_contact_force_max_N'])} N"
              + (f" (certified worst case {_fmt(doc['design']['objective'])} N)"
                 if doc.get("design") and spec.objective == "peak_contact_force" else "")
              + (f"; {chk['n_raised']} of them above their peak at the nominal clearance"
                 if chk is not None and chk["n_raised"] else ""))
    elif chk is not None and box["fraction"] > 0:
        print(f"  inside {where}: {_fmt(100 * box['fraction'])} % of the samples, none crossing "
              f"the chamfer")
    for n in doc["notes"]:
        if n not in spec.notes:  # those _load printed
            print("note:", n)
    print(f"wrote {out / 'yield.json'}" + (f" and the report ({', '.join(args.format)})"
                                          if args.format else ""))
    return EXIT_OK


COMMANDS = {
    "design": ("choose K_x, K_theta, L_g for the whole error box (robust NLP)", _setup_design, _run_design),
    "evaluate": ("evaluate a given support over the spec's error box", _setup_evaluate, _run_evaluate),
    "verify": ("compare the closed forms with the exact-geometry solver", _setup_verify, _run_verify),
    "report": ("run every spec given (design, evaluate, trade study, yield) and write its report", _setup_report, _run_report),
    "trade": ("parametric trade study: a robust design per point of the spec's [study]", _setup_trade, _run_trade),
    "yield": ("Monte Carlo insertion yield of a support under the spec's error distribution", _setup_yield, _run_yield),
}


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        # as it was run: the console script (pyproject's rcc_opt) or the module
        prog="rcc_opt" if Path(sys.argv[0]).stem == "rcc_opt" else "python -m rcc_opt",
        description="Robust design of Remote Center Compliance supports (Whitney 1982 model).")
    parser.add_argument("--version", action="version", version=f"rcc_opt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_, setup, run) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_, description=help_)
        setup(sp)
        sp.set_defaults(run=run)
    return parser


class _QuietPipe:
    """stdout that survives its reader going away (`... | head -1`): the rest of the output is
    dropped, the job finishes (its files are written) and its own exit status stands.  A closed
    stdout (``>&-``: sys.stdout is None) drops everything from the start."""

    def __init__(self, stream):
        self._stream = stream
        self.broken = stream is None

    def _drop(self):
        import os

        self.broken = True
        try:  # point fd 1 at devnull so that the interpreter's final flush does not raise
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        except (OSError, ValueError):
            pass

    def write(self, text):
        if self.broken:
            return len(text)
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._drop()
            return len(text)

    def flush(self):
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def isatty(self):
        return not self.broken and self._stream.isatty()

    def __getattr__(self, name):
        if self._stream is None:
            raise AttributeError(name)
        return getattr(self._stream, name)


class Terminated(BaseException):
    """Raised by the SIGTERM handler of :func:`main` (a BaseException, as KeyboardInterrupt:
    no ``except Exception`` on the way catches it)."""


def _terminated(signum, frame):
    raise Terminated


def _on_sigterm():
    """Install the SIGTERM handler (main thread only); returns a function that puts back the
    handler it replaced (SIG_DFL where that was not a Python one), or None where none was
    installed."""
    if threading.current_thread() is not threading.main_thread():
        return None
    before = signal.signal(signal.SIGTERM, _terminated)
    return lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL if before is None else before)


def _parse(parser: argparse.ArgumentParser, argv):
    """parse_args, with a subcommand's own usage and the nearest option for an unknown one (a
    review's `design X --ouput d` got the top-level usage and no hint)."""
    args, extra = parser.parse_known_args(argv)
    if not extra:
        return args
    import difflib

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    sp = sub.choices.get(getattr(args, "command", None) or "", parser)
    known = [o for a in sp._actions for o in a.option_strings]
    hints = []
    for e in extra:
        near = difflib.get_close_matches(e.split("=")[0], known, n=1, cutoff=0.6)
        if e.startswith("-") and near:
            hints.append(f"{e}: did you mean {near[0]}?")
    sp.error(f"unrecognized arguments: {' '.join(extra)}"
             + (f" ({'; '.join(hints)})" if hints else ""))


def main(argv=None) -> int:
    parser = build_parser()
    args = _parse(parser, argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return EXIT_SPEC
    from .spec import SpecError

    stdout, sys.stdout = sys.stdout, _QuietPipe(sys.stdout)
    # a SIGTERM (`kill`, a scheduler's timeout) unwinds like a Ctrl-C, so the temporary report
    # folder is removed and no stale report is left beside a new design.json (a review found
    # `.report-*/` with 12 files left by a `kill` during the report); restored afterwards
    term = _on_sigterm()
    try:
        return args.run(args)
    except Terminated:
        print("terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except SpecError as exc:
        for e in (exc, *getattr(exc, "others", ())):
            print(f"error: {e.located()}", file=sys.stderr)
        return EXIT_SPEC
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_ERROR
    except RuntimeError as exc:  # a study's points that could not be solved: no traceback
        study = sys.modules.get("rcc_opt.study.run")  # imported if a study ran
        if study is None or not isinstance(exc, study.StudyError):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # a pipe other than stdout (which _QuietPipe guards) went away
        return EXIT_ERROR
    except OSError as exc:  # e.g. the disk filled up while writing: no traceback, exit 1
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(f"error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        if term is not None:
            term()
        sys.stdout.flush()
        sys.stdout = stdout


def run(argv=None) -> None:
    """The ``python -m rcc_opt`` and ``rcc_opt`` entry point: :func:`main`, then :func:`finish`."""
    finish(main(argv))


def finish(code: int) -> None:
    """End the process with exit status ``code``, skipping the interpreter's teardown.

    Freeing every module and cached CasADi/IPOPT object at exit took 0.3 s of a 4 s `design`
    on a 2.0 GHz core.  By now every file is written and closed and every child process reaped,
    so the standard streams are flushed and the process ends (os._exit).  Where another thread
    still runs (a Dask client's, say) its library may rely on atexit handlers: the interpreter
    then exits normally."""
    import os
    import threading

    if threading.active_count() > 1:
        raise SystemExit(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):  # a reader that went away: its output is dropped
            pass
    os._exit(code)
