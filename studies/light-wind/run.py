"""The chance that a law fails over the built-in envelope `light-wind` (the paper scenario on
JSBSim in a Weibull light wind from any direction, pixel noise and a mass spread): the paper's
law by plain Monte Carlo, subset simulation and cross-entropy (their intervals must overlap),
and the remedy (`light-wind-remedy`: the same draws, flown with the collision-course threat and
the terminal LOS reference) by Monte Carlo and subset simulation, with the bound each budget
reaches. Each estimate is `harness estimate` (resumable: finished runs are kept; about 40
minutes on two idle cores in all). Writes results.md beside this file, the table of
docs/guide/estimate.md.

    python studies/light-wind/run.py [--out reports/studies/light-wind] [--workers 2]
"""

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from scipy import stats

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import harness  # noqa: E402
from provenance import publish  # noqa: E402

# (law, envelope, method, budget)
ESTIMATES = (
    ("paper's", "light-wind", "mc", 500),
    ("paper's", "light-wind", "subset", 1000),
    ("paper's", "light-wind", "cross-entropy", 400),
    ("remedy", "light-wind-remedy", "mc", 300),
    ("remedy", "light-wind-remedy", "subset", 1000),
)
SEED = 0


def fly_estimate(envelope: str, method: str, budget: int, out: Path, workers: int) -> dict:
    """estimate.json of the estimate in ``out``, resumed where it holds runs. Exit 0 and 1 are
    verdicts; any other status stops the study."""
    options = ["--method", method, "--budget", str(budget), "--seed", str(SEED), "--workers", str(workers)]
    resume = ["--resume"] if (out / "runs").is_dir() else []
    harness("estimate", envelope, *options, "--out", str(out), *resume)
    estimate = json.loads((out / "estimate.json").read_text())
    if estimate["errored"] or not estimate["complete"]:
        raise SystemExit(
            f"harness estimate {envelope} --method {method}: {estimate['errored']} errored runs in {out}, "
            "a harness error, no estimate; fix the cause and run again (it resumes)"
        )
    return estimate


def collisions(out: Path) -> tuple[int, int]:
    """(runs that collided, runs) of a Monte Carlo estimate."""
    with open(out / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return sum("no_collision" in r["failed_requirements"].split() for r in rows), len(rows)


def runs_time_s(out: Path) -> float:
    """The runs' own wall times, summed: what the estimate cost in flights, however many times
    it was resumed (estimate.json's wall_time_s is the last invocation's)."""
    return sum(json.loads(f.read_text())["wall_time_s"] for f in (out / "runs").glob("*/summary.json"))


def interval(low: float, high: float) -> str:
    return f"[{low:.3g}, {high:.3g}]"


def row(law: str, method: str, estimate: dict, out: Path) -> str:
    exact = method == "mc"
    p_any = f"{estimate['probability']:.3g} {interval(estimate['ci_low'], estimate['ci_high'])}"
    p_any += " (exact)" if exact else " (approx.)"
    if exact:
        k, n = collisions(out)
        ci = stats.binomtest(k, n).proportion_ci(estimate["confidence"], method="exact")
        p_collision = f"{k / n:.3g} {interval(ci.low, ci.high)} (exact, {k} of {n})"
    else:
        p_collision = f"{estimate['by_requirement']['no_collision']:.3g}"
    return (
        f"| {law} | {method} | {estimate['evaluations']} | {estimate['effective_sample_size']:,.0f} "
        f"| {p_any} | {p_collision} | {runs_time_s(out):,.0f} s |"
    )


def most_likely(estimate: dict) -> str:
    found = estimate.get("most_likely")
    if not found:
        return "none (no failing run)"
    values = ", ".join(f"{k} = {v:.3g}" for k, v in found["values"].items())
    return (
        f"{found['run_id']} ({found['outcome']}, log-density {found['log_density']:.2f}) at {values}: "
        f"{found['explanation']}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("reports/studies/light-wind"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    lines = [
        "| law | method | runs | effective sample size | P(any failure), 95 % | P(collision) | run time, summed |",
        "|---|---|---|---|---|---|---|",
    ]
    likely = []
    for law, envelope, method, budget in ESTIMATES:
        out = args.out / f"{envelope}-{method}"
        estimate = fly_estimate(envelope, method, budget, out, args.workers)
        lines.append(row(law, method, estimate, out))
        likely.append(f"- {law} law, {method}: {most_likely(estimate)}")
    body = "\n".join(lines) + "\n\nThe most likely failure found (the failing run of highest density):\n\n"
    body += "\n".join(likely)
    return publish(HERE / "results.md", "python studies/light-wind/run.py", started, body)


if __name__ == "__main__":
    sys.exit(main())
