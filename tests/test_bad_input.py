"""Bad input ends in exit 2 with one line on stderr naming the file or flag, the key
and what was expected: no traceback, and nothing written by a run that refused it."""

import json
import shutil
import time
from pathlib import Path

import pytest

from harness.cli import main

pytestmark = pytest.mark.cli

RUN = ["run", "paper", "--plant", "pointmass", "--no-figures", "--set", "duration_s=1"]
DEEP = "[" * 100_000 + "]" * 100_000
BIG = "[" + ", ".join(["1.0"] * 200_000) + "]"


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # default output folders land here, if anything is written


def refused(capsys, argv) -> str:
    """main(argv)'s one-line message, after checking exit 2 and no traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


SCENARIO_CASES = {
    "nan position": (["--set", "uav.position_m=[nan,0.0,70.0]"], "key 'uav.position_m.0': Input should be a finite number"),
    "inf altitude": (["--set", "home.alt_msl_m=inf"], "key 'home.alt_msl_m': Input should be a finite number"),
    "nan destination": (["--set", "destination.position_m=[0.0,nan,100.0]"], "key 'destination.position_m.1'"),
    "nan nmpc": (["--set", "nmpc.mu_obs=nan"], "key 'nmpc.mu_obs': Input should be a finite number"),
    "inf pid": (["--set", "pid.kp=[inf,1.0]"], "key 'pid.kp.0': Input should be a finite number"),
    "nan autopilot": (["--set", "autopilot.k_bank=nan"], "key 'autopilot.k_bank': Input should be a finite number"),
    "pole": (["--set", "home.lat_deg=90"], "key 'home.lat_deg': Input should be less than or equal to 85"),
    "no control step": (["--set", "duration_s=0.01"], "expected duration_s of at least one control step (0.05 s"),
    "far position": (["--set", "uav.position_m=[1e300,0.0,70.0]"], "key 'uav.position_m.0': Input should be less than or equal to 100000"),
    "far obstacle": (["--set", "obstacles.1.position_m=[0.0,-1e300,70.0]"], "key 'obstacles.1.position_m.1'"),
    "fast uav": (["--set", "uav.airspeed_mps=1e300"], "key 'uav.airspeed_mps': Input should be less than or equal to 100"),
    "fast obstacle": (["--set", "obstacles.1.velocity_mps=[1e300,0.0,0.0]"], "key 'obstacles.1.velocity_mps.0'"),
    "deep value": (["--set", f"uav.position_m={DEEP}"], "--set: key 'uav.position_m': malformed value: nested too deeply"),
    "big value": (["--set", f"uav.position_m={BIG}"], "expected a list of 3 numbers, got 200000; got [1.0, 1.0"),
    "empty key": (["--set", "=5"], "--set: expected KEY=VALUE with a dotted key, got '=5'"),
    "absolute name": (["--set", "name=/tmp/elsewhere"], "key 'name': expected at most 64 letters, digits, '_', '-' or '.'"),
    "dot name": (["--set", "name=..."], "key 'name': expected at most 64 letters"),
    "lens folds back": (["--set", "camera.k1=-0.5"], "key 'camera': camera.k1 = -0.5, camera.k2 = 0: the radial distortion r (1 + k1 r^2 + k2 r^4) turns back at r_d = 0.544, inside the frame's corner at r_d = 0.576"),
    "bool for a number": (["--set", "duration_s=true"], "--set: key 'duration_s': Input should be a valid number; got True"),
    "string for a number": (["--set", 'duration_s="5"'], "--set: key 'duration_s': Input should be a valid number; got '5'"),
    "word for a bool": (["--set", "tracker.enabled=yes"], "--set: key 'tracker.enabled': Input should be a valid boolean; got 'yes'"),
    "number for a bool": (["--set", "tracker.enabled=1"], "--set: key 'tracker.enabled': Input should be a valid boolean; got 1"),
    "fraction for a count": (["--set", "nmpc.horizon=30.0"], "--set: key 'nmpc.horizon': Input should be a valid integer; got 30.0"),
    "string in a vector": (["--set", 'uav.position_m=[-600.0,"-40",70.0]'], "--set: key 'uav.position_m.1': Input should be a valid number; got '-40'"),
    "out under a file": (["--out", "afile/sub"], "argument --out: expected a folder, but afile is a file"),
    "out is a file": (["--out", "afile"], "argument --out: expected a folder, but afile is a file"),
    "tlog under a file": (["--tlog", "afile/t.tlog"], "argument --tlog: expected a file in a folder, but afile is a file"),
    "tlog is a folder": (["--tlog", "adir"], "argument --tlog: expected a file name, but adir is a folder"),
    "tlog on the summary": (["--out", "out", "--tlog", "out/summary.json"], "error: --tlog and the run's summary.json are both out/summary.json: expected separate files"),
    "tlog on the video": (["--tlog", "same.mp4", "--video", "same.mp4"], "error: --video and --tlog are both same.mp4: expected separate files"),
    "tlog on a key frame": (["--out", "out", "--tlog", "out/frames/end.png", "--video"], "error: the video's key frame end.png and --tlog are both out/frames/end.png"),
    "realtime negative": (["--realtime", "-1"], "argument --realtime: expected a factor of real time from 0.01 to 1000, got '-1'"),
    "realtime zero": (["--realtime", "0"], "argument --realtime: expected a factor of real time from 0.01 to 1000, got '0'"),
    "realtime tiny": (["--realtime", "1e-300"], "argument --realtime: expected a factor of real time from 0.01 to 1000, got '1e-300'"),
    "realtime huge": (["--realtime", "1e300"], "argument --realtime: expected a factor of real time from 0.01 to 1000, got '1e300'"),
    "realtime nan": (["--realtime", "nan"], "argument --realtime: expected a factor of real time from 0.01 to 1000, got 'nan'"),
    "mavlink port": (["--mavlink", "udpout:127.0.0.1:99999"], "argument --mavlink: expected udpout:HOST:PORT with a port from 1 to 65535"),
    "mavlink program": (["--mavlink", "/bin/ls"], "argument --mavlink: expected udpout:HOST:PORT, udpin:HOST:PORT"),
    "airframe on the point-mass": (["--set", "aircraft.mass_scale=1.2"], "--set: key 'aircraft.mass_scale': only the jsbsim plant reads it, and these runs fly pointmass: expected a key pointmass reads (not aircraft, autopilot, jsbsim,"),
    "turbulence on the point-mass": (["--set", 'wind.turbulence="milspec"'], "--set: key 'wind.turbulence': only the jsbsim plant reads it"),
    "point-mass key on jsbsim": (["--plant", "jsbsim", "--set", "pointmass.substeps=8"], "--set: key 'pointmass.substeps': only the pointmass plant reads it, and these runs fly jsbsim"),
}  # fmt: skip


@pytest.mark.parametrize("extra, message", SCENARIO_CASES.values(), ids=SCENARIO_CASES.keys())
def test_bad_run_input_is_refused_before_the_run(tmp_path, capsys, extra, message):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    err = refused(capsys, [*RUN, *extra])
    assert message in err
    assert len(err) < 600  # no echo of a 1 MB value
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]  # no reports/, no out folder
    assert list((tmp_path / "adir").iterdir()) == []  # no temporary tlog
    assert (tmp_path / "afile").read_text() == "x"


FILE_CASES = {
    "nan in a file": ("[destination]\nposition_m = [nan, 0.0, 100.0]\n", "key 'destination.position_m.0': Input should be a finite number"),
    "inf in a file": ("[home]\nalt_msl_m = -inf\n", "key 'home.alt_msl_m': Input should be a finite number"),
    "deep TOML": (f"a = {DEEP}\n", "malformed TOML: nested too deeply"),
    "big array": (f"[uav]\nposition_m = {BIG}\n", "key 'uav.position_m': expected a list of 3 numbers, got 200000"),
    "string for a number in a file": ('duration_s = "5"\n', "key 'duration_s': Input should be a valid number; got '5'"),
    "number for a bool in a file": ("[tracker]\nenabled = 1\n", "key 'tracker.enabled': Input should be a valid boolean; got 1"),
    "name outside reports": ('name = "../../elsewhere"\n', "key 'name': expected at most 64 letters"),
}  # fmt: skip


@pytest.mark.parametrize("text, message", FILE_CASES.values(), ids=FILE_CASES.keys())
def test_bad_scenario_file_is_refused(tmp_path, capsys, text, message):
    (tmp_path / "s.toml").write_text(text)
    err = refused(capsys, ["run", "s.toml", "--plant", "pointmass", "--no-figures"])
    assert err.startswith("error: s.toml: ") and message in err and len(err) < 600
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


NOWHERE = {
    "run --out": ([*RUN, "--out", "/proc/harness-x"], "harness run: argument --out"),
    "run --tlog": ([*RUN, "--out", "out", "--tlog", "/proc/x.tlog"], "harness run: argument --tlog"),
    "run --video": ([*RUN, "--out", "out", "--video", "/proc/nope.mp4"], "harness run: argument --video"),
    "batch --out": (["batch", "paper-robustness", "--out", "/proc/harness-b"], "harness batch: argument --out"),
    "falsify --out": (["falsify", "crossing-obstacle", "--out", "/proc/harness-f"], "harness falsify: argument --out"),
}  # fmt: skip


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc, where nothing can be created")
@pytest.mark.parametrize("argv, flag", NOWHERE.values(), ids=NOWHERE.keys())
def test_an_output_where_nothing_can_be_created_is_refused(tmp_path, capsys, argv, flag):
    err = refused(capsys, argv)
    assert flag in err and ("nothing can be created in /proc" in err or "cannot write under /proc" in err)
    assert list(tmp_path.iterdir()) == []


SPEC = 'name = "s"\nscenario = "paper"\nplant = "pointmass"\nbudget = 4\n[space]\n"wind.speed_mps" = {low = 0.0, high = 2.0}\n'
SWEEP = 'name = "w"\nplants = ["pointmass"]\nsamples = 1\n[grid]\n"duration_s" = [0.5]\n'
TYPE_CASES = {
    "spec budget a string": ("falsify", SPEC.replace("budget = 4", 'budget = "4"'), "key 'budget': Input should be a valid integer"),
    "spec integer flag a number": ("falsify", SPEC.replace("high = 2.0}", "high = 2.0, integer = 1}"), "integer': Input should be a valid boolean"),
    "spec bool key searched as integers": ("falsify", SPEC.replace('"wind.speed_mps" = {low = 0.0, high = 2.0}', '"tracker.enabled" = {low = 0, high = 1, integer = true}'), "key 'space.tracker.enabled': Input should be a valid boolean; got 0"),
    "sweep samples a string": ("batch", SWEEP.replace("samples = 1", 'samples = "2"'), "key 'samples': Input should be a valid integer"),
    "sweep grid number for a bool": ("batch", SWEEP.replace('"duration_s" = [0.5]', '"tracker.enabled" = [1]'), "key 'grid.tracker.enabled': Input should be a valid boolean; got 1"),
    "sweep grid string for a number": ("batch", SWEEP.replace("[0.5]", '["0.5"]'), "key 'grid.duration_s': Input should be a valid number; got '0.5'"),
}  # fmt: skip


@pytest.mark.parametrize("command, text, message", TYPE_CASES.values(), ids=TYPE_CASES.keys())
def test_a_spec_or_sweep_of_the_wrong_type_is_refused(tmp_path, capsys, command, text, message):
    (tmp_path / "f.toml").write_text(text)
    err = refused(capsys, [command, "f.toml", "--out", "out"])
    assert err.startswith("error: f.toml: ") and message in err
    assert [p.name for p in tmp_path.iterdir()] == ["f.toml"]


@pytest.mark.parametrize(
    "address",
    ["garbage://x", "tcp://host", "tcp://host:99999", "nonsense", "inproc://nothing", "ucx://host:1"],
)
def test_bad_scheduler_address_is_refused(capsys, address):
    err = refused(capsys, ["batch", "paper-robustness", "--scheduler", address])
    assert "argument --scheduler: expected tcp://HOST:PORT (or tls://HOST:PORT) or HOST:PORT" in err


def test_unresolvable_host_warns_once_and_the_run_completes(tmp_path, capsys):
    start = time.monotonic()
    code = main([*RUN, "--out", "out", "--mavlink", "udpout:nohost.invalid:14550"])
    # one lookup may wait out the resolver's own timeout (37 s seen where the nameserver did not
    # answer); a lookup per packet would wait that long some 20 times a second of flight
    assert time.monotonic() - start < 120
    err = capsys.readouterr().err
    assert code == 1  # a 1 s timeout, as without telemetry
    assert err.count("warning") == 1 and "cannot resolve host 'nohost.invalid'" in err
    assert (tmp_path / "out" / "telemetry.tlog").stat().st_size > 0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One short run's folder, for the replay and the report."""
    out = tmp_path_factory.mktemp("run") / "run"
    assert main([*RUN, "--out", str(out)]) == 1
    return out


