"""Write reports: markdown (PNG figures beside it) and PDF (typst, vector figures).

Everything is built in a temporary folder inside the output folder first (figures, report.md,
report.typ, report.pdf), then moved into place file by file with :func:`os.replace`; if any step
fails the temporary folder is removed and the output folder holds no new report file.
"""
from __future__ import annotations

import io
import os
import shutil
import tempfile
from pathlib import Path

from ..io import (REPORT_MANIFEST, replace_report, report_files, write_bytes_atomic,
                  write_json_atomic, write_text_atomic)
from .doc import Drawing, Figure, render_markdown, render_typst

FORMATS = ("md", "pdf")


def compile_typst(typ_path: Path) -> bytes:
    """Compile a typst file to PDF bytes with the bundled compiler and fonts (nothing fetched)."""
    import typst

    return typst.compile(str(typ_path), root=str(typ_path.parent), ignore_system_fonts=True)


def _figure_bytes(fig, fmt: str) -> bytes:
    buf = io.BytesIO()
    kw = {"dpi": 100} if fmt == "png" else {}
    fig.savefig(buf, format=fmt, **kw)
    return buf.getvalue()


def _render(figs: list, kinds: list) -> list:
    return [[_figure_bytes(f.figure(), k) for k in kinds] for f in figs]


def _drawing(f):
    """The Drawing of a Figure block or a Drawing (None: a block of a built figure)."""
    if isinstance(f, Drawing):
        return f
    return f.fig if isinstance(f.fig, Drawing) else None


def _weight(f) -> float:
    """Estimated drawing time of a Figure block or Drawing (see _render_figures)."""
    d = _drawing(f)
    return d.weight if d is not None else len(f.fig.axes) + 3


def _render_figures(figs: list, kinds: list) -> list:
    """The bytes of every figure (Figure blocks or Drawings) in every kind ("png", "svg"), in
    order.  Building and drawing are most of a report's time (0.55 s to draw the 4 figures of a
    design report), so a forked child builds and draws about half of them (by estimated drawing
    time) while this process does the rest (rcc_opt/background.py: the same bytes where the
    child cannot).  A Drawing whose bytes are known already (:func:`render_figures`) is not
    drawn again."""
    from ..background import Background

    def known(f):
        d = _drawing(f)
        return d is not None and all(k in d.rendered for k in kinds)

    out = {i: [_drawing(f).rendered[k] for k in kinds] for i, f in enumerate(figs) if known(f)}
    todo = [i for i in range(len(figs)) if i not in out]
    if len(todo) < 2:
        out.update(zip(todo, _render([figs[i] for i in todo], kinds)))
        return [out[i] for i in range(len(figs))]
    # drawing cost ~ a fixed part plus a part per axes: on a 2.0 GHz core the design report's
    # figures took 0.16 s (1 axes), 0.20 s (2), 0.33 s (4) and 0.48 s (8), about 3 + n axes
    # units; by axes alone the child got 3 figures (0.69 s) against the parent's 1 (0.48 s)
    weight = {i: _weight(figs[i]) for i in todo}
    order = sorted(todo, key=lambda i: -weight[i])
    mine, theirs, wm, wt = [], [], 0, 0
    for i in order:  # greedy balance: the heavier figure to the lighter side
        if wt < wm:
            theirs.append(i)
            wt += weight[i]
        else:
            mine.append(i)
            wm += weight[i]
    with Background(_render, [figs[i] for i in theirs], kinds) as job:
        out.update(zip(mine, _render([figs[i] for i in mine], kinds)))
        out.update(zip(theirs, job.result()))
    return [out[i] for i in range(len(figs))]


def kinds_of(formats) -> list:
    """The figure files the report formats need: PNG for markdown, SVG for the PDF."""
    return [k for k, f in (("png", "md"), ("svg", "pdf")) if f in formats]


