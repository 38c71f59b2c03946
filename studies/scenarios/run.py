"""The paper scenario and the four held-out geometries, flown by the NMPC and the PID on both
plants, the paper scenario on JSBSim in a 1 m/s wind from each quarter, and the NMPC with the
rendered camera on every scenario and plant: the tables of docs/results/pointmass.md,
docs/results/jsbsim.md and docs/guide/camera.md. 34 runs in this process, about two minutes.

    python studies/scenarios/run.py

Writes results-pointmass.md, results-jsbsim.md, results-wind.md and results-rendered.md beside
this file.
"""

import sys
import time
from pathlib import Path

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run
from harness.validation.plan import max_deviation_m
from harness.validation.text import effort_ratio

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from provenance import write_results  # noqa: E402

SCENARIOS = ("paper", "mirror", "head-on", "slalom", "heading-off")
WINDS = {"north (headwind)": 0.0, "east": 90.0, "south (tailwind)": 180.0, "west": 270.0}
COMMAND = "python studies/scenarios/run.py"


def separations(s) -> str:
    return ", ".join(f"{name} {m:.1f}" for name, m in s.min_separation_m.items())


def los(s) -> str:
    return f"{s.visibility.max_abs_lat_deg:.1f} / {s.visibility.max_abs_lon_deg:.1f}"


def closest(s) -> float:
    return min(s.min_separation_m.values())


def max_los(s) -> float:
    return max(s.visibility.max_abs_lat_deg, s.visibility.max_abs_lon_deg)


def outcome(s) -> str:
    return "reached" if s.passed else f"**{s.outcome}** ({', '.join(s.requirements.failed())})"


def fly_all() -> dict:
    runs = {}
    for name in SCENARIOS:
        for plant in ("pointmass", "jsbsim"):
            for law in ("nmpc", "pid"):
                runs[name, plant, law] = run(load_scenario(name), plant, law)
    return runs


def pointmass_table(runs) -> str:
    lines = [
        "| scenario | NMPC | NMPC min sep [m] | NMPC max LOS lat / lon [deg] | PID min sep [m] "
        "| PID max LOS lat / lon [deg] | effort NMPC / PID |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in SCENARIOS:
        n, p = (runs[name, "pointmass", law].summary for law in ("nmpc", "pid"))
        lines.append(
            f"| {name} | {outcome(n)} | {separations(n)} | {los(n)} | {separations(p)} | {los(p)} "
            f"| {n.control_effort:.2f} / {p.control_effort:.2f} = {effort_ratio(n, p):.2f} |"
        )
    return "\n".join(lines)


def jsbsim_table(runs) -> str:
    lines = [
        "| scenario | NMPC | NMPC min sep [m] | NMPC max LOS lat / lon [deg] | PID max LOS lat / lon [deg] "
        "| effort NMPC / PID | JSBSim against point-mass, largest distance [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in SCENARIOS:
        n, p = (runs[name, "jsbsim", law].summary for law in ("nmpc", "pid"))
        deviation = max_deviation_m(runs[name, "pointmass", "nmpc"].trace, runs[name, "jsbsim", "nmpc"].trace)
        lines.append(
            f"| {name} | {outcome(n)} | {separations(n)} | {los(n)} | {los(p)} "
            f"| {n.control_effort:.2f} / {p.control_effort:.2f} = {effort_ratio(n, p):.2f} | {deviation:.1f} |"
        )
    return "\n".join(lines)


def rendered_table(runs) -> str:
    """The NMPC with the rendered camera against the geometric one, on every scenario and plant."""
    lines = [
        "| scenario | plant | min sep [m] geo / rendered | max LOS [deg] geo / rendered "
        "| effort geo / rendered | detection error median / p95 [px] | swaps | merged frames "
        "| outcome (rendered) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in SCENARIOS:
        for plant in ("pointmass", "jsbsim"):
            g = runs[name, plant, "nmpc"].summary
            r = run(load_scenario(name, ('camera.model="rendered"',)), plant, "nmpc").summary
            q = r.perception
            lines.append(
                f"| {name} | {plant} | {closest(g):.1f} / {closest(r):.1f} | {max_los(g):.1f} / {max_los(r):.1f} "
                f"| {g.control_effort:.2f} / {r.control_effort:.2f} "
                f"| {q['pixel_error_px_median']:.3f} / {q['pixel_error_px_p95']:.3f} | {q['swaps']} "
                f"| {q['merges']} | {outcome(r)} |"
            )
    return "\n".join(lines)


def wind_table() -> str:
    lines = [
        "| wind from (1 m/s) | outcome | at [s] | min sep [m] | max LOS lat / lon [deg] |",
        "|---|---|---|---|---|",
    ]
    for label, direction in WINDS.items():
        scenario = load_scenario("paper", ("wind.speed_mps=1.0", f"wind.direction_deg={direction}"))
        s = run(scenario, "jsbsim", "nmpc").summary
        lines.append(f"| {label} | {outcome(s)} | {s.sim_time_s:.1f} | {separations(s)} | {los(s)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    started = time.perf_counter()
    runs = fly_all()
    tables = {
        "pointmass": pointmass_table(runs),
        "jsbsim": jsbsim_table(runs),
        "wind": wind_table(),
        "rendered": rendered_table(runs),
    }
    seconds = time.perf_counter() - started
    for name, body in tables.items():
        write_results(HERE / f"results-{name}.md", COMMAND, seconds, body)
        print(body, end="\n\n")
