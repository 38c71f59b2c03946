"""The validation dossier with no simulation: verdict.json's counts are the verdict's,
"what this verdict does not cover" follows the settings, the validation report's first page
carries the verdict line as printed, ``harness report`` knows validate's folder and names what it
expected for a foreign one, and validate refuses a folder that is not its own."""

import json
import re
from types import SimpleNamespace

import pytest
from hand_summaries import hand_summary

from harness.campaign.records import CampaignRecord, PointRecord
from harness.campaign.sweep import Sweep
from harness.config.scenario import load_scenario
from harness.report import ReportInputError, build_report
from harness.report.document import render_html
from harness.report.validation import validation_document
from harness.tools.exit_codes import UsageError
from harness.validation.dossier import check_own_folder, not_covered, verdict_record, write_verdict
from harness.validation.plan import RENDERED, ScenarioRuns, ValidationPlan, ValidationResult, run_checks
from harness.validation.progress import Progress
from harness.verdict.readiness import readiness
from harness.verdict.summary import RunSummary

pytestmark = pytest.mark.unit


def summary(controller="nmpc", plant="jsbsim", outcome="reached", passed=True, **extra) -> RunSummary:
    """hand_summary with, for a failed run, an explanation and failing margins."""
    failing = {} if passed else {
        "explanation": f"{controller} hit obstacle-1 at t = 30 s",
        "robustness": {"no_collision_m": -3.0, "visibility_deg": 19.0, "reached_m": 1.0,
                       "input_bounds_mps2": 0.5, "overall": -0.6},
    }  # fmt: skip
    return hand_summary(controller, plant, outcome, passed, **{**failing, **extra})


def campaign_run(controller: str, passed: bool, k: int) -> RunSummary:
    return summary(
        controller,
        outcome="reached" if passed else "collision",
        passed=passed,
        run_id=f"p000-s{k:04d}-jsbsim-{controller}",
        point=0,
        values={"wind.speed_mps": 2.0},
        command=f"harness run paper --plant jsbsim --controller {controller} --seed {k}",
    )


def _point(controller):
    return PointRecord(
        point=0, plant="jsbsim", controller=controller, values={"wind.speed_mps": 2.0}, runs=3, errored=0,
        success_rate=0.5, success_ci95=(0.1, 0.9), outcomes={}, min_separation_m={}, max_abs_los_deg={},
        control_effort={}, robustness={},
    )  # fmt: skip


CAMPAIGN = CampaignRecord(
    name="tiny",
    sweep=Sweep(name="tiny", grid={"wind.speed_mps": [2.0]}),
    version="0",
    time_taken_s=1.0,
    runs_finished=6,
    runs_failed=3,
    points=[_point("nmpc"), _point("pid")],
)
# NMPC: 1 of 3 campaign runs fails; PID: 2 of 3 (the reference: not in the verdict's count)
CAMPAIGN_RUNS = [campaign_run("nmpc", p, k) for k, p in enumerate((True, True, False))] + [
    campaign_run("pid", p, k) for k, p in enumerate((True, False, False))
]


def result_of(tmp_path, rendered=True, failed_scenario=True) -> tuple[ValidationResult, dict]:
    plan = ValidationPlan(("paper",), tmp_path / "v", rendered_camera=rendered, sweep="tiny")
    paper_jsbsim = summary(outcome="collision", passed=False) if failed_scenario else summary()
    runs = [
        ScenarioRuns(
            "paper", "pointmass", {"nmpc": summary(plant="pointmass"), "pid": summary("pid", "pointmass")}
        ),
        ScenarioRuns("paper", "jsbsim", {"nmpc": paper_jsbsim, "pid": summary("pid")}),
    ]
    scenarios = {"paper": load_scenario("paper")}
    if rendered:
        runs.append(ScenarioRuns(RENDERED, "jsbsim", {"nmpc": summary(), "pid": summary("pid")}))
        scenarios[RENDERED] = load_scenario("paper", ('camera.model="rendered"',))
    labelled = {f"{r.scenario} on {r.plant}": r.summaries["nmpc"] for r in runs}
    verdict = readiness("nmpc", labelled, CAMPAIGN, CAMPAIGN_RUNS)
    html = tmp_path / "r.html"
    html.write_text("<html/>")
    checks = run_checks("nmpc", runs, CAMPAIGN, CAMPAIGN_RUNS, [(html, None)])
    result = ValidationResult(
        plan, tuple(runs), (("paper", 2.4),), CAMPAIGN, ((html, None),), verdict, checks
    )
    return result, scenarios


