"""``harness falsify``: search for the conditions where the law fails (docs/guide/falsify.md).
The search loop only: the spec is spec.py's, the optimisers optimisers.py's, the records
records.py's, and the runs fly on the campaign runtime (harness/campaign/runtime.py), as a
batch campaign's do.

    spec (space of scenario keys, objective margin, budget, method)
      -> a search: candidates in the unit box, asked in batches from the optimiser
         (the portfolio: a quasi-random design, then CMA-ES through `cma` on each
         requirement's margin in turn; CMA-ES alone; uniform random search), mapped to key values
      -> each candidate a normal run folder (DIR/runs/<run_id>, its seed and repeat
         command), evaluated in parallel on local processes or a Dask cluster
      -> the objective (a robustness margin, < 0: falsified) told back to the method, with
         each requirement's normalised margin (objectives_of) for the portfolio to follow
      -> stop at the first falsifying case (or go on to the budget: --minimise)
      -> evaluations.csv, falsify.json, falsifying.toml
    objective most-likely (a spec with [distributions]): the objective is minus the run's
    log-density where it fails, a penalty above every failure's where it passes
    (harness/falsify/most_likely.py); always to the budget; the best run is the densest
    failure, and falsifying.toml repeats it.
    --repeat K: K searches of the method and K of random search, the same budget,
    compared by falsification rate and runs to the first falsifying case.

A search is deterministic given its seed and the margins it is told, so
``--resume`` replays it: a candidate whose run is on disk is read back, not
run again.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.campaign import fields
from harness.campaign.repeat import repeat_toml
from harness.campaign.rundirs import check_read_back, clear_partial_runs, finished_runs
from harness.campaign.runtime import (
    RunOptions,
    changed_keys,
    connect_scheduler,
    open_executor,
    progress,
    refuse_unless_resuming,
    resolved_scenario,
    scenario_changed,
)
from harness.campaign.sweep import RunSpec as Run
from harness.campaign.sweep import toml_value
from harness.config.loading import ScenarioError
from harness.falsify.most_likely import objective_of_run
from harness.falsify.optimisers import make_optimiser
from harness.falsify.records import (
    BestJson,
    Evaluation,
    FalsifyJson,
    PhaseJson,
    SearchJson,
    StatsJson,
    evaluations_csv,
    falsify_json,
    read_falsify,
)
from harness.falsify.spec import Spec, builtin_specs, load_spec
from harness.sim.outputs import write_atomic
from harness.verdict.requirements import BY_MARGIN, MARGIN_NAMES
from harness.verdict.summary import RunSummary

__all__ = ["Spec", "builtin_specs", "load_spec", "run_falsify"]  # the command line's, and scripts'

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
    if summary.errored:
        return None
    value = fields.margin(summary, objective)
    return None if value is None else float(value)


def objectives_of(spec: Spec, row: Evaluation) -> dict[str, float | None]:
    """What a portfolio follows at a run: with ``objective = "overall"``, each requirement's
    margin over its scale (the terms of overall, each < 0 exactly where its requirement fails;
    input_bounds_mps2 only where negative, as overall counts it) and overall itself; with
    another objective (or most-likely), that objective alone."""
    if spec.most_likely or spec.objective != "overall":
        return {spec.objective: row.objective}
    scaled = {}
    for name, requirement in BY_MARGIN.items():
        value = row.margins.get(name)
        keep = value is not None and (name != "input_bounds_mps2" or value < 0.0)
        scaled[name] = value / requirement.scale if keep else None
    return {**scaled, "overall": row.objective}


def scored(rows: list[Evaluation]) -> list[Evaluation]:
    """The evaluations with an objective: the runs that flew."""
    return [r for r in rows if r.objective is not None]


def told(ys: list[float | None]) -> list[float] | None:
    """The values told to the optimiser: a missing one as the generation's median (as cma itself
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
    rows: list[Evaluation]
    phases: list[PhaseJson] | None = None  # the portfolio's

    @property
    def first_falsified_at(self) -> int | None:
        return next((r.evaluation for r in self.rows if r.falsifying), None)

    @property
    def best(self) -> Evaluation | None:
        return min(scored(self.rows), key=lambda r: r.objective, default=None)

    @property
    def errors(self) -> int:
        return len(self.rows) - len(scored(self.rows))


def candidate_runs(spec: Spec, scenario_spec: str, method: str, index: int, first: int, points) -> list[Run]:
    """The runs of a batch of points of the unit box; `first`: the evaluation number of the first."""
    runs = []
    for k, x in enumerate(points, first):
        values = spec.values_at(x)
        seed = run_seed_of(values, spec.seed, index, k)
        runs.append(
            Run(
                f"{method}-s{index:02d}-e{k:04d}",
                scenario_spec,
                spec.plant,
                spec.controller,
                seed,
                index,
                k,
                values,
            )
        )
    return runs


