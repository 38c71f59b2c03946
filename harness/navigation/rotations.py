"""SO(3) helpers for the filter: skew, exponential and logarithm maps, the right Jacobian."""

from __future__ import annotations

import math

import numpy as np


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(v) -> np.ndarray:
    """Rotation matrix of the rotation vector ``v`` (Rodrigues)."""
    v = np.asarray(v, float)
    a = math.sqrt(float(v @ v))
    K = skew(v)
    if a < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(a) / a * K + (1.0 - math.cos(a)) / (a * a) * K @ K


def log_so3(R) -> np.ndarray:
    """Rotation vector of the rotation matrix ``R`` (angles below pi)."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    a = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if a < 1e-8:
        return 0.5 * w
    return a / (2.0 * math.sin(a)) * w


def right_jacobian(v) -> np.ndarray:
    """J_r(v): exp(v + d) = exp(v) exp(J_r(v) d) to first order in d."""
    v = np.asarray(v, float)
    a = math.sqrt(float(v @ v))
    K = skew(v)
    if a < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    return np.eye(3) - (1.0 - math.cos(a)) / (a * a) * K + (a - math.sin(a)) / (a**3) * K @ K
