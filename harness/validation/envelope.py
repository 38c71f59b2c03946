"""The envelope check of ``harness validate``: the failure probability of the law under
validation over an operational envelope (default the built-in light-wind), by plain Monte Carlo
with the anytime-valid sequential test against ``requirements.max_failure_probability``.

    the envelope, with every --set of validate as a fixed key and the law as its controller
      -> method mc, target = the requirement, looked at every VALIDATE_BATCH runs
      -> budget: the fewest failure-free runs that can show the bound (rounded up to a batch)
      -> a normal estimate folder in DIR/envelope (envelope.toml beside it), so that
         ``harness estimate DIR/envelope/envelope.toml --out DIR/envelope --resume`` continues it

The bound U is the upper end of the confidence sequence the sequential test decides by
(estimate.json's ``anytime_ci_high``): valid at the data-dependent stop, unlike the
Clopper-Pearson interval beside it, and U <= target exactly when the test decides READY.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from harness.config.scenario import ScenarioError, load_scenario, parse_value
from harness.tools.exit_codes import UsageError
from harness.validation.campaign import overlaps
from harness.verdict.readiness import EnvelopeEvidence

DEFAULT_ENVELOPE = "light-wind"
VALIDATE_BATCH = 20  # runs between looks of the sequential test (one look costs an idle tail)
ESTIMATE_FILES = ("estimate.json", "evaluations.csv", "most_likely.toml", "envelope.toml")


@dataclass(frozen=True)
class PreparedEnvelope:
    """An envelope checked to fly: ``previous`` is validate's own earlier output of it in ``out``."""

    envelope: object  # harness.estimation.envelope.Envelope, as validate flies it
    source: str
    scenario_spec: str
    out: Path
    previous: tuple[Path, ...]


def zero_failure_runs(target: float, confidence: float) -> int:
    """The fewest runs, none failing, after which the sequential test decides READY."""
    from harness.estimation.monte_carlo import sequential_decision
    from harness.estimation.results import Decision

    lo, hi = 1, max(2, math.ceil(10 / target))  # 0 failures in n: log M_n ~ n p + log(p)
    while sequential_decision(0, hi, target, confidence) is not Decision.READY:
        hi *= 2
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (
            (mid + 1, hi)
            if sequential_decision(0, mid, target, confidence) is not Decision.READY
            else (lo, mid)
        )
    return lo


def prepare_envelope(
    spec: str, law: str, settings: tuple[str, ...], out: Path, budget: int | None = None
) -> PreparedEnvelope:
    """The envelope ``spec`` as validate flies it (module docstring); bad input raises
    (ScenarioError, UsageError) before anything flies."""
    from harness.campaign.sweep import toml_value
    from harness.estimation.envelope import load_envelope

    envelope, source, scenario_spec = load_envelope(spec)  # its own errors, named by its file
    fixed = dict(envelope.fixed)
    for assignment in settings:
        key, text = (part.strip() for part in assignment.split("=", 1))
        varied = next((k for k in envelope.distributions if overlaps(key, k)), None)
        if varied is not None:
            what = "this key" if varied == key else varied
            raise UsageError(
                f"--set {key}: the envelope '{envelope.name}' distributes {what}; choose another "
                "envelope with --envelope"
            )
        fixed[key] = parse_value(text)
    label = f"--set, envelope '{envelope.name}'"
    try:
        requirements = load_scenario(
            scenario_spec, tuple(f"{k}={toml_value(v)}" for k, v in fixed.items())
        ).requirements
        target = requirements.max_failure_probability
        batch = min(VALIDATE_BATCH, envelope.batch)
        runs = budget or batch * math.ceil(zero_failure_runs(target, envelope.confidence) / batch)
        changes = dict(fixed=fixed, controller=law, method="mc", target=target, budget=runs,
                       batch=min(batch, runs), scenario=scenario_spec)  # fmt: skip
        envelope, _, scenario_spec = load_envelope(spec, changes)
    except ScenarioError as exc:
        raise ScenarioError(label, exc.key, exc.message) from None
    return PreparedEnvelope(
        envelope, source, scenario_spec, Path(out), tuple(previous_estimate(envelope, out))
    )


