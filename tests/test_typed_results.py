"""The verdict and the reports read summaries as models, and only as models: a summary is not
read by key, and a summary's JSON object is no summary to judge."""

import pytest

from harness.campaign.records import CampaignRecord
from harness.campaign.sweep import Sweep
from harness.verdict.readiness import readiness
from harness.verdict.requirements import REQUIREMENT_NAMES
from harness.verdict.summary import Requirements, RunSummary, error_summary

pytestmark = pytest.mark.unit


def _flown(outcome: str, failing: tuple[str, ...] = (), **identity) -> RunSummary:
    held = {name: name not in failing for name in REQUIREMENT_NAMES}
    return RunSummary(
        scenario="paper",
        plant="pointmass",
        controller="nmpc",
        seed=0,
        outcome=outcome,
        reason=f"{outcome} here",
        explanation=f"It {outcome}." if failing else "",
        wall_time_s=1.0,
        requirements=Requirements(**held),
        passed=not failing,
        **identity,
    )


CAMPAIGN = CampaignRecord(
    name="c",
    sweep=Sweep(grid={"wind.speed_mps": [1.0]}),
    version="0",
    runs_finished=2,
    runs_failed=1,
    points=[],
)
AT = dict(point=0, values={"wind.speed_mps": 1.0})


def test_readiness_judges_models():
    hit = _flown("collision", ("no_collision", "reached"), run_id="c0", **AT)
    runs = [hit, _flown("reached", run_id="c1", **AT)]
    verdict = readiness("nmpc", {"paper on pointmass": _flown("reached")}, CAMPAIGN, runs)
    assert not verdict.ready and not verdict.inconclusive
    assert verdict.lines == (
        "VERDICT: NMPC NOT READY: 1 of 3 runs fail a requirement.",
        "  wind.speed_mps = 1 on pointmass: 1 of 2 runs fail collision avoidance, reaching the "
        "destination (1 collision). E.g. c0: It collision.",
    )
    held = readiness("nmpc", {"paper on pointmass": _flown("reached")}, CAMPAIGN, runs[1:])
    assert held.ready and held.lines[0].endswith(
        "1 scenario runs (paper on pointmass) and 1 runs of campaign 'c' (wind.speed_mps in [1.0])."
    )


def test_a_summary_is_read_by_attribute_not_by_key():
    summary = _flown("reached")
    assert summary.outcome == "reached" and summary.requirements.failed() == []
    with pytest.raises(TypeError):
        summary["outcome"]


def test_readiness_refuses_a_summarys_json_object():
    with pytest.raises(AttributeError):
        readiness("nmpc", {"paper": _flown("reached").model_dump(mode="json")}, CAMPAIGN, [])


def test_run_report_of_a_model(tmp_path):
    from harness.report.run import run_document

    error_summary("paper", "pointmass", "nmpc", 0, "hung: cut off", 1.0).write(tmp_path / "summary.json")
    doc = run_document(tmp_path)
    assert (
        doc.verdict == "INCONCLUSIVE: NMPC did not fly (harness error, not the law's)" and doc.passed is None
    )
