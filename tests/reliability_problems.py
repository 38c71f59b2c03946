"""Reliability benchmarks with their reference failure probabilities, shared by
tests/test_estimation.py and benchmarks/estimation_vs_openturns.py. Margins: failure where <= 0.

- linear: p = Phi(-beta) in any dimension;
- four-branch series system (Waarts 2000), reference 2.2228e-3 as otbenchmark ships it (the
  function is checked against uqtestfuns' in the tests);
- the 2-D parabola of Der Kiureghian and Dakessian (1998) and a lognormal capacity against a
  Weibull load: references exact by quadrature (checked against 4 million Monte Carlo samples in
  the tests)."""

import math

import numpy as np
from scipy import integrate, stats

STANDARD = stats.norm()
FOUR_BRANCH_P = 2.222795066194439887e-3  # otbenchmark's reference


def linear(dimension: int, beta: float):
    return lambda x: beta - x.sum(axis=1) / math.sqrt(dimension)


def four_branch(x):
    x0, x1 = x[:, 0], x[:, 1]
    offset = 7 / math.sqrt(2)
    return np.min(
        [
            3 + 0.1 * (x0 - x1) ** 2 - (x0 + x1) / math.sqrt(2),
            3 + 0.1 * (x0 - x1) ** 2 + (x0 + x1) / math.sqrt(2),
            x0 - x1 + offset,
            x1 - x0 + offset,
        ],
        axis=0,
    )


PARABOLA_B, PARABOLA_KAPPA, PARABOLA_E = 5.0, 0.5, 0.1


def parabola(x):
    return PARABOLA_B - x[:, 1] - PARABOLA_KAPPA * (x[:, 0] - PARABOLA_E) ** 2


def parabola_reference() -> float:
    exceed = lambda u: stats.norm.pdf(u) * stats.norm.sf(PARABOLA_B - PARABOLA_KAPPA * (u - PARABOLA_E) ** 2)
    return integrate.quad(exceed, -12, 12, limit=200, epsabs=1e-14)[0]


CAPACITY = stats.lognorm(s=0.1, scale=6.0)
LOAD = stats.weibull_min(c=8.0, scale=3.5)


def capacity_minus_load(x):
    return x[:, 0] - x[:, 1]


def capacity_load_reference() -> float:
    density = lambda s: LOAD.pdf(s) * CAPACITY.cdf(s)
    return integrate.quad(density, 0, 30, points=[3.5, 6.0], limit=200, epsabs=1e-14)[0]


BENCHMARKS = {
    "linear 2-D beta=3": (linear(2, 3.0), [STANDARD] * 2, float(stats.norm.sf(3.0))),
    "linear 2-D beta=4.5": (linear(2, 4.5), [STANDARD] * 2, float(stats.norm.sf(4.5))),
    "linear 10-D beta=3": (linear(10, 3.0), [STANDARD] * 10, float(stats.norm.sf(3.0))),
    "linear 10-D beta=4.5": (linear(10, 4.5), [STANDARD] * 10, float(stats.norm.sf(4.5))),
    "four-branch": (four_branch, [STANDARD] * 2, FOUR_BRANCH_P),
    "parabola": (parabola, [STANDARD] * 2, parabola_reference()),
    "lognormal vs Weibull": (capacity_minus_load, [CAPACITY, LOAD], capacity_load_reference()),
}
