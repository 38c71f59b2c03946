"""A report as data (sections of paragraphs, tables and figures) and its one layout: a
self-contained HTML page (figures embedded as SVG, nothing fetched, every string escaped)
that is also the PDF, paginated by WeasyPrint with the print rules of the same stylesheet
(CSS paged media: a title block with the verdict and the executive summary on page 1, a
table of contents with page numbers, bookmarks, running header and footer, tables that
break with their header repeated, figures numbered and kept with their captions)."""

from __future__ import annotations

import base64
import html
import io
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from harness import __version__
from harness.sim.outputs import write_atomic

matplotlib.rcParams["svg.hashsalt"] = "harness-report"  # SVG ids that do not change run to run


def fmt(value) -> str:
    """The one number format of reports (tests use it to compare with the summaries)."""
    if isinstance(value, bool):
        return "pass" if value else "FAIL"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}"
    return str(value)


def setting(value) -> str:
    """A setting's value (a scenario key, a grid value): true and false as TOML writes them, not
    as a requirement's pass or FAIL; anything else as fmt."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return fmt(value)


@dataclass
class Table:
    header: list[str]
    rows: list[list]
    caption: str = ""


@dataclass
class Figure:
    caption: str
    figure: object  # a matplotlib Figure

    def __post_init__(self):
        # out of pyplot's registry at once: a report of many figures holds each only as long as
        # its Document (it still draws and saves, closed)
        plt.close(self.figure)


@dataclass
class Bullets:
    items: list[str]


@dataclass
class Links:
    """Links to other files (relative to the report's folder) or pages: (text, href)."""

    items: list[tuple[str, str]]


@dataclass
class Video:
    """A video beside the report (href relative to its folder): played in the HTML page, a link
    in the PDF (which cannot play it)."""

    href: str
    caption: str


@dataclass
class Code:
    """A command to copy, one a line."""

    lines: list[str]


@dataclass
class Section:
    title: str
    blocks: list = field(default_factory=list)  # str (a paragraph) | Table | Figure | Bullets | Links | Code


@dataclass
class Document:
    """``sections[0]`` is the summary (executive summary or verdict) that page 1 carries under
    the title block; ``verdict`` is the title block's one line and ``passed`` its colour
    (None: neither)."""

    title: str
    subtitle: str
    sections: list[Section]
    verdict: str = ""
    passed: bool | None = None
    front: int = 1  # the sections page 1 carries, before the table of contents


_CSS = """
body { font-family: "DejaVu Sans", -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { margin-bottom: 0.2em; } .subtitle { color: #555; margin-top: 0; }
.verdict { border-left: 6px solid #888; background: #f4f4f4; padding: 0.5em 0.9em; font-weight: bold;
           font-size: 1.1em; margin: 1em 0; }
.verdict.pass { border-color: #2e7d32; background: #e6f4e6; } .verdict.fail { border-color: #c62828; background: #fbe3e3; }
h2 { border-bottom: 2px solid #ddd; padding-bottom: 0.2em; margin-top: 2em; }
nav.toc { margin: 1.5em 0; } nav.toc .toc-title { font-weight: bold; font-size: 1.2em; }
nav.toc ol { padding-left: 1.6em; } nav.toc a { color: #1a4f8b; text-decoration: none; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.pass { background: #e6f4e6; } td.fail { background: #fbe3e3; font-weight: bold; }
figure { margin: 1em 0; } figure video { width: 100%; max-width: 640px; } figure img { width: 100%; height: auto; border: 1px solid #eee; }
figcaption, .caption { color: #555; font-size: 0.9em; }
code { background: #f5f5f5; padding: 0.1em 0.3em; }
pre { background: #f5f5f5; padding: 0.4em 0.6em; white-space: pre-wrap; overflow-wrap: anywhere; font-size: 0.85em; }
pre code { padding: 0; }
.subject { display: none; }

@page { size: A4; margin: 20mm 15mm 18mm 15mm;
        @top-left { content: string(subject); font: 8pt "DejaVu Sans", sans-serif; color: #666; }
        @bottom-left { content: "IBVS-NMPC validation harness VERSION"; font: 8pt "DejaVu Sans", sans-serif; color: #666; }
        @bottom-right { content: "page " counter(page) " of " counter(pages); font: 8pt "DejaVu Sans", sans-serif;
                        color: #666; } }
@media print {
  body { max-width: none; margin: 0; padding: 0; font-size: 9.5pt; line-height: 1.35; }
  .subject { display: block; string-set: subject content(); height: 0; overflow: hidden; }
  h1 { font-size: 17pt; } h2 { font-size: 13pt; margin-top: 1.2em; break-after: avoid; }
  h1, h2, .caption { bookmark-state: open; }
  .caption { break-after: avoid; }
  nav.toc li { margin: 0.15em 0; }
  nav.toc a::after { content: leader(".") target-counter(attr(href url), page); }
  table { width: 100%; font-size: 7.5pt; } thead { display: table-header-group; }
  th, td { padding: 0.15em 0.35em; overflow-wrap: break-word; } tr { break-inside: avoid; }
  table.keep { break-inside: avoid; }
  figure { break-inside: avoid; } figure img { border: none; } figure video { display: none; }
  section > h2 + figure, section > h2 + p { break-before: avoid; }
}
""".replace("VERSION", __version__)


KEEP_ROWS = 8  # tables of at most this many rows stay on one page


def _cell(value) -> str:
    text = fmt(value)
    cls = ' class="pass"' if text == "pass" else ' class="fail"' if text == "FAIL" else ""
    return f"<td{cls}>{html.escape(text)}</td>"


def _svg_base64(figure) -> str:
    buf = io.BytesIO()
    figure.savefig(buf, format="svg")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _section_html(s: Section, anchor: str, numbers: dict[int, int]) -> str:
    e = html.escape
    parts = [f'<section id="{anchor}"><h2>{e(s.title)}</h2>']
    for b in s.blocks:
        if isinstance(b, str):
            parts.append(f"<p>{e(b)}</p>")
        elif isinstance(b, Table):
            head = "".join(f"<th>{e(str(h))}</th>" for h in b.header)
            body = "".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in b.rows)
            cap = f'<p class="caption">{e(b.caption)}</p>' if b.caption else ""
            keep = ' class="keep"' if len(b.rows) <= KEEP_ROWS else ""  # a short table is not split
            parts.append(f"{cap}<table{keep}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif isinstance(b, Bullets):
            parts.append("<ul>" + "".join(f"<li>{e(item)}</li>" for item in b.items) + "</ul>")
        elif isinstance(b, Links):
            items = "".join(
                f'<li><a href="{e(href, quote=True)}">{e(text)}</a></li>' for text, href in b.items
            )
            parts.append(f'<ul class="links">{items}</ul>')
        elif isinstance(b, Video):
            href = e(b.href, quote=True)
            parts.append(
                f'<figure class="video"><video controls preload="metadata" src="{href}"></video>'
                f'<figcaption>{e(b.caption)} (<a href="{href}">{e(b.href)}</a>)</figcaption></figure>'
            )
        elif isinstance(b, Code):
            parts.append("<pre><code>" + e("\n".join(b.lines)) + "</code></pre>")
        elif isinstance(b, Figure):
            n = numbers[id(b)]
            width_in = b.figure.get_size_inches()[0]
            parts.append(
                f'<figure id="figure-{n}"><img style="max-width: {width_in:.2f}in" alt="Figure {n}: {e(b.caption)}" '
                f'src="data:image/svg+xml;base64,{_svg_base64(b.figure)}">'
                f"<figcaption>Figure {n}. {e(b.caption)}</figcaption></figure>"
            )
    parts.append("</section>")
    return "".join(parts)


def render_html(doc: Document) -> str:
    """The report: the same page on screen and, through its print rules, as the PDF."""
    e = html.escape
    figures = [b for s in doc.sections for b in s.blocks if isinstance(b, Figure)]
    numbers = {id(b): n for n, b in enumerate(figures, 1)}
    anchors = [f"section-{i}" for i in range(1, len(doc.sections) + 1)]
    verdict = ""
    if doc.verdict:
        cls = "" if doc.passed is None else " pass" if doc.passed else " fail"
        verdict = f'<div class="verdict{cls}">{e(doc.verdict)}</div>'
    front = max(1, doc.front)
    toc = "".join(
        f'<li><a href="#{a}">{e(s.title)}</a></li>' for a, s in zip(anchors[front:], doc.sections[front:])
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{e(doc.title)}</title><style>{_CSS}</style></head><body>",
        f'<div class="subject">{e(doc.title)}</div>',
        f"<header><h1>{e(doc.title)}</h1>",
        f'<p class="subtitle">{e(doc.subtitle)}</p>{verdict}</header>',
    ]
    parts += [_section_html(s, a, numbers) for a, s in zip(anchors[:front], doc.sections[:front])]
    if toc:
        parts.append(f'<nav class="toc"><div class="toc-title">Contents</div><ol>{toc}</ol></nav>')
    parts += [_section_html(s, a, numbers) for a, s in zip(anchors[front:], doc.sections[front:])]
    parts.append("</body></html>")
    return "\n".join(parts)


class PdfEngineMissing(RuntimeError):
    """WeasyPrint (or the Pango library it needs) is not installed: say so, keep the HTML."""


def render_pdf(page: str) -> bytes:
    """The HTML page through WeasyPrint's paged media."""
    try:
        from weasyprint import HTML
    except (ImportError, OSError) as exc:  # OSError: the system's Pango is missing
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PdfEngineMissing(
            f"no PDF: WeasyPrint cannot run here ({first}); install it with its system libraries "
            "(pip install weasyprint; Debian: apt-get install libpango-1.0-0 libpangoft2-1.0-0)"
        ) from None
    import logging

    logging.getLogger("weasyprint").setLevel(logging.ERROR)
    logging.getLogger("fontTools").setLevel(logging.ERROR)
    return HTML(string=page).write_pdf()


def write(doc: Document, out_dir: Path, stem: str = "report") -> tuple[Path, Path | None]:
    """STEM.html and STEM.pdf (report.*); without a PDF engine the HTML alone (pdf path None)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    html_path, pdf_path = out_dir / f"{stem}.html", out_dir / f"{stem}.pdf"
    page = render_html(doc)
    write_atomic(html_path, page)
    try:
        write_atomic(pdf_path, render_pdf(page))
    except PdfEngineMissing as exc:
        print(f"report: {exc}", file=sys.stderr)
        return html_path, None
    return html_path, pdf_path
