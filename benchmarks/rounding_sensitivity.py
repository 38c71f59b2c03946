"""How far rounding alone moves the paper run: the sensitivity behind the suite's tolerances.

A closed loop with an iterative solver amplifies a change in the last bit: a different CPU or
library build (FMA contraction, SIMD width in numba/LLVM, numpy's kernels) rounds differently
and the trajectory moves by more than the rounding itself. This script measures that spread on
this machine by flying the paper scenario from starts a few ulps apart and prints the largest
distance from the unperturbed trajectory at any tick, per plant:

    python benchmarks/rounding_sensitivity.py [pointmass|jsbsim ...] [--starts N]

tests/test_reference_traces.py and tests/test_law_variants.py hold their cross-run comparisons
to a tolerance derived from this spread (see tests/reproducibility.py).
"""

import argparse

import numpy as np

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run

# the paper scenario's start: uav.position_m, airspeed_mps, heading_deg (JSBSim's initial
# conditions pass through geodetic coordinates, which round ulps of position away)
START = np.array([-600.0, -40.0, 70.0, 5.0, 0.0])


def settings(start: np.ndarray) -> tuple[str, ...]:
    position = ", ".join(repr(float(c)) for c in start[:3])
    return (
        f"uav.position_m=[{position}]",
        f"uav.airspeed_mps={float(start[3])!r}",
        f"uav.heading_deg={float(start[4])!r}",
    )


def positions(overrides: tuple[str, ...], plant: str) -> np.ndarray:
    trace = run(load_scenario("paper", overrides), plant, "nmpc").trace
    return np.column_stack([trace[k] for k in ("x_m", "y_m", "z_m")])


def perturbed_starts(count: int):
    """Starts 1 to 16 ulps away in one component at a time, in both directions."""
    for i in range(count):
        start = START.copy()
        n = len(START)
        axis, ulps, direction = i % n, 1 + (i // n) % 16, np.inf if (i // n) % 2 == 0 else -np.inf
        for _ in range(ulps):
            start[axis] = np.nextafter(start[axis], direction)
        yield start


def largest_spread_m(plant: str, starts: int) -> float:
    base = positions((), plant)
    worst = 0.0
    for start in perturbed_starts(starts):
        moved = positions(settings(start), plant)
        n = min(len(moved), len(base))
        worst = max(worst, float(np.linalg.norm(moved[:n] - base[:n], axis=1).max()))
        print(f"  {plant}: start {start.tolist()}: {worst:.3g} m so far", flush=True)
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*", default=["pointmass", "jsbsim"])
    parser.add_argument("--starts", type=int, default=24)
    args = parser.parse_args()
    for plant in args.plants:
        print(
            f"{plant}: largest spread over {args.starts} starts: {largest_spread_m(plant, args.starts):.3g} m"
        )


if __name__ == "__main__":
    main()
