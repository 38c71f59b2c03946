"""The NMPC's cost and its costate gradient (eq. 23-36)."""

import math

import numpy as np
import pytest

from controllers.nmpc import Nmpc, NmpcConfig
from controllers.ocp import TERM_NAMES, _box_penalty, cost, cost_and_gradient, cost_terms, stage_cost
from controllers.types import ImageObject, Scene, VehicleState

pytestmark = pytest.mark.unit

H = 1e-6


def active_problem(gate: str):
    """An OCP with saturation, visibility and obstacle terms all active."""
    p = NmpcConfig(gate=gate).ocp_params(5.0, 695.0)
    # destination at 14 deg lateral (beyond l_sat), a static obstacle 3 deg off axis
    # at 80 m and a moving one 8 deg off axis at 150 m
    s0 = np.array(
        [
            0.03,
            0.2,
            695 * math.tan(math.radians(14)),
            30.0,
            400.0,
            695 * math.tan(math.radians(3)),
            10.0,
            80.0,
            -95.0,
            20.0,
            150.0,
        ]
    )
    vel = np.array([[0, 0, 0], [0, 0, 0], [-3.6, -4.4, 0.3]], float)
    rng = np.random.default_rng(0)
    U = np.column_stack([9.81 + 0.5 * rng.standard_normal(p.horizon), 0.3 * rng.standard_normal(p.horizon)])
    return s0, U, vel, p


def largest_gradient_error(s0, U, vel, p) -> float:
    """The costate gradient against central differences of the cost: the largest error
    relative to the largest component."""
    _, G = cost_and_gradient(s0, U, vel, p)
    G_num = np.zeros_like(U)
    for k in range(U.shape[0]):
        for i in range(2):
            e = np.zeros_like(U)
            e[k, i] = H
            G_num[k, i] = (cost(s0, U + e, vel, p) - cost(s0, U - e, vel, p)) / (2 * H)
    return float(np.max(np.abs(G - G_num)) / np.max(np.abs(G_num)))


@pytest.mark.parametrize("gate", ["paper", "smooth"])
def test_costate_gradient_matches_finite_differences(gate):
    s0, U, vel, p = active_problem(gate)
    terms = dict(zip(TERM_NAMES, cost_terms(s0, U, vel, p)))
    for name in ("saturation", "visibility", "obstacle", "tracking", "effort", "terminal"):
        assert terms[name] > 0.0, f"{name} should be active in this test"
    rel = largest_gradient_error(s0, U, vel, p)
    assert rel < 1e-6, f"largest relative gradient error {rel:.2e}"


def test_cost_and_gradient_agree_on_cost():
    s0, U, vel, p = active_problem("paper")
    assert cost_and_gradient(s0, U, vel, p)[0] == pytest.approx(cost(s0, U, vel, p), rel=1e-13)


def test_box_penalty_zero_inside_quadratic_outside():
    for x in np.linspace(-0.2, 0.2, 9):
        assert _box_penalty(x, -0.2, 0.2) == (0.0, 0.0)
    for excess in (1e-3, 0.1, 2.0):
        assert _box_penalty(0.2 + excess, -0.2, 0.2)[0] == pytest.approx(0.5 * excess**2, rel=1e-12)
        assert _box_penalty(-0.2 - excess, -0.2, 0.2)[0] == pytest.approx(0.5 * excess**2, rel=1e-12)


