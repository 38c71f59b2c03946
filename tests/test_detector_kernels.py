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


def components_by_scipy(level_map, level):
    """The 8-connected components of level_map > level and their statistics, by scipy and numpy:
    the reference find_candidates is held to, row for row once both are sorted."""
    from scipy import ndimage

    labels, count = ndimage.label(level_map > level, structure=np.ones((3, 3)))
    rows = []
    for k in range(1, count + 1):
        r, c = np.nonzero(labels == k)
        inside = np.pad(labels == k, 1)
        cracks = (
            np.abs(np.diff(inside.astype(int), axis=0)).sum()
            + np.abs(np.diff(inside.astype(int), axis=1)).sum()
        )
        rows.append((r[0] * level_map.shape[1] + c[0], len(r), c.sum(), r.sum(), (c * c).sum(), (r * r).sum(),
                     (r * c).sum(), r.min(), r.max(), c.min(), c.max(), level_map[r, c].max(), cracks))  # fmt: skip
    return np.array([row[1:] for row in sorted(rows)], float).reshape(-1, 12)


@pytest.mark.parametrize("seed", range(8))
def test_components_and_their_statistics_are_scipys(seed):
    from harness.perception.components import find_candidates

    units = textured_frame(seed, (60, 80)).astype(np.float32) / 64.0
    counts = []
    for level in (2.4, 3.0, 3.5):
        labels, stats, _ = find_candidates(units, level, 640, 4, split=False)
        expected = components_by_scipy(units, level)
        assert len(stats) == len(expected) > 0
        assert np.array_equal(np.unique(stats, axis=0), np.unique(expected, axis=0))
        for k, row in enumerate(stats):  # each label's pixels are its row's
            assert np.count_nonzero(labels == k + 1) == row[0]
        counts.append(len(stats))
    assert max(counts) > 5


def test_the_shape_test_passes_a_disc_and_stops_a_strip_and_a_ragged_patch():
    from harness.perception.components import find_candidates

    level_map = np.zeros((120, 200), np.float32)
    cv2.circle(level_map, (30, 30), 12, 2.0, -1)  # a disc
    level_map[10:18, 80:120] = 2.0  # a 5:1 strip
    rng = np.random.default_rng(0)
    patch = cv2.GaussianBlur(rng.random((60, 60)).astype(np.float32), (0, 0), 2) > 0.5
    level_map[55:115, 120:180] = np.where(patch, 1.5, 0.0)  # ragged, no stronger core
    labels, stats, ids = find_candidates(level_map, 1.0, 640, 1, split=True)
    passed = {(int(labels[r, c]) - 1) for r, c in ((30, 30), (14, 100))} & set(ids.tolist())
    assert passed == {int(labels[30, 30]) - 1}  # the disc, not the strip
    ragged = np.unique(labels[55:115, 120:180][patch])
    assert ragged.size > 0 and not any(
        int(k) - 1 in set(ids.tolist()) and stats[int(k) - 1, 0] > 200 for k in ragged
    )


def test_a_failed_component_is_split_at_a_stronger_level_into_its_round_core():
    from harness.perception.components import find_candidates

    level_map = np.zeros((100, 160), np.float32)
    level_map[40:60, 10:150] = 1.2  # a long weak band (fails the aspect test) ...
    cv2.circle(level_map, (80, 50), 9, 3.0, -1)  # ... with a strong disc in it
    labels, stats, ids = find_candidates(level_map, 1.0, 640, 1, split=True)
    assert len(ids) == 1 and labels[50, 80] == ids[0] + 1
    assert stats[ids[0], 0] == np.count_nonzero(level_map > 1.6)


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
