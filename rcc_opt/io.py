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


#: the report files the last report-writing run in a folder wrote, and which command kind
#: ("design", "evaluate", "yield", "study"): a later run of that kind removes those it does not
#: rewrite; no other file is ever removed (a review: judged by file names alone, a run removed a
#: user's own report.md, and in a folder shared by design and evaluate, each other's reports)
REPORT_MANIFEST = ".rcc_opt-report.json"


def report_owner(out_dir) -> tuple[str | None, list[str]]:
    """(kind, file names) of :data:`REPORT_MANIFEST` in ``out_dir``; (None, []) without one."""
    try:
        doc = json.loads((Path(out_dir) / REPORT_MANIFEST).read_text())
        kind, files = doc["command"], doc["files"]
        if isinstance(kind, str) and isinstance(files, list) and all(
                isinstance(f, str) and f == Path(f).name for f in files):
            return kind, files
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None, []


def report_files(paths) -> list[str]:
    """The names of the report files (markdown, PDF, figures) among ``paths``, sorted."""
    return sorted({Path(w).name for w in paths if Path(w).suffix in (".md", ".pdf", ".png")})


def replace_report(out_dir, kind: str, written, replaces=(), stale=()) -> list[Path]:
    """After a run of ``kind`` that wrote the files ``written`` (paths; no report file for
    --format none or an interrupted report) into ``out_dir``: remove the files the manifest
    lists where its kind is ``kind`` (or one in ``replaces``) and this run did not rewrite, and
    the files ``stale`` (the JSON of a result this run replaces with none), then record this
    run's report files.  Returns the paths removed."""
    out = Path(out_dir)
    owner, files = report_owner(out)
    mine = report_files(written)
    gone = []
    if owner is not None and (owner == kind or owner in replaces):
        for n in files:
            f = out / n
            if n not in mine and (f.is_file() or f.is_symlink()):
                try:
                    f.unlink()  # (a symlink itself, never its target)
                    gone.append(f)
                except OSError:
                    pass
    for f in map(Path, stale):
        if f.is_file():
            f.unlink()
            gone.append(f)
    if mine:
        write_json_atomic(out / REPORT_MANIFEST, {"command": kind, "files": mine})
    elif owner is not None and (owner == kind or owner in replaces):
        try:
            (out / REPORT_MANIFEST).unlink()  # nothing of that run is left
        except OSError:
            pass
    return gone