@pytest.mark.parametrize("content", [b"", b"not a telemetry log\n" * 100], ids=["empty", "text"])
def test_replay_of_a_file_without_packets_is_refused(tmp_path, capsys, content):
    (tmp_path / "x.tlog").write_bytes(content)
    err = refused(capsys, ["replay", "x.tlog", "--mavlink"])
    assert "error: x.tlog: holds no MAVLink packets" in err


def test_replay_with_a_bad_link_is_refused(run_dir, capsys):
    tlog = str(run_dir / "telemetry.tlog")
    err = refused(capsys, ["replay", tlog, "--mavlink", "udpout:nohost.invalid:14550"])
    assert "--mavlink udpout:nohost.invalid:14550: link unavailable" in err and "the run" not in err
    err = refused(capsys, ["replay", tlog, "--mavlink", "udpout:127.0.0.1:0"])
    assert "argument --mavlink: expected udpout:HOST:PORT" in err
    err = refused(capsys, ["replay", tlog, "--mavlink", "udpout:127.0.0.1:14556", "--realtime", "1e-300"])
    assert "argument --realtime: expected a factor of real time from 0.01 to 1000, got '1e-300'" in err


def _truncate(path):
    path.write_text(path.read_text()[:100])


def _ragged(path):
    lines = path.read_text().splitlines()
    lines[3] += ",1,2"
    path.write_text("\n".join(lines) + "\n")


