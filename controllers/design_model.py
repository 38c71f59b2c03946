"""The paper's design model: point-mass UAV (eq. 1), pinhole camera (eq. 2, 6),
UAV-to-image dynamics (eq. 8) with the depth dynamics, LOS (eq. 20).

Frames (docs/design/conventions.md): world NED; camera z along the optical axis, x right,
y down. In the design model the optical axis is the velocity vector with no
roll (eq. 7), so the camera axes in NED are

    c_x = [-sin psi, cos psi, 0]                         (right)
    c_y = [sin gam cos psi, sin gam sin psi, cos gam]    (down)
    c_z = [cos gam cos psi, cos gam sin psi, -sin gam]   (forward)

Its angular velocity in camera axes, from the Euler kinematics of (gam, psi)
with zero roll (erratum 2: eq. 7 drops the optical-axis term and swaps the
other two for its own axis naming):

    omega = [gam_dot, psi_dot cos gam, -psi_dot sin gam]

All functions here are numba-compiled and callable from Python; they are
the one implementation of the model, used by the solvers and the tests alike.
"""

from __future__ import annotations

import math

import numpy as np

from .compiled import compiled

GRAVITY_MPS2 = 9.81

# Layout of the NMPC state vector s: vehicle angles, then (U, V, Z) per object.
GAMMA, PSI = 0, 1
VEHICLE_SIZE = 2
OBJECT_SIZE = 3  # U_s [px], V_s [px], Z_c [m]


@compiled
def vehicle_dynamics(x, u, g):
    """Eq. (1): x = [V, gam, psi, X, Y, Z] (NED), u = [u_gam, u_psi] (m/s^2)."""
    V, gam, psi = x[0], x[1], x[2]
    out = np.empty(6)
    out[0] = 0.0
    out[1] = (u[0] - g * math.cos(gam)) / V
    out[2] = u[1] / (V * math.cos(gam))
    out[3] = V * math.cos(gam) * math.cos(psi)
    out[4] = V * math.cos(gam) * math.sin(psi)
    out[5] = -V * math.sin(gam)
    return out


@compiled
def vehicle_rk4(x, u, g, dt, steps):
    """Eq. (1) integrated over ``dt`` with ``steps`` classic Runge-Kutta steps, u held."""
    h = dt / steps
    for _ in range(steps):
        k1 = vehicle_dynamics(x, u, g)
        k2 = vehicle_dynamics(x + 0.5 * h * k1, u, g)
        k3 = vehicle_dynamics(x + 0.5 * h * k2, u, g)
        k4 = vehicle_dynamics(x + h * k3, u, g)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@compiled
def camera_axes(gam, psi):
    """Rows are the camera's x (right), y (down), z (forward) axes in NED."""
    sg, cg, sp, cp = math.sin(gam), math.cos(gam), math.sin(psi), math.cos(psi)
    C = np.empty((3, 3))
    C[0, 0], C[0, 1], C[0, 2] = -sp, cp, 0.0
    C[1, 0], C[1, 1], C[1, 2] = sg * cp, sg * sp, cg
    C[2, 0], C[2, 1], C[2, 2] = cg * cp, cg * sp, -sg
    return C


@compiled
def camera_from_design(camera_axes_ned, gam, psi):
    """``VehicleState.camera_from_design`` (row-major, flat): the rotation from the design
    model's camera frame at (gam, psi) to a camera whose rows ``camera_axes_ned`` are its axes
    in NED."""
    C, out = camera_axes(gam, psi), np.empty(9)
    for i in range(3):  # the product written out: a matmul costs numba seconds to compile
        for j in range(3):
            out[3 * i + j] = (
                camera_axes_ned[i, 0] * C[j, 0]
                + camera_axes_ned[i, 1] * C[j, 1]
                + camera_axes_ned[i, 2] * C[j, 2]
            )
    return out


@compiled
def image_jacobian(U, V, Z, f):
    """Eq. (6): d(U, V)/dt = J_p [T; Omega] for a static point, P' = -Omega x P - T."""
    J = np.empty((2, 6))
    J[0, 0], J[0, 1], J[0, 2] = -f / Z, 0.0, U / Z
    J[0, 3], J[0, 4], J[0, 5] = U * V / f, -(f * f + U * U) / f, V
    J[1, 0], J[1, 1], J[1, 2] = 0.0, -f / Z, V / Z
    J[1, 3], J[1, 4], J[1, 5] = (f * f + V * V) / f, -U * V / f, -U
    return J


@compiled
def line_of_sight(U, V, f):
    """Eq. (20), erratum 1: (l_lat, l_lon) = (atan(U_s/f), atan(V_s/f)) in rad."""
    return math.atan(U / f), math.atan(V / f)


@compiled
def state_dynamics(s, u, vel, airspeed, g, f, depth_floor):
    """Continuous dynamics of the NMPC state s = [gam, psi, (U, V, Z) per object];
    see ``state_dynamics_into``."""
    out = np.empty_like(s)
    state_dynamics_into(s, u, vel, airspeed, g, f, depth_floor, out)
    return out


