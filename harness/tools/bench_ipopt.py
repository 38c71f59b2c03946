"""The NMPC's OCP in CasADi, solved by IPOPT: the reference of ``harness bench``.

The same cost and the same Euler discretisation as ``controllers/ocp.py``,
written again symbolically so that IPOPT gets exact second derivatives; a
test evaluates both on the bank and requires them to agree (so the two cannot
drift apart). Needs the ``bench`` extra (casadi).
"""

from __future__ import annotations

import time

import numpy as np

from controllers.ocp import OcpParams

_RHO_SMOOTHING_PX = 1e-3  # as in ocp.py


def _box(ca, x, lo, hi):
    return 0.5 * ca.fmax(0, x - hi) ** 2 + 0.5 * ca.fmax(0, lo - x) ** 2


def _dynamics(ca, s, u, vel, V, p: OcpParams, n_obj):
    gam, psi = s[0], s[1]
    sg, cg, sp, cp = ca.sin(gam), ca.cos(gam), ca.sin(psi), ca.cos(psi)
    wx = (u[0] - p.g * cg) / V
    wy = u[1] / V
    wz = -u[1] * sg / (V * cg)
    out = [wx, u[1] / (V * cg)]
    f = p.focal
    for j in range(n_obj):
        U, Vs, Z = s[2 + 3 * j], s[3 + 3 * j], s[4 + 3 * j]
        vn, ve, vd = vel[3 * j], vel[3 * j + 1], vel[3 * j + 2]
        tx = sp * vn - cp * ve
        ty = -(sg * cp * vn + sg * sp * ve + cg * vd)
        tz = V - (cg * cp * vn + cg * sp * ve - sg * vd)
        du = (-f * tx + U * tz) / Z + U * Vs / f * wx - (f + U * U / f) * wy + Vs * wz
        dv = (-f * ty + Vs * tz) / Z + (f + Vs * Vs / f) * wx - U * Vs / f * wy - U * wz
        dz = Z * (U * wy - Vs * wx) / f - tz
        live = p.depth_floor < Z
        out += [ca.if_else(live, du, 0), ca.if_else(live, dv, 0), ca.if_else(live, dz, 0)]
    return ca.vertcat(*out)


def _threat(ca, U, V, Z, p: OcpParams):
    rho = ca.sqrt(U * U + V * V + _RHO_SMOOTHING_PX**2)
    l = ca.atan(rho / p.focal)
    if p.gate == 0:
        w = ca.if_else(ca.logic_and(l < p.los_th, p.depth_th > Z), 1, 0)
    else:
        w = (
            1
            / (1 + ca.exp(-(p.los_th - l) / p.gate_width_rad))
            / (1 + ca.exp(-(p.depth_th - Z) / p.gate_width_m))
        )
    return ca.if_else(p.depth_floor < Z, w / ((l + p.eps) * (Z + p.eps)), 0)


def _stage(ca, s, u, p: OcpParams, n_obj):
    f = p.focal
    l_lat, l_lon = ca.atan(s[2] / f), ca.atan(s[3] / f)
    J = 0.5 * (p.q_lat * l_lat**2 + p.q_lon * l_lon**2)
    J += 0.5 * (p.r_gam * (u[0] - p.g * ca.cos(s[0])) ** 2 + p.r_psi * u[1] ** 2)
    J += p.mu_u * (_box(ca, u[0], p.u_gam_min, p.u_gam_max) + _box(ca, u[1], -p.u_psi_max, p.u_psi_max))
    J += p.mu_los * (_box(ca, l_lat, -p.los_sat, p.los_sat) + _box(ca, l_lon, -p.los_sat, p.los_sat))
    for j in range(1, n_obj):
        J += p.mu_obs * _threat(ca, s[2 + 3 * j], s[3 + 3 * j], s[4 + 3 * j], p)
    return J


class IpoptReference:
    """One IPOPT solver per number of objects in the scene; the speed is a parameter."""

    def __init__(self, p: OcpParams, tol: float = 1e-10):
        import casadi as ca

        self.ca, self.p, self.tol = ca, p, tol
        self._solvers: dict[int, object] = {}
        self._cost_functions: dict[int, object] = {}

    def _build(self, n_obj: int):
        ca, p = self.ca, self.p
        N, ns = p.horizon, 2 + 3 * n_obj
        Uv = ca.SX.sym("U", 2 * N)
        par = ca.SX.sym("par", ns + 3 * n_obj + 1)
        s, vel, V = par[:ns], par[ns : ns + 3 * n_obj], par[-1]
        J = 0
        for k in range(N):
            u = Uv[2 * k : 2 * k + 2]
            J += _stage(ca, s, u, p, n_obj)
            s = s + p.dt * _dynamics(ca, s, u, vel, V, p, n_obj)
        J += 0.5 * (p.p_lat * ca.atan(s[2] / p.focal) ** 2 + p.p_lon * ca.atan(s[3] / p.focal) ** 2)
        opts = {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.tol": self.tol,
            "ipopt.max_iter": 3000,
            "ipopt.sb": "yes",
        }
        self._solvers[n_obj] = ca.nlpsol("ocp", "ipopt", {"x": Uv, "p": par, "f": J}, opts)
        self._cost_functions[n_obj] = ca.Function("J", [Uv, par], [J])

    def _par(self, s0, vel, airspeed):
        return np.concatenate([s0, np.asarray(vel).ravel(), [airspeed]])

    def cost(self, s0, U, vel, airspeed) -> float:
        n_obj = (len(s0) - 2) // 3
        if n_obj not in self._cost_functions:
            self._build(n_obj)
        return float(self._cost_functions[n_obj](np.asarray(U).ravel(), self._par(s0, vel, airspeed)))

    def solve(self, s0, U0, vel, airspeed):
        """(U, cost, iterations, success, seconds)."""
        n_obj = (len(s0) - 2) // 3
        if n_obj not in self._solvers:
            self._build(n_obj)
        solver = self._solvers[n_obj]
        start = time.perf_counter()
        sol = solver(x0=np.asarray(U0).ravel(), p=self._par(s0, vel, airspeed))
        seconds = time.perf_counter() - start
        stats = solver.stats()
        return (
            np.array(sol["x"]).reshape(-1, 2),
            float(sol["f"]),
            int(stats.get("iter_count", 0)),
            bool(stats.get("success", False)),
            seconds,
        )
