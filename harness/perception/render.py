"""The rendered camera: one grey-level frame from the truth (CPU, no window).

    camera axes (NED) -> sky / ground split by the horizon line         (_paint_background)
    RenderObjects, far to near (painter's algorithm)
        -> shaded obstacle spheres, emissive beacon spheres              (_paint_sphere)
    -> ideal pinhole image -> radial distortion (cv2.remap, map cached per Optics)
    -> motion blur (body rates over the exposure) -> defocus -> exposure gain and gamma
    -> pixel noise (from the caller's rng) -> (height, width) uint8

Geometry: a pixel (col, row) is the ray r_cam = (x, y, 1), x = (col - cx) / f, y = (row - cy) / f,
in NED camera_axes_ned.T @ r_cam; it sees ground when that ray points down (horizon at infinity).
A sphere of radius R at distance d covers the rays within alpha = asin(R / d) of its centre's
direction: its image is an ellipse whose area centroid lies at f (tan(theta + alpha) +
tan(theta - alpha)) / 2 along the radial direction (``analytic_centroid_px``;
docs/design/conventions.md, "A sphere's image").
The per-pixel loops are numba kernels that visit only each sphere's bounding box.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import cv2
import numpy as np
from numba import njit
from scipy.special import ndtri

from harness.perception.camera import norm
from harness.perception.scene import (
    E_SKY_DN,
    E_SUN_DN,
    SKY_HORIZON_DN,
    SceneSpec,
    paint_background,
    scene_textures,
)
from harness.perception.types import BEACON, Effects, Optics, RenderObject

# Grey levels (DN) of the scene's classes; the detector's thresholds lie halfway between them.
SKY_DN = 150.0
GROUND_DN = 110.0
OBSTACLE_AMBIENT_DN = 15.0  # an obstacle's side facing away from the sun, at the default albedo
OBSTACLE_LIT_DN = 45.0  # ... and the point facing the sun (Lambert in between)
BEACON_DN = 255.0  # emissive, unshaded: as drawn in the plain scene (the white level) ...
BEACON_RADIANCE_DN = 1000.0  # ... a light, so that through haze it still saturates
BACKGROUND_SCALE = 4  # a textured background is computed at 1 / this resolution
PLAIN_SCENE = SceneSpec()  # flat ground, no clouds, no haze, the sun 45 deg high in the north
_BBOX_MARGIN_PX = 2  # the anti-aliased edge reaches 0.5 px (/ cos(beta)) beyond the ellipse
_NEWTON_ITERATIONS = 8
_NOISE_LEVELS = 65536


@njit(cache=True)
def _paint_background(img, a0, a1, a2, f, cx, cy, sky, ground):
    """Sky and ground. (a0, a1, a2): the NED down components of the camera's right, down, forward
    axes, so a pixel sees ground when a0 (col - cx) + a1 (row - cy) + a2 f > 0: the horizon is a
    straight line in the image, anti-aliased by its signed distance in pixels."""
    h, w = img.shape
    n = math.hypot(a0, a1)
    for row in range(h):
        if n < 1e-12:  # looking straight up or down
            img[row, :] = np.uint8(ground + 0.5) if a2 > 0 else np.uint8(sky + 0.5)
            continue
        b = (a1 * (row - cy) + a2 * f - a0 * cx) / n  # signed distance at col = 0 ...
        m = a0 / n  # ... and its change per column
        d0, d1 = b, b + m * (w - 1)
        if min(d0, d1) >= 0.5:
            img[row, :] = np.uint8(ground + 0.5)
        elif max(d0, d1) <= -0.5:
            img[row, :] = np.uint8(sky + 0.5)
        else:
            for col in range(w):
                cover = min(max(0.5 + b + m * col, 0.0), 1.0)
                img[row, col] = np.uint8(sky + cover * (ground - sky) + 0.5)


@njit(cache=True, error_model="numpy")  # no divisor here is ever zero: no branch to raise on one
def _paint_sphere(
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
    """Blend one sphere (centre (c0, c1, c2), camera frame) over the pixels [row0:row1, col0:col1].

    A ray hits the sphere when its angle psi to the centre direction is below alpha = asin(R / d).
    The edge is anti-aliased with coverage = clip(0.5 - s, 0, 1), s = (psi - alpha) / (pixel's
    angular size). At the ray's off-axis angle beta the image radius is f tan(beta), so one pixel
    spans cos^2(beta) / f radially: exact across the ellipse's radial extremes (there psi changes
    as beta does), which place its centroid along the radial direction. Tangentially a pixel spans
    cos(beta) / f; the error only softens the side edges, symmetrically, and moves no centroid.
    Obstacles are Lambert-shaded (light (l0, l1, l2) in the camera frame) at the ray's hit point,
    or at its closest approach for the edge rays that miss, from ``ambient`` in shade to ``lit_dn``
    facing the light; the haze keeps ``keep`` of the radiance and adds the rest of ``haze_dn``."""
    d2 = c0 * c0 + c1 * c1 + c2 * c2
    alpha = math.asin(radius / math.sqrt(d2))
    # q >= 1, so the anti-aliased band lies within alpha -+ 0.5 / f: cheap tests on cos(psi) first
    cos_out2, cos_in2 = math.cos(alpha + 0.5 / f) ** 2 * d2, math.cos(max(alpha - 0.5 / f, 0.0)) ** 2 * d2
    xs = np.empty(col1 - col0)  # a column's x, divided once
    for col in range(col0, col1):
        xs[col - col0] = (col - cx) / f
    shading = (c0, c1, c2, d2, radius, level, shaded, ambient, lit_dn, l0, l1, l2, keep, haze_dn)
    for row in range(row0, row1):
        y = (row - cy) / f
        # the row's wholly covered pixels: one run across the disc, painted without a branch (a
        # loop the compiler vectorises); the rest, the edge's and the box's corners, one by one
        first, last = _covered_run(xs, y, c0, c1, c2, cos_in2, cos_out2, f, cx, col0, col1)
        _shade_run(img[row, first : last + 1], xs[first - col0 : last + 1 - col0], y, shading)
        for col in range(col0, min(first, col1)):  # the edge's pixels and the box's corners
            _paint_edge_pixel(img, row, col, xs[col - col0], y, alpha, cos_in2, cos_out2, f, shading)
        for col in range(max(last + 1, col0), col1):
            _paint_edge_pixel(img, row, col, xs[col - col0], y, alpha, cos_in2, cos_out2, f, shading)


@njit(cache=True, inline="always", error_model="numpy")
def _paint_edge_pixel(img, row, col, x, y, alpha, cos_in2, cos_out2, f, shading):
    """One pixel outside the covered run: its coverage by the anti-aliased edge, then its blend."""
    c0, c1, c2 = shading[0], shading[1], shading[2]
    q = 1.0 + x * x + y * y
    dot = x * c0 + y * c1 + c2
    if dot <= 0.0 or dot * dot < cos_out2 * q:
        return
    cover = 1.0
    if dot * dot < cos_in2 * q:
        cr0, cr1, cr2 = y * c2 - c1, c0 - x * c2, x * c1 - y * c0
        psi = math.atan2(math.sqrt(cr0 * cr0 + cr1 * cr1 + cr2 * cr2), dot)
        cover = min(0.5 - (psi - alpha) * f * q, 1.0)  # 1 / (f q) = cos^2(beta) / f
        if cover <= 0.0:
            return
    value = _sphere_value(x, y, q, dot, shading)
    old = float(img[row, col])
    img[row, col] = np.uint8(old + cover * (value - old) + 0.5)


@njit(cache=True, inline="always", error_model="numpy")
def _is_covered(x, y, c0, c1, c2, cos_in2, cos_out2):
    """Whether the ray (x, y, 1) is wholly inside the sphere's disc (coverage 1)."""
    dot = x * c0 + y * c1 + c2
    q = 1.0 + x * x + y * y
    return dot > 0.0 and dot * dot >= cos_out2 * q and dot * dot >= cos_in2 * q


