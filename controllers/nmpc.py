"""IBVS-NMPC of section III: scene -> OCP (ocp.py) -> solver (solvers.py) -> input."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .config_types import Pair
from .design_model import GRAVITY_MPS2, OBJECT_SIZE, VEHICLE_SIZE
from .ocp import TERM_NAMES, OcpParams, report
from .solvers import (
    NONFINITE,
    STATUS_NAMES,
    bfgs,
    gradient_descent,
    shift_inverse_hessian,
    warm_started_bfgs,
)
from .types import ControlResult, ImageObject, Scene, VehicleState


class NmpcConfig(BaseModel):
    """The scenario's ``[nmpc]`` section. Defaults: Table II; weights: our tuning (docs/design/paper.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    horizon: int = Field(20, ge=1, le=400, description="N, Table II")
    dt_s: float = Field(0.05, gt=0.0, le=1.0, description="Delta tau, Table II")
    q: Pair = Field((5.0, 5.0), description="stage LOS weights [lat, lon], 1/rad^2")
    p: Pair = Field((50.0, 50.0), description="terminal LOS weights [lat, lon], 1/rad^2")
    r: Pair = Field((1.0, 1.0), description="input weights on [u_gam - g cos gam, u_psi], s^4/m^2")
    mu_u: float = Field(1000.0, ge=0.0, description="input saturation weight, eq. (23)")
    mu_los: float = Field(100.0, ge=0.0, description="visibility weight, eq. (24)")
    mu_obs: float = Field(3.0, ge=0.0, description="obstacle threat weight, eq. (25)")
    epsilon: float = Field(0.01, gt=0.0, description="singularity guard of eq. (25)")
    u_gamma_min_mps2: float = Field(9.61, description="Table II")
    u_gamma_max_mps2: float = Field(10.1, description="Table II")
    u_psi_max_mps2: float = Field(0.2, gt=0.0, description="Table II, symmetric")
    los_sat_deg: float = Field(10.0, gt=0.0, lt=90.0, description="l_sat, Table II")
    los_threshold_deg: float = Field(20.0, gt=0.0, lt=90.0, description="l_th, eq. (26)")
    depth_threshold_m: float = Field(200.0, gt=0.0, description="z_th, eq. (26)")
    gate: Literal["paper", "smooth"] = Field("paper", description="eq. (26) or its smoothed form")
    gate_width_deg: float = Field(2.0, gt=0.0, description="smooth gate's ramp in LOS")
    gate_width_m: float = Field(10.0, gt=0.0, description="smooth gate's ramp in depth")
    depth_floor_m: float = Field(1.0, gt=0.0, description="closer objects have passed the camera")
    threat: Literal["paper", "collision-course"] = Field(
        "paper",
        description="eq. (25)-(26) alone, or also the predicted closest approach of every tracked obstacle",
    )
    los_reference: Literal["image", "flight-path", "terminal"] = Field(
        "image",
        description="tracking reference: the image centre (paper), the flight-path marker, or the "
        "image centre far from the destination and the marker near it",
    )
    terminal_range_m: float = Field(
        200.0, gt=0.0, description="terminal: the marker takes over inside this depth of the destination"
    )
    terminal_ramp_m: float = Field(50.0, gt=0.0, description="terminal: over this much depth")
    collision_course_weight: float = Field(1.0, ge=0.0, description="mu_cc, collision-course threat")
    collision_course_miss_m: float = Field(
        10.0, gt=0.0, description="R: predicted misses closer than this count"
    )
    collision_course_lookahead_s: float = Field(
        30.0, gt=0.0, description="T: how far ahead closest approaches count"
    )
    collision_course_ramp_s: float = Field(2.0, gt=0.0, description="tau: the look-ahead window's soft edges")
    gravity_mps2: float = Field(GRAVITY_MPS2, description="g of eq. (1), m/s^2")
    speed_offset_mps: float = Field(0.0, ge=-4.0, le=10.0, description="model mismatch: V assumed + this")
    speed: Literal["measured", "design"] = Field(
        "measured", description="eq. (1)'s V: the navigation's speed at each solve, or the design airspeed"
    )
    solver: Literal["bfgs", "gd"] = Field(
        "bfgs", description="quasi-Newton (BFGS) on the paper's cost, or the paper's gradient descent"
    )
    max_iterations: int = Field(100, ge=1, description="solver iterations per solve, at most")
    gradient_tol: float = Field(1e-8, gt=0.0, description="stop at |dJ/dU| below this")
    initial_step: float = Field(1.0, gt=0.0, description="gd: the line search's first step")
    armijo_c: float = Field(
        1e-4, gt=0.0, lt=1.0, description="the line search's sufficient-decrease constant"
    )

    def ocp_params(self, airspeed_mps: float, focal_px: float) -> OcpParams:
        return OcpParams(
            horizon=self.horizon,
            dt=self.dt_s,
            airspeed=airspeed_mps,
            g=self.gravity_mps2,
            focal=focal_px,
            q_lat=self.q[0],
            q_lon=self.q[1],
            p_lat=self.p[0],
            p_lon=self.p[1],
            r_gam=self.r[0],
            r_psi=self.r[1],
            mu_u=self.mu_u,
            mu_los=self.mu_los,
            mu_obs=self.mu_obs,
            u_gam_min=self.u_gamma_min_mps2,
            u_gam_max=self.u_gamma_max_mps2,
            u_psi_max=self.u_psi_max_mps2,
            los_sat=math.radians(self.los_sat_deg),
            los_th=math.radians(self.los_threshold_deg),
            depth_th=self.depth_threshold_m,
            eps=self.epsilon,
            depth_floor=self.depth_floor_m,
            gate=int(self.gate == "smooth"),
            gate_width_rad=math.radians(self.gate_width_deg),
            gate_width_m=self.gate_width_m,
            threat=int(self.threat == "collision-course"),
            mu_cc=self.collision_course_weight,
            cc_miss_m=self.collision_course_miss_m,
            cc_lookahead_s=self.collision_course_lookahead_s,
            cc_ramp_s=self.collision_course_ramp_s,
        )


