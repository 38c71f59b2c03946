"""The validation dossier as data: ``verdict.json`` (what was decided, on what evidence, what the
evidence does not cover), written by ``harness validate`` and read again by the validation
report (harness/report/validation.py), so that ``harness report DIR`` rebuilds it alone.

    ValidationResult -> verdict_record -> DIR/verdict.json -> validation_document -> DIR/report/validation.*

Every count names the law it is about: the law under validation (the verdict's numbers, the
same ones) or the reference law flown beside it and not judged.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from harness.validation.plan import RENDERED, RENDERED_SETTING, ValidationPlan, ValidationResult
from harness.verdict.requirements import LABELS, REQUIREMENT_NAMES
from harness.verdict.summary import RunSummary

VERDICT_FILE = "verdict.json"
KIND = "harness validate"  # verdict.json's "kind": what marks a folder as validate's own
# what validate writes in its folder (besides the scenario folders): anything else is not its own
OWN_ENTRIES = (VERDICT_FILE, "campaign", "envelope", "report")


def repeat_command(scenario: str, plant: str, controller: str, settings: tuple[str, ...]) -> str:
    """The command that flies one scenario run of validate again, alone."""
    name, extra = ("paper", (RENDERED_SETTING,)) if scenario == RENDERED else (scenario, ())
    sets = "".join(f" --set {shlex.quote(s)}" for s in (*settings, *extra))
    return f"harness run {name} --plant {plant} --controller {controller}{sets}"


def law_counts(
    law: str, scenario_summaries: list[RunSummary], campaign_runs: list[RunSummary], envelope=None
) -> dict[str, Any]:
    """The runs of one law, as the verdict counts them: ``judged`` (flown: errored runs apart)
    and ``failed`` over the scenario runs and the campaign's runs of that law; the envelope's
    runs apart (the verdict names them apart too)."""
    mine = [s for s in campaign_runs if s.controller == law]
    every = [*scenario_summaries, *mine]
    counts = {
        "scenario_runs": len(scenario_summaries),
        "scenario_failed": sum(s.failed_a_requirement for s in scenario_summaries),
        "campaign_runs": len(mine),
        "campaign_failed": sum(s.failed_a_requirement for s in mine),
        "runs": len(every),
        "errored": sum(s.errored for s in every),
        "failed": sum(s.failed_a_requirement for s in every),
    }
    counts["judged"] = counts["runs"] - counts["errored"]
    if envelope is not None:
        counts.update(envelope_runs=envelope.runs, envelope_failed=envelope.failures)
    return counts


def _wind_words(scenarios, sweep, envelope) -> list[str]:
    """The conditions outside the envelope tested: each swept or drawn key's range, and what no
    run varied (turbulence, gusts)."""
    lines = []
    ranges = {}
    if sweep is not None:
        for key, values in sweep.grid.items():
            numbers = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
            ranges[key] = f"{min(numbers):g} to {max(numbers):g}" if numbers else ", ".join(map(str, values))
        for key, d in sweep.random.items():
            low, high = getattr(d, "low", None), getattr(d, "high", None)
            values = getattr(d, "values", None)
            ranges[key] = (
                f"{low:g} to {high:g}"
                if low is not None and high is not None
                else ", ".join(map(str, values))
                if values
                else d.dist
            )
    if ranges:
        shown = "; ".join(f"{k} {v}" for k, v in ranges.items())
        lines.append(f"conditions outside the campaign's ranges ({shown}) and any key it did not vary")
    if envelope is not None:
        lines.append(f"conditions outside envelope '{envelope.name}' ({envelope.conditions})")
    turbulent = {s.wind.turbulence for s in scenarios} - {"none"}
    varied = [] if sweep is None else [*sweep.grid, *sweep.random]
    drawn = "" if envelope is None else envelope.conditions
    if not turbulent and "wind.turbulence" not in varied and "wind.turbulence" not in drawn:
        lines.append("turbulence and gusts: every scenario run flew in steady air")
    return lines


def not_covered(
    plan: ValidationPlan,
    scenarios: Mapping[str, Any],
    sweep=None,
    envelope=None,
) -> list[str]:
    """What this verdict does not cover, from the run settings: ``scenarios`` are the loaded
    scenarios flown (name -> Scenario, the rendered one under RENDERED), ``sweep`` the campaign's
    sweep (or None), ``envelope`` its EnvelopeEvidence (or None). Each line names the setting
    it follows from; a setting that covers it takes it away."""
    flown = list(scenarios.values())
    lines = []
    if "jsbsim" in plan.plants:
        lines.append(
            "another autopilot: on JSBSim the law's commands go through the harness's own inner loops "
            "([autopilot]), not PX4's or ArduPilot's"
        )
        models = sorted({s.aircraft.model for s in flown})
        lines.append(f"another airframe: JSBSim flew the '{', '.join(models)}' model only")
    else:
        lines.append("a six-degree-of-freedom airframe: every run flew the point-mass model")
    truth = [
        name
        for name, s in scenarios.items()
        if getattr(getattr(s, "navigation", None), "model", "truth") == "truth"
    ]
    if truth:
        which = "every run" if len(truth) == len(flown) else ", ".join(truth)
        lines.append(
            f"navigation errors: {which} gave the controllers the true position, velocity and attitude "
            '(navigation from the truth, navigation.model = "truth")'
        )
    rendered = [s for s in flown if s.camera.model == "rendered"]
    if not rendered:
        lines.append(
            'detection in images: no run rendered the camera (camera.model = "geometric": true image points '
            "plus noise)"
        )
    else:
        scene = getattr(rendered[0], "scene", None)
        terrain = getattr(scene, "terrain", "flat")
        clouds, haze = getattr(scene, "cloud_cover", 0.0), getattr(scene, "haze", 0.0)
        if terrain == "flat" and not clouds and not haze:
            lines.append(
                "a cluttered scene: the rendered camera saw the obstacles against a plain background "
                "(scene: terrain flat, no cloud, no haze)"
            )
        else:
            lines.append(
                f"scenes other than the one rendered (terrain {terrain}, cloud cover {clouds:g}, haze {haze:g})"
            )
        geometric = [name for name, s in scenarios.items() if s.camera.model != "rendered"]
        if geometric:
            lines.append(
                f"detection in images on {', '.join(geometric)}: those runs flew the geometric camera"
            )
    geometries = [name for name in plan.scenarios]
    lines.append(
        f"other encounter geometries: {'one was' if len(geometries) == 1 else f'{len(geometries)} were'} flown "
        f"({', '.join(geometries)})"
        + ("" if sweep is None or "scenario" not in sweep.grid else ", and the campaign's")
    )
    lines += _wind_words(flown, sweep, envelope)
    lines.append("the real aircraft: all evidence is simulation (" + ", ".join(plan.plants) + ")")
    return lines


def _summary_row(scenario: str, plant: str, law: str, role: str, s: RunSummary, settings) -> dict:
    r = s.robustness
    vis = s.visibility
    return {
        "scenario": scenario,
        "plant": plant,
        "law": law,
        "role": role,
        "outcome": str(s.outcome),
        "passed": s.passed,
        "errored": s.errored,
        "failed": [LABELS[k] for k in s.requirements.failed()] if s.failed_a_requirement else [],
        "closest_approach_centre_m": min(s.min_separation_m.values(), default=None),
        "no_collision_surface_margin_m": None if r is None else r.no_collision_m,
        "max_los_deg": None if vis is None else max(vis.max_abs_lat_deg, vis.max_abs_lon_deg),
        "control_effort": s.control_effort,
        "saturated_fraction": None if s.inputs is None else s.inputs.saturated_fraction,
        "solve_p99_ms": None if s.solver is None else s.solver.p99_ms,
        "overall": None if r is None else r.overall,
        "reason": s.reason,
        "explanation": s.explanation,
        "repeat": repeat_command(scenario, plant, law, settings),
    }


def _rel(path, out: Path) -> str:
    path = Path(path)
    try:
        return str(path.relative_to(out))
    except ValueError:
        return str(path)


def verdict_record(result: ValidationResult, scenarios: Mapping[str, Any], campaign_runs=()) -> dict:
    """verdict.json's content (law, settings, ready, verdict, checks, not_covered; docs/guide/validate.md),
    with what a reviewer needs besides: the counts per law, the scenario table, the deviations,
    the failures with their repeat commands, and the reports (paths relative to the folder)."""
    plan, v = result.plan, result.verdict
    out = plan.out
    law_summaries = [r.summaries[plan.law] for r in result.runs]
    base_summaries = [r.summaries[plan.baseline] for r in result.runs]
    by_check = {}
    for r in result.runs:
        name = "rendered camera" if r.scenario == RENDERED else f"{r.scenario}/{r.plant}/{plan.law}"
        by_check[name] = _summary_row(
            r.scenario, r.plant, plan.law, "", r.summaries[plan.law], plan.overrides
        )
    checks = []
    for c in result.checks:
        entry = {"name": c.name, "passed": c.status == "passed", "status": str(c.status), "detail": c.detail}
        row = by_check.get(c.name)
        if row is not None and not row["passed"]:
            entry.update(explanation=row["explanation"] or row["reason"], repeat=row["repeat"])
        checks.append(entry)
    table = []
    for r in result.runs:
        for law, s in r.summaries.items():
            role = "under validation" if law == plan.law else "reference, not judged"
            table.append(_summary_row(r.scenario, r.plant, law, role, s, plan.overrides))
    campaign = None
    if result.campaign is not None:
        c = result.campaign
        failures = [
            {
                "run_id": s.run_id,
                "law": s.controller,
                "values": s.values,
                "outcome": str(s.outcome),
                "failed": [LABELS[k] for k in s.requirements.failed()],
                "explanation": s.explanation,
                "repeat": s.command,
            }
            for s in campaign_runs
            if s.failed_a_requirement
        ]
        campaign = {
            "name": c.name,
            "folder": "campaign",
            "report": "report/report.html",
            "runs": len(campaign_runs),
            "failures": sorted(failures, key=lambda f: (f["law"] != plan.law, f["run_id"] or "")),
        }
    e = result.envelope
    envelope = None
    if e is not None:
        best = e.most_likely
        envelope = {
            "name": e.name,
            "line": e.line,
            "conditions": e.conditions,
            "plant": e.plant,
            "runs": e.runs,
            "failures": e.failures,
            "errored": len(e.errored),
            "probability": e.probability,
            "bound": e.bound,
            "target": e.target,
            "confidence": e.confidence,
            "decision": e.decision,
            "folder": _rel(e.out, out) if e.out else None,
            "most_likely": None
            if best is None
            else {"run_id": best.run_id, "values": best.values, "explanation": best.explanation},
            "repeat": e.repeat,
        }
    return {
        "kind": KIND,
        "law": plan.law,
        "baseline": plan.baseline,
        "settings": list(plan.overrides),
        "ready": v.ready,
        "inconclusive": v.inconclusive,
        "verdict": v.lines[0] if v.lines else "",
        "verdict_lines": list(v.lines),
        "exit_status": result.exit_status,
        "counts": {
            plan.law: {
                "role": "under validation: the verdict's counts",
                **law_counts(plan.law, law_summaries, list(campaign_runs), e),
            },
            plan.baseline: {
                "role": "reference, flown beside it and not judged",
                **law_counts(plan.baseline, base_summaries, list(campaign_runs)),
            },
        },
        "checks": checks,
        "scenarios": table,
        "deviations_m": {name: m for name, m in result.deviations_m},
        "campaign": campaign,
        "envelope": envelope,
        "reports": [
            {"html": _rel(h, out), "pdf": None if p is None else _rel(p, out)} for h, p in result.reports
        ],
        "plan": {
            "scenarios": list(plan.scenarios),
            "plants": list(plan.plants),
            "rendered_camera": plan.rendered_camera,
            "sweep": plan.sweep,
            "envelope": plan.envelope,
        },
        "requirements": list(REQUIREMENT_NAMES),
        "not_covered": not_covered(plan, scenarios, result.campaign.sweep if result.campaign else None, e),
    }


def write_verdict(record: dict, out: Path) -> Path:
    from harness.sim.outputs import write_atomic

    path = Path(out) / VERDICT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(record, indent=2, default=str) + "\n")
    return path


def check_own_folder(out: Path, scenario_names) -> None:
    """validate writes only into a folder that is its own: absent, empty, holding its
    verdict.json, or holding nothing but what it writes (an output of an earlier version);
    anything else is refused (UsageError, exit 2) before anything flies."""
    from harness.tools.exit_codes import UsageError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: expected a folder of harness validate, but it is a file")
    if not out.is_dir():
        return
    entries = list(out.iterdir())
    if (out / VERDICT_FILE).is_file():
        try:
            if json.loads((out / VERDICT_FILE).read_text()).get("kind") == KIND:
                return
        except (OSError, ValueError, AttributeError):
            pass
    own = {*OWN_ENTRIES, *scenario_names, RENDERED}
    foreign = sorted(p.name for p in entries if p.name not in own)
    if foreign:
        raise UsageError(
            f"--out {out}: holds files harness validate did not write ({', '.join(foreign[:3])}"
            f"{', ...' if len(foreign) > 3 else ''}); choose another --out, or an empty folder"
        )
