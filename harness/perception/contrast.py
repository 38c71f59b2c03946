"""The detector that does not know the scene (``camera.detector = "contrast"``): blobs from image
evidence alone, of either polarity, however many there are.

    uint8 frame -> its noise, estimated from the frame (MAD of a 3 x 3 high-pass) -> denoised
                   where that noise would reach the least contrast
    -> contrast by morphology: the black top-hat (closing - frame: what is darker than its
       surroundings and smaller than the structuring element) and the white top-hat (frame -
       opening), at two scales: a 34 px square at half resolution and a 164 px one at a quarter.
       A closing or an opening leaves a straight edge where it is (the horizon, a shore, a
       field's border), so only compact features respond; the larger scale keeps a near obstacle
    -> each scale's contrast in units of its threshold, max(MIN_CONTRAST_DN, NOISE_K x noise,
       CLUTTER_K x the median contrast round it): where there is clutter the bar is higher
    -> candidates where either scale passes 1, dark and bright apart (cv2.findContours)
    -> a size and shape test: at most MAX_SIZE_FRACTION of the frame across, the equivalent
       ellipse no longer than MAX_ASPECT, round enough (4 pi A / P^2); a component that fails (an
       obstacle merged with dark terrain, say) is split at higher contrast, its round core kept
    -> each blob's own mask at full resolution, halfway between its extreme level and its
       surroundings' (the class detector's threshold, found per blob), then sub-pixel moments
       (candidates.blob_moments), all candidates of a frame in one compiled call (candidates.py)
    -> the beacon: a saturated blob (at the camera's white level: the destination carries a
       light, the cue a real beacon gives), not in the sun's glare; obstacles: every other blob

It knows neither the grey levels of the classes nor how many obstacles there are: texture,
cloud edges and glare that pass the tests are false detections, and they go to the tracker,
which births a track only from a blob with a range return. The sun's direction (where the
navigation puts it: time, place and attitude) is the one thing about the world it is told.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

from harness.perception.candidates import (
    AREA,
    COL,
    HEIGHT,
    M00,
    MU02,
    MU11,
    MU20,
    PERIMETER,
    ROW,
    WIDTH,
    contour_stats,
    measure_candidates,
)
from harness.perception.detect import MAX_BLOBS_PER_CLASS, Detections, _largest, blob_from_moments
from harness.perception.render import tone_dn, undistorted_pixel_grid
from harness.perception.types import BEACON, OBSTACLE, Blob, Effects, Optics

FINE_SQUARE_PX, COARSE_SQUARE_PX = 17, 41  # at half and at a quarter resolution: 34 and 164 px
CLUTTER_CELLS, CLUTTER_CELL_PX = 21, 4  # the clutter's median: over 21 x 21 cells of 4 x 4 px
MIN_CONTRAST_DN = 12.0  # the least difference from the surroundings a detection needs
# The top-hat measures from the window's extreme, which white noise puts about 3 sigma out: a
# threshold of 7 sigma leaves 4 sigma beyond it. Clutter's bar: 3 x its median contrast.
NOISE_K, CLUTTER_K = 7.0, 3.0
MAX_SIZE_FRACTION = 0.5  # of the frame's width, the ellipse's long axis
MAX_ASPECT = 2.5
MIN_ROUNDNESS = 0.55  # 4 pi area / perimeter^2: a disc 1, a square 0.79, a 4:1 strip 0.5
ROUNDNESS_FROM_PX = 40.0  # smaller blobs are all staircase: their outline says nothing
SATURATION_MARGIN_DN = 3.0
SPLIT_LEVELS = (1.6, 2.5, 4.0)  # contrast, in thresholds, at which a failed component is split
MAX_SPLITS_PER_LEVEL = 12
SUN_GLARE_RAD = math.radians(8.0)  # blobs this near the sun's direction are glare
_MAX_DENOISE_SIGMA_PX = 5.0
_DEFAULT_EFFECTS = Effects()
_KERNEL_3 = np.ones((3, 3), np.uint8)
_FINE_SQUARE, _COARSE_SQUARE = (np.ones((k, k), np.uint8) for k in (FINE_SQUARE_PX, COARSE_SQUARE_PX))


def frame_noise_dn(image: np.ndarray) -> float:
    """The white-noise standard deviation the frame shows: 1.4826 x the median absolute 3 x 3
    high-pass (sqrt(8/9) sigma for white noise) of every other row and column, in grey levels;
    texture only raises it, so it errs toward blurring more. Rounding the 3 x 3 mean to a grey
    level adds a quarter level at most."""
    sub = np.ascontiguousarray(image[::2, ::2])
    high = cv2.absdiff(sub, cv2.blur(sub, (3, 3), borderType=cv2.BORDER_REPLICATE))
    counts = np.bincount(high.ravel(), minlength=256)
    median = int(np.searchsorted(np.cumsum(counts), high.size / 2))
    return 1.4826 * median / math.sqrt(8.0 / 9.0)


class Contrast:
    """The frame's contrast per polarity in units of its threshold (module docstring), at half
    resolution (float32): 1 detects, SPLIT_LEVELS split. Half resolution finds the candidates;
    each blob's own pixels are then taken at full resolution (candidates.own_pixels)."""

    def __init__(self, image: np.ndarray, floor_dn: float):
        h, w = image.shape
        half = cv2.resize(image, ((w + 1) // 2, (h + 1) // 2), interpolation=cv2.INTER_AREA)
        quarter = cv2.resize(half, ((w + 3) // 4, (h + 3) // 4), interpolation=cv2.INTER_AREA)
        per_scale: dict[bool, list[np.ndarray]] = {True: [], False: []}
        for img, se in ((half, _FINE_SQUARE), (quarter, _COARSE_SQUARE)):
            padded, pad = _padded(img, se.shape[0])
            for dark, op in ((True, cv2.MORPH_BLACKHAT), (False, cv2.MORPH_TOPHAT)):
                response = cv2.morphologyEx(padded, op, se)[pad:-pad, pad:-pad]
                # the clutter's window is five times the element: an obstacle the element keeps
                # fills too little of it to set the median (cells of 4 x 4 at each scale)
                h_c, w_c = -(-img.shape[0] // CLUTTER_CELL_PX), -(-img.shape[1] // CLUTTER_CELL_PX)
                coarse = cv2.resize(response, (w_c, h_c), interpolation=cv2.INTER_AREA)
                clutter = cv2.resize(cv2.medianBlur(coarse, CLUTTER_CELLS), img.shape[::-1])
                bar = np.maximum(CLUTTER_K * clutter.astype(np.float32), floor_dn)
                units = response.astype(np.float32) / bar
                per_scale[dark].append(cv2.resize(units, half.shape[::-1], interpolation=cv2.INTER_LINEAR))
        self.units = {dark: np.maximum(*maps) for dark, maps in per_scale.items()}

    def beyond(self, dark: bool, s: float = 1.0) -> np.ndarray:
        """The pixels (1) whose contrast passes ``s`` thresholds."""
        return (self.units[dark] > s).view(np.uint8)


def _padded(img: np.ndarray, square: int) -> tuple[np.ndarray, int]:
    """``img`` padded by the median of its edge rows and columns, and the pad: an obstacle cut by
    the frame's edge meets background beyond it, so a closing fills it as if it were whole
    (without padding, or mirrored, the element cannot reach past it)."""
    pad = square // 2 + 1
    edge = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])
    return cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=int(np.median(edge))), pad


def _shapes_ok(stats: np.ndarray, width_px: int, scale: int = 1) -> np.ndarray:
    """The size and shape test of components of an image ``scale`` times smaller than the frame
    (``width_px`` the frame's), from their outlines' ``contour_stats``: one bool each."""
    return _shapes_ok_kernel(stats, float(width_px), float(scale))


@njit(cache=True)
def _shapes_ok_kernel(stats, width_px, scale):
    # numpy's steps in numpy's order, outline by outline (the same to the bit): a frame of clutter
    # tests a hundred outlines several times, where numpy's per-call overhead was the cost
    out = np.empty(stats.shape[0], np.bool_)
    for k in range(stats.shape[0]):
        area, w, h = stats[k, M00], stats[k, WIDTH], stats[k, HEIGHT]
        if area <= 0.0:  # a contour without area: a line of pixels, or one or two of them
            out[k] = max(w, h) <= MAX_ASPECT * min(w, h)
            continue
        mu20, mu02, mu11 = stats[k, MU20] / area, stats[k, MU02] / area, stats[k, MU11] / area
        spread = math.sqrt(max((mu20 - mu02) * (mu20 - mu02) / 4 + mu11 * mu11, 0.0))
        major, minor = (mu20 + mu02) / 2 + spread, max((mu20 + mu02) / 2 - spread, 1e-9)
        fits = 4.0 * math.sqrt(major) * scale <= MAX_SIZE_FRACTION * width_px and (
            math.sqrt(major / minor) <= MAX_ASPECT
        )
        perimeter = stats[k, PERIMETER]
        round_ok = area * scale * scale < ROUNDNESS_FROM_PX or (
            4.0 * math.pi * area / (perimeter * perimeter) >= MIN_ROUNDNESS
        )
        out[k] = fits and round_ok
    return out


def _round_parts(
    contours, mask: np.ndarray, contrast: Contrast | None, dark: bool, width_px: int, scale: int
) -> list:
    """The components that pass the shape test. Those that fail are thresholded again at a higher
    contrast, level by level of SPLIT_LEVELS, and their round parts kept: the strong core of a
    merge is the object. One mask per level holds every failed component's stronger part."""
    parts = []
    for level in (*SPLIT_LEVELS, None):
        stats = contour_stats(contours)
        ok = _shapes_ok(stats, width_px, scale)
        parts += [contours[i] for i in np.flatnonzero(ok)]
        # a merge worth splitting is larger than the smallest round test; the largest few only
        area = stats[:, AREA]
        failed = np.flatnonzero(~ok & (area >= ROUNDNESS_FROM_PX / scale**2))
        if level is None or contrast is None or not failed.size:
            break
        largest = failed[np.argsort(area[failed], kind="stable")][-MAX_SPLITS_PER_LEVEL:]
        # outer outlines never nest: filled in one call, they cover what each filled alone would
        filled = np.zeros_like(mask)
        cv2.drawContours(filled, [contours[i] for i in largest], -1, 1, cv2.FILLED)
        mask = filled & mask & contrast.beyond(dark, level)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return parts


def _measured(kind, dark, parts, scale, image, saturated, optics, grid, min_area_px) -> list[Blob]:
    """The blobs of one polarity's candidates (``parts``, contours on an image ``scale`` times
    smaller): each drawn filled, at full resolution, into a label image, then all measured in one
    compiled call (candidates.py)."""
    if not parts:
        return []
    outlines = [c * scale for c in parts]
    labels = np.zeros(image.shape, np.uint16)
    for k, outline in enumerate(outlines):
        cv2.drawContours(labels, [outline], -1, k + 1, cv2.FILLED)
    boxes = contour_stats(outlines)[:, [COL, ROW, WIDTH, HEIGHT]].astype(np.int64)
    reject = kind == OBSTACLE and not dark  # a light's rim or glow, bright but not white
    status, bboxes, moments = measure_candidates(image, saturated, labels, boxes, dark, reject, *grid)
    moments, bboxes = moments.tolist(), bboxes.tolist()  # floats: cheaper per blob than numpy's scalars
    blobs = (
        blob_from_moments(kind, moments[k], bboxes[k], optics, min_area_px)
        for k in np.flatnonzero(status == 1)
    )
    return [b for b in blobs if b is not None]


def _near_sun(optics: Optics, blob: Blob, sun_cam: np.ndarray | None) -> bool:
    if sun_cam is None or sun_cam[2] <= 0.0:
        return False
    ray = (blob.u_px, blob.v_px, optics.focal_px)
    cos = math.fsum(r * s for r, s in zip(ray, sun_cam)) / (math.hypot(*ray) * math.hypot(*sun_cam))
    return cos > math.cos(SUN_GLARE_RAD)


def detect_by_contrast(
    image: np.ndarray,
    optics: Optics,
    min_area_px: float = 2.0,
    effects: Effects = _DEFAULT_EFFECTS,
    sun_cam: np.ndarray | None = None,
) -> Detections:
    """The blobs of ``image`` (uint8) by their contrast against their own surroundings (module
    docstring), obstacles first. ``sun_cam``: the direction to the sun in the camera frame, where
    the navigation knows it (None: a saturated sun is a beacon like any light)."""
    grid = undistorted_pixel_grid(optics)
    noise = frame_noise_dn(image)
    # saturation before any denoising (a blur would take a small light's peak below white); noise
    # on a saturated area leaves about half its pixels at white: closed, it is one blob again
    white = float(tone_dn(255.0, effects)) - SATURATION_MARGIN_DN
    saturated = cv2.morphologyEx((image >= white).view(np.uint8), cv2.MORPH_CLOSE, _KERNEL_3)
    if NOISE_K * noise > MIN_CONTRAST_DN:
        sigma = min(
            max(NOISE_K * noise / (2 * math.sqrt(math.pi) * MIN_CONTRAST_DN), 1.0), _MAX_DENOISE_SIGMA_PX
        )
        image = cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        noise /= 2 * math.sqrt(math.pi) * sigma
    contrast = Contrast(image, max(MIN_CONTRAST_DN, NOISE_K * noise))
    bright = contrast.beyond(False)
    found: dict[str, list] = {OBSTACLE: [], BEACON: []}
    dropped = 0
    for kind, dark, mask, scale in (
        (OBSTACLE, True, contrast.beyond(True), 2),
        (OBSTACLE, False, bright, 2),
        (BEACON, False, saturated, 1),
    ):
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        kept = _largest(contours, MAX_BLOBS_PER_CLASS)
        dropped += len(contours) - len(kept)
        parts = _round_parts(kept, mask, contrast if scale == 2 else None, dark, optics.width_px, scale)
        for blob in _measured(kind, dark, parts, scale, image, saturated, optics, grid, min_area_px):
            if not _near_sun(optics, blob, sun_cam):
                found[kind].append(blob)
    return Detections((*found[OBSTACLE], *found[BEACON]), dropped)
