"""Optimisers for falsification, behind one small ask/tell protocol over the unit box [0, 1]^d:
``ask(n)`` gives at most n points (the optimiser's next batch, cut at n), ``tell(points,
values, objectives)`` the values found there (lower is nearer a failure; a value < 0 falsifies)
and, for the optimisers that follow several margins, each point's objectives by name (a
failing objective, < 0, is a falsification too). Each is deterministic given its seed, so a
search can be replayed (--resume)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.stats import qmc


class Optimiser(Protocol):
    def ask(self, n: int) -> list[np.ndarray]: ...

    def tell(self, points: list[np.ndarray], values: list[float], objectives=None) -> None: ...


class RandomSearch:
    """Uniform random search in the unit box: the baseline, `batch` points at a time."""

    def __init__(self, dim: int, seed: int, batch: int):
        self.rng, self.dim, self.batch = np.random.default_rng(seed), dim, batch

    def ask(self, n: int) -> list[np.ndarray]:
        return [self.rng.uniform(0.0, 1.0, self.dim) for _ in range(min(n, self.batch))]

    def tell(self, points, values, objectives=None) -> None:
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

    def tell(self, points, values, objectives=None) -> None:
        if len(values) == len(self._asked):  # a generation cut short by the budget ends the search
            self.es.tell(self._asked, [float(y) for y in values])


def random_batch(workers: int) -> int:
    """Random search's batch: enough to keep every worker busy."""
    return max(2 * workers, 4)


@dataclass(frozen=True)
class Phase:
    """A stretch of a portfolio search: ``design`` (quasi-random covering) or ``cmaes`` (a
    local search on one objective, from a start point, with a population), from evaluation
    ``first`` (1-based) on."""

    kind: str
    first: int
    objective: str | None = None
    population: int | None = None


