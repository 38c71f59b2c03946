"""The navigation solution in the loop: sensors -> filter -> the controllers' VehicleState, and
the estimate's errors against the truth (trace columns, summary statistics, NEES).

Perception measures from the true pose and places what it measured with the believed one
(``believed_pose``): the tracker's world positions, the re-projected tracks and the
destination's depth.

The camera-relative attitude the controllers get is the estimated one: the real camera's axes
turned by the filter's attitude error (the camera is fixed to the body, so C_nc_est =
C_nb_est C_nb_true^T C_nc_true), then referred to the design frame of the estimated velocity.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np
from scipy.stats import chi2

from controllers.design_model import camera_axes
from controllers.types import VehicleState
from harness.navigation.ekf import (
    BA,
    BG,
    BGPS,
    N_ERROR,
    TH,
    ErrorStateEkf,
    FilterNoise,
    Nominal,
    W,
    airspeed,
    airspeed_jacobian,
)
from harness.navigation.rotations import log_so3
from harness.navigation.sensors import NavigationSensors, Reading, Truth, truth_of

NEES_BAND_3DOF = (float(chi2.ppf(0.025, 3)), float(chi2.ppf(0.975, 3)))  # two-sided 95 %
_NO_FIX = (math.nan, math.nan, math.nan)
WIND_PRIOR_MPS = 3.0  # the filter's initial wind std: it starts from calm
WIND_WALK = 0.05  # m/s per sqrt(s): the steady wind and slow gusts
BIAS_WALK = 0.01  # x the bias's std per sqrt(s): constants over a run, a small walk keeps them adaptable


class Navigator:
    """Sensors and filter for one run: ``reset`` on the first true state, ``step`` on each next;
    both return the controllers' VehicleState. ``columns`` holds the last step's trace columns."""

    def __init__(self, scenario):
        nav = scenario.navigation
        self.dt = scenario.control_dt_s
        self.sensors = NavigationSensors(nav, scenario.seed, self.dt)
        self.noise = FilterNoise(
            nav.accel_noise_mps2,
            math.radians(nav.gyro_noise_dps),
            BIAS_WALK * nav.accel_bias_mps2,
            BIAS_WALK * math.radians(nav.gyro_bias_dps),
            float(self.sensors.gps_bias_std[0]),
            float(self.sensors.gps_bias_std[2]),
            nav.gps_bias_tau_s,
            WIND_WALK,
        )
        self.nav = nav
        self.columns: dict = {}
        self._last_fix = _NO_FIX

    def _initial(self, truth: Truth, r: Reading) -> ErrorStateEkf:
        """From the first fix, attitude reference and zero biases; the covariance of those errors
        (the fix's error is noise plus the bias the filter carries as a state)."""
        nav, s = self.nav, self.sensors
        x0 = Nominal(
            np.array(r.gps_pos_m),
            np.array(r.gps_vel_mps),
            r.attitude,
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.zeros(2),
        )
        P0 = np.zeros((N_ERROR, N_ERROR))
        n2, b2 = s.gps_pos_std**2, s.gps_bias_std**2
        P0[0:3, 0:3] = np.diag(n2 + b2)
        P0[BGPS, BGPS] = np.diag(b2)
        P0[0:3, BGPS] = P0[BGPS, 0:3] = -np.diag(b2)
        P0[3:6, 3:6] = np.eye(3) * nav.gps_vel_noise_mps**2
        P0[TH, TH] = np.diag(s.attitude_std**2)
        P0[BA, BA] = np.eye(3) * nav.accel_bias_mps2**2
        P0[BG, BG] = np.eye(3) * math.radians(nav.gyro_bias_dps) ** 2
        P0[W, W] = np.eye(2) * WIND_PRIOR_MPS**2
        # the floor: zero noise keeps it positive definite; smallest on the biases, which are then
        # zero, so that the propagation's own small error is not taken for a bias
        floor = np.full(N_ERROR, 1e-14)
        floor[BA.start : BGPS.stop] = 1e-20
        P0 += np.diag(floor)
        return ErrorStateEkf(x0, P0, self.noise)

    def reset(self, state) -> VehicleState:
        truth = truth_of(state)
        r = self.sensors.reset(truth)
        self.ekf = self._initial(truth, r)
        self._past = deque([self.ekf.x.copy()], maxlen=self.sensors.latency_steps + 1)
        return self._solution(state, truth, r, fused=r.gps_pos_m is not None)

    def step(self, state) -> VehicleState:
        truth = truth_of(state)
        r = self.sensors.measure(truth)
        f, s, nav = self.ekf, self.sensors, self.nav
        f.predict(r.dtheta_b, r.dv_b, self.dt)
        self._past.append(f.x.copy())
        fused = r.gps_pos_m is not None
        blocks = [f.attitude_block(r.attitude, s.attitude_std), f.baro_block(r.baro_alt_m, nav.baro_noise_m)]
        if fused:
            past = self._past[-1 - r.gps_age_steps]
            blocks.append(f.gps_block(r.gps_pos_m, r.gps_vel_mps, past, s.gps_pos_std, nav.gps_vel_noise_mps))
        f.update(blocks)
        f.update_airspeed(r.airspeed_mps, nav.airspeed_noise_mps)
        self._past[-1] = f.x.copy()
        return self._solution(state, truth, r, fused)

    def _solution(self, state, truth: Truth, r: Reading, fused: bool) -> VehicleState:
        x, P = self.ekf.x, self.ekf.P
        speed = float(np.linalg.norm(x.v))
        gamma = math.asin(max(-1.0, min(1.0, -x.v[2] / speed))) if speed > 0 else 0.0
        psi = math.atan2(x.v[1], x.v[0])
        air = airspeed(x.v, x.w)
        # the real camera turned by the attitude error, referred to the estimated design frame
        camera_est = state.camera_axes_ned @ truth.C @ x.C.T
        design = camera_axes(gamma, psi)
        dp, dv = x.p - truth.position_m, x.v - truth.velocity_mps
        att = log_so3(truth.C @ x.C.T)
        Pp, Pv = P[0:3, 0:3], P[3:6, 3:6]
        H = airspeed_jacobian(x)
        if r.gps_pos_m is not None:
            self._last_fix = r.gps_pos_m
        elif r.gps_out:
            self._last_fix = _NO_FIX
        C = x.C
        self.columns = {
            "nav_x_m": x.p[0],
            "nav_y_m": x.p[1],
            "nav_z_m": x.p[2],
            "nav_pos_err_m": float(np.linalg.norm(dp)),
            "nav_pos_err_n_m": dp[0],
            "nav_pos_err_e_m": dp[1],
            "nav_pos_err_d_m": dp[2],
            "nav_vel_err_mps": float(np.linalg.norm(dv)),
            "nav_att_err_deg": math.degrees(float(np.linalg.norm(att))),
            "nav_airspeed_err_mps": air - truth.airspeed_mps,
            "nav_pos_std_m": math.sqrt(np.trace(Pp)),
            "nav_vel_std_mps": math.sqrt(np.trace(Pv)),
            "nav_att_std_deg": math.degrees(math.sqrt(np.trace(P[TH, TH]))),
            "nav_airspeed_std_mps": math.sqrt(float((H @ P @ H.T)[0, 0])),
            "nav_pos_nees": float(dp @ np.linalg.solve(Pp, dp)),
            "nav_vel_nees": float(dv @ np.linalg.solve(Pv, dv)),
            "nav_vn_mps": x.v[0],
            "nav_ve_mps": x.v[1],
            "nav_vd_mps": x.v[2],
            "nav_phi_deg": math.degrees(math.atan2(C[2, 1], C[2, 2])),
            "nav_theta_deg": math.degrees(-math.asin(max(-1.0, min(1.0, C[2, 0])))),
            "nav_yaw_deg": math.degrees(math.atan2(C[1, 0], C[0, 0])),
            "nav_airspeed_mps": air,
            "nav_gps_x_m": self._last_fix[0],
            "nav_gps_y_m": self._last_fix[1],
            "nav_gps_z_m": self._last_fix[2],
            "nav_gps_fix": int(fused),
            "nav_gps_out": int(r.gps_out),
        }
        self.camera_axes_ned, self.position_ned_m = camera_est, x.p
        return VehicleState(
            air, gamma, psi, tuple(x.p.tolist()), speed, tuple((camera_est @ design.T).ravel().tolist())
        )


def believed_pose(state, navigator: Navigator):
    """The plant state with the position and camera axes the navigation believes: what
    perception back-projects its measurements with (the tracker's world positions, the
    destination's depth from its known position), while it measures from the true pose."""
    return replace(state, position_ned_m=navigator.position_ned_m, camera_axes_ned=navigator.camera_axes_ned)


def navigation_summary(trace) -> dict:
    """summary.json's "navigation" (docs/guide/navigation.md): error statistics and the filter's
    consistency: ``nees_in_band`` is the smaller of the position's and the velocity's fraction of
    steps whose NEES lies inside the two-sided 95 % chi-square band of 3 degrees of freedom."""
    lo, hi = NEES_BAND_3DOF
    pos, vel = trace["nav_pos_nees"], trace["nav_vel_nees"]
    pos_in = float(np.mean((pos >= lo) & (pos <= hi)))
    vel_in = float(np.mean((vel >= lo) & (vel <= hi)))
    return {
        "pos_err_rms_m": float(np.sqrt(np.mean(trace["nav_pos_err_m"] ** 2))),
        "pos_err_max_m": float(np.max(trace["nav_pos_err_m"])),
        "vel_err_rms_mps": float(np.sqrt(np.mean(trace["nav_vel_err_mps"] ** 2))),
        "att_err_rms_deg": float(np.sqrt(np.mean(trace["nav_att_err_deg"] ** 2))),
        "airspeed_err_rms_mps": float(np.sqrt(np.mean(trace["nav_airspeed_err_mps"] ** 2))),
        "pos_err_final_m": [
            float(trace[c][-1]) for c in ("nav_pos_err_n_m", "nav_pos_err_e_m", "nav_pos_err_d_m")
        ],
        "nees_in_band": min(pos_in, vel_in),
        "pos_nees_in_band": pos_in,
        "vel_nees_in_band": vel_in,
        "nees_band": [lo, hi],
    }
