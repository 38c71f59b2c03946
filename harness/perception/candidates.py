"""The detectors' compiled steps: a blob's sub-pixel moments (both detectors), the outlines'
shape statistics, and for the contrast detector (contrast.py) each candidate's own pixels,
largest piece and moments, all candidates of a frame in one call.

Each reproduces what the OpenCV and numpy calls it replaces return, to the bit (cv2.moments,
cv2.contourArea, cv2.arcLength and cv2.boundingRect of an integer contour; the dilations and
erosions with OpenCV's default border; np.median): only the per-call overhead of some hundred
blobs a frame is gone. ``tests/test_detector_kernels.py`` checks them against those calls.
"""

from __future__ import annotations

import numpy as np
from numba import njit

FLT_EPSILON, DBL_EPSILON = 1.1920928955078125e-07, 2.220446049250313e-16
# the columns of outline_stats
M00, MU20, MU02, MU11, AREA, PERIMETER, COL, ROW, WIDTH, HEIGHT = range(10)


NOT_FILTERED = (np.zeros((0, 0), np.uint8),) * 4  # blob_moments takes its levels pixel by pixel


@njit(cache=True)
def blob_moments(image, r0, r1, c0, c1, mask, mask_row, mask_col, dark, u, v, area, filtered):
    """Weighted moments (sum w, w u, w v, w u^2, w u v, w v^2) of one blob over the box
    [r0, r1) x [c0, c1) of the frame ``image``; ``u``, ``v``, ``area``: the undistorted pixel grid.

    The blob's mask is ``mask``, whose pixel (0, 0) is the frame's (mask_row, mask_col). A
    pixel's weight is its undistorted area times its share of the blob: 1 where its 3 x 3
    neighbourhood (within the box) is all blob, 0 where none of it is, and in the edge band
    between (one pixel either side of the boundary) its fractional coverage (I - B) / (O - B)
    from the local background B (the brightest level in its 5 x 5 neighbourhood, for a dark
    blob) and object level O (the darkest in its 3 x 3 one; for a bright blob the other way
    round), all windows clipped to the box (OpenCV's default border for erode and dilate).
    ``filtered``: (outer, inner, B, O) over the box, filtered beforehand (detect.filtered_levels),
    or NOT_FILTERED: then each is taken here, pixel by pixel (cheaper for a small box)."""
    outer_f, inner_f, back_f, obj_f = filtered
    lazy = outer_f.shape[0] == 0
    h, w = r1 - r0, c1 - c0
    if lazy:  # the mask dilated (any) and eroded (all) by 3 x 3, row-wise first
        row_any, row_all = np.zeros((h, w), np.bool_), np.zeros((h, w), np.bool_)
        for i in range(h):
            for j in range(w):
                b0, b1 = max(j - 1, 0), min(j + 2, w)
                n = 0
                for b in range(b0, b1):
                    n += mask[r0 + i - mask_row, c0 + b - mask_col] != 0
                row_any[i, j], row_all[i, j] = n > 0, n == b1 - b0
    m0 = m1 = m2 = m3 = m4 = m5 = 0.0  # in registers, summed in the same order as an array's
    for i in range(h):
        a0, a1 = max(i - 1, 0), min(i + 2, h)
        for j in range(w):
            if lazy:
                outer, inner = False, True
                for a in range(a0, a1):
                    outer = outer or row_any[a, j]
                    inner = inner and row_all[a, j]
            else:
                outer, inner = outer_f[i, j] != 0, inner_f[i, j] != 0
            if not outer:
                continue
            y, x = r0 + i, c0 + j
            share = 1.0
            if not inner:
                if lazy:
                    back = float(_window_extreme(image, y, x, 2, dark, r0, r1, c0, c1))
                    obj = float(_window_extreme(image, y, x, 1, not dark, r0, r1, c0, c1))
                else:
                    back, obj = float(back_f[i, j]), float(obj_f[i, j])
                contrast = obj - back
                share = float(mask[y - mask_row, x - mask_col])  # a flat neighbourhood: the mask decides
                if abs(contrast) > 1.0:
                    share = min(max((float(image[y, x]) - back) / contrast, 0.0), 1.0)
            wgt, uu, vv = share * area[y, x], u[y, x], v[y, x]
            m0 += wgt
            m1 += wgt * uu
            m2 += wgt * vv
            m3 += wgt * uu * uu
            m4 += wgt * uu * vv
            m5 += wgt * vv * vv
    return np.array([m0, m1, m2, m3, m4, m5])


