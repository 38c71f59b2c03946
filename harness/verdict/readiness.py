"""The verdict of ``harness validate`` on the law under validation, in words:
where it is not ready (conditions, what fails, how often, why) or that it is
ready within the conditions tested, and which."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class EnvelopeEvidence:
    """An envelope's estimate as the verdict judges it (harness.validation.envelope): the runs
    that flew (``runs``, ``failures``), the errored ones apart, the estimate failures / runs and
    U, the upper end of the sequential test's anytime-valid confidence sequence."""

    name: str
    conditions: str  # the distributions in words
    plant: str
    method: str
    confidence: float
    target: float  # requirements.max_failure_probability
    budget: int
    runs: int  # flown: errored runs not counted
    failures: int
    errored: tuple[tuple[str, RunSummary], ...]
    probability: float
    bound: float  # U
    most_likely: Any = None  # harness.estimation.records.MostLikely, or None: no failure seen
    repeat: str | None = None  # the command that flies the most likely failure alone
    out: Path | None = None
    wall_time_s: float = 0.0
    zero_failure_runs: int = 0  # the fewest failure-free runs that show the target
    resume: str = ""  # the command that continues the estimate
    decision: str | None = None  # the sequential test's: READY, NOT READY, or None (undecided)
    source: str = ""  # the envelope's file, or "built-in NAME"
    controller: str = "nmpc"

    @property
    def shown(self) -> bool:
        """The bound meets the target: U <= requirements.max_failure_probability."""
        return self.runs > 0 and self.bound <= self.target

    @property
    def line(self) -> str:
        """The documented line: P(failure) in envelope 'NAME' <= U (95 %); estimate P from N runs (METHOD)."""
        return (
            f"P(failure) in envelope '{self.name}' <= {self.bound:.3g} ({100 * self.confidence:g} %); "
            f"estimate {self.probability:.3g} from {self.runs} runs ({self.method})"
        )

    @property
    def status(self) -> str:
        """failed: a run failed, or the bound was not shown with every run flown; error: runs
        errored and none failed (inconclusive); passed: every run held and the bound is shown."""
        if self.failures or (not self.errored and not self.shown):
            return "failed"
        return "error" if self.errored else "passed"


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
    envelope: EnvelopeEvidence | None = None,
):
    """``scenario_runs``: label ("paper on jsbsim") -> summary of the law's run;
    ``campaign``: campaign.json (or None); ``campaign_runs``: every run summary of it;
    ``settings``: the --set assignments that make the law a variant (named in the verdict);
    ``envelope``: the envelope's estimate (or None), whose P(failure) line follows the
    VERDICT line. READY needs every run to hold and, with an envelope, its bound U at or below
    the target. A run that errored is neither a pass nor a failure: with no failure, it makes
    the verdict inconclusive (NOT READY for want of evidence); the envelope's bound not shown
    with every run flown (undecided within its budget) is NOT READY, not inconclusive."""
    who = law.upper() + (f" with {', '.join(settings)}" if settings else "")
    mine = [s for s in campaign_runs if s.controller == law]
    failed_scenarios = {label: s for label, s in scenario_runs.items() if s.failed_a_requirement}
    failed_campaign = [s for s in mine if s.failed_a_requirement]
    errored = [(label, s) for label, s in scenario_runs.items() if s.errored]
    errored += [(s.run_id or "", s) for s in mine if s.errored]
    total = len(scenario_runs) + len(mine)
    run_errors = len(errored)
    errored += list(envelope.errored) if envelope is not None else []
    if not failed_scenarios and not failed_campaign and (envelope is None or envelope.status != "failed"):
        return _no_failure(who, scenario_runs, campaign, mine, errored, total, envelope)

    reasons = []
    if failed_scenarios or failed_campaign:
        reasons.append(
            f"{len(failed_scenarios) + len(failed_campaign)} of {total - run_errors} runs fail a requirement"
        )
    if envelope is not None and envelope.failures:
        reasons.append(
            f"{envelope.failures} of {envelope.runs} runs of envelope '{envelope.name}' fail a requirement"
        )
    if envelope is not None and not envelope.shown and not (envelope.errored and not envelope.failures):
        reasons.append(f"P(failure) in envelope '{envelope.name}' is not shown to be <= {envelope.target:g}")
    lines = [
        f"VERDICT: {who} NOT READY: {'; '.join(reasons)}"
        + (f" (and {len(errored)} runs errored: harness errors, not the law's)." if errored else ".")
    ]
    lines += [envelope.line] if envelope is not None else []
    for label, s in failed_scenarios.items():
        reqs = ", ".join(LABELS[k] for k in _failed(s))
        lines.append(f"  {label}: fails {reqs} ({s.outcome}). {s.explanation}".rstrip())
    lines += _campaign_failures(campaign, mine)
    lines += _envelope_lines(envelope) if envelope is not None else []
    lines += _error_lines(errored)
    return Readiness(False, tuple(lines))


