"""The compiled tick (harness/sim/compiled_tick.py) against the objects' path it stands for:
frame by frame against ``GeometricPerception.perceive`` through births, coasting, drops and
returns of tracks, and whole runs to the bit, over the settings that change its arithmetic."""

import dataclasses

import numpy as np
import pytest

from harness.config.scenario import load_scenario
from harness.perception import GeometricPerception, World
from harness.perception.geometric import truth_in_camera
from harness.sim.closed_loop import make_controller, make_perception, make_plant, run
from harness.sim.compiled_tick import CompiledTick, geometric_scene, noise_draws

pytestmark = pytest.mark.loop

_EMPTY = np.zeros(0)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


@pytest.mark.parametrize(
    "overrides",
    [
        (),
        ("camera.pixel_noise_px=1.5", "sensors.range_noise_m=3.0", "sensors.range_bias_m=2.0"),
        ("tracker.enabled=false", "camera.pixel_noise_px=0.5"),
    ],
    ids=["plain", "noise", "no-tracker"],
)
def test_each_frame_is_the_perception_objects_scene(overrides):
    """An obstacle crossing the view, leaving it (its track coasts, then is dropped) and coming
    back; another out of the range sensor's reach: every frame's scene, trace columns and
    flags against ``perceive``'s, to the bit, and the noise drawn from the same streams."""
    scenario = load_scenario("paper", ("tracker.coast_s=0.2", "sensors.range_max_m=250.0", *overrides))
    start = make_plant(scenario, "pointmass").reset()
    reference, mirror = GeometricPerception(scenario), GeometricPerception(scenario)  # the same streams
    tick = CompiledTick(scenario, mirror, make_controller(scenario, "nmpc"))
    destination = np.asarray(scenario.destination.position_m, float)
    ahead = start.position_ned_m + 150.0 * start.camera_axes_ned[2]
    coasted = dropped = 0
    for k in range(60):
        t = 0.05 * k
        state = dataclasses.replace(start, time_s=t)  # the camera holds still; the world moves
        sweep = 40.0 * np.sin(0.15 * k) * 3.0  # across the image and out of it, twice
        world = World(
            t,
            destination,
            {
                "static": tuple(ahead + sweep * state.camera_axes_ned[0]),
                "moving": tuple(state.position_ned_m + 280.0 * state.camera_axes_ned[2]),  # out of reach
            },
        )
        in_camera = truth_in_camera(state, world)
        perceived = reference.perceive(state, world)
        pixels, ranges = noise_draws(in_camera, tick.sensor)
        cam = mirror.camera
        pixel_draws = (
            mirror.pixel_rng.normal(0.0, cam.pixel_noise_px, pixels) if pixels and tick.noisy else _EMPTY
        )
        range_draws = (
            mirror.range_rng.normal(0.0, cam.range_noise_m, ranges) if ranges and tick.noisy else _EMPTY
        )
        columns, flags, scene, rows = geometric_scene(
            t, state.camera_axes_ned, state.position_ned_m, in_camera, tick.sensor, pixel_draws,
            range_draws, tick.tracker, tick.tracks,
        )  # fmt: skip
        objects = [perceived.scene.destination, *perceived.scene.obstacles]
        expected = np.array([(o.u_px, o.v_px, o.depth_m, *o.velocity_ned_mps) for o in objects])
        assert rows == len(objects) and _same(scene[:rows], expected), f"frame {k}"
        assert tick.column_names == tuple(perceived.columns)
        assert _same(columns.ravel(), np.array(list(perceived.columns.values()), float)), f"frame {k}"
        assert flags[0] == perceived.destination_detected
        names = [n for n, seen in zip(tick.names, flags[1:]) if seen]
        assert names == [o.name for o in perceived.scene.obstacles], f"frame {k}"
        tracks = reference.tracks
        assert list(tracks) == [tick.names[j] for j in tick.tracks[4][1 : 1 + tick.tracks[4][0]]], (
            f"frame {k}"
        )
        coasted += any(tr.last_measured_s < t for tr in tracks.values())
        dropped += "static" not in tracks and k > 0
    assert coasted and dropped  # the frames did coast and drop tracks
    assert reference.pixel_rng.random() == mirror.pixel_rng.random()  # as many draws on each side
    assert reference.range_rng.random() == mirror.range_rng.random()


FOUR_OBSTACLES = (
    "obstacles=["
    + ", ".join(
        f'{{name="o{k}", position_m=[{-450 + 120 * k}.0, {-30 + 25 * k}.0, 77.0], velocity_mps=[0.0, {-0.5 * k}, 0.0], '
        "radius_m=5.0}"
        for k in range(4)
    )
    + "]"
)
RUNS = {
    "wind": ("pointmass", ("wind.speed_mps=2.0", "wind.direction_deg=90.0")),
    "noise": (
        "pointmass",
        ("camera.pixel_noise_px=1.0", "sensors.range_noise_m=2.0", "sensors.range_bias_m=1.5"),
    ),
    "short-tracks": ("pointmass", ("tracker.coast_s=0.5", "sensors.range_max_m=120.0")),
    "variants": ("pointmass", ('nmpc.threat="collision-course"', 'nmpc.los_reference="flight-path"')),
    "mount": (
        "pointmass",
        ("camera.mount_pitch_deg=3.0", "camera.mount_yaw_deg=-2.0", 'nmpc.speed="design"'),
    ),
    "collision": ("pointmass", ("nmpc.mu_obs=0.0",)),
    "depth-floor": ("pointmass", ("nmpc.depth_floor_m=30.0", "camera.focal_error_scale=1.1")),
    "no-obstacles": ("pointmass", ("obstacles=[]",)),
    "four-obstacles": ("pointmass", (FOUR_OBSTACLES,)),
    "jsbsim": ("jsbsim", ()),
}