def _junk(path):
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[1] = "junk"
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


REPORT_CASES = {
    "truncated summary": ("summary.json", _truncate, "summary.json: not a valid run summary: not JSON (truncated?)"),
    "non-JSON summary": ("summary.json", lambda p: p.write_text("hello\n"), "summary.json: not a valid run summary: not JSON"),
    "summary without keys": ("summary.json", lambda p: p.write_text('{"scenario": "x"}'), "summary.json: not a valid run summary: key 'plant'"),
    "ragged trace": ("trace.csv", _ragged, "trace.csv: line 4 has"),
    "junk in the trace": ("trace.csv", _junk, "trace.csv: column 'x_m': expected numbers in every row"),
    "empty trace": ("trace.csv", lambda p: p.write_text(""), "trace.csv: expected a header and one row"),
    "invalid scenario": ("scenario.json", lambda p: p.write_text('{"duration_s": -1}'), "scenario.json: key 'duration_s'"),
    "non-JSON scenario": ("scenario.json", _truncate, "scenario.json: expected a JSON file"),
}  # fmt: skip


@pytest.mark.parametrize("name, spoil, message", REPORT_CASES.values(), ids=REPORT_CASES.keys())
def test_report_on_malformed_run_files_names_the_file(run_dir, tmp_path, capsys, name, spoil, message):
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    spoil(folder / name)
    err = refused(capsys, ["report", "run"])
    assert message in err
    assert not (folder / "report").exists()


