"""The law variants beyond the paper: the collision-course threat and the flight-path LOS
reference (nmpc.threat, nmpc.los_reference), against the geometry and finite differences."""

import math

import numpy as np
import pytest
from rounding import ROUNDING_TOLERANCE_M
from test_ocp import active_problem, largest_gradient_error

from controllers.design_model import camera_axes
from controllers.nmpc import Nmpc, NmpcConfig
from controllers.ocp import TERM_NAMES, _collision_course_threat, cost_terms
from controllers.types import ImageObject, Scene, VehicleState
from harness.config.scenario import load_scenario
from harness.sim.closed_loop import run
from harness.sim.geometry import closest_approach

F = 695.0
VARIANT = NmpcConfig(threat="collision-course").ocp_params(5.0, F)


def camera_rotation(lat_deg, lon_deg):
    """A rotation from the design camera frame whose optical axis lands lat/lon deg off the
    real camera's centre (a crab and a pitch offset), row-major as VehicleState holds it."""
    a, b = math.radians(lat_deg), math.radians(lon_deg)
    Ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(b), math.sin(b)], [0, -math.sin(b), math.cos(b)]])
    return tuple((Ry @ Rx).ravel())


def tilted(p, lat_deg=4.0, lon_deg=-2.0):
    """Parameters as on a crabbing aircraft: the velocity off the optical axis, the marker as reference."""
    vehicle = VehicleState(p.airspeed, 0.0, 0.0, (0, 0, 0), None, camera_rotation(lat_deg, lon_deg))
    ex, ey, ez = vehicle.flight_path_direction
    return p._replace(
        cam_rot=vehicle.camera_from_design, los_ref_lat=math.atan2(ex, ez), los_ref_lon=math.atan2(ey, ez)
    )


def encounter(t_hit_s, bearing_deg, range_m, V):
    """(U, V, Z, v_obj) of an obstacle at a bearing right of the nose (level, heading north)
    whose straight path meets the UAV's t_hit_s from now (negative: it met it in the past)."""
    b = math.radians(bearing_deg)
    rel = range_m * np.array([math.cos(b), math.sin(b), 0.0])  # NED
    v_obj = np.array([V, 0.0, 0.0]) - rel / t_hit_s
    p_cam = camera_axes(0.0, 0.0) @ rel
    return F * p_cam[0] / p_cam[2], F * p_cam[1] / p_cam[2], p_cam[2], v_obj


def with_wide_threat(s0, vel, V):
    """The active problem plus an obstacle 24 deg off the nose, 18 s from a hit."""
    U, Vp, Z, v = encounter(18.0, 24.0, 150.0, V)
    return np.concatenate([s0, [U, Vp, Z]]), np.vstack([vel, v])


@pytest.mark.unit
@pytest.mark.parametrize("crab", [False, True])
def test_costate_gradient_with_the_variants_matches_finite_differences(crab):
    s0, U, vel, _ = active_problem("paper")
    p = tilted(VARIANT) if crab else VARIANT
    s0, vel = with_wide_threat(s0, vel, p.airspeed)
    terms = dict(zip(TERM_NAMES, cost_terms(s0, U, vel, p)))
    assert terms["collision_course"] > 1.0, "the obstacle 24 deg off the nose is on a collision course"
    rel = largest_gradient_error(s0, U, vel, p)
    assert rel < 1e-6, f"largest relative gradient error {rel:.2e}"


@pytest.mark.unit
def test_collision_course_partials_match_finite_differences():
    rng = np.random.default_rng(3)
    p = tilted(VARIANT)
    for _ in range(40):
        x = np.array(
            [rng.uniform(-0.2, 0.2), rng.uniform(-3, 3), *rng.uniform(-400, 400, 2), rng.uniform(30, 300)]
        )
        v = rng.uniform(-4, 4, 3)
        analytic = np.array(_collision_course_threat(*x, *v, p)[1:])
        numeric = np.empty(5)
        for i in range(5):
            step = np.zeros(5)
            step[i] = 1e-6 * max(1.0, abs(x[i]))
            numeric[i] = (
                _collision_course_threat(*(x + step), *v, p)[0]
                - _collision_course_threat(*(x - step), *v, p)[0]
            ) / (2 * step[i])
        np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-10)


def logistic(x):
    return 1 / (1 + math.exp(-x))