def test_the_counts_of_verdict_json_are_the_verdict_lines_and_name_their_law(tmp_path):
    result, scenarios = result_of(tmp_path)
    record = verdict_record(result, scenarios, CAMPAIGN_RUNS)
    failed, judged = map(int, re.search(r"(\d+) of (\d+) runs fail", record["verdict"]).groups())
    nmpc, pid = record["counts"]["nmpc"], record["counts"]["pid"]
    # independent count: 3 scenario runs (one fails) + 3 campaign runs of NMPC (one fails)
    assert (failed, judged) == (nmpc["failed"], nmpc["judged"]) == (2, 6)
    assert "under validation" in nmpc["role"] and "not judged" in pid["role"]
    assert (pid["campaign_failed"], pid["campaign_runs"]) == (2, 3)
    assert record["verdict"] == result.verdict.lines[0] and record["ready"] is False
    assert {"law", "settings", "ready", "verdict", "checks", "not_covered"} <= record.keys()


def test_a_failed_check_carries_its_explanation_and_repeat_command(tmp_path):
    result, scenarios = result_of(tmp_path)
    record = verdict_record(result, scenarios, CAMPAIGN_RUNS)
    failed = {c["name"]: c for c in record["checks"] if not c["passed"]}
    assert failed["paper/jsbsim/nmpc"]["explanation"] == "nmpc hit obstacle-1 at t = 30 s"
    assert failed["paper/jsbsim/nmpc"]["repeat"] == "harness run paper --plant jsbsim --controller nmpc"
    ids = [(f["law"], f["run_id"]) for f in record["campaign"]["failures"]]
    assert ids[0] == ("nmpc", "p000-s0002-jsbsim-nmpc")  # the law's failures first, then the reference's
    assert {law for law, _ in ids[1:]} == {"pid"} and len(ids) == 3


def test_what_is_not_covered_follows_the_rendered_camera_setting(tmp_path):
    with_camera = not_covered(*_plan_and_scenarios(tmp_path, True))
    without = not_covered(*_plan_and_scenarios(tmp_path, False))
    assert any(line.startswith("a cluttered scene") for line in with_camera)
    assert not any(line.startswith("detection in images: no run") for line in with_camera)
    assert any(line.startswith("detection in images: no run") for line in without)
    assert not any(line.startswith("a cluttered scene") for line in without)


def _plan_and_scenarios(tmp_path, rendered):
    result, scenarios = result_of(tmp_path, rendered)
    return result.plan, scenarios


def test_the_navigation_line_goes_when_the_controllers_get_a_filters_estimate(tmp_path):
    plan, scenarios = _plan_and_scenarios(tmp_path, False)
    line = "navigation errors"
    assert any(x.startswith(line) for x in not_covered(plan, scenarios))

    def navigated(s, model):  # the [navigation] section, as it will be (getattr: absent today)
        fields = {k: getattr(s, k) for k in ("aircraft", "camera", "wind")}
        return SimpleNamespace(**fields, navigation=SimpleNamespace(model=model))

    truth = {k: navigated(s, "truth") for k, s in scenarios.items()}
    filtered = {k: navigated(s, "filter") for k, s in scenarios.items()}
    assert any(x.startswith(line) for x in not_covered(plan, truth))
    assert not any(x.startswith(line) for x in not_covered(plan, filtered))


