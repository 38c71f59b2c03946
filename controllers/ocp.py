"""The NMPC's optimal control problem (section III), one formulation for all solvers.

    J = phi(s_N) + sum_{k<N} [ L(s_k, u_k) + G_k(s_k, u_k) ]          eq. (27), (30)
    phi = 1/2 l_N^T P l_N                                              eq. (28)
    L   = 1/2 l_k^T Q l_k + 1/2 u~_k^T R u~_k                          eq. (29)
    G_k = mu_u G^u + mu_los G^los + mu_obs sum_j J^obs_j               eq. (23)-(26)

with l = (l_lat, l_lon) the destination's LOS (reference 0: destination at
the principal point), u~ = [u_gam - g cos gam, u_psi] (erratum 3) and
s_{k+1} = s_k + dt f(s_k, u_k) (eq. 21). The gradient comes from the costate
recursion (eq. 33, 34, 36): lam_N = dphi/ds_N, lam_k = dH_k/ds_k,
dJ/du_k = dH_k/du_k.

Choices where the paper is silent (docs/design/paper.md):
- G^u is applied per input to Table II's asymmetric box:
  1/2 max(0, u - u_max)^2 + 1/2 max(0, u_min - u)^2.
- G^los is applied to l_lat and l_lon separately.
- mu_obs multiplies the threat once (eq. 30 would apply it twice with eq. 25).
- The obstacle's LOS magnitude |l_o| is its off-axis angle atan(rho / f),
  rho = sqrt(U^2 + V^2 + delta^2), delta = 1e-3 px keeping it smooth at 0.
- Gate (erratum 8): ``gate = 0`` is eq. (26) as written; ``gate = 1`` multiplies
  the threat by logistic ramps of width ``gate_width_rad`` / ``gate_width_m``
  centred on l_th and z_th, so the gradient feels the gate's edge.

Variants beyond the paper (off by default; docs/design/law-variants.md):
- ``threat = 1`` ("collision-course") adds mu_cc sum_j J^cc_j, a threat from each
  obstacle's predicted closest approach on straight lines (``_collision_course_threat``).
- ``los_ref_lat`` / ``los_ref_lon`` (rad) move the tracking and terminal terms' reference
  from the image centre to the flight-path marker ("flight-path"); visibility stays on the
  image itself.
- ``cam_rot``: the rotation from the design model's camera frame (optical axis along the
  velocity over ground, no roll: eq. 7) to the real camera's, row-major; the identity on the
  design model. The collision-course prediction needs the obstacle's motion in the frame
  its image point is measured in.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .compiled import compiled
from .design_model import OBJECT_SIZE, VEHICLE_SIZE, state_dynamics_into, state_dynamics_vjp_into

TERM_NAMES = ("tracking", "effort", "saturation", "visibility", "obstacle", "terminal", "collision_course")
N_TERMS = len(TERM_NAMES)
_RHO_SMOOTHING_PX = 1e-3


class OcpParams(NamedTuple):
    """Numbers of the OCP in SI units and radians (built from ``NmpcConfig``)."""

    horizon: int
    dt: float
    airspeed: float
    g: float
    focal: float
    q_lat: float
    q_lon: float
    p_lat: float
    p_lon: float
    r_gam: float
    r_psi: float
    mu_u: float
    mu_los: float
    mu_obs: float
    u_gam_min: float
    u_gam_max: float
    u_psi_max: float
    los_sat: float
    los_th: float
    depth_th: float
    eps: float
    depth_floor: float
    gate: int
    gate_width_rad: float
    gate_width_m: float
    threat: int = 0
    mu_cc: float = 0.0
    cc_miss_m: float = 1.0
    cc_lookahead_s: float = 1.0
    cc_ramp_s: float = 1.0
    los_ref_lat: float = 0.0
    los_ref_lon: float = 0.0
    cam_rot: tuple = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@compiled
def _box_penalty(x, lo, hi):
    """1/2 max(0, x - hi)^2 + 1/2 max(0, lo - x)^2 and its derivative."""
    if x > hi:
        return 0.5 * (x - hi) ** 2, x - hi
    if x < lo:
        return 0.5 * (lo - x) ** 2, x - lo
    return 0.0, 0.0


@compiled
def _logistic(x):
    if x >= 0.0:
        e = math.exp(-x)
        return 1.0 / (1.0 + e)
    e = math.exp(x)
    return e / (1.0 + e)


@compiled
def _obstacle_threat(U, V, Z, p):
    """Eq. (25)-(26) for one obstacle: threat and its partials in (U, V, Z)."""
    if p.depth_floor >= Z:
        return 0.0, 0.0, 0.0, 0.0
    rho = math.sqrt(U * U + V * V + _RHO_SMOOTHING_PX**2)
    l = math.atan(rho / p.focal)
    if p.gate == 0:
        if not (l < p.los_th and p.depth_th > Z):
            return 0.0, 0.0, 0.0, 0.0
        w, dw_dl, dw_dz = 1.0, 0.0, 0.0
    else:
        a = _logistic((p.los_th - l) / p.gate_width_rad)
        b = _logistic((p.depth_th - Z) / p.gate_width_m)
        w = a * b
        dw_dl = -a * (1.0 - a) / p.gate_width_rad * b
        dw_dz = -b * (1.0 - b) / p.gate_width_m * a
    inv = 1.0 / ((l + p.eps) * (Z + p.eps))
    threat = inv * w
    dthreat_dl = -inv / (l + p.eps) * w + inv * dw_dl
    dthreat_dz = -inv / (Z + p.eps) * w + inv * dw_dz
    dl_drho = p.focal / (p.focal * p.focal + rho * rho)
    return threat, dthreat_dl * dl_drho * U / rho, dthreat_dl * dl_drho * V / rho, dthreat_dz


_CC_MISS_SMOOTHING_M = 1.0  # keeps the miss distance's root smooth at a dead-centre hit
_CC_SPEED_FLOOR_M2PS2 = 1e-9  # |d|^2 below this: no relative motion, no approach


@compiled
def _collision_course_threat(gam, psi, U, V, Z, vn, ve, vd, p):
    """J^cc for one obstacle and its partials in (gam, psi, U, V, Z).

    In camera axes the obstacle is at P = (U Z/f, V Z/f, Z) and moves relative to the
    UAV at d = R (C(gam, psi) v_obj - V e_z), R the rotation ``cam_rot`` from the design
    model's camera frame to the real one. Both held straight (eq. 1 with u_psi = 0 beyond
    the horizon), the closest approach comes at t* = -P.d / |d|^2 with a miss distance
    m^2 = |P|^2 - (P.d)^2 / |d|^2, and

        J^cc = sigma(t* / tau) sigma((T - t*) / tau) max(0, 1 - m~ / R_miss)^2,
        m~ = sqrt(m^2 + delta^2) - delta,

    R_miss = ``cc_miss_m``, T = ``cc_lookahead_s``, tau = ``cc_ramp_s``, delta = 1 m: 1 on
    a dead-centre course inside the look-ahead, nothing for a predicted miss of R_miss or
    more (where the paper's law already passes wide, the variant adds nothing), fading as
    the encounter lies in the past or beyond T. It has no gate: inside eq. (26)'s gate it
    acts beside eq. (25), whose force pushes an obstacle out of the gate, not off a
    collision course. Continuously differentiable (the hinge is quadratic); its slope in
    m~ is 2/R_miss on a dead-centre course, so a collision course is pushed aside from the
    first look.
    """
    if p.depth_floor >= Z:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    f = p.focal
    sg, cg, sp, cp = math.sin(gam), math.cos(gam), math.sin(psi), math.cos(psi)
    # R C(gam, psi) v_obj and its partials: design_model.camera_axes' rows, then the rotation R
    # from the design model's camera frame to the real camera's (``cam_rot``, row-major)
    cv = (-sp * vn + cp * ve, sg * cp * vn + sg * sp * ve + cg * vd, cg * cp * vn + cg * sp * ve - sg * vd)
    cg_ = (0.0, cg * cp * vn + cg * sp * ve - sg * vd, -sg * cp * vn - sg * sp * ve - cg * vd)
    cq = (-cp * vn - sp * ve, -sg * sp * vn + sg * cp * ve, -cg * sp * vn + cg * cp * ve)
    R = p.cam_rot
    g0 = R[0] * cg_[0] + R[1] * cg_[1] + R[2] * cg_[2]
    g1 = R[3] * cg_[0] + R[4] * cg_[1] + R[5] * cg_[2]
    g2 = R[6] * cg_[0] + R[7] * cg_[1] + R[8] * cg_[2]
    q0 = R[0] * cq[0] + R[1] * cq[1] + R[2] * cq[2]
    q1 = R[3] * cq[0] + R[4] * cq[1] + R[5] * cq[2]
    q2 = R[6] * cq[0] + R[7] * cq[1] + R[8] * cq[2]
    # the UAV moves along the design frame's optical axis: R's third column in the real camera
    d0 = R[0] * cv[0] + R[1] * cv[1] + R[2] * cv[2] - p.airspeed * R[2]
    d1 = R[3] * cv[0] + R[4] * cv[1] + R[5] * cv[2] - p.airspeed * R[5]
    d2 = R[6] * cv[0] + R[7] * cv[1] + R[8] * cv[2] - p.airspeed * R[8]
    P0, P1, P2 = U * Z / f, V * Z / f, Z
    a = P0 * d0 + P1 * d1 + P2 * d2
    b = d0 * d0 + d1 * d1 + d2 * d2 + _CC_SPEED_FLOOR_M2PS2
    t_star = -a / b
    m2 = max(P0 * P0 + P1 * P1 + P2 * P2 - a * a / b, 0.0)
    rho = math.sqrt(m2 + _CC_MISS_SMOOTHING_M**2)
    short = max(0.0, 1.0 - (rho - _CC_MISS_SMOOTHING_M) / p.cc_miss_m)
    if short == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    phi = short * short
    s1 = _logistic(t_star / p.cc_ramp_s)
    s2 = _logistic((p.cc_lookahead_s - t_star) / p.cc_ramp_s)
    w = s1 * s2
    threat = w * phi
    A = -w * short / (p.cc_miss_m * rho)  # dJ/d(m^2)
    B = phi * (s1 * (1.0 - s1) * s2 - s1 * s2 * (1.0 - s2)) / p.cc_ramp_s  # dJ/dt*
    r = a / b
    # gradients in P and d of m^2 (2P - 2r d, -2r P + 2r^2 d) and of t* (-d/b, -P/b + 2r d/b)
    gP0 = A * (2.0 * P0 - 2.0 * r * d0) - B * d0 / b
    gP1 = A * (2.0 * P1 - 2.0 * r * d1) - B * d1 / b
    gP2 = A * (2.0 * P2 - 2.0 * r * d2) - B * d2 / b
    gd0 = A * (-2.0 * r * P0 + 2.0 * r * r * d0) + B * (-P0 + 2.0 * r * d0) / b
    gd1 = A * (-2.0 * r * P1 + 2.0 * r * r * d1) + B * (-P1 + 2.0 * r * d1) / b
    gd2 = A * (-2.0 * r * P2 + 2.0 * r * r * d2) + B * (-P2 + 2.0 * r * d2) / b
    d_gam = gd0 * g0 + gd1 * g1 + gd2 * g2
    d_psi = gd0 * q0 + gd1 * q1 + gd2 * q2
    d_U = gP0 * Z / f
    d_V = gP1 * Z / f
    d_Z = gP0 * U / f + gP1 * V / f + gP2
    return threat, d_gam, d_psi, d_U, d_V, d_Z


@compiled
def stage_cost(s, u, vel, p, terms, ds, du):
    """L + G_k at one stage; adds the terms into ``terms`` and the partials into ds, du."""
    f = p.focal
    Ud, Vd = s[VEHICLE_SIZE], s[VEHICLE_SIZE + 1]
    l_lat, l_lon = math.atan(Ud / f), math.atan(Vd / f)
    dlat_dU = f / (f * f + Ud * Ud)
    dlon_dV = f / (f * f + Vd * Vd)
    e_lat, e_lon = l_lat - p.los_ref_lat, l_lon - p.los_ref_lon  # tracking error from the reference

    terms[0] += 0.5 * (p.q_lat * e_lat**2 + p.q_lon * e_lon**2)
    ds[VEHICLE_SIZE] += p.q_lat * e_lat * dlat_dU
    ds[VEHICLE_SIZE + 1] += p.q_lon * e_lon * dlon_dV

    cg = math.cos(s[0])
    du_gam = u[0] - p.g * cg
    terms[1] += 0.5 * (p.r_gam * du_gam**2 + p.r_psi * u[1] ** 2)
    du[0] += p.r_gam * du_gam
    du[1] += p.r_psi * u[1]
    ds[0] += p.r_gam * du_gam * p.g * math.sin(s[0])

    g0, d0 = _box_penalty(u[0], p.u_gam_min, p.u_gam_max)
    g1, d1 = _box_penalty(u[1], -p.u_psi_max, p.u_psi_max)
    terms[2] += p.mu_u * (g0 + g1)
    du[0] += p.mu_u * d0
    du[1] += p.mu_u * d1

    v0, dv0 = _box_penalty(l_lat, -p.los_sat, p.los_sat)
    v1, dv1 = _box_penalty(l_lon, -p.los_sat, p.los_sat)
    terms[3] += p.mu_los * (v0 + v1)
    ds[VEHICLE_SIZE] += p.mu_los * dv0 * dlat_dU
    ds[VEHICLE_SIZE + 1] += p.mu_los * dv1 * dlon_dV

    n_obj = (s.shape[0] - VEHICLE_SIZE) // OBJECT_SIZE
    for j in range(1, n_obj):
        i = VEHICLE_SIZE + OBJECT_SIZE * j
        t, dU, dV, dZ = _obstacle_threat(s[i], s[i + 1], s[i + 2], p)
        terms[4] += p.mu_obs * t
        ds[i] += p.mu_obs * dU
        ds[i + 1] += p.mu_obs * dV
        ds[i + 2] += p.mu_obs * dZ
        if p.threat == 1:
            c, dg, dp, dU, dV, dZ = _collision_course_threat(
                s[0], s[1], s[i], s[i + 1], s[i + 2], vel[j, 0], vel[j, 1], vel[j, 2], p
            )
            terms[6] += p.mu_cc * c
            ds[0] += p.mu_cc * dg
            ds[1] += p.mu_cc * dp
            ds[i] += p.mu_cc * dU
            ds[i + 1] += p.mu_cc * dV
            ds[i + 2] += p.mu_cc * dZ


@compiled
def terminal_cost(s, p, terms, ds):
    """Eq. (28) on the destination's LOS at the end of the horizon (from the reference)."""
    f = p.focal
    Ud, Vd = s[VEHICLE_SIZE], s[VEHICLE_SIZE + 1]
    e_lat = math.atan(Ud / f) - p.los_ref_lat
    e_lon = math.atan(Vd / f) - p.los_ref_lon
    terms[5] += 0.5 * (p.p_lat * e_lat**2 + p.p_lon * e_lon**2)
    ds[VEHICLE_SIZE] += p.p_lat * e_lat * f / (f * f + Ud * Ud)
    ds[VEHICLE_SIZE + 1] += p.p_lon * e_lon * f / (f * f + Vd * Vd)


@compiled
def rollout(s0, U, vel, p):
    """Predicted states s_0 .. s_N under the input sequence U (N x 2), eq. (21)."""
    N = U.shape[0]
    n = s0.shape[0]
    S = np.empty((N + 1, n))
    f = np.empty(n)
    # element by element: an array assigned to a slice compiles numba's shape-mismatch message
    # (seconds of a first run's compile time, for an error that cannot happen here)
    for i in range(n):
        S[0, i] = s0[i]
    for k in range(N):
        state_dynamics_into(S[k], U[k], vel, p.airspeed, p.g, p.focal, p.depth_floor, f)
        for i in range(n):
            S[k + 1, i] = S[k, i] + p.dt * f[i]
    return S


@compiled
def cost_terms(s0, U, vel, p):
    """The cost J by named term (TERM_NAMES), without the gradient."""
    return _terms_along(rollout(s0, U, vel, p), U, vel, p)


@compiled
def _terms_along(S, U, vel, p):
    """The cost's terms along the predicted states S under the inputs U."""
    terms = np.zeros(N_TERMS)
    scratch_s = np.zeros(S.shape[1])
    scratch_u = np.zeros(2)
    for k in range(U.shape[0]):
        stage_cost(S[k], U[k], vel, p, terms, scratch_s, scratch_u)
    terminal_cost(S[-1], p, terms, scratch_s)
    return terms


@compiled
def report(s0, U, vel, p):
    """(cost terms, predicted states, their destination LOS angles, eq. 20) of a solution: one
    call, one rollout, for the result object."""
    S = rollout(s0, U, vel, p)
    los = np.empty((S.shape[0], 2))
    for k in range(S.shape[0]):
        los[k, 0] = math.atan(S[k, VEHICLE_SIZE] / p.focal)
        los[k, 1] = math.atan(S[k, VEHICLE_SIZE + 1] / p.focal)
    return _terms_along(S, U, vel, p), S, los


@compiled
def cost(s0, U, vel, p):
    return cost_terms(s0, U, vel, p).sum()


@compiled
def cost_and_gradient(s0, U, vel, p):
    """J and dJ/dU (N x 2) by the costate recursion, eq. (31)-(36)."""
    N, n = U.shape[0], s0.shape[0]
    S = rollout(s0, U, vel, p)
    terms = np.zeros(N_TERMS)
    lam = np.zeros(n)
    terminal_cost(S[N], p, terms, lam)  # eq. (33)
    grad = np.empty((N, 2))
    ds, du, vs, vu = np.empty(n), np.empty(2), np.empty(n), np.empty(2)
    for k in range(N - 1, -1, -1):
        ds[:] = 0.0
        du[:] = 0.0
        vs[:] = 0.0
        vu[:] = 0.0
        stage_cost(S[k], U[k], vel, p, terms, ds, du)
        state_dynamics_vjp_into(S[k], U[k], vel, lam, p.airspeed, p.g, p.focal, p.depth_floor, vs, vu)
        grad[k, 0] = du[0] + p.dt * vu[0]  # eq. (36)
        grad[k, 1] = du[1] + p.dt * vu[1]
        for i in range(n):  # eq. (34), with df_d/ds = I + dt df/ds
            lam[i] = ds[i] + lam[i] + p.dt * vs[i]
    return terms.sum(), grad
