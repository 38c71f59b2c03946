"""The detector that does not know the scene (camera.detector = "contrast"), against the geometry
of a sphere's image, on the plain scene and on scenes that can fool it."""

import math

import numpy as np
import pytest

from harness.config.scenario import load_scenario
from harness.perception.associate import ImageTracker
from harness.perception.contrast import detect_by_contrast, frame_noise_dn
from harness.perception.detect import detect_frame
from harness.perception.render import analytic_centroid_px, render
from harness.perception.scene import SceneSpec
from harness.perception.types import BEACON, OBSTACLE, Effects, Optics, RenderObject

pytestmark = pytest.mark.unit

OPTICS = Optics(695, 640, 480)
F = OPTICS.focal_px
LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # right = east, down, forward = north
AT = np.array([0.0, 0.0, 70.0])
TOL_PX = 0.3


def sphere(kind, off_axis_deg, azimuth_deg, distance_m, radius_m=5.0, albedo=0.2, name="o"):
    t, p = math.radians(off_axis_deg), math.radians(azimuth_deg)
    centre = distance_m * np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])
    return RenderObject(kind, name, centre, radius_m, albedo)


def frame(objects, scene=None, effects=None, seed=None):
    rng = None if seed is None else np.random.default_rng(seed)
    effects = effects or Effects()
    return render(OPTICS, effects, LEVEL_NORTH, objects, rng=rng, scene=scene, camera_position_ned_m=AT)


def nearest(blobs, obj):
    u, v = analytic_centroid_px(OPTICS, obj.centre_cam_m, obj.radius_m)
    return min(blobs, key=lambda b: math.hypot(b.u_px - u, b.v_px - v)), (u, v)


def assert_found(blobs, obj, kind, tol_px=TOL_PX):
    blob, (u, v) = nearest(blobs, obj)
    assert blob.kind == kind
    assert math.hypot(blob.u_px - u, blob.v_px - v) < tol_px
    c = obj.centre_cam_m
    assert math.hypot(blob.u_centre_px - F * c[0] / c[2], blob.v_centre_px - F * c[1] / c[2]) < tol_px


@pytest.mark.parametrize("kind", [OBSTACLE, BEACON])
@pytest.mark.parametrize(
    ("off_axis_deg", "azimuth_deg", "distance_m"),
    [(0, 0, 300), (20, 30, 300), (20, 30, 100), (20, 36.87, 60), (12, 200, 80), (5, 250, 600), (3, 90, 150)],
)
def test_on_the_plain_scene_it_finds_what_the_class_detector_finds_as_precisely(
    kind, off_axis_deg, azimuth_deg, distance_m
):
    obj = sphere(kind, off_axis_deg, azimuth_deg, distance_m, 2.0 if kind == BEACON else 5.0)
    image = frame([obj])
    new = detect_by_contrast(image, OPTICS).blobs
    (old,) = [b for b in detect_frame(image, OPTICS).blobs if b.kind == kind]
    assert_found(new, obj, kind)
    blob, _ = nearest(new, obj)
    assert blob.area_px == pytest.approx(old.area_px, rel=0.02)
    assert len(new) == 1


def test_an_empty_plain_frame_has_no_detection_even_with_noise():
    for noise_dn, seed in ((0.0, None), (3.0, 1), (6.0, 2)):
        image = frame([], effects=Effects(noise_dn=noise_dn), seed=seed)
        assert detect_by_contrast(image, OPTICS).blobs == ()


@pytest.mark.parametrize("noise_dn", [12.0, 25.0])
def test_a_noisy_frame_gives_its_spheres_and_a_little_clutter(noise_dn):
    """Heavy noise is blurred away by what the frame shows of it, not by a setting; what is left
    makes a few false blobs (as the class detector's, which is told the noise)."""
    objects = [sphere(OBSTACLE, 8, 160, 150), sphere(OBSTACLE, 6, 20, 200), sphere(BEACON, 8, 350, 240, 3.0)]
    blobs = detect_by_contrast(frame(objects, effects=Effects(noise_dn=noise_dn), seed=1), OPTICS).blobs
    assert len(blobs) <= len(objects) + 3
    for obj in objects:
        assert_found(blobs, obj, obj.kind, tol_px=1.5)


def test_the_frame_tells_its_own_noise():
    for noise_dn in (3.0, 8.0):
        image = frame([], effects=Effects(noise_dn=noise_dn), seed=4)
        assert frame_noise_dn(image) == pytest.approx(noise_dn, rel=0.25)


def test_a_bright_obstacle_on_dark_ground_is_found_where_the_class_detector_is_blind():
    """Lit from behind the camera, a sphere of albedo 0.8 is brighter than the ground but for its
    limb: the class detector, which looks for dark obstacles, misses it. Its detected blob is its
    lit part, which the 6 deg between the sun and the line of sight shifts by about a pixel."""
    scene = SceneSpec(sun_elevation_deg=2.0, sun_azimuth_deg=180.0)
    bright = sphere(OBSTACLE, 6, 60, 150, albedo=0.8)
    image = frame([bright], scene)
    assert_found(detect_by_contrast(image, OPTICS).blobs, bright, OBSTACLE, tol_px=1.5)
    assert [b for b in detect_frame(image, OPTICS).blobs if b.kind == OBSTACLE] == []


