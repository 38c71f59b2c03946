"""A falsification spec (as PSY-TaLiRo separates it from the model and the optimiser): the
space searched (scenario keys, ranges or choices), the objective (a robustness margin), the
budget and the optimiser's settings; loaded from a built-in name or a TOML file, and checked
against the scenario before anything runs (each key's bounds, every placement corner, an
objective that applies)."""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from harness.campaign.sweep import Choice, Sweep, Uniform, check_keys, scenario_of, toml_value
from harness.config.loading import ScenarioError, builtin_names, describe_error, load_model
from harness.config.scenario import load_scenario
from harness.verdict.requirements import MARGIN_NAMES

METHODS = ("cmaes", "random")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class Interval(_Model):
    """A continuous (or, with ``integer = true``, integer) range of a key."""

    low: float
    high: float
    integer: bool = False

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"expected low < high, got low = {self.low:g}, high = {self.high:g}")
        return self

    def at(self, x: float) -> float | int:
        """The value at a fraction x of the range (an integer key: rounded, as searched)."""
        value = self.low + x * (self.high - self.low)
        return int(round(value)) if self.integer else float(value)

    def corners(self, angle: bool) -> list[float | int]:
        """The values where a placement's extremes can lie: the ends (as searched), and for an
        angle the quarter turns between them (a cosine's or sine's extremes)."""
        inner = [90.0 * k for k in range(math.ceil(self.low / 90.0), math.floor(self.high / 90.0) + 1)]
        return list(dict.fromkeys([self.at(0.0), *(inner if angle else []), self.at(1.0)]))


class Values(_Model):
    """A choice among values."""

    values: list[Any]

    @field_validator("values")
    @classmethod
    def _not_empty(cls, values):
        if not values:
            raise ValueError("the list of values is empty: give at least one")
        return values


def _dimension_kind(data: Any) -> str | None:
    """A range or a choice, told by its keys: the error is the one of what the user meant."""
    if isinstance(data, (Interval, Values)):
        return type(data).__name__
    if isinstance(data, dict):
        return "Values" if "values" in data else "Interval"
    return None


Dimension = Annotated[
    Annotated[Interval, Tag("Interval")] | Annotated[Values, Tag("Values")],
    Discriminator(
        _dimension_kind,
        custom_error_type="dimension",
        custom_error_message="expected a range {low = ..., high = ...} or a choice {values = [...]}",
    ),
]


class Spec(_Model):
    name: str = Field(
        "falsify", pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,52}$", description="also a folder name"
    )
    scenario: str = "paper"
    plant: Literal["pointmass", "jsbsim"] = "jsbsim"
    controller: Literal["nmpc", "pid"] = "nmpc"
    budget: int = Field(60, gt=0, le=100000, description="runs per search")
    method: Literal[METHODS] = "cmaes"  # the optimisers registered (optimisers.OPTIMISERS)
    objective: Literal[MARGIN_NAMES] = "overall"
    seed: int = Field(0, ge=0)
    population: int | None = Field(None, ge=2, le=1000, description="CMA-ES; default 4 + 3 ln(dim)")
    # 0.3 of the unit box: the first generation spreads over most of the space
    step_size: float = Field(0.3, gt=0.0, le=1.0, description="CMA-ES's initial sigma, of the unit box")
    timeout_s: float = Field(300.0, gt=0.0, description="wall-clock limit of one run")
    traces: bool = True
    space: dict[str, Dimension] = Field(min_length=1)

    @property
    def keys(self) -> list[str]:
        return list(self.space)

    @property
    def searched(self) -> list[str]:
        """The keys the search moves: a choice of one value is a key held fixed."""
        return [k for k, d in self.space.items() if not (isinstance(d, Values) and len(d.values) == 1)]

    def values_at(self, x: np.ndarray) -> dict[str, Any]:
        """Key values of a point of the unit box over ``searched`` (integers rounded, choices by
        interval), and the fixed keys' values."""
        out = {k: d.values[0] for k, d in self.space.items() if k not in self.searched}
        for xi, key in zip(np.clip(x, 0.0, 1.0), self.searched):
            dim = self.space[key]
            if isinstance(dim, Values):
                out[key] = dim.values[min(int(xi * len(dim.values)), len(dim.values) - 1)]
            else:
                out[key] = dim.at(float(xi))
        return out

    def as_sweep(self) -> Sweep:
        """The space as a sweep: its keys checked by the sweep's rules, its runs on the same executors."""
        random = {}
        for key, dim in self.space.items():
            if isinstance(dim, Values):
                random[key] = Choice(dist="choice", values=dim.values)
            elif dim.integer:  # the values the search produces: its ends rounded
                random[key] = Choice(dist="choice", values=[dim.at(0.0), dim.at(1.0)])
            else:
                random[key] = Uniform(dist="uniform", low=dim.low, high=dim.high)
        return Sweep(
            name=self.name,
            scenario=self.scenario,
            seed=self.seed,
            plants=[self.plant],
            controllers=[self.controller],
            timeout_s=self.timeout_s,
            traces=self.traces,
            random=random,
        )


