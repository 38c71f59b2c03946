"""Closed-loop acceptance on the point-mass plant (the paper system's acceptance),
with the same parameters for every geometry: no per-scenario tuning."""

import json

import numpy as np
import pytest
from rounding import ROUNDING_TOLERANCE_M

from controllers.design_model import GRAVITY_MPS2
from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run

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
def paper_runs(flown_run):
    return {c: flown_run("paper", "pointmass", c) for c in ("nmpc", "pid")}


def assert_nmpc_meets_requirements(summary, scenario):
    assert summary.outcome == "reached", summary.reason
    assert summary.requirements.failed() == []
    for o in scenario.obstacles:
        assert summary.min_separation_m[o.name] > o.radius_m
    vis = summary.visibility
    assert max(vis.max_abs_lat_deg, vis.max_abs_lon_deg) <= 15.0 and vis.time_outside_s == 0.0
    nm = scenario.nmpc
    inp = summary.inputs
    assert nm.u_gamma_min_mps2 <= inp.u_gamma_min <= inp.u_gamma_max <= nm.u_gamma_max_mps2
    assert inp.u_psi_max_abs <= nm.u_psi_max_mps2 and summary.solver.failures == 0


@pytest.mark.loop
def test_paper_nmpc_reaches_with_visibility_and_inputs(paper_runs):
    assert_nmpc_meets_requirements(paper_runs["nmpc"].summary, load_scenario("paper"))


@pytest.mark.loop
def test_paper_pid_completes_without_collision_and_saturates(paper_runs):
    s = paper_runs["pid"].summary
    assert s.outcome == "reached" and s.requirements.no_collision
    assert s.inputs.saturated_fraction > 0.0  # its inputs are cut off at the limits


@pytest.mark.loop
def test_nmpc_uses_a_fifth_less_effort_than_pid(paper_runs):
    """The documented effort ratio (docs/results/pointmass.md), 0.80 (3.40 / 4.25). Measured: moving the start by 2 m (y -38,
    -42; x -598 with z 72) moves it by at most 0.003 (0.798-0.799); sensor noise (0.5 px, 0.5 m,
    seeds 1-5) by 0.03 (0.769-0.773): 0.01 admits the first, not a shift the size of the second."""
    ratio = paper_runs["nmpc"].summary.control_effort / paper_runs["pid"].summary.control_effort
    assert ratio == pytest.approx(0.80, abs=0.01)


@pytest.mark.loop
def test_trace_has_contract_columns_and_obstacle_separations(paper_runs):
    trace = paper_runs["nmpc"].trace
    for key in CONTRACT_TRACE + ["sep_static_m", "sep_moving_m"]:
        assert key in trace
    np.testing.assert_allclose(np.diff(trace["t_s"]), 0.05, atol=1e-9)
    # separations in the trace are the true centre distances
    d = np.hypot(np.hypot(trace["x_m"] + 450.0, trace["y_m"] + 30.0), trace["z_m"] - 77.0)
    np.testing.assert_allclose(trace["sep_static_m"], d, rtol=1e-9)


@pytest.mark.loop
@pytest.mark.parametrize("name", ["mirror", "head-on", "slalom", "heading-off"])
def test_nmpc_passes_held_out_geometries(flown_run, name):
    scenario = load_scenario(name)
    assert_nmpc_meets_requirements(flown_run(scenario, "pointmass", "nmpc").summary, scenario)


@pytest.mark.loop
def test_mirror_image_gives_mirrored_trajectory(flown_run, paper_runs):
    mirrored = flown_run("mirror", "pointmass", "nmpc").trace
    original = paper_runs["nmpc"].trace
    n = min(len(mirrored["t_s"]), len(original["t_s"]))
    # the mirror differs from the original by rounding (tests/rounding.py)
    np.testing.assert_allclose(mirrored["y_m"][:n], -original["y_m"][:n], atol=ROUNDING_TOLERANCE_M)
    np.testing.assert_allclose(mirrored["x_m"][:n], original["x_m"][:n], atol=ROUNDING_TOLERANCE_M)


