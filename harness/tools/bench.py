"""``harness bench``: the NMPC's solvers side by side on a bank of OCP instances
taken along closed-loop runs, and the closed loop's realtime factors.

    closed-loop runs (point-mass: paper, mirror, head-on, slalom, heading-off;
    JSBSim: paper) -> every OCP the NMPC solved there, with its warm start
    -> a bank: the instances with active obstacle, visibility or saturation
       terms, and a sample of the others
    -> each solver on each instance (best of REPEATS timings)
    -> cost against IPOPT's converged solution of the same OCP (CasADi, the
       ``bench`` extra), or against a tightly converged BFGS without it
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from controllers.nmpc import Nmpc, initial_state
from controllers.ocp import TERM_NAMES, OcpParams, cost, cost_terms
from controllers.solvers import NONFINITE
from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run, vehicle_estimate

BANK_RUNS = (
    ("paper", "pointmass", ()),
    ("mirror", "pointmass", ()),
    ("head-on", "pointmass", ()),
    ("slalom", "pointmass", ()),
    ("heading-off", "pointmass", ()),
    ("paper", "jsbsim", ()),
    # a start 18 deg off the destination: the visibility penalty acts for seconds
    ("heading-off", "pointmass", ("uav.heading_deg=-14",)),
)
PER_TERM_PER_RUN, OTHERS_PER_RUN = 15, 10
REPEATS = 3


@dataclass(frozen=True)
class Instance:
    source: str
    s0: np.ndarray
    vel: np.ndarray
    U0: np.ndarray
    H0: np.ndarray | None
    params: OcpParams
    active: tuple[str, ...]  # the penalty terms active at the driving run's solution


@dataclass
class SolverStats:
    times_ms: list = field(default_factory=list)
    costs: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    ok: list = field(default_factory=list)


def _active_terms(terms: np.ndarray) -> tuple[str, ...]:
    return tuple(n for n in ("saturation", "visibility", "obstacle") if terms[TERM_NAMES.index(n)] > 0.0)


def collect(scenario_name: str, plant: str, overrides=()) -> list[Instance]:
    """Every OCP the NMPC solves along one closed-loop run, with its warm start."""
    scenario = load_scenario(scenario_name, ('nmpc.solver="bfgs"', *overrides))
    nmpc = Nmpc(scenario.nmpc, scenario.uav.airspeed_mps, scenario.camera.focal_px)
    out: list[Instance] = []
    memory = [None]

    def on_tick(state, result, row, scene):
        vehicle = vehicle_estimate(state)
        s0, vel = initial_state(vehicle, scene, scenario.nmpc.depth_floor_m)
        U0, H0 = nmpc.warm_start(vehicle, memory[0])
        p = nmpc.params_for(vehicle, scene)
        active = _active_terms(cost_terms(s0, result.memory.inputs, vel, p))
        out.append(Instance(f"{scenario_name}/{plant}", s0, vel, U0, H0, p, active))
        memory[0] = result.memory

    run(scenario, plant, "nmpc", on_tick)
    return out


def build_bank(seed: int = 0) -> list[Instance]:
    rng = np.random.default_rng(seed)
    bank = []
    for name, plant, overrides in BANK_RUNS:
        instances = collect(name, plant, overrides)[1:]  # the first has no warm start
        groups = [
            [j for j, i in enumerate(instances) if term in i.active]
            for term in ("saturation", "visibility", "obstacle")
        ]
        groups.append([j for j, i in enumerate(instances) if not i.active])
        chosen: set[int] = set()
        for group, k in zip(groups, (PER_TERM_PER_RUN,) * 3 + (OTHERS_PER_RUN,)):
            candidates = [j for j in group if j not in chosen]
            if candidates:
                chosen.update(rng.choice(candidates, size=min(k, len(candidates)), replace=False).tolist())
        bank += [instances[j] for j in sorted(chosen)]
    return bank


def _time_best(fn, repeats=REPEATS):
    best, out = math.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best * 1e3, out


def run_solvers(bank: list[Instance], with_ipopt: bool = True) -> tuple[dict[str, SolverStats], str]:
    """Each solver on each instance; returns the stats and the name of the cost reference."""
    scenario = load_scenario("paper")
    stats: dict[str, SolverStats] = {}
    for name, solver in (("bfgs", "bfgs"), ("paper-gd", "gd")):
        cfg = scenario.nmpc.model_copy(update={"solver": solver})
        nmpc = Nmpc(cfg, scenario.uav.airspeed_mps, scenario.camera.focal_px)
        st = stats[name] = SolverStats()
        for inst in bank:
            H0 = inst.H0 if solver == "bfgs" else None
            ms, (U, J, it, _, status, _) = _time_best(
                lambda inst=inst, H0=H0, nmpc=nmpc: nmpc.optimize(inst.s0, inst.U0, H0, inst.vel, inst.params)
            )
            st.times_ms.append(ms)
            st.costs.append(cost(inst.s0, U, inst.vel, inst.params))
            st.iterations.append(it)
            st.ok.append(status != NONFINITE)
    reference = "ipopt"
    try:
        if not with_ipopt:
            raise ImportError("IPOPT not asked for")
        from harness.tools.bench_ipopt import IpoptReference

        by_params: dict[OcpParams, IpoptReference] = {}
        st = stats["ipopt"] = SolverStats()
        for inst in bank:
            key = inst.params._replace(airspeed=0.0)  # one solver per OCP shape; V is a parameter
            ref = by_params.setdefault(key, IpoptReference(inst.params))
            U, _, it, success, seconds = ref.solve(inst.s0, inst.U0, inst.vel, inst.params.airspeed)
            st.times_ms.append(seconds * 1e3)
            st.costs.append(cost(inst.s0, U, inst.vel, inst.params))  # judged by the one cost function
            st.iterations.append(it)
            st.ok.append(success)
    except ImportError:
        reference = "bfgs-tight"
        cfg = scenario.nmpc.model_copy(
            update={"solver": "bfgs", "max_iterations": 5000, "gradient_tol": 1e-10}
        )
        nmpc = Nmpc(cfg, scenario.uav.airspeed_mps, scenario.camera.focal_px)
        st = stats[reference] = SolverStats()
        for inst in bank:
            ms, (U, J, it, _, status, _) = _time_best(
                lambda inst=inst: nmpc.optimize(inst.s0, inst.U0, None, inst.vel, inst.params), 1
            )
            st.times_ms.append(ms)
            st.costs.append(J)
            st.iterations.append(it)
            st.ok.append(status != NONFINITE)
    return stats, reference


def summarize_solvers(stats: dict[str, SolverStats], reference: str) -> dict:
    ref = np.asarray(stats[reference].costs)
    best = np.minimum.reduce([np.asarray(s.costs) for s in stats.values()])
    out = {}
    for name, st in stats.items():
        t = np.asarray(st.times_ms)
        ratio = np.asarray(st.costs) / np.maximum(ref, 1e-300)
        out[name] = {
            "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)),
            "max_ms": float(t.max()),
            "cost_ratio_p99": float(np.percentile(ratio, 99)),
            "cost_ratio_median": float(np.median(ratio)),
            "within_0.1pct_of_reference": float(np.mean(ratio <= 1.001)),
            "better_than_reference": float(np.mean(np.asarray(st.costs) < ref * (1 - 1e-9))),
            "gap_to_best_p99": float(np.percentile(np.asarray(st.costs) / np.maximum(best, 1e-300), 99)),
            "median_iterations": float(np.median(st.iterations)),
            "success_rate": float(np.mean(st.ok)),
        }
    return out


def closed_loop_rtf(
    plant: str, repeats: int = 3, camera: str = "geometric", compiled_tick: bool = True
) -> float:
    """The paper run's best real-time factor of ``repeats``; ``compiled_tick=False``: on the
    objects' path (``closed_loop.run``), for the compiled tick's gain in the same process."""
    scenario = load_scenario("paper", ('nmpc.solver="bfgs"', f'camera.model="{camera}"'))
    run(scenario, plant, "nmpc", compiled_tick=compiled_tick)  # load everything once
    return max(
        run(scenario, plant, "nmpc", compiled_tick=compiled_tick).summary.realtime_factor
        for _ in range(repeats)
    )


def closed_loop() -> dict:
    """The paper run's real-time factors, and in the same process the limits of their compiled
    cores (loop_limit.py), with each loop's share of its limit."""
    from harness.tools.loop_limit import loop_limit

    out = {
        "pointmass_rtf": closed_loop_rtf("pointmass"),
        "jsbsim_rtf": closed_loop_rtf("jsbsim"),
        "jsbsim_rendered_rtf": closed_loop_rtf("jsbsim", camera="rendered"),
        "pointmass_objects_rtf": closed_loop_rtf("pointmass", compiled_tick=False),
        "jsbsim_objects_rtf": closed_loop_rtf("jsbsim", compiled_tick=False),
    }
    for plant in ("pointmass", "jsbsim"):
        limit = loop_limit(plant)
        out[f"{plant}_limit_rtf"] = limit.limit_rtf
        out[f"{plant}_share_of_limit"] = out[f"{plant}_rtf"] / limit.limit_rtf
        out[f"{plant}_limit_solve_s"], out[f"{plant}_limit_plant_s"] = limit.solve_s, limit.plant_core_s
    return out


