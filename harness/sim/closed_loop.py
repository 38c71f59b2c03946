"""One closed-loop run at the camera rate:

    plant state -> perception (camera + range sensor -> tracker -> scene) -> controller -> u -> plant
               -> navigation (the truth, or sensors -> filter: harness/navigation) -> controller
    every tick -> trace row (trace_schema.py) + truth -> verdict (margins, summary, explanation)

Where the parts are the common ones (``CompiledTick.applies``), perception and the solve are
two compiled calls a tick instead (harness/sim/compiled_tick.py), the same run to the bit.

Plant, perception and controller are objects behind small protocols (``Plant``
in plants/base.py, ``Perception`` and ``Controller`` below), so a rendered
camera or a new law plugs in without editing the loop. Optional abilities are
protocols of their own (``WarmsUp``: compiled code to load before the run;
``ScoresItself``: a perception that reports its measurement quality), and every
part is named explicitly (its ``name``, or the name it was made from), never by
its class. Ground truth is used only for the plant, the sensors and the verdict.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numba import njit

from controllers.design_model import camera_from_design
from controllers.nmpc import Nmpc
from controllers.pid import Pid
from controllers.types import ControlResult, Scene, VehicleState
from harness.config.scenario import Scenario
from harness.navigation.navigator import Navigator, believed_pose, navigation_summary
from harness.perception import GeometricPerception, Perceived, World
from harness.perception.camera import off_axis_deg, truth_points
from harness.perception.geometric import truth_in_camera
from harness.plants.base import EnvelopeExit, Plant, PlantState
from harness.plants.sections import PLANTS
from harness.sim.compiled_tick import CompiledTick
from harness.sim.outcome import Outcome
from harness.sim.trace_schema import columns
from harness.verdict.explain import explain
from harness.verdict.margins import Truth, robustness, segment_distances
from harness.verdict.summary import RunSummary, summarize

CONTROLLERS = ("nmpc", "pid")


class Perception(Protocol):
    def reset(self) -> None: ...

    def perceive(self, state: PlantState, world: World) -> Perceived: ...


class NamedPlant(Plant, Protocol):
    name: str  # "pointmass", "jsbsim", ...


class Controller(Protocol):
    name: str  # in the summary and the outputs: "nmpc", "pid", ...

    def initial_memory(self) -> Any: ...

    def solve(self, vehicle: VehicleState, scene: Scene, memory: Any) -> ControlResult: ...


@runtime_checkable
class WarmsUp(Protocol):
    """A controller with compiled code to load before the run, so that no timed solve pays for
    it. ``warm_up`` must leave the controller as it was: the run's results do not depend on it."""

    def warm_up(self) -> None: ...


@runtime_checkable
class ScoresItself(Protocol):
    """A perception that scores its own measurements (the summary's ``perception`` entry)."""

    def summary(self) -> dict: ...


@runtime_checkable
class RecordsDetections(Protocol):
    """A perception that keeps the evidence of each frame (a run's detections table)."""

    def detections(self) -> dict[str, np.ndarray]: ...


@dataclass(frozen=True)
class RunResult:
    scenario: Scenario
    plant: str
    controller: str
    outcome: Outcome
    reason: str
    trace: dict[str, np.ndarray]
    summary: RunSummary
    final_state: PlantState
    truth: Truth
    perception: str = "geometric"  # the perception's name
    detections: dict[str, np.ndarray] | None = None  # RecordsDetections' table, if it keeps one


def make_controller(scenario: Scenario, name: str) -> Controller:
    focal = scenario.camera.focal_px * scenario.camera.focal_error_scale  # what the controller believes
    if name == "nmpc":
        return Nmpc(scenario.nmpc, scenario.uav.airspeed_mps, focal)
    if name == "pid":
        return Pid(scenario.pid, scenario.nmpc, focal, scenario.control_dt_s)
    raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}")


def make_perception(scenario: Scenario) -> Perception:
    """The scenario's camera model: "geometric" (centres projected), "rendered" (frames) or
    "error-model" (the rendered pipeline with a fitted model in place of frames and detector)."""
    if scenario.camera.model == "rendered":
        from harness.perception.rendered import RenderedPerception

        return RenderedPerception(scenario)
    if scenario.camera.model == "error-model":
        from harness.perception.error_model import ErrorModelPerception

        return ErrorModelPerception(scenario)
    return GeometricPerception(scenario)


def make_plant(scenario: Scenario, name: str) -> NamedPlant:
    if name == "pointmass":
        from harness.plants.pointmass import PointMassPlant

        return PointMassPlant(scenario)
    if name == "jsbsim":
        from harness.plants.jsbsim_plant import JsbsimPlant

        return JsbsimPlant(scenario)
    raise ValueError(f"unknown plant {name!r}; expected one of {', '.join(PLANTS)}")


