"""The geometric camera, its tracker and the NMPC in two compiled calls a tick:

    true pose + each object's camera point (World) -> pinhole + range sensor (noise drawn in
    Python from the perception's own generators) -> the CV tracker on preallocated arrays ->
    the scene as the OCP's s0 and object velocities          [geometric_ocp_state]
    -> warm start, BFGS, clip, cost report                   [controllers' warm_started_bfgs]
    -> the input, the solve's outputs, the numbers the trace needs

Perception and control stay two calls: one call that holds both was no faster (alternated
loop_breakdown runs on both plants, 2026-12-22: within 2 %), and it took longer to compile
(8.4 s against 6.8 s, before the kernels were written element by element).

It is the same arithmetic as the objects' path (``GeometricPerception.perceive``,
``build_scene``, ``update_tracks``, ``initial_state`` and ``Nmpc.solve``), step for step, so
the two fly a run to the bit: tests/test_compiled_tick.py holds them together over wind, noise,
the tracker's settings, law variants and collisions. The objects' path stays the readable
reference, and the one every other configuration flies (``CompiledTick.applies``). A tick on
it costs a few dozen Python calls, objects and small arrays; here it costs two calls.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from controllers.nmpc import Nmpc
from controllers.solvers import warm_started_bfgs
from controllers.types import VehicleState
from harness.config.scenario import Scenario
from harness.perception.camera import back_project, camera_point_array
from harness.perception.geometric import MIN_DEPTH_M, GeometricPerception, World
from harness.perception.tracker import INITIAL_SPEED_STD_MPS, cv_predict, cv_predict_update
from harness.plants.base import PlantState
from harness.sim.trace_schema import image_columns

_NO_DRAWS = np.zeros(0)


@njit(cache=True)
def _pinned(x, y, z, focal):
    """``_image_object``'s image point and depth: ``max(z, 1 m)`` as Python's ``max`` picks it."""
    depth = MIN_DEPTH_M if z < MIN_DEPTH_M else z
    return focal * x / depth, focal * y / depth, depth


@njit(cache=True)
def _store(track_pos, track_vel, track_cov, j, pos, vel, P):
    """Track ``j``'s new position, velocity and covariance, element by element."""
    for c in range(3):
        track_pos[j, c], track_vel[j, c] = pos[c], vel[c]
    for a in range(2):
        for b in range(2):
            track_cov[j, a, b] = P[a, b]


@njit(cache=True)
def noise_draws(in_camera, sensor):
    """(pixel, range) noise draws the frame takes, in ``CameraSensor.observe_at``'s order: two
    for each object in the image, one for each of those in the range sensor's reach. They are
    drawn in Python from the perception's generators, as the objects' path draws them one by one
    (the same numbers): a Generator costs more to hand to compiled code than the frame itself."""
    focal, width, height, pixel_noise, range_max, range_noise = sensor[:6]
    pixel = ranged = 0
    for i in range(in_camera.shape[0]):
        x, y, z = in_camera[i, 0], in_camera[i, 1], in_camera[i, 2]
        if z <= 0.0 or not (abs(focal * x / z) <= width / 2 and abs(focal * y / z) <= height / 2):
            continue
        pixel += 2 if pixel_noise > 0.0 else 0
        ranged += 1 if range_noise > 0 and math.sqrt(x * x + y * y + z * z) <= range_max else 0
    return pixel, ranged


