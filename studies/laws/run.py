"""The paper's law against its variants (`nmpc.threat` x `nmpc.los_reference`, six laws) on the
built-in sweeps `laws-wind` (the paper scenario on JSBSim over a 6 x 16 wind grid, 576 runs) and
`laws` (the paper scenario and the four held-out geometries over 4 x 8 winds, 960 runs), 400 s
each; and `beyond`: the paper's law against the remedy (collision-course threat, terminal
reference) on NMPC-only copies of the built-in `turbulence` and `airframe` sweeps
(turbulence-nmpc.toml, airframe-nmpc.toml; 560 runs); and `robustness`: all six laws on an
NMPC-only copy of `paper-robustness`, the campaign of `harness validate` (6 x 36 runs); and
`miss-radius`: the remedy at four miss radii R of its threat on the laws-wind grid
(remedy-wind.toml, 4 x 96 runs) with its calm-air effort. The tables of
docs/design/law-variants.md. Flies each with `harness batch` (resumable: finished runs are kept;
about 20, 30, 20, 5 and 10 minutes on two idle cores) and writes results-NAME.md beside this file.

    python studies/laws/run.py [laws-wind] [laws] [beyond] [robustness] [miss-radius] [--out reports/studies/laws] [--workers 2]
"""

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import fly_sweep, harness, passed_beside, set_args  # noqa: E402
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


ALL_LAWS = tuple(
    (threat, reference)
    for threat in ("paper", "collision-course")
    for reference in ("image", "flight-path", "terminal")
)


def robustness_table(out: Path, workers: int) -> str:
    """Every law on `harness validate`'s campaign (NMPC only): the same draws for each law, whose
    keys are set on every run."""
    lines = [
        "| law (threat, LOS reference) | runs | every requirement | failures |",
        "|---|---|---|---|",
    ]
    source = str(HERE / "paper-robustness-nmpc.toml")
    for key in ALL_LAWS:
        settings = tuple(f'{name}="{value}"' for name, value in zip(LAW_KEYS, key))
        rows = fly_sweep(source, out / ("robustness-" + "-".join(key)), workers, settings)
        failed = [r for r in rows if r["passed"] != "True"]
        where = sorted(
            {
                f"{float(r['wind.speed_mps']):g} m/s from {float(r['wind.direction_deg']):g} deg"
                for r in failed
            }
        )
        lines.append(f"| {law_label(key)} | {len(rows)} | {outcomes(rows)} | {'; '.join(where) or '-'} |")
    return "\n".join(lines)


MISS_RADII_M = (10.0, 12.5, 15.0, 20.0)  # R of J^cc; 10 m is the default


def calm_effort(out: Path, settings: tuple[str, ...]) -> float:
    """The paper scenario's control effort on JSBSim in calm air, flown with ``settings``."""
    folder = out / "calm"
    if not (folder / "summary.json").is_file():
        options = ("--plant", "jsbsim", "--controller", "nmpc", "--no-figures", "--out", str(folder))
        harness("run", "paper", *options, *set_args(settings))
    return json.loads((folder / "summary.json").read_text())["control_effort"]


def miss_radius_table(out: Path, workers: int) -> str:
    """The remedy at each collision-course miss radius R on the laws-wind grid, and its calm-air
    effort against the paper's law's."""
    lines = [
        "| R (collision_course_miss_m) | runs | wind grid | calm-air effort, JSBSim |",
        "|---|---|---|---|",
    ]
    for radius in MISS_RADII_M:
        folder = out / f"miss-radius-{radius:g}"
        setting = (f"nmpc.collision_course_miss_m={radius}",)
        rows = fly_sweep(str(HERE / "remedy-wind.toml"), folder, workers, setting)
        effort = calm_effort(folder, (*REMEDY_SETTINGS, *setting))
        lines.append(f"| {radius:g} m | {len(rows)} | {outcomes(rows)} | {effort:.2f} |")
    paper = calm_effort(out / "miss-radius-paper", ())
    return "\n".join(lines) + f"\n\nThe paper's law in calm air: effort {paper:.2f}."


# name -> (the folder of its runs, workers) -> its table
TABLES = {
    "laws-wind": lambda out, workers: laws_wind_table(fly_sweep("laws-wind", out / "laws-wind", workers)),
    "laws": lambda out, workers: laws_table(fly_sweep("laws", out / "laws", workers)),
    "beyond": beyond_table,
    "robustness": robustness_table,
    "miss-radius": miss_radius_table,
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
