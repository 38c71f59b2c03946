"""``harness falsify``: search for the conditions where the law fails (DESIGN.md,
"Robustness and falsification"; CONTRACTS.md, "Additions").

    spec (space of scenario keys, objective margin, budget, method)
      -> a search: candidates in the unit box, asked in batches from the method
         (CMA-ES through `cma`, or uniform random search), mapped to key values
      -> each candidate a normal run folder (DIR/runs/<run_id>, its seed and repeat
         command), evaluated in parallel on local processes or a Dask cluster
      -> the objective (a robustness margin, < 0: falsified) told back to the method
      -> stop at the first falsifying case (or go on to the budget: --minimise)
      -> evaluations.csv, falsify.json, falsifying.toml
    --repeat K: K searches of the method and K of random search, the same budget,
    compared by falsification rate and runs to the first falsifying case.

A search is deterministic given its seed and the margins it is told, so
``--resume`` replays it: a candidate whose run is on disk is read back, not
run again.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from harness.campaign import fields
from harness.campaign.rundirs import RUNS, clear_partial_runs, finished_runs
from harness.campaign.runtime import (
    RunOptions,
    connect_scheduler,
    open_executor,
    progress,
    refuse_unless_resuming,
    resolved_scenario,
    scenario_changed,
)
from harness.campaign.sweep import (
    Choice,
    Sweep,
    Uniform,
    check_keys,
    read_toml_model,
    scenario_of,
    toml_value,
)
from harness.campaign.sweep import RunSpec as Run
from harness.config.scenario import ScenarioError, describe_error, load_scenario
from harness.sim.outputs import write_atomic
from harness.verdict.requirements import MARGIN_NAMES
from harness.verdict.summary import RunSummary

METHODS = ("cmaes", "random")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class Interval(_Model):
    """A continuous (or, with ``integer = true``, integer) range of a key."""

    low: float
    high: float
    integer: bool = False

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"expected low < high, got low = {self.low:g}, high = {self.high:g}")
        return self

    def at(self, x: float) -> float | int:
        """The value at a fraction x of the range (an integer key: rounded, as searched)."""
        value = self.low + x * (self.high - self.low)
        return int(round(value)) if self.integer else float(value)

    def corners(self, angle: bool) -> list[float | int]:
        """The values where a placement's extremes can lie: the ends (as searched), and for an
        angle the quarter turns between them (a cosine's or sine's extremes)."""
        inner = [90.0 * k for k in range(math.ceil(self.low / 90.0), math.floor(self.high / 90.0) + 1)]
        return list(dict.fromkeys([self.at(0.0), *(inner if angle else []), self.at(1.0)]))


class Values(_Model):
    """A choice among values."""

    values: list[Any]

    @field_validator("values")
    @classmethod
    def _not_empty(cls, values):
        if not values:
            raise ValueError("the list of values is empty: give at least one")
        return values


def _dimension_kind(data: Any) -> str | None:
    """A range or a choice, told by its keys: the error is the one of what the user meant."""
    if isinstance(data, (Interval, Values)):
        return type(data).__name__
    if isinstance(data, dict):
        return "Values" if "values" in data else "Interval"
    return None


Dimension = Annotated[
    Annotated[Interval, Tag("Interval")] | Annotated[Values, Tag("Values")],
    Discriminator(
        _dimension_kind,
        custom_error_type="dimension",
        custom_error_message="expected a range {low = ..., high = ...} or a choice {values = [...]}",
    ),
]


class Spec(_Model):
    name: str = Field(
        "falsify", pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,52}$", description="also a folder name"
    )
    scenario: str = "paper"
    plant: Literal["pointmass", "jsbsim"] = "jsbsim"
    controller: Literal["nmpc", "pid"] = "nmpc"
    budget: int = Field(60, gt=0, le=100000, description="runs per search")
    method: Literal["cmaes", "random"] = "cmaes"
    objective: Literal[MARGIN_NAMES] = "overall"
    seed: int = Field(0, ge=0)
    population: int | None = Field(None, ge=2, le=1000, description="CMA-ES; default 4 + 3 ln(dim)")
    # 0.3 of the unit box: the first generation spreads over most of the space
    step_size: float = Field(0.3, gt=0.0, le=1.0, description="CMA-ES's initial sigma, of the unit box")
    timeout_s: float = Field(300.0, gt=0.0, description="wall-clock limit of one run")
    traces: bool = True
    space: dict[str, Dimension] = Field(min_length=1)

    @property
    def keys(self) -> list[str]:
        return list(self.space)

    @property
    def searched(self) -> list[str]:
        """The keys the search moves: a choice of one value is a key held fixed."""
        return [k for k, d in self.space.items() if not (isinstance(d, Values) and len(d.values) == 1)]

    def values_at(self, x: np.ndarray) -> dict[str, Any]:
        """Key values of a point of the unit box over ``searched`` (integers rounded, choices by
        interval), and the fixed keys' values."""
        out = {k: d.values[0] for k, d in self.space.items() if k not in self.searched}
        for xi, key in zip(np.clip(x, 0.0, 1.0), self.searched):
            dim = self.space[key]
            if isinstance(dim, Values):
                out[key] = dim.values[min(int(xi * len(dim.values)), len(dim.values) - 1)]
            else:
                out[key] = dim.at(float(xi))
        return out

    def as_sweep(self) -> Sweep:
        """The space as a sweep: its keys checked by the sweep's rules, its runs on the same executors."""
        random = {}
        for key, dim in self.space.items():
            if isinstance(dim, Values):
                random[key] = Choice(dist="choice", values=dim.values)
            elif dim.integer:  # the values the search produces: its ends rounded
                random[key] = Choice(dist="choice", values=[dim.at(0.0), dim.at(1.0)])
            else:
                random[key] = Uniform(dist="uniform", low=dim.low, high=dim.high)
        return Sweep(
            name=self.name,
            scenario=self.scenario,
            seed=self.seed,
            plants=[self.plant],
            controllers=[self.controller],
            timeout_s=self.timeout_s,
            traces=self.traces,
            random=random,
        )


