"""The closed loop's speed limit on this machine: the real-time factor of its compiled cores
alone, measured in the same process as the loop it bounds, so that a speed target can be a ratio
that any machine checks (``harness bench``: ``closed_loop.*_limit_rtf``).

    one paper run, NMPC with BFGS, geometric camera
      -> every solve's arguments recorded (state, warm start, inverse Hessian, velocities, OCP)
      -> the plant's own steps timed where they run: JSBSim's ``run()`` calls, or the
         point-mass's RK4 calls recorded
    then, the best of ``repeats``: the recorded solves replayed through BFGS back to back, and
    (point-mass) the recorded RK4 steps replayed
    limit = seconds flown / (BFGS seconds + plant-core seconds)

Everything else the loop does (perception, the scene and parameters, the result objects, the
trace, the plant's state assembly, the checks) is what a faster loop can remove; these two
cores it cannot.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from harness.config.scenario import load_scenario

LIMIT_SCENARIO = ("paper", ('nmpc.solver="bfgs"',))


@dataclass(frozen=True)
class LoopLimit:
    flown_s: float
    solves: int
    solve_s: float  # the recorded solves through BFGS, back to back
    plant_steps: int
    plant_core_s: float  # JSBSim's run() calls, or the RK4 steps

    @property
    def limit_rtf(self) -> float:
        return self.flown_s / (self.solve_s + self.plant_core_s)


class _TimedFdm:
    """An FGFDMExec whose ``run()`` calls are timed; everything else passes through."""

    def __init__(self, fdm):
        self._fdm, self.seconds, self.calls = fdm, 0.0, 0

    def run(self):
        start = time.perf_counter()
        done = self._fdm.run()
        self.seconds += time.perf_counter() - start
        self.calls += 1
        return done

    def __getitem__(self, name):
        return self._fdm[name]

    def __getattr__(self, name):
        return getattr(self._fdm, name)


def loop_limit(plant_name: str, repeats: int = 3) -> LoopLimit:
    """The paper run's compiled cores on ``plant_name`` ("pointmass" or "jsbsim"), timed."""
    import harness.plants.pointmass as pointmass
    from harness.sim.closed_loop import make_controller, make_plant, run

    scenario = load_scenario(*LIMIT_SCENARIO)
    run(scenario, plant_name, "nmpc")  # load the compiled code
    controller, plant = make_controller(scenario, "nmpc"), make_plant(scenario, plant_name)
    solves, steps, timed = [], [], []
    optimize, rk4, reset = controller.optimize, pointmass.vehicle_rk4, plant.reset

    def recorded_optimize(s0, U0, H0, vel, p):
        solves.append((s0.copy(), U0.copy(), None if H0 is None else H0.copy(), vel.copy(), p))
        return optimize(s0, U0, H0, vel, p)

    def recorded_rk4(x, u, g, h, n):
        steps.append((x.copy(), u.copy(), g, h, n))
        return rk4(x, u, g, h, n)

    def timed_reset():
        state = reset()
        if plant_name == "jsbsim":
            plant.fdm = _TimedFdm(plant.fdm)
            timed.append(plant.fdm)
        return state

    def warm_up_unrecorded():
        warm_up()
        solves.clear()

    warm_up = controller.warm_up
    controller.optimize, controller.warm_up, plant.reset = recorded_optimize, warm_up_unrecorded, timed_reset
    pointmass.vehicle_rk4 = recorded_rk4
    try:
        flown_s = run(scenario, plant, controller).final_state.time_s
    finally:
        pointmass.vehicle_rk4 = rk4
    solve_s = min(_replayed(optimize, solves) for _ in range(repeats))
    if plant_name == "jsbsim":
        plant_core_s, plant_steps = timed[0].seconds, timed[0].calls
    else:
        plant_core_s, plant_steps = min(_replayed(rk4, steps) for _ in range(repeats)), len(steps)
    return LoopLimit(flown_s, len(solves), solve_s, plant_steps, plant_core_s)


def _replayed(function, calls) -> float:
    start = time.perf_counter()
    for args in calls:
        function(*args)
    return time.perf_counter() - start
