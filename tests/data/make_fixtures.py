"""Regenerate the committed campaign and falsification folders of tests/data with the harness
itself, so that the report and readiness tests read them instead of flying campaigns:

    python tests/data/make_fixtures.py [campaign-laws campaign-wind falsify-small estimate-small]

- campaign-laws/   `harness batch campaign-laws.toml`: 8 runs (NMPC and PID at 5 and 6 m/s, on
                   the paper scenario and on hang.toml, where the NMPC's runs error), traces
                   kept only for the paper scenario's runs that fail (the report draws those);
- campaign-wind/   `harness batch campaign-wind.toml`: 24 runs of 5 s, no traces;
- falsify-small/   `harness falsify falsify-small.toml --repeat 2 --minimise`: 12 runs of 8 s,
                   the trace kept only for the best run (the report draws that one);
- estimate-small/  `harness estimate estimate-small.toml`: 40 runs of 140 s (plain Monte Carlo,
                   PID on the point mass in a light wind, some failing), no traces.

The folders are written from tests/data (relative paths in campaign.json and the commands),
replacing the previous ones. Exit statuses 0, 1 (some runs fail a requirement) and 3 (some
runs errored: hang.toml's, on purpose) are expected.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def harness(*args: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "harness", *args],
        cwd=HERE,
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this tree's harness
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    if proc.returncode not in (0, 1, 3):  # 1: some runs fail a requirement, 3: some errored
        raise SystemExit(f"harness {' '.join(args)}: exit {proc.returncode}\n{proc.stderr}")


def drop_passing_traces(folder: Path) -> None:
    """The campaign report draws only the runs that fail: the others' traces go, and so do those
    of runs on a scenario file (hang.toml), whose drawing would load it from the reader's cwd."""
    for summary in sorted((folder / "runs").glob("*/summary.json")):
        s = json.loads(summary.read_text())
        if s["passed"] or str(s["values"].get("scenario", "")).endswith(".toml"):
            for trace in summary.parent.glob("trace.csv*"):
                trace.unlink()


def drop_traces_but_the_best(folder: Path) -> None:
    """The falsify report draws only the best (most falsifying) run: the others' traces go."""
    best = json.loads((folder / "falsify.json").read_text())["best"]["run_id"]
    for trace in (folder / "runs").glob("*/trace.csv*"):
        if trace.parent.name != best:
            trace.unlink()


def main(names: list[str]) -> None:
    names = names or ["campaign-laws", "campaign-wind", "falsify-small", "estimate-small"]
    for name in names:
        shutil.rmtree(HERE / name, ignore_errors=True)
    if "campaign-laws" in names:
        harness("batch", "campaign-laws.toml", "--out", "campaign-laws", "--workers", "2")
        drop_passing_traces(HERE / "campaign-laws")
    if "campaign-wind" in names:
        harness("batch", "campaign-wind.toml", "--out", "campaign-wind", "--workers", "2")
    if "falsify-small" in names:
        falsify()
    if "estimate-small" in names:
        harness("estimate", "estimate-small.toml", "--out", "estimate-small", "--workers", "2")


def falsify() -> None:
    harness(
        "falsify", "falsify-small.toml", "--out", "falsify-small", "--workers", "2", "--repeat", "2",
        "--minimise",
    )  # fmt: skip
    drop_traces_but_the_best(HERE / "falsify-small")


if __name__ == "__main__":
    main(sys.argv[1:])
