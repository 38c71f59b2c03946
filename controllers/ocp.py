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

Choices where the paper is silent (documented in the README):
- G^u is applied per input to Table II's asymmetric box:
  1/2 max(0, u - u_max)^2 + 1/2 max(0, u_min - u)^2.
- G^los is applied to l_lat and l_lon separately.
- mu_obs multiplies the threat once (eq. 30 would apply it twice with eq. 25).
- The obstacle's LOS magnitude |l_o| is its off-axis angle atan(rho / f),
  rho = sqrt(U^2 + V^2 + delta^2), delta = 1e-3 px keeping it smooth at 0.
- Gate (erratum 8): ``gate = 0`` is eq. (26) as written; ``gate = 1`` multiplies
  the threat by logistic ramps of width ``gate_width_rad`` / ``gate_width_m``
  centred on l_th and z_th, so the gradient feels the gate's edge.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .design_model import OBJECT_SIZE, VEHICLE_SIZE, state_dynamics_into, state_dynamics_vjp_into

TERM_NAMES = ("tracking", "effort", "saturation", "visibility", "obstacle", "terminal")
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


@njit(cache=True)
def _box_penalty(x, lo, hi):
    """1/2 max(0, x - hi)^2 + 1/2 max(0, lo - x)^2 and its derivative."""
    if x > hi:
        return 0.5 * (x - hi) ** 2, x - hi
    if x < lo:
        return 0.5 * (lo - x) ** 2, x - lo
    return 0.0, 0.0


@njit(cache=True)
def _logistic(x):
    if x >= 0.0:
        e = math.exp(-x)
        return 1.0 / (1.0 + e)
    e = math.exp(x)
    return e / (1.0 + e)


@njit(cache=True)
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


@njit(cache=True)
def stage_cost(s, u, p, terms, ds, du):
    """L + G_k at one stage; adds the terms into ``terms`` and the partials into ds, du."""
    f = p.focal
    Ud, Vd = s[VEHICLE_SIZE], s[VEHICLE_SIZE + 1]
    l_lat, l_lon = math.atan(Ud / f), math.atan(Vd / f)
    dlat_dU = f / (f * f + Ud * Ud)
    dlon_dV = f / (f * f + Vd * Vd)

    terms[0] += 0.5 * (p.q_lat * l_lat**2 + p.q_lon * l_lon**2)
    ds[VEHICLE_SIZE] += p.q_lat * l_lat * dlat_dU
    ds[VEHICLE_SIZE + 1] += p.q_lon * l_lon * dlon_dV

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


@njit(cache=True)
def terminal_cost(s, p, terms, ds):
    """Eq. (28) on the destination's LOS at the end of the horizon."""
    f = p.focal
    Ud, Vd = s[VEHICLE_SIZE], s[VEHICLE_SIZE + 1]
    l_lat, l_lon = math.atan(Ud / f), math.atan(Vd / f)
    terms[5] += 0.5 * (p.p_lat * l_lat**2 + p.p_lon * l_lon**2)
    ds[VEHICLE_SIZE] += p.p_lat * l_lat * f / (f * f + Ud * Ud)
    ds[VEHICLE_SIZE + 1] += p.p_lon * l_lon * f / (f * f + Vd * Vd)


@njit(cache=True)
def rollout(s0, U, vel, p):
    """Predicted states s_0 .. s_N under the input sequence U (N x 2), eq. (21)."""
    N = U.shape[0]
    S = np.empty((N + 1, s0.shape[0]))
    f = np.empty(s0.shape[0])
    S[0] = s0
    for k in range(N):
        state_dynamics_into(S[k], U[k], vel, p.airspeed, p.g, p.focal, p.depth_floor, f)
        S[k + 1] = S[k] + p.dt * f
    return S


@njit(cache=True)
def cost_terms(s0, U, vel, p):
    """The cost J by named term (TERM_NAMES), without the gradient."""
    S = rollout(s0, U, vel, p)
    terms = np.zeros(N_TERMS)
    scratch_s = np.zeros(s0.shape[0])
    scratch_u = np.zeros(2)
    for k in range(U.shape[0]):
        stage_cost(S[k], U[k], p, terms, scratch_s, scratch_u)
    terminal_cost(S[-1], p, terms, scratch_s)
    return terms


@njit(cache=True)
def report(s0, U, vel, p):
    """(cost terms, predicted states) of a solution: one call for the result object."""
    return cost_terms(s0, U, vel, p), rollout(s0, U, vel, p)


@njit(cache=True)
def cost(s0, U, vel, p):
    return cost_terms(s0, U, vel, p).sum()


@njit(cache=True)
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
        stage_cost(S[k], U[k], p, terms, ds, du)
        state_dynamics_vjp_into(S[k], U[k], vel, lam, p.airspeed, p.g, p.focal, p.depth_floor, vs, vu)
        grad[k, 0] = du[0] + p.dt * vu[0]  # eq. (36)
        grad[k, 1] = du[1] + p.dt * vu[1]
        for i in range(n):  # eq. (34), with df_d/ds = I + dt df/ds
            lam[i] = ds[i] + lam[i] + p.dt * vs[i]
    return terms.sum(), grad
