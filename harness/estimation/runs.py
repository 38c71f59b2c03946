"""``harness estimate``: the failure probability of a law over an envelope, from runs.

    envelope (marginals over scenario keys, fixed keys, method, budget, failure, score)
      -> the method's driver asks for a batch of values (harness.estimation.driver)
      -> each value a normal run folder, DIR/runs/eNNNNN (its seed and repeat command), flown
         on the campaign runtime (local processes or a Dask cluster)
      -> each run's limit state told back: the score margin, its sign set by the envelope's
         failure rule (below)
      -> mc with a target: the sequential test after every batch, stopping once decided
      -> estimate.json, evaluations.csv, most_likely.toml

The limit state of a run is its ``score`` margin with the sign the requirements give it: a run
that failed a counted requirement is a failure (g <= 0) whatever its score says, one that did
not is not (g > 0), so the estimate counts exactly the requirement failures and the score only
guides the adaptive methods. A run that errored (never flew: a harness error, not the law's)
is told a score far from failure: it is no failure and never guides a chain, it is counted
apart (``errored``), and with any errored run a READY is withheld (exit 3: inconclusive).

A method is deterministic given its seed and the margins it is told, and run ids and seeds
follow from the evaluation's index, so ``--resume`` replays: a run on disk is read back, not
flown again, and the draws and the estimate are those of an uninterrupted estimate. The batch
of a run is fixed by the method and the envelope's ``batch`` (never by the number of workers),
so a Dask cluster and local processes give the same estimate for the same seed.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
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
from harness.campaign.sweep import RunSpec, toml_value
from harness.config.loading import ScenarioError
from harness.sim.outputs import write_atomic
from harness.verdict.requirements import MARGIN_NAMES, REQUIREMENT_NAMES
from harness.verdict.summary import RunSummary

from .api import MonteCarloDriver, make_driver
from .envelope import Envelope
from .monte_carlo import confidence_sequence, mixture_prior, monte_carlo_fields, sequential_decision
from .records import (
    EstimateJson,
    EvaluationRow,
    MostLikely,
    StageRecord,
    estimate_json,
    evaluations_csv,
    read_estimate,
)
from .results import Decision, EstimationResult

TOLD_EPSILON = 1e-9  # the smallest |g| told: a failure at score 0 is still <= 0, a pass > 0
ERRORED_SCORE = 1e6  # an errored run's g: far outside every level, never a failure
DECISIONS = {Decision.READY: "READY", Decision.NOT_READY: "NOT READY", Decision.UNDECIDED: None}
OTHER_KINDS = {
    "campaign.json": "a batch campaign",
    "summary.json": "a run",
    "falsify.json": "a falsify search",
    "verdict.json": "a validate",
}


def limit_state(envelope: Envelope, summary: RunSummary) -> tuple[float, bool]:
    """(g told to the method, whether the run is a failure of the envelope): module docstring."""
    if summary.errored:
        return ERRORED_SCORE, False
    failed = envelope.counts_as_failure(summary.failed_requirements)
    score = fields.margin(summary, envelope.score)
    if score is None:  # no such margin in this run (no obstacle to miss): the sign alone
        return (-TOLD_EPSILON if failed else 1.0), failed
    return (min(score, -TOLD_EPSILON) if failed else max(score, TOLD_EPSILON)), failed


def run_seed(envelope_seed: int, evaluation: int) -> int:
    return int(np.random.SeedSequence([envelope_seed, evaluation, 11]).generate_state(1)[0] % 2**31)


def batch_runs(envelope: Envelope, scenario_spec: str, values: np.ndarray, first: int) -> list[RunSpec]:
    """The runs of a batch of marginal values; ``first``: the evaluation number of its first row."""
    return [
        RunSpec(
            f"e{k:05d}",
            scenario_spec,
            envelope.plant,
            envelope.controller,
            run_seed(envelope.seed, k),
            0,
            k,
            envelope.values_of(row),
        )
        for k, row in enumerate(values, first)
    ]


def driver_of(envelope: Envelope):
    return make_driver(
        envelope.method,
        envelope.marginals(),
        budget=envelope.budget,
        confidence=envelope.confidence,
        seed=envelope.seed,
        **envelope.driver_options(),
    )


# -- the estimate's record -------------------------------------------------------------------


def by_requirement(envelope: Envelope, rows: list[EvaluationRow], probability: float | None) -> dict:
    """P(failing requirement r) for each requirement the envelope counts: P times the weighted
    share of r among the final stage's failing runs (all runs for mc; the last subset level's;
    cross-entropy's fresh final sample), a ratio estimator consistent as the sample grows."""
    names = REQUIREMENT_NAMES if envelope.failure == ["any"] else envelope.failure
    if probability is None:
        return dict.fromkeys(names)
    last = rows[-1].stage if rows else ""
    final = rows if envelope.method == "mc" else [r for r in rows if r.stage == last]
    failing = [r for r in final if r.failed]
    total = sum(r.weight for r in failing)
    if not failing or total == 0:
        return dict.fromkeys(names, 0.0)
    return {
        n: probability * sum(r.weight for r in failing if n in r.failed_requirements) / total for n in names
    }


