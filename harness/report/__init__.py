"""Reports: a run (or runs side by side), a campaign, a falsification or an estimate, as one
self-contained HTML file and a PDF with the same content.

    run dir / campaign dir / falsify dir / estimate dir -> run.py | campaign.py | falsify.py | estimate.py
    -> Document (sections of paragraphs, tables, figures) -> document.py -> report.html + report.pdf
"""

from pathlib import Path


class ReportInputError(ValueError):
    """A file in the report's source folder that cannot be read: names the file."""


def build_report(source: Path, out_dir: Path) -> tuple[Path, Path]:
    """Report on a run folder, a folder of runs (nmpc/, pid/), a falsification, an estimate or a
    campaign folder."""
    from harness.report.campaign import campaign_document, is_campaign
    from harness.report.document import write
    from harness.report.estimate import estimate_document, is_estimate
    from harness.report.falsify import falsify_document, is_falsify
    from harness.report.run import run_document

    source = Path(source)
    if is_falsify(source):
        doc = falsify_document(source)
    elif is_estimate(source):
        doc = estimate_document(source)
    else:
        doc = campaign_document(source) if is_campaign(source) else run_document(source)
    return write(doc, Path(out_dir))
