"""Speed benchmarks (pytest-benchmark), apart from the unit tests:

    pytest benchmarks/ --benchmark-only

Compare ratios measured in one run; the machines are shared and noisy.
The full comparison with IPOPT and the closed loop is ``harness bench``.
"""

import pytest

from controllers.nmpc import Nmpc, NmpcConfig
from controllers.ocp import cost_and_gradient
from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run
from harness.tools.bench import collect


@pytest.fixture(scope="module")
def hard_instance():
    bank = collect("paper", "pointmass", ("duration_s=30",))
    return max((i for i in bank if "obstacle" in i.active), key=lambda i: len(i.s0))


def test_costate_gradient(benchmark, hard_instance):
    i = hard_instance
    benchmark(cost_and_gradient, i.s0, i.U0, i.vel, i.params)


@pytest.mark.parametrize("solver", ["bfgs", "gd"])
def test_solve(benchmark, hard_instance, solver):
    i = hard_instance
    nmpc = Nmpc(NmpcConfig(solver=solver), 5.0, 695.0)
    benchmark(nmpc.optimize, i.s0, i.U0, i.H0 if solver == "bfgs" else None, i.vel, i.params)


@pytest.mark.parametrize("plant", ["pointmass", "jsbsim"])
def test_closed_loop_paper(benchmark, plant):
    scenario = load_scenario("paper")
    run(scenario, plant, "nmpc")
    summary = benchmark.pedantic(lambda: run(scenario, plant, "nmpc").summary, rounds=3, iterations=1)
    assert summary["outcome"] == "reached"
