"""The campaign runtime: batch and falsify run their specs on one executor, local or Dask, and
get the same summaries back for the same specs."""

import pytest

from harness.campaign.rundirs import finished_runs
from harness.campaign.runtime import LocalExecutor, RunOptions, connect_scheduler, open_executor
from harness.campaign.sweep import RunSpec, Sweep, expand
from harness.verdict.summary import RunSummary

pytestmark = pytest.mark.campaign

TIMING = {"wall_time_s", "realtime_factor", "solver"}  # what differs from one machine to the next


def specs() -> list[RunSpec]:
    """Three point-mass runs of 1 s whose wind the plant reads: three different trajectories."""
    sweep = Sweep(
        name="rt",
        plants=["pointmass"],
        controllers=["nmpc"],
        grid={"duration_s": [1.0], "wind.speed_mps": [0.0, 2.0, 4.0]},
    )
    return list(expand(sweep, "paper"))


def flown(summary: RunSummary) -> dict:
    return summary.model_dump(mode="json", exclude=TIMING)


def run_all(executor, runs) -> dict[str, RunSummary]:
    with executor:
        return {s.run_id: s for s in executor.run(runs)}


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    options = RunOptions(out, "rt", traces=False, timeout_s=120.0)
    return out, run_all(LocalExecutor(options, workers=2), specs())


def test_the_executor_yields_one_typed_summary_per_spec_as_written_on_disk(local):
    out, got = local
    assert sorted(got) == sorted(s.run_id for s in specs())
    assert all(isinstance(s, RunSummary) and s.command is not None for s in got.values())
    assert {k: flown(s) for k, s in finished_runs(out).items()} == {k: flown(s) for k, s in got.items()}
    winds = {s.values["wind.speed_mps"]: s.final_distance_m for s in got.values()}
    assert len(set(winds.values())) == 3  # the plant reads the wind: the runs differ


def test_dask_gives_batch_and_falsify_the_same_summaries_as_local_processes(local, tmp_path, dask_cluster):
    """batch iterates the executor as runs finish; falsify collects a batch by id (run_batch):
    both see, on Dask, what local processes gave."""
    from harness.falsify.search import run_batch

    _, on_local = local
    options = RunOptions(tmp_path / "dask", "rt", traces=False, timeout_s=120.0)
    with open_executor(options, workers=0, client=connect_scheduler(dask_cluster)) as executor:
        as_batch = {s.run_id: s for s in executor.run(specs())}
        as_search = run_batch(executor, specs()[:2])
    assert {k: flown(s) for k, s in as_batch.items()} == {k: flown(s) for k, s in on_local.items()}
    assert {k: flown(s) for k, s in as_search.items()} == {k: flown(on_local[k]) for k in as_search}


def test_a_run_past_its_timeout_is_a_recorded_failure_not_an_exception(tmp_path):
    (spec,) = expand(
        Sweep(name="rt", plants=["pointmass"], controllers=["nmpc"], grid={"duration_s": [200.0]}), "paper"
    )
    options = RunOptions(tmp_path, "rt", traces=False, timeout_s=0.01)
    (summary,) = run_all(LocalExecutor(options, workers=1), [spec]).values()
    assert summary.errored and "hung: cut off after the per-run timeout of 0.01 s" in summary.reason
    assert finished_runs(tmp_path)[spec.run_id].reason == summary.reason  # recorded on disk too
