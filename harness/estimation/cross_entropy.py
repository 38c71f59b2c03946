"""Adaptive importance sampling by the cross-entropy method, in standard-normal space.

Rubinstein, R. Y. and Kroese, D. P. (2004), "The Cross-Entropy Method", Springer, chapter 3
(algorithm 3.4.1, rare-event estimation), and de Boer, Kroese, Mannor and Rubinstein (2005),
"A tutorial on the cross-entropy method", Ann. Oper. Res. 134, 19-67.

The proposal is q_v = N(mu, diag(sigma^2)) (sigma fixed at 1 when ``adapt_variance`` is False),
starting at the nominal N(0, I). Iteration t draws n points from q_{v_t}, sets the level
gamma_t = max(rho-quantile of their margins, 0) and updates v by the closed-form CE program
for the Gaussian family:

    W_i = 1{g(u_i) <= gamma_t} phi(u_i) / q_{v_t}(u_i)        (likelihood ratios)
    mu = sum W_i u_i / sum W_i,   sigma^2 = sum W_i (u_i - mu)^2 / sum W_i,

until gamma_t = 0 (the last update then targets the failure domain itself). The standard
deviations are updated with the smoothing of Rubinstein & Kroese (2004, remark 3.4.2 / de Boer et
al. 2005, section 3.3), sigma_{t+1} = a sigma_new + (1 - a) sigma_t with a = ``smoothing`` = 0.5
(the mean is not smoothed): without it the weighted variance of ~50 elite samples collapses in
the directions the failure does not depend on (measured in 10 dimensions: a 95 % interval
covered 57 % of 40 seeds at beta = 4.5), and with the mean alone a proposal cannot cover two
failure modes (the parabola and the four-branch system: medians 38 % and 58 % low). These
defaults (a = 0.5, budget // 6 points per step) were chosen on this module's benchmarks. The estimate comes
from FRESH samples of the final proposal only, so it is unbiased whatever the adaptation did:

    P = mean_i 1{g(u_i) <= 0} phi(u_i) / q(u_i),

with the CLT interval P +/- z s / sqrt(n) (s the sample standard deviation of the weighted
indicators; APPROXIMATE, and optimistic when the weights are heavy-tailed) and Kish's effective
sample size (sum w)^2 / sum w^2 over the failing samples' weights.

The final proposal is never narrower than the nominal N(0, I) in any coordinate
(``final_min_std`` = 1): a proposal with sigma_j >= 1 makes phi(u) / q(u) bounded in u (the
exponent -u^2/2 + (u - mu)^2 / (2 sigma^2) has a non-positive leading coefficient), so the
weights have no heavy tail for the CLT interval to miss. Without it a diagonal Gaussian on a
failure domain that is not aligned with the axes is narrower than phi along the boundary, the
weights are heavy-tailed and the interval undercovers: on the linear 2-D limit state at
beta = 4.5, 91 of 100 seeds covered with it off (spread of the estimates 0.095 of P against a
reported 0.070), 97 of 100 with it on (0.068 against 0.073); on seven other problems, four of
them not among the tests' benchmarks, coverage over 40 seeds moved by at most 3 either way
(415 against 411 of 440 in all). What it does not fix: on the 2-D parabola 89 of 100 seeds
cover (the spread 0.121 against a reported 0.082), an undercoverage that seeds 0-19 (18 of 20)
do not show.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from .driver import Batch
from .results import CrossEntropyIteration


def _log_weights(u: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """log phi(u) - log q(u) for q = N(mean, diag(std^2))."""
    z = (u - mean) / std
    return np.sum(-0.5 * u**2 + 0.5 * z**2 + np.log(std), axis=1)


def kish_effective_sample_size(weights: np.ndarray) -> float:
    total = weights.sum()
    return float(total**2 / np.sum(weights**2)) if total > 0 else 0.0


def cross_entropy(
    dimension: int,
    *,
    budget: int,
    confidence: float,
    rng: np.random.Generator,
    rho: float = 0.1,
    samples_per_iteration: int | None = None,
    final_samples: int | None = None,
    adapt_variance: bool = True,
    min_std: float = 0.05,
    smoothing: float = 0.5,
    final_min_std: float = 1.0,
):
    """The generator of cross-entropy importance sampling (module docstring); returns the fields.

    The adaptation draws ``samples_per_iteration`` (default budget // 6, at least 100) a step
    while at least ``final_samples`` (default budget // 3) remain; the final estimate uses the
    whole remaining budget."""
    n = samples_per_iteration or max(100, budget // 6)
    reserve = final_samples or budget // 3
    if n + reserve > budget:
        raise ValueError(f"the budget {budget} is below one iteration ({n}) and the final sample ({reserve})")
    mean, std = np.zeros(dimension), np.ones(dimension)
    iterations: list[CrossEntropyIteration] = []
    used = 0
    reached = False
    while used + n + reserve <= budget and not reached:
        u = mean + std * rng.standard_normal((n, dimension))
        g = yield Batch(u, f"iteration {len(iterations)}", np.exp(_log_weights(u, mean, std)))
        used += n
        level = max(float(np.quantile(g, rho)), 0.0)
        reached = level == 0.0
        elite = g <= level
        log_w = _log_weights(u[elite], mean, std)
        w = np.exp(log_w - log_w.max())
        new_mean = w @ u[elite] / w.sum()
        if adapt_variance:
            new_std = np.maximum(np.sqrt(w @ (u[elite] - new_mean) ** 2 / w.sum()), min_std)
            std = smoothing * new_std + (1 - smoothing) * std
        mean = new_mean
        iterations.append(
            CrossEntropyIteration(
                level, tuple(map(float, mean)), tuple(map(float, std)), kish_effective_sample_size(w), n
            )
        )

    m = budget - used
    std = np.maximum(std, final_min_std)
    u = mean + std * rng.standard_normal((m, dimension))
    g = yield Batch(u, "final", np.exp(_log_weights(u, mean, std)))
    weighted = np.where(g <= 0, np.exp(_log_weights(u, mean, std)), 0.0)
    probability = float(weighted.mean())
    standard_error = float(weighted.std(ddof=1) / math.sqrt(m))
    z = stats.norm.isf((1 - confidence) / 2)
    cov = standard_error / probability if probability > 0 else math.inf
    return dict(
        probability=probability,
        ci_low=max(0.0, probability - z * standard_error),
        ci_high=min(1.0, probability + z * standard_error),
        effective_sample_size=kish_effective_sample_size(weighted[weighted > 0]),
        coefficient_of_variation=cov,
        iterations=tuple(iterations),
        converged=reached,
    )