@njit(cache=True, error_model="numpy")
def _covered_run(xs, y, c0, c1, c2, cos_in2, cos_out2, f, cx, col0, col1):
    """[first, last] of columns in [col0, col1) whose pixels in row ``y`` are wholly covered (an
    empty run where none is found): the chord of the cone dot^2 = cos_in2 q, a quadratic in x,
    a pixel inside its ends, its two ends tested as every pixel is. Where the chord is not
    bounded (c0^2 >= cos_in2: a disc so wide, or a centre so far to the side, that the row's
    covered set is no bounded interval of the quadratic) or an end fails its test, every
    column is tested and the run is theirs if they form one. Pixels left out of the run are
    painted one by one, to the same values: the run only makes the work cheaper."""
    e = y * c1 + c2
    a = c0 * c0 - cos_in2  # (c0 x + e)^2 - K (x^2 + 1 + y^2) >= 0 : a x^2 + b x + c >= 0
    b = 2.0 * c0 * e
    c = e * e - cos_in2 * (1.0 + y * y)
    if a < 0.0:
        disc = b * b - 4.0 * a * c
        if disc <= 0.0:
            return col1, col1 - 1
        root = math.sqrt(disc)
        x_lo, x_hi = (-b + root) / (2.0 * a), (-b - root) / (2.0 * a)  # a < 0: x_lo <= x_hi
        # clipped to the box as floats: a nearly flat chord's far root may lie beyond any integer
        lo = max(math.ceil(cx + f * x_lo) + 1.0, float(col0))
        hi = min(math.floor(cx + f * x_hi) - 1.0, float(col1 - 1))
        if not lo <= hi:
            return col1, col1 - 1
        first, last = int(lo), int(hi)
        if _is_covered(xs[first - col0], y, c0, c1, c2, cos_in2, cos_out2) and _is_covered(
            xs[last - col0], y, c0, c1, c2, cos_in2, cos_out2
        ):
            return first, last
    first, last, inside = col1, col0 - 1, 0
    for col in range(col0, col1):
        if _is_covered(xs[col - col0], y, c0, c1, c2, cos_in2, cos_out2):
            first, last, inside = min(first, col), col, inside + 1
    if inside != last - first + 1:  # not one run (rounding at a grazing edge): all one by one
        return col1, col1 - 1
    return first, last


