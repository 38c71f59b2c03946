"""`harness validate`: its exit status and its last lines follow the law under
validation in every run, its campaign included.

Each validate that flies costs minutes: each distinct one runs once (a module fixture) and
several tests read it; what needs no simulation is in test_validation.py. The refusals fly
nothing and run in this process."""

import contextlib
import csv
import io
import json
from dataclasses import dataclass

import pytest

from harness.cli import main
from harness.validation import plan as validation
from harness.validation.plan import Status, ValidationPlan
from harness.validation.text import result_lines

SWEEP = """
name = "{name}"
scenario = "{scenario}"
plants = ["pointmass"]
controllers = ["nmpc", "pid"]
[grid]
"duration_s" = [200.0]
"""
VARIANT = ("--set", "nmpc.threat=collision-course", "--set", "nmpc.los_reference=terminal")


@dataclass(frozen=True)
class Validated:
    code: int
    lines: list
    result: validation.ValidationResult
    out: object


def validate_once(folder, sweep_text: str, *extra) -> Validated:
    """`harness validate --quick --sweep FILE --out folder/o EXTRA`, its stdout, its exit
    status, and the ValidationResult it printed (read on its way to the CLI)."""
    sweep = folder / "sweep.toml"
    sweep.write_text(sweep_text)
    seen = []

    def spy(plan, on_line=None):
        seen.append(real(plan, on_line))
        return seen[-1]

    real = validation.run_validation
    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(stdout):
        mp.setattr(validation, "run_validation", spy)
        code = main(["validate", "--quick", "--sweep", str(sweep), "--out", str(folder / "o"), *extra])
    (result,) = seen
    printed = stdout.getvalue().strip().splitlines()
    assert printed == result_lines(result)  # printed as they came: the same lines, in order
    return Validated(code, printed, result, folder / "o")


@pytest.fixture(scope="module")
def variant(tmp_path_factory):
    """The law made a variant by --set, on the paper scenario and a small paper campaign."""
    folder = tmp_path_factory.mktemp("variant")
    return validate_once(folder, SWEEP.format(name="v-paper", scenario="paper"), *VARIANT)


@pytest.fixture(scope="module")
def blind_headwind(tmp_path_factory):
    """The blind collision in calm air, a failure the harness must report, not hide; and in a
    10 m/s headwind at 5 m/s airspeed the point-mass is blown back, a failure of the wind. A plan
    of the paper scenario on the point-mass alone (the campaign is what is judged here): the
    JSBSim and rendered-camera runs of a --quick validate would triple its time."""
    folder = tmp_path_factory.mktemp("blind")
    sweep = folder / "sweep.toml"
    sweep.write_text(
        'name = "blind-headwind"\nscenario = "blind-collision"\nplants = ["pointmass"]\n'
        'controllers = ["nmpc"]\n[grid]\n"wind.speed_mps" = [0.0, 10.0]\n"wind.direction_deg" = [0.0]\n'
    )
    plan = ValidationPlan(
        ("paper",), folder / "o", plants=("pointmass",), rendered_camera=False, sweep=str(sweep)
    )
    result = validation.run_validation(plan)
    return Validated(result.exit_status, result_lines(result), result, plan.out)


@pytest.mark.campaign
@pytest.mark.slow
def test_a_variant_that_holds_is_ready_and_named_in_the_verdict(variant):
    assert variant.code == 0, "\n".join(variant.lines)
    assert variant.lines[-1].startswith(
        "VERDICT: NMPC with nmpc.threat=collision-course, nmpc.los_reference=terminal READY"
    )
    assert "paper on jsbsim" in variant.lines[-1] and "campaign 'v-paper'" in variant.lines[-1]
    assert "paper-rendered on jsbsim" in variant.lines[-1]  # the camera in the loop is judged too


@pytest.mark.campaign
@pytest.mark.slow
def test_every_check_of_a_ready_variant_passed(variant):
    checks = [(c.name, c.status) for c in variant.result.checks]
    assert checks == [
        ("paper/pointmass/nmpc", Status.PASSED),
        ("paper/jsbsim/nmpc", Status.PASSED),
        ("rendered camera", Status.PASSED),
        ("campaign v-paper", Status.PASSED),
        ("reports written", Status.PASSED),
    ]
    assert variant.result.exit_status == variant.code == 0


@pytest.mark.campaign
@pytest.mark.slow
def test_the_rendered_camera_is_compared_with_the_geometric(variant):
    assert any(
        line.startswith("paper on JSBSim, rendered camera against geometric") for line in variant.lines
    )
    assert (variant.out / "paper-rendered" / "jsbsim-nmpc" / "summary.json").is_file()


