"""Number formatting and escaping shared by the markdown and typst renderers.

Every number a report prints goes through :func:`fmt`, so the markdown, the PDF and the
tests agree on the digits (the tests format design.json values with the same function).
"""
from __future__ import annotations

import math
from pathlib import Path

from ..numfmt import SIG, num  # noqa: F401  (num: the digits of every report number)


def fmt(x, unit: str = "", sig: int = SIG) -> str:
    """A quantity with its unit: ``fmt(3.8587, "mm") == "3.859 mm"``."""
    s = num(x, sig)
    return f"{s} {unit}" if unit and s != "-" else s


def deg(x_rad, sig: int = SIG) -> str:
    """An angle given in rad, printed in degrees."""
    return fmt(None if x_rad is None else math.degrees(x_rad), "deg", sig)


def angle(x_rad, sig: int = SIG) -> str:
    """An angle in rad and deg: ``0.008727 rad (0.5 deg)``."""
    if x_rad is None or (isinstance(x_rad, float) and math.isnan(x_rad)):
        return "-"
    return f"{fmt(x_rad, 'rad', sig)} ({deg(x_rad, sig)})"


def words(name: str) -> str:
    """A code name in words: ``two_point_reverse`` -> ``two point reverse``."""
    return str(name).replace("_", " ")


# -- escaping ---------------------------------------------------------------------------------

_TYPST_SPECIAL = set('\\#$*_@<>[]`~/=-+\'"{}')


def spec_source(spec) -> str:
    """Where a report's spec came from: its file as given, or the package's built-in spec by
    its name in the package (not the install's absolute path)."""
    if not spec.source:
        return f"built-in ({spec.name})"
    src = Path(spec.source)
    data = Path(__file__).resolve().parents[1] / "data"
    try:
        return f"built-in (rcc_opt/data/{src.resolve().relative_to(data)})"
    except ValueError:
        return spec.source


def typst_text(s: str) -> str:
    """Escape ``s`` for typst markup (every markup-active character gets a backslash)."""
    return "".join("\\" + ch if ch in _TYPST_SPECIAL else ch for ch in str(s))


def typst_string(s: str) -> str:
    """A typst string literal."""
    return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'


_MD_SPECIAL = set("\\`*_[]<>|#")


#: a line-break opportunity without a visible space (zero-width space): typst may break a long
#: table header there; markdown drops it, so that a key copied from the report is the key
SOFT_BREAK = "\u200b"


def md_text(s: str) -> str:
    """Escape ``s`` for markdown text and table cells (SOFT_BREAK dropped)."""
    return "".join("\\" + ch if ch in _MD_SPECIAL else ch
                   for ch in str(s).replace(SOFT_BREAK, ""))
