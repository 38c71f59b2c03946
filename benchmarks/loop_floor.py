"""The floor of a loop that calls its parts from Python once a tick: the paper run's own solves
replayed (their arguments recorded from a run), with only what any such loop must do between
them: step the plant, place the world and the vehicle for the sensors, call the solver, keep a
short row and check the step's path. No perception, no result objects, no full trace. Beside it,
in the same process, the limit of the compiled cores (harness/tools/loop_limit.py) and the
loop itself, so the three can be compared as ratios.

    python benchmarks/loop_floor.py pointmass    # or jsbsim; --json: one JSON object

If the floor is above the time a target allows (0.65 of the limit: the limit's time / 0.65),
no per-tick path built of Python calls can meet that target, however lean its parts.
"""

import json
import math
import sys
import time

import numpy as np

import controllers.nmpc as nmpc
import harness.sim.closed_loop as loop
from harness.config.scenario import load_scenario
from harness.tools.loop_limit import LIMIT_SCENARIO, loop_limit


def recorded_solves(scenario, plant_name: str) -> list[tuple]:
    """Every ``warm_started_bfgs`` call of one run on the objects' path, its arguments copied."""
    calls, solve = [], nmpc.warm_started_bfgs
    controller = loop.make_controller(scenario, "nmpc")
    warm_up = controller.warm_up

    def recording(*args):
        calls.append(tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args))
        return solve(*args)

    def warm_up_unrecorded():  # the warm-up's solves are not the run's
        warm_up()
        calls.clear()

    nmpc.warm_started_bfgs, controller.warm_up = recording, warm_up_unrecorded
    try:
        loop.run(scenario, plant_name, controller, compiled_tick=False)
    finally:
        nmpc.warm_started_bfgs = solve
    return calls


def floor_s(scenario, plant_name: str, solves: list[tuple]) -> float:
    plant = loop.make_plant(scenario, plant_name)
    state = plant.reset()
    destination = np.asarray(scenario.destination.position_m, float)
    names = tuple(o.name for o in scenario.obstacles)
    motion = np.array([(*o.position_m, *o.velocity_mps) for o in scenario.obstacles], float)
    radii = np.array([o.radius_m for o in scenario.obstacles], float)
    arrival_radius = scenario.destination.arrival_radius_m
    rows = []
    start = time.perf_counter()
    try:
        for args in solves:
            world = loop.world_at(state, destination, names, motion)
            loop.vehicle_estimate(state)
            solved = nmpc.warm_started_bfgs(*args)
            rows.append(
                (state.time_s, *state.position_ned_m.tolist(), math.degrees(state.gamma_rad), world.time_s)
            )
            previous, state = state, plant.step(solved[6], scenario.control_dt_s)
            path_t, path_m = loop.step_path(previous, state)
            loop.step_events(scenario.obstacles, motion, radii, path_t, path_m, destination, arrival_radius)
    finally:
        plant.close()
    return time.perf_counter() - start


def main(plant_name: str) -> dict:
    scenario = load_scenario(*LIMIT_SCENARIO)
    solves = recorded_solves(scenario, plant_name)
    floor = min(floor_s(scenario, plant_name, solves) for _ in range(3))
    limit = loop_limit(plant_name)
    loop.run(scenario, plant_name, "nmpc")
    run_s = min(loop.run(scenario, plant_name, "nmpc").summary.wall_time_s for _ in range(3))
    cores_s = limit.solve_s + limit.plant_core_s
    return {
        "plant": plant_name,
        "flown_s": limit.flown_s,
        "cores_s": cores_s,
        "floor_s": floor,
        "loop_s": run_s,
        "target_s": cores_s / 0.65,
        "floor_share_of_limit": cores_s / floor,
        "loop_share_of_limit": cores_s / run_s,
    }


if __name__ == "__main__":
    plants = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = main(plants[0] if plants else "jsbsim")
    if "--json" in sys.argv:
        print(json.dumps(out))
        sys.exit(0)
    print(
        f"{out['plant']}: compiled cores {out['cores_s']:.3f} s, the floor of a Python tick {out['floor_s']:.3f} s "
        f"({out['floor_share_of_limit']:.2f} of the limit), the loop {out['loop_s']:.3f} s "
        f"({out['loop_share_of_limit']:.2f}); 0.65 of the limit allows {out['target_s']:.3f} s"
    )