class PortfolioSearch:
    """Cover, then concentrate, as Breach's global search does (a quasi-random design, then local
    search from its best points) with CMA-ES's increasing-population restarts (IPOP, Auger and
    Hansen 2005) as the local search:

    1. a scrambled Halton design over ``design_share`` of the budget (its low discrepancy covers
       a failure set of any shape at least as well as uniform draws do);
    2. CMA-ES on one objective, started from that objective's best point with sigma =
       ``step_size``. The objectives take turns (a portfolio over them): the next search goes to
       the objective searched least so far, and among those to the one nearest failure (the
       lowest value seen). A requirement's own margin gives a slope where ``overall`` is held up
       by another margin; the turns keep a decoy (a margin whose minimum is positive) from
       taking the whole budget;
    3. a search ends where it stalls: over ``patience`` generations its best came no nearer
       failure than by ``min_gain`` of the way left (a search converging on a positive minimum,
       a decoy, slows to nothing; one converging on a failure keeps a steady rate), or sigma
       fell below ``min_step`` and a tenth of its start. The next one on the same objective
       doubles the population (IPOP, never past the runs left) and starts from the best point
       not within 10 ``min_step`` of an earlier start.

    Where no objective varied over the points told (a plateau: no slope to follow), it goes on
    covering with the design's sequence instead of concentrating."""

    def __init__(
        self,
        dim: int,
        seed: int,
        budget: int,
        workers: int,
        population: int | None = None,
        step_size: float = 0.2,
        design_share: float = 0.3,
        patience: int = 3,
        min_gain: float = 0.05,
        min_step: float = 0.01,
    ):
        self.dim, self.budget, self.step_size = dim, budget, step_size
        self.batch, self.patience, self.min_step = random_batch(workers), patience, min_step
        self.min_gain = min_gain
        self.population = population or 4 + int(3 * math.log(max(dim, 2)))
        self.design_size = max(min(budget, dim + 1), round(design_share * budget))
        self._halton = qmc.Halton(dim, scramble=True, seed=np.random.default_rng([seed, 5]))
        self._seed = seed
        self.points: list[np.ndarray] = []
        self.values: list[dict[str, float]] = []  # per point: each objective told (missing: absent)
        self.starts: list[np.ndarray] = []
        self.phases: list[Phase] = [Phase("design", 1)]
        self._es = None
        self._asked: list[np.ndarray] = []

    # -- the protocol ------------------------------------------------------------------------

    def ask(self, n: int) -> list[np.ndarray]:
        if self._es is None and len(self.points) >= self.design_size and self._slope_seen():
            self._start_local()
        if self._es is None:
            if self.phases[-1].kind != "design":
                self.phases.append(Phase("design", len(self.points) + 1))
            self._asked = list(self._halton.random(min(n, self.batch)))
            return self._asked
        self._asked = self._es.ask()
        return [np.asarray(x[: self.dim]) for x in self._asked[:n]]

    def tell(self, points, values, objectives=None) -> None:
        objectives = objectives or [{"value": y} for y in values]
        for x, o in zip(points, objectives):
            self.points.append(np.asarray(x, dtype=float))
            self.values.append({k: float(v) for k, v in o.items() if v is not None and math.isfinite(v)})
        if self._es is None:
            return
        if len(points) < len(self._asked):  # a generation cut short by the budget: nothing to learn
            return
        name = self.phases[-1].objective
        ys = [v.get(name, math.inf) for v in self.values[-len(points) :]]
        finite = [y for y in ys if math.isfinite(y)]
        if not finite:
            return self._stop_local()
        worst = max(finite)
        self._es.tell(self._asked, [y if math.isfinite(y) else worst for y in ys])
        best = min(finite)
        if best < self._local_best - self.min_gain * max(self._local_best, 0.0):
            self._local_best, self._stalled = best, 0
        else:
            self._local_best, self._stalled = min(best, self._local_best), self._stalled + 1
        converged = self._es.sigma < min(self.min_step, 0.1 * self._step0)
        if self._stalled >= self.patience or converged or self._es.stop():
            self._stop_local()

    # -- the phases --------------------------------------------------------------------------

    def _objective_values(self, name: str) -> np.ndarray:
        return np.array([v.get(name, math.inf) for v in self.values])

    def _names(self) -> list[str]:
        return list(dict.fromkeys(k for v in self.values for k in v))

    def _slope_seen(self) -> bool:
        for name in self._names():
            ys = self._objective_values(name)
            ys = ys[np.isfinite(ys)]
            if ys.size >= 2 and ys.max() - ys.min() > 1e-9 * max(1.0, abs(ys).max()):
                return True
        return False

    def _searches_of(self, name: str) -> int:
        return sum(p.kind == "cmaes" and p.objective == name for p in self.phases)

    def _next_objective(self) -> str:
        """The objective searched least so far; among those, the one nearest failure."""
        return min(
            self._names(),
            key=lambda name: (self._searches_of(name), float(np.min(self._objective_values(name)))),
        )

    def _start_local(self) -> None:
        import cma

        name = self._next_objective()
        ys = self._objective_values(name)
        far = 10 * self.min_step
        order = [int(i) for i in np.argsort(ys, kind="stable") if np.isfinite(ys[i])]
        fresh = [i for i in order if all(np.max(np.abs(self.points[i] - s)) > far for s in self.starts)]
        start = self.points[(fresh or order)[0]]
        self.starts.append(start)
        # IPOP doubles the population, but never past the runs left (a generation cma draws
        # whole: an uncapped doubling is memory without end)
        left = max(self.budget - len(self.points), self.population)
        population = min(self.population * 2 ** self._searches_of(name), left)
        x0 = np.concatenate([start, [0.5] * (2 - self.dim)]) if self.dim < 2 else start
        options = {
            "bounds": [0.0, 1.0],
            "seed": cma_seed(self._seed + 1000 * len(self.phases)),
            "verbose": -9,
            "popsize": population,
        }
        self._step0 = self._local_step()
        self._es = cma.CMAEvolutionStrategy(x0, self._step0, options)  # cma needs 2 dimensions: pad
        self._local_best, self._stalled = float(np.min(ys)), 0
        self.phases.append(Phase("cmaes", len(self.points) + 1, name, population))

    def _local_step(self) -> float:
        """Half the spacing of the points told (n points cover the box in cells of side n^(-1/d)):
        a local search explores its start's cell and its neighbours', not the whole box again;
        never more than ``step_size``."""
        return min(self.step_size, 0.5 * len(self.points) ** (-1.0 / self.dim))

    def _stop_local(self) -> None:
        self._es = None


# name -> (dimensions, seed, population or None, step size, workers, budget) -> an optimiser
OPTIMISERS: dict[str, Callable[..., Optimiser]] = {
    "portfolio": lambda dim, seed, population, step_size, workers, budget: PortfolioSearch(
        dim, seed, budget, workers, population, step_size
    ),
    "cmaes": lambda dim, seed, population, step_size, workers, budget: CmaSearch(
        dim, seed, population, step_size
    ),
    "random": lambda dim, seed, population, step_size, workers, budget: RandomSearch(
        dim, seed, random_batch(workers)
    ),
}


def make_optimiser(
    name: str, dim: int, seed: int, population: int | None, step_size: float, workers: int, budget: int = 60
):
    """The registered optimiser `name` for a search of ``budget`` runs; KeyError naming the
    registered ones where there is none."""
    if name not in OPTIMISERS:
        raise KeyError(f"no optimiser {name!r}: expected one of {', '.join(OPTIMISERS)}")
    return OPTIMISERS[name](dim, seed, population, step_size, workers, budget)
