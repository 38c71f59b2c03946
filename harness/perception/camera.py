"""Pinhole camera (eq. 2) with a rectangular image, and a range sensor."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from harness.config.scenario import Scenario


@dataclass(frozen=True)
class Detection:
    """One object in one frame: image point (px from the principal point) and,
    when the range sensor reaches it, its range (m, along the line of sight)."""

    name: str
    u_px: float
    v_px: float
    range_m: float | None


def norm(vector: np.ndarray) -> float:
    """``float(np.linalg.norm(vector))`` of a float vector by its own steps (the dot product, then
    the square root), the same to the bit without its overhead: called several times a frame."""
    return math.sqrt(vector.dot(vector))


def off_axis_deg(p_cam) -> float:
    """The angle of a camera-frame point from the optical axis (past 90 deg behind the camera)."""
    return math.degrees(math.atan2(math.hypot(float(p_cam[0]), float(p_cam[1])), float(p_cam[2])))


def camera_point(camera_axes_ned: np.ndarray, camera_pos_ned, point_ned) -> np.ndarray:
    """The point in camera coordinates (x right, y down, z forward)."""
    return camera_point_array(
        np.asarray(camera_axes_ned, float), np.asarray(camera_pos_ned, float), np.asarray(point_ned, float)
    )


@njit(cache=True)
def camera_point_array(axes, position, point):
    """``camera_point`` of float arrays, compiled (and callable from compiled code)."""
    # written out: called a dozen times a tick, where numpy's matrix product costs its overhead
    d0, d1, d2 = point[0] - position[0], point[1] - position[1], point[2] - position[2]
    out = np.empty(3)
    for i in range(3):
        out[i] = axes[i, 0] * d0 + axes[i, 1] * d1 + axes[i, 2] * d2
    return out


@njit(cache=True)
def camera_points(axes, position, points):
    """``camera_point`` of each row of ``points`` (k x 3), in one call: the same arithmetic."""
    out = np.empty((points.shape[0], 3))
    for k in range(points.shape[0]):
        d0, d1, d2 = points[k, 0] - position[0], points[k, 1] - position[1], points[k, 2] - position[2]
        for i in range(3):
            out[k, i] = axes[i, 0] * d0 + axes[i, 1] * d1 + axes[i, 2] * d2
    return out


@njit(cache=True)
def truth_points(time_s, destination, motion, axes, position):
    """(obstacle positions at ``time_s``, k x 3; every object's camera-frame point, destination
    first, (1 + k) x 3) for obstacles on straight lines (``motion``: a row per obstacle, start
    position then velocity): ``obstacle_position``'s and ``camera_points``' arithmetic in one
    call."""
    k = motion.shape[0]
    points = np.empty((k + 1, 3))
    for j in range(3):  # element by element: a slice assignment compiles its error's formatting
        points[0, j] = destination[j]
        for i in range(k):
            points[i + 1, j] = motion[i, j] + motion[i, 3 + j] * time_s
    return points[1:], camera_points(axes, position, points)


@dataclass(frozen=True)
class CameraSensor:
    focal_px: float
    width_px: int
    height_px: int
    pixel_noise_px: float
    range_max_m: float
    range_noise_m: float
    range_bias_m: float = 0.0

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> CameraSensor:
        cam, sen = scenario.camera, scenario.sensors
        return cls(
            cam.focal_px,
            cam.width_px,
            cam.height_px,
            cam.pixel_noise_px,
            sen.range_max_m,
            sen.range_noise_m,
            sen.range_bias_m,
        )

    @property
    def half_fov_deg(self) -> tuple[float, float]:
        return (
            math.degrees(math.atan(self.width_px / 2 / self.focal_px)),
            math.degrees(math.atan(self.height_px / 2 / self.focal_px)),
        )

    def in_view(self, p_cam: np.ndarray) -> bool:
        if p_cam[2] <= 0.0:  # behind the camera: nothing is imaged
            return False
        u, v = self.focal_px * p_cam[0] / p_cam[2], self.focal_px * p_cam[1] / p_cam[2]
        return abs(u) <= self.width_px / 2 and abs(v) <= self.height_px / 2

    def observe(
        self, name, camera_axes_ned, camera_pos_ned, point_ned, pixel_rng, range_rng
    ) -> Detection | None:
        """The detection of one object, or None when it is outside the image. Pixel and
        range noise come from their own generators (harness.sim.random_streams)."""
        return self.observe_at(
            name, camera_point(camera_axes_ned, camera_pos_ned, point_ned), pixel_rng, range_rng
        )

    def observe_at(self, name, p_cam, pixel_rng, range_rng) -> Detection | None:
        """``observe`` of an object at the camera-frame point ``p_cam`` (``in_view`` written in:
        called for every object every tick)."""
        x, y, z = p_cam
        if z <= 0.0:
            return None
        u, v = self.focal_px * x / z, self.focal_px * y / z
        if not (abs(u) <= self.width_px / 2 and abs(v) <= self.height_px / 2):
            return None
        if self.pixel_noise_px > 0.0:
            u, v = (
                u + pixel_rng.normal(0.0, self.pixel_noise_px),
                v + pixel_rng.normal(0.0, self.pixel_noise_px),
            )
        distance = math.sqrt(x * x + y * y + z * z)  # as the compiled tick (harness/sim/compiled_tick.py)
        rng_m = None
        if distance <= self.range_max_m:
            noise = range_rng.normal(0.0, self.range_noise_m) if self.range_noise_m > 0 else 0.0
            rng_m = max(0.0, distance + self.range_bias_m + noise)
        return Detection(name, float(u), float(v), rng_m)

    def _ray_scale(self, det: Detection) -> float:
        """A ranged detection's range over its ray's length in pixels (back_project's scale)."""
        u, v, f = det.u_px, det.v_px, self.focal_px
        return det.range_m / math.sqrt(u * u + v * v + f * f)

    def detection_to_camera(self, det: Detection) -> np.ndarray:
        """Back-project a ranged detection to a camera-frame point."""
        scale = self._ray_scale(det)
        return np.array((scale * det.u_px, scale * det.v_px, scale * self.focal_px))

    def detection_depth(self, det: Detection) -> float:
        """``detection_to_camera(det)[2]``, its depth alone, by the same steps."""
        return self._ray_scale(det) * self.focal_px

    def detection_to_ned(self, det: Detection, camera_axes_ned: np.ndarray, camera_pos_ned: np.ndarray):
        """A ranged detection's NED position from the camera's pose: ``detection_to_camera``
        turned into NED and placed at the camera, in one compiled call."""
        return back_project(det.u_px, det.v_px, det.range_m, self.focal_px, camera_axes_ned, camera_pos_ned)


@njit(cache=True)
def back_project(u, v, range_m, focal, axes, position):
    """The NED position of an image point (u, v) ranged at ``range_m`` from a camera with rows
    ``axes`` (its axes in NED) at ``position``."""
    scale = range_m / math.sqrt(u * u + v * v + focal * focal)
    x, y, z = scale * u, scale * v, scale * focal
    out = np.empty(3)
    for j in range(3):  # position + axes.T @ (x, y, z), written out
        out[j] = position[j] + (axes[0, j] * x + axes[1, j] * y + axes[2, j] * z)
    return out
