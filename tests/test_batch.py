"""Campaigns: sweep files, Dask against local processes, kill and resume,
timeouts, bad input, repeatable runs."""

import csv
import gzip
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.campaign.batch import TIMING_COLUMNS, wilson_interval
from harness.campaign.rundirs import finished_runs, unreadable_runs
from harness.cli import main

# 95 % Wilson intervals of k successes in 2 runs (scipy.stats.binomtest(k, 2).proportion_ci(method="wilson"),
# and the roots of (k/n - p)^2 = z^2 p (1 - p) / n)
WILSON_OF_2 = {0: (0.0, 0.6576198), 1: (0.0945312, 0.9054688), 2: (0.3423802, 1.0)}

SWEEP = """
name = "t"
scenario = "paper"
plants = ["pointmass"]
controllers = ["nmpc", "pid"]
samples = {samples}
timeout_s = {timeout}
[grid]
"wind.direction_deg" = [0.0, 90.0]
"duration_s" = [{duration}]
[random]
"wind.speed_mps" = {{dist = "uniform", low = 0.0, high = 1.5}}
"sensors.range_max_m" = {{dist = "loguniform", low = 290.0, high = 310.0}}
"""  # the point-mass flies the wind: each sample's trajectory, and so the statistics, differ


def sweep_file(tmp_path, samples=2, timeout=120, duration=200.0, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(SWEEP.format(samples=samples, timeout=timeout, duration=duration))
    return path


def rows(path: Path, drop=TIMING_COLUMNS):
    with open(path, newline="") as fh:
        out = list(csv.DictReader(fh))
    for r in out:
        for k in drop:
            r.pop(k)
    return out


@pytest.fixture(scope="module")
def local_campaign(harness_cli, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    proc = harness_cli("batch", str(sweep_file(tmp)), "--out", str(tmp / "out"), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    return tmp / "out", sweep_file(tmp)


@pytest.mark.campaign
def test_campaign_layout_and_statistics(local_campaign):
    out, _ = local_campaign
    table = rows(out / "summary.csv", ())
    assert len(table) == 2 * 2 * 2  # grid points x samples x controllers
    assert len({r["run_id"] for r in table}) == len(table)
    for r in table:
        assert (out / "runs" / r["run_id"] / "summary.json").is_file()
        assert (out / "runs" / r["run_id"] / "trace.csv.gz").is_file()
    campaign = json.loads((out / "campaign.json").read_text())
    assert campaign["runs_finished"] == 8 and campaign["version"] and campaign["time_taken_s"] > 0
    assert campaign["sweep"]["grid"]["wind.direction_deg"] == [0.0, 90.0]
    assert len(campaign["points"]) == 4  # grid points x controllers, 2 samples each
    for point in campaign["points"]:
        members = [
            json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())
            for r in table
            if int(r["point"]) == point["point"] and r["controller"] == point["controller"]
        ]
        passed = sum(m["passed"] for m in members)
        assert point["runs"] == 2 and point["success_rate"] == passed / 2
        assert point["success_ci95"] == pytest.approx(WILSON_OF_2[passed], abs=1e-6)
        seps = sorted(min(m["min_separation_m"].values()) for m in members)
        efforts = sorted(m["control_effort"] for m in members)
        assert seps[0] < seps[1] and efforts[0] < efforts[1]  # two winds, two trajectories
        stats, effort = point["min_separation_m"], point["control_effort"]
        assert (stats["min"], stats["median"], stats["max"]) == pytest.approx(
            (seps[0], (seps[0] + seps[1]) / 2, seps[1])
        )
        assert (effort["min"], effort["mean"], effort["max"]) == pytest.approx(
            (efforts[0], (efforts[0] + efforts[1]) / 2, efforts[1])
        )
    # NMPC and PID of one sample fly the same draws and seed
    by_sample = {}
    for r in table:
        by_sample.setdefault((r["point"], r["sample"]), set()).add((r["seed"], r["wind.speed_mps"]))
    assert all(len(v) == 1 for v in by_sample.values())


@pytest.mark.campaign
def test_any_run_repeats_alone(harness_cli, local_campaign, tmp_path):
    out, _ = local_campaign
    row = rows(out / "summary.csv")[3]
    args = shlex.split(row["command"].split(" ", 1)[1])  # the words a shell gives the command
    harness_cli(*args, "--plant", "pointmass", "--out", tmp_path, "--no-figures", timeout=300)
    alone = json.loads((tmp_path / "summary.json").read_text())
    inside = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
    for key in ("outcome", "min_separation_m", "control_effort", "visibility", "seed"):
        assert alone[key] == inside[key], key


@pytest.mark.campaign
def test_dask_cluster_gives_the_same_summary(harness_cli, local_campaign, tmp_path, dask_cluster):
    out, sweep = local_campaign
    proc = harness_cli("batch", str(sweep), "--out", str(tmp_path / "dask"), "--scheduler", dask_cluster)
    assert proc.returncode == 0, proc.stderr
    assert rows(tmp_path / "dask" / "summary.csv") == rows(out / "summary.csv")


@pytest.mark.campaign
def test_sigkill_halfway_then_resume(harness_cli, tmp_path):
    sweep = sweep_file(tmp_path, samples=3)  # 12 runs
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness", "batch", str(sweep), "--out", str(out), "--workers", "1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 240
    while time.time() < deadline:
        done = [d for d in (out / "runs").glob("p*")] if (out / "runs").is_dir() else []
        if len(done) >= 4:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("p*")}
    assert 4 <= len(before) < 12
    assert json.loads((out / "campaign.json").read_text())["sweep"]["samples"] == 3  # written at the start
    resumed = harness_cli("batch", str(sweep), "--out", str(out), "--resume", "--workers", "2")
    assert resumed.returncode == 0, resumed.stderr
    after = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("p*")}
    assert len(after) == 12 and not list((out / "runs").glob(".tmp-*"))
    assert all(after[k] == v for k, v in before.items())  # nothing finished was redone
    table = rows(out / "summary.csv")
    assert sorted(r["run_id"] for r in table) == sorted(after)
    again = harness_cli("batch", str(sweep), "--out", str(out), "--resume")
    assert again.returncode == 0
    assert {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("p*")} == after
    refused = harness_cli("batch", str(sweep), "--out", str(out))
    assert refused.returncode == 2 and "--resume" in refused.stderr


