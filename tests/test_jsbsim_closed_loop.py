"""The NMPC flown on the JSBSim airframe through the autopilot."""

import json

import numpy as np
import pytest

from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run
from harness.sim.trace_schema import JSBSIM_COLUMNS, PERCEPTION_COLUMNS, columns


def assert_passes(summary):
    assert summary.outcome == "reached", summary.reason
    assert summary.passed, summary.requirements


@pytest.fixture(scope="module")
def paper_jsbsim(flown_run):
    return flown_run("paper", "jsbsim", "nmpc")


@pytest.mark.loop
def test_jsbsim_path_holds_its_steps_for_the_verdict(paper_jsbsim):
    """The truth the verdict judges: every 120 Hz JSBSim step, 6 a tick, from the start on."""
    from harness.plants.jsbsim_plant import JsbsimPlant

    plant = JsbsimPlant(load_scenario("paper"))
    try:
        start = plant.reset()
        end = plant.step((9.81, 0.1), 0.05)
    finally:
        plant.close()
    assert end.path_time_s == pytest.approx(start.time_s + np.arange(7) / 120.0)
    np.testing.assert_array_equal(end.path_ned_m[[0, -1]], [start.position_ned_m, end.position_ned_m])
    assert len(paper_jsbsim.truth.time_s) == 6 * len(paper_jsbsim.trace["t_s"]) + 1


@pytest.mark.loop
def test_paper_nmpc_on_jsbsim_calm_air(paper_jsbsim):
    assert_passes(paper_jsbsim.summary)


@pytest.mark.loop
def test_airspeed_held_within_0_3_mps_rms_in_calm_air(paper_jsbsim):
    v = paper_jsbsim.trace["airspeed_mps"]
    assert np.sqrt(np.mean((v - 5.0) ** 2)) < 0.3


@pytest.mark.loop
def test_trace_has_autopilot_columns_and_achieved_accelerations(paper_jsbsim):
    tr = paper_jsbsim.trace
    for key in JSBSIM_COLUMNS:
        assert key in tr and np.all(np.isfinite(tr[key])), key
    # every column is documented (docs/reference/trace-columns.md is generated from the schema)
    names = ("static", "moving")
    imaged = [c.format(name=name) for name in ("destination", *names) for c in PERCEPTION_COLUMNS]
    assert list(tr) == list(columns(names, tuple(JSBSIM_COLUMNS), imaged))
    # achieved over a tick against what was commanded for it
    err = tr["u_psi_ach"][1:] - tr["u_psi_cmd"][:-1]
    assert np.sqrt(np.mean(err**2)) < 0.05


@pytest.mark.loop
@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 270.0])
def test_paper_nmpc_on_jsbsim_in_1_mps_wind(direction_deg):
    sc = load_scenario("paper", ("wind.speed_mps=1.0", f"wind.direction_deg={direction_deg}"))
    assert_passes(run(sc, "jsbsim", "nmpc").summary)


@pytest.mark.loop
def test_tailwind_collision_course_is_reported_not_hidden(flown_run):
    """A 1 m/s wind from the south (a tailwind) puts the moving obstacle on a constant-bearing
    collision course about 20 deg off the nose, at the edge of eq. (26)'s gate; the paper's
    threat term barely reacts there (the same happens on the point-mass plant at 6 m/s).
    The harness must say so: outcome collision, exit status 1."""
    s = flown_run("paper", "jsbsim", "nmpc", "wind.speed_mps=1.0", "wind.direction_deg=180").summary
    assert s.outcome == "collision" and "moving" in s.reason and not s.passed


@pytest.mark.loop
@pytest.mark.parametrize("name", ["mirror", "head-on", "slalom", "heading-off"])
def test_held_out_geometries_on_jsbsim(name):
    assert_passes(run(load_scenario(name), "jsbsim", "nmpc").summary)


@pytest.mark.loop
def test_leaving_the_envelope_is_diverged_with_a_reason():
    # a pitch-unstable airframe that the autopilot, at 1 % of its gains, cannot hold
    sc = load_scenario("paper", ("aircraft.pitch_stiffness_scale=-1.5", "autopilot.gain_scale=0.01"))
    s = run(sc, "jsbsim", "nmpc").summary
    assert s.outcome == "diverged" and "envelope" in s.reason


@pytest.mark.cli
def test_cli_jsbsim_is_the_default_plant(harness_cli, tmp_path):
    proc = harness_cli("run", "paper", "--out", str(tmp_path), "--set", "duration_s=5", "--no-figures")
    assert proc.returncode == 1, proc.stderr  # 5 s: timeout, a requirement fails
    assert json.loads((tmp_path / "summary.json").read_text())["plant"] == "jsbsim"


@pytest.mark.cli
@pytest.mark.parametrize(
    "override, expected",
    [
        ("aircraft.model=nosuchplane", "no aircraft file"),
        ("uav.airspeed_mps=2.5", "outside the airframe's envelope"),
        ("uav.airspeed_mps=30", "outside the airframe's envelope"),
    ],
)
def test_bad_airframe_inputs_exit_2(harness_cli, tmp_path, override, expected):
    proc = harness_cli(
        "run", "paper", "--plant", "jsbsim", "--set", override, "--out", str(tmp_path / "o"), "--no-figures"
    )
    assert proc.returncode == 2, proc.stderr
    assert expected in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def calm_airspeed_std():
    """The airspeed's spread in the same 2 m/s wind without turbulence (manoeuvres alone)."""
    sets = ("duration_s=20", 'wind.turbulence="none"', "wind.speed_mps=2")
    return run(load_scenario("paper", sets, seed=1), "jsbsim", "nmpc").trace["airspeed_mps"].std()


@pytest.mark.loop
@pytest.mark.parametrize("kind", ["milspec", "tustin"])
def test_turbulence_is_seeded(kind, calm_airspeed_std):
    sets = ("duration_s=20", f'wind.turbulence="{kind}"', "wind.speed_mps=2")
    a, b, c = (run(load_scenario("paper", sets, seed=s), "jsbsim", "nmpc").trace for s in (1, 1, 2))
    np.testing.assert_array_equal(a["y_m"], b["y_m"])
    assert np.abs(a["y_m"] - c["y_m"]).max() > 0.1
    # it does gust: the manoeuvres alone spread the airspeed by 0.03 m/s, more than the
    # 0.02 this test asked for before; turbulence spreads it 4 to 7 times as much
    for trace in (a, c):
        assert trace["airspeed_mps"].std() > 3 * calm_airspeed_std


@pytest.mark.loop
def test_a_run_reuses_the_trim_of_its_airframe_and_flies_the_same(monkeypatch):
    import harness.plants.jsbsim_plant as plant_module

    trims, trim = [], plant_module.trim
    plant_module._trim_and_thrust.cache_clear()
    monkeypatch.setattr(plant_module, "trim", lambda *a, **k: trims.append(k) or trim(*a, **k))
    short = ("duration_s=3.0",)
    first, again = (run(load_scenario("paper", short), "jsbsim", "nmpc") for _ in range(2))
    heavier = run(load_scenario("paper", (*short, "aircraft.mass_scale=1.1")), "jsbsim", "nmpc")
    assert len(trims) == 2  # the paper's airframe once, the heavier one once
    for name in first.trace:
        if name != "solve_ms":
            np.testing.assert_array_equal(first.trace[name], again.trace[name], err_msg=name)
    assert not np.array_equal(first.trace["elevator_cmd"], heavier.trace["elevator_cmd"])
