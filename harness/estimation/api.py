"""``estimate_probability``: the thin loop around a method's driver for a Python callable."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .cross_entropy import cross_entropy
from .driver import EstimationDriver
from .monte_carlo import monte_carlo, monte_carlo_fields, sequential_decision
from .results import Decision, EstimationResult
from .subset import subset_simulation
from .transform import StandardNormalTransform

METHODS = ("mc", "subset", "cross-entropy")


class MonteCarloDriver(EstimationDriver):
    """The Monte Carlo driver, with the anytime-valid sequential test after any batch."""

    def decide(self, target: float, confidence: float | None = None) -> Decision:
        """READY / NOT_READY / UNDECIDED for ``target`` from the failures so far, by the
        beta-binomial confidence sequence (harness.estimation.monte_carlo): valid when called
        after every batch and stopping at the first decision."""
        return sequential_decision(
            self.failure_count,
            self.evaluations,
            target,
            self.confidence if confidence is None else confidence,
        )

    def stop(self) -> None:
        """End the estimate at the runs told so far (the sequential test decided): the Clopper-Pearson
        interval of these runs is reported beside the decision, as an estimate at a
        data-dependent n (the decision, not that interval, carries the stated error rate)."""
        self.finish(monte_carlo_fields(self.failure_count, self.evaluations, self.confidence))


def make_driver(
    method: str,
    marginals: Sequence,
    *,
    budget: int = 3000,
    confidence: float = 0.95,
    seed: int | None = 0,
    **options,
) -> EstimationDriver:
    """The ask/tell driver of ``method`` (see harness.estimation.driver). ``options`` go to the
    method: mc ``batch_size``; subset ``p0``, ``samples_per_level``, ``proposal_spread``;
    cross-entropy ``rho``, ``samples_per_iteration``, ``final_samples``, ``adapt_variance``."""
    transform = StandardNormalTransform.of(marginals)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(budget) != budget or budget < 1:
        raise ValueError(f"budget must be a positive integer, got {budget}")
    budget = int(budget)
    rng = np.random.default_rng(seed)
    common = dict(budget=budget, confidence=confidence, rng=rng)
    if method == "mc":
        generator = monte_carlo(
            transform.dimension, batch_size=options.pop("batch_size", min(budget, 1000)), **common
        )
        cls = MonteCarloDriver
    elif method == "subset":
        generator, cls = subset_simulation(transform.dimension, **common, **options), EstimationDriver
        options = {}
    elif method == "cross-entropy":
        generator, cls = cross_entropy(transform.dimension, **common, **options), EstimationDriver
        options = {}
    else:
        raise ValueError(f"unknown method {method!r}: one of {', '.join(METHODS)}")
    if options:
        raise TypeError(f"unknown options for {method}: {', '.join(options)}")
    return cls(method, generator, transform, budget=budget, confidence=confidence, seed=seed)


def estimate_probability(
    limit_state: Callable[[np.ndarray], np.ndarray],
    marginals: Sequence,
    method: str = "subset",
    budget: int = 3000,
    confidence: float = 0.95,
    seed: int | None = 0,
    **options,
) -> EstimationResult:
    """P(limit_state(X) <= 0) for X with the independent ``marginals`` (frozen scipy.stats
    distributions), by ``method`` ("mc", "subset", "cross-entropy") with at most ``budget``
    rows evaluated; ``limit_state`` maps (n, d) values to (n,) margins."""
    driver = make_driver(method, marginals, budget=budget, confidence=confidence, seed=seed, **options)
    while (values := driver.ask()) is not None:
        driver.tell(limit_state(values))
    return driver.result()
