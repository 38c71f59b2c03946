"""campaign.json and falsify.json are written and read through their models: what is read back
is what was written, and a file that is not one is refused (no simulation here)."""

import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from harness.campaign.batch import rebuild_summaries
from harness.campaign.records import CampaignRecord, Stats, campaign_json, read_campaign
from harness.campaign.rundirs import record_failure
from harness.campaign.sweep import Sweep, expand
from harness.falsify.records import (
    Evaluation,
    EvaluationsError,
    evaluations_csv,
    falsify_json,
    read_evaluations,
    read_falsify,
)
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


FIXTURES = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", ["campaign-laws", "campaign-wind"])
def test_committed_campaign_json_reads_and_writes_back_byte_identically(name):
    """Stats, and None for a statistic no run had ({} on disk), dump as batch.py wrote them."""
    path = FIXTURES / name / "campaign.json"
    record = read_campaign(path)
    assert campaign_json(record) == path.read_text()
    written = json.loads(path.read_text())["points"]
    for point, on_disk in zip(record.points, written, strict=True):
        for key in ("min_separation_m", "max_abs_los_deg", "control_effort"):
            stats = getattr(point, key)
            assert (stats is None) == (on_disk[key] == {})
            assert stats is None or stats.median == on_disk[key]["median"]


def test_campaign_laws_has_statistics_no_run_had():
    """campaign-laws' hang.toml NMPC points errored: their statistics are None, not zeros."""
    record = read_campaign(FIXTURES / "campaign-laws" / "campaign.json")
    errored = [p for p in record.points if p.errored == p.runs]
    assert errored and all(p.control_effort is None and p.robustness["overall"] is None for p in errored)
    flown = [p for p in record.points if p.errored < p.runs]
    assert flown and all(isinstance(p.control_effort, Stats) for p in flown)


def test_committed_falsify_outputs_read_and_write_back_byte_identically():
    folder = FIXTURES / "falsify-small"
    record = read_falsify(folder / "falsify.json")
    assert falsify_json(record) == (folder / "falsify.json").read_text()
    rows = read_evaluations(folder / "evaluations.csv", record.spec)
    assert evaluations_csv(rows) == (folder / "evaluations.csv").read_text()
    assert len(rows) == sum(s.evaluations for s in record.searches)
    assert all(r.values["duration_s"] == 8.0 and isinstance(r.values["wind.speed_mps"], float) for r in rows)
    best = min(rows, key=lambda r: r.objective)
    assert (best.run_id, best.objective) == (record.best.run_id, record.best.robustness)


def test_evaluations_typed_by_the_spec_and_a_blank_objective_is_none(tmp_path):
    """An errored run's blank objective and margins read as None; a choice's cell as the spec's
    value (True, not "True"), an integer range's as an int; the text written back is the same."""
    spec = Spec(plant="pointmass", budget=2, method="random", objective="reached_m",
                space={"tracker.enabled": {"values": [True, False]},
                       "uav.airspeed_mps": {"low": 4.0, "high": 7.0, "integer": True}})  # fmt: skip
    flew = Evaluation(search=0, method="random", evaluation=1, run_id="random-s00-e0001",
                      values={"tracker.enabled": True, "uav.airspeed_mps": 5}, outcome="reached", passed=True,
                      objective=1.5, margins={"reached_m": 1.5, "overall": 0.15}, explanation="ok, \"quoted\"",
                      seed=3, command="harness run paper")  # fmt: skip
    errored = flew.model_copy(update=dict(evaluation=2, run_id="random-s00-e0002", outcome="error", passed=False,
                                          objective=None, margins={"reached_m": None, "overall": None},
                                          values={"tracker.enabled": False, "uav.airspeed_mps": 7}))  # fmt: skip
    path = tmp_path / "evaluations.csv"
    path.write_text(evaluations_csv([flew, errored]))
    assert read_evaluations(path, spec) == [flew, errored]
    path.write_text("")
    assert read_evaluations(path, spec) == []  # a search before its first evaluation
    path.write_text(evaluations_csv([flew]).replace(",5,", ",5.5,"))
    with pytest.raises(EvaluationsError, match=r"row 1: column 'uav.airspeed_mps': expected a value"):
        read_evaluations(path, spec)
    path.write_text("search,method,evalu")
    with pytest.raises(
        EvaluationsError, match=r"expected the column\(s\) evaluation, run_id, tracker.enabled"
    ):
        read_evaluations(path, spec)
