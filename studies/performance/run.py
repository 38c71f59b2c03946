"""Where a paper run's wall time goes on each plant, now and at an earlier commit: the stages of
`benchmarks/loop_breakdown.py` (each timed around its call, the best of three runs), for the
code of this tree and for the code of BEFORE (exported from git into a temporary folder and put
first on PYTHONPATH), alternated so that a machine's drift falls on both. Quiet the machine
first: the figures are wall times. Then the campaign benchmarks/jsbsim-200.toml on both. About 8 minutes; writes results.md beside this file, the
tables of docs/design/performance.md.

    python studies/performance/run.py [--before 1056218] [--rounds 2]

The default BEFORE is the last commit before 0.5.0's changes to the per-tick path.
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))
from provenance import publish  # noqa: E402

PLANTS = ("jsbsim", "pointmass")
BREAKDOWN = ROOT / "benchmarks" / "loop_breakdown.py"
CAMPAIGN = ROOT / "benchmarks" / "jsbsim-200.toml"
STAGES = (  # loop_breakdown's labels, old and new, in the table's order; the rest is "everything else"
    "plant step",
    "compiled tick",
    "NMPC solve",
    "perception",
    "trace row",
    "navigation",
    "truth for the sensors",
    "collision, arrival",
    "collision check",
    "arrival check",
    "plant reset (trim)",
)


def breakdown(plant: str, code: Path | None) -> dict:
    """One loop_breakdown of ``plant`` on this tree's code, or on the code exported at ``code``."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code) + os.pathsep + env.get("PYTHONPATH", "")
    done = subprocess.run(
        [sys.executable, str(BREAKDOWN), plant, "--json"],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        where = f"the code of {code}" if code else "this tree"
        raise SystemExit(f"loop_breakdown {plant} on {where} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def campaign(code: Path | None, out: Path, workers: int) -> tuple[float, list[tuple[str, str]]]:
    """benchmarks/jsbsim-200.toml flown with `harness batch` on this tree's code or on the code
    exported at ``code``: its time_taken_s and every run's (id, outcome)."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code) + os.pathsep + env.get("PYTHONPATH", "")
    command = [
        sys.executable,
        "-m",
        "harness",
        "batch",
        str(CAMPAIGN),
        "--out",
        str(out),
        "--workers",
        str(workers),
    ]
    done = subprocess.run(
        [*command, "--yes"], env=env, cwd=code or ROOT, capture_output=True, text=True, check=False
    )
    if done.returncode not in (0, 1):
        raise SystemExit(f"harness batch {CAMPAIGN.name} exited {done.returncode}:\n{done.stderr[-2000:]}")
    with open(out / "summary.csv", newline="") as f:
        outcomes = sorted((r["run_id"], r["outcome"]) for r in csv.DictReader(f))
    errored = [run_id for run_id, outcome in outcomes if outcome == "error"]
    if errored:
        raise SystemExit(f"{out}: {len(errored)} runs errored (e.g. {errored[0]}): harness errors, no timing")
    return json.loads((out / "campaign.json").read_text())["time_taken_s"], outcomes


def best(results: list[dict]) -> dict:
    return min(results, key=lambda r: r["total_s"])


def column(result: dict) -> list[str]:
    stages = result["stages_s"]
    cells = [f"{stages.get(s, 0.0):.3f} s" for s in STAGES]
    rest = result["total_s"] - sum(stages.values())
    rtf = result["flown_s"] / result["total_s"]
    return [*cells, f"{rest:.3f} s", f"**{result['total_s']:.3f} s ({rtf:.0f}x)**"]


def export(commit: str, folder: Path) -> None:
    archive = subprocess.run(["git", "archive", commit], cwd=ROOT, capture_output=True, check=False)
    if archive.returncode != 0:
        raise SystemExit(f"git archive {commit}: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    env = dict(os.environ, PYTHONPATH=str(folder))
    probe = [sys.executable, "-c", "import harness; print(harness.__file__)"]
    imported = subprocess.run(
        probe, env=env, cwd=folder, capture_output=True, text=True, check=True
    ).stdout.strip()
    if not imported.startswith(str(folder)):  # an installed harness must not stand in for the old code
        raise SystemExit(f"PYTHONPATH={folder} imports harness from {imported}, not from the export")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", default="1056218", help="the earlier commit (default 1056218)")
    parser.add_argument("--rounds", type=int, default=3, help="alternations of before and now")
    parser.add_argument("--workers", type=int, default=2, help="the campaign's worker processes")
    args = parser.parse_args()
    started = time.perf_counter()
    runs: dict[tuple[str, str], list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="before-") as folder:
        export(args.before, Path(folder))
        for _ in range(args.rounds):
            for plant in PLANTS:
                runs.setdefault((plant, "before"), []).append(breakdown(plant, Path(folder)))
                runs.setdefault((plant, "now"), []).append(breakdown(plant, None))
        before_s, before_outcomes = campaign(Path(folder), Path(folder) / "campaign-before", args.workers)
    with tempfile.TemporaryDirectory(prefix="now-") as folder:
        now_s, now_outcomes = campaign(None, Path(folder) / "campaign-now", args.workers)
    columns = {key: column(best(results)) for key, results in runs.items()}
    order = [(p, w) for p in PLANTS for w in ("before", "now")]
    header = [f"{p}, {'at ' + args.before if w == 'before' else 'now'}" for p, w in order]
    lines = [
        "| stage | " + " | ".join(header) + " |",
        "|---|" + "---|" * len(order),
    ]
    for i, stage in enumerate([*STAGES, "everything else", "**total**"]):
        lines.append(f"| {stage} | " + " | ".join(columns[key][i] for key in order) + " |")
    speedups = [
        f"{p} {best(runs[(p, 'before')])['total_s'] / best(runs[(p, 'now')])['total_s']:.2f}x" for p in PLANTS
    ]
    flown = best(runs[(PLANTS[0], "now")])["flown_s"]
    body = (
        f"The paper scenario, {flown:.1f} s of flight; each column the best of {args.rounds} alternated "
        "rounds of loop_breakdown (itself the best of three runs):\n\n"
        + "\n".join(lines)
        + f"\n\nSpeed-up since {args.before}: "
        + ", ".join(speedups)
        + "."
    )
    same = "the same outcomes" if before_outcomes == now_outcomes else "**different outcomes**"
    body += (
        f"\n\nThe campaign `harness batch benchmarks/jsbsim-200.toml --workers {args.workers}` "
        f"({len(now_outcomes)} JSBSim runs, `campaign.json`'s `time_taken_s`): {now_s:.0f} s now, "
        f"{before_s:.0f} s at {args.before} ({before_s / now_s:.2f}x), {same} run by run."
    )
    command = "python studies/performance/run.py" + (
        f" --before {args.before}" if args.before != "1056218" else ""
    )
    return publish(HERE / "results.md", command, started, body)


if __name__ == "__main__":
    sys.exit(main())
