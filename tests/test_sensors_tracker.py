"""Camera field of view, range sensor reach, and the obstacle tracker."""

import math

import numpy as np
import pytest

from harness.config.scenario import Tracker
from harness.perception.camera import CameraSensor
from harness.perception.tracker import update_tracks

pytestmark = pytest.mark.unit

LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # right=east, down, forward=north
ORIGIN = np.zeros(3)


@pytest.fixture
def camera():
    return CameraSensor(695.0, 640, 480, 0.0, 300.0, 0.0)


def test_field_of_view_from_image_size(camera):
    half_w, half_h = camera.half_fov_deg
    assert half_w == pytest.approx(math.degrees(math.atan(320 / 695)))
    assert half_h == pytest.approx(math.degrees(math.atan(240 / 695)))
    rng = np.random.default_rng(0)
    for bearing, seen in ((half_w - 0.1, True), (half_w + 0.1, False)):
        p = 100 * np.array([math.cos(math.radians(bearing)), math.sin(math.radians(bearing)), 0.0])
        assert (camera.observe("o", LEVEL_NORTH, ORIGIN, p, rng, rng) is not None) is seen
    for elevation, seen in ((half_h - 0.1, True), (half_h + 0.1, False)):
        p = 100 * np.array([math.cos(math.radians(elevation)), 0.0, math.sin(math.radians(elevation))])
        assert (camera.observe("o", LEVEL_NORTH, ORIGIN, p, rng, rng) is not None) is seen


def test_nothing_behind_the_camera(camera):
    rng = np.random.default_rng(0)
    # behind: the pinhole formula alone would put this point at the image centre
    assert camera.observe("o", LEVEL_NORTH, ORIGIN, np.array([-100.0, 0.0, 0.0]), rng, rng) is None
    assert camera.observe("o", LEVEL_NORTH, ORIGIN, np.array([0.0, 0.0, 0.0]), rng, rng) is None


def test_image_point_and_range(camera):
    rng = np.random.default_rng(0)
    det = camera.observe("o", LEVEL_NORTH, ORIGIN, np.array([100.0, 10.0, -5.0]), rng, rng)
    assert det.u_px == pytest.approx(69.5) and det.v_px == pytest.approx(-34.75)
    assert det.range_m == pytest.approx(math.sqrt(100**2 + 10**2 + 5**2))
    np.testing.assert_allclose(camera.detection_to_camera(det), [10.0, -5.0, 100.0])
    far = camera.observe("o", LEVEL_NORTH, ORIGIN, np.array([400.0, 0.0, 0.0]), rng, rng)
    assert far is not None and far.range_m is None  # seen, beyond the range sensor


def test_tracker_converges_to_true_velocity_noise_free():
    cfg = Tracker()
    p0, v = np.array([-50.0, 225.0, 80.0]), np.array([-3.6, -4.4, 0.0])
    tracks = {}
    for k in range(400):  # 20 s at 20 Hz
        t = 0.05 * k
        tracks = update_tracks(tracks, t, {"moving": p0 + v * t}, cfg)
    np.testing.assert_allclose(tracks["moving"].velocity_ned_mps, v, atol=1e-3)
    np.testing.assert_allclose(tracks["moving"].position_ned_m, p0 + v * t, atol=1e-3)


def test_tracker_coasts_then_drops_and_can_be_disabled():
    cfg = Tracker(coast_s=2.0)
    v = np.array([1.0, 0.0, 0.0])
    tracks = {}
    for k in range(200):
        tracks = update_tracks(tracks, 0.05 * k, {"o": v * 0.05 * k}, cfg)
    tracks = update_tracks(tracks, 11.0, {}, cfg)
    assert tracks["o"].predicted_position(11.0)[0] == pytest.approx(11.0, abs=1e-2)
    assert update_tracks(tracks, 12.5, {}, cfg) == {}
    static = update_tracks({}, 0.0, {"o": np.zeros(3)}, Tracker(enabled=False))
    static = update_tracks(static, 1.0, {"o": np.ones(3)}, Tracker(enabled=False))
    np.testing.assert_array_equal(static["o"].velocity_ned_mps, np.zeros(3))


def test_the_fused_predict_and_update_is_the_two_steps():
    from harness.perception.tracker import cv_predict, cv_predict_update, cv_update

    rng = np.random.default_rng(7)
    for _ in range(50):
        p, v, z = rng.normal(0, 100, 3), rng.normal(0, 5, 3), rng.normal(0, 100, 3)
        P = np.array([[4.0, 0.5], [0.5, 9.0]]) * rng.uniform(0.1, 10)
        dt, q, r = rng.uniform(0.01, 1.0), rng.uniform(0.1, 3.0), rng.uniform(0.1, 10.0)
        fused = cv_predict_update(p, v, P, dt, q, z, r)
        two_steps = cv_update(*cv_predict(p, v, P, dt, q), z, r)
        for a, b in zip(fused, two_steps):
            np.testing.assert_array_equal(a, b)