@njit(cache=True, error_model="numpy")
def _shade_run(pixels, xs, y, shading):
    """``_sphere_value`` along one row's run of wholly covered pixels (x = ``xs``), blended over
    ``pixels`` at coverage 1: a loop without a branch, which the compiler vectorises (IEEE square
    roots and quotients, the same to the bit)."""
    c0, c1, c2 = shading[0], shading[1], shading[2]
    for i in range(pixels.shape[0]):
        x = xs[i]
        value = _sphere_value(x, y, 1.0 + x * x + y * y, x * c0 + y * c1 + c2, shading)
        old = float(pixels[i])
        pixels[i] = np.uint8(old + 1.0 * (value - old) + 0.5)


@njit(cache=True, inline="always", error_model="numpy")
def _sphere_value(x, y, q, dot, shading):
    """The sphere's radiance (DN, hazed, at most 255) along the ray (x, y, 1), q = |ray|^2, dot its
    product with the centre: ``_paint_sphere``'s shading of one pixel."""
    c0, c1, c2, d2, radius, level, shaded, ambient, lit_dn, l0, l1, l2, keep, haze_dn = shading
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
    return min(keep * value + (1.0 - keep) * haze_dn, 255.0)


def _tangent_bounds(c_lat: float, c_z: float, radius: float) -> tuple[float, float]:
    """Normalised image coordinates (x or y) of the two planes through the camera that contain the
    other image axis and touch the sphere (the ellipse's bounding lines); needs c_z > R."""
    k = radius * math.sqrt(c_lat * c_lat + c_z * c_z - radius * radius)
    den = c_z * c_z - radius * radius
    return (c_lat * c_z - k) / den, (c_lat * c_z + k) / den