@pytest.mark.campaign
def test_a_hanging_run_is_cut_off_and_recorded(harness_cli, tmp_path):
    path = tmp_path / "hang.toml"
    path.write_text(
        'name = "hang"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\ntimeout_s = 4\n'
        '[grid]\n"nmpc.solver" = ["gd"]\n"nmpc.max_iterations" = [100000000]\n'
        '"nmpc.gradient_tol" = [1e-300]\n'
    )
    start = time.time()
    proc = harness_cli("batch", str(path), "--out", str(tmp_path / "out"), "--workers", "1")
    assert time.time() - start < 60
    assert proc.returncode == 3  # a harness error: the run never flew
    (row,) = rows(tmp_path / "out" / "summary.csv")
    assert row["outcome"] == "error" and "timeout" in row["reason"]


@pytest.mark.cli
@pytest.mark.parametrize(
    "text, key",
    [
        ('name = "x"\n[grid]\n"wind.sped_mps" = [1.0]\n', "grid.wind.sped_mps"),
        ('name = "x"\n[random]\n"wind.speed_mps" = {dist = "gauss", mean = 0.0}\n', "random"),
        ('name = "x"\n[random]\n"wind.speed_mps" = {dist = "uniform", low = 1.0}\n', "random"),
        ('name = "x"\n[grid]\n"wind.speed_mps" = []\n', "grid"),
        ('name = "x"\nsampels = 3\n', "sampels"),
        ('name = "x"\n[grid]\n"wind.speed_mps" = [-1.0]\n', "grid.wind.speed_mps"),
    ],
)
def test_bad_sweep_file_exits_2(harness_cli, tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = harness_cli("batch", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2, proc.stderr
    assert str(path) in proc.stderr and key in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.unit
def test_builtin_sweeps_expand_into_their_runs():
    """Each built-in sweep yields run_count runs, distinct ids, every plant x controller of every
    grid point and sample, each with every swept key's value; its first run's scenario loads."""
    from harness.campaign.sweep import builtin_sweeps, expand, load_sweep
    from harness.config.scenario import load_scenario

    names = builtin_sweeps()
    assert {"paper-robustness", "wind", "turbulence", "airframe", "sensors", "timing"} <= set(names)
    for name in names:
        sweep, _, scenario = load_sweep(name)
        specs = list(expand(sweep, scenario))
        assert len(specs) == sweep.run_count == len({s.run_id for s in specs}), name
        laws = {(s.point, s.sample): set() for s in specs}
        for s in specs:
            laws[(s.point, s.sample)].add((s.plant, s.controller))
            assert set(s.values) == set(sweep.grid) | set(sweep.random), (name, s.run_id)
        every = {(p, c) for p in sweep.plants for c in sweep.controllers}
        assert all(found == every for found in laws.values()), name
        assert len(laws) == sweep.run_count // len(every)
        first = specs[0]
        load_scenario(first.scenario, first.overrides, first.seed)


@pytest.mark.unit
def test_wilson_interval_known_values():
    # checked against scipy.stats.binomtest(k, n).proportion_ci(method="wilson") and the quadratic's roots
    assert wilson_interval(8, 10) == pytest.approx((0.4901625, 0.9433178), abs=1e-7)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775328), abs=1e-7)
    assert wilson_interval(10, 10) == pytest.approx((0.7224672, 1.0), abs=1e-7)
    assert wilson_interval(5, 10) == pytest.approx((0.2365931, 0.7634069), abs=1e-7)
    for k, interval in WILSON_OF_2.items():
        assert wilson_interval(k, 2) == pytest.approx(interval, abs=1e-7)


