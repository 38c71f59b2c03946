"""Falsification: a search stops at a counterexample that repeats alone, resumes without
redoing a run, gives the same evaluations on Dask as locally, refuses bad specs."""

import csv
import json
import math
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
{space}"""
EVERYWHERE = """"duration_s" = {values = [8.0]}
"wind.speed_mps" = {low = 0.0, high = 2.0}
"uav.heading_deg" = {low = -20.0, high = 20.0}
"""
# 150 s to fly 601 m: below 4 m/s of airspeed the destination is out of reach, above it is reached
# (a third of the range fails)
BY_AIRSPEED = """"duration_s" = {values = [150.0]}
"uav.airspeed_mps" = {low = 3.0, high = 6.0}
"uav.heading_deg" = {low = -20.0, high = 20.0}
"""
# 150 s in a headwind: above about 1 m/s it is too slow to arrive, below it arrives
BY_WIND = BY_AIRSPEED.replace(
    '"uav.airspeed_mps" = {low = 3.0, high = 6.0}', '"wind.speed_mps" = {low = 0.0, high = 2.0}'
)


def spec_file(tmp_path, name="q", budget=6, method="random", objective="reached_m", space=EVERYWHERE):
    path = tmp_path / f"{name}.toml"
    path.write_text(QUICK.format(name=name, budget=budget, method=method, objective=objective, space=space))
    return path


def evaluations(folder, drop=("command",)):
    with open(folder / "evaluations.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(fh)]


@pytest.mark.campaign
def test_stops_at_the_first_falsifying_case_which_repeats_alone(harness_cli, tmp_path):
    """Some candidates pass and some fail: CMA-ES's first generation (6 runs) holds passing runs
    before its first failure (run 5, at 3.7 m/s); the search finishes that generation and asks
    no other; the failure repeats alone."""
    out = tmp_path / "f"
    spec = spec_file(tmp_path, method="cmaes", budget=12, space=BY_AIRSPEED)
    proc = harness_cli("falsify", str(spec), "--out", str(out), "--workers", "2")
    assert proc.returncode == 1, proc.stderr
    report = json.loads((out / "falsify.json").read_text())
    rows = evaluations(out)
    first = report["first_falsified_at"]
    assert report["falsified"] and first == 5 and report["evaluations"] == len(rows) == 6
    assert all(float(r["objective"]) >= 0.0 for r in rows[: first - 1])  # it had to look
    for r in rows:  # the failure region is where physics puts it: 601 m in 150 s needs 4 m/s
        airspeed = float(r["uav.airspeed_mps"])
        assert (float(r["objective"]) < 0.0) == (airspeed < 4.0), r
    best = report["best"]
    assert best["run_id"] == rows[first - 1]["run_id"] and best["robustness"] < 0
    assert best["outcome"] == "timeout" and "too slow" in best["explanation"]
    again = harness_cli(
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


@pytest.mark.campaign
def test_minimise_goes_to_the_budget_and_repeat_compares_methods(tmp_path):
    """Two random searches where some runs arrive and some do not: each goes on past its first
    failure to the budget, and the comparison counts the runs to each search's first failure
    (run 1 of one search, run 4 of the other, whose first 3 runs arrived)."""
    out = tmp_path / "r"
    spec = spec_file(tmp_path, budget=4, space=BY_WIND)
    code = main(["falsify", str(spec), "--out", str(out), "--minimise", "--repeat", "2"])
    assert code == 1
    report = json.loads((out / "falsify.json").read_text())
    assert [s["evaluations"] for s in report["searches"]] == [4, 4]  # random only: it is the method
    assert report["complete"] is True
    rows = evaluations(out)
    assert len(rows) == 8 and len({r["run_id"] for r in rows}) == 8
    assert all(float(r["objective"]) == float(r["reached_m"]) for r in rows)
    failing = [float(r["objective"]) < 0.0 for r in rows]
    assert 0 < sum(failing) < len(rows)  # passes and failures: the search had to find them
    firsts = [next(int(r["evaluation"]) for r in rows if r["search"] == str(k) and float(r["objective"]) < 0)
              for k in (0, 1)]  # fmt: skip
    assert firsts == [1, 4]
    assert [s["first_falsified_at"] for s in report["searches"]] == firsts
    assert report["repeat"]["random"] == {
        "searches": 2,
        "falsified": 2,
        "falsification_rate": 1.0,
        "median_runs_to_falsify": 2.5,
        "mean_runs_to_falsify": 2.5,
    }


@pytest.mark.campaign
def test_sigkill_then_resume_evaluates_no_run_twice(harness_cli, tmp_path):
    """The default method, whose state (a design, then local searches) is rebuilt from the
    margins read back: the resumed search is the uninterrupted one."""
    spec, out = spec_file(tmp_path, budget=10, method="portfolio"), tmp_path / "k"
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
    while time.monotonic() < deadline and len(list((out / "runs").glob("portfolio-*"))) < 3:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("portfolio-*")}
    assert json.loads((out / "falsify.json").read_text())["complete"] is False  # the report says so
    assert 3 <= len(before) < 10
    resumed = harness_cli("falsify", str(spec), "--out", str(out), "--minimise", "--workers", "2", "--resume")
    assert resumed.returncode == 1, resumed.stderr
    rows = evaluations(out)
    assert len(rows) == 10 and len({r["run_id"] for r in rows}) == 10
    for name, mtime in before.items():  # read back, not run again
        assert (out / "runs" / name / "summary.json").stat().st_mtime_ns == mtime
    fresh = tmp_path / "fresh"
    assert (
        harness_cli("falsify", str(spec), "--out", str(fresh), "--minimise", "--workers", "2").returncode == 1
    )
    assert evaluations(out) == evaluations(fresh)  # the same search, interrupted or not
    phases = json.loads((out / "falsify.json").read_text())["searches"][0]["phases"]
    assert phases[0] == {"phase": "design", "first": 1, "objective": None, "population": None}
    assert phases == json.loads((fresh / "falsify.json").read_text())["searches"][0]["phases"]


@pytest.mark.campaign
def test_dask_gives_the_same_evaluations_as_local_processes(harness_cli, tmp_path, dask_cluster):
    spec = spec_file(tmp_path, budget=6, method="cmaes")
    assert harness_cli("falsify", str(spec), "--out", str(tmp_path / "local"), "--minimise").returncode == 1
    proc = harness_cli(
        "falsify", str(spec), "--out", str(tmp_path / "dask"), "--minimise", "--scheduler", dask_cluster
    )
    assert proc.returncode == 1, proc.stderr
    assert evaluations(tmp_path / "dask") == evaluations(tmp_path / "local")


RANGE = "low = 0.0, high = 2.0"
BAD = {  # how the file is spoilt, the key the one line must name, and what it says was expected
    "unknown key": (lambda t: 'colour = "red"\n' + t, "colour", "unknown key"),
    "bounds outside the key's range": (
        lambda t: t.replace(RANGE, "low = -1.0, high = 2.0"),
        "space.wind.speed_mps",
        "outside the key's range [0, 30]",
    ),
    "low > high": (
        lambda t: t.replace(RANGE, "low = 3.0, high = 2.0"),
        "space.wind.speed_mps",
        "expected low < high, got low = 3, high = 2",
    ),
    "empty space": (lambda t: t[: t.index("[space]")] + "[space]\n", "space", "at least 1 item"),
    "non-positive budget": (
        lambda t: t.replace("budget = 6", "budget = 0"),
        "budget",
        "greater than 0; got 0",
    ),
    "a key the plant does not read": (
        lambda t: t + '"aircraft.mass_scale" = {low = 0.9, high = 1.1}\n',
        "space.aircraft.mass_scale",
        "only the jsbsim plant reads it, and these runs fly pointmass",
    ),
    "two faults, the first reported": (
        lambda t: t.replace("budget = 6", "budget = 0").replace(RANGE, "low = 3.0, high = 2.0"),
        "budget",
        "greater than 0",
    ),
}


@pytest.mark.cli
@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_spec_is_one_line_naming_the_file_and_key_and_nothing_runs(tmp_path, capsys, case):
    """What a user relies on: exit 2, one line "error: FILE: key 'KEY': what was expected",
    before any folder is made or any run flies."""
    spoil, key, expected = BAD[case]
    path = spec_file(tmp_path)
    path.write_text(spoil(path.read_text()))
    code = main(["falsify", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    prefix = f"error: {path}: key '{key}': "
    assert err[0].startswith(prefix) and expected in err[0][len(prefix) :], err
    assert not (tmp_path / "o").exists()


@pytest.mark.unit
def test_builtin_specs_load():
    from harness.falsify.search import builtin_specs, load_spec

    assert {"paper-wind", "moving-obstacle"} <= set(builtin_specs())
    for name in builtin_specs():
        spec, _, _ = load_spec(name)
        assert spec.budget > 0 and spec.space


@pytest.mark.unit
def test_encounter_keys_are_checked_against_their_bounds(tmp_path):
    """Keys inside an optional section (an obstacle's encounter) get the same range check."""
    from pathlib import Path

    from harness.config.scenario import ScenarioError
    from harness.falsify.search import load_spec

    text = (Path(__file__).parents[1] / "harness" / "falsify" / "specs" / "encounter.toml").read_text()
    assert 'speed_mps" = {low = 1.0' in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('speed_mps" = {low = 1.0', 'speed_mps" = {low = -1.0'))
    with pytest.raises(ScenarioError, match="obstacles.0.encounter.speed_mps"):
        load_spec(str(bad))


