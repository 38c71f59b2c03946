"""Verdicts: margins against constructed geometry, their signs against the
requirements over runs of every kind, explanations that name the cause,
independent random streams, the mission's bounds."""

import csv
import math
import re

import numpy as np
import pytest

from harness.config.scenario import load_scenario
from harness.perception import GeometricPerception, World
from harness.sim.closed_loop import run
from harness.sim.random_streams import STREAMS, stream
from harness.verdict.margins import (
    input_margin_mps2,
    no_collision_margins,
    reached_margin_m,
    segment_distances,
    visibility_margin_deg,
)
from harness.verdict.requirements import BY_MARGIN, overall
from harness.verdict.summary import SummaryError, read_summary

# -- margins on constructed traces --------------------------------------------------------


@pytest.mark.unit
def test_closest_approach_between_ticks():
    # the UAV passes 3 m from a static obstacle half-way between two ticks 20 m apart
    uav = np.array([[-10.0, 3.0, 0.0], [10.0, 3.0, 0.0]])
    obstacle = np.zeros((2, 3))
    assert segment_distances(uav, obstacle) == pytest.approx([3.0])
    assert no_collision_margins(uav, {"o": obstacle}, {"o": 5.0}) == {"o": pytest.approx(-2.0)}
    # both moving: head-on along x, offset 4 m in z, crossing at t = 0.25 of the interval
    a = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    b = np.array([[10.0, 0.0, 4.0], [-30.0, 0.0, 4.0]])
    assert segment_distances(a, b) == pytest.approx([4.0])
    assert no_collision_margins(a, {"b": b}, {"b": 1.0})["b"] == pytest.approx(3.0)


class _Held:
    """A law that holds one input: the path it flies is known without the harness."""

    name = "held"

    def __init__(self, u):
        self.u = np.asarray(u, float)

    def initial_memory(self):
        return ()

    def solve(self, vehicle, scene, memory):
        from controllers.types import ControlResult

        return ControlResult(self.u, self.u, False, "ok", 0.0, memory=memory)


TURN = (9.81, 0.2)  # level (g), at the box's turn limit: a 125 m radius at 5 m/s
ONE_SLOW_TICK = ("camera.rate_hz=0.05", "duration_s=20", "uav.heading_deg=90", "obstacles=[]")


def _fine_arc(scenario, steps=20000):
    """The point-mass's path over the 20 s tick under TURN, eq. (1) integrated finely."""
    from controllers.design_model import GRAVITY_MPS2, vehicle_rk4

    uav = scenario.uav
    x = np.array([uav.airspeed_mps, 0.0, math.radians(uav.heading_deg), *uav.position_m])
    path = [x[3:]]
    for _ in range(steps):
        x = vehicle_rk4(x, np.asarray(TURN), GRAVITY_MPS2, 20.0 / steps, 1)
        path.append(x[3:])
    return np.array(path)


@pytest.mark.loop
def test_a_destination_on_the_tick_chord_but_off_the_flown_arc_is_not_reached():
    arc = _fine_arc(load_scenario("paper", ONE_SLOW_TICK))
    on_chord = (arc[0] + arc[-1]) / 2
    true_closest = float(np.linalg.norm(arc - on_chord, axis=1).min())
    assert true_closest > 9.0  # the arc bulges 9.9 m from its chord: 0 m on the chord, not reached
    sets = (*ONE_SLOW_TICK, f"destination.position_m={on_chord.tolist()}", "destination.arrival_radius_m=5")
    s = run(load_scenario("paper", sets), "pointmass", _Held(TURN)).summary
    assert s.outcome == "timeout" and not s.requirements.reached
    assert s.robustness.reached_m == pytest.approx(5.0 - true_closest, abs=1e-3)


