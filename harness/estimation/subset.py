"""Subset simulation in standard-normal space.

Au, S.-K. and Beck, J. L. (2001), "Estimation of small failure probabilities in high dimensions
by subset simulation", Probabilistic Engineering Mechanics 16(4), 263-277.

P(F) = P(F_1) prod_{i>1} P(F_i | F_{i-1}) with nested F_i = {g <= b_i}; each threshold b_i is the
p0-quantile of the margins of the current level's N samples (eq. 1), until it reaches 0. The
N p0 samples below b_i seed N p0 Markov chains of length 1/p0 by the modified Metropolis
algorithm (section 4: each component u_j gets a candidate u_j + s eps, accepted with probability
min(1, phi(candidate)/phi(u_j)); the candidate vector is kept only if its margin is <= b_i), so
the chains' samples are distributed as N(0, I) conditional on F_i. A row none of whose
components moved is the current state again and is not evaluated.

Coefficient of variation of level i (eq. 28-29):
    delta_i^2 = (1 - P_i) / (N P_i) (1 + gamma_i),
    gamma_i = 2 sum_{k=1}^{Ns-1} (1 - k Nc / N) rho_i(k),
with rho_i(k) the lag-k correlation of the indicators along the Nc chains of length Ns
(gamma_1 = 0 for the independent first level). The levels' estimates are correlated through
the seeds, and Au & Beck (section 5.3) bound the total coefficient of variation between
sqrt(sum_i delta_i^2) (uncorrelated levels) and sum_i delta_i (fully correlated levels). We
report and use the upper bound: measured over 40 seeds on this module's benchmarks the
uncorrelated value undercovered (a 95 % interval covered 70-90 %, the actual spread of the
estimates 1.3-1.8 times the reported one). The interval is APPROXIMATE: log P taken as normal
with variance ln(1 + delta^2). The estimator is right-skewed at these sample sizes: with
N = 540 a level and delta ~ 0.9 (measured, beta = 4.5 in 2-D) its median lies ~20-30 % below P
while its mean is close to P.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from .driver import Batch
from .results import SubsetLevel


def chain_correlation_factor(indicators: np.ndarray) -> float:
    """gamma of Au & Beck (2001) eq. 29 for indicators of shape (Ns, Nc): Nc chains of length Ns."""
    chain_length, chains = indicators.shape
    n = chain_length * chains
    p = indicators.mean()
    r0 = p * (1 - p)
    if r0 == 0 or chain_length < 2:
        return 0.0
    gamma = 0.0
    for k in range(1, chain_length):
        r_k = np.sum(indicators[:-k] * indicators[k:]) / (n - k * chains) - p * p
        gamma += 2 * (1 - k * chains / n) * (r_k / r0)
    return max(gamma, 0.0)


def level_cov(probability: float, samples: int, gamma: float) -> float:
    """delta_i of Au & Beck (2001) eq. 28."""
    if probability <= 0:
        return math.inf
    return math.sqrt((1 - probability) / (samples * probability) * (1 + gamma))


def default_samples_per_level(budget: int, p0: float) -> int:
    """N such that six levels (P down to ~p0^6) fit the budget: N (1 + 5 (1 - p0)) <= budget,
    rounded down to a multiple of 1/p0 so each chain has the same length."""
    step = round(1 / p0)
    n = int(budget / (1 + 5 * (1 - p0)))
    return max(step * 2, n // step * step)


def subset_simulation(
    dimension: int,
    *,
    budget: int,
    confidence: float,
    rng: np.random.Generator,
    p0: float = 0.1,
    samples_per_level: int | None = None,
    proposal_spread: float = 1.0,
    max_levels: int = 30,
):
    """The generator of subset simulation (module docstring); returns the result's fields."""
    n = samples_per_level or default_samples_per_level(budget, p0)
    seeds_count = round(n * p0)
    chain_length = n // seeds_count
    if seeds_count < 1 or chain_length * seeds_count != n:
        raise ValueError(f"samples_per_level={n} must be a multiple of 1/p0={1 / p0:g}")
    if n > budget:
        raise ValueError(f"the budget {budget} is below one level of {n} samples")

    u = rng.standard_normal((n, dimension))
    g = yield Batch(u, "level 0")
    used = n
    chains_u = u[None]  # (Ns, Nc, d): level 0 is one "step" of n independent chains
    chains_g = g[None]
    levels: list[SubsetLevel] = []
    log_probability = 0.0
    converged = False
    while True:
        flat_g = chains_g.reshape(-1)
        order = np.argsort(flat_g, kind="stable")
        threshold = 0.5 * (flat_g[order[seeds_count - 1]] + flat_g[order[seeds_count]])
        final = threshold <= 0 or len(levels) + 1 >= max_levels
        level_threshold = 0.0 if final else threshold
        indicators = (chains_g <= level_threshold).astype(float)
        conditional = float(indicators.mean())
        gamma = 0.0 if not levels else chain_correlation_factor(indicators)
        levels.append(SubsetLevel(level_threshold, conditional, level_cov(conditional, n, gamma), gamma, n))
        if final:
            converged = threshold <= 0
            break
        if used + n - seeds_count > budget:
            # out of budget before reaching the failure domain: P(F | F_i) from this level's
            # samples (a biased, likely low estimate, flagged as not converged)
            conditional = float(np.mean(chains_g <= 0))
            gamma = chain_correlation_factor((chains_g <= 0).astype(float))
            levels[-1] = SubsetLevel(0.0, conditional, level_cov(conditional, n, gamma), gamma, n)
            break
        log_probability += math.log(conditional)

        flat_u = chains_u.reshape(-1, dimension)
        seeds = order[:seeds_count]
        current_u, current_g = flat_u[seeds].copy(), flat_g[seeds].copy()
        new_u = np.empty((chain_length, seeds_count, dimension))
        new_g = np.empty((chain_length, seeds_count))
        new_u[0], new_g[0] = current_u, current_g
        for step in range(1, chain_length):
            candidate = current_u + proposal_spread * rng.standard_normal(current_u.shape)
            log_ratio = -0.5 * (candidate**2 - current_u**2)
            accept_component = np.log(rng.random(current_u.shape)) < log_ratio
            proposed = np.where(accept_component, candidate, current_u)
            moved = accept_component.any(axis=1)
            if moved.any():
                level_mass = math.exp(log_probability)  # the chains sample N(0, I) given F_i
                stage = f"level {len(levels)}"
                proposed_g = yield Batch(proposed[moved], stage, np.full(int(moved.sum()), level_mass))
                used += int(moved.sum())
                inside = proposed_g <= threshold
                rows = np.flatnonzero(moved)[inside]
                current_u[rows] = proposed[rows]
                current_g[rows] = proposed_g[inside]
            new_u[step], new_g[step] = current_u, current_g
        chains_u, chains_g = new_u, new_g

    last = levels[-1]
    probability = math.exp(log_probability) * last.conditional_probability
    cov = sum(level.coefficient_of_variation for level in levels)  # Au & Beck's upper bound
    if probability > 0 and math.isfinite(cov):
        z = stats.norm.isf((1 - confidence) / 2)
        spread = math.sqrt(math.log1p(cov**2))
        low, high = probability * math.exp(-z * spread), min(1.0, probability * math.exp(z * spread))
        equivalent = (1 - probability) / (probability * cov**2) if cov > 0 else float(n)
    else:
        low, high, equivalent = 0.0, math.exp(log_probability), 0.0
    return dict(
        probability=probability,
        ci_low=low,
        ci_high=high,
        effective_sample_size=float(equivalent),
        coefficient_of_variation=cov,
        levels=tuple(levels),
        converged=converged,
    )