SCENE_BENCH = (
    'camera.detector="contrast"',
    'scene.terrain="fields"',
    "scene.cloud_cover=0.5",
    "scene.sun_elevation_deg=30.0",
    "scene.sun_azimuth_deg=150.0",
)


def frame_pipeline_ms(frames: int = 400, settings: tuple[str, ...] = ()) -> tuple[float, float, object]:
    """Render + detect + associate one 640 x 480 frame of the paper scenario (two obstacles and
    the beacon in view, as at t = 30 s of a straight flight), one core: (median, p99) in ms and
    the perception. ``settings``: more --set assignments (SCENE_BENCH: fields, clouds, the
    contrast detector; camera.model = "error-model" and its file: the model's draws instead)."""
    from harness.perception import World
    from harness.plants.pointmass import PointMassPlant
    from harness.sim.closed_loop import make_perception

    scenario = load_scenario(
        "paper", ('camera.model="rendered"', "uav.position_m=[-560.0, -35.0, 75.0]", *settings)
    )
    plant, perception = PointMassPlant(scenario), make_perception(scenario)
    state, dest = plant.reset(), np.asarray(scenario.destination.position_m, float)
    obstacles = {o.name: tuple(o.position_m) for o in scenario.obstacles}
    times = []
    for k in range(frames + 20):
        world = World(state.time_s, dest, obstacles)
        t0 = time.perf_counter()
        perception.perceive(state, world)
        if k >= 20:  # compiled and warm
            times.append(time.perf_counter() - t0)
        state = plant.step((9.81, 0.0), scenario.control_dt_s)
    ms = np.asarray(times) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 99)), perception