def test_in_haze_a_far_obstacle_is_not_seen_and_a_near_one_is():
    """Haze takes the contrast away with distance (exp(-d / visibility)): below MIN_CONTRAST_DN
    the obstacle is background, and it is detected late, when near enough."""
    scene = SceneSpec("flat", haze=1.0)  # visibility 300 m
    far, near = sphere(OBSTACLE, 6, 60, 1200), sphere(OBSTACLE, 6, 60, 200)
    assert detect_by_contrast(frame([far], scene), OPTICS).blobs == ()
    assert_found(detect_by_contrast(frame([near], scene), OPTICS).blobs, near, OBSTACLE, tol_px=0.5)


def test_on_textured_ground_under_clouds_it_finds_most_dark_obstacles_and_the_beacon():
    """Four grey-to-dark obstacles (albedo 0.2) and the beacon at 80-600 m, over fields and hills
    under half a sky of cloud, 4 seeds each: found within 1 px (the texture behind a blob's edge
    biases its sub-pixel share) in at least 90 % of the 40 cases (measured: 38; the two misses
    are an obstacle merged with the dark band of distant fields near the horizon). It misses a
    mid-grey sphere, half lit above the ground's level and half shaded below it: measured in
    docs/guide/camera.md, not asserted here."""
    objects = [
        sphere(OBSTACLE, 5, 30, 200, name="a"),
        sphere(OBSTACLE, 12, 200, 80, name="b"),
        sphere(OBSTACLE, 3, 100, 400, name="c"),
        sphere(BEACON, 8, 300, 600, 2.0, name="d"),
        sphere(OBSTACLE, 10, 330, 150, name="e"),
    ]
    found = 0
    for terrain in ("fields", "hills"):
        for seed in range(4):
            scene = SceneSpec(
                terrain, cloud_cover=0.5, sun_elevation_deg=30.0, sun_azimuth_deg=150.0, seed=seed
            )
            blobs = detect_by_contrast(frame(objects, scene), OPTICS).blobs
            for obj in objects:
                blob, (u, v) = nearest(blobs, obj)
                found += blob.kind == obj.kind and math.hypot(blob.u_px - u, blob.v_px - v) < 1.0
    assert found >= 36


def test_clutter_makes_false_detections_that_never_become_tracks_without_a_range():
    """Texture and cloud edges that pass the size and shape test are reported (the detector does
    not know there are no obstacles); the tracker births a track only from a blob with a range
    return, so they stay detections."""
    scene = SceneSpec("fields", cloud_cover=0.6, sun_elevation_deg=30.0, sun_azimuth_deg=150.0, seed=5)
    blobs = detect_by_contrast(frame([], scene), OPTICS).blobs
    assert len(blobs) > 0 and all(b.kind == OBSTACLE for b in blobs)
    config = load_scenario("paper", [], 0).tracker
    tracker = ImageTracker()
    for k in range(5):
        tracker = tracker.step(0.05 * k, LEVEL_NORTH, AT, [(b, None) for b in blobs], F, config)
    assert tracker.tracks == ()


def test_the_sun_is_glare_where_the_navigation_puts_it_and_a_beacon_otherwise():
    scene = SceneSpec("flat", cloud_cover=0.0, sun_elevation_deg=4.0, sun_azimuth_deg=0.0, haze=0.05)
    image = frame([], scene)
    blind = detect_by_contrast(image, OPTICS).blobs
    assert any(b.kind == BEACON for b in blind)  # without the sun's direction: a saturated disc
    sun_cam = LEVEL_NORTH @ scene.sun_direction_ned
    assert not any(b.kind == BEACON for b in detect_by_contrast(image, OPTICS, sun_cam=sun_cam).blobs)


def test_a_beacon_saturates_through_haze():
    beacon = sphere(BEACON, 8, 300, 600, 2.0)
    blobs = detect_by_contrast(frame([beacon], SceneSpec("fields", haze=0.5, seed=1)), OPTICS).blobs
    assert_found(blobs, beacon, BEACON, tol_px=0.5)


@pytest.mark.parametrize("effects", [Effects(exposure_gain=1.6), Effects(gamma=0.6), Effects(defocus_px=1.0)])
def test_it_needs_no_exposure_settings_but_the_white_level(effects):
    objects = [sphere(OBSTACLE, 5, 30, 200), sphere(BEACON, 8, 300, 400, 2.0, name="d")]
    image = frame(objects, effects=effects)
    blobs = detect_by_contrast(image, OPTICS, effects=effects).blobs
    for obj in objects:
        assert_found(blobs, obj, obj.kind, tol_px=0.5)


def test_the_bench_times_a_scene_frame_through_the_whole_pipeline():
    from harness.tools.bench import SCENE_BENCH, frame_pipeline_ms

    median, p99, perception = frame_pipeline_ms(frames=5, settings=SCENE_BENCH)
    assert 0 < median <= p99 < 10_000 and perception.log.frames == 25
