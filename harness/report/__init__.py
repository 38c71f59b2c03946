"""Reports: a run (or runs side by side), a campaign, a falsification, an estimate or validate's
dossier, as one self-contained HTML file and a PDF with the same content.

    run / campaign / falsify / estimate / validate dir (kinds.py)
    -> run.py | campaign.py | falsify.py | estimate.py | validation.py
    -> Document (sections of paragraphs, tables, figures) -> document.py -> report.html + report.pdf
"""

from pathlib import Path


class ReportInputError(ValueError):
    """A file in the report's source folder that cannot be read: names the file."""


def build_report(source: Path, out_dir: Path) -> tuple[Path, Path]:
    """Report on validate's folder (the validation report), a falsification, an estimate, a
    campaign, a run folder or a folder of runs (nmpc/, pid/); any other folder raises
    ReportInputError naming the kinds expected and the nearest candidates."""
    from harness.report.campaign import campaign_document
    from harness.report.document import write
    from harness.report.estimate import estimate_document
    from harness.report.falsify import falsify_document
    from harness.report.kinds import kind_of, not_a_report_folder
    from harness.report.run import run_document
    from harness.report.validation import STEM, validation_document

    source = Path(source)
    kind = kind_of(source)
    if kind is None:
        raise ReportInputError(not_a_report_folder(source))
    if kind == "validate":
        return write(validation_document(source, Path(out_dir)), Path(out_dir), STEM)
    documents = {
        "falsify": falsify_document,
        "estimate": estimate_document,
        "campaign": campaign_document,
        "run": lambda folder: run_document(folder, Path(out_dir)),
    }
    return write(documents[kind](source), Path(out_dir))
