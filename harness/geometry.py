"""Frames and geometry shared by plants, sensors and metrics (DESIGN.md conventions)."""

from __future__ import annotations

import math

import numpy as np

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def _radii(lat0_deg: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature at the home latitude (WGS-84)."""
    s = math.sin(math.radians(lat0_deg))
    w = 1.0 - WGS84_E2 * s * s
    return WGS84_A_M * (1.0 - WGS84_E2) / w**1.5, WGS84_A_M / math.sqrt(w)


def ned_to_geodetic(ned_m, lat0_deg: float, lon0_deg: float, alt0_m: float):
    """(lat_deg, lon_deg, alt_msl_m) of a NED offset from the home point: a local
    tangent plane on the WGS-84 ellipsoid (centimetres over the few km of a scenario)."""
    n, e, d = ned_m
    m_radius, n_radius = _radii(lat0_deg)
    lat = lat0_deg + math.degrees(n / m_radius)
    lon = lon0_deg + math.degrees(e / (n_radius * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - d


def geodetic_to_ned(
    lat_deg: float, lon_deg: float, alt_msl_m: float, lat0_deg: float, lon0_deg: float, alt0_m: float
) -> np.ndarray:
    """Inverse of ``ned_to_geodetic``."""
    m_radius, n_radius = _radii(lat0_deg)
    return np.array(
        [
            math.radians(lat_deg - lat0_deg) * m_radius,
            math.radians(lon_deg - lon0_deg) * n_radius * math.cos(math.radians(lat0_deg)),
            alt0_m - alt_msl_m,
        ]
    )


def closest_approach(a0, a1, b0, b1) -> float:
    """Smallest distance between two points moving linearly from a0->a1 and b0->b1
    over the same interval (so nothing is missed between control ticks)."""
    r0 = [float(b0[i]) - float(a0[i]) for i in range(3)]
    dr = [float(b1[i]) - float(a1[i]) - r0[i] for i in range(3)]
    dd = dr[0] * dr[0] + dr[1] * dr[1] + dr[2] * dr[2]
    tau = 0.0 if dd == 0.0 else min(1.0, max(0.0, -(r0[0] * dr[0] + r0[1] * dr[1] + r0[2] * dr[2]) / dd))
    return math.sqrt(sum((r0[i] + tau * dr[i]) ** 2 for i in range(3)))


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
    """Direction-cosine matrix of the 3-2-1 Euler angles: v_ned = R v_body."""
    return rotation_z(psi) @ rotation_y(theta) @ rotation_x(phi)


# camera (x right, y down, z forward) from a forward-right-down frame
CAMERA_FROM_FRD = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def camera_axes_from_frd(frd_to_ned: np.ndarray, pitch_rad=0.0, yaw_rad=0.0, roll_rad=0.0) -> np.ndarray:
    """Rows: the camera's right, down, forward axes in NED, for a camera whose
    optical axis is the frame's forward axis turned by the mount angles
    (yaw right, then pitch up, then roll right about the optical axis)."""
    mount = rotation_z(yaw_rad) @ rotation_y(pitch_rad) @ rotation_x(roll_rad)
    return CAMERA_FROM_FRD @ (frd_to_ned @ mount).T