def stages_of(result: EstimationResult, keys: list[str]) -> list[StageRecord]:
    levels = [
        StageRecord(
            stage=f"level {i}",
            level=lv.threshold,
            conditional_probability=lv.conditional_probability,
            coefficient_of_variation=lv.coefficient_of_variation,
            samples=lv.samples,
        )
        for i, lv in enumerate(result.levels)
    ]
    iterations = [
        StageRecord(
            stage=f"iteration {i}",
            level=it.level,
            effective_sample_size=it.effective_sample_size,
            proposal_mean=dict(zip(keys, it.mean)),
            proposal_std=dict(zip(keys, it.std)),
            samples=it.samples,
        )
        for i, it in enumerate(result.iterations)
    ]
    return levels + iterations


def most_likely_of(rows: list[EvaluationRow], explanations: dict[str, str]) -> MostLikely | None:
    failing = [r for r in rows if r.failed]
    if not failing:
        return None
    best = max(failing, key=lambda r: r.log_density)
    return MostLikely(
        run_id=best.run_id,
        values=best.values,
        log_density=best.log_density,
        outcome=best.outcome,
        failed_requirements=best.failed_requirements,
        explanation=explanations.get(best.run_id),
        command=best.command,
    )


def mc_counts(rows: list[EvaluationRow]) -> tuple[int, int]:
    """(failures, runs that flew): the trials of Monte Carlo and of its sequential test."""
    return sum(1 for r in rows if r.failed), sum(1 for r in rows if r.outcome != "error")


def anytime_interval(envelope: Envelope, failures: int, flown: int) -> tuple[float, float]:
    """The confidence sequence the sequential test decides by (its mixture centred for the
    target, uniform without one): valid at a number of runs that the data chose, which the
    Clopper-Pearson interval is not."""
    prior = mixture_prior(envelope.target) if envelope.target is not None else (1.0, 1.0)
    return confidence_sequence(failures, flown, envelope.confidence, prior) if flown else (0.0, 1.0)


def decision_of(
    envelope: Envelope, result: EstimationResult | None, sequential: Decision | None, errored: int
):
    """READY / NOT READY / None against the target: the sequential test's for mc, the final
    interval's (approximate) for the adaptive methods; no READY with errored runs."""
    if envelope.target is None or result is None:
        return None
    if sequential is not None:
        decision = DECISIONS[sequential]
    elif result.ci_high < envelope.target:
        decision = "READY"
    elif result.ci_low > envelope.target:
        decision = "NOT READY"
    else:
        decision = None
    return None if decision == "READY" and errored else decision


