"""What a controller sees and what it returns. Immutable; shapes never depend on input."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class VehicleState:
    """The navigation solution the guidance uses (eq. 1's state)."""

    airspeed_mps: float
    gamma_rad: float  # flight-path angle of the velocity over ground
    psi_rad: float  # its course
    position_ned_m: tuple[float, float, float]
    ground_speed_mps: float | None = None  # None: no wind, the airspeed
    # The rotation (row-major) from the design model's camera frame (optical axis along the
    # velocity over ground, no roll: eq. 7) to the real camera's; the identity on the design
    # model. Its third column is the velocity's direction in the image: the flight-path marker.
    camera_from_design: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    @property
    def flight_path_direction(self) -> tuple[float, float, float]:
        """Unit velocity over ground in camera axes (x right, y down, z forward)."""
        R = self.camera_from_design
        return R[2], R[5], R[8]

    @property
    def speed_mps(self) -> float:
        """The speed of the camera through the scene: eq. (1)'s V."""
        return self.airspeed_mps if self.ground_speed_mps is None else self.ground_speed_mps


@dataclass(frozen=True)
class ImageObject:
    """One object as the sensors report it: image point, depth, estimated motion.

    ``depth_m`` is the camera-frame depth Z_c. ``visible`` is False when the
    image point is predicted from a track rather than measured this frame.
    """

    name: str
    u_px: float
    v_px: float
    depth_m: float
    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    visible: bool = True


@dataclass(frozen=True)
class Scene:
    destination: ImageObject
    obstacles: tuple[ImageObject, ...] = ()


@dataclass(frozen=True)
class ControlResult:
    """One controller call. ``u`` is what is issued: [u_gamma, u_psi] in m/s^2.

    ``memory`` is everything the controller carries to its next call (warm
    start, integrators); the caller hands it back, nothing is kept inside.
    """

    u: np.ndarray
    u_requested: np.ndarray
    clipped: bool
    status: str
    solve_time_s: float
    iterations: int = 0
    gradient_norm: float = 0.0
    cost_terms: dict[str, float] = field(default_factory=dict)
    predicted_states: np.ndarray | None = None
    predicted_features: np.ndarray | None = None
    threat: float = 0.0
    memory: Any = None

    @property
    def cost(self) -> float:
        return float(sum(self.cost_terms.values()))