# -- loading -------------------------------------------------------------------------------


def builtin_specs() -> list[str]:
    folder = resources.files("harness.falsify") / "specs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_spec(spec: str, overrides: dict | None = None) -> tuple[Spec, str, str]:
    """(spec, its source label, the scenario spec its runs load); ScenarioError on bad input.
    ``overrides``: the command's flags (--budget, ...) by key, None where not given."""
    parsed, source, base = read_toml_model(spec, "harness.falsify", "specs", "spec", Spec)
    parsed = _with_flags(parsed, overrides or {})
    scenario_spec = scenario_of(parsed.scenario, base, source)
    sweep = parsed.as_sweep()
    try:
        check_keys(sweep, scenario_spec, source)
    except ScenarioError as exc:  # the sweep's labels say random.KEY: here it is space.KEY
        raise ScenarioError(
            source, exc.key.replace("random.", "space.", 1) if exc.key else None, exc.message
        ) from None
    _check_objective_applies(parsed, scenario_spec, source)
    _check_placements(parsed, scenario_spec, source)
    return parsed, source, scenario_spec


PLACEMENT_KEYS = ("uav.position_m", "uav.airspeed_mps", "destination.position_m")  # encounter_motion's inputs


def _placement_keys(spec: Spec, scenario_spec: str) -> list[str]:
    """The searched keys that move an encounter's intruder, where there is one."""
    keys = [k for k in spec.keys if ".encounter." in k or k.startswith(PLACEMENT_KEYS)]
    has_encounter = any(".encounter." in k for k in keys) or any(
        o.encounter is not None for o in load_scenario(scenario_spec).obstacles
    )
    return keys if has_encounter else []


def _check_placements(spec: Spec, scenario_spec: str, source: str) -> None:
    """An intruder's position follows from several keys at once (its speed times its time, ...):
    each bound alone can be valid while a combination places it out of range. Every combination
    of the placement keys' corners must load, so no run errors once the search has started."""
    keys = _placement_keys(spec, scenario_spec)
    if len(keys) < 2:
        return  # one key's ends are checked with the others (check_keys)
    dims = [spec.space[k] for k in keys]
    choices = [
        d.values if isinstance(d, Values) else d.corners(k.endswith("_deg")) for k, d in zip(keys, dims)
    ]
    for combo in itertools.product(*choices):
        try:
            load_scenario(scenario_spec, tuple(f"{k}={toml_value(v)}" for k, v in zip(keys, combo)))
        except ScenarioError as exc:
            at = ", ".join(f"{k} = {toml_value(v)}" for k, v in zip(keys, combo))
            why = f"{exc.key}: {exc.message}" if exc.key else exc.message
            raise ScenarioError(
                source,
                " and ".join(f"space.{k}" for k in keys),
                f"at {at} the scenario is refused ({why}); narrow these bounds",
            ) from None


