"""The perception error model: the contrast it is fitted on (against the renderer's own pixels),
its fit (against the law that generated synthetic evidence), its replay (the model's statistics
come back), the conditions it holds in, and the fit -> fly -> compare workflow end to end."""

import bisect
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from harness.cli import main
from harness.config.loading import ScenarioError
from harness.config.scenario import load_scenario
from harness.perception.associate import Scorer, TruthObject
from harness.perception.error_model import (
    DETECTION_FEATURES,
    KINDS,
    declared_support,
    detection_features,
    draw_blobs,
    fit_error_model,
    fit_logistic,
    load_error_model,
    model_draws,
    previous_detected,
)
from harness.perception.evidence import DETECTION_COLUMNS, DetectionLog, contrast_dn
from harness.perception.render import BACKGROUND_SCALE, background_dn, render_ideal, sphere_dn
from harness.perception.scene import SceneSpec
from harness.perception.types import BEACON, OBSTACLE, Effects, Optics, RenderObject
from harness.tools.perception_command import compare_campaigns

OPTICS = Optics(400, 320, 240)
LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # right = east, down, forward = north
AT = np.array([0.0, 0.0, -100.0])


# ---------------------------------------------------------------- contrast, against the pixels


@pytest.mark.unit
@pytest.mark.parametrize("sun", [(45.0, 0.0), (30.0, 90.0), (60.0, 180.0), (20.0, 250.0)])
def test_an_obstacles_mean_grey_level_is_the_lambert_disc_average_the_renderer_paints(sun):
    """The renderer blends each pixel as background + coverage (value - background): the disc's
    mean is background + sum(frame - background) / sum(coverage), the coverage measured by the same
    sphere drawn as a saturating light. Against the closed form (2 / 3 pi) (sin g + (pi - g) cos g)
    of the Lambert sphere seen from afar (here 2.3 deg wide), at four sun positions."""
    spec = SceneSpec(sun_elevation_deg=sun[0], sun_azimuth_deg=sun[1])
    optics = Optics(1600, 480, 480)  # a long lens: a far sphere, large in the frame
    ob = RenderObject(OBSTACLE, "a", np.array([0.0, -25.0, 300.0]), 12.0, albedo=0.6)
    light = RenderObject(BEACON, "a", ob.centre_cam_m, ob.radius_m)
    background = render_ideal(optics, LEVEL_NORTH, [], spec, AT).astype(float)
    shaded = render_ideal(optics, LEVEL_NORTH, [ob], spec, AT).astype(float) - background
    coverage = (render_ideal(optics, LEVEL_NORTH, [light], spec, AT) - background) / (255.0 - background)
    disc = coverage > 0
    assert coverage.sum() > 5000 and set(background[disc]) == {150.0}  # against the sky alone
    mean = 150.0 + shaded.sum() / coverage.sum()
    assert mean == pytest.approx(sphere_dn(ob, LEVEL_NORTH, spec), abs=0.5)


@pytest.mark.unit
@pytest.mark.parametrize("spec", [SceneSpec(), SceneSpec("flat", cloud_cover=0.6, haze=0.2, seed=3)])
def test_the_background_behind_an_object_is_the_pixel_the_renderer_paints_there(spec):
    """background_dn along a ray against the frame rendered without the object, at the ray's
    pixel, on sky and on ground. The textured background is interpolated from 1 / k resolution
    (render.BACKGROUND_SCALE), so the pixel lies among its cell's samples: background_dn, the
    kernel's own value on the ray, lies within the frame's pixels over that cell (and a rounding)."""
    img = render_ideal(OPTICS, LEVEL_NORTH, [], spec, AT).astype(float)
    cx, cy = OPTICS.principal_point_px
    k = BACKGROUND_SCALE
    for col, row in ((40, 20), (200, 60), (100, 200), (300, 230)):
        ray = np.array([(col - cx) / OPTICS.focal_px, (row - cy) / OPTICS.focal_px, 1.0])
        cell = img[max(row - k, 0) : row + k + 1, max(col - k, 0) : col + k + 1]
        value = background_dn(OPTICS, spec, LEVEL_NORTH, AT, ray)
        assert cell.min() - 1.0 <= value <= cell.max() + 1.0


