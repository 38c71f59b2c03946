"""The rendered camera and the detector against the geometry of a sphere's image (docs/design/conventions.md)."""

import math

import numpy as np
import pytest

from harness.perception.detect import MAX_BLOBS_PER_CLASS, denoise_sigma_px, detect, detect_frame
from harness.perception.render import (
    BEACON_DN,
    GROUND_DN,
    OBSTACLE_AMBIENT_DN,
    OBSTACLE_LIT_DN,
    SKY_DN,
    analytic_centroid_px,
    distort_points,
    render,
    render_ideal,
    undistort_points,
)
from harness.perception.scene import SceneSpec
from harness.perception.types import BEACON, OBSTACLE, Effects, Optics, RenderObject

pytestmark = pytest.mark.unit

OPTICS = Optics(695, 640, 480)
F = OPTICS.focal_px
CX, CY = OPTICS.principal_point_px
LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # right = east, down, forward = north
TOL_PX = 0.3
DEFAULTS = Effects()


def banked(bank_rad: float) -> np.ndarray:
    """Camera axes of a level camera looking north, rolled right by ``bank_rad``."""
    c, s = math.cos(bank_rad), math.sin(bank_rad)
    return np.array([[0.0, c, s], [0, -s, c], [1, 0, 0]])


def sphere(kind, off_axis_deg, azimuth_deg, distance_m, radius_m=5.0, name="o") -> RenderObject:
    """A sphere ``off_axis_deg`` from the optical axis, in the image direction ``azimuth_deg``
    (0 = right, 90 = down)."""
    t, p = math.radians(off_axis_deg), math.radians(azimuth_deg)
    centre = distance_m * np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])
    return RenderObject(kind, name, centre, radius_m)


def frame(objects, optics=OPTICS, axes=LEVEL_NORTH, effects=DEFAULTS, rates=(0.0, 0.0, 0.0), seed=None):
    rng = None if seed is None else np.random.default_rng(seed)
    return render(optics, effects, axes, objects, rates, rng)


def blobs_of(kind, image, optics=OPTICS, effects=DEFAULTS):
    return [b for b in detect(image, optics, effects=effects) if b.kind == kind]


def assert_seen_at(blob, obj, optics=OPTICS, tol_px=TOL_PX):
    """The blob's centroid at the analytic ellipse centre, its corrected centre at f x / z."""
    c = obj.centre_cam_m
    u, v = analytic_centroid_px(optics, c, obj.radius_m)
    err = math.hypot(blob.u_px - u, blob.v_px - v)
    assert err < tol_px, f"centroid {err:.3f} px from the analytic ellipse centre"
    err = math.hypot(blob.u_centre_px - F * c[0] / c[2], blob.v_centre_px - F * c[1] / c[2])
    assert err < tol_px, f"corrected centre {err:.3f} px from the projected centre"


def test_analytic_centroid_matches_design_example():
    # R = 5 m, d = 50 m, theta = 20 deg: 2.9 px outward of f tan(theta)
    obj = sphere(OBSTACLE, 20, 0, 50)
    u, v = analytic_centroid_px(OPTICS, obj.centre_cam_m, 5.0)
    assert u - F * math.tan(math.radians(20)) == pytest.approx(2.9, abs=0.05) and v == pytest.approx(0)


@pytest.mark.parametrize("kind", [OBSTACLE, BEACON])
@pytest.mark.parametrize(
    "off_axis_deg, azimuth_deg, distance_m",
    [
        (0, 0, 300),  # on axis, far: 11.6 px radius
        (0, 0, 20),  # on axis, near: 179 px radius
        (20, 30, 300),
        (20, 30, 100),
        (20, 36.87, 60),  # towards the corner: the ellipse centre is 2 px outward of f tan(theta)
        (23.5, 0, 300),  # 3 px inside the right edge
        (18, 90, 300),  # 3 px inside the bottom edge
    ],
)
def test_sphere_detected_at_its_analytic_centroid(kind, off_axis_deg, azimuth_deg, distance_m):
    obj = sphere(kind, off_axis_deg, azimuth_deg, distance_m)
    (blob,) = blobs_of(kind, frame([obj]))
    assert not blob.touches_edge
    assert_seen_at(blob, obj)