CAMPAIGN = {
    "name": "c",
    "sweep": {"grid": {}, "random": {}},
    "points": [],
    "version": "0",
    "runs_finished": 0,
    "runs_failed": 0,
}
SWEEP_OF = CAMPAIGN["sweep"]
CAMPAIGN_CASES = {
    "broken campaign.json": ('{"name": "c", "swe', "run_id,plant,controller,passed\n", "campaign.json: expected a JSON file"),
    "campaign.json without points": ('{"name": "c"}', "run_id,plant,controller,passed\n", "campaign.json: expected the key(s) sweep, points"),
    "ragged summary.csv": (json.dumps(CAMPAIGN), "run_id,plant,controller,passed\na,pointmass\n", "summary.csv: row 1: expected one field per column"),
    "summary.csv without columns": (json.dumps(CAMPAIGN), "x,y\n1,2\n", "summary.csv: expected the column(s) run_id, plant, controller, passed"),
    "points not a list": (json.dumps({**CAMPAIGN, "points": "x"}), "", "campaign.json: key 'points': Input should be a valid list"),
    "sweep null": (json.dumps({**CAMPAIGN, "sweep": None}), "", "campaign.json: key 'sweep': Input should be a valid dictionary"),
    "grid value not a list": (json.dumps({**CAMPAIGN, "sweep": {**SWEEP_OF, "grid": {"wind.speed_mps": 5}}}), "", "campaign.json: key 'sweep.grid.wind.speed_mps': Input should be a valid list"),
    "point without its keys": (json.dumps({**CAMPAIGN, "points": [{"point": 0}]}), "", "campaign.json: key 'points.0.plant': Field required"),
}  # fmt: skip


