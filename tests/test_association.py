"""Association of anonymous detections to tracks, range pairing, and the truth's score, on
synthetic blobs projected from known positions (no renderer)."""

import json
import math

import numpy as np
import pytest

from harness.config.scenario import Tracker
from harness.perception.associate import (
    ImageTracker,
    RangeReturn,
    Scorer,
    TruthObject,
    pair_ranges,
    predict_to,
    scene_obstacles,
)
from harness.perception.types import BEACON, OBSTACLE, Blob, Optics

pytestmark = pytest.mark.unit

F = 695.0
OPTICS = Optics(F, 640, 480)
LEVEL_NORTH = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # right=east, down, forward=north
ORIGIN = np.zeros(3)
DT = 0.1  # 10 Hz frames


def blob_at(u, v, radius_px, kind=OBSTACLE):
    """A round blob centred at (u, v) px from the principal point (no distortion)."""
    cx, cy = OPTICS.principal_point_px
    c0, r0 = math.floor(cx + u - radius_px), math.floor(cy + v - radius_px)
    size = math.ceil(2 * radius_px) + 1
    return Blob(kind, u, v, u, v, math.pi * radius_px**2, (c0, r0, size, size), False)


def blob_of(p_cam, radius_m, kind=OBSTACLE):
    x, y, z = p_cam
    return blob_at(F * x / z, F * y / z, F * radius_m / z, kind)


def merged(a: Blob, b: Blob) -> Blob:
    """One blob for two touching ones: area-weighted centroid, union of the boxes."""
    w = a.area_px / (a.area_px + b.area_px)
    u, v = w * a.u_px + (1 - w) * b.u_px, w * a.v_px + (1 - w) * b.v_px
    c0, r0 = min(a.bbox_px[0], b.bbox_px[0]), min(a.bbox_px[1], b.bbox_px[1])
    c1 = max(a.bbox_px[0] + a.bbox_px[2], b.bbox_px[0] + b.bbox_px[2])
    r1 = max(a.bbox_px[1] + a.bbox_px[3], b.bbox_px[1] + b.bbox_px[3])
    return Blob(OBSTACLE, u, v, u, v, a.area_px + b.area_px, (c0, r0, c1 - c0, r1 - r0), False)


def ranged(p_cam):
    return RangeReturn(p_cam / np.linalg.norm(p_cam), float(np.linalg.norm(p_cam)))


def truth_of(name, p_cam, radius_m, occluded=False, kind=OBSTACLE):
    x, y, z = p_cam
    return TruthObject(name, kind, np.asarray(p_cam, float), radius_m, (F * x / z, F * y / z), occluded)


def step(tracker, t, camera_pos, blobs_with_ranges, cfg, axes=LEVEL_NORTH):
    return tracker.step(t, axes, camera_pos, blobs_with_ranges, F, cfg)


def tracked_single(cfg, seconds=15.0, p0=(300.0, 20.0, -10.0), v=(-4.0, -1.5, 0.0)):
    """Camera flying north at 10 m/s, one obstacle moving at constant velocity."""
    p0, v = np.array(p0), np.array(v)
    tracker = ImageTracker()
    history = []
    for k in range(round(seconds / DT) + 1):
        t = k * DT
        cam = np.array([10.0 * t, 0.0, 0.0])
        p_cam = LEVEL_NORTH @ (p0 + v * t - cam)
        tracker = step(tracker, t, cam, [(blob_of(p_cam, 3.0), float(np.linalg.norm(p_cam)))], cfg)
        history.append(tracker)
    return history, p0 + v * t, v, t


def test_single_moving_obstacle_confirmed_once_and_velocity_converges():
    cfg = Tracker(confirm_frames=3)
    history, p_end, v, _ = tracked_single(cfg)
    assert [len(h.confirmed) for h in history[:3]] == [0, 0, 1]
    assert {t.name for h in history for t in h.tracks} == {"T1"}
    (track,) = history[-1].confirmed
    np.testing.assert_allclose(track.velocity_ned_mps, v, atol=0.05)
    np.testing.assert_allclose(track.position_ned_m, p_end, atol=0.05)


