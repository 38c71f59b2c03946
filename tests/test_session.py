"""One run as an object (harness/sim/session.py): a request is refused when it cannot be
flown, and a run that fails half-way leaves nothing of itself behind."""

import pytest

from harness.config.scenario import load_scenario
from harness.sim import session
from harness.sim.session import RunRequest, fly

pytestmark = pytest.mark.loop


@pytest.fixture(scope="module")
def short():
    return load_scenario("paper", ("duration_s=3",))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"plant": "x-plane"}, "plant: expected one of"),
        ({"controller": "lqr"}, "controller: expected one of"),
        ({"sysid": 0}, "sysid: expected 1..255"),
        ({"realtime": 0.001}, "realtime: expected 0.01 to 1000"),
    ],
)
def test_a_request_that_cannot_be_flown_is_refused(short, tmp_path, change, message):
    fields = {"scenario": short, "plant": "pointmass", "controller": "nmpc", "out_dir": tmp_path, **change}
    with pytest.raises(ValueError, match=message):
        RunRequest(**fields)


def test_a_request_needs_a_loaded_scenario(tmp_path):
    with pytest.raises(TypeError, match="expected a loaded Scenario"):
        RunRequest("paper", "pointmass", "nmpc", tmp_path)


def test_a_run_writes_every_output_it_names(short, tmp_path):
    request = RunRequest(short, "pointmass", "nmpc", str(tmp_path / "a" / "b"))
    flown = fly(request)
    assert request.out_dir == tmp_path / "a" / "b" and request.tlog_path == request.out_dir / "telemetry.tlog"
    assert {p.name for p in flown.outputs} == {"summary.json", "trace.csv", "scenario.json", "telemetry.tlog"}
    assert all(p.is_file() for p in flown.outputs)
    assert flown.summary.controller == "nmpc" and len(flown.trace["t_s"]) > 1


def test_a_run_that_fails_in_flight_leaves_no_folder_and_closes_its_telemetry(short, tmp_path, monkeypatch):
    discarded = []
    original = session.TelemetryStream.discard

    def spy(self):
        discarded.append(self)
        original(self)

    def broken(*args, **kwargs):
        raise RuntimeError("trim failed")

    monkeypatch.setattr(session.TelemetryStream, "discard", spy)
    monkeypatch.setattr(session, "run", broken)
    with pytest.raises(RuntimeError, match="trim failed"):
        fly(RunRequest(short, "pointmass", "nmpc", tmp_path / "new" / "run"))
    assert len(discarded) == 1 and list(tmp_path.iterdir()) == []


def test_a_run_whose_outputs_fail_half_written_removes_them_and_keeps_other_files(
    short, tmp_path, monkeypatch
):
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    real_write = session.write_run

    def full_disk(result, out_dir):
        real_write(result, out_dir)  # every file, then the failure: all of them must go
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(session, "write_run", full_disk)
    with pytest.raises(OSError, match="No space"):
        fly(RunRequest(short, "pointmass", "nmpc", out))
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
