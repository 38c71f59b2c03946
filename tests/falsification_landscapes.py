"""Analytic falsification landscapes over the unit box, each with a known failure set: a point
falsifies where any of its objectives (normalised margins, ``overall`` their minimum) is below 0.
Shared by the optimiser tests and the study that makes the docs' table (``python studies/falsify-landscapes/run.py``).

- thin slab: an oblique slab 0.016 wide, its margin the signed distance (a slope everywhere);
- small disc: a disc of radius 0.06 on a plateau (margin +1 outside, -1 inside: no slope, so only
  covering finds it);
- disjoint discs: four discs of radius 0.035, the margin the distance to the nearest (four
  local minima, all failing);
- cone: the distance to a point, failing within 0.02 of it;
- hidden band: ``overall`` = min(reached, no_collision), where ``reached`` (> 0.15 everywhere,
  lowest at a decoy) holds ``overall`` up over 90 % of the box and ``no_collision`` fails in a
  band 0.012 wide: the case of a collision band that ``overall`` gives no slope toward;
- 4-D box: a box of side 0.3 in four dimensions on a plateau (volume 0.8 %).
"""

from __future__ import annotations

import math

import numpy as np

from harness.falsify.optimisers import make_optimiser

BUDGET = 40


# Each takes points x of shape (..., d) and gives each objective's value at each point.


def _slab(x):
    d = (x[..., 0] + 2 * x[..., 1]) / math.sqrt(5)
    return {"overall": 5 * (np.abs(d - 0.9) - 0.008)}


def _disc(x):
    return {"overall": np.where(np.hypot(x[..., 0] - 0.71, x[..., 1] - 0.27) < 0.06, -1.0, 1.0)}


DISCS = np.array([[0.15, 0.8], [0.85, 0.85], [0.5, 0.1], [0.9, 0.35]])


def _discs(x):
    distances = np.hypot(x[..., None, 0] - DISCS[:, 0], x[..., None, 1] - DISCS[:, 1])
    return {"overall": 2 * (np.min(distances, axis=-1) - 0.035)}


def _cone(x):
    return {"overall": np.hypot(x[..., 0] - 0.37, x[..., 1] - 0.62) - 0.02}


def _hidden_band(x):
    reached = 0.15 + 0.3 * np.hypot(x[..., 0] - 0.2, x[..., 1] - 0.3)
    collision = 5 * (np.abs(x[..., 1] - 0.85) - 0.006)
    return {"reached_m": reached, "no_collision_m": collision, "overall": np.minimum(reached, collision)}


def _box4(x):
    return {"overall": np.where(np.all(np.abs(x - 0.6) < 0.15, axis=-1), -1.0, 1.0)}


LANDSCAPES = {  # name -> (objectives of a point, dimensions)
    "thin slab": (_slab, 2),
    "small disc": (_disc, 2),
    "disjoint discs": (_discs, 2),
    "cone": (_cone, 2),
    "hidden band": (_hidden_band, 2),
    "4-D box": (_box4, 4),
}


def failure_volume(landscape: str, n: int = 1_000_000) -> float:
    """The share of the box that falsifies, from n uniform points (standard error below 1e-4)."""
    f, dim = LANDSCAPES[landscape]
    x = np.random.default_rng(12345).uniform(size=(n, dim))
    return float(np.mean(np.min(list(f(x).values()), axis=0) < 0))


def uniform_rate(landscape: str, budget: int = BUDGET) -> float:
    """Uniform random search's falsification rate, exactly: 1 - (1 - v)^budget."""
    return 1.0 - (1.0 - failure_volume(landscape)) ** budget


def first_falsification(method: str, landscape: str, seed: int, budget: int = BUDGET) -> int | None:
    """The search loop of `harness falsify` on a landscape: the evaluation (1-based) of the first
    falsifying point, None within the budget."""
    f, dim = LANDSCAPES[landscape]
    optimiser = make_optimiser(method, dim, seed, None, 0.3, 2, budget)
    used = 0
    while used < budget:
        xs = optimiser.ask(budget - used)
        objectives = [{k: float(v) for k, v in f(np.asarray(x)).items()} for x in xs]
        for k, o in enumerate(objectives, used + 1):
            if min(o.values()) < 0:
                return k
        used += len(xs)
        optimiser.tell(xs, [o["overall"] for o in objectives], objectives)
    return None


def rates(landscape: str, methods=("portfolio", "cmaes", "random"), seeds=range(100)) -> dict:
    """Each method's falsification rate and median runs to the first falsification."""
    table = {}
    for method in methods:
        firsts = [first_falsification(method, landscape, s) for s in seeds]
        hits = [k for k in firsts if k is not None]
        table[method] = (len(hits) / len(firsts), float(np.median(hits)) if hits else None)
    return table


if __name__ == "__main__":
    print(f"| landscape | {' | '.join(f'{m} rate, median runs' for m in ('portfolio', 'cmaes', 'random'))} |")
    for name in LANDSCAPES:
        row = rates(name)
        print(f"| {name} | " + " | ".join(f"{r:.2f}, {m}" for r, m in row.values()) + " |")