def estimate_record(
    envelope: Envelope,
    scenario_spec: str,
    rows: list[EvaluationRow],
    explanations: dict[str, str],
    result: EstimationResult | None,
    sequential: Decision | None,
    stopped_early: bool,
    wall_time_s: float,
) -> EstimateJson:
    """estimate.json of the runs so far; ``result`` None while the estimate is under way (mc
    shows its running Clopper-Pearson estimate then, the adaptive methods nothing yet)."""
    errored = sum(1 for r in rows if r.outcome == "error")
    failures = sum(1 for r in rows if r.failed)
    anytime = (None, None)
    if envelope.method == "mc":  # over the runs that flew: an errored run is no trial
        flown = len(rows) - errored
        fields_ = monte_carlo_fields(failures, flown, envelope.confidence)
        probability, low, high = fields_["probability"], fields_["ci_low"], fields_["ci_high"]
        ess, cov = float(flown), fields_["coefficient_of_variation"]
        anytime = anytime_interval(envelope, failures, flown)
    elif result is None:
        probability = low = high = ess = cov = None
    else:
        probability, low, high = result.probability, result.ci_low, result.ci_high
        ess, cov = result.effective_sample_size, result.coefficient_of_variation
    return EstimateJson(
        probability=probability,
        ci_low=low,
        ci_high=high,
        confidence=envelope.confidence,
        method=envelope.method,
        evaluations=len(rows),
        effective_sample_size=ess,
        by_requirement=by_requirement(envelope, rows, probability),
        target=envelope.target,
        decision=decision_of(envelope, result, sequential, errored),
        seed=envelope.seed,
        name=envelope.name,
        envelope=envelope,
        scenario_spec=scenario_spec,
        scenario=resolved_scenario(scenario_spec),
        plant=envelope.plant,
        controller=envelope.controller,
        failures=failures,
        errored=errored,
        anytime_ci_low=anytime[0],
        anytime_ci_high=anytime[1],
        coefficient_of_variation=None if cov is None or not math.isfinite(cov) else cov,
        converged=None if result is None else result.converged,
        stopped_early=stopped_early,
        stages=[] if result is None else stages_of(result, envelope.keys),
        most_likely=most_likely_of(rows, explanations),
        complete=result is not None,
        wall_time_s=wall_time_s,
    )


def write_outputs(out: Path, record: EstimateJson, rows: list[EvaluationRow], scenario_spec: str) -> None:
    """estimate.json, evaluations.csv and (a failure seen) most_likely.toml, each whole or absent."""
    write_atomic(out / "evaluations.csv", evaluations_csv(rows, record.envelope.keys))
    write_atomic(out / "estimate.json", estimate_json(record))
    target = out / "most_likely.toml"
    best = record.most_likely
    if best is None:
        target.unlink(missing_ok=True)
        return
    seed = next(r.seed for r in rows if r.run_id == best.run_id)
    values = {**record.envelope.fixed, **best.values}  # the fixed keys too: the run as it flew
    header = [
        f"{record.name}: the most likely failure seen ({best.outcome}; failed "
        f"{', '.join(best.failed_requirements)}), run {best.run_id}, log-density {best.log_density:.6g}",
        f"repeat: harness run THIS_FILE --plant {record.plant} --controller {record.controller}",
        *(f"{k} = {toml_value(v)}" for k, v in best.values.items()),
    ]
    write_atomic(target, repeat_toml(scenario_spec, values, seed, f"{record.name}-most-likely", header))


# -- the command -----------------------------------------------------------------------------


def _check_folder(out: Path, envelope: Envelope, scenario_spec: str, resume: bool) -> dict[str, RunSummary]:
    """The runs already on disk, checked: the folder is an estimate's (or empty), a resume's
    envelope and scenario are unchanged, and runs without estimate.json are not adopted."""
    for marker, kind in OTHER_KINDS.items():
        if (out / marker).is_file():
            raise ScenarioError(
                str(out), None, f"is {kind} folder ({marker}), not an estimate's: choose another --out"
            )
    done = finished_runs(out)
    if done:
        try:
            old = read_estimate(out / "estimate.json")
        except (OSError, ValueError):
            raise ScenarioError(
                str(out), None,
                f"holds {len(done)} finished runs but no readable estimate.json: which estimate they "
                "belong to is unknown; choose another --out",
            ) from None  # fmt: skip
        refuse_unless_resuming(out, len(done), resume, "continue that estimate")
        changed = sorted(changed_keys(old.envelope.model_dump(mode="json"), envelope.model_dump(mode="json")))
        if scenario_changed(old.scenario, scenario_spec):
            changed.append("scenario (its content)")
        if changed:
            raise ScenarioError(
                str(out), None,
                f"--resume with a changed envelope ({', '.join(changed)} differ); restore it or choose another --out",
            )  # fmt: skip
    return done


