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
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from .batch import RUNS, _blank, _failure_reason, _record_failure, execute_run, finished_runs
from .outputs import write_atomic
from .scenario import ScenarioError, load_scenario
from .sweep import Choice, Sweep, Uniform, _check_keys, read_toml_model, scenario_of, toml_value
from .sweep import RunSpec as Run
from .verdict.requirements import MARGIN_NAMES

METHODS = ("cmaes", "random")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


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


class Values(_Model):
    """A choice among values."""

    values: list[Any] = Field(min_length=1)


Dimension = Annotated[Interval | Values, Field(union_mode="left_to_right")]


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
            elif dim.integer:
                out[key] = int(round(dim.low + xi * (dim.high - dim.low)))
            else:
                out[key] = float(dim.low + xi * (dim.high - dim.low))
        return out

    def as_sweep(self) -> Sweep:
        """The space as a sweep: its keys checked by the sweep's rules, its runs on the same executors."""
        random = {}
        for key, dim in self.space.items():
            if isinstance(dim, Values):
                random[key] = Choice(dist="choice", values=dim.values)
            elif dim.integer:
                random[key] = Choice(dist="choice", values=[int(dim.low), int(dim.high)])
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
    folder = resources.files("harness") / "specs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_spec(spec: str, overrides: dict | None = None) -> tuple[Spec, str, str]:
    """(spec, its source label, the scenario spec its runs load); ScenarioError on bad input."""
    parsed, source, base = read_toml_model(spec, "specs", "spec", Spec, overrides)
    scenario_spec = scenario_of(parsed.scenario, base, source)
    sweep = parsed.as_sweep()
    try:
        _check_keys(sweep, scenario_spec, source)
    except ScenarioError as exc:  # the sweep's labels say random.KEY: here it is space.KEY
        raise ScenarioError(
            source, exc.key.replace("random.", "space.", 1) if exc.key else None, exc.message
        ) from None
    return parsed, source, scenario_spec


# -- methods -------------------------------------------------------------------------------


class RandomSearch:
    """Uniform random search in the unit box: the baseline."""

    def __init__(self, dim: int, seed: int, batch: int):
        self.rng, self.dim, self.batch = np.random.default_rng(seed), dim, batch

    def ask(self) -> list[np.ndarray]:
        return [self.rng.uniform(0.0, 1.0, self.dim) for _ in range(self.batch)]

    def tell(self, xs, ys) -> None:
        pass


class CmaSearch:
    """CMA-ES (the `cma` package) in the unit box, from a random start."""

    def __init__(self, dim: int, seed: int, population: int | None, step_size: float):
        import cma

        x0 = np.random.default_rng(seed).uniform(0.2, 0.8, max(dim, 2))
        options = {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9, "CMA_stds": None}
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


class Executor:
    """Runs batches of runs on local processes (one pebble pool for the whole search) or on a
    Dask cluster, each a normal run folder; a crash or a hang is a failed run."""

    def __init__(self, out: Path, spec: Spec, workers: int, scheduler: str | None):
        self.out, self.spec, self.scheduler = out, spec, scheduler
        self.unwritten: dict = {}
        if scheduler:
            from .batch import connect_scheduler

            self.client = connect_scheduler(scheduler)
        else:
            from pebble import ProcessPool

            self.pool = ProcessPool(max_workers=min(workers, spec.budget))  # a batch never exceeds the budget

    def run(self, runs: list[Run]) -> list[dict]:
        sp = self.spec
        if self.scheduler:
            futures = [
                self.client.submit(
                    execute_run,
                    r,
                    str(self.out.resolve()),
                    sp.traces,
                    sp.timeout_s,
                    key=f"{sp.name}-{r.run_id}",
                    pure=False,
                )
                for r in runs
            ]
        else:
            futures = [
                self.pool.schedule(
                    execute_run, args=(r, str(self.out), sp.traces, None), timeout=sp.timeout_s
                )
                for r in runs
            ]
        out = []
        for r, future in zip(runs, futures):
            try:
                out.append(future.result())
            except Exception as exc:
                out.append(_record_failure(self.out, r, *_failure_reason(exc, sp.timeout_s), self.unwritten))
        return out

    def close(self, cancel: bool = False) -> None:
        """Shut the executor down; ``cancel`` stops the runs in flight (an interrupted search)."""
        if self.scheduler:
            self.client.close()
        else:
            self.pool.stop() if cancel else self.pool.close()
            self.pool.join()


def run_seed(spec_seed: int, search: int, evaluation: int) -> int:
    return int(np.random.SeedSequence([spec_seed, search, evaluation, 7]).generate_state(1)[0] % 2**31)


def objective_of(summary: dict, objective: str) -> float:
    """The margin minimised; a run without margins (an error) counts as -inf: it failed."""
    value = (summary.get("robustness") or {}).get(objective)
    if value is None:
        return -math.inf if not summary.get("passed") else math.inf
    return float(value)


@dataclass
class SearchResult:
    search: int
    method: str
    seed: int
    rows: list[dict]

    @property
    def first_falsified_at(self) -> int | None:
        return next((r["evaluation"] for r in self.rows if r["objective"] < 0.0), None)

    @property
    def best(self) -> dict | None:
        return min(self.rows, key=lambda r: r["objective"]) if self.rows else None


