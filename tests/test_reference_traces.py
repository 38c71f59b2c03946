"""The paper scenario's trajectory against a stored reference (tests/data/paper_reference_traces.npz,
made by the commit it names): a default that changes behaviour, or a faster plant loop that
flies differently, shows here with the largest difference."""

from pathlib import Path

import numpy as np
import pytest

from harness.closed_loop import run
from harness.scenario import load_scenario

REFERENCE = np.load(Path(__file__).parent / "data" / "paper_reference_traces.npz")
# The point-mass loop is deterministic arithmetic; JSBSim's may change its inner loop's order
# of operations (issue 15), so it is held to half a metre.
TOLERANCE_M = {"pointmass": 1e-6, "jsbsim": 0.5}


@pytest.mark.parametrize("plant", ["pointmass", "jsbsim"])
def test_paper_trajectory_matches_the_reference(plant):
    trace = run(load_scenario("paper"), plant, "nmpc").trace
    ref_t = REFERENCE[f"{plant}/t_s"]
    assert len(trace["t_s"]) == len(ref_t), f"{len(trace['t_s'])} ticks, the reference has {len(ref_t)}"
    here = np.column_stack([trace[k] for k in ("x_m", "y_m", "z_m")])
    ref = np.column_stack([REFERENCE[f"{plant}/{k}"] for k in ("x_m", "y_m", "z_m")])
    distance = np.linalg.norm(here - ref, axis=1)
    worst = int(np.argmax(distance))
    assert distance[worst] <= TOLERANCE_M[plant], (
        f"{plant}: {distance[worst]:.3g} m from the reference at t = {ref_t[worst]:.2f} s "
        f"(tolerance {TOLERANCE_M[plant]:g} m; reference from commit {REFERENCE['commit']})"
    )
