"""The iso-probabilistic transform between independent marginals and the standard-normal space.

Every method works on u in R^d, u ~ N(0, I), and maps u to the physical values through
x_i = F_i^-1(Phi(u_i)) (the Nataf transform without correlation; Rosenblatt 1952 for independent
variables). Only continuous marginals are accepted: for a discrete marginal F^-1(Phi(u)) is a step
function of u, so the limit state would be piecewise constant in u and the Metropolis chains of
subset simulation could not move through the steps; a later step will handle them by
conditioning on the discrete values (an outer sum over their probabilities) and refuses them now.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class StandardNormalTransform:
    """x = F^-1(Phi(u)) for d independent continuous marginals (frozen scipy.stats distributions)."""

    marginals: tuple
    normal_parameters: tuple  # (mean, std) for a normal marginal (mapped linearly), else None

    @classmethod
    def of(cls, marginals: Sequence) -> StandardNormalTransform:
        marginals = tuple(marginals)
        if not marginals:
            raise ValueError("at least one marginal distribution is needed")
        for i, marginal in enumerate(marginals):
            if not hasattr(marginal, "ppf") or not hasattr(marginal, "dist"):
                raise ValueError(f"marginal {i} is not a frozen scipy.stats distribution: {marginal!r}")
            if not isinstance(marginal.dist, stats.rv_continuous):
                raise ValueError(
                    f"marginal {i} ({marginal.dist.name}) is discrete: only continuous marginals are "
                    "supported (see harness.estimation.transform for how discrete ones will be handled)"
                )
        normal = type(stats.norm)
        return cls(
            marginals,
            tuple(
                (float(m.mean()), float(m.std())) if isinstance(m.dist, normal) else None for m in marginals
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
        return sum(marginal.logpdf(x[:, i]) for i, marginal in enumerate(self.marginals))
