"""A falsification spec (as PSY-TaLiRo separates it from the model and the optimiser): the
space searched (scenario keys, ranges or choices), the objective (a robustness margin), the
budget and the optimiser's settings; loaded from a built-in name or a TOML file, and checked
against the scenario before anything runs (each key's bounds, every placement corner, an
objective that applies).

A spec may also give ``[distributions]``, in an envelope's syntax (harness/estimation/envelope.py:
uniform, normal, truncnormal, lognormal, weibull, vonmises, choice; checked by its
``check_envelope``), instead of or beside ``[space]``: the density of the conditions as they
occur. The distributed keys are searched in the marginals' standard-normal space (the
iso-probabilistic transform of harness/estimation/transform.py), clipped to +-``sigmas``: a
coordinate x of the optimiser's unit box is u = sigmas (2x - 1), and the key's value
F^-1(Phi(u)). Why there and not through each quantile function on [0, 1]: a failure lies in a
tail, which the quantile map squeezes into a sliver at the box's edge (a Weibull wind's top 4 %
is 4 % of the box, a fifth of it in u clipped to 4 sigma), so the optimiser's steps and a random
search's draws would barely resolve it; in u a tail is as wide as the bulk and every estimator
of harness estimate works there too. What the clip costs: conditions beyond ``sigmas`` (a
probability 3e-5 per side at 4) are never proposed; raise it for rarer failures. A uniform
marginal's values bunch toward its ends in u (harmless for the density, which is flat there).

``objective = "most-likely"`` (or ``--objective most-likely``) searches the failure of highest
density under those marginals (Corso et al. 2021's most-likely failure): see
harness/falsify/most_likely.py for the objective minimised. Without distributions it is refused
(a density is needed). With a margin objective the distributed keys are searched the same way
(the envelope's support, to ``sigmas``) and each run's log-density is recorded beside it."""

from __future__ import annotations

import functools
import itertools
import json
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
from harness.estimation.envelope import Choice as ChoiceOf
from harness.estimation.envelope import Distribution, Envelope, check_envelope
from harness.estimation.transform import StandardNormalTransform
from harness.verdict.requirements import BY_MARGIN, MARGIN_NAMES

