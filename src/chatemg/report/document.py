"""A report as a list of blocks, rendered to GitHub Markdown, self-contained HTML and LaTeX.

Building the content once and rendering it three ways is what keeps the Markdown, the HTML
and the paper's ``.tex`` tables showing the same numbers.
"""

from __future__ import annotations

import base64
import html
import textwrap
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Cell:
    """One cell of a table, the same number in Markdown, HTML and LaTeX."""

    text: str
    bold: bool = False


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


#: Prose lines of report.md wrap here: a diff of a regenerated report shows the sentence that
#: changed, and no line of prose runs past a screen.
PROSE_WIDTH = 100
#: The first screen's prose (question, run line, headline caption, sentences) wraps wider, so
#: that a headline of many rows (paper_public: 20) still fits its 40 lines with its figure
#: (lines stay under the 400 characters of a committed report).
FIRST_SCREEN_WIDTH = 390
#: The second file of a report folder: what the first screen and the details leave out.
APPENDIX = "appendix.md"
#: Where every statistic and verdict is defined, from a report folder under reports/.
GLOSSARY = "../README.md"


@dataclass(frozen=True)
class Paragraph:
    text: str
    width: int = PROSE_WIDTH


@dataclass(frozen=True)
class Table:
    header: list[str]
    body: list[list[Cell]]
    caption: str = ""
    width: int = PROSE_WIDTH  # of the caption's lines


@dataclass(frozen=True)
class Image:
    path: Path  # relative to the report folder
    caption: str


@dataclass(frozen=True)
class Code:
    text: str


Block = Heading | Paragraph | Table | Image | Code


def to_markdown(blocks: list[Block]) -> str:
    out = []
    for block in blocks:
        match block:
            case Heading(text, level):
                out.append(f"{'#' * level} {text}")
            case Paragraph(text, width):
                out.append(_wrapped(text, width))
            case Table(header, body, caption, width):
                rows = [header, ["---"] * len(header)]
                rows += [[_md_cell(c) for c in row] for row in body]
                out.append("\n".join("| " + " | ".join(r) + " |" for r in rows))
                if caption:
                    out.append(_wrapped(f"*{caption}*", width))
            case Image(path, caption):
                out.append(f"![{caption}]({path.as_posix()})\n\n*{caption}*")
            case Code(text):
                out.append(f"```\n{text}\n```")
    return "\n\n".join(out) + "\n"


def _wrapped(text: str, width: int = PROSE_WIDTH) -> str:
    """A paragraph as lines of at most ``width`` (Markdown joins them again)."""
    return textwrap.fill(text, width, break_long_words=False, break_on_hyphens=False)


def _md_cell(cell: Cell) -> str:
    text = cell.text.replace("|", "\\|")
    return f"**{text}**" if cell.bold else text


def to_html(blocks: list[Block], folder: Path, title: str) -> str:
    """One HTML file with every figure embedded (base64), readable offline."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    for block in blocks:
        match block:
            case Heading(text, level):
                out.append(f"<h{level}>{html.escape(text)}</h{level}>")
            case Paragraph(text):
                out.append(f"<p>{html.escape(text)}</p>")
            case Table(header, body, caption):
                out.append("<table>")
                if caption:
                    out.append(f"<caption>{html.escape(caption)}</caption>")
                out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>")
                for row in body:
                    out.append("<tr>" + "".join(_html_cell(c) for c in row) + "</tr>")
                out.append("</table>")
            case Image(path, caption):
                data = base64.b64encode((folder / path).read_bytes()).decode("ascii")
                out.append(
                    f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
                    f"<figcaption>{html.escape(caption)}</figcaption></figure>"
                )
            case Code(text):
                out.append(f"<pre>{html.escape(text)}</pre>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _html_cell(cell: Cell) -> str:
    text = html.escape(cell.text)
    return f"<td><b>{text}</b></td>" if cell.bold else f"<td>{text}</td>"


_CSS = (
    "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;}"
    "table{border-collapse:collapse;margin:1em 0;font-size:0.9em;}"
    "th,td{border:1px solid #ccc;padding:0.25em 0.5em;text-align:right;}"
    "th:nth-child(-n+2),td:nth-child(-n+2){text-align:left;}"
    "caption{caption-side:bottom;font-style:italic;text-align:left;padding-top:0.4em;}"
    "img{max-width:100%;}pre{background:#f5f5f5;padding:0.8em;overflow-x:auto;}"
)


def to_latex(header: list[str], body: list[list[Cell]], caption: str, label: str) -> str:
    """A booktabs table (``\\usepackage{booktabs}``), as the paper's Tables I-III."""
    columns = "ll" + "r" * (len(header) - 2)
    lines = [
        "\\begin{table}[t]",
        "\\centering",
        "\\small",
        f"\\begin{{tabular}}{{{columns}}}",
        "\\toprule",
        " & ".join(_tex(h) for h in header) + " \\\\",
        "\\midrule",
    ]
    previous = None
    for row in body:
        first = row[0].text
        if previous is not None and first != previous:
            lines.append("\\midrule")
        cells = [Cell("") if first == previous else row[0], *row[1:]]
        lines.append(" & ".join(_tex_cell(c) for c in cells) + " \\\\")
        previous = first
    lines += [
        "\\bottomrule",
        "\\end{tabular}",
        f"\\caption{{{_tex(caption)}}}",
        f"\\label{{{label}}}",
        "\\end{table}",
    ]
    return "\n".join(lines) + "\n"


def _tex_cell(cell: Cell) -> str:
    text = _tex(cell.text)
    return f"\\textbf{{{text}}}" if cell.bold else text


_TEX_ESCAPES = {
    "\\": "\\textbackslash{}", "&": "\\&", "%": "\\%", "$": "\\$", "#": "\\#", "_": "\\_",
    "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}",
    "±": "$\\pm$", "–": "--", ">": "$>$", "<": "$<$",
}  # fmt: skip


def _tex(text: str) -> str:
    return "".join(_TEX_ESCAPES.get(ch, ch) for ch in text)
