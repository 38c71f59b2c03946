"""harness.estimation against OpenTURNS on two reliability benchmarks (not a test).

    pip install openturns
    PYTHONPATH=. python benchmarks/estimation_vs_openturns.py [--seeds 10]

For each benchmark and method: the median estimate over the seeds, the median number of limit-state
rows evaluated and the median wall time of one estimate. Ours: subset and cross-entropy at a
budget of 3,000. OpenTURNS: SubsetSampling (p0 = 0.1, 540 samples a level, like ours at that
budget) and StandardSpaceCrossEntropyImportanceSampling (rho = 0.1, 500 samples a step), which
have no total budget: their evaluations are counted, not capped.
"""

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import openturns as ot
from scipy import stats

from harness.estimation import estimate_probability

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reliability_problems import (
    CAPACITY,
    FOUR_BRANCH_P,
    LOAD,
    capacity_load_reference,
    capacity_minus_load,
    four_branch,
)

BENCHMARKS = {
    "four-branch": (
        four_branch,
        [stats.norm()] * 2,
        [ot.Normal(0, 1), ot.Normal(0, 1)],
        FOUR_BRANCH_P,
    ),
    "lognormal vs Weibull": (
        capacity_minus_load,
        [CAPACITY, LOAD],
        # OpenTURNS LogNormal(muLog, sigmaLog, gamma); WeibullMin(beta=scale, alpha=shape)
        [ot.LogNormal(math.log(6.0), 0.1), ot.WeibullMin(3.5, 8.0)],
        capacity_load_reference(),
    ),
}


def openturns_event(limit_state, ot_marginals, counter):
    def vectorised(sample):
        x = np.asarray(sample)
        counter[0] += len(x)
        return limit_state(x).reshape(-1, 1)

    function = ot.PythonFunction(len(ot_marginals), 1, func_sample=vectorised)
    vector = ot.CompositeRandomVector(function, ot.RandomVector(ot.JointDistribution(ot_marginals)))
    return ot.ThresholdEvent(vector, ot.LessOrEqual(), 0.0)


def run_openturns(method, limit_state, ot_marginals, seed):
    ot.RandomGenerator.SetSeed(seed)
    counter = [0]
    event = openturns_event(limit_state, ot_marginals, counter)
    if method == "SubsetSampling":
        algo = ot.SubsetSampling(event)
        algo.setConditionalProbability(0.1)
        algo.setMaximumOuterSampling(540)
        algo.setBlockSize(1)
    else:
        algo = ot.StandardSpaceCrossEntropyImportanceSampling(event, 0.1)
        algo.setMaximumOuterSampling(500)
    algo.run()
    return algo.getResult().getProbabilityEstimate(), counter[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    seeds = range(parser.parse_args().seeds)
    print("| benchmark | reference p | method | median estimate | median evaluations | median time (s) |")
    print("|---|---|---|---|---|---|")
    for name, (limit_state, marginals, ot_marginals, reference) in BENCHMARKS.items():
        rows = []
        for method in ("subset", "cross-entropy"):
            runs = []
            for seed in seeds:
                start = time.perf_counter()
                r = estimate_probability(limit_state, marginals, method=method, budget=3000, seed=seed)
                runs.append((r.probability, r.evaluations, time.perf_counter() - start))
            rows.append((f"ours {method}", runs))
        for method in ("SubsetSampling", "StandardSpaceCrossEntropyImportanceSampling"):
            runs = []
            for seed in seeds:
                start = time.perf_counter()
                p, n = run_openturns(method, limit_state, ot_marginals, seed)
                runs.append((p, n, time.perf_counter() - start))
            rows.append((f"OpenTURNS {method}", runs))
        for label, runs in rows:
            p, n, t = (statistics.median(column) for column in zip(*runs))
            print(f"| {name} | {reference:.4g} | {label} | {p:.4g} | {n:.0f} | {t:.3f} |")


if __name__ == "__main__":
    main()