def render_figures(drawings: list, formats=FORMATS) -> None:
    """Build and draw ``drawings`` (Drawings, or Figure blocks of Drawings) now, in two
    processes as :func:`write_blocks` does, and keep their bytes in the Drawings: writing the
    report later does not draw them again.  The command line draws a design report's figures
    while the exact check runs in a child (rcc_opt/cli.py)."""
    lazy = [d for d in map(_drawing, drawings) if d is not None]
    kinds = kinds_of(formats)
    for d, data in zip(lazy, _render_figures(lazy, kinds)):
        d.rendered.update(zip(kinds, data))


def write_blocks(blocks: list, out_dir, formats=FORMATS) -> list[Path]:
    """Render ``blocks`` into ``out_dir`` as report.md (+ figure PNGs) and/or report.pdf.

    Returns the paths written (final locations)."""
    formats = tuple(formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ValueError(f"report formats must be among {FORMATS}, got {formats}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".report-", dir=out))
    try:
        final: list[str] = []
        figs = [b for b in blocks if isinstance(b, Figure)]
        kinds = kinds_of(formats)
        for f, data in zip(figs, _render_figures(figs, kinds)):
            for kind, b in zip(kinds, data):
                write_bytes_atomic(tmp / f"{f.stem}.{kind}", b)
                if kind == "png":
                    final.append(f"{f.stem}.png")
        if "md" in formats:
            write_text_atomic(tmp / "report.md", render_markdown(blocks))
            final.append("report.md")
        if "pdf" in formats:
            typ = write_text_atomic(tmp / "report.typ", render_typst(blocks, "svg"))
            write_bytes_atomic(tmp / "report.pdf", compile_typst(typ))
            final.append("report.pdf")
        paths = []
        for name in final:  # every file is complete: move them into place
            os.replace(tmp / name, out / name)
            paths.append(out / name)
        return paths
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_design_report(result, doc: dict, out_dir, formats=FORMATS, figures=None) -> list[Path]:
    """Design report of a :class:`~rcc_opt.design.solve.DesignResult` into ``out_dir``.

    ``doc`` is ``design_record(result)`` (the design.json document); the report prints its
    numbers.  ``figures``: ``content.design_figures(result)`` if already built.  Returns the
    paths written (report.md, fig_*.png, report.pdf)."""
    from .content import design_document

    return write_blocks(design_document(result, doc, figures), out_dir, formats)


def write_evaluate_report(evaluation, out_dir, formats=FORMATS) -> list[Path]:
    """Evaluate report of an :class:`~rcc_opt.evaluate.Evaluation` into ``out_dir``."""
    from .content import evaluate_document

    return write_blocks(evaluate_document(evaluation), out_dir, formats)


def spec_paths(paths) -> list[Path]:
    """TOML files of ``paths`` (a folder stands for its ``*.toml``, sorted)."""
    out, seen = [], set()
    for p in map(Path, paths):
        for f in (sorted(p.glob("*.toml")) if p.is_dir() else [p]):
            key = f.resolve()
            if key not in seen:  # a file given twice (or inside a folder also given) runs once
                seen.add(key)
                out.append(f)
    return out


def report_specs(paths, out_root, formats=FORMATS, progress=None) -> list[Path]:
    """For each spec: a trade study (specs with a [study] table: study.csv, study.parquet,
    points/ and the study report), else design (if it has design variables) or evaluate, then
    write the report and design.json / evaluation.json into ``out_root/<spec name>/``; a spec
    with an [errors.distribution] also gets its Monte Carlo yield in ``<spec name>/yield/``.
    Returns every path written.  The report is written before the JSON, so a failed report
    leaves neither."""
    from ..design.record import design_record
    from ..design.solve import design
    from ..evaluate import evaluate_spec
    from ..io import check_output_dir
    from ..spec import SpecError, load_spec
    from ..study.plan import plan_study

    say = progress or (lambda msg: None)
    written: list[Path] = []
    files = spec_paths(paths)
    if not files:
        raise SpecError("paths", " ".join(map(str, paths)), "no *.toml spec found",
                        "give spec files or folders that contain *.toml specs")
    specs, errors = [], []  # every spec valid before any is run or written
    for p in files:
        try:
            sp = load_spec(p)
            if sp.study is not None:  # its [study] table too (the points' specs included)
                plan_study(sp)
            specs.append(sp)
        except SpecError as exc:
            errors.append(exc)
    if errors:  # the first, with the others: every bad spec named in one run (with each
        # spec's own further errors, e.g. every bad value of a sweep)
        flat = [e for exc in errors for e in (exc, *getattr(exc, "others", ()))]
        flat[0].others = flat[1:]
        raise flat[0]
    names: dict = {}
    for f, sp in zip(files, specs):
        if sp.name in names:
            raise SpecError("name", sp.name, f"{names[sp.name]} and {f} have the same name, so "
                            "their reports would overwrite each other",
                            "give one of them another `name` or file name")
        names[sp.name] = f
    check_output_dir(out_root)

    def drop(folder, kind, mine, replaces=(), stale=()):
        # an earlier run's report files here that this one did not rewrite (as its manifest
        # records them, rcc_opt/io.py replace_report), and ``stale``, the JSON of a result this
        # spec no longer has
        gone = replace_report(folder, kind, mine, replaces, stale)
        if report_files(mine):
            written.append(Path(folder) / REPORT_MANIFEST)  # written with the report
        if gone:
            say(f"{spec.name}: note: removed an earlier run's "
                f"{', '.join(str(g.relative_to(out)) for g in gone)}")

    for spec in specs:
        for n in spec.notes:
            say(f"{spec.name}: note: {n}")
        out = Path(out_root) / spec.name
        if spec.study is not None:
            from ..study import run_study

            say(f"{spec.name}: trade study")
            res = run_study(spec, out, formats=formats, progress=False)
            written += res.paths
            say(f"{spec.name}: {len(res.table)} points: {res.status_counts}")
            continue
        if spec.design_variables:
            say(f"{spec.name}: design")
            result = design(spec)
            doc = design_record(result)
            say(f"{spec.name}: {result.status}"
                + ("" if result.status == "optimal" else f" - {result.message}"))
            mine = list(write_design_report(result, doc, out, formats)) if formats else []
            mine.append(write_json_atomic(out / "design.json", doc))
            # (a spec that was evaluated before, its support fixed, left its evaluation.json)
            drop(out, "design", mine, ("evaluate",), [out / "evaluation.json"])
            written += mine
        else:
            say(f"{spec.name}: evaluate")
            ev = evaluate_spec(spec)
            say(f"{spec.name}: {ev.verdict()}")
            mine = list(write_evaluate_report(ev, out, formats)) if formats else []
            mine.append(write_json_atomic(out / "evaluation.json", ev.record()))
            # (a spec that was designed before, its support free, left its design.json and
            # its design report's error-box figure)
            drop(out, "evaluate", mine, ("design",), [out / "design.json"])
            written += mine
        if spec.distribution is None:  # an earlier version's yield, of another spec
            drop(out / "yield", "yield", [], (), [out / "yield" / "yield.json"])
        if spec.distribution is not None:
            from ..study.mc import estimate_yield, yield_line
            from ..study.report import write_yield_report

            if spec.design_variables and not result.certified:  # as estimate_yield
                say(f"{spec.name}: no yield (the design is {result.status}, not certified)")
                drop(out / "yield", "yield", [], (), [out / "yield" / "yield.json"])
                continue
            say(f"{spec.name}: Monte Carlo yield")
            y = estimate_yield(spec, figure=bool(formats),
                               designed=result if spec.design_variables else None)
            say(f"{spec.name}: {yield_line(y.doc)}")
            mine = (list(write_yield_report(spec, y.doc, y.figure, out / "yield", formats))
                    if formats else [])
            mine.append(write_json_atomic(out / "yield" / "yield.json", y.doc))
            drop(out / "yield", "yield", mine)
            written += mine
    return written
