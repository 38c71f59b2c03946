"""The verdict of ``harness validate`` on the law under validation, in words:
where it is not ready (conditions, what fails, how often, why) or that it is
ready within the conditions tested, and which."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass

from harness.campaign.records import CampaignRecord
from harness.campaign.sweep import Choice, Sweep
from harness.verdict.requirements import LABELS, REQUIREMENT_NAMES
from harness.verdict.summary import RunSummary

_POINTS_SHOWN = 5
# the cause first: a run that collides or loses the destination does not reach it either
_CAUSE_FIRST = ("no_collision", "visibility", "input_bounds", "solver", "reached")
assert sorted(_CAUSE_FIRST) == sorted(REQUIREMENT_NAMES)


@dataclass(frozen=True)
class Readiness:
    ready: bool
    lines: tuple[str, ...]
    inconclusive: bool = False  # not ready only because runs errored: evidence is missing


def _failed(summary: RunSummary) -> list[str]:
    return summary.requirements.failed(_CAUSE_FIRST)


def _values(values: dict) -> str:
    return ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in values.items())


def _drawn(key: str, dist) -> str:
    """A random key's distribution in words: its range where it has one."""
    if isinstance(dist, Choice):
        return f"{key} one of {dist.values}"
    low, high = getattr(dist, "low", None), getattr(dist, "high", None)  # a normal's are optional
    if low is not None and high is not None:
        return f"{key} {dist.dist} {low:g}-{high:g}"
    return f"{key} {dist.dist}"


def _conditions(sweep: Sweep) -> str:
    grid = "; ".join(f"{k} in {list(v)}" for k, v in sweep.grid.items())
    drawn = "; ".join(_drawn(key, d) for key, d in sweep.random.items())
    parts = [p for p in (grid, drawn) if p]
    return " with ".join(parts) or "its nominal point"


def _error_lines(errored: list[tuple[str, RunSummary]]) -> list[str]:
    """The runs that never flew, apart: harness errors, to be fixed and run again."""
    if not errored:
        return []
    shown = "; ".join(f"{label}: {s.reason}" for label, s in errored[:_POINTS_SHOWN])
    more = f"; ... and {len(errored) - _POINTS_SHOWN} more" if len(errored) > _POINTS_SHOWN else ""
    return [
        f"  {len(errored)} runs errored (harness errors, not the law's) and prove nothing either way: "
        f"{shown}{more}."
    ]


def readiness(
    law: str,
    scenario_runs: Mapping[str, RunSummary],
    campaign: CampaignRecord | None,
    campaign_runs: list[RunSummary],
    settings: tuple[str, ...] = (),
):
    """``scenario_runs``: label ("paper on jsbsim") -> summary of the law's run;
    ``campaign``: campaign.json (or None); ``campaign_runs``: every run summary of it;
    ``settings``: the --set assignments that make the law a variant (named in the verdict).
    A run that errored is neither a pass nor a failure: with no failure, it makes the verdict
    inconclusive (NOT READY for want of evidence)."""
    who = law.upper() + (f" with {', '.join(settings)}" if settings else "")
    mine = [s for s in campaign_runs if s.controller == law]
    failed_scenarios = {label: s for label, s in scenario_runs.items() if s.failed_a_requirement}
    failed_campaign = [s for s in mine if s.failed_a_requirement]
    errored = [(label, s) for label, s in scenario_runs.items() if s.errored]
    errored += [(s.run_id or "", s) for s in mine if s.errored]
    total = len(scenario_runs) + len(mine)
    if not failed_scenarios and not failed_campaign:
        return _no_failure(who, scenario_runs, campaign, mine, errored, total)

    lines = [
        f"VERDICT: {who} NOT READY: {len(failed_scenarios) + len(failed_campaign)} of "
        f"{total - len(errored)} runs fail a requirement"
        + (f" (and {len(errored)} runs errored: harness errors, not the law's)." if errored else ".")
    ]
    for label, s in failed_scenarios.items():
        reqs = ", ".join(LABELS[k] for k in _failed(s))
        lines.append(f"  {label}: fails {reqs} ({s.outcome}). {s.explanation}".rstrip())
    lines += _campaign_failures(campaign, mine)
    lines += _error_lines(errored)
    return Readiness(False, tuple(lines))


def _no_failure(who, scenario_runs, campaign, mine, errored, total) -> Readiness:
    """READY when every run flew and held; inconclusive when some errored."""
    if errored:
        line = (
            f"VERDICT: {who} NOT READY (inconclusive): {len(errored)} of {total} runs errored "
            f"(harness errors, not the law's), so the evidence is incomplete; every requirement held "
            f"in the other {total - len(errored)} runs. Fix the errors and validate again."
        )
        return Readiness(False, (line, *_error_lines(errored)), inconclusive=True)
    tested = f"{len(scenario_runs)} scenario runs ({', '.join(scenario_runs)})"
    if campaign is not None:
        tested += f" and {len(mine)} runs of campaign '{campaign.name}' ({_conditions(campaign.sweep)})" + (
            "; the campaign flew no run of this law" if not mine else ""
        )
    return Readiness(
        True, (f"VERDICT: {who} READY within the conditions tested: every requirement held in {tested}.",)
    )


def _campaign_failures(campaign: CampaignRecord | None, mine: list[RunSummary]) -> list[str]:
    """The grid points where a run that flew failed, worst first, and how many held."""
    by_point = defaultdict(list)
    for s in mine:
        by_point[(s.point, s.plant)].append(s)
    bad = sorted(
        ((key, runs) for key, runs in by_point.items() if any(r.failed_a_requirement for r in runs)),
        key=lambda kv: -sum(r.failed_a_requirement for r in kv[1]),
    )
    grid = list(campaign.sweep.grid) if campaign else []
    lines = []
    for (_, plant), runs in bad[:_POINTS_SHOWN]:
        failing = [r for r in runs if r.failed_a_requirement]
        flown = [r for r in runs if not r.errored]
        reqs = sorted({k for r in failing for k in _failed(r)}, key=_CAUSE_FIRST.index)
        outcomes = defaultdict(int)
        for r in failing:
            outcomes[r.outcome.value] += 1
        where = _values({k: runs[0].values[k] for k in grid}) or "the nominal point"
        lines.append(
            f"  {where} on {plant}: {len(failing)} of {len(flown)} runs fail {', '.join(LABELS[k] for k in reqs)} "
            f"({', '.join(f'{n} {o}' for o, n in sorted(outcomes.items()))}). "
            f"E.g. {failing[0].run_id or ''}: {failing[0].explanation}".rstrip()
        )
    if len(bad) > _POINTS_SHOWN:
        lines.append(f"  ... and {len(bad) - _POINTS_SHOWN} more failing grid points (campaign report).")
    held = sum(any(not r.errored for r in runs) for runs in by_point.values()) - len(bad)
    if campaign is not None and held:
        lines.append(
            f"  Every requirement held at the campaign's other {held} of {len(by_point)} grid points."
        )
    return lines
