"""A report as data (sections of paragraphs, tables and figures) and its two
renderings: self-contained HTML (figures embedded as PNG, nothing fetched,
every string escaped) and PDF pages (matplotlib's PdfPages)."""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.backends.backend_pdf import PdfPages

from ..outputs import write_atomic

ROWS_PER_PDF_PAGE = 32


def fmt(value) -> str:
    """The one number format of reports (tests use it to compare with the summaries)."""
    if isinstance(value, bool):
        return "pass" if value else "FAIL"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}"
    return str(value)


@dataclass
class Table:
    header: list[str]
    rows: list[list]
    caption: str = ""


@dataclass
class Figure:
    caption: str
    figure: object  # a matplotlib Figure


@dataclass
class Section:
    title: str
    blocks: list = field(default_factory=list)  # str (a paragraph) | Table | Figure


@dataclass
class Document:
    title: str
    subtitle: str
    sections: list[Section]


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.45; }
h1 { margin-bottom: 0.2em; } .subtitle { color: #555; margin-top: 0; }
h2 { border-bottom: 2px solid #ddd; padding-bottom: 0.2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.pass { background: #e6f4e6; } td.fail { background: #fbe3e3; font-weight: bold; }
figure { margin: 1em 0; } figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption, .caption { color: #555; font-size: 0.9em; }
code { background: #f5f5f5; padding: 0.1em 0.3em; }
@media print { body { max-width: none; } section { page-break-inside: avoid; } figure { page-break-inside: avoid; } }
"""


def _cell(value) -> str:
    text = fmt(value)
    cls = ' class="pass"' if text == "pass" else ' class="fail"' if text == "FAIL" else ""
    return f"<td{cls}>{html.escape(text)}</td>"


def _png_base64(figure) -> str:
    buf = io.BytesIO()
    figure.savefig(buf, format="png", dpi=80)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def render_html(doc: Document) -> str:
    e = html.escape
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{e(doc.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{e(doc.title)}</h1>",
        f'<p class="subtitle">{e(doc.subtitle)}</p>',
    ]
    for s in doc.sections:
        parts.append(f"<section><h2>{e(s.title)}</h2>")
        for b in s.blocks:
            if isinstance(b, str):
                parts.append(f"<p>{e(b)}</p>")
            elif isinstance(b, Table):
                head = "".join(f"<th>{e(str(h))}</th>" for h in b.header)
                body = "".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in b.rows)
                cap = f'<p class="caption">{e(b.caption)}</p>' if b.caption else ""
                parts.append(f"{cap}<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
            elif isinstance(b, Figure):
                parts.append(
                    f'<figure><img alt="{e(b.caption)}" src="data:image/png;base64,'
                    f'{_png_base64(b.figure)}"><figcaption>{e(b.caption)}</figcaption></figure>'
                )
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _text_page(pdf, title: str, lines: list[str], table: Table | None = None) -> None:
    fig = plt.figure(figsize=(8.27, 11.69))  # A4
    fig.text(0.06, 0.96, title, fontsize=15, weight="bold", va="top")
    y = 0.92
    for line in lines:
        for chunk in [line[i : i + 110] for i in range(0, len(line), 110)] or [""]:
            fig.text(0.06, y, chunk, fontsize=8.5, va="top")
            y -= 0.018
    if table is not None and table.rows:
        ax = fig.add_axes([0.04, 0.04, 0.92, max(0.05, y - 0.06)])
        ax.axis("off")
        cells = [[fmt(v)[:40] for v in row] for row in table.rows]
        t = ax.table(
            cellText=cells, colLabels=[str(h)[:28] for h in table.header], loc="upper left", cellLoc="left"
        )
        t.auto_set_font_size(False)
        t.set_fontsize(6.5)
        t.scale(1.0, 1.15)
    pdf.savefig(fig)
    plt.close(fig)


def render_pdf(doc: Document, path: Path) -> bytes:
    buf = io.BytesIO()
    with PdfPages(buf) as pdf:
        _text_page(
            pdf, doc.title, [doc.subtitle, ""] + [f"{i + 1}. {s.title}" for i, s in enumerate(doc.sections)]
        )
        for s in doc.sections:
            text = [b for b in s.blocks if isinstance(b, str)]
            tables = [b for b in s.blocks if isinstance(b, Table)]
            first_table = tables[0] if tables else None
            rows = first_table.rows if first_table else []
            _text_page(
                pdf,
                s.title,
                text,
                Table(first_table.header, rows[:ROWS_PER_PDF_PAGE]) if first_table else None,
            )
            for k in range(ROWS_PER_PDF_PAGE, len(rows), ROWS_PER_PDF_PAGE):
                _text_page(
                    pdf,
                    f"{s.title} (continued)",
                    [],
                    Table(first_table.header, rows[k : k + ROWS_PER_PDF_PAGE]),
                )
            for t in tables[1:]:
                for k in range(0, max(1, len(t.rows)), ROWS_PER_PDF_PAGE):
                    _text_page(pdf, s.title, [t.caption], Table(t.header, t.rows[k : k + ROWS_PER_PDF_PAGE]))
            for b in s.blocks:
                if isinstance(b, Figure):
                    b.figure.suptitle(f"{s.title}: {b.caption}", fontsize=9, y=0.995)
                    pdf.savefig(b.figure)
    return buf.getvalue()


def write(doc: Document, out_dir: Path) -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    html_path, pdf_path = out_dir / "report.html", out_dir / "report.pdf"
    try:
        write_atomic(html_path, render_html(doc))
        write_atomic(pdf_path, render_pdf(doc, pdf_path))
    finally:
        for s in doc.sections:
            for b in s.blocks:
                if isinstance(b, Figure):
                    plt.close(b.figure)
    return html_path, pdf_path