@pytest.mark.parametrize("campaign, summary, message", CAMPAIGN_CASES.values(), ids=CAMPAIGN_CASES.keys())
def test_report_on_malformed_campaign_files_names_the_file(tmp_path, capsys, campaign, summary, message):
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "campaign.json").write_text(campaign)
    (tmp_path / "c" / "summary.csv").write_text(summary)
    err = refused(capsys, ["report", "c"])
    assert message in err
    assert not (tmp_path / "c" / "report").exists()


SPEC = 'plant = "pointmass"\nbudget = 2\n[space]\n"wind.speed_mps" = DIM\n'
SPEC_CASES = {
    "low above high": ("{low = 2.0, high = 1.0}", [], "s.toml: key 'space.wind.speed_mps': expected low < high"),
    "empty choice": ("{values = []}", [], "s.toml: key 'space.wind.speed_mps.values': the list of values is empty"),
    "a number": ("5", [], "s.toml: key 'space.wind.speed_mps': expected a range {low = ..., high = ...} or a choice"),
    "a sweep's key": ('{dist = "uniform", low = 0.0, high = 1.0}', [], "s.toml: key 'space.wind.speed_mps.dist': unknown key"),
    "budget flag": ("{low = 0.0, high = 1.0}", ["--budget", "100000000"], "error: --budget: Input should be less than or equal to 100000"),
    "seed flag": ("{low = 0.0, high = 1.0}", ["--seed", "-1"], "error: --seed: Input should be greater than or equal to 0"),
}  # fmt: skip


@pytest.mark.parametrize("dim, flags, message", SPEC_CASES.values(), ids=SPEC_CASES.keys())
def test_bad_falsify_spec_names_the_key_written_or_the_flag(tmp_path, capsys, dim, flags, message):
    (tmp_path / "s.toml").write_text(SPEC.replace("DIM", dim))
    err = refused(capsys, ["falsify", "s.toml", "--out", "o", *flags])
    assert message in err and "[" not in err.split("key '")[-1].split("'")[0], err  # no pydantic internals
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]


def test_an_encounter_placed_too_far_is_named_by_the_encounter(capsys):
    """The derived position is not a key the user wrote: the error names the encounter."""
    argv = [
        "run",
        "encounter",
        "--plant",
        "pointmass",
        "--no-figures",
        "--set",
        "obstacles.0.encounter.time_s=36000",
    ]
    err = refused(capsys, argv)
    assert "obstacles.0.encounter: places the obstacle at" in err and "position_m" not in err
