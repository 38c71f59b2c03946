"""The paper scenario on JSBSim over a fine wind grid (wind-grid.toml, 144 runs, a few minutes
on two cores): which winds make the paper's law fail, and how. Flies the campaign with
`harness batch` (resumable: finished runs are kept), then writes results.md beside this file:
the outcome of every grid point, and each kind of failure with its count and where it occurs.

    python studies/wind-grid/run.py [--out reports/studies/wind-grid] [--workers 2]
"""

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import fly_sweep, passed_beside  # noqa: E402
from provenance import publish  # noqa: E402

# a failed run's kind, from its outcome and the first words of its explanation
KINDS = {
    "C": "collision",
    "M": "missed the destination (passed it, lost it from view)",
    "S": "too slow for the run's duration",
    "V": "left the valid LOS area",
    "R": "arrived, but failed another requirement",
    "D": "left the flight envelope",
}


def kind(row: dict) -> str:
    if row["passed"] == "True":
        return "."
    if row["outcome"] == "collision":
        return "C"
    if row["outcome"] == "timeout":
        return "M" if passed_beside(row) else "S"
    if row["outcome"] == "diverged":
        return "D"
    return "V" if row["req_visibility"] == "False" else "R"  # arrived (errored runs are refused)


def tables(rows: list[dict]) -> str:
    speeds = sorted({float(r["wind.speed_mps"]) for r in rows})
    directions = sorted({float(r["wind.direction_deg"]) for r in rows})
    cell = {(float(r["wind.speed_mps"]), float(r["wind.direction_deg"])): kind(r) for r in rows}
    lines = [
        "Each grid point's outcome: `.` every requirement held; "
        + "; ".join(f"`{k}` {v}" for k, v in KINDS.items())
        + ". Rows: wind speed [m/s]; columns: where the wind blows from [deg].",
        "",
        "| speed | " + " | ".join(f"{d:g}" for d in directions) + " |",
        "|---|" + "---|" * len(directions),
    ]
    for s in speeds:
        lines.append(f"| {s:g} | " + " | ".join(cell.get((s, d), " ") for d in directions) + " |")
    where = defaultdict(list)
    for (s, d), k in sorted(cell.items()):
        if k != ".":
            where[k].append(f"{s:g} m/s from {d:g}")
    failed = sum(len(v) for v in where.values())
    lines += ["", f"{failed} of {len(rows)} runs fail.", "", "| failure | runs | where |", "|---|---|---|"]
    for k, places in where.items():
        lines.append(f"| {KINDS[k]} | {len(places)} | {'; '.join(places)} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("reports/studies/wind-grid"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    rows = fly_sweep(str(HERE / "wind-grid.toml"), args.out, args.workers)
    body = tables(rows)
    return publish(HERE / "results.md", "python studies/wind-grid/run.py", started, body)


if __name__ == "__main__":
    sys.exit(main())