@njit(cache=True)
def geometric_scene(time_s, axes, position, in_camera, sensor, pixel_draws, range_draws, tracker, tracks):
    """One frame of ``GeometricPerception`` on the true pose (``axes``, ``position``; the
    objects' camera points ``in_camera``, the destination's first). ``sensor``: focal, width,
    height, pixel noise, range reach, range noise, range bias; ``pixel_draws``, ``range_draws``:
    the frame's noise (``noise_draws``); ``tracker``: enabled, coast_s,
    acceleration noise, measurement variance. ``tracks`` = (positions, velocities, covariances,
    (time, last measured), order: the count, then the live tracks' obstacle indices in the
    objects' dict order), updated in place. Returns (the trace's image columns, (1 + k) x 4: true
    u, v and detected u, v, NaN where none; flags: the destination detected, then each obstacle
    in the scene; the scene's objects, a row each: u, v, depth, velocity NED; how many rows)."""
    focal, width, height, pixel_noise, range_max, range_noise, range_bias = sensor
    half_w, half_h = width / 2, height / 2
    k = in_camera.shape[0] - 1
    columns, ranges = np.empty((k + 1, 4)), np.empty(k + 1)
    for i in range(k + 1):  # NaN: none (element by element throughout: numba compiles slices slowly)
        ranges[i] = columns[i, 0] = columns[i, 1] = columns[i, 2] = columns[i, 3] = np.nan
    detected = np.zeros(k + 1, np.bool_)
    next_pixel = next_range = 0
    for i in range(k + 1):  # CameraSensor.observe_at, the destination first
        x, y, z = in_camera[i, 0], in_camera[i, 1], in_camera[i, 2]
        if z <= 0.0:
            continue
        u, v = focal * x / z, focal * y / z
        columns[i, 0], columns[i, 1] = u, v
        if not (abs(u) <= half_w and abs(v) <= half_h):
            continue
        if pixel_noise > 0.0:
            u, v = u + pixel_draws[next_pixel], v + pixel_draws[next_pixel + 1]
            next_pixel += 2
        distance = math.sqrt(x * x + y * y + z * z)
        if distance <= range_max:
            noise = 0.0
            if range_noise > 0:
                noise, next_range = range_draws[next_range], next_range + 1
            value = distance + range_bias + noise
            ranges[i] = value if value > 0.0 else 0.0  # max(0.0, value)
        detected[i] = True
        columns[i, 2], columns[i, 3] = u, v

    # update_tracks: the coasting tracks in their order, then the measured ones in the objects'
    enabled, coast_s, accel_noise, r = tracker[0] > 0.0, tracker[1], tracker[2], tracker[3]
    track_pos, track_vel, track_cov, track_times, order = tracks
    alive = np.zeros(k, np.bool_)
    previous = np.empty(order[0], np.int64)
    for a in range(order[0]):
        previous[a] = order[1 + a]
        alive[previous[a]] = True
    count = 0
    for j in previous:
        measured = detected[1 + j] and not math.isnan(ranges[1 + j])
        if not measured and time_s - track_times[j, 1] <= coast_s:
            pos, vel, P = cv_predict(
                track_pos[j], track_vel[j], track_cov[j], time_s - track_times[j, 0], accel_noise
            )
            _store(track_pos, track_vel, track_cov, j, pos, vel, P)
            track_times[j, 0] = time_s
            order[1 + count] = j
            count += 1
    for j in range(k):
        if not (detected[1 + j] and not math.isnan(ranges[1 + j])):
            continue
        z_ned = back_project(columns[1 + j, 2], columns[1 + j, 3], ranges[1 + j], focal, axes, position)
        if not enabled or not alive[j]:  # born (or, with the tracker off, static) on z
            for c in range(3):
                track_pos[j, c], track_vel[j, c] = z_ned[c], 0.0
            track_cov[j, 0, 0], track_cov[j, 0, 1], track_cov[j, 1, 0] = r, 0.0, 0.0
            track_cov[j, 1, 1] = 0.0 if not enabled else INITIAL_SPEED_STD_MPS**2
        else:
            pos, vel, P = cv_predict_update(
                track_pos[j], track_vel[j], track_cov[j], time_s - track_times[j, 0], accel_noise, z_ned, r
            )
            _store(track_pos, track_vel, track_cov, j, pos, vel, P)
        track_times[j, 0] = track_times[j, 1] = time_s
        order[1 + count] = j
        count += 1
    order[0] = count

    # build_scene: the destination, then each track measured or predicted into the image
    flags = np.zeros(k + 1, np.bool_)
    flags[0] = detected[0]
    scene = np.zeros((k + 1, 6))
    if detected[0]:
        z = in_camera[0, 2]
        scene[0, 0], scene[0, 1], scene[0, 2] = (
            columns[0, 2],
            columns[0, 3],
            MIN_DEPTH_M if z < MIN_DEPTH_M else z,
        )
    else:
        scene[0, 0], scene[0, 1], scene[0, 2] = _pinned(
            in_camera[0, 0], in_camera[0, 1], in_camera[0, 2], focal
        )
    rows = 1
    for a in range(count):
        j = order[1 + a]
        if detected[1 + j] and not math.isnan(ranges[1 + j]):
            u, v = columns[1 + j, 2], columns[1 + j, 3]
            scene[rows, 0], scene[rows, 1] = u, v
            scene[rows, 2] = ranges[1 + j] / math.sqrt(u * u + v * v + focal * focal) * focal
        else:
            predicted = np.empty(3)  # Track.predicted_position
            for c in range(3):
                predicted[c] = track_pos[j, c] + track_vel[j, c] * (time_s - track_times[j, 0])
            p_cam = camera_point_array(axes, position, predicted)
            if not p_cam[2] > MIN_DEPTH_M:
                continue
            scene[rows, 0], scene[rows, 1], scene[rows, 2] = _pinned(p_cam[0], p_cam[1], p_cam[2], focal)
        for c in range(3):
            scene[rows, 3 + c] = track_vel[j, c]
        flags[1 + j] = True
        rows += 1
    return columns, flags, scene, rows


