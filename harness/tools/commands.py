"""The workflows of ``harness batch``, ``falsify``, ``report``, ``bench`` and ``replay`` between
the parsed flags and the modules that own them: each returns the lines to print and the exit
status (Finished), raises UsageError on bad input, and Interrupted on Ctrl-C in a campaign."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import TYPE_CHECKING

from harness.tools.campaign_text import campaign_lines, campaign_status
from harness.tools.exit_codes import EXIT_FAILED, EXIT_INTERNAL, EXIT_OK, UsageError
from harness.tools.finished import Finished, Interrupted

if TYPE_CHECKING:
    from harness.falsify.records import FalsifyJson


def batch_command(args) -> Finished:
    from harness.campaign.batch import CampaignError, run_campaign
    from harness.campaign.sweep import MAX_RUNS, load_sweep

    sweep, source, scenario_spec = load_sweep(args.sweep)
    sweep = adjusted_sweep(
        sweep,
        scenario_spec,
        getattr(args, "samples", None),
        getattr(args, "overrides", ()),
        None if args.yes else (source, MAX_RUNS),
    )
    out = args.out or Path("reports/campaigns") / sweep.name
    flags = f" --samples {args.samples}" if getattr(args, "samples", None) else ""
    flags += "".join(f" --set {shlex.quote(o)}" for o in getattr(args, "overrides", ()))
    try:
        campaign = run_campaign(
            sweep, scenario_spec, out, args.workers, args.scheduler, args.resume, args.sweep
        )
    except (FileExistsError, CampaignError) as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted: the finished runs are in {out}; complete the campaign with\n"
            f"  harness batch {args.sweep} --out {out} --resume{flags}"
        ) from None
    lines = campaign_lines(campaign, source)
    lines.append(f"outputs in {out} (summary.csv, campaign.json, runs/)")
    return Finished(lines, campaign_status(campaign))


def adjusted_sweep(sweep, scenario_spec: str, samples: int | None, overrides=(), limit=None):
    """A built-in (or any) sweep shrunk or adjusted from the command line: ``--samples N``
    replaces its samples, each ``--set KEY=VALUE`` holds a key it does not vary at one value in
    every run (its repeat command says so); every run is checked before anything flies.
    ``limit``: (source, max runs), checked on the campaign that would fly before its runs are."""
    from harness.campaign.sweep import check_run_limit
    from harness.plants.sections import check_plant_keys, override_keys
    from harness.validation.campaign import check_campaign_runs, sweep_with_settings

    if samples is not None:
        sweep = sweep.model_copy(update={"samples": samples})
    if limit is not None:
        check_run_limit(sweep, *limit)
    if overrides:
        sweep = sweep_with_settings(sweep, tuple(overrides))
        check_plant_keys(override_keys(tuple(overrides)), sweep.plants, f"--set, campaign '{sweep.name}'")
        check_campaign_runs(sweep, scenario_spec)
    return sweep


def falsify_command(args) -> Finished:
    from harness.falsify.search import load_spec, run_falsify

    spec, source, scenario_spec = load_spec(
        args.spec,
        {
            "budget": args.budget,
            "method": args.method,
            "seed": args.seed,
            "objective": getattr(args, "objective", None),
        },
    )
    out = args.out or Path("reports/falsify") / spec.name
    try:
        report = run_falsify(
            spec, scenario_spec, out, args.workers, args.scheduler, args.resume, args.repeat, args.minimise
        )
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted: the finished runs are in {out}; continue the search with\n"
            f"  harness falsify {args.spec} --out {out} --resume (and the same flags)"
        ) from None
    return falsify_lines(spec, source, out, report)


def falsify_lines(spec, source: str, out: Path, report: FalsifyJson) -> Finished:
    """The searches, their repeat statistics, and the counterexample (exit 1) or none (exit 0);
    every run errored is a harness error (exit 3)."""
    best = report.best
    lines = [
        f"falsify '{spec.name}' ({source}): {spec.method}, objective {spec.objective}, budget {spec.budget} runs"
    ]
    if spec.most_likely:
        lines.append(
            f"  the failure ({spec.failure_text} failing) of highest density under "
            f"[distributions] ({', '.join(spec.distributed)}), searched to the budget"
        )
    for s in report.searches:
        found = f"falsified at run {s.first_falsified_at}" if s.falsified else "not falsified"
        density = f", log-density {s.best_log_density:.4g}" if spec.most_likely and s.falsified else ""
        lines.append(
            f"  search {s.search} ({s.method}, seed {s.seed}): {found}; best {s.best_robustness}{density}"
        )
    for method, st in (report.repeat or {}).items():
        runs = (
            f"runs to the first falsifying case: median {st.median_runs_to_falsify:g}, "
            f"mean {st.mean_runs_to_falsify:.3g}"
            if st.falsified
            else "no falsifying case"
        )
        lines.append(
            f"  {method}: falsified {st.falsified} of {st.searches} "
            f"({100 * st.falsification_rate:.0f} %), {runs}"
        )
    errors, runs = report.errors, sum(s.evaluations for s in report.searches)
    if errors:
        lines.append(
            f"{errors} runs errored (never flew; not counterexamples): see their summary.json 'reason'"
        )
    if runs and errors == runs:
        lines.append(
            f"every run errored: a harness error, not a verdict on {spec.controller}; outputs in {out}"
        )
        return Finished(lines, EXIT_INTERNAL)
    if report.falsified and spec.most_likely:
        values = ", ".join(f"{k} = {v}" for k, v in best.values.items())
        margin = "" if best.robustness is None else f"; {spec.margin} = {best.robustness:.4g}"
        lines.append(
            f"MOST LIKELY FAILURE found: log-density {best.log_density:.4g} at {values} "
            f"({best.outcome}{margin}). {best.explanation}"
        )
    elif report.falsified:
        values = ", ".join(f"{k} = {v}" for k, v in best.values.items())
        lines.append(
            f"FALSIFIED: {spec.objective} = {best.robustness:.4g} at {values} ({best.outcome}). {best.explanation}"
        )
        lines.append(
            f"repeat it alone: harness run {out / 'falsifying.toml'} --plant {spec.plant} --controller {spec.controller}"
        )
    else:
        margin = spec.margin if spec.most_likely else spec.objective
        lines.append(
            f"not falsified within {spec.budget} runs; the smallest {margin} was {best.robustness if best else None}"
        )
    lines.append(
        f"outputs in {out} (evaluations.csv, falsify.json{', falsifying.toml' if report.falsified else ''}, runs/)"
    )
    return Finished(lines, EXIT_FAILED if report.falsified else EXIT_OK)  # any search's counterexample


def report_command(args) -> Finished:
    from harness.report import ReportInputError, build_report

    if not args.dir.is_dir():
        raise UsageError(f"{args.dir}: no such folder")
    try:
        html_path, pdf_path = build_report(args.dir, args.out or args.dir / "report")
    except (FileNotFoundError, ReportInputError) as exc:
        raise UsageError(str(exc)) from None
    return Finished([f"report: {html_path}" + (f"\n        {pdf_path}" if pdf_path else "")], EXIT_OK)


def bench_command(args) -> Finished:
    import json

    from harness.tools.bench import bench, table

    result = bench(with_ipopt=not args.no_ipopt)
    return Finished([json.dumps(result, indent=2) if args.json else table(result)], EXIT_OK)


def replay_command(args) -> Finished:
    from harness.telemetry.link import LinkError
    from harness.telemetry.replay import ReplayError, replay

    if not args.tlog.is_file():
        raise UsageError(f"{args.tlog}: no such telemetry file")
    if args.mavlink is None:
        raise UsageError("replay needs --mavlink [URL]")
    try:
        sent = replay(args.tlog, args.mavlink, args.realtime)
    except (ReplayError, LinkError) as exc:
        raise UsageError(str(exc)) from None
    return Finished([f"replayed {sent} messages from {args.tlog} to {args.mavlink}"], EXIT_OK)
