"""The wind triangle, for the explanations: what a steady wind allows before any guidance
law is involved (the crab a track needs, the ground speed along it, the crosswind at which
a body-fixed camera can no longer hold a destination the track points at)."""

from __future__ import annotations

import math

import numpy as np


def wind_to_ned(speed_mps: float, from_deg: float) -> np.ndarray:
    """The wind's velocity (where it blows to) in the horizontal NED plane."""
    to = math.radians(from_deg + 180.0)
    return speed_mps * np.array([math.cos(to), math.sin(to)])


def along_and_cross(wind_ne: np.ndarray, track_ne: np.ndarray) -> tuple[float, float]:
    """The wind's components along a horizontal track and across it (right positive)."""
    t = np.asarray(track_ne, float)[:2]
    t = t / np.linalg.norm(t)
    along = float(wind_ne @ t)
    cross = float(wind_ne[1] * t[0] - wind_ne[0] * t[1])
    return along, cross


def crosswind_limit_mps(airspeed_mps: float, angle_deg: float) -> float:
    """The crosswind whose crab puts the track angle_deg off the nose: where a destination
    the track points at stands that far from a body-fixed camera's centre."""
    return airspeed_mps * math.sin(math.radians(angle_deg))


def ground_speed_along_mps(airspeed_mps: float, along_mps: float, cross_mps: float) -> float:
    """Ground speed along a straight track (eq. of the wind triangle); 0 if it cannot be held."""
    if abs(cross_mps) >= airspeed_mps:
        return 0.0
    return max(0.0, along_mps + math.sqrt(airspeed_mps**2 - cross_mps**2))