def vehicle_estimate(state: PlantState) -> VehicleState:
    """The navigation solution the controllers get with ``navigation.model = "truth"`` (the
    filter's is harness/navigation/navigator.py), with the camera's attitude relative to the
    design model's (crab, bank, angle of attack, mount): its third column is the flight-path
    marker."""
    return VehicleState(
        state.airspeed_mps,
        state.gamma_rad,
        state.psi_rad,
        tuple(state.position_ned_m.tolist()),
        math.hypot(*state.velocity_ned_mps.tolist()),
        tuple(camera_from_design(state.camera_axes_ned, state.gamma_rad, state.psi_rad).tolist()),
    )


def obstacle_position(obstacle, time_s: float) -> tuple[float, float, float]:
    p, v = obstacle.position_m, obstacle.velocity_mps
    return (p[0] + v[0] * time_s, p[1] + v[1] * time_s, p[2] + v[2] * time_s)


def obstacle_path(obstacle, times_s: np.ndarray) -> np.ndarray:
    """Its positions at ``times_s``, (len(times_s), 3): it moves in a straight line."""
    return np.asarray(obstacle.position_m) + times_s[:, None] * np.asarray(obstacle.velocity_mps)


def world_at(
    state: PlantState, destination_ned_m: np.ndarray, names: tuple[str, ...], motion: np.ndarray
) -> World:
    """The truth at ``state``'s time for the sensors: the obstacles where their straight lines
    (``motion``: a row per obstacle, start position then velocity) have them, and every object's
    camera-frame point from the true pose, in one compiled call."""
    points, in_camera = truth_points(
        state.time_s, destination_ned_m, motion, state.camera_axes_ned, state.position_ned_m
    )
    return World(state.time_s, destination_ned_m, dict(zip(names, map(tuple, points.tolist()))), in_camera)


def step_path(previous: PlantState, state: PlantState) -> tuple[np.ndarray, np.ndarray]:
    """(times, positions) the aircraft passed through from ``previous`` to ``state``, both ends
    included: the plant's own (sub)steps, or the straight chord from a plant that gives none."""
    if state.path_ned_m is None:
        return np.array([previous.time_s, state.time_s]), np.array(
            [previous.position_ned_m, state.position_ned_m]
        )
    return state.path_time_s, state.path_ned_m


@njit(cache=True)
def within_reach(path_t, path_m, motion, radii_m, destination_m, arrival_radius_m):
    """Which spheres the step's path could enter, in one compiled call: (how many obstacles, a
    flag per obstacle, whether the destination's arrival sphere). An obstacle whose centre starts
    farther away than its radius plus how far both can move in the step (the path's length, the
    obstacle's speed times the step) stays out; so does the destination. Most ticks flag
    nothing, and the exact tests are skipped."""
    flown_m = 0.0
    for i in range(path_m.shape[0] - 1):
        step = 0.0
        for j in range(3):
            step += (path_m[i + 1, j] - path_m[i, j]) ** 2
        flown_m += math.sqrt(step)
    start_s, span_s = path_t[0], path_t[-1] - path_t[0]
    near, count = np.zeros(motion.shape[0], np.bool_), 0
    for k in range(motion.shape[0]):
        speed = math.sqrt(motion[k, 3] ** 2 + motion[k, 4] ** 2 + motion[k, 5] ** 2)
        gap = 0.0
        for j in range(3):
            gap += (path_m[0, j] - motion[k, j] - motion[k, 3 + j] * start_s) ** 2
        near[k] = math.sqrt(gap) - (flown_m + speed * span_s) <= radii_m[k]
        count += near[k]
    gap = 0.0
    for j in range(3):
        gap += (path_m[0, j] - destination_m[j]) ** 2
    return count, near, math.sqrt(gap) - flown_m <= arrival_radius_m


def first_hit(obstacles, path_t, path_m, near):
    """(obstacle, time) of the first obstacle whose sphere the step's path enters, or None,
    testing those ``near`` flags (``within_reach``)."""
    for o, could in zip(obstacles, near.tolist()):
        if not could:
            continue
        inside = segment_distances(path_m, obstacle_path(o, path_t)) < o.radius_m
        if inside.any():
            return o, float(path_t[int(np.argmax(inside)) + 1])
    return None


def arrival(path_t, path_m, destination_m, radius_m: float) -> tuple[float, float] | None:
    """(closest distance, time) where the step's path comes within radius_m of the
    destination, or None."""
    d = segment_distances(path_m, np.broadcast_to(destination_m, path_m.shape))
    k = int(np.argmin(d))
    return (float(d[k]), float(path_t[k + 1])) if d[k] <= radius_m else None


