"""``harness batch``: a campaign of runs on local processes or a Dask cluster.

sweep -> RunSpecs (ids and seeds from the campaign alone)
      -> skip those finished on disk (--resume, refused if the sweep or its
         scenario changed since campaign.json, which is written at the start)
      -> the campaign runtime (runtime.py): a bounded window of runs in flight
         (runs are expanded lazily) on local processes or Dask, each run
         folder on disk whole or not at all (rundirs.py)
      -> summary.csv and campaign.json rebuilt from the runs on disk
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from harness import __version__
from harness.campaign import fields
from harness.campaign.records import CampaignRecord, PointRecord, campaign_json, read_campaign_or_none
from harness.campaign.rundirs import (
    RUNS,
    clear_partial_runs,
    finished_runs,
    own_run_dir,
    read_run,
    run_dirs,
)
from harness.campaign.runtime import (
    RunOptions,
    changed_keys,
    connect_scheduler,
    open_executor,
    progress,
    refuse_unless_resuming,
    resolved_scenario,
    scenario_changed,
)
from harness.campaign.sweep import Sweep, expand
from harness.verdict.requirements import MARGIN_NAMES, REQUIREMENT_NAMES
from harness.verdict.summary import RunSummary

TIMING_COLUMNS = ("solve_median_ms", "wall_time_s")
CAMPAIGN_FILES = {"campaign.json", "summary.csv", RUNS}


class CampaignError(ValueError):
    """A campaign folder that does not fit the request (a changed sweep on --resume)."""


# -- summaries -----------------------------------------------------------------------------


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _row(s: RunSummary, keys: list[str]) -> dict:
    vis = s.visibility
    row = {
        "run_id": s.run_id,
        "point": s.point,
        "sample": s.sample,
        "plant": s.plant,
        "controller": s.controller,
        "seed": s.seed,
    }
    row.update({k: s.values.get(k, "") for k in keys})
    row.update(
        {
            "outcome": s.outcome.value,
            "passed": s.passed,
            "reason": s.reason,
            "explanation": s.explanation,
            **{f"req_{k}": s.requirements.holds(k) for k in REQUIREMENT_NAMES},
            **{k: fields.blank(fields.margin(s, k)) for k in MARGIN_NAMES},
            "min_separation_m": fields.blank(fields.min_separation(s)),
            "max_abs_los_deg": fields.blank(fields.max_abs_los(s)),
            "time_outside_s": "" if vis is None else vis.time_outside_s,
            "control_effort": fields.blank(s.control_effort),
            "sim_time_s": fields.blank(s.sim_time_s),
            "solve_median_ms": "" if s.solver is None else s.solver.median_ms,
            "wall_time_s": s.wall_time_s,
            "command": s.command,
        }
    )
    return row


def summary_csv_text(runs: dict[str, RunSummary], keys: list[str]) -> str:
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


def _present(values) -> list[float]:
    return [v for v in values if v is not None]


def _point(key: tuple, members: list[RunSummary], grid_keys: list[str]) -> PointRecord:
    p, plant, controller = key
    errored = sum(m.errored for m in members)
    flown = len(members) - errored  # the rates are over the runs that flew
    ok = sum(m.passed for m in members)
    lo, hi = wilson_interval(ok, flown)
    outcomes = [m.outcome.value for m in members]
    return PointRecord(
        point=p,
        plant=plant,
        controller=controller,
        values={k: members[0].values[k] for k in grid_keys},
        runs=len(members),
        errored=errored,
        success_rate=ok / flown if flown else None,
        success_ci95=(lo, hi),
        outcomes={o: outcomes.count(o) for o in sorted(set(outcomes))},
        min_separation_m=_stats(_present(map(fields.min_separation, members))),
        max_abs_los_deg=_stats(_present(map(fields.max_abs_los, members))),
        control_effort=_stats(_present(m.control_effort for m in members)),
        robustness={k: _stats(_present(fields.margin(m, k) for m in members)) for k in MARGIN_NAMES},
    )


def point_records(runs: dict[str, RunSummary], grid_keys: list[str]) -> list[PointRecord]:
    """campaign.json's points: per grid point, plant and controller, its runs' statistics."""
    groups: dict[tuple, list[RunSummary]] = defaultdict(list)
    for s in runs.values():
        groups[(s.point, s.plant, s.controller)].append(s)
    return [_point(key, members, grid_keys) for key, members in sorted(groups.items())]


def rebuild_summaries(
    out: Path,
    sweep: Sweep,
    started: float | None = None,
    expected: int | None = None,
    scenario_spec: str | None = None,
    unwritten: dict[str, RunSummary] | None = None,
    sweep_spec: str | None = None,
) -> CampaignRecord:
    """summary.csv and campaign.json from the runs on disk; `unwritten`: failed runs whose folder
    could not be written, counted in with those on disk; `sweep_spec`: the sweep as the user
    named it (the report's resume command)."""
    from harness.sim.outputs import write_atomic

    runs = dict(sorted({**finished_runs(out), **(unwritten or {})}.items()))
    write_atomic(out / "summary.csv", summary_csv_text(runs, sweep_keys(sweep.model_dump(mode="json"))))
    elapsed = time.time() - started if started is not None else 0.0
    previous = read_campaign_or_none(out / "campaign.json")
    if previous is not None:  # time taken adds up over resumed sessions
        elapsed += previous.time_taken_s
    campaign = CampaignRecord(
        name=sweep.name,
        sweep=sweep,
        sweep_spec=sweep_spec,
        version=__version__,
        scenario_spec=scenario_spec or sweep.scenario,
        scenario=resolved_scenario(scenario_spec),
        runs_expected=expected,
        runs_finished=len(runs),
        runs_failed=sum(s.failed_a_requirement for s in runs.values()),
        runs_errored=sum(s.errored for s in runs.values()),
        points=point_records(runs, list(sweep.grid)),
        time_taken_s=elapsed,
    )
    write_atomic(out / "campaign.json", campaign_json(campaign))
    return campaign


# -- the resume preamble -------------------------------------------------------------------


def _sweep_json(sweep: Sweep) -> dict:
    import json

    return json.loads(json.dumps(sweep.model_dump(mode="json")))


def _check_resume(out: Path, sweep: Sweep, scenario_spec: str) -> None:
    """Refuse to complete a campaign whose sweep or scenario has changed since it started."""
    old = read_campaign_or_none(out / "campaign.json")
    if old is None:
        return  # started before campaign.json was written at the start: nothing to compare
    changed = changed_keys(_sweep_json(old.sweep), _sweep_json(sweep))
    if "scenario" not in changed and scenario_changed(old.scenario, scenario_spec):
        changed.append("scenario (its content)")
    if changed:
        raise CampaignError(
            f"{out}: --resume with a changed sweep ({', '.join(changed)} differ from {out}/campaign.json); "
            f"restore it or choose another --out"
        )


def previous_outputs(folder: Path, sweep: Sweep, scenario_spec: str) -> list[Path]:
    """The files a previous campaign of this very sweep wrote in `folder`, which a fresh one may
    replace; CampaignError where the folder holds anything else (another campaign, or a file
    the harness did not write), which must not be lost."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise CampaignError(f"{folder}: expected a campaign folder, but it is a file")
    if not folder.is_dir() or not any(folder.iterdir()):
        return []
    old = read_campaign_or_none(folder / "campaign.json")
    if old is None or _sweep_json(old.sweep) != _sweep_json(sweep):
        raise CampaignError(
            f"{folder}: holds files that are not a previous output of campaign '{sweep.name}'; "
            "move them or choose another --out"
        )
    # its runs as numbered now, and as before the same physical condition was flown once
    ids = {spec.run_id for merge in (True, False) for spec in expand(sweep, scenario_spec, merge=merge)}
    runs = sorted((folder / RUNS).iterdir()) if (folder / RUNS).is_dir() else []
    foreign = [p for p in folder.iterdir() if p.name not in CAMPAIGN_FILES]
    foreign += [d for d in runs if not own_run_dir(d, ids)]
    if foreign:
        raise CampaignError(
            f"{folder}: holds files the harness did not write ({', '.join(map(str, foreign[:3]))}); "
            "move them or choose another --out"
        )
    return [*runs, *(folder / name for name in ("campaign.json", "summary.csv"))]


# -- the command ---------------------------------------------------------------------------


def run_campaign(
    sweep: Sweep,
    scenario_spec: str,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    sweep_spec: str | None = None,
) -> CampaignRecord:
    """The campaign, on the runtime; `sweep_spec`: the sweep as the user named it, kept in
    campaign.json for the resume command."""
    out = Path(out)
    done, failures = set(), 0  # ids only: memory does not grow with the summaries
    for d in run_dirs(out):
        if (s := read_run(d)) is not None:
            done.add(d.name)
            failures += s.failed_a_requirement
    refuse_unless_resuming(out, len(done), resume, "complete that campaign")
    if resume:
        _check_resume(out, sweep, scenario_spec)
    client = connect_scheduler(scheduler) if scheduler else None  # before anything is written
    out.mkdir(parents=True, exist_ok=True)
    clear_partial_runs(out)  # half-written by a killed campaign
    total = sweep.run_count
    rebuild_summaries(out, sweep, None, total, scenario_spec, sweep_spec=sweep_spec)  # for --resume
    started = time.time()
    bar = progress(total, min(len(done), total))
    # no more processes than runs to do: each worker is a forked process from the start
    pool_size = min(workers or os.cpu_count() or 1, max(1, total - len(done)))
    options = RunOptions(out, sweep.name, sweep.traces, sweep.timeout_s)
    executor = open_executor(options, pool_size, client)
    try:
        with executor:
            for summary in executor.run(expand(sweep, scenario_spec, skip=done)):
                failures += summary.failed_a_requirement
                bar.set_postfix(failed=failures, refresh=False)
                bar.update(1)
    finally:
        bar.close()
        campaign = rebuild_summaries(
            out, sweep, started, total, scenario_spec, executor.unwritten, sweep_spec
        )
    return campaign
