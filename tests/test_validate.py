"""`harness validate`: its exit status and its last lines follow the law under
validation in every run, its campaign included (issue 10)."""

import pytest

SWEEP = """
name = "{name}"
scenario = "{scenario}"
plants = ["pointmass"]
controllers = ["nmpc", "pid"]
[grid]
"duration_s" = [200.0]
"""


def validate(harness_cli, tmp_path, scenario, *extra):
    sweep = tmp_path / f"{scenario}.toml"
    sweep.write_text(SWEEP.format(name=f"v-{scenario}", scenario=scenario))
    proc = harness_cli("validate", "--quick", "--sweep", str(sweep), "--out", str(tmp_path / "o"), *extra)
    return proc.returncode, proc.stdout.strip().splitlines()


@pytest.mark.campaign
@pytest.mark.slow
def test_validate_judges_a_variant_in_every_run_and_names_it(harness_cli, tmp_path):
    """`--set` makes the law under validation a variant: every scenario run and every campaign
    run flies it (the campaign's repeat commands say so), and the verdict names it."""
    import csv
    import json

    settings = ("--set", "nmpc.threat=collision-course", "--set", "nmpc.los_reference=terminal")
    code, lines = validate(harness_cli, tmp_path, "paper", *settings)
    assert code == 0, "\n".join(lines)
    assert lines[-1].startswith(
        "VERDICT: NMPC with nmpc.threat=collision-course, nmpc.los_reference=terminal READY"
    )
    assert "paper on jsbsim" in lines[-1] and "campaign 'v-paper'" in lines[-1]
    assert "paper-rendered on jsbsim" in lines[-1]  # the camera in the loop is judged too
    assert any(line.startswith("paper on JSBSim, rendered camera against geometric") for line in lines)
    out = tmp_path / "o"
    flown = json.loads((out / "paper" / "jsbsim-nmpc" / "scenario.json").read_text())["nmpc"]
    assert (flown["threat"], flown["los_reference"]) == ("collision-course", "terminal")
    rows = list(csv.DictReader((out / "campaign" / "summary.csv").read_text().splitlines()))
    assert rows and all(r["nmpc.los_reference"] == "terminal" for r in rows)
    assert all("--set 'nmpc.threat=\"collision-course\"'" in r["command"] for r in rows)


