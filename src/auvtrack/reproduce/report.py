"""Report model and its two renderings: Markdown (``report.md``) and self-contained HTML
(``report.html``: styles inline, figures embedded as base64 PNG, no network).

A part returns a :class:`Section`: blocks (paragraphs, tables, bullet lists, figures), the
assumptions it made where the seed is silent, and the data files it writes (CSV, PNG).
"""
from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    file: str        # PNG file name in the output directory
    png: bytes = field(repr=False)
    caption: str = ""
    data_file: str = ""  # the CSV behind it


@dataclass(frozen=True)
class Assumption:
    """Something the seed leaves open: what, the value used here, and why."""

    topic: str
    value: str
    why: str


@dataclass(frozen=True)
class Section:
    key: str
    title: str
    blocks: tuple = ()
    assumptions: tuple[Assumption, ...] = ()
    files: dict = field(default_factory=dict)  # name -> bytes (CSV, PNG)

    def all_files(self) -> dict[str, bytes]:
        out = dict(self.files)
        for b in self.blocks:
            if isinstance(b, Figure):
                out[b.file] = b.png
        return out


def fmt(x, digits: int = 4) -> str:
    """Number for a table cell: ``digits`` significant digits, '-' for None."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}"


# --- Markdown ---------------------------------------------------------------------

def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def md_block(block) -> str:
    if isinstance(block, Paragraph):
        return block.text
    if isinstance(block, Bullets):
        return "\n".join(f"- {item}" for item in block.items)
    if isinstance(block, Table):
        lines = ["| " + " | ".join(_md_cell(h) for h in block.header) + " |",
                 "|" + "---|" * len(block.header)]
        lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
        if block.caption:
            lines.insert(0, f"*{block.caption}*\n")
        return "\n".join(lines)
    if isinstance(block, Figure):
        data = f" (data: [{block.data_file}]({block.data_file}))" if block.data_file else ""
        return f"![{block.caption}]({block.file})\n\n*{block.caption}*{data}"
    raise TypeError(f"unknown block {block!r}")


def assumptions_table(sections) -> Table:
    rows = tuple((a.topic, a.value, a.why) for s in sections for a in s.assumptions)
    return Table(("open point in the seed", "value used", "why"), rows)


def render_markdown(title: str, intro: tuple, sections) -> str:
    parts = [f"# {title}", *(md_block(b) for b in intro),
             "## Assumptions where the seed is silent", md_block(assumptions_table(sections))]
    for s in sections:
        parts.append(f"## {s.title}")
        parts += [md_block(b) for b in s.blocks]
    return "\n\n".join(parts) + "\n"


# --- HTML -------------------------------------------------------------------------

_STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
line-height:1.45;color:#222}table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
td,th{border:1px solid #bbb;padding:3px 7px;text-align:left;vertical-align:top}
th{background:#eee}caption{caption-side:top;font-style:italic;text-align:left;padding:4px 0}
figure{margin:1.5em 0}img{max-width:100%}figcaption{font-style:italic}
code{background:#f4f4f4;padding:0 3px}"""


def _inline(text: str) -> str:
    """Escape, then render `code` spans and **bold** (the only inline markup used)."""
    out = html.escape(text)
    pieces = out.split("`")
    out = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(pieces))
    pieces = out.split("**")
    return "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(pieces))


def html_block(block) -> str:
    if isinstance(block, Paragraph):
        return f"<p>{_inline(block.text)}</p>"
    if isinstance(block, Bullets):
        return "<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in block.items) + "</ul>"
    if isinstance(block, Table):
        cap = f"<caption>{_inline(block.caption)}</caption>" if block.caption else ""
        head = "".join(f"<th>{_inline(h)}</th>" for h in block.header)
        body = "".join("<tr>" + "".join(f"<td>{_inline(str(c))}</td>" for c in row) + "</tr>"
                       for row in block.rows)
        return f"<table>{cap}<tr>{head}</tr>{body}</table>"
    if isinstance(block, Figure):
        b64 = base64.b64encode(block.png).decode("ascii")
        data = f" (data: {html.escape(block.data_file)})" if block.data_file else ""
        return (f'<figure><img alt="{html.escape(block.caption)}" '
                f'src="data:image/png;base64,{b64}"><figcaption>{_inline(block.caption)}'
                f"{data}</figcaption></figure>")
    raise TypeError(f"unknown block {block!r}")


def render_html(title: str, intro: tuple, sections) -> str:
    body = [f"<h1>{html.escape(title)}</h1>", *(html_block(b) for b in intro),
            "<h2>Assumptions where the seed is silent</h2>",
            html_block(assumptions_table(sections))]
    for s in sections:
        body.append(f'<h2 id="{s.key}">{html.escape(s.title)}</h2>')
        body += [html_block(b) for b in s.blocks]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
