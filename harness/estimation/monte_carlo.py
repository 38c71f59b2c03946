"""Plain Monte Carlo with the Clopper-Pearson interval, and a sequential test for a target.

Fixed-n interval: Clopper, C. J. and Pearson, E. S. (1934), "The use of confidence or fiducial
limits illustrated in the case of the binomial", Biometrika 26(4), 404-413: with k failures in n,
[Beta^-1(alpha/2; k, n-k+1), Beta^-1(1-alpha/2; k+1, n-k)], exact (conservative) coverage.
That interval is valid for one n fixed in advance only; looked at after every batch its error
rate grows without bound.

Sequential test: a confidence *sequence* from the beta-binomial mixture martingale (Robbins, H.
(1970), "Statistical methods related to the law of the iterated logarithm", Ann. Math. Statist.
41(5), 1397-1409; Howard, S. R., Ramdas, A., McAuliffe, J. and Sekhon, J. (2021), "Time-uniform,
nonparametric, nonasymptotic confidence sequences", Ann. Statist. 49(2), 1055-1080). With S_n
failures in n Bernoulli(p) trials and a Beta(a, b) mixing distribution,

    M_n(p) = B(a + S_n, b + n - S_n) / B(a, b) / (p^S_n (1 - p)^(n - S_n))

is a nonnegative martingale with M_0 = 1 under p, so by Ville's inequality
P(exists n: M_n(p) >= 1/alpha) <= alpha. The set {p : M_n(p) < 1/alpha} (an interval, as
-log M_n is convex in p) therefore covers p at every n simultaneously with probability
>= 1 - alpha: it may be looked at after every batch and the sampling stopped at any time. The
mixing distribution is fixed before the data, Beta(1, 1/target - 1) (mean at the target), which
spends the power near the target; any fixed choice keeps the guarantee.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize, special, stats

from .driver import Batch
from .results import Decision


def clopper_pearson(failures: int, trials: int, confidence: float) -> tuple[float, float]:
    """The two-sided exact binomial interval at ``confidence`` (Clopper & Pearson 1934)."""
    alpha = 1.0 - confidence
    low = 0.0 if failures == 0 else float(stats.beta.ppf(alpha / 2, failures, trials - failures + 1))
    high = 1.0 if failures == trials else float(stats.beta.isf(alpha / 2, failures + 1, trials - failures))
    return low, high


def _log_mixture_martingale(p: float, failures: int, trials: int, a: float, b: float) -> float:
    return (
        special.betaln(a + failures, b + trials - failures)
        - special.betaln(a, b)
        - special.xlogy(failures, p)
        - special.xlog1py(trials - failures, -p)
    )


def mixture_prior(target: float) -> tuple[float, float]:
    """Beta(1, 1/target - 1): the mixing distribution of the sequential test, mean at the target."""
    return 1.0, 1.0 / target - 1.0


def confidence_sequence(
    failures: int, trials: int, confidence: float, prior: tuple[float, float] = (1.0, 1.0)
) -> tuple[float, float]:
    """The anytime-valid interval {p : M_n(p) < 1/alpha} of the beta-binomial mixture (module
    docstring): valid simultaneously over every n, unlike ``clopper_pearson``."""
    a, b = prior
    log_level = math.log(1.0 / (1.0 - confidence))
    excess = lambda p: _log_mixture_martingale(p, failures, trials, a, b) - log_level
    centre = min(max(failures / trials if trials else 0.5, 1e-300), 1 - 1e-16)
    tiny = 1e-300
    low = 0.0 if failures == 0 or excess(tiny) < 0 else optimize.brentq(excess, tiny, centre, xtol=1e-300)
    high = (
        1.0
        if failures == trials or excess(1 - 1e-16) < 0
        else optimize.brentq(excess, centre, 1 - 1e-16, xtol=1e-18, rtol=1e-12)
    )
    return float(low), float(high)


def sequential_decision(failures: int, trials: int, target: float, confidence: float) -> Decision:
    """READY when the confidence sequence lies below ``target``, NOT_READY when above it,
    UNDECIDED otherwise. Anytime-valid: at p = target a wrong decision (either) happens at any
    time, over all batches, with probability <= 1 - confidence (Ville's inequality)."""
    if not 0 < target < 1:
        raise ValueError(f"the target probability must be in (0, 1), got {target}")
    if trials == 0:
        return Decision.UNDECIDED
    a, b = mixture_prior(target)
    log_m = _log_mixture_martingale(target, failures, trials, a, b)
    if log_m < math.log(1.0 / (1.0 - confidence)):
        return Decision.UNDECIDED
    return Decision.READY if failures / trials < target else Decision.NOT_READY


def monte_carlo(dimension: int, *, budget: int, confidence: float, rng: np.random.Generator, batch_size: int):
    """Plain Monte Carlo: ``budget`` iid standard-normal points in batches of ``batch_size``."""
    failures = trials = 0
    while trials < budget:
        n = min(batch_size, budget - trials)
        margins = yield Batch(rng.standard_normal((n, dimension)), f"batch {trials // batch_size}")
        failures += int(np.count_nonzero(margins <= 0))
        trials += n
    return monte_carlo_fields(failures, trials, confidence)


def monte_carlo_fields(failures: int, trials: int, confidence: float) -> dict:
    """The result's fields of ``failures`` in ``trials`` iid runs (Clopper-Pearson interval)."""
    probability = failures / trials if trials else 0.0
    low, high = clopper_pearson(failures, trials, confidence) if trials else (0.0, 1.0)
    cov = math.sqrt((1 - probability) / (probability * trials)) if failures else math.inf
    return dict(
        probability=probability,
        ci_low=low,
        ci_high=high,
        effective_sample_size=float(trials),
        coefficient_of_variation=cov,
    )
