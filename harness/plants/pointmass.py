"""Point-mass truth: eq. (1) integrated with classic RK4 at ``substeps`` steps per tick."""

from __future__ import annotations

import math

import numpy as np

from controllers.design_model import GRAVITY_MPS2, vehicle_dynamics, vehicle_rk4

from ..geometry import body_to_ned, camera_axes_from_frd, camera_mount
from ..scenario import Scenario
from .base import PlantState


class PointMassPlant:
    name = "pointmass"

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._x = np.zeros(6)
        self._t = 0.0
        cam = scenario.camera
        self._mount = camera_mount(
            *(math.radians(a) for a in (cam.mount_pitch_deg, cam.mount_yaw_deg, cam.mount_roll_deg))
        )

    def reset(self) -> PlantState:
        uav = self.scenario.uav
        self._x = np.array(
            [
                uav.airspeed_mps,
                math.radians(uav.flight_path_deg),
                math.radians(uav.heading_deg),
                *uav.position_m,
            ]
        )
        self._t = 0.0
        return self.state()

    def step(self, u, dt: float) -> PlantState:
        self._x = vehicle_rk4(
            self._x, np.asarray(u, float), GRAVITY_MPS2, dt, self.scenario.pointmass.substeps
        )
        self._t += dt
        return self.state()

    def state(self) -> PlantState:
        V, gam, psi = self._x[:3]
        vel = vehicle_dynamics(self._x, np.array([GRAVITY_MPS2, 0.0]), GRAVITY_MPS2)[3:]
        return PlantState(
            time_s=self._t,
            position_ned_m=self._x[3:].copy(),
            velocity_ned_mps=vel,
            airspeed_mps=float(V),
            gamma_rad=float(gam),
            psi_rad=float(psi),
            phi_rad=0.0,
            theta_rad=float(gam),
            heading_rad=float(psi),
            # along the velocity (eq. 7), then the mount's misalignment
            camera_axes_ned=camera_axes_from_frd(body_to_ned(0.0, gam, psi), self._mount),
        )

    def close(self) -> None:
        pass