def test_disabled_tracker_takes_obstacles_as_static():
    history, p_end, _, _ = tracked_single(Tracker(enabled=False), seconds=3.0)
    (track,) = history[-1].confirmed
    np.testing.assert_array_equal(track.velocity_ned_mps, np.zeros(3))
    np.testing.assert_allclose(track.position_ned_m, p_end, atol=1e-9)


def test_latency_predict_to_moves_by_velocity_times_delay():
    cfg = Tracker()
    history, _, v, t = tracked_single(cfg)
    state = history[-1]
    (late,) = predict_to(state.confirmed, t + 0.25, cfg)
    (track,) = state.confirmed
    np.testing.assert_allclose(
        late.position_ned_m - track.position_ned_m, track.velocity_ned_mps * 0.25, atol=1e-9
    )
    np.testing.assert_allclose(late.position_ned_m - track.position_ned_m, v * 0.25, atol=0.02)
    assert late.covariance[0, 0] > track.covariance[0, 0] and state.confirmed[0].time_s == t
    cam = np.array([10.0 * (t + 0.25), 0.0, 0.0])
    (obstacle,) = scene_obstacles((late,), t + 0.25, LEVEL_NORTH, cam, F)
    x, y, z = LEVEL_NORTH @ (late.position_ned_m - cam)
    assert obstacle.name == "T1" and obstacle.visible
    assert (obstacle.u_px, obstacle.v_px, obstacle.depth_m) == pytest.approx((F * x / z, F * y / z, z))


def crossing(seconds=12.0):
    """A (150 m) moving right and B (200 m) moving left cross in the image at t = 6 s; their blobs
    merge while they touch. Yields (t, truth, blobs_with_ranges, blobs) per frame."""
    for k in range(round(seconds / DT) + 1):
        t = k * DT
        pa, pb = np.array([-30 + 5 * t, 0.0, 150.0]), np.array([40 - 20 / 3 * t, 0.0, 200.0])
        a, b = blob_of(pa, 2.0), blob_of(pb, 2.0)
        touching = abs(a.u_px - b.u_px) < math.sqrt(a.area_px / math.pi) + math.sqrt(b.area_px / math.pi)
        blobs = [merged(a, b)] if touching else [a, b]
        ranges = pair_ranges(blobs, [ranged(pa), ranged(pb)], F, 1.0)
        yield t, [truth_of("A", pa, 2.0), truth_of("B", pb, 2.0)], list(zip(blobs, ranges)), blobs


def nearest_track(points, truth):
    return min(points, key=lambda i: math.dist(points[i], truth.centroid_px))


def test_crossing_obstacles_merge_separate_and_are_tracked_again():
    cfg, scorer, tracker = Tracker(), Scorer(OPTICS), ImageTracker()
    merged_frames, ids = 0, {}
    for t, truth, with_ranges, blobs in crossing():
        tracker = step(tracker, t, ORIGIN, with_ranges, cfg)
        points = {
            o.name: (o.u_px, o.v_px) for o in scene_obstacles(tracker.tracks, t, LEVEL_NORTH, ORIGIN, F)
        }
        scorer.add_frame(truth, blobs, points)
        merged_frames += len(blobs) == 1
        for track in tracker.confirmed:  # a merged blob paired with the other's range moves no track
            truth_ned = [LEVEL_NORTH.T @ obj.centre_cam_m for obj in truth]
            assert min(np.linalg.norm(track.position_ned_m - p) for p in truth_ned) < 0.5
        if round(t / DT) in (40, 120):  # well before and after the crossing
            assert len(points) == 2
            for obj in truth:
                track_id = nearest_track(points, obj)
                assert math.dist(points[track_id], obj.centroid_px) < 2.0
                ids.setdefault(obj.name, []).append(track_id)
    summary = scorer.summary()
    assert 3 <= merged_frames <= 10 and summary["merges"] == merged_frames
    assert summary["misses"] == 0 and summary["false_detections"] == 0
    swapped = ids["A"][0] != ids["A"][1]
    assert (summary["swaps"] > 0) == swapped


