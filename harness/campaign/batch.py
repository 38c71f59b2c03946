"""``harness batch``: a campaign of runs on local processes or a Dask cluster.

sweep -> RunSpecs (ids and seeds from the campaign alone)
      -> skip those finished on disk (--resume, refused if the sweep or its
         scenario changed since campaign.json, which is written at the start)
      -> execute_run in workers, a bounded window of runs in flight at a time
         (runs are expanded lazily): local processes (pebble: a run past its
         timeout is killed with its worker) or Dask (the run stops itself
         at its deadline, checked every control step)
      -> DIR/runs/<run_id>/ written to a temporary folder and renamed:
         a run is on disk whole or not at all (a folder that cannot be
         written fails that run, in the summaries, and the campaign goes on)
      -> summary.csv and campaign.json rebuilt from the runs on disk
"""

from __future__ import annotations

import csv
import gzip
import io
import itertools
import json
import math
import os
import shutil
import sys
import time
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from harness import __version__
from harness.campaign.sweep import RunSpec, Sweep, expand
from harness.verdict.readiness import failed_requirement, is_error
from harness.verdict.requirements import MARGIN_NAMES, REQUIREMENT_NAMES
from harness.verdict.summary import RunSummary, SummaryError, error_summary, read_summary

RUNS = "runs"
WINDOW_PER_WORKER = 4  # runs scheduled ahead per worker: memory does not grow with the campaign
REQUIREMENT_KEYS = REQUIREMENT_NAMES  # the old spelling, for scripts that import it


SCHEDULER_TIMEOUT_S = 10.0  # a scheduler that has not answered by then is taken as absent


class CampaignError(ValueError):
    """A campaign folder that does not fit the request (a changed sweep on --resume)."""


class SchedulerError(ValueError):
    """--scheduler names no Dask scheduler that answers: bad input, found before anything is written."""


def connect_scheduler(address: str):
    """A Dask client of the scheduler at `address`, or SchedulerError within SCHEDULER_TIMEOUT_S."""
    from distributed import Client

    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, TypeError, ValueError) as exc:  # TypeError: tls:// without its config
        raise SchedulerError(f"--scheduler {address}: no Dask scheduler answered ({exc})") from None


class _Record(BaseModel):
    # frozen and validated; fields added by later versions are ignored (CONTRACTS: extend freely)
    model_config = ConfigDict(frozen=True, extra="ignore", allow_inf_nan=False)


class PointRecord(_Record):
    """One grid point x plant x controller of campaign.json: its runs and their statistics."""

    point: int = Field(ge=0)
    plant: str
    controller: str
    values: dict[str, Any]
    runs: int = Field(ge=0)
    errored: int = Field(0, ge=0)
    success_rate: float | None = Field(ge=0.0, le=1.0)  # over the runs that flew; None: none did
    success_ci95: tuple[float, float]
    outcomes: dict[str, int]
    min_separation_m: dict[str, float]
    max_abs_los_deg: dict[str, float]
    control_effort: dict[str, float]
    robustness: dict[str, dict[str, float]]


class CampaignRecord(_Record):
    """campaign.json: written at the start of a campaign (for --resume) and rebuilt at its end."""

    name: str
    sweep: Sweep
    sweep_spec: str | None = None
    version: str
    scenario_spec: str | None = None
    scenario: dict[str, Any] | None = None
    runs_expected: int | None = Field(None, ge=0)
    runs_finished: int = Field(ge=0)
    runs_failed: int = Field(ge=0)
    runs_errored: int = Field(0, ge=0)
    points: list[PointRecord]
    time_taken_s: float = Field(0.0, ge=0.0)


def _write_run_dir(out: Path, spec: RunSpec, summary: RunSummary, trace_csv: str | None) -> None:
    """Write a finished run under a temporary name, then rename: whole or absent."""
    final = out / RUNS / spec.run_id
    tmp = out / RUNS / f".tmp-{spec.run_id}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir(parents=True)
        (tmp / "summary.json").write_text(summary.to_json())
        if trace_csv is not None:
            # level 1: a paper run's trace in 0.03 s and 1.06 MB; level 9 took 0.22 s for 0.96 MB
            with gzip.open(tmp / "trace.csv.gz", "wt", compresslevel=1) as fh:
                fh.write(trace_csv)
        shutil.rmtree(final, ignore_errors=True)  # a duplicate from a run killed late, or unreadable
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _identify(summary: RunSummary, spec: RunSpec) -> RunSummary:
    """Add what places a run in its campaign (and repeats it alone) to its summary."""
    identity = dict(run_id=spec.run_id, point=spec.point, sample=spec.sample, values=spec.values)
    return summary.model_copy(update={**identity, "command": spec.command})