@pytest.mark.unit
@pytest.mark.parametrize("crab_deg", [0.0, 15.0])
@pytest.mark.parametrize("offset_m, speed", [(0.0, 3.0), (5.0, 2.0), (12.0, 4.0), (20.0, 1.0)])
def test_threat_is_the_closest_approach_of_straight_lines(offset_m, speed, crab_deg):
    """Independent reference: the closest approach of the two straight paths in NED, the
    obstacle seen by a camera turned crab_deg off the velocity."""
    gam, psi, V = 0.05, 0.7, VARIANT.airspeed
    C = camera_axes(gam, psi)  # design frame: optical axis along the velocity
    R = np.reshape(camera_rotation(-crab_deg, 0.0), (3, 3))
    real_axes = R @ C
    uav_velocity = V * C[2]
    # an obstacle that meets the UAV's path 15 s ahead, crossing from the right, pushed off by offset_m
    crossing = np.cross(C[2], [0.0, 0.0, 1.0])
    v_obj = speed * crossing / np.linalg.norm(crossing)
    obstacle_0 = uav_velocity * 15.0 - v_obj * 15.0 + offset_m * C[1]
    p_cam = real_axes @ obstacle_0
    U_px, V_px, Z = F * p_cam[0] / p_cam[2], F * p_cam[1] / p_cam[2], p_cam[2]
    miss = closest_approach((0, 0, 0), uav_velocity * 200, obstacle_0, obstacle_0 + v_obj * 200)
    assert miss == pytest.approx(offset_m, abs=1e-6)
    p = VARIANT._replace(cam_rot=tuple(R.ravel()))
    threat = _collision_course_threat(gam, psi, U_px, V_px, Z, *v_obj, p)[0]
    window = logistic(15 / p.cc_ramp_s) * logistic((p.cc_lookahead_s - 15) / p.cc_ramp_s)
    expected = window * max(0.0, 1 - (math.sqrt(miss**2 + 1) - 1) / p.cc_miss_m) ** 2
    assert threat == pytest.approx(expected, rel=1e-6, abs=1e-12)  # |d|^2's floor shifts it by 1e-9


@pytest.mark.unit
def test_threat_counts_close_encounters_within_the_lookahead():
    V = VARIANT.airspeed

    def threat(t_hit_s, bearing_deg):
        U, Vp, Z, v = encounter(t_hit_s, bearing_deg, 150.0, V)
        return _collision_course_threat(0.0, 0.0, U, Vp, Z, *v, VARIANT)[0]

    assert threat(15.0, 30.0) > 0.99
    assert threat(15.0, 10.0) > 0.99  # inside eq. (26)'s gate too
    assert threat(VARIANT.cc_lookahead_s + 15.0, 30.0) < 1e-3  # beyond the look-ahead
    assert threat(-20.0, 30.0) < 1e-3  # the closest approach is past
    # a static obstacle 30 m to the side of the track: a miss beyond R costs nothing
    assert _collision_course_threat(0.0, 0.0, F * 30 / 150, 0.0, 150.0, 0.0, 0.0, 0.0, VARIANT)[0] == 0.0


@pytest.mark.unit
def test_paper_law_has_no_collision_course_term():
    s0, U, vel, p = active_problem("paper")
    assert dict(zip(TERM_NAMES, cost_terms(s0, U, vel, p)))["collision_course"] == 0.0


def constant_bearing_scene():
    """An obstacle 22 deg right of the nose (outside eq. 26's 20 deg gate), flying so that it
    stays on that bearing and meets the UAV in 25 s: a collision course the paper's threat ignores."""
    V = 13.0
    U, Vp, Z, v = encounter(25.0, 22.0, 260.0, V)
    obstacle = ImageObject("moving", U, Vp, Z, tuple(v))
    dest = ImageObject("destination", 0.0, 0.0, 800.0)
    return VehicleState(V, 0.0, 0.0, (0.0, 0.0, 0.0)), Scene(dest, (obstacle,))


@pytest.mark.unit
def test_collision_course_variant_turns_away_where_the_paper_law_does_not():
    vehicle, scene = constant_bearing_scene()
    paper = Nmpc(NmpcConfig(), 13.0, F).solve(vehicle, scene, None)
    variant = Nmpc(NmpcConfig(threat="collision-course"), 13.0, F).solve(vehicle, scene, None)
    assert paper.cost_terms["obstacle"] == 0.0 and abs(paper.u[1]) < 1e-3  # outside the gate: nothing
    assert variant.cost_terms["collision_course"] > 0.1
    assert variant.u[1] < -0.1  # obstacle on the right: turn left


@pytest.mark.unit
def test_flight_path_reference_steers_the_marker_onto_the_destination():
    """Destination 4 deg right in the image, the track (marker) 4 deg right too: no turn."""
    vehicle = VehicleState(13.0, 0.0, 0.0, (0.0, 0.0, 0.0), 13.0, camera_rotation(4.0, 0.0))
    assert math.degrees(
        math.atan2(vehicle.flight_path_direction[0], vehicle.flight_path_direction[2])
    ) == pytest.approx(4.0)
    scene = Scene(ImageObject("destination", F * math.tan(math.radians(4.0)), 0.0, 800.0))
    image = Nmpc(NmpcConfig(), 13.0, F).solve(vehicle, scene, None)
    track = Nmpc(NmpcConfig(los_reference="flight-path"), 13.0, F).solve(vehicle, scene, None)
    assert image.u[1] > 0.02  # the paper's law turns the nose onto it
    assert abs(track.u[1]) < 1e-3