def test_one_frame_false_detection_is_never_confirmed():
    cfg = Tracker(confirm_frames=3)
    p = np.array([0.0, 0.0, 200.0])
    tracker, seen = ImageTracker(), set()
    for k in range(20):
        detections = [(blob_of(p, 3.0), 200.0)]
        if k == 10:
            clutter = np.array([-40.0, 30.0, 120.0])
            detections.append((blob_of(clutter, 1.0), float(np.linalg.norm(clutter))))
        tracker = step(tracker, k * DT, ORIGIN, detections, cfg)
        seen |= {t.name for t in tracker.tracks}
    assert seen == {"T1", "T2"}
    assert [t.name for t in tracker.tracks] == ["T1"] and tracker.tracks[0].confirmed


def test_lost_track_coasts_then_dies_after_coast_s():
    cfg = Tracker(coast_s=1.0)
    p, v = np.array([100.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0])
    tracker = ImageTracker()
    for k in range(31):  # detected until t = 3 s
        p_cam = LEVEL_NORTH @ (p + v * k * DT)
        tracker = step(tracker, k * DT, ORIGIN, [(blob_of(p_cam, 2.0), float(np.linalg.norm(p_cam)))], cfg)
    for k in range(31, 45):
        tracker = step(tracker, k * DT, ORIGIN, [], cfg)
        if k == 39:  # 0.9 s after the last hit: coasting on its velocity
            (track,) = tracker.tracks
            assert track.blob is None and track.confirmed
            np.testing.assert_allclose(track.position_ned_m, p + v * 3.9, atol=0.05)
    assert tracker.tracks == ()


def test_gate_rejects_a_detection_far_from_the_prediction():
    cfg = Tracker()
    p_cam = np.array([10.0, 5.0, 150.0])
    tracker = ImageTracker()
    for k in range(10):
        tracker = step(tracker, k * DT, ORIGIN, [(blob_of(p_cam, 2.0), 150.3)], cfg)
    far = blob_of(p_cam + np.array([12.0, 0.0, 0.0]), 2.0)  # 55 px to the right, same range
    after = step(tracker, 10 * DT, ORIGIN, [(far, 150.8)], cfg)
    track = after.tracks[0]
    assert track.name == "T1" and track.blob is None and track.hits == tracker.tracks[0].hits
    assert [t.name for t in after.tracks] == ["T1", "T2"] and not after.tracks[1].confirmed
    near = blob_of(p_cam + np.array([0.3, 0.0, 0.0]), 2.0)  # 1.4 px off: inside the gate
    after = step(tracker, 10 * DT, ORIGIN, [(near, 150.3)], cfg)
    assert [t.name for t in after.tracks] == ["T1"] and after.tracks[0].blob == near


def test_pair_ranges_by_bearing_each_return_once():
    def at_deg(deg):
        return np.array([math.sin(math.radians(deg)), 0.0, math.cos(math.radians(deg))])

    b0, b1 = blob_of(100 * at_deg(0.0), 1.0), blob_of(100 * at_deg(0.6), 1.0)
    lonely, beacon = blob_of(100 * at_deg(10.0), 1.0), blob_of(100 * at_deg(0.0), 1.0, BEACON)
    # greedy would give b0 the 0.3 deg return and leave b1 1.1 deg from the other one
    returns = [
        RangeReturn(at_deg(0.3), 80.0),
        RangeReturn(at_deg(-0.5), 90.0),
        RangeReturn(at_deg(20.0), 5.0),
    ]
    assert pair_ranges([b0, b1, lonely, beacon], returns, F, 1.0) == [90.0, 80.0, None, None]
    assert pair_ranges([b0, b1], [RangeReturn(at_deg(0.4), 80.0)], F, 1.0) == [None, 80.0]  # b1 is nearer
    assert pair_ranges([b0], [], F, 1.0) == [None]