def _record_failure(out: Path, spec: RunSpec, reason: str, wall_time_s: float, unwritten: dict) -> dict:
    """A failed run's summary, on disk, or in `unwritten` when its folder cannot be written."""
    summary = _identify(_failed_summary(spec, reason, wall_time_s), spec)
    row = summary.model_dump(mode="json")
    try:
        _write_run_dir(out, spec, summary, None)
    except OSError:
        unwritten[spec.run_id] = row
    return row


def _failed_summary(spec: RunSpec, reason: str, wall_time_s: float) -> RunSummary:
    return error_summary(spec.scenario, spec.plant, spec.controller, spec.seed, reason, wall_time_s)


def execute_run(spec: RunSpec, out: str, keep_trace: bool, timeout_s: float | None = None) -> dict:
    """One run of a campaign, in whatever process it lands; returns its summary row."""
    from harness.config.scenario import load_scenario
    from harness.sim.closed_loop import run
    from harness.sim.outputs import trace_csv

    start = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario, spec.overrides, spec.seed)
        result = run(scenario, spec.plant, spec.controller, deadline_s=timeout_s)
        summary = result.summary
        trace = trace_csv(result.trace) if keep_trace and result.trace else None
    except Exception as exc:  # the campaign records it and goes on
        summary, trace = (
            _failed_summary(spec, f"{type(exc).__name__}: {exc}", time.perf_counter() - start),
            None,
        )
    summary = _identify(summary, spec)
    _write_run_dir(Path(out), spec, summary, trace)
    return summary.model_dump(mode="json")


def _run_dirs(out: Path) -> list[Path]:
    folder = Path(out) / RUNS
    return sorted(d for d in folder.iterdir() if not d.name.startswith(".")) if folder.is_dir() else []


def _read_run(d: Path) -> dict | None:
    """A run folder's summary, or None when it is missing, truncated or not a campaign run's."""
    try:
        s = read_summary(d / "summary.json")
    except SummaryError:
        return None
    return s.model_dump(mode="json") if s.run_id == d.name and s.command is not None else None


def finished_runs(out: Path) -> dict[str, dict]:
    """The runs on disk with a readable summary.json, by id; any other is unfinished (redone on resume)."""
    return {d.name: s for d in _run_dirs(out) if (s := _read_run(d)) is not None}


def unreadable_runs(out: Path) -> list[Path]:
    """The entries of DIR/runs that are not a run with a readable summary.json."""
    return [d for d in _run_dirs(out) if _read_run(d) is None]


# -- summaries -----------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _row(s: dict, keys: list[str]) -> dict:
    vis = s.get("visibility") or {}
    seps = s.get("min_separation_m") or {}
    margins = s.get("robustness") or {}
    row = {
        "run_id": s["run_id"],
        "point": s["point"],
        "sample": s["sample"],
        "plant": s["plant"],
        "controller": s["controller"],
        "seed": s["seed"],
    }
    row.update({k: s["values"].get(k, "") for k in keys})
    row.update(
        {
            "outcome": s["outcome"],
            "passed": s["passed"],
            "reason": s.get("reason", ""),
            "explanation": s.get("explanation", ""),
            **{f"req_{k}": s.get("requirements", {}).get(k, False) for k in REQUIREMENT_NAMES},
            **{k: _blank(margins.get(k)) for k in MARGIN_NAMES},
            "min_separation_m": min(seps.values()) if seps else "",
            "max_abs_los_deg": max(vis.get("max_abs_lat_deg", 0.0), vis.get("max_abs_lon_deg", 0.0))
            if vis
            else "",
            "time_outside_s": vis.get("time_outside_s", ""),
            "control_effort": s.get("control_effort", ""),
            "sim_time_s": s.get("sim_time_s", ""),
            "solve_median_ms": (s.get("solver") or {}).get("median_ms", ""),
            "wall_time_s": s.get("wall_time_s", ""),
            "command": s["command"],
        }
    )
    return row


