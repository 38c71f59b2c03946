"""The paper's law against its variants (`nmpc.threat` x `nmpc.los_reference`, six laws) on the
built-in sweeps `laws-wind` (the paper scenario on JSBSim over a 6 x 16 wind grid, 576 runs) and
`laws` (the paper scenario and the four held-out geometries over 4 x 8 winds, 960 runs), 400 s
each; and `beyond`: the paper's law against the remedy (collision-course threat, terminal
reference) on NMPC-only copies of the built-in `turbulence` and `airframe` sweeps
(turbulence-nmpc.toml, airframe-nmpc.toml; 560 runs). The tables of
docs/design/law-variants.md. Flies each with `harness batch` (resumable: finished runs are kept;
about 20, 30 and 20 minutes on two idle cores) and writes results-NAME.md beside this file.

    python studies/laws/run.py [laws-wind] [laws] [beyond] [--out reports/studies/laws] [--workers 2]
"""

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import fly_sweep, passed_beside  # noqa: E402
from provenance import write_results  # noqa: E402

LAW_KEYS = ("nmpc.threat", "nmpc.los_reference")
REMEDY = ("collision-course", "terminal")


def law(row: dict) -> tuple[str, str]:
    return tuple(row[k] for k in LAW_KEYS)


def law_label(key: tuple[str, str]) -> str:
    text = ", ".join(key) + (" (the paper's law)" if key == ("paper", "image") else "")
    return f"**{text}**" if key == REMEDY else text


def laws_wind_table(rows: list[dict]) -> str:
    by_law = defaultdict(list)
    for r in rows:
        by_law[law(r)].append(r)
    lines = [
        "| law (threat, LOS reference) | every requirement | reached | collisions | misses (passed beside) "
        "| mean effort |",
        "|---|---|---|---|---|---|",
    ]
    for key, runs in sorted(by_law.items()):
        n = len(runs)
        passed = sum(r["passed"] == "True" for r in runs)
        reached = sum(r["outcome"] == "reached" for r in runs)
        collisions = sum(r["outcome"] == "collision" for r in runs)
        effort = sum(float(r["control_effort"]) for r in runs) / n
        lines.append(
            f"| {law_label(key)} | {passed} of {n} | {reached} | {collisions} | {sum(map(passed_beside, runs))} "
            f"| {effort:.2f} |"
        )
    return "\n".join(lines)


def laws_table(rows: list[dict]) -> str:
    scenarios = sorted({r["scenario"] for r in rows})
    by_law = defaultdict(list)
    for r in rows:
        by_law[law(r)].append(r)
    lines = [
        "Runs meeting every requirement, per geometry, then collisions and timeouts over all:",
        "",
        "| law | " + " | ".join(scenarios) + " | all | collisions | timeouts |",
        "|---|" + "---|" * (len(scenarios) + 3),
    ]
    for key, runs in sorted(by_law.items()):
        cells = []
        for s in scenarios:
            mine = [r for r in runs if r["scenario"] == s]
            cells.append(f"{sum(r['passed'] == 'True' for r in mine)} of {len(mine)}")
        total = sum(r["passed"] == "True" for r in runs)
        collisions = sum(r["outcome"] == "collision" for r in runs)
        timeouts = sum(r["outcome"] == "timeout" for r in runs)
        lines.append(
            f"| {law_label(key)} | {' | '.join(cells)} | {total} of {len(runs)} | {collisions} | {timeouts} |"
        )
    return "\n".join(lines)


REMEDY_SETTINGS = ('nmpc.threat="collision-course"', 'nmpc.los_reference="terminal"')
BEYOND = {"turbulence": "wind.speed_mps", "airframe": None}  # sweep -> the grid key of its rows


def outcomes(runs: list[dict]) -> str:
    """'N pass; k timeouts, c collisions, ...' of a group of runs."""
    passed = sum(r["passed"] == "True" for r in runs)
    kinds = {}
    for r in runs:
        if r["passed"] != "True":
            kind = r["outcome"] if r["outcome"] != "reached" else "other failures (reached)"
            kinds[kind] = kinds.get(kind, 0) + 1
    return f"{passed} pass" + (
        "; " + ", ".join(f"{n} {k}" for k, n in sorted(kinds.items())) if kinds else ""
    )


def at_level(rows: list[dict], key: str | None, level) -> list[dict]:
    return [r for r in rows if key is None or r[key] == level]


def beyond_table(out: Path, workers: int) -> str:
    """The paper's law and the remedy on the turbulence and airframe sweeps (NMPC only, the same
    draws for both laws: the remedy's keys are set on every run, which keeps the run ids)."""
    lines = [
        "| sweep | level | runs per law | paper's law | collision-course + terminal |",
        "|---|---|---|---|---|",
    ]
    for sweep, key in BEYOND.items():
        source = str(HERE / f"{sweep}-nmpc.toml")
        paper = fly_sweep(source, out / f"{sweep}-paper", workers)
        remedy = fly_sweep(source, out / f"{sweep}-remedy", workers, REMEDY_SETTINGS)
        levels = sorted({r[key] for r in paper}, key=float) if key else [None]
        for level in levels:
            a, b = at_level(paper, key, level), at_level(remedy, key, level)
            label = (
                f"{key} = {float(level):g}"
                if key
                else "drawn (mass 0.8-1.4, CG, inertia, aerodynamics, servos, gains)"
            )
            lines.append(f"| {sweep} | {label} | {len(a)} | {outcomes(a)} | {outcomes(b)} |")
    return "\n".join(lines)


# name -> (the folder of its runs, workers) -> its table
TABLES = {
    "laws-wind": lambda out, workers: laws_wind_table(fly_sweep("laws-wind", out / "laws-wind", workers)),
    "laws": lambda out, workers: laws_table(fly_sweep("laws", out / "laws", workers)),
    "beyond": beyond_table,
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweeps", nargs="*", help=f"of {', '.join(TABLES)} (default: all)")
    parser.add_argument("--out", type=Path, default=Path("reports/studies/laws"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    unknown = [s for s in args.sweeps if s not in TABLES]
    if unknown:
        parser.error(f"unknown sweep {', '.join(unknown)}: expected {', '.join(TABLES)}")
    for sweep in args.sweeps or TABLES:
        started = time.perf_counter()
        body = TABLES[sweep](args.out, args.workers)
        write_results(
            HERE / f"results-{sweep}.md",
            f"python studies/laws/run.py {sweep}",
            time.perf_counter() - started,
            body,
        )
        print(body, end="\n\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
