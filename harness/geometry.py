"""Frames and geometry shared by plants, sensors and metrics (DESIGN.md conventions)."""

from __future__ import annotations

import math

import numpy as np

EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial


def ned_to_geodetic(ned_m, lat0_deg: float, lon0_deg: float, alt0_m: float):
    """(lat_deg, lon_deg, alt_msl_m) of a NED offset from the home point (flat Earth,
    exact enough over the few km of a scenario)."""
    n, e, d = ned_m
    lat = lat0_deg + math.degrees(n / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - d


def closest_approach(a0, a1, b0, b1) -> float:
    """Smallest distance between two points moving linearly from a0->a1 and b0->b1
    over the same interval (so nothing is missed between control ticks)."""
    r0 = np.asarray(b0, float) - np.asarray(a0, float)
    dr = (np.asarray(b1, float) - np.asarray(a1, float)) - r0
    dd = float(dr @ dr)
    tau = 0.0 if dd == 0.0 else min(1.0, max(0.0, -float(r0 @ dr) / dd))
    return float(np.linalg.norm(r0 + tau * dr))