# initial_state lays the OCP's state out as design_model does: (gamma, psi), then (U, V, Z) per object
assert (VEHICLE_SIZE, OBJECT_SIZE) == (2, 3)


def initial_state(vehicle: VehicleState, scene: Scene, depth_floor_m: float):
    """NMPC state s0 and object velocities from the scene; obstacles behind the depth floor drop out."""
    objects = [scene.destination] + [o for o in scene.obstacles if o.depth_m > depth_floor_m]
    state = [vehicle.gamma_rad, vehicle.psi_rad]
    for obj in objects:
        state += (obj.u_px, obj.v_px, obj.depth_m)
    # the destination is static
    vel = np.array([(0.0, 0.0, 0.0)] + [tuple(obj.velocity_ned_mps) for obj in objects[1:]], float)
    return np.array(state, float), vel


_NO_HESSIAN = np.zeros((0, 0))
_AIRSPEED = OcpParams._fields.index("airspeed")
_OBSTACLE_TERM = TERM_NAMES.index("obstacle")


@dataclass(frozen=True)
class NmpcMemory:
    """What the NMPC carries from one solve to the next: its input sequence and,
    with BFGS, its inverse-Hessian approximation."""

    inputs: np.ndarray
    inverse_hessian: np.ndarray | None = None


class Nmpc:
    """The paper's controller. ``solve`` is pure: the warm start travels in ``memory``."""

    name = "nmpc"

    def __init__(self, config: NmpcConfig, airspeed_mps: float, focal_px: float):
        self.config = config
        self.params = config.ocp_params(airspeed_mps, focal_px)
        self._lower = (float(config.u_gamma_min_mps2), -float(config.u_psi_max_mps2))
        self._upper = (float(config.u_gamma_max_mps2), float(config.u_psi_max_mps2))
        self._lower_array, self._upper_array = np.array(self._lower), np.array(self._upper)

    def warm_up(self) -> None:
        """Load the compiled solver, cold (no memory) and warm-started (memory, and with BFGS
        an inverse Hessian), on a representative problem: the destination ahead and an obstacle
        in view, in level flight. ``solve`` is pure, so this changes no later result; it only
        keeps the compilation out of the first timed solves."""
        vehicle = VehicleState(self.params.airspeed, 0.0, 0.0, (0.0, 0.0, -70.0))
        scene = Scene(
            ImageObject("destination", 10.0, -5.0, 500.0),
            (ImageObject("obstacle", -20.0, 10.0, 150.0, (1.0, 0.0, 0.0)),),
        )
        self.solve(vehicle, scene, self.solve(vehicle, scene, None).memory)

    def initial_memory(self):
        return None

    def warm_start(self, vehicle: VehicleState, memory: NmpcMemory | None):
        """(U0, H0): the previous solution and inverse Hessian shifted by one stage, or
        level flight and no Hessian on the first call."""
        N = self.config.horizon
        if memory is None:
            U0 = np.empty((N, 2))
            U0[:, 0] = self.config.gravity_mps2 * math.cos(vehicle.gamma_rad)
            U0[:, 1] = 0.0
            return U0, None
        U0 = np.empty_like(memory.inputs)
        U0[:-1], U0[-1] = memory.inputs[1:], memory.inputs[-1]
        H0 = None if memory.inverse_hessian is None else shift_inverse_hessian(memory.inverse_hessian)
        return U0, H0

    def optimize(self, s0, U0, H0, vel, p):
        """(U, J, iterations, gradient norm, status code, inverse Hessian or None) of the
        configured solver; ``H0`` warm-starts BFGS (None: a scaled identity)."""
        cfg = self.config
        if cfg.solver == "bfgs":
            H0 = _NO_HESSIAN if H0 is None else H0
            return bfgs(s0, U0, vel, p, H0, cfg.max_iterations, cfg.gradient_tol, cfg.armijo_c)
        out = gradient_descent(
            s0, U0, vel, p, cfg.max_iterations, cfg.gradient_tol, cfg.initial_step, cfg.armijo_c
        )
        return (*out, None)

    def marker_weight(self, scene: Scene) -> float:
        """How much of the flight-path marker the LOS reference takes: 0 the image centre (the
        paper), 1 the marker; ``terminal`` goes from 0 to 1 as the destination comes within
        ``terminal_range_m``, over ``terminal_ramp_m``."""
        cfg = self.config
        if cfg.los_reference != "terminal":
            return float(cfg.los_reference == "flight-path")
        return min(1.0, max(0.0, (cfg.terminal_range_m - scene.destination.depth_m) / cfg.terminal_ramp_m))

    def params_for(self, vehicle: VehicleState, scene: Scene) -> OcpParams:
        """The OCP's numbers for this solve: eq. (1)'s V from the navigation when so configured;
        with a variant on, the velocity's direction in the image (the flight-path marker)."""
        cfg, p = self.config, self.params
        if cfg.speed == "measured" or cfg.speed_offset_mps != 0.0:
            base = vehicle.speed_mps if cfg.speed == "measured" else p.airspeed
            # _replace's keyword handling costs more than the solve's other set-up (every tick)
            p = OcpParams._make((*p[:_AIRSPEED], base + cfg.speed_offset_mps, *p[_AIRSPEED + 1 :]))
        if cfg.threat == "paper" and cfg.los_reference == "image":
            return p
        p = p._replace(cam_rot=tuple(map(float, vehicle.camera_from_design)))
        weight = self.marker_weight(scene)
        if weight > 0.0:  # the marker's LOS, eq. (20)'s angles
            ex, ey, ez = vehicle.flight_path_direction
            p = p._replace(los_ref_lat=weight * math.atan2(ex, ez), los_ref_lon=weight * math.atan2(ey, ez))
        return p

    def solve(self, vehicle: VehicleState, scene: Scene, memory=None) -> ControlResult:
        t_start = time.perf_counter()
        cfg, p = self.config, self.params_for(vehicle, scene)
        s0, vel = initial_state(vehicle, scene, cfg.depth_floor_m)
        if cfg.solver == "bfgs":  # warm start, solve, clip and report in one compiled call
            U_prev, H_prev, warm = self.bfgs_start(vehicle, memory)
            solved = warm_started_bfgs(
                s0, U_prev, H_prev, warm, vel, p, *self.bfgs_settings, *self.input_bounds
            )
            return self.bfgs_result(t_start, vehicle, s0, vel, p, solved)
        U, _, iterations, gnorm, status, H = self.optimize(s0, *self.warm_start(vehicle, memory), vel, p)
        return self._checked_result(t_start, vehicle, s0, vel, p, U, iterations, gnorm, status, H)

    @property
    def bfgs_settings(self) -> tuple[int, float, float]:
        """``warm_started_bfgs``'s iteration limit, gradient tolerance and Armijo constant."""
        cfg = self.config
        return cfg.max_iterations, cfg.gradient_tol, cfg.armijo_c

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the issued input [u_gamma, u_psi], m/s^2."""
        return self._lower_array, self._upper_array

    def bfgs_start(self, vehicle: VehicleState, memory: NmpcMemory | None):
        """``warm_started_bfgs``'s (U_prev, H_prev, shift): the memory's inputs and inverse
        Hessian to shift, or level flight and none on the first call."""
        warm = memory is not None
        U_prev = memory.inputs if warm else self.warm_start(vehicle, None)[0]
        H_prev = memory.inverse_hessian if warm and memory.inverse_hessian is not None else _NO_HESSIAN
        return U_prev, H_prev, warm

    def bfgs_result(self, t_start, vehicle, s0, vel, p, solved) -> ControlResult:
        """The result of ``warm_started_bfgs``'s outputs ``solved`` on (s0, vel, p); where the
        solution is not finite, the fallback (level flight, status ``nonfinite``)."""
        U, iterations, gnorm, status, H, u_requested, u, terms, S, los, finite = solved
        if finite:
            return self._result(t_start, U, iterations, gnorm, status, H, u_requested, u, terms, S, los)
        return self._checked_result(t_start, vehicle, s0, vel, p, U, iterations, gnorm, status, H)

    def _checked_result(self, t_start, vehicle, s0, vel, p, U, iterations, gnorm, status, H) -> ControlResult:
        """The result of a solution ``U``: where it is not finite, level flight instead."""
        if status == NONFINITE or not math.isfinite(float(U.sum())):  # a NaN or inf anywhere
            U, H = self.warm_start(vehicle, None)
            status = NONFINITE
        u_requested = U[0].copy()
        u = np.array(
            [min(max(r, lo), hi) for r, lo, hi in zip(u_requested.tolist(), self._lower, self._upper)]
        )
        terms, S, los = report(s0, U, vel, p)
        return self._result(t_start, U, iterations, gnorm, status, H, u_requested, u, terms, S, los)

    def _result(self, t_start, U, iterations, gnorm, status, H, u_requested, u, terms, S, los):
        """The result object; ``solve_time_s`` from ``t_start`` to now, the solution's report
        included (with BFGS it is computed in the same compiled call)."""
        terms = terms.tolist()
        return ControlResult(
            u=u,
            u_requested=u_requested,
            clipped=bool(u[0] != u_requested[0] or u[1] != u_requested[1]),
            status=STATUS_NAMES[status],
            solve_time_s=time.perf_counter() - t_start,
            iterations=int(iterations),
            gradient_norm=float(gnorm),
            cost_terms=dict(zip(TERM_NAMES, terms)),
            predicted_states=S,
            predicted_features=los,
            threat=terms[_OBSTACLE_TERM],
            memory=NmpcMemory(U, H),
        )
