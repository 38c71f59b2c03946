"""The rare-event estimators on the reliability benchmarks of tests/reliability_problems.py
(analytic limit states with known probabilities; no simulation): per benchmark and method, the
median estimate over seeds 0-19 and how many of their 95 % intervals cover the reference, as
the tests check, then the coverage over many more seeds. Budget 3,000 evaluations a run; mc only
where P >= 1e-3 (below, 3,000 runs see no failure). Writes results.md beside this file.

    python studies/estimation-benchmarks/run.py [--many-ce 1000] [--many-subset 200]
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE.parents[1] / "tests")]
from provenance import publish  # noqa: E402
from reliability_problems import BENCHMARKS  # noqa: E402

from harness.estimation import estimate_probability  # noqa: E402

METHODS = ("mc", "subset", "cross-entropy")
BUDGET = 3000


def results(problem: str, method: str, seeds) -> list:
    limit_state, marginals, _ = BENCHMARKS[problem]
    return [
        estimate_probability(limit_state, marginals, method=method, budget=BUDGET, confidence=0.95, seed=s)
        for s in seeds
    ]


def covered(rs, reference: float) -> int:
    return sum(r.ci_low <= reference <= r.ci_high for r in rs)


def applies(method: str, reference: float) -> bool:
    return method != "mc" or reference >= 1e-3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--many-ce", type=int, default=1000, help="seeds of cross-entropy's coverage")
    parser.add_argument("--many-subset", type=int, default=200, help="seeds of subset's coverage")
    args = parser.parse_args()
    started = time.perf_counter()
    lines = [
        f"Seeds 0-19, budget {BUDGET:,}, 95 % intervals:",
        "",
        "| benchmark (reference p) | median estimate: mc / subset / cross-entropy | coverage of 20 |",
        "|---|---|---|",
    ]
    for problem, (_, _, reference) in BENCHMARKS.items():
        medians, coverage = [], []
        for method in METHODS:
            if not applies(method, reference):
                medians.append("-")
                coverage.append("-")
                continue
            rs = results(problem, method, range(20))
            medians.append(f"{np.median([r.probability for r in rs]):.3g}")
            coverage.append(str(covered(rs, reference)))
        lines.append(f"| {problem} ({reference:.4g}) | {' / '.join(medians)} | {' / '.join(coverage)} |")
    many = {"cross-entropy": args.many_ce, "subset": args.many_subset}
    lines += [
        "",
        "Coverage over many seeds (" + ", ".join(f"{m}: seeds 0-{n - 1}" for m, n in many.items()) + "):",
        "",
        "| benchmark | " + " | ".join(many) + " |",
        "|---|" + "---|" * len(many),
    ]
    for problem, (_, _, reference) in BENCHMARKS.items():
        cells = [f"{covered(results(problem, m, range(n)), reference)} of {n}" for m, n in many.items()]
        lines.append(f"| {problem} | {' | '.join(cells)} |")
    body = "\n".join(lines)
    command = "python studies/estimation-benchmarks/run.py" + (
        f" --many-ce {args.many_ce} --many-subset {args.many_subset}"
        if (args.many_ce, args.many_subset) != (1000, 200)
        else ""
    )
    return publish(HERE / "results.md", command, started, body)


if __name__ == "__main__":
    sys.exit(main())