def test_off_axis_correction_matters():
    obj = sphere(OBSTACLE, 20, 36.87, 60)
    u, v = analytic_centroid_px(OPTICS, obj.centre_cam_m, 5.0)
    c = obj.centre_cam_m
    assert math.hypot(u - F * c[0] / c[2], v - F * c[1] / c[2]) > 1.5


def test_partly_outside_is_flagged_and_wholly_outside_or_behind_is_skipped():
    (blob,) = blobs_of(OBSTACLE, frame([sphere(OBSTACLE, 24.7, 0, 300)]))
    assert blob.touches_edge
    col, _, width, _ = blob.bbox_px
    assert col + width == OPTICS.width_px
    empty = frame([])
    for obj in (sphere(OBSTACLE, 30, 0, 300), RenderObject(OBSTACLE, "behind", np.array([0.0, 0, -50]), 5.0)):
        image = frame([obj])
        assert np.array_equal(image, empty) and detect(image, OPTICS) == []


def test_class_levels_separate():
    behind_the_camera = SceneSpec(sun_elevation_deg=45.0, sun_azimuth_deg=180.0)
    image = render_ideal(
        OPTICS, LEVEL_NORTH, [sphere(OBSTACLE, 0, 0, 20)], behind_the_camera
    )  # 179 px radius
    inside = image[int(CY) - 170 : int(CY) + 170, int(CX)]  # its middle column, lit from above
    assert inside.min() >= OBSTACLE_AMBIENT_DN and inside.max() <= OBSTACLE_LIT_DN
    assert inside[:20].mean() - inside[-20:].mean() > 10  # shaded
    image = frame([sphere(BEACON, 0, 0, 20)])
    assert image[int(CY), int(CX)] == BEACON_DN


