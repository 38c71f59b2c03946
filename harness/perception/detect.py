"""The detector: one rendered frame -> blobs, without identities (OpenCV).

    uint8 frame -> denoised (Gaussian, only where the pixel noise reaches the class margins)
                -> class masks by intensity: obstacles darker than halfway between the lit
                   obstacle and the ground, the beacon brighter than halfway between sky and beacon
                -> 8-connected components (cv2.findContours, outer boundaries),
                   the MAX_BLOBS_PER_CLASS largest measured, the rest counted as dropped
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
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numba import njit

from harness.perception.candidates import AREA, NOT_FILTERED, blob_moments, contour_stats
from harness.perception.render import (
    BEACON_DN,
    GROUND_DN,
    OBSTACLE_LIT_DN,
    SKY_DN,
    tone_dn,
    undistorted_pixel_grid,
)
from harness.perception.types import BEACON, OBSTACLE, Blob, Effects, Kind, Optics

_KERNEL_3, _KERNEL_5 = np.ones((3, 3), np.uint8), np.ones((5, 5), np.uint8)
_DEFAULT_EFFECTS = Effects()
# A frame holds a few obstacles and one beacon: beyond this many components of a class the rest
# are clutter, and measuring each would cost the frame's time many times over.
MAX_BLOBS_PER_CLASS = 64
# Thresholds are decided on an image whose noise is at most this fraction of the smallest margin
# between a class's grey level and its threshold (4 sigma: about 3e-5 false pixels each).
_NOISE_MARGIN_FRACTION = 0.25
_MAX_DENOISE_SIGMA_PX = 5.0  # wider kernels would merge obstacles with each other
# A blob's box up to this many pixels has its edge band's levels taken pixel by pixel, in the
# compiled moments; a larger one has them filtered over the whole box first (filtered_levels).
# Timed on a disc's blob alone, the two cost the same near 550-650 px of box.
_LAZY_LEVELS_MAX_PX = 600


@dataclass(frozen=True)
class Detections:
    """One frame's blobs, and how many components the per-class cap left unmeasured."""

    blobs: tuple[Blob, ...]
    dropped: int


@lru_cache(maxsize=16)
def class_thresholds_dn(effects: Effects = _DEFAULT_EFFECTS) -> tuple[float, float]:
    """(obstacle, beacon) thresholds in output grey levels, halfway between the classes after the
    camera's exposure gain and gamma (the camera knows its own exposure settings)."""
    lo = tone_dn([OBSTACLE_LIT_DN, GROUND_DN, SKY_DN, BEACON_DN], effects)
    return float(lo[0] + lo[1]) / 2, float(lo[2] + lo[3]) / 2


@lru_cache(maxsize=16)
def denoise_sigma_px(effects: Effects = _DEFAULT_EFFECTS) -> float:
    """The Gaussian blur (sigma, px) that brings the camera's white noise (``noise_dn``, which the
    camera knows as it knows its exposure) down to _NOISE_MARGIN_FRACTION of the smallest margin
    between a class's grey level and its threshold; 0 where the noise is already that small. A
    2-D Gaussian of sigma s divides white noise by 2 sqrt(pi) s, from about 1 px on (narrower
    discrete kernels do less: 1 px is the least used)."""
    levels = tone_dn([OBSTACLE_LIT_DN, GROUND_DN, SKY_DN, BEACON_DN], effects)
    margins = [m for m in ((levels[1] - levels[0]) / 2, (levels[3] - levels[2]) / 2) if m > 0]
    allowed = _NOISE_MARGIN_FRACTION * min(margins, default=math.inf)
    if effects.noise_dn <= allowed:
        return 0.0
    sigma = effects.noise_dn / (2 * math.sqrt(math.pi) * allowed)
    return min(max(sigma, 1.0), _MAX_DENOISE_SIGMA_PX)


def detect(
    image: np.ndarray, optics: Optics, min_area_px: float = 2.0, effects: Effects = _DEFAULT_EFFECTS
) -> list[Blob]:
    """The blobs of obstacles and beacons in ``image`` (``detect_frame``'s, without the count of
    dropped components)."""
    return list(detect_frame(image, optics, min_area_px, effects).blobs)