@pytest.mark.cli
def test_unseen_obstacle_on_collision_course_is_reported_as_collision(harness_cli, tmp_path):
    proc = harness_cli("run", "blind-collision", "--out", tmp_path, "--no-figures", timeout=300)
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "collision" and not summary["passed"]
    assert "crossing" in summary["reason"]


@pytest.mark.loop
def test_same_seed_same_trace_other_seed_differs():
    sets = ("camera.pixel_noise_px=1.0", "sensors.range_noise_m=0.5", "duration_s=30")
    a = run(load_scenario("paper", sets, seed=7), "pointmass", "nmpc").trace
    b = run(load_scenario("paper", sets, seed=7), "pointmass", "nmpc").trace
    c = run(load_scenario("paper", sets, seed=8), "pointmass", "nmpc").trace
    for key in a:
        if key != "solve_ms":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert not np.array_equal(a["u_psi_cmd"], c["u_psi_cmd"])


@pytest.mark.cli
def test_cli_run_writes_contract_outputs(harness_cli, tmp_path):
    proc = harness_cli(
        "run", "paper", "--controller", "nmpc,pid", "--out", tmp_path, "--set", "duration_s=20", timeout=300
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


@pytest.mark.loop
def test_plant_perception_and_controller_plug_in_as_objects():
    """A new law and a new perception pipeline fly without editing the loop."""
    from controllers.types import ControlResult
    from harness.perception import GeometricPerception
    from harness.plants.pointmass import PointMassPlant

    class Straight:  # holds level flight, sees nothing
        name = "straight"
        warmed_before_solving = None

        def warm_up(self):
            Straight.warmed_before_solving = Straight.warmed_before_solving is None

        def initial_memory(self):
            return ()

        def solve(self, vehicle, scene, memory):
            if Straight.warmed_before_solving is None:
                Straight.warmed_before_solving = False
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
    assert Straight.warmed_before_solving  # the optional hook, once and before the first solve
    assert result.plant == "pointmass" and result.perception == "geometric"
    assert result.summary.outcome == "timeout" and result.summary.explanation


@pytest.mark.unit
def test_nmpc_warm_up_changes_no_solve():
    """The loop warms the NMPC up before the run (compiling its kernels); a solve sequence after
    a warm-up must equal the same sequence without one, warm start and inverse Hessian included."""
    from controllers.types import ImageObject, Scene, VehicleState
    from harness.sim.closed_loop import WarmsUp, make_controller

    scenario = load_scenario("paper")
    vehicle = VehicleState(5.0, 0.02, 0.1, (-600.0, -40.0, -70.0))
    scene = Scene(ImageObject("destination", 40.0, -12.0, 600.0), (ImageObject("static", -30.0, 5.0, 180.0),))

    def sequence(warm):
        nmpc = make_controller(scenario, "nmpc")
        assert isinstance(nmpc, WarmsUp)
        if warm:
            nmpc.warm_up()
        first = nmpc.solve(vehicle, scene, nmpc.initial_memory())
        return first, nmpc.solve(vehicle, scene, first.memory)

    for cold, warmed in zip(sequence(False), sequence(True)):
        np.testing.assert_array_equal(cold.u, warmed.u)
        np.testing.assert_array_equal(cold.memory.inputs, warmed.memory.inputs)
        np.testing.assert_array_equal(cold.memory.inverse_hessian, warmed.memory.inverse_hessian)
    assert not isinstance(make_controller(scenario, "pid"), WarmsUp)  # nothing compiled to load


# -- the steady wind on the point-mass plant (eq. 1 is flight through the air mass) ------------


def _fly_pointmass(u, seconds, *sets):
    """The point-mass plant's start and end states under a constant input."""
    from harness.plants.pointmass import PointMassPlant

    scenario = load_scenario("paper", ("uav.heading_deg=0", "uav.flight_path_deg=0", *sets))
    plant = PointMassPlant(scenario)
    start = end = plant.reset()
    for _ in range(round(seconds / scenario.control_dt_s)):
        end = plant.step(u, scenario.control_dt_s)
    return start, end


@pytest.mark.unit
def test_pointmass_crosswind_drifts_the_track_by_the_wind_triangle():
    level = (GRAVITY_MPS2, 0.0)
    start, end = _fly_pointmass(level, 20.0, "wind.speed_mps=3", "wind.direction_deg=270")  # blows east
    assert end.position_ned_m - start.position_ned_m == pytest.approx([5.0 * 20.0, 3.0 * 20.0, 0.0])
    assert end.velocity_ned_mps == pytest.approx([5.0, 3.0, 0.0])  # air velocity + wind
    assert end.airspeed_mps == 5.0 and end.heading_rad == pytest.approx(0.0)  # the nose stays north
    assert np.degrees(end.psi_rad) == pytest.approx(np.degrees(np.arctan2(3.0, 5.0)))  # course over ground


@pytest.mark.unit
def test_pointmass_headwind_slows_the_ground_speed_by_the_wind():
    level = (GRAVITY_MPS2, 0.0)
    _, calm = _fly_pointmass(level, 10.0)
    start, windy = _fly_pointmass(level, 10.0, "wind.speed_mps=2", "wind.direction_deg=0")
    assert np.linalg.norm(calm.velocity_ned_mps) - np.linalg.norm(windy.velocity_ned_mps) == pytest.approx(
        2.0
    )
    assert windy.position_ned_m[0] - start.position_ned_m[0] == pytest.approx(3.0 * 10.0)


@pytest.mark.unit
def test_pointmass_in_wind_is_the_calm_air_path_carried_by_the_air_mass():
    """Turning and climbing: the ground path is the still-air path plus wind * t, the ground velocity
    the still-air velocity plus the wind, and the flight path over ground steeper into the wind."""
    from harness.plants.base import wind_ned_mps
    from harness.verdict.wind import wind_to_ned

    turn_and_climb = (9.9, 0.2)
    sets = ("wind.speed_mps=2.5", "wind.direction_deg=30")
    wind = wind_ned_mps(load_scenario("paper", sets))
    assert wind[:2] == pytest.approx(wind_to_ned(2.5, 30.0))  # the explanations' wind triangle agrees
    _, calm = _fly_pointmass(turn_and_climb, 10.0)
    _, windy = _fly_pointmass(turn_and_climb, 10.0, *sets)
    assert windy.position_ned_m - calm.position_ned_m == pytest.approx(wind * 10.0)
    assert windy.velocity_ned_mps - calm.velocity_ned_mps == pytest.approx(wind)
    v = windy.velocity_ned_mps
    assert windy.gamma_rad == pytest.approx(np.arcsin(-v[2] / np.linalg.norm(v)))
    assert windy.psi_rad % (2 * np.pi) == pytest.approx(np.arctan2(v[1], v[0]) % (2 * np.pi))
    assert windy.theta_rad == calm.gamma_rad > 0.05  # the nose (and camera) along the air-relative velocity
    assert windy.gamma_rad > calm.gamma_rad  # into a 2.5 m/s wind from 30 deg: steeper over ground


@pytest.mark.unit
@pytest.mark.parametrize("gamma_deg", [-60.0, 0.0, 7.3, 89.0, 120.0, 200.0])
def test_pointmass_in_calm_air_reports_the_air_angles_exactly(gamma_deg):
    from harness.plants.pointmass import over_ground

    gamma, psi = np.radians(gamma_deg), np.radians(-37.0)
    assert over_ground(5.0, gamma, psi, -0.0 * np.ones(3)) == (gamma, psi)
    assert over_ground(5.0, gamma, psi, np.zeros(3)) == (gamma, psi)


@pytest.mark.loop
def test_pointmass_run_in_wind_flies_another_trace_than_calm_air():
    calm = run(load_scenario("paper", ("duration_s=10",)), "pointmass", "nmpc").trace
    windy = run(load_scenario("paper", ("duration_s=10", "wind.speed_mps=3")), "pointmass", "nmpc").trace
    assert windy["x_m"][-1] < calm["x_m"][-1] - 20.0  # a 3 m/s headwind: 30 m less in 10 s
    assert np.abs(windy["crab_deg"]).max() > 1.0 and np.abs(calm["crab_deg"]).max() == 0.0


# -- the truth the verdict judges: the plant's own substeps ------------------------------------


@pytest.mark.loop
def test_paper_margins_on_the_substeps_agree_with_the_tick_chords_at_20_hz(paper_runs):
    """At 20 Hz the chord between ticks is straight to well under a centimetre: judging the
    plant's substeps (4 a tick) moves the paper run's separations by micrometres, not more."""
    from harness.verdict.margins import no_collision_margins

    r = paper_runs["nmpc"]
    ticks = len(r.trace["t_s"])
    assert len(r.truth.time_s) == 4 * ticks + 1  # the start, then 4 RK4 substeps a tick
    uav = np.column_stack([r.trace[k] for k in ("x_m", "y_m", "z_m")])
    uav = np.vstack([uav, r.final_state.position_ned_m])
    end = r.final_state.time_s
    obstacles = {
        o.name: np.vstack(
            [
                np.column_stack([r.trace[f"obs_{o.name}_{a}_m"] for a in "xyz"]),
                np.add(o.position_m, np.multiply(o.velocity_mps, end)),
            ]
        )
        for o in r.scenario.obstacles
    }
    on_chords = no_collision_margins(uav, obstacles, {o.name: o.radius_m for o in r.scenario.obstacles})
    for name, margin in r.summary.robustness.no_collision_by_obstacle_m.items():
        assert margin == pytest.approx(on_chords[name], abs=0.03)


@pytest.mark.unit
def test_pointmass_path_holds_its_substeps_and_none_is_longer_than_50_ms():
    from harness.plants.pointmass import PointMassPlant

    for rate_hz, substeps in ((20.0, 4), (0.05, 400)):
        scenario = load_scenario("paper", (f"camera.rate_hz={rate_hz}", f"duration_s={1 / rate_hz}"))
        plant = PointMassPlant(scenario)
        start = plant.reset()
        end = plant.step((GRAVITY_MPS2, 0.2), scenario.control_dt_s)
        assert end.path_time_s.shape == (substeps + 1,) and end.path_ned_m.shape == (substeps + 1, 3)
        assert (end.path_time_s[0], end.path_time_s[-1]) == (start.time_s, end.time_s)
        assert np.diff(end.path_time_s) == pytest.approx(np.full(substeps, scenario.control_dt_s / substeps))
        np.testing.assert_array_equal(end.path_ned_m[[0, -1]], [start.position_ned_m, end.position_ned_m])


@pytest.mark.loop
@pytest.mark.parametrize(
    "extras, message", [("changing", "differ from the first row"), ("clash", "named twice")]
)
def test_a_plant_whose_trace_columns_change_or_clash_is_a_harness_error(extras, message):
    """The trace's columns are fixed at the first row and its values taken by position after:
    a plant whose extras change names mid-run, or name a column the loop writes, must stop the
    run loudly, not shift values into the wrong columns."""
    import dataclasses

    from harness.plants.pointmass import PointMassPlant

    class Odd(PointMassPlant):
        def state(self, path_time_s=None, path_ned_m=None):
            st = super().state(path_time_s, path_ned_m)
            late = self._t > 1.0
            named = {"changing": {"late" if late else "early": 0.0}, "clash": {"x_m": 0.0}}[extras]
            return dataclasses.replace(st, extras=named)

    scenario = load_scenario("paper", ("duration_s=5",))
    with pytest.raises(RuntimeError, match=message):
        run(scenario, Odd(scenario), "nmpc")
