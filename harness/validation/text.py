"""A ``ValidationResult`` as the lines ``harness validate`` prints (docs/guide/validate.md quotes them):
the runs' table, the rendered camera against the geometric, each plant's deviation, the
campaign, the outputs and reports, and the verdict last."""

from __future__ import annotations

from harness.tools.campaign_text import campaign_lines, short
from harness.validation.plan import RENDERED, ScenarioRuns, ValidationPlan, ValidationResult
from harness.verdict.readiness import EnvelopeEvidence, Readiness

HEADER = (
    f"{'scenario':<15} {'plant':<9} {'ctrl':<5} {'outcome':<9} {'min sep [m]':>11} {'max LOS [deg]':>13} "
    f"{'effort':>7} {'saturated':>9} {'solve p99 [ms]':>14} {'overall':>7} {'passed':>6}"
)
PAPER_EFFORT_RATIO = 0.5334  # NMPC / PID control effort in the paper, its scenario


def result_lines(result: ValidationResult) -> list[str]:
    """Every line, in the order run_validation tells them as it goes (each part below)."""
    plan = result.plan
    lines = [HEADER]
    for runs in result.runs:
        lines += run_lines(plan, runs)
    lines += comparison_lines(plan, result.runs, result.deviations_m)
    if result.campaign is not None:
        lines += validate_campaign_lines(result.campaign)
    e = result.envelope
    if e is not None:
        lines.append(
            envelope_header(e.name, e.source, e.controller, e.plant, e.budget, e.target, e.confidence)
        )
        lines += envelope_result_lines(e)
    lines += closing_lines(plan, result.reports, result.verdict)
    return lines


def run_lines(plan: ValidationPlan, runs: ScenarioRuns) -> list[str]:
    """One scenario on one plant: a row per law, then the law's effort against the baseline's."""
    lines = [_row(runs.scenario, runs.plant, law, s) for law, s in runs.summaries.items()]
    paper = f" (paper, its scenario: {PAPER_EFFORT_RATIO})" if runs.scenario == "paper" else ""
    lines.append(
        f"{'':<15} control effort {plan.law.upper()} / {plan.baseline.upper()} = "
        f"{effort_ratio(runs.summaries[plan.law], runs.summaries[plan.baseline]):.4f}{paper}"
    )
    return lines


def comparison_lines(plan: ValidationPlan, runs, deviations_m) -> list[str]:
    """Once every scenario has flown: the rendered camera against the geometric, and each
    scenario's JSBSim path against its point-mass one."""
    lines = []
    if plan.rendered_camera:
        law_on = {(r.scenario, r.plant): r.summaries[plan.law] for r in runs}
        lines.append(_rendered_line(law_on[("paper", "jsbsim")], law_on[(RENDERED, "jsbsim")]))
    lines += [
        f"{name}: {plan.law.upper()} on JSBSim deviates from its point-mass trajectory by at most {m:.1f} m"
        for name, m in deviations_m
    ]
    return lines


def validate_campaign_lines(campaign) -> list[str]:
    """The campaign as validate prints it: no plant column, values as short as they read."""
    return campaign_lines(campaign, plant_column=False, show=short)


def envelope_header(
    name: str, source: str, controller: str, plant: str, budget: int, target: float, confidence: float
) -> str:
    """Told before the envelope flies (it takes minutes): what, how many runs at most, and why."""
    return (
        f"envelope '{name}' ({source}): {controller} on {plant}, mc, at most {budget} runs, the sequential "
        f"test stopping once P(failure) <= {target:g} (requirements.max_failure_probability) is decided at "
        f"{100 * confidence:g} %"
    )


def envelope_result_lines(e: EnvelopeEvidence) -> list[str]:
    """The envelope once flown: its runs, failures and errors, its time, and where it is."""
    errored = f", {len(e.errored)} errored" if e.errored else ""
    return [
        f"envelope '{e.name}': {e.runs + len(e.errored)} runs, {e.failures} failed a requirement{errored}, "
        f"{e.wall_time_s:.0f} s; outputs in {e.out} (estimate.json, evaluations.csv, envelope.toml)",
    ]


def closing_lines(plan: ValidationPlan, reports, verdict: Readiness) -> list[str]:
    """Where the outputs and reports are, that the baseline is not judged, and the verdict last."""
    lines = [f"outputs in {plan.out}"]
    lines += [
        f"report: {html}" + (f" (and {pdf.name})" if pdf else " (no PDF: see above)") for html, pdf in reports
    ]
    lines.append(f"the {plan.baseline.upper()} is the paper's baseline: reported above, not required to pass")
    lines += verdict.lines
    return lines


def effort_ratio(law, baseline) -> float:
    return law.control_effort / max(baseline.control_effort, 1e-12)


def _max_los_deg(s) -> float:
    return max(s.visibility.max_abs_lat_deg, s.visibility.max_abs_lon_deg)


def _row(scenario: str, plant: str, law: str, s) -> str:
    return (
        f"{scenario:<15} {plant:<9} {law:<5} {s.outcome:<9} "
        f"{min(s.min_separation_m.values(), default=0):>11.1f} "
        f"{_max_los_deg(s):>13.1f} "
        f"{s.control_effort:>7.2f} {100 * s.inputs.saturated_fraction:>8.1f}% "
        f"{s.solver.p99_ms:>14.2f} {s.robustness.overall:>7.2f} {s.passed!s:>6}"
    )


def _rendered_line(geo, ren) -> str:
    """The law on JSBSim with the rendered camera against the geometric one, and how well the
    rendered camera detected (no detection: no error, '-')."""
    quality = ren.perception or {}
    px = lambda key: "-" if quality.get(key) is None else f"{quality[key]:.3f}"
    return (
        f"paper on JSBSim, rendered camera against geometric: min separation {min(ren.min_separation_m.values()):.1f} "
        f"vs {min(geo.min_separation_m.values()):.1f} m, max LOS {_max_los_deg(ren):.1f} "
        f"vs {_max_los_deg(geo):.1f} deg, effort {ren.control_effort:.2f} "
        f"vs {geo.control_effort:.2f}; detection error median {px('pixel_error_px_median')} px, "
        f"p95 {px('pixel_error_px_p95')} px, {quality.get('swaps')} identity swaps, "
        f"{quality.get('merges')} merged frames"
    )