def _sphere_box(optics: Optics, c: np.ndarray, radius: float) -> tuple[int, int, int, int] | None:
    """Pixel box [col0, col1) x [row0, row1) holding the sphere's image, None when it is not seen."""
    w, h, f = optics.width_px, optics.height_px, optics.focal_px
    cam_x, cam_y, cam_z = c.tolist()  # plain floats: the same arithmetic, without numpy's scalars
    if float(c @ c) <= radius * radius or cam_z <= -radius:  # camera inside, or wholly behind
        return None
    if cam_z <= radius:  # straddles the camera's plane: its image is unbounded
        return 0, w, 0, h
    cx, cy = optics.principal_point_px
    (x0, x1), (y0, y1) = _tangent_bounds(cam_x, cam_z, radius), _tangent_bounds(cam_y, cam_z, radius)
    m = _BBOX_MARGIN_PX
    col0, col1 = max(math.floor(cx + f * x0) - m, 0), min(math.ceil(cx + f * x1) + m + 1, w)
    row0, row1 = max(math.floor(cy + f * y0) - m, 0), min(math.ceil(cy + f * y1) + m + 1, h)
    return (col0, col1, row0, row1) if col0 < col1 and row0 < row1 else None


def render_ideal(
    optics: Optics,
    camera_axes_ned: np.ndarray,
    objects: Sequence[RenderObject],
    scene: SceneSpec | None = None,
    camera_position_ned_m: np.ndarray | None = None,
) -> np.ndarray:
    """The undistorted pinhole image (k1, k2 ignored), without sensor effects. ``scene``: the
    world behind the obstacles and its light (scene.py; default the plain scene, whose background
    is the two grey levels SKY_DN and GROUND_DN); a scene that is not plain needs the camera's
    position, as its ground and clouds are placed in the world."""
    scene = scene or PLAIN_SCENE
    a = np.asarray(camera_axes_ned, float)
    cx, cy = optics.principal_point_px
    f = float(optics.focal_px)
    sun = scene.sun_direction_ned
    if scene.plain:
        img = np.empty((optics.height_px, optics.width_px), np.uint8)
        _paint_background(img, a[0, 2], a[1, 2], a[2, 2], f, cx, cy, SKY_DN, GROUND_DN)
    else:
        if camera_position_ned_m is None:
            raise ValueError("render: a scene with terrain, clouds or haze needs the camera's position")
        img = _textured_background(optics, a, np.asarray(camera_position_ned_m, float), scene)
    visibility = scene.visibility_m
    light = (a @ sun).tolist()
    centres = [np.asarray(obj.centre_cam_m, float) for obj in objects]
    placed = sorted(zip(map(norm, centres), centres, objects), key=lambda p: -p[0])
    for distance_m, c, obj in placed:  # the farthest first
        box = _sphere_box(optics, c, obj.radius_m)
        if box is None:
            continue
        beacon = obj.kind == BEACON
        keep = math.exp(-distance_m / visibility) if visibility else 1.0
        ambient, lit = obj.albedo * E_SKY_DN, obj.albedo * (E_SKY_DN + E_SUN_DN)
        _paint_sphere(
            img, *c.tolist(), float(obj.radius_m), BEACON_RADIANCE_DN if beacon else 0.0, not beacon,
            ambient, lit, *light, keep, SKY_HORIZON_DN, f, cx, cy, *box,
        )  # fmt: skip
    return img


