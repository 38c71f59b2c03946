"""The verdict and the reports read summaries as models: with RunSummary's transitional
dict access refused (it is left for harness/cli.py alone), they still judge and report."""

import pytest

from harness.campaign.batch import CampaignRecord
from harness.campaign.sweep import Sweep
from harness.verdict.readiness import readiness
from harness.verdict.requirements import REQUIREMENT_NAMES
from harness.verdict.summary import Requirements, RunSummary, error_summary

pytestmark = pytest.mark.unit


@pytest.fixture
def no_dict_access(monkeypatch):
    def refuse(self, key):
        raise AssertionError(f'summary["{key}"]: read the attribute')

    monkeypatch.setattr(RunSummary, "__getitem__", refuse)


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


def test_readiness_judges_models(no_dict_access):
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


def test_readiness_reads_the_json_objects_cli_still_passes_as_the_models():
    hit = _flown("collision", ("no_collision", "reached"), run_id="c0", **AT)
    typed = readiness("nmpc", {"paper": _flown("reached")}, CAMPAIGN, [hit])
    dumped = readiness(
        "nmpc",
        {"paper": _flown("reached").model_dump()},
        CAMPAIGN.model_dump(mode="json"),
        [hit.model_dump(mode="json")],
    )
    assert dumped == typed and not typed.ready


def test_run_report_of_a_model_without_dict_access(no_dict_access, tmp_path):
    from harness.report.run import run_document

    error_summary("paper", "pointmass", "nmpc", 0, "hung: cut off", 1.0).write(tmp_path / "summary.json")
    doc = run_document(tmp_path)
    assert (
        doc.verdict == "INCONCLUSIVE: NMPC did not fly (harness error, not the law's)" and doc.passed is None
    )
