"""What the rendered camera made of each object, frame by frame: the evidence that a perception
error model is fitted from (error_model.py), kept as a run's detections table.

    each frame: the truth's objects in view, unoccluded (range, image radius, off-axis angle,
                contrast against the background behind them)
              x the scorer's match (detected or not, the centroid's error where it is measured)
              + the blobs that match no object (false detections, with where and how large)

One row per object per frame and one per false detection (``object`` empty). Errors are NaN
where the scorer does not measure them (a miss, a merge, a blob clipped by the frame's edge).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from harness.perception.associate import FrameScore, TruthObject
from harness.perception.camera import off_axis_deg
from harness.perception.render import background_dn, sphere_dn, tone_dn
from harness.perception.scene import SceneSpec
from harness.perception.types import OBSTACLE, Blob, Effects, Optics, RenderObject

DETECTION_COLUMNS = (
    "frame", "time_s", "object", "kind", "range_m", "radius_px", "off_axis_deg", "contrast_dn",
    "detected", "error_u_px", "error_v_px", "u_px", "v_px", "area_px",
)  # fmt: skip


def contrast_dn(
    optics: Optics,
    effects: Effects,
    scene: SceneSpec,
    camera_axes_ned,
    camera_position_ned_m,
    obj: RenderObject,
) -> float:
    """An obstacle's contrast in the frame: its mean grey level over its disc less the
    background's along its centre's ray, both through the camera's tone curve (NaN for a beacon,
    a light, or an object behind the camera)."""
    if obj.kind != OBSTACLE or obj.centre_cam_m[2] <= 0.0:
        return math.nan
    background = background_dn(optics, scene, camera_axes_ned, camera_position_ned_m, obj.centre_cam_m)
    return float(tone_dn(sphere_dn(obj, camera_axes_ned, scene), effects) - tone_dn(background, effects))


class DetectionLog:
    """The rows of a run's detections table, added frame by frame."""

    def __init__(self, focal_px: float):
        self.focal_px = focal_px
        self.rows: list[tuple] = []
        self.frames = 0

    def add(
        self, time_s: float, truth: Sequence[TruthObject], blobs: Sequence[Blob], score: FrameScore
    ) -> None:
        frame = self.frames
        self.frames += 1
        for t in truth:
            if t.centroid_px is None or t.occluded:
                continue
            j = score.matched.get(t.name)
            u, v = t.centroid_px
            du = dv = area = math.nan
            if j is not None:
                area = blobs[j].area_px
                if t.name in score.errors_px:
                    du, dv = blobs[j].u_px - u, blobs[j].v_px - v
            self.rows.append(
                (
                    frame, time_s, t.name, t.kind, t.range_m, t.radius_px(self.focal_px),
                    off_axis_deg(t.centre_cam_m), t.contrast_dn, int(j is not None), du, dv, u, v, area,
                )
            )  # fmt: skip
        for j in score.false_blobs:
            b = blobs[j]
            self.rows.append(
                (
                    frame,
                    time_s,
                    "",
                    b.kind,
                    *(math.nan,) * 4,
                    1,
                    math.nan,
                    math.nan,
                    b.u_px,
                    b.v_px,
                    b.area_px,
                )
            )

    def table(self) -> dict[str, np.ndarray]:
        """The rows as columns (names and kinds as strings, the rest as floats)."""
        columns = list(zip(*self.rows)) if self.rows else [()] * len(DETECTION_COLUMNS)
        return {
            key: np.array(col, dtype=str if key in ("object", "kind") else float)
            for key, col in zip(DETECTION_COLUMNS, columns)
        }
