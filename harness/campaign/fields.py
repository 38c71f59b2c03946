"""The values a campaign's tables derive from a run's summary (summary.csv, campaign.json's
point statistics, a search's evaluations), each defined once; None where the run has none."""

from __future__ import annotations

from harness.verdict.summary import RunSummary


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
