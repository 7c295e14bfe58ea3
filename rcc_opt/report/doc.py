"""A small document model and its two renderers, markdown and typst.

A report is a list of blocks (title, heading, paragraph, bullets, table, equations, figure);
the content builders fill it once and both renderers read the same blocks, so the markdown and
the PDF cannot disagree.  Text is plain (unicode allowed) and is escaped by the renderer.
Equations are written in typst math syntax (``theta_m = sqrt(2 c)``); the markdown renderer
turns them into readable text in a code span.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from .fmt import md_text, typst_string, typst_text


@dataclass
class Title:
    title: str
    lines: list[str]


@dataclass
class Heading:
    text: str
    level: int = 1


@dataclass
class Para:
    text: str


@dataclass
class Bullets:
    items: list[str]


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Equation:
    source: str  # e.g. "Whitney (1982) [4], clearance ratio"
    math: str  # typst math, numbers already substituted


@dataclass
class Equations:
    items: list[Equation]


class Drawing:
    """A figure built on first use: ``build()`` returns the matplotlib Figure.

    A report's figures are built and drawn in whichever process draws them (the command line
    draws them in two processes, rcc_opt/report/write.py), so a builder that is not needed here
    costs nothing here.  ``weight`` is the estimated drawing time, in units of about 0.05 s on a
    2.0 GHz core (3 + the number of axes, see write._render_figures), known before the figure
    is built.  ``rendered`` holds its bytes per kind ("png", "svg") once drawn."""

    def __init__(self, build, weight: float):
        self._build, self.weight = build, weight
        self._fig = None
        self.rendered: dict = {}

    def figure(self):
        if self._fig is None:
            self._fig = self._build()
        return self._fig


@dataclass
class Figure:
    stem: str  # file name without extension
    caption: str
    fig: object = field(repr=False)  # a matplotlib Figure, or a Drawing that builds one
    width: str = "100%"  # of the text width in the PDF

    def figure(self):
        """The matplotlib Figure (built now if ``fig`` is a :class:`Drawing`)."""
        return self.fig.figure() if isinstance(self.fig, Drawing) else self.fig


# ---------------------------------------------------------------------------------- markdown

_MATH_WORDS = {"theta": "θ", "mu": "μ", "lambda": "λ", "epsilon": "ε", "alpha": "α",
               "sqrt": "√", "dot": "·", "times": "×", "approx": "≈", "lt": "<", "gt": ">",
               "infinity": "∞", "Delta": "Δ", "quad": "  ", "ast": "*"}


def math_to_text(m: str) -> str:
    """typst math -> readable plain text (for markdown)."""
    s = re.sub(r'"([^"]*)"', r"\1", m)
    s = s.replace("gt.eq", "≥").replace("lt.eq", "≤").replace("arrow.r", "→")
    s = re.sub(r"(?<![A-Za-z])(" + "|".join(_MATH_WORDS) + r")(?![A-Za-z])",
               lambda g: _MATH_WORDS[g.group(1)], s)
    s = s.replace("^(", "^(")
    return re.sub(r"\s+", " ", s).strip()


def _md_cell(s: str) -> str:
    return md_text(s).replace("\n", " ")


def render_markdown(blocks: list) -> str:
    out: list[str] = []
    eq_no = 0
    fig_no = 0
    for b in blocks:
        if isinstance(b, Title):
            out.append(f"# {md_text(b.title)}\n")
            out.extend(f"{md_text(line)}  " for line in b.lines)
            out.append("")
        elif isinstance(b, Heading):
            out.append(f"{'#' * (b.level + 1)} {md_text(b.text)}\n")
        elif isinstance(b, Para):
            out.append(md_text(b.text) + "\n")
        elif isinstance(b, Bullets):
            out.extend(f"- {md_text(i)}" for i in b.items)
            out.append("")
        elif isinstance(b, Table):
            if b.caption:
                out.append(f"*{md_text(b.caption)}*\n")
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "|".join("---" for _ in b.header) + "|")
            out.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows)
            out.append("")
        elif isinstance(b, Equations):
            out.append("| eq. | source | equation |")
            out.append("|---|---|---|")
            for e in b.items:
                eq_no += 1
                text = math_to_text(e.math).replace("`", "'").replace("|", "\\|")
                out.append(f"| ({eq_no}) | {_md_cell(e.source)} | `{text}` |")
            out.append("")
        elif isinstance(b, Figure):
            fig_no += 1
            out.append(f"![Figure {fig_no}]({b.stem}.png)\n")
            out.append(f"*Figure {fig_no}. {md_text(b.caption)}*\n")
        else:  # pragma: no cover
            raise TypeError(f"unknown block {b!r}")
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------------------------- typst

_PREAMBLE = """#set document(title: {title})
#set page(paper: "a4", margin: (x: 1.8cm, y: 2cm), numbering: "1 / 1",
          header: context {{ if counter(page).get().first() > 1 [#text(size: 8pt, fill: gray)[{short}]] }})
#set text(size: 9.5pt)
#set par(justify: false)
#set heading(numbering: "1.")
#set math.equation(numbering: "(1)")
#show figure.caption: set text(size: 8.5pt)
#set table(stroke: 0.4pt + gray, inset: 4pt)
#show table: set text(size: 8pt)
"""


def _num_math(m: str) -> str:
    """1.23e-4 -> 1.23 times 10^(-4) inside typst math."""
    return re.sub(r"(\d(?:\.\d+)?)e(-?\d+)", r"\1 times 10^(\2)", m)


def render_typst(blocks: list, figure_ext: str = "svg") -> str:
    title = next((b.title for b in blocks if isinstance(b, Title)), "report")
    out = [_PREAMBLE.format(title=typst_string(title), short=typst_text(title))]
    for b in blocks:
        if isinstance(b, Title):
            out.append(f"#align(center)[#text(size: 16pt, weight: \"bold\")[{typst_text(b.title)}]]")
            out.append("#align(center)[#text(size: 9pt)[" +
                       " \\\n".join(typst_text(line) for line in b.lines) + "]]")
            out.append("#line(length: 100%, stroke: 0.5pt)")
        elif isinstance(b, Heading):
            out.append(f"{'=' * b.level} {typst_text(b.text)}")
        elif isinstance(b, Para):
            out.append(typst_text(b.text))
        elif isinstance(b, Bullets):
            out.extend(f"- {typst_text(i)}" for i in b.items)
        elif isinstance(b, Table):
            cells = ", ".join(f"[*{typst_text(h)}*]" for h in b.header)
            body = ",\n  ".join(", ".join(f"[{typst_text(c)}]" for c in row) for row in b.rows)
            tbl = (f"table(columns: {len(b.header)}, align: left,\n  {cells},\n  {body})")
            if b.caption:
                out.append(f"#figure({tbl},\n  caption: [{typst_text(b.caption)}], kind: table)")
            else:
                out.append(f"#{tbl}")
        elif isinstance(b, Equations):
            for e in b.items:
                out.append(f"{typst_text(e.source)}:")
                out.append(f"$ {_num_math(e.math)} $")
        elif isinstance(b, Figure):
            # no floating placement: a floating figure leaves its heading behind, alone
            out.append(f"#figure(image({typst_string(b.stem + '.' + figure_ext)}, width: {b.width}),\n"
                       f"  caption: [{typst_text(b.caption)}])")
        else:  # pragma: no cover
            raise TypeError(f"unknown block {b!r}")
        out.append("")
    return "\n".join(out)