@njit(cache=True)
def geometric_ocp_state(
    time_s, axes, position, in_camera, sensor, pixel_draws, range_draws, tracker, tracks, gamma, psi, depth_floor
):  # fmt: skip
    """``geometric_scene`` and the OCP's state from it (``initial_state``: the obstacles behind
    ``depth_floor`` drop out) in one call: (the image columns, the flags, s0, the objects'
    velocities)."""
    columns, flags, scene, rows = geometric_scene(
        time_s, axes, position, in_camera, sensor, pixel_draws, range_draws, tracker, tracks
    )
    kept = 1
    for i in range(1, rows):
        if scene[i, 2] > depth_floor:
            kept += 1
    s0, vel = np.empty(2 + 3 * kept), np.zeros((kept, 3))
    s0[0], s0[1] = gamma, psi
    n = 0
    for i in range(rows):
        if i == 0 or scene[i, 2] > depth_floor:
            s0[2 + 3 * n], s0[3 + 3 * n], s0[4 + 3 * n] = scene[i, 0], scene[i, 1], scene[i, 2]
            for c in range(3):
                vel[n, c] = scene[i, 3 + c]
            n += 1
    return columns, flags, s0, vel


class CompiledTick:
    """The loop's per-tick perception and solve for the configurations ``applies`` names. It
    keeps the tracks in its own arrays and draws the sensors' noise from ``perception``'s
    generators (``noise_draws``); the perception's own ``tracks`` are not updated, as it is not
    called. Its results' ``solve_time_s`` includes the perception's call."""

    def __init__(self, scenario: Scenario, perception: GeometricPerception, controller: Nmpc):
        self.perception, self.controller = perception, controller
        cam = perception.camera
        self.sensor = np.array(
            [cam.focal_px, cam.width_px, cam.height_px, cam.pixel_noise_px, cam.range_max_m,
             cam.range_noise_m, cam.range_bias_m],
            float,
        )  # fmt: skip
        self.noisy = cam.pixel_noise_px > 0.0 or cam.range_noise_m > 0
        t = perception.scenario.tracker  # the perception's settings, as its own perceive reads them
        self.tracker = np.array([float(t.enabled), t.coast_s, t.accel_noise_mps2, t.position_noise_m**2])
        k = len(scenario.obstacles)
        self.tracks = (
            np.zeros((k, 3)),
            np.zeros((k, 3)),
            np.zeros((k, 2, 2)),
            np.zeros((k, 2)),
            np.zeros(k + 1, np.int64),
        )
        self.names = tuple(o.name for o in scenario.obstacles)
        self.column_names = tuple(
            c
            for name in ("destination", *self.names)
            for c in (*image_columns(name, "true"), *image_columns(name, "det"))
        )

    @staticmethod
    def applies(perception, controller, navigator, *hooks) -> bool:
        """Whether a run's parts are the ones this tick computes: the geometric camera without
        latency or lost frames on the truth's navigation, the NMPC with BFGS (any threat, and
        the image or flight-path reference: ``terminal`` asks the scene for its weight), and no
        observer asking for the objects every tick (telemetry, the video). The classes exactly:
        a subclass may perceive or solve otherwise."""
        if type(perception) is not GeometricPerception:
            return False
        return (
            type(controller) is Nmpc
            and controller.config.solver == "bfgs"
            and controller.config.los_reference != "terminal"
            and navigator is None
            and perception.frames.delay == 0
            and perception.frames.drop_rate == 0.0
            and all(hook is None for hook in hooks)
        )

    def step(self, state: PlantState, world: World, vehicle: VehicleState, memory):
        """(the controller's result, the values of the trace's image columns (``column_names``),
        the destination detected, the names of the obstacles in the scene) for this tick."""
        nmpc, perception = self.controller, self.perception
        pixel_draws = range_draws = _NO_DRAWS
        if self.noisy:
            pixels, ranges = noise_draws(world.camera_points_m, self.sensor)
            cam = perception.camera
            pixel_draws = (
                perception.pixel_rng.normal(0.0, cam.pixel_noise_px, pixels) if pixels else _NO_DRAWS
            )
            range_draws = perception.range_rng.normal(0.0, cam.range_noise_m, ranges) if ranges else _NO_DRAWS
        columns, flags, s0, vel = geometric_ocp_state(
            world.time_s, state.camera_axes_ned, state.position_ned_m, world.camera_points_m, self.sensor,
            pixel_draws, range_draws, self.tracker, self.tracks, vehicle.gamma_rad, vehicle.psi_rad,
            nmpc.config.depth_floor_m,
        )  # fmt: skip
        # the controller's time from here, as Nmpc.solve's (the perception above is not the law's)
        t_start = time.perf_counter()
        p = nmpc.params_for(vehicle, None)
        U_prev, H_prev, shift = nmpc.bfgs_start(vehicle, memory)
        solved = warm_started_bfgs(s0, U_prev, H_prev, shift, vel, p, *nmpc.bfgs_settings, *nmpc.input_bounds)
        result = nmpc.bfgs_result(t_start, vehicle, s0, vel, p, solved)
        flags = flags.tolist()
        tracked = [name for name, seen in zip(self.names, flags[1:]) if seen]
        return result, columns.ravel().tolist(), flags[0], tracked
