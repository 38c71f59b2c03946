"""The classic baseline of section IV: PID on the destination's LOS plus a
reactive avoidance term, on the same measurements, rate and limits as the NMPC.

    u_psi = PID(l_lat) - w_avoid * s_x |U_o| / rho_o
    u_gam = g cos(gam) - PID(l_lon) + w_avoid * s_y |V_o| / rho_o

The avoidance weight is nonzero only while an obstacle is inside the gate of
eq. (26) and grows as it nears, in depth and towards the image centre:
w_avoid = k_avoid (z_th - z) / z (l_th - |l_o|) / l_th. It pushes
the obstacle's image point outward (an obstacle right of centre turns the
UAV left, one below makes it climb). The side is chosen when the obstacle
enters the gate and kept until it leaves, so an image point that crosses the
centre does not flip the command (a sign law there chatters between the
limits). The derivative acts on the measured LOS,
low-pass filtered; the integrators stop while the output saturates in the
direction of the error (conditional integration) or an obstacle is avoided.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .config_types import Pair
from .nmpc import NmpcConfig
from .types import ControlResult, Scene, VehicleState


class PidConfig(BaseModel):
    """The scenario's ``[pid]`` section; gains per axis [lateral, longitudinal]."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    kp: Pair = Field((1.5, 1.5), description="m/s^2 per rad of LOS")
    ki: Pair = Field((0.02, 0.02), description="m/s^2 per rad s")
    kd: Pair = Field((1.0, 1.0), description="m/s^2 per rad/s")
    derivative_tau_s: float = Field(0.2, gt=0.0, description="low-pass on the derivative")
    integrator_limit: Pair = Field((0.1, 0.1), description="|I term| cap, m/s^2")
    k_avoid: float = Field(0.4, ge=0.0, description="avoidance gain, m/s^2")


@dataclass(frozen=True)
class PidMemory:
    integral: tuple[float, float] = (0.0, 0.0)
    previous_los: tuple[float, float] | None = None
    derivative: tuple[float, float] = (0.0, 0.0)
    avoid_sides: tuple[tuple[str, float, float], ...] = ()  # (obstacle, s_x, s_y) in the gate


class Pid:
    """PID + reactive avoidance; ``solve`` is pure, the integrators travel in ``memory``.
    Nothing compiled: no ``warm_up``."""

    name = "pid"

    def __init__(self, config: PidConfig, limits: NmpcConfig, focal_px: float, dt_s: float):
        self.config, self.limits, self.focal_px, self.dt_s = config, limits, focal_px, dt_s
        self._lo = np.array([limits.u_gamma_min_mps2, -limits.u_psi_max_mps2])
        self._hi = np.array([limits.u_gamma_max_mps2, limits.u_psi_max_mps2])

    def initial_memory(self) -> PidMemory:
        return PidMemory()

    def avoidance(self, scene: Scene, sides: dict[str, tuple[float, float]]):
        """(du_gam, du_psi, total weight, sides) of the reactive term over obstacles in the gate."""
        l_th = math.radians(self.limits.los_threshold_deg)
        z_th = self.limits.depth_threshold_m
        du_gam = du_psi = total = 0.0
        kept = {}
        for obs in scene.obstacles:
            rho = math.hypot(obs.u_px, obs.v_px)
            off_axis = math.atan(rho / self.focal_px)
            if not (off_axis < l_th and 0.0 < obs.depth_m < z_th):
                continue
            # on entry, the side the image point is on; dead ahead: right and up
            sx, sy = sides.get(
                obs.name, (math.copysign(1.0, obs.u_px or 1.0), math.copysign(1.0, obs.v_px or 1.0))
            )
            kept[obs.name] = (sx, sy)
            # zero on the gate's edge, so the command does not jump as it is crossed
            w = self.config.k_avoid * (z_th - obs.depth_m) / max(obs.depth_m, 1.0) * (l_th - off_axis) / l_th
            dx, dy = (abs(obs.u_px) / rho, abs(obs.v_px) / rho) if rho > 1e-9 else (1.0, 1.0)
            du_psi -= w * sx * dx
            du_gam += w * sy * dy
            total += w
        return du_gam, du_psi, total, kept

    def solve(self, vehicle: VehicleState, scene: Scene, memory: PidMemory | None = None) -> ControlResult:
        t_start = time.perf_counter()
        cfg, dt = self.config, self.dt_s
        memory = memory or PidMemory()
        dest = scene.destination
        los = (math.atan(dest.u_px / self.focal_px), math.atan(dest.v_px / self.focal_px))
        prev = memory.previous_los or los
        alpha = dt / (cfg.derivative_tau_s + dt)
        deriv = tuple(
            (1 - alpha) * d + alpha * (l - lp) / dt for d, l, lp in zip(memory.derivative, los, prev)
        )
        sides = {name: (sx, sy) for name, sx, sy in memory.avoid_sides}
        du_gam_avoid, du_psi_avoid, threat, sides = self.avoidance(scene, sides)

        pid = [cfg.kp[i] * los[i] + memory.integral[i] + cfg.kd[i] * deriv[i] for i in range(2)]
        trim = self.limits.gravity_mps2 * math.cos(vehicle.gamma_rad)
        u_requested = np.array([trim - pid[1] + du_gam_avoid, pid[0] + du_psi_avoid])
        u = np.clip(u_requested, self._lo, self._hi)

        # conditional integration: hold while saturated toward the error or avoiding
        integral = list(memory.integral)
        pushing = (
            u_requested[1] != u[1] and np.sign(u_requested[1] - u[1]) == np.sign(los[0]),
            u_requested[0] != u[0] and np.sign(u[0] - u_requested[0]) == np.sign(los[1]),
        )
        for i in range(2):
            if threat == 0.0 and not pushing[i]:
                limit = cfg.integrator_limit[i]
                integral[i] = float(np.clip(integral[i] + cfg.ki[i] * los[i] * dt, -limit, limit))
        return ControlResult(
            u=u,
            u_requested=u_requested,
            clipped=bool(np.any(u != u_requested)),
            status="ok",
            solve_time_s=time.perf_counter() - t_start,
            threat=threat,
            memory=PidMemory(tuple(integral), los, deriv, tuple((n, *sd) for n, sd in sides.items())),
        )
