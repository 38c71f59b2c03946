"""The verdict of ``harness validate`` on the law under validation, in words:
where it is not ready (conditions, what fails, how often, why) or that it is
ready within the conditions tested, and which."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

from .requirements import LABELS, REQUIREMENT_NAMES

_POINTS_SHOWN = 5
# the cause first: a run that collides or loses the destination does not reach it either
_CAUSE_FIRST = ("no_collision", "visibility", "input_bounds", "solver", "reached")
assert sorted(_CAUSE_FIRST) == sorted(REQUIREMENT_NAMES)


@dataclass(frozen=True)
class Readiness:
    ready: bool
    lines: tuple[str, ...]


def _failed(summary: dict) -> list[str]:
    return [k for k in _CAUSE_FIRST if not summary.get("requirements", {}).get(k, False)]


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


def readiness(
    law: str,
    scenario_runs: dict[str, dict],
    campaign: dict | None,
    campaign_runs: list[dict],
    settings: tuple[str, ...] = (),
):
    """``scenario_runs``: label ("paper on jsbsim") -> summary of the law's run;
    ``campaign``: campaign.json (or None); ``campaign_runs``: every run summary of it;
    ``settings``: the --set assignments that make the law a variant (named in the verdict)."""
    who = law.upper() + (f" with {', '.join(settings)}" if settings else "")
    mine = [s for s in campaign_runs if s.get("controller") == law]
    failed_scenarios = {label: s for label, s in scenario_runs.items() if not s["passed"]}
    failed_campaign = [s for s in mine if not s["passed"]]
    lines = []
    if not failed_scenarios and not failed_campaign:
        tested = f"{len(scenario_runs)} scenario runs ({', '.join(scenario_runs)})"
        if campaign is not None:
            tested += (
                f" and {len(mine)} runs of campaign '{campaign['name']}' "
                f"({_conditions(campaign.get('sweep', {}))})"
                + ("; the campaign flew no run of this law" if not mine else "")
            )
        lines.append(
            f"VERDICT: {who} READY within the conditions tested: every requirement held in {tested}."
        )
        return Readiness(True, tuple(lines))

    total = len(scenario_runs) + len(mine)
    lines.append(
        f"VERDICT: {who} NOT READY: {len(failed_scenarios) + len(failed_campaign)} of {total} runs "
        f"fail a requirement."
    )
    for label, s in failed_scenarios.items():
        reqs = ", ".join(LABELS[k] for k in _failed(s))
        lines.append(f"  {label}: fails {reqs} ({s['outcome']}). {s.get('explanation', '')}".rstrip())
    by_point = defaultdict(list)
    for s in mine:
        by_point[(s.get("point"), s.get("plant"))].append(s)
    bad = sorted(
        ((key, runs) for key, runs in by_point.items() if any(not r["passed"] for r in runs)),
        key=lambda kv: -sum(not r["passed"] for r in kv[1]),
    )
    grid = list(campaign.get("sweep", {}).get("grid", {})) if campaign else []
    for (_, plant), runs in bad[:_POINTS_SHOWN]:
        failing = [r for r in runs if not r["passed"]]
        reqs = sorted({k for r in failing for k in _failed(r)}, key=_CAUSE_FIRST.index)
        outcomes = defaultdict(int)
        for r in failing:
            outcomes[r["outcome"]] += 1
        where = _values({k: runs[0]["values"][k] for k in grid}) or "the nominal point"
        lines.append(
            f"  {where} on {plant}: {len(failing)} of {len(runs)} runs fail {', '.join(LABELS[k] for k in reqs)} "
            f"({', '.join(f'{n} {o}' for o, n in sorted(outcomes.items()))}). "
            f"E.g. {failing[0].get('run_id', '')}: {failing[0].get('explanation', '')}".rstrip()
        )
    if len(bad) > _POINTS_SHOWN:
        lines.append(f"  ... and {len(bad) - _POINTS_SHOWN} more failing grid points (campaign report).")
    held = len(by_point) - len(bad)
    if campaign is not None and held:
        lines.append(
            f"  Every requirement held at the campaign's other {held} of {len(by_point)} grid points."
        )
    return Readiness(False, tuple(lines))
