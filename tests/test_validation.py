"""``harness validate`` as data, with no simulation: the default plan, the named checks and the
exit status they give, and the printed lines of a result (harness/validation*.py)."""

from pathlib import Path
from types import SimpleNamespace

import pytest
from hand_summaries import hand_summary

from harness.campaign.records import CampaignRecord, PointRecord
from harness.campaign.sweep import Sweep
from harness.tools.campaign_text import campaign_lines, short
from harness.validation.plan import (
    HELD_OUT_GEOMETRIES,
    Check,
    ScenarioRuns,
    Status,
    ValidationPlan,
    ValidationResult,
    default_plan,
    exit_status,
    run_checks,
)
from harness.validation.text import result_lines
from harness.verdict.readiness import Readiness, readiness
from harness.verdict.summary import RunSummary, error_summary

pytestmark = pytest.mark.unit


def summary(controller="nmpc", plant="jsbsim", outcome="reached", passed=True, **extra) -> RunSummary:
    return hand_summary(controller, plant, outcome, passed, **extra)


def runs(scenario, plant, nmpc=None):
    return ScenarioRuns(scenario, plant, {"nmpc": nmpc or summary(plant=plant), "pid": summary("pid", plant)})


def point(controller: str, runs: int, errored: int, success_rate: float, ci95) -> PointRecord:
    return PointRecord(
        point=0, plant="pointmass", controller=controller, values={"wind.speed_mps": 10.0}, runs=runs,
        errored=errored, success_rate=success_rate, success_ci95=ci95, outcomes={}, min_separation_m={},
        max_abs_los_deg={}, control_effort={}, robustness={},
    )  # fmt: skip


CAMPAIGN = CampaignRecord(
    name="tiny",
    sweep=Sweep(name="tiny", grid={"wind.speed_mps": [10.0]}),
    version="0",
    time_taken_s=12.4,
    runs_finished=4,
    runs_failed=1,
    points=[point("nmpc", 2, 0, 0.5, (0.1, 0.9)), point("pid", 2, 2, 0.0, (0.0, 0.0))],
)


def test_the_quick_plan_flies_the_paper_scenario_and_no_campaign_unless_one_is_named():
    plan = default_plan(quick=True)
    assert plan.scenarios == ("paper",) and plan.sweep is None
    assert plan.plants == ("pointmass", "jsbsim") and plan.laws == ("nmpc", "pid")
    assert plan.rendered_camera and plan.out == Path("reports/latest") and plan.overrides == ()
    named = default_plan(True, "my.toml", ["nmpc.threat=collision-course"], "o")
    assert named.sweep == "my.toml" and named.overrides == ("nmpc.threat=collision-course",)
    assert named.out == Path("o")


def test_the_full_plan_adds_the_held_out_geometries_and_the_robustness_campaign():
    plan = default_plan(quick=False)
    assert plan.scenarios == ("paper", "mirror", "head-on", "slalom", "heading-off")
    assert plan.scenarios[1:] == HELD_OUT_GEOMETRIES and plan.sweep == "paper-robustness"
    assert default_plan(False, "other").sweep == "other"


@pytest.mark.parametrize(
    "fields, message",
    [
        ({"scenarios": ()}, "scenarios: expected distinct"),
        ({"scenarios": ("paper", "paper")}, "scenarios: expected distinct"),
        ({"scenarios": ("mirror",)}, "rendered_camera: it is judged against paper on jsbsim"),
        ({"scenarios": ("paper",), "plants": ("pointmass",)}, "rendered_camera"),
        ({"scenarios": ("paper",), "plants": ("x-plane",)}, "plants: expected some of"),
        ({"scenarios": ("paper",), "baseline": "nmpc"}, "law, baseline: expected two of"),
    ],
)
def test_a_plan_that_cannot_be_judged_is_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        ValidationPlan(**fields)


def test_a_plan_is_frozen():
    with pytest.raises(AttributeError):
        default_plan(True).scenarios = ("mirror",)


@pytest.mark.parametrize(
    "statuses, status",
    [
        ((Status.PASSED, Status.PASSED), 0),
        ((Status.PASSED, Status.FAILED), 1),
        ((Status.ERROR, Status.FAILED), 1),  # a failure is a finding whatever the errors
        ((Status.PASSED, Status.ERROR), 3),  # a harness error, never the law's failure
        ((), 3),  # nothing judged proves nothing
    ],
)
def test_the_exit_status_follows_the_checks(statuses, status):
    checks = tuple(Check(f"c{i}", s) for i, s in enumerate(statuses))
    assert exit_status(checks) == status


