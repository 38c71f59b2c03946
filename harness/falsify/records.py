"""What a search records: each evaluation (a row of evaluations.csv) and falsify.json, as models,
written and read here only (by `harness falsify`, its --resume and the report)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from harness.falsify.spec import Spec
from harness.verdict.requirements import MARGIN_NAMES


class _Json(BaseModel):
    """Part of falsify.json, as `harness falsify` writes it: wrong types are refused when read
    (strict: "ten" is no count), keys added by later versions ignored."""

    model_config = ConfigDict(strict=True, frozen=True, extra="ignore", allow_inf_nan=False)


class Evaluation(BaseModel):
    """One run of a search: where it sits, the values it flew, its result (evaluations.csv's row)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    search: int = Field(ge=0)
    method: str
    evaluation: int = Field(ge=1)
    run_id: str
    values: dict[str, Any]  # the space's keys, in the spec's order
    outcome: str
    passed: bool
    objective: float | None  # None: the run errored, or has no such margin (no obstacle)
    margins: dict[str, float | None]
    explanation: str
    seed: int
    command: str

    @property
    def falsifying(self) -> bool:
        return self.objective is not None and self.objective < 0.0

    def csv_row(self) -> dict[str, Any]:
        """evaluations.csv's row; a space key named as one of its columns must hold the same value."""
        where = {
            "search": self.search,
            "method": self.method,
            "evaluation": self.evaluation,
            "run_id": self.run_id,
        }
        result = {
            "outcome": self.outcome,
            "passed": self.passed,
            "objective": self.objective,
            **{k: "" if v is None else v for k, v in self.margins.items()},
            "explanation": self.explanation,
            "seed": self.seed,
            "command": self.command,
        }
        columns = {**where, **result}
        clash = [k for k in self.values if k in columns and columns[k] != self.values[k]]
        if clash:  # a column written twice keeps one value: never lose the other silently
            raise ValueError(f"space key(s) {clash} hold other values than evaluations.csv's columns")
        return {**where, **self.values, **result}


class BestJson(_Json):
    robustness: float | None
    values: dict[str, Any]
    outcome: str
    explanation: str = ""
    run_id: str


class SearchJson(_Json):
    search: int = Field(ge=0)
    method: str
    seed: int
    falsified: bool
    evaluations: int = Field(ge=0)
    errors: int = Field(0, ge=0)
    first_falsified_at: int | None
    best_robustness: float | None


class StatsJson(_Json):
    searches: int = Field(ge=0)
    falsified: int = Field(ge=0)
    falsification_rate: float
    median_runs_to_falsify: float | None
    mean_runs_to_falsify: float | None


class FalsifyJson(_Json):
    """falsify.json: written at the start of a search (for --resume), after each batch and at its end."""

    name: str
    spec: Spec
    scenario_spec: str | None = None
    scenario: dict[str, Any] | None = None  # its content, compared on --resume
    method: str
    objective: Literal[MARGIN_NAMES]
    budget: int = Field(gt=0)
    falsified: bool
    complete: bool = True  # written by versions before it: finished
    evaluations: int = Field(ge=0)
    errors: int = Field(0, ge=0)  # runs that never flew, in every search
    first_falsified_at: int | None = None
    best: BestJson | None
    searches: list[SearchJson]
    repeat: dict[str, StatsJson] | None = None


def falsify_json(record: FalsifyJson) -> str:
    """falsify.json's text."""
    return json.dumps(record.model_dump(mode="json"), indent=2, allow_nan=False) + "\n"


def read_falsify(path: Path) -> FalsifyJson:
    """falsify.json, validated; OSError (FileNotFoundError where there is none) or ValueError
    (pydantic's ValidationError among them) where it cannot be read or is not one."""
    return FalsifyJson.model_validate_json(Path(path).read_bytes())


def evaluations_csv(rows: list[Evaluation]) -> str:
    """evaluations.csv's text: one row per evaluation, every search's."""
    buf = io.StringIO()
    table = [r.csv_row() for r in rows]
    if table:
        writer = csv.DictWriter(buf, fieldnames=list(table[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(table)
    return buf.getvalue()
