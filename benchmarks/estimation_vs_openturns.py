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
import time

import numpy as np
import openturns as ot
from scipy import integrate, stats

from harness.estimation import estimate_probability


def four_branch(x):
    x0, x1 = x[:, 0], x[:, 1]
    offset = 7 / math.sqrt(2)
    return np.min(
        [
            3 + 0.1 * (x0 - x1) ** 2 - (x0 + x1) / math.sqrt(2),
            3 + 0.1 * (x0 - x1) ** 2 + (x0 + x1) / math.sqrt(2),
            x0 - x1 + offset,
            x1 - x0 + offset,
        ],
        axis=0,
    )


def capacity_minus_load(x):
    return x[:, 0] - x[:, 1]


CAPACITY, LOAD = stats.lognorm(s=0.1, scale=6.0), stats.weibull_min(c=8.0, scale=3.5)
BENCHMARKS = {
    "four-branch": (
        four_branch,
        [stats.norm()] * 2,
        [ot.Normal(0, 1), ot.Normal(0, 1)],
        2.222795066194439887e-3,
    ),
    "lognormal vs Weibull": (
        capacity_minus_load,
        [CAPACITY, LOAD],
        # OpenTURNS LogNormal(muLog, sigmaLog, gamma); WeibullMin(beta=scale, alpha=shape)
        [ot.LogNormal(math.log(6.0), 0.1), ot.WeibullMin(3.5, 8.0)],
        integrate.quad(lambda s: LOAD.pdf(s) * CAPACITY.cdf(s), 0, 30, points=[3.5, 6.0], limit=200)[0],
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
