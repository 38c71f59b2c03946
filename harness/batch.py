"""``harness batch``: a campaign of runs on local processes or a Dask cluster.

sweep -> RunSpecs (ids and seeds from the campaign alone)
      -> skip those finished on disk (--resume)
      -> execute_run in workers: local processes (pebble: a run past its
         timeout is killed with its worker) or Dask (the run stops itself
         at its deadline, checked every control step)
      -> DIR/runs/<run_id>/ written to a temporary folder and renamed:
         a run is on disk whole or not at all
      -> summary.csv and campaign.json rebuilt from the runs on disk
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import os
import shutil
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from . import __version__
from .sweep import RunSpec, Sweep, expand

RUNS = "runs"
REQUIREMENT_KEYS = ("reached", "no_collision", "visibility", "input_bounds", "solver")


def _write_run_dir(out: Path, spec: RunSpec, summary: dict, trace_csv: str | None) -> None:
    """Write a finished run under a temporary name, then rename: whole or absent."""
    final = out / RUNS / spec.run_id
    tmp = out / RUNS / f".tmp-{spec.run_id}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if trace_csv is not None:
        with gzip.open(tmp / "trace.csv.gz", "wt") as fh:
            fh.write(trace_csv)
    shutil.rmtree(final, ignore_errors=True)  # a duplicate from a run that was killed late
    os.replace(tmp, final)


def _identify(summary: dict, spec: RunSpec) -> dict:
    """Add what places a run in its campaign (and repeats it alone) to its summary."""
    summary.update(
        run_id=spec.run_id, point=spec.point, sample=spec.sample, values=spec.values, command=spec.command
    )
    return summary


def _record_failure(out: Path, spec: RunSpec, reason: str, wall_time_s: float) -> dict:
    summary = _identify(_failed_summary(spec, reason, wall_time_s), spec)
    _write_run_dir(out, spec, summary, None)
    return summary


def _failed_summary(spec: RunSpec, reason: str, wall_time_s: float) -> dict:
    return {
        "scenario": spec.scenario,
        "plant": spec.plant,
        "controller": spec.controller,
        "seed": spec.seed,
        "outcome": "error",
        "reason": reason,
        "passed": False,
        "wall_time_s": wall_time_s,
    }


def execute_run(spec: RunSpec, out: str, keep_trace: bool, timeout_s: float | None = None) -> dict:
    """One run of a campaign, in whatever process it lands; returns its summary row."""
    from .closed_loop import run
    from .outputs import trace_csv
    from .scenario import load_scenario

    start = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario, spec.overrides, spec.seed)
        result = run(scenario, spec.plant, spec.controller, deadline_s=timeout_s)
        summary = dict(result.summary)
        trace = trace_csv(result.trace) if keep_trace and result.trace else None
    except Exception as exc:  # the campaign records it and goes on
        summary, trace = (
            _failed_summary(spec, f"{type(exc).__name__}: {exc}", time.perf_counter() - start),
            None,
        )
    _write_run_dir(Path(out), spec, _identify(summary, spec), trace)
    return summary


def finished_runs(out: Path) -> dict[str, dict]:
    runs = {}
    folder = out / RUNS
    if folder.is_dir():
        for d in sorted(folder.iterdir()):
            if not d.name.startswith(".") and (d / "summary.json").is_file():
                runs[d.name] = json.loads((d / "summary.json").read_text())
    return runs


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
    vis = s.get("visibility", {})
    seps = s.get("min_separation_m", {})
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
            **{f"req_{k}": s.get("requirements", {}).get(k, False) for k in REQUIREMENT_KEYS},
            "min_separation_m": min(seps.values()) if seps else "",
            "max_abs_los_deg": max(vis.get("max_abs_lat_deg", 0.0), vis.get("max_abs_lon_deg", 0.0))
            if vis
            else "",
            "time_outside_s": vis.get("time_outside_s", ""),
            "control_effort": s.get("control_effort", ""),
            "sim_time_s": s.get("sim_time_s", ""),
            "solve_median_ms": s.get("solver", {}).get("median_ms", ""),
            "wall_time_s": s.get("wall_time_s", ""),
            "command": s["command"],
        }
    )
    return row


TIMING_COLUMNS = ("solve_median_ms", "wall_time_s")


def rebuild_summaries(
    out: Path,
    sweep: Sweep,
    started: float | None = None,
    expected: int | None = None,
    scenario_spec: str | None = None,
) -> dict:
    runs = finished_runs(out)
    keys = list(sweep.grid) + sorted(sweep.random)
    rows = [_row(s, keys) for s in runs.values()]
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    _atomic_text(out / "summary.csv", buf.getvalue())

    groups: dict[tuple, list[dict]] = defaultdict(list)
    for s in runs.values():
        groups[(s["point"], s["plant"], s["controller"])].append(s)
    points = []
    for (p, plant, controller), members in sorted(groups.items()):
        ok = sum(bool(m["passed"]) for m in members)
        seps = [min(m["min_separation_m"].values()) for m in members if m.get("min_separation_m")]
        los = [
            max(m["visibility"]["max_abs_lat_deg"], m["visibility"]["max_abs_lon_deg"])
            for m in members
            if "visibility" in m
        ]
        effort = [m["control_effort"] for m in members if "control_effort" in m]
        lo, hi = wilson_interval(ok, len(members))
        points.append(
            {
                "point": p,
                "plant": plant,
                "controller": controller,
                "values": {k: members[0]["values"][k] for k in sweep.grid},
                "runs": len(members),
                "success_rate": ok / len(members),
                "success_ci95": [lo, hi],
                "outcomes": {
                    o: sum(m["outcome"] == o for m in members)
                    for o in sorted({m["outcome"] for m in members})
                },
                "min_separation_m": _stats(seps),
                "max_abs_los_deg": _stats(los),
                "control_effort": _stats(effort),
            }
        )
    campaign = {
        "name": sweep.name,
        "sweep": sweep.model_dump(mode="json"),
        "version": __version__,
        "scenario_spec": scenario_spec or sweep.scenario,
        "runs_expected": expected,
        "runs_finished": len(runs),
        "runs_failed": sum(not s["passed"] for s in runs.values()),
        "points": points,
    }
    previous = out / "campaign.json"
    elapsed = time.time() - started if started is not None else 0.0
    if previous.is_file():  # time taken adds up over resumed sessions
        elapsed += json.loads(previous.read_text()).get("time_taken_s", 0.0)
    campaign["time_taken_s"] = elapsed
    _atomic_text(previous, json.dumps(campaign, indent=2) + "\n")
    return campaign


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
    from .outputs import write_atomic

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


def run_local(todo: list[RunSpec], out: Path, sweep: Sweep, workers: int, on_done) -> None:
    from concurrent.futures import TimeoutError as FutureTimeout
    from concurrent.futures import as_completed

    from pebble import ProcessPool

    pool = ProcessPool(max_workers=workers)
    try:
        futures = {
            pool.schedule(
                execute_run, args=(spec, str(out), sweep.traces, None), timeout=sweep.timeout_s
            ): spec
            for spec in todo
        }
        for future in as_completed(futures):
            spec = futures[future]
            try:
                on_done(future.result())
            except FutureTimeout:
                on_done(
                    _record_failure(
                        out,
                        spec,
                        f"hung: cut off after the per-run timeout of {sweep.timeout_s:g} s",
                        sweep.timeout_s,
                    )
                )
            except Exception as exc:  # a crashed worker: a failed run, not a failed campaign
                on_done(_record_failure(out, spec, f"worker failed: {exc}", 0.0))
    except BaseException:  # Ctrl-C: stop the workers now; finished runs are on disk already
        pool.stop()
        raise
    finally:
        pool.close()
        pool.join()


def run_dask(todo: list[RunSpec], out: Path, sweep: Sweep, scheduler: str, on_done) -> None:
    from distributed import Client, as_completed

    with Client(scheduler, timeout=30) as client:
        futures = [
            client.submit(
                execute_run,
                spec,
                str(out.resolve()),
                sweep.traces,
                sweep.timeout_s,
                key=f"{sweep.name}-{spec.run_id}",
                pure=False,
            )
            for spec in todo
        ]
        for future in as_completed(futures):
            on_done(future.result())


def batch(
    sweep: Sweep,
    scenario_spec: str,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
) -> dict:
    out = Path(out)
    specs = expand(sweep, scenario_spec)
    done = finished_runs(out)
    if done and not resume:
        raise FileExistsError(
            f"{out} holds {len(done)} finished runs; pass --resume to complete that campaign "
            f"or choose another --out"
        )
    todo = [s for s in specs if s.run_id not in done]
    out.mkdir(parents=True, exist_ok=True)
    for stale in (out / RUNS).glob(".tmp-*") if (out / RUNS).is_dir() else ():
        shutil.rmtree(stale, ignore_errors=True)  # half-written by a killed campaign
    started = time.time()
    failures = sum(not s["passed"] for s in done.values())
    bar = _progress(len(specs), len(specs) - len(todo))

    def on_done(summary):
        nonlocal failures
        failures += not summary["passed"]
        bar.set_postfix(failed=failures, refresh=False)
        bar.update(1)

    try:
        if scheduler:
            run_dask(todo, out, sweep, scheduler, on_done)
        else:
            run_local(todo, out, sweep, workers or os.cpu_count() or 1, on_done)
    finally:
        bar.close()
        campaign = rebuild_summaries(out, sweep, started, len(specs), scenario_spec)
    return campaign