def _blank(value):
    return "" if value is None else value


TIMING_COLUMNS = ("solve_median_ms", "wall_time_s")


def summary_csv_text(runs: dict[str, dict], keys: list[str]) -> str:
    """summary.csv of run summaries (by id, in order); `keys`: the sweep's keys, one column each."""
    rows = [_row(s, keys) for s in runs.values()]
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return buf.getvalue()


def sweep_keys(sweep: dict) -> list[str]:
    """summary.csv's value columns of a sweep (as campaign.json holds it)."""
    return list(sweep["grid"]) + sorted(sweep["random"])


def point_records(runs: dict[str, dict], grid_keys: list[str]) -> list[dict]:
    """campaign.json's points: per grid point, plant and controller, its runs' statistics."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for s in runs.values():
        groups[(s["point"], s["plant"], s["controller"])].append(s)
    points = []
    for (p, plant, controller), members in sorted(groups.items()):
        errored = sum(is_error(m) for m in members)
        flown = len(members) - errored  # the rates are over the runs that flew
        ok = sum(bool(m["passed"]) for m in members)
        seps = [min(m["min_separation_m"].values()) for m in members if m.get("min_separation_m")]
        los = [
            max(m["visibility"]["max_abs_lat_deg"], m["visibility"]["max_abs_lon_deg"])
            for m in members
            if m.get("visibility")
        ]
        effort = [m["control_effort"] for m in members if m.get("control_effort") is not None]
        margins = {
            k: _stats([m["robustness"][k] for m in members if (m.get("robustness") or {}).get(k) is not None])
            for k in MARGIN_NAMES
        }
        lo, hi = wilson_interval(ok, flown)
        points.append(
            {
                "point": p,
                "plant": plant,
                "controller": controller,
                "values": {k: members[0]["values"][k] for k in grid_keys},
                "runs": len(members),
                "errored": errored,
                "success_rate": ok / flown if flown else None,
                "success_ci95": [lo, hi],
                "outcomes": {
                    o: sum(m["outcome"] == o for m in members)
                    for o in sorted({m["outcome"] for m in members})
                },
                "min_separation_m": _stats(seps),
                "max_abs_los_deg": _stats(los),
                "control_effort": _stats(effort),
                "robustness": margins,
            }
        )
    return points


def rebuild_summaries(
    out: Path,
    sweep: Sweep,
    started: float | None = None,
    expected: int | None = None,
    scenario_spec: str | None = None,
    unwritten: dict[str, dict] | None = None,
    sweep_spec: str | None = None,
) -> dict:
    """`unwritten`: failed runs whose folder could not be written, counted in with those on disk;
    `sweep_spec`: the sweep as the user named it (the report's resume command)."""
    runs = dict(sorted({**finished_runs(out), **(unwritten or {})}.items()))
    _atomic_text(out / "summary.csv", summary_csv_text(runs, sweep_keys(sweep.model_dump(mode="json"))))

    points = point_records(runs, list(sweep.grid))
    campaign = {
        "name": sweep.name,
        "sweep": sweep.model_dump(mode="json"),
        "sweep_spec": sweep_spec,
        "version": __version__,
        "scenario_spec": scenario_spec or sweep.scenario,
        "scenario": _resolved_scenario(scenario_spec),
        "runs_expected": expected,
        "runs_finished": len(runs),
        "runs_failed": sum(failed_requirement(s) for s in runs.values()),
        "runs_errored": sum(is_error(s) for s in runs.values()),
        "points": points,
    }
    previous = out / "campaign.json"
    elapsed = time.time() - started if started is not None else 0.0
    if previous.is_file():  # time taken adds up over resumed sessions
        elapsed += json.loads(previous.read_text()).get("time_taken_s", 0.0)
    campaign["time_taken_s"] = elapsed
    campaign = CampaignRecord.model_validate(campaign).model_dump(mode="json")  # as the report reads it
    _atomic_text(previous, json.dumps(campaign, indent=2) + "\n")
    return campaign


def _resolved_scenario(scenario_spec: str | None) -> dict | None:
    """The scenario the runs start from, as JSON reads it back (a resume compares it)."""
    from harness.config.scenario import ScenarioError, load_scenario

    if scenario_spec is None:
        return None
    try:
        return json.loads(json.dumps(load_scenario(scenario_spec).model_dump(mode="json")))
    except ScenarioError:
        return None


def _stats(values: list[float]) -> dict:
    if not values:
        return {}
    a = np.asarray(values, float)
    return {
        "min": float(a.min()),
        "p05": float(np.percentile(a, 5)),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def _atomic_text(path: Path, text: str) -> None:
    from harness.sim.outputs import write_atomic

    write_atomic(path, text)


# -- execution -----------------------------------------------------------------------------


def _progress(total: int, initial: int):
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        dynamic_ncols=True,
        file=sys.stderr,
        disable=not sys.stderr.isatty() and os.environ.get("HARNESS_PROGRESS") != "1",
    )


def _failure_reason(exc: BaseException, timeout_s: float) -> tuple[str, float]:
    """A run that did not return: its reason and wall time."""
    from concurrent.futures import TimeoutError as FutureTimeout

    if isinstance(exc, FutureTimeout):
        return f"hung: cut off after the per-run timeout of {timeout_s:g} s", timeout_s
    if isinstance(exc, OSError):  # execute_run raises only on writing its folder
        return f"could not write its run folder: {type(exc).__name__}: {exc}", 0.0
    return f"worker failed: {exc}", 0.0  # a crashed worker: a failed run, not a failed campaign


def run_local(todo: Iterable[RunSpec], out: Path, sweep: Sweep, workers: int, on_done, on_failed) -> None:
    """Runs in a pebble pool, at most WINDOW_PER_WORKER per worker scheduled at a time."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from pebble import ProcessPool

    todo, pending = iter(todo), {}
    pool = ProcessPool(max_workers=workers)
    try:
        while True:
            for spec in itertools.islice(todo, WINDOW_PER_WORKER * workers - len(pending)):
                args = (spec, str(out), sweep.traces, None)
                pending[pool.schedule(execute_run, args=args, timeout=sweep.timeout_s)] = spec
            if not pending:
                break
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                on_done(_settle(future, pending.pop(future), sweep, on_failed))
    except BaseException:  # Ctrl-C: stop the workers now; finished runs are on disk already
        pool.stop()
        raise
    finally:
        pool.close()
        pool.join()


def _settle(future, spec: RunSpec, sweep: Sweep, on_failed) -> dict:
    """A finished future's summary; a crash or a hang becomes a failed run, not a failed campaign."""
    try:
        return future.result()
    except Exception as exc:
        return on_failed(spec, *_failure_reason(exc, sweep.timeout_s))


def run_dask(todo: Iterable[RunSpec], out: Path, sweep: Sweep, client, on_done, on_failed) -> None:
    """Runs on a Dask cluster (its client, closed here), at most WINDOW_PER_WORKER per worker
    thread submitted at a time."""
    from distributed import as_completed

    with client:
        todo, pending = iter(todo), {}

        def submit(specs):
            for spec in specs:
                future = client.submit(
                    execute_run,
                    spec,
                    str(out.resolve()),
                    sweep.traces,
                    sweep.timeout_s,
                    key=f"{sweep.name}-{spec.run_id}",
                    pure=False,
                )
                pending[future] = spec
                yield future

        window = WINDOW_PER_WORKER * max(4, sum(client.nthreads().values()))
        queue = as_completed(list(submit(itertools.islice(todo, window))))
        for future in queue:
            on_done(_settle(future, pending.pop(future), sweep, on_failed))
            queue.update(list(submit(itertools.islice(todo, 1))))


def _check_resume(out: Path, sweep: Sweep, scenario_spec: str) -> None:
    """Refuse to complete a campaign whose sweep or scenario has changed since it started."""
    try:
        old = json.loads((out / "campaign.json").read_text())
    except (OSError, ValueError):
        return  # started before campaign.json was written at the start: nothing to compare
    new = json.loads(json.dumps(sweep.model_dump(mode="json")))
    old_sweep = old.get("sweep") or {}
    changed = [k for k in {**old_sweep, **new} if old_sweep.get(k) != new.get(k)]
    if "scenario" not in changed and old.get("scenario") not in (None, _resolved_scenario(scenario_spec)):
        changed.append("scenario (its content)")
    if changed:
        raise CampaignError(
            f"{out}: --resume with a changed sweep ({', '.join(changed)} differ from {out}/campaign.json); "
            f"restore it or choose another --out"
        )


RUN_FILES = {"summary.json", "trace.csv.gz"}  # what _write_run_dir puts in a run folder
CAMPAIGN_FILES = {"campaign.json", "summary.csv", RUNS}


def previous_outputs(folder: Path, sweep: Sweep, scenario_spec: str) -> list[Path]:
    """The files a previous campaign of this very sweep wrote in `folder`, which a fresh one may
    replace; CampaignError where the folder holds anything else (another campaign, or a file
    the harness did not write), which must not be lost."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise CampaignError(f"{folder}: expected a campaign folder, but it is a file")
    if not folder.is_dir() or not any(folder.iterdir()):
        return []
    try:
        old_sweep = json.loads((folder / "campaign.json").read_text()).get("sweep")
    except (OSError, ValueError, AttributeError):
        old_sweep = None
    if old_sweep != json.loads(json.dumps(sweep.model_dump(mode="json"))):
        raise CampaignError(
            f"{folder}: holds files that are not a previous output of campaign '{sweep.name}'; "
            "move them or choose another --out"
        )
    ids = {spec.run_id for spec in expand(sweep, scenario_spec)}
    runs = sorted((folder / RUNS).iterdir()) if (folder / RUNS).is_dir() else []
    foreign = [p for p in folder.iterdir() if p.name not in CAMPAIGN_FILES]
    foreign += [d for d in runs if not _own_run_dir(d, ids)]
    if foreign:
        raise CampaignError(
            f"{folder}: holds files the harness did not write ({', '.join(map(str, foreign[:3]))}); "
            "move them or choose another --out"
        )
    return [*runs, *(folder / name for name in ("campaign.json", "summary.csv"))]


def _own_run_dir(d: Path, ids: set[str]) -> bool:
    """A run folder this campaign writes (or half-wrote), holding only what a run writes."""
    named = d.name in ids or d.name.startswith(".tmp-")
    return named and d.is_dir() and not d.is_symlink() and {f.name for f in d.iterdir()} <= RUN_FILES


def remove_outputs(paths: list[Path]) -> None:
    """Delete the files `previous_outputs` listed (and nothing else)."""
    for path in paths:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def batch(
    sweep: Sweep,
    scenario_spec: str,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    sweep_spec: str | None = None,
) -> dict:
    """`sweep_spec`: the sweep as the user named it, kept in campaign.json for the resume command."""
    out = Path(out)
    done, failures = set(), 0  # ids only: memory does not grow with the summaries
    for d in _run_dirs(out):
        if (s := _read_run(d)) is not None:
            done.add(d.name)
            failures += failed_requirement(s)
    if done and not resume:
        raise FileExistsError(
            f"{out} holds {len(done)} finished runs; pass --resume to complete that campaign "
            f"or choose another --out"
        )
    if resume:
        _check_resume(out, sweep, scenario_spec)
    client = connect_scheduler(scheduler) if scheduler else None  # before anything is written
    out.mkdir(parents=True, exist_ok=True)
    for stale in (out / RUNS).glob(".tmp-*") if (out / RUNS).is_dir() else ():
        shutil.rmtree(stale, ignore_errors=True)  # half-written by a killed campaign
    total = sweep.run_count
    # campaign.json from the start, for --resume
    rebuild_summaries(out, sweep, None, total, scenario_spec, sweep_spec=sweep_spec)
    started = time.time()
    todo = expand(sweep, scenario_spec, skip=done)
    bar = _progress(total, min(len(done), total))
    unwritten: dict[str, dict] = {}

    def on_done(summary):
        nonlocal failures
        failures += failed_requirement(summary)
        bar.set_postfix(failed=failures, refresh=False)
        bar.update(1)

    def on_failed(spec, reason, wall_time_s):
        return _record_failure(out, spec, reason, wall_time_s, unwritten)

    try:
        if client is not None:
            run_dask(todo, out, sweep, client, on_done, on_failed)
        else:
            # no more processes than runs to do: each worker is a forked process from the start
            pool_size = min(workers or os.cpu_count() or 1, max(1, total - len(done)))
            run_local(todo, out, sweep, pool_size, on_done, on_failed)
    finally:
        bar.close()
        campaign = rebuild_summaries(out, sweep, started, total, scenario_spec, unwritten, sweep_spec)
    return campaign
