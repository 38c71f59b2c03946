"""One campaign runtime for `harness batch` and `harness falsify` (and any command that asks
for runs in batches, such as an adaptive estimate): an executor takes run specs and yields
their summaries as they finish.

    executor.run(specs)  ->  RunSummary, one per spec, in the order they finish
      local processes (pebble): a run past its timeout is killed with its worker
      Dask: the run stops itself at its deadline, checked every control step
      at most WINDOW_PER_WORKER runs per worker in flight (specs are taken lazily)
      a crash, a hang or an unwritable folder: a failed run (recorded), not a failed campaign

The resume preamble is here too: refuse a folder with finished runs unless resuming, name
what changed since the folder's record, and clear half-written run folders.
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from harness.campaign.rundirs import execute_run, record_failure
from harness.campaign.sweep import RunSpec
from harness.verdict.summary import RunSummary

WINDOW_PER_WORKER = 4  # runs scheduled ahead per worker: memory does not grow with the campaign
SCHEDULER_TIMEOUT_S = 10.0  # a scheduler that has not answered by then is taken as absent


class SchedulerError(ValueError):
    """--scheduler names no Dask scheduler that answers: bad input, found before anything is written."""


def connect_scheduler(address: str):
    """A Dask client of the scheduler at `address`, or SchedulerError within SCHEDULER_TIMEOUT_S
    (or at once, where Dask is not installed)."""
    try:
        from distributed import Client
    except ImportError:
        raise SchedulerError(
            f"--scheduler {address}: Dask is not installed (pip install -e '.[dask]')"
        ) from None

    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, TypeError, ValueError) as exc:  # TypeError: tls:// without its config
        raise SchedulerError(f"--scheduler {address}: no Dask scheduler answered ({exc})") from None


@dataclass(frozen=True)
class RunOptions:
    """What every run of one campaign or search shares."""

    out: Path
    name: str  # Dask task keys: NAME-RUN_ID
    traces: bool
    timeout_s: float


def failure_reason(exc: BaseException, timeout_s: float) -> tuple[str, float]:
    """A run that did not return: its reason and wall time."""
    from concurrent.futures import TimeoutError as FutureTimeout

    if isinstance(exc, FutureTimeout):
        return f"hung: cut off after the per-run timeout of {timeout_s:g} s", timeout_s
    if isinstance(exc, OSError):  # execute_run raises only on writing its folder
        return f"could not write its run folder: {type(exc).__name__}: {exc}", 0.0
    return f"worker failed: {exc}", 0.0  # a crashed worker: a failed run, not a failed campaign


class _Executor:
    """Runs specs, a bounded window at a time, and yields their summaries as they finish;
    `unwritten`: the failed runs whose folder could not be written (counted in the summaries)."""

    def __init__(self, options: RunOptions):
        self.options = options
        self.unwritten: dict[str, RunSummary] = {}

    def _settle(self, future, spec: RunSpec) -> RunSummary:
        """A finished future's summary; a crash or a hang becomes a failed run."""
        try:
            return future.result()
        except Exception as exc:
            reason, wall_time_s = failure_reason(exc, self.options.timeout_s)
            return record_failure(self.options.out, spec, reason, wall_time_s, self.unwritten)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(cancel=exc_type is not None)  # Ctrl-C: stop now; finished runs are on disk


class LocalExecutor(_Executor):
    """A pebble pool of `workers` processes, kept for every batch of specs it is given."""

    def __init__(self, options: RunOptions, workers: int):
        from pebble import ProcessPool

        super().__init__(options)
        self.workers = workers
        self.pool = ProcessPool(max_workers=workers)

    def run(self, specs: Iterable[RunSpec]) -> Iterator[RunSummary]:
        from concurrent.futures import FIRST_COMPLETED, wait

        o, todo, pending = self.options, iter(specs), {}
        while True:
            for spec in itertools.islice(todo, WINDOW_PER_WORKER * self.workers - len(pending)):
                args = (spec, str(o.out), o.traces, None)
                pending[self.pool.schedule(execute_run, args=args, timeout=o.timeout_s)] = spec
            if not pending:
                return
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield self._settle(future, pending.pop(future))

    def close(self, cancel: bool = False) -> None:
        """Shut the pool down; `cancel` kills the runs in flight (an interrupted command)."""
        self.pool.stop() if cancel else self.pool.close()
        self.pool.join()


class DaskExecutor(_Executor):
    """A Dask cluster through its client (closed with the executor)."""

    def __init__(self, options: RunOptions, client):
        super().__init__(options)
        self.client = client

    def run(self, specs: Iterable[RunSpec]) -> Iterator[RunSummary]:
        from distributed import as_completed

        o, todo, pending = self.options, iter(specs), {}

        def submit(batch):
            for spec in batch:
                future = self.client.submit(
                    execute_run,
                    spec,
                    str(o.out.resolve()),
                    o.traces,
                    o.timeout_s,
                    key=f"{o.name}-{spec.run_id}",
                    pure=False,
                )
                pending[future] = spec
                yield future

        window = WINDOW_PER_WORKER * max(4, sum(self.client.nthreads().values()))
        queue = as_completed(list(submit(itertools.islice(todo, window))))
        for future in queue:
            yield self._settle(future, pending.pop(future))
            queue.update(list(submit(itertools.islice(todo, 1))))

    def close(self, cancel: bool = False) -> None:
        self.client.close()


def open_executor(options: RunOptions, workers: int, client=None) -> LocalExecutor | DaskExecutor:
    """Dask where a client is given (connect_scheduler), else `workers` local processes."""
    return DaskExecutor(options, client) if client is not None else LocalExecutor(options, workers)


def progress(total: int, initial: int = 0):
    """The progress bar on stderr: shown on a terminal, or with HARNESS_PROGRESS=1."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        dynamic_ncols=True,
        file=sys.stderr,
        disable=not sys.stderr.isatty() and os.environ.get("HARNESS_PROGRESS") != "1",
    )


# -- the resume preamble -------------------------------------------------------------------


def refuse_unless_resuming(out: Path, finished: int, resume: bool, what: str) -> None:
    """A folder with finished runs is completed with --resume, never overwritten; `what`: the
    command's words ("complete that campaign", "continue that search")."""
    if finished and not resume:
        raise FileExistsError(
            f"{out} holds {finished} finished runs; pass --resume to {what} or choose another --out"
        )


def changed_keys(old: dict, new: dict) -> list[str]:
    """The keys where two records (as JSON reads them) differ, in order of first appearance."""
    return [k for k in {**old, **new} if old.get(k) != new.get(k)]


def resolved_scenario(scenario_spec: str | None) -> dict | None:
    """The scenario runs start from, as JSON reads it back: a record keeps it, a resume compares it
    (None where it does not load)."""
    import json

    from harness.config.scenario import ScenarioError, load_scenario

    if scenario_spec is None:
        return None
    try:
        return json.loads(json.dumps(load_scenario(scenario_spec).model_dump(mode="json")))
    except ScenarioError:
        return None


def scenario_changed(recorded: dict | None, scenario_spec: str) -> bool:
    """The scenario's content differs from the one a record kept (None: not kept, nothing to compare)."""
    return recorded is not None and recorded != resolved_scenario(scenario_spec)
