"""Solvers over the one OCP of ``ocp.py``. Each takes (s0, U0, vel, params, ...) and
returns (U, J, iterations, gradient_norm, status code)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .ocp import cost, cost_and_gradient

CONVERGED, MAX_ITERATIONS, STALLED, NONFINITE = 0, 1, 2, 3
STATUS_NAMES = ("converged", "max_iterations", "line_search_stalled", "nonfinite")


@njit(cache=True)
def gradient_descent(s0, U0, vel, p, max_iterations, gradient_tol, initial_step, armijo_c):
    """The paper's gradient descent (section III-D) with Armijo backtracking.

    Step: U <- U - t dJ/dU, with t halved until J decreases by at least
    armijo_c * t * |dJ/dU|^2 (sufficient decrease), then doubled as the next
    trial step. Stops when |dJ/dU| < gradient_tol, when no step of at least
    1e-12 * initial_step decreases J (a kink of the penalties or the gate),
    or after max_iterations.
    """
    U = U0.copy()
    J, G = cost_and_gradient(s0, U, vel, p)
    if not np.isfinite(J):
        return U, J, 0, np.inf, NONFINITE
    t = initial_step
    for it in range(max_iterations):
        g2 = (G * G).sum()
        gnorm = np.sqrt(g2)
        if gnorm < gradient_tol:
            return U, J, it, gnorm, CONVERGED
        while True:
            trial = U - t * G
            J_trial = cost(s0, trial, vel, p)
            if np.isfinite(J_trial) and J_trial <= J - armijo_c * t * g2:
                break
            t *= 0.5
            if t < 1e-12 * initial_step:
                return U, J, it, gnorm, STALLED
        U = trial
        J, G = cost_and_gradient(s0, U, vel, p)
        t *= 2.0
    return U, J, max_iterations, np.sqrt((G * G).sum()), MAX_ITERATIONS