# -- loading -------------------------------------------------------------------------------


def builtin_specs() -> list[str]:
    return builtin_names("harness.falsify", "specs")


def load_spec(spec: str, overrides: dict | None = None) -> tuple[Spec, str, str]:
    """(spec, its source label, the scenario spec its runs load); ScenarioError on bad input.
    ``overrides``: the command's flags (--budget, ...) by key, None where not given."""
    parsed, source, base = load_model(spec, "harness.falsify", "specs", "spec", Spec)
    parsed = _with_flags(parsed, overrides or {})
    scenario_spec = scenario_of(parsed.scenario, base, source)
    sweep = parsed.as_sweep()
    try:
        check_keys(sweep, scenario_spec, source)
    except ScenarioError as exc:  # the sweep's labels say random.KEY: here it is space.KEY
        raise ScenarioError(
            source, exc.key.replace("random.", "space.", 1) if exc.key else None, exc.message
        ) from None
    _check_objective_applies(parsed, scenario_spec, source)
    _check_placements(parsed, scenario_spec, source)
    return parsed, source, scenario_spec


PLACEMENT_KEYS = ("uav.position_m", "uav.airspeed_mps", "destination.position_m")  # encounter_motion's inputs


def _placement_keys(spec: Spec, scenario_spec: str) -> list[str]:
    """The searched keys that move an encounter's intruder, where there is one."""
    keys = [k for k in spec.keys if ".encounter." in k or k.startswith(PLACEMENT_KEYS)]
    has_encounter = any(".encounter." in k for k in keys) or any(
        o.encounter is not None for o in load_scenario(scenario_spec).obstacles
    )
    return keys if has_encounter else []


def _check_placements(spec: Spec, scenario_spec: str, source: str) -> None:
    """An intruder's position follows from several keys at once (its speed times its time, ...):
    each bound alone can be valid while a combination places it out of range. Every combination
    of the placement keys' corners must load, so no run errors once the search has started."""
    keys = _placement_keys(spec, scenario_spec)
    if len(keys) < 2:
        return  # one key's ends are checked with the others (check_keys)
    dims = [spec.space[k] for k in keys]
    choices = [
        d.values if isinstance(d, Values) else d.corners(k.endswith("_deg")) for k, d in zip(keys, dims)
    ]
    for combo in itertools.product(*choices):
        try:
            load_scenario(scenario_spec, tuple(f"{k}={toml_value(v)}" for k, v in zip(keys, combo)))
        except ScenarioError as exc:
            at = ", ".join(f"{k} = {toml_value(v)}" for k, v in zip(keys, combo))
            why = f"{exc.key}: {exc.message}" if exc.key else exc.message
            raise ScenarioError(
                source,
                " and ".join(f"space.{k}" for k in keys),
                f"at {at} the scenario is refused ({why}); narrow these bounds",
            ) from None


def _with_flags(spec: Spec, flags: dict) -> Spec:
    """The spec with the flags' values; a bad one is blamed on its flag, not on the file."""
    given = {k: v for k, v in flags.items() if v is not None}
    try:
        return Spec.model_validate({**spec.model_dump(), **given})
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ScenarioError(f"--{err['loc'][0]}", None, describe_error(err)) from None


def _check_objective_applies(spec: Spec, scenario_spec: str, source: str) -> None:
    """no_collision_m has no value without obstacles: every run's objective would be missing."""
    if spec.objective != "no_collision_m" or any(k.split(".")[0] == "obstacles" for k in spec.keys):
        return
    if not load_scenario(scenario_spec).obstacles:
        raise ScenarioError(
            source,
            "objective",
            f"no_collision_m needs obstacles, and the scenario '{spec.scenario}' has none: "
            "choose another objective",
        )
