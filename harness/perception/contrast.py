"""The detector that does not know the scene (``camera.detector = "contrast"``): blobs from image
evidence alone, of either polarity, however many there are.

    uint8 frame -> its noise, estimated from the frame (MAD of a 3 x 3 high-pass) -> denoised
                   where that noise would reach the least contrast
    -> pooled by 4 x 4 to a quarter of the resolution, each polarity by its own extreme (the
       darkest pixel of a cell for dark blobs, the brightest for bright ones): a blob of a pixel
       or two keeps its whole contrast, and every later step costs a sixteenth
    -> contrast by morphology: the black top-hat (closing - frame: what is darker than its
       surroundings and smaller than the structuring element) and the white top-hat (frame -
       opening), at two scales: a 36 px square (9 at a quarter) and a 168 px one (21 at an
       eighth, pooled again). A closing or an opening leaves a straight edge where it is (the
       horizon, a shore, a field's border), so only compact features respond; the larger scale
       keeps a near obstacle
    -> each scale's contrast in units of its threshold, max(MIN_CONTRAST_DN, NOISE_K x noise,
       CLUTTER_K x the median contrast round it): where there is clutter the bar is higher
    -> candidates where either scale passes 1, dark and bright apart, and their size and shape
       test, failed ones split at higher contrast (components.py, one compiled call a polarity)
    -> the MAX_CANDIDATES most contrasted candidates of each polarity and the MAX_BEACONS largest
       saturated ones (the detector's budget a frame: the rest are counted as dropped, as a real
       detector's queue would drop them)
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

from harness.perception.candidates import measure_candidates
from harness.perception.components import COL0, COL1, PEAK, ROW0, ROW1, N, find_candidates
from harness.perception.detect import Detections, blob_from_moments
from harness.perception.render import tone_dn, undistorted_pixel_grid
from harness.perception.types import BEACON, OBSTACLE, Blob, Effects, Optics

POOL_PX = 4  # candidates are found at a quarter of the frame's resolution
# the top-hats' squares: 9 px at a quarter and 21 at an eighth, 36 and 168 px of the frame
FINE_SQUARE_PX, COARSE_SQUARE_PX = 9, 21
# the clutter's median: over 21 x 21 cells of 2 x 2 pooled pixels (8 and 16 px of the frame):
# windows of 168 and 336 px, five and two times the elements (a wider window lets the clutter's
# bar fall over large dark fields and their components grow; a narrower one lets a near obstacle
# raise its own bar, and rim pieces split off it on the plain scene)
CLUTTER_CELLS, CLUTTER_CELL_PX = 21, 2
MIN_CONTRAST_DN = 12.0  # the least difference from the surroundings a detection needs
# The top-hat measures from the window's extreme, which white noise puts about 3 sigma out: a
# threshold of 7 sigma leaves 4 sigma beyond it. Clutter's bar: 3 x its median contrast.
NOISE_K, CLUTTER_K = 7.0, 3.0
MAX_CANDIDATES = 8  # of each polarity, a frame, measured at full resolution
MAX_BEACONS = 4  # saturated blobs measured a frame
SATURATION_MARGIN_DN = 3.0
SUN_GLARE_RAD = math.radians(8.0)  # blobs this near the sun's direction are glare
_MAX_DENOISE_SIGMA_PX = 5.0
_DEFAULT_EFFECTS = Effects()
_KERNEL_3 = np.ones((3, 3), np.uint8)
_POOL, _POOL_2 = np.ones((POOL_PX, POOL_PX), np.uint8), np.ones((2, 2), np.uint8)
_FINE_SQUARE, _COARSE_SQUARE = (np.ones((k, k), np.uint8) for k in (FINE_SQUARE_PX, COARSE_SQUARE_PX))


def frame_noise_dn(image: np.ndarray) -> float:
    """The white-noise standard deviation the frame shows: 1.4826 x the median absolute 3 x 3
    high-pass (sqrt(8/9) sigma for white noise) of every other row and column, in grey levels;
    texture only raises it, so it errs toward blurring more. Rounding the 3 x 3 mean to a grey
    level adds a quarter level at most."""
    sub = np.ascontiguousarray(image[::2, ::2])
    high = cv2.absdiff(sub, cv2.blur(sub, (3, 3), borderType=cv2.BORDER_REPLICATE))
    return 1.4826 * _median_level(high) / math.sqrt(8.0 / 9.0)


@njit(cache=True)
def _median_level(levels):
    """The median of a uint8 array's values (the lower of the two middle ones), by its histogram."""
    counts = np.zeros(256, np.int64)
    for v in levels.ravel():
        counts[v] += 1
    below = 0
    for level in range(256):
        below += counts[level]
        if below >= levels.size / 2:
            return level
    return 255


