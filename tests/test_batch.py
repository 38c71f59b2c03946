"""Campaigns: sweep files, Dask against local processes, kill and resume,
timeouts, bad input, repeatable runs (issue 6)."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.batch import TIMING_COLUMNS, wilson_interval

SWEEP = """
name = "t"
scenario = "paper"
plants = ["pointmass"]
controllers = ["nmpc", "pid"]
samples = {samples}
timeout_s = {timeout}
[grid]
"wind.speed_mps" = [0.0, 1.0]
"duration_s" = [{duration}]
[random]
"camera.pixel_noise_px" = {{dist = "uniform", low = 0.0, high = 1.0}}
"aircraft.mass_scale" = {{dist = "loguniform", low = 0.9, high = 1.1}}
"tracker.enabled" = {{dist = "choice", values = [true, false]}}
"""


def sweep_file(tmp_path, samples=2, timeout=120, duration=200.0, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(SWEEP.format(samples=samples, timeout=timeout, duration=duration))
    return path


def harness(*args, timeout=600, **kw):
    return subprocess.run(
        [sys.executable, "-m", "harness", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        **kw,
    )


def rows(path: Path, drop=TIMING_COLUMNS):
    with open(path, newline="") as fh:
        out = list(csv.DictReader(fh))
    for r in out:
        for k in drop:
            r.pop(k)
    return out


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("local")
    proc = harness("batch", str(sweep_file(tmp)), "--out", str(tmp / "out"), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    return tmp / "out", sweep_file(tmp)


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
    assert campaign["sweep"]["grid"]["wind.speed_mps"] == [0.0, 1.0]
    for point in campaign["points"]:
        lo, hi = point["success_ci95"]
        assert lo <= point["success_rate"] <= hi
        assert point["min_separation_m"]["min"] <= point["min_separation_m"]["median"]
    # NMPC and PID of one sample fly the same draws and seed
    by_sample = {}
    for r in table:
        by_sample.setdefault((r["point"], r["sample"]), set()).add((r["seed"], r["camera.pixel_noise_px"]))
    assert all(len(v) == 1 for v in by_sample.values())


def test_any_run_repeats_alone(local_campaign, tmp_path):
    out, _ = local_campaign
    row = rows(out / "summary.csv")[3]
    args = row["command"].split(" ", 1)[1]
    cmd = f"{sys.executable} -m harness {args} --plant pointmass --out {tmp_path} --no-figures"
    subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=300, check=False)
    alone = json.loads((tmp_path / "summary.json").read_text())
    inside = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
    for key in ("outcome", "min_separation_m", "control_effort", "visibility", "seed"):
        assert alone[key] == inside[key], key


def test_dask_cluster_gives_the_same_summary(local_campaign, tmp_path):
    pytest.importorskip("distributed")
    out, sweep = local_campaign
    port = free_port()
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    scheduler = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    time.sleep(3)
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            f"tcp://127.0.0.1:{port}",
            "--nworkers",
            "2",
            "--nthreads",
            "1",
            "--no-dashboard",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    try:
        time.sleep(5)
        proc = harness(
            "batch", str(sweep), "--out", str(tmp_path / "dask"), "--scheduler", f"tcp://127.0.0.1:{port}"
        )
        assert proc.returncode == 0, proc.stderr
    finally:
        for p in (worker, scheduler):
            p.terminate()
            p.wait(timeout=30)
    assert rows(tmp_path / "dask" / "summary.csv") == rows(out / "summary.csv")


def test_sigkill_halfway_then_resume(tmp_path):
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
    resumed = harness("batch", str(sweep), "--out", str(out), "--resume", "--workers", "2")
    assert resumed.returncode == 0, resumed.stderr
    after = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("p*")}
    assert len(after) == 12 and not list((out / "runs").glob(".tmp-*"))
    assert all(after[k] == v for k, v in before.items())  # nothing finished was redone
    table = rows(out / "summary.csv")
    assert sorted(r["run_id"] for r in table) == sorted(after)
    again = harness("batch", str(sweep), "--out", str(out), "--resume")
    assert again.returncode == 0
    assert {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("p*")} == after
    refused = harness("batch", str(sweep), "--out", str(out))
    assert refused.returncode == 2 and "--resume" in refused.stderr


def test_a_hanging_run_is_cut_off_and_recorded(tmp_path):
    path = tmp_path / "hang.toml"
    path.write_text(
        'name = "hang"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\ntimeout_s = 4\n'
        '[grid]\n"nmpc.solver" = ["gd"]\n"nmpc.max_iterations" = [100000000]\n'
        '"nmpc.gradient_tol" = [1e-300]\n'
    )
    start = time.time()
    proc = harness("batch", str(path), "--out", str(tmp_path / "out"), "--workers", "1")
    assert time.time() - start < 60
    assert proc.returncode == 1
    (row,) = rows(tmp_path / "out" / "summary.csv")
    assert row["outcome"] == "error" and "timeout" in row["reason"]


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
def test_bad_sweep_file_exits_2(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = harness("batch", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2, proc.stderr
    assert str(path) in proc.stderr and key in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_builtin_sweeps_load():
    from harness.sweep import builtin_sweeps, expand, load_sweep

    names = builtin_sweeps()
    assert {"paper-robustness", "wind", "turbulence", "airframe", "sensors", "timing"} <= set(names)
    for name in names:
        sweep, _, scenario = load_sweep(name)
        assert expand(sweep, scenario)


def test_wilson_interval_known_values():
    assert wilson_interval(10, 10)[0] == pytest.approx(0.7225, abs=1e-4)
    assert wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