@pytest.mark.unit
def test_contrast_is_the_toned_difference_and_a_beacon_has_none():
    spec = SceneSpec()
    ob = RenderObject(OBSTACLE, "a", np.array([0.0, -20.0, 100.0]), 2.0, albedo=0.2)  # against the sky
    c = contrast_dn(OPTICS, Effects(), spec, LEVEL_NORTH, AT, ob)
    assert c == pytest.approx(sphere_dn(ob, LEVEL_NORTH, spec) - 150.0)
    brighter = contrast_dn(OPTICS, Effects(exposure_gain=1.5), spec, LEVEL_NORTH, AT, ob)
    assert abs(brighter) > abs(c)  # a gain stretches the difference (until the sky saturates)
    beacon = RenderObject(BEACON, "destination", np.array([0.0, 0.0, 50.0]), 2.0)
    assert math.isnan(contrast_dn(OPTICS, Effects(), spec, LEVEL_NORTH, AT, beacon))


@pytest.mark.unit
def test_the_scorer_reports_misses_by_contrast():
    scorer = Scorer(OPTICS)
    faint = TruthObject("A", OBSTACLE, np.array([0.0, 0.0, 100.0]), 2.0, (0.0, 0.0), False, -8.0)
    plain = TruthObject("B", OBSTACLE, np.array([50.0, 0.0, 100.0]), 2.0, (200.0, 0.0), False, -120.0)
    for _ in range(4):
        scorer.add_frame([faint, plain], [])
    rates = scorer.summary()["miss_rate_by_contrast_dn"]
    assert rates["0-10"] == 1.0 and rates["80+"] == 1.0 and rates["20-40"] is None


@pytest.mark.unit
def test_the_detections_table_holds_each_object_in_view_and_each_false_detection():
    """A frame with one object detected (its centroid 0.5 px right), one missed, one occluded and
    one clutter blob: three rows, the occluded object none."""
    from harness.perception.types import Blob

    a = TruthObject("A", OBSTACLE, np.array([0.0, 0.0, 100.0]), 2.0, (0.0, 0.0), False, -50.0)
    b = TruthObject("B", OBSTACLE, np.array([40.0, 0.0, 100.0]), 2.0, (160.0, 0.0), False, -9.0)
    hidden = TruthObject("C", OBSTACLE, np.array([0.0, 0.0, 200.0]), 1.0, (0.0, 0.0), True, -50.0)
    blobs = [Blob(OBSTACLE, 0.5, 0.0, 0.5, 0.0, 50.0, (155, 115, 10, 10), False),
             Blob(OBSTACLE, -100.0, 90.0, -100.0, 90.0, 7.0, (57, 207, 4, 4), False)]  # fmt: skip
    log = DetectionLog(OPTICS.focal_px)
    log.add(0.25, [a, b, hidden], blobs, Scorer(OPTICS).add_frame([a, b, hidden], blobs))
    t = log.table()
    assert t["object"].tolist() == ["A", "B", ""] and t["detected"].tolist() == [1, 0, 1]
    assert t["error_u_px"][0] == pytest.approx(0.5) and math.isnan(t["error_u_px"][1])
    assert t["radius_px"][0] == pytest.approx(400 * 2 / math.sqrt(100**2 - 4))
    assert t["contrast_dn"].tolist()[:2] == [-50.0, -9.0] and t["u_px"][2] == -100.0
    assert set(t) == set(DETECTION_COLUMNS) and log.frames == 1


# ---------------------------------------------------------------- the fit


