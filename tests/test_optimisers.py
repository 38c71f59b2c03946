"""The registered optimisers on analytic landscapes, with no simulation: CMA-ES finds a known
minimum and a small failure region far more often than random search does, random search's
hit rate is what uniform sampling gives, 1 - (1 - v)^n, and the portfolio (the default) is never
worse than uniform random search and far better where the failure set has a slope to follow
(tests/falsification_landscapes.py)."""

import math

import numpy as np
import pytest
from falsification_landscapes import LANDSCAPES, first_falsification, uniform_rate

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
    import harness.cli

    assert harness.cli.FALSIFY_METHODS == METHODS  # the command line's choices, kept without the import
    for name in OPTIMISERS:
        points = make_optimiser(name, 3, 0, None, 0.3, 2).ask(3)
        assert 1 <= len(points) <= 3 and all(p.shape == (3,) and ((p >= 0) & (p <= 1)).all() for p in points)
    with pytest.raises(KeyError, match="expected one of portfolio, cmaes, random"):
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


# -- the portfolio against uniform random search ----------------------------------------------

# Seeds per landscape: where the portfolio only covers (a plateau, no slope), its edge over
# uniform draws is a few points, so 1,000 seeds (a standard error of 1.5 points) judge the
# 3-point tolerance; elsewhere 200 (3.5 points) judge a 20-point lead.
PLATEAUS = ("small disc", "4-D box")


def portfolio_rate(landscape: str) -> float:
    seeds = range(1000 if landscape in PLATEAUS else 200)
    return sum(first_falsification("portfolio", landscape, s) is not None for s in seeds) / len(seeds)


@pytest.fixture(scope="module")
def leads() -> dict[str, float]:
    """The portfolio's rate minus uniform random search's exact one, at 40 runs, per landscape."""
    return {name: portfolio_rate(name) - uniform_rate(name) for name in LANDSCAPES}


def test_the_portfolio_is_never_worse_than_uniform_random_search_by_more_than_3_points(leads):
    """Measured (rate - uniform): slab +0.42, disc +0.06, discs +0.30, cone +0.32, hidden band
    +0.27, 4-D box +0.02."""
    assert all(lead >= -0.03 for lead in leads.values()), leads


def test_the_portfolio_leads_by_20_points_where_the_failure_set_has_a_slope(leads):
    """The slab, the discs, the cone and the band hidden under a second margin's plateau (the
    search follows the collision margin that overall does not show): at least three lead."""
    assert sum(lead >= 0.20 for lead in leads.values()) >= 3, leads
    assert leads["hidden band"] >= 0.20, leads


def test_a_plateau_is_covered_not_searched_and_a_slope_is_followed_on_its_own_margin():
    """No slope over the points told (a plateau, not yet falsified): the portfolio stays
    quasi-random to the end of the budget; on the hidden band a local search follows
    no_collision_m, which overall hides."""
    from harness.falsify.optimisers import PortfolioSearch

    def phases(landscape: str, seed: int, stop_at_failure: bool = True):
        f, dim = LANDSCAPES[landscape]
        optimiser, used = PortfolioSearch(dim, seed, budget=40, workers=2), 0
        while used < 40:
            xs = optimiser.ask(40 - used)
            objectives = [{k: float(v) for k, v in f(np.asarray(x)).items()} for x in xs]
            used += len(xs)
            optimiser.tell(xs, [o["overall"] for o in objectives], objectives)
            if stop_at_failure and min(o["overall"] for o in objectives) < 0:
                return None  # falsified: the search ends here
        return optimiser.phases

    unfalsified = [p for p in (phases("small disc", s) for s in range(20)) if p is not None]
    assert len(unfalsified) >= 5 and all([p.kind for p in ps] == ["design"] for ps in unfalsified)
    followed = [
        {p.objective for p in phases("hidden band", s, False) if p.kind == "cmaes"} for s in range(20)
    ]
    assert sum("no_collision_m" in f for f in followed) >= 15, followed
