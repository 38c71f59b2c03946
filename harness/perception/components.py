"""The contrast detector's candidates (contrast.py): for each polarity, OpenCV's labelling and two
compiled calls.

    a contrast map (in its threshold's units, at a quarter of the frame's resolution) or a mask
    -> its 8-connected components above a level, each with its pixel count, first and second
       moments, box, peak and outline length
    -> the size and shape test
    -> a component that fails (an obstacle merged with dark terrain, say), the largest
       MAX_SPLITS_PER_LEVEL first, labelled again within itself at each of SPLIT_LEVELS: its
       round cores pass
    -> the candidates: their labels in one label image, their statistics

A component's outline length is the number of pixel edges between it and the rest (its cracks)
times pi / 4: a staircase is as long as its box, of which a disc's perimeter is pi / 4. A
digital disc then has a roundness 4 pi A / P^2 of 0.90 (12 px radius) to 0.94 (15 px), a 4:1
strip 0.81 (the aspect test stops it), a ragged patch of cloud or field much less.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

MAX_SIZE_FRACTION = 0.5  # of the frame's width, the ellipse's long axis
MAX_ASPECT = 2.5
MIN_ROUNDNESS = 0.55  # 4 pi area / perimeter^2 (module docstring)
ROUNDNESS_FROM_PX = 40.0  # smaller blobs are all staircase: their outline says nothing
SPLIT_LEVELS = (1.6, 2.5, 4.0)  # contrast, in thresholds, at which a failed component is split
MAX_SPLITS_PER_LEVEL = 12

# the columns of a component's statistics
N, SUM_C, SUM_R, SUM_CC, SUM_RR, SUM_RC, ROW0, ROW1, COL0, COL1, PEAK, CRACKS = range(12)
_STATS = 12


def find_candidates(level_map: np.ndarray, level: float, width_px: int, scale: int, split: bool, box=None):
    """The components of ``level_map > level`` (within ``box``, (r0, r1, c0, c1), default the
    whole map) that pass the size and shape test, failed ones split at SPLIT_LEVELS where
    ``split``: (labels, stats, ids). ``labels`` (int32, the map's shape) holds component k as
    k + 1; ``stats`` one row of statistics per component; ``ids`` the passing ones' rows.
    ``scale``: how many times the frame (``width_px`` wide) is larger than the map."""
    h, w = level_map.shape
    r0, r1, c0, c1 = (0, h, 0, w) if box is None else box
    labels = np.zeros((h, w), np.int32)
    count, labels[r0:r1, c0:c1] = cv2.connectedComponents(
        (level_map[r0:r1, c0:c1] > level).view(np.uint8), connectivity=8, ltype=cv2.CV_32S
    )
    stats = component_stats(level_map, labels, 1, count - 1, r0, r1, c0, c1)
    levels = np.array(SPLIT_LEVELS if split else (), np.float64)
    stats, ok = _split_failed(level_map, labels, stats, levels, float(width_px), float(scale))
    return labels, stats, np.flatnonzero(ok)


@njit(cache=True)
def _split_failed(level_map, labels, stats, levels, width_px, scale):
    """The shape test of every component, and at each of ``levels`` in turn the largest
    MAX_SPLITS_PER_LEVEL that failed it (larger than the smallest round test, with a pixel above
    the level) split into their pieces above it, which are tested in turn: (stats, ok) of all."""
    ok = _shapes_ok(stats, width_px, scale)
    start = 0  # the first row of the last level's components
    for level in levels:
        worth = [
            k for k in range(start, stats.shape[0])
            if not ok[k] and stats[k, N] * scale * scale >= ROUNDNESS_FROM_PX and stats[k, PEAK] > level
        ]  # fmt: skip
        if not worth:
            break
        sizes = np.array([-stats[k, N] for k in worth])
        rows = np.array([worth[i] for i in np.argsort(sizes, kind="mergesort")[:MAX_SPLITS_PER_LEVEL]])
        pieces = split_components(level_map, labels, stats, rows, level)
        start = stats.shape[0]
        stats = np.concatenate((stats, pieces))
        ok = np.concatenate((ok, _shapes_ok(pieces, width_px, scale)))
    return stats, ok


@njit(cache=True)
def component_stats(level_map, labels, first, count, r0, r1, c0, c1):
    """The statistics of the ``count`` components labelled first, first + 1, ... in ``labels``
    within [r0, r1) x [c0, c1): pixel count, sums of column, row and their products, box, peak of
    ``level_map``, and the cracks (4-neighbours not in the component, the frame's edge included)."""
    stats = np.zeros((count, _STATS))
    for k in range(count):
        stats[k, ROW0], stats[k, COL0], stats[k, PEAK] = labels.shape[0], labels.shape[1], -np.inf
    _accumulate(level_map, labels, first, count, r0, r1, c0, c1, stats)
    return stats


@njit(cache=True)
def _accumulate(level_map, labels, first, count, r0, r1, c0, c1, stats):
    h, w = labels.shape
    for i in range(r0, r1):
        for j in range(c0, c1):
            k = labels[i, j] - first
            if k < 0 or k >= count:
                continue
            me = labels[i, j]
            st = stats[k]
            st[N] += 1.0
            st[SUM_C] += j
            st[SUM_R] += i
            st[SUM_CC] += j * j
            st[SUM_RR] += i * i
            st[SUM_RC] += i * j
            st[ROW0], st[ROW1] = min(st[ROW0], i), max(st[ROW1], i)
            st[COL0], st[COL1] = min(st[COL0], j), max(st[COL1], j)
            st[PEAK] = max(st[PEAK], float(level_map[i, j]))
            st[CRACKS] += (
                (i == 0 or labels[i - 1, j] != me) + (i == h - 1 or labels[i + 1, j] != me)
                + (j == 0 or labels[i, j - 1] != me) + (j == w - 1 or labels[i, j + 1] != me)
            )  # fmt: skip


@njit(cache=True)
def split_components(level_map, labels, stats, rows, level):
    """Components ``rows`` of ``stats`` (row k labelled k + 1) labelled anew where
    ``level_map > level``, 8-connected, as the rows that follow ``stats`` (each piece's pixels
    take its label; the rest keep the parent's): the pieces' statistics (component_stats)."""
    h, w = labels.shape
    next_label = stats.shape[0] + 1
    capacity = 1
    for k in rows:
        capacity += (int(stats[k, ROW1] - stats[k, ROW0]) // 2 + 1) * (
            int(stats[k, COL1] - stats[k, COL0]) // 2 + 1
        )
    pieces = np.zeros((capacity, _STATS))
    stack = np.empty((h * w, 2), np.int32)
    count = 0
    for k in rows:
        parent = k + 1
        r0, r1, c0, c1 = (
            int(stats[k, ROW0]),
            int(stats[k, ROW1]) + 1,
            int(stats[k, COL0]),
            int(stats[k, COL1]) + 1,
        )
        for i in range(r0, r1):
            for j in range(c0, c1):
                if labels[i, j] != parent or not level_map[i, j] > level:
                    continue
                me = next_label + count
                labels[i, j] = me
                stack[0, 0], stack[0, 1] = i, j
                top = 1
                while top:  # the piece's pixels, flood-filled
                    top -= 1
                    a, b = stack[top, 0], stack[top, 1]
                    for x in range(max(a - 1, r0), min(a + 2, r1)):
                        for y in range(max(b - 1, c0), min(b + 2, c1)):
                            if labels[x, y] == parent and level_map[x, y] > level:
                                labels[x, y] = me
                                stack[top, 0], stack[top, 1] = x, y
                                top += 1
                count += 1
    # the pieces' statistics, over the union of the parents' boxes (each pixel once)
    out = pieces[:count]
    for k in range(count):
        out[k, ROW0], out[k, COL0], out[k, PEAK] = h, w, -np.inf
    r0, r1, c0, c1 = h, 0, w, 0
    for k in rows:
        r0, r1 = min(r0, int(stats[k, ROW0])), max(r1, int(stats[k, ROW1]) + 1)
        c0, c1 = min(c0, int(stats[k, COL0])), max(c1, int(stats[k, COL1]) + 1)
    _accumulate(level_map, labels, next_label, count, r0, r1, c0, c1, out)
    return out


@njit(cache=True)
def _shapes_ok(stats, width_px, scale):
    out = np.empty(stats.shape[0], np.bool_)
    for k in range(stats.shape[0]):
        out[k] = shape_ok(stats[k], width_px, scale)
    return out


@njit(cache=True)
def shape_ok(s, width_px, scale):
    """The size and shape test of one component's statistics, in a map ``scale`` times smaller
    than the frame: its equivalent ellipse (each pixel a unit square, so a pixel's own 1 / 12
    added to the variances) at most MAX_SIZE_FRACTION of the frame's width long and no more than
    MAX_ASPECT times longer than wide, and round (module docstring) from ROUNDNESS_FROM_PX up."""
    n = s[N]
    mc, mr = s[SUM_C] / n, s[SUM_R] / n
    mu20 = s[SUM_CC] / n - mc * mc + 1.0 / 12.0
    mu02 = s[SUM_RR] / n - mr * mr + 1.0 / 12.0
    mu11 = s[SUM_RC] / n - mc * mr
    spread = math.sqrt(max((mu20 - mu02) * (mu20 - mu02) / 4.0 + mu11 * mu11, 0.0))
    major, minor = (mu20 + mu02) / 2.0 + spread, max((mu20 + mu02) / 2.0 - spread, 1e-9)
    if 4.0 * math.sqrt(major) * scale > MAX_SIZE_FRACTION * width_px or math.sqrt(major / minor) > MAX_ASPECT:
        return False
    if n * scale * scale < ROUNDNESS_FROM_PX:
        return True
    perimeter = s[CRACKS] * math.pi / 4.0
    return 4.0 * math.pi * n / (perimeter * perimeter) >= MIN_ROUNDNESS