def _stage_terms(s, u, p):
    terms = np.zeros(len(TERM_NAMES))
    vel = np.zeros(((s.size - 2) // 3, 3))
    stage_cost(s, u, vel, p, terms, np.zeros(s.size), np.zeros(2))
    return dict(zip(TERM_NAMES, terms))


def test_input_penalty_eq23_on_table_ii_box():
    p = NmpcConfig().ocp_params(5.0, 695.0)
    s = np.array([0.0, 0.0, 0.0, 0.0, 500.0])
    assert _stage_terms(s, np.array([9.7, 0.19]), p)["saturation"] == 0.0
    got = _stage_terms(s, np.array([10.3, -0.5]), p)["saturation"]
    assert got == pytest.approx(p.mu_u * 0.5 * (0.2**2 + 0.3**2), rel=1e-12)


def test_visibility_penalty_eq24_zero_inside_quadratic_outside():
    p = NmpcConfig().ocp_params(5.0, 695.0)
    u = np.array([9.81, 0.0])
    inside = np.array([0.0, 0.0, 695 * math.tan(math.radians(9.9)), 0.0, 500.0])
    assert _stage_terms(inside, u, p)["visibility"] == 0.0
    for lat_deg, lon_deg in ((12.0, 0.0), (-11.0, 13.0)):
        s = np.array(
            [0.0, 0.0, 695 * math.tan(math.radians(lat_deg)), 695 * math.tan(math.radians(lon_deg)), 500.0]
        )
        excess = [max(0.0, abs(math.radians(a)) - p.los_sat) for a in (lat_deg, lon_deg)]
        expected = p.mu_los * 0.5 * sum(e**2 for e in excess)
        assert _stage_terms(s, u, p)["visibility"] == pytest.approx(expected, rel=1e-9)


def test_obstacle_threat_eq25_inside_gate_only():
    p = NmpcConfig().ocp_params(5.0, 695.0)
    u = np.array([9.81, 0.0])
    dest = [0.0, 0.0, 0.0, 0.0, 500.0]
    l = math.radians(5.0)
    inside = np.array(dest + [695 * math.tan(l), 0.0, 100.0])
    expected = p.mu_obs / ((l + p.eps) * (100.0 + p.eps))
    assert _stage_terms(inside, u, p)["obstacle"] == pytest.approx(expected, rel=1e-6)
    far = np.array(dest + [695 * math.tan(l), 0.0, 250.0])  # beyond z_th
    wide = np.array(dest + [695 * math.tan(math.radians(25)), 0.0, 100.0])  # beyond l_th
    assert _stage_terms(far, u, p)["obstacle"] == 0.0
    assert _stage_terms(wide, u, p)["obstacle"] == 0.0


def scene(dest_lat_deg=3.0, obstacles=()):
    return Scene(
        ImageObject("destination", 695 * math.tan(math.radians(dest_lat_deg)), 0.0, 400.0), tuple(obstacles)
    )


def test_solve_returns_named_terms_predictions_and_warm_start():
    nmpc = Nmpc(NmpcConfig(), 5.0, 695.0)
    vehicle = VehicleState(5.0, 0.0, 0.0, (0.0, 0.0, 0.0))
    res = nmpc.solve(vehicle, scene(), None)
    assert set(res.cost_terms) == set(TERM_NAMES)
    assert res.predicted_states.shape == (21, 5) and res.predicted_features.shape == (21, 2)
    assert res.memory.inputs.shape == (20, 2) and res.status in ("converged", "max_iterations")
    assert res.u[1] > 0.0  # destination to the right: turn right
    # solve is pure: the same inputs give the same answer
    again = nmpc.solve(vehicle, scene(), None)
    np.testing.assert_array_equal(res.u, again.u)
    # a warm start from its own solution needs no more iterations
    from controllers.nmpc import NmpcMemory

    warm = nmpc.solve(
        vehicle, scene(), NmpcMemory(np.vstack([res.memory.inputs[:1], res.memory.inputs[:-1]]))
    )
    assert warm.iterations <= res.iterations


def test_solver_decreases_cost_from_the_warm_start():
    s0, U, vel, p = active_problem("paper")
    from controllers.solvers import gradient_descent

    _, J, _, gnorm, _ = gradient_descent(s0, U, vel, p, 200, 1e-8, 1.0, 1e-4)
    assert cost(s0, U, vel, p) > J
    assert gnorm < np.linalg.norm(cost_and_gradient(s0, U, vel, p)[1])


def test_obstacle_ahead_right_turns_left():
    nmpc = Nmpc(NmpcConfig(), 5.0, 695.0)
    vehicle = VehicleState(5.0, 0.0, 0.0, (0.0, 0.0, 0.0))
    obstacle = ImageObject("o", 695 * math.tan(math.radians(2)), 0.0, 60.0)
    res = nmpc.solve(vehicle, scene(0.0, [obstacle]), None)
    assert res.u[1] < 0.0 and res.threat > 0.0


def test_applied_input_is_clipped_to_table_ii_and_flagged():
    cfg = NmpcConfig(mu_u=0.0, r=(0.0, 0.0))  # nothing keeps the optimum inside the box
    nmpc = Nmpc(cfg, 5.0, 695.0)
    vehicle = VehicleState(5.0, 0.0, 0.0, (0.0, 0.0, 0.0))
    res = nmpc.solve(vehicle, scene(9.0), None)
    assert res.clipped and abs(res.u_requested[1]) > cfg.u_psi_max_mps2
    assert res.u[1] == cfg.u_psi_max_mps2