def synthetic_evidence(rng, frames=4000, law=(1.0, 2.5, 1.2, -0.3, 2.0, 0.0, -1.0, 0.0), noise_px=0.4):
    """A detections table drawn from a known Markov detection law, centroid noise (``noise_px``,
    or a function of the contrast) and false detections (Poisson, mean 2), and the frames in it."""
    log = []
    before = False
    w = np.asarray(law)
    for f in range(frames):
        r = math.exp(rng.uniform(-0.5, 3.5))
        contrast = -rng.uniform(5.0, 140.0)
        off = rng.uniform(0.0, 25.0)
        p = 1.0 / (1.0 + math.exp(-float(detection_features([before], [r], [contrast], [off])[0] @ w)))
        hit = rng.random() < p
        sigma = noise_px(contrast) if callable(noise_px) else noise_px
        du, dv = (rng.normal(0, sigma), rng.normal(0, sigma)) if hit else (math.nan, math.nan)
        log.append((f, 0.05 * f, "A", OBSTACLE, 100.0, r, off, contrast, int(hit), du, dv, 0.0, 0.0, 3.0))
        before = hit
        for _ in range(rng.poisson(2.0)):
            log.append((f, 0.05 * f, "", OBSTACLE, *(math.nan,) * 4, 1, math.nan, math.nan, 10.0, 20.0, 5.0))
    cols = list(zip(*log))
    table = {
        k: np.array(c, dtype=str if k in ("object", "kind") else float)
        for k, c in zip(DETECTION_COLUMNS, cols)
    }
    return table, frames


@pytest.mark.unit
def test_the_logistic_fit_recovers_the_law_that_drew_the_data():
    rng = np.random.default_rng(4)
    w_true = np.array([0.5, 2.0, -1.0, 0.0, 1.5, 0.0, -0.8, 0.0])
    x = detection_features(rng.integers(0, 2, 30000), np.exp(rng.uniform(-1, 3, 30000)),
                           rng.uniform(-150, 0, 30000), rng.uniform(0, 30, 30000))  # fmt: skip
    y = rng.random(30000) < 1 / (1 + np.exp(-(x @ w_true)))
    w = fit_logistic(x, y)
    # the features are collinear in part (log r and its square): compare the probabilities
    p_true, p_fit = 1 / (1 + np.exp(-(x @ w_true))), 1 / (1 + np.exp(-(x @ w)))
    assert np.max(np.abs(p_fit - p_true)) < 0.05
    assert len(w) == len(DETECTION_FEATURES)


@pytest.mark.unit
def test_previous_detection_is_the_same_objects_row_one_frame_before():
    table = {
        "frame": np.array([0, 0, 1, 1, 2, 3]),
        "object": np.array(["A", "B", "A", "", "A", "A"]),
        "detected": np.array([1, 0, 0, 1, 1, 1]),
    }
    assert previous_detected(table).tolist() == [0, 0, 1, 0, 0, 1]


def replayed(model, frames, rng, contrast=-60.0, radius_px=6.0):
    truth = [
        TruthObject(
            "A", OBSTACLE, np.array([0.0, 0.0, 100.0]), 100.0 * radius_px / 400.0, (0.0, 0.0), False, contrast
        )
    ]
    before, hits, false, errors = set(), 0, 0, []
    samples = model_draws(model, OPTICS)  # built once a run, as the replay does
    for _ in range(frames):
        blobs, before = draw_blobs(model, truth, OPTICS, rng, before, samples)
        hits += "A" in before
        false += len(blobs) - ("A" in before)
        errors += [b.u_px for b in blobs[:1]] if "A" in before else []
    return hits / frames, false / frames, np.array(errors)


@pytest.mark.unit
def test_a_fitted_model_replays_the_evidences_statistics():
    rng = np.random.default_rng(1)
    table, frames = synthetic_evidence(rng)
    scenario = load_scenario("paper", ('camera.model="rendered"',))
    model = fit_error_model([(table, frames)], [scenario])
    assert model.detection_counts[OBSTACLE][0] == frames and model.frames == frames
    # the false detections: Poisson(2) a frame, where the evidence put them
    assert sum(i * p for i, p in enumerate(model.false_count_law[OBSTACLE])) == pytest.approx(2.0, abs=0.1)
    hit_rate, false_rate, errors = replayed(model, 3000, np.random.default_rng(2))
    assert false_rate == pytest.approx(2.0, abs=0.15)
    # the replayed detection rate at one condition against the generating law's Markov chain:
    # p1 = P(hit | hit before), p0 = P(hit | miss before): stationary p0 / (1 - p1 + p0)
    w = np.asarray((1.0, 2.5, 1.2, -0.3, 2.0, 0.0, -1.0, 0.0))
    p0, p1 = (
        1 / (1 + math.exp(-float(detection_features([b], [6.0], [-60.0], [0.0])[0] @ w))) for b in (0, 1)
    )
    assert hit_rate == pytest.approx(p0 / (1 - p1 + p0), abs=0.05)
    # the centroid errors are the measured ones, resampled: their spread is the evidence's
    assert np.std(errors) == pytest.approx(0.4, rel=0.15)
    assert set(model.conditions) >= {"scene.terrain", "camera.detector", "obstacles.albedo"}


