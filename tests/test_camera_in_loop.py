"""The camera in the loop end to end: rendered runs pass where the geometric ones do,
measurement quality in the summary, latency through the tracker, the onboard video,
bad input."""

import numpy as np
import pytest

from harness.cli import main
from harness.config.scenario import load_scenario
from harness.perception import World
from harness.perception.rendered import RenderedPerception

RENDERED = ('camera.model="rendered"',)


@pytest.fixture(scope="module")
def paper_rendered(flown_run):
    return flown_run("paper", "pointmass", "nmpc", *RENDERED)


@pytest.mark.loop
def test_paper_passes_with_the_rendered_camera(paper_rendered):
    s = paper_rendered.summary
    assert s.passed, s.explanation
    q = s.perception
    assert q["frames"] == len(paper_rendered.trace["t_s"]) and q["detections"] > 0
    assert q["pixel_error_px_median"] < 0.3 and q["swaps"] == 0 and q["blobs_dropped"] == 0
    # the trace holds each object's true and detected image points
    tr = paper_rendered.trace
    seen = np.isfinite(tr["img_static_det_u_px"])
    assert seen.any()
    err = np.hypot(
        tr["img_static_det_u_px"][seen] - tr["img_static_true_u_px"][seen],
        tr["img_static_det_v_px"][seen] - tr["img_static_true_v_px"][seen],
    )
    assert np.median(err) < 1.0  # area centroid vs the centre's projection: the ellipse offset is small


@pytest.mark.loop
@pytest.mark.slow
@pytest.mark.parametrize("plant", ["pointmass", "jsbsim"])
@pytest.mark.parametrize("name", ["paper", "mirror", "head-on", "slalom", "heading-off"])
def test_geometries_pass_on_both_plants_with_the_rendered_camera(flown_run, name, plant):
    s = flown_run(name, plant, "nmpc", *RENDERED).summary  # paper on the point mass: the fixture's run
    assert s.passed, s.explanation


@pytest.mark.loop
@pytest.mark.slow
def test_in_the_plain_scene_the_loop_sees_what_the_class_detector_sees(flown_run):
    """The paper's first 60 s with the rendered camera (the static obstacle, then the moving one
    in view): the detected image points of each object agree with the class detector's to a
    tenth of a pixel in median wherever both detect it, and the run ends the same way."""
    sets = ('camera.model="rendered"', "duration_s=60.0")
    classes = flown_run("paper", "pointmass", "nmpc", *sets)
    contrast = flown_run("paper", "pointmass", "nmpc", *sets, 'camera.detector="contrast"')
    assert contrast.summary.outcome == classes.summary.outcome
    compared = 0
    for name in ("static", "moving", "destination"):
        a, b = (
            np.column_stack([r.trace[f"img_{name}_det_{c}_px"] for c in "uv"]) for r in (classes, contrast)
        )
        seen, both = np.isfinite(a).all(axis=1), np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        if seen.any():
            compared += 1
            assert both.sum() > 0.9 * seen.sum(), name
            assert np.median(np.hypot(*(a[both] - b[both]).T)) < 0.1, name
    assert compared >= 2
    for key in ("no_collision_m", "visibility_deg"):
        assert getattr(contrast.summary.robustness, key) == pytest.approx(
            getattr(classes.summary.robustness, key), abs=0.5
        ), key


def _frames(scenario, ticks):
    from harness.plants.pointmass import PointMassPlant

    plant, perception = PointMassPlant(scenario), RenderedPerception(scenario)
    state = plant.reset()
    dest = np.asarray(scenario.destination.position_m, float)
    out = []
    for _ in range(ticks):
        world = World(state.time_s, dest, {o.name: o.position_m for o in scenario.obstacles})
        out.append(perception.perceive(state, world))
        state = plant.step((9.81, 0.0), scenario.control_dt_s)
    return out, perception


@pytest.mark.unit
def test_same_seed_same_frames_with_noise():
    sc = load_scenario("paper", (*RENDERED, "camera.noise_dn=6.0"))
    a, _ = _frames(sc, 5)
    b, _ = _frames(sc, 5)
    assert all(x.frame.image.tobytes() == y.frame.image.tobytes() for x, y in zip(a, b))
    c, _ = _frames(load_scenario("paper", (*RENDERED, "camera.noise_dn=6.0", "seed=1")), 5)
    assert a[-1].frame.image.tobytes() != c[-1].frame.image.tobytes()


@pytest.mark.unit
def test_the_smallest_frame_renders_and_detects_with_distortion():
    sc = load_scenario("paper", (*RENDERED, "camera.width_px=8", "camera.height_px=8", "camera.k1=0.1"))
    ticks, _ = _frames(sc, 2)
    assert ticks[-1].frame.image.shape == (8, 8)


@pytest.mark.unit
def test_latency_reaches_the_tracker_late():
    """The capture time travels with a frame: with 0.2 s latency the tracker has seen only
    frames captured 0.2 s or more before the control time."""
    sc = load_scenario("paper", (*RENDERED, "camera.latency_s=0.2", "uav.position_m=[-560.0, -35.0, 75.0]"))
    ticks, perception = _frames(sc, 30)
    assert len(perception.queue) == 4  # 0.2 s at 20 Hz still in flight
    assert perception.last_capture.frame.capture_time_s == pytest.approx(29 * 0.05 - 0.2)