def test_scorer_counts_on_a_constructed_sequence():
    scorer = Scorer(OPTICS)
    a = lambda u: truth_of("A", np.array([u * 80 / F, 0.0, 80.0]), 2.0)
    b = lambda u, occluded=False: truth_of("B", np.array([u * 150 / F, 0.0, 150.0]), 2.0, occluded)
    dest = truth_of("destination", np.array([0.0, -30.0, 400.0]), 2.0, kind=BEACON)
    scores = []
    for k in range(10):
        ua, ub = (-100.0, 100.0) if k < 3 else (40.0, 50.0) if k == 3 else (0.0, 100.0)
        truth = [a(ua), b(ub, occluded=k == 9)]
        blobs = [blob_at(ua + 0.3, 0.4, 8.0)]  # A's centroid 0.5 px off
        if k < 3:
            blobs.append(blob_at(ub, 0.5, 5.0))
        elif k == 3:
            blobs = [blob_at(45.0, 0.0, 12.0)]  # A and B as one blob: a merge
        elif k in (5, 6, 7, 8):
            blobs.append(blob_at(ub, -0.5, 1.5))
        # k == 4: B in view, unoccluded, no blob: a miss; k == 9: B hidden, no blob: no miss
        if k == 6:
            blobs.append(blob_at(-250.0, 150.0, 3.0))  # a false detection
        if k < 2:
            truth.append(dest)
            if k == 0:
                blobs.append(blob_at(*dest.centroid_px, 2.0, BEACON))
        # T1 follows A, then (from k = 4) B: one swap once B is its majority over 5 frames
        tracks = {"T1": (ua, 0.0) if k < 4 else (ub, 0.0)}
        if k < 4:
            tracks["T2"] = (ub, 0.0)
        scores.append(scorer.add_frame(truth, blobs, tracks))
    s = scorer.summary()
    counts = {key: s[key] for key in ("frames", "misses", "false_detections", "merges", "splits", "swaps")}
    assert counts == {"frames": 10, "misses": 1, "false_detections": 1, "merges": 1, "splits": 0, "swaps": 1}
    assert scores[4].misses == ("B",) and scores[3].merges == 1 and scores[6].false_detections == 1
    assert [i for i, sc in enumerate(scores) if sc.swaps] == [6] and scores[6].swaps == ("T1",)
    assert s["detections"] == sum(3 if k in (0, 6) else 1 if k in (3, 4, 9) else 2 for k in range(10))
    assert s["pixel_error_px_median"] == pytest.approx(0.5) and s["pixel_error_px_p95"] is not None
    assert s["miss_rate_by_range_m"] == {
        "0-50": None,
        "50-100": 0.0,
        "100-200": 1 / 9,
        "200-300": None,
        "300+": None,
    }
    assert s["destination_misses"] == 1 and s["destination_frames_in_view"] == 2
    json.dumps(s, allow_nan=False)


def test_scorer_split_and_empty_summary():
    scorer = Scorer(OPTICS)
    assert scorer.summary()["pixel_error_px_median"] is None
    a = truth_of("A", np.array([0.0, 0.0, 20.0]), 2.0)  # 70 px image radius
    halves = [blob_at(-30.0, 0.0, 20.0), blob_at(30.0, 0.0, 20.0)]
    score = scorer.add_frame([a], halves)
    assert (score.splits, score.false_detections, score.merges, score.misses) == (1, 0, 0, ())


