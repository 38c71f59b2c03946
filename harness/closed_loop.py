"""One closed-loop run at the camera rate:

    plant state -> camera + range sensor -> tracker -> scene -> controller -> u -> plant

Ground truth is used only for the plant, the sensors and the metrics.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from controllers.nmpc import Nmpc
from controllers.pid import Pid
from controllers.types import VehicleState

from .geometry import closest_approach
from .metrics import summarize
from .perception import build_scene, measured_positions
from .plants.base import EnvelopeExit, PlantState
from .scenario import Scenario
from .sensors.camera import CameraSensor, camera_point
from .tracker import update_tracks

CONTROLLERS = ("nmpc", "pid")
PLANTS = ("pointmass", "jsbsim")


class Outcome(StrEnum):
    REACHED = "reached"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    DIVERGED = "diverged"
    ERROR = "error"


@dataclass(frozen=True)
class RunResult:
    scenario: Scenario
    plant: str
    controller: str
    outcome: Outcome
    reason: str
    trace: dict[str, np.ndarray]
    summary: dict
    final_state: PlantState


def make_controller(scenario: Scenario, name: str):
    focal = scenario.camera.focal_px * scenario.camera.focal_error_scale  # what the controller believes
    if name == "nmpc":
        return Nmpc(scenario.nmpc, scenario.uav.airspeed_mps, focal)
    if name == "pid":
        return Pid(scenario.pid, scenario.nmpc, focal, scenario.control_dt_s)
    raise ValueError(f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}")


def make_plant(scenario: Scenario, name: str):
    if name == "pointmass":
        from .plants.pointmass import PointMassPlant

        return PointMassPlant(scenario)
    if name == "jsbsim":
        from .plants.jsbsim_plant import JsbsimPlant

        return JsbsimPlant(scenario)
    raise ValueError(f"unknown plant {name!r}; expected one of {', '.join(PLANTS)}")


class FrameDelivery:
    """Camera latency and frame drops between the sensors and the controller: the scene
    delivered is ``delay`` ticks old; a dropped frame delivers the previous one again."""

    def __init__(self, delay_ticks: int, drop_rate: float):
        self.delay, self.drop_rate = delay_ticks, drop_rate
        self._queue: deque = deque()
        self._last = None

    def deliver(self, scene, rng):
        self._queue.append(scene)
        if len(self._queue) > self.delay + 1:
            self._queue.popleft()
        fresh = self._queue[0]
        if self._last is not None and self.drop_rate > 0.0 and rng.random() < self.drop_rate:
            return self._last
        self._last = fresh
        return fresh


def vehicle_estimate(state: PlantState) -> VehicleState:
    """The navigation solution the controllers get (the truth: navigation errors are not modelled)."""
    return VehicleState(
        state.airspeed_mps,
        state.gamma_rad,
        state.psi_rad,
        tuple(state.position_ned_m),
        math.hypot(*state.velocity_ned_mps),
    )


def obstacle_position(obstacle, time_s: float) -> tuple[float, float, float]:
    p, v = obstacle.position_m, obstacle.velocity_mps
    return (p[0] + v[0] * time_s, p[1] + v[1] * time_s, p[2] + v[2] * time_s)


def _los_deg(p_cam) -> tuple[float, float]:
    """Geometric LOS of a camera-frame point; past +-90 deg when behind the camera."""
    return math.degrees(math.atan2(p_cam[0], p_cam[2])), math.degrees(math.atan2(p_cam[1], p_cam[2]))


def run(
    scenario: Scenario,
    plant_name: str = "pointmass",
    controller_name: str = "nmpc",
    on_tick=None,
    deadline_s: float | None = None,
) -> RunResult:
    """Fly one scenario. ``on_tick(state, result, row, scene)`` is called every control step
    (telemetry, pacing); it observes, it cannot change the run. ``deadline_s`` is a wall-clock
    limit, checked every step: past it the run ends with outcome ``error``."""
    controller = make_controller(scenario, controller_name)
    plant = make_plant(scenario, plant_name)
    camera = CameraSensor.from_scenario(scenario)
    rng = np.random.default_rng(scenario.seed)
    dt = scenario.control_dt_s
    dest_pos = np.asarray(scenario.destination.position_m, float)
    n_steps = int(round(scenario.duration_s / dt))

    rows: list[dict] = []
    min_sep = {o.name: math.inf for o in scenario.obstacles}
    memory, tracks, warmed = controller.initial_memory(), {}, False
    frames = FrameDelivery(round(scenario.camera.latency_s / dt), scenario.camera.drop_rate)
    outcome, reason = Outcome.TIMEOUT, f"destination not reached within {scenario.duration_s:g} s"
    wall_start = time.perf_counter()
    state = plant.reset()
    for _ in range(n_steps):
        t = state.time_s
        obstacles_now = {o.name: obstacle_position(o, t) for o in scenario.obstacles}
        dest_det = camera.observe("destination", state.camera_axes_ned, state.position_ned_m, dest_pos, rng)
        detections = {}
        for name, pos in obstacles_now.items():
            det = camera.observe(name, state.camera_axes_ned, state.position_ned_m, pos, rng)
            if det is not None:
                detections[name] = det
        tracks = update_tracks(tracks, t, measured_positions(state, camera, detections), scenario.tracker)
        scene = frames.deliver(build_scene(state, camera, dest_pos, dest_det, detections, tracks), rng)
        vehicle = vehicle_estimate(state)
        if memory is None and not warmed:  # load the compiled solver (both paths) outside the timed calls
            controller.solve(vehicle, scene, controller.solve(vehicle, scene, memory).memory)
            warmed = True
        result = controller.solve(vehicle, scene, memory)
        memory = result.memory

        p_dest = camera_point(state.camera_axes_ned, state.position_ned_m, dest_pos)
        lat, lon = _los_deg(p_dest)
        row = {
            "t_s": t,
            "x_m": state.position_ned_m[0],
            "y_m": state.position_ned_m[1],
            "z_m": state.position_ned_m[2],
            "airspeed_mps": state.airspeed_mps,
            "gamma_deg": math.degrees(state.gamma_rad),
            "psi_deg": math.degrees(state.psi_rad),
            "phi_deg": math.degrees(state.phi_rad),
            "theta_deg": math.degrees(state.theta_rad),
            "u_gamma_cmd": result.u[0],
            "u_psi_cmd": result.u[1],
            "u_gamma_req": result.u_requested[0],
            "u_psi_req": result.u_requested[1],
            "clipped": int(result.clipped),
            "dest_lat_deg": lat,
            "dest_lon_deg": lon,
            "dest_range_m": math.dist(dest_pos, state.position_ned_m),
            "dest_visible": int(dest_det is not None),
            "obstacles_seen": len(scene.obstacles),
            "solve_ms": result.solve_time_s * 1e3,
            "iterations": result.iterations,
            "status": result.status,
            "cost": result.cost,
            "threat": result.threat,
        }
        for name, pos in obstacles_now.items():
            row[f"sep_{name}_m"] = math.dist(pos, state.position_ned_m)
            row[f"obs_{name}_x_m"], row[f"obs_{name}_y_m"], row[f"obs_{name}_z_m"] = pos
        row.update(state.extras)
        rows.append(row)
        if on_tick is not None:
            on_tick(state, result, row, scene)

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
        hit = None
        for o in scenario.obstacles:
            sep = closest_approach(
                previous.position_ned_m,
                state.position_ned_m,
                obstacles_now[o.name],  # where it was at the previous tick
                obstacle_position(o, state.time_s),
            )
            min_sep[o.name] = min(min_sep[o.name], sep)
            if sep < o.radius_m and hit is None:
                hit = o
        if hit is not None:
            outcome = Outcome.COLLISION
            reason = f"hit obstacle '{hit.name}' (radius {hit.radius_m:g} m) at t = {state.time_s:.2f} s"
            break
        arrival = closest_approach(previous.position_ned_m, state.position_ned_m, dest_pos, dest_pos)
        if arrival < scenario.destination.arrival_radius_m:
            outcome, reason = (
                Outcome.REACHED,
                f"within {arrival:.1f} m of the destination at t = {state.time_s:.2f} s",
            )
            break
    wall_time = time.perf_counter() - wall_start
    if hasattr(plant, "close"):
        plant.close()

    trace = {key: np.array([r[key] for r in rows]) for key in rows[0]} if rows else {}
    summary = summarize(
        scenario, plant_name, controller_name, outcome.value, reason, trace, state, min_sep, wall_time
    )
    return RunResult(scenario, plant_name, controller_name, outcome, reason, trace, summary, state)