METHODS = ("portfolio", "cmaes", "random")
MOST_LIKELY = "most-likely"
OBJECTIVES = (*MARGIN_NAMES, MOST_LIKELY)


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
    method: Literal[METHODS] = "portfolio"  # the optimisers registered (optimisers.OPTIMISERS)
    objective: Literal[OBJECTIVES] = "overall"
    # most-likely: a run is a failure where it fails the requirement this margin decides
    # (overall: any requirement), and the margin pulls a passing run toward one
    margin: Literal[MARGIN_NAMES] = "overall"
    seed: int = Field(0, ge=0)
    population: int | None = Field(
        None, ge=2, le=1000, description="CMA-ES (the portfolio's first local search); default 4 + 3 ln(dim)"
    )
    # 0.3 of the unit box: the first generation spreads over most of the space
    step_size: float = Field(
        0.3,
        gt=0.0,
        le=1.0,
        description="CMA-ES's initial sigma, of the unit box (the portfolio's local searches: at most this)",
    )
    timeout_s: float = Field(300.0, gt=0.0, description="wall-clock limit of one run")
    traces: bool = True
    sigmas: float = Field(4.0, gt=0.0, le=8.0, description="the distributions' search: u in +-sigmas")
    space: dict[str, Dimension] | None = Field(None, min_length=1)
    distributions: dict[str, Distribution] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _something_searched(self):
        if self.space is None and self.distributions is None:
            raise ValueError("expected a [space] or a [distributions] section (or both)")
        both = sorted(set(self.space or {}) & set(self.distributions or {}))
        if both:
            raise ValueError(f"{', '.join(both)} in both [space] and [distributions]: give each key once")
        return self

    @property
    def ranges(self) -> dict[str, Interval | Values]:
        """The [space] section's keys (none where the spec has only distributions)."""
        return dict(self.space or {})

    @property
    def distributed(self) -> list[str]:
        return list(self.distributions or {})

    @property
    def keys(self) -> list[str]:
        """Every key a run sets: the space's, then the distributions'."""
        return [*self.ranges, *self.distributed]

    @property
    def most_likely(self) -> bool:
        return self.objective == MOST_LIKELY

    @property
    def searched(self) -> list[str]:
        """The keys the search moves, the unit box's coordinates in this order: the space's (a
        choice of one value is a key held fixed), then every distributed key."""
        moved = [k for k, d in self.ranges.items() if not (isinstance(d, Values) and len(d.values) == 1)]
        return [*moved, *self.distributed]

    def values_at(self, x: np.ndarray) -> dict[str, Any]:
        """Key values of a point of the unit box over ``searched`` (integers rounded, choices by
        interval; a distributed key through the standard-normal space clipped to +-sigmas, as
        the module docstring says), and the fixed keys' values."""
        x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
        moved = self.searched[: len(self.searched) - len(self.distributed)]
        out = {k: d.values[0] for k, d in self.ranges.items() if k not in moved}
        for xi, key in zip(x, moved):
            dim = self.ranges[key]
            if isinstance(dim, Values):
                out[key] = dim.values[min(int(xi * len(dim.values)), len(dim.values) - 1)]
            else:
                out[key] = dim.at(float(xi))
        if self.distributions:
            u = self.sigmas * (2.0 * x[len(moved) :] - 1.0)
            envelope, transform = self._density()
            out.update(envelope.values_of(transform.to_physical(u)[0]))
        return out

    # -- the density (with [distributions]) ------------------------------------------------

    def envelope(self) -> Envelope:
        """The distributions as an envelope (its models, checks and transform, reused). Its
        ``failure`` stays ["any"]: Envelope refuses a requirement's name there (its check looks
        the name up among the Requirement objects, not their names), so the failure rule of
        ``margin``'s requirement is ``failure_requirement``'s, applied in most_likely.py."""
        return Envelope(
            name=self.name,
            scenario=self.scenario,
            plant=self.plant,
            controller=self.controller,
            score=self.margin,
            distributions=self.distributions,
        )

    @property
    def failure_text(self) -> str:
        """What counts as a failure, in words (most-likely)."""
        req = self.failure_requirement
        return "any requirement" if req is None else f"the {req} requirement"

    @property
    def failure_requirement(self) -> str | None:
        """The requirement whose failure is a failure (most-likely): ``margin``'s; None: any
        requirement (``overall``, whose sign every margined requirement decides)."""
        return BY_MARGIN[self.margin].name if self.margin in BY_MARGIN else None

    def transform(self) -> StandardNormalTransform:
        return self._density()[1]

    def _density(self) -> tuple[Envelope, StandardNormalTransform]:
        """An envelope of the distributions alone and its transform, built once per set of
        distributions (an Envelope validates its marginals with scipy: ms, at every run)."""
        dump = {k: d.model_dump(mode="json") for k, d in self.distributions.items()}
        return _density_of(json.dumps(dump))  # in the file's order: the columns of u

    def marginal_row(self, values: dict[str, Any]) -> np.ndarray:
        """The distributed keys' values as the transform's row (a choice: its value's index)."""
        row = []
        for key, d in (self.distributions or {}).items():
            row.append(d.values.index(values[key]) if isinstance(d, ChoiceOf) else float(values[key]))
        return np.array(row, dtype=float)

    def log_density(self, values: dict[str, Any]) -> float | None:
        """The joint log-density of a run's distributed values under the independent marginals
        (the envelope's, as harness estimate computes it); None without distributions."""
        if not self.distributions:
            return None
        return float(self.transform().log_density(self.marginal_row(values))[0])

    def density_bound(self) -> float:
        """The largest minus-log-density any point of the clipped search can have: the sum over
        the marginals of the largest -log p_i over u in [-sigmas, sigmas] (a choice: over its
        values of p > 0). Every family an envelope offers is unimodal on its support, so a
        continuous marginal's largest is at an end of that interval; a grid of u is taken with
        the ends all the same."""
        u = np.linspace(-self.sigmas, self.sigmas, 401)[:, None]
        total = 0.0
        for d, marginal in zip(self.distributions.values(), self.transform().marginals):
            if isinstance(d, ChoiceOf):
                total += max(-math.log(p) for p in d.probabilities if p > 0.0)
                continue
            x = StandardNormalTransform.of([marginal]).to_physical(u)[:, 0]
            total += float(np.max(-np.asarray(marginal.logpdf(x), dtype=float)))
        return total

    def as_sweep(self) -> Sweep:
        """The space as a sweep: its keys checked by the sweep's rules, its runs on the same executors."""
        random = {}
        for key, dim in self.ranges.items():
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


