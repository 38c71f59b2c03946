"""The detectors' compiled steps against the OpenCV and numpy calls they stand for: to the bit,
since they replace those calls inside a closed loop whose outcomes must not move."""

import cv2
import numpy as np
import pytest

from harness.perception.candidates import (
    AREA,
    M00,
    MU02,
    MU11,
    MU20,
    NOT_FILTERED,
    PERIMETER,
    blob_moments,
    contour_stats,
    largest_piece,
    own_pixels,
)
from harness.perception.detect import filtered_levels

pytestmark = pytest.mark.unit

KERNEL_3, KERNEL_5, KERNEL_7 = (np.ones((k, k), np.uint8) for k in (3, 5, 7))


def textured_frame(seed: int, shape=(120, 160)) -> np.ndarray:
    """Smoothed noise: blobs of every size and shape, with holes, spurs and one-pixel lines."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(128.0, 60.0, shape).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), rng.uniform(0.7, 3.0))
    return np.clip(128 + (smooth - 128) * 4.0, 0, 255).astype(np.uint8)


def contours_of(mask):
    found, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return list(found)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("scale", [1, 2])
def test_outline_stats_are_opencvs_to_the_bit(seed, scale):
    image = textured_frame(seed)
    outlines = [c * scale for t in (70, 128, 190) for c in contours_of((image < t).view(np.uint8))]
    assert len(outlines) > 20
    stats = contour_stats(outlines)
    for c, row in zip(outlines, stats):
        m = cv2.moments(c)
        expected = (m["m00"], m["mu20"], m["mu02"], m["mu11"], cv2.contourArea(c), cv2.arcLength(c, True))
        assert tuple(row[[M00, MU20, MU02, MU11, AREA, PERIMETER]]) == expected
        assert tuple(int(x) for x in row[-4:]) == cv2.boundingRect(c)
    assert contour_stats([]).shape == (0, 10)


def own_pixels_reference(patch, component, dark):
    """The candidate's own pixels as numpy and OpenCV take them (the steps own_pixels fuses)."""
    grown = cv2.dilate(component, KERNEL_7)
    ring = cv2.dilate(grown, KERNEL_3) & (1 - grown)
    if not ring.any() or not component.any():
        return component
    surround = float(np.median(patch[ring == 1]))
    inside = patch[component == 1]
    extreme = float(inside.min() if dark else inside.max())
    halfway = (surround + extreme) / 2
    own = (patch < halfway) if dark else (patch > halfway)
    return (own & (grown == 1)).view(np.uint8)


@pytest.mark.parametrize("seed", range(4))
def test_own_pixels_are_the_dilations_median_and_threshold(seed):
    image = textured_frame(seed)
    checked = 0
    for dark, mask in ((True, image < 90), (False, image > 170)):
        for c in contours_of(mask.view(np.uint8)):
            col, row, w, h = cv2.boundingRect(c)
            c0, r0 = max(col - 5, 0), max(row - 5, 0)
            c1, r1 = min(col + w + 5, image.shape[1]), min(row + h + 5, image.shape[0])
            component = np.zeros((r1 - r0, c1 - c0), np.uint8)
            cv2.drawContours(component, [c], -1, 1, cv2.FILLED, offset=(-c0, -r0))
            patch = image[r0:r1, c0:c1]
            np.testing.assert_array_equal(
                own_pixels(patch, component, dark), own_pixels_reference(patch, component, dark)
            )
            checked += 1
    assert checked > 20


@pytest.mark.parametrize("seed", range(4))
def test_largest_piece_is_the_one_opencv_picks(seed):
    """The piece of largest outline area (findContours, then max by contourArea, ties to the
    first listed), with the mask's pixels inside its holes (drawContours filled, and the mask)."""
    image = textured_frame(seed, (60, 70))
    several = 0
    for t in range(40, 240, 8):
        mask = (image < t).view(np.uint8)
        outlines = contours_of(mask)
        blob, bbox = largest_piece(mask)
        if not outlines:
            assert bbox[2] == 0
            continue
        several += len(outlines) > 1
        best = max(outlines, key=cv2.contourArea)
        filled = np.zeros_like(mask)
        cv2.drawContours(filled, [best], -1, 1, cv2.FILLED)
        assert tuple(bbox) == cv2.boundingRect(best)
        np.testing.assert_array_equal(blob, filled & mask)
    assert several > 10


