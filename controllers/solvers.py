"""Solvers over the one OCP of ``ocp.py``. Each takes (s0, U0, vel, params, ...) and
returns (U, J, iterations, gradient_norm, status code)."""

from __future__ import annotations

import numpy as np

from .compiled import compiled
from .ocp import cost, cost_and_gradient, report

CONVERGED, MAX_ITERATIONS, STALLED, NONFINITE = 0, 1, 2, 3
_STAGNATION = 1e-10  # relative cost decrease below which a tiny step counts as no progress
STATUS_NAMES = ("converged", "max_iterations", "line_search_stalled", "nonfinite")


@compiled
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


@compiled
def bfgs(s0, U0, vel, p, H0, max_iterations, gradient_tol, armijo_c):
    """Quasi-Newton over the same cost and costate gradient: BFGS on the inverse
    Hessian (dense, 2N x 2N), Armijo backtracking from the unit step.

    ``H0`` is the starting inverse Hessian: the previous solve's, shifted by one
    stage (``shift_inverse_hessian``), or an empty array for the identity scaled
    by s'y / y'y after the first step (Nocedal & Wright, eq. 6.20). A direction
    that is not a descent direction restarts from that scaled identity. Same
    stopping rules and status codes as ``gradient_descent``; returns the final
    inverse Hessian as a sixth value.
    """
    N = U0.shape[0]
    n = 2 * N
    x = U0.copy().reshape(n)
    J, G = cost_and_gradient(s0, x.reshape(N, 2), vel, p)
    g = G.reshape(n).copy()
    if not np.isfinite(J):
        return x.reshape(N, 2), J, 0, np.inf, NONFINITE, np.eye(n)
    warm = H0.shape[0] == n
    H = H0.copy() if warm else np.eye(n)
    scale = 1.0
    first = not warm
    stagnant = 0
    for it in range(max_iterations):
        gnorm = np.sqrt(g @ g)
        if gnorm < gradient_tol:
            return x.reshape(N, 2), J, it, gnorm, CONVERGED, H
        d = -(H @ g)
        slope = g @ d
        if slope >= 0.0:  # not a descent direction: restart
            H = np.eye(n) * scale
            d = -scale * g
            slope = g @ d
        t = 1.0
        while True:
            trial = x + t * d
            J_trial = cost(s0, trial.reshape(N, 2), vel, p)
            if np.isfinite(J_trial) and J_trial <= J + armijo_c * t * slope:
                break
            # minimiser of the quadratic through J, slope and J_trial, kept in [0.1 t, 0.5 t]:
            # a jump of the cost (the paper's gate) shrinks the step in one go
            curvature = J_trial - J - slope * t if np.isfinite(J_trial) else np.inf
            t_quad = -slope * t * t / (2.0 * curvature) if curvature > 0.0 else 0.5 * t
            t = min(0.5 * t, max(0.1 * t, t_quad))
            if t < 1e-10:
                return x.reshape(N, 2), J, it, gnorm, STALLED, H
        J_new, G_new = cost_and_gradient(s0, trial.reshape(N, 2), vel, p)
        g_new = G_new.reshape(n).copy()
        step = trial - x
        y = g_new - g
        sy = step @ y
        if sy > 1e-12 * np.sqrt((step @ step) * (y @ y)):
            if first:
                scale = sy / (y @ y)
                H = np.eye(n) * scale
                first = False
            rho = 1.0 / sy
            Hy = H @ y
            a = rho * rho * (y @ Hy) + rho
            # H+ = (I - rho s y') H (I - rho y s') + rho s s', in place
            for i in range(n):
                si, hi = step[i], Hy[i]
                for j in range(n):
                    H[i, j] += a * si * step[j] - rho * (hi * step[j] + si * Hy[j])
        # stagnation: on the paper's gate the infimum sits on a jump of the cost and is not
        # attained; the steps shrink towards it without gaining anything
        if J - J_new <= _STAGNATION * max(1.0, abs(J)) and t < 1e-3:
            stagnant += 1
            if stagnant >= 3:
                return trial.reshape(N, 2), J_new, it + 1, np.sqrt(g_new @ g_new), STALLED, H
        else:
            stagnant = 0
        x, g, J = trial, g_new, J_new
    return x.reshape(N, 2), J, max_iterations, np.sqrt(g @ g), MAX_ITERATIONS, H


@compiled
def shift_inverse_hessian(H):
    """The previous solve's inverse Hessian moved one stage on, as the shifted
    input sequence is: the last stage gets the mean of the diagonal, uncoupled."""
    n = H.shape[0]
    out = np.zeros_like(H)
    for i in range(n - 2):  # element by element: see ocp.rollout
        for j in range(n - 2):
            out[i, j] = H[i + 2, j + 2]
    fill = np.trace(H) / n
    out[n - 2, n - 2] = out[n - 1, n - 1] = fill
    return out


@compiled
def warm_started_bfgs(
    s0, U_prev, H_prev, shift, vel, p, max_iterations, gradient_tol, armijo_c, lower, upper
):
    """The NMPC's BFGS solve in one compiled call: the warm start (with ``shift``, ``U_prev`` and
    ``H_prev`` moved one stage on, ``shift_inverse_hessian``; without, ``U_prev`` as it is and
    an empty ``H_prev`` for the scaled identity), ``bfgs``, the first input clipped to
    [lower, upper] and the solution's ``report``. Returns (U, iterations, gradient norm, status,
    inverse Hessian, u requested, u issued, cost terms, predicted states, their LOS angles,
    finite). Where the solution is not finite (``finite`` False) the rest is unset: the caller
    falls back. One call, because each call from Python unboxes the OCP's parameters anew: the
    kernels called one by one cost about a tenth of a solve more."""
    N = U_prev.shape[0]
    U0 = np.empty_like(U_prev)
    if shift:
        for k in range(N - 1):  # element by element: see ocp.rollout
            U0[k, 0], U0[k, 1] = U_prev[k + 1, 0], U_prev[k + 1, 1]
        U0[N - 1, 0], U0[N - 1, 1] = U_prev[N - 1, 0], U_prev[N - 1, 1]
    else:
        for k in range(N):
            U0[k, 0], U0[k, 1] = U_prev[k, 0], U_prev[k, 1]
    H0 = shift_inverse_hessian(H_prev) if shift and H_prev.shape[0] > 0 else H_prev
    U, _, iterations, gnorm, status, H = bfgs(s0, U0, vel, p, H0, max_iterations, gradient_tol, armijo_c)
    requested, issued = np.empty(2), np.empty(2)
    finite = status != NONFINITE and np.isfinite(U.sum())
    if not finite:
        return U, iterations, gnorm, status, H, requested, issued, np.empty(0), U, U, False
    for i in range(2):
        requested[i] = U[0, i]
        issued[i] = min(max(U[0, i], lower[i]), upper[i])
    terms, S, los = report(s0, U, vel, p)
    return U, iterations, gnorm, status, H, requested, issued, terms, S, los, True