def detect_frame(
    image: np.ndarray, optics: Optics, min_area_px: float = 2.0, effects: Effects = _DEFAULT_EFFECTS
) -> Detections:
    """The blobs of obstacles and beacons in ``image`` (uint8, height x width), obstacles first.

    With lens distortion (k1 or k2 nonzero) each pixel's centre is undistorted and weighted by its
    undistorted area before the moments are taken, so the centroid, the area and the radial extent
    (hence the corrected centre) are all undistorted; the bbox and ``touches_edge`` are in the
    distorted image. A same-class component inside another's hole counts as part of it (a merge).
    A blob that touches the edge is clipped: its centroid and corrected centre are biased.
    A noisy frame is denoised first (``denoise_sigma_px``) and measured denoised."""
    t_obstacle, t_beacon = class_thresholds_dn(effects)
    grid = undistorted_pixel_grid(optics)
    sigma = denoise_sigma_px(effects)
    if sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    blobs, dropped = [], 0
    rows = _class_rows(image, math.floor(t_obstacle), math.floor(t_beacon))  # one pass for both
    for kind, mode, threshold, held in (
        (OBSTACLE, cv2.THRESH_BINARY_INV, t_obstacle, rows[:2]),
        (BEACON, cv2.THRESH_BINARY, t_beacon, rows[2:]),
    ):
        mask, mask_row, contours = _class_mask(image, threshold, mode == cv2.THRESH_BINARY, held)
        kept = _largest(contours, MAX_BLOBS_PER_CLASS)
        dropped += len(contours) - len(kept)
        boxes = [cv2.boundingRect(c) for c in contours] if len(contours) > 1 else None
        for contour in kept:
            alone = boxes is None or _alone(cv2.boundingRect(contour), boxes)
            blob = _blob(
                kind, image, mask, contour, optics, grid, min_area_px, mask_row=mask_row, alone=alone
            )
            if blob is not None:
                blobs.append(blob)
    return Detections(tuple(blobs), dropped)


def _class_mask(
    image: np.ndarray, threshold: float, bright: bool, held: tuple[int, int] | None = None
) -> tuple[np.ndarray, int, tuple]:
    """``cv2.threshold``'s mask of the pixels above ``threshold`` (``bright``) or not above it, as
    rows [first, first + len(mask)) of the frame's mask (every other row is 0), ``first``, and the
    outer contours (``cv2.findContours``), the same as over the whole frame. Only the rows that
    hold such a pixel, and two either side, are thresholded and traced (a frame's obstacles are a
    few small discs: most rows hold none); a blob's box grown by 2 px lies within them. ``held``:
    those rows, [first, end), where ``_class_rows`` found them already."""
    level = math.floor(threshold)  # what OpenCV compares an 8-bit image with
    mode = cv2.THRESH_BINARY if bright else cv2.THRESH_BINARY_INV
    if not 0 <= level < 255:
        mask = cv2.threshold(image, threshold, 1, mode)[1]
        return mask, 0, cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
    if held is None:
        rows = _class_rows(image, level, level)
        held = rows[2:] if bright else rows[:2]
    first, end = held
    if first == end:
        return image[:0], 0, ()
    first, end = max(first - 2, 0), min(end + 2, image.shape[0])
    band = cv2.threshold(image[first:end], threshold, 1, mode)[1]
    # beyond the band every pixel is 0, as findContours pads the band's edges: the same outlines
    return band, first, cv2.findContours(band, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=(0, first))[0]


@njit(cache=True)
def _class_rows(image, dark_level, bright_level):
    """[first, end) of the rows that hold a pixel not above ``dark_level``, then of those that
    hold one above ``bright_level``: (dark_first, dark_end, bright_first, bright_end), (0, 0)
    for a class no row holds."""
    h, w = image.shape
    dark_first, dark_end, bright_first, bright_end = h, 0, h, 0
    for row in range(h):
        lo, hi = np.uint8(255), np.uint8(0)
        for col in range(w):  # a row's extremes: a loop the compiler vectorises
            p = image[row, col]
            lo, hi = min(lo, p), max(hi, p)
        if lo <= dark_level:
            dark_first, dark_end = min(dark_first, row), row + 1
        if hi > bright_level:
            bright_first, bright_end = min(bright_first, row), row + 1
    if not dark_end:
        dark_first = 0
    if not bright_end:
        bright_first = 0
    return dark_first, dark_end, bright_first, bright_end


def _largest(contours, limit: int) -> list:
    """The ``limit`` contours of largest enclosed area, in their original order (all of them, as
    they are, where there are no more than ``limit``)."""
    if len(contours) <= limit:
        return list(contours)
    lengths = np.fromiter(map(len, contours), float, len(contours))
    areas = contour_stats(contours)[:, AREA] + lengths  # + boundary: 1-px blobs count
    keep = np.sort(np.argsort(-areas, kind="stable")[:limit])
    return [contours[i] for i in keep]


