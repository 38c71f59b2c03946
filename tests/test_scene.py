"""The rendered scene behind the obstacles: its geometry (the ground plane a ray hits, the horizon),
its light (the sun's saturation, albedo, haze), its coverage and its determinism."""

import math

import numpy as np
import pytest

from harness.config.loading import ScenarioError
from harness.config.scenario import load_scenario
from harness.perception.render import GROUND_DN, SKY_DN, render_ideal
from harness.perception.scene import (
    CLOUD_TEXELS,
    E_SKY_DN,
    E_SUN_DN,
    GROUND_TEXEL_M,
    GROUND_TEXELS,
    HAZE_VISIBILITY_M,
    SKY_HORIZON_DN,
    TERRAINS,
    SceneSpec,
    mip_level,
    scene_spec,
    scene_textures,
)
from harness.perception.types import OBSTACLE, Optics, RenderObject

pytestmark = pytest.mark.unit

OPTICS = Optics(400, 320, 240)
CX, CY = OPTICS.principal_point_px
LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # right = east, down, forward = north
NADIR = np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]])  # right = east, down (image) = south, forward = down
AT = np.array([10.0, -20.0, 70.0])  # camera position, NED: 230 m above the default ground


def frame(spec, axes=LEVEL_NORTH, objects=(), at=AT):
    return render_ideal(OPTICS, axes, list(objects), spec, at)


def test_the_plain_scene_is_the_two_grey_levels():
    img = frame(SceneSpec(), LEVEL_NORTH)
    assert set(np.unique(img[: int(CY) - 2])) == {round(SKY_DN)}
    assert set(np.unique(img[int(CY) + 3 :])) == {round(GROUND_DN)}


@pytest.mark.parametrize("terrain", TERRAINS)
def test_a_scene_is_a_function_of_its_spec_and_seed(terrain):
    spec = SceneSpec(terrain, cloud_cover=0.5, sun_elevation_deg=30.0, haze=0.1, seed=7)
    scene_textures.cache_clear()
    first = frame(spec)
    scene_textures.cache_clear()
    assert np.array_equal(first, frame(spec))
    if terrain != "flat":
        assert not np.array_equal(first, frame(SceneSpec(terrain, 0.5, 30.0, 0.0, 0.1, seed=8)))


@pytest.mark.parametrize("terrain", ["fields", "hills", "coast"])
def test_the_ground_under_a_nadir_camera_is_the_texture_at_its_position(terrain):
    """Looking straight down from height H, the pixel at (col, row) sees the ground point
    H (x, y) / f from the camera's (north, east): the ray-plane intersection, independently of the
    renderer's per-pixel path. The texture is sampled at that point, lit by the level ground's
    irradiance, to within the half-resolution background's interpolation."""
    spec = SceneSpec(terrain, seed=3)
    tex = mip_level(scene_textures(spec).ground_mips, GROUND_TEXELS, 0)
    irradiance = E_SKY_DN + E_SUN_DN * math.sin(math.radians(spec.sun_elevation_deg))
    img = frame(spec, NADIR).astype(float)
    height = spec.ground_down_m - AT[2]
    for col, row in ((CX, CY), (40, 30), (280, 200), (100, 190)):
        x, y = (col - CX) / OPTICS.focal_px, (row - CY) / OPTICS.focal_px
        north, east = AT[0] - height * y, AT[1] + height * x  # image down is south, right is east
        i, j = (round(c / GROUND_TEXEL_M - 0.5) % tex.shape[0] for c in (north, east))
        near = tex.take(range(i - 1, i + 2), 0, mode="wrap").take(range(j - 1, j + 2), 1, mode="wrap")
        pixel = img[int(row), int(col)]
        assert near.min() * irradiance - 1 <= pixel <= near.max() * irradiance + 1, (col, row)


def test_the_horizon_of_a_level_camera_is_its_principal_row():
    img = frame(SceneSpec("fields", seed=1)).astype(float)
    above, below = img[: int(CY) - 2], img[int(CY) + 3 :]
    assert above.min() >= SKY_HORIZON_DN - 45  # the sky: from the zenith's to the horizon's
    sky_rows = np.mean(np.abs(np.diff(above, axis=1)))
    ground_rows = np.mean(np.abs(np.diff(below, axis=1)))
    assert ground_rows > 5 * sky_rows  # textured ground, smooth clear sky


@pytest.mark.parametrize("cover", [0.1, 0.4, 0.9])
def test_the_cloud_layer_covers_its_share(cover):
    clouds = mip_level(scene_textures(SceneSpec(cloud_cover=cover, seed=2)).cloud_mips, CLOUD_TEXELS, 0)
    assert abs(float(np.mean(clouds > 0)) - cover) < 0.01


