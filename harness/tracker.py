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

from .scenario import Tracker as TrackerConfig

_INITIAL_SPEED_STD_MPS = 10.0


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


def _predict(track: Track, time_s: float, config: TrackerConfig):
    dt = time_s - track.time_s
    F = np.array([[1.0, dt], [0.0, 1.0]])
    q = config.accel_noise_mps2**2
    Q = q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    return track.predicted_position(time_s), track.velocity_ned_mps, F @ track.covariance @ F.T + Q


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
            P0 = np.diag([r, _INITIAL_SPEED_STD_MPS**2])
            out[name] = Track(name, time_s, z, np.zeros(3), P0, time_s)
            continue
        pos, vel, P = _predict(tracks[name], time_s, config)
        gain = P[:, 0] / (P[0, 0] + r)
        innovation = z - pos
        out[name] = Track(
            name,
            time_s,
            pos + gain[0] * innovation,
            vel + gain[1] * innovation,
            P - np.outer(gain, P[0, :]),
            time_s,
        )
    return out
