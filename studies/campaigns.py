"""A study's campaign: flown with `harness batch`, resumed where its folder already holds runs,
and read back as the rows of its summary.csv."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path


def fly_sweep(sweep: str, out: Path, workers: int, settings: tuple[str, ...] = ()) -> list[dict]:
    """The rows of ``sweep``'s summary.csv after flying it into ``out`` (``settings``: --set
    KEY=VALUE for every run). Exit 1 (some runs failed a requirement) is the finding a study
    reads; any other failure stops the study."""
    resume = ["--resume"] if (out / "runs").is_dir() else []
    sets = [arg for s in settings for arg in ("--set", s)]
    command = [
        "harness",
        "batch",
        sweep,
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--yes",
        *sets,
        *resume,
    ]
    status = subprocess.run(command, check=False, stdout=subprocess.DEVNULL).returncode
    if status not in (0, 1):
        raise SystemExit(f"harness batch {sweep} exited {status}")
    with open(out / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))
