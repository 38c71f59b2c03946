"""What a search records: each evaluation (a row of evaluations.csv) and falsify.json, as models,
written and read here only (by `harness falsify`, its --resume and the report)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from harness.campaign.records import read_json_object
from harness.estimation.envelope import Choice as ChoiceOf
from harness.falsify.spec import OBJECTIVES, Interval, Spec, Values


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
    # with [distributions]: the joint log-density of the values (None without)
    log_density: float | None = None
    # most-likely: whether the run fails the spec's margin's requirement (None: another objective,
    # where a counterexample is an objective < 0)
    failure: bool | None = None

    @property
    def falsifying(self) -> bool:
        if self.failure is not None:  # most-likely: the objective is -log p, of either sign
            return self.failure and self.objective is not None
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
            **({} if self.failure is None else {"failure": self.failure}),
            **({} if self.log_density is None else {"log_density": self.log_density}),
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
    """The best run: the objective's smallest value (a margin objective: the smallest margin;
    most-likely: the densest failure, or the pass nearest to failing where none failed)."""

    robustness: float | None  # its margin (most-likely: the spec's margin's value at that run)
    values: dict[str, Any]
    outcome: str
    explanation: str = ""
    run_id: str
    log_density: float | None = None  # with [distributions]: its joint log-density
    failure: bool | None = None  # most-likely: whether it fails (the most likely failure found)


class PhaseJson(_Json):
    """A stretch of a portfolio search: covering (``design``) or a local search (``cmaes``) on
    one objective, from evaluation ``first`` on."""

    phase: Literal["design", "cmaes"]
    first: int = Field(ge=1)
    objective: str | None = None
    population: int | None = None


class SearchJson(_Json):
    search: int = Field(ge=0)
    method: str
    seed: int
    falsified: bool
    evaluations: int = Field(ge=0)
    errors: int = Field(0, ge=0)
    first_falsified_at: int | None
    best_robustness: float | None
    best_log_density: float | None = None  # with [distributions]: the best run's
    phases: list[PhaseJson] | None = None  # portfolio: which objective each stretch followed


class StatsJson(_Json):
    searches: int = Field(ge=0)
    falsified: int = Field(ge=0)
    falsification_rate: float
    median_runs_to_falsify: float | None
    mean_runs_to_falsify: float | None


class FalsifyJson(_Json):
    """falsify.json: written at the start of a search (for --resume), after each batch and at its end.
    ``spec`` is the whole Spec, as every version wrote it (``spec.model_dump``; later versions
    only added fields with defaults), so it is read as one, not as a lenient copy."""

    name: str
    spec: Spec
    scenario_spec: str | None = None
    scenario: dict[str, Any] | None = None  # its content, compared on --resume
    method: str
    objective: Literal[OBJECTIVES]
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
    return FalsifyJson.model_validate(read_json_object(path))


def evaluations_csv(rows: list[Evaluation]) -> str:
    """evaluations.csv's text: one row per evaluation, every search's."""
    buf = io.StringIO()
    table = [r.csv_row() for r in rows]
    if table:
        writer = csv.DictWriter(buf, fieldnames=list(table[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(table)
    return buf.getvalue()


class EvaluationsError(ValueError):
    """evaluations.csv that cannot be read as evaluations: the message names the file (and row)."""


WHERE_COLUMNS = ("search", "method", "evaluation", "run_id")
RESULT_COLUMNS = ("outcome", "passed", "objective", "explanation", "seed", "command")


def _typed_value(cell: str, dimension) -> Any:
    """A key's cell as the value the search flew: csv wrote str() of it, so a choice (a space's
    or a distribution's) is the one of the spec's values written the same, a range's value a
    number (an int if integer), a continuous distribution's a float."""
    if isinstance(dimension, (Values, ChoiceOf)):
        match = [v for v in dimension.values if str(v) == cell]
        if not match:
            raise ValueError(cell)
        return match[0]
    return int(cell) if isinstance(dimension, Interval) and dimension.integer else float(cell)


def _dimensions(spec: Spec) -> dict[str, Any]:
    """Each key's range, choice or distribution, in the spec's order."""
    return {**spec.ranges, **(spec.distributions or {})}


def _optional_number(cell: str) -> float | None:
    return None if cell == "" else float(cell)


def _evaluation(cells: dict[str, str], margin_columns: list[str], spec: Spec) -> Evaluation:
    def column(key: str, parse, expected: str):
        try:
            return parse(cells[key])
        except ValueError:
            raise EvaluationsError(f"column '{key}': expected {expected}, got {cells[key]!r}") from None

    return Evaluation(
        search=column("search", int, "an integer"),
        method=cells["method"],
        evaluation=column("evaluation", int, "an integer"),
        run_id=cells["run_id"],
        values={
            k: column(k, lambda text, d=d: _typed_value(text, d), "a value of the spec's space")
            for k, d in _dimensions(spec).items()
        },
        outcome=cells["outcome"],
        passed=cells["passed"] == "True",
        objective=column("objective", _optional_number, "a number or blank"),
        margins={k: column(k, _optional_number, "a number or blank") for k in margin_columns},
        explanation=cells["explanation"],
        seed=column("seed", int, "an integer"),
        command=cells["command"],
        log_density=column("log_density", _optional_number, "a number") if "log_density" in cells else None,
        failure=cells["failure"] == "True" if "failure" in cells else None,
    )


def read_evaluations(path: Path, spec: Spec) -> list[Evaluation]:
    """evaluations.csv's rows as the Evaluations written (values typed by ``spec``, the search's,
    as falsify.json holds it; a blank objective or margin is None: the run errored, or has no such
    margin); an empty file (a search before its first evaluation) is none. EvaluationsError
    naming the file, and the row, where it is not one."""
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            table, header = list(reader), reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise EvaluationsError(f"{path}: expected a CSV table ({exc})") from None
    if not table and Path(path).stat().st_size == 0:
        return []
    missing = [k for k in (*WHERE_COLUMNS, *spec.keys, *RESULT_COLUMNS) if k not in header]
    if missing:
        raise EvaluationsError(f"{path}: expected the column(s) {', '.join(dict.fromkeys(missing))}")
    # the margins: the columns csv_row writes between the objective and the explanation
    margin_columns = header[header.index("objective") + 1 : header.index("explanation")]
    rows = []
    for i, cells in enumerate(table, 1):
        if None in cells or None in cells.values():
            raise EvaluationsError(f"{path}: row {i}: expected one field per column of the header")
        try:
            rows.append(_evaluation(cells, margin_columns, spec))
        except ValueError as exc:  # pydantic's ValidationError among them (a negative search)
            raise EvaluationsError(f"{path}: row {i}: {exc}") from None
    return rows