def contrast_units(image: np.ndarray, floor_dn: float) -> dict[bool, np.ndarray]:
    """The frame's contrast per polarity (True: dark) in units of its threshold (module
    docstring), at a quarter of its resolution (float32): 1 detects, components.SPLIT_LEVELS
    split. Each polarity looks at the frame pooled by its own extreme (the darkest pixel of each
    4 x 4 for dark blobs, the brightest for bright ones), so an obstacle of a pixel or two keeps
    its full contrast; the coarse scale at an eighth, pooled again by 2 x 2."""
    units = {}
    for dark, pool, op in ((True, cv2.erode, cv2.MORPH_BLACKHAT), (False, cv2.dilate, cv2.MORPH_TOPHAT)):
        quarter = pool(image, _POOL, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)[::POOL_PX, ::POOL_PX]
        eighth = pool(quarter, _POOL_2, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)[::2, ::2]
        (fine, fine_clutter), (coarse, coarse_clutter) = (
            _response_and_clutter(img, op, se)
            for img, se in ((quarter, _FINE_SQUARE), (eighth, _COARSE_SQUARE))
        )
        size = fine.shape[::-1]
        coarse, coarse_clutter = (
            cv2.resize(m, size, interpolation=cv2.INTER_LINEAR) for m in (coarse, coarse_clutter)
        )
        units[dark] = _units(fine, fine_clutter, coarse, coarse_clutter, floor_dn)
    return units