@pytest.mark.campaign
def test_runs_that_errored_are_no_counterexample(harness_cli, tmp_path):
    """Every run cut off by the harness's timeout: no FALSIFIED, no falsifying.toml, the errors
    counted apart, and exit 3 (a harness error) with a plain line, not a traceback."""
    path = spec_file(tmp_path, budget=2)
    path.write_text(path.read_text().replace("[space]", "timeout_s = 0.05\n[space]"))
    out = tmp_path / "e"
    proc = harness_cli("falsify", str(path), "--out", str(out), "--workers", "1")
    assert proc.returncode == 3 and "Traceback" not in proc.stderr, proc.stderr
    assert "2 runs errored" in proc.stdout and "every run errored" in proc.stdout
    report = json.loads((out / "falsify.json").read_text())
    assert not report["falsified"] and report["errors"] == 2 and report["best"] is None
    assert not (out / "falsifying.toml").exists()
    assert all(r["objective"] == "" and r["outcome"] == "error" for r in evaluations(out))


def evaluation(k: int, objective: float | None):
    from harness.falsify.records import Evaluation

    return Evaluation(search=0, method="cmaes", evaluation=k, run_id=f"cmaes-s00-e{k:04d}", values={},
                      outcome="error" if objective is None else "reached", passed=False, objective=objective,
                      margins={}, explanation="", seed=k, command="harness run paper")  # fmt: skip


