"""The camera in the loop (the paper's Section IV, in software):

    truth -> render.py (a frame at the camera's rate, sensor effects)
          -> detect.py (blobs, no identities) + range returns, paired by bearing
          -> frame queue (capture time travels with the frame: latency, drops)
          -> associate.py (tracks with ids, in NED, gated in image space)
          -> tracks predicted to the control time -> Scene
    the truth only scores the pipeline (associate.Scorer -> summary.json "perception")

The destination's beacon is measured as a direction at capture time and carried
to the control time with the navigation's attitude; its depth comes from the
waypoint, as on the geometric camera.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from controllers.types import ImageObject, Scene
from harness.perception.associate import (
    ImageTracker,
    RangeReturn,
    Scorer,
    TruthObject,
    pair_ranges,
    scene_obstacles,
)
from harness.perception.camera import camera_point, norm
from harness.perception.contrast import detect_by_contrast
from harness.perception.detect import detect_frame
from harness.perception.evidence import DetectionLog, contrast_dn
from harness.perception.geometric import MIN_DEPTH_M, Perceived, World, image_point_columns, truth_in_camera
from harness.perception.render import analytic_centroid_px, render
from harness.perception.scene import scene_spec
from harness.perception.types import BEACON, OBSTACLE, Blob, Effects, Frame, Optics, RenderObject
from harness.plants.base import PlantState
from harness.sim.random_streams import stream


@dataclass(frozen=True)
class _Capture:
    frame: Frame
    blobs: tuple[Blob, ...]
    returns: tuple[RangeReturn, ...]
    truth: tuple[TruthObject, ...]


def camera_rates_rps(previous_axes: np.ndarray | None, axes: np.ndarray, dt_s: float) -> tuple:
    """The camera's angular velocity in its own frame (x right, y down, z forward), from two
    attitudes dt apart: the skew part of R_now R_prev^T, rotated into the camera frame."""
    if previous_axes is None or dt_s <= 0.0:
        return (0.0, 0.0, 0.0)
    d = axes @ previous_axes.T  # rotation from the previous camera frame to the current one
    w = np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / (2.0 * dt_s)
    return tuple(float(x) for x in -w)


def occluded(objects: list[RenderObject]) -> list[bool]:
    """Whether each sphere is wholly hidden behind a nearer one (the geometry, not the image):
    its angular disc lies inside the nearer one's. Plain floats: a frame holds a few objects."""
    geo = []
    for ob in objects:
        x, y, z = (float(c) for c in ob.centre_cam_m)
        d = math.sqrt(x * x + y * y + z * z)
        geo.append((x, y, z, d, math.asin(min(1.0, ob.radius_m / d)) if d > 0 else math.pi, ob.radius_m))
    out = []
    for xa, ya, za, da, alpha_a, _ in geo:
        hidden = False
        for xb, yb, zb, db, alpha_b, rb in geo:
            # a disc no wider than a's cannot hold it (sep >= 0): no angle needed
            if hidden or db >= da or rb >= db or zb <= 0.0 or alpha_b < alpha_a:
                continue
            sep = math.acos(max(-1.0, min(1.0, (xa * xb + ya * yb + za * zb) / (da * db))))
            hidden = sep + alpha_a <= alpha_b
        out.append(hidden)
    return out