@njit(cache=True)
def _window_extreme(image, i, j, half, brightest, r0, r1, c0, c1):
    """The brightest (or darkest) grey level of ``image`` within (2 half + 1)^2 of (i, j), the
    window clipped to the box [r0, r1) x [c0, c1)."""
    best = 0 if brightest else 255
    for a in range(max(i - half, r0), min(i + half + 1, r1)):
        for b in range(max(j - half, c0), min(j + half + 1, c1)):
            p = image[a, b]
            if (p > best) if brightest else (p < best):
                best = p
    return best


@njit(cache=True)
def outline_stats(points, starts):
    """Per contour k, the points ``points[starts[k]:starts[k + 1]]`` (x, y; int32): OpenCV's
    moments m00, mu20, mu02, mu11 (Green's theorem over the polygon, zero below FLT_EPSILON of
    area, the central moments through 1 / m00 as OpenCV takes them), contourArea, the closed
    arcLength (float32 segment lengths summed in double) and boundingRect: a (contours, 10)
    array, columns M00 ... HEIGHT."""
    n = starts.size - 1
    out = np.zeros((n, 10))
    for k in range(n):
        s, e = starts[k], starts[k + 1]
        xp, yp = float(points[e - 1, 0]), float(points[e - 1, 1])
        a00 = a10 = a01 = a20 = a11 = a02 = perimeter = 0.0
        x0 = x1 = points[s, 0]
        y0 = y1 = points[s, 1]
        for i in range(s, e):
            x, y = float(points[i, 0]), float(points[i, 1])
            dxy = xp * y - x * yp
            xs, ys = xp + x, yp + y
            a00 += dxy
            a10 += dxy * xs
            a01 += dxy * ys
            a20 += dxy * (xp * xs + x * x)
            a11 += dxy * (xp * (ys + yp) + x * (ys + y))
            a02 += dxy * (yp * ys + y * y)
            dx, dy = np.float32(x - xp), np.float32(y - yp)
            perimeter += np.sqrt(np.float32(dx * dx + dy * dy))
            xp, yp = x, y
            x0, x1 = min(x0, points[i, 0]), max(x1, points[i, 0])
            y0, y1 = min(y0, points[i, 1]), max(y1, points[i, 1])
        out[k, COL], out[k, ROW], out[k, WIDTH], out[k, HEIGHT] = x0, y0, x1 - x0 + 1, y1 - y0 + 1
        out[k, PERIMETER] = perimeter if e - s > 1 else 0.0
        out[k, AREA] = abs(a00 * 0.5)
        if abs(a00) > FLT_EPSILON:
            sign = 1.0 if a00 > 0 else -1.0
            m00, m10, m01 = a00 * (sign * 0.5), a10 * (sign / 6.0), a01 * (sign / 6.0)
            m20, m11, m02 = a20 * (sign / 12.0), a11 * (sign / 24.0), a02 * (sign / 12.0)
            inv = 1.0 / m00 if abs(m00) > DBL_EPSILON else 0.0
            cx, cy = m10 * inv, m01 * inv
            out[k, M00], out[k, MU20], out[k, MU02], out[k, MU11] = (
                m00,
                m20 - m10 * cx,
                m02 - m01 * cy,
                m11 - m10 * cy,
            )
    return out


def contour_stats(contours) -> np.ndarray:
    """``outline_stats`` of a list of OpenCV contours, in one call."""
    if not len(contours):
        return np.zeros((0, 10))
    points = np.concatenate(contours).reshape(-1, 2)
    starts = np.zeros(len(contours) + 1, np.int64)
    np.cumsum(np.fromiter(map(len, contours), np.int64, len(contours)), out=starts[1:])
    return outline_stats(points, starts)


@njit(cache=True)
def dilated(mask, half):
    """``mask`` dilated by a (2 half + 1)^2 square, the square clipped to the mask (separable: a
    pixel is set where the count of set pixels in its row's, then its column's, window is not
    zero, each count slid along by one in and one out)."""
    h, w = mask.shape
    rows = np.zeros_like(mask)
    for i in range(h):
        count = 0
        for j in range(min(half, w)):
            count += mask[i, j] != 0
        for j in range(w):
            if j + half < w:
                count += mask[i, j + half] != 0
            if j - half - 1 >= 0:
                count -= mask[i, j - half - 1] != 0
            rows[i, j] = count > 0
    out = np.zeros_like(mask)
    counts = np.zeros(w, np.int64)  # each column's, kept row by row
    for i in range(min(half, h)):
        for j in range(w):
            counts[j] += rows[i, j] != 0
    for i in range(h):
        for j in range(w):
            if i + half < h:
                counts[j] += rows[i + half, j] != 0
            if i - half - 1 >= 0:
                counts[j] -= rows[i - half - 1, j] != 0
            out[i, j] = counts[j] > 0
    return out


