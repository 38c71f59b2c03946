"""Scenario files: defaults are the paper's (docs/reference/scenario-keys.md), bad input exits 2
with one message that names the file and the key."""

import pytest

from harness.config.scenario import ScenarioError, builtin_names, load_scenario


@pytest.mark.unit
def test_paper_defaults_match_the_contract():
    s = load_scenario("paper")
    assert s.name == "paper" and s.duration_s == 200.0 and s.seed == 0
    assert (s.home.lat_deg, s.home.lon_deg, s.home.alt_msl_m) == (37.4599, 126.9519, 300.0)
    assert s.uav.position_m == (-600.0, -40.0, 70.0) and s.uav.airspeed_mps == 5.0
    assert (s.uav.heading_deg, s.uav.flight_path_deg) == (0.0, 0.0)
    assert s.destination.position_m == (0.0, 0.0, 100.0)
    assert (s.destination.arrival_radius_m, s.destination.terminal_range_m) == (10.0, 50.0)
    assert [(o.name, o.position_m, o.velocity_mps, o.radius_m) for o in s.obstacles] == [
        ("static", (-450.0, -30.0, 77.0), (0.0, 0.0, 0.0), 5.0),
        ("moving", (-50.0, 225.0, 80.0), (-3.6, -4.4, 0.0), 5.0),
    ]
    assert (s.camera.focal_px, s.camera.width_px, s.camera.height_px, s.camera.rate_hz) == (
        695.0,
        640,
        480,
        20.0,
    )
    assert s.requirements.visibility_deg == 15.0
    nm = s.nmpc  # Table II
    assert (nm.horizon, nm.dt_s, nm.u_gamma_min_mps2, nm.u_gamma_max_mps2, nm.u_psi_max_mps2) == (
        20,
        0.05,
        9.61,
        10.1,
        0.2,
    )
    assert (nm.los_sat_deg, nm.los_threshold_deg, nm.depth_threshold_m, nm.gravity_mps2) == (
        10.0,
        20.0,
        200.0,
        9.81,
    )


@pytest.mark.unit
def test_file_gives_only_changes_and_obstacle_list_replaces(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        'name = "x"\n[uav]\nairspeed_mps = 6.0\n[[obstacles]]\nname = "a"\nposition_m = [1.0, 2.0, 3.0]\n'
    )
    s = load_scenario(str(f))
    assert s.uav.airspeed_mps == 6.0 and s.uav.position_m == (-600.0, -40.0, 70.0)
    assert [o.name for o in s.obstacles] == ["a"]
    f.write_text("obstacles = []\n")
    assert load_scenario(str(f)).obstacles == ()