@pytest.mark.campaign
@pytest.mark.slow
def test_every_scenario_run_flies_the_variant(variant):
    for run in ("paper/jsbsim-nmpc", "paper/pointmass-pid", "paper-rendered/jsbsim-nmpc"):
        flown = json.loads((variant.out / run / "scenario.json").read_text())["nmpc"]
        assert (flown["threat"], flown["los_reference"]) == ("collision-course", "terminal"), run


@pytest.mark.campaign
@pytest.mark.slow
def test_every_campaign_run_flies_the_variant_and_its_repeat_command_says_so(variant):
    rows = list(csv.DictReader((variant.out / "campaign" / "summary.csv").read_text().splitlines()))
    assert rows and all(r["nmpc.los_reference"] == "terminal" for r in rows)
    assert all("--set 'nmpc.threat=\"collision-course\"'" in r["command"] for r in rows)


@pytest.mark.campaign
@pytest.mark.slow
def test_the_reports_are_written_and_printed(variant):
    for html, _ in variant.result.reports:
        assert html.is_file() and any(line.startswith(f"report: {html}") for line in variant.lines)


@pytest.mark.campaign
@pytest.mark.slow
def test_a_campaign_that_fails_is_not_ready_and_each_failure_is_explained(blind_headwind):
    lines = blind_headwind.lines
    assert blind_headwind.code == 1, "\n".join(lines)
    verdict = next(i for i, line in enumerate(lines) if line.startswith("VERDICT"))
    assert lines[verdict].startswith("VERDICT: NMPC NOT READY: 2 of 3 runs fail a requirement"), lines[
        verdict
    ]
    calm, windy = lines[verdict + 1 : verdict + 3]
    assert (
        "wind.speed_mps = 0, wind.direction_deg = 0 on pointmass: 1 of 1 runs fail collision avoidance"
        in calm
    )
    assert "It hit '" in calm  # the explanation travels with it
    assert "wind.speed_mps = 10, wind.direction_deg = 0 on pointmass: 1 of 1 runs fail" in windy
    assert "No law could have arrived" in windy
    assert verdict >= len(lines) - 4  # the verdict is the end of the output


@pytest.mark.campaign
@pytest.mark.slow
def test_the_failed_campaign_is_the_failed_check(blind_headwind):
    status = {c.name: c.status for c in blind_headwind.result.checks}
    assert status == {
        "paper/pointmass/nmpc": Status.PASSED,
        "campaign blind-headwind": Status.FAILED,
        "reports written": Status.PASSED,
    }
    assert blind_headwind.result.exit_status == 1


def refused(capsys, *argv) -> str:
    """validate refused with exit 2 before anything ran: its one line of stderr."""
    assert main(["validate", *argv]) == 2
    return capsys.readouterr().err


@pytest.mark.cli
def test_validate_refuses_a_setting_the_campaign_varies(tmp_path, capsys):
    err = refused(capsys, "--set", "wind.speed_mps=1", "--out", str(tmp_path / "o"))
    assert "varies this key" in err and not (tmp_path / "o").exists()


@pytest.mark.cli
def test_validate_refuses_a_setting_no_plant_of_its_campaign_reads(tmp_path, capsys):
    err = refused(capsys, "--set", "pointmass.substeps=8", "--out", str(tmp_path / "o"))  # a JSBSim campaign
    assert not (tmp_path / "o").exists()
    assert "--set, campaign 'paper-robustness': key 'pointmass.substeps': only the pointmass plant" in err


@pytest.mark.cli
@pytest.mark.parametrize(
    "varied, setting",
    [("uav.position_m.1", "uav.position_m=[-600.0,-40.0,70.0]"), ("uav.position_m", "uav.position_m.1=60.0")],
)
def test_validate_refuses_a_setting_over_a_part_or_a_whole_of_a_varied_key(tmp_path, capsys, varied, setting):
    """A parent key set after a varied child (or a child over a varied parent) would cancel the
    variation, every run flying the same value: refused like the varied key itself."""
    values = "[-40.0, 60.0]" if varied.endswith(".1") else "[[-600.0, -40.0, 70.0], [-600.0, 60.0, 70.0]]"
    sweep = tmp_path / "pos.toml"
    sweep.write_text(
        f'name = "pos"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\n[grid]\n"{varied}" = {values}\n'
    )
    err = refused(capsys, "--quick", "--sweep", str(sweep), "--set", setting, "--out", str(tmp_path / "o"))
    key = setting.split("=")[0]
    assert err == f"error: --set {key}: the campaign 'pos' varies {varied}; set it in a sweep file\n"
    assert not (tmp_path / "o").exists()