def test_each_run_of_the_law_the_campaign_and_the_reports_are_named_checks(tmp_path):
    html = tmp_path / "report.html"
    html.write_text("<html/>")
    errored = summary(plant="jsbsim", outcome="error", passed=False)
    flown = (runs("paper", "pointmass"), runs("paper", "jsbsim", errored), runs("paper-rendered", "jsbsim"))
    pid_failed = summary("pid", "pointmass", "collision", passed=False)
    checks = run_checks("nmpc", flown, CAMPAIGN, [pid_failed], [(html, None)])
    assert [(c.name, c.status) for c in checks] == [
        ("paper/pointmass/nmpc", Status.PASSED),
        ("paper/jsbsim/nmpc", Status.ERROR),  # counted apart, not as the law's failure
        ("rendered camera", Status.PASSED),
        ("campaign tiny", Status.PASSED),  # the baseline's failure is not the law's
        ("reports written", Status.PASSED),
    ]
    assert exit_status(checks) == 3
    nmpc_failed = summary("nmpc", "pointmass", "collision", passed=False)
    checks = run_checks("nmpc", flown[:1], CAMPAIGN, [nmpc_failed], [(tmp_path / "missing.html", None)])
    assert [c.status for c in checks] == [Status.PASSED, Status.FAILED, Status.ERROR]
    assert checks[1].detail == "1 of 1 runs fail a requirement, 0 errored"
    assert exit_status(checks) == 1


def test_a_result_prints_as_validate_prints_it(tmp_path):
    plan = default_plan(True, "tiny.toml", out=tmp_path)
    rendered = summary(
        perception={"pixel_error_px_median": 0.5, "pixel_error_px_p95": None, "swaps": 0, "merges": 1}
    )
    flown = (runs("paper", "pointmass"), runs("paper", "jsbsim"), runs("paper-rendered", "jsbsim", rendered))
    verdict = Readiness(False, ("VERDICT: NMPC NOT READY: 1 of 4 runs fail a requirement.", "  detail"))
    reports = (
        (tmp_path / "report" / "report.html", tmp_path / "report" / "report.pdf"),
        (tmp_path / "p.html", None),
    )
    result = ValidationResult(plan, flown, (("paper", 3.21),), CAMPAIGN, reports, verdict)
    lines = result_lines(result)
    assert lines[0].split() == ["scenario", "plant", "ctrl", "outcome", "min", "sep", "[m]", "max", "LOS", "[deg]", "effort", "saturated", "solve", "p99", "[ms]", "overall", "passed"]  # fmt: skip
    assert lines[1].split() == ["paper", "pointmass", "nmpc", "reached", "12.3", "11.0", "2.00", "12.5%", "3.25", "0.50", "True"]  # fmt: skip
    assert lines[3] == f"{'':<15} control effort NMPC / PID = 0.5000 (paper, its scenario: 0.5334)"
    assert lines[10].startswith(
        "paper on JSBSim, rendered camera against geometric: min separation 12.3 vs 12.3 m"
    )
    assert lines[10].endswith("detection error median 0.500 px, p95 - px, 0 identity swaps, 1 merged frames")
    assert lines[11] == "paper: NMPC on JSBSim deviates from its point-mass trajectory by at most 3.2 m"
    assert lines[12] == "campaign 'tiny': 4 runs, 1 failed a requirement, 12 s"
    assert lines[13] == f"  {'wind.speed_mps=10':<40} nmpc  success  50.0 % [10, 90] of 2"  # no plant column
    assert lines[14] == f"  {'wind.speed_mps=10':<40} pid   no run flew (2 errored)"
    assert lines[15:18] == [
        f"outputs in {tmp_path}",
        f"report: {tmp_path / 'report' / 'report.html'} (and report.pdf)",
        f"report: {tmp_path / 'p.html'} (no PDF: see above)",
    ]
    assert lines[18] == "the PID is the paper's baseline: reported above, not required to pass"
    assert lines[19:] == list(verdict.lines)  # the verdict is the end of the output


