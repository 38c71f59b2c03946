"""The registered optimisers on analytic landscapes, with no simulation: CMA-ES finds a known
minimum and a small failure region far more often than random search does, and random search's
hit rate is what uniform sampling gives, 1 - (1 - v)^n."""

import math

import numpy as np
import pytest

from harness.falsify.optimisers import OPTIMISERS, make_optimiser
from harness.falsify.spec import METHODS

pytestmark = pytest.mark.unit

CENTRE = np.array([0.3, 0.7, 0.55])


def search(name: str, f, dim: int, budget: int, seed: int, stop_at_failure: bool = True):
    """The search loop of `harness falsify` on f: (best value, its point, runs used)."""
    optimiser = make_optimiser(name, dim, seed, population=None, step_size=0.3, workers=2)
    used, best, best_x = 0, math.inf, None
    while used < budget:
        xs = optimiser.ask(budget - used)
        ys = [float(f(x)) for x in xs]
        used += len(xs)
        i = int(np.argmin(ys))
        if ys[i] < best:
            best, best_x = ys[i], xs[i]
        if stop_at_failure and best < 0.0:
            break
        optimiser.tell(xs, ys)
    return best, best_x, used


def box(dim: int, half_width: float):
    """< 0 exactly inside a box around CENTRE (its Chebyshev distance minus the half-width)."""
    return lambda x: float(np.max(np.abs(x - CENTRE[:dim])) - half_width)


def test_the_registry_holds_the_methods_a_spec_names_and_each_asks_inside_the_box():
    assert set(OPTIMISERS) == set(METHODS)
    for name in OPTIMISERS:
        points = make_optimiser(name, 3, 0, None, 0.3, 2).ask(3)
        assert 1 <= len(points) <= 3 and all(p.shape == (3,) and ((p >= 0) & (p <= 1)).all() for p in points)
    with pytest.raises(KeyError, match="expected one of cmaes, random"):
        make_optimiser("nelder-mead", 3, 0, None, 0.3, 2)


def test_cmaes_finds_a_shifted_spheres_minimum_within_400_runs():
    """|x - c|^2 in 3 dimensions: every one of 10 seeds within 5e-3 of c (measured: at most
    8e-4 over 20 seeds), where random search's best of 400 is some 0.06 away."""
    sphere = lambda x: float(np.sum((x - CENTRE) ** 2))
    for seed in range(10):
        _, x, used = search("cmaes", sphere, 3, 400, seed, stop_at_failure=False)
        assert used == 400 and np.max(np.abs(x - CENTRE)) < 5e-3, (seed, x)
    random_errors = [
        np.max(np.abs(search("random", sphere, 3, 400, s, False)[1] - CENTRE)) for s in range(10)
    ]
    assert np.median(random_errors) > 0.02  # the tolerance above is one search cannot meet by luck


@pytest.mark.parametrize(
    "dim, half_width, at_least",
    [
        (2, 0.05, 0.80),  # 1 % of the space: measured 93 of 100 seeds; random 45 %
        (3, 0.05, 0.25),  # 0.1 % of the space: measured 41 of 100; random 5.8 %
    ],
)
def test_cmaes_finds_a_small_failure_box_far_more_often_than_random_search(dim, half_width, at_least):
    seeds, budget = 60, 60
    f = box(dim, half_width)
    cma_rate = sum(search("cmaes", f, dim, budget, s)[0] < 0.0 for s in range(seeds)) / seeds
    uniform_rate = 1.0 - (1.0 - (2 * half_width) ** dim) ** budget
    assert cma_rate >= at_least, cma_rate
    assert cma_rate >= 1.8 * uniform_rate and cma_rate - uniform_rate >= 0.2, (cma_rate, uniform_rate)


def test_random_search_hits_a_failure_box_as_often_as_uniform_sampling_does():
    """300 searches of 20 runs on a box of volume v = 1 %: hits ~ Binomial(300, 1 - (1 - v)^20);
    within 4 standard deviations (a sampler confined to [0.2, 0.8]^2 would give 0.43, not 0.18)."""
    searches, runs, v = 300, 20, 0.01
    hits = sum(search("random", box(2, 0.05), 2, runs, s)[0] < 0.0 for s in range(searches))
    p = 1.0 - (1.0 - v) ** runs
    assert abs(hits - searches * p) <= 4.0 * math.sqrt(searches * p * (1.0 - p)), (hits, searches * p)
