"""How often the rare-event methods' 95 % interval covers the reference, over many seeds: the
tests check 20 seeds per benchmark, which tell 95 % from 90 % only roughly.

    python benchmarks/ce_coverage.py [SEEDS] [METHOD]     # default 1000 seeds, cross-entropy

Prints, per benchmark of tests/reliability_problems.py: the reference, the spread of the
estimates relative to it, and the seeds whose interval covers it (3,000 evaluations each).
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reliability_problems import BENCHMARKS

from harness.estimation import estimate_probability


def coverage(seeds: int, method: str) -> None:
    for problem, (limit_state, marginals, reference) in BENCHMARKS.items():
        results = [
            estimate_probability(limit_state, marginals, method=method, budget=3000, confidence=0.95, seed=s)
            for s in range(seeds)
        ]
        covered = sum(r.ci_low <= reference <= r.ci_high for r in results)
        spread = np.std([r.probability for r in results]) / reference
        print(f"{problem:28s} P {reference:.3e}  spread {spread:.3f} of P  covered {covered} of {seeds}")


if __name__ == "__main__":
    coverage(
        int(sys.argv[1]) if len(sys.argv) > 1 else 1000, sys.argv[2] if len(sys.argv) > 2 else "cross-entropy"
    )