@pytest.mark.unit
def test_centroid_errors_are_drawn_for_the_objects_contrast():
    """Evidence whose faint obstacles' centroids scatter ten times more: so do the replay's."""
    rng = np.random.default_rng(8)
    table, frames = synthetic_evidence(rng, noise_px=lambda c: 2.0 if abs(c) < 40 else 0.2)
    model = fit_error_model([(table, frames)], [load_scenario("paper")])
    faint = replayed(model, 1500, np.random.default_rng(9), contrast=-15.0)[2]
    strong = replayed(model, 1500, np.random.default_rng(9), contrast=-100.0)[2]
    assert np.std(faint) == pytest.approx(2.0, rel=0.15) and np.std(strong) == pytest.approx(0.2, rel=0.15)


@pytest.mark.unit
def test_a_false_detection_is_not_drawn_on_an_object():
    """Evidence whose clutter lay where the replayed object now is: those draws are dropped (the
    scorer would count them as the object's detection, which the detection law holds already)."""
    rng = np.random.default_rng(6)
    table, frames = synthetic_evidence(rng, frames=300)
    model = fit_error_model([(table, frames)], [load_scenario("paper")])
    at_clutter = TruthObject("B", OBSTACLE, np.array([10.0, 20.0, 400.0]), 8.0, (10.0, 20.0), False, -60.0)
    away = TruthObject("B", OBSTACLE, np.array([-100.0, 20.0, 400.0]), 8.0, (-100.0, 20.0), False, -60.0)
    samples = model_draws(model, OPTICS)
    drawn_on = [len([b for b in draw_blobs(model, [at_clutter], OPTICS, rng, set(), samples)[0] if b.u_px == 10.0])
                for _ in range(200)]  # fmt: skip
    drawn_off = [len([b for b in draw_blobs(model, [away], OPTICS, rng, set(), samples)[0] if b.u_px == 10.0])
                 for _ in range(200)]  # fmt: skip
    assert sum(drawn_on) == 0 and np.mean(drawn_off) == pytest.approx(2.0, abs=0.3)


@pytest.mark.unit
def test_no_evidence_of_a_kind_means_it_is_never_detected_and_never_invented():
    rng = np.random.default_rng(3)
    table, frames = synthetic_evidence(rng, frames=200)
    model = fit_error_model([(table, frames)], [load_scenario("paper")])
    beacon = TruthObject("destination", BEACON, np.array([0.0, 0.0, 200.0]), 2.0, (0.0, 0.0))
    for _ in range(50):
        blobs, seen = draw_blobs(model, [beacon], OPTICS, rng, set())  # the samples built each time
        assert "destination" not in seen and all(b.kind == OBSTACLE for b in blobs)
    assert set(KINDS) == set(model.detection)


@pytest.mark.unit
def test_a_sweeps_declared_ranges_widen_the_models_conditions():
    sweep = SimpleNamespace(
        grid={"scene.cloud_cover": [0.2, 0.5], "scene.terrain": ["fields"]},
        random={
            "obstacles.1.albedo": SimpleNamespace(dist="uniform", low=0.05, high=0.5),
            "obstacles.0.albedo": SimpleNamespace(dist="uniform", low=0.1, high=0.7),
            "wind.speed_mps": SimpleNamespace(dist="uniform", low=0.0, high=2.0),
            "scene.haze": SimpleNamespace(dist="normal", mean=0.1, std=0.01),
        },
    )
    assert declared_support(sweep) == {"scene.cloud_cover": (0.2, 0.5), "obstacles.albedo": (0.05, 0.7)}