def _textured_background(
    optics: Optics, axes: np.ndarray, position: np.ndarray, scene: SceneSpec
) -> np.ndarray:
    tex = scene_textures(scene)
    sun = scene.sun_direction_ned
    irradiance = E_SKY_DN + E_SUN_DN * max(-float(sun[2]), 0.0)  # on the level ground
    visibility = scene.visibility_m
    # the background at half resolution, then interpolated: a quarter of the per-pixel work, and
    # its texture is smooth at that scale (the obstacles are drawn at full resolution over it)
    k = BACKGROUND_SCALE
    cx, cy = ((c + 0.5) / k - 0.5 for c in optics.principal_point_px)
    h, w = -(-optics.height_px // k), -(-optics.width_px // k)
    radiance = np.empty((h, w), np.float32)
    paint_background(
        radiance, axes, position[0], position[1], position[2], float(optics.focal_px) / k, cx, cy,
        sun[0], sun[1], sun[2], irradiance, tex.ground_mips, tex.cloud_mips, scene.ground_down_m, visibility,
    )  # fmt: skip
    # to grey levels before interpolating: the uint8 resize is several times cheaper than float's
    levels = np.clip(radiance + 0.5, 0, 255).astype(np.uint8)
    return cv2.resize(levels, (w * k, h * k), interpolation=cv2.INTER_LINEAR)[
        : optics.height_px, : optics.width_px
    ]


def background_dn(
    optics: Optics, scene: SceneSpec, camera_axes_ned: np.ndarray, camera_position_ned_m, ray_cam
) -> float:
    """The background's grey level (before the camera's tone curve) along one camera-frame ray
    (z > 0), as ``render_ideal`` paints it: the background kernel run on one pixel placed on the
    ray, at the background's own resolution (so the same mip level of the ground)."""
    a = np.asarray(camera_axes_ned, float)
    x, y, z = (float(c) for c in ray_cam)
    if scene.plain:
        return GROUND_DN if float(a[:, 2] @ (x, y, z)) > 0.0 else SKY_DN
    tex, sun = scene_textures(scene), scene.sun_direction_ned
    f = float(optics.focal_px) / BACKGROUND_SCALE
    pixel = np.empty((1, 1), np.float32)
    position = np.asarray(camera_position_ned_m, float)
    paint_background(
        pixel, a, position[0], position[1], position[2], f, -f * x / z, -f * y / z, sun[0], sun[1], sun[2],
        E_SKY_DN + E_SUN_DN * max(-float(sun[2]), 0.0), tex.ground_mips, tex.cloud_mips, scene.ground_down_m,
        scene.visibility_m,
    )  # fmt: skip
    return min(max(float(pixel[0, 0] + 0.5), 0.0), 255.0)  # np.clip's steps, without its cost on a scalar


def sphere_dn(obj: RenderObject, camera_axes_ned: np.ndarray, scene: SceneSpec) -> float:
    """An obstacle's mean grey level over its disc (before the tone curve), as ``render_ideal``
    shades it: Lambert's sphere seen from afar at phase angle g from the sun averages
    (2 / 3 pi) (sin g + (pi - g) cos g) of its sunlit radiance over the disc, then the haze (within
    about 2 % at 7 deg wide, where the camera no longer sees the band along the limb)."""
    c = np.asarray(obj.centre_cam_m, float)
    d = norm(c)
    light = np.asarray(camera_axes_ned, float) @ scene.sun_direction_ned
    g = math.acos(max(-1.0, min(1.0, float(-c @ light) / d)))
    mean_lit = 2.0 / (3.0 * math.pi) * (math.sin(g) + (math.pi - g) * math.cos(g))
    value = obj.albedo * (E_SKY_DN + E_SUN_DN * mean_lit)
    visibility = scene.visibility_m
    keep = math.exp(-d / visibility) if visibility else 1.0
    return min(keep * value + (1.0 - keep) * SKY_HORIZON_DN, 255.0)


def render(
    optics: Optics,
    effects: Effects,
    camera_axes_ned: np.ndarray,
    objects: Sequence[RenderObject],
    body_rates_rps: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rng: np.random.Generator | None = None,
    scene: SceneSpec | None = None,
    camera_position_ned_m: np.ndarray | None = None,
) -> np.ndarray:
    """One (height, width) uint8 frame of ``scene`` (``render_ideal``). ``camera_axes_ned``: rows are the camera's right, down,
    forward axes in NED. ``body_rates_rps``: the camera's angular velocity in the CAMERA frame
    (x right, y down, z forward; rotate the body rates by the mount first), for the motion blur.
    ``rng`` draws the pixel noise (required when ``effects.noise_dn > 0``): the same seed gives
    byte-identical frames. Each effect is applied only when it differs from its default."""
    if optics.k1 or optics.k2:
        canvas, map1, map2 = _distortion_maps(optics)
        img = cv2.remap(
            render_ideal(canvas, camera_axes_ned, objects, scene, camera_position_ned_m),
            map1,
            map2,
            cv2.INTER_LINEAR,
        )
    else:
        img = render_ideal(optics, camera_axes_ned, objects, scene, camera_position_ned_m)
    if effects.exposure_s > 0:
        # a fixed direction p in the camera frame moves as -omega x p: near the axis the image
        # moves by f (-omega_y, omega_x) per second; the roll rate's rotation blur is neglected
        wx, wy = float(body_rates_rps[0]), float(body_rates_rps[1])
        length_px = math.hypot(wx, wy) * effects.exposure_s * optics.focal_px
        if length_px > 0.05:
            kernel = _line_kernel(length_px, math.atan2(wx, -wy))
            img = cv2.filter2D(img, -1, kernel, borderType=cv2.BORDER_REPLICATE)
    if effects.defocus_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), effects.defocus_px, borderType=cv2.BORDER_REPLICATE)
    if effects.exposure_gain != 1.0 or effects.gamma != 1.0:
        img = cv2.LUT(img, _tone_lut(effects.exposure_gain, effects.gamma))
    if effects.noise_dn > 0:
        if rng is None:
            raise ValueError("render: noise_dn > 0 needs an rng (frames must be reproducible)")
        draws = rng.integers(0, _NOISE_LEVELS, img.size, dtype=np.uint16)
        img = _add_noise(img.ravel(), draws, _gaussian_table() * effects.noise_dn).reshape(img.shape)
    return img


