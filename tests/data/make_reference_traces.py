"""Fly the paper scenario on both plants and store the reference trajectories that
tests/test_reference_traces.py compares against (tests/data/paper_reference_traces.npz), with the
commit they were flown at. Regenerate only when a change of behaviour is intended, and say so in
the commit message: the test exists to catch the unintended ones.

    python tests/data/make_reference_traces.py
"""

import subprocess
from pathlib import Path

import numpy as np

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run

COLUMNS = ("t_s", "x_m", "y_m", "z_m", "u_gamma_cmd", "u_psi_cmd")
PLANTS = ("pointmass", "jsbsim")


def main() -> None:
    here = Path(__file__).parent
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True, check=True
    ).stdout.strip()
    arrays = {"commit": np.array(commit)}
    for plant in PLANTS:
        trace = run(load_scenario("paper"), plant, "nmpc").trace
        arrays.update({f"{plant}/{k}": np.asarray(trace[k]) for k in COLUMNS})
    np.savez_compressed(here / "paper_reference_traces.npz", **arrays)
    print(f"stored the paper scenario's trajectories on {', '.join(PLANTS)} at commit {commit}")


if __name__ == "__main__":
    main()
