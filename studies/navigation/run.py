"""The navigation filter's errors in the loop: the built-in sweep `navigation` (32 JSBSim runs:
the u-blox M8 / MEMS preset with dropouts, two levels each of GPS noise, GPS latency and
attitude-reference bias, on four laws), flown with `harness batch` (resumable; a few minutes on
two cores), and the tables of docs/guide/navigation.md: per law, each factor's level over the
other two factors' runs. Writes results.md beside this file.

    python studies/navigation/run.py [--out reports/studies/navigation] [--workers 2]
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import fly_sweep  # noqa: E402
from provenance import publish  # noqa: E402

FACTORS = {
    "navigation.gps_noise_m": "GPS noise (m)",
    "navigation.gps_latency_s": "latency (s)",
    "navigation.attitude_bias_deg": "attitude bias (deg)",
}
MARGINS = ("no_collision_m", "visibility_deg", "reached_m", "overall")
LAWS = {
    ("paper", "image"): 'The paper\'s law (`nmpc.threat = "paper"`, `nmpc.los_reference = "image"`)',
    ("collision-course", "terminal"): 'The remedy (`nmpc.threat = "collision-course"`, '
    '`nmpc.los_reference = "terminal"`)',
    ("collision-course", "image"): "Collision-course threat, image reference",
    ("paper", "terminal"): "The paper's threat, terminal reference",
}


def position_error_rms(out: Path, run_id: str) -> float:
    summary = json.loads((out / "runs" / run_id / "summary.json").read_text())
    return summary["navigation"]["pos_err_rms_m"]


def law_table(out: Path, rows: list[dict]) -> list[str]:
    lines = [
        "| factor | level | success | "
        + " | ".join(f"min {m}" for m in MARGINS)
        + " | position error RMS (mean, m) |",
        "|---|---|---|" + "---|" * (len(MARGINS) + 1),
    ]
    for key, label in FACTORS.items():
        for level in sorted({r[key] for r in rows}, key=float):
            mine = [r for r in rows if r[key] == level]
            passed = sum(r["passed"] == "True" for r in mine)
            smallest = [f"{min(float(r[m]) for r in mine):.2f}" for m in MARGINS]
            rms = np.mean([position_error_rms(out, r["run_id"]) for r in mine])
            lines.append(
                f"| {label} | {float(level):g} | {passed}/{len(mine)} | {' | '.join(smallest)} | {rms:.2f} |"
            )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("reports/studies/navigation"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    rows = fly_sweep("navigation", args.out, args.workers)
    lines = []
    for (threat, reference), title in LAWS.items():
        mine = [r for r in rows if (r["nmpc.threat"], r["nmpc.los_reference"]) == (threat, reference)]
        lines += [f"{title}:", "", *law_table(args.out, mine), ""]
    body = "\n".join(lines)
    return publish(HERE / "results.md", "python studies/navigation/run.py", started, body)


if __name__ == "__main__":
    sys.exit(main())