def test_horizon_of_a_level_camera_is_the_middle_row():
    image = frame([])
    assert (image[: OPTICS.height_px // 2] == SKY_DN).all()
    assert (image[OPTICS.height_px // 2 :] == GROUND_DN).all()


def test_horizon_tilts_with_bank():
    axes = banked(math.radians(10))
    image = frame([], axes=axes)
    rows = np.arange(OPTICS.height_px)
    crossings = []
    for col in (0, OPTICS.width_px - 1):
        rays = np.stack([np.full(rows.shape, (col - CX) / F), (rows - CY) / F, np.ones(rows.shape)])
        down = (axes.T @ rays)[2]  # the ray's NED down component: ground when positive
        row_h = np.interp(0.0, down, rows)  # down grows with the row
        crossings.append(row_h)
        clear = np.abs(rows - row_h) > 1
        expected = np.where(down > 0, GROUND_DN, SKY_DN)
        np.testing.assert_array_equal(image[clear, col], expected[clear])
    left, right = crossings
    assert left - CY == pytest.approx(CX * math.tan(math.radians(10)), abs=0.01)
    assert right < CY < left  # banked right, the horizon rises on the right


def test_beacon_in_front_of_an_obstacle_is_seen_and_behind_it_is_not():
    obstacle = sphere(OBSTACLE, 5, 0, 300)
    beacon = sphere(BEACON, 5, 0, 150, radius_m=1.5)
    image = frame([obstacle, beacon])
    (seen,) = blobs_of(BEACON, image)
    assert_seen_at(seen, beacon)
    assert len(blobs_of(OBSTACLE, image)) == 1  # the obstacle, around the beacon
    hidden = sphere(BEACON, 5, 0, 400, radius_m=2.0)
    image = frame([sphere(OBSTACLE, 5, 0, 200), hidden])
    assert blobs_of(BEACON, image) == [] and len(blobs_of(OBSTACLE, image)) == 1


def test_two_obstacles_merge_when_overlapping_and_split_when_apart():
    near = RenderObject(OBSTACLE, "a", np.array([0.0, 0, 200]), 5.0)
    overlapping = RenderObject(OBSTACLE, "b", np.array([6.0, 0, 230]), 5.0)
    apart = RenderObject(OBSTACLE, "b", np.array([40.0, 0, 230]), 5.0)
    assert len(blobs_of(OBSTACLE, frame([near, overlapping]))) == 1
    two = blobs_of(OBSTACLE, frame([near, apart]))
    assert len(two) == 2
    for obj in (near, apart):
        u, v = analytic_centroid_px(OPTICS, obj.centre_cam_m, 5.0)
        assert min(math.hypot(b.u_px - u, b.v_px - v) for b in two) < TOL_PX


@pytest.mark.parametrize("k1, k2", [(0.1, 0.0), (-0.1, 0.0), (0.1, 0.05)])
def test_distortion_round_trips(k1, k2):
    optics = Optics(695, 640, 480, k1, k2)
    rows, cols = np.mgrid[0:480:7, 0:640:7]
    points = np.column_stack([cols.ravel(), rows.ravel()]).astype(float)
    assert np.abs(undistort_points(distort_points(points, optics), optics) - points).max() < 0.05
    assert np.abs(distort_points(undistort_points(points, optics), optics) - points).max() < 0.05
    assert np.abs(distort_points(points, optics) - points).max() > 5  # it does distort


def _reaches_the_corner(k1: float, k2: float, optics: Optics) -> bool:
    """Geometric reference: walking out from the centre while the slope of r_d = r (1 + k1 r^2 +
    k2 r^4), 1 + 3 k1 r^2 + 5 k2 r^4, stays positive, does r_d reach the frame's corner?"""
    r = np.linspace(0.0, 5.0, 500_001)
    slope = 1 + 3 * k1 * r**2 + 5 * k2 * r**4
    rising = r[: np.argmax(slope <= 0)] if (slope <= 0).any() else r
    corner = math.hypot(optics.width_px, optics.height_px) / (2 * optics.focal_px)
    return float(np.max(rising * (1 + k1 * rising**2 + k2 * rising**4))) > corner


@pytest.mark.parametrize(
    "k1, k2, focal_px",
    [(-0.5, 0.0, 695), (-0.44, 0.0, 695), (-0.45, 0.0, 695), (-0.1, 0.0, 300), (-0.1, 0.0, 695),
     (-0.5, -0.5, 695), (0.0, -0.5, 695), (0.0, -0.5, 300), (-0.5, 0.5, 695), (0.5, -0.5, 300),
     (0.5, 0.5, 695), (-0.3, 0.1, 400)],
)  # fmt: skip
def test_a_lens_is_refused_where_its_distortion_turns_back_inside_the_frame(k1, k2, focal_px):
    from harness.config.scenario import ScenarioError, load_scenario

    settings = (f"camera.k1={k1}", f"camera.k2={k2}", f"camera.focal_px={focal_px}")
    optics = Optics(focal_px, 640, 480, k1, k2)
    if not _reaches_the_corner(k1, k2, optics):
        with pytest.raises(ScenarioError, match=r"key 'camera': camera.k1 = .* turns back .* frame's corner"):
            load_scenario("paper", settings)
        return
    load_scenario("paper", settings)
    corners = np.array([[-0.5, -0.5], [639.5, -0.5], [-0.5, 479.5], [639.5, 479.5]])
    assert np.abs(distort_points(undistort_points(corners, optics), optics) - corners).max() < 1e-6


@pytest.mark.parametrize("kind", [OBSTACLE, BEACON])
def test_distorted_sphere_detected_at_its_undistorted_centroid(kind):
    optics = Optics(695, 640, 480, k1=0.1)
    obj = RenderObject(kind, "o", np.array([60.0, -40, 200]), 5.0)
    image = frame([obj], optics=optics)
    (blob,) = blobs_of(kind, image, optics)
    assert_seen_at(blob, obj, optics)
    col, row, w, h = blob.bbox_px
    u, v = analytic_centroid_px(optics, obj.centre_cam_m, 5.0)
    assert math.hypot(col + (w - 1) / 2 - CX - u, row + (h - 1) / 2 - CY - v) > 2  # the image moved


def test_same_seed_gives_identical_noisy_frames():
    objects = [sphere(OBSTACLE, 5, 0, 200), sphere(BEACON, 3, 90, 400, 2.0)]
    effects = Effects(noise_dn=3.0)
    a, b = frame(objects, effects=effects, seed=7), frame(objects, effects=effects, seed=7)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != frame(objects, effects=effects, seed=8).tobytes()
    assert np.std(a[:100].astype(float)) == pytest.approx(3.0, rel=0.1)
    with pytest.raises(ValueError, match="rng"):
        frame(objects, effects=effects)


def test_default_effects_leave_the_frame_unchanged():
    objects = [sphere(OBSTACLE, 5, 0, 200), sphere(BEACON, 3, 90, 400, 2.0)]
    ideal = render_ideal(OPTICS, LEVEL_NORTH, objects)
    explicit = Effects(noise_dn=0.0, exposure_s=0.0, defocus_px=0.0, exposure_gain=1.0, gamma=1.0)
    assert np.array_equal(frame(objects, effects=explicit, rates=(0.3, 0.2, 0.1), seed=1), ideal)
    # an exposure time without rotation blurs nothing
    assert np.array_equal(frame(objects, effects=Effects(exposure_s=0.02)), ideal)


@pytest.mark.parametrize(
    "effects",
    [
        Effects(noise_dn=3.0),
        Effects(exposure_s=0.01),
        Effects(defocus_px=1.5),
        Effects(exposure_gain=1.3, gamma=2.0),
        Effects(exposure_gain=0.6, gamma=0.8),
        Effects(noise_dn=3.0, exposure_s=0.01, defocus_px=1.0, exposure_gain=1.2, gamma=1.5),
    ],
)
def test_effects_change_the_frame_and_the_spheres_are_still_found(effects):
    objects = [sphere(OBSTACLE, 8, 160, 150), sphere(BEACON, 8, 350, 240, 3.0)]
    image = frame(objects, effects=effects, rates=(0.3, 0.5, 0.0), seed=1)
    assert not np.array_equal(image, render_ideal(OPTICS, LEVEL_NORTH, objects))
    for obj in objects:
        (blob,) = blobs_of(obj.kind, image, effects=effects)
        assert_seen_at(blob, obj, tol_px=0.5)


def test_motion_blur_smears_along_the_image_motion():
    objects = [sphere(BEACON, 5, 270, 300)]  # in the sky
    sharp = frame(objects)[:200] != SKY_DN
    # yaw right (omega_y > 0): the world moves left in the image; 0.5 rad/s over 20 ms = 7 px
    blurred = frame(objects, effects=Effects(exposure_s=0.02), rates=(0.0, 0.5, 0.0))[:200] != SKY_DN
    assert blurred.any(axis=0).sum() - sharp.any(axis=0).sum() >= 6  # wider
    assert abs(blurred.any(axis=1).sum() - sharp.any(axis=1).sum()) <= 1  # not taller


@pytest.mark.parametrize("noise_dn", [25.0, 100.0])  # the documented range ends at 100
def test_a_noisy_frame_gives_its_spheres_not_clutter(noise_dn):
    objects = [sphere(OBSTACLE, 8, 160, 150), sphere(OBSTACLE, 6, 20, 200), sphere(BEACON, 8, 350, 240, 3.0)]
    effects = Effects(noise_dn=noise_dn)
    found = detect_frame(frame(objects, effects=effects, seed=1), OPTICS, effects=effects)
    assert len(found.blobs) <= 6 and found.dropped == 0  # without denoising: tens of thousands
    for obj in objects:
        u, v = analytic_centroid_px(OPTICS, obj.centre_cam_m, obj.radius_m)
        errors = [math.hypot(b.u_px - u, b.v_px - v) for b in found.blobs if b.kind == obj.kind]
        assert min(errors) < 1.5


def test_a_noise_free_frame_is_not_denoised():
    assert denoise_sigma_px(Effects()) == 0.0 and denoise_sigma_px(Effects(noise_dn=8.0)) == 0.0
    assert denoise_sigma_px(Effects(noise_dn=100.0)) > 1.0


def test_clutter_beyond_the_cap_is_dropped_and_counted_and_the_largest_kept():
    obstacle = sphere(OBSTACLE, 0, 0, 150)
    image = frame([obstacle])
    image[300::4, ::4] = 0  # isolated dark pixels on the ground, below the obstacle: 1 px clutter
    clutter = int((image[300:] == 0).sum())
    found = detect_frame(image, OPTICS)
    obstacles = [b for b in found.blobs if b.kind == OBSTACLE]
    assert found.dropped == clutter + 1 - MAX_BLOBS_PER_CLASS
    assert len(obstacles) <= MAX_BLOBS_PER_CLASS
    assert_seen_at(max(obstacles, key=lambda b: b.area_px), obstacle)
