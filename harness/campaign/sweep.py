"""Sweep files (docs/guide/batch.md): a grid (full factorial over dotted scenario keys)
times Monte Carlo samples times plants times controllers, expanded into runs
whose ids and seeds follow from the campaign alone.

    name = "wind"             scenario = "paper"        seed = 0
    plants = ["jsbsim"]       controllers = ["nmpc", "pid"]
    samples = 20              timeout_s = 300           traces = true
    [grid]    "wind.speed_mps" = [0.0, 1.0, 2.0]
    [random]  "aircraft.mass_scale" = {dist = "uniform", low = 0.8, high = 1.2}

Distributions: uniform (low, high), normal (mean, std, and optional low, high:
a truncated normal, drawn by rejection from the same generator), loguniform
(low, high, both > 0), choice (values). Numbers must be finite and low <= high.
Before anything runs, every distribution's support is checked against the
scenario key's bounds (the ge/gt/le/lt of its field: a normal on a bounded key
needs low and high), both ends of it and every grid and choice value go
through the scenario's validation, and a key that takes integers is only
gridded or chosen. A sample's draws and seed depend on the grid point and the
sample index, not on the plant or controller: NMPC and PID fly the same draws.

A grid or random key ``seed`` sets the runs' seed (the scenario's seed, the
csv's seed column and the repeat command's ``--seed``); without it each
sample's seed derives from the campaign's seed. A grid key ``scenario`` makes the
geometry a dimension: its values are scenarios (built-in names, or paths relative
to the sweep file) that replace the sweep's ``scenario`` run by run.

Runs are expanded lazily (``expand`` is a generator, ``Sweep.run_count``
arithmetic), so memory does not grow with their number; ``load_sweep`` refuses
more than ``max_runs`` (``harness batch``: MAX_RUNS unless ``--yes``).
"""

from __future__ import annotations

import itertools
import math
import re
import shlex
from collections.abc import Container, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from harness.config.loading import ScenarioError, builtin_names, load_model
from harness.config.scenario import Scenario, load_scenario, resolve_path
from harness.plants.sections import check_plant_keys

MAX_RUNS = 100_000  # `harness batch` refuses a larger campaign unless --yes
NOT_OVERRIDES = ("seed", "scenario")
# (key, value, keys that value makes irrelevant): grid points differing only in these fly once
IRRELEVANT_WHEN = (
    ("wind.speed_mps", 0.0, ("wind.direction_deg",)),
    ("wind.turbulence", "none", ("wind.turbulence_severity",)),
)  # grid keys that are not scenario keys (module docstring)


class _Dist(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    @model_validator(mode="after")
    def _ordered(self):
        low, high = getattr(self, "low", None), getattr(self, "high", None)
        if low is not None and high is not None and low > high:
            raise ValueError(f"expected low <= high, got low = {low:g}, high = {high:g}")
        return self

    @property
    def support(self) -> tuple[float, float]:
        """The closed interval the draws fall in."""
        low, high = getattr(self, "low", None), getattr(self, "high", None)
        return (-math.inf if low is None else low, math.inf if high is None else high)


class Uniform(_Dist):
    dist: Literal["uniform"]
    low: float
    high: float


class Normal(_Dist):
    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0.0)
    low: float | None = None  # truncated at low and high when given
    high: float | None = None

    @model_validator(mode="after")
    def _mass(self):
        lo, hi = self.support
        scale = self.std * math.sqrt(2)
        kept = (
            0.5 * (math.erf((hi - self.mean) / scale) - math.erf((lo - self.mean) / scale))
            if self.std
            else float(lo <= self.mean <= hi)
        )
        if kept < 0.01:
            raise ValueError(f"low and high keep {100 * kept:.2g} % of the normal; widen them or use uniform")
        return self


class LogUniform(_Dist):
    dist: Literal["loguniform"]
    low: float = Field(gt=0.0)
    high: float = Field(gt=0.0)


class Choice(_Dist):
    dist: Literal["choice"]
    values: list[Any] = Field(min_length=1)


