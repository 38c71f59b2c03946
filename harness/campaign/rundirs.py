"""Run folders, DIR/runs/<run_id>/, as batch and falsify share them: a run executed in whatever
process it lands, written under a temporary name and renamed (on disk whole or not at all),
read back validated, and a run that did not return recorded as a failed one."""

from __future__ import annotations

import gzip
import os
import shutil
import time
from pathlib import Path

from harness.campaign.sweep import RunSpec
from harness.verdict.summary import RunSummary, SummaryError, error_summary, read_summary

RUNS = "runs"
# what write_run_dir puts in a run folder (detections: a camera that keeps them, the rendered one)
RUN_FILES = {"summary.json", "trace.csv.gz", "detections.csv.gz"}
PARTIAL = ".tmp-"  # the prefix of a run folder being written


def write_run_dir(
    out: Path, spec: RunSpec, summary: RunSummary, trace_csv: str | None, detections_csv: str | None = None
) -> None:
    """Write a finished run under a temporary name, then rename: whole or absent."""
    final = out / RUNS / spec.run_id
    tmp = out / RUNS / f"{PARTIAL}{spec.run_id}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir(parents=True)
        (tmp / "summary.json").write_text(summary.to_json())
        if trace_csv is not None:
            # level 1: a paper run's trace in 0.03 s and 1.06 MB; level 9 took 0.22 s for 0.96 MB
            with gzip.open(tmp / "trace.csv.gz", "wt", compresslevel=1) as fh:
                fh.write(trace_csv)
        if detections_csv is not None:
            with gzip.open(tmp / "detections.csv.gz", "wt", compresslevel=1) as fh:
                fh.write(detections_csv)
        shutil.rmtree(final, ignore_errors=True)  # a duplicate from a run killed late, or unreadable
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def identify(summary: RunSummary, spec: RunSpec) -> RunSummary:
    """Add what places a run in its campaign (and repeats it alone) to its summary."""
    identity = dict(run_id=spec.run_id, point=spec.point, sample=spec.sample, values=spec.values)
    return summary.model_copy(update={**identity, "command": spec.command})


def failed_summary(spec: RunSpec, reason: str, wall_time_s: float) -> RunSummary:
    """The identified summary of a run that could not be flown."""
    summary = error_summary(spec.scenario, spec.plant, spec.controller, spec.seed, reason, wall_time_s)
    return identify(summary, spec)


def record_failure(
    out: Path, spec: RunSpec, reason: str, wall_time_s: float, unwritten: dict[str, RunSummary]
) -> RunSummary:
    """A failed run's summary, on disk, or in `unwritten` when its folder cannot be written."""
    summary = failed_summary(spec, reason, wall_time_s)
    try:
        write_run_dir(out, spec, summary, None)
    except OSError:
        unwritten[spec.run_id] = summary
    return summary


def execute_run(spec: RunSpec, out: str, keep_trace: bool, timeout_s: float | None = None) -> RunSummary:
    """One run, in whatever process it lands, written to its folder; returns its summary.
    `timeout_s`: a deadline the run checks itself (Dask); local pools kill it instead."""
    from harness.config.scenario import load_scenario
    from harness.sim.closed_loop import run
    from harness.sim.outputs import DETECTION_DIGITS, trace_csv

    start = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario, spec.overrides, spec.seed)
        result = run(scenario, spec.plant, spec.controller, deadline_s=timeout_s)
        summary = identify(result.summary, spec)
        trace = trace_csv(result.trace) if keep_trace and result.trace else None
        detections = trace_csv(result.detections, DETECTION_DIGITS) if result.detections is not None else None
    except Exception as exc:  # the campaign records it and goes on
        summary = failed_summary(spec, f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
        trace = detections = None
    write_run_dir(Path(out), spec, summary, trace, detections)
    return summary


def run_dirs(out: Path) -> list[Path]:
    """The run folders under DIR/runs, not those being written."""
    folder = Path(out) / RUNS
    return sorted(d for d in folder.iterdir() if not d.name.startswith(".")) if folder.is_dir() else []


def read_run(d: Path) -> RunSummary | None:
    """A run folder's summary, or None when it is missing, truncated or not a campaign run's."""
    try:
        s = read_summary(d / "summary.json")
    except SummaryError:
        return None
    return s if s.run_id == d.name and s.command is not None else None


def finished_runs(out: Path) -> dict[str, RunSummary]:
    """The runs on disk with a readable summary.json, by id; any other is unfinished (redone on resume)."""
    return {d.name: s for d in run_dirs(out) if (s := read_run(d)) is not None}


def unreadable_runs(out: Path) -> list[Path]:
    """The entries of DIR/runs that are not a run with a readable summary.json."""
    return [d for d in run_dirs(out) if read_run(d) is None]


def own_run_dir(d: Path, ids: set[str]) -> bool:
    """A run folder of `ids` (or one half-written), holding only what a run writes."""
    named = d.name in ids or d.name.startswith(PARTIAL)
    return named and d.is_dir() and not d.is_symlink() and {f.name for f in d.iterdir()} <= RUN_FILES


def clear_partial_runs(out: Path) -> None:
    """Delete the run folders a killed campaign or search left half-written."""
    for stale in (out / RUNS).glob(f"{PARTIAL}*") if (out / RUNS).is_dir() else ():
        shutil.rmtree(stale, ignore_errors=True)


def remove_outputs(paths: list[Path]) -> None:
    """Delete the files listed (a previous output, checked to be the harness's own) and nothing else."""
    for path in paths:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def check_read_back(out: Path, run: RunSpec, summary: RunSummary, asker: str) -> None:
    """A run read back on --resume must be the one ``asker`` ("the search", "the estimate") asks
    for: same values, seed, plant and controller (a folder tampered with, or mixed, is refused
    rather than trusted)."""
    import json

    from harness.config.loading import ScenarioError

    asked = json.loads(json.dumps({"values": run.values, "seed": run.seed, "plant": run.plant,
                                   "controller": run.controller}))  # fmt: skip
    flown = {k: getattr(summary, k) for k in asked}
    if flown != asked:
        differ = ", ".join(k for k in asked if flown[k] != asked[k])
        raise ScenarioError(
            str(out / RUNS / run.run_id / "summary.json"),
            None,
            f"was flown with another {differ} than {asker} asks on --resume; choose another --out",
        )
