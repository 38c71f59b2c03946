"""`harness estimate ENVELOPE`: the flags to an envelope, the estimate, and its lines."""

from __future__ import annotations

import argparse
from pathlib import Path

from harness.tools.exit_codes import UsageError
from harness.tools.finished import Finished, Interrupted


def probability(text: str) -> float:
    """--target, --confidence: a number strictly between 0 and 1."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability strictly between 0 and 1, got {text!r}")
    return value


def add_parser(sub, arguments) -> None:
    from harness.estimation import METHODS

    est = sub.add_parser("estimate", help="the failure probability over an operational envelope")
    est.add_argument("envelope", help="built-in envelope name (light-wind, ...) or an envelope TOML file")
    est.add_argument("--out", type=arguments.out_folder, help="folder (default reports/estimate/NAME)")
    est.add_argument("--method", choices=METHODS, help="default: the envelope's")
    est.add_argument("--budget", type=arguments.positive_int, help="runs, at most (default: the envelope's)")
    est.add_argument("--target", type=probability, metavar="P", help="decide READY / NOT READY against P")
    est.add_argument("--confidence", type=probability, metavar="C", help="default: the envelope's (0.95)")
    est.add_argument("--workers", type=arguments.workers, help="local worker processes (default: every core)")
    est.add_argument(
        "--scheduler", type=arguments.scheduler_address, metavar="ADDRESS", help="a Dask cluster"
    )
    est.add_argument("--resume", action="store_true", help="continue an interrupted estimate in --out")
    est.add_argument("--seed", type=int, help="default: the envelope's")


def estimate_command(args) -> Finished:
    from harness.estimation.envelope import load_envelope
    from harness.estimation.runs import exit_status, run_estimate

    flags = {k: getattr(args, k) for k in ("method", "budget", "target", "confidence", "seed")}
    envelope, source, scenario_spec = load_envelope(args.envelope, flags)
    out = args.out or Path("reports/estimate") / envelope.name
    try:
        record = run_estimate(envelope, scenario_spec, out, args.workers, args.scheduler, args.resume)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted: the finished runs are in {out}; continue the estimate with\n"
            f"  harness estimate {args.envelope} --out {out} --resume (and the same flags)"
        ) from None
    return Finished(estimate_lines(record, source, out), exit_status(record))


def not_converged(record) -> str:
    """What an adaptive method that did not converge within the budget leaves of its estimate."""
    if record.method == "cross-entropy" and record.failures:
        return (
            "the proposal's level had not reached the failure domain when the budget ran out: the final "
            "sample's estimate is unbiased, its approximate interval likely optimistic"
        )
    if record.method == "subset" and record.failures:
        return (
            "the last subset level did not reach the failure domain within the budget: P(failure | that "
            "level) from its samples, a likely low estimate"
        )
    return "the method did not reach the failure domain within the budget: a likely low estimate"


def estimate_lines(record, source: str, out: Path) -> list[str]:
    """What was estimated, the probability and its interval, per requirement, the most likely
    failure with its repeat command, and the decision against the target."""
    e = record.envelope
    exact = "exact, Clopper-Pearson" if record.method == "mc" else "approximate"
    lines = [
        f"estimate '{e.name}' ({source}): {e.controller} on {e.plant}, {record.method}, "
        f"{len(e.keys)} distributed keys, budget {e.budget} runs, failure {' or '.join(e.failure)}, score {e.score}",
        f"P(failure) = {record.probability:.3g}, {100 * record.confidence:g} % interval "
        f"[{record.ci_low:.3g}, {record.ci_high:.3g}] ({exact}), from {record.evaluations} runs; "
        f"{record.failures} failed",
    ]
    if record.anytime_ci_high is not None and (record.target is not None or record.stopped_early):
        lines.append(
            f"  anytime-valid {100 * record.confidence:g} % interval [{record.anytime_ci_low:.3g}, "
            f"{record.anytime_ci_high:.3g}] (the confidence sequence the sequential test decides by)"
        )
    if record.converged is False:
        lines.append(f"  {not_converged(record)}")
    counted = {k: v for k, v in record.by_requirement.items() if v}
    if counted:
        lines.append("  by requirement: " + ", ".join(f"{k} {v:.3g}" for k, v in counted.items()))
    if record.errored:
        lines.append(
            f"{record.errored} runs errored (never flew: harness errors, not the law's; "
            f"{'no trials of mc' if record.method == 'mc' else 'told to the method as no failure'}): "
            "see their summary.json 'reason'"
        )
    best = record.most_likely
    if best is not None:
        values = ", ".join(
            f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in best.values.items()
        )
        lines.append(
            f"most likely failure: {best.run_id} ({best.outcome}) at {values}. {best.explanation or ''}".rstrip()
        )
        lines.append(
            f"repeat it alone: harness run {out / 'most_likely.toml'} --plant {record.plant} --controller {record.controller}"
        )
    if record.target is not None:
        decided = record.decision or "UNDECIDED within the budget"
        how = (
            f"the sequential test (a confidence sequence) decided after {record.evaluations} runs"
            if record.stopped_early
            else ("the sequential test" if record.method == "mc" else "the approximate interval")
        )
        lines.append(f"target P <= {record.target:g}: {decided} ({how})")
        if record.decision is None and record.errored and record.ci_high < record.target:
            lines.append("  READY withheld: runs errored, and the evidence is incomplete without them")
    lines.append(
        f"outputs in {out} (estimate.json, evaluations.csv{', most_likely.toml' if best else ''}, runs/)"
    )
    return lines