def _with_flags(spec: Spec, flags: dict) -> Spec:
    """The spec with the flags' values; a bad one is blamed on its flag, not on the file."""
    given = {k: v for k, v in flags.items() if v is not None}
    try:
        return Spec.model_validate({**spec.model_dump(), **given})
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ScenarioError(f"--{err['loc'][0]}", None, describe_error(err)) from None


def _check_objective_applies(spec: Spec, scenario_spec: str, source: str) -> None:
    """no_collision_m has no value without obstacles: every run's objective would be missing."""
    if spec.objective != "no_collision_m" or any(k.split(".")[0] == "obstacles" for k in spec.keys):
        return
    if not load_scenario(scenario_spec).obstacles:
        raise ScenarioError(
            source,
            "objective",
            f"no_collision_m needs obstacles, and the scenario '{spec.scenario}' has none: "
            "choose another objective",
        )


# -- methods -------------------------------------------------------------------------------


class RandomSearch:
    """Uniform random search in the unit box: the baseline."""

    def __init__(self, dim: int, seed: int, batch: int):
        self.rng, self.dim, self.batch = np.random.default_rng(seed), dim, batch

    def ask(self) -> list[np.ndarray]:
        return [self.rng.uniform(0.0, 1.0, self.dim) for _ in range(self.batch)]

    def tell(self, xs, ys) -> None:
        pass


def cma_seed(seed: int) -> int:
    """cma's own seed, from any search seed >= 0: cma takes [1, 2**32 - 1] (0 means the clock)."""
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0]) % (2**32 - 1) + 1


class CmaSearch:
    """CMA-ES (the `cma` package) in the unit box, from a random start."""

    def __init__(self, dim: int, seed: int, population: int | None, step_size: float):
        import cma

        x0 = np.random.default_rng(seed).uniform(0.2, 0.8, max(dim, 2))
        options = {"bounds": [0.0, 1.0], "seed": cma_seed(seed), "verbose": -9, "CMA_stds": None}
        if population:
            options["popsize"] = population
        self.dim = dim
        self.es = cma.CMAEvolutionStrategy(x0, step_size, options)  # cma needs 2 dimensions: pad

    def ask(self) -> list[np.ndarray]:
        self._asked = self.es.ask()
        return [np.asarray(x[: self.dim]) for x in self._asked]

    def tell(self, xs, ys) -> None:
        if len(ys) == len(self._asked):  # a generation cut short by the budget ends the search anyway
            self.es.tell(self._asked, [float(y) for y in ys])


def make_method(name: str, dim: int, seed: int, spec: Spec, workers: int):
    if name == "cmaes":
        return CmaSearch(dim, seed, spec.population, spec.step_size)
    return RandomSearch(dim, seed, max(2 * workers, 4))


# -- execution -----------------------------------------------------------------------------


def open_search_executor(out: Path, spec: Spec, workers: int, scheduler: str | None):
    """The campaign runtime for a search: one pool (or client) for all its batches, of no more
    processes than the budget (a batch never exceeds it); a scheduler that does not answer:
    SchedulerError, before anything is written."""
    client = connect_scheduler(scheduler) if scheduler else None
    options = RunOptions(out, spec.name, spec.traces, spec.timeout_s)
    return open_executor(options, min(workers, spec.budget), client)


def run_batch(executor, runs: list[Run]) -> dict[str, RunSummary]:
    """The summaries of a batch of runs, by id, once all have finished."""
    return {s.run_id: s for s in executor.run(runs)}


def run_seed(spec_seed: int, search: int, evaluation: int) -> int:
    return int(np.random.SeedSequence([spec_seed, search, evaluation, 7]).generate_state(1)[0] % 2**31)