@lru_cache(maxsize=1)
def _gaussian_table() -> np.ndarray:
    """Standard normal quantiles at the _NOISE_LEVELS mid-probabilities: a uniform 16-bit draw
    through it is Gaussian (tails cut at 4.3 sigma), several times faster than rng.normal."""
    return ndtri((np.arange(_NOISE_LEVELS) + 0.5) / _NOISE_LEVELS)


@njit(cache=True)
def _add_noise(flat, draws, table):
    out = np.empty_like(flat)
    for k in range(flat.size):
        out[k] = min(max(math.floor(flat[k] + table[draws[k]] + 0.5), 0), 255)
    return out


def tone_dn(radiance_dn, effects: Effects):
    """Output grey level of a scene radiance: 255 clip(gain radiance / 255, 0, 1) ** (1 / gamma)."""
    if isinstance(radiance_dn, float):  # the same steps on a float, without numpy's overhead
        return 255.0 * min(max(effects.exposure_gain * radiance_dn / 255.0, 0.0), 1.0) ** (
            1.0 / effects.gamma
        )
    return 255.0 * np.clip(effects.exposure_gain * np.asarray(radiance_dn, float) / 255.0, 0, 1) ** (
        1.0 / effects.gamma
    )


@lru_cache(maxsize=16)
def _tone_lut(gain: float, gamma: float) -> np.ndarray:
    return np.rint(tone_dn(np.arange(256), Effects(exposure_gain=gain, gamma=gamma))).astype(np.uint8)


def _line_kernel(length_px: float, angle_rad: float) -> np.ndarray:
    """A normalised line of ``length_px`` through the kernel's centre (bilinear splats)."""
    half = math.ceil(length_px / 2) + 1
    kernel = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
    s = np.linspace(-length_px / 2, length_px / 2, max(2, math.ceil(4 * length_px)))
    cols, rows = half + s * math.cos(angle_rad), half + s * math.sin(angle_rad)
    c0, r0 = np.floor(cols).astype(int), np.floor(rows).astype(int)
    fc, fr = cols - c0, rows - r0
    for dc, dr, wgt in (
        (0, 0, (1 - fc) * (1 - fr)),
        (1, 0, fc * (1 - fr)),
        (0, 1, (1 - fc) * fr),
        (1, 1, fc * fr),
    ):
        np.add.at(kernel, (r0 + dr, c0 + dc), wgt)
    return kernel / kernel.sum()


