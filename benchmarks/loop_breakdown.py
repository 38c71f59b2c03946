"""Where a closed-loop run's wall time goes, without a profiler's overhead: each stage of the
loop timed with perf_counter around the call, the best of three runs of the paper scenario.

    python benchmarks/loop_breakdown.py jsbsim      # or pointmass; --json: one JSON object
"""

import json
import sys
import time

import harness.sim.closed_loop as loop
from harness.config.scenario import load_scenario


def timed(owner, name: str, label: str, spent: dict) -> None:
    inner = getattr(owner, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[label] = spent.get(label, 0.0) + time.perf_counter() - start

    setattr(owner, name, wrapper)


def breakdown(plant_name: str, repeats: int = 3) -> tuple[float, float, dict]:
    scenario = load_scenario("paper")
    loop.run(scenario, plant_name, "nmpc")  # load the compiled code
    originals = {name: getattr(loop, name) for name in ("_row", "vehicle_estimate", "step_events", "world_at")}
    best = None
    for _ in range(repeats):
        spent: dict = {}
        plant = loop.make_plant(scenario, plant_name)
        controller = loop.make_controller(scenario, "nmpc")
        perception = loop.make_perception(scenario)
        timed(plant, "reset", "plant reset (trim)", spent)
        timed(plant, "step", "plant step", spent)
        timed(controller, "solve", "NMPC solve", spent)
        timed(perception, "perceive", "perception", spent)
        timed(loop, "_row", "trace row", spent)
        timed(loop, "vehicle_estimate", "navigation", spent)
        timed(loop, "step_events", "collision, arrival", spent)
        timed(loop, "world_at", "truth for the sensors", spent)
        start = time.perf_counter()
        result = loop.run(scenario, plant, controller, perception=perception)
        total = time.perf_counter() - start
        for name, original in originals.items():
            setattr(loop, name, original)
        if best is None or total < best[0]:
            best = (total, result.final_state.time_s, spent)
    return best


if __name__ == "__main__":
    plants = [a for a in sys.argv[1:] if not a.startswith("--")]
    total, flown, spent = breakdown(plants[0] if plants else "jsbsim")
    if "--json" in sys.argv:
        print(json.dumps({"total_s": total, "flown_s": flown, "stages_s": spent}))
        sys.exit(0)
    print(f"{total:.3f} s for {flown:.1f} s of flight ({flown / total:.0f}x real time)")
    for label, seconds in sorted(spent.items(), key=lambda item: -item[1]):
        print(f"  {label:20s} {seconds:.3f} s")
    print(f"  {'the rest':20s} {total - sum(spent.values()):.3f} s")
