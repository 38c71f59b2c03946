"""The most-likely-failure objective (``objective = "most-likely"``): the failure of highest
density under a spec's ``[distributions]`` (Corso et al. 2021, "A survey of algorithms for
black-box safety validation", the most-likely-failure task: maximise p(x) subject to x failing).

The search minimises one number per run, a constrained problem written as a penalty:

- a run that **fails** (it fails the requirement the spec's ``margin`` decides; ``overall``, the
  default: any requirement, as an envelope's ``failure = ["any"]`` counts one): minus its joint
  log-density, -log p(x);
- a run that **passes**: ``bound + PASS_GAP + m``, where ``bound`` is the largest -log p(x) any
  point of the clipped search can have (Spec.density_bound) and m >= 0 the run's margin in the
  margin's scale (``overall`` is already dimensionless; a requirement's margin over its scale:
  10 m, 15 deg, ...), capped at MAX_MARGIN. Every passing run is therefore worse than every
  failing one (by at least PASS_GAP), and among passing runs the nearer the failure boundary
  the better: the search is pulled to a failure first, then along the failures toward denser
  ones. CMA-ES ranks (it never sees the values' scale), so only this order matters to it;
- a run that **errored** (never flew: a harness error): no value (None), as in every search
  (told as the generation's median, never a counterexample).

The search is not stopped at its first failure (a first failure is not the answer): it runs to
the budget, as ``--minimise`` does, and the best run is the densest failure found.
"""

from __future__ import annotations

from harness.campaign import fields
from harness.verdict.requirements import BY_MARGIN
from harness.verdict.summary import RunSummary

PASS_GAP = 1.0  # nats between the least likely failure the search can propose and any pass
MAX_MARGIN = 1e6  # an unbounded margin (overall without margined requirements) told finite


def is_failure(spec, summary: RunSummary) -> bool:
    """Whether a run is a failure of the spec: it fails ``margin``'s requirement (overall: any
    requirement, the solver's too, as an envelope's ``failure = ["any"]``); an errored run
    never is."""
    if summary.errored:
        return False
    failed = summary.failed_requirements
    requirement = spec.failure_requirement
    return bool(failed) if requirement is None else requirement in failed


def scaled_margin(margin_name: str, value: float) -> float:
    """A margin in its requirement's scale (overall: as it is), >= 0 and at most MAX_MARGIN."""
    scale = BY_MARGIN[margin_name].scale if margin_name in BY_MARGIN else 1.0
    return min(max(value / scale, 0.0), MAX_MARGIN)


def most_likely_objective(
    log_density: float, failed: bool, margin: float | None, bound: float, margin_name: str = "overall"
) -> float | None:
    """The value minimised (module docstring): -log p for a failure; for a pass, the bound plus
    PASS_GAP plus its scaled margin (None where it has no such margin: told as missing)."""
    if failed:
        return -float(log_density)
    if margin is None:
        return None
    return float(bound) + PASS_GAP + scaled_margin(margin_name, float(margin))


def objective_of_run(
    spec, summary: RunSummary, log_density: float, bound: float
) -> tuple[float | None, bool]:
    """(the objective, whether the run is a failure) of a run of a most-likely search."""
    if summary.errored:
        return None, False
    failed = is_failure(spec, summary)
    value = most_likely_objective(
        log_density, failed, fields.margin(summary, spec.margin), bound, spec.margin
    )
    return value, failed