# ---------------------------------------------------------------- the model file and the conditions


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    rng = np.random.default_rng(5)
    table, frames = synthetic_evidence(rng, frames=300)
    scenario = load_scenario(
        "paper", ('camera.model="rendered"', 'scene.terrain="fields"', "scene.cloud_cover=0.5")
    )
    path = tmp_path_factory.mktemp("model") / "model.json"
    fit_error_model([(table, frames)], [scenario], "synthetic", {"scene.cloud_cover": (0.3, 0.6)}).save(path)
    return path


@pytest.mark.unit
def test_a_model_file_round_trips(model_file):
    model = load_error_model(model_file)
    assert model.source == "synthetic" and model.conditions["scene.cloud_cover"] == [0.3, 0.6]
    assert json.loads(model_file.read_text())["format"].endswith("perception error model")


@pytest.mark.unit
@pytest.mark.parametrize(
    "settings, message",
    [
        ((), "needs camera.error_model"),
        (('camera.error_model="{missing}"',), "camera.error_model = '{missing}': no such file"),
        (('camera.error_model="{bad}"',), "not a perception error model"),
        (('camera.error_model="{model}"', 'scene.terrain="hills"'), "scene.terrain = 'hills' (the model saw 'fields')"),
        (('camera.error_model="{model}"', 'scene.terrain="fields"', "scene.cloud_cover=0.9"),
         "scene.cloud_cover = 0.9 (the model saw 0.3 to 0.6)"),
    ],
)  # fmt: skip
def test_an_error_model_outside_its_conditions_or_missing_is_bad_input(
    model_file, tmp_path, settings, message
):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    paths = dict(model=model_file, missing=tmp_path / "none.json", bad=bad)
    settings = tuple(s.format(**paths) for s in settings)
    with pytest.raises(ScenarioError, match=None) as info:
        load_scenario("paper", ('camera.model="error-model"', *settings))
    assert message.format(**paths) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.unit
