"""``harness validate`` as data: a ``ValidationPlan`` says what is flown and judged, and
``run_validation`` returns a ``ValidationResult`` naming each check it passed, failed or could
not judge (a harness error), with the verdict, the reports and the exit status. The CLI only
builds the plan from its flags and prints the result's lines (validation_text.py), each as
run_validation tells it."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path

import numpy as np

from harness.campaign.records import CampaignRecord
from harness.plants.sections import PLANTS
from harness.tools.exit_codes import EXIT_FAILED, EXIT_INTERNAL, EXIT_OK
from harness.verdict.readiness import EnvelopeEvidence, Readiness
from harness.verdict.summary import RunSummary

DEFAULT_OUT = Path("reports/latest")
HELD_OUT_GEOMETRIES = ("mirror", "head-on", "slalom", "heading-off")
DEFAULT_SWEEP = "paper-robustness"
RENDERED = "paper-rendered"  # the paper scenario on JSBSim again, the rendered camera in the loop
RENDERED_SETTING = 'camera.model="rendered"'
LAWS = ("nmpc", "pid")  # closed_loop.CONTROLLERS, without importing the closed loop to plan


@dataclass(frozen=True)
class ValidationPlan:
    """Scenarios x plants x (law, baseline); the rendered-camera check; the campaign (a sweep
    name or file, None for none); the envelope whose P(failure) is bounded (a name or file,
    None for none) and its budget (None: the fewest failure-free runs that show
    requirements.max_failure_probability); the --set settings every run takes; the output folder."""

    scenarios: tuple[str, ...]
    out: Path = DEFAULT_OUT
    plants: tuple[str, ...] = PLANTS
    law: str = "nmpc"  # under validation: the verdict is on it
    baseline: str = "pid"  # flown and reported beside it, not required to pass
    rendered_camera: bool = True
    sweep: str | None = None
    overrides: tuple[str, ...] = ()  # KEY=VALUE, checked where the scenarios load (ScenarioError)
    envelope: str | None = None
    envelope_budget: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "out", Path(self.out))
        for name in ("scenarios", "plants", "overrides"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.scenarios or len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError(f"scenarios: expected distinct names, got {self.scenarios}")
        if not self.plants or not set(self.plants) <= set(PLANTS):
            raise ValueError(f"plants: expected some of {', '.join(PLANTS)}, got {self.plants}")
        if self.law not in LAWS or self.baseline not in LAWS or self.law == self.baseline:
            raise ValueError(f"law, baseline: expected two of {', '.join(LAWS)}")
        if self.rendered_camera and ("paper" not in self.scenarios or "jsbsim" not in self.plants):
            raise ValueError("rendered_camera: it is judged against paper on jsbsim, which the plan lacks")
        if self.envelope_budget is not None and (self.envelope is None or self.envelope_budget < 1):
            raise ValueError(
                f"envelope_budget: expected a positive count with an envelope, got {self.envelope_budget}"
            )

    @property
    def laws(self) -> tuple[str, str]:
        return (self.law, self.baseline)


def default_plan(
    quick: bool,
    sweep: str | None = None,
    overrides: tuple[str, ...] = (),
    out: Path = DEFAULT_OUT,
    envelope: str | None = None,
) -> ValidationPlan:
    """The plan of ``harness validate``: the paper scenario and the held-out geometries on both
    plants, the rendered camera, the paper-robustness campaign and the light-wind envelope;
    --quick flies the paper scenario only, and no campaign or envelope unless one is named."""
    from harness.validation.envelope import DEFAULT_ENVELOPE

    scenarios = ("paper",) if quick else ("paper", *HELD_OUT_GEOMETRIES)
    campaign = sweep or (None if quick else DEFAULT_SWEEP)
    bounded = envelope or (None if quick else DEFAULT_ENVELOPE)
    return ValidationPlan(scenarios, out, sweep=campaign, overrides=tuple(overrides), envelope=bounded)


class Status(StrEnum):
    PASSED = "passed"
    FAILED = "failed"  # a requirement failed: a finding about the law
    ERROR = "error"  # the harness could not judge: no evidence either way


@dataclass(frozen=True)
class Check:
    name: (
        str  # "paper/pointmass/nmpc", "rendered camera", "campaign NAME", "envelope NAME", "reports written"
    )
    status: Status
    detail: str = ""


def exit_status(checks) -> int:
    """1 where a requirement failed (whatever the errors would have shown); else 3 where the
    harness could not judge a check, or none was made; else 0."""
    statuses = {c.status for c in checks}
    if Status.FAILED in statuses:
        return EXIT_FAILED
    return EXIT_INTERNAL if Status.ERROR in statuses or not statuses else EXIT_OK


@dataclass(frozen=True)
class ScenarioRuns:
    """One scenario on one plant: each law's run summary, in the plan's order."""

    scenario: str  # as the table names it: "paper", "mirror", "paper-rendered"
    plant: str
    summaries: dict[str, RunSummary]


@dataclass(frozen=True)
class ValidationResult:
    plan: ValidationPlan
    runs: tuple[ScenarioRuns, ...]
    deviations_m: tuple[tuple[str, float], ...]  # scenario -> the law's JSBSim vs point-mass path
    campaign: CampaignRecord | None
    reports: tuple[tuple[Path, Path | None], ...]  # (HTML, PDF or None)
    verdict: Readiness
    checks: tuple[Check, ...] = field(default=())
    envelope: EnvelopeEvidence | None = None

    @property
    def exit_status(self) -> int:
        return exit_status(self.checks)


def _status(summary: RunSummary) -> Status:
    if summary.errored:
        return Status.ERROR
    return Status.FAILED if summary.failed_a_requirement else Status.PASSED


def run_checks(
    law: str,
    runs,
    campaign: CampaignRecord | None,
    campaign_runs: list[RunSummary],
    reports,
    envelope: EnvelopeEvidence | None = None,
) -> tuple[Check, ...]:
    """The named checks: each scenario run of the law (the rendered camera's by that name), the
    law's runs of the campaign together, the envelope (every run held and its bound U at or
    below the target; errored runs and no failure: not judged), and the reports on disk."""
    checks = []
    for r in runs:
        s = r.summaries[law]
        name = "rendered camera" if r.scenario == RENDERED else f"{r.scenario}/{r.plant}/{law}"
        checks.append(Check(name, _status(s), s.reason))
    if campaign is not None:
        mine = [s for s in campaign_runs if s.controller == law]
        failed = sum(s.failed_a_requirement for s in mine)
        errored = sum(s.errored for s in mine)
        status = Status.FAILED if failed else Status.ERROR if errored else Status.PASSED
        detail = f"{failed} of {len(mine) - errored} runs fail a requirement, {errored} errored"
        checks.append(Check(f"campaign {campaign.name}", status, detail))
    if envelope is not None:
        detail = (
            f"{envelope.failures} of {envelope.runs} runs fail a requirement, {len(envelope.errored)} errored; "
            f"U = {envelope.bound:.3g} against {envelope.target:g}"
        )
        checks.append(Check(f"envelope {envelope.name}", Status(envelope.status), detail))
    missing = [str(html) for html, _ in reports if not Path(html).is_file()]
    checks.append(Check("reports written", Status.ERROR if missing else Status.PASSED, ", ".join(missing)))
    return tuple(checks)


def max_deviation_m(a: dict, b: dict) -> float:
    """Largest distance between two runs' positions at the same times."""
    n = min(len(a["t_s"]), len(b["t_s"]))
    pa = np.column_stack([a[k][:n] for k in ("x_m", "y_m", "z_m")])
    pb = np.column_stack([b[k][:n] for k in ("x_m", "y_m", "z_m")])
    return float(np.max(np.linalg.norm(pa - pb, axis=1))) if n else 0.0


