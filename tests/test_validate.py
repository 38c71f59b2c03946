"""`harness validate`: its exit status and its last lines follow the law under
validation in every run, its campaign included (issue 10)."""

import subprocess
import sys

import pytest

SWEEP = """
name = "{name}"
scenario = "{scenario}"
plants = ["pointmass"]
controllers = ["nmpc", "pid"]
[grid]
"duration_s" = [200.0]
"""


def harness_validate(*args):
    return subprocess.run(
        [sys.executable, "-m", "harness", "validate", *args],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )


def validate(tmp_path, scenario, *extra):
    sweep = tmp_path / f"{scenario}.toml"
    sweep.write_text(SWEEP.format(name=f"v-{scenario}", scenario=scenario))
    proc = harness_validate("--quick", "--sweep", str(sweep), "--out", str(tmp_path / "o"), *extra)
    return proc.returncode, proc.stdout.strip().splitlines()


@pytest.mark.slow
def test_validate_fails_when_its_campaign_fails(tmp_path):
    code, lines = validate(tmp_path, "blind-collision")
    verdict = next(i for i, line in enumerate(lines) if line.startswith("VERDICT"))
    assert code == 1, "\n".join(lines)
    assert lines[verdict].startswith("VERDICT: NMPC NOT READY: 1 of 4 runs fail a requirement")
    assert (
        "1 of 1 runs fail collision avoidance, reaching the destination (1 collision)" in lines[verdict + 1]
    )
    assert "It hit '" in lines[verdict + 1]  # the explanation travels with it
    assert verdict >= len(lines) - 3  # the verdict is the end of the output


@pytest.mark.slow
def test_validate_passes_when_every_nmpc_run_passes(tmp_path):
    code, lines = validate(tmp_path, "paper")
    assert code == 0, "\n".join(lines)
    assert lines[-1].startswith("VERDICT: NMPC READY within the conditions tested")
    assert "paper on jsbsim" in lines[-1] and "campaign 'v-paper'" in lines[-1]
    assert "paper-rendered on jsbsim" in lines[-1]  # the camera in the loop is judged too
    assert any(line.startswith("paper on JSBSim, rendered camera against geometric") for line in lines)


@pytest.mark.slow
def test_validate_judges_a_variant_in_every_run_and_names_it(tmp_path):
    """`--set` makes the law under validation a variant: every scenario run and every campaign
    run flies it (the campaign's repeat commands say so), and the verdict names it."""
    import csv
    import json

    settings = ("--set", "nmpc.threat=collision-course", "--set", "nmpc.los_reference=terminal")
    code, lines = validate(tmp_path, "paper", *settings)
    assert code == 0, "\n".join(lines)
    assert lines[-1].startswith(
        "VERDICT: NMPC with nmpc.threat=collision-course, nmpc.los_reference=terminal READY"
    )
    out = tmp_path / "o"
    flown = json.loads((out / "paper" / "jsbsim-nmpc" / "scenario.json").read_text())["nmpc"]
    assert (flown["threat"], flown["los_reference"]) == ("collision-course", "terminal")
    rows = list(csv.DictReader((out / "campaign" / "summary.csv").read_text().splitlines()))
    assert rows and all(r["nmpc.los_reference"] == "terminal" for r in rows)
    assert all("--set 'nmpc.threat=\"collision-course\"'" in r["command"] for r in rows)


def test_validate_refuses_a_setting_the_campaign_varies(tmp_path):
    proc = harness_validate("--set", "wind.speed_mps=1", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "varies this key" in proc.stderr and not (tmp_path / "o").exists()


def test_validate_refuses_a_setting_no_plant_of_its_campaign_reads(tmp_path):
    proc = harness_validate("--set", "pointmass.substeps=8", "--out", str(tmp_path / "o"))  # a JSBSim campaign
    assert proc.returncode == 2 and not (tmp_path / "o").exists()
    assert "--set, campaign 'paper-robustness': key 'pointmass.substeps': only the pointmass plant" in proc.stderr


@pytest.mark.slow
def test_validate_judges_the_wind_its_point_mass_campaign_flew(tmp_path):
    """A 10 m/s headwind at 5 m/s airspeed: the point-mass is blown back, and the verdict says so."""
    sweep = tmp_path / "headwind.toml"
    sweep.write_text(
        'name = "headwind"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\n'
        '[grid]\n"wind.speed_mps" = [10.0]\n"wind.direction_deg" = [0.0]\n'
    )
    proc = harness_validate("--quick", "--sweep", str(sweep), "--out", str(tmp_path / "o"))
    lines = proc.stdout.strip().splitlines()
    assert proc.returncode == 1, "\n".join(lines)
    verdict = next(i for i, line in enumerate(lines) if line.startswith("VERDICT"))
    assert lines[verdict].startswith("VERDICT: NMPC NOT READY: 1 of 4 runs fail a requirement")
    assert "wind.speed_mps = 10, wind.direction_deg = 0 on pointmass: 1 of 1 runs fail" in lines[verdict + 1]
    assert "No law could have arrived" in lines[verdict + 1]
