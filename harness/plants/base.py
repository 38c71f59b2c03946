from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class PlantState:
    """The true state of the aircraft at ``time_s`` (SI, radians, NED)."""

    time_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    airspeed_mps: float
    gamma_rad: float
    psi_rad: float
    phi_rad: float
    theta_rad: float
    camera_axes_ned: np.ndarray  # rows: camera right, down, forward in NED
    heading_rad: float  # where the nose points; psi_rad is the course over ground
    extras: dict = field(default_factory=dict)  # plant-specific trace columns
    # where the aircraft passed over the last step, at the plant's own (sub)steps, both ends
    # included: the truth collision and arrival are judged on (None: the step's straight chord)
    path_time_s: np.ndarray | None = None  # (m + 1,)
    path_ned_m: np.ndarray | None = None  # (m + 1, 3)

    @property
    def finite(self) -> bool:
        return all(map(math.isfinite, self.position_ned_m.tolist())) and math.isfinite(self.gamma_rad)


class Plant(Protocol):
    """The truth the loop flies: ``reset`` to the scenario's start, ``step`` by one control tick."""

    def reset(self) -> PlantState: ...

    def step(self, u, dt: float) -> PlantState: ...

    def close(self) -> None: ...


def wind_ned_mps(scenario) -> np.ndarray:
    """Steady wind as a velocity (where it blows to) from speed and where it blows from; both
    plants fly this one (the explanations' wind triangle, verdict/wind.py, uses the same)."""
    d = math.radians(scenario.wind.direction_deg)
    return -scenario.wind.speed_mps * np.array([math.cos(d), math.sin(d), 0.0])


class EnvelopeExit(Exception):
    """The aircraft left its flight envelope (stall, upset, ground): the run ends as 'diverged'."""
