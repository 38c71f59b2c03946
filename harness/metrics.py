"""Run metrics and requirements (CONTRACTS.md summary.json; DESIGN.md errata 9, 10)."""

from __future__ import annotations

import math

import numpy as np

from controllers.design_model import GRAVITY_MPS2

from .scenario import Scenario

_BOUND_TOL = 1e-9


def control_effort(trace: dict, dt: float) -> float:
    """Erratum 9: integral of |u_gam - g cos gam| + |u_psi| over the run (zero-order hold)."""
    trim = GRAVITY_MPS2 * np.cos(np.radians(trace["gamma_deg"]))
    return float(np.sum(np.abs(trace["u_gamma_cmd"] - trim) + np.abs(trace["u_psi_cmd"])) * dt)


def _percentile(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else 0.0


def summarize(
    scenario: Scenario,
    plant: str,
    controller: str,
    outcome: str,
    reason: str,
    trace: dict,
    final_state,
    min_sep: dict,
    wall_time_s: float,
) -> dict:
    dt = scenario.control_dt_s
    nm = scenario.nmpc
    sim_time = float(final_state.time_s)
    final_distance = float(
        np.linalg.norm(np.asarray(scenario.destination.position_m) - final_state.position_ned_m)
    )

    judged = trace["dest_range_m"] > scenario.destination.terminal_range_m  # erratum 10
    lat = np.abs(trace["dest_lat_deg"][judged])
    lon = np.abs(trace["dest_lon_deg"][judged])
    bound = scenario.requirements.visibility_deg
    outside = judged & (
        (np.abs(trace["dest_lat_deg"]) > bound)
        | (np.abs(trace["dest_lon_deg"]) > bound)
        | (trace["dest_visible"] == 0)
    )
    visibility = {
        "bound_deg": bound,
        "max_abs_lat_deg": float(lat.max()) if lat.size else 0.0,
        "max_abs_lon_deg": float(lon.max()) if lon.size else 0.0,
        "time_outside_s": float(outside.sum() * dt),
    }

    ug, up = trace["u_gamma_cmd"], trace["u_psi_cmd"]
    within = bool(
        np.all(ug >= nm.u_gamma_min_mps2 - _BOUND_TOL)
        and np.all(ug <= nm.u_gamma_max_mps2 + _BOUND_TOL)
        and np.all(np.abs(up) <= nm.u_psi_max_mps2 + _BOUND_TOL)
    )
    at_bound = (
        (np.abs(ug - nm.u_gamma_min_mps2) < 1e-6)
        | (np.abs(ug - nm.u_gamma_max_mps2) < 1e-6)
        | (np.abs(np.abs(up) - nm.u_psi_max_mps2) < 1e-6)
    )
    inputs = {
        "u_gamma_min": float(ug.min()),
        "u_gamma_max": float(ug.max()),
        "u_psi_max_abs": float(np.abs(up).max()),
        "within_bounds": within,
        "clipped_steps": int(trace["clipped"].sum()),
        "saturated_fraction": float(at_bound.mean()),
    }

    solve_ms = trace["solve_ms"]
    status = trace["status"]
    solver = {
        "calls": int(len(solve_ms)),
        "median_ms": _percentile(solve_ms, 50),
        "p99_ms": _percentile(solve_ms, 99),
        "max_ms": float(solve_ms.max()) if len(solve_ms) else 0.0,
        "failures": int(np.sum(status == "nonfinite")),
        "not_converged": int(np.sum(status == "max_iterations")),
        "mean_iterations": float(np.mean(trace["iterations"])) if len(solve_ms) else 0.0,
    }

    requirements = {
        "reached": outcome == "reached",
        "no_collision": outcome != "collision"
        and all(min_sep[o.name] >= o.radius_m for o in scenario.obstacles),
        "visibility": visibility["time_outside_s"] == 0.0
        and visibility["max_abs_lat_deg"] <= bound
        and visibility["max_abs_lon_deg"] <= bound,
        "input_bounds": within,
        "solver": solver["failures"] == 0,
    }
    return {
        "scenario": scenario.name,
        "plant": plant,
        "controller": controller,
        "seed": scenario.seed,
        "outcome": outcome,
        "reason": reason,
        "sim_time_s": sim_time,
        "wall_time_s": wall_time_s,
        "realtime_factor": sim_time / wall_time_s if wall_time_s > 0 else math.inf,
        "final_distance_m": final_distance,
        "min_separation_m": {k: float(v) for k, v in min_sep.items()},
        "visibility": visibility,
        "inputs": inputs,
        "control_effort": control_effort(trace, dt),
        "solver": solver,
        "requirements": requirements,
        "passed": all(requirements.values()),
    }
