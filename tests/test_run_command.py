"""``harness run``'s lines (harness/tools/run_command.py), with the flights faked: each run's
line is told as soon as it has flown, and the lines told are the lines returned."""

from types import SimpleNamespace

import pytest

from harness.cli import build_parser
from harness.sim import session
from harness.sim.outcome import Outcome
from harness.tools.run_command import run_command
from harness.verdict.requirements import REQUIREMENT_NAMES
from harness.verdict.summary import Inputs, Requirements, RunSummary, Visibility

pytestmark = pytest.mark.unit


def flown(controller: str, effort: float, failing: tuple[str, ...] = ()) -> SimpleNamespace:
    summary = RunSummary(
        scenario="paper",
        plant="pointmass",
        controller=controller,
        seed=0,
        outcome="collision" if failing else "reached",
        reason="",
        explanation="It hit obstacle-1." if failing else "",
        sim_time_s=40.0,
        wall_time_s=1.0,
        min_separation_m={"obstacle-1": 12.34},
        visibility=Visibility(bound_deg=30.0, max_abs_lat_deg=11.0, max_abs_lon_deg=7.5, time_outside_s=0.0),
        inputs=Inputs(
            u_gamma_min=-1.0,
            u_gamma_max=1.0,
            u_psi_max_abs=1.0,
            within_bounds=True,
            clipped_steps=0,
            saturated_fraction=0.0,
        ),
        control_effort=effort,
        requirements=Requirements(**{name: name not in failing for name in REQUIREMENT_NAMES}),
        passed=not failing,
    )
    return SimpleNamespace(summary=summary, trace={})


def test_each_runs_line_is_told_when_it_has_flown_and_the_lines_told_are_the_lines_returned(
    tmp_path, monkeypatch
):
    told, told_when = [], {}
    runs = {"nmpc": flown("nmpc", 2.0), "pid": flown("pid", 4.0, ("no_collision", "reached"))}

    def fly(request):
        told_when[request.controller] = len(told)
        return runs[request.controller]

    monkeypatch.setattr(session, "fly", fly)
    args = build_parser().parse_args(
        [
            "run",
            "paper",
            "--plant",
            "pointmass",
            "--controller",
            "nmpc,pid",
            "--no-figures",
            "--out",
            str(tmp_path),
        ]
    )
    finished = run_command(args, on_line=told.append)
    assert told_when == {"nmpc": 0, "pid": 1}  # NMPC's line is out before the PID flies
    assert list(finished.lines) == told and finished.status == 1
    assert told == [
        "nmpc on pointmass: reached at 40.0 s | min separation obstacle-1 12.3 m | max LOS lat 11.0 lon 7.5 deg"
        " | effort 2.00 | PASS",
        " pid on pointmass: collision at 40.0 s | min separation obstacle-1 12.3 m | max LOS lat 11.0 lon 7.5 deg"
        " | effort 4.00 | FAIL: reached, no_collision",
        "control effort NMPC / PID = 0.5000",
        f"outputs in {tmp_path}",
        "pid FAILED: It hit obstacle-1.",
    ]


@pytest.mark.parametrize(
    ("nmpc", "pid", "status"),
    [("errored", "failed", 1), ("errored", "passed", 3), ("passed", "passed", 0), ("failed", "passed", 1)],
)
def test_a_law_that_flew_and_failed_decides_the_status_over_an_errored_run(
    tmp_path, monkeypatch, nmpc, pid, status
):
    """As batch and validate: 1 where a run flew and failed, else 3 where one errored (never flew)."""

    def made(controller, kind):
        run = flown(controller, 1.0, ("no_collision",) if kind == "failed" else ())
        if kind == "errored":
            update = {"outcome": Outcome.ERROR, "passed": False, "requirements": Requirements(
                **dict.fromkeys(REQUIREMENT_NAMES, False))}  # fmt: skip
            run.summary = run.summary.model_copy(update=update)
        return run

    runs = {"nmpc": made("nmpc", nmpc), "pid": made("pid", pid)}
    monkeypatch.setattr(session, "fly", lambda request: runs[request.controller])
    args = build_parser().parse_args(
        [
            "run",
            "paper",
            "--plant",
            "pointmass",
            "--controller",
            "nmpc,pid",
            "--no-figures",
            "--out",
            str(tmp_path),
        ]
    )
    assert runs["nmpc"].summary.errored == (nmpc == "errored")
    assert run_command(args).status == status