Distribution = Annotated[Uniform | Normal | LogUniform | Choice, Field(discriminator="dist")]


class Sweep(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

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

    @field_validator("name")
    @classmethod
    def _safe_name(cls, name: str) -> str:
        """A folder name under reports/campaigns/, as a scenario's name: no '..', no '/'."""
        return Scenario._safe_name(name)

    @field_validator("grid")
    @classmethod
    def _non_empty(cls, grid):
        for key, values in grid.items():
            if not values:
                raise ValueError(f"grid key '{key}' has no values")
        return grid

    def grid_points(self, merge: bool = True) -> Iterator[dict[str, Any]]:
        """The full factorial, each physical condition once: of points that differ only in keys
        their other values make irrelevant (the direction of no wind), the first is flown
        (``merge=False``: every point, as campaigns before this merge numbered them)."""
        points = (dict(zip(self.grid, combo)) for combo in itertools.product(*self.grid.values()))
        if not merge or not any(key in self.grid for key, _, _ in IRRELEVANT_WHEN):
            yield from points  # nothing to merge: no set that grows with the grid
            return
        seen = set()
        for point in points:
            condition = same_condition(point)
            if condition not in seen:
                seen.add(condition)
                yield point

    @property
    def point_count(self) -> int:
        """How many points grid_points yields, without walking the grid (a grid of 1e8 points is
        refused by its count, and counting it point by point would hold every condition seen).
        The distinct conditions are a product over blocks, a rule's key with the keys it makes
        irrelevant and every other key alone, so each block is counted over its own values."""
        if not any(key in self.grid for key, _, _ in IRRELEVANT_WHEN):
            return math.prod(len(values) for values in self.grid.values())
        blocks: list[set[str]] = []
        for key, _, irrelevant in IRRELEVANT_WHEN:
            if key in self.grid:
                block = {key, *(k for k in irrelevant if k in self.grid)}
                for other in [b for b in blocks if b & block]:  # rules sharing a key count together
                    blocks.remove(other)
                    block |= other
                blocks.append(block)
        count = 1
        for block in blocks:
            keys = [k for k in self.grid if k in block]
            combos = itertools.product(*(self.grid[k] for k in keys))
            count *= len({same_condition(dict(zip(keys, combo))) for combo in combos})
        alone = [k for k in self.grid if not any(k in b for b in blocks)]
        return count * math.prod(len({toml_value(v) for v in self.grid[k]}) for k in alone)

    @property
    def run_count(self) -> int:
        return self.point_count * self.samples * len(self.plants) * len(self.controllers)


def same_condition(point: dict[str, Any]) -> tuple:
    """The point as the physical condition it flies: the keys made irrelevant by another's
    value dropped (plants/base.py's wind_ned_mps is zero for zero speed whatever the direction;
    the JSBSim plant reads the severity only with turbulence on)."""
    dropped = {
        k
        for key, value, irrelevant in IRRELEVANT_WHEN
        if key in point and point[key] == value
        for k in irrelevant
    }
    return tuple((k, toml_value(v)) for k, v in point.items() if k not in dropped)


def _seed(campaign_seed: int, point: int, sample: int, stream: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([campaign_seed, point, sample, stream])


def draw(sweep: Sweep, point: int, sample: int) -> dict[str, Any]:
    if not sweep.random:
        return {}
    rng = np.random.default_rng(_seed(sweep.seed, point, sample, 1))
    out = {}
    for key in sorted(sweep.random):
        d = sweep.random[key]
        if isinstance(d, Uniform):
            out[key] = float(rng.uniform(d.low, d.high))
        elif isinstance(d, Normal):
            lo, hi = d.support
            x = rng.normal(d.mean, d.std)
            while not lo <= x <= hi:  # truncated: _mass keeps at least 1 % of the draws
                x = rng.normal(d.mean, d.std)
            out[key] = float(x)
        elif isinstance(d, LogUniform):
            out[key] = float(np.exp(rng.uniform(np.log(d.low), np.log(d.high))))
        else:
            out[key] = d.values[int(rng.integers(len(d.values)))]
    return out


TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped, any other
    character (accents, emoji) as it is."""
    return '"' + "".join(TOML_ESCAPES.get(c, _control(c)) for c in text) + '"'


def _control(c: str) -> str:
    return f"\\u{ord(c):04X}" if ord(c) < 0x20 or ord(c) == 0x7F else c


def toml_value(value: Any) -> str:
    """A value as TOML reads it back: strings, booleans, integers, floats (inf and nan too),
    arrays, and tables as inline tables."""
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return _toml_float(float(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # TOML has no null: a key left out takes its default
        items = (f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items() if v is not None)
        return "{" + ", ".join(items) + "}"
    raise TypeError(f"no TOML value for {type(value).__name__} {value!r}")


def _toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)  # 0.1, 1e+16, 5e-324: all TOML floats


def toml_key(key: str) -> str:
    return key if BARE_KEY.fullmatch(key) else toml_string(key)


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
        """--set assignments of the values; a `seed` key goes as the run's seed and a `scenario`
        key as the scenario instead."""
        return tuple(f"{k}={toml_value(v)}" for k, v in self.values.items() if k not in NOT_OVERRIDES)

    @property
    def command(self) -> str:
        sets = "".join(f" --set {shlex.quote(o)}" for o in self.overrides)
        return (
            f"harness run {shlex.quote(self.scenario)} --plant {self.plant} --controller {self.controller} "
            f"--seed {self.seed}{sets}"
        )


def expand(
    sweep: Sweep, scenario_spec: str, skip: Container[str] = (), merge: bool = True
) -> Iterator[RunSpec]:
    """The sweep's runs, one at a time; ids in `skip` are left out (and their draws not made);
    ``merge=False``: over every grid point, the same physical condition more than once."""
    for p, point in enumerate(sweep.grid_points(merge)):
        for s in range(sweep.samples):
            runs = [
                (f"p{p:03d}-s{s:04d}-{plant}-{controller}", plant, controller)
                for plant in sweep.plants
                for controller in sweep.controllers
            ]
            runs = [r for r in runs if r[0] not in skip]
            if not runs:
                continue
            values = {**point, **draw(sweep, p, s)}
            if "seed" in values:
                seed = int(values["seed"])
            else:
                seed = int(_seed(sweep.seed, p, s, 0).generate_state(1)[0] % 2**31)
            scenario = values.get("scenario", scenario_spec)
            for run_id, plant, controller in runs:
                yield RunSpec(run_id, scenario, plant, controller, seed, p, s, values)


def builtin_sweeps() -> list[str]:
    return builtin_names("harness.campaign", "sweeps")


def check_run_limit(sweep: Sweep, source: str, max_runs: int) -> None:
    """More runs than ``max_runs`` refused, naming the source (``harness batch``: pass --yes)."""
    if sweep.run_count > max_runs:
        message = f"{sweep.run_count:,} runs, more than the limit of {max_runs:,}; pass --yes to run them"
        raise ScenarioError(source, None, message)


def load_sweep(spec: str, max_runs: int | None = None) -> tuple[Sweep, str, str]:
    """(sweep, its source label, the scenario spec its runs load) from a built-in name or a path.
    A scenario path is taken relative to the sweep file; more runs than `max_runs` are refused."""
    sweep, source, base = load_model(spec, "harness.campaign", "sweeps", "sweep", Sweep)
    if max_runs is not None:
        check_run_limit(sweep, source, max_runs)
    scenario_spec = scenario_of(sweep.scenario, base, source)
    if "scenario" in sweep.grid:  # the geometry as a dimension: each value resolved like `scenario`
        resolved = [
            scenario_of(v, base, source, "grid.scenario") if isinstance(v, str) else v
            for v in sweep.grid["scenario"]
        ]
        sweep = sweep.model_copy(update={"grid": {**sweep.grid, "scenario": resolved}})
    check_keys(sweep, scenario_spec, source)
    return sweep, source, scenario_spec


def scenario_of(scenario: str, base: Path | None, source: str, key: str = "scenario") -> str:
    """The scenario spec a file names: a built-in name, or a path relative to the file's folder."""
    if base is not None and (base / scenario).is_file():
        scenario = str(base / scenario)
    try:
        resolve_path(scenario)
    except ScenarioError as exc:
        what = exc.message if key == "scenario" else f"{scenario!r}: {exc.message}"
        raise ScenarioError(source, key, what) from None
    return scenario


def check_keys(sweep: Sweep, scenario_spec: str, source: str) -> None:
    """Every grid value and choice, and every distribution's support, must make valid scenarios
    (on every scenario of a `scenario` grid key), and every key must be one the plants read."""
    scenarios = sweep.grid.get("scenario", [scenario_spec])
    for value in scenarios:
        if not isinstance(value, str):
            raise ScenarioError(source, "grid.scenario", f"expected a scenario name or path, got {value!r}")
    for spec in scenarios:
        for key, values in sweep.grid.items():
            for value in values if key != "scenario" else ():
                _try(spec, {key: value}, source, f"grid.{key}")
        for key, d in sweep.random.items():
            label = f"random.{key}"
            if isinstance(d, Choice):
                for value in d.values:
                    _try(spec, {key: value}, source, label)
                continue
            _check_support(d, scenario_field(key), source, label)
            ends = [x for x in d.support if math.isfinite(x)] or [d.mean]
            for x in ends:
                _try(spec, {key: x}, source, label)
    check_plant_keys(sweep.grid, sweep.plants, source, "grid.")
    check_plant_keys(sweep.random, sweep.plants, source, "random.")


def scenario_field(key: str):
    """The pydantic field of a dotted scenario key (list items by index), or None."""
    model, info = Scenario, None
    for part in key.split("."):
        if part.isdigit() and get_args(model):
            model, info = get_args(model)[0], None
            continue
        fields = getattr(model, "model_fields", None)
        if not isinstance(fields, dict) or part not in fields:
            return None
        info = fields[part]
        model = info.annotation
        models = [a for a in get_args(model) if isinstance(a, type) and issubclass(a, BaseModel)]
        if len(models) == 1 and type(None) in get_args(model):  # an optional section
            model = models[0]
    return info


def field_bounds(info) -> tuple[float, float, bool, bool]:
    """(low, high, low open, high open) of a pydantic field from its ge/gt/le/lt."""
    lo, hi, lo_open, hi_open = -math.inf, math.inf, False, False
    for m in info.metadata:
        if getattr(m, "ge", None) is not None:
            lo = m.ge
        if getattr(m, "gt", None) is not None:
            lo, lo_open = m.gt, True
        if getattr(m, "le", None) is not None:
            hi = m.le
        if getattr(m, "lt", None) is not None:
            hi, hi_open = m.lt, True
    return lo, hi, lo_open, hi_open


def _check_support(d: _Dist, info, source: str, label: str) -> None:
    """A continuous distribution's draws must stay inside the key's ge/gt/le/lt bounds."""
    if info is None:
        return
    if info.annotation in (int, bool):
        message = f"the key takes {info.annotation.__name__} values, {d.dist} draws fractions: use choice"
        raise ScenarioError(source, label, message)
    lo, hi, lo_open, hi_open = field_bounds(info)
    dlo, dhi = d.support
    if dlo < lo or dhi > hi or (lo_open and dlo == lo) or (hi_open and dhi == hi):
        allowed = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        allowed = allowed.replace("[-inf", "(-inf").replace("inf]", "inf)")
        if isinstance(d, Normal) and not (math.isfinite(dlo) and math.isfinite(dhi)):
            raise ScenarioError(
                source, label, f"a normal draws outside the key's range {allowed}: give it low and high"
            )
        raise ScenarioError(
            source, label, f"{d.dist} draws from [{dlo:g}, {dhi:g}], outside the key's range {allowed}"
        )


def _try(scenario_spec, values, source, label):
    overrides = tuple(f"{k}={toml_value(v)}" for k, v in values.items())
    try:
        load_scenario(scenario_spec, overrides)
    except ScenarioError as exc:
        raise ScenarioError(source, label, exc.message) from None
