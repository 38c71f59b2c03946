"""A run's summary made by hand, for the validation and dossier tests that judge no flight."""

from harness.verdict.summary import RunSummary


def hand_summary(controller="nmpc", plant="jsbsim", outcome="reached", passed=True, **extra) -> RunSummary:
    return RunSummary.model_validate(
        {
            "scenario": "paper", "plant": plant, "controller": controller, "seed": 0, "outcome": outcome,
            "reason": f"{outcome} here", "wall_time_s": 1.0, "sim_time_s": 40.0,
            "min_separation_m": {"obstacle-1": 12.34},
            "visibility": {"bound_deg": 30.0, "max_abs_lat_deg": 11.0, "max_abs_lon_deg": 7.5, "time_outside_s": 0.0},
            "inputs": {"u_gamma_min": -1.0, "u_gamma_max": 1.0, "u_psi_max_abs": 1.0, "within_bounds": True,
                       "clipped_steps": 0, "saturated_fraction": 0.125},
            "control_effort": 2.0 if controller == "nmpc" else 4.0,
            "solver": {"calls": 10, "median_ms": 1.0, "p99_ms": 3.25, "max_ms": 4.0, "failures": 0,
                       "not_converged": 0, "mean_iterations": 5.0},
            "robustness": {"no_collision_m": 2.0, "visibility_deg": 19.0, "reached_m": 1.0,
                           "input_bounds_mps2": 0.5, "overall": 0.5},
            "requirements": dict.fromkeys(("reached", "no_collision", "visibility", "input_bounds", "solver"), passed),
            "passed": passed, **extra,
        }
    )  # fmt: skip
