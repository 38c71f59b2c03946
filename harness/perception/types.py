"""What flows through the rendered camera's pipeline (camera frame: x right,
y down, z forward; image points in pixels from the principal point, u right,
v down, as harness.perception.camera; pixel indices (col, row) from the top left).

    truth -> RenderObject -> render.py -> Frame -> detect.py -> Blob
          -> associate.py (tracks, ids) -> Scene
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

OBSTACLE, BEACON = "obstacle", "beacon"
Kind = Literal["obstacle", "beacon"]


@dataclass(frozen=True)
class Optics:
    """A pinhole camera with radial distortion (k1, k2 on the normalised radius);
    the principal point is the image centre."""

    focal_px: float
    width_px: int
    height_px: int
    k1: float = 0.0
    k2: float = 0.0

    @property
    def principal_point_px(self) -> tuple[float, float]:
        """(col, row) of the principal point: pixel (i, j) covers [i - 0.5, i + 0.5]."""
        return ((self.width_px - 1) / 2.0, (self.height_px - 1) / 2.0)


@dataclass(frozen=True)
class Effects:
    """Sensor effects of the rendered camera (scenario [camera] keys)."""

    noise_dn: float = 0.0  # std of white noise, grey levels
    exposure_s: float = 0.0  # motion blur: the body rates over this time
    defocus_px: float = 0.0  # Gaussian blur sigma
    exposure_gain: float = 1.0  # scales the scene's radiance
    gamma: float = 1.0  # output = 255 (radiance / 255) ** (1 / gamma)


@dataclass(frozen=True)
class RenderObject:
    """One sphere to draw, from the truth. ``name`` is for scoring only."""

    kind: Kind
    name: str
    centre_cam_m: np.ndarray  # (3,) camera frame
    radius_m: float
    albedo: float = 0.2  # an obstacle's; a beacon is emissive


@dataclass(frozen=True)
class Frame:
    """One rendered image and when and where it was taken."""

    capture_time_s: float
    image: np.ndarray | None  # (height, width) uint8 grey levels; None: a camera that draws none
    camera_axes_ned: np.ndarray  # rows: right, down, forward in NED, at capture
    camera_position_ned_m: np.ndarray


@dataclass(frozen=True)
class Blob:
    """One detection, without identity. Points are undistorted, in pixels from the principal
    point. ``u_px, v_px``: the blob's area centroid; ``u_centre_px, v_centre_px``: the image of
    the sphere's centre direction, corrected for the off-axis ellipse (docs/design/conventions.md)."""

    kind: Kind
    u_px: float
    v_px: float
    u_centre_px: float
    v_centre_px: float
    area_px: float
    bbox_px: tuple[int, int, int, int]  # col, row, width, height in the (distorted) image
    touches_edge: bool
