"""Falsification: a search stops at a counterexample that repeats alone, resumes without
redoing a run, gives the same evaluations on Dask as locally, refuses bad specs (issue 12)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from harness.cli import main

# point-mass runs of 8 s: the destination is never reached, so `reached_m` < 0 everywhere
QUICK = """
name = "{name}"
scenario = "paper"
plant = "pointmass"
controller = "nmpc"
budget = {budget}
method = "{method}"
objective = "{objective}"
[space]
"duration_s" = {{values = [8.0]}}
"wind.speed_mps" = {{low = 0.0, high = 2.0}}
"uav.heading_deg" = {{low = -20.0, high = 20.0}}
"""


def spec_file(tmp_path, name="q", budget=6, method="random", objective="reached_m"):
    path = tmp_path / f"{name}.toml"
    path.write_text(QUICK.format(name=name, budget=budget, method=method, objective=objective))
    return path


def harness(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "harness", *args],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
        **kw,
    )


def evaluations(folder, drop=("command",)):
    with open(folder / "evaluations.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(fh)]


def test_stops_at_the_first_falsifying_case_which_repeats_alone(tmp_path):
    out = tmp_path / "f"
    proc = harness("falsify", str(spec_file(tmp_path, method="cmaes")), "--out", str(out), "--workers", "2")
    assert proc.returncode == 1, proc.stderr
    report = json.loads((out / "falsify.json").read_text())
    assert report["falsified"] and report["first_falsified_at"] == 1
    assert report["evaluations"] <= 6  # the first generation already holds a counterexample
    best = report["best"]
    assert best["robustness"] < 0 and best["outcome"] == "timeout" and "too slow" in best["explanation"]
    again = harness(
        "run",
        str(out / "falsifying.toml"),
        "--plant",
        "pointmass",
        "--no-figures",
        "--out",
        str(tmp_path / "again"),
    )
    assert again.returncode == 1
    summary = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert summary["outcome"] == best["outcome"]
    assert summary["robustness"]["reached_m"] == pytest.approx(best["robustness"], abs=1e-9)
    resolved = json.loads((tmp_path / "again" / "scenario.json").read_text())
    assert resolved["name"].endswith("falsifying")
    for key, value in best["values"].items():
        node = resolved
        for part in key.split("."):
            node = node[part]
        assert node == value


def test_minimise_goes_to_the_budget_and_repeat_compares_methods(tmp_path):
    out = tmp_path / "r"
    code = main(
        ["falsify", str(spec_file(tmp_path, budget=4)), "--out", str(out), "--minimise", "--repeat", "2"]
    )
    assert code == 1
    report = json.loads((out / "falsify.json").read_text())
    assert [s["evaluations"] for s in report["searches"]] == [4, 4]  # random only: it is the method
    assert report["repeat"]["random"] == {
        "searches": 2,
        "falsified": 2,
        "falsification_rate": 1.0,
        "median_runs_to_falsify": 1.0,
        "mean_runs_to_falsify": 1.0,
    }
    rows = evaluations(out)
    assert len(rows) == 8 and len({r["run_id"] for r in rows}) == 8
    assert all(float(r["objective"]) == float(r["reached_m"]) for r in rows)


def test_sigkill_then_resume_evaluates_no_run_twice(tmp_path):
    spec, out = spec_file(tmp_path, budget=10), tmp_path / "k"
    cmd = [
        sys.executable,
        "-m",
        "harness",
        "falsify",
        str(spec),
        "--out",
        str(out),
        "--minimise",
        "--workers",
        "2",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list((out / "runs").glob("random-*"))) < 3:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("random-*")}
    assert 3 <= len(before) < 10
    resumed = harness("falsify", str(spec), "--out", str(out), "--minimise", "--workers", "2", "--resume")
    assert resumed.returncode == 1, resumed.stderr
    rows = evaluations(out)
    assert len(rows) == 10 and len({r["run_id"] for r in rows}) == 10
    for name, mtime in before.items():  # read back, not run again
        assert (out / "runs" / name / "summary.json").stat().st_mtime_ns == mtime
    fresh = tmp_path / "fresh"
    assert harness("falsify", str(spec), "--out", str(fresh), "--minimise", "--workers", "2").returncode == 1
    assert evaluations(out) == evaluations(fresh)  # the same search, interrupted or not


def test_dask_gives_the_same_evaluations_as_local_processes(tmp_path, dask_cluster):
    spec = spec_file(tmp_path, budget=6, method="cmaes")
    assert harness("falsify", str(spec), "--out", str(tmp_path / "local"), "--minimise").returncode == 1
    proc = harness(
        "falsify", str(spec), "--out", str(tmp_path / "dask"), "--minimise", "--scheduler", dask_cluster
    )
    assert proc.returncode == 1, proc.stderr
    assert evaluations(tmp_path / "dask") == evaluations(tmp_path / "local")


BAD = {
    "unknown key": ('colour = "red"\n', "key 'colour': unknown key"),
    "bounds outside the key's range": (None, "space.wind.speed_mps"),
    "low > high": (None, "expected low < high"),
    "empty space": (None, "key 'space'"),
    "non-positive budget": (None, "key 'budget'"),
    "a key the plant does not read": (None, "key 'space.aircraft.mass_scale': only the jsbsim plant reads it"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_specs_exit_2_with_one_line(tmp_path, capsys, case):
    path = spec_file(tmp_path)
    text = path.read_text()
    if case == "unknown key":
        text = BAD[case][0] + text
    elif case == "bounds outside the key's range":
        text = text.replace("low = 0.0, high = 2.0", "low = -1.0, high = 2.0")
    elif case == "low > high":
        text = text.replace("low = 0.0, high = 2.0", "low = 3.0, high = 2.0")
    elif case == "empty space":
        text = text[: text.index("[space]")] + "[space]\n"
    elif case == "a key the plant does not read":
        text += '"aircraft.mass_scale" = {low = 0.9, high = 1.1}\n'
    else:
        text = text.replace("budget = 6", "budget = 0")
    path.write_text(text)
    code = main(["falsify", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and BAD[case][1] in err[0], err
    assert not (tmp_path / "o").exists()


def test_builtin_specs_load():
    from harness.falsify import builtin_specs, load_spec

    assert {"paper-wind", "moving-obstacle"} <= set(builtin_specs())
    for name in builtin_specs():
        spec, _, _ = load_spec(name)
        assert spec.budget > 0 and spec.space


def test_encounter_keys_are_checked_against_their_bounds(tmp_path):
    """Keys inside an optional section (an obstacle's encounter) get the same range check."""
    from pathlib import Path

    from harness.falsify import load_spec
    from harness.scenario import ScenarioError

    text = (Path(__file__).parents[1] / "harness" / "specs" / "encounter.toml").read_text()
    assert 'speed_mps" = {low = 1.0' in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('speed_mps" = {low = 1.0', 'speed_mps" = {low = -1.0'))
    with pytest.raises(ScenarioError, match="obstacles.0.encounter.speed_mps"):
        load_spec(str(bad))