def run_seed_of(values: dict, spec_seed: int, search: int, evaluation: int) -> int:
    """A searched `seed` key is the run's seed (as a sweep's is); else one derived from the spec's."""
    return int(values["seed"]) if "seed" in values else run_seed(spec_seed, search, evaluation)


def objective_of(summary: RunSummary, objective: str) -> float | None:
    """The margin minimised, or None where the run has none: a run that errored (it never flew)
    is no counterexample, and its objective is missing, not -inf."""
    if fields.errored(summary):
        return None
    value = fields.margin(summary, objective)
    return None if value is None else float(value)


def scored(rows: list[dict]) -> list[dict]:
    """The rows with an objective: the runs that flew."""
    return [r for r in rows if r["objective"] is not None]


def told(ys: list[float | None]) -> list[float] | None:
    """The values told to the method: a missing one as the generation's median (as cma itself
    would, without its warning), so it neither attracts nor repels the search; None where the
    whole generation is missing (nothing to learn from it)."""
    known = [y for y in ys if y is not None]
    if not known:
        return None
    median = float(np.median(known))
    return [median if y is None else y for y in ys]


@dataclass
class SearchResult:
    search: int
    method: str
    seed: int
    rows: list[dict]

    @property
    def first_falsified_at(self) -> int | None:
        return next((r["evaluation"] for r in scored(self.rows) if r["objective"] < 0.0), None)

    @property
    def best(self) -> dict | None:
        return min(scored(self.rows), key=lambda r: r["objective"], default=None)

    @property
    def errors(self) -> int:
        return len(self.rows) - len(scored(self.rows))


def search(
    spec: Spec,
    scenario_spec: str,
    executor,
    method_name: str,
    index: int,
    done: dict[str, dict],
    minimise: bool,
    workers: int,
    on_row=None,
    on_batch=None,
) -> SearchResult:
    """One search: ask, evaluate (or read back from ``done``), tell, until falsified or the budget;
    ``on_batch(result so far)`` after each batch."""
    seed = spec.seed + index
    method = make_method(method_name, len(spec.searched), seed, spec, workers)
    result = SearchResult(index, method_name, seed, [])
    while len(result.rows) < spec.budget:
        xs = method.ask()[: spec.budget - len(result.rows)]
        runs = []
        for x in xs:
            k = len(result.rows) + len(runs) + 1
            values = spec.values_at(x)
            run_id = f"{method_name}-s{index:02d}-e{k:04d}"
            runs.append(
                Run(
                    run_id,
                    scenario_spec,
                    spec.plant,
                    spec.controller,
                    run_seed_of(values, spec.seed, index, k),
                    index,
                    k,
                    values,
                )
            )
        for r in runs:
            if r.run_id in done:
                _check_read_back(executor.options.out, r, done[r.run_id])
        fresh = run_batch(executor, [r for r in runs if r.run_id not in done])
        ys = []
        for r in runs:
            summary = done.get(r.run_id) or fresh[r.run_id]
            row = _row(spec, r, summary, method_name)
            result.rows.append(row)
            ys.append(row["objective"])
            if on_row is not None:
                on_row(row)
        if (values := told(ys)) is not None:
            method.tell(xs, values)
        if on_batch is not None:
            on_batch(result)
        if not minimise and result.first_falsified_at is not None:
            break
    return result


def _row(spec: Spec, run: Run, s: RunSummary, method: str) -> dict:
    """evaluations.csv's row: where the run sits, its values, its result."""
    where = {"search": run.point, "method": method, "evaluation": run.sample, "run_id": run.run_id}
    result = {
        "outcome": fields.outcome(s),
        "passed": s.passed,
        "objective": objective_of(s, spec.objective),
        **{k: fields.blank(fields.margin(s, k)) for k in MARGIN_NAMES},
        "explanation": s.explanation,
        "seed": run.seed,
        "command": run.command,
    }
    values, columns = {k: run.values[k] for k in spec.keys}, {**where, **result}
    clash = [k for k in values if k in columns and columns[k] != values[k]]
    if clash:  # a column written twice keeps one value: never lose the other silently
        raise ValueError(f"space key(s) {clash} hold other values than evaluations.csv's columns")
    return {**where, **values, **result}


# -- outputs -------------------------------------------------------------------------------


