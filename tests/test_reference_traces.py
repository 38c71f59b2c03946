"""The paper scenario's trajectory against a stored reference (tests/data/paper_reference_traces.npz,
made by the commit it names): a default that changes behaviour, or a faster plant loop that
flies differently, shows here with the largest difference.

The reference was flown on another machine, so the comparison allows rounding's spread
(tests/rounding.py derives ROUNDING_TOLERANCE_M from a measured sensitivity); the same run
twice on this machine must be bit-identical."""

from pathlib import Path

import numpy as np
import pytest
from rounding import ROUNDING_TOLERANCE_M

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run

pytestmark = pytest.mark.loop

REFERENCE = np.load(Path(__file__).parent / "data" / "paper_reference_traces.npz")
PLANTS = ["pointmass", "jsbsim"]


@pytest.fixture(scope="module")
def paper_traces(flown_run):
    """The session's paper runs (shared with the other files that read them); the test of the
    same run twice flies its own second one."""
    return {plant: flown_run("paper", plant, "nmpc").trace for plant in PLANTS}


@pytest.mark.parametrize("plant", PLANTS)
def test_the_same_run_twice_is_bit_identical(plant, paper_traces):
    again = run(load_scenario("paper"), plant, "nmpc").trace
    first = paper_traces[plant]
    assert again.keys() == first.keys()
    for key in first:
        if key != "solve_ms":  # wall-clock time
            np.testing.assert_array_equal(again[key], first[key], err_msg=key)


@pytest.mark.parametrize("plant", PLANTS)
def test_paper_trajectory_matches_the_reference(plant, paper_traces):
    trace = paper_traces[plant]
    ref_t = REFERENCE[f"{plant}/t_s"]
    assert len(trace["t_s"]) == len(ref_t), f"{len(trace['t_s'])} ticks, the reference has {len(ref_t)}"
    here = np.column_stack([trace[k] for k in ("x_m", "y_m", "z_m")])
    ref = np.column_stack([REFERENCE[f"{plant}/{k}"] for k in ("x_m", "y_m", "z_m")])
    distance = np.linalg.norm(here - ref, axis=1)
    worst = int(np.argmax(distance))
    assert distance[worst] <= ROUNDING_TOLERANCE_M, (
        f"{plant}: {distance[worst]:.3g} m from the reference at t = {ref_t[worst]:.2f} s "
        f"(tolerance {ROUNDING_TOLERANCE_M:g} m; reference from commit {REFERENCE['commit']})"
    )
