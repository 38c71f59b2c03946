"""What `harness estimate` writes and reads back: estimate.json (EstimateJson) and
evaluations.csv (one row a run, EvaluationRow), as the report and --resume read them."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from harness.verdict.requirements import MARGIN_NAMES

from .envelope import Envelope


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MostLikely(_Record):
    """The failing run of highest joint density under the envelope."""

    run_id: str
    values: dict[str, Any]
    log_density: float
    outcome: str
    failed_requirements: list[str]
    explanation: str | None = None
    command: str


class StageRecord(_Record):
    """A subset level or a cross-entropy iteration, as the method reported it."""

    stage: str
    level: float = Field(description="subset: the threshold b_i on the score; cross-entropy: gamma_t")
    conditional_probability: float | None = None  # subset
    coefficient_of_variation: float | None = None  # subset
    effective_sample_size: float | None = None  # cross-entropy: of the elite weights
    proposal_mean: dict[str, float] | None = Field(
        None, description="cross-entropy: the proposal after the update, per key, in standard-normal space"
    )
    proposal_std: dict[str, float] | None = None
    samples: int


class EstimateJson(_Record):
    """estimate.json: the documented fields first (probability ... seed), then what the report
    and --resume need."""

    probability: float | None
    ci_low: float | None
    ci_high: float | None
    confidence: float
    method: str
    evaluations: int
    effective_sample_size: float | None
    by_requirement: dict[str, float | None]
    target: float | None
    decision: Literal["READY", "NOT READY"] | None
    seed: int
    name: str
    envelope: Envelope
    scenario_spec: str
    scenario: dict | None = None  # the resolved scenario, for --resume to compare
    plant: str
    controller: str
    failures: int = Field(description="runs that failed a counted requirement")
    errored: int = Field(description="runs that never flew (harness errors, not the law's)")
    anytime_ci_low: float | None = Field(
        None, description="mc: the confidence sequence's ends, valid at any n"
    )
    anytime_ci_high: float | None = None
    coefficient_of_variation: float | None = None
    converged: bool | None = None
    stopped_early: bool = Field(False, description="mc: the sequential test decided before the budget")
    stages: list[StageRecord] = Field(default_factory=list)
    most_likely: MostLikely | None = None
    complete: bool
    wall_time_s: float = 0.0


def estimate_json(record: EstimateJson) -> str:
    return json.dumps(record.model_dump(mode="json"), indent=2) + "\n"


def read_estimate(path: Path) -> EstimateJson:
    """estimate.json as written; OSError or ValueError (pydantic's included) where it is not."""
    return EstimateJson.model_validate(json.loads(Path(path).read_text()))


class EvaluationRow(_Record):
    """One run of an estimate, as evaluations.csv holds it."""

    evaluation: int
    run_id: str
    stage: str
    values: dict[str, Any]
    weight: float = Field(description="phi(u) / q(u): 1 where drawn from the envelope itself")
    log_density: float = Field(description="joint log-density of the values under the envelope")
    score: float | None
    failed: bool = Field(description="failed a requirement the envelope counts")
    failed_requirements: list[str]
    margins: dict[str, float | None]
    outcome: str
    seed: int
    command: str


def evaluations_csv(rows: list[EvaluationRow], keys: list[str]) -> str:
    columns = [
        "evaluation", "run_id", "stage", *keys, "weight", "log_density", "score", "failed",
        "failed_requirements", *MARGIN_NAMES, "outcome", "seed", "command",
    ]  # fmt: skip
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        margins = [_cell(r.margins.get(m)) for m in MARGIN_NAMES]
        values = [_cell(r.values[k]) for k in keys]
        writer.writerow(
            [
                r.evaluation, r.run_id, r.stage, *values, repr(r.weight), repr(r.log_density),
                _cell(r.score), int(r.failed), " ".join(r.failed_requirements), *margins, r.outcome,
                r.seed, r.command,
            ]
        )  # fmt: skip
    return buffer.getvalue()


EVALUATION_NUMBERS = ("weight", "log_density", "score", *MARGIN_NAMES)


def read_evaluations(path: Path, keys: list[str]) -> list[dict[str, Any]]:
    """evaluations.csv as dicts of floats (values, weight, margins), for the report, read in one
    pass; ValueError naming the file, the row and the column where it is not as written."""
    required = ["evaluation", "run_id", "stage", *keys, "weight", "log_density", "score", "failed"]
    required += ["failed_requirements", *MARGIN_NAMES, "outcome", "seed", "command"]
    out = []
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        missing = [c for c in required if c not in header]
        if missing:
            raise ValueError(f"{path}: expected the column(s) {', '.join(missing)}")
        for n, row in enumerate(reader, 1):
            if None in row or None in row.values():
                raise ValueError(f"{path}: row {n}: expected {len(header)} fields")
            parsed: dict[str, Any] = dict(row)
            for column in ("evaluation", "seed"):
                if not row[column].strip().lstrip("-").isdigit():
                    raise ValueError(
                        f"{path}: row {n}: column '{column}': expected an integer, got {row[column]!r}"
                    )
            for column in EVALUATION_NUMBERS:
                empty_allowed = column not in ("weight", "log_density")
                try:
                    parsed[column] = None if empty_allowed and row[column] == "" else float(row[column])
                except ValueError:
                    raise ValueError(
                        f"{path}: row {n}: column '{column}': expected a number, got {row[column]!r}"
                    ) from None
            if row["failed"] not in ("0", "1"):
                raise ValueError(f"{path}: row {n}: column 'failed': expected 0 or 1, got {row['failed']!r}")
            for key in keys:
                parsed[key] = _number(row[key])
            parsed["evaluation"] = int(row["evaluation"])
            parsed["failed"] = row["failed"] == "1"
            out.append(parsed)
    return out


def _cell(value) -> str:
    if value is None:
        return ""
    return repr(float(value)) if isinstance(value, float) else str(value)


def _number(text: str):
    try:
        return float(text)
    except ValueError:
        return text
