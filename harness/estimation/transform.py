"""The iso-probabilistic transform between independent marginals and the standard-normal space.

Every method works on u in R^d, u ~ N(0, I), and maps u to the physical values through
x_i = F_i^-1(Phi(u_i)) (the Nataf transform without correlation; Rosenblatt 1952 for independent
variables). The marginals are independent: a correlated envelope (say, gusts that grow with the
mean wind) is not expressible here and must be written as a function of independent ones.

A discrete marginal (a frozen ``scipy.stats.rv_discrete``, as an envelope's ``choice`` is) goes
through the same map: F^-1(Phi(u)) is then a step function of u, so each value takes the slab of
u whose normal mass is its probability. Every method stays valid on it: Monte Carlo and importance
sampling weigh u by phi(u) / q(u), whatever the map does with u, and the modified Metropolis chains
of subset simulation propose in u and keep a candidate by the limit state of its mapped value, so
their stationary law is still N(0, I) conditional on the level. What a step costs is efficiency:
the score cannot guide the chains inside a slab. The joint density of a value uses the
probability mass function for a discrete marginal (``log_density``).

Any object with ``ppf``, ``isf`` and ``logpdf`` (or, discrete, ``logpmf``) serves as a marginal:
frozen scipy.stats distributions, and the truncated ones of harness.estimation.envelope.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class StandardNormalTransform:
    """x = F^-1(Phi(u)) for d independent marginals (frozen scipy.stats distributions, or any
    object with their ppf, isf and logpdf)."""

    marginals: tuple
    normal_parameters: tuple  # (mean, std) for a normal marginal (mapped linearly), else None

    @classmethod
    def of(cls, marginals: Sequence) -> StandardNormalTransform:
        marginals = tuple(marginals)
        if not marginals:
            raise ValueError("at least one marginal distribution is needed")
        for i, marginal in enumerate(marginals):
            density = "logpmf" if is_discrete(marginal) else "logpdf"
            if not all(hasattr(marginal, name) for name in ("ppf", "isf", density)):
                raise ValueError(f"marginal {i} is not a frozen scipy.stats distribution: {marginal!r}")
        normal = type(stats.norm)
        return cls(
            marginals,
            tuple(
                (float(m.mean()), float(m.std())) if isinstance(getattr(m, "dist", None), normal) else None
                for m in marginals
            ),
        )

    @property
    def dimension(self) -> int:
        return len(self.marginals)

    def to_physical(self, u: np.ndarray) -> np.ndarray:
        """(n, d) standard-normal points -> (n, d) values of the marginals. The tails go through
        log-survival functions (norm.logsf and ppf on the upper half by isf) so u = 6 stays exact."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        x = np.empty_like(u)
        for i, (marginal, normal) in enumerate(zip(self.marginals, self.normal_parameters)):
            ui = u[:, i]
            if normal is not None:
                x[:, i] = normal[0] + normal[1] * ui
                continue
            lower = ui <= 0
            xi = np.empty_like(ui)
            xi[lower] = marginal.ppf(stats.norm.cdf(ui[lower]))
            xi[~lower] = marginal.isf(stats.norm.sf(ui[~lower]))
            x[:, i] = xi
        return x

    def log_density(self, x: np.ndarray) -> np.ndarray:
        """(n,) joint log-density of the physical values under the independent marginals."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        return sum((m.logpmf if is_discrete(m) else m.logpdf)(x[:, i]) for i, m in enumerate(self.marginals))


def is_discrete(marginal) -> bool:
    return isinstance(getattr(marginal, "dist", None), stats.rv_discrete)