def previous_estimate(envelope, out: Path) -> list[Path]:
    """validate's own previous output of this envelope in ``out`` (replaced: validate flies
    afresh); anything else there is refused (exit 2), before anything runs."""
    from harness.campaign.rundirs import RUNS, own_run_dir
    from harness.estimation.records import read_estimate

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out.parent}: {out}: expected the envelope's folder, but it is a file")
    if not out.is_dir() or not any(out.iterdir()):
        return []
    try:
        old = read_estimate(out / "estimate.json")
    except (OSError, ValueError):
        old = None
    if old is None or old.name != envelope.name:
        raise UsageError(
            f"--out {out.parent}: {out}: holds files that are not a previous output of envelope "
            f"'{envelope.name}'; move them or choose another --out"
        )
    ids = {f"e{k:05d}" for k in range(1, old.envelope.budget + 1)}
    runs = sorted((out / RUNS).iterdir()) if (out / RUNS).is_dir() else []
    foreign = [p for p in out.iterdir() if p.name not in (*ESTIMATE_FILES, RUNS)]
    foreign += [d for d in runs if not own_run_dir(d, ids)]
    if foreign:
        raise UsageError(
            f"--out {out.parent}: {out}: holds files the harness did not write "
            f"({', '.join(map(str, foreign[:3]))}); move them or choose another --out"
        )
    return [*runs, *(out / name for name in ESTIMATE_FILES)]


def envelope_toml(envelope, source: str) -> str:
    """The envelope as validate flies it, a file ``harness estimate`` reads (to --resume it)."""
    from harness.campaign.sweep import toml_key, toml_value

    data = envelope.model_dump(mode="json", exclude_none=True)
    fixed, distributions = data.pop("fixed"), data.pop("distributions")
    lines = [f"# {source} as harness validate flies it: its --set as fixed keys, mc against the requirement"]
    lines += [f"{k} = {toml_value(v)}" for k, v in data.items()]
    lines += ["", "[fixed]", *(f"{toml_key(k)} = {toml_value(v)}" for k, v in fixed.items())]
    lines += ["", "[distributions]", *(f"{toml_key(k)} = {toml_value(v)}" for k, v in distributions.items())]
    return "\n".join(lines) + "\n"


def resume_command(prepared: PreparedEnvelope) -> str:
    return f"harness estimate {prepared.out / 'envelope.toml'} --out {prepared.out} --resume"


def fly_envelope(prepared: PreparedEnvelope) -> EnvelopeEvidence:
    """The envelope's estimate afresh, over its previous output: the evidence the verdict judges."""
    from harness.campaign.rundirs import finished_runs, remove_outputs
    from harness.estimation.runs import run_estimate
    from harness.sim.outputs import write_atomic
    from harness.tools.finished import Interrupted

    remove_outputs(list(prepared.previous))
    out = prepared.out
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "envelope.toml", envelope_toml(prepared.envelope, prepared.source))
    try:
        record = run_estimate(prepared.envelope, prepared.scenario_spec, out)
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted: the envelope's finished runs are in {out}; continue its estimate with\n"
            f"  {resume_command(prepared)}"
        ) from None
    summaries = finished_runs(out)
    return evidence_of(record, prepared, summaries)


def evidence_of(record, prepared: PreparedEnvelope, summaries: dict) -> EnvelopeEvidence:
    """What the verdict needs of an estimate: U and the estimate over the runs that flew."""
    e = record.envelope
    errored = tuple(sorted((rid, s) for rid, s in summaries.items() if s.errored))
    flown = record.evaluations - record.errored
    best = record.most_likely
    return EnvelopeEvidence(
        name=e.name,
        conditions=conditions(e),
        plant=e.plant,
        method=record.method,
        confidence=record.confidence,
        target=e.target,
        budget=e.budget,
        runs=flown,
        failures=record.failures,
        errored=errored,
        probability=record.probability or 0.0,  # mc: failures over the runs that flew
        bound=record.anytime_ci_high,
        most_likely=best,
        repeat=(
            None
            if best is None
            else f"harness run {prepared.out / 'most_likely.toml'} --plant {e.plant} --controller {e.controller}"
        ),
        out=prepared.out,
        wall_time_s=record.wall_time_s,
        zero_failure_runs=zero_failure_runs(e.target, record.confidence),
        resume=resume_command(prepared),
        decision=record.decision,
        source=prepared.source,
        controller=e.controller,
    )


def conditions(envelope) -> str:
    """The envelope's distributions in words: 'wind.speed_mps weibull(shape 2, scale 1.1, high 3)'."""
    parts = []
    for key, d in envelope.distributions.items():
        dumped = d.model_dump(exclude_none=True)
        params = {k: v for k, v in dumped.items() if k not in ("dist", "low", "high")}
        params.update({k: dumped[k] for k in ("low", "high") if k in dumped})  # the cut last
        shown = ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in params.items())
        parts.append(f"{key} {d.dist}({shown})")
    return "; ".join(parts)