def distort_points(points_px: np.ndarray, optics: Optics) -> np.ndarray:
    """Ideal pixel (col, row) points -> distorted: x_d = x (1 + k1 r^2 + k2 r^4), r the normalised radius."""
    cx, cy = optics.principal_point_px
    xy = (np.asarray(points_px, float).reshape(-1, 2) - (cx, cy)) / optics.focal_px
    r2 = np.sum(xy * xy, axis=1, keepdims=True)
    return xy * (1 + optics.k1 * r2 + optics.k2 * r2 * r2) * optics.focal_px + (cx, cy)


def undistort_points(points_px: np.ndarray, optics: Optics) -> np.ndarray:
    """Distorted pixel (col, row) points -> ideal: Newton's iterations on r (1 + k1 r^2 + k2 r^4) = r_d."""
    cx, cy = optics.principal_point_px
    xy = (np.asarray(points_px, float).reshape(-1, 2) - (cx, cy)) / optics.focal_px
    rd = np.hypot(xy[:, 0], xy[:, 1])
    r = rd.copy()
    for _ in range(_NEWTON_ITERATIONS):
        r2 = r * r
        r -= (r * (1 + optics.k1 * r2 + optics.k2 * r2 * r2) - rd) / (
            1 + 3 * optics.k1 * r2 + 5 * optics.k2 * r2 * r2
        )
    scale = np.divide(r, rd, out=np.ones_like(r), where=rd > 0)
    return xy * scale[:, None] * optics.focal_px + (cx, cy)


@lru_cache(maxsize=8)
def undistorted_pixel_grid(optics: Optics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each pixel of the distorted image, (u, v) of its centre undistorted, in pixels from the
    principal point, and the undistorted area of the pixel (px^2); read-only (height, width) arrays."""
    rows, cols = np.mgrid[0 : optics.height_px, 0 : optics.width_px]
    uv = undistort_points(np.column_stack([cols.ravel(), rows.ravel()]), optics) - optics.principal_point_px
    u, v = (a.reshape(rows.shape) for a in uv.T)
    (u_r, u_c), (v_r, v_c) = np.gradient(u), np.gradient(v)
    grid = u, v, np.abs(u_c * v_r - u_r * v_c)
    for a in grid:
        a.setflags(write=False)
    return grid


@lru_cache(maxsize=8)
def _distortion_maps(optics: Optics) -> tuple[Optics, np.ndarray, np.ndarray]:
    """The ideal canvas (grown where barrel distortion looks beyond the frame) and cv2.remap's
    fixed-point maps from each distorted pixel to the canvas."""
    u, v, _ = undistorted_pixel_grid(optics)
    pad_c = max(0, math.ceil(max(-u.min(), u.max()) - (optics.width_px - 1) / 2)) + 2
    pad_r = max(0, math.ceil(max(-v.min(), v.max()) - (optics.height_px - 1) / 2)) + 2
    canvas = Optics(optics.focal_px, optics.width_px + 2 * pad_c, optics.height_px + 2 * pad_r)
    ccx, ccy = canvas.principal_point_px
    map1, map2 = cv2.convertMaps((u + ccx).astype(np.float32), (v + ccy).astype(np.float32), cv2.CV_16SC2)
    return canvas, map1, map2


def analytic_centroid_px(optics: Optics, centre_cam_m: np.ndarray, radius_m: float) -> tuple[float, float]:
    """The sphere's image (an ellipse) area centroid, undistorted, in pixels from the principal
    point: f (tan(theta + alpha) + tan(theta - alpha)) / 2 along the radial direction
    (docs/design/conventions.md)."""
    c = np.asarray(centre_cam_m, float)
    rho = math.hypot(c[0], c[1])
    theta, alpha = math.atan2(rho, c[2]), math.asin(radius_m / norm(c))
    if rho == 0.0:
        return 0.0, 0.0
    r = optics.focal_px * (math.tan(theta + alpha) + math.tan(theta - alpha)) / 2
    return r * c[0] / rho, r * c[1] / rho
