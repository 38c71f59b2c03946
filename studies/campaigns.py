"""What the studies share in flying: the harness CLI called with its exit status checked; a
campaign flown with `harness batch`, resumed where its folder already holds runs, and read back
as the rows of its summary.csv; and the reading of a failed run's row that the tables share."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path


def harness(*args: str, ok: tuple[int, ...] = (0, 1)) -> int:
    """Runs the harness CLI, its stdout dropped. Exit 1 (the law failed a requirement) is a
    finding a study reads; any status outside ``ok`` stops the study."""
    status = subprocess.run(["harness", *args], check=False, stdout=subprocess.DEVNULL).returncode
    if status not in ok:
        raise SystemExit(f"harness {' '.join(args)} exited {status}")
    return status


def set_args(settings: tuple[str, ...]) -> list[str]:
    """--set KEY=VALUE for each setting."""
    return [arg for s in settings for arg in ("--set", s)]


def fly_sweep(
    sweep: str, out: Path, workers: int, settings: tuple[str, ...] = (), options: tuple[str, ...] = ()
) -> list[dict]:
    """The rows of ``sweep``'s summary.csv after flying it into ``out`` (``settings``: --set
    KEY=VALUE for every run; ``options``: more flags of harness batch). A run that errored stops
    the study."""
    resume = ["--resume"] if (out / "runs").is_dir() else []
    harness(
        "batch",
        sweep,
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--yes",
        *set_args(settings),
        *options,
        *resume,
    )
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    errored = [r["run_id"] for r in rows if r["outcome"] == "error"]
    if errored:  # a run that never flew is no evidence: a table must not count it for or against the law
        raise SystemExit(
            f"harness batch {sweep}: {len(errored)} runs errored (harness errors, not the law's), "
            f"e.g. {errored[0]} in {out}; fix the cause and run the study again (it resumes)"
        )
    return rows


def passed_beside(row: dict) -> bool:
    """A timeout that passed beside the destination and flew on (its explanation says so), not
    one too slow to arrive."""
    return row["outcome"] == "timeout" and row["explanation"].startswith("It passed")