class RenderedPerception:
    """``camera.model = "rendered"``. Its memory (tracks, queued frames, the scorer) is reset by
    ``reset`` and visible as attributes; identity comes from the tracker, never from the truth."""

    def __init__(self, scenario):
        cam = scenario.camera
        self.scenario = scenario
        self._names = {"destination", *(o.name for o in scenario.obstacles)}
        self.optics = Optics(cam.focal_px, cam.width_px, cam.height_px, cam.k1, cam.k2)
        self.effects = Effects(cam.noise_dn, cam.exposure_s, cam.defocus_px, cam.exposure_gain, cam.gamma)
        self.scene = scene_spec(scenario)
        self._destination_ned_m = np.asarray(scenario.destination.position_m, float)
        self.reset()

    def reset(self) -> None:
        seed = self.scenario.seed
        self.image_rng, self.range_rng = stream(seed, "pixel_noise"), stream(seed, "range_noise")
        self.drop_rng = stream(seed, "frame_drops")
        self.tracker = ImageTracker()
        self.queue: deque[_Capture] = deque()
        self.scorer = Scorer(self.optics)
        self.destination_ray_ned: np.ndarray | None = None  # the beacon's last measured direction
        self._previous: tuple[float, np.ndarray] | None = None
        self.last_capture: _Capture | None = None
        self.blobs_dropped = 0  # components beyond the detector's per-frame cap, never measured
        self.log = DetectionLog(self.optics.focal_px)

    # -- sensing -------------------------------------------------------------------------------
    def _objects(self, state: PlantState, world: World) -> list[RenderObject]:
        beacon, *centres = truth_in_camera(state, world)
        centre = dict(zip(world.obstacles_ned_m, centres))
        objects = [
            RenderObject(OBSTACLE, o.name, centre[o.name], o.radius_m, o.albedo)
            for o in self.scenario.obstacles
        ]
        return [*objects, RenderObject(BEACON, "destination", beacon, self.scenario.camera.beacon_radius_m)]

    def _range_returns(self, objects: list[RenderObject]) -> tuple[RangeReturn, ...]:
        """The range sensor: every obstacle in the field of view within its reach."""
        sen, half_w, half_h = self.scenario.sensors, self.optics.width_px / 2, self.optics.height_px / 2
        out = []
        for ob in objects:
            p = ob.centre_cam_m
            d = math.sqrt(float(p @ p))
            if ob.kind != OBSTACLE or p[2] <= 0.0 or d > sen.range_max_m:
                continue
            u, v = self.optics.focal_px * p[0] / p[2], self.optics.focal_px * p[1] / p[2]
            if abs(u) > half_w or abs(v) > half_h:
                continue
            noise = self.range_rng.normal(0.0, sen.range_noise_m) if sen.range_noise_m > 0 else 0.0
            out.append(RangeReturn(p / d, max(0.0, d + sen.range_bias_m + noise)))
        return tuple(out)

    def _truth(self, objects: list[RenderObject], state: PlantState) -> tuple[TruthObject, ...]:
        """Each object's analytic image centre (None when behind the camera or outside the
        frame), whether a nearer one hides it, and an obstacle's contrast where it is in view."""
        hidden = occluded(objects)
        half_w, half_h = self.optics.width_px / 2, self.optics.height_px / 2
        out = []
        for ob, h in zip(objects, hidden):
            c, contrast = None, math.nan
            if ob.centre_cam_m[2] > ob.radius_m:
                u, v = analytic_centroid_px(self.optics, ob.centre_cam_m, ob.radius_m)
                c = (u, v) if abs(u) <= half_w and abs(v) <= half_h else None
            if c is not None and not h:
                contrast = contrast_dn(
                    self.optics, self.effects, self.scene, state.camera_axes_ned, state.position_ned_m, ob
                )
            out.append(TruthObject(ob.name, ob.kind, ob.centre_cam_m, ob.radius_m, c, h, contrast))
        return tuple(out)

    def _detect(
        self, state: PlantState, believed: PlantState, objects: list[RenderObject], rates, truth
    ) -> tuple[np.ndarray | None, tuple[Blob, ...]]:
        """The frame rendered from the true pose and the detector's blobs in it (``truth``, the
        frame's TruthObjects, is for a camera that draws its blobs from them: error_model.py)."""
        image = render(
            self.optics, self.effects, state.camera_axes_ned, objects, rates, self.image_rng, self.scene,
            state.position_ned_m,
        )  # fmt: skip
        cam = self.scenario.camera
        if cam.detector == "contrast":
            sun_cam = believed.camera_axes_ned @ self.scene.sun_direction_ned  # where navigation puts it
            found = detect_by_contrast(image, self.optics, cam.min_blob_area_px, self.effects, sun_cam)
        else:
            found = detect_frame(image, self.optics, cam.min_blob_area_px, self.effects)
        self.blobs_dropped += found.dropped
        return image, found.blobs

    def capture(self, state: PlantState, world: World, believed: PlantState | None = None) -> _Capture:
        """Render, detect and range one frame at ``world.time_s`` from the true pose; the frame
        keeps the pose the navigation believes (``believed``, default the truth), which the
        tracker back-projects with."""
        believed = state if believed is None else believed
        axes = state.camera_axes_ned
        rates = (0.0, 0.0, 0.0)  # only the motion blur uses them
        if self.effects.exposure_s > 0:
            rates = camera_rates_rps(
                self._previous[1] if self._previous else None,
                axes,
                world.time_s - self._previous[0] if self._previous else 0.0,
            )
        self._previous = (world.time_s, axes)
        objects = self._objects(state, world)
        truth = self._truth(objects, state)
        image, blobs = self._detect(state, believed, objects, rates, truth)
        frame = Frame(world.time_s, image, believed.camera_axes_ned, believed.position_ned_m.copy())
        return _Capture(frame, blobs, self._range_returns(objects), truth)

    # -- the tick ------------------------------------------------------------------------------
    def perceive(self, state: PlantState, world: World, believed: PlantState | None = None) -> Perceived:
        """One tick: the frame is rendered from the true pose; the tracks and the destination
        are placed with ``believed`` (the navigation's pose; default the truth)."""
        believed = state if believed is None else believed
        cam, t = self.scenario.camera, world.time_s
        now = self.capture(state, world, believed)
        score = self.scorer.add_frame(
            now.truth, now.blobs, self._tracks_in_image(now.frame), now.frame.capture_time_s
        )
        self.log.add(now.frame.capture_time_s, now.truth, now.blobs, score)
        if not (cam.drop_rate > 0.0 and self.drop_rng.random() < cam.drop_rate):
            self.queue.append(now)
        while self.queue and self.queue[0].frame.capture_time_s + cam.latency_s <= t + 1e-9:
            self._deliver(self.queue.popleft())
        scene = Scene(
            self._destination(believed, world),
            scene_obstacles(
                self.tracker.tracks,
                t,
                believed.camera_axes_ned,
                believed.position_ned_m,
                self.optics.focal_px,
            ),
        )
        detected = {
            name: now.blobs[j] for name, j in score.matched.items() if j is not None and name in self._names
        }
        centres = {t.name: t.centre_cam_m for t in now.truth}  # from the true pose, as rendered
        truth_cam = {name: centres[name] for name in ("destination", *world.obstacles_ned_m)}
        columns = image_point_columns(self.optics.focal_px, truth_cam, detected)
        dest_seen = "destination" in detected
        return Perceived(
            scene, dest_seen, columns, now.frame, {"blobs": now.blobs, "tracks": scene.obstacles}
        )

    def _deliver(self, c: _Capture) -> None:
        """A frame reaches the tracker: association at its capture time, scoring by the truth."""
        obstacles = [b for b in c.blobs if b.kind == OBSTACLE]
        ranges = pair_ranges(
            obstacles, c.returns, self.optics.focal_px, self.scenario.tracker.bearing_gate_deg
        )
        f = c.frame
        self.tracker = self.tracker.step(
            f.capture_time_s,
            f.camera_axes_ned,
            f.camera_position_ned_m,
            list(zip(obstacles, ranges)),
            self.optics.focal_px,
            self.scenario.tracker,
        )
        beacons = [b for b in c.blobs if b.kind == BEACON]
        if beacons:
            ray = self._beacon_ray(beacons, f)
            self.destination_ray_ned = f.camera_axes_ned.T @ (ray / norm(ray))
        self.last_capture = c

    def _beacon_ray(self, beacons: list[Blob], f: Frame) -> np.ndarray:
        """The camera-frame ray of the destination's beacon: the one blob, or of several (a
        detector that can be fooled finds glare and cloud edges too) the nearest to the direction
        where the navigation expects the waypoint."""
        rays = [np.array([b.u_centre_px, b.v_centre_px, self.optics.focal_px]) for b in beacons]
        if len(rays) == 1:
            return rays[0]
        expected = camera_point(f.camera_axes_ned, f.camera_position_ned_m, self._destination_ned_m)
        expected = expected / np.linalg.norm(expected)
        return max(rays, key=lambda r: float(r @ expected) / float(np.linalg.norm(r)))

    def _destination(self, state: PlantState, world: World) -> ImageObject:
        p_way = camera_point(state.camera_axes_ned, state.position_ned_m, world.destination_ned_m)
        depth = max(float(p_way[2]), MIN_DEPTH_M)
        f = self.optics.focal_px
        fresh = self.last_capture is not None and any(b.kind == BEACON for b in self.last_capture.blobs)
        if fresh and self.destination_ray_ned is not None:
            d = state.camera_axes_ned @ self.destination_ray_ned  # carried to the control time's attitude
            if d[2] > 0.0:
                return ImageObject("destination", f * d[0] / d[2], f * d[1] / d[2], depth, visible=True)
        return ImageObject("destination", f * p_way[0] / depth, f * p_way[1] / depth, depth, visible=False)

    def _tracks_in_image(self, frame: Frame) -> dict[str, tuple[float, float]]:
        """The confirmed tracks where they project in ``frame`` (the scorer follows their identity)."""
        seen = scene_obstacles(
            self.tracker.tracks,
            frame.capture_time_s,
            frame.camera_axes_ned,
            frame.camera_position_ned_m,
            self.optics.focal_px,
        )
        return {o.name: (o.u_px, o.v_px) for o in seen}

    def summary(self) -> dict:
        return {**self.scorer.summary(), "blobs_dropped": self.blobs_dropped}

    def detections(self) -> dict[str, np.ndarray]:
        """The run's detections table (evidence.py): what an error model is fitted from."""
        return self.log.table()
