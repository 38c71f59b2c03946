"""What a campaign reads from a run's summary, by attribute and in one place: when RunSummary's
shape changes (its requirements a model, its outcome an enum), only this module follows."""

from __future__ import annotations

from harness.verdict.readiness import failed_requirement, is_error
from harness.verdict.summary import RunSummary


def outcome(s: RunSummary) -> str:
    """The outcome's name, whether RunSummary holds it as a string or as an enum."""
    return getattr(s.outcome, "value", s.outcome)


def requirement(s: RunSummary, name: str) -> bool:
    """Whether requirement `name` held (False where the summary does not say)."""
    held = s.requirements
    return bool(held.get(name, False) if isinstance(held, dict) else getattr(held, name, False))


def errored(s: RunSummary) -> bool:
    """A run that never flew (verdict.readiness.is_error: the one definition)."""
    return is_error({"outcome": outcome(s)})


def failed(s: RunSummary) -> bool:
    """A run that flew and failed a requirement (verdict.readiness.failed_requirement)."""
    return failed_requirement({"outcome": outcome(s), "passed": s.passed})


def margin(s: RunSummary, name: str) -> float | None:
    """A robustness margin; None where the run has none (it errored, or no obstacle to miss)."""
    return None if s.robustness is None else getattr(s.robustness, name)


def min_separation(s: RunSummary) -> float | None:
    """The closest the run came to any obstacle; None without obstacles."""
    return min(s.min_separation_m.values()) if s.min_separation_m else None


def max_abs_los(s: RunSummary) -> float | None:
    """The largest line-of-sight angle to the destination, either axis; None for an errored run."""
    v = s.visibility
    return None if v is None else max(v.max_abs_lat_deg, v.max_abs_lon_deg)


def blank(value):
    """A csv cell: a missing value is empty."""
    return "" if value is None else value
