"""campaign.json as a model: written (rebuild_summaries) and read (read_campaign) through it
only, by `harness batch` and by the report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, WrapSerializer

from harness.campaign.sweep import Sweep


class _Record(BaseModel):
    # frozen and validated; fields added by later versions are ignored, so a file written by a
    # newer version still reads: extend freely
    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)


class Stats(_Record):
    """A number's statistics over a point's runs (batch.py's _stats writes them)."""

    min: float
    p05: float
    median: float
    p95: float
    max: float
    mean: float


def _none_if_empty(data: Any) -> Any:
    return None if data == {} else data


def _empty_if_none(stats: Stats | None, handler) -> dict:
    return {} if stats is None else handler(stats)


# None where no run of the point has the number (every one errored, or no obstacle): written {}
# as campaign.json always has, so that the file stays byte-identical
OptionalStats = Annotated[Stats | None, BeforeValidator(_none_if_empty), WrapSerializer(_empty_if_none)]


class PointRecord(_Record):
    """One grid point x plant x controller of campaign.json: its runs and their statistics."""

    point: int = Field(ge=0)
    plant: str
    controller: str
    values: dict[str, Any]
    runs: int = Field(ge=0)
    errored: int = Field(0, ge=0)
    success_rate: float | None = Field(ge=0.0, le=1.0)  # over the runs that flew; None: none did
    success_ci95: tuple[float, float]
    outcomes: dict[str, int]
    min_separation_m: OptionalStats
    max_abs_los_deg: OptionalStats
    control_effort: OptionalStats
    robustness: dict[str, OptionalStats]  # by margin (MARGIN_NAMES)


class CampaignRecord(_Record):
    """campaign.json: written at the start of a campaign (for --resume) and rebuilt at its end."""

    name: str
    sweep: Sweep
    sweep_spec: str | None = None
    version: str
    scenario_spec: str | None = None
    scenario: dict[str, Any] | None = None
    runs_expected: int | None = Field(None, ge=0)
    runs_finished: int = Field(ge=0)
    runs_failed: int = Field(ge=0)
    runs_errored: int = Field(0, ge=0)
    points: list[PointRecord]
    time_taken_s: float = Field(0.0, ge=0.0)


def read_json_object(path: Path) -> Any:
    """A file's JSON, for a model to validate (in Python mode: its messages say "list" and
    "dictionary", as the reports' always have); OSError, or ValueError where it is no JSON."""
    try:
        return json.loads(Path(path).read_bytes())
    except RecursionError:
        raise ValueError(f"{path}: nested too deeply to be read") from None


def campaign_json(record: CampaignRecord) -> str:
    """campaign.json's text."""
    return json.dumps(record.model_dump(mode="json"), indent=2) + "\n"


def read_campaign(path: Path) -> CampaignRecord:
    """campaign.json, validated; OSError or ValueError (pydantic's ValidationError among them)
    where it is missing or is not one."""
    return CampaignRecord.model_validate(read_json_object(path))


def read_campaign_or_none(path: Path) -> CampaignRecord | None:
    """campaign.json, or None where there is none to read (or it is not one)."""
    try:
        return read_campaign(path)
    except (OSError, ValueError):
        return None
