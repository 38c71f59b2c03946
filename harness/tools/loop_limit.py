"""The closed loop's speed limit on this machine: the real-time factor of its compiled cores
alone, measured in the same process as the loop it bounds, so that a speed target can be a ratio
that any machine checks (``harness bench``: ``closed_loop.*_limit_rtf``).

    one paper run, NMPC with BFGS, geometric camera (on the objects' path, whose solves go
    through ``nmpc.warm_started_bfgs``, patched here; the compiled tick makes the same solves
    through its own import of it)
      -> every solve's arguments recorded (state, warm start, inverse Hessian, velocities, OCP)
      -> the plant's own steps timed where they run: JSBSim's ``run()`` calls, or the
         point-mass's compiled ticks recorded
    then, the best of ``repeats``: the recorded solves replayed through BFGS back to back (the
    warm start made beforehand, as the NMPC's fused call makes it), and (point-mass) the
    recorded ticks' RK4 integration (``integrate_tick``) replayed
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
    import controllers.nmpc as nmpc
    import harness.plants.pointmass as pointmass
    from controllers.solvers import bfgs, shift_inverse_hessian
    from harness.sim.closed_loop import make_controller, make_plant, run

    scenario = load_scenario(*LIMIT_SCENARIO)
    run(scenario, plant_name, "nmpc")  # load the compiled code
    controller, plant = make_controller(scenario, "nmpc"), make_plant(scenario, plant_name)
    solves, ticks, timed = [], [], []
    solve, integrate, reset = nmpc.warm_started_bfgs, pointmass.integrate_tick, plant.reset

    def recorded_solve(s0, U_prev, H_prev, shift, vel, p, max_iterations, gradient_tol, armijo_c, *bounds):
        # BFGS's own arguments, the warm start made as the fused call makes it
        U0 = U_prev.copy()
        if shift:
            U0[:-1], U0[-1] = U_prev[1:], U_prev[-1]
        H0 = shift_inverse_hessian(H_prev) if shift and H_prev.shape[0] else H_prev.copy()
        solves.append((s0.copy(), U0, vel.copy(), p, H0, max_iterations, gradient_tol, armijo_c))
        return solve(s0, U_prev, H_prev, shift, vel, p, max_iterations, gradient_tol, armijo_c, *bounds)

    def recorded_integrate(x, u, g, t0_s, dt_s, n, wind_ned):
        ticks.append((x.copy(), u.copy(), g, t0_s, dt_s, n, wind_ned))
        return integrate(x, u, g, t0_s, dt_s, n, wind_ned)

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
    controller.warm_up, plant.reset = warm_up_unrecorded, timed_reset
    nmpc.warm_started_bfgs, pointmass.integrate_tick = recorded_solve, recorded_integrate
    try:
        # the objects' path, where the solves can be recorded: the compiled tick's are the same
        flown_s = run(scenario, plant, controller, compiled_tick=False).final_state.time_s
    finally:
        nmpc.warm_started_bfgs, pointmass.integrate_tick = solve, integrate
    solve_s = min(_replayed(bfgs, solves) for _ in range(repeats))
    if plant_name == "jsbsim":
        plant_core_s, plant_steps = timed[0].seconds, timed[0].calls
    else:
        plant_core_s = min(_replayed(integrate, ticks) for _ in range(repeats))
        plant_steps = sum(t[5] for t in ticks)
    return LoopLimit(flown_s, len(solves), solve_s, plant_steps, plant_core_s)


def _replayed(function, calls) -> float:
    start = time.perf_counter()
    for args in calls:
        function(*args)
    return time.perf_counter() - start
