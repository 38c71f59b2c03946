"""How often can CMA-ES (as `harness falsify` runs it) find a failure set at a budget of 60 runs,
on ideal landscapes where the margin falls straight to the failure? The criterion first set for
falsification asked for >= 9 of 10 where uniform random search gets <= 5 of 10 (a failure set of at most ~1.2 % of the space).

    python studies/falsify-ceiling/run.py      (writes results.md beside this file)

The margin is the distance to a fixed point in the relevant coordinates minus the failure set's
radius (half-width for one coordinate), the other coordinates irrelevant: a cone, CMA-ES's best
case. 100 seeds each; the random column is the exact chance that 60 uniform draws hit the set.
"""

import sys
import time
from pathlib import Path

import numpy as np

from harness.falsify.optimisers import CmaSearch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from provenance import write_results  # noqa: E402

BUDGET, SEEDS = 60, 100
CENTRE = np.array([0.37, 0.61, 0.52, 0.44, 0.70])


def falsified(margin, dim: int, population: int, step_size: float, seed: int) -> bool:
    method, used = CmaSearch(dim, seed, population, step_size), 0
    while used < BUDGET:
        xs = method.ask(BUDGET - used)
        ys = [margin(x) for x in xs]
        if min(ys) < 0.0:
            return True
        used += len(xs)
        method.tell(xs, ys)
    return False


def main() -> None:
    started = time.perf_counter()
    cases, lines = [], []
    for width in (0.01, 0.005):
        cases.append(
            (
                f"1 relevant coordinate, slab {width:g} wide",
                width,
                lambda x, w=width: abs(x[0] - CENTRE[0]) - w / 2,
            )
        )
    for radius in (0.05, 0.04):
        area = np.pi * radius**2
        cases.append(
            (
                f"2 relevant coordinates, disc radius {radius:g}",
                area,
                lambda x, r=radius: np.hypot(*(x[:2] - CENTRE[:2])) - r,
            )
        )
    settings = [(6, 0.3), (6, 0.2), (4, 0.2)]
    lines.append(
        "| failure set | share of the space | random, 60 runs | dims | "
        + " | ".join(f"CMA-ES pop {p}, sigma {s}" for p, s in settings)
        + " |"
    )
    lines.append("|---|---|---|---|" + "---|" * len(settings))
    for label, share, margin in cases:
        for dim in (2, 3, 4):
            rates = [sum(falsified(margin, dim, p, s, seed) for seed in range(SEEDS)) for p, s in settings]
            random = 1.0 - (1.0 - share) ** BUDGET
            lines.append(
                f"| {label} | {share:.2%} | {random:.0%} | {dim} | "
                + " | ".join(f"{r} %" for r in rates)
                + " |"
            )
    body = "\n".join(lines)
    write_results(
        HERE / "results.md", "python studies/falsify-ceiling/run.py", time.perf_counter() - started, body
    )
    print(body)


if __name__ == "__main__":
    main()