# -- hardened input and faults --------------------------------------------------------------

TINY = """
name = "tiny"
plants = ["pointmass"]
controllers = ["nmpc"]
samples = {samples}
timeout_s = 60
[grid]
"duration_s" = [2.0]
{extra}
"""


def tiny_sweep(tmp_path, samples=2, extra="", name="tiny.toml"):
    path = tmp_path / name
    path.write_text(TINY.format(samples=samples, extra=extra))
    return path


def batch_main(sweep, out, *args):
    return main(["batch", str(sweep), "--out", str(out), "--workers", "2", *args])


def _grid_of(n_keys, n_values):
    keys = ("wind.speed_mps", "camera.mount_pitch_deg", "camera.mount_yaw_deg", "camera.mount_roll_deg")
    values = ", ".join(f"{0.1 * i:.1f}" for i in range(n_values))
    return "[grid]\n" + "".join(f'"{k}" = [{values}]\n' for k in keys[:n_keys])


@pytest.mark.cli
@pytest.mark.parametrize(
    "text, message",
    [
        ('[random]\n"wind.speed_mps" = {dist = "uniform", low = 2.0, high = 1.0}\n', "expected low <= high"),
        ('[random]\n"aircraft.mass_scale" = {dist = "loguniform", low = 1.2, high = 0.8}\n', "low <= high"),
        ('[random]\n"wind.speed_mps" = {dist = "uniform", low = nan, high = 1.0}\n', "finite number"),
        ('[random]\n"wind.speed_mps" = {dist = "uniform", low = 0.0, high = inf}\n', "finite number"),
        ('[random]\n"wind.speed_mps" = {dist = "normal", mean = 1.0, std = inf}\n', "finite number"),
        (
            '[random]\n"camera.pixel_noise_px" = {dist = "normal", mean = 0.0, std = 1.0}\n',
            "a normal draws outside the key's range [0, inf): give it low and high",
        ),
        (
            '[random]\n"camera.pixel_noise_px" = {dist = "normal", mean = 0.5, std = 1.0, low = -1.0, high = 2.0}\n',
            "normal draws from [-1, 2], outside the key's range [0, inf)",
        ),
        (
            '[random]\n"camera.pixel_noise_px" = {dist = "normal", mean = 0.0, std = 1.0, low = 5.0, high = 6.0}\n',
            "low and high keep",
        ),
        (
            '[random]\n"aircraft.mass_scale" = {dist = "uniform", low = 0.2, high = 1.0}\n',
            "uniform draws from [0.2, 1], outside the key's range (0.2, 5)",
        ),
        (
            '[random]\n"aircraft.mass_scale" = {dist = "loguniform", low = 0.5, high = 6.0}\n',
            "loguniform draws from [0.5, 6], outside the key's range (0.2, 5)",
        ),
        (
            '[random]\n"obstacles.0.radius_m" = {dist = "uniform", low = -1.0, high = 5.0}\n',
            "outside the key's range (0, inf)",
        ),
        ('[random]\n"wind.speed_mps" = {dist = "choice", values = [1.0, -1.0]}\n', "-1.0"),
        (
            '[random]\n"wind.turbulence_severity" = {dist = "uniform", low = 1.0, high = 7.0}\n',
            "the key takes int values, uniform draws fractions: use choice",
        ),
        ('[random]\n"seed" = {dist = "uniform", low = 0.0, high = 9.0}\n', "the key takes int values"),
        (
            '[grid]\n"aircraft.mass_scale" = [0.9, 1.1]\n',
            "key 'grid.aircraft.mass_scale': only the jsbsim plant reads it, and these runs fly pointmass",
        ),
        (
            '[random]\n"wind.turbulence_severity" = {dist = "choice", values = [2, 5]}\n',
            "key 'random.wind.turbulence_severity': only the jsbsim plant reads it",
        ),
        pytest.param(
            _grid_of(4, 100), "100,000,000 runs, more than the limit of 100,000; pass --yes", id="1e8"
        ),
        # the name is a folder under reports/campaigns/: it must not climb out, nor be absolute
        ('name = "../../../escaped"\n', "key 'name': expected at most 64 letters, digits, '_', '-' or '.'"),
        ('name = "/tmp/escaped"\n', "key 'name': expected at most 64 letters, digits, '_', '-' or '.'"),
    ],
)
def test_bad_sweep_input_exits_2_with_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text('plants = ["pointmass"]\ncontrollers = ["nmpc"]\n' + text)
    start = time.time()
    assert batch_main(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert time.time() - start < 10
    assert err.count("\n") == 1 and str(path) in err and message in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.cli
def test_binary_sweep_file_exits_2(tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    assert batch_main(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err == f"error: {path}: not a text file: expected TOML in UTF-8\n"


@pytest.mark.unit
def test_builtin_sweeps_stay_inside_their_keys_bounds():
    """Every draw of every built-in sweep (its first 200 samples) makes a valid scenario."""
    from harness.campaign.sweep import builtin_sweeps, draw, load_sweep
    from harness.config.scenario import load_scenario

    for name in builtin_sweeps():
        sweep, _, scenario = load_sweep(name)
        for sample in range(200):
            values = draw(sweep, 0, sample)
            load_scenario(scenario, tuple(f"{k}={v!r}".lower() for k, v in values.items() if k != "seed"))


@pytest.mark.unit
def test_truncated_normal_is_deterministic_and_inside_its_bounds(tmp_path):
    from harness.campaign.sweep import draw, load_sweep

    path = tiny_sweep(
        tmp_path,
        extra='[random]\n"camera.pixel_noise_px" = {dist = "normal", mean = 0.0, std = 1.0, low = 0.0, high = 1.5}',
    )
    sweep, _, _ = load_sweep(str(path))
    values = [draw(sweep, 0, s)["camera.pixel_noise_px"] for s in range(500)]
    assert values == [draw(sweep, 0, s)["camera.pixel_noise_px"] for s in range(500)]
    assert 0.0 <= min(values) < 0.05 and 1.45 < max(values) <= 1.5
    assert sum(values) / len(values) == pytest.approx(0.61, abs=0.05)  # mean of N(0, 1) on [0, 1.5]: 0.6119


@pytest.mark.campaign
def test_too_many_runs_need_yes(tmp_path, capsys, monkeypatch):
    import harness.campaign.sweep

    monkeypatch.setattr(harness.campaign.sweep, "MAX_RUNS", 1)
    path = tiny_sweep(tmp_path, samples=2)
    assert batch_main(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err == f"error: {path}: 2 runs, more than the limit of 1; pass --yes to run them\n"
    assert batch_main(path, tmp_path / "out", "--yes") == 1  # ran: 2 s is too short to arrive
    assert len(rows(tmp_path / "out" / "summary.csv")) == 2


@pytest.mark.campaign
def test_a_seed_key_sets_the_runs_seed(tmp_path):
    out = tmp_path / "out"
    assert batch_main(tiny_sweep(tmp_path, samples=1, extra='"seed" = [5, 7]'), out) == 1
    table = rows(out / "summary.csv")
    assert [r["seed"] for r in table] == ["5", "7"]
    for r in table:
        assert json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())["seed"] == int(r["seed"])
        assert f"--seed {r['seed']}" in r["command"] and "seed=" not in r["command"]

    from harness.campaign.sweep import expand, load_sweep

    drawn = tiny_sweep(tmp_path, samples=6, extra='[random]\n"seed" = {dist = "choice", values = [11, 13]}')
    sweep, _, scenario = load_sweep(str(drawn))
    assert {spec.seed for spec in expand(sweep, scenario)} == {11, 13}


@pytest.mark.campaign
def test_a_scenario_key_makes_the_geometry_a_dimension(tmp_path, capsys):
    """grid.scenario: built-in names and paths relative to the sweep file, each run loading its own,
    its command repeating it; a name that is no scenario exits 2 naming grid.scenario."""
    from harness.config.scenario import load_scenario

    (tmp_path / "mine.toml").write_text("duration_s = 3.0\n[uav]\nheading_deg = 30.0\n")
    out = tmp_path / "out"
    assert (
        batch_main(tiny_sweep(tmp_path, samples=1, extra='"scenario" = ["head-on", "mine.toml"]'), out) == 1
    )
    table = {Path(r["scenario"]).name: r for r in rows(out / "summary.csv")}
    assert set(table) == {"head-on", "mine.toml"}
    for name, r in table.items():
        run_dir = out / "runs" / r["run_id"]
        expected = load_scenario(str(tmp_path / name) if name.endswith(".toml") else name)
        summary = json.loads((run_dir / "summary.json").read_text())
        assert set(summary["min_separation_m"]) == {o.name for o in expected.obstacles}
        with gzip.open(run_dir / "trace.csv.gz", "rt") as fh:
            first = next(csv.DictReader(fh))
        assert float(first["psi_deg"]) == pytest.approx(expected.uav.heading_deg, abs=1e-6)
        assert (
            r["command"].startswith(f"harness run {shlex.quote(r['scenario'])} ")
            and "scenario=" not in r["command"]
        )
    bad = tiny_sweep(tmp_path, samples=1, extra='"scenario" = ["paper", "no-such-geometry"]', name="bad.toml")
    assert batch_main(bad, tmp_path / "bad-out") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "key 'grid.scenario': 'no-such-geometry': no such file" in err, err


@pytest.mark.cli
def test_a_quote_in_a_value_keeps_the_command_repeatable(tmp_path):
    import shlex

    from harness.campaign.sweep import expand, load_sweep
    from harness.cli import build_parser
    from harness.config.scenario import load_scenario

    path = tiny_sweep(tmp_path, samples=1, extra='"aircraft.model" = ["it\'s"]')
    path.write_text(path.read_text().replace('"pointmass"', '"jsbsim"'))  # the plant that reads it
    sweep, _, scenario = load_sweep(str(path))
    (spec,) = expand(sweep, scenario)
    args = build_parser().parse_args(shlex.split(spec.command)[1:])
    repeated = load_scenario(args.scenario, tuple(args.overrides), args.seed)
    assert repeated.aircraft.model == "it's" and repeated.duration_s == 2.0 and repeated.seed == spec.seed


@pytest.mark.campaign
def test_an_unwritable_run_folder_fails_that_run_and_the_campaign_goes_on(tmp_path):
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / "p000-s0001-pointmass-nmpc").write_text("in the way\n")  # a file where the folder goes
    assert batch_main(tiny_sweep(tmp_path, samples=4), out) == 1
    table = {r["run_id"]: r for r in rows(out / "summary.csv")}
    assert len(table) == 4
    blocked = table.pop("p000-s0001-pointmass-nmpc")
    assert blocked["outcome"] == "error" and blocked["passed"] == "False"
    assert "could not write its run folder: NotADirectoryError" in blocked["reason"]
    assert all(r["outcome"] == "timeout" for r in table.values())
    assert sorted(finished_runs(out)) == sorted(table)
    assert not list((out / "runs").glob(".tmp-*"))


@pytest.mark.campaign
def test_a_truncated_summary_is_redone_on_resume(tmp_path):
    sweep, out = tiny_sweep(tmp_path, samples=3), tmp_path / "out"
    assert batch_main(sweep, out) == 1
    broken = out / "runs" / "p000-s0001-pointmass-nmpc"
    text = (broken / "summary.json").read_text()
    (broken / "summary.json").write_text(text[: len(text) // 2])
    (broken / "stale.txt").write_text("from the killed run\n")
    assert sorted(finished_runs(out)) == ["p000-s0000-pointmass-nmpc", "p000-s0002-pointmass-nmpc"]
    assert unreadable_runs(out) == [broken]
    before = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").iterdir()}
    del before[broken.name]
    assert batch_main(sweep, out, "--resume") == 1
    redone = json.loads((broken / "summary.json").read_text())
    assert redone["run_id"] == broken.name and redone["outcome"] == json.loads(text)["outcome"]
    assert not (broken / "stale.txt").exists()  # the folder was replaced
    assert unreadable_runs(out) == [] and len(rows(out / "summary.csv")) == 3
    assert {d: (out / "runs" / d / "summary.json").stat().st_mtime_ns for d in before} == before


@pytest.mark.campaign
@pytest.mark.parametrize("change", ["samples", "scenario"])
def test_resume_with_a_changed_sweep_is_refused(tmp_path, capsys, change):
    scenario = tmp_path / "scenario.toml"
    scenario.write_text("duration_s = 2.0\n")
    sweep, out = tiny_sweep(tmp_path, samples=1, extra='"wind.speed_mps" = [0.0]'), tmp_path / "out"
    sweep.write_text('scenario = "scenario.toml"\n' + sweep.read_text())
    assert batch_main(sweep, out) == 1
    capsys.readouterr()
    if change == "samples":
        sweep.write_text(sweep.read_text().replace("samples = 1", "samples = 2"))
        expected = "--resume with a changed sweep (samples differ from"
    else:
        scenario.write_text("duration_s = 2.0\n[wind]\nspeed_mps = 1.0\n")
        expected = "--resume with a changed sweep (scenario (its content) differ from"
    assert batch_main(sweep, out, "--resume") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(out) in err and expected in err, err
    assert len(finished_runs(out)) == 1


@pytest.mark.campaign
def test_local_runs_are_scheduled_a_bounded_window_at_a_time(tmp_path, monkeypatch):
    import harness.campaign.batch
    import harness.campaign.runtime

    pulled, ahead = [0], []
    expand = harness.campaign.batch.expand

    def counting(*args, **kw):
        for spec in expand(*args, **kw):
            pulled[0] += 1
            yield spec

    class Bar:  # records how many runs were taken from the expansion but not finished
        n = 0

        def update(self, k):
            self.n += k
            ahead.append(pulled[0] - self.n)

        def set_postfix(self, **kw):
            pass

        def close(self):
            pass

    monkeypatch.setattr(harness.campaign.batch, "expand", counting)
    monkeypatch.setattr(harness.campaign.batch, "progress", lambda total, initial: Bar())
    path = tiny_sweep(tmp_path, samples=12)
    assert main(["batch", str(path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 1
    assert pulled[0] == 12 and len(ahead) == 12
    assert max(ahead) < harness.campaign.runtime.WINDOW_PER_WORKER * 1


@pytest.mark.campaign
def test_runs_that_errored_are_counted_apart_and_exit_3(tmp_path, capsys):
    """Runs cut off by the harness's timeout never flew: they are no requirement failure
    (exit 3, a harness error, counted apart in the summary line and campaign.json)."""
    path = tiny_sweep(tmp_path, samples=2)
    # 200 s of flight take seconds of wall time: cut off at 0.01 s whatever the machine's speed
    text = path.read_text().replace("timeout_s = 60", "timeout_s = 0.01")
    path.write_text(text.replace('"duration_s" = [2.0]', '"duration_s" = [200.0]'))
    assert batch_main(path, tmp_path / "out") == 3
    printed = capsys.readouterr().out
    assert "2 runs, 0 failed a requirement, 2 runs errored (harness errors, not the law's)" in printed
    assert "no run flew (2 errored)" in printed
    campaign = json.loads((tmp_path / "out" / "campaign.json").read_text())
    assert (campaign["runs_failed"], campaign["runs_errored"]) == (0, 2)
    (point,) = campaign["points"]
    assert (point["runs"], point["errored"], point["success_rate"]) == (2, 2, None)


@pytest.mark.campaign
def test_previous_outputs_of_the_same_campaign_are_listed_and_anything_else_refused(tmp_path):
    """What validate may replace in DIR/campaign: the files a campaign of the same sweep wrote,
    never a file the harness did not write, nor another campaign."""
    from harness.campaign.batch import CampaignError, previous_outputs
    from harness.campaign.rundirs import remove_outputs
    from harness.campaign.sweep import load_sweep

    path, out = tiny_sweep(tmp_path, samples=2), tmp_path / "out"
    assert batch_main(path, out) == 1
    sweep, _, scenario = load_sweep(str(path))
    own = previous_outputs(out, sweep, scenario)
    assert sorted(p.name for p in own) == sorted([*finished_runs(out), "campaign.json", "summary.csv"])
    (out / "runs" / "p000-s0000-pointmass-nmpc" / "notes.txt").write_text("mine\n")
    with pytest.raises(CampaignError, match="holds files the harness did not write"):
        previous_outputs(out, sweep, scenario)
    other, _, _ = load_sweep(str(tiny_sweep(tmp_path, samples=3, name="other.toml")))
    with pytest.raises(CampaignError, match="not a previous output of campaign 'tiny'"):
        previous_outputs(out, other, scenario)
    (out / "runs" / "p000-s0000-pointmass-nmpc" / "notes.txt").unlink()
    remove_outputs(previous_outputs(out, sweep, scenario))
    assert sorted(p.name for p in out.rglob("*")) == ["runs"]


@pytest.mark.campaign
def test_the_local_pool_has_no_more_workers_than_runs(tmp_path, monkeypatch, capsys):
    """--workers at its most (4 x the cores, at least 4) for 2 runs forks 2 processes (batch),
    and a search's pool no more than its budget (falsify); one more worker is refused."""
    import pebble

    from harness.falsify.search import Spec, open_search_executor

    sizes, pool, most = [], pebble.ProcessPool, 4 * os.cpu_count()

    def recording(max_workers, **kw):
        sizes.append(max_workers)
        return pool(max_workers=max_workers, **kw)

    monkeypatch.setattr(pebble, "ProcessPool", recording)
    assert (
        main(["batch", str(tiny_sweep(tmp_path)), "--out", str(tmp_path / "out"), "--workers", str(most)])
        == 1
    )
    spec = Spec(budget=3, space={"wind.speed_mps": {"low": 0.0, "high": 1.0}})
    open_search_executor(tmp_path / "f", spec, most, None).close()
    assert sizes == [2, 3]
    assert (
        main(["batch", str(tiny_sweep(tmp_path)), "--out", str(tmp_path / "o2"), "--workers", str(most + 1)])
        == 2
    )
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1 and f"argument --workers: expected at most {most} local worker processes" in err
    )
    assert not (tmp_path / "o2").exists()


@pytest.mark.cli
def test_a_scheduler_that_does_not_answer_is_refused_before_anything_is_written(tmp_path, capsys):
    import socket

    pytest.importorskip("distributed")  # without it: the next test

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    start = time.monotonic()
    assert (
        main(["batch", str(tiny_sweep(tmp_path)), "--out", str(tmp_path / "out"), "--scheduler", address])
        == 2
    )
    assert time.monotonic() - start < 25  # within the 10 s connect timeout, not distributed's 30 s
    err = capsys.readouterr().err
    assert (
        err.startswith(f"error: --scheduler {address}: no Dask scheduler answered (") and err.count("\n") == 1
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.cli
def test_a_scheduler_without_dask_installed_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if the dask extra were not installed
    out = tmp_path / "out"
    assert (
        main(["batch", str(tiny_sweep(tmp_path)), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    )
    err = capsys.readouterr().err
    assert err == "error: --scheduler tcp://127.0.0.1:1: Dask is not installed (pip install -e '.[dask]')\n"
    assert not out.exists()