def test_looking_at_the_sun_saturates_and_looking_away_does_not():
    spec = SceneSpec("fields", sun_elevation_deg=5.0, sun_azimuth_deg=0.0, seed=1)
    towards = frame(spec, LEVEL_NORTH)
    row = CY - OPTICS.focal_px * math.tan(math.radians(5.0))
    assert towards[round(row), round(CX)] == 255
    south = np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]])  # level, looking south
    assert frame(spec, south)[: round(CY) - 2].max() < 255


@pytest.mark.parametrize("albedo", [0.05, 0.2, 0.5, 0.8])
def test_an_obstacle_facing_the_sun_is_its_albedo_times_the_light(albedo):
    """Under a sun straight ahead and 45 deg high, the sphere's point facing the camera is lit at
    cos 45 deg: a (E_SKY + E_SUN cos 45)."""
    spec = SceneSpec(sun_elevation_deg=45.0, sun_azimuth_deg=180.0)  # behind the camera
    ball = RenderObject(OBSTACLE, "o", np.array([0.0, 0.0, 100.0]), 8.0, albedo)
    img = frame(spec, LEVEL_NORTH, [ball])
    expected = albedo * (E_SKY_DN + E_SUN_DN * math.cos(math.radians(45.0)))
    assert abs(float(img[round(CY), round(CX)]) - min(expected, 255)) <= 1.0


def test_haze_pulls_a_far_obstacle_and_the_ground_toward_the_horizon():
    ball = RenderObject(OBSTACLE, "o", np.array([0.0, -20.0, 600.0]), 10.0, 0.05)
    clear = frame(SceneSpec("fields", seed=1), LEVEL_NORTH, [ball]).astype(float)
    hazy = frame(SceneSpec("fields", haze=0.5, seed=1), LEVEL_NORTH, [ball]).astype(float)
    r, c = round(CY - 400 * 20 / 600), round(CX)
    keep = math.exp(-math.hypot(20, 600) * 0.5 / HAZE_VISIBILITY_M)
    assert abs(hazy[r, c] - (keep * clear[r, c] + (1 - keep) * SKY_HORIZON_DN)) <= 2.0
    assert np.std(hazy[int(CY) + 3 :]) < 0.7 * np.std(clear[int(CY) + 3 :])


def test_a_scenario_gives_its_scene_and_seed():
    sc = load_scenario("paper", ['scene.terrain="coast"', "scene.cloud_cover=0.3", "scene.haze=0.2"], 5)
    spec = scene_spec(sc)
    assert (spec.terrain, spec.cloud_cover, spec.haze, spec.seed) == ("coast", 0.3, 0.2, 5)
    assert spec.ground_down_m == sc.home.alt_msl_m - sc.scene.ground_alt_msl_m


@pytest.mark.parametrize(
    ("setting", "says"),
    [
        ("scene.cloud_cover=1.5", "less than or equal to 1"),
        ("scene.cloud_cover=-0.1", "greater than or equal to 0"),
        ("scene.sun_elevation_deg=-5.0", "at or below the horizon is not supported"),
        ('scene.terrain="moon"', "'flat', 'fields', 'hills' or 'coast'"),
        ("scene.haze=2.0", "less than or equal to 1"),
        ("obstacles.0.albedo=1.5", "less than or equal to 1"),
        ("scene.colour=1", "scene.colour"),
    ],
)
def test_bad_scene_settings_are_refused_in_one_line(setting, says):
    with pytest.raises(ScenarioError) as err:
        load_scenario("paper", [setting], 0)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_a_rendered_camera_below_the_ground_is_refused():
    with pytest.raises(ScenarioError, match="expected the ground below the UAV"):
        load_scenario("paper", ['camera.model="rendered"', "scene.ground_alt_msl_m=260.0"], 0)


def test_the_fields_patchwork_is_its_definition_in_array_form():
    """The compiled patchwork against the fields written with numpy's arrays: the palette's cell
    under each warped texel, and the bright roads along every fourth grid line, texel for texel."""
    from harness.perception.scene import _patchwork

    rng = np.random.default_rng(3)
    n, cells = 256, 16
    warp = rng.normal(0.0, 25.0, (n, n))
    palette = rng.uniform(0.55, 1.35, (cells, cells))
    size = n * GROUND_TEXEL_M
    x, y = np.meshgrid(np.arange(n) * GROUND_TEXEL_M, np.arange(n) * GROUND_TEXEL_M, indexing="ij")
    i = np.floor((x + warp) / size * cells).astype(int) % cells
    j = np.floor((y - warp) / size * cells).astype(int) % cells
    expected = palette[i, j]
    for coord in (x + warp, y - warp):
        phase = (coord / size * cells) % 4.0
        expected = np.where(np.minimum(phase, 4.0 - phase) * size / cells < 4.0, 1.7, expected)
    got = _patchwork(warp, palette, GROUND_TEXEL_M)
    assert np.array_equal(got, expected)
    assert 0.02 < np.mean(got == 1.7) < 0.2  # the roads (8 m every 256 m each way), not everywhere