def run_estimate(
    envelope: Envelope,
    scenario_spec: str,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    on_batch: Callable[[EstimateJson], None] | None = None,
) -> EstimateJson:
    """The estimate of an envelope on the campaign runtime; its estimate.json (module docstring).
    ``on_batch(record so far)`` after each batch."""
    start = time.perf_counter()
    out = Path(out)
    done = _check_folder(out, envelope, scenario_spec, resume)
    driver = driver_of(envelope)
    keys = envelope.keys
    workers = workers or os.cpu_count() or 1
    client = connect_scheduler(scheduler) if scheduler else None  # no scheduler: nothing written
    executor = open_executor(RunOptions(out, envelope.name, envelope.traces, envelope.timeout_s),
                             min(workers, envelope.budget), client)  # fmt: skip
    rows: list[EvaluationRow] = []
    explanations: dict[str, str] = {}  # of the failing runs only: memory stays small
    sequential = None
    stopped_early = False
    bar = progress(envelope.budget)

    def record(result=None):
        return estimate_record(envelope, scenario_spec, rows, explanations, result, sequential, stopped_early,
                               time.perf_counter() - start)  # fmt: skip

    with executor:
        try:
            out.mkdir(parents=True, exist_ok=True)
            clear_partial_runs(out)
            write_outputs(out, record(), rows, scenario_spec)  # the envelope, for --resume
            while (values := driver.ask()) is not None:
                runs = batch_runs(envelope, scenario_spec, values, len(rows) + 1)
                for r in runs:
                    if r.run_id in done:
                        check_read_back(out, r, done[r.run_id], "the estimate")
                todo = [r for r in runs if r.run_id not in done]
                flown = {**{r.run_id: done[r.run_id] for r in runs if r.run_id in done},
                         **{s.run_id: s for s in executor.run(todo)}}  # fmt: skip
                log_density = driver.transform.log_density(values)
                told = []
                for r, weight, density in zip(runs, driver.weights, log_density):
                    s = flown[r.run_id]
                    g, failed = limit_state(envelope, s)
                    told.append(g)
                    if failed:
                        explanations[r.run_id] = s.explanation
                    rows.append(_row(envelope, r, s, driver.stage, weight, density, g, failed, keys))
                driver.tell(told)
                bar.update(len(runs))
                if isinstance(driver, MonteCarloDriver) and envelope.target is not None:
                    sequential = sequential_decision(*mc_counts(rows), envelope.target, envelope.confidence)
                    if sequential is not Decision.UNDECIDED and not driver.done:
                        driver.stop()
                        stopped_early = True
                current = record()
                bar.set_postfix_str(_postfix(current, driver.stage), refresh=False)
                write_outputs(out, current, rows, scenario_spec)
                if on_batch is not None:
                    on_batch(current)
        finally:
            bar.close()
    final = record(driver.result())
    write_outputs(out, final, rows, scenario_spec)
    return final


def _row(envelope, run, summary, stage, weight, density, g, failed, keys) -> EvaluationRow:
    return EvaluationRow(
        evaluation=run.sample,
        run_id=run.run_id,
        stage=stage,
        values={k: run.values[k] for k in keys},
        weight=float(weight),
        log_density=float(density),
        score=fields.margin(summary, envelope.score),
        failed=failed,
        failed_requirements=[] if summary.errored else summary.failed_requirements,
        margins={m: fields.margin(summary, m) for m in MARGIN_NAMES},
        outcome=summary.outcome.value,
        seed=run.seed,
        command=run.command,
    )


def _postfix(record: EstimateJson, stage: str) -> str:
    if record.probability is None:
        return f"{stage}, {record.failures} failures"
    return f"P={record.probability:.3g} [{record.ci_low:.3g}, {record.ci_high:.3g}]"


def exit_status(record: EstimateJson) -> int:
    """0; 1 where a target is given and not met (NOT READY, or undecided within the budget);
    3 where runs errored and nothing else decided against the law (inconclusive)."""
    if record.target is not None and record.decision == "NOT READY":
        return 1
    if record.errored:
        return 3
    return 1 if record.target is not None and record.decision != "READY" else 0
