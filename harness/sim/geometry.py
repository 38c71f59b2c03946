"""Frames and geometry shared by plants, sensors and metrics (docs/design/conventions.md)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


@lru_cache(maxsize=16)
def earth_radii(lat0_deg: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature at the home latitude (WGS-84)."""
    s = math.sin(math.radians(lat0_deg))
    w = 1.0 - WGS84_E2 * s * s
    return WGS84_A_M * (1.0 - WGS84_E2) / w**1.5, WGS84_A_M / math.sqrt(w)


def ned_to_geodetic(ned_m, lat0_deg: float, lon0_deg: float, alt0_m: float):
    """(lat_deg, lon_deg, alt_msl_m) of a NED offset from the home point: a local
    tangent plane on the WGS-84 ellipsoid (centimetres over the few km of a scenario)."""
    n, e, d = ned_m
    m_radius, n_radius = earth_radii(lat0_deg)
    lat = lat0_deg + math.degrees(n / m_radius)
    lon = lon0_deg + math.degrees(e / (n_radius * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - d


def geodetic_to_ned(
    lat_deg: float, lon_deg: float, alt_msl_m: float, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> np.ndarray:
    """Inverse of ``ned_to_geodetic``; also of arrays of points ((3, n) out). One point is
    converted in scalars (the same operations, without numpy's per-call cost: the JSBSim plant
    converts its position every tick)."""
    m_radius, n_radius = earth_radii(lat0_deg)
    radians = math.radians if np.ndim(lat_deg) == 0 else np.radians
    return np.array(
        [
            radians(lat_deg - lat0_deg) * m_radius,
            radians(lon_deg - lon0_deg) * n_radius * math.cos(math.radians(lat0_deg)),
            alt0_m - alt_msl_m,
        ]
    )


def geodetic_path_to_ned(samples, lat0_deg: float, lon0_deg: float, alt0_m: float, alt_scale: float = 1.0):
    """(times, (n, 3) NED positions) of ``samples``, rows (time, lat_deg, lon_deg, altitude):
    ``geodetic_to_ned`` of each, the altitude times ``alt_scale`` first, the same operations in
    the same order (the plant's path, every tick: one compiled pass instead of numpy's dozen
    calls)."""
    m_radius, n_radius = earth_radii(lat0_deg)
    cos_lat0 = math.cos(math.radians(lat0_deg))
    return _path_to_ned(
        np.asarray(samples, float), lat0_deg, lon0_deg, alt0_m, alt_scale, m_radius, n_radius, cos_lat0
    )


DEG_TO_RAD = math.pi / 180.0  # numpy's radians() multiplies by the same double


@njit(cache=True)
def _path_to_ned(samples, lat0_deg, lon0_deg, alt0_m, alt_scale, m_radius, n_radius, cos_lat0):
    n = samples.shape[0]
    times, ned = np.empty(n), np.empty((n, 3))
    for i in range(n):
        times[i] = samples[i, 0]
        ned[i, 0] = (samples[i, 1] - lat0_deg) * DEG_TO_RAD * m_radius
        ned[i, 1] = (samples[i, 2] - lon0_deg) * DEG_TO_RAD * n_radius * cos_lat0
        ned[i, 2] = alt0_m - samples[i, 3] * alt_scale
    return times, ned


def closest_approach(a0, a1, b0, b1) -> float:
    """Smallest distance between two points moving linearly from a0->a1 and b0->b1
    over the same interval. Written out in scalars: cheap to call in a loop."""
    (ax0, ay0, az0), (ax1, ay1, az1) = map(float, a0), map(float, a1)
    (bx0, by0, bz0), (bx1, by1, bz1) = map(float, b0), map(float, b1)
    rx, ry, rz = bx0 - ax0, by0 - ay0, bz0 - az0
    dx, dy, dz = bx1 - ax1 - rx, by1 - ay1 - ry, bz1 - az1 - rz
    dd = dx * dx + dy * dy + dz * dz
    tau = 0.0 if dd == 0.0 else min(1.0, max(0.0, -(rx * dx + ry * dy + rz * dz) / dd))
    return math.sqrt((rx + tau * dx) ** 2 + (ry + tau * dy) ** 2 + (rz + tau * dz) ** 2)


def rotation_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """Direction-cosine matrix of the 3-2-1 Euler angles, Rz(psi) Ry(theta) Rx(phi):
    v_ned = R v_body (written out: it is built every control tick)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


# camera (x right, y down, z forward) from a forward-right-down frame
CAMERA_FROM_FRD = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def camera_mount(pitch_rad=0.0, yaw_rad=0.0, roll_rad=0.0) -> np.ndarray:
    """Rows: the camera's right, down, forward axes in a forward-right-down frame, for a camera
    whose optical axis is the frame's forward axis turned by the mount angles (yaw right, then
    pitch up, then roll right about the optical axis). Constant for a run."""
    return CAMERA_FROM_FRD @ (rotation_z(yaw_rad) @ rotation_y(pitch_rad) @ rotation_x(roll_rad)).T


def camera_axes_from_frd(frd_to_ned: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """Rows: the camera's right, down, forward axes in NED (``mount`` from ``camera_mount``)."""
    return mount @ frd_to_ned.T


@njit(cache=True)
def camera_axes_of(phi, theta, psi, mount):
    """``camera_axes_from_frd(body_to_ned(phi, theta, psi), mount)`` in compiled code, for the
    plants' per-tick kernels: the direction cosines as ``body_to_ned`` writes them, the product
    written out (equal to numpy's to rounding; a matrix product costs numba seconds to compile)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    frd = np.empty((3, 3))
    frd[0, 0], frd[0, 1], frd[0, 2] = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    frd[1, 0], frd[1, 1], frd[1, 2] = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    frd[2, 0], frd[2, 1], frd[2, 2] = -st, sf * ct, cf * ct
    axes = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            axes[i, j] = mount[i, 0] * frd[j, 0] + mount[i, 1] * frd[j, 1] + mount[i, 2] * frd[j, 2]
    return axes
