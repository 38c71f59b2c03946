"""The loop's speed limit (harness bench: closed_loop.*_limit_rtf) measures the run it bounds:
recording the cores must not change what the run does, and every solve and step is counted."""

import math

import pytest

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run
from harness.tools.loop_limit import LIMIT_SCENARIO, loop_limit

pytestmark = pytest.mark.loop


def test_pointmass_limit_counts_the_runs_own_solves_and_steps():
    limit = loop_limit("pointmass", repeats=1)
    scenario = load_scenario(*LIMIT_SCENARIO)
    plain = run(scenario, "pointmass", "nmpc")
    ticks = len(plain.trace["t_s"])
    assert limit.flown_s == plain.final_state.time_s  # recording changed nothing
    assert limit.solves == ticks
    assert limit.plant_steps == ticks * scenario.pointmass.substeps
    assert limit.solve_s > 0 and limit.plant_core_s > 0
    assert math.isclose(limit.limit_rtf, limit.flown_s / (limit.solve_s + limit.plant_core_s))