def test_largest_piece_breaks_ties_as_findcontours_lists_them():
    """Two equal squares: findContours lists the one starting last in raster order first."""
    mask = np.zeros((12, 12), np.uint8)
    mask[1:4, 6:9] = 1
    mask[7:10, 2:5] = 1
    blob, bbox = largest_piece(mask)
    best = max(contours_of(mask), key=cv2.contourArea)
    assert tuple(bbox) == cv2.boundingRect(best) == (2, 7, 3, 3)
    assert blob[1:4, 6:9].sum() == 0 and blob[7:10, 2:5].all()


def moments_reference(patch, component, dark, u, v, area):
    """The blob's weighted moments from OpenCV's filters, pixel by pixel in Python."""
    darkest, brightest = (cv2.erode, cv2.dilate) if dark else (cv2.dilate, cv2.erode)
    background, level = brightest(patch, KERNEL_5), darkest(patch, KERNEL_3)
    inner, outer = cv2.erode(component, KERNEL_3), cv2.dilate(component, KERNEL_3)
    m = np.zeros(6)
    for i, j in zip(*np.nonzero(outer)):
        share = 1.0
        if not inner[i, j]:
            contrast = float(level[i, j]) - float(background[i, j])
            share = float(component[i, j])
            if abs(contrast) > 1.0:
                share = min(max((float(patch[i, j]) - float(background[i, j])) / contrast, 0.0), 1.0)
        w = share * area[i, j]
        m += w * np.array([1.0, u[i, j], v[i, j], u[i, j] ** 2, u[i, j] * v[i, j], v[i, j] ** 2])
    return m


@pytest.mark.parametrize("seed", range(3))
def test_blob_moments_both_ways_match_the_filters(seed):
    """Pixel by pixel (small boxes) and from OpenCV's filters (large ones): the same numbers."""
    image = textured_frame(seed, (60, 80))
    h, w = image.shape
    v, u = (a.astype(float) - c for a, c in zip(np.mgrid[0:h, 0:w], (h / 2, w / 2)))
    area = 1.0 + 0.01 * np.random.default_rng(seed).random((h, w))
    for dark, mask in ((True, image < 100), (False, image > 160)):
        for c in contours_of(mask.view(np.uint8))[:12]:
            col, row, cw, ch = cv2.boundingRect(c)
            c0, r0, c1, r1 = max(col - 2, 0), max(row - 2, 0), min(col + cw + 2, w), min(row + ch + 2, h)
            component = np.zeros((r1 - r0, c1 - c0), np.uint8)
            cv2.drawContours(component, [c], -1, 1, cv2.FILLED, offset=(-c0, -r0))
            component &= mask[r0:r1, c0:c1]
            patch = image[r0:r1, c0:c1]
            args = (u[r0:r1, c0:c1], v[r0:r1, c0:c1], area[r0:r1, c0:c1])
            expected = moments_reference(patch, component, dark, *args)
            both = [
                blob_moments(image, r0, r1, c0, c1, component, r0, c0, dark, u, v, area, way)
                for way in (NOT_FILTERED, filtered_levels(patch, component, dark))
            ]
            np.testing.assert_allclose(both[0], expected, rtol=1e-12, atol=1e-9)
            np.testing.assert_array_equal(both[0], both[1])  # which way a box takes moves no bit


def sparse_frame(seed: int, shape=(120, 160)) -> np.ndarray:
    """A few dark and bright discs on a flat grey, some cut by the frame's edges (first and last
    rows and columns included), as the plain scene's frames are."""
    rng = np.random.default_rng(seed)
    image = np.full(shape, 130, np.uint8)
    for _ in range(rng.integers(0, 5)):
        row, col = rng.integers(-5, shape[0] + 5), rng.integers(-5, shape[1] + 5)
        cv2.circle(
            image, (int(col), int(row)), int(rng.integers(1, 12)), int(rng.choice([20, 60, 230, 255])), -1
        )
    return image


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize(
    ("threshold", "bright"), [(77.5, False), (202.5, True), (130.0, False), (129.6, True)]
)
def test_a_class_mask_from_its_rows_is_the_whole_frames_to_the_bit(seed, threshold, bright):
    from harness.perception.detect import _class_mask

    image = sparse_frame(seed) if seed < 30 else textured_frame(seed)
    mode = cv2.THRESH_BINARY if bright else cv2.THRESH_BINARY_INV
    expected = cv2.threshold(image, threshold, 1, mode)[1]
    band, first, contours = _class_mask(image, threshold, bright)
    mask = np.zeros_like(expected)
    mask[first : first + len(band)] = band
    assert band.dtype == expected.dtype and np.array_equal(mask, expected)
    for c in contours:  # a blob's box grown by 2 px lies within the rows returned
        _, row, _, h = cv2.boundingRect(c)
        assert first <= max(row - 2, 0) and min(row + h + 2, image.shape[0]) <= first + len(band)
    whole = contours_of(expected)
    assert len(contours) == len(whole)
    for ours, theirs in zip(contours, whole):
        assert ours.dtype == theirs.dtype and np.array_equal(ours, theirs)


