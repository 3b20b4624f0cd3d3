"""The report as a document: one list of blocks, rendered as Markdown and as a self-contained HTML page."""

from __future__ import annotations

import base64
import html
import os
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Doc:
    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items) -> None:
        items = [i for i in items if i]
        if items:
            self.blocks.append(("ul", items))

    def pre(self, text: str) -> None:
        self.blocks.append(("pre", text))

    def table(self, head, rows, caption: str = "", numeric: bool = True) -> None:
        """numeric: right-align the cells that are numbers (False: a table of text, all left)."""
        self.blocks.append(("table", [str(h) for h in head], [[str(c) for c in r] for r in rows], caption, numeric))

    def fig(self, path: Path, caption: str) -> None:
        self.blocks.append(("fig", path, caption))


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_table(head: list[str], rows: list[list[str]], caption: str, numeric: bool) -> str:
    lines = [f"*{caption}*", ""] if caption else []
    lines.append("| " + " | ".join(_md_cell(h) for h in head) + " |")
    lines.append("|" + "|".join("---" if i == 0 or not numeric else "---:" for i in range(len(head))) + "|")
    lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def render_md(doc: Doc, base: Path) -> str:
    out = []
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            out.append("#" * b[1] + " " + b[2])
        elif kind == "p":
            out.append(b[1])
        elif kind == "ul":
            out.append("\n".join(f"- {i}" for i in b[1]))
        elif kind == "pre":
            out.append("```\n" + b[1] + "\n```")
        elif kind == "table":
            out.append(_md_table(*b[1:]))
        elif kind == "fig":
            rel = os.path.relpath(b[1], base)
            out.append(f"![{Path(b[1]).stem}]({rel})\n\n*{b[2]}*")
    return "\n\n".join(out) + "\n"


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1150px; margin: 2em auto;
       padding: 0 1em; color: #1b1b1b; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #bbb; padding-bottom: .15em; margin-top: 2em; }
table { border-collapse: collapse; margin: .6em 0 1.2em 0; font-size: 0.92em; }
th, td { border: 1px solid #c8c8c8; padding: .25em .6em; vertical-align: top; }
th { background: #eef1f5; text-align: left; }
td { text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr:nth-child(even) td { background: #fafafa; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: .3em; }
pre { background: #f4f4f4; padding: .6em; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
code { background: #f4f4f4; padding: 0 .2em; font-size: 0.95em; }
figure { margin: 1em 0 1.6em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-style: italic; font-size: 0.92em; }
.warn { color: #a00; font-weight: bold; }
"""


#: a table cell that is a number, a count, a ratio n/m, a range or a mean +- std: right-aligned
_NUMERIC = re.compile(r"^[-+]?(\d[\d.]*|inf|n/a|never)(\s*(\+-|/|-)\s*[-+]?\d[\d.]*)?( \(\d+ shots?\))?$|^\[.*\]$")


def _inline_html(text: str) -> str:
    t = html.escape(text, quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r'<strong class="warn">\1</strong>', t)


def _html_cell(c: str, numeric: bool) -> str:
    return f'<td class="num">{_inline_html(c)}</td>' if numeric and _NUMERIC.match(c) else f"<td>{_inline_html(c)}</td>"


def _html_table(head: list[str], rows: list[list[str]], caption: str, numeric: bool) -> str:
    t = ["<table>"]
    if caption:
        t.append(f"<caption>{_inline_html(caption)}</caption>")
    t.append("<tr>" + "".join(f"<th>{_inline_html(h)}</th>" for h in head) + "</tr>")
    t += ["<tr>" + "".join(_html_cell(c, numeric and j > 0) for j, c in enumerate(r)) + "</tr>" for r in rows]
    t.append("</table>")
    return "\n".join(t)


def _html_fig(path: Path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (
        f'<figure><img alt="{html.escape(Path(path).stem)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{_inline_html(caption)}</figcaption></figure>"
    )


def render_html(doc: Doc, title: str) -> str:
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
    ]
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            out.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif kind == "p":
            out.append(f"<p>{_inline_html(b[1])}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b[1]) + "</ul>")
        elif kind == "pre":
            out.append(f"<pre>{html.escape(b[1], quote=False)}</pre>")
        elif kind == "table":
            out.append(_html_table(*b[1:]))
        elif kind == "fig":
            out.append(_html_fig(b[1], b[2]))
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"
