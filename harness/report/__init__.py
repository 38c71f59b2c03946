"""Reports: a run (or runs side by side) or a campaign, as one self-contained
HTML file and a PDF with the same content.

    run dir / campaign dir -> run.py | campaign.py -> Document (sections of
    paragraphs, tables, figures) -> document.py -> report.html + report.pdf
"""

from pathlib import Path


class ReportInputError(ValueError):
    """A file in the report's source folder that cannot be read: names the file."""


def build_report(source: Path, out_dir: Path) -> tuple[Path, Path]:
    """Report on a run folder, a folder of runs (nmpc/, pid/), or a campaign folder."""
    from .campaign import campaign_document, is_campaign
    from .document import write
    from .run import run_document

    source = Path(source)
    doc = campaign_document(source) if is_campaign(source) else run_document(source)
    return write(doc, Path(out_dir))