@pytest.mark.cli
def test_validate_checks_every_campaign_run_with_the_settings_before_anything_flies(tmp_path, capsys):
    """A setting valid for the scenarios but not with a campaign's values (a 0.5 s duration at a
    camera of 1 Hz) is refused up front, naming the run, not found as errored runs at the end."""
    sweep = tmp_path / "short.toml"
    sweep.write_text(SWEEP.format(name="short", scenario="paper").replace("[200.0]", "[200.0, 0.5]"))
    err = refused(
        capsys, "--quick", "--sweep", str(sweep), "--set", "camera.rate_hz=1", "--out", str(tmp_path / "o")
    )
    assert err.startswith("error: --set, in run p001-s0000-pointmass-nmpc of campaign 'short': ")
    assert "expected duration_s of at least one control step" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.cli
def test_validate_refuses_an_out_whose_campaign_folder_holds_files_it_did_not_write(tmp_path, capsys):
    """validate replaces only its own previous output of the same campaign: a note in
    DIR/campaign, or another campaign there, is refused before anything runs, and kept."""
    sweep = tmp_path / "tiny.toml"
    sweep.write_text(SWEEP.format(name="tiny", scenario="paper"))
    notes = tmp_path / "o" / "campaign" / "important-notes.txt"
    notes.parent.mkdir(parents=True)
    notes.write_text("precious\n")
    err = refused(capsys, "--quick", "--sweep", str(sweep), "--out", str(tmp_path / "o"))
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"--out {tmp_path / 'o'}: {notes.parent}: holds files that are not a previous output" in err
    assert notes.read_text() == "precious\n" and sorted((tmp_path / "o").iterdir()) == [notes.parent]


@pytest.mark.cli
def test_validate_refuses_a_scenario_setting_before_anything_flies(tmp_path, capsys):
    err = refused(capsys, "--quick", "--set", "duration_s=-1", "--out", str(tmp_path / "o"))
    assert err.startswith("error: --set") and err.count("\n") == 1 and not (tmp_path / "o").exists()


@pytest.mark.campaign
@pytest.mark.slow
def test_verdict_json_and_the_validation_report_hold_the_verdict_as_printed(blind_headwind):
    """The dossier after a real validate: verdict.json's verdict is the printed line, its counts
    the verdict's, and the validation report's title block carries the line."""
    import html
    import re

    out = blind_headwind.out
    record = json.loads((out / "verdict.json").read_text())
    printed = next(line for line in blind_headwind.lines if line.startswith("VERDICT:"))
    assert record["verdict"] == printed and record["law"] == "nmpc" and record["ready"] is False
    failed, judged = map(int, re.search(r"(\d+) of (\d+) runs fail", printed).groups())
    assert (record["counts"]["nmpc"]["failed"], record["counts"]["nmpc"]["judged"]) == (failed, judged)
    page = (out / "report" / "validation.html").read_text()
    header = page[page.index("<header>") : page.index("</header>")]
    assert html.escape(printed) in header
    assert (out / "report" / "validation.pdf").is_file()
    assert f"report: {out / 'report' / 'validation.html'} (and validation.pdf)" in blind_headwind.lines


@pytest.mark.campaign
def test_the_scenario_runs_fly_in_parallel_and_give_what_one_process_gives(tmp_path, monkeypatch):
    """Two scenarios on the point-mass, both laws, with no campaign or envelope: the runs fly on
    two processes and come back in the plan's order, the summaries (timing aside) and the
    verdict the same as on one core."""
    import harness.validation.plan as validation

    plan = lambda out: validation.ValidationPlan(
        ("paper", "head-on"), out, plants=("pointmass",), rendered_camera=False
    )

    def judged(result):
        keep = lambda s: s.model_dump(exclude={"wall_time_s", "realtime_factor", "solver"})
        return [(r.scenario, r.plant, {k: keep(v) for k, v in r.summaries.items()}) for r in result.runs]

    monkeypatch.setattr(validation.os, "cpu_count", lambda: 2)
    parallel = validation.run_validation(plan(tmp_path / "p"))
    monkeypatch.setattr(validation.os, "cpu_count", lambda: 1)
    serial = validation.run_validation(plan(tmp_path / "s"))
    assert [(r.scenario, r.plant) for r in parallel.runs] == [
        ("paper", "pointmass"),
        ("head-on", "pointmass"),
    ]
    assert judged(parallel) == judged(serial)
    assert parallel.verdict.lines == serial.verdict.lines and parallel.exit_status == serial.exit_status