@pytest.mark.parametrize("law", [[0.5, 0.4], [1.2, -0.2], [], "many", None])
def test_a_model_whose_false_count_law_is_no_law_is_bad_input(model_file, tmp_path, law):
    data = json.loads(model_file.read_text())
    data["false_count_law"]["obstacle"] = law
    damaged = tmp_path / "damaged.json"
    damaged.write_text(json.dumps(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper", ('camera.model="error-model"', f'camera.error_model="{damaged}"'))
    message = str(info.value)
    assert "false_count_law['obstacle']" in message and "summing to 1" in message and "\n" not in message


@pytest.mark.unit
def test_a_frames_false_count_is_numpys_choice_from_the_law(model_file):
    """The replay draws a frame's false-detection count from the law's cumulative sum and one
    uniform: the same draws, from the same stream, as numpy's Generator.choice with the law."""
    model = load_error_model(model_file)
    draws = model_draws(model, OPTICS)
    law = model.false_count_law[OBSTACLE]
    mine, numpys = np.random.default_rng(21), np.random.default_rng(21)
    got = [bisect.bisect_right(draws.kinds[OBSTACLE].false_cdf, mine.random()) for _ in range(5000)]
    assert got == [int(numpys.choice(len(law), p=law)) for _ in range(5000)]
    assert len(set(got)) > 3  # a law of several counts, not a constant


@pytest.mark.unit
def test_a_replayed_detection_probability_is_the_fitted_laws(model_file):
    """The replay's per-object probability in plain floats against the model's vectorised law."""
    from harness.perception.error_model import _detection_probability

    model = load_error_model(model_file)
    rng = np.random.default_rng(11)
    before, radius = rng.integers(0, 2, 500), np.exp(rng.uniform(-4, 6, 500))
    contrast, off = rng.uniform(-150, 150, 500), rng.uniform(0, 60, 500)
    contrast[::7] = np.nan  # a beacon's
    for kind in KINDS:
        expected = model.detection_probability(kind, detection_features(before, radius, contrast, off))
        w = tuple(model.detection[kind])
        got = [
            _detection_probability(w, float(b), r, c, o) for b, r, c, o in zip(before, radius, contrast, off)
        ]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


@pytest.mark.loop
def test_a_model_inside_its_conditions_flies(model_file):
    from harness.sim.closed_loop import run

    scenario = load_scenario(
        "paper",
        ('camera.model="error-model"', f'camera.error_model="{model_file}"', 'scene.terrain="fields"',
         "scene.cloud_cover=0.4", "duration_s=3"),
    )  # fmt: skip
    result = run(scenario, "pointmass", "nmpc")
    p = result.summary.perception
    assert p["frames"] == 60 and p["false_detections_per_frame"] > 0.5  # the model's Poisson(2)
    assert result.detections is not None and len(result.detections["frame"]) > 60


# ---------------------------------------------------------------- compare


def summaries(rng, n, shift=0.0):
    out = {}
    for i in range(n):
        margin = rng.normal(5.0 + shift, 2.0)
        out[f"r{i}"] = SimpleNamespace(
            robustness=SimpleNamespace(no_collision_m=margin, overall=margin / 10),
            passed=margin > 0,
            wall_time_s=10.0,
            perception={"false_detections_per_frame": 1.0, "misses": 3},
        )
    return out


@pytest.mark.unit
def test_compare_tells_a_shifted_campaign_from_a_like_one():
    rng = np.random.default_rng(0)
    like = compare_campaigns(summaries(rng, 40), summaries(rng, 40))
    shifted = compare_campaigns(summaries(rng, 40), summaries(rng, 40, shift=3.0))
    assert like["matches"] and not shifted["matches"]
    ks = [t for t in shifted["tests"] if t["quantity"] == "no_collision_m"][0]
    assert ks["p_value"] < 0.01 and ks["model_median"] > ks["rendered_median"]
    assert like["speedup"] == pytest.approx(1.0)
    assert like["run_for_run"]["shared"] == 40  # the same ids: r0 ... r39
    rendered, model = summaries(rng, 3), summaries(rng, 3)
    model["r1"].passed = not rendered["r1"].passed
    model["r0"].passed, model["r2"].passed = rendered["r0"].passed, rendered["r2"].passed
    assert compare_campaigns(rendered, model)["run_for_run"] == {"shared": 3, "passed_differently": ["r1"]}


# ---------------------------------------------------------------- end to end


@pytest.mark.campaign
def test_fit_fly_and_compare_from_the_command_line(tmp_path, capsys):
    """A small rendered campaign over clutter, the model fitted from it, the same campaign flown
    on the model; the model's false detections a frame are the rendered camera's."""
    sweep = tmp_path / "tiny.toml"
    sweep.write_text(
        'name = "tiny"\nscenario = "paper"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\nsamples = 2\n'
        '[grid]\n"duration_s" = [4.0]\n"camera.detector" = ["contrast"]\n"scene.terrain" = ["fields"]\n'
        '"camera.width_px" = [160]\n"camera.height_px" = [120]\n"camera.focal_px" = [173.75]\n'
        '[random]\n"scene.cloud_cover" = {dist = "uniform", low = 0.3, high = 0.6}\n'
    )
    rendered, flown = tmp_path / "rendered", tmp_path / "model"
    assert main(
        ["batch", str(sweep), "--out", str(rendered), "--workers", "1", "--set", 'camera.model="rendered"']
    ) in (0, 1)
    assert main(["perception", "fit", str(rendered)]) == 0
    out = capsys.readouterr().out
    model = rendered / "perception-model.json"
    assert f"-> {model}" in out and "scene.cloud_cover 0.3-0.6" in out
    settings = ["--set", 'camera.model="error-model"', "--set", f'camera.error_model="{model}"']
    assert main(["batch", str(sweep), "--out", str(flown), "--workers", "1", *settings]) in (0, 1)
    status = main(["perception", "compare", str(rendered), str(flown)])
    result = json.loads((flown / "perception-compare.json").read_text())
    assert status == (0 if result["matches"] else 1)
    per = result["perception"]["false_detections_per_frame"]
    assert per["model"] == pytest.approx(per["rendered"], rel=0.2)
    assert main(["perception", "fit", str(tmp_path)]) == 2  # no campaign there
    assert main(["perception", "fit", str(rendered), "--out", str(tmp_path / "new" / "m.json")]) == 0
    assert (tmp_path / "new" / "m.json").is_file()
    assert main(["perception", "fit", str(rendered), "--out", str(tmp_path)]) == 2  # a folder