def search(
    spec: Spec,
    scenario_spec: str,
    executor,
    method_name: str,
    index: int,
    done: dict[str, RunSummary],
    minimise: bool,
    workers: int,
    on_row=None,
    on_batch=None,
) -> SearchResult:
    """One search: ask, evaluate (or read back from ``done``), tell, until falsified or the budget;
    ``on_row(evaluation)`` after each run, ``on_batch(result so far)`` after each batch."""
    seed = spec.seed + index
    optimiser = make_optimiser(
        method_name, len(spec.searched), seed, spec.population, spec.step_size, workers, spec.budget
    )
    result = SearchResult(index, method_name, seed, [])
    bound = spec.density_bound() if spec.most_likely else None
    while len(result.rows) < spec.budget:
        xs = optimiser.ask(spec.budget - len(result.rows))
        runs = candidate_runs(spec, scenario_spec, method_name, index, len(result.rows) + 1, xs)
        for r in runs:
            if r.run_id in done:
                check_read_back(executor.options.out, r, done[r.run_id], "the search")
        flown = {**done, **run_batch(executor, [r for r in runs if r.run_id not in done])}
        ys, objectives = [], []
        for r in runs:
            row = evaluation_of(spec, r, flown[r.run_id], method_name, bound)
            result.rows.append(row)
            ys.append(row.objective)
            objectives.append(objectives_of(spec, row))
            if on_row is not None:
                on_row(row)
        if (values := told(ys)) is not None:
            optimiser.tell(xs, values, objectives)
        result.phases = phases_of(optimiser)
        if on_batch is not None:
            on_batch(result)
        if not minimise and not spec.most_likely and result.first_falsified_at is not None:
            break  # most-likely: a first failure is not the densest; on to the budget
    return result


def phases_of(optimiser) -> list[PhaseJson] | None:
    phases = getattr(optimiser, "phases", None)
    if phases is None:
        return None
    return [
        PhaseJson(phase=p.kind, first=p.first, objective=p.objective, population=p.population) for p in phases
    ]


def evaluation_of(spec: Spec, run: Run, s: RunSummary, method: str, bound: float | None = None) -> Evaluation:
    """A run as its search records it: where it sits, its values, its result (with
    [distributions], its log-density; most-likely: whether it fails, and the objective of
    harness/falsify/most_likely.py, ``bound`` the spec's density_bound, computed if not given)."""
    log_density = spec.log_density(run.values)
    failure = None
    objective = objective_of(s, spec.objective) if not spec.most_likely else None
    if spec.most_likely:
        bound = spec.density_bound() if bound is None else bound
        objective, failure = objective_of_run(spec, s, log_density, bound)
    return Evaluation(
        search=run.point,
        method=method,
        evaluation=run.sample,
        run_id=run.run_id,
        values={k: run.values[k] for k in spec.keys},
        outcome=s.outcome.value,
        passed=s.passed,
        objective=objective,
        margins={k: fields.margin(s, k) for k in MARGIN_NAMES},
        explanation=s.explanation,
        seed=run.seed,
        command=run.command,
        log_density=log_density,
        failure=failure,
    )


# -- outputs -------------------------------------------------------------------------------


def _stats(results: list[SearchResult]) -> StatsJson:
    firsts = [r.first_falsified_at for r in results if r.first_falsified_at is not None]
    return StatsJson(
        searches=len(results),
        falsified=len(firsts),
        falsification_rate=len(firsts) / len(results) if results else 0.0,
        median_runs_to_falsify=float(np.median(firsts)) if firsts else None,
        mean_runs_to_falsify=float(np.mean(firsts)) if firsts else None,
    )


def robustness_of(spec: Spec, row: Evaluation) -> float | None:
    """The margin reported for a run: the objective's (most-likely: the spec's ``margin``)."""
    return row.margins.get(spec.margin) if spec.most_likely else row.objective


def falsifying_toml(spec: Spec, scenario_spec: str, row: Evaluation) -> str:
    """A scenario file with every key written out (the searched ones at the falsifying values)
    and the run's seed: `harness run` repeats it alone. most-likely: the densest failure found,
    in the same file as any search's counterexample (the folder's kind says what it is; its
    header says most likely and gives the log-density)."""
    if spec.most_likely:
        what = (
            f"the most likely failure found, log-density {row.log_density:.6g}; "
            f"{spec.margin} = {robustness_of(spec, row)}"
        )
    else:
        what = f"{spec.objective} = {row.objective:.6g}"
    header = [
        f"{spec.name}: {row.outcome} at evaluation {row.evaluation} of search {row.search} "
        f"({row.method}); {what}",
        f"repeat: harness run THIS_FILE --plant {spec.plant} --controller {spec.controller}",
        *(f"{k} = {toml_value(row.values[k])}" for k in spec.keys),
    ]
    values = {k: row.values[k] for k in spec.keys}
    return repeat_toml(scenario_spec, values, row.seed, f"{spec.name}-falsifying", header)


