"""Perception: the truth of one tick -> measurements -> tracks -> the controller's Scene.

    World (truth at t) -> camera + range sensor -> tracker -> build_scene
                       -> frame delivery (latency, drops) -> Perceived

The destination is a mission waypoint: its image point is measured when in view
(else predicted from the waypoint), its depth comes from the waypoint and the
navigation solution. Obstacles come only from tracks, so an unseen obstacle does
not exist for the controllers. ``GeometricPerception`` is the pinhole pipeline;
any object with ``reset()`` and ``perceive(state, world)`` plugs into the loop.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.types import ImageObject, Scene
from harness.perception.camera import CameraSensor, Detection, camera_point, camera_points
from harness.perception.tracker import Track, update_tracks
from harness.plants.base import PlantState
from harness.sim.random_streams import stream
from harness.sim.trace_schema import image_columns

MIN_DEPTH_M = 1.0  # an object behind the camera is pinned here (LOS near +-90 deg)


def _image_object(name, camera: CameraSensor, p_cam, velocity, visible=False) -> ImageObject:
    """An object seen at a camera-frame point (a point behind the camera pinned at the minimum depth)."""
    z = max(float(p_cam[2]), MIN_DEPTH_M)
    return ImageObject(
        name,
        camera.focal_px * p_cam[0] / z,
        camera.focal_px * p_cam[1] / z,
        z,
        tuple(map(float, velocity)),
        visible,
    )


def build_scene(
    state: PlantState,
    camera: CameraSensor,
    destination_ned,
    dest_det: Detection | None,
    detections: dict[str, Detection],
    tracks: dict[str, Track],
    destination_cam=None,
) -> Scene:
    """The controller's scene from this frame's detections and the tracks, placed with the pose
    ``state``; ``destination_cam``: the destination's camera-frame point from that pose, where
    the caller has it."""
    if destination_cam is None:
        destination_cam = camera_point(state.camera_axes_ned, state.position_ned_m, destination_ned)
    if dest_det is not None:  # measured where it is seen; its depth from the waypoint all the same
        depth = max(float(destination_cam[2]), MIN_DEPTH_M)
        dest = ImageObject("destination", dest_det.u_px, dest_det.v_px, depth, visible=True)
    else:
        dest = _image_object("destination", camera, destination_cam, (0.0, 0.0, 0.0))
    obstacles = []
    for name, track in tracks.items():
        det = detections.get(name)
        if det is not None and det.range_m is not None:
            depth = camera.detection_depth(det)
            obstacles.append(
                ImageObject(name, det.u_px, det.v_px, depth, tuple(map(float, track.velocity_ned_mps)), True)
            )
        else:
            p_cam = camera_point(
                state.camera_axes_ned, state.position_ned_m, track.predicted_position(state.time_s)
            )
            if p_cam[2] > MIN_DEPTH_M:
                obstacles.append(_image_object(name, camera, p_cam, track.velocity_ned_mps))
    return Scene(dest, tuple(obstacles))


def measured_positions(
    state: PlantState, camera: CameraSensor, detections: dict[str, Detection]
) -> dict[str, np.ndarray]:
    """NED positions of the ranged detections (navigation + camera pose + range)."""
    return {
        name: camera.detection_to_ned(det, state.camera_axes_ned, state.position_ned_m)
        for name, det in detections.items()
        if det.range_m is not None
    }


@dataclass(frozen=True)
class World:
    """The truth at one tick, for the sensors only (NED, metres). ``camera_points_m``: each
    object's camera-frame point from the true pose, the destination's first and then the
    obstacles' in ``obstacles_ned_m``'s order (the loop computes them once a tick for the
    sensors and the trace; None: ``truth_in_camera`` computes them)."""

    time_s: float
    destination_ned_m: np.ndarray
    obstacles_ned_m: dict[str, tuple[float, float, float]]
    camera_points_m: np.ndarray | None = None


def truth_in_camera(state: PlantState, world: World) -> np.ndarray:
    """``world.camera_points_m``, or computed from the true pose ``state`` where the world
    has none: (1 + obstacles) x 3, the destination first."""
    if world.camera_points_m is not None:
        return world.camera_points_m
    points = np.array([world.destination_ned_m, *world.obstacles_ned_m.values()], float)
    return camera_points(state.camera_axes_ned, state.position_ned_m, points)


@dataclass(frozen=True)
class Perceived:
    """What perception hands the controller this tick, what it detected in this frame, and
    for the trace and the video: ``columns`` (trace columns, the same every tick), ``frame``
    (the rendered image, if any) and ``overlay`` (what the video draws on it)."""

    scene: Scene
    destination_detected: bool
    columns: dict = field(default_factory=dict)
    frame: Any = None
    overlay: Any = None


class FrameDelivery:
    """Camera latency and frame drops between the sensors and the controller: the scene
    delivered is ``delay`` ticks old; a dropped frame delivers the previous one again."""

    def __init__(self, delay_ticks: int, drop_rate: float, rng: np.random.Generator):
        self.delay, self.drop_rate, self.rng = delay_ticks, drop_rate, rng
        self._queue: deque = deque()
        self._last = None

    def deliver(self, scene):
        self._queue.append(scene)
        if len(self._queue) > self.delay + 1:
            self._queue.popleft()
        fresh = self._queue[0]
        if self._last is not None and self.drop_rate > 0.0 and self.rng.random() < self.drop_rate:
            return self._last
        self._last = fresh
        return fresh


class GeometricPerception:
    """Pinhole projection of each object's centre (eq. 2), range sensor, CV tracker.
    Its memory (tracks, queued frames) is reset by ``reset`` and visible as attributes."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.camera = CameraSensor.from_scenario(scenario)
        self.reset()

    def reset(self) -> None:
        sc, seed = self.scenario, self.scenario.seed
        self.pixel_rng, self.range_rng = stream(seed, "pixel_noise"), stream(seed, "range_noise")
        self.frames = FrameDelivery(
            round(sc.camera.latency_s / sc.control_dt_s), sc.camera.drop_rate, stream(seed, "frame_drops")
        )
        self.tracks: dict[str, Track] = {}

    def perceive(self, state: PlantState, world: World, believed: PlantState | None = None) -> Perceived:
        """One tick: measured from the true pose; back-projected, tracked and re-projected with
        ``believed`` (the navigation's pose; default the truth)."""
        on_truth = believed is None
        believed = state if believed is None else believed
        cam = self.camera
        # each object's camera-frame point from the true pose: measured, and traced
        in_camera = truth_in_camera(state, world).tolist()
        truth_cam = dict(zip(("destination", *world.obstacles_ned_m), in_camera))
        dest_det = cam.observe_at("destination", truth_cam["destination"], self.pixel_rng, self.range_rng)
        detections = {}
        for name in world.obstacles_ned_m:
            det = cam.observe_at(name, truth_cam[name], self.pixel_rng, self.range_rng)
            if det is not None:
                detections[name] = det
        self.tracks = update_tracks(
            self.tracks, world.time_s, measured_positions(believed, cam, detections), self.scenario.tracker
        )
        scene = build_scene(
            believed, cam, world.destination_ned_m, dest_det, detections, self.tracks,
            truth_cam["destination"] if on_truth else None,
        )  # fmt: skip
        columns = image_point_columns(cam.focal_px, truth_cam, {"destination": dest_det, **detections})
        return Perceived(self.frames.deliver(scene), dest_det is not None, columns)


def image_point_columns(focal_px: float, truth_cam: dict, detected: dict) -> dict:
    """Trace columns: each object's true image point (its centre projected, from its
    camera-frame point in ``truth_cam``; NaN behind the camera) and the detected one (NaN when
    not detected), in pixels from the principal point."""
    out = {}
    for name, p in truth_cam.items():
        true_u, true_v = image_columns(name, "true")
        det_u, det_v = image_columns(name, "det")
        if p[2] > 0:
            out[true_u], out[true_v] = focal_px * p[0] / p[2], focal_px * p[1] / p[2]
        else:
            out[true_u] = out[true_v] = np.nan
        det = detected.get(name)
        if det is not None:
            out[det_u], out[det_v] = det.u_px, det.v_px
        else:
            out[det_u] = out[det_v] = np.nan
    return out