def _stats(results: list[SearchResult]) -> dict:
    firsts = [r.first_falsified_at for r in results if r.first_falsified_at is not None]
    return {
        "searches": len(results),
        "falsified": len(firsts),
        "falsification_rate": len(firsts) / len(results) if results else 0.0,
        "median_runs_to_falsify": float(np.median(firsts)) if firsts else None,
        "mean_runs_to_falsify": float(np.mean(firsts)) if firsts else None,
    }


def falsifying_toml(spec: Spec, scenario_spec: str, row: dict) -> str:
    """A scenario file with every key written out (the searched ones at the falsifying values)
    and the run's seed: `harness run` repeats it alone."""
    overrides = tuple(f"{k}={toml_value(row[k])}" for k in spec.keys)
    scenario = load_scenario(scenario_spec, overrides, int(row["seed"]))
    data = scenario.model_dump(mode="json")
    data["name"] = f"{spec.name}-falsifying"[:64]
    lines = [
        f"# {spec.name}: {row['outcome']} at evaluation {row['evaluation']} of search {row['search']} "
        f"({row['method']}); {spec.objective} = {row['objective']:.6g}",
        f"# repeat: harness run THIS_FILE --plant {spec.plant} --controller {spec.controller}",
        *(f"# {k} = {toml_value(row[k])}" for k in spec.keys),
    ]
    tables, arrays = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            arrays.append((key, value))
        elif value is not None:
            lines.append(f"{key} = {toml_value(value)}")
    for key, table in tables:
        lines += ["", f"[{key}]", *(f"{k} = {toml_value(v)}" for k, v in table.items() if v is not None)]
    for key, items in arrays:
        for item in items:
            lines += ["", f"[[{key}]]", *(f"{k} = {toml_value(v)}" for k, v in item.items() if v is not None)]
    return "\n".join(lines) + "\n"