def _search_record(spec: Spec, r: SearchResult) -> SearchJson:
    return SearchJson(
        search=r.search,
        method=r.method,
        seed=r.seed,
        falsified=r.first_falsified_at is not None,
        evaluations=len(r.rows),
        errors=r.errors,
        first_falsified_at=r.first_falsified_at,
        best_robustness=robustness_of(spec, r.best) if r.best else None,
        best_log_density=r.best.log_density if r.best else None,
        phases=r.phases,
    )


def falsify_record(
    spec: Spec, scenario_spec: str, results: list[SearchResult], repeat: bool, complete: bool
) -> FalsifyJson:
    """falsify.json of the searches so far."""
    rows = [r for res in results for r in res.rows]
    mine = [r for r in results if r.method == spec.method]
    first = mine[0] if mine else results[0]
    # a counterexample is one whichever search found it (random's, with --repeat, too)
    best = min(scored(rows), key=lambda r: r.objective, default=None)
    methods = dict.fromkeys(r.method for r in results)
    return FalsifyJson(
        name=spec.name,
        spec=spec,
        scenario_spec=scenario_spec,
        scenario=resolved_scenario(scenario_spec),
        method=spec.method,
        objective=spec.objective,
        budget=spec.budget,
        falsified=best is not None and best.falsifying,
        complete=complete,
        evaluations=len(first.rows),
        errors=sum(r.errors for r in results),
        first_falsified_at=first.first_falsified_at,
        best=None
        if best is None
        else BestJson(
            robustness=robustness_of(spec, best),
            values=best.values,
            outcome=best.outcome,
            explanation=best.explanation,
            run_id=best.run_id,
            log_density=best.log_density,
            failure=best.failure,
        ),
        searches=[_search_record(spec, r) for r in results],
        repeat={m: _stats([r for r in results if r.method == m]) for m in methods} if repeat else None,
    )


def write_outputs(
    out: Path, spec: Spec, scenario_spec: str, results: list[SearchResult], repeat: bool, complete: bool
) -> FalsifyJson:
    """evaluations.csv, falsify.json and (falsified) falsifying.toml; ``complete``: every search
    ran to its end (written False at the start and after each batch, so an interrupted search's
    outputs say so and hold what it ran)."""
    rows = [r for res in results for r in res.rows]
    write_atomic(out / "evaluations.csv", evaluations_csv(rows))
    record = falsify_record(spec, scenario_spec, results, repeat, complete)
    write_atomic(out / "falsify.json", falsify_json(record))
    target = out / "falsifying.toml"
    if record.falsified:
        best = min(scored(rows), key=lambda r: r.objective)
        write_atomic(target, falsifying_toml(spec, scenario_spec, best))
    else:
        target.unlink(missing_ok=True)
    return record


# -- the command ---------------------------------------------------------------------------


OTHER_KINDS = {"campaign.json": "a batch campaign", "summary.json": "a run", "verdict.json": "a validate"}


def _check_folder_kind(out: Path) -> None:
    """A falsify folder only: runs of a campaign (or a run's own files) must not mix with a search's."""
    for marker, kind in OTHER_KINDS.items():
        if (out / marker).is_file():
            raise ScenarioError(
                str(out), None, f"is {kind} folder ({marker}), not a search's: choose another --out"
            )


def _previous_report(out: Path, runs: int) -> FalsifyJson | None:
    """falsify.json of the search being resumed; refused where runs are on disk without a readable one."""
    try:
        return read_falsify(out / "falsify.json")
    except FileNotFoundError:
        what = "no falsify.json"
    except (OSError, ValueError):
        what = "an unreadable falsify.json"
    if runs:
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
    changed = sorted(changed_keys(old.spec.model_dump(mode="json"), spec.model_dump(mode="json")))
    if scenario_changed(old.scenario, scenario_spec):
        changed.append("scenario (its content)")
    if changed:
        raise ScenarioError(
            str(out),
            None,
            f"--resume with a changed spec ({', '.join(changed)} differ); restore it or choose another --out",
        )


def run_falsify(
    spec: Spec,
    scenario_spec: str,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    repeat: int = 1,
    minimise: bool = False,
) -> FalsifyJson:
    """The searches of a spec on the campaign runtime; their falsify.json."""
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

    def on_row(row: Evaluation):
        nonlocal best
        if row.objective is not None:
            best = min(best, row.objective)
        bar.set_postfix(best=f"{best:.3g}", refresh=False)
        bar.update(1)

    results: list[SearchResult] = []

    def on_batch(current):
        write_outputs(out, spec, scenario_spec, [*results, current], repeat > 1, complete=False)

    with executor:  # an exception (Ctrl-C) stops the runs in flight
        try:
            out.mkdir(parents=True, exist_ok=True)
            clear_partial_runs(out)
            write_outputs(
                out, spec, scenario_spec, [SearchResult(0, spec.method, spec.seed, [])], False, complete=False
            )  # the spec, for --resume
            for method, k in plan:
                results.append(
                    search(
                        spec, scenario_spec, executor, method, k, done, minimise, workers, on_row, on_batch
                    )
                )
        finally:
            bar.close()
    return write_outputs(out, spec, scenario_spec, results, repeat > 1, complete=True)
