"""Operational envelopes: the conditions a law will meet, drawn as they occur.

    name = "light-wind"    scenario = "paper"    plant = "jsbsim"    controller = "nmpc"
    method = "subset"      budget = 2000         failure = ["any"]   score = "overall"
    [fixed]           "duration_s" = 400.0                       (a law variant is a fixed key)
    [distributions]   "wind.speed_mps" = {dist = "weibull", shape = 2.0, scale = 1.1, high = 3.0}

Distributions: uniform (low, high), normal (mean, std), truncnormal (mean, std, low, high),
lognormal (median, sigma), weibull (shape, scale), vonmises (mean_deg, kappa; in degrees, on
mean_deg +- 180), choice (values, p; p defaults to equal). ``low``/``high`` truncate any
continuous one (the density renormalised inside them). The marginals are INDEPENDENT: a joint
law (gusts that grow with the mean wind) cannot be written here.

Checked before anything flies, each error one ScenarioError naming the file and the key: a key
outside the scenario schema or one the plant does not read, bad parameters, a fixed value or a
choice the scenario refuses, and a distribution with mass outside its key's range (the message
says how much, and that ``low``/``high`` truncate it). Every run also carries its own random
streams (pixel noise, turbulence) from a seed drawn for that run: they are part of the
envelope too, drawn anew for each run, which keeps every method unbiased (a noisy limit state
in u is the limit state of the joint space of u and the run's seed).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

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
from scipy import stats

from harness.campaign.sweep import field_bounds, scenario_field, toml_value
from harness.config.loading import ScenarioError, builtin_names, describe_error, load_model
from harness.config.scenario import load_scenario
from harness.plants.sections import check_plant_keys
from harness.verdict.requirements import MARGIN_NAMES, REQUIREMENT_NAMES

from .api import METHODS

MIN_KEPT_MASS = 1e-6  # a truncation that keeps less of its distribution is a typing error


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class _Continuous(_Model):
    """A continuous marginal; ``low``/``high`` truncate it."""

    low: float | None = None
    high: float | None = None

    def base(self):
        raise NotImplementedError

    def natural_support(self) -> tuple[float, float]:
        return tuple(float(x) for x in self.base().support())

    @property
    def support(self) -> tuple[float, float]:
        lo, hi = self.natural_support()
        return (
            lo if self.low is None else max(lo, self.low),
            hi if self.high is None else min(hi, self.high),
        )

    @model_validator(mode="after")
    def _truncation(self):
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise ValueError(f"expected low < high, got low = {self.low:g}, high = {self.high:g}")
        kept = self.kept_mass()
        if kept < MIN_KEPT_MASS:
            raise ValueError(f"low and high keep {kept:.2g} of the distribution's mass; widen them")
        return self

    def kept_mass(self) -> float:
        base, (lo, hi) = self.base(), self.support
        return float(base.cdf(hi) - base.cdf(lo)) if lo < hi else 0.0

    def marginal(self):
        """The frozen distribution (truncated where low/high are given)."""
        base = self.base()
        if self.low is None and self.high is None:
            return base
        return Truncated(base, *self.support)


class Uniform(_Continuous):
    dist: Literal["uniform"]
    low: float
    high: float

    def base(self):
        return stats.uniform(self.low, max(self.high - self.low, 1e-300))  # low >= high: refused

    def marginal(self):
        return self.base()


class Normal(_Continuous):
    dist: Literal["normal"]
    mean: float
    std: float = Field(gt=0.0)

    def base(self):
        return stats.norm(self.mean, self.std)


class TruncNormal(_Continuous):
    dist: Literal["truncnormal"]
    mean: float
    std: float = Field(gt=0.0)
    low: float
    high: float

    def base(self):
        return stats.norm(self.mean, self.std)

    def marginal(self):
        a, b = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        return stats.truncnorm(a, b, loc=self.mean, scale=self.std)


class LogNormal(_Continuous):
    dist: Literal["lognormal"]
    median: float = Field(gt=0.0)
    sigma: float = Field(gt=0.0, description="std of the log")

    def base(self):
        return stats.lognorm(self.sigma, scale=self.median)


class Weibull(_Continuous):
    dist: Literal["weibull"]
    shape: float = Field(gt=0.0)
    scale: float = Field(gt=0.0)

    def base(self):
        return stats.weibull_min(self.shape, scale=self.scale)


class VonMises(_Continuous):
    dist: Literal["vonmises"]
    mean_deg: float
    kappa: float = Field(gt=0.0, description="concentration; near 0 a uniform direction")

    def base(self):
        return stats.vonmises(self.kappa, loc=self.mean_deg, scale=180.0 / math.pi)

    def natural_support(self) -> tuple[float, float]:
        return (self.mean_deg - 180.0, self.mean_deg + 180.0)  # one turn, centred on the mean

    def marginal(self):
        """Always on its turn: scipy's vonmises lives on the real line (ppf(0) = -inf, a cdf
        beyond 1 past the turn), so the turn mean_deg +- 180 is made explicit."""
        return Truncated(self.base(), *self.support)


class Choice(_Model):
    dist: Literal["choice"]
    values: list[Any] = Field(min_length=1)
    p: list[float] | None = None

    @field_validator("p")
    @classmethod
    def _probabilities(cls, p):
        if p is not None and (any(x < 0 for x in p) or abs(sum(p) - 1.0) > 1e-9):
            raise ValueError(f"expected probabilities >= 0 that sum to 1, got a sum of {sum(p):g}")
        return p

    @model_validator(mode="after")
    def _one_each(self):
        if self.p is not None and len(self.p) != len(self.values):
            raise ValueError(
                f"expected one probability per value: {len(self.values)} values, {len(self.p)} p"
            )
        return self

    @property
    def probabilities(self) -> list[float]:
        return self.p or [1.0 / len(self.values)] * len(self.values)

    def marginal(self):
        """The value's index, 0 .. k-1, with the probabilities p."""
        return stats.rv_discrete(values=(np.arange(len(self.values)), self.probabilities))()


