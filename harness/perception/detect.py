"""The detector: one rendered frame -> blobs, without identities (OpenCV).

    uint8 frame -> class masks by intensity: obstacles darker than halfway between the lit
                   obstacle and the ground, the beacon brighter than halfway between sky and beacon
                -> 8-connected components (cv2.findContours, outer boundaries)
                -> per component: pixel moments (undistorted when k1, k2 != 0) -> area centroid,
                   radial second moment -> the sphere's centre direction (off-axis correction)
                -> Blob(kind, centroid, corrected centre, area, bbox, touches_edge)

The off-axis correction: a sphere at angle theta off the axis images as an ellipse whose radial
extremes lie at f tan(theta -+ alpha). Its radial semi-axis a comes from the blob's variance
along the radial direction (a^2 / 4 for a filled ellipse); with r_c the centroid's radius,
theta = (atan((r_c - a) / f) + atan((r_c + a) / f)) / 2 and the centre is imaged at f tan(theta).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .render import BEACON_DN, GROUND_DN, OBSTACLE_LIT_DN, SKY_DN, tone_dn, undistorted_pixel_grid
from .types import BEACON, OBSTACLE, Blob, Effects, Kind, Optics


def class_thresholds_dn(effects: Effects = Effects()) -> tuple[float, float]:
    """(obstacle, beacon) thresholds in output grey levels, halfway between the classes after the
    camera's exposure gain and gamma (the camera knows its own exposure settings)."""
    lo = tone_dn([OBSTACLE_LIT_DN, GROUND_DN, SKY_DN, BEACON_DN], effects)
    return float(lo[0] + lo[1]) / 2, float(lo[2] + lo[3]) / 2


def detect(image: np.ndarray, optics: Optics, min_area_px: float = 2.0, effects: Effects = Effects()) -> list[Blob]:
    """The blobs of obstacles and beacons in ``image`` (uint8, height x width), obstacles first.

    With lens distortion (k1 or k2 nonzero) each pixel's centre is undistorted and weighted by its
    undistorted area before the moments are taken, so the centroid, the area and the radial extent
    (hence the corrected centre) are all undistorted; the bbox and ``touches_edge`` are in the
    distorted image. A same-class component inside another's hole counts as part of it (a merge).
    A blob that touches the edge is clipped: its centroid and corrected centre are biased."""
    t_obstacle, t_beacon = class_thresholds_dn(effects)
    distorted = bool(optics.k1 or optics.k2)
    grid = undistorted_pixel_grid(optics) if distorted else None
    blobs = []
    for kind, mode, threshold in ((OBSTACLE, cv2.THRESH_BINARY_INV, t_obstacle), (BEACON, cv2.THRESH_BINARY, t_beacon)):
        mask = cv2.threshold(image, threshold, 1, mode)[1]
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        for contour in contours:
            blob = _blob(kind, mask, contour, optics, grid, min_area_px)
            if blob is not None:
                blobs.append(blob)
    return blobs


def _blob(kind: Kind, mask, contour, optics: Optics, grid, min_area_px: float) -> Blob | None:
    col, row, w, h = cv2.boundingRect(contour)
    roi = np.zeros((h, w), np.uint8)
    cv2.drawContours(roi, [contour], -1, 1, cv2.FILLED, offset=(-col, -row))
    rows, cols = np.nonzero(roi & mask[row : row + h, col : col + w])
    if grid is None:
        cx, cy = optics.principal_point_px
        u, v, weight = cols + (col - cx), rows + (row - cy), np.ones(len(rows))
    else:
        u, v, weight = (a[rows + row, cols + col] for a in grid)
    area = float(weight.sum())
    if area < min_area_px:
        return None
    uc, vc = float(weight @ u) / area, float(weight @ v) / area
    du, dv = u - uc, v - vc
    r_c = math.hypot(uc, vc)
    u_centre, v_centre = uc, vc
    if r_c > 1e-6:
        eu, ev = uc / r_c, vc / r_c
        a = 2.0 * math.sqrt(float(weight @ (du * eu + dv * ev) ** 2) / area)  # radial semi-axis
        f = optics.focal_px
        theta = (math.atan((r_c - a) / f) + math.atan((r_c + a) / f)) / 2
        r_centre = f * math.tan(theta)
        u_centre, v_centre = r_centre * eu, r_centre * ev
    edge = col == 0 or row == 0 or col + w == optics.width_px or row + h == optics.height_px
    return Blob(kind, uc, vc, u_centre, v_centre, area, (col, row, w, h), edge)
