"""Obstacle tracker: a constant-velocity Kalman filter per obstacle on the
positions back-projected from camera + range measurements and the navigation
solution. It is how the controllers learn that an obstacle moves: they never
see the scenario's ground truth.

Each axis of a track has the state [position, velocity] with the same
covariance (the measurement noise is taken isotropic), so one 2x2 covariance
serves all three axes. Tracks are immutable; ``update_tracks`` returns new ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from harness.config.scenario import Tracker as TrackerConfig

INITIAL_SPEED_STD_MPS = 10.0


@dataclass(frozen=True)
class Track:
    name: str
    time_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    covariance: np.ndarray  # 2x2 over (position, velocity), per axis
    last_measured_s: float

    def predicted_position(self, time_s: float) -> np.ndarray:
        return self.position_ned_m + self.velocity_ned_mps * (time_s - self.time_s)


def cv_initial_covariance(noise_var: float) -> np.ndarray:
    """A track born on one measured position: its speed is unknown up to a typical obstacle's."""
    return np.diag([noise_var, INITIAL_SPEED_STD_MPS**2])


@njit(cache=True)
def cv_predict(position, velocity, covariance, dt: float, accel_noise_mps2: float):
    """The constant-velocity model over ``dt``: (position, velocity, covariance), the covariance
    F P F' + Q with F = [[1, dt], [0, 1]] and Q the white-acceleration noise, written out (a
    tick's few 2 x 2 products cost more in numpy's overhead than in arithmetic). Shared with
    harness.perception.associate, whose tracks are the same filter under anonymous ids."""
    q = accel_noise_mps2**2
    p00, p01, p10, p11 = covariance[0, 0], covariance[0, 1], covariance[1, 0], covariance[1, 1]
    out = np.empty((2, 2))
    out[0, 0] = (p00 + dt * p10) + dt * (p01 + dt * p11) + q * dt**4 / 4
    out[0, 1] = p01 + dt * p11 + q * dt**3 / 2
    out[1, 0] = p10 + dt * p11 + q * dt**3 / 2
    out[1, 1] = p11 + q * dt**2
    return position + velocity * dt, velocity, out


@njit(cache=True)
def cv_update(position, velocity, covariance, z, noise_var: float):
    """The Kalman update on a measured position ``z`` of isotropic variance ``noise_var``."""
    s = covariance[0, 0] + noise_var
    k0, k1 = covariance[0, 0] / s, covariance[1, 0] / s
    innovation = z - position
    out = np.empty((2, 2))
    for j in range(2):
        out[0, j] = covariance[0, j] - k0 * covariance[0, j]
        out[1, j] = covariance[1, j] - k1 * covariance[0, j]
    return position + k0 * innovation, velocity + k1 * innovation, out


@njit(cache=True)
def cv_predict_update(
    position, velocity, covariance, dt: float, accel_noise_mps2: float, z, noise_var: float
):
    """``cv_predict`` then ``cv_update``, in one call (a track measured every tick)."""
    p, v, P = cv_predict(position, velocity, covariance, dt, accel_noise_mps2)
    return cv_update(p, v, P, z, noise_var)


def _predict(track: Track, time_s: float, config: TrackerConfig):
    return cv_predict(
        track.position_ned_m,
        track.velocity_ned_mps,
        track.covariance,
        time_s - track.time_s,
        config.accel_noise_mps2,
    )


def update_tracks(
    tracks: dict[str, Track], time_s: float, measured: dict[str, np.ndarray], config: TrackerConfig
) -> dict[str, Track]:
    """Tracks at ``time_s`` given this frame's measured NED positions by obstacle name.

    Unmeasured tracks coast for ``config.coast_s``, then are dropped. With the
    tracker disabled every obstacle is taken as static at its last measurement.
    """
    r = config.position_noise_m**2
    out: dict[str, Track] = {}
    for name, track in tracks.items():
        if name not in measured and time_s - track.last_measured_s <= config.coast_s:
            pos, vel, P = _predict(track, time_s, config)
            out[name] = Track(name, time_s, pos, vel, P, track.last_measured_s)
    for name, z in measured.items():
        z = np.asarray(z, float)
        if not config.enabled:
            out[name] = Track(name, time_s, z, np.zeros(3), np.diag([r, 0.0]), time_s)
            continue
        if name not in tracks:
            out[name] = Track(name, time_s, z, np.zeros(3), cv_initial_covariance(r), time_s)
            continue
        track = tracks[name]
        pos, vel, P = cv_predict_update(
            track.position_ned_m, track.velocity_ned_mps, track.covariance, time_s - track.time_s,
            config.accel_noise_mps2, z, r,
        )  # fmt: skip
        out[name] = Track(name, time_s, pos, vel, P, time_s)
    return out
