"""Design model against the geometry it stands for: eq. (2), (6), (8) and the
depth dynamics checked by finite differences of the projected geometry."""

import math

import numpy as np
import pytest

from controllers.design_model import (
    GRAVITY_MPS2,
    camera_axes,
    image_jacobian,
    line_of_sight,
    state_dynamics,
    state_dynamics_vjp,
    vehicle_dynamics,
)

pytestmark = pytest.mark.unit

F = 695.0
H = 1e-5


def features(x_v, p_obj):
    """Exact (gam, psi, U, V, Z) of an object seen by the design model's camera."""
    C = camera_axes(x_v[1], x_v[2])
    p = C @ (p_obj - x_v[3:])
    return np.array([x_v[1], x_v[2], F * p[0] / p[2], F * p[1] / p[2], p[2]])


def relative_error(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def test_camera_axes_are_a_rotation_with_optical_axis_along_velocity():
    gam, psi = 0.2, -1.1
    C = camera_axes(gam, psi)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(C) == pytest.approx(1.0)
    x = np.array([5.0, gam, psi, 0, 0, 0])
    v = vehicle_dynamics(x, np.array([GRAVITY_MPS2, 0.0]), GRAVITY_MPS2)[3:]
    np.testing.assert_allclose(C[2], v / np.linalg.norm(v), atol=1e-12)
    # level flight north: right is east, down is down
    np.testing.assert_allclose(camera_axes(0.0, 0.0), [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-12)


def test_eq1_climb_reduces_z_in_ned():
    xdot = vehicle_dynamics(np.array([5.0, 0.1, 0.0, 0, 0, 0]), np.array([9.81, 0.0]), 9.81)
    assert xdot[5] == pytest.approx(-5.0 * math.sin(0.1))


@pytest.mark.parametrize("seed", range(5))
def test_image_jacobian_matches_point_motion(seed):
    """Eq. (6): dp/dt = J_p [T; Omega] for P' = -Omega x P - T (eq. 3)."""
    rng = np.random.default_rng(seed)
    P = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(20, 200)])
    T, Om = rng.normal(size=3) * 5, rng.normal(size=3) * 0.3
    Pdot = -np.cross(Om, P) - T
    proj = lambda q: np.array([F * q[0] / q[2], F * q[1] / q[2]])
    numeric = (proj(P + H * Pdot) - proj(P - H * Pdot)) / (2 * H)
    U, V = proj(P)
    analytic = image_jacobian(U, V, P[2], F) @ np.concatenate([T, Om])
    assert relative_error(analytic, numeric) < 1e-6


@pytest.mark.parametrize("seed", range(8))
def test_uav_to_image_dynamics_match_projected_geometry(seed):
    """Eq. (8) with depth and object motion: d/dt of the exact projection."""
    rng = np.random.default_rng(seed)
    V = 5.0
    x_v = np.array([V, rng.uniform(-0.3, 0.3), rng.uniform(-3, 3), *rng.uniform(-50, 50, 3)])
    u = np.array([GRAVITY_MPS2 + rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)])
    C = camera_axes(x_v[1], x_v[2])
    p_obj = x_v[3:] + C.T @ np.array([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(30, 250)])
    v_obj = rng.normal(size=3) * 3 if seed % 2 else np.zeros(3)
    xdot = vehicle_dynamics(x_v, u, GRAVITY_MPS2)
    numeric = (features(x_v + H * xdot, p_obj + H * v_obj) - features(x_v - H * xdot, p_obj - H * v_obj)) / (
        2 * H
    )
    s = features(x_v, p_obj)
    analytic = state_dynamics(s, u, v_obj[None, :], V, GRAVITY_MPS2, F, 1.0)
    assert relative_error(analytic[2:], numeric[2:]) < 1e-6
    assert relative_error(analytic[:2], numeric[:2]) < 1e-6


def test_paper_eq8_is_the_level_flight_static_case():
    """At gam = 0 and a static point our dynamics reduce to eq. (8) with its
    omega_x / omega_y read in our camera axes (erratum 2)."""
    U, V, Z, Vel = 40.0, -25.0, 120.0, 5.0
    u = np.array([9.9, 0.15])
    s = np.array([0.0, 0.3, U, V, Z])
    ours = state_dynamics(s, u, np.zeros((1, 3)), Vel, GRAVITY_MPS2, F, 1.0)
    gam_dot, psi_dot = (u[0] - GRAVITY_MPS2) / Vel, u[1] / Vel
    J = image_jacobian(U, V, Z, F)
    expected = J @ np.array([0, 0, Vel, gam_dot, psi_dot, 0.0])  # omega = [gam', psi', 0]
    np.testing.assert_allclose(ours[2:4], expected, rtol=1e-12)


def test_vjp_matches_finite_difference_jacobian():
    rng = np.random.default_rng(3)
    s = np.array([0.1, 0.4, 30.0, -20.0, 300.0, -50.0, 35.0, 80.0, 10.0, 5.0, 40.0])
    vel = np.array([[0, 0, 0], [-3.6, -4.4, 0.0], [1.0, 2.0, -0.5]])
    u = np.array([9.9, 0.12])
    lam = rng.normal(size=s.size)
    ds, du = state_dynamics_vjp(s, u, vel, lam, 5.0, GRAVITY_MPS2, F, 1.0)
    f = lambda s_, u_: lam @ state_dynamics(s_, u_, vel, 5.0, GRAVITY_MPS2, F, 1.0)
    ds_num = np.array([(f(s + H * e, u) - f(s - H * e, u)) / (2 * H) for e in np.eye(s.size)])
    du_num = np.array([(f(s, u + H * e) - f(s, u - H * e)) / (2 * H) for e in np.eye(2)])
    assert relative_error(ds, ds_num) < 1e-6
    assert relative_error(du, du_num) < 1e-6


def test_line_of_sight_uses_horizontal_for_lateral():
    """Erratum 1: l_lat from U_s, l_lon from V_s."""
    lat, lon = line_of_sight(F, -F, F)
    assert lat == pytest.approx(math.pi / 4) and lon == pytest.approx(-math.pi / 4)
