"""Frozen results of the estimators."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class Decision(Enum):
    """The answer of the sequential test for a target failure probability."""

    READY = "ready"  # the upper confidence bound is below the target
    NOT_READY = "not ready"  # the lower confidence bound is above the target
    UNDECIDED = "undecided"


@dataclass(frozen=True)
class SubsetLevel:
    """One level of subset simulation: the threshold b_i on the margin, the conditional
    probability P(g <= b_i | g <= b_{i-1}), its coefficient of variation and the chain
    correlation factor gamma_i (Au & Beck 2001, eq. 29)."""

    threshold: float
    conditional_probability: float
    coefficient_of_variation: float
    gamma: float
    samples: int


@dataclass(frozen=True)
class CrossEntropyIteration:
    """One cross-entropy update: the intermediate level (rho-quantile of the margins, floored at
    0), the proposal's mean and standard deviations in standard-normal space after the update,
    and the effective sample size of the weights used for it."""

    level: float
    mean: tuple[float, ...]
    std: tuple[float, ...]
    effective_sample_size: float
    samples: int


@dataclass(frozen=True)
class FailureSamples:
    """Every evaluated row with margin <= 0: physical values, standard-normal points, margins
    and joint log-densities under the marginals."""

    values: np.ndarray
    standard_normal: np.ndarray
    margins: np.ndarray
    log_density: np.ndarray

    def __post_init__(self):
        for a in (self.values, self.standard_normal, self.margins, self.log_density):
            a.setflags(write=False)

    def __len__(self) -> int:
        return len(self.margins)


@dataclass(frozen=True)
class EstimationResult:
    """A failure probability with its interval at ``confidence``.

    ``ci_low``/``ci_high``: exact (Clopper-Pearson) for "mc", approximate for "subset" (log-normal
    with Au & Beck's coefficient of variation) and "cross-entropy" (CLT on the weighted mean).
    ``evaluations``: rows of the limit state evaluated, all phases included (never above the budget).
    ``effective_sample_size``: mc the trials; subset the Monte Carlo sample size of the same
    coefficient of variation, (1 - P) / (P delta^2); cross-entropy Kish's (sum w)^2 / sum w^2 over
    the final sample's failing weights. ``converged``: False when the budget ran out before the
    last subset level reached the failure domain, or the cross-entropy levels never reached 0.
    ``most_likely``: the failing sample of highest joint density under the marginals (physical
    values), ``most_likely_log_density`` its log-density; None when no sample failed.
    """

    method: str
    probability: float
    ci_low: float
    ci_high: float
    confidence: float
    evaluations: int
    effective_sample_size: float
    seed: int | None
    coefficient_of_variation: float
    failures: FailureSamples
    levels: tuple[SubsetLevel, ...] = ()
    iterations: tuple[CrossEntropyIteration, ...] = ()
    converged: bool = True
    failure_count: int = 0
    most_likely: np.ndarray | None = field(default=None)
    most_likely_log_density: float | None = None

    def __post_init__(self):
        if self.most_likely is not None:
            self.most_likely.setflags(write=False)