def search(
    spec: Spec,
    scenario_spec: str,
    executor: Executor,
    method_name: str,
    index: int,
    done: dict[str, dict],
    minimise: bool,
    workers: int,
    on_row=None,
) -> SearchResult:
    """One search: ask, evaluate (or read back from ``done``), tell, until falsified or the budget."""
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
                    run_seed(spec.seed, index, k),
                    index,
                    k,
                    values,
                )
            )
        todo = [r for r in runs if r.run_id not in done]
        fresh = dict(zip((r.run_id for r in todo), executor.run(todo))) if todo else {}
        ys = []
        for r in runs:
            summary = done.get(r.run_id) or fresh[r.run_id]
            row = _row(spec, r, summary, method_name)
            result.rows.append(row)
            ys.append(row["objective"] if math.isfinite(row["objective"]) else -1e6)
            if on_row is not None:
                on_row(row)
        method.tell(xs, ys)
        if not minimise and result.first_falsified_at is not None:
            break
    return result


def _row(spec: Spec, run: Run, s: dict, method: str) -> dict:
    margins = s.get("robustness") or {}
    return {
        "search": run.point,
        "method": method,
        "evaluation": run.sample,
        "run_id": run.run_id,
        **{k: run.values[k] for k in spec.keys},
        "outcome": s["outcome"],
        "passed": s["passed"],
        "objective": objective_of(s, spec.objective),
        **{k: _blank(margins.get(k)) for k in MARGIN_NAMES},
        "explanation": s.get("explanation", ""),
        "seed": run.seed,
        "command": run.command,
    }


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
    if "obstacles" in data and not data["obstacles"]:
        lines.insert(3, "obstacles = []")
    for key, items in arrays:
        for item in items:
            lines += ["", f"[[{key}]]", *(f"{k} = {toml_value(v)}" for k, v in item.items() if v is not None)]
    return "\n".join(lines) + "\n"


def write_outputs(
    out: Path, spec: Spec, scenario_spec: str, results: list[SearchResult], repeat: bool
) -> dict:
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
    best = min((r for res in results for r in res.rows), key=lambda r: r["objective"], default=None)
    falsified = best is not None and best["objective"] < 0.0
    report = {
        "name": spec.name,
        "spec": spec.model_dump(mode="json"),
        "scenario_spec": scenario_spec,
        "method": spec.method,
        "objective": spec.objective,
        "budget": spec.budget,
        "falsified": falsified,
        "evaluations": len(first.rows),
        "first_falsified_at": first.first_falsified_at,
        "best": None
        if best is None
        else {
            "robustness": best["objective"] if math.isfinite(best["objective"]) else None,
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
                "first_falsified_at": r.first_falsified_at,
                "best_robustness": r.best["objective"]
                if r.best and math.isfinite(r.best["objective"])
                else None,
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


def _check_resume(out: Path, spec: Spec) -> None:
    previous = out / "falsify.json"
    if not previous.is_file():
        return
    try:
        old = json.loads(previous.read_text())["spec"]
    except (ValueError, KeyError, OSError):
        return
    new = spec.model_dump(mode="json")
    changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if changed:
        raise ScenarioError(
            str(out),
            None,
            f"--resume with a changed spec ({', '.join(changed)} differ); restore it or choose another --out",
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
    done = finished_runs(out)
    if done and not resume:
        raise FileExistsError(
            f"{out} holds {len(done)} finished runs; pass --resume to continue that search or choose another --out"
        )
    if resume:
        _check_resume(out, spec)
    out.mkdir(parents=True, exist_ok=True)
    for stale in (out / RUNS).glob(".tmp-*") if (out / RUNS).is_dir() else ():
        shutil.rmtree(stale, ignore_errors=True)
    write_outputs(
        out, spec, scenario_spec, [SearchResult(0, spec.method, spec.seed, [])], False
    )  # the spec, for --resume
    workers = workers or os.cpu_count() or 1
    plan = [(spec.method, k) for k in range(repeat)]
    if repeat > 1 and spec.method != "random":
        plan += [("random", k) for k in range(repeat)]
    bar = _progress(spec.budget * len(plan))
    best = math.inf

    def on_row(row):
        nonlocal best
        best = min(best, row["objective"])
        bar.set_postfix(best=f"{best:.3g}", refresh=False)
        bar.update(1)

    results: list[SearchResult] = []
    executor = Executor(out, spec, workers, scheduler)
    started = time.time()
    try:
        for method, k in plan:
            results.append(search(spec, scenario_spec, executor, method, k, done, minimise, workers, on_row))
    except BaseException:
        executor.close(cancel=True)
        raise
    finally:
        bar.close()
    executor.close()
    report = write_outputs(out, spec, scenario_spec, results, repeat > 1)
    report["time_taken_s"] = time.time() - started
    return report


def _progress(total: int):
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="run",
        dynamic_ncols=True,
        file=sys.stderr,
        disable=not sys.stderr.isatty() and os.environ.get("HARNESS_PROGRESS") != "1",
    )