def _alone(box, boxes) -> bool:
    """Whether ``box`` (col, row, width, height) grown by 2 px meets none of ``boxes`` but itself
    (a contour's own box is among them, once)."""
    col, row, w, h = box
    c0, r0, c1, r1 = col - 2, row - 2, col + w + 2, row + h + 2
    met = sum(1 for c, r, bw, bh in boxes if c < c1 and c + bw > c0 and r < r1 and r + bh > r0)
    return met == 1


def _blob(
    kind: Kind,
    image,
    mask,
    contour,
    optics: Optics,
    grid,
    min_area_px: float,
    dark: bool | None = None,
    mask_row: int = 0,
    alone: bool = False,
) -> Blob | None:
    """The blob of one contour of ``mask`` (the frame's rows from ``mask_row`` on): its sub-pixel
    moments over the edge band (candidates.blob_moments, over the contour's box grown by 2 px),
    then the off-axis correction. ``dark``: the object is darker than its background (default:
    obstacles are, the beacon is not). ``alone``: no other outer contour's box meets this one's
    grown box, so every mask pixel in it is this contour's or lies in its holes (findContours'
    outer contours: a component in a hole has none of its own), which the filled contour holds."""
    dark = kind == OBSTACLE if dark is None else dark
    col, row, w, h = cv2.boundingRect(contour)
    c0, r0 = max(col - 2, 0), max(row - 2, 0)
    c1, r1 = min(col + w + 2, optics.width_px), min(row + h + 2, optics.height_px)
    if alone:  # the filled contour and the mask agree over the box (read, never written)
        component = mask[r0 - mask_row : r1 - mask_row, c0:c1]
    else:
        component = np.zeros((r1 - r0, c1 - c0), np.uint8)
        cv2.drawContours(component, [contour], -1, 1, cv2.FILLED, offset=(-c0, -r0))
        component &= mask[r0 - mask_row : r1 - mask_row, c0:c1]
    # OpenCV's vectorised filters beat the per-pixel windows on a large box; same values
    big = component.size > _LAZY_LEVELS_MAX_PX
    filtered = filtered_levels(image[r0:r1, c0:c1], component, dark) if big else NOT_FILTERED
    m = blob_moments(image, r0, r1, c0, c1, component, r0, c0, dark, *grid, filtered)
    return blob_from_moments(kind, m, (col, row, w, h), optics, min_area_px)


def filtered_levels(patch, component, dark: bool) -> tuple[np.ndarray, ...]:
    """``blob_moments``' (outer, inner, B, O) over a box by OpenCV's filters: the component
    dilated and eroded by 3 x 3, the background B (the brightest level in 5 x 5 for a dark
    blob) and the object's level O (the darkest in 3 x 3; for a bright blob the other way)."""
    darkest, brightest = (cv2.erode, cv2.dilate) if dark else (cv2.dilate, cv2.erode)
    return (
        cv2.dilate(component, _KERNEL_3),
        cv2.erode(component, _KERNEL_3),
        brightest(patch, _KERNEL_5),
        darkest(patch, _KERNEL_3),
    )


def blob_from_moments(kind: Kind, m, bbox, optics: Optics, min_area_px: float) -> Blob | None:
    """The Blob of moments ``m`` (``candidates.blob_moments``) and bbox (col, row, width, height): its
    centroid, the off-axis correction of its centre (module docstring); None below
    ``min_area_px``."""
    col, row, w, h = bbox
    area = float(m[0])
    if area < min_area_px:
        return None
    uc, vc = m[1] / area, m[2] / area
    r_c = math.hypot(uc, vc)
    u_centre, v_centre = uc, vc
    if r_c > 1e-6:
        eu, ev = uc / r_c, vc / r_c
        var_r = (eu * eu * m[3] + 2 * eu * ev * m[4] + ev * ev * m[5]) / area - r_c * r_c
        a = 2.0 * math.sqrt(max(var_r, 0.0))  # the radial semi-axis
        f = optics.focal_px
        r_centre = f * math.tan((math.atan((r_c - a) / f) + math.atan((r_c + a) / f)) / 2)
        u_centre, v_centre = r_centre * eu, r_centre * ev
    edge = col == 0 or row == 0 or col + w == optics.width_px or row + h == optics.height_px
    return Blob(kind, float(uc), float(vc), float(u_centre), float(v_centre), area, (col, row, w, h), edge)