@pytest.mark.unit
@pytest.mark.parametrize(
    "depth_m, weight", [(800.0, 0.0), (200.0, 0.0), (175.0, 0.5), (150.0, 1.0), (20.0, 1.0)]
)
def test_terminal_reference_hands_over_from_the_image_centre_to_the_marker(depth_m, weight):
    """``terminal``: the image centre beyond terminal_range_m (200 m) of the destination, the
    marker within 150 m, linear over the 50 m between; the solve follows the weight."""
    vehicle = VehicleState(13.0, 0.0, 0.0, (0.0, 0.0, 0.0), 13.0, camera_rotation(4.0, 0.0))
    scene = Scene(ImageObject("destination", F * math.tan(math.radians(4.0)), 0.0, depth_m))
    terminal = Nmpc(NmpcConfig(los_reference="terminal"), 13.0, F)
    assert terminal.marker_weight(scene) == pytest.approx(weight)
    if weight in (0.0, 1.0):
        same = Nmpc(NmpcConfig(los_reference="image" if weight == 0.0 else "flight-path"), 13.0, F)
        assert terminal.solve(vehicle, scene, None).u == pytest.approx(same.solve(vehicle, scene, None).u)


@pytest.mark.loop
def test_on_the_point_mass_both_references_coincide(flown_run):
    """The design model's velocity is its optical axis: the marker sits at the image centre."""
    traces = [
        flown_run("paper", "pointmass", "nmpc", f"nmpc.los_reference={ref}").trace
        for ref in ("image", "flight-path", "terminal")
    ]
    # the marker is off the centre by rounding only (1e-16 rad), which the loop amplifies like
    # any rounding (tests/rounding.py)
    for other in traces[1:]:
        for key in ("x_m", "y_m", "z_m"):
            np.testing.assert_allclose(
                traces[0][key], other[key], rtol=0, atol=ROUNDING_TOLERANCE_M, err_msg=key
            )


BOTH = ("nmpc.threat=collision-course", "nmpc.los_reference=flight-path")
TERMINAL = ("nmpc.threat=collision-course", "nmpc.los_reference=terminal")
VARIANTS = {"collision-course": BOTH[:1], "flight-path": BOTH[1:], "both": BOTH, "terminal": TERMINAL}


@pytest.mark.loop
@pytest.mark.parametrize("plant", ["pointmass", "jsbsim"])
@pytest.mark.parametrize("name", ["paper", "mirror", "head-on", "slalom", "heading-off"])
@pytest.mark.parametrize("law", [BOTH, TERMINAL], ids=["flight-path", "terminal"])
def test_held_out_geometries_pass_with_both_variants_and_unchanged_weights(flown_run, name, plant, law):
    summary = flown_run(name, plant, "nmpc", *law).summary
    assert summary.passed, summary.explanation


@pytest.mark.loop
@pytest.mark.parametrize("plant", ["pointmass", "jsbsim"])
def test_variants_cost_no_more_than_15_percent_effort_in_calm_air(flown_run, plant):
    """In the paper scenario the paper's law already avoids both obstacles: a variant that only
    acts on predicted misses closer than R adds little."""
    paper = flown_run("paper", plant, "nmpc").summary.control_effort
    for name, sets in VARIANTS.items():
        effort = flown_run("paper", plant, "nmpc", *sets).summary.control_effort
        assert effort <= 1.15 * paper, (
            f"{name} on {plant}: effort {effort:.3f} against the paper's {paper:.3f}"
        )


@pytest.mark.loop
@pytest.mark.parametrize("law", [BOTH, TERMINAL], ids=["flight-path", "terminal"])
def test_an_obstacle_the_camera_never_sees_stays_invisible(law):
    """The blind-side case: no track, no threat, whichever law; the collision is reported."""
    summary = run(load_scenario("blind-collision", law), "pointmass", "nmpc").summary
    assert summary.outcome == "collision"
    assert "no track of it" in summary.explanation


@pytest.mark.loop
@pytest.mark.parametrize("law", [BOTH, TERMINAL], ids=["flight-path", "terminal"])
def test_both_variants_avoid_the_tailwind_collision_of_the_paper_law(law):
    """1 m/s from 180 deg on JSBSim: the paper's law hits 'moving' (tests/test_jsbsim_closed_loop.py
    keeps that finding reported); the collision-course threat turns away in time."""
    summary = run(
        load_scenario("paper", ("wind.speed_mps=1", "wind.direction_deg=180", *law)), "jsbsim", "nmpc"
    ).summary
    assert summary.passed, summary.explanation
    assert summary.robustness.no_collision_by_obstacle_m["moving"] > 0.0