@pytest.mark.unit
def test_an_errored_run_is_missing_to_the_search_not_its_best():
    from harness.falsify.search import SearchResult, objective_of, told
    from harness.verdict.summary import error_summary

    error = error_summary("paper", "pointmass", "nmpc", 0, "worker failed: boom", 0.0)
    assert objective_of(error, "overall") is None
    rows = [evaluation(1, None), evaluation(2, 0.5)]
    result = SearchResult(0, "cmaes", 0, rows)
    assert result.first_falsified_at is None and result.best == rows[1] and result.errors == 1
    assert told([None, 0.5, 1.5]) == [1.0, 0.5, 1.5]  # the median of the others, not -inf
    assert told([None, None]) is None


@pytest.mark.cli
def test_an_objective_that_cannot_apply_is_refused(tmp_path, capsys):
    (tmp_path / "noobs.toml").write_text('name = "noobs"\nobstacles = []\n')
    path = spec_file(tmp_path, objective="no_collision_m")
    path.write_text(path.read_text().replace('scenario = "paper"', 'scenario = "noobs.toml"'))
    code = main(["falsify", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "key 'objective': no_collision_m needs obstacles" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.unit
def test_a_passing_runs_null_margin_is_not_the_best_value():
    from harness.falsify.search import objective_of, told
    from harness.verdict.summary import Robustness, error_summary

    margins = Robustness(
        no_collision_m=None, visibility_deg=1.0, reached_m=1.0, input_bounds_mps2=1.0, overall=1.0
    )
    passed = error_summary("paper", "pointmass", "nmpc", 0, "", 1.0).model_copy(
        update={"outcome": "reached", "passed": True, "robustness": margins}
    )
    assert objective_of(passed, "no_collision_m") is None
    assert told([objective_of(passed, "no_collision_m"), 2.0]) == [2.0, 2.0]  # was -1e6: the best


@pytest.mark.unit
def test_integer_keys_are_checked_at_the_values_the_search_rounds_to(tmp_path):
    import numpy as np

    from harness.config.scenario import ScenarioError
    from harness.falsify.search import load_spec

    path = spec_file(tmp_path)
    text = path.read_text().replace(
        "low = 0.0, high = 2.0",
        'low = 0.0, high = 2.0}\n"pointmass.substeps" = {low = 99.6, high = 100.7, integer = true',
    )
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"space.pointmass.substeps.*less than or equal to 100; got 101"):
        load_spec(str(path))
    path.write_text(text.replace("high = 100.7", "high = 100.4"))  # 100.4 rounds to 100: inside
    spec, _, _ = load_spec(str(path))
    reached = {spec.values_at(np.array([0.5, 0.5, x]))["pointmass.substeps"] for x in (0.0, 1.0)}
    assert reached == {100}


@pytest.mark.unit
def test_encounter_placements_are_checked_at_every_corner_before_running(tmp_path):
    """Each bound alone places the intruder inside the limits; late and fast together do not.
    The refusal names the space keys written, not the derived obstacles.0.position_m."""
    from harness.config.scenario import ScenarioError
    from harness.falsify.search import load_spec

    path = tmp_path / "enc.toml"
    path.write_text(
        'scenario = "encounter"\nplant = "pointmass"\nobjective = "no_collision_m"\n[space]\n'
        '"obstacles.0.encounter.time_s" = {low = 19000.0, high = 20000.0}\n'
        '"obstacles.0.encounter.speed_mps" = {low = 1.0, high = 6.0}\n'
    )
    with pytest.raises(ScenarioError) as caught:
        load_spec(str(path))
    assert caught.value.key == "space.obstacles.0.encounter.time_s and space.obstacles.0.encounter.speed_mps"
    assert "narrow these bounds" in caught.value.message
    load_spec("encounter")  # the built-in space is inside everywhere


TOML_VALUES = [
    "plain", "🚀 rocket", 'quote " and \\ backslash', "tab\tnew\nline\r\x00\x1f\x7f", "é 中文", "",
    True, False, 0, -7, 2**63 - 1, 0.1, -2.5e-300, 1e16, 5e-324, math.inf, -math.inf,
    [], [1, 2.5, "x"], [[1, 2], ["a"]], {"time_s": 50.0, "name": "🚀"}, {"a b": {"c.d": [True]}},
    (1.0, -40.0, 70.0),
]  # fmt: skip


@pytest.mark.unit
@pytest.mark.parametrize("value", TOML_VALUES, ids=range(len(TOML_VALUES)))
def test_toml_value_reads_back_as_written(value):
    import tomllib

    from harness.campaign.sweep import toml_value

    got = tomllib.loads(f"v = {toml_value(value)}")["v"]
    assert got == (list(value) if isinstance(value, tuple) else value)
    assert type(got) is (list if isinstance(value, tuple) else type(value))
    assert math.isnan(tomllib.loads(f"v = {toml_value(math.nan)}")["v"])


@pytest.mark.unit
@pytest.mark.parametrize("scenario", ["noobs", "encounter"])
def test_falsifying_toml_is_toml_that_repeats_the_run(tmp_path, scenario):
    """No obstacles (obstacles = [] once), an encounter's inline table, an emoji string."""
    import tomllib

    from harness.campaign.sweep import toml_value
    from harness.config.scenario import load_scenario
    from harness.falsify.search import falsifying_toml, load_spec

    (tmp_path / "noobs.toml").write_text('name = "noobs"\nobstacles = []\n')
    name = "noobs.toml" if scenario == "noobs" else "encounter"
    path = tmp_path / "s.toml"
    path.write_text(
        f'scenario = "{name}"\nplant = "jsbsim"\nobjective = "reached_m"\n[space]\n'
        '"aircraft.model" = {values = ["🚀 rocket", "sparrow"]}\n"wind.speed_mps" = {low = 0.0, high = 2.0}\n'
    )
    spec, _, scenario_spec = load_spec(str(path))
    from harness.falsify.records import Evaluation

    row = Evaluation(search=0, method="random", evaluation=3, run_id="random-s00-e0003",
                     values={"aircraft.model": "🚀 rocket", "wind.speed_mps": 1.25}, outcome="timeout",
                     passed=False, objective=-2.0, margins={}, explanation="", seed=17, command="")  # fmt: skip
    text = falsifying_toml(spec, scenario_spec, row)
    tomllib.loads(text)  # valid TOML
    (tmp_path / "falsifying.toml").write_text(text, encoding="utf-8")
    again = load_scenario(str(tmp_path / "falsifying.toml"))
    overrides = tuple(f"{k}={toml_value(row.values[k])}" for k in spec.keys)
    expected = load_scenario(scenario_spec, overrides, 17).model_copy(update={"name": again.name})
    assert again == expected and again.aircraft.model == "🚀 rocket"


@pytest.mark.campaign
def test_a_searched_seed_is_the_seed_the_run_flies(tmp_path):
    """As a sweep's `seed` key: the run's seed, the csv's one seed column and the repeat command."""
    path = spec_file(tmp_path, budget=3)
    text = path.read_text().replace("values = [8.0]", "values = [1.0]")
    path.write_text(text + '"seed" = {low = 0, high = 1000, integer = true}\n')
    out = tmp_path / "s"
    assert main(["falsify", str(path), "--out", str(out), "--workers", "1", "--minimise"]) == 1
    with open(out / "evaluations.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert header.count("seed") == 1
    for row in evaluations(out, drop=()):
        summary = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
        assert summary["seed"] == summary["values"]["seed"] == int(row["seed"])
        assert 0 <= int(row["seed"]) <= 1000 and f"--seed {row['seed']} " in row["command"] + " "


@pytest.mark.campaign
def test_resume_checks_the_runs_it_reads_back_and_the_folder(tmp_path, capsys):
    """A changed scenario file, a lost or broken falsify.json, a run flown with other values, a
    folder of another kind: each refused (exit 2) rather than mixed into the search."""
    scenario = tmp_path / "scn.toml"
    scenario.write_text('name = "scn"\nduration_s = 1.0\n')
    path = spec_file(tmp_path, budget=2)
    path.write_text(path.read_text().replace('scenario = "paper"', 'scenario = "scn.toml"'))
    out = tmp_path / "f"
    args = ["falsify", str(path), "--out", str(out), "--workers", "1", "--minimise"]
    assert main(args) == 1
    resume = [*args, "--resume"]

    def refused(message):
        assert main(resume) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err

    capsys.readouterr()
    scenario.write_text('name = "scn"\nduration_s = 150.0\nobstacles = []\n')
    refused("scenario (its content) differ")
    scenario.write_text('name = "scn"\nduration_s = 1.0\n')
    report = (out / "falsify.json").read_text()
    (out / "falsify.json").write_text(report[:50])
    refused("holds 2 finished runs but an unreadable falsify.json")
    (out / "falsify.json").unlink()
    refused("holds 2 finished runs but no falsify.json")
    (out / "falsify.json").write_text(report)
    run = out / "runs" / "random-s00-e0002" / "summary.json"
    summary = json.loads(run.read_text())
    run.write_text(json.dumps({**summary, "values": {**summary["values"], "wind.speed_mps": 9.5}}))
    refused("random-s00-e0002/summary.json: was flown with another values")
    run.write_text(json.dumps(summary))
    assert main(resume) == 1  # the same search, read back whole
    for marker in ("campaign.json", "summary.json"):
        other = tmp_path / marker.split(".")[0]
        other.mkdir()
        (other / marker).write_text("{}")
        for extra in ([], ["--resume"]):
            assert main(["falsify", str(path), "--out", str(other), *extra]) == 2
            assert "not a search's: choose another --out" in capsys.readouterr().err
        assert sorted(p.name for p in other.iterdir()) == [marker]


@pytest.mark.unit
@pytest.mark.parametrize("seed", [0, 2**32 - 2, 2**32 - 1, 2**32, 2**64 + 5])
def test_cmaes_takes_any_seed(seed):
    """--seed S with --repeat K seeds searches S .. S + K - 1: cma needs its own in [1, 2**32 - 1]."""
    import numpy as np

    from harness.falsify.optimisers import CmaSearch

    first, again = (CmaSearch(3, seed, None, 0.3).ask(100) for _ in range(2))
    assert all(((x >= 0) & (x <= 1)).all() and x.shape == (3,) for x in first)
    np.testing.assert_array_equal(first, again)  # deterministic given the seed
    assert not np.array_equal(first, CmaSearch(3, seed + 1, None, 0.3).ask(100))


@pytest.mark.cli
def test_a_scheduler_that_does_not_answer_leaves_nothing_behind(tmp_path, capsys):
    import socket

    pytest.importorskip("distributed")  # without it: test_batch.py's test of that

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    out = tmp_path / "o"
    assert main(["falsify", str(spec_file(tmp_path)), "--out", str(out), "--scheduler", address]) == 2
    assert capsys.readouterr().err.startswith(f"error: --scheduler {address}: no Dask scheduler answered (")
    assert not out.exists()
