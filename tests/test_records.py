"""campaign.json and falsify.json are written and read through their models: what is read back
is what was written, and a file that is not one is refused (no simulation here)."""

import json

import pytest
from pydantic import ValidationError

from harness.campaign.batch import rebuild_summaries
from harness.campaign.records import CampaignRecord, read_campaign
from harness.campaign.rundirs import record_failure
from harness.campaign.sweep import Sweep, expand
from harness.falsify.records import Evaluation, read_falsify
from harness.falsify.search import SearchResult, write_outputs
from harness.falsify.spec import Spec

pytestmark = pytest.mark.unit


def test_campaign_json_reads_back_as_written_with_its_point_statistics(tmp_path):
    sweep = Sweep(
        name="r", plants=["pointmass"], controllers=["nmpc", "pid"], grid={"wind.speed_mps": [0.0, 1.0]}
    )
    for spec in expand(sweep, "paper"):  # every run failed (a harness error), as a crash leaves it
        record_failure(tmp_path, spec, "worker failed: boom", 0.5, {})
    written = rebuild_summaries(tmp_path, sweep, None, sweep.run_count, "paper")
    assert isinstance(written, CampaignRecord) and read_campaign(tmp_path / "campaign.json") == written
    assert (written.runs_finished, written.runs_errored, written.runs_failed) == (4, 4, 0)
    assert [(p.point, p.controller, p.runs, p.errored, p.success_rate) for p in written.points] == [
        (0, "nmpc", 1, 1, None), (0, "pid", 1, 1, None), (1, "nmpc", 1, 1, None), (1, "pid", 1, 1, None)
    ]  # fmt: skip
    data = json.loads((tmp_path / "campaign.json").read_text())
    (tmp_path / "campaign.json").write_text(json.dumps({**data, "runs_finished": -1}))
    with pytest.raises(ValidationError, match="runs_finished"):
        read_campaign(tmp_path / "campaign.json")


def test_falsify_json_reads_back_as_written_and_the_best_is_the_lowest_objective(tmp_path):
    spec = Spec(plant="pointmass", budget=3, method="random", objective="reached_m",
                space={"wind.speed_mps": {"low": 0.0, "high": 2.0}})  # fmt: skip

    def row(k, objective):
        return Evaluation(search=0, method="random", evaluation=k, run_id=f"random-s00-e{k:04d}",
                          values={"wind.speed_mps": 0.5 * k}, outcome="reached" if objective >= 0 else "timeout",
                          passed=objective >= 0, objective=objective, margins={"reached_m": objective},
                          explanation="", seed=k, command="harness run paper")  # fmt: skip

    result = SearchResult(0, "random", 0, [row(1, 2.0), row(2, -1.5), row(3, -0.5)])
    written = write_outputs(tmp_path, spec, "paper", [result], repeat=False, complete=True)
    assert read_falsify(tmp_path / "falsify.json") == written
    assert written.falsified and written.first_falsified_at == 2 and written.best.run_id == "random-s00-e0002"
    assert (tmp_path / "falsifying.toml").is_file()
    header, *rows = (tmp_path / "evaluations.csv").read_text().splitlines()
    assert header.startswith("search,method,evaluation,run_id,wind.speed_mps,outcome,passed,objective")
    assert len(rows) == 3
    (tmp_path / "falsify.json").write_text((tmp_path / "falsify.json").read_text()[:40])
    with pytest.raises(ValueError):
        read_falsify(tmp_path / "falsify.json")


def test_summary_fields_derive_the_tables_values_from_the_model_and_leave_an_errored_runs_empty():
    """fields.py: what summary.csv and the point statistics derive from a run; a run that never
    flew has no margin, separation or line of sight, and its csv cells are empty."""
    from harness.campaign import fields
    from harness.verdict.summary import Robustness, Visibility, error_summary

    errored = error_summary("paper", "pointmass", "nmpc", 0, "hung: cut off", 1.0)
    flown = errored.model_copy(
        update={
            "min_separation_m": {"obstacle-1": 12.0, "obstacle-2": 7.5},
            "visibility": Visibility(
                bound_deg=30.0, max_abs_lat_deg=11.0, max_abs_lon_deg=14.5, time_outside_s=0.0
            ),
            "robustness": Robustness(
                no_collision_m=None, visibility_deg=15.5, reached_m=1.0, input_bounds_mps2=0.5, overall=0.5
            ),
        }
    )
    assert (fields.min_separation(flown), fields.max_abs_los(flown)) == (7.5, 14.5)
    assert fields.margin(flown, "visibility_deg") == 15.5 and fields.margin(flown, "no_collision_m") is None
    assert [fields.margin(errored, "reached_m"), fields.min_separation(errored), fields.max_abs_los(errored)] == [
        None, None, None
    ]  # fmt: skip
    assert (fields.blank(None), fields.blank(0.0)) == ("", 0.0)
