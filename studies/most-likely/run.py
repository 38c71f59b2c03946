"""The most-likely-failure search (`harness falsify --objective most-likely`) against uniform
random search at the same budget, on a shortened point-mass paper scenario in a Weibull wind
(spec.toml): the log-density of the densest failure each search found, seeds 0-4, and the
optimum by a scan of the headwind threshold. The measurement of docs/guide/falsify.md. Each
search is `harness falsify` (finished searches are read back; about a minute on two cores).
Writes results.md beside this file.

    python studies/most-likely/run.py [--out reports/studies/most-likely] [--workers 2]
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

from scipy import stats

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import harness  # noqa: E402
from provenance import publish  # noqa: E402

METHODS = ("portfolio", "cmaes", "random")
SEEDS = range(5)
THRESHOLD_MPS = 5.0 - 110.0 / 27.0  # the slowest headwind that makes the UAV late


def densest_failure(method: str, seed: int, out: Path, workers: int) -> float | None:
    folder = out / f"{method}-s{seed}"
    if (
        not (folder / "falsify.json").is_file()
        or not json.loads((folder / "falsify.json").read_text())["complete"]
    ):
        resume = ["--resume"] if folder.is_dir() else []
        options = ("--method", method, "--seed", str(seed), "--workers", str(workers), "--out", str(folder))
        harness("falsify", str(HERE / "spec.toml"), *options, *resume)
    report = json.loads((folder / "falsify.json").read_text())
    if report["errors"]:  # a run that never flew is neither a failure nor a pass of the law
        raise SystemExit(
            f"{folder}: {report['errors']} runs errored (harness errors); fix the cause and run again"
        )
    best = report["best"]
    return best["log_density"] if best and best.get("failure") else None


def optimum_log_density() -> float:
    """The joint log-density of a headwind at the threshold: the Weibull cut at 3 m/s, times a
    uniform direction over 360 degrees."""
    speed = stats.weibull_min(2.0, scale=1.1)
    return float(speed.logpdf(THRESHOLD_MPS) - speed.logcdf(3.0) - math.log(360.0))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("reports/studies/most-likely"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    lines = [
        "| method | " + " | ".join(f"seed {s}" for s in SEEDS) + " |",
        "|---|" + "---|" * len(SEEDS),
    ]
    for method in METHODS:
        found = [densest_failure(method, s, args.out, args.workers) for s in SEEDS]
        cells = ["none" if f is None else f"{f:.2f}" for f in found]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    body = "Log-density of the densest failure found, budget 24:\n\n" + "\n".join(lines)
    body += (
        f"\n\nThe optimum: a headwind at the threshold {THRESHOLD_MPS:.2f} m/s, log-density "
        f"{optimum_log_density():.2f} (the arrival radius and the turn onto the destination move "
        "the threshold a little)."
    )
    return publish(HERE / "results.md", "python studies/most-likely/run.py", started, body)


if __name__ == "__main__":
    sys.exit(main())