DISTRIBUTIONS = {c.model_fields["dist"].annotation.__args__[0]: c
                 for c in (Uniform, Normal, TruncNormal, LogNormal, Weibull, VonMises, Choice)}  # fmt: skip


def _tag(value) -> str | None:
    """A marginal's union member by its class name: capitalised, so an error's key leaves it out
    (harness.config.loading.error_key: 'distributions.wind.speed_mps', not '....weibull.shape')."""
    dist = value.get("dist") if isinstance(value, dict) else getattr(value, "dist", None)
    return DISTRIBUTIONS[dist].__name__ if isinstance(dist, str) and dist in DISTRIBUTIONS else None


Distribution = Annotated[
    Union[tuple(Annotated[c, Tag(c.__name__)] for c in DISTRIBUTIONS.values())],  # noqa: UP007
    Discriminator(
        _tag,
        custom_error_type="distribution",
        custom_error_message=f"expected dist = one of {', '.join(DISTRIBUTIONS)}",
    ),
]


class Truncated:
    """A continuous distribution restricted to [low, high] and renormalised: ppf, isf and logpdf
    as the standard-normal transform uses them, computed in the tail that keeps precision."""

    def __init__(self, base, low: float, high: float):
        self.base, self.low, self.high = base, low, high
        self._cdf_low, self._sf_high = float(base.cdf(low)), float(base.sf(high))
        self._mass = 1.0 - self._cdf_low - self._sf_high

    def ppf(self, q):
        return np.clip(self.base.ppf(self._cdf_low + np.asarray(q) * self._mass), self.low, self.high)

    def isf(self, q):
        return np.clip(self.base.isf(self._sf_high + np.asarray(q) * self._mass), self.low, self.high)

    def cdf(self, x):
        return np.clip((self.base.cdf(x) - self._cdf_low) / self._mass, 0.0, 1.0)

    def logpdf(self, x):
        x = np.asarray(x, dtype=float)
        inside = (x >= self.low) & (x <= self.high)
        return np.where(inside, self.base.logpdf(x) - math.log(self._mass), -np.inf)

    def support(self):
        return self.low, self.high


