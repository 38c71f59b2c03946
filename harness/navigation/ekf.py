"""A loosely coupled INS/GPS error-state EKF (Groves, "Principles of GNSS, Inertial, and
Multisensor Integrated Navigation Systems", 2nd ed., ch. 14; Sola, "Quaternion kinematics for
the error-state Kalman filter", 2017), at the control rate.

Nominal state: position and velocity (NED), attitude C (body to NED), accelerometer and gyro
biases (body), the GPS receiver's Gauss-Markov position bias (NED), the horizontal wind.
Error state (ERROR_STATE): delta p, delta v, delta theta (global: C_true = exp(delta theta) C),
delta b_a, delta b_g, delta b_gps, delta w; each value "true minus estimate".

Propagation takes the IMU's delta-angle and delta-velocity over the step (the integrated
rate and specific force a MEMS IMU outputs per sample, the delta-velocity in the body axes at
the step's start):

    C'     = C exp(dtheta - b_g dt)
    v'     = v + C (dv - b_a dt) + g dt
    p'     = p + (v + v') dt / 2
    b_gps' = exp(-dt / tau) b_gps

Measurements (one stacked update a step, Joseph form): a GPS fix (position + b_gps, velocity; a
delayed fix is compared with the estimate of its own time, and the correction applied now,
as ArduPilot's and PX4's filters fuse on a delayed horizon), the attitude reference (a
rotation), the barometer (altitude); then the pitot (|v - w|), a Schmidt update of the wind alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.navigation.rotations import exp_so3, log_so3, right_jacobian, skew

GRAVITY_NED_MPS2 = np.array([0.0, 0.0, 9.80665])
P, V, TH, BA, BG, BGPS, W = (
    slice(0, 3),
    slice(3, 6),
    slice(6, 9),
    slice(9, 12),
    slice(12, 15),
    slice(15, 18),
    slice(18, 20),
)
N_ERROR = 20
ERROR_STATE = (
    "p_n",
    "p_e",
    "p_d",
    "v_n",
    "v_e",
    "v_d",
    "th_n",
    "th_e",
    "th_d",
    "ba_x",
    "ba_y",
    "ba_z",
    "bg_x",
    "bg_y",
    "bg_z",
    "bgps_n",
    "bgps_e",
    "bgps_d",
    "w_n",
    "w_e",
)
# every noise std is at least this (SI units), so that zero noise keeps the covariance invertible;
# the process's floor is the larger, so that with zero noise the measurements (which are then the
# truth) win over the propagation's own integration error (its trapezoid position)
FLOOR = 1e-8
PROCESS_FLOOR = 1e-3
# the trapezoid's own error (the true path between two steps is not the chord of the velocities):
# an independent position noise, m per sqrt(s), else exact velocities would fix the position
INTEGRATION_WALK = 1e-4


@dataclass
class Nominal:
    """The filter's nominal state (mutable: the filter's own memory, replaced every step)."""

    p: np.ndarray
    v: np.ndarray
    C: np.ndarray
    ba: np.ndarray
    bg: np.ndarray
    bgps: np.ndarray
    w: np.ndarray  # horizontal wind, north and east

    def copy(self) -> Nominal:
        return Nominal(*(np.array(getattr(self, f)) for f in ("p", "v", "C", "ba", "bg", "bgps", "w")))

    def inject(self, dx: np.ndarray) -> Nominal:
        """The nominal state corrected by an error-state estimate ``dx``."""
        return Nominal(
            self.p + dx[P],
            self.v + dx[V],
            exp_so3(dx[TH]) @ self.C,
            self.ba + dx[BA],
            self.bg + dx[BG],
            self.bgps + dx[BGPS],
            self.w + dx[W],
        )


def propagate(x: Nominal, dtheta_b, dv_b, dt: float, gps_decay: float) -> Nominal:
    """The nominal state one step on (the module's equations)."""
    C1 = x.C @ exp_so3(np.asarray(dtheta_b) - x.bg * dt)
    v1 = x.v + x.C @ (np.asarray(dv_b) - x.ba * dt) + GRAVITY_NED_MPS2 * dt
    p1 = x.p + 0.5 * (x.v + v1) * dt
    return Nominal(p1, v1, C1, x.ba.copy(), x.bg.copy(), gps_decay * x.bgps, x.w.copy())


def transition(x: Nominal, dtheta_b, dv_b, dt: float, gps_decay: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, G): the error state's Jacobian through ``propagate``, and the Jacobian on the IMU's
    noise (delta-velocity noise in columns 0-2, delta-angle noise in 3-5)."""
    a = np.asarray(dtheta_b) - x.bg * dt
    d = np.asarray(dv_b) - x.ba * dt
    C1 = x.C @ exp_so3(a)
    Cd = skew(x.C @ d)
    Jr = C1 @ right_jacobian(a)
    F = np.eye(N_ERROR)
    F[V, TH] = -Cd
    F[V, BA] = -x.C * dt
    F[P, V] = np.eye(3) * dt
    F[P, TH] = -0.5 * dt * Cd
    F[P, BA] = -0.5 * dt * dt * x.C
    F[TH, BG] = -Jr * dt
    F[BGPS, BGPS] = np.eye(3) * gps_decay
    G = np.zeros((N_ERROR, 6))
    G[V, 0:3] = -x.C
    G[P, 0:3] = -0.5 * dt * x.C
    G[TH, 3:6] = -Jr
    return F, G


def airspeed(v: np.ndarray, w: np.ndarray) -> float:
    return float(np.linalg.norm(v - np.array([w[0], w[1], 0.0])))


def airspeed_jacobian(x: Nominal) -> np.ndarray:
    """d|v - w| / d(error state), (1, N_ERROR)."""
    rel = x.v - np.array([x.w[0], x.w[1], 0.0])
    u = rel / max(np.linalg.norm(rel), 1e-9)
    H = np.zeros((1, N_ERROR))
    H[0, V] = u
    H[0, W] = -u[:2]
    return H


@dataclass(frozen=True)
class FilterNoise:
    """The filter's noise model, SI (std per sample unless named otherwise)."""

    accel_mps2: float
    gyro_rps: float
    accel_bias_walk: float  # std growth per sqrt(s)
    gyro_bias_walk: float
    gps_bias_h_m: float
    gps_bias_v_m: float
    gps_tau_s: float
    wind_walk: float  # m/s per sqrt(s)


class ErrorStateEkf:
    """The filter: ``predict`` by the IMU, then ``update_*`` with what arrived this step."""

    def __init__(self, x0: Nominal, P0: np.ndarray, noise: FilterNoise):
        self.x, self.P, self.noise = x0, P0, noise

    def predict(self, dtheta_b, dv_b, dt: float) -> None:
        n = self.noise
        decay = math.exp(-dt / n.gps_tau_s)
        F, G = transition(self.x, dtheta_b, dv_b, dt, decay)
        Qn = (
            np.diag([max(n.accel_mps2, PROCESS_FLOOR) * dt] * 3 + [max(n.gyro_rps, PROCESS_FLOOR) * dt] * 3)
            ** 2
        )
        Q = G @ Qn @ G.T
        q = np.zeros(N_ERROR)
        q[P] = INTEGRATION_WALK**2 * dt
        q[BA] = n.accel_bias_walk**2 * dt
        q[BG] = n.gyro_bias_walk**2 * dt
        gm = 1.0 - decay * decay
        q[BGPS] = [n.gps_bias_h_m**2 * gm] * 2 + [n.gps_bias_v_m**2 * gm]
        q[W] = max(n.wind_walk, FLOOR) ** 2 * dt
        self.x = propagate(self.x, dtheta_b, dv_b, dt, decay)
        self.P = F @ self.P @ F.T + Q + np.diag(q)

    def _update(self, residual: np.ndarray, H: np.ndarray, R_diag: np.ndarray, only=None) -> None:
        """One measurement update (Joseph form, valid for any gain); ``only``: the error states it
        may correct (a Schmidt update: the others are considered, not corrected)."""
        PHt = self.P @ H.T
        S = H @ PHt + np.diag(R_diag)
        K = np.linalg.solve(S, PHt.T).T
        if only is not None:
            keep = np.zeros(N_ERROR, bool)
            keep[only] = True
            K[~keep] = 0.0
        A = np.eye(N_ERROR) - K @ H
        P = A @ self.P @ A.T + (K * R_diag) @ K.T
        self.P = 0.5 * (P + P.T)
        self.x = self.x.inject(K @ residual)

    def update(self, blocks) -> None:
        """One update with the measurements that arrived this step, stacked: ``blocks`` of
        (residual, H, R's diagonal) from the ``*_block`` methods, each evaluated at the same state."""
        self._update(*(np.concatenate(parts) for parts in zip(*blocks)))

    def gps_block(self, pos_m, vel_mps, past: Nominal, std_pos, std_vel: float):
        """A fix measured when the filter's state was ``past`` (latency)."""
        H = np.zeros((6, N_ERROR))
        H[0:3, P] = np.eye(3)
        H[0:3, BGPS] = np.eye(3)
        H[3:6, V] = np.eye(3)
        r = np.concatenate([np.asarray(pos_m) - (past.p + self.x.bgps), np.asarray(vel_mps) - past.v])
        return r, H, np.maximum([*std_pos, std_vel, std_vel, std_vel], FLOOR) ** 2

    def attitude_block(self, C_meas: np.ndarray, std_rad):
        H = np.zeros((3, N_ERROR))
        H[:, TH] = np.eye(3)
        return log_so3(C_meas @ self.x.C.T), H, np.maximum(std_rad, FLOOR) ** 2

    def baro_block(self, altitude_m: float, std_m: float):
        H = np.zeros((1, N_ERROR))
        H[0, 2] = -1.0
        return np.array([altitude_m + self.x.p[2]]), H, np.array([max(std_m, FLOOR) ** 2])

    def update_airspeed(self, airspeed_mps: float, std_mps: float) -> None:
        H = airspeed_jacobian(self.x)
        r = np.array([airspeed_mps - airspeed(self.x.v, self.x.w)])
        # the pitot corrects the wind only: at 5 m/s its errors are large against the signal, and
        # |v - w| is far from linear in a wind that is still unknown across the track
        self._update(r, H, np.array([max(std_mps, FLOOR) ** 2]), only=W)