@njit(cache=True)
def own_pixels(patch, component, dark):
    """A candidate's own pixels at full resolution, on its padded box: the component grown by a 7 x 7 square, the
    ring a 3 x 3 square beyond that, the ring's median grey level (numpy's: the mean of the two
    middle values when there is an even number), the component's extreme, halfway between. The
    component itself where it or its ring is empty."""
    grown = dilated(component, 3)
    ring = dilated(grown, 1)
    counts = np.zeros(256, np.int64)
    extreme, inside = (255 if dark else 0), 0
    h, w = patch.shape
    for i in range(h):
        for j in range(w):
            if grown[i, j]:
                ring[i, j] = 0
            elif ring[i, j]:
                counts[patch[i, j]] += 1
            if component[i, j]:
                inside += 1
                p = patch[i, j]
                if (p < extreme) if dark else (p > extreme):
                    extreme = p
    n = counts.sum()
    if n == 0 or inside == 0:
        return component
    below, lower = 0, -1
    for level in range(256):  # the values ranked (n - 1) // 2 and n // 2 from the bottom
        below += counts[level]
        if lower < 0 and below > (n - 1) // 2:
            lower = level
        if below > n // 2:
            surround = (lower + level) / 2.0
            break
    halfway = (surround + float(extreme)) / 2.0
    own = np.zeros_like(component)
    for i in range(h):
        for j in range(w):
            if grown[i, j] and ((patch[i, j] < halfway) if dark else (patch[i, j] > halfway)):
                own[i, j] = 1
    return own


# chain codes 0 ... 7: east, north-east, north, ... south-east (rows grow downward), twice over
# so that a search may run past 7
_DROW = np.array([0, -1, -1, -1, 0, 1, 1, 1] * 2)
_DCOL = np.array([1, 1, 0, -1, -1, -1, 0, 1] * 2)


@njit(cache=True)
def _lit(mask, r, c):
    h, w = mask.shape
    return 0 <= r < h and 0 <= c < w and mask[r, c] != 0


@njit(cache=True)
def outer_outline_area(mask, r0, c0):
    """cv2.contourArea of the outer border of the 8-connected piece whose first pixel in raster
    order is (r0, c0), the border traced as findContours traces it (Suzuki and Abe's border
    following: from the west neighbour, clockwise for the second point, then counterclockwise
    from the pixel last left; outside the mask is background)."""
    s = 4
    while True:
        s = (s - 1) & 7
        if s == 4 or _lit(mask, r0 + _DROW[s], c0 + _DCOL[s]):
            break
    if s == 4:  # a lone pixel
        return 0.0
    r1, c1 = r0 + _DROW[s], c0 + _DCOL[s]
    r3, c3, pr, pc = r0, c0, r0, c0
    a00 = 0.0
    while True:
        while True:
            s += 1
            r4, c4 = r3 + _DROW[s], c3 + _DCOL[s]
            if _lit(mask, r4, c4):
                break
        s &= 7
        a00 += float(pc) * r3 - float(pr) * c3  # shoelace, x = column, y = row
        pr, pc = r3, c3
        if r4 == r0 and c4 == c0 and r3 == r1 and c3 == c1:
            break
        r3, c3 = r4, c4
        s = (s + 4) & 7
    a00 += float(pc) * r0 - float(pr) * c0
    return abs(a00 * 0.5)


