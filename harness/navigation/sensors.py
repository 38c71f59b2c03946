"""The navigation sensors, simulated on the truth at the control rate, each with its own random
stream (random_streams.navigation_stream): switching one on leaves the others' draws unchanged.

- GPS: fixes at ``gps_rate_hz``, white position and velocity noise, a first-order Gauss-Markov
  position bias (std and time constant, as ArduPilot SITL's SIM_GPS_DRIFTALT drifts), latency in
  whole control steps, dropout windows (a two-state Markov chain: mean window ``gps_dropout_s``,
  ``gps_dropout_rate`` of the time out). The vertical std is GPS_VERTICAL_SCALE x horizontal.
- IMU: delta-angle and delta-velocity over each step (the FDM's body rates and accelerations
  integrated over it exactly: the relative rotation of the true attitudes and the change of the
  true velocity less gravity, in the body axes at the step's start), plus a constant bias and
  white noise (std per sample, of the rate and of the specific force).
- Attitude reference (accelerometer tilt and magnetometer heading): the true attitude turned by
  white noise (tilt about north and east, heading about down) and a constant bias: a rotation
  of ``attitude_bias_deg`` about the axis (1, 1, 1) / sqrt(3) (equal parts about north, east and
  down).
- Barometer: altitude plus white noise and a linear drift. Pitot: scale x airspeed + bias + noise.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from harness.navigation.ekf import GRAVITY_NED_MPS2
from harness.navigation.rotations import exp_so3, log_so3
from harness.sim.geometry import body_to_ned
from harness.sim.random_streams import navigation_stream

GPS_VERTICAL_SCALE = 1.5  # u-blox M8: vertical accuracy about 1.5-2 x the horizontal


@dataclass(frozen=True)
class Truth:
    """What the sensors sense at one step (from a PlantState)."""

    time_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    C: np.ndarray  # body to NED
    airspeed_mps: float


def truth_of(state) -> Truth:
    C = body_to_ned(state.phi_rad, state.theta_rad, state.heading_rad)
    return Truth(
        state.time_s,
        np.array(state.position_ned_m, float),
        np.array(state.velocity_ned_mps, float),
        C,
        float(state.airspeed_mps),
    )


@dataclass(frozen=True)
class Reading:
    """One step's measurements; ``gps_*`` None without a fix this step."""

    dtheta_b: np.ndarray | None  # None at the first step
    dv_b: np.ndarray | None
    gps_pos_m: np.ndarray | None
    gps_vel_mps: np.ndarray | None
    gps_age_steps: int
    attitude: np.ndarray
    baro_alt_m: float
    airspeed_mps: float
    gps_out: bool  # in a dropout window


class NavigationSensors:
    def __init__(self, nav, seed: int, dt_s: float):
        self.cfg, self.dt = nav, dt_s
        self.latency_steps = int(round(nav.gps_latency_s / dt_s))
        self._rng = {
            name: navigation_stream(seed, name) for name in ("gps", "imu", "attitude", "baro", "pitot")
        }
        self._scale_gps = np.array([1.0, 1.0, GPS_VERTICAL_SCALE])
        # a rotation of attitude_bias_deg about the axis (1, 1, 1) / sqrt(3) of north, east, down
        self.attitude_bias = np.full(3, math.radians(nav.attitude_bias_deg) / math.sqrt(3.0))
        self.attitude_std = np.radians([nav.tilt_noise_deg, nav.tilt_noise_deg, nav.heading_noise_deg])

    @property
    def gps_pos_std(self) -> np.ndarray:
        return self.cfg.gps_noise_m * self._scale_gps

    @property
    def gps_bias_std(self) -> np.ndarray:
        return self.cfg.gps_bias_m * self._scale_gps

    def reset(self, truth: Truth) -> Reading:
        c, imu = self.cfg, self._rng["imu"]
        self.ba = c.accel_bias_mps2 * imu.standard_normal(3)
        self.bg = math.radians(c.gyro_bias_dps) * imu.standard_normal(3)
        self.bgps = self.gps_bias_std * self._rng["gps"].standard_normal(3)  # stationary from the start
        self.out = bool(self._rng["gps"].random() < c.gps_dropout_rate)
        self._history = deque([truth], maxlen=self.latency_steps + 1)
        self._fixes = 0
        self._prev = truth
        out, self.out = self.out, False  # the aircraft starts with a fix (taken before launch)
        reading = self._read(truth, None, None, fix=True)
        self.out = out
        return reading

    def _gps_step(self) -> None:
        c, rng = self.cfg, self._rng["gps"]
        decay = math.exp(-self.dt / c.gps_bias_tau_s)
        self.bgps = decay * self.bgps + math.sqrt(
            1.0 - decay * decay
        ) * self.gps_bias_std * rng.standard_normal(3)
        leave = min(1.0, self.dt / c.gps_dropout_s)
        r = c.gps_dropout_rate
        enter = 1.0 if r >= 1.0 else min(1.0, leave * r / (1.0 - r))
        self.out = bool(rng.random() < (1.0 - leave if self.out else enter))

    def measure(self, truth: Truth) -> Reading:
        c, prev, dt = self.cfg, self._prev, self.dt
        imu = self._rng["imu"]
        dtheta = (
            log_so3(prev.C.T @ truth.C)
            + self.bg * dt
            + math.radians(c.gyro_noise_dps) * dt * imu.standard_normal(3)
        )
        dv = prev.C.T @ (truth.velocity_mps - prev.velocity_mps - GRAVITY_NED_MPS2 * dt)
        dv = dv + self.ba * dt + c.accel_noise_mps2 * dt * imu.standard_normal(3)
        self._gps_step()
        self._history.append(truth)
        fixes = math.floor(truth.time_s * c.gps_rate_hz + 1e-6)
        fix = fixes > self._fixes
        self._fixes = max(fixes, self._fixes)
        self._prev = truth
        return self._read(truth, dtheta, dv, fix=fix and len(self._history) == self.latency_steps + 1)

    def _read(self, truth: Truth, dtheta, dv, fix: bool) -> Reading:
        c, gps = self.cfg, self._rng["gps"]
        noise_p, noise_v = gps.standard_normal(3), gps.standard_normal(3)  # drawn every step
        then = self._history[0]
        pos = vel = None
        if fix and not self.out:
            pos = then.position_m + self.bgps + self.gps_pos_std * noise_p
            vel = then.velocity_mps + c.gps_vel_noise_mps * noise_v
        n = self.attitude_std * self._rng["attitude"].standard_normal(3)
        attitude = exp_so3(n + self.attitude_bias) @ truth.C
        baro = (
            -truth.position_m[2]
            + c.baro_drift_mps * truth.time_s
            + c.baro_noise_m * self._rng["baro"].standard_normal()
        )
        pitot = (
            c.airspeed_scale * truth.airspeed_mps
            + c.airspeed_bias_mps
            + c.airspeed_noise_mps * self._rng["pitot"].standard_normal()
        )
        return Reading(
            dtheta, dv, pos, vel, len(self._history) - 1, attitude, float(baro), float(pitot), self.out
        )
