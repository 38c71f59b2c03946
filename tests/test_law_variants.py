"""The law variants beyond the paper: the collision-course threat and the flight-path LOS
reference (nmpc.threat, nmpc.los_reference), against the geometry and finite differences."""

import math

import numpy as np
import pytest

from controllers.design_model import camera_axes
from controllers.nmpc import Nmpc, NmpcConfig
from controllers.ocp import TERM_NAMES, _collision_course_threat, cost, cost_and_gradient, cost_terms
from controllers.types import ImageObject, Scene, VehicleState
from harness.closed_loop import run
from harness.geometry import closest_approach
from harness.scenario import load_scenario

from test_ocp import H, active_problem

F = 695.0
VARIANT = NmpcConfig(threat="collision-course").ocp_params(5.0, F)


def tilted(p, lat_deg=4.0, lon_deg=-2.0):
    """Parameters as on a crabbing aircraft: velocity off the optical axis, marker as reference."""
    e = np.array([math.tan(math.radians(lat_deg)), math.tan(math.radians(lon_deg)), 1.0])
    e /= np.linalg.norm(e)
    return p._replace(
        own_dir_x=e[0], own_dir_y=e[1], own_dir_z=e[2],
        los_ref_lat=math.atan2(e[0], e[2]), los_ref_lon=math.atan2(e[1], e[2]),
    )


@pytest.mark.parametrize("crab", [False, True])
def test_costate_gradient_with_the_variants_matches_finite_differences(crab):
    s0, U, vel, _ = active_problem("paper")
    p = tilted(VARIANT) if crab else VARIANT
    terms = dict(zip(TERM_NAMES, cost_terms(s0, U, vel, p)))
    assert terms["collision_course"] > 1.0, "the static obstacle 3 deg off the nose is on a collision course"
    _, G = cost_and_gradient(s0, U, vel, p)
    G_num = np.zeros_like(U)
    for k in range(U.shape[0]):
        for i in range(2):
            e = np.zeros_like(U)
            e[k, i] = H
            G_num[k, i] = (cost(s0, U + e, vel, p) - cost(s0, U - e, vel, p)) / (2 * H)
    rel = np.max(np.abs(G - G_num)) / np.max(np.abs(G_num))
    assert rel < 1e-6, f"largest relative gradient error {rel:.2e}"


def test_collision_course_partials_match_finite_differences():
    rng = np.random.default_rng(3)
    p = tilted(VARIANT)
    for _ in range(20):
        x = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-3, 3), *rng.uniform(-300, 300, 2), rng.uniform(30, 300)])
        v = rng.uniform(-4, 4, 3)
        analytic = np.array(_collision_course_threat(*x, *v, p)[1:])
        numeric = np.empty(5)
        for i in range(5):
            step = np.zeros(5)
            step[i] = 1e-6 * max(1.0, abs(x[i]))
            numeric[i] = (
                _collision_course_threat(*(x + step), *v, p)[0] - _collision_course_threat(*(x - step), *v, p)[0]
            ) / (2 * step[i])
        np.testing.assert_allclose(analytic, numeric, rtol=1e-5, atol=1e-10)


@pytest.mark.parametrize("offset_m, speed", [(0.0, 3.0), (12.0, 2.0), (40.0, 4.0), (80.0, 1.0)])
def test_threat_is_the_closest_approach_of_straight_lines(offset_m, speed):
    """Independent reference: the closest approach of the two straight paths in NED."""
    gam, psi, V = 0.05, 0.7, VARIANT.airspeed
    C = camera_axes(gam, psi)
    uav_velocity = V * C[2]
    # an obstacle that meets the UAV's path 15 s ahead, crossing from the right, pushed off by offset_m
    crossing = np.cross(C[2], [0.0, 0.0, 1.0])
    v_obj = speed * crossing / np.linalg.norm(crossing)
    obstacle_0 = uav_velocity * 15.0 - v_obj * 15.0 + offset_m * C[1]
    p_cam = C @ obstacle_0
    U_px, V_px, Z = F * p_cam[0] / p_cam[2], F * p_cam[1] / p_cam[2], p_cam[2]
    miss = closest_approach((0, 0, 0), uav_velocity * 200, obstacle_0, obstacle_0 + v_obj * 200)
    assert miss == pytest.approx(offset_m, abs=1e-6)
    threat = _collision_course_threat(gam, psi, U_px, V_px, Z, *v_obj, VARIANT)[0]
    window = 1 / (1 + math.exp(-15 / VARIANT.cc_ramp_s)) / (1 + math.exp(-(VARIANT.cc_lookahead_s - 15) / VARIANT.cc_ramp_s))
    expected = window * math.exp(-(math.sqrt(miss**2 + 1) - 1) / VARIANT.cc_miss_m)
    assert threat == pytest.approx(expected, rel=1e-7)  # |d|^2's floor shifts it by 1e-9


