"""The world behind the obstacles: terrain, sky, clouds, sun and haze, made from the seed.

    SceneSpec (scenario [scene] + seed) -> scene_textures (numpy, cached per spec)
        ground: a periodic albedo tile (4 km at 4 m a texel) and its mip levels
        clouds: a periodic density tile on a layer CLOUD_HEIGHT_M above the ground,
                thresholded at the quantile that covers ``cloud_cover`` of it, and its mip levels
    -> paint_background (numba, per pixel): the pixel's ray hits the ground plane or the sky;
       ground = albedo x irradiance, sky = gradient + sun glow + clouds, both hazed by distance

Radiometry, in grey levels (DN) before the camera's exposure: a surface of albedo a lit by the
sky's diffuse light and the sun at angle i has radiance a (E_SKY + E_SUN max(cos i, 0)). The
obstacles' default albedo 0.2 gives 15 DN in shade and 45 DN facing the sun, the levels of the
plain renderer; the flat ground's albedo is set so that it is 110 DN with the sun 45 deg high.
Anything above 255 saturates (the sun's disc, the glow round it, sunlit cloud edges).

The terrain is a texture on a flat ground plane: "hills" are shaded relief painted on it, not
geometry (the ground does not hide an obstacle). The scene is a pure function of the spec: the
same seed gives the same textures and the same frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import scipy.fft
from numba import njit

from harness.sim.random_streams import stream

TERRAINS = ("flat", "fields", "hills", "coast")
E_SKY_DN, E_SUN_DN = 75.0, 150.0  # diffuse and direct irradiance, DN per unit albedo
GROUND_ALBEDO = 110.0 / (E_SKY_DN + E_SUN_DN * math.sin(math.radians(45.0)))
SKY_ZENITH_DN, SKY_HORIZON_DN = 125.0, 165.0
SUN_DISC_RAD = math.radians(0.27)
SUN_DISC_DN = 4000.0  # saturates whatever the exposure
# the aureole round the sun: a wide glow (peak DN, angular scale rad) and a narrow one whose scale
# is a seventh of it, so that one exp gives both (sky_radiance: narrow = wide^7)
SUN_GLOW_WIDE_DN, SUN_GLOW_WIDE_RAD = 60.0, 0.35
SUN_GLOW_NARROW_DN = 400.0  # its scale SUN_GLOW_WIDE_RAD / 7 = 0.05 rad
CLOUD_HEIGHT_M = 1200.0  # the cloud layer, above the ground
CLOUD_LIT_DN, CLOUD_SHADE_DN = 235.0, 150.0  # a thin cloud's sunlit edge, a thick cloud's base
HAZE_VISIBILITY_M = 300.0  # at haze = 1 (visibility falls as 1 / haze)
GROUND_TEXEL_M, GROUND_TEXELS = 4.0, 1024  # texels a side: a power of two (the lookup's wrap)
CLOUD_TEXEL_M, CLOUD_TEXELS = 8.0, 1024
MIP_LEVELS = 5


@dataclass(frozen=True)
class SceneSpec:
    """The scenario's [scene] keys and the run's seed (what the textures are made from)."""

    terrain: str = "flat"
    cloud_cover: float = 0.0
    sun_elevation_deg: float = 45.0
    sun_azimuth_deg: float = 0.0
    haze: float = 0.0
    ground_down_m: float = 300.0  # the ground plane's NED depth (home altitude above the terrain)
    seed: int = 0

    @property
    def sun_direction_ned(self) -> np.ndarray:
        """Unit vector towards the sun."""
        el, az = math.radians(self.sun_elevation_deg), math.radians(self.sun_azimuth_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])

    @property
    def visibility_m(self) -> float:
        """How far the haze lets one see (contrast falls as exp(-d / it)); 0: no haze."""
        return HAZE_VISIBILITY_M / self.haze if self.haze > 0 else 0.0

    @property
    def plain(self) -> bool:
        return self.terrain == "flat" and self.cloud_cover == 0.0 and self.haze == 0.0


def scene_spec(scenario) -> SceneSpec:
    """The scene of a scenario (its [scene] section, its ground's depth and its seed)."""
    sc = scenario.scene
    return SceneSpec(
        sc.terrain, sc.cloud_cover, sc.sun_elevation_deg, sc.sun_azimuth_deg, sc.haze,
        scenario.ground_down_m, scenario.seed,
    )  # fmt: skip


@dataclass(frozen=True)
class SceneTextures:
    ground_mips: np.ndarray  # albedo tiles, finest first (_mips)
    cloud_mips: np.ndarray  # cloud opacity 0..1, finest first (_mips)


@lru_cache(maxsize=8)
def _spectral_amplitude(n: int, beta: float, low_cut: float) -> np.ndarray:
    """|k|^(-beta/2) on the real transform's half spectrum (the amplitude is even in k, so the
    shaped field stays real), zero below ``low_cut``; read-only, shared by every run."""
    k = np.hypot(*np.meshgrid(scipy.fft.fftfreq(n) * n, scipy.fft.rfftfreq(n) * n, indexing="ij"))
    amplitude = np.where(k >= low_cut, np.maximum(k, 1.0) ** (-beta / 2), 0.0)
    amplitude.setflags(write=False)
    return amplitude


def _fbm(rng: np.random.Generator, n: int, beta: float, low_cut: float = 1.0) -> np.ndarray:
    """Periodic fractal noise by spectral synthesis: white noise shaped to power ~ 1/k^beta,
    normalised to zero mean and unit variance (the tile wraps in both directions)."""
    spectrum = scipy.fft.rfft2(rng.standard_normal((n, n))) * _spectral_amplitude(n, beta, low_cut)
    field = scipy.fft.irfft2(spectrum, s=(n, n))
    return (field - field.mean()) / field.std()


def _fields(rng: np.random.Generator, n: int) -> np.ndarray:
    """A patchwork of fields on a warped grid, with roads along some of its lines (relative albedo)."""
    warp = 25.0 * _fbm(rng, n, 3.0)
    cells = 16  # 256 m fields in a 4 km tile (periodic)
    palette = rng.uniform(0.55, 1.35, (cells, cells))
    return _patchwork(warp, palette, GROUND_TEXEL_M) * (1.0 + 0.06 * _fbm(rng, n, 1.5))


@njit(cache=True)
def _patchwork(warp, palette, texel_m):
    """The fields' albedo on the n x n tile warped by ``warp`` (m): ``palette``'s cells on the
    warped grid, and 8 m bright roads along every fourth grid line either way; numpy's steps
    texel by texel (Python's floor and modulo), in one pass."""
    n, cells = warp.shape[0], palette.shape[0]
    size = n * texel_m
    out = np.empty((n, n))
    for a in range(n):
        x = a * texel_m
        for b in range(n):
            y, w = b * texel_m, warp[a, b]
            value = palette[
                int(math.floor((x + w) / size * cells)) % cells,
                int(math.floor((y - w) / size * cells)) % cells,
            ]
            for coord in (x + w, y - w):
                phase = (coord / size * cells) % 4.0
                if min(phase, 4.0 - phase) * size / cells < 4.0:
                    value = 1.7
            out[a, b] = value
    return out


def _hills(rng: np.random.Generator, n: int, sun: np.ndarray) -> np.ndarray:
    """Shaded relief of a fractal heightfield (painted, the ground stays flat) and a little albedo noise."""
    height = 25.0 * _fbm(rng, n, 3.6, low_cut=2.0)
    dh_dx = (np.roll(height, -1, 0) - np.roll(height, 1, 0)) / (2 * GROUND_TEXEL_M)
    dh_dy = (np.roll(height, -1, 1) - np.roll(height, 1, 1)) / (2 * GROUND_TEXEL_M)
    # the up normal (-dh/dx, -dh/dy, 1) normalised, against the sun's (north, east, up) direction
    up_sun = np.array([sun[0], sun[1], -sun[2]])
    cos_i = (-dh_dx * up_sun[0] - dh_dy * up_sun[1] + up_sun[2]) / np.sqrt(1 + dh_dx**2 + dh_dy**2)
    flat = max(up_sun[2], 1e-3)
    shade = (E_SKY_DN + E_SUN_DN * np.maximum(cos_i, 0.0)) / (E_SKY_DN + E_SUN_DN * flat)
    return shade * (1.0 + 0.15 * _fbm(rng, n, 2.0))


def _coast(rng: np.random.Generator, n: int) -> np.ndarray:
    """Land (a faint patchwork) against a dark, smooth sea, along one fractal coastline across
    the tile (a coast repeats every tile, 4 km)."""
    idx = np.arange(n) / n
    x, _ = np.meshgrid(idx, idx, indexing="ij")
    shore = np.sin(2 * np.pi * x) + 0.25 * _fbm(rng, n, 2.6)  # land where positive: half the tile
    land = 1.0 + 0.2 * _fbm(rng, n, 2.2)
    sea = 0.35 + 0.02 * _fbm(rng, n, 1.2)
    blend = np.clip(shore / 0.02 + 0.5, 0.0, 1.0)
    return sea + (land - sea) * blend


@lru_cache(maxsize=4)
def scene_textures(spec: SceneSpec) -> SceneTextures:
    """The spec's textures (deterministic in the spec, the seed included); cached, as a run
    renders every frame from the same ones."""
    rng = stream(spec.seed, "scene")
    n = GROUND_TEXELS
    if spec.terrain == "flat":
        relative = np.ones((n, n))
    elif spec.terrain == "fields":
        relative = _fields(rng, n)
    elif spec.terrain == "hills":
        relative = _hills(rng, n, spec.sun_direction_ned)
    elif spec.terrain == "coast":
        relative = _coast(rng, n)
    else:
        raise ValueError(f"scene.terrain = {spec.terrain!r}: expected one of {', '.join(TERRAINS)}")
    clouds = np.zeros((CLOUD_TEXELS, CLOUD_TEXELS), np.float32)
    if spec.cloud_cover > 0.0:
        density = _fbm(rng, CLOUD_TEXELS, 3.0, low_cut=2.0)
        level = np.quantile(density, 1.0 - spec.cloud_cover)
        clouds = np.clip((density - level) / 0.6, 0.0, 1.0).astype(np.float32)
    ground, cloud = _mips(np.clip(GROUND_ALBEDO * relative, 0.0, 2.0)), _mips(clouds)
    return SceneTextures(ground, cloud)


def _mips(tile: np.ndarray) -> np.ndarray:
    """``tile`` and MIP_LEVELS - 1 halvings of it, each the mean of four texels of the one
    before, finest first, in one flat float32 array (read-only): a pixel that spans many texels
    sees their mean, not one of them, so far cloud edges and fields do not sparkle. One array,
    not a tuple of levels: numba indexes a tuple by a variable at several times a lookup's cost."""
    mips = [tile.astype(np.float32)]
    for _ in range(MIP_LEVELS - 1):
        mips.append(cv2.resize(mips[-1], None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))
    flat = np.concatenate([m.ravel() for m in mips])
    flat.setflags(write=False)
    return flat


def mip_level(mips: np.ndarray, texels: int, level: int) -> np.ndarray:
    """Level ``level`` of a ``_mips`` array whose finest level is ``texels`` a side."""
    offset = sum((texels >> k) ** 2 for k in range(level))
    n = texels >> level
    return mips[offset : offset + n * n].reshape(n, n)


@njit(cache=True, fastmath=True, error_model="numpy")
def _bilinear(tex, offset, n, texel_m, x_m, y_m):
    """The periodic n x n tile at ``tex[offset:]`` (n a power of two) at (x_m, y_m), bilinearly;
    the wrap is a bit mask, as an integer modulo per lookup costs ten times the rest."""
    m = n - 1
    u, v = x_m / texel_m - 0.5, y_m / texel_m - 0.5
    fi, fj = math.floor(u), math.floor(v)
    fu, fv = u - fi, v - fj
    i0, j0 = offset + (int(fi) & m) * n, int(fj) & m
    i1, j1 = offset + ((int(fi) + 1) & m) * n, (j0 + 1) & m
    return (tex[i0 + j0] * (1 - fu) + tex[i1 + j0] * fu) * (1 - fv) + (
        tex[i0 + j1] * (1 - fu) + tex[i1 + j1] * fu
    ) * fv


@njit(cache=True, fastmath=True, error_model="numpy")
def _mip_lookup(mips, texels, texel_m, footprint_m, x_m, y_m):
    """The level of a ``_mips`` array (``texels`` a side at its finest) whose texel is at least
    half the pixel's footprint, bilinearly at (x_m, y_m)."""
    offset, n, texel = 0, texels, texel_m
    for _ in range(MIP_LEVELS - 1):
        if footprint_m <= 2.0 * texel:
            break
        offset += n * n
        n //= 2
        texel *= 2.0
    return _bilinear(mips, offset, n, texel, x_m, y_m)


@njit(cache=True, fastmath=True, error_model="numpy")
def sky_radiance(d0, d1, d2, s0, s1, s2, clouds, cam_n, cam_e, cloud_depth_m, visibility_m, f):
    """DN of the sky along the unit NED ray (d0, d1, d2), d2 <= 0: gradient, the sun's disc and
    glow, and the cloud layer (``clouds``: its mip levels, ``cloud_depth_m`` above the camera),
    fading into the horizon haze; ``f``: the focal length in pixels (a pixel's footprint)."""
    up = max(-d2, 0.0)
    value = SKY_HORIZON_DN + (SKY_ZENITH_DN - SKY_HORIZON_DN) * math.sqrt(up)
    cos_sun = d0 * s0 + d1 * s1 + d2 * s2
    if cos_sun > 0.5:
        # the angle to the sun by its chord (within 5 % of it out to 60 deg): no acos per pixel
        gamma = math.sqrt(max(2.0 * (1.0 - cos_sun), 0.0))
        if gamma < SUN_DISC_RAD:
            return SUN_DISC_DN
        wide = math.exp(-gamma / SUN_GLOW_WIDE_RAD)
        narrow = wide * wide * wide
        narrow *= narrow * wide  # wide^7
        value += SUN_GLOW_NARROW_DN * narrow + SUN_GLOW_WIDE_DN * wide
    if cloud_depth_m > 0.0 and up > 1e-4:
        t = cloud_depth_m / up
        # the pixel's footprint on the layer: t / f across the ray, stretched by 1 / up along it
        c = _mip_lookup(clouds, CLOUD_TEXELS, CLOUD_TEXEL_M, t / (f * up), cam_n + t * d0, cam_e + t * d1)
        if c > 0.0:
            # thin edges lit, thick cores dark; toward the sun the edges glow
            toward = max(cos_sun, 0.0) ** 2
            toward *= toward
            lit = CLOUD_LIT_DN + 120.0 * toward * toward  # cos^8, by squaring: pow costs more
            cloud = lit + (CLOUD_SHADE_DN - lit) * c
            fade = math.exp(-t / 15000.0)
            if visibility_m > 0.0:
                fade *= math.exp(-t / (4.0 * visibility_m))
            value += min(c * 2.0, 1.0) * fade * (cloud - value)
    return value


@njit(cache=True, fastmath=True, error_model="numpy")
def paint_background(
    img,
    axes,
    cam_n,
    cam_e,
    cam_d,
    f,
    cx,
    cy,
    s0,
    s1,
    s2,
    irradiance,
    mips,
    clouds,
    ground_down_m,
    visibility_m,
):
    """Fill ``img`` (float32, DN before the camera's tone curve) with ground and sky for the
    camera at (cam_n, cam_e, cam_d) NED with ``axes`` (rows: right, down, forward in NED);
    ``mips`` and ``clouds``: the ground's and the clouds' flat mip arrays (SceneTextures)."""
    h, w = img.shape
    height = ground_down_m - cam_d  # camera above the ground plane
    cloud_depth = ground_down_m - CLOUD_HEIGHT_M - cam_d  # negative: the layer's NED depth - camera's
    cloud_above = -cloud_depth if cloud_depth < 0.0 else 0.0
    for row in range(h):
        y = (row - cy) / f
        for col in range(w):
            x = (col - cx) / f
            r0 = axes[0, 0] * x + axes[1, 0] * y + axes[2, 0]
            r1 = axes[0, 1] * x + axes[1, 1] * y + axes[2, 1]
            r2 = axes[0, 2] * x + axes[1, 2] * y + axes[2, 2]
            inv = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            d0, d1, d2 = r0 * inv, r1 * inv, r2 * inv
            if d2 > 1e-6 and height > 0.0:
                t = height / d2
                # texel footprint of the pixel: t / (f cos(incidence)), cos(incidence) = d2
                footprint = t / (f * max(d2, 0.02))
                albedo = _mip_lookup(
                    mips, GROUND_TEXELS, GROUND_TEXEL_M, footprint, cam_n + t * d0, cam_e + t * d1
                )
                value = albedo * irradiance
                if visibility_m > 0.0:
                    horizon = sky_radiance(d0, d1, 0.0, s0, s1, s2, clouds, cam_n, cam_e, 0.0, 0.0, f)
                    value = horizon + (value - horizon) * math.exp(-t / visibility_m)
            else:
                value = sky_radiance(
                    d0, d1, min(d2, 0.0), s0, s1, s2, clouds, cam_n, cam_e, cloud_above, visibility_m, f
                )
            img[row, col] = value
