"""The digits of every number rcc_opt prints: console, JSON notes, markdown and PDF
(rcc_opt.report.fmt builds the reports' quantities on it).  Standard library only, so that any
module can use it without importing the report stack."""
from __future__ import annotations

import math

SIG = 4  # significant figures of every reported quantity unless told otherwise


def plain(x) -> str:
    """``x`` as %g with a plain exponent: 1e9, 1e-6 (not 1e+09, 1e-06); "" for None."""
    if x is None:
        return ""
    m, _, e = f"{x:g}".partition("e")
    return m if not e else f"{m}e{int(e)}"


def num(x, sig: int = SIG) -> str:
    """``x`` to ``sig`` significant figures: fixed notation for 1e-3 <= |x| < 1e6 (no trailing
    zeros), else ``1.234e-5``; ``-`` for None / nan; ``inf`` spelled out."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    ax = abs(x)
    if 1e-3 <= ax < 1e6:
        exp = math.floor(math.log10(ax))
        decimals = max(sig - 1 - exp, 0)
        s = f"{round(x, decimals):.{decimals}f}"
        if "." in s:
            s = s.rstrip("0").rstrip(".")
        # rounding may carry into a new digit (9.9996 -> 10.000): fine, still sig figures
        return "0" if s in ("-0", "") else s
    m, e = f"{x:.{sig - 1}e}".split("e")
    if "." in m:
        m = m.rstrip("0").rstrip(".")
    return f"{m}e{int(e)}"
