"""Point-mass truth: eq. (1) integrated with classic RK4 at ``substeps`` steps per tick (more
on a long tick: none is longer than 0.05 s); each step's positions are its path.

Eq. (1) is flight through the air mass: V, gamma and psi are relative to the air, and its
position is the one the aircraft would reach in still air. A steady wind carries the air mass,
so the ground position adds the wind's drift, wind * t, and the velocity over ground is the
air-relative velocity plus the wind (the wind triangle). The nose (and the camera) points along
the air-relative velocity; the state reports the flight path and course over ground, as the
JSBSim plant does. Turbulence is not modelled (the harness refuses its keys on this plant)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controllers.design_model import GRAVITY_MPS2, vehicle_dynamics, vehicle_rk4
from harness.config.scenario import Scenario
from harness.plants.base import PlantState, wind_ned_mps
from harness.sim.geometry import camera_axes_of, camera_mount

MAX_SUBSTEP_S = 0.05  # the longest RK4 step (a 20 Hz tick; the default flies 4 of 12.5 ms)


def over_ground(airspeed_mps: float, gamma_rad: float, psi_rad: float, wind_ned: np.ndarray):
    """(flight path, course) over ground: the air-relative angles plus the angles through which
    the wind turns the velocity, horizontally and then vertically. Written so that calm air gives
    the air-relative angles back exactly, also past 90 deg of flight path."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    h_air, climb_air = airspeed_mps * math.cos(gamma_rad), airspeed_mps * math.sin(gamma_rad)
    along, cross = wind_ned[0] * c + wind_ned[1] * s, wind_ned[1] * c - wind_ned[0] * s  # nose axes
    turn_right = math.atan2(h_air * cross, h_air * (h_air + along))
    h_ground = math.copysign(math.hypot(h_air + along, cross), h_air)  # along the course, signed like h_air
    climb_ground = climb_air - wind_ned[2]
    turn_up = math.atan2(
        h_air * climb_ground - climb_air * h_ground, h_air * h_ground + climb_air * climb_ground
    )
    return gamma_rad + turn_up, psi_rad + turn_right


@njit(cache=True)
def integrate_tick(x, u, g, t0_s, dt_s, n, wind_ned):
    """One tick of eq. (1) from ``x`` at ``t0_s``: ``n`` RK4 steps of dt_s / n, u held. Returns
    the state at the end, the steps' times (both ends; the last exactly t0_s + dt_s) and the
    ground positions there (the air-mass position plus the wind's drift). One compiled call: with
    the steps looped in Python a tick took 38 us, so 24 us (timed alone)."""
    h = dt_s / n
    times = np.empty(n + 1)
    for i in range(n + 1):
        times[i] = t0_s + h * i
    times[n] = t0_s + dt_s
    path = np.empty((n + 1, 3))
    for i in range(n + 1):
        if i > 0:
            x = vehicle_rk4(x, u, g, h, 1)
        for j in range(3):
            path[i, j] = x[3 + j] + times[i] * wind_ned[j]
    return x, times, path


_LEVEL_FLIGHT = np.array([GRAVITY_MPS2, 0.0])


@njit(cache=True)
def state_vectors(x, time_s, wind_ned, mount):
    """(ground position, velocity over ground, camera axes) of eq. (1)'s state ``x`` at
    ``time_s``, in one compiled call (a tick's handful of small numpy calls cost more than their
    arithmetic): the air-mass position plus the wind's drift; the air-relative velocity plus the
    wind; the camera along the air-relative velocity, then the mount (``camera_axes_of``)."""
    air_velocity = vehicle_dynamics(x, _LEVEL_FLIGHT, GRAVITY_MPS2)[3:]
    position, velocity = np.empty(3), np.empty(3)
    for j in range(3):  # element by element: array expressions cost numba seconds to compile
        position[j] = x[3 + j] + wind_ned[j] * time_s
        velocity[j] = air_velocity[j] + wind_ned[j]
    axes = camera_axes_of(0.0, x[1], x[2], mount)  # along the air-relative velocity, no bank
    return position, velocity, axes


class PointMassPlant:
    name = "pointmass"

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._x = np.zeros(6)  # eq. (1)'s state: V, gamma, psi (air-relative), position in the air mass
        self._t = 0.0
        self._wind = wind_ned_mps(scenario)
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

    def substeps(self, dt: float) -> int:
        """RK4 steps over a tick: ``pointmass.substeps``, more where a tick is long, so that no
        step exceeds MAX_SUBSTEP_S (the path between two of them is then straight to a small
        fraction of a millimetre: the verdict judges collision and arrival on it)."""
        return max(self.scenario.pointmass.substeps, math.ceil(dt / MAX_SUBSTEP_S - 1e-9))

    def step(self, u, dt: float) -> PlantState:
        u = np.asarray(u, float)
        self._x, times, path = integrate_tick(
            self._x, u, GRAVITY_MPS2, self._t, float(dt), self.substeps(dt), self._wind
        )
        self._t = float(times[-1])
        return self.state(times, path)

    def state(self, path_time_s=None, path_ned_m=None) -> PlantState:
        V, gam, psi = self._x[:3].tolist()
        position, velocity, camera_axes = state_vectors(self._x, self._t, self._wind, self._mount)
        gamma_ground, course = over_ground(V, gam, psi, self._wind)
        return PlantState(
            time_s=self._t,
            position_ned_m=position,
            velocity_ned_mps=velocity,
            airspeed_mps=V,
            gamma_rad=gamma_ground,
            psi_rad=course,
            phi_rad=0.0,
            theta_rad=gam,
            heading_rad=psi,
            # along the air-relative velocity (eq. 7), then the mount's misalignment
            camera_axes_ned=camera_axes,
            path_time_s=path_time_s,
            path_ned_m=path_ned_m,
        )

    def close(self) -> None:
        pass
