"""The falsification methods on analytic landscapes (no simulation): each landscape's failure
set is known, so uniform random search's rate is exact, 1 - (1 - v)^budget for a failure volume
v. 100 seeds per landscape and method at the budget of 40; writes results.md beside this file.

    python studies/falsify-landscapes/run.py

The landscapes are tests/falsification_landscapes.py's, which tests/test_optimisers.py checks.
"""

import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE.parents[1] / "tests")]

from falsification_landscapes import BUDGET, LANDSCAPES, failure_volume, rates, uniform_rate  # noqa: E402
from provenance import write_results  # noqa: E402

METHODS = ("portfolio", "cmaes", "random")


def table() -> str:
    lines = [
        f"Budget {BUDGET} runs, seeds 0-99; each cell: falsification rate, median runs to the first "
        "falsifying case.",
        "",
        "| landscape | failure volume | uniform random, exact | portfolio | CMA-ES alone | random |",
        "|---|---|---|---|---|---|",
    ]
    for name in LANDSCAPES:
        row = rates(name, METHODS)
        cells = " | ".join(
            f"{rate:.2f}, {median:g}" if median is not None else f"{rate:.2f}, -"
            for rate, median in (row[m] for m in METHODS)
        )
        lines.append(f"| {name} | {100 * failure_volume(name):.2f} % | {uniform_rate(name):.2f} | {cells} |")
    return "\n".join(lines)


if __name__ == "__main__":
    started = time.perf_counter()
    body = table()
    write_results(
        HERE / "results.md", "python studies/falsify-landscapes/run.py", time.perf_counter() - started, body
    )
    print(body)
