"""campaign.json as a model: written (rebuild_summaries) and read (read_campaign) through it
only, by `harness batch` and by the report."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from harness.campaign.sweep import Sweep


class _Record(BaseModel):
    # frozen and validated; fields added by later versions are ignored (CONTRACTS: extend freely)
    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)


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
    min_separation_m: dict[str, float]
    max_abs_los_deg: dict[str, float]
    control_effort: dict[str, float]
    robustness: dict[str, dict[str, float]]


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


def campaign_json(record: CampaignRecord) -> str:
    """campaign.json's text."""
    return json.dumps(record.model_dump(mode="json"), indent=2) + "\n"


def read_campaign(path: Path) -> CampaignRecord:
    """campaign.json, validated; OSError or ValueError (pydantic's ValidationError among them)
    where it is missing or is not one."""
    return CampaignRecord.model_validate_json(Path(path).read_bytes())


def read_campaign_or_none(path: Path) -> CampaignRecord | None:
    """campaign.json, or None where there is none to read (or it is not one)."""
    try:
        return read_campaign(path)
    except (OSError, ValueError):
        return None