@functools.lru_cache(maxsize=16)
def _density_of(distributions_json: str) -> tuple[Envelope, StandardNormalTransform]:
    envelope = Envelope.model_validate({"distributions": json.loads(distributions_json)}, strict=False)
    return envelope, StandardNormalTransform.of(envelope.marginals())


# -- loading -------------------------------------------------------------------------------


def builtin_specs() -> list[str]:
    return builtin_names("harness.falsify", "specs")


def load_spec(spec: str, overrides: dict | None = None) -> tuple[Spec, str, str]:
    """(spec, its source label, the scenario spec its runs load); ScenarioError on bad input.
    ``overrides``: the command's flags (--budget, ...) by key, None where not given."""
    parsed, source, base = load_model(spec, "harness.falsify", "specs", "spec", Spec)
    parsed = _with_flags(parsed, overrides or {})
    scenario_spec = scenario_of(parsed.scenario, base, source)
    _check_density(parsed, source, overrides or {})
    sweep = parsed.as_sweep()
    try:
        check_keys(sweep, scenario_spec, source)
    except ScenarioError as exc:  # the sweep's labels say random.KEY: here it is space.KEY
        raise ScenarioError(
            source, exc.key.replace("random.", "space.", 1) if exc.key else None, exc.message
        ) from None
    if parsed.distributions:  # as an envelope's: the plant reads it, no mass outside its range
        check_envelope(parsed.envelope(), scenario_spec, source)
    _check_objective_applies(parsed, scenario_spec, source)
    _check_placements(parsed, scenario_spec, source)
    return parsed, source, scenario_spec


PLACEMENT_KEYS = ("uav.position_m", "uav.airspeed_mps", "destination.position_m")  # encounter_motion's inputs


def _check_density(spec: Spec, source: str, flags: dict) -> None:
    """most-likely needs the density of [distributions]: blamed on the flag where it set it."""
    if spec.most_likely and not spec.distributions:
        by_flag = flags.get("objective") is not None
        raise ScenarioError(
            "--objective" if by_flag else source,
            None if by_flag else "objective",
            "most-likely needs a density: give the spec a [distributions] section (an envelope's marginals)",
        )


def _placement_keys(spec: Spec, scenario_spec: str) -> list[str]:
    """The searched space keys that move an encounter's intruder, where there is one (the
    distributed keys are checked as an envelope's, one at a time)."""
    keys = [k for k in spec.ranges if ".encounter." in k or k.startswith(PLACEMENT_KEYS)]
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
        flag = f"--{err['loc'][0]}" if err["loc"] else ", ".join(f"--{k}" for k in given)
        raise ScenarioError(flag, None, describe_error(err)) from None


def _check_objective_applies(spec: Spec, scenario_spec: str, source: str) -> None:
    """no_collision_m has no value without obstacles: every run's objective would be missing
    (most-likely: the margin that guides it)."""
    key, name = ("margin", spec.margin) if spec.most_likely else ("objective", spec.objective)
    if name != "no_collision_m" or any(k.split(".")[0] == "obstacles" for k in spec.keys):
        return
    if not load_scenario(scenario_spec).obstacles:
        raise ScenarioError(
            source,
            key,
            f"no_collision_m needs obstacles, and the scenario '{spec.scenario}' has none: "
            f"choose another {key}",
        )
