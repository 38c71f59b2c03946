"""Where a closed-loop run's wall time goes, without a profiler's overhead: each stage of the
loop timed with perf_counter around the call, the best of three runs of the paper scenario.

    python benchmarks/loop_breakdown.py jsbsim      # or pointmass; --json: one JSON object
    python benchmarks/loop_breakdown.py jsbsim --objects   # the objects' path, not the compiled tick
"""

import inspect
import json
import sys
import time

import harness.sim.closed_loop as loop
from harness.config.scenario import load_scenario

try:  # studies/performance/run.py also runs this file on older code, which has no compiled tick
    from harness.sim.compiled_tick import CompiledTick
except ImportError:
    CompiledTick = None

_LOOP_STAGES = {  # the loop's functions timed, where the code has them
    "_row_values": "trace row",
    "_row": "trace row",  # its name before the row became a list of values
    "vehicle_estimate": "navigation",
    "step_events": "collision, arrival",
    "world_at": "truth for the sensors",
    "first_hit": "collision check",
    "arrival": "arrival check",
}


def timed(owner, name: str, label: str, spent: dict) -> None:
    inner = getattr(owner, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[label] = spent.get(label, 0.0) + time.perf_counter() - start

    setattr(owner, name, wrapper)


def breakdown(plant_name: str, repeats: int = 3, compiled_tick: bool = True) -> tuple[float, float, dict]:
    scenario = load_scenario("paper")
    path = (
        {"compiled_tick": compiled_tick} if "compiled_tick" in inspect.signature(loop.run).parameters else {}
    )
    loop.run(scenario, plant_name, "nmpc", **path)  # load the compiled code
    nested = ("first_hit", "arrival") if hasattr(loop, "step_events") else ()  # timed inside it
    originals = {
        name: getattr(loop, name) for name in _LOOP_STAGES if hasattr(loop, name) and name not in nested
    }
    tick_step = CompiledTick.step if CompiledTick else None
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
        if CompiledTick:
            timed(CompiledTick, "step", "compiled tick", spent)
        for name in originals:
            timed(loop, name, _LOOP_STAGES[name], spent)
        start = time.perf_counter()
        try:
            result = loop.run(scenario, plant, controller, perception=perception, **path)
        finally:
            total = time.perf_counter() - start
            for name, original in originals.items():
                setattr(loop, name, original)
            if CompiledTick:
                CompiledTick.step = tick_step
        if best is None or total < best[0]:
            best = (total, result.final_state.time_s, spent)
    return best


if __name__ == "__main__":
    plants = [a for a in sys.argv[1:] if not a.startswith("--")]
    total, flown, spent = breakdown(
        plants[0] if plants else "jsbsim", compiled_tick="--objects" not in sys.argv
    )
    if "--json" in sys.argv:
        print(json.dumps({"total_s": total, "flown_s": flown, "stages_s": spent}))
        sys.exit(0)
    print(f"{total:.3f} s for {flown:.1f} s of flight ({flown / total:.0f}x real time)")
    for label, seconds in sorted(spent.items(), key=lambda item: -item[1]):
        print(f"  {label:22s} {seconds:.3f} s")
    print(f"  {'the rest':22s} {total - sum(spent.values()):.3f} s")
