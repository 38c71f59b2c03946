"""The batch protocol every estimator follows: ask for a batch of points, be told their margins.

A method is a generator over the standard-normal space: it yields a ``Batch`` of (n, d) points u
(or the bare array), is sent their (n,) margins, and finally returns the fields of its result. ``EstimationDriver``
wraps it for a caller that evaluates the limit state elsewhere (a process pool, a Dask cluster)::

    driver = make_driver("subset", marginals, budget=3000, seed=0)
    while (values := driver.ask()) is not None:   # (n, d) physical values, x = F^-1(Phi(u))
        driver.tell(evaluate_somewhere(values))   # (n,) margins, failure where <= 0
    result = driver.result()

The driver maps u to the physical values, counts evaluations against the budget and keeps every
failing row (for the most likely failure). It holds the only mutable state; the methods' results
are frozen.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from .results import EstimationResult, FailureSamples
from .transform import StandardNormalTransform


@dataclass(frozen=True)
class Batch:
    """Points a method asks for: ``stage`` names where it is ("level 2", "iteration 1", "final"),
    ``weights`` the rows' likelihood ratios phi(u) / q(u), q the density they were drawn from
    (None: 1, drawn from the envelope itself). A subset level's chains sample N(0, I) conditional
    on F_i, so their ratio is the estimated P(F_i); cross-entropy's, the Gaussian proposal's."""

    u: np.ndarray
    stage: str = ""
    weights: np.ndarray | None = None


MethodGenerator = Generator[Batch | np.ndarray, np.ndarray, dict]


class EstimationDriver:
    """Ask/tell around a method generator (see the module docstring)."""

    def __init__(
        self,
        method: str,
        generator: MethodGenerator,
        transform: StandardNormalTransform,
        *,
        budget: int,
        confidence: float,
        seed: int | None,
    ):
        self.method = method
        self.transform = transform
        self.budget = budget
        self.confidence = confidence
        self.seed = seed
        self.evaluations = 0
        self.failure_count = 0
        self._generator = generator
        self._pending_u: np.ndarray | None = None
        self._pending_x: np.ndarray | None = None
        self.stage = ""
        self.weights: np.ndarray | None = None  # of the batch waiting for its margins
        self._fields: dict | None = None
        self._failures: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._advance(None)

    @property
    def done(self) -> bool:
        return self._fields is not None

    def ask(self) -> np.ndarray | None:
        """The next batch of physical values to evaluate, (n, d); the same batch until told;
        None when the estimate is complete."""
        return None if self.done else self._pending_x

    def tell(self, margins) -> None:
        """The margins of the batch last asked for, (n,), in its row order."""
        if self.done or self._pending_u is None:
            raise RuntimeError("no batch is waiting for margins")
        margins = np.asarray(margins, dtype=float).reshape(-1)
        if margins.shape != (len(self._pending_u),):
            raise ValueError(f"expected {len(self._pending_u)} margins, got shape {margins.shape}")
        if not np.all(np.isfinite(margins)):
            raise ValueError("the limit state returned a NaN or infinite margin")
        self.evaluations += len(margins)
        failing = margins <= 0
        if failing.any():
            self.failure_count += int(failing.sum())
            self._failures.append((self._pending_u[failing], self._pending_x[failing], margins[failing]))
        self._advance(margins)

    def _advance(self, margins: np.ndarray | None) -> None:
        try:
            u = self._generator.send(margins)
        except StopIteration as stop:
            self._fields = stop.value
            self._pending_u = self._pending_x = None
            return
        batch = u if isinstance(u, Batch) else Batch(u)
        u = np.atleast_2d(np.asarray(batch.u, dtype=float))
        self.stage = batch.stage
        self.weights = np.ones(len(u)) if batch.weights is None else np.asarray(batch.weights, dtype=float)
        if self.evaluations + len(u) > self.budget:  # a method's own bug, not the user's
            raise AssertionError(f"{self.method} asked beyond the budget of {self.budget}")
        self._pending_u = u
        self._pending_x = self.transform.to_physical(u)

    def finish(self, fields: dict) -> None:
        """End the estimate now with ``fields`` (a method's stopping rule decided, say): the batch
        waiting for margins is dropped, unevaluated."""
        self._generator.close()
        self._fields = fields
        self._pending_u = self._pending_x = None

    def result(self) -> EstimationResult:
        if not self.done:
            raise RuntimeError("the estimate is not complete: ask() until it returns None")
        d = self.transform.dimension
        if self._failures:
            u, x, g = (np.concatenate(parts) for parts in zip(*self._failures))
        else:
            u, x, g = np.empty((0, d)), np.empty((0, d)), np.empty(0)
        log_density = self.transform.log_density(x) if len(g) else np.empty(0)
        failures = FailureSamples(values=x, standard_normal=u, margins=g, log_density=log_density)
        most_likely = most_likely_log_density = None
        if len(g):
            best = int(np.argmax(log_density))
            most_likely, most_likely_log_density = x[best].copy(), float(log_density[best])
        return EstimationResult(
            method=self.method,
            confidence=self.confidence,
            evaluations=self.evaluations,
            seed=self.seed,
            failures=failures,
            failure_count=self.failure_count,
            most_likely=most_likely,
            most_likely_log_density=most_likely_log_density,
            **self._fields,
        )
