"""The solvers over the one OCP: BFGS (the fast one) and the paper's gradient
descent against independent references."""

import numpy as np
import pytest
from scipy.optimize import minimize

from controllers.nmpc import Nmpc, NmpcConfig
from controllers.ocp import cost, cost_and_gradient
from controllers.solvers import CONVERGED, STALLED, bfgs, shift_inverse_hessian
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