def test_batch_prints_the_campaign_with_its_source_its_plants_and_the_values_as_written():
    lines = campaign_lines(CAMPAIGN, "sweeps/tiny.toml")
    assert lines[0] == "campaign 'tiny' (sweeps/tiny.toml): 4 runs, 1 failed a requirement, 12 s"
    assert lines[1] == f"  {'wind.speed_mps=10.0':<40} pointmass nmpc  success  50.0 % [10, 90] of 2"
    assert short(10.0) == "10" and short(True) == "True" and short("x") == "x"


def test_runs_that_errored_make_the_verdict_inconclusive_and_blame_no_requirement():
    campaign = CampaignRecord(
        name="c",
        sweep=Sweep(name="c", grid={"wind.speed_mps": [1.0]}),
        version="0",
        runs_finished=3,
        runs_failed=1,
        points=[],
    )
    at = {"point": 0, "values": {"wind.speed_mps": 1.0}}
    hung = [
        error_summary("paper", "pointmass", "nmpc", 0, "error here", 1.0).model_copy(update={"run_id": f"r{i}", **at})
        for i in range(2)
    ]  # fmt: skip
    reached = summary(plant="pointmass")
    verdict = readiness("nmpc", {"paper on pointmass": reached}, campaign, hung)
    assert not verdict.ready and verdict.inconclusive
    assert verdict.lines[0].startswith("VERDICT: NMPC NOT READY (inconclusive): 2 of 3 runs errored (harness")
    text = "\n".join(verdict.lines)
    assert "collision avoidance" not in text and "fails" not in text
    assert "r0: error here" in text
    collided = summary(plant="pointmass", outcome="collision", passed=False, run_id="c0", **at)
    verdict = readiness("nmpc", {"paper on pointmass": reached}, campaign, [*hung, collided])
    assert not verdict.ready and not verdict.inconclusive
    assert verdict.lines[0] == (
        "VERDICT: NMPC NOT READY: 1 of 2 runs fail a requirement (and 2 runs errored: harness errors, not the law's)."
    )
    assert "1 of 1 runs fail collision avoidance" in verdict.lines[1]


def test_validate_tells_each_line_as_soon_as_it_is_known_and_in_the_order_it_prints(tmp_path, monkeypatch):
    """run_validation(on_line=...) on one core: the table's rows of a scenario are told before
    the next one flies, the campaign's before its report is built, and all of them are
    result_lines(result). (On more cores the scenarios fly in parallel and each is told as soon
    as it and those before it have finished.)"""
    import numpy as np

    import harness.report
    import harness.validation.campaign as validation_campaign
    import harness.validation.plan as validation

    told, told_when = [], {}
    path = {k: np.zeros(3) for k in ("t_s", "x_m", "y_m", "z_m")}

    def fly(plan, name, scenario, plant):
        told_when[(name, plant)] = len(told)
        return runs(name, plant), path

    def build_report(source, out):
        told_when[f"report {source.name}"] = len(told)
        return out / "report.html", None

    monkeypatch.setattr(validation, "_fly", fly)
    monkeypatch.setattr(validation.os, "cpu_count", lambda: 1)
    monkeypatch.setattr(harness.report, "build_report", build_report)
    prepared = SimpleNamespace(sweep=CAMPAIGN.sweep)
    monkeypatch.setattr(validation_campaign, "prepare_campaign", lambda sweep, settings, out: prepared)
    monkeypatch.setattr(validation_campaign, "fly_campaign", lambda prepared: (CAMPAIGN, []))
    dossier = (tmp_path / "report" / "validation.html", None)
    monkeypatch.setattr(validation, "write_dossier", lambda result, scenarios, runs: dossier)
    result = validation.run_validation(default_plan(True, "tiny.toml", out=tmp_path), on_line=told.append)
    assert told == result_lines(result)
    assert result.reports[0] == dossier and f"report: {dossier[0]} (no PDF: see above)" in told
    assert told_when == {  # the header, then 3 lines of each scenario before the next flies
        ("paper", "pointmass"): 1,
        ("paper", "jsbsim"): 4,
        ("paper-rendered", "jsbsim"): 7,
        "report paper": 12,  # the rendered line and the deviation told first
        "report campaign": 15,  # after the campaign's 3 lines
    }
