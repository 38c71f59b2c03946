"""The renderer's sphere kernel against the form it had before its speed work: the same frame to
the bit, as a closed loop's outcomes depend on every pixel."""

import math

import numpy as np
import pytest
from numba import njit

from harness.perception.render import _paint_sphere, _sphere_box
from harness.perception.types import Optics

pytestmark = pytest.mark.unit


@njit(cache=True)
def paint_sphere_as_it_was(
    img,
    c0,
    c1,
    c2,
    radius,
    level,
    shaded,
    ambient,
    lit_dn,
    l0,
    l1,
    l2,
    keep,
    haze_dn,
    f,
    cx,
    cy,
    col0,
    col1,
    row0,
    row1,
):
    """The kernel as it was before its covered runs were shaded in a vectorised loop."""
    d2 = c0 * c0 + c1 * c1 + c2 * c2
    alpha = math.asin(radius / math.sqrt(d2))
    # q >= 1, so the anti-aliased band lies within alpha -+ 0.5 / f: cheap tests on cos(psi) first
    cos_out2, cos_in2 = math.cos(alpha + 0.5 / f) ** 2 * d2, math.cos(max(alpha - 0.5 / f, 0.0)) ** 2 * d2
    for row in range(row0, row1):
        y = (row - cy) / f
        for col in range(col0, col1):
            x = (col - cx) / f
            q = 1.0 + x * x + y * y
            dot = x * c0 + y * c1 + c2
            if dot <= 0.0 or dot * dot < cos_out2 * q:
                continue
            cover = 1.0
            if dot * dot < cos_in2 * q:
                cr0, cr1, cr2 = y * c2 - c1, c0 - x * c2, x * c1 - y * c0
                psi = math.atan2(math.sqrt(cr0 * cr0 + cr1 * cr1 + cr2 * cr2), dot)
                cover = min(0.5 - (psi - alpha) * f * q, 1.0)  # 1 / (f q) = cos^2(beta) / f
                if cover <= 0.0:
                    continue
            value = level
            if shaded:
                k = 1.0 / math.sqrt(q)
                ux, uy, uz = x * k, y * k, k
                tca = dot * k
                miss2 = d2 - tca * tca  # squared distance of the ray from the centre
                t = tca - math.sqrt(max(radius * radius - miss2, 0.0))
                n0, n1, n2 = t * ux - c0, t * uy - c1, t * uz - c2
                norm = radius if miss2 <= radius * radius else math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
                lit = (n0 * l0 + n1 * l1 + n2 * l2) / norm
                value = ambient + (lit_dn - ambient) * max(lit, 0.0)
            value = min(keep * value + (1.0 - keep) * haze_dn, 255.0)
            old = float(img[row, col])
            img[row, col] = np.uint8(old + cover * (value - old) + 0.5)


OPTICS = Optics(500.0, 640, 480)


def spheres(seed: int):
    """Spheres far and near (some straddling the camera's plane, some wholly off the frame's
    middle), shaded obstacles and emissive beacons, with and without haze."""
    rng = np.random.default_rng(seed)
    for _ in range(40):
        radius = rng.uniform(0.5, 12.0)
        depth = rng.choice([rng.uniform(0.3, 2.0) * radius, rng.uniform(2.0, 40.0), rng.uniform(40.0, 600.0)])
        centre = np.array([rng.normal(0.0, 0.4 * depth), rng.normal(0.0, 0.3 * depth), depth])
        light = rng.normal(size=3)
        beacon = rng.random() < 0.3
        yield centre, radius, beacon, light / np.linalg.norm(light), rng.choice([1.0, rng.uniform(0.3, 1.0)])


@pytest.mark.parametrize("seed", range(6))
def test_the_sphere_kernel_paints_the_frame_it_painted_before_to_the_bit(seed):
    background = np.random.default_rng(100 + seed).integers(0, 256, (480, 640), dtype=np.uint8)
    ours, reference = background.copy(), background.copy()
    cx, cy = OPTICS.principal_point_px
    painted = 0
    for c, radius, beacon, light, keep in spheres(seed):
        box = _sphere_box(OPTICS, c, radius)
        if box is None:
            continue
        painted += 1
        level, ambient, lit = (1000.0, 0.0, 0.0) if beacon else (0.0, 3.0, 9.0 + 40.0 * keep)
        args = (c[0], c[1], c[2], radius, level, not beacon, ambient, lit, *light, keep, 170.0, 500.0, cx, cy)
        _paint_sphere(ours, *args, *box)
        paint_sphere_as_it_was(reference, *args, *box)
    assert painted > 20
    assert not np.array_equal(ours, background)
    assert np.array_equal(ours, reference)


@pytest.mark.parametrize("seed", range(6))
def test_a_rows_covered_run_holds_only_covered_pixels_and_nearly_all_of_them(seed):
    from harness.perception.render import _covered_run, _is_covered

    cx, cy = OPTICS.principal_point_px
    f = OPTICS.focal_px
    rows_with_a_run = 0
    for c, radius, *_ in spheres(seed):
        box = _sphere_box(OPTICS, c, radius)
        if box is None:
            continue
        col0, col1, row0, row1 = box
        d2 = float(c @ c)
        alpha = math.asin(radius / math.sqrt(d2))
        cos_out2, cos_in2 = math.cos(alpha + 0.5 / f) ** 2 * d2, math.cos(max(alpha - 0.5 / f, 0.0)) ** 2 * d2
        xs = (np.arange(col0, col1) - cx) / f
        for row in range(row0, row1):
            y = (row - cy) / f
            first, last = _covered_run(xs, y, *c, cos_in2, cos_out2, f, cx, col0, col1)
            dot, q = xs * c[0] + y * c[1] + c[2], 1.0 + xs * xs + y * y  # _is_covered's steps
            covered = (
                col0 + np.flatnonzero((dot > 0) & (dot * dot >= cos_out2 * q) & (dot * dot >= cos_in2 * q))
            ).tolist()
            if last >= first:
                assert _is_covered(xs[first - col0], y, *c, cos_in2, cos_out2)
                rows_with_a_run += 1
                assert set(range(first, last + 1)) <= set(covered)
            # the run leaves out at most two pixels at either end of a row's covered pixels
            assert last - first + 1 >= len(covered) - 4 or covered != list(range(covered[0], covered[-1] + 1))
    assert rows_with_a_run > 100
