"""The crosswinds at which the flight-path LOS reference reaches each of its limits, computed
(nothing is flown) from the paper scenario's airspeed, camera and NMPC as the harness loads
them: with the track pointed at the destination, the destination stands at the crab angle
asin(w_cross / V) off the image centre. The table of docs/design/law-variants.md; writes
results.md beside this file.

    python studies/crosswind-limits/run.py
"""

import math
import sys
import time
from pathlib import Path

from harness.config.scenario import load_scenario
from harness.verdict.wind import crosswind_limit_mps

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from provenance import publish  # noqa: E402


def main() -> int:
    started = time.perf_counter()
    scenario = load_scenario("paper")
    airspeed = scenario.uav.airspeed_mps
    camera = scenario.camera
    half_fov_deg = math.degrees(math.atan(camera.width_px / 2 / camera.focal_px))
    limits = (
        (
            scenario.nmpc.los_sat_deg,
            "the NMPC's soft bound l_sat (eq. 24): past it the law trades the marker for visibility",
        ),
        (
            scenario.requirements.visibility_deg,
            f"the visibility requirement (+-{scenario.requirements.visibility_deg:g} deg)",
        ),
        (half_fov_deg, "the image's edge: the destination leaves the field of view"),
    )
    lines = [
        f"Airspeed {airspeed:g} m/s; camera f = {camera.focal_px:g} px, {camera.width_px} px wide.",
        "",
        "| crab angle | what it hits | crosswind |",
        "|---|---|---|",
    ]
    lines += [
        f"| {angle:.3g} deg | {what} | {crosswind_limit_mps(airspeed, angle):.2f} m/s |"
        for angle, what in limits
    ]
    body = "\n".join(lines)
    return publish(HERE / "results.md", "python studies/crosswind-limits/run.py", started, body)


if __name__ == "__main__":
    sys.exit(main())