def counted_ticks(monkeypatch) -> list:
    """The compiled tick's steps, counted as the run makes them: a run that flew the objects'
    path instead counts none."""
    calls, step = [], CompiledTick.step

    def counting(self, *args):
        calls.append(None)
        return step(self, *args)

    monkeypatch.setattr(CompiledTick, "step", counting)
    return calls


@pytest.mark.parametrize("case", RUNS)
def test_a_run_on_the_compiled_tick_is_the_objects_run_to_the_bit(case, monkeypatch):
    plant, overrides = RUNS[case]
    scenario = load_scenario("paper", overrides)
    controller, perception = make_controller(scenario, "nmpc"), make_perception(scenario)
    assert CompiledTick.applies(perception, controller, None, None, None)
    ticks = counted_ticks(monkeypatch)
    fast = run(scenario, plant, "nmpc")
    assert ticks, "the run did not fly the compiled tick"
    ticks.clear()
    slow = run(scenario, plant, "nmpc", compiled_tick=False)
    assert not ticks
    assert fast.outcome == slow.outcome and fast.reason == slow.reason
    assert fast.trace.keys() == slow.trace.keys()
    for key in slow.trace:
        if key != "solve_ms":  # wall-clock time
            assert _same(fast.trace[key], slow.trace[key]), key
    drop = {"wall_time_s", "realtime_factor", "solver"}
    assert fast.summary.model_dump(exclude=drop) == slow.summary.model_dump(exclude=drop)


@pytest.mark.parametrize(
    "overrides, controller, hook",
    [
        (("camera.latency_s=0.1",), "nmpc", None),
        (("camera.drop_rate=0.1",), "nmpc", None),
        (('navigation.model="filter"',), "nmpc", None),
        (('nmpc.solver="gd"',), "nmpc", None),
        (('nmpc.los_reference="terminal"',), "nmpc", None),
        (('camera.model="rendered"',), "nmpc", None),
        ((), "pid", None),
        ((), "nmpc", print),
    ],
)
def test_every_other_configuration_flies_the_objects_path(overrides, controller, hook):
    scenario = load_scenario("paper", overrides)
    navigator = object() if scenario.navigation.model == "filter" else None
    parts = make_perception(scenario), make_controller(scenario, controller)
    assert not CompiledTick.applies(*parts, navigator, hook)


def test_a_perception_with_settings_of_its_own_flies_them_on_the_compiled_tick(monkeypatch):
    """The perception handed to the run keeps its own camera and tracker settings on either path."""
    scenario = load_scenario("paper")
    own = load_scenario("paper", ("tracker.enabled=false", "sensors.range_noise_m=1.0"))
    ticks = counted_ticks(monkeypatch)
    fast = run(scenario, "pointmass", "nmpc", perception=GeometricPerception(own))
    assert ticks, "the run did not fly the compiled tick"
    slow = run(scenario, "pointmass", "nmpc", perception=GeometricPerception(own), compiled_tick=False)
    default = run(scenario, "pointmass", "nmpc")
    for key in ("x_m", "y_m", "u_psi_cmd", "img_static_det_u_px"):
        assert _same(fast.trace[key], slow.trace[key]), key
    assert not _same(fast.trace["u_psi_cmd"], default.trace["u_psi_cmd"])  # the settings did matter


def test_a_solve_that_is_not_finite_falls_back_alike_on_either_path(monkeypatch):
    """The NMPC's fallback (level flight, status ``nonfinite``, no inverse Hessian carried on) on
    a solve gone non-finite is the controller's own, shared by the compiled tick: the same ticks
    fall back and the runs stay the same to the bit."""
    import controllers.nmpc as nmpc
    import harness.sim.compiled_tick as compiled_tick
    from controllers.solvers import NONFINITE, warm_started_bfgs

    def failing_every_40th(warm_up_solves=0):
        calls = [-warm_up_solves]

        def solve(*args):
            calls[0] += 1
            out = warm_started_bfgs(*args)
            if calls[0] <= 0 or calls[0] % 40:
                return out
            U = np.full_like(out[0], np.nan)
            return (U, out[1], out[2], NONFINITE, out[4], *out[5:10], False)

        return solve

    scenario = load_scenario("paper", ("duration_s=20",))
    monkeypatch.setattr(compiled_tick, "warm_started_bfgs", failing_every_40th())
    fast = run(scenario, "pointmass", "nmpc")
    monkeypatch.setattr(nmpc, "warm_started_bfgs", failing_every_40th(warm_up_solves=2))  # Nmpc.warm_up's
    slow = run(scenario, "pointmass", "nmpc", compiled_tick=False)
    fell_back = fast.trace["status"] == "nonfinite"
    assert fell_back.sum() >= 9 and np.array_equal(fell_back, slow.trace["status"] == "nonfinite")
    for key in ("x_m", "y_m", "z_m", "u_gamma_cmd", "u_psi_cmd", "cost"):
        assert _same(fast.trace[key], slow.trace[key]), key
