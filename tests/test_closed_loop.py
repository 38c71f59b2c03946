"""Closed-loop acceptance on the point-mass plant (issue 2's 'done when'),
with the same parameters for every geometry: no per-scenario tuning."""

import json
import subprocess
import sys

import numpy as np
import pytest
from rounding import ROUNDING_TOLERANCE_M

from harness.closed_loop import run
from harness.scenario import load_scenario

CONTRACT_TRACE = [
    "t_s",
    "x_m",
    "y_m",
    "z_m",
    "airspeed_mps",
    "gamma_deg",
    "psi_deg",
    "phi_deg",
    "theta_deg",
    "u_gamma_cmd",
    "u_psi_cmd",
    "dest_lat_deg",
    "dest_lon_deg",
    "dest_visible",
    "solve_ms",
]


@pytest.fixture(scope="module")
def paper_runs():
    scenario = load_scenario("paper")
    return {c: run(scenario, "pointmass", c) for c in ("nmpc", "pid")}


def assert_nmpc_meets_requirements(summary, scenario):
    assert summary["outcome"] == "reached", summary["reason"]
    assert summary["requirements"] == {
        "reached": True,
        "no_collision": True,
        "visibility": True,
        "input_bounds": True,
        "solver": True,
    }
    for o in scenario.obstacles:
        assert summary["min_separation_m"][o.name] > o.radius_m
    vis = summary["visibility"]
    assert max(vis["max_abs_lat_deg"], vis["max_abs_lon_deg"]) <= 15.0 and vis["time_outside_s"] == 0.0
    nm = scenario.nmpc
    inp = summary["inputs"]
    assert nm.u_gamma_min_mps2 <= inp["u_gamma_min"] <= inp["u_gamma_max"] <= nm.u_gamma_max_mps2
    assert inp["u_psi_max_abs"] <= nm.u_psi_max_mps2 and summary["solver"]["failures"] == 0


def test_paper_nmpc_reaches_with_visibility_and_inputs(paper_runs):
    assert_nmpc_meets_requirements(paper_runs["nmpc"].summary, load_scenario("paper"))


def test_paper_pid_completes_without_collision_and_saturates(paper_runs):
    s = paper_runs["pid"].summary
    assert s["outcome"] == "reached" and s["requirements"]["no_collision"]
    assert s["inputs"]["saturated_fraction"] > 0.0  # its inputs are cut off at the limits


def test_nmpc_uses_less_effort_than_pid(paper_runs):
    ratio = paper_runs["nmpc"].summary["control_effort"] / paper_runs["pid"].summary["control_effort"]
    assert ratio < 1.0


def test_trace_has_contract_columns_and_obstacle_separations(paper_runs):
    trace = paper_runs["nmpc"].trace
    for key in CONTRACT_TRACE + ["sep_static_m", "sep_moving_m"]:
        assert key in trace
    np.testing.assert_allclose(np.diff(trace["t_s"]), 0.05, atol=1e-9)
    # separations in the trace are the true centre distances
    d = np.hypot(np.hypot(trace["x_m"] + 450.0, trace["y_m"] + 30.0), trace["z_m"] - 77.0)
    np.testing.assert_allclose(trace["sep_static_m"], d, rtol=1e-9)


@pytest.mark.parametrize("name", ["mirror", "head-on", "slalom", "heading-off"])
def test_nmpc_passes_held_out_geometries(name):
    scenario = load_scenario(name)
    assert_nmpc_meets_requirements(run(scenario, "pointmass", "nmpc").summary, scenario)


def test_mirror_image_gives_mirrored_trajectory(paper_runs):
    mirrored = run(load_scenario("mirror"), "pointmass", "nmpc").trace
    original = paper_runs["nmpc"].trace
    n = min(len(mirrored["t_s"]), len(original["t_s"]))
    # the mirror differs from the original by rounding (tests/rounding.py)
    np.testing.assert_allclose(mirrored["y_m"][:n], -original["y_m"][:n], atol=ROUNDING_TOLERANCE_M)
    np.testing.assert_allclose(mirrored["x_m"][:n], original["x_m"][:n], atol=ROUNDING_TOLERANCE_M)


def test_unseen_obstacle_on_collision_course_is_reported_as_collision(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "harness", "run", "blind-collision", "--out", str(tmp_path), "--no-figures"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "collision" and not summary["passed"]
    assert "crossing" in summary["reason"]


def test_same_seed_same_trace_other_seed_differs():
    sets = ("camera.pixel_noise_px=1.0", "sensors.range_noise_m=0.5", "duration_s=30")
    a = run(load_scenario("paper", sets, seed=7), "pointmass", "nmpc").trace
    b = run(load_scenario("paper", sets, seed=7), "pointmass", "nmpc").trace
    c = run(load_scenario("paper", sets, seed=8), "pointmass", "nmpc").trace
    for key in a:
        if key != "solve_ms":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert not np.array_equal(a["u_psi_cmd"], c["u_psi_cmd"])


def test_cli_run_writes_contract_outputs(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "harness",
            "run",
            "paper",
            "--controller",
            "nmpc,pid",
            "--out",
            str(tmp_path),
            "--set",
            "duration_s=20",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr  # 20 s is too short to arrive: a requirement fails
    for c in ("nmpc", "pid"):
        summary = json.loads((tmp_path / c / "summary.json").read_text())
        assert summary["outcome"] == "timeout" and summary["controller"] == c
        for key in (
            "scenario",
            "plant",
            "seed",
            "sim_time_s",
            "wall_time_s",
            "realtime_factor",
            "final_distance_m",
            "min_separation_m",
            "visibility",
            "inputs",
            "control_effort",
            "solver",
            "requirements",
            "passed",
        ):
            assert key in summary
        header = (tmp_path / c / "trace.csv").read_text().splitlines()[0].split(",")
        assert set(CONTRACT_TRACE) <= set(header)
    for fig in ("fig7b_trajectory_3d.png", "fig8_planes.png", "fig9_los.png", "fig10_inputs.png"):
        assert (tmp_path / fig).stat().st_size > 10_000


def test_plant_perception_and_controller_plug_in_as_objects():
    """A new law and a new perception pipeline fly without editing the loop."""
    from controllers.types import ControlResult
    from harness.perception import GeometricPerception
    from harness.plants.pointmass import PointMassPlant

    class Straight:  # holds level flight, sees nothing
        def initial_memory(self):
            return ()

        def solve(self, vehicle, scene, memory):
            u = np.array([9.81, 0.0])
            return ControlResult(u, u, False, "ok", 0.0, memory=memory)

    class Counting(GeometricPerception):
        calls = 0

        def perceive(self, state, world):
            Counting.calls += 1
            return super().perceive(state, world)

    scenario = load_scenario("paper", ("duration_s=10",))
    result = run(scenario, PointMassPlant(scenario), Straight(), perception=Counting(scenario))
    assert Counting.calls == len(result.trace["t_s"]) == 200
    assert np.allclose(result.trace["psi_deg"], 0.0) and result.summary.controller == "straight"
    assert result.summary.outcome == "timeout" and result.summary.explanation