def _response_and_clutter(img: np.ndarray, op: int, square: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A top-hat's response on ``img`` and its clutter: the median response over CLUTTER_CELLS x
    CLUTTER_CELLS cells of CLUTTER_CELL_PX round each pixel (the window is several times the
    element, so an obstacle the element keeps fills too little of it to set the median).
    Beyond the frame's edge lies the median of its edge pixels: an obstacle cut by the edge meets
    background there, so a closing fills it as if it were whole (mirrored, the element could not
    reach past it)."""
    beyond = int(_median_level(np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])))
    response = cv2.morphologyEx(img, op, square, borderType=cv2.BORDER_CONSTANT, borderValue=beyond)
    h_c, w_c = -(-response.shape[0] // CLUTTER_CELL_PX), -(-response.shape[1] // CLUTTER_CELL_PX)
    cells = cv2.resize(response, (w_c, h_c), interpolation=cv2.INTER_AREA)
    clutter = cv2.medianBlur(cells, CLUTTER_CELLS)
    return response, cv2.resize(clutter, response.shape[::-1], interpolation=cv2.INTER_LINEAR)


@njit(cache=True, fastmath=True)
def _units(fine, fine_clutter, coarse, coarse_clutter, floor_dn):
    """Either scale's response over its bar, max(CLUTTER_K x its clutter, ``floor_dn``), the larger."""
    out = np.empty(fine.shape, np.float32)
    k, floor = np.float32(CLUTTER_K), np.float32(floor_dn)
    for i in range(fine.shape[0]):
        for j in range(fine.shape[1]):
            a = np.float32(fine[i, j]) / max(k * fine_clutter[i, j], floor)
            b = np.float32(coarse[i, j]) / max(k * coarse_clutter[i, j], floor)
            out[i, j] = max(a, b)
    return out


def saturated_pixels(image: np.ndarray, white_dn: float) -> tuple[np.ndarray, tuple | None]:
    """The pixels at the white level, closed by 3 x 3 (noise on a saturated area leaves about
    half its pixels at white: closed, it is one blob again), and their box (r0, r1, c0, c1),
    None where there are none: the closing is done within the box alone."""
    mask = (image >= math.ceil(white_dn)).view(np.uint8)  # an integer bar: no float copy of the frame
    col, row, width, height = cv2.boundingRect(mask)
    if not width:
        return mask, None
    h, w = mask.shape
    r0, r1, c0, c1 = max(row - 2, 0), min(row + height + 2, h), max(col - 2, 0), min(col + width + 2, w)
    closed = mask.copy()
    closed[r0:r1, c0:c1] = cv2.morphologyEx(mask[r0:r1, c0:c1], cv2.MORPH_CLOSE, _KERNEL_3)
    return closed, (int(r0), int(r1), int(c0), int(c1))


def _most_contrasted(stats: np.ndarray, ids: np.ndarray, limit: int) -> np.ndarray:
    """The ``limit`` candidates of highest peak contrast (the larger first where equal)."""
    if len(ids) <= limit:
        return ids
    order = np.lexsort((-stats[ids, N], -stats[ids, PEAK]))
    return np.sort(ids[order[:limit]])


def _measured(
    kind, dark, labels, stats, ids, scale, image, saturated, optics, grid, min_area_px
) -> list[Blob]:
    """The blobs of one polarity's candidates (rows ``ids`` of ``stats`` in ``labels``, a label
    image ``scale`` times smaller than the frame), all measured in one compiled call."""
    if not len(ids):
        return []
    boxes = stats[ids][:, [ROW0, ROW1, COL0, COL1]].astype(np.int64)
    reject = kind == OBSTACLE and not dark  # a light's rim or glow, bright but not white
    status, bboxes, moments = measure_candidates(
        image, saturated, labels, (ids + 1).astype(np.int32), boxes, scale, dark, reject, *grid
    )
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
    # saturation before any denoising (a blur would take a small light's peak below white)
    saturated, saturated_box = saturated_pixels(image, float(tone_dn(255.0, effects)) - SATURATION_MARGIN_DN)
    if NOISE_K * noise > MIN_CONTRAST_DN:
        sigma = min(
            max(NOISE_K * noise / (2 * math.sqrt(math.pi) * MIN_CONTRAST_DN), 1.0), _MAX_DENOISE_SIGMA_PX
        )
        image = cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REFLECT_101)
        noise /= 2 * math.sqrt(math.pi) * sigma
    units = contrast_units(image, max(MIN_CONTRAST_DN, NOISE_K * noise))
    found: dict[str, list] = {OBSTACLE: [], BEACON: []}
    dropped = 0
    # (kind, polarity, map, level, the map's scale, budget, box): contrast above 1 threshold, or
    # any saturated pixel, within the box that holds them
    passes = [(OBSTACLE, dark, units[dark], 1.0, POOL_PX, MAX_CANDIDATES, None) for dark in (True, False)]
    if saturated_box is not None:
        passes.append((BEACON, False, saturated, 0.0, 1, MAX_BEACONS, saturated_box))
    for kind, dark, level_map, level, scale, limit, box in passes:
        labels, stats, ids = find_candidates(level_map, level, optics.width_px, scale, kind == OBSTACLE, box)
        kept = _most_contrasted(stats, ids, limit)
        dropped += len(ids) - len(kept)
        for blob in _measured(
            kind, dark, labels, stats, kept, scale, image, saturated, optics, grid, min_area_px
        ):
            if not _near_sun(optics, blob, sun_cam):
                found[kind].append(blob)
    return Detections((*found[OBSTACLE], *found[BEACON]), dropped)