def write_outputs(
    out: Path, spec: Spec, scenario_spec: str, results: list[SearchResult], repeat: bool, complete: bool
) -> dict:
    """evaluations.csv, falsify.json and (falsified) falsifying.toml; ``complete``: every search
    ran to its end (written False at the start and after each batch, so an interrupted search's
    outputs say so and hold what it ran)."""
    rows = [r for res in results for r in res.rows]
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    write_atomic(out / "evaluations.csv", buf.getvalue())
    mine = [r for r in results if r.method == spec.method]
    first = mine[0] if mine else results[0]
    # a counterexample is one whichever search found it (random's, with --repeat, too)
    best = min(scored(rows), key=lambda r: r["objective"], default=None)
    falsified = best is not None and best["objective"] < 0.0
    report = {
        "name": spec.name,
        "spec": spec.model_dump(mode="json"),
        "scenario_spec": scenario_spec,
        "scenario": resolved_scenario(scenario_spec),  # its content, compared on --resume
        "method": spec.method,
        "objective": spec.objective,
        "budget": spec.budget,
        "falsified": falsified,
        "complete": complete,
        "evaluations": len(first.rows),
        "errors": sum(r.errors for r in results),  # runs that never flew, in every search
        "first_falsified_at": first.first_falsified_at,
        "best": None
        if best is None
        else {
            "robustness": best["objective"],
            "values": {k: best[k] for k in spec.keys},
            "outcome": best["outcome"],
            "explanation": best["explanation"],
            "run_id": best["run_id"],
        },
        "searches": [
            {
                "search": r.search,
                "method": r.method,
                "seed": r.seed,
                "falsified": r.first_falsified_at is not None,
                "evaluations": len(r.rows),
                "errors": r.errors,
                "first_falsified_at": r.first_falsified_at,
                "best_robustness": r.best["objective"] if r.best else None,
            }
            for r in results
        ],
        "repeat": {
            m: _stats([r for r in results if r.method == m]) for m in dict.fromkeys(r.method for r in results)
        }
        if repeat
        else None,
    }
    write_atomic(out / "falsify.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
    target = out / "falsifying.toml"
    if falsified:
        write_atomic(target, falsifying_toml(spec, scenario_spec, best))
    else:
        target.unlink(missing_ok=True)
    return report


# -- the command ---------------------------------------------------------------------------


OTHER_KINDS = {"campaign.json": "a batch campaign", "summary.json": "a run", "verdict.json": "a validate"}


def _check_folder_kind(out: Path) -> None:
    """A falsify folder only: runs of a campaign (or a run's own files) must not mix with a search's."""
    for marker, kind in OTHER_KINDS.items():
        if (out / marker).is_file():
            raise ScenarioError(
                str(out), None, f"is {kind} folder ({marker}), not a search's: choose another --out"
            )


def _previous_report(out: Path, runs: int) -> dict | None:
    """falsify.json of the search being resumed; refused where runs are on disk without a readable one."""
    path = out / "falsify.json"
    try:
        old = json.loads(path.read_text())
    except FileNotFoundError:
        old = None
    except (OSError, ValueError) as exc:
        old = exc
    if isinstance(old, dict) and isinstance(old.get("spec"), dict):
        return old
    if runs:
        what = "no falsify.json" if old is None else "an unreadable falsify.json"
        raise ScenarioError(
            str(out),
            None,
            f"holds {runs} finished runs but {what}: which search they belong to is unknown; choose another --out",
        )
    return None


def _check_resume(out: Path, spec: Spec, scenario_spec: str, runs: int) -> None:
    """Refuse to resume a search whose spec or scenario (its content) has changed."""
    old = _previous_report(out, runs)
    if old is None:
        return
    new = spec.model_dump(mode="json")
    changed = sorted(k for k in set(old["spec"]) | set(new) if old["spec"].get(k) != new.get(k))
    if scenario_changed(old.get("scenario"), scenario_spec):
        changed.append("scenario (its content)")
    if changed:
        raise ScenarioError(
            str(out),
            None,
            f"--resume with a changed spec ({', '.join(changed)} differ); restore it or choose another --out",
        )


def _check_read_back(out: Path, run: Run, summary: RunSummary) -> None:
    """A run read back on --resume must be the one the search asks for: same values, seed, plant
    and controller (a folder tampered with, or mixed, is refused rather than trusted)."""
    asked = json.loads(json.dumps({"values": run.values, "seed": run.seed, "plant": run.plant,
                                   "controller": run.controller}))  # fmt: skip
    flown = {k: getattr(summary, k) for k in asked}
    if flown != asked:
        differ = ", ".join(k for k in asked if flown[k] != asked[k])
        raise ScenarioError(
            str(out / RUNS / run.run_id / "summary.json"),
            None,
            f"was flown with another {differ} than the search asks on --resume; choose another --out",
        )


def falsify(
    spec: Spec,
    scenario_spec: str,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    repeat: int = 1,
    minimise: bool = False,
) -> dict:
    out = Path(out)
    _check_folder_kind(out)
    done = finished_runs(out)
    if done:
        _previous_report(out, len(done))  # runs without their search's falsify.json: not resumable
    refuse_unless_resuming(out, len(done), resume, "continue that search")
    if resume:
        _check_resume(out, spec, scenario_spec, len(done))
    workers = workers or os.cpu_count() or 1
    executor = open_search_executor(out, spec, workers, scheduler)  # no scheduler: nothing written
    plan = [(spec.method, k) for k in range(repeat)]
    if repeat > 1 and spec.method != "random":
        plan += [("random", k) for k in range(repeat)]
    bar = progress(spec.budget * len(plan))
    best = math.inf

    def on_row(row):
        nonlocal best
        if row["objective"] is not None:
            best = min(best, row["objective"])
        bar.set_postfix(best=f"{best:.3g}", refresh=False)
        bar.update(1)

    results: list[SearchResult] = []

    def on_batch(current):
        write_outputs(out, spec, scenario_spec, [*results, current], repeat > 1, complete=False)

    started = time.time()
    try:
        out.mkdir(parents=True, exist_ok=True)
        clear_partial_runs(out)
        write_outputs(
            out, spec, scenario_spec, [SearchResult(0, spec.method, spec.seed, [])], False, complete=False
        )  # the spec, for --resume
        for method, k in plan:
            results.append(
                search(spec, scenario_spec, executor, method, k, done, minimise, workers, on_row, on_batch)
            )
    except BaseException:
        executor.close(cancel=True)
        raise
    finally:
        bar.close()
    executor.close()
    report = write_outputs(out, spec, scenario_spec, results, repeat > 1, complete=True)
    report["time_taken_s"] = time.time() - started
    return report
