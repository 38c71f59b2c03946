"""Sweep files (CONTRACTS.md): a grid (full factorial over dotted scenario keys)
times Monte Carlo samples times plants times controllers, expanded into runs
whose ids and seeds follow from the campaign alone.

    name = "wind"             scenario = "paper"        seed = 0
    plants = ["jsbsim"]       controllers = ["nmpc", "pid"]
    samples = 20              timeout_s = 300           traces = true
    [grid]    "wind.speed_mps" = [0.0, 1.0, 2.0]
    [random]  "aircraft.mass_scale" = {dist = "uniform", low = 0.8, high = 1.2}

Distributions: uniform (low, high), normal (mean, std), loguniform (low, high,
both > 0), choice (values). A sample's draws and seed depend on the grid point
and the sample index, not on the plant or controller: NMPC and PID fly the
same draws.
"""

from __future__ import annotations

import itertools
import json
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .scenario import ScenarioError, load_scenario, resolve_path


class _Dist(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Uniform(_Dist):
    dist: Literal["uniform"]
    low: float
    high: float


class Normal(_Dist):
    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0.0)


class LogUniform(_Dist):
    dist: Literal["loguniform"]
    low: float = Field(gt=0.0)
    high: float = Field(gt=0.0)


class Choice(_Dist):
    dist: Literal["choice"]
    values: list[Any] = Field(min_length=1)


Distribution = Annotated[Uniform | Normal | LogUniform | Choice, Field(discriminator="dist")]


class Sweep(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = "sweep"
    scenario: str = "paper"
    seed: int = Field(0, ge=0)
    plants: list[Literal["pointmass", "jsbsim"]] = Field(default_factory=lambda: ["jsbsim"], min_length=1)
    controllers: list[Literal["nmpc", "pid"]] = Field(default_factory=lambda: ["nmpc", "pid"], min_length=1)
    samples: int = Field(1, ge=1, le=100000)
    timeout_s: float = Field(300.0, gt=0.0, description="wall-clock limit of one run")
    traces: bool = Field(True, description="keep each run's trace (gzip)")
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, Distribution] = Field(default_factory=dict)

    @field_validator("grid")
    @classmethod
    def _non_empty(cls, grid):
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid key '{key}' has no values")
        return grid

    @property
    def grid_points(self) -> list[dict[str, Any]]:
        keys = list(self.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*(self.grid[k] for k in keys))]


def _seed(campaign_seed: int, point: int, sample: int, stream: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([campaign_seed, point, sample, stream])


def draw(sweep: Sweep, point: int, sample: int) -> dict[str, Any]:
    rng = np.random.default_rng(_seed(sweep.seed, point, sample, 1))
    out = {}
    for key in sorted(sweep.random):
        d = sweep.random[key]
        if isinstance(d, Uniform):
            out[key] = float(rng.uniform(d.low, d.high))
        elif isinstance(d, Normal):
            out[key] = float(rng.normal(d.mean, d.std))
        elif isinstance(d, LogUniform):
            out[key] = float(np.exp(rng.uniform(np.log(d.low), np.log(d.high))))
        else:
            out[key] = d.values[int(rng.integers(len(d.values)))]
    return out


def toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(float(value)) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class RunSpec:
    run_id: str
    scenario: str
    plant: str
    controller: str
    seed: int
    point: int
    sample: int
    values: dict[str, Any]  # the grid point's and the sample's values, by key

    @property
    def overrides(self) -> tuple[str, ...]:
        return tuple(f"{k}={toml_value(v)}" for k, v in self.values.items())

    @property
    def command(self) -> str:
        sets = " ".join(f"--set '{o}'" for o in self.overrides)
        return (
            f"harness run {self.scenario} --plant {self.plant} --controller {self.controller} "
            f"--seed {self.seed} {sets}"
        ).strip()


def expand(sweep: Sweep, scenario_spec: str) -> list[RunSpec]:
    runs = []
    for p, point in enumerate(sweep.grid_points):
        for s in range(sweep.samples):
            seed = int(_seed(sweep.seed, p, s, 0).generate_state(1)[0] % 2**31)
            values = {**point, **draw(sweep, p, s)}
            for plant in sweep.plants:
                for controller in sweep.controllers:
                    run_id = f"p{p:03d}-s{s:04d}-{plant}-{controller}"
                    runs.append(RunSpec(run_id, scenario_spec, plant, controller, seed, p, s, values))
    return runs


def builtin_sweeps() -> list[str]:
    folder = resources.files("harness") / "sweeps"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_sweep(spec: str) -> tuple[Sweep, str, str]:
    """(sweep, its source label, the scenario spec its runs load) from a built-in name or a path.
    A scenario path is taken relative to the sweep file."""
    if spec in builtin_sweeps():
        text = (resources.files("harness") / "sweeps" / f"{spec}.toml").read_text()
        source, base = f"built-in sweep '{spec}'", None
    else:
        path = Path(spec)
        if not path.is_file():
            raise ScenarioError(
                str(path), None, f"no such sweep file (built-ins: {', '.join(builtin_sweeps())})"
            )
        source, text, base = str(path), path.read_text(), path.parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, None, f"malformed TOML: {exc}") from None
    try:
        sweep = Sweep.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"]) or None
        msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"].removeprefix("Value error, ")
        raise ScenarioError(source, key, msg) from None
    scenario_spec = sweep.scenario
    if base is not None and (base / scenario_spec).is_file():
        scenario_spec = str(base / scenario_spec)
    try:
        resolve_path(scenario_spec)
    except ScenarioError as exc:
        raise ScenarioError(source, "scenario", exc.message) from None
    _check_keys(sweep, scenario_spec, source)
    return sweep, source, scenario_spec


def _check_keys(sweep: Sweep, scenario_spec: str, source: str) -> None:
    """Every grid value and a draw of every distribution must make a valid scenario."""
    for key, values in sweep.grid.items():
        for value in values:
            _try(scenario_spec, {key: value}, source, f"grid.{key}")
    for key in sweep.random:
        _try(scenario_spec, {key: draw(sweep, 0, 0)[key]}, source, f"random.{key}")


def _try(scenario_spec, values, source, label):
    overrides = tuple(f"{k}={toml_value(v)}" for k, v in values.items())
    try:
        load_scenario(scenario_spec, overrides)
    except ScenarioError as exc:
        raise ScenarioError(source, label, exc.message) from None
