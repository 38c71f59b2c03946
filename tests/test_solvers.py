"""The solvers over the one OCP: BFGS (the fast one) and the paper's gradient
descent against independent references."""

import numpy as np
import pytest
from scipy.optimize import minimize

from controllers.nmpc import Nmpc, NmpcConfig, initial_state
from controllers.ocp import cost, cost_and_gradient
from controllers.solvers import CONVERGED, STALLED, STATUS_NAMES, bfgs, shift_inverse_hessian
from harness.tools.bench import collect

pytestmark = pytest.mark.loop


@pytest.fixture(scope="module")
def instances():
    """Real OCPs from a closed-loop run, with active obstacle terms among them."""
    bank = collect("paper", "pointmass", ("duration_s=30",))
    picks = [i for i in bank if "obstacle" in i.active][::15] + [i for i in bank if not i.active][::60]
    assert len(picks) >= 6
    return picks


def scipy_reference(inst):
    """L-BFGS-B from scipy on the same cost and gradient, converged tightly."""
    N = inst.U0.shape[0]

    def f(x):
        J, G = cost_and_gradient(inst.s0, x.reshape(N, 2), inst.vel, inst.params)
        return J, G.ravel()

    res = minimize(
        f,
        inst.U0.ravel(),
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": 20000, "ftol": 1e-15, "gtol": 1e-11},
    )
    return res.fun


def test_bfgs_reaches_the_reference_cost(instances):
    nmpc = Nmpc(NmpcConfig(solver="bfgs"), 5.0, 695.0)
    for inst in instances:
        U, J, _, _, status, _ = nmpc.optimize(inst.s0, inst.U0, inst.H0, inst.vel, inst.params)
        assert status in (CONVERGED, STALLED)
        ref = scipy_reference(inst)
        assert ref * (1 + 1e-3) + 1e-12 >= J, (J, ref)
        assert pytest.approx(cost(inst.s0, U, inst.vel, inst.params), rel=1e-12) == J


def test_paper_gradient_descent_decreases_towards_the_same_minimum(instances):
    nmpc = Nmpc(NmpcConfig(solver="gd", max_iterations=5000), 5.0, 695.0)
    for inst in instances[:3]:
        _, J, _, _, _, _ = nmpc.optimize(inst.s0, inst.U0, None, inst.vel, inst.params)
        assert cost(inst.s0, inst.U0, inst.vel, inst.params) >= J >= scipy_reference(inst) * (1 - 1e-9)


def test_bfgs_from_cold_and_warm_inverse_hessians(instances):
    inst = instances[0]
    p = inst.params
    cold = bfgs(inst.s0, inst.U0, inst.vel, p, np.zeros((0, 0)), 500, 1e-9, 1e-4)
    warm = bfgs(inst.s0, inst.U0, inst.vel, p, shift_inverse_hessian(cold[5]), 500, 1e-9, 1e-4)
    assert warm[1] == pytest.approx(cold[1], rel=1e-6)
    H = cold[5]
    np.testing.assert_allclose(H, H.T, atol=1e-9 * np.abs(H).max())
    assert np.all(np.linalg.eigvalsh(0.5 * (H + H.T)) > 0)  # BFGS keeps it positive definite


def test_the_fused_solve_is_the_step_by_step_solve():
    """``Nmpc.solve`` with BFGS runs warm start, solve, clip and report in one compiled call; the
    step-by-step path (``warm_start``, ``optimize``, the clip, ``report``) gives the same result
    to the bit, cold and warm, clipped or not."""
    from controllers.ocp import report
    from controllers.types import ImageObject, Scene, VehicleState

    nmpc = Nmpc(NmpcConfig(solver="bfgs"), 15.0, 695.0)
    vehicle = VehicleState(15.0, 0.05, 0.3, (0.0, 0.0, -70.0))
    scene = Scene(
        ImageObject("destination", 60.0, -20.0, 400.0),
        (ImageObject("obstacle", -15.0, 8.0, 120.0, (1.0, -0.5, 0.0)),),
    )
    memory = None
    for _ in range(3):
        fused = nmpc.solve(vehicle, scene, memory)
        p = nmpc.params_for(vehicle, scene)
        s0, vel = initial_state(vehicle, scene, nmpc.config.depth_floor_m)
        U, _, iterations, _, status, H = nmpc.optimize(s0, *nmpc.warm_start(vehicle, memory), vel, p)
        np.testing.assert_array_equal(fused.memory.inputs, U)
        np.testing.assert_array_equal(fused.memory.inverse_hessian, H)
        np.testing.assert_array_equal(fused.u_requested, U[0])
        np.testing.assert_array_equal(fused.u, np.clip(U[0], nmpc._lower, nmpc._upper))
        terms, S, los = report(s0, U, vel, p)
        assert list(fused.cost_terms.values()) == terms.tolist()
        np.testing.assert_array_equal(fused.predicted_states, S)
        np.testing.assert_array_equal(fused.predicted_features, los)
        assert (fused.iterations, fused.status) == (iterations, STATUS_NAMES[status])
        memory = fused.memory
    assert fused.clipped  # a destination 5 deg off at 400 m asks for more turn than u_psi_max


def test_a_solve_that_is_not_finite_falls_back_to_level_flight():
    from controllers.types import ImageObject, Scene, VehicleState

    nmpc = Nmpc(NmpcConfig(solver="bfgs"), 15.0, 695.0)
    vehicle = VehicleState(15.0, 0.0, 0.0, (0.0, 0.0, -70.0))
    result = nmpc.solve(vehicle, Scene(ImageObject("destination", float("nan"), 0.0, 400.0)), None)
    assert result.status == "nonfinite"
    np.testing.assert_array_equal(result.memory.inputs, nmpc.warm_start(vehicle, None)[0])
    assert result.memory.inverse_hessian is None


def test_a_zero_divisor_in_the_compiled_cost_is_a_nonfinite_solve_not_an_exception():
    # Under numpy's error model (controllers.compiled) a zero focal length gives inf/NaN in the
    # image dynamics; the solver reports it as it reports any non-finite cost.
    from controllers.types import ImageObject, Scene, VehicleState

    nmpc = Nmpc(NmpcConfig(solver="bfgs"), 15.0, 0.0)
    vehicle = VehicleState(15.0, 0.0, 0.0, (0.0, 0.0, -70.0))
    result = nmpc.solve(vehicle, Scene(ImageObject("destination", 0.0, 0.0, 400.0)), None)
    assert result.status == "nonfinite"


def test_ipopt_formulation_is_the_same_cost(instances):
    pytest.importorskip("casadi")
    from harness.tools.bench_ipopt import IpoptReference

    rng = np.random.default_rng(0)
    for inst in instances:
        ref = IpoptReference(inst.params)
        for _ in range(3):
            U = inst.U0 + rng.normal(scale=0.05, size=inst.U0.shape)
            ours = cost(inst.s0, U, inst.vel, inst.params)
            assert ref.cost(inst.s0, U, inst.vel, inst.params.airspeed) == pytest.approx(ours, rel=1e-9)