def test_encounters_in_the_past_or_beyond_the_lookahead_do_not_count():
    V = VARIANT.airspeed
    beyond = _collision_course_threat(0.0, 0.0, 0.0, 0.0, V * (VARIANT.cc_lookahead_s + 15), 0, 0, 0, VARIANT)
    # dead ahead but flying away at twice the UAV's speed: the closest approach was 20 s ago
    past = _collision_course_threat(0.0, 0.0, 0.0, 0.0, 20 * V, 2 * V, 0.0, 0.0, VARIANT)
    inside = _collision_course_threat(0.0, 0.0, 0.0, 0.0, V * 15, 0, 0, 0, VARIANT)
    assert beyond[0] < 1e-3 and past[0] < 1e-3 and inside[0] > 0.99


def test_paper_law_has_no_collision_course_term():
    s0, U, vel, p = active_problem("paper")
    assert dict(zip(TERM_NAMES, cost_terms(s0, U, vel, p)))["collision_course"] == 0.0


def constant_bearing_scene(bearing_deg=22.0, range_m=260.0):
    """An obstacle 22 deg right of the nose (outside eq. 26's 20 deg gate), flying so that it
    stays on that bearing and meets the UAV: a collision course the paper's threat ignores."""
    V = 13.0
    b = math.radians(bearing_deg)
    rel = range_m * np.array([math.cos(b), math.sin(b), 0.0])  # NED, UAV heading north
    t_hit = 25.0
    v_obj = np.array([V, 0.0, 0.0]) - rel / t_hit
    p_cam = camera_axes(0.0, 0.0) @ rel
    obstacle = ImageObject("moving", F * p_cam[0] / p_cam[2], F * p_cam[1] / p_cam[2], p_cam[2], tuple(v_obj))
    dest = ImageObject("destination", 0.0, 0.0, 800.0)
    return VehicleState(V, 0.0, 0.0, (0.0, 0.0, 0.0)), Scene(dest, (obstacle,))


def test_collision_course_variant_turns_away_where_the_paper_law_does_not():
    vehicle, scene = constant_bearing_scene()
    paper = Nmpc(NmpcConfig(), 13.0, F).solve(vehicle, scene, None)
    variant = Nmpc(NmpcConfig(threat="collision-course"), 13.0, F).solve(vehicle, scene, None)
    assert paper.cost_terms["obstacle"] == 0.0 and abs(paper.u[1]) < 1e-3  # outside the gate: nothing
    assert variant.cost_terms["collision_course"] > 0.1
    assert variant.u[1] < -0.1  # obstacle on the right: turn left


def test_flight_path_reference_steers_the_marker_onto_the_destination():
    """Destination 4 deg right in the image, the track (marker) 4 deg right too: no turn."""
    lat = math.radians(4.0)
    e = (math.sin(lat), 0.0, math.cos(lat))
    vehicle = VehicleState(13.0, 0.0, 0.0, (0.0, 0.0, 0.0), 13.0, e)
    scene = Scene(ImageObject("destination", F * math.tan(lat), 0.0, 800.0))
    image = Nmpc(NmpcConfig(), 13.0, F).solve(vehicle, scene, None)
    track = Nmpc(NmpcConfig(los_reference="flight-path"), 13.0, F).solve(vehicle, scene, None)
    assert image.u[1] > 0.02  # the paper's law turns the nose onto it
    assert abs(track.u[1]) < 1e-3


def test_on_the_point_mass_both_references_coincide():
    """The design model's velocity is its optical axis: the marker sits at the image centre."""
    traces = [
        run(load_scenario("paper", (f"nmpc.los_reference={ref}",)), "pointmass", "nmpc").trace
        for ref in ("image", "flight-path")
    ]
    # the marker is off the centre by rounding only (1e-16 rad), which the solver's stopping
    # tolerance turns into micrometres
    for key in ("x_m", "y_m", "z_m"):
        np.testing.assert_allclose(traces[0][key], traces[1][key], rtol=0, atol=1e-5, err_msg=key)
