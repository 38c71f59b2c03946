"""What telemetry costs a run: the paper scenario on each plant flown without telemetry, with
the .tlog record only (what every `harness run` writes), and with a live UDP stream as well (to
a local port nobody reads), best of three each; writes results.md beside this file.

    python studies/telemetry-cost/run.py

Times are the machine's: the ratios are what carries over.
"""

import sys
import tempfile
import time
from pathlib import Path

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run
from harness.telemetry.stream import TelemetryStream

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from provenance import write_results  # noqa: E402

REPEATS = 3


def timed(plant: str, mode: str, folder: Path) -> tuple[float, float]:
    """The best wall time of REPEATS runs, and the messages sent per minute of flight."""
    scenario = load_scenario("paper")
    best, per_minute = float("inf"), 0.0
    for k in range(REPEATS):
        stream = None
        if mode != "none":
            url = "udpout:127.0.0.1:14599" if mode == "live" else None
            stream = TelemetryStream(scenario, folder / f"{plant}-{mode}-{k}.tlog", url)
        started = time.perf_counter()
        result = run(scenario, plant, "nmpc", stream.on_tick if stream else None)
        if stream is not None:
            stream.close(result.summary)
            per_minute = sum(stream.sent.values()) / (result.summary.sim_time_s / 60.0)
        best = min(best, time.perf_counter() - started)
    return best, per_minute


def table() -> str:
    lines = [
        "| plant | no telemetry [s] | .tlog only [s] | .tlog and live UDP [s] | .tlog / none | live / none "
        "| messages per minute of flight |",
        "|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for plant in ("pointmass", "jsbsim"):
            run(load_scenario("paper"), plant, "nmpc")  # compile and warm up outside the clock
            (none, _), (tlog, rate), (live, _) = (
                timed(plant, m, Path(tmp)) for m in ("none", "tlog", "live")
            )
            lines.append(
                f"| {plant} | {none:.2f} | {tlog:.2f} | {live:.2f} | {tlog / none:.2f}x | {live / none:.2f}x "
                f"| {rate:,.0f} |"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    started = time.perf_counter()
    body = table()
    write_results(
        HERE / "results.md", "python studies/telemetry-cost/run.py", time.perf_counter() - started, body
    )
    print(body)