def perception_ms() -> dict:
    """The plain and the textured scene's frames, and the error model fitted on the textured
    scene's own frames replayed in the same frames' place."""
    import tempfile
    from pathlib import Path

    from harness.perception.error_model import fit_error_model

    plain, scene = frame_pipeline_ms(), frame_pipeline_ms(settings=SCENE_BENCH)
    rendered = scene[2]
    model = fit_error_model([(rendered.detections(), rendered.log.frames)], [rendered.scenario])
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "model.json"
        model.save(path)
        replay = frame_pipeline_ms(
            settings=(*SCENE_BENCH, 'camera.model="error-model"', f'camera.error_model="{path}"')
        )
    return {
        "rendered_frame_ms_median": plain[0],
        "rendered_frame_ms_p99": plain[1],
        "scene_frame_ms_median": scene[0],
        "scene_frame_ms_p99": scene[1],
        "error_model_frame_ms_median": replay[0],
        "error_model_frame_ms_p99": replay[1],
        "error_model_speedup": scene[0] / replay[0],
    }


def bench(with_ipopt: bool = True) -> dict:
    start = time.perf_counter()
    bank = build_bank()
    stats, reference = run_solvers(bank, with_ipopt)
    result = {
        "solvers": summarize_solvers(stats, reference),
        "closed_loop": closed_loop(),
        "perception": perception_ms(),
        "bank": {
            "instances": len(bank),
            "with_obstacle": sum("obstacle" in i.active for i in bank),
            "with_visibility": sum("visibility" in i.active for i in bank),
            "with_saturation": sum("saturation" in i.active for i in bank),
            "sources": sorted({i.source for i in bank}),
        },
        "reference": reference,
        "timing": f"best of {REPEATS} per instance for bfgs and paper-gd, one call for ipopt",
        "seconds": time.perf_counter() - start,
    }
    return result