def test_scorer_counts_clutters_tracks_and_times_the_first_confirmed_track():
    """A confirmed track that sits on no obstacle for most of its frames in view is a false track;
    the delay from an obstacle's first frame in view to the first confirmed track on it is timed;
    a track outside the frame counts neither way."""
    scorer = Scorer(OPTICS)
    a = truth_of("A", np.array([0.0, 0.0, 100.0]), 2.0)
    for k in range(10):
        t = 1.0 + 0.1 * k
        tracks = {"T9": (-200.0, 120.0)}  # on clutter: nothing within the gate
        if k >= 3:
            tracks["T1"] = (1.0, 0.0)  # on A, confirmed from the fourth frame
        if k >= 8:
            tracks["T5"] = (900.0, 0.0)  # outside the frame
        scorer.add_frame([a], [blob_at(0.0, 0.0, 6.0)], tracks, t)
    s = scorer.summary()
    assert s["false_tracks_confirmed"] == 1
    assert s["seen_to_confirmed_s"] == {"A": pytest.approx(0.3)}
    assert s["false_detections_per_frame"] == 0.0
    json.dumps(s, allow_nan=False)
    assert Scorer(OPTICS).summary()["false_detections_per_frame"] is None


@pytest.mark.parametrize("optics", [OPTICS, Optics(F, 640, 480, k1=-0.2, k2=0.05)])
def test_a_few_blobs_get_the_same_candidates_blob_by_blob_as_over_arrays(optics):
    from harness.perception.associate import _FEW_BLOBS, BlobArrays

    rng = np.random.default_rng(4)
    scorer = Scorer(optics)
    compared = 0
    for _ in range(300):
        n = int(rng.integers(1, _FEW_BLOBS + 1))
        blobs = [
            blob_at(*rng.normal(0.0, 60.0, 2), rng.uniform(0.5, 15.0), rng.choice([OBSTACLE, BEACON]))
            for _ in range(n)
        ]
        near, z = blobs[int(rng.integers(n))], rng.uniform(40.0, 400.0)  # a truth by some blob
        u, v = near.u_px + rng.normal(0.0, 4.0), near.v_px + rng.normal(0.0, 4.0)
        p = np.array([u * z / F, v * z / F, z])
        truth = truth_of("A", p, rng.uniform(1.0, 8.0), kind=rng.choice([OBSTACLE, BEACON]))
        few = scorer.candidates(truth, blobs)
        assert few == scorer.candidates(truth, BlobArrays.of(blobs))
        compared += len(few)
    assert compared > 50  # candidates were found, not only empty lists


@pytest.mark.parametrize("optics", [OPTICS, Optics(F, 640, 480, k1=-0.2, k2=0.05)])
def test_a_frames_candidates_over_many_blobs_are_each_objects_own_test(optics):
    """The compiled pass over all of a frame's objects against each object's test written with
    numpy over the blobs (the class docstring's rule), blob for blob."""
    from harness.perception.associate import BlobArrays

    rng = np.random.default_rng(12)
    scorer = Scorer(optics)
    m = scorer.match_px + 0.5
    found = 0
    for _ in range(200):
        blobs = [
            blob_at(*rng.normal(0.0, 80.0, 2), rng.uniform(0.5, 15.0), rng.choice([OBSTACLE, BEACON]))
            for _ in range(int(rng.integers(13, 40)))
        ]
        truths = []
        for name in "ABC":
            near, z = blobs[int(rng.integers(len(blobs)))], rng.uniform(40.0, 400.0)
            u, v = near.u_px + rng.normal(0.0, 4.0), near.v_px + rng.normal(0.0, 4.0)
            truths.append(truth_of(name, np.array([u * z / F, v * z / F, z]), rng.uniform(1.0, 8.0),
                                   kind=rng.choice([OBSTACLE, BEACON])))  # fmt: skip
        arrays = BlobArrays.of(blobs)
        kinds = np.array([b.kind for b in blobs])
        for truth, got in zip(truths, scorer.frame_candidates(truths, blobs)):
            u, v = truth.centroid_px
            reach = max(scorer.match_px, truth.radius_px(F))
            col, row = scorer._distorted(u, v)
            c0, r0, w, h = arrays.bbox.T
            near = np.hypot(arrays.uv[:, 0] - u, arrays.uv[:, 1] - v) <= reach
            inside = (c0 - m <= col) & (col <= c0 + w - 1 + m) & (r0 - m <= row) & (row <= r0 + h - 1 + m)
            assert got == np.flatnonzero((kinds == truth.kind) & (near | inside)).tolist()
            found += len(got)
    assert found > 100
