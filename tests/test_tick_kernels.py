"""The loop's per-tick compiled kernels, each held to the code it stands for: the point-mass
plant's state numbers to the geometry functions, the sensors' truth to the obstacles' lines and
the camera projection, and the step's reach test to the exact collision and arrival tests it
lets the loop skip."""

import math

import numpy as np
import pytest

from controllers.design_model import GRAVITY_MPS2, vehicle_dynamics
from harness.config.scenario import load_scenario
from harness.perception.camera import camera_point, truth_points
from harness.perception.geometric import World, truth_in_camera
from harness.plants.pointmass import state_vectors
from harness.sim.closed_loop import make_plant, obstacle_position, within_reach, world_at
from harness.sim.geometry import body_to_ned, camera_axes_from_frd, camera_mount
from harness.verdict.margins import segment_distances

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("mount_deg", [(0.0, 0.0, 0.0), (3.0, -2.0, 5.0)])
def test_point_mass_state_vectors_are_the_geometry_functions(mount_deg):
    rng = np.random.default_rng(7)
    mount = camera_mount(*np.radians(mount_deg))
    for _ in range(200):
        x = np.concatenate([[rng.uniform(3, 30)], rng.uniform(-1.4, 1.4, 2), rng.normal(0, 300, 3)])
        wind, t = rng.normal(0, 3, 3), rng.uniform(0, 200)
        position, velocity, axes = state_vectors(x, t, wind, mount)
        air = vehicle_dynamics(x, np.array([GRAVITY_MPS2, 0.0]), GRAVITY_MPS2)[3:]
        assert np.array_equal(position, x[3:] + wind * t)
        assert np.array_equal(velocity, air + wind)
        # the product summed in its own order, not numpy's: equal to a few units of the last place
        # (unit vectors' components: 1e-15 absolute)
        np.testing.assert_allclose(
            axes, camera_axes_from_frd(body_to_ned(0.0, x[1], x[2]), mount), rtol=0, atol=1e-15
        )


def test_world_at_places_the_obstacles_on_their_lines_and_projects_every_object():
    scenario = load_scenario("paper")
    state = make_plant(scenario, "pointmass").reset()
    names = tuple(o.name for o in scenario.obstacles)
    motion = np.array([(*o.position_m, *o.velocity_mps) for o in scenario.obstacles])
    destination = np.asarray(scenario.destination.position_m, float)
    world = world_at(state, destination, names, motion)
    for o in scenario.obstacles:
        assert world.obstacles_ned_m[o.name] == obstacle_position(o, state.time_s)
    expected = [destination, *world.obstacles_ned_m.values()]
    for got, point in zip(world.camera_points_m, expected):
        assert np.array_equal(got, camera_point(state.camera_axes_ned, state.position_ned_m, point))
    # a world made without them: the same points, computed where they are asked for
    bare = World(world.time_s, destination, world.obstacles_ned_m)
    assert np.array_equal(truth_in_camera(state, bare), world.camera_points_m)


def test_truth_points_moves_each_obstacle_by_its_own_velocity():
    motion = np.array([[0.0, 0.0, 0.0, 1.0, 2.0, 3.0], [10.0, -5.0, 2.0, 0.0, 0.0, 0.0]])
    points, in_camera = truth_points(2.0, np.zeros(3), motion, np.eye(3), np.zeros(3))
    assert points.tolist() == [[2.0, 4.0, 6.0], [10.0, -5.0, 2.0]]
    assert in_camera.tolist() == [[0.0, 0.0, 0.0], [2.0, 4.0, 6.0], [10.0, -5.0, 2.0]]


def _exact_hits(path_t, path_m, motion, radii, destination, arrival_radius):
    """What the exact tests find on a step, for every obstacle and the destination."""
    hits = []
    for k in range(len(motion)):
        obstacle = motion[k, :3] + path_t[:, None] * motion[k, 3:]
        hits.append(bool((segment_distances(path_m, obstacle) < radii[k]).any()))
    d = segment_distances(path_m, np.broadcast_to(destination, path_m.shape))
    return hits, bool(d.min() <= arrival_radius)


def test_within_reach_never_skips_a_sphere_the_exact_test_enters_and_skips_far_ones():
    """The reach test only lets the loop skip the exact tests: it must flag every obstacle the
    path enters and the arrival it makes (else a collision or an arrival is missed), and it
    must leave out spheres far away (else it saves nothing)."""
    rng = np.random.default_rng(3)
    flagged_far = entered = 0
    for _ in range(3000):
        n = int(rng.integers(2, 8))
        path_t = np.sort(rng.uniform(0, rng.choice([0.2, 100.0]), n))  # the path's or the obstacle's reach
        path_m = np.cumsum(rng.normal(0, 2.0, (n, 3)), axis=0)
        start = path_m[0] + rng.normal(0, 12.0, (3, 3))
        motion = np.hstack([start - rng.normal(0, 1, (3, 3)) * path_t[0], rng.normal(0, 1, (3, 3))])
        radii = rng.uniform(1, 8, 3)
        destination, arrival_radius = path_m[0] + rng.normal(0, 12.0, 3), rng.uniform(2, 10)
        count, near, arriving = within_reach(path_t, path_m, motion, radii, destination, arrival_radius)
        hits, arrived = _exact_hits(path_t, path_m, motion, radii, destination, arrival_radius)
        assert count == near.sum()
        assert all(near[hits]) and (arriving or not arrived)
        entered += sum(hits)
        flown = sum(math.dist(p, q) for p, q in zip(path_m[:-1], path_m[1:]))
        reach = flown + np.linalg.norm(motion[:, 3:], axis=1) * (path_t[-1] - path_t[0])
        start_gap = np.linalg.norm(path_m[0] - (motion[:, :3] + motion[:, 3:] * path_t[0]), axis=1)
        far = start_gap - reach > radii + 1e-9
        flagged_far += int(near[far].sum())
    assert entered > 100  # the draws do enter spheres
    assert flagged_far == 0


def test_camera_from_design_and_back_projection_are_their_matrix_products():
    """The two products written out in compiled code, against numpy's (equal to rounding)."""
    from controllers.design_model import camera_axes, camera_from_design
    from harness.perception.camera import back_project

    rng = np.random.default_rng(11)
    for _ in range(200):
        axes = camera_mount(*rng.uniform(-0.5, 0.5, 3)) @ body_to_ned(*rng.uniform(-1.0, 1.0, 3)).T
        gam, psi = rng.uniform(-0.5, 0.5), rng.uniform(-3.0, 3.0)
        expected = (axes @ camera_axes(gam, psi).T).ravel()
        np.testing.assert_allclose(camera_from_design(axes, gam, psi), expected, rtol=0, atol=1e-15)
        u, v, rng_m, f, position = (
            *rng.uniform(-300, 300, 2),
            rng.uniform(1, 300),
            695.0,
            rng.normal(0, 100, 3),
        )
        ray = np.array([u, v, f]) * (rng_m / math.sqrt(u * u + v * v + f * f))
        np.testing.assert_allclose(
            back_project(u, v, rng_m, f, axes, position), position + axes.T @ ray, atol=1e-12
        )