@pytest.mark.cli
def test_validate_refuses_a_setting_the_campaign_varies(harness_cli, tmp_path):
    proc = harness_cli("validate", "--set", "wind.speed_mps=1", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "varies this key" in proc.stderr and not (tmp_path / "o").exists()


@pytest.mark.cli
def test_validate_refuses_a_setting_no_plant_of_its_campaign_reads(harness_cli, tmp_path):
    proc = harness_cli(
        "validate", "--set", "pointmass.substeps=8", "--out", str(tmp_path / "o")
    )  # a JSBSim campaign
    assert proc.returncode == 2 and not (tmp_path / "o").exists()
    assert (
        "--set, campaign 'paper-robustness': key 'pointmass.substeps': only the pointmass plant"
        in proc.stderr
    )


@pytest.mark.campaign
@pytest.mark.slow
def test_validate_judges_the_campaign_it_flew_and_explains_each_failure(harness_cli, tmp_path):
    """One validate (each costs minutes): the blind collision in calm air, a failure the harness
    must report, not hide; and in a 10 m/s headwind at 5 m/s airspeed the point-mass is blown
    back, a failure of the wind, which the verdict says (the point-mass flies the wind)."""
    sweep = tmp_path / "blind-headwind.toml"
    sweep.write_text(
        'name = "blind-headwind"\nscenario = "blind-collision"\nplants = ["pointmass"]\n'
        'controllers = ["nmpc"]\n[grid]\n"wind.speed_mps" = [0.0, 10.0]\n"wind.direction_deg" = [0.0]\n'
    )
    proc = harness_cli("validate", "--quick", "--sweep", str(sweep), "--out", str(tmp_path / "o"))
    lines = proc.stdout.strip().splitlines()
    assert proc.returncode == 1, "\n".join(lines)
    verdict = next(i for i, line in enumerate(lines) if line.startswith("VERDICT"))
    assert lines[verdict].startswith("VERDICT: NMPC NOT READY: 2 of 5 runs fail a requirement"), lines[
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


@pytest.mark.cli
@pytest.mark.parametrize(
    "varied, setting",
    [("uav.position_m.1", "uav.position_m=[-600.0,-40.0,70.0]"), ("uav.position_m", "uav.position_m.1=60.0")],
)
def test_validate_refuses_a_setting_over_a_part_or_a_whole_of_a_varied_key(
    harness_cli, tmp_path, varied, setting
):
    """A parent key set after a varied child (or a child over a varied parent) would cancel the
    variation, every run flying the same value: refused like the varied key itself."""
    values = "[-40.0, 60.0]" if varied.endswith(".1") else "[[-600.0, -40.0, 70.0], [-600.0, 60.0, 70.0]]"
    sweep = tmp_path / "pos.toml"
    sweep.write_text(
        f'name = "pos"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\n[grid]\n"{varied}" = {values}\n'
    )
    proc = harness_cli(
        "validate", "--quick", "--sweep", str(sweep), "--set", setting, "--out", str(tmp_path / "o")
    )
    assert proc.returncode == 2, proc.stderr
    key = setting.split("=")[0]
    assert proc.stderr == f"error: --set {key}: the campaign 'pos' varies {varied}; set it in a sweep file\n"
    assert not (tmp_path / "o").exists()


@pytest.mark.cli
def test_validate_checks_every_campaign_run_with_the_settings_before_anything_flies(harness_cli, tmp_path):
    """A setting valid for the scenarios but not with a campaign's values (a 0.5 s duration at a
    camera of 1 Hz) is refused up front, naming the run, not found as errored runs at the end."""
    sweep = tmp_path / "short.toml"
    sweep.write_text(SWEEP.format(name="short", scenario="paper").replace("[200.0]", "[200.0, 0.5]"))
    proc = harness_cli(
        "validate",
        "--quick",
        "--sweep",
        str(sweep),
        "--set",
        "camera.rate_hz=1",
        "--out",
        str(tmp_path / "o"),
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("error: --set, in run p001-s0000-pointmass-nmpc of campaign 'short': ")
    assert "expected duration_s of at least one control step" in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def _summary(outcome: str, passed: bool, **identity) -> dict:
    requirements = dict.fromkeys(("reached", "no_collision", "visibility", "input_bounds", "solver"), passed)
    return {"outcome": outcome, "passed": passed, "requirements": requirements, "controller": "nmpc",
            "reason": f"{outcome} here", "explanation": "", **identity}  # fmt: skip


@pytest.mark.unit
def test_runs_that_errored_make_the_verdict_inconclusive_and_blame_no_requirement():
    from harness.verdict.readiness import readiness

    campaign = {"name": "c", "sweep": {"grid": {"wind.speed_mps": [1.0]}, "random": {}}}
    hung = [_summary("error", False, point=0, plant="pointmass", run_id=f"r{i}", values={"wind.speed_mps": 1.0})
            for i in range(2)]  # fmt: skip
    verdict = readiness("nmpc", {"paper on pointmass": _summary("reached", True)}, campaign, hung)
    assert not verdict.ready and verdict.inconclusive
    assert verdict.lines[0].startswith("VERDICT: NMPC NOT READY (inconclusive): 2 of 3 runs errored (harness")
    text = "\n".join(verdict.lines)
    assert "collision avoidance" not in text and "fails" not in text
    assert "r0: error here" in text
    collided = _summary(
        "collision", False, point=0, plant="pointmass", run_id="c0", values={"wind.speed_mps": 1.0}
    )
    verdict = readiness(
        "nmpc", {"paper on pointmass": _summary("reached", True)}, campaign, [*hung, collided]
    )
    assert not verdict.ready and not verdict.inconclusive
    assert verdict.lines[0] == (
        "VERDICT: NMPC NOT READY: 1 of 2 runs fail a requirement (and 2 runs errored: harness errors, not the law's)."
    )
    assert "1 of 1 runs fail collision avoidance" in verdict.lines[1]


@pytest.mark.cli
def test_validate_refuses_an_out_whose_campaign_folder_holds_files_it_did_not_write(harness_cli, tmp_path):
    """validate replaces only its own previous output of the same campaign: a note in
    DIR/campaign, or another campaign there, is refused before anything runs, and kept."""
    sweep = tmp_path / "tiny.toml"
    sweep.write_text(SWEEP.format(name="tiny", scenario="paper"))
    notes = tmp_path / "o" / "campaign" / "important-notes.txt"
    notes.parent.mkdir(parents=True)
    notes.write_text("precious\n")
    proc = harness_cli("validate", "--quick", "--sweep", str(sweep), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert (
        f"--out {tmp_path / 'o'}: {notes.parent}: holds files that are not a previous output" in proc.stderr
    )
    assert notes.read_text() == "precious\n" and sorted((tmp_path / "o").iterdir()) == [notes.parent]