@pytest.mark.unit
def test_types_are_strict_but_ints_fill_floats_and_arrays_fill_vectors(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("duration_s = 5\n[uav]\nposition_m = [-600, -40, 70]\n[pid]\nkp = [1, 2]\n")
    s = load_scenario(str(f), ("camera.width_px=320", "wind.speed_mps=2", "tracker.enabled=false"))
    assert s.duration_s == 5.0 and isinstance(s.duration_s, float)
    assert s.uav.position_m == (-600.0, -40.0, 70.0) and s.pid.kp == (1.0, 2.0)
    assert s.camera.width_px == 320 and s.wind.speed_mps == 2.0 and s.tracker.enabled is False
    for wrong in (
        "duration_s=true",
        'duration_s="5"',
        "tracker.enabled=yes",
        "tracker.enabled=1",
        "seed=1.0",
    ):
        with pytest.raises(ScenarioError, match="Input should be a valid"):
            load_scenario(str(f), (wrong,))


@pytest.mark.unit
def test_set_overrides_and_seed():
    s = load_scenario("paper", ("nmpc.horizon=30", "obstacles.1.radius_m=7", "name=custom"), seed=4)
    assert s.nmpc.horizon == 30 and s.obstacles[1].radius_m == 7.0 and s.name == "custom" and s.seed == 4
    with pytest.raises(ScenarioError, match="nmpc.horizn"):
        load_scenario("paper", ("nmpc.horizn=30",))
    with pytest.raises(ScenarioError, match="obstacles.5"):
        load_scenario("paper", ("obstacles.5.radius_m=1",))


@pytest.mark.unit
def test_builtins_all_load():
    for name in builtin_names():
        load_scenario(name)


BAD = {
    "unknown key": ("[uav]\nairspeed = 5.0\n", "uav.airspeed", "unknown key"),
    "wrong type": ('[camera]\nfocal_px = "wide"\n', "camera.focal_px", "number"),
    "vector length": ("[uav]\nposition_m = [1.0, 2.0]\n", "uav.position_m", "3"),
    "out of range": ("[uav]\nairspeed_mps = -5.0\n", "uav.airspeed_mps", "greater than 0"),
    "nested unknown": ("[nmpc]\nmu_bogus = 1.0\n", "nmpc.mu_bogus", "unknown key"),
    "obstacle field": ('[[obstacles]]\nname = "a"\n', "obstacles.0.position_m", "required"),
    "malformed": ("[uav\nairspeed_mps = 5\n", None, "malformed TOML"),
}


@pytest.mark.cli
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_file_exits_2_naming_file_and_key(harness_cli, tmp_path, case):
    text, key, expected = BAD[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    proc = harness_cli("run", str(f), "--out", str(out), "--no-figures")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert str(f) in lines[0] and expected in lines[0]
    if key:
        assert f"'{key}'" in lines[0]
    assert not out.exists()  # nothing half-written


@pytest.mark.cli
def test_missing_file_and_bad_set_exit_2(harness_cli, tmp_path):
    proc = harness_cli("run", str(tmp_path / "nope.toml"), "--no-figures")
    assert proc.returncode == 2 and "nope.toml" in proc.stderr and "no such file" in proc.stderr
    proc = harness_cli(
        "run", "paper", "--set", "uav.airspeed_mps=fast", "--no-figures", "--out", str(tmp_path)
    )
    assert proc.returncode == 2 and "uav.airspeed_mps" in proc.stderr and "--set" in proc.stderr
    proc = harness_cli("run", "paper", "--controller", "lqr")
    assert proc.returncode == 2 and "lqr" in proc.stderr and "Traceback" not in proc.stderr


def _nominal_position(s, time_s):
    """Where the nominal path (start to destination, straight, at the airspeed) is at time_s."""
    import numpy as np

    start, goal = np.array(s.uav.position_m), np.array(s.destination.position_m)
    length = np.linalg.norm(goal - start)
    return start + (goal - start) * min(1.0, s.uav.airspeed_mps * time_s / length)


@pytest.mark.unit
@pytest.mark.parametrize(
    "time_s, right, down, approach, speed",
    [(50.0, 0.0, 0.0, 90.0, 4.0), (30.0, 12.0, -7.0, 200.0, 2.5), (80.0, -40.0, 3.0, 315.0, 6.0)],
)
def test_an_encounter_places_the_intruder_at_its_closest_approach(time_s, right, down, approach, speed):
    import math

    import numpy as np

    from harness.sim.closed_loop import obstacle_position

    keys = {"time_s": time_s, "miss_right_m": right, "miss_down_m": down}
    keys |= {"approach_deg": approach, "speed_mps": speed}
    s = load_scenario("encounter", tuple(f"obstacles.0.encounter.{k}={v}" for k, v in keys.items()))
    o = s.obstacles[0]
    track = np.array(s.destination.position_m[:2]) - np.array(s.uav.position_m[:2])
    track /= np.linalg.norm(track)
    right_unit = np.array([-track[1], track[0], 0.0])  # NED: right of a northward track is east
    offset = np.array(obstacle_position(o, time_s)) - _nominal_position(s, time_s)
    assert np.allclose(offset, right * right_unit + [0.0, 0.0, down], atol=1e-9)
    v = np.array(o.velocity_mps)
    assert v[2] == 0.0 and math.isclose(np.linalg.norm(v), speed)
    cross = track[0] * v[1] - track[1] * v[0]  # clockwise seen from above (NED)
    course_from_track = math.degrees(math.atan2(cross, track @ v[:2])) % 360.0
    assert math.isclose(course_from_track, approach % 360.0, abs_tol=1e-9)


@pytest.mark.unit
def test_an_encounter_survives_a_dump_and_rejects_a_position_beside_it(tmp_path):
    from harness.config.scenario import Scenario

    s = load_scenario("encounter")
    data = s.model_dump(mode="json")
    assert "position_m" not in data["obstacles"][0]  # derived, so not written out
    assert Scenario.model_validate(data) == s
    f = tmp_path / "both.toml"
    f.write_text(
        '[[obstacles]]\nname = "a"\nposition_m = [0.0, 0.0, 0.0]\n'
        "[obstacles.encounter]\ntime_s = 40.0\napproach_deg = 90.0\nspeed_mps = 3.0\n"
    )
    with pytest.raises(ScenarioError, match="obstacles.0: expected an encounter or position_m, not both"):
        load_scenario(str(f))
    with pytest.raises(ScenarioError, match="obstacles.0.encounter.speed_mps"):
        load_scenario("encounter", ("obstacles.0.encounter.speed_mps=-1.0",))
