"""Shared test fixtures, and the test tiers.

Every test carries exactly one tier marker (pyproject.toml): ``unit`` (pure math, models,
parsers), ``loop`` (flies a closed loop in-process), ``cli`` (starts the harness CLI) or
``campaign`` (runs a batch, falsify or validate campaign). Collection fails on a test with none
or two, so that a new test is placed in a tier; a ``unit`` test that flies a loop, starts the
CLI or a Python subprocess fails, so that the fast tier stays fast.
"""

import os
import socket
import subprocess
import sys

import pytest

TIERS = ("unit", "loop", "cli", "campaign")


@pytest.hookimpl(tryfirst=True)  # before -m deselects: every collected test is checked
def pytest_collection_modifyitems(config, items):
    wrong = []
    for item in items:
        tiers = sorted({m.name for m in item.iter_markers() if m.name in TIERS})
        if len(tiers) != 1:
            wrong.append(f"  {item.nodeid}: {', '.join(tiers) or 'no tier'}")
    if wrong:
        raise pytest.UsageError(
            f"every test needs exactly one tier marker of {', '.join(TIERS)} (a module's `pytestmark = "
            "pytest.mark.unit` or `@pytest.mark.unit` on the test; see tests/conftest.py):\n"
            + "\n".join(wrong)
        )


class TierViolation(AssertionError):
    pass


@pytest.fixture(autouse=True)
def _unit_stays_unit(request, monkeypatch):
    """A ``unit`` test may not fly the loop, start the CLI or start Python in a subprocess."""
    if request.node.get_closest_marker("unit") is None:
        return

    def refuse(what):
        def refused(*args, **kwargs):
            raise TierViolation(f"a unit test {what}: mark it loop, cli or campaign (tests/conftest.py)")

        return refused

    import harness.cli
    import harness.sim.closed_loop

    monkeypatch.setattr(harness.sim.closed_loop, "vehicle_estimate", refuse("flew the closed loop"))
    # the loop with the navigation filter on builds its Navigator instead of calling vehicle_estimate
    monkeypatch.setattr(harness.sim.closed_loop, "Navigator", refuse("flew the closed loop"))
    monkeypatch.setattr(harness.cli, "build_parser", refuse("started the harness CLI"))
    popen_init = subprocess.Popen.__init__

    def popen(self, args, *rest, **kwargs):
        program = os.path.basename(str(args if isinstance(args, str | os.PathLike) else args[0]).split()[0])
        if program.startswith("python") or program == os.path.basename(sys.executable):
            refuse(f"started {program} in a subprocess")()
        popen_init(self, args, *rest, **kwargs)

    monkeypatch.setattr(subprocess.Popen, "__init__", popen)


def run_harness(*args, timeout: float = 900, cwd=None, env: dict | None = None, **kwargs):
    """``python -m harness ARGS`` in a subprocess: its CompletedProcess, text captured, the exit
    status not checked (the tests judge it). ``env`` adds variables to this process's
    environment; ``timeout`` (s) bounds a run that hangs."""
    return subprocess.run(
        [sys.executable, "-m", "harness", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        cwd=cwd,
        env=None if env is None else {**os.environ, **env},
        **kwargs,
    )


@pytest.fixture(scope="session")
def harness_cli():
    """The harness CLI in a subprocess: ``harness_cli("run", "paper", ..., timeout=, cwd=, env=)``.
    Session-scoped (it holds nothing), so module fixtures can use it too."""
    return run_harness


_FLOWN: dict = {}


def fly_cached(scenario, plant: str = "pointmass", controller: str = "nmpc", *sets: str, seed=None):
    """The RunResult of ``run(scenario, plant, controller)``, flown once a session: ``scenario``
    is a name or path with ``--set`` strings and a seed (as load_scenario), or a Scenario. The
    key is the resolved scenario's JSON with the plant and the law, so two spellings of one run
    share it. The trace's arrays are read-only: tests that share a run only read it."""
    from harness.config.scenario import load_scenario
    from harness.sim.closed_loop import run

    if isinstance(scenario, str):
        scenario = load_scenario(scenario, tuple(sets), seed=seed)
    elif sets or seed is not None:
        raise TypeError("settings and a seed go with a scenario name, not a Scenario")
    key = (scenario.model_dump_json(), plant, controller)
    if key not in _FLOWN:
        result = run(scenario, plant, controller)
        for column in result.trace.values():
            column.setflags(write=False)
        _FLOWN[key] = result
    return _FLOWN[key]


@pytest.fixture(scope="session")
def flown_run():
    """``flown_run("paper", "jsbsim", "nmpc", "wind.speed_mps=1")``: a closed-loop run flown at
    most once in the session (``fly_cached``), for tests that read its summary and trace. A
    test about the flight itself (the same run twice, seeding) flies its own."""
    return fly_cached


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def dask_cluster():
    """A Dask scheduler and 2 single-thread workers on loopback; yields the scheduler address."""
    pytest.importorskip("distributed")
    from distributed import Client

    port = free_port()
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    scheduler = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
        ],
        **quiet,
    )
    address = f"tcp://127.0.0.1:{port}"
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            address,
            "--nworkers",
            "2",
            "--nthreads",
            "1",
            "--no-dashboard",
        ],
        **quiet,
    )
    try:
        with Client(address, timeout=60) as client:  # retries until the scheduler is up
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in (worker, scheduler):
            p.terminate()
            p.wait(timeout=30)
