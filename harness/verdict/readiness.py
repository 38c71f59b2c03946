"""The verdict of ``harness validate`` on the law under validation, in words:
where it is not ready (conditions, what fails, how often, why) or that it is
ready within the conditions tested, and which."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

from harness.verdict.requirements import LABELS, REQUIREMENT_NAMES

_POINTS_SHOWN = 5
# the cause first: a run that collides or loses the destination does not reach it either
_CAUSE_FIRST = ("no_collision", "visibility", "input_bounds", "solver", "reached")
assert sorted(_CAUSE_FIRST) == sorted(REQUIREMENT_NAMES)


@dataclass(frozen=True)
class Readiness:
    ready: bool
    lines: tuple[str, ...]
    inconclusive: bool = False  # not ready only because runs errored: evidence is missing


def _failed(summary: dict) -> list[str]:
    return [k for k in _CAUSE_FIRST if not summary.get("requirements", {}).get(k, False)]


def is_error(summary: dict) -> bool:
    """A run that never flew (a harness timeout, a crash, a setting found bad late): no evidence
    for or against the law, so it is counted apart from the requirement failures."""
    return summary.get("outcome") == "error"


def failed_requirement(summary: dict) -> bool:
    """A run that flew and failed a requirement: evidence against the law."""
    return not summary["passed"] and not is_error(summary)


def _values(values: dict) -> str:
    return ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in values.items())


def _conditions(sweep: dict) -> str:
    grid = "; ".join(f"{k} in {list(v)}" for k, v in sweep.get("grid", {}).items())
    drawn = []
    for key, d in sweep.get("random", {}).items():
        if "low" in d and "high" in d:
            drawn.append(f"{key} {d['dist']} {d['low']:g}-{d['high']:g}")
        elif "values" in d:
            drawn.append(f"{key} one of {d['values']}")
        else:
            drawn.append(f"{key} {d['dist']}")
    parts = [p for p in (grid, "; ".join(drawn)) if p]
    return " with ".join(parts) or "its nominal point"


def _error_lines(errored: list[tuple[str, dict]]) -> list[str]:
    """The runs that never flew, apart: harness errors, to be fixed and run again."""
    if not errored:
        return []
    shown = "; ".join(f"{label}: {s.get('reason', '')}" for label, s in errored[:_POINTS_SHOWN])
    more = f"; ... and {len(errored) - _POINTS_SHOWN} more" if len(errored) > _POINTS_SHOWN else ""
    return [
        f"  {len(errored)} runs errored (harness errors, not the law's) and prove nothing either way: "
        f"{shown}{more}."
    ]


def readiness(
    law: str,
    scenario_runs: dict[str, dict],
    campaign: dict | None,
    campaign_runs: list[dict],
    settings: tuple[str, ...] = (),
):
    """``scenario_runs``: label ("paper on jsbsim") -> summary of the law's run;
    ``campaign``: campaign.json (or None); ``campaign_runs``: every run summary of it;
    ``settings``: the --set assignments that make the law a variant (named in the verdict).
    A run that errored is neither a pass nor a failure: with no failure, it makes the verdict
    inconclusive (NOT READY for want of evidence)."""
    who = law.upper() + (f" with {', '.join(settings)}" if settings else "")
    mine = [s for s in campaign_runs if s.get("controller") == law]
    failed_scenarios = {label: s for label, s in scenario_runs.items() if failed_requirement(s)}
    failed_campaign = [s for s in mine if failed_requirement(s)]
    errored = [(label, s) for label, s in scenario_runs.items() if is_error(s)]
    errored += [(s.get("run_id", ""), s) for s in mine if is_error(s)]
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
        lines.append(f"  {label}: fails {reqs} ({s['outcome']}). {s.get('explanation', '')}".rstrip())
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
        tested += (
            f" and {len(mine)} runs of campaign '{campaign['name']}' "
            f"({_conditions(campaign.get('sweep', {}))})"
            + ("; the campaign flew no run of this law" if not mine else "")
        )
    return Readiness(
        True, (f"VERDICT: {who} READY within the conditions tested: every requirement held in {tested}.",)
    )


def _campaign_failures(campaign: dict | None, mine: list[dict]) -> list[str]:
    """The grid points where a run that flew failed, worst first, and how many held."""
    by_point = defaultdict(list)
    for s in mine:
        by_point[(s.get("point"), s.get("plant"))].append(s)
    bad = sorted(
        ((key, runs) for key, runs in by_point.items() if any(failed_requirement(r) for r in runs)),
        key=lambda kv: -sum(failed_requirement(r) for r in kv[1]),
    )
    grid = list(campaign.get("sweep", {}).get("grid", {})) if campaign else []
    lines = []
    for (_, plant), runs in bad[:_POINTS_SHOWN]:
        failing = [r for r in runs if failed_requirement(r)]
        flown = [r for r in runs if not is_error(r)]
        reqs = sorted({k for r in failing for k in _failed(r)}, key=_CAUSE_FIRST.index)
        outcomes = defaultdict(int)
        for r in failing:
            outcomes[r["outcome"]] += 1
        where = _values({k: runs[0]["values"][k] for k in grid}) or "the nominal point"
        lines.append(
            f"  {where} on {plant}: {len(failing)} of {len(flown)} runs fail {', '.join(LABELS[k] for k in reqs)} "
            f"({', '.join(f'{n} {o}' for o, n in sorted(outcomes.items()))}). "
            f"E.g. {failing[0].get('run_id', '')}: {failing[0].get('explanation', '')}".rstrip()
        )
    if len(bad) > _POINTS_SHOWN:
        lines.append(f"  ... and {len(bad) - _POINTS_SHOWN} more failing grid points (campaign report).")
    held = sum(any(not is_error(r) for r in runs) for runs in by_point.values()) - len(bad)
    if campaign is not None and held:
        lines.append(
            f"  Every requirement held at the campaign's other {held} of {len(by_point)} grid points."
        )
    return lines
