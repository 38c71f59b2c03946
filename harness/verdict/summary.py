"""RunSummary: summary.json as a validated model, built, written and read here only
(docs/reference/output-files.md, generated from this model; errata 9 and 10 of
docs/design/conventions.md).

The metrics describe what the controller issued and what the truth did; the
requirements are read from the margins (margins.py), so a requirement and its
margin cannot disagree."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_serializer

from controllers.design_model import GRAVITY_MPS2
from harness.sim.outcome import Outcome  # importable from here too (explain.py, the report)
from harness.verdict.requirements import REQUIREMENT_NAMES


class SummaryError(ValueError):
    """A summary.json that cannot be read: names the file and what is wrong."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Requirements(_Model):
    """One verdict per requirement (REQUIREMENT_NAMES, in that order: the JSON's key order).
    A run that never flew holds none."""

    reached: bool = Field(False, description="it came within the destination's arrival radius")
    no_collision: bool = Field(False, description="it never came within an obstacle's radius")
    visibility: bool = Field(
        False, description="the destination's LOS stayed within the valid area while judged"
    )
    input_bounds: bool = Field(False, description="every issued input lay within [requirements]' box")
    solver: bool = Field(False, description="no solve returned a non-finite input")

    def holds(self, name: str) -> bool:
        return getattr(self, name)

    def failed(self, order: tuple[str, ...] = REQUIREMENT_NAMES) -> list[str]:
        """The names of those that fail, in ``order``."""
        return [name for name in order if not self.holds(name)]


assert tuple(Requirements.model_fields) == REQUIREMENT_NAMES


class Visibility(_Model):
    """The destination's true LOS over the judged time (farther than terminal_range_m)."""

    bound_deg: float = Field(description="the valid area, +-, requirements.visibility_deg")
    max_abs_lat_deg: float = Field(description="largest |lateral LOS|")
    max_abs_lon_deg: float = Field(description="largest |longitudinal LOS|")
    time_outside_s: float = Field(description="time with either LOS outside the valid area")


class Inputs(_Model):
    """The inputs the controller issued, m/s^2."""

    u_gamma_min: float = Field(description="smallest u_gamma")
    u_gamma_max: float = Field(description="largest u_gamma")
    u_psi_max_abs: float = Field(description="largest |u_psi|")
    within_bounds: bool = Field(description="all within [requirements]' box")
    clipped_steps: int = Field(description="control steps where the controller clipped its own input")
    saturated_fraction: float = Field(description="share of control steps with an input on the box's edge")


class SolverStats(_Model):
    """The controller's solves, one a control step; times are wall clock."""

    calls: int = Field(description="solves")
    median_ms: float = Field(description="median solve time")
    p99_ms: float = Field(description="99th percentile of the solve time")
    max_ms: float = Field(description="longest solve")
    failures: int = Field(description="solves that returned a non-finite input (the solver requirement)")
    not_converged: int = Field(description="solves stopped at max_iterations")
    mean_iterations: float = Field(description="solver iterations per solve")


class Robustness(_Model):
    """Signed margins, >= 0 exactly where the requirement holds (docs/concepts/verdicts.md, "Margins")."""

    no_collision_m: float | None = Field(
        description="smallest distance to an obstacle's surface; null without obstacles"
    )
    visibility_deg: float = Field(description="smallest distance of the LOS to the valid area's edge")
    reached_m: float = Field(description="arrival radius minus the closest approach to the destination")
    input_bounds_mps2: float = Field(description="smallest distance of an issued input to the box's edge")
    overall: float = Field(description="the smallest margin over its scale, dimensionless")
    no_collision_by_obstacle_m: dict[str, float] = Field(
        default_factory=dict, description="no_collision_m per obstacle, by name"
    )


