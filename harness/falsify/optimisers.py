"""Optimisers for falsification, behind one small ask/tell protocol over the unit box [0, 1]^d:
``ask(n)`` gives at most n points (the optimiser's next batch, cut at n), ``tell(points,
values)`` the values found there (lower is nearer a failure). Each is deterministic given its
seed, so a search can be replayed (--resume)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np


class Optimiser(Protocol):
    def ask(self, n: int) -> list[np.ndarray]: ...

    def tell(self, points: list[np.ndarray], values: list[float]) -> None: ...


class RandomSearch:
    """Uniform random search in the unit box: the baseline, `batch` points at a time."""

    def __init__(self, dim: int, seed: int, batch: int):
        self.rng, self.dim, self.batch = np.random.default_rng(seed), dim, batch

    def ask(self, n: int) -> list[np.ndarray]:
        return [self.rng.uniform(0.0, 1.0, self.dim) for _ in range(min(n, self.batch))]

    def tell(self, points, values) -> None:
        pass  # it learns nothing


def cma_seed(seed: int) -> int:
    """cma's own seed, from any search seed >= 0: cma takes [1, 2**32 - 1] (0 means the clock)."""
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0]) % (2**32 - 1) + 1


class CmaSearch:
    """CMA-ES (the `cma` package) in the unit box, from a random start, a generation at a time."""

    def __init__(self, dim: int, seed: int, population: int | None, step_size: float):
        import cma

        x0 = np.random.default_rng(seed).uniform(0.2, 0.8, max(dim, 2))
        options = {"bounds": [0.0, 1.0], "seed": cma_seed(seed), "verbose": -9, "CMA_stds": None}
        if population:
            options["popsize"] = population
        self.dim = dim
        self.es = cma.CMAEvolutionStrategy(x0, step_size, options)  # cma needs 2 dimensions: pad

    def ask(self, n: int) -> list[np.ndarray]:
        self._asked = self.es.ask()
        return [np.asarray(x[: self.dim]) for x in self._asked[:n]]

    def tell(self, points, values) -> None:
        if len(values) == len(self._asked):  # a generation cut short by the budget ends the search
            self.es.tell(self._asked, [float(y) for y in values])


def random_batch(workers: int) -> int:
    """Random search's batch: enough to keep every worker busy."""
    return max(2 * workers, 4)


# name -> (dimensions, seed, population or None, step size, workers) -> an optimiser
OPTIMISERS: dict[str, Callable[..., Optimiser]] = {
    "cmaes": lambda dim, seed, population, step_size, workers: CmaSearch(dim, seed, population, step_size),
    "random": lambda dim, seed, population, step_size, workers: RandomSearch(
        dim, seed, random_batch(workers)
    ),
}


def make_optimiser(name: str, dim: int, seed: int, population: int | None, step_size: float, workers: int):
    """The registered optimiser `name`; KeyError naming the registered ones where there is none."""
    if name not in OPTIMISERS:
        raise KeyError(f"no optimiser {name!r}: expected one of {', '.join(OPTIMISERS)}")
    return OPTIMISERS[name](dim, seed, population, step_size, workers)