def run_validation(
    plan: ValidationPlan, on_line: Callable[[str], None] | None = None, progress=None
) -> ValidationResult:
    """Every scenario and the campaign loaded with the settings, and bad input refused
    (ScenarioError, UsageError), before anything flies; then the scenario runs and their
    figures, the rendered camera, the reports, the campaign, and the verdict on the law.
    ``on_line``: told each line of result_lines(result) as soon as it is known (validate flies
    for minutes: the CLI prints them as they come)."""
    from harness.config.scenario import load_scenario
    from harness.report import build_report
    from harness.validation.campaign import fly_campaign, prepare_campaign
    from harness.validation.dossier import check_own_folder
    from harness.validation.envelope import fly_envelope, prepare_envelope
    from harness.validation.progress import Progress
    from harness.validation.text import (
        HEADER,
        closing_lines,
        comparison_lines,
        envelope_header,
        envelope_result_lines,
        run_lines,
        validate_campaign_lines,
    )
    from harness.verdict.readiness import readiness

    def tell(lines) -> None:
        if on_line is not None:
            for line in lines:
                on_line(line)

    scenarios = {name: load_scenario(name, plan.overrides) for name in plan.scenarios}
    check_own_folder(plan.out, plan.scenarios)
    prepared = prepare_campaign(plan.sweep, plan.overrides, plan.out / "campaign") if plan.sweep else None
    bounded = (
        prepare_envelope(plan.envelope, plan.law, plan.overrides, plan.out / "envelope", plan.envelope_budget)
        if plan.envelope
        else None
    )
    flown_scenarios = dict(scenarios)
    if plan.rendered_camera:
        flown_scenarios[RENDERED] = load_scenario("paper", (*plan.overrides, RENDERED_SETTING))
    jobs = [(name, scenario, plant) for name, scenario in scenarios.items() for plant in plan.plants]
    if plan.rendered_camera:
        jobs.append((RENDERED, flown_scenarios[RENDERED], "jsbsim"))
    bar = progress or Progress(len(plan.laws) * len(jobs))
    tell([HEADER])
    runs, traces = [], {}
    try:
        for (name, _, plant), (flown, trace) in zip(jobs, _fly_all(plan, jobs, bar)):
            runs.append(flown)
            traces[(name, plant)] = trace
            tell(run_lines(plan, flown))
    finally:
        bar.close()
    deviations = tuple(
        (name, max_deviation_m(traces[(name, "pointmass")], traces[(name, "jsbsim")]))
        for name in plan.scenarios
        if {(name, "pointmass"), (name, "jsbsim")} <= traces.keys()
    )
    tell(comparison_lines(plan, runs, deviations))
    first = plan.scenarios[0]  # the paper scenario in the default plans
    bar.note(f"validate: building the run report of {first} (both plants and laws)")
    reports = [build_report(plan.out / first, plan.out / "report" / first)]
    campaign, campaign_runs = None, []
    if prepared is not None:
        bar.note(f"validate: flying campaign '{prepared.sweep.name}' ({prepared.sweep.run_count} runs)")
        campaign, campaign_runs = fly_campaign(prepared)
        tell(validate_campaign_lines(campaign))
        bar.note("validate: building the campaign report")
        reports.insert(0, build_report(plan.out / "campaign", plan.out / "report"))
    evidence = None
    if bounded is not None:
        e = bounded.envelope
        tell(
            [envelope_header(e.name, bounded.source, e.controller, e.plant, e.budget, e.target, e.confidence)]
        )
        evidence = fly_envelope(bounded)
        tell(envelope_result_lines(evidence))
    scenario_runs = {f"{r.scenario} on {r.plant}": r.summaries[plan.law] for r in runs}
    verdict = readiness(plan.law, scenario_runs, campaign, campaign_runs, plan.overrides, evidence)
    checks = run_checks(plan.law, runs, campaign, campaign_runs, reports, evidence)
    result = ValidationResult(
        plan, tuple(runs), deviations, campaign, tuple(reports), verdict, checks, evidence
    )
    bar.note("validate: writing verdict.json and the validation report")
    dossier = write_dossier(result, flown_scenarios, campaign_runs)
    result = replace(result, reports=(dossier, *result.reports))
    tell(closing_lines(plan, result.reports, verdict))
    return result