class RunSummary(_Model):
    """One run's result: summary.json."""

    scenario: str = Field(description="the scenario's name")
    plant: str = Field(description="pointmass or jsbsim")
    controller: str = Field(description="nmpc or pid")
    seed: int = Field(description="the run's seed; the same seed gives the same run")
    outcome: Outcome = Field(description="how the run ended")
    reason: str = Field(description="why it ended, in a few words")
    explanation: str = Field("", description="what happened, in words; empty for a run that passed")
    sim_time_s: float | None = Field(None, description="simulated time flown")
    wall_time_s: float = Field(description="wall-clock time of the run (the first compilation excluded)")
    realtime_factor: float | None = Field(None, description="sim_time_s / wall_time_s")
    final_distance_m: float | None = Field(None, description="distance to the destination at the end")
    min_separation_m: dict[str, float] = Field(
        default_factory=dict, description="closest distance between centres, per obstacle"
    )
    visibility: Visibility | None = None
    inputs: Inputs | None = None
    control_effort: float | None = Field(
        None, description="integral of |u_gamma - g cos(gamma)| + |u_psi| (erratum 9), m/s"
    )
    solver: SolverStats | None = None
    robustness: Robustness | None = None
    perception: dict[str, Any] | None = Field(
        None, description="measurement quality, where the perception scores itself (the rendered camera)"
    )
    navigation: dict[str, Any] | None = Field(
        None, description='the filter\'s errors and NEES (navigation.model = "filter"); absent otherwise'
    )
    requirements: Requirements = Field(default_factory=Requirements)
    passed: bool = Field(description="every requirement held")
    # where the run sits in a campaign, and how to repeat it alone
    run_id: str | None = Field(None, description="a campaign's run id")
    point: int | None = Field(None, description="a campaign's grid point")
    sample: int | None = Field(None, description="the sample at that point")
    values: dict[str, Any] = Field(default_factory=dict, description="the campaign's keys as flown")
    command: str | None = Field(None, description="the command that repeats the run alone")

    @model_serializer(mode="wrap")
    def _navigation_only_when_on(self, handler):
        """No "navigation" key with the truth: summaries written before it stay byte-identical."""
        data = handler(self)
        if data.get("navigation", 0) is None:
            data.pop("navigation")
        return data

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2, allow_nan=False) + "\n"

    def write(self, path: Path) -> None:
        from harness.sim.outputs import write_atomic

        write_atomic(Path(path), self.to_json())

    @property
    def failed_requirements(self) -> list[str]:
        return self.requirements.failed()

    @property
    def errored(self) -> bool:
        """It never flew (a harness timeout, a crash, a setting found bad late): no evidence for
        or against the law, so it is counted apart from the requirement failures."""
        return self.outcome is Outcome.ERROR

    @property
    def failed_a_requirement(self) -> bool:
        """It flew and failed a requirement: evidence against the law."""
        return not self.passed and not self.errored


def read_summary(path: Path) -> RunSummary:
    """A summary.json, validated; SummaryError naming the file if it is not one."""
    path = Path(path)
    try:
        return RunSummary.model_validate_json(path.read_bytes())
    except OSError as exc:
        raise SummaryError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        what = "not JSON (truncated?)" if err["type"] == "json_invalid" else f"key '{where}': {err['msg']}"
        raise SummaryError(f"{path}: not a valid run summary: {what}") from None


def error_summary(scenario: str, plant: str, controller: str, seed: int, reason: str, wall_time_s: float):
    """The summary of a run that could not be flown (bad input found late, a crash, a hang)."""
    return RunSummary(
        scenario=scenario,
        plant=plant,
        controller=controller,
        seed=seed,
        outcome=Outcome.ERROR,
        reason=reason,
        explanation=f"The run did not complete: {reason}.",
        wall_time_s=wall_time_s,
        passed=False,
    )


def control_effort(trace: dict, dt: float) -> float:
    """Erratum 9: integral of |u_gam - g cos gam| + |u_psi| over the run (zero-order hold)."""
    trim = GRAVITY_MPS2 * np.cos(np.radians(trace["gamma_deg"]))
    return float(np.sum(np.abs(trace["u_gamma_cmd"] - trim) + np.abs(trace["u_psi_cmd"])) * dt)