@pytest.mark.cli
@pytest.mark.parametrize("camera", ["geometric", "rendered"])
def test_video_is_written_and_reads_back(tmp_path, camera):
    """Key frames by the obstacles' true names on both cameras (the rendered one's tracks are
    anonymous: the video reads what perception detected from its trace columns)."""
    import imageio_ffmpeg

    out = tmp_path / "run"
    settings = ["--set", f'camera.model="{camera}"']
    code = main(
        ["run", "paper", "--plant", "pointmass", "--set", "duration_s=5", *settings, "--no-figures",
         "--out", str(out), "--video"]
    )  # fmt: skip
    assert code == 1  # 5 s do not reach the destination: a timeout
    reader = imageio_ffmpeg.read_frames(str(out / "camera.mp4"))
    meta = next(reader)
    frames = sum(1 for _ in reader)
    assert meta["size"] == (640, 480) and meta["fps"] >= 20 and frames == 100
    assert (out / "frames" / "end.png").is_file()
    # key frames per obstacle, at the times the trace gives: its first detection, and its closest
    # approach among the frames that see it
    import json

    import numpy as np

    from harness.sim.outputs import read_trace

    times, trace = json.loads((out / "frames" / "key-frames.json").read_text()), read_trace(out / "trace.csv")
    assert trace["img_static_det_u_px"][np.isfinite(trace["img_static_det_u_px"])].size > 50
    for name in ("static", "moving"):
        seen = np.isfinite(trace[f"img_{name}_det_u_px"])
        if not seen.any():
            assert f"first-detection-{name}" not in times
            continue
        t = trace["t_s"][seen]
        assert times[f"first-detection-{name}"] == pytest.approx(t[0], abs=0.051)
        assert times[f"closest-approach-{name}"] == pytest.approx(
            t[np.argmin(trace[f"sep_{name}_m"][seen])], abs=0.051
        )
        assert (out / "frames" / f"closest-approach-{name}.png").is_file()
    from harness.report import build_report

    html_path, _ = build_report(out, tmp_path / "report")
    html = html_path.read_text()
    assert "Onboard camera at the key events" in html
    if camera == "geometric":  # no noise: identically zero
        assert "detected minus true image point" not in html
    assert '<video controls preload="metadata" src="../run/camera.mp4">' in html  # embedded, and linked


@pytest.mark.cli
def test_an_odd_frame_size_is_padded_in_the_video(tmp_path):
    import cv2
    import imageio_ffmpeg

    out = tmp_path / "run"
    size = ["--set", "camera.width_px=641", "--set", "camera.height_px=9"]
    code = main(["run", "paper", "--plant", "pointmass", "--set", "duration_s=0.5", "--no-figures", *size,
                 "--out", str(out), "--video"])  # fmt: skip
    assert code == 1  # a 0.5 s timeout
    reader = imageio_ffmpeg.read_frames(str(out / "camera.mp4"))
    meta = next(reader)
    assert meta["size"] == (648, 16) and sum(1 for _ in reader) == 10  # padded to 8 x 8 blocks
    assert cv2.imread(str(out / "frames" / "end.png")).shape == (9, 641, 3)  # the key frames are not


@pytest.mark.cli
def test_two_laws_on_one_video_path_keep_their_own_key_frames(tmp_path):
    out = tmp_path / "run"
    code = main(["run", "paper", "--plant", "pointmass", "--controller", "nmpc,pid", "--set", "duration_s=0.5",
                 "--no-figures", "--out", str(out), "--video", str(tmp_path / "clip.mp4")])  # fmt: skip
    assert code == 1  # a 0.5 s timeout
    assert (tmp_path / "clip-nmpc.mp4").is_file() and (tmp_path / "clip-pid.mp4").is_file()
    for law in ("nmpc", "pid"):  # in each run's folder, where its report looks; none overwritten
        assert (out / law / "frames" / "end.png").is_file()
    assert not (tmp_path / "frames").exists()


@pytest.mark.cli
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", 'camera.model="pinhole"'], "key 'camera.model'"),
        (
            ["--set", "camera.width_px=20000", "--video"],
            "--video: expected camera.width_px and camera.height_px of at most 4096 px",
        ),
        (["--set", "camera.k1=0.9"], "key 'camera.k1'"),
        (
            ["--set", RENDERED[0], "--set", "camera.width_px=1"],
            "key 'camera.width_px': Input should be greater than or equal to 8",
        ),
        (
            ["--set", RENDERED[0], "--set", "camera.height_px=1"],
            "key 'camera.height_px': Input should be greater than or equal to 8",
        ),
        (["--video", "somewhere/"], "--video"),
        (["--video", "clip.avi"], "expected a .mp4 file"),
    ],
)
def test_bad_camera_input_exits_2(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "somewhere").mkdir()
    code = main(["run", "paper", "--plant", "pointmass", "--no-figures", "--out", "out", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.cli
def test_video_under_a_file_exits_2_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    code = main(
        ["run", "paper", "--plant", "pointmass", "--no-figures", "--out", "out", "--video", "afile/v.mp4"]
    )
    assert code == 2 and "--video" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.unit
def test_an_occluded_destination_is_not_visible():
    """An obstacle on the line of sight hides the beacon: not detected, the scene's destination
    is predicted from the waypoint, and the truth knows it was hidden (no miss is counted)."""
    from harness.perception.rendered import occluded

    hide = (*RENDERED, "obstacles=[{name = 'wall', position_m = [-400.0, -26.667, 80.0], radius_m = 8.0}]")
    sc = load_scenario("paper", hide)
    ticks, perception = _frames(sc, 3)
    last = ticks[-1]
    assert not last.destination_detected and not last.scene.destination.visible
    objects = perception._objects(*_state_and_world(sc))
    assert occluded(objects) == [False, True]  # the wall is seen, the beacon is hidden
    assert perception.summary()["destination_misses"] == 0


def _state_and_world(scenario):
    from harness.plants.pointmass import PointMassPlant

    state = PointMassPlant(scenario).reset()
    dest = np.asarray(scenario.destination.position_m, float)
    return state, World(0.0, dest, {o.name: o.position_m for o in scenario.obstacles})