def test_the_scene_line_names_a_scene_with_clutter(tmp_path):
    plan, scenarios = _plan_and_scenarios(tmp_path, True)
    ren = scenarios[RENDERED]
    hilly = SimpleNamespace(
        aircraft=ren.aircraft,
        camera=ren.camera,
        wind=ren.wind,
        scene=SimpleNamespace(terrain="hills", cloud_cover=0.5, haze=0.0),
    )
    lines = not_covered(plan, {**scenarios, RENDERED: hilly})
    assert "scenes other than the one rendered (terrain hills, cloud cover 0.5, haze 0)" in lines
    assert not any(x.startswith("a cluttered scene") for x in lines)


def test_the_validation_report_opens_with_the_verdict_line_as_printed(tmp_path):
    result, scenarios = result_of(tmp_path)
    out = result.plan.out
    write_verdict(verdict_record(result, scenarios, CAMPAIGN_RUNS), out)
    page = render_html(validation_document(out))
    header = page[page.index("<header>") : page.index("</header>")]
    assert result.verdict.lines[0] in header  # the title block of page 1
    first_section = page[page.index("</header>") : page.index('<nav class="toc">')]
    for c in result.checks:
        assert c.name in first_section
    assert "What this verdict does not cover" in first_section
    assert "2 of 6" in first_section  # NMPC's count, the verdict's, in the counts table
    assert "harness run paper --plant jsbsim --controller nmpc" in page  # the repeat command


def test_harness_report_rebuilds_a_validate_folder(tmp_path):
    result, scenarios = result_of(tmp_path)
    out = result.plan.out
    write_verdict(verdict_record(result, scenarios, CAMPAIGN_RUNS), out)
    html, _ = build_report(out, out / "report")
    assert html.name == "validation.html" and result.verdict.lines[0] in html.read_text()


def test_a_foreign_folder_names_the_kinds_expected_and_the_nearest_candidates(tmp_path):
    (tmp_path / "a" / "b" / "run").mkdir(parents=True)
    (tmp_path / "a" / "b" / "run" / "summary.json").write_text("{}")
    (tmp_path / "a" / "b" / "c").mkdir()
    with pytest.raises(ReportInputError) as caught:
        build_report(tmp_path / "a", tmp_path / "out")
    message = str(caught.value)
    assert "verdict.json (validate)" in message and "campaign.json (campaign)" in message
    assert f"nearest: {tmp_path / 'a' / 'b'} (run)" in message  # a folder of runs
    assert "\n" not in message and not (tmp_path / "out").exists()


def test_validate_refuses_a_folder_that_is_not_its_own(tmp_path):
    check_own_folder(tmp_path / "absent", ("paper",))
    (tmp_path / "mine" / "paper").mkdir(parents=True)
    (tmp_path / "mine" / "campaign").mkdir()
    check_own_folder(tmp_path / "mine", ("paper",))  # an earlier validate's: no verdict.json yet
    (tmp_path / "mine" / "thesis.tex").write_text("mine, not the harness's")
    with pytest.raises(UsageError, match="thesis.tex"):
        check_own_folder(tmp_path / "mine", ("paper",))
    (tmp_path / "mine" / "verdict.json").write_text(json.dumps({"kind": "harness validate"}))
    check_own_folder(tmp_path / "mine", ("paper",))  # its own verdict.json marks it


def test_progress_off_a_terminal_is_a_line_per_run_from_the_first():
    import io

    stream = io.StringIO()
    bar = Progress(2, stream, bar=False)
    bar.starting("paper on pointmass, nmpc")
    bar.finished()
    bar.starting("paper on pointmass, pid")
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("validate: run 1 of 2: paper on pointmass, nmpc")
    assert lines[1].startswith("validate: run 2 of 2: paper on pointmass, pid")