@pytest.mark.loop
def test_an_obstacle_on_the_flown_arc_but_off_the_tick_chord_is_hit():
    arc = _fine_arc(load_scenario("paper", ONE_SLOW_TICK))
    mid_arc = arc[len(arc) // 2]  # 9.9 m from the chord: an obstacle of radius 5 there is missed by it
    obstacle = f'obstacles=[{{name = "mid", position_m = {mid_arc.tolist()}, radius_m = 5.0}}]'
    s = run(load_scenario("paper", (*ONE_SLOW_TICK, obstacle)), "pointmass", _Held(TURN)).summary
    assert s.outcome == "collision" and not s.requirements.no_collision
    assert s.robustness.no_collision_m == pytest.approx(-5.0, abs=1e-3)  # through its centre


@pytest.mark.unit
def test_visibility_margin_counts_out_of_view_and_behind():
    lat = np.array([1.0, -9.0, 40.0, 170.0])
    lon = np.array([2.0, 3.0, 0.0, 0.0])
    judged = np.array([True, True, False, False])
    assert visibility_margin_deg(lat, lon, judged, 15.0) == pytest.approx(6.0)
    judged[2] = True  # 40 deg off: outside the 24.7 deg image, 25 deg past the bound
    assert visibility_margin_deg(lat, lon, judged, 15.0) == pytest.approx(-25.0)
    judged[3] = True  # behind the camera
    assert visibility_margin_deg(lat, lon, judged, 15.0) == pytest.approx(-155.0)
    assert visibility_margin_deg(lat, lon, np.zeros(4, bool), 15.0) == 15.0


@pytest.mark.unit
def test_reached_margin_is_the_final_track_on_arrival():
    dest = (0.0, 0.0, 0.0)
    # flying along y = 4 towards x = 0: closest approach 4 m, reached with a 6 m margin
    uav = np.array([[-20.0, 4.0, 0.0], [-9.0, 4.0, 0.0]])
    assert reached_margin_m(uav, dest, 10.0, arrived=True) == pytest.approx(6.0)
    # the same samples, not an arrival (the run ended otherwise): the samples alone judge
    assert reached_margin_m(uav, dest, 10.0, arrived=False) == pytest.approx(10.0 - math.hypot(9.0, 4.0))
    # a miss: passes 17 m abeam
    miss = np.array([[-50.0, 17.0, 0.0], [50.0, 17.0, 0.0]])
    assert reached_margin_m(miss, dest, 10.0, arrived=False) == pytest.approx(-7.0)


@pytest.mark.unit
def test_input_margin_against_the_box():
    box = (9.61, 10.1, 0.2)
    assert input_margin_mps2([9.8, 9.9], [0.05, -0.1], box) == pytest.approx(0.1)
    assert input_margin_mps2([9.61, 9.9], [0.0, 0.0], box) == 0.0  # on the edge
    assert input_margin_mps2([9.61 - 1e-12], [0.0], box) == 0.0  # clipped: within rounding
    assert input_margin_mps2([9.8], [0.25], box) == pytest.approx(-0.05)
    assert input_margin_mps2([10.3], [0.0], box) == pytest.approx(-0.2)


@pytest.mark.unit
def test_overall_scales_and_choices():
    m = {"no_collision_m": 7.0, "visibility_deg": 9.0, "reached_m": 8.0, "input_bounds_mps2": 0.0}
    assert overall(m) == pytest.approx(min(7 / 10, 9 / 15, 8 / 10))
    assert BY_MARGIN["visibility_deg"].scale == 15.0
    assert overall({**m, "input_bounds_mps2": -0.05}) == pytest.approx(-0.5)
    assert overall({**m, "no_collision_m": None}) == pytest.approx(0.6)
    assert overall({**m, "reached_m": -3.0}) == pytest.approx(-0.3)


# -- signs over runs of every kind ---------------------------------------------------------

MARGIN_OF = {
    "no_collision": "no_collision_m",
    "visibility": "visibility_deg",
    "reached": "reached_m",
    "input_bounds": "input_bounds_mps2",
}


def _assert_signs_agree(requirements: dict, margins: dict):
    for req, key in MARGIN_OF.items():
        assert (float(margins[key]) >= 0.0) == requirements[req], (req, margins[key])
    assert (float(margins["overall"]) >= 0.0) == all(requirements[r] for r in MARGIN_OF)


CAMPAIGN = """
name = "kinds"
scenario = "paper"
plants = ["pointmass"]
controllers = ["nmpc"]
[grid]
"requirements.visibility_deg" = [15.0, 3.0]
"requirements.u_psi_max_mps2" = [0.2, 0.1]
"duration_s" = [200.0, 30.0]
"""


@pytest.fixture(scope="module")
def kinds_campaign(harness_cli, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("kinds")
    (tmp / "kinds.toml").write_text(CAMPAIGN)
    proc = harness_cli("batch", tmp / "kinds.toml", "--out", tmp / "out", timeout=600)
    assert proc.returncode == 1, proc.stderr  # some runs fail: exit 1
    with open(tmp / "out" / "summary.csv", newline="") as fh:
        return tmp / "out", list(csv.DictReader(fh))


@pytest.mark.campaign
def test_campaign_margins_agree_with_requirements(kinds_campaign):
    out, rows = kinds_campaign
    assert len(rows) == 8
    failures = set()
    for r in rows:
        requirements = {k: r[f"req_{k}"] == "True" for k in MARGIN_OF}
        _assert_signs_agree(requirements, r)
        failures |= {k for k, ok in requirements.items() if not ok}
        assert (r["passed"] == "True") == all(requirements.values())
        assert (r["explanation"] != "") == (r["passed"] != "True")
        s = read_summary(out / "runs" / r["run_id"] / "summary.json")
        assert s.robustness.overall == pytest.approx(float(r["overall"]))
    assert failures == {"visibility", "input_bounds", "reached"}


@pytest.mark.campaign
def test_campaign_files_read_as_models_write_back_byte_identical(kinds_campaign):
    """summary.csv rebuilt from the runs' summary.json read as RunSummary, and campaign.json
    read as CampaignRecord and dumped, are the bytes the campaign wrote."""
    import json

    from harness.campaign.batch import summary_csv_text, sweep_keys
    from harness.campaign.records import CampaignRecord
    from harness.campaign.rundirs import finished_runs

    out, _ = kinds_campaign
    written = (out / "campaign.json").read_bytes()
    campaign = CampaignRecord.model_validate_json(written)
    assert (json.dumps(campaign.model_dump(mode="json"), indent=2) + "\n").encode() == written
    keys = sweep_keys(campaign.sweep.model_dump(mode="json"))
    assert summary_csv_text(finished_runs(out), keys).encode() == (out / "summary.csv").read_bytes()


@pytest.mark.campaign
def test_mission_bounds_not_the_controllers(kinds_campaign):
    """The requirement reads [requirements]: the NMPC's own box is unchanged at 0.2, the
    mission's 0.1 makes its 0.18 m/s^2 turns a failure, by the margin it exceeds."""
    out, rows = kinds_campaign
    strict = [r for r in rows if float(r["requirements.u_psi_max_mps2"]) == 0.1]
    assert strict and all(r["req_input_bounds"] == "False" for r in strict)
    for r in strict:
        turn = read_summary(out / "runs" / r["run_id"] / "summary.json").inputs.u_psi_max_abs
        assert 0.1 < turn <= 0.2 + 1e-9  # past the mission's box, within the NMPC's own
        assert float(r["input_bounds_mps2"]) == pytest.approx(0.1 - turn, abs=1e-12)  # judged on 0.1
        assert "outside the mission's box" in r["explanation"]


@pytest.mark.loop
def test_sweeping_the_controllers_limit_does_not_move_the_bar():
    loose = load_scenario("heading-off", ("nmpc.u_psi_max_mps2=0.4", "duration_s=30"))
    s = run(loose, "pointmass", "nmpc").summary
    assert s.inputs.u_psi_max_abs > 0.2  # the law used its wider box ...
    assert not s.requirements.input_bounds  # ... which the mission does not allow
    assert s.robustness.input_bounds_mps2 == pytest.approx(0.2 - s.inputs.u_psi_max_abs)


@pytest.mark.loop
def test_collision_margin_and_explanation():
    sc = load_scenario("blind-collision")
    s = run(sc, "pointmass", "nmpc").summary
    assert s.outcome == "collision"
    _assert_signs_agree(s.requirements.model_dump(), s.robustness.model_dump())
    name = min(s.robustness.no_collision_by_obstacle_m, key=s.robustness.no_collision_by_obstacle_m.get)
    assert s.robustness.no_collision_m < 0 and f"'{name}'" in s.explanation


@pytest.mark.loop
@pytest.mark.slow
def test_diverged_run_is_explained():
    sc = load_scenario("paper", ("uav.heading_deg=20", "aircraft.max_bank_deg=1", "duration_s=30"))
    s = run(sc, "jsbsim", "nmpc").summary
    assert s.outcome == "diverged"
    _assert_signs_agree(s.requirements.model_dump(), s.robustness.model_dump())
    assert s.explanation.startswith("It left the flight envelope (upset")
    assert "s before: bank up to" in s.explanation


# -- explanations of the findings ----------------------------------------------------------


@pytest.mark.loop
@pytest.mark.slow
@pytest.mark.parametrize(
    ("wind", "expected"),
    [
        ((1.0, 180.0), ("hit 'moving'", "outside the 20 deg gate", "near-constant bearing")),
        (
            (2.0, 135.0),
            ("passed 17", "crab angle of 2", "lost the destination from view", "a crosswind of 1.9 m/s"),
        ),
        (
            (2.5, 0.0),
            ("too slow to arrive in time", "closing at", "no law could have arrived", "not the guidance"),
        ),
    ],
)
def test_explanations_name_the_cause(flown_run, wind, expected):
    s = flown_run(
        "paper", "jsbsim", "nmpc", f"wind.speed_mps={wind[0]}", f"wind.direction_deg={wind[1]}"
    ).summary
    assert not s.passed
    _assert_signs_agree(s.requirements.model_dump(), s.robustness.model_dump())
    for phrase in expected:
        assert phrase in s.explanation, s.explanation
    assert 1 <= len(re.findall(r"\.\s+[A-Z]", s.explanation)) + 1 <= 3


@pytest.mark.unit
def test_wind_or_guidance_from_the_wind_triangle():
    """A timeout is the wind's when no straight flight could arrive, the guidance's when one could."""
    from types import SimpleNamespace

    from harness.verdict.explain import _time_needed

    start = np.array([[-600.0, 0.0, 100.0], [-300.0, 300.0, 100.0], [0.0, 0.0, 100.0]])
    truth = SimpleNamespace(uav_ned_m=start)
    headwind = load_scenario("paper", ("wind.speed_mps=2.5", "wind.direction_deg=0", "duration_s=200"))
    # 5 m/s airspeed into 2.5 m/s: 2.5 m/s over ground, 500 m in 200 s of the 600 m needed
    assert _time_needed(truth, headwind).startswith(
        "no law could have arrived: a straight flight from the start makes 2.5 m/s"
    )
    longer = load_scenario("paper", ("wind.speed_mps=2.5", "wind.direction_deg=0", "duration_s=260"))
    text = _time_needed(truth, longer)
    assert "would have arrived at t = 240 s" in text and "it flew 849 m over ground" in text


@pytest.mark.loop
def test_a_point_mass_timeout_in_a_wind_stronger_than_the_airspeed_is_the_winds():
    sc = load_scenario("paper", ("wind.speed_mps=10", "wind.direction_deg=0", "duration_s=10"))
    s = run(sc, "pointmass", "nmpc").summary
    assert s.outcome == "timeout" and s.explanation.startswith(
        "It never came closer to the destination than at the start (602 m), in a 10 m/s wind from 0 deg; "
        "it was 652 m away"  # blown back 5 m/s for 10 s
    )
    assert "No law could have arrived: a straight flight from the start makes 0.0 m/s" in s.explanation


@pytest.mark.unit
def test_turbulence_is_named_only_where_the_plant_flies_it():
    from harness.verdict.explain import _wind
    from harness.verdict.summary import error_summary

    sc = load_scenario("paper", ("wind.speed_mps=2", 'wind.turbulence="milspec"'))
    on = {plant: error_summary("paper", plant, "nmpc", 0, "", 0.0) for plant in ("jsbsim", "pointmass")}
    assert _wind(on["jsbsim"], sc) == "in a 2 m/s wind from 0 deg with milspec turbulence"
    assert _wind(on["pointmass"], sc) == "in a 2 m/s wind from 0 deg"


@pytest.mark.unit
def test_crosswind_limits_from_the_wind_triangle():
    from harness.verdict.wind import (
        along_and_cross,
        crosswind_limit_mps,
        ground_speed_along_mps,
        wind_to_ned,
    )

    # the crab that holds a track in that crosswind, asin(w / V), is the 15 deg asked for
    assert math.degrees(math.asin(crosswind_limit_mps(5.0, 15.0) / 5.0)) == pytest.approx(15.0)
    assert crosswind_limit_mps(5.0, 15.0) == pytest.approx(1.294, abs=1e-3)
    along, cross = along_and_cross(
        wind_to_ned(2.0, 90.0), np.array([1.0, 0.0])
    )  # from the east, flying north
    assert along == pytest.approx(0.0, abs=1e-12) and cross == pytest.approx(-2.0)  # blows to the west: left
    assert ground_speed_along_mps(5.0, along, cross) == pytest.approx(math.sqrt(21.0))
    assert (
        ground_speed_along_mps(5.0, 0.0, 6.0) == 0.0
    )  # stronger than the airspeed: the track cannot be held


@pytest.mark.loop
def test_summary_round_trip_and_truncation(tmp_path):
    s = run(load_scenario("paper", ("duration_s=5",)), "pointmass", "nmpc").summary
    s.write(tmp_path / "summary.json")
    assert read_summary(tmp_path / "summary.json") == s
    read_summary(tmp_path / "summary.json").write(tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == (tmp_path / "summary.json").read_bytes()
    (tmp_path / "summary.json").write_text(s.to_json()[:200])
    with pytest.raises(SummaryError, match="summary.json: not a valid run summary"):
        read_summary(tmp_path / "summary.json")


@pytest.mark.unit
@pytest.mark.parametrize("name", ["summary-timeout.json", "summary-error.json"])
def test_a_summary_written_before_the_typed_model_reads_and_writes_back_byte_identical(name, tmp_path):
    """tests/data: summary.json files written by commit 3b8d73c (requirements a dict, outcome a
    string; a campaign run's identity): typed on reading, the same bytes on writing."""
    from pathlib import Path

    from harness.verdict.summary import Outcome, Requirements

    old = Path(__file__).parent / "data" / name
    s = read_summary(old)
    assert isinstance(s.outcome, Outcome) and isinstance(s.requirements, Requirements)
    assert s.errored == (name == "summary-error.json") and s.requirements.failed() == s.failed_requirements
    s.write(tmp_path / "summary.json")
    assert (tmp_path / "summary.json").read_bytes() == old.read_bytes()


@pytest.mark.unit
def test_the_summarys_outcomes_are_the_loops():
    """One Outcome (harness/sim/outcome.py), importable where it was: the loop's and the summary's."""
    from harness.sim.closed_loop import Outcome as LoopOutcome
    from harness.sim.outcome import Outcome
    from harness.verdict.summary import Outcome as SummaryOutcome

    assert LoopOutcome is Outcome is SummaryOutcome


# -- random streams ------------------------------------------------------------------------


def _ranges(scenario, ticks=40):
    """Range measurements of every obstacle over a straight flight, through the perception."""
    from harness.plants.pointmass import PointMassPlant

    plant, perception = PointMassPlant(scenario), GeometricPerception(scenario)
    state, out = plant.reset(), []
    for _ in range(ticks):
        world = World(state.time_s, np.zeros(3), {o.name: o.position_m for o in scenario.obstacles})
        perception.perceive(state, world)
        out.append(perception.range_rng.bit_generator.state["state"]["state"])
        state = plant.step((9.81, 0.0), 0.05)
    return out, perception


@pytest.mark.unit
def test_switching_one_noise_source_leaves_the_others_unchanged():
    base = ("sensors.range_noise_m=2.0", "camera.drop_rate=0.3", "uav.position_m=[-500.0, -40.0, 75.0]")
    quiet = load_scenario("paper", base)
    noisy = load_scenario("paper", (*base, "camera.pixel_noise_px=1.5"))
    ranges_quiet, pq = _ranges(quiet)
    ranges_noisy, pn = _ranges(noisy)
    assert ranges_quiet == ranges_noisy  # the range stream drew the same numbers
    assert pq.frames.rng.random() == pn.frames.rng.random()  # so did the frame drops
    assert pq.pixel_rng.random() != pn.pixel_rng.random()  # only the pixel stream moved on
    # and the measured ranges themselves are the same with and without pixel noise
    cam_q, cam_n = pq.camera, pn.camera
    p, axes = np.array([100.0, 5.0, -3.0]), np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    a = cam_q.observe("o", axes, np.zeros(3), p, stream(7, "pixel_noise"), stream(7, "range_noise"))
    b = cam_n.observe("o", axes, np.zeros(3), p, stream(7, "pixel_noise"), stream(7, "range_noise"))
    assert a.range_m == b.range_m and a.u_px != b.u_px


@pytest.mark.unit
def test_a_new_stream_leaves_every_existing_streams_draws_unchanged(monkeypatch):
    """What the run's seed promises: a source's draws depend on the seed and its own name only,
    so adding a noise source (appended) keeps every recorded run's other draws; distinct
    sources and distinct seeds draw differently; JSBSim's seed is a 31-bit integer."""
    import harness.sim.random_streams as streams

    before = {name: stream(11, name).random(4) for name in STREAMS}
    monkeypatch.setattr(streams, "STREAMS", (*STREAMS, "a_new_source"))
    for name in STREAMS:
        np.testing.assert_array_equal(streams.stream(11, name).random(4), before[name])
    first = [v[0] for v in before.values()]
    assert len(set(first)) == len(first)  # no two sources share draws
    assert all(stream(12, name).random() != before[name][0] for name in STREAMS)
    seeds = {streams.stream_seed(s, "turbulence") for s in range(50)}
    assert len(seeds) == 50 and all(0 <= s < 2**31 for s in seeds)


@pytest.mark.campaign
def test_campaign_report_shows_margins_and_names_unreadable_runs(kinds_campaign, tmp_path):
    import shutil

    from harness.report import build_report

    out, rows = kinds_campaign
    copy = tmp_path / "campaign"
    shutil.copytree(out, copy)
    broken = rows[0]["run_id"]
    summary = copy / "runs" / broken / "summary.json"
    summary.write_text(summary.read_text()[:100])
    html_path, _ = build_report(copy, tmp_path / "report")
    html = html_path.read_text()
    assert "Robustness margins" in html and "runs below 0" in html
    assert "hold no readable summary.json and are left out" in html and broken in html
    failed = next(r for r in rows if r["passed"] != "True" and r["run_id"] != broken)
    assert failed["explanation"].split(". ")[0].replace("'", "&#x27;") in html


@pytest.mark.unit
@pytest.mark.parametrize("law", ["nmpc", "pid"])
def test_readiness_of_the_committed_campaign_counts_what_its_table_says(law):
    """tests/data/campaign-laws (make_fixtures.py, `harness batch`): the verdict read from the
    run folders counts the failures and the errored runs summary.csv lists for the law, apart,
    and names the failures' grid points; the other law's runs do not count."""
    from pathlib import Path

    from harness.campaign.records import read_campaign
    from harness.campaign.rundirs import finished_runs
    from harness.verdict.readiness import readiness

    folder = Path(__file__).parent / "data" / "campaign-laws"
    with open(folder / "summary.csv", newline="") as fh:
        table = [r for r in csv.DictReader(fh) if r["controller"] == law]
    errored = [r for r in table if r["outcome"] == "error"]
    failing = [r for r in table if r["passed"] == "False" and r["outcome"] != "error"]
    assert 0 < len(failing) < len(table)  # the fixture holds runs that pass and runs that fail
    campaign = read_campaign(folder / "campaign.json")
    verdict = readiness(law, {}, campaign, list(finished_runs(folder).values()))
    assert not verdict.ready and not verdict.inconclusive
    counted = f"VERDICT: {law.upper()} NOT READY: {len(failing)} of {len(table) - len(errored)} runs fail"
    assert verdict.lines[0].startswith(counted)
    assert (f"(and {len(errored)} runs errored" in verdict.lines[0]) == bool(errored)
    for r in failing:
        point = (
            f"scenario = {r['scenario']}, uav.airspeed_mps = {float(r['uav.airspeed_mps']):g} on {r['plant']}"
        )
        assert any(line.strip().startswith(point) for line in verdict.lines), point