class Envelope(_Model):
    name: str = Field("envelope", pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,52}$", description="a folder name")
    scenario: str = "paper"
    plant: Literal["pointmass", "jsbsim"] = "jsbsim"
    controller: Literal["nmpc", "pid"] = "nmpc"
    method: Literal[METHODS] = "subset"
    budget: int = Field(2000, gt=0, le=1_000_000, description="runs, at most")
    failure: list[str] = Field(default_factory=lambda: ["any"], min_length=1)
    score: Literal[MARGIN_NAMES] = "overall"
    seed: int = Field(0, ge=0)
    target: float | None = Field(None, gt=0.0, lt=1.0, description="the failure probability to decide")
    confidence: float = Field(0.95, gt=0.0, lt=1.0)
    batch: int = Field(50, ge=1, le=100_000, description="mc: runs between looks of the sequential test")
    timeout_s: float = Field(300.0, gt=0.0, description="wall-clock limit of one run")
    traces: bool = Field(False, description="keep each run's trace: thousands of runs, so off by default")
    fixed: dict[str, Any] = Field(default_factory=dict)
    distributions: dict[str, Distribution] = Field(min_length=1)

    @field_validator("failure")
    @classmethod
    def _known_requirements(cls, failure):
        for name in failure:
            if name != "any" and name not in REQUIREMENT_NAMES:
                raise ValueError(
                    f"unknown requirement {name!r}: expected 'any' or one of {', '.join(REQUIREMENT_NAMES)}"
                )
        if "any" in failure and len(failure) > 1:
            raise ValueError("'any' already counts every requirement: give it alone")
        return failure

    @property
    def keys(self) -> list[str]:
        """The distributed keys, in the file's order: the columns of the standard-normal space."""
        return list(self.distributions)

    def marginals(self) -> list:
        return [d.marginal() for d in self.distributions.values()]

    def driver_options(self) -> dict:
        """The method's options for this budget: mc's batch; cross-entropy's step, its default
        (budget // 6, at least 100) where that and the final third fit the budget, else a third
        of the budget (two steps and the final sample: a small budget, a rough estimate)."""
        if self.method == "mc":
            return {"batch_size": min(self.batch, self.budget)}
        if self.method == "cross-entropy":
            step = max(100, self.budget // 6)
            return {
                "samples_per_iteration": step if step + self.budget // 3 <= self.budget else self.budget // 3
            }
        return {}

    def values_of(self, row: np.ndarray) -> dict[str, Any]:
        """A run's key values from one row of the marginals' values (a choice's index mapped to
        its value), after the fixed keys."""
        out = dict(self.fixed)
        for x, (key, d) in zip(row, self.distributions.items()):
            out[key] = d.values[int(round(x))] if isinstance(d, Choice) else float(x)
        return out

    def counts_as_failure(self, failed_requirements: list[str]) -> bool:
        """Whether a run that failed these requirements is a failure of this envelope."""
        if self.failure == ["any"]:
            return bool(failed_requirements)
        return any(r in self.failure for r in failed_requirements)


# -- loading -------------------------------------------------------------------------------


def builtin_envelopes() -> list[str]:
    return builtin_names("harness", "envelopes")


def load_envelope(spec: str, overrides: dict | None = None) -> tuple[Envelope, str, str]:
    """(envelope, its source label, the scenario spec its runs load); ScenarioError on bad input.
    ``overrides``: the command's flags (--budget, --method, ...) by key, None where not given."""
    from harness.campaign.sweep import scenario_of

    envelope, source, base = load_model(spec, "harness", "envelopes", "envelope", Envelope)
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    if given:
        try:
            envelope = Envelope.model_validate({**envelope.model_dump(), **given})
        except ValidationError as exc:
            err = exc.errors()[0]
            raise ScenarioError(f"--{err['loc'][0]}", None, describe_error(err)) from None
    scenario_spec = scenario_of(envelope.scenario, base, source)
    check_envelope(envelope, scenario_spec, source)
    return envelope, source, scenario_spec


def check_envelope(envelope: Envelope, scenario_spec: str, source: str) -> None:
    """Every key a scenario key the plant reads; the fixed values, every choice and both ends of
    each support loading as a scenario; no mass outside a key's range."""
    for key in envelope.distributions:
        if key in envelope.fixed:
            message = f"{key} both fixed and distributed: give each key once"
            raise ScenarioError(source, f"distributions.{key}", message)
    _check_budget(envelope, source)
    check_plant_keys(envelope.fixed, [envelope.plant], source, "fixed.")
    check_plant_keys(envelope.distributions, [envelope.plant], source, "distributions.")
    fixed = tuple(f"{k}={toml_value(v)}" for k, v in envelope.fixed.items())
    _try(scenario_spec, fixed, source, "fixed")
    for key, d in envelope.distributions.items():
        label = f"distributions.{key}"
        if key in ("seed", "scenario"):
            raise ScenarioError(source, label, "runs draw their own seeds; distribute scenario keys only")
        if isinstance(d, Choice):
            for value in d.values:
                _try(scenario_spec, (*fixed, f"{key}={toml_value(value)}"), source, label)
            continue
        _check_mass_inside(d, key, source, label)
        lo, hi = d.support
        for x in (lo, hi) if math.isfinite(lo) and math.isfinite(hi) else ():
            _try(scenario_spec, (*fixed, f"{key}={toml_value(float(x))}"), source, label)


MIN_CROSS_ENTROPY_BUDGET = 30  # two steps of 10 and a final 10: fewer is no estimate


def _check_budget(envelope: Envelope, source: str) -> None:
    """The method can run on the budget (subset: one level; cross-entropy: two steps and the
    final sample), refused here rather than failing once the command has started."""
    from .api import make_driver

    if envelope.method == "cross-entropy" and envelope.budget < MIN_CROSS_ENTROPY_BUDGET:
        message = f"cross-entropy needs at least {MIN_CROSS_ENTROPY_BUDGET} runs, got {envelope.budget}"
        raise ScenarioError(source, "budget", message)
    try:
        make_driver(envelope.method, envelope.marginals(), budget=envelope.budget,
                    confidence=envelope.confidence, seed=envelope.seed, **envelope.driver_options())  # fmt: skip
    except ValueError as exc:
        raise ScenarioError(source, "budget", f"{envelope.method}: {exc}") from None


def _key_range(key: str) -> tuple[float, float, bool, bool] | None:
    """The scenario key's (low, high, low open, high open) from its field's bounds, or None
    where the key is not a scalar field of the schema (load_scenario then judges it)."""
    info = scenario_field(key)
    return None if info is None else field_bounds(info)


def _check_mass_inside(d: _Continuous, key: str, source: str, label: str) -> None:
    """No draw may fall outside the key's range: refused with the mass that would."""
    info = scenario_field(key)
    if info is not None and info.annotation in (int, bool):
        message = f"the key takes {info.annotation.__name__} values, {d.dist} draws fractions: use choice"
        raise ScenarioError(source, label, message)
    bounds = _key_range(key)
    if bounds is None:
        return
    lo, hi, lo_open, hi_open = bounds
    dlo, dhi = d.support
    at_open_end = (lo_open and dlo == lo) or (hi_open and dhi == hi)
    if lo <= dlo and dhi <= hi and not at_open_end:
        return
    marginal = d.marginal()
    outside = float(marginal.cdf(lo)) + 1.0 - float(marginal.cdf(hi))
    if outside == 0.0 and not at_open_end:
        return  # a tail beyond the range that no double can hold
    allowed = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if outside == 0.0:  # no mass outside, but its support reaches an end the key excludes
        end = lo if lo_open and dlo == lo else hi
        message = (
            f"{d.dist}'s support [{dlo:g}, {dhi:g}] reaches {end:g}, which the key's range {allowed} "
            f"excludes: truncate it with low and high strictly inside the range"
        )
        raise ScenarioError(source, label, message)
    raise ScenarioError(
        source,
        label,
        f"{d.dist} puts {outside:.3g} of its mass outside the key's range {allowed} (its support "
        f"[{dlo:g}, {dhi:g}]): truncate it with low and high inside the range",
    )


def _try(scenario_spec: str, overrides: tuple[str, ...], source: str, label: str) -> None:
    try:
        load_scenario(scenario_spec, overrides)
    except ScenarioError as exc:
        raise ScenarioError(source, label, exc.message) from None