def step_events(obstacles, motion, radii_m, path_t, path_m, destination_m, arrival_radius_m):
    """(the first obstacle hit and when, or None; the arrival's distance and time, or None)
    over one step's path: the exact tests only where ``within_reach`` flags them."""
    n_near, near, arriving = within_reach(path_t, path_m, motion, radii_m, destination_m, arrival_radius_m)
    hit = first_hit(obstacles, path_t, path_m, near) if n_near else None
    return hit, arrival(path_t, path_m, destination_m, arrival_radius_m) if arriving else None


def _los_deg(p_cam) -> tuple[float, float]:
    """Geometric LOS of a camera-frame point; past +-90 deg when behind the camera."""
    return math.degrees(math.atan2(p_cam[0], p_cam[2])), math.degrees(math.atan2(p_cam[1], p_cam[2]))


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _row_values(
    state: PlantState, result: ControlResult, world: World, image_values, detected: bool, tracked: list
) -> list:
    """One tick's trace row in ``trace_schema.columns``' order: the base columns, the perception's
    ``image_values`` (its columns' values), each obstacle's group, the plant's extras.
    ``detected``: the destination in this frame; ``tracked``: the names of the obstacles in the
    controller's scene."""
    position = state.position_ned_m.tolist()
    p_dest, *p_obstacles = truth_in_camera(state, world).tolist()
    lat, lon = _los_deg(p_dest)
    values = [
        state.time_s,
        *position,
        state.airspeed_mps,
        math.degrees(state.gamma_rad),
        math.degrees(state.psi_rad),
        math.degrees(state.heading_rad),
        _wrap_deg(math.degrees(state.heading_rad - state.psi_rad)),
        math.degrees(state.phi_rad),
        math.degrees(state.theta_rad),
        result.u[0],
        result.u[1],
        result.u_requested[0],
        result.u_requested[1],
        int(result.clipped),
        lat,
        lon,
        math.dist(world.destination_ned_m.tolist(), position),
        int(detected),
        len(tracked),
        result.solve_time_s * 1e3,
        result.iterations,
        result.status,
        result.cost,
        result.threat,
        *image_values,
    ]
    for (name, pos), p_cam in zip(world.obstacles_ned_m.items(), p_obstacles):
        values += (math.dist(pos, position), *pos, off_axis_deg(p_cam), int(name in tracked))
    values += state.extras.values()
    return values