def table(result: dict) -> str:
    lines = [
        f"bank: {result['bank']['instances']} OCP instances ({result['bank']['with_obstacle']} with the "
        f"obstacle term active, {result['bank']['with_visibility']} visibility, "
        f"{result['bank']['with_saturation']} saturation); cost reference: {result['reference']}",
        f"{'solver':<11} {'median ms':>9} {'p99 ms':>8} {'max ms':>8} {'cost/ref p99':>12} "
        f"{'<=1.001':>8} {'iters':>6} {'success':>8}",
    ]
    for name, s in result["solvers"].items():
        lines.append(
            f"{name:<11} {s['median_ms']:>9.3f} {s['p99_ms']:>8.3f} {s['max_ms']:>8.2f} "
            f"{s['cost_ratio_p99']:>12.6f} {100 * s['within_0.1pct_of_reference']:>7.1f}% "
            f"{s['median_iterations']:>6.0f} {100 * s['success_rate']:>7.1f}%"
        )
    ref = result["solvers"].get(result["reference"])
    fast = result["solvers"]["bfgs"]
    if ref is not None and result["reference"] == "ipopt":
        lines.append(
            f"bfgs is {ref['median_ms'] / fast['median_ms']:.0f}x faster than IPOPT at the median, "
            f"{ref['p99_ms'] / fast['p99_ms']:.0f}x at p99"
        )
    cl = result["closed_loop"]
    lines.append(
        f"closed loop, paper scenario, one core: point-mass {cl['pointmass_rtf']:.0f}x real time, "
        f"JSBSim {cl['jsbsim_rtf']:.0f}x, JSBSim with the rendered camera {cl['jsbsim_rendered_rtf']:.0f}x; "
        f"on the objects' path (no compiled tick): point-mass {cl['pointmass_objects_rtf']:.0f}x, "
        f"JSBSim {cl['jsbsim_objects_rtf']:.0f}x"
    )
    lines.append(
        f"the compiled cores alone (BFGS on the run's own solves + the plant's own steps): point-mass "
        f"{cl['pointmass_limit_rtf']:.0f}x (the loop reaches {cl['pointmass_share_of_limit']:.2f} of it), "
        f"JSBSim {cl['jsbsim_limit_rtf']:.0f}x ({cl['jsbsim_share_of_limit']:.2f})"
    )
    pe = result["perception"]
    lines.append(
        f"rendered camera, one frame (render + detect + associate): median {pe['rendered_frame_ms_median']:.2f} ms, "
        f"p99 {pe['rendered_frame_ms_p99']:.2f} ms; over fields and clouds with the contrast detector: "
        f"median {pe['scene_frame_ms_median']:.2f} ms, p99 {pe['scene_frame_ms_p99']:.2f} ms; "
        f"the error model fitted on those frames in their place: median {pe['error_model_frame_ms_median']:.2f} ms "
        f"({pe['error_model_speedup']:.1f}x faster)"
    )
    return "\n".join(lines)