@njit(cache=True)
def largest_piece(mask):
    """The blob findContours and ``max(outlines, key=cv2.contourArea)`` pick from ``mask``: of its
    8-connected pieces, the one whose outer outline has the largest area (a tie goes to the
    piece that starts last in raster order, as findContours lists them last first), with the
    mask's pixels in that piece's holes. (blob mask, (col, row, width, height) of the piece),
    width 0 where ``mask`` is empty."""
    h, w = mask.shape
    label = np.zeros((h, w), np.int32)
    stack = np.empty((h * w, 2), np.int64)
    pieces = np.zeros((h * w // 2 + 1, 6), np.int64)  # start row, start col, col, row, width, height
    n = 0
    for i in range(h):
        for j in range(w):
            if not mask[i, j] or label[i, j]:
                continue
            n += 1
            label[i, j], stack[0, 0], stack[0, 1], top = n, i, j, 1
            r0, r1, c0, c1 = i, i, j, j
            while top:
                top -= 1
                a, b = stack[top, 0], stack[top, 1]
                r0, r1, c0, c1 = min(r0, a), max(r1, a), min(c0, b), max(c1, b)
                for s in range(8):
                    x, y = a + _DROW[s], b + _DCOL[s]
                    if 0 <= x < h and 0 <= y < w and mask[x, y] and not label[x, y]:
                        label[x, y] = n
                        stack[top, 0], stack[top, 1] = x, y
                        top += 1
            pieces[n - 1] = (i, j, c0, r0, c1 - c0 + 1, r1 - r0 + 1)
    if n == 0:
        return mask, (0, 0, 0, 0)
    if n == 1:
        return mask, (pieces[0, 2], pieces[0, 3], pieces[0, 4], pieces[0, 5])
    best, best_area = 0, -1.0
    for k in range(n):
        area = outer_outline_area(mask, pieces[k, 0], pieces[k, 1])
        if area >= best_area:
            best, best_area = k + 1, area
    col, row, bw, bh = pieces[best - 1, 2], pieces[best - 1, 3], pieces[best - 1, 4], pieces[best - 1, 5]
    # the piece filled: what background cannot reach from beyond its box, stepping 4-connected
    # (an 8-connected piece walls off its holes)
    outside = np.zeros((bh + 2, bw + 2), np.bool_)
    top = 0
    for a in range(bh + 2):
        for b in range(bw + 2):
            if a == 0 or b == 0 or a == bh + 1 or b == bw + 1:
                outside[a, b] = True
                stack[top, 0], stack[top, 1] = a, b
                top += 1
    while top:
        top -= 1
        a, b = stack[top, 0], stack[top, 1]
        for s in range(0, 8, 2):
            x, y = a + _DROW[s], b + _DCOL[s]
            if 0 < x <= bh and 0 < y <= bw and not outside[x, y] and label[row + x - 1, col + y - 1] != best:
                outside[x, y] = True
                stack[top, 0], stack[top, 1] = x, y
                top += 1
    blob = np.zeros_like(mask)
    for a in range(bh):
        for b in range(bw):
            if not outside[a + 1, b + 1] and mask[row + a, col + b]:
                blob[row + a, col + b] = 1
    return blob, (col, row, bw, bh)


@njit(cache=True)
def measure_candidates(image, saturated, labels, ids, boxes, scale, dark, reject_saturated, u, v, area):
    """Every candidate of one polarity measured at full resolution: candidate k is the pixels
    labelled ``ids[k]`` in ``labels``, a label image ``scale`` times smaller than the frame
    (components.find_candidates), within ``boxes[k]`` there (first row, last row, first column,
    last column). Within that box at full resolution, grown by 5 px, its own
    pixels (``own_pixels``), their largest piece (``largest_piece``), and that piece's moments
    (``blob_moments`` over its bbox grown by 2 px). Returns (status, bboxes, moments): status[k]
    1 measured, 0 where nothing is left, -1 where ``reject_saturated`` and the box holds a
    saturated pixel."""
    n = ids.shape[0]
    img_h, img_w = image.shape
    status = np.zeros(n, np.int64)
    out_boxes = np.zeros((n, 4), np.int64)
    moments = np.zeros((n, 6))
    for k in range(n):
        me = ids[k]
        top, bottom, left, right = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3]
        r0, c0 = max(top * scale - 5, 0), max(left * scale - 5, 0)
        r1, c1 = min((bottom + 1) * scale + 5, img_h), min((right + 1) * scale + 5, img_w)
        if reject_saturated and saturated[r0:r1, c0:c1].any():
            status[k] = -1
            continue
        component = np.zeros((r1 - r0, c1 - c0), np.uint8)
        for i in range(r1 - r0):
            for j in range(c1 - c0):
                component[i, j] = labels[(r0 + i) // scale, (c0 + j) // scale] == me
        own = own_pixels(image[r0:r1, c0:c1], component, dark)
        blob, (col, row, width, height) = largest_piece(own)
        if width == 0:
            continue
        col, row = col + c0, row + r0
        b_r0, b_c0 = max(row - 2, 0), max(col - 2, 0)
        b_r1, b_c1 = min(row + height + 2, img_h), min(col + width + 2, img_w)
        moments[k] = blob_moments(image, b_r0, b_r1, b_c0, b_c1, blob, r0, c0, dark, u, v, area, NOT_FILTERED)
        status[k] = 1
        out_boxes[k, 0], out_boxes[k, 1], out_boxes[k, 2], out_boxes[k, 3] = col, row, width, height
    return status, out_boxes, moments