@compiled
def state_dynamics_into(s, u, vel, airspeed, g, f, depth_floor, out):
    """Continuous dynamics of the NMPC state s = [gam, psi, (U, V, Z) per object], into ``out``.

    Eq. (1) for the angles and eq. (8) generalised to a moving object: the
    point's velocity relative to the camera is T - C v_obj with T = [0, 0, V],
    and the depth obeys Z' = Z (U w_y - V w_x) / f - T_z (eq. 3). ``vel`` holds
    each object's NED velocity (zeros for the destination). An object closer
    than ``depth_floor`` has passed the camera: its features are frozen.
    """
    gam, psi = s[GAMMA], s[PSI]
    sg, cg, sp, cp = math.sin(gam), math.cos(gam), math.sin(psi), math.cos(psi)
    wx = (u[0] - g * cg) / airspeed  # gam_dot
    wy = u[1] / airspeed  # psi_dot cos(gam)
    wz = -u[1] * sg / (airspeed * cg)  # -psi_dot sin(gam)
    out[:] = 0.0
    out[GAMMA] = wx
    out[PSI] = u[1] / (airspeed * cg)
    for j in range(vel.shape[0]):
        i = VEHICLE_SIZE + OBJECT_SIZE * j
        U, V, Z = s[i], s[i + 1], s[i + 2]
        if depth_floor >= Z:
            continue
        vn, ve, vd = vel[j, 0], vel[j, 1], vel[j, 2]
        tx = sp * vn - cp * ve
        ty = -(sg * cp * vn + sg * sp * ve + cg * vd)
        tz = airspeed - (cg * cp * vn + cg * sp * ve - sg * vd)
        out[i] = (-f * tx + U * tz) / Z + U * V / f * wx - (f + U * U / f) * wy + V * wz
        out[i + 1] = (-f * ty + V * tz) / Z + (f + V * V / f) * wx - U * V / f * wy - U * wz
        out[i + 2] = Z * (U * wy - V * wx) / f - tz


@compiled
def state_dynamics_vjp(s, u, vel, lam, airspeed, g, f, depth_floor):
    """Vector-Jacobian products lam^T df/ds and lam^T df/du of ``state_dynamics``."""
    ds = np.zeros_like(s)
    du = np.zeros(2)
    state_dynamics_vjp_into(s, u, vel, lam, airspeed, g, f, depth_floor, ds, du)
    return ds, du


@compiled
def state_dynamics_vjp_into(s, u, vel, lam, airspeed, g, f, depth_floor, ds, du):
    """Adds lam^T df/ds to ``ds`` and lam^T df/du to ``du``.

    Hand-derived, term by term from the expressions above; the costate
    recursion (eq. 34, 36) needs exactly these.
    """
    gam, psi = s[GAMMA], s[PSI]
    sg, cg, sp, cp = math.sin(gam), math.cos(gam), math.sin(psi), math.cos(psi)
    wx = (u[0] - g * cg) / airspeed
    wy = u[1] / airspeed
    wz = -u[1] * sg / (airspeed * cg)
    dwx_dgam = g * sg / airspeed
    dwz_dgam = -u[1] / (airspeed * cg * cg)
    dwz_dupsi = -sg / (airspeed * cg)

    lg, lp = lam[GAMMA], lam[PSI]
    ds[GAMMA] += lg * dwx_dgam + lp * u[1] * sg / (airspeed * cg * cg)
    du[0] += lg / airspeed
    du[1] += lp / (airspeed * cg)

    for j in range(vel.shape[0]):
        i = VEHICLE_SIZE + OBJECT_SIZE * j
        U, V, Z = s[i], s[i + 1], s[i + 2]
        if depth_floor >= Z:
            continue
        lU, lV, lZ = lam[i], lam[i + 1], lam[i + 2]
        vn, ve, vd = vel[j, 0], vel[j, 1], vel[j, 2]
        tx = sp * vn - cp * ve
        ty = -(sg * cp * vn + sg * sp * ve + cg * vd)
        tz = airspeed - (cg * cp * vn + cg * sp * ve - sg * vd)
        # partials of the relative translation T with respect to gam and psi
        dtx_dpsi = cp * vn + sp * ve
        dty_dgam = -(cg * cp * vn + cg * sp * ve - sg * vd)
        dty_dpsi = -(-sg * sp * vn + sg * cp * ve)
        dtz_dgam = sg * cp * vn + sg * sp * ve + cg * vd
        dtz_dpsi = cg * sp * vn - cg * cp * ve

        # adjoints of the intermediate quantities (T, omega)
        g_tx = -lU * f / Z
        g_ty = -lV * f / Z
        g_tz = lU * U / Z + lV * V / Z - lZ
        g_wx = lU * U * V / f + lV * (f + V * V / f) - lZ * Z * V / f
        g_wy = -lU * (f + U * U / f) - lV * U * V / f + lZ * Z * U / f
        g_wz = lU * V - lV * U

        ds[i] += lU * (tz / Z + V * wx / f - 2.0 * U * wy / f) + lV * (-V * wy / f - wz) + lZ * Z * wy / f
        ds[i + 1] += lU * (U * wx / f + wz) + lV * (tz / Z + 2.0 * V * wx / f - U * wy / f) - lZ * Z * wx / f
        ds[i + 2] += (
            -lU * (-f * tx + U * tz) / (Z * Z)
            - lV * (-f * ty + V * tz) / (Z * Z)
            + lZ * (U * wy - V * wx) / f
        )
        ds[GAMMA] += g_ty * dty_dgam + g_tz * dtz_dgam + g_wx * dwx_dgam + g_wz * dwz_dgam
        ds[PSI] += g_tx * dtx_dpsi + g_ty * dty_dpsi + g_tz * dtz_dpsi
        du[0] += g_wx / airspeed
        du[1] += g_wy / airspeed + g_wz * dwz_dupsi
