"""A campaign folder read as models, in one place: campaign.json as CampaignRecord and
summary.csv's rows as SummaryRow (its text cells parsed once into numbers, flags and
verdicts), so the campaign and falsification reports read attributes, never CSV text."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

from harness.campaign import records
from harness.campaign.batch import point_records, summary_csv_text, sweep_keys
from harness.campaign.records import CampaignRecord, PointRecord
from harness.campaign.rundirs import finished_runs
from harness.report import ReportInputError
from harness.report.run import invalid_file, read_csv_table
from harness.verdict.requirements import MARGIN_NAMES, REQUIREMENT_NAMES
from harness.verdict.summary import Outcome, Requirements

SUMMARY_COLUMNS = ("run_id", "plant", "controller", "passed")
_NUMBERS = ("min_separation_m", "max_abs_los_deg", "time_outside_s", "control_effort", "sim_time_s")


def parse_cell(text: str) -> float | str:
    """A CSV cell as a number where it is one, else its text (a choice of a swept key)."""
    try:
        return float(text)
    except ValueError:
        return text


class SummaryRow(BaseModel):
    """One run as summary.csv holds it (batch.py writes it): the swept values as written,
    blank numbers as None (a run that never flew has none)."""

    model_config = ConfigDict(frozen=True, extra="ignore")

    run_id: str
    plant: str
    controller: str
    law: str  # the controller and its law keys' values (campaign_document), e.g. "NMPC threat=..."
    seed: int | None = None
    values: dict[str, str]
    outcome: Outcome
    passed: bool
    reason: str = ""
    explanation: str = ""
    requirements: Requirements
    margins: dict[str, float | None]  # every MARGIN_NAMES key
    min_separation_m: float | None = None
    max_abs_los_deg: float | None = None
    time_outside_s: float | None = None
    control_effort: float | None = None
    sim_time_s: float | None = None
    command: str = ""

    @field_validator("seed", *_NUMBERS, mode="before")
    @classmethod
    def _blank_is_none(cls, text):
        return None if text == "" else text

    def value(self, key: str) -> float | str:
        """A swept key's value: a number, or the text of a choice."""
        return parse_cell(self.values[key])

    def margin(self, key: str) -> float:
        """A margin (MARGIN_NAMES); -inf for a run without one (an error)."""
        value = self.margins[key]
        return -math.inf if value is None else value

    @property
    def errored(self) -> bool:
        return self.outcome is Outcome.ERROR


def _row(cells: dict[str, str], keys: list[str]) -> SummaryRow:
    margins = {k: cells.get(k) or None for k in MARGIN_NAMES}  # None: blank, or an older csv without it
    return SummaryRow.model_validate(
        {
            **cells,
            "law": cells["controller"].upper(),
            "values": {k: cells[k] for k in keys if k in cells},
            "passed": cells["passed"] == "True",
            "requirements": {k: cells.get(f"req_{k}") == "True" for k in REQUIREMENT_NAMES},
            "margins": margins,
        }
    )


def summary_rows(path: Path, table: list[dict[str, str]], keys: list[str]) -> list[SummaryRow]:
    """summary.csv's rows (``table``, read from ``path``) as models; ``keys``: the sweep's."""
    rows = []
    for i, cells in enumerate(table, 1):
        try:
            rows.append(_row(cells, keys))
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err["loc"])
            raise ReportInputError(f"{path}: row {i}: column '{where}': {err['msg']}") from None
    return rows


def read_campaign(path: Path) -> CampaignRecord:
    """campaign.json (records.py's reader), or ReportInputError naming the file and the key."""
    try:
        return records.read_campaign(path)
    except (OSError, ValueError) as exc:
        raise invalid_file(path, exc, required=("name", "sweep", "points")) from None


def read_summary(folder: Path, campaign: CampaignRecord) -> list[SummaryRow]:
    """summary.csv's rows, or ReportInputError naming the file."""
    path = Path(folder) / "summary.csv"
    return summary_rows(path, read_csv_table(path, SUMMARY_COLUMNS), _keys(campaign))


def _keys(campaign: CampaignRecord) -> list[str]:
    return sweep_keys(campaign.sweep.model_dump(mode="json"))


def campaign_runs(folder: Path, campaign: CampaignRecord) -> tuple[list[SummaryRow], list[PointRecord]]:
    """(summary.csv's rows, campaign.json's points); where summary.csv lacks runs that are on
    disk (a campaign killed before it rebuilt its summaries), both from the runs on disk, with
    the rows of runs whose folder could not be written."""
    on_disk = finished_runs(folder)
    try:
        rows = read_summary(folder, campaign)
    except ReportInputError:
        if not on_disk:
            raise
        rows = []
    if set(on_disk) <= {r.run_id for r in rows}:
        return rows, list(campaign.points)
    keys = _keys(campaign)
    rebuilt = list(csv.DictReader(io.StringIO(summary_csv_text(on_disk, keys))))
    unwritten = [r for r in rows if r.run_id not in on_disk]
    points = point_records(on_disk, list(campaign.sweep.grid))
    return summary_rows(Path(folder) / "runs", rebuilt, keys) + unwritten, points