def run(
    scenario: Scenario,
    plant: str | NamedPlant = "pointmass",
    controller: str | Controller = "nmpc",
    on_tick=None,
    deadline_s: float | None = None,
    perception: Perception | None = None,
    on_frame=None,
    perception_name: str | None = None,
    compiled_tick: bool = True,
) -> RunResult:
    """Fly one scenario. ``plant`` and ``controller`` are names (PLANTS, CONTROLLERS) or
    objects with a ``name``; ``perception`` defaults to the scenario's camera model, which also
    names it unless ``perception_name`` does. ``on_tick(state, result, row, scene)`` is called
    every control step (telemetry, pacing); it observes, it cannot change the run;
    ``on_frame(state, result, perceived)`` likewise, for the onboard video. ``deadline_s`` is a
    wall-clock limit, checked every step: past it the run ends with outcome ``error``.
    Where ``CompiledTick.applies``, perception and the solve run as one compiled call a tick
    (the same run to the bit); ``compiled_tick=False`` flies the objects' path all the same."""
    controller = make_controller(scenario, controller) if isinstance(controller, str) else controller
    plant = make_plant(scenario, plant) if isinstance(plant, str) else plant
    plant_name, controller_name = plant.name, controller.name
    perception_name = perception_name or scenario.camera.model
    perception = perception or make_perception(scenario)
    perception.reset()
    dt = scenario.control_dt_s
    dest_pos = np.asarray(scenario.destination.position_m, float)
    n_steps = int(round(scenario.duration_s / dt))
    if isinstance(controller, WarmsUp):  # compiled code loads here, outside the timed solves
        controller.warm_up()

    rows: list[list] = []  # one list of values a tick, in the first row's column order
    memory = controller.initial_memory()
    outcome, reason = Outcome.TIMEOUT, f"destination not reached within {scenario.duration_s:g} s"
    wall_start = time.perf_counter()
    state = plant.reset()
    schema = None  # the trace's columns, fixed at the first row (trace_schema.py)
    navigator = Navigator(scenario) if scenario.navigation.model == "filter" else None
    tick = None
    if compiled_tick and CompiledTick.applies(perception, controller, navigator, on_tick, on_frame):
        tick = CompiledTick(scenario, perception, controller)
    # the truth the verdict judges: positions at the plant's own (sub)steps, from the start on
    times, uav = [np.array([state.time_s])], [state.position_ned_m[None, :]]
    obstacle_names = tuple(o.name for o in scenario.obstacles)
    # each obstacle's straight line (start position, velocity) and radius, for the truth
    obstacle_motion = np.zeros((len(scenario.obstacles), 6))
    for k, o in enumerate(scenario.obstacles):
        obstacle_motion[k] = (*o.position_m, *o.velocity_mps)
    radii = np.array([o.radius_m for o in scenario.obstacles], float)
    arrival_radius = scenario.destination.arrival_radius_m
    try:
        for _ in range(n_steps):
            world = world_at(state, dest_pos, obstacle_names, obstacle_motion)
            if tick is not None:  # perception and solve in one compiled call
                vehicle = vehicle_estimate(state)
                result, image_values, detected, tracked = tick.step(state, world, vehicle, memory)
                image_keys = tick.column_names
            else:
                if navigator is None:
                    vehicle = vehicle_estimate(state)
                    perceived = perception.perceive(state, world)
                else:  # the filter's estimate (its first call starts it on the first state), and
                    # perception placing what it measured with the pose the filter believes
                    vehicle = navigator.reset(state) if not rows else navigator.step(state)
                    perceived = perception.perceive(state, world, believed_pose(state, navigator))
                result = controller.solve(vehicle, perceived.scene, memory)
                image_keys, image_values = tuple(perceived.columns), perceived.columns.values()
                detected = perceived.destination_detected
                tracked = [o.name for o in perceived.scene.obstacles]
            memory = result.memory
            values = _row_values(state, result, world, image_values, detected, tracked)
            if navigator is not None:
                values += navigator.columns.values()
            keys = (
                image_keys,
                tuple(state.extras),
                tuple(navigator.columns) if navigator is not None else (),
            )
            if schema is None:  # the columns fixed at the first row; their values by position after
                schema, first_keys = columns(obstacle_names, (*keys[1], *keys[2]), keys[0]), keys
                if len(set(schema)) != len(schema):
                    twice = sorted(name for name, n in Counter(schema).items() if n > 1)
                    raise RuntimeError(f"trace columns named twice: {twice}")
            if keys != first_keys or len(values) != len(schema):
                raise RuntimeError(f"trace row columns {keys} differ from the first row's {first_keys}")
            rows.append(values)
            if on_tick is not None:
                on_tick(state, result, dict(zip(schema, values)), perceived.scene)
            if on_frame is not None:
                on_frame(state, result, perceived)

            if deadline_s is not None and time.perf_counter() - wall_start > deadline_s:
                outcome, reason = (
                    Outcome.ERROR,
                    f"cut off after the per-run timeout of {deadline_s:g} s (wall clock)",
                )
                break
            previous = state
            try:
                state = plant.step(result.u, dt)
            except EnvelopeExit as exc:
                outcome, reason = Outcome.DIVERGED, f"left the flight envelope: {exc}"
                break
            if not state.finite:
                outcome, reason = (
                    Outcome.DIVERGED,
                    f"the plant state became non-finite at t = {state.time_s:.2f} s",
                )
                break
            path_t, path_m = step_path(previous, state)
            times.append(path_t[1:])
            uav.append(path_m[1:])
            hit, arrived = step_events(
                scenario.obstacles, obstacle_motion, radii, path_t, path_m, dest_pos, arrival_radius
            )
            if hit is not None:
                (o, t_hit), outcome = hit, Outcome.COLLISION
                reason = f"hit obstacle '{o.name}' (radius {o.radius_m:g} m) at t = {t_hit:.2f} s"
                break
            if arrived is not None:
                outcome = Outcome.REACHED
                reason = f"within {arrived[0]:.1f} m of the destination at t = {arrived[1]:.2f} s"
                break
    finally:
        plant.close()
    wall_time = time.perf_counter() - wall_start

    times = np.concatenate(times)
    truth = Truth(times, np.concatenate(uav), {o.name: obstacle_path(o, times) for o in scenario.obstacles})
    if not rows:
        raise ValueError(f"duration_s = {scenario.duration_s:g} s holds no control step of {dt:g} s")
    trace = dict(zip(schema, map(np.array, zip(*rows))))
    margins = robustness(truth, trace, scenario, outcome is Outcome.REACHED)
    summary = summarize(
        scenario, plant_name, controller_name, outcome.value, reason, trace, truth, margins, wall_time
    )
    if navigator is not None:  # the estimate's errors; margins above stay on the truth
        summary = summary.model_copy(update={"navigation": navigation_summary(trace)})
    if isinstance(perception, ScoresItself):  # measurement quality, where perception scores itself
        summary = summary.model_copy(update={"perception": perception.summary()})
    if not summary.passed:
        summary = summary.model_copy(update={"explanation": explain(summary, trace, truth, scenario)})
    detections = perception.detections() if isinstance(perception, RecordsDetections) else None
    return RunResult(
        scenario, plant_name, controller_name, outcome, reason, trace, summary, state, truth, perception_name,
        detections,
    )  # fmt: skip