def _bound_words(e: EnvelopeEvidence) -> str:
    """Whether, and how, the bound meets the target."""
    if e.shown:
        return f"the bound {e.bound:.3g} meets the target {e.target:g} (requirements.max_failure_probability)"
    test = (
        f"the sequential test decided P(failure) > {e.target:g} after {e.runs} runs"
        if e.decision == "NOT READY"
        else f"the sequential test undecided within its budget of {e.budget} runs"
    )
    return (
        f"the bound was not shown: U = {e.bound:.3g} > {e.target:g} (requirements.max_failure_probability), "
        f"{test}"
    )


def _envelope_lines(e: EnvelopeEvidence) -> list[str]:
    """The envelope's runs, its bound against the target, and its most likely failure with
    the command that flies it alone."""
    lines = [
        f"  envelope '{e.name}' ({e.conditions}) on {e.plant}: {e.failures} of {e.runs} runs fail a "
        f"requirement; {_bound_words(e)}."
    ]
    if not e.shown and not e.failures and not e.errored:
        lines.append(
            f"  With no failure, {e.zero_failure_runs} runs would show it: raise the budget, or continue "
            f"with {e.resume}."
        )
    best = e.most_likely
    if best is not None:
        values = ", ".join(
            f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in best.values.items()
        )
        reqs = ", ".join(LABELS[r] for r in sorted(best.failed_requirements, key=_CAUSE_FIRST.index))
        lines.append(
            f"  Its most likely failure: {best.run_id} at {values}: fails {reqs} ({best.outcome}). "
            f"{best.explanation or ''}".rstrip()
        )
        lines.append(f"  Repeat it alone: {e.repeat}" if e.repeat else f"  Repeat it: {best.command}")
    return lines


def _no_failure(who, scenario_runs, campaign, mine, errored, total, envelope=None) -> Readiness:
    """READY when every run flew and held (and the envelope's bound is shown); inconclusive
    when some errored."""
    extra = [envelope.line] if envelope is not None else []
    if errored:
        total += envelope.runs + len(envelope.errored) if envelope is not None else 0
        line = (
            f"VERDICT: {who} NOT READY (inconclusive): {len(errored)} of {total} runs errored "
            f"(harness errors, not the law's), so the evidence is incomplete; every requirement held "
            f"in the other {total - len(errored)} runs. Fix the errors and validate again."
        )
        if envelope is not None:
            extra += [
                f"  envelope '{envelope.name}': {_bound_words(envelope)}; with errored runs it proves nothing."
            ]
        return Readiness(False, (line, *extra, *_error_lines(errored)), inconclusive=True)
    tested = f"{len(scenario_runs)} scenario runs ({', '.join(scenario_runs)})"
    if campaign is not None:
        tested += f" and {len(mine)} runs of campaign '{campaign.name}' ({_conditions(campaign.sweep)})" + (
            "; the campaign flew no run of this law" if not mine else ""
        )
    if envelope is not None:
        tested += (
            f" and {envelope.runs} runs of envelope '{envelope.name}' ({envelope.conditions}), where "
            f"{_bound_words(envelope)}"
        )
    return Readiness(
        True,
        (f"VERDICT: {who} READY within the conditions tested: every requirement held in {tested}.", *extra),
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
