"""Atomic file output: a failed run never leaves a half-written file behind."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def _file_mode() -> int:
    mask = os.umask(0)  # read the process umask (set back at once)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()  # what open(path, "w") would give: 0644 under umask 022


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, _FILE_MODE)  # mkstemp makes 0600; a written file gets the usual mode
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | Path, obj) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Fail early, before any work, if ``path`` cannot become a folder we can write into.

    Creates nothing: the nearest existing ancestor must be a folder in which a file can be
    created (tried with a temporary file, removed at once).  Raises SpecError naming the
    option, the path and a fix.
    """
    from .units import SpecError

    p = Path(path)
    fix = f"give a folder you can write to, e.g. {option} reports/mine"
    probe = p
    while not probe.exists():
        if os.path.lexists(probe):  # a symbolic link to nowhere: cannot become a folder
            raise SpecError(option, str(path), f"cannot be an output folder: {probe} is a "
                            f"dangling symbolic link", fix)
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        what = "is a file" if probe == p else f"lies under {probe}, which is a file"
        raise SpecError(option, str(path), f"cannot be an output folder: it {what}", fix)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".rcc_opt_probe.", dir=probe)
    except OSError as exc:
        where = "the folder" if probe == p else "its nearest existing folder"
        raise SpecError(option, str(path), f"no file can be created in {where} {probe} (the "
                        f"system says: {exc.strerror or type(exc).__name__})", fix) from None
    os.close(fd)
    os.unlink(tmp)
    return p


#: every file a design report writes (markdown, PDF and the markdown's figures): what a new
#: design's report replaces, and what an interrupted one removes where it is older than the new
#: design.json (rcc_opt/cli.py; tests/test_report.py checks the list against a written report)
DESIGN_REPORT_FILES = ("report.md", "report.pdf", "fig_error_box.png", "fig_history.png",
                       "fig_lifecycle.png", "fig_jamming.png")
#: every file an evaluate report writes (tests/test_report.py checks it as the design's)
EVALUATE_REPORT_FILES = ("report.md", "report.pdf", "fig_history.png", "fig_lifecycle.png",
                         "fig_jamming.png")
#: and a yield report (rcc_opt/study/report.py; tests/test_yield.py)
YIELD_REPORT_FILES = ("report.md", "report.pdf", "fig_yield_histogram.png")


def drop_stale(out_dir, names, written) -> list[Path]:
    """Remove the report files ``names`` in ``out_dir`` that this run did not write (``written``,
    the paths it wrote): a run with fewer formats than an earlier one into the same folder left
    that run's files beside its own (a review's report.pdf of another spec beside a new
    report.md, and with --format none the whole earlier report beside a new design.json).  Any
    other file stays.  Returns the paths removed."""
    out = Path(out_dir)
    keep = {Path(p).resolve() for p in written}
    gone = []
    for n in names:
        f = out / n
        try:
            if f.is_file() and f.resolve() not in keep:
                f.unlink()
                gone.append(f)
        except OSError:
            pass
    return gone