def shapes_ok_by_numpy(stats, width_px, scale):
    """The contrast detector's shape test as it was written over arrays: the reference."""
    from harness.perception.candidates import HEIGHT, WIDTH
    from harness.perception.contrast import MAX_ASPECT, MAX_SIZE_FRACTION, MIN_ROUNDNESS, ROUNDNESS_FROM_PX

    area = stats[:, M00]
    w, h = stats[:, WIDTH], stats[:, HEIGHT]
    line_ok = np.maximum(w, h) <= MAX_ASPECT * np.minimum(w, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu20, mu02, mu11 = (stats[:, c] / area for c in (MU20, MU02, MU11))
        spread = np.sqrt(np.maximum((mu20 - mu02) ** 2 / 4 + mu11**2, 0.0))
        major, minor = (mu20 + mu02) / 2 + spread, np.maximum((mu20 + mu02) / 2 - spread, 1e-9)
        fits = (4.0 * np.sqrt(major) * scale <= MAX_SIZE_FRACTION * width_px) & (
            np.sqrt(major / minor) <= MAX_ASPECT
        )
        round_ok = (area * scale * scale < ROUNDNESS_FROM_PX) | (
            4.0 * np.pi * area / stats[:, PERIMETER] ** 2 >= MIN_ROUNDNESS
        )
    return np.where(area <= 0.0, line_ok, fits & round_ok)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize(("width_px", "scale"), [(640, 1), (640, 2), (160, 2), (90, 1)])
def test_the_compiled_shape_test_is_numpys_to_the_bit(seed, width_px, scale):
    from harness.perception.contrast import _shapes_ok

    image = textured_frame(seed)
    outlines = [c for t in (60, 128, 200) for c in contours_of((image < t).view(np.uint8))]
    stats = contour_stats(outlines)
    expected = shapes_ok_by_numpy(stats, width_px, scale)
    assert 0 < expected.sum() < len(expected)  # both verdicts occur
    assert np.array_equal(_shapes_ok(stats, width_px, scale), expected)


@pytest.mark.parametrize("seed", range(10))
def test_outer_outlines_filled_in_one_call_cover_what_each_fills_alone(seed):
    """The contrast detector splits up to a dozen failed components a level by filling their
    outlines in one drawContours call: outer outlines do not nest, so it is the union."""
    image = textured_frame(seed, (240, 320))
    rng = np.random.default_rng(seed)
    for t in (50, 128, 210):
        mask = (image < t).view(np.uint8)
        outlines = contours_of(mask)
        pick = [outlines[i] for i in sorted(rng.choice(len(outlines), min(12, len(outlines)), replace=False))]
        each = np.zeros_like(mask)
        for c in pick:
            alone = np.zeros_like(mask)
            cv2.drawContours(alone, [c], -1, 1, cv2.FILLED)
            each |= alone
        together = np.zeros_like(mask)
        cv2.drawContours(together, pick, -1, 1, cv2.FILLED)
        assert np.array_equal(together, each)


@pytest.mark.parametrize("seed", range(30))
def test_a_contour_alone_in_its_box_is_the_masks_pixels_there(seed):
    """Where no other outer contour's box meets a contour's grown box (detect._alone), the mask
    over the box is the filled contour and the mask: what detect._blob skips drawing."""
    from harness.perception.detect import _alone

    image = textured_frame(seed) if seed % 2 else sparse_frame(seed)
    h, w = image.shape
    checked = found = 0
    for mask in ((image < 100).view(np.uint8), (image > 160).view(np.uint8)):
        contours = contours_of(mask)
        found += len(contours)
        boxes = [cv2.boundingRect(c) for c in contours]
        for c, box in zip(contours, boxes):
            if not _alone(box, boxes):
                continue
            col, row, cw, ch = box
            c0, r0, c1, r1 = max(col - 2, 0), max(row - 2, 0), min(col + cw + 2, w), min(row + ch + 2, h)
            drawn = np.zeros((r1 - r0, c1 - c0), np.uint8)
            cv2.drawContours(drawn, [c], -1, 1, cv2.FILLED, offset=(-c0, -r0))
            assert np.array_equal(drawn & mask[r0:r1, c0:c1], mask[r0:r1, c0:c1])
            checked += 1
    assert checked > 0 or not found