def write_dossier(result: ValidationResult, scenarios, campaign_runs) -> tuple[Path, Path | None]:
    """DIR/verdict.json, then the validation report built from it (as ``harness report DIR``)."""
    from harness.report.document import write
    from harness.report.validation import STEM, validation_document
    from harness.validation.dossier import verdict_record, write_verdict

    out = result.plan.out
    write_verdict(verdict_record(result, scenarios, campaign_runs), out)
    return write(validation_document(out), out / "report", STEM)


def _fly_all(plan: ValidationPlan, jobs, bar):
    """Each job (scenario name, scenario, plant) flown by both laws with its figures, on as many
    processes as there are cores (the rendered camera, the longest, first), yielded in the
    jobs' order as soon as it and every job before it have finished."""
    workers = min(len(jobs), os.cpu_count() or 1)
    label = lambda job: f"{job[0]} on {job[2]}, {' and '.join(plan.laws)}"
    if workers <= 1:
        for job in jobs:
            bar.starting(label(job), runs=len(plan.laws))
            yield _fly(plan, *job)
            bar.finished(len(plan.laws))
        return
    # longest first, so that the last to finish is a short one
    order = sorted(range(len(jobs)), key=lambda i: jobs[i][0] != RENDERED)
    done: dict[int, tuple] = {}
    told = 0
    # no more submitted than there are workers: on an error, leaving the pool waits for the runs
    # in flight only
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        inflight: dict = {}
        while order or inflight:
            while order and len(inflight) < workers:
                i = order.pop(0)
                bar.starting(label(jobs[i]), runs=len(plan.laws))
                inflight[pool.submit(_fly, plan, *jobs[i])] = i
            finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
            for future in finished:
                done[inflight.pop(future)] = future.result()
                bar.finished(len(plan.laws))
            while told in done:
                yield done.pop(told)
                told += 1


def _fly(plan: ValidationPlan, name: str, scenario, plant: str) -> tuple[ScenarioRuns, dict]:
    """Each law on one scenario and plant, with their overlaid figures: their summaries, and
    the law's trace (in a worker process: what it returns is pickled back)."""
    from harness.report.figures import write_figures
    from harness.sim.session import RunRequest, fly

    results = {
        law: fly(RunRequest(scenario, plant, law, plan.out / name / f"{plant}-{law}")) for law in plan.laws
    }
    write_figures(scenario, {law: r.trace for law, r in results.items()}, plan.out / name / plant)
    summaries = {law: r.summary for law, r in results.items()}
    return ScenarioRuns(name, plant, summaries), results[plan.law].trace