def _percentile(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else 0.0


def summarize(
    scenario,
    plant: str,
    controller: str,
    outcome: Outcome,
    reason: str,
    trace: dict,
    truth,
    robustness: dict,
    wall_time_s: float,
    explanation: str = "",
) -> RunSummary:
    dt = scenario.control_dt_s
    req = scenario.requirements
    sim_time = float(truth.time_s[-1])
    final_distance = float(np.linalg.norm(np.asarray(scenario.destination.position_m) - truth.uav_ned_m[-1]))

    judged = trace["dest_range_m"] > scenario.destination.terminal_range_m  # erratum 10
    worst = np.maximum(np.abs(trace["dest_lat_deg"]), np.abs(trace["dest_lon_deg"]))
    lat, lon = np.abs(trace["dest_lat_deg"][judged]), np.abs(trace["dest_lon_deg"][judged])
    visibility = Visibility(
        bound_deg=req.visibility_deg,
        max_abs_lat_deg=float(lat.max()) if lat.size else 0.0,
        max_abs_lon_deg=float(lon.max()) if lon.size else 0.0,
        time_outside_s=float((judged & (worst > req.visibility_deg)).sum() * dt),
    )

    ug, up = trace["u_gamma_cmd"], trace["u_psi_cmd"]
    box = (req.u_gamma_min_mps2, req.u_gamma_max_mps2, req.u_psi_max_mps2)
    at_bound = (
        (np.abs(ug - box[0]) < 1e-6) | (np.abs(ug - box[1]) < 1e-6) | (np.abs(np.abs(up) - box[2]) < 1e-6)
    )
    inputs = Inputs(
        u_gamma_min=float(ug.min()),
        u_gamma_max=float(ug.max()),
        u_psi_max_abs=float(np.abs(up).max()),
        within_bounds=robustness["input_bounds_mps2"] >= 0.0,
        clipped_steps=int(trace["clipped"].sum()),
        saturated_fraction=float(at_bound.mean()),
    )

    solve_ms, status = trace["solve_ms"], trace["status"]
    solver = SolverStats(
        calls=int(len(solve_ms)),
        median_ms=_percentile(solve_ms, 50),
        p99_ms=_percentile(solve_ms, 99),
        max_ms=float(solve_ms.max()) if len(solve_ms) else 0.0,
        failures=int(np.sum(status == "nonfinite")),
        not_converged=int(np.sum(status == "max_iterations")),
        mean_iterations=float(np.mean(trace["iterations"])) if len(solve_ms) else 0.0,
    )

    margin = Robustness(**robustness)
    requirements = Requirements(
        reached=margin.reached_m >= 0.0,
        no_collision=margin.no_collision_m is None or margin.no_collision_m >= 0.0,
        visibility=margin.visibility_deg >= 0.0,
        input_bounds=margin.input_bounds_mps2 >= 0.0,
        solver=solver.failures == 0,
    )
    passed = not requirements.failed()
    per_obstacle = robustness["no_collision_by_obstacle_m"]
    radii = {o.name: o.radius_m for o in scenario.obstacles}
    return RunSummary(
        scenario=scenario.name,
        plant=plant,
        controller=controller,
        seed=scenario.seed,
        outcome=outcome,
        reason=reason,
        explanation="" if passed else explanation,
        sim_time_s=sim_time,
        wall_time_s=wall_time_s,
        realtime_factor=sim_time / wall_time_s if wall_time_s > 0 else None,
        final_distance_m=final_distance,
        min_separation_m={k: v + radii[k] for k, v in per_obstacle.items()},
        visibility=visibility,
        inputs=inputs,
        control_effort=control_effort(trace, dt),
        solver=solver,
        robustness=margin,
        requirements=requirements,
        passed=passed,
    )
