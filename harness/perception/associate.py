"""Association: anonymous detections -> tracks with ids; and the truth's score of the pipeline.

    frame (capture time, camera pose) -> detect.py -> Blob (no identity)
    range sensor -> RangeReturn -> pair_ranges (by bearing) -> (Blob, range | None)
    ImageTracker.step:  tracks predicted to the capture time -> projected into the capture
                        camera (image point + 2x2 innovation covariance) -> Mahalanobis gate
                        -> linear_sum_assignment -> update / hit / birth / coast / death
    predict_to(control time) -> scene_obstacles (confirmed tracks only) -> Scene

    truth -> Scorer.add_frame (pixel error, misses, false detections, merges, splits,
             swaps) -> summary()     the truth scores the pipeline, it never reaches a track

Each track is harness.perception.tracker's constant-velocity filter (same state, covariance and
noise keys), under an id ("T1", "T2", ... in birth order, tentative tracks included)
instead of the obstacle's true name. Decisions:

- Confirmation: a track is born tentative on an unassigned *ranged* detection (an unranged
  one has no position to start from) and is confirmed at its ``confirm_frames``-th hit; a
  tentative track dies at its second miss, so it needs ``confirm_frames`` hits within its
  first ``confirm_frames + 1`` frames. A confirmed track coasts ``coast_s`` after its last hit.
- Innovation covariance in pixels: S = P_pos J J^T + (1 + area/10) I, J the projection's
  Jacobian at the predicted point (the position covariance is isotropic, so the camera's
  rotation drops out). The area term: the centroid of a blob that is merged, clipped or
  partly hidden moves by a fraction of its size, more for a larger blob.
- A ranged detection assigned to a track updates it only if its range agrees with the
  track's predicted range (squared error over P_pos + position_noise^2 below ``gate_chi2``):
  the image gate cannot tell two objects on one line of sight apart, and a merged blob
  paired with the other object's range would otherwise pull the track tens of metres.
  A disagreeing range, or none, still counts as a hit.
- Frames are taken in capture order; ``predict_to`` moves tracks to the control time
  without changing the filter's state (the next frame predicts from its own time).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache, cached_property

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment

from controllers.types import ImageObject
from harness.config.scenario import Tracker as TrackerConfig
from harness.perception.camera import norm
from harness.perception.tracker import cv_initial_covariance, cv_predict, cv_update
from harness.perception.types import BEACON, OBSTACLE, Blob, Kind, Optics

_UNGATED = 1e9  # cost of a pair outside the gate: any set of gated pairs is cheaper
_MIN_DEPTH_M = 1.0  # a track closer than this in front of the camera is not imaged
_PIXEL_NOISE_PX2 = 1.0
_TENTATIVE_MAX_MISSES = 2
_FEW_BLOBS = 12  # up to this many a frame, a blob's tests in Python beat numpy's per-call overhead
RANGE_BANDS_M = ((0.0, 50.0), (50.0, 100.0), (100.0, 200.0), (200.0, 300.0), (300.0, math.inf))
# |contrast| against the background, grey levels: the plain scene's obstacles stand 65-135 DN off it
CONTRAST_BANDS_DN = ((0.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 80.0), (80.0, math.inf))


def _assign(cost: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """The optimal assignment among the pairs with cost below ``gate`` (rows, columns)."""
    if cost.size == 0:
        return []
    if cost.shape == (1, 1):  # the common case: one candidate, nothing to optimise
        return [(0, 0)] if cost[0, 0] < gate else []
    rows, cols = linear_sum_assignment(np.where(cost < gate, cost, _UNGATED))
    return [(i, j) for i, j in zip(rows, cols) if cost[i, j] < gate]


def _centre_ray(blob: Blob, focal_px: float) -> np.ndarray:
    """Unit camera-frame ray of the blob's corrected centre (the sphere's centre direction)."""
    ray = np.array([blob.u_centre_px, blob.v_centre_px, focal_px])
    return ray / norm(ray)


# ---------------------------------------------------------------- range returns


@dataclass(frozen=True)
class RangeReturn:
    """One return of the range sensor: direction (unit vector, camera frame) and range."""

    bearing_cam: np.ndarray
    range_m: float


@njit(cache=True)
def _bearing_angles_deg(centres_px, bearings, focal_px):
    """The angle between each blob's centre ray (u, v, f) and each return's bearing, degrees
    (only the gate and the angles' order matter: an ulp of rounding changes neither)."""
    out = np.empty((centres_px.shape[0], bearings.shape[0]))
    for i in range(centres_px.shape[0]):
        u, v = centres_px[i, 0], centres_px[i, 1]
        n = math.sqrt(u * u + v * v + focal_px * focal_px)
        for j in range(bearings.shape[0]):
            bx, by, bz = bearings[j, 0], bearings[j, 1], bearings[j, 2]
            m = math.sqrt(bx * bx + by * by + bz * bz)
            out[i, j] = math.degrees(
                math.acos(max(-1.0, min(1.0, (u * bx + v * by + focal_px * bz) / (n * m))))
            )
    return out


def pair_ranges(
    blobs: Sequence[Blob], returns: Sequence[RangeReturn], optics_focal_px: float, gate_deg: float
) -> list[float | None]:
    """Each obstacle blob's range, from the return nearest in bearing within ``gate_deg``; each
    return serves one blob (optimal assignment on the angles). Beacon blobs get None: the
    destination's depth comes from the waypoint."""
    out: list[float | None] = [None] * len(blobs)
    index = [i for i, b in enumerate(blobs) if b.kind == OBSTACLE]
    if not index or not returns:
        return out
    centres = np.array([(blobs[i].u_centre_px, blobs[i].v_centre_px) for i in index], float)
    bearings = np.array([r.bearing_cam for r in returns], float)
    angle_deg = _bearing_angles_deg(centres, bearings, float(optics_focal_px))
    for i, j in _assign(angle_deg, gate_deg):
        out[index[i]] = float(returns[j].range_m)
    return out


# ---------------------------------------------------------------- tracks


@dataclass(frozen=True)
class ImageTrack:
    """One anonymous obstacle track (NED; covariance 2x2 over (position, velocity) per axis).
    ``name`` is its id, "T1", "T2", ... as harness.perception.tracker.Track's is the obstacle's name."""

    name: str
    time_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    covariance: np.ndarray
    last_hit_s: float
    hits: int
    misses: int  # frames without a detection since birth: what ends a tentative track
    confirmed: bool
    blob: Blob | None = None  # the detection assigned in the latest frame; None when coasting

    @property
    def hit(self) -> bool:
        """Detected in the latest frame (else coasting)."""
        return self.blob is not None

    def predicted_position(self, time_s: float) -> np.ndarray:
        return self.position_ned_m + self.velocity_ned_mps * (time_s - self.time_s)


def _camera(track_position_ned_m, camera_axes_ned, camera_position_ned_m) -> np.ndarray:
    return np.asarray(camera_axes_ned) @ (track_position_ned_m - np.asarray(camera_position_ned_m, float))


def _predicted(track: ImageTrack, time_s: float, config: TrackerConfig) -> ImageTrack:
    pos, vel, P = cv_predict(
        track.position_ned_m,
        track.velocity_ned_mps,
        track.covariance,
        time_s - track.time_s,
        config.accel_noise_mps2,
    )
    return ImageTrack(
        track.name, time_s, pos, vel, P, track.last_hit_s, track.hits, track.misses, track.confirmed, None
    )  # dataclasses.replace costs several times this, a few times a frame


def _gate_costs(track: ImageTrack, axes, origin, focal_px: float, centres, noise) -> list[float]:
    """nu' S^-1 nu of each blob (its centre, its noise in px^2) against the track's image point,
    S = P_pos J J^T + noise I with J the projection's Jacobian there; inf for every blob if the
    track is not imaged. Plain floats: a frame holds a few blobs, and these only gate and rank
    (an ulp changes neither)."""
    x, y, z = _camera(track.position_ned_m, axes, origin).tolist()
    if z <= _MIN_DEPTH_M:
        return [math.inf] * len(centres)
    k, xz, yz = focal_px / z, x / z, y / z
    p = float(track.covariance[0, 0])
    s00, s01, s11 = p * k * k * (1.0 + xz * xz), p * k * k * xz * yz, p * k * k * (1.0 + yz * yz)
    u0, v0 = k * x, k * y
    out = []
    for (u, v), n in zip(centres, noise):  # 2 x 2: Cramer's rule
        nu0, nu1, a, d = u - u0, v - v0, s00 + n, s11 + n
        out.append((d * nu0 * nu0 - 2.0 * s01 * nu0 * nu1 + a * nu1 * nu1) / (a * d - s01 * s01))
    return out


def _back_projected(blob: Blob, range_m: float, axes, origin, focal_px: float) -> np.ndarray:
    return np.asarray(origin, float) + np.asarray(axes).T @ (range_m * _centre_ray(blob, focal_px))


@dataclass(frozen=True)
class ImageTracker:
    """All tracks and the next id: the tracker's whole memory, replaced by each ``step``."""

    tracks: tuple[ImageTrack, ...] = ()
    next_id: int = 1

    @property
    def confirmed(self) -> tuple[ImageTrack, ...]:
        return tuple(t for t in self.tracks if t.confirmed)

    def step(
        self,
        frame_time_s: float,
        camera_axes_ned: np.ndarray,
        camera_position_ned_m: np.ndarray,
        blobs_with_ranges: Sequence[tuple[Blob, float | None]],
        focal_px: float,
        config: TrackerConfig,
    ) -> ImageTracker:
        """The tracks after one frame captured at ``frame_time_s`` from the given camera pose.
        Only obstacle blobs are associated; the beacon is the destination's, not a track's."""
        axes, origin = camera_axes_ned, camera_position_ned_m
        detections = [(b, r) for b, r in blobs_with_ranges if b.kind == OBSTACLE]
        predicted = [_predicted(t, frame_time_s, config) for t in self.tracks]
        centres = [(b.u_centre_px, b.v_centre_px) for b, _ in detections]
        noise = [_PIXEL_NOISE_PX2 + b.area_px / 10.0 for b, _ in detections]
        cost = [_gate_costs(track, axes, origin, focal_px, centres, noise) for track in predicted]
        assigned = dict(_assign(np.array(cost).reshape(len(predicted), len(detections)), config.gate_chi2))

        tracks = []
        for i, track in enumerate(predicted):
            if i in assigned:
                blob, range_m = detections[assigned[i]]
                tracks.append(_hit(track, blob, range_m, axes, origin, focal_px, config))
            elif (coasting := _missed(track, config)) is not None:
                tracks.append(coasting)
        next_id, used = self.next_id, set(assigned.values())
        r = config.position_noise_m**2
        for j, (blob, range_m) in enumerate(detections):
            if j in used or range_m is None:
                continue
            z = _back_projected(blob, range_m, axes, origin, focal_px)
            P0 = cv_initial_covariance(r) if config.enabled else np.diag([r, 0.0])
            confirmed = config.confirm_frames <= 1
            tracks.append(
                ImageTrack(
                    f"T{next_id}", frame_time_s, z, np.zeros(3), P0, frame_time_s, 1, 0, confirmed, blob
                )
            )
            next_id += 1
        return ImageTracker(tuple(tracks), next_id)


def _hit(track: ImageTrack, blob, range_m, axes, origin, focal_px, config: TrackerConfig) -> ImageTrack:
    r = config.position_noise_m**2
    pos, vel, P = track.position_ned_m, track.velocity_ned_mps, track.covariance
    if range_m is not None:
        predicted_range_m = norm(_camera(pos, axes, origin))
        if (range_m - predicted_range_m) ** 2 < config.gate_chi2 * (P[0, 0] + r):
            z = _back_projected(blob, range_m, axes, origin, focal_px)
            pos, vel, P = (
                cv_update(pos, vel, P, z, r) if config.enabled else (z, np.zeros(3), np.diag([r, 0.0]))
            )
    hits = track.hits + 1
    confirmed = track.confirmed or hits >= config.confirm_frames
    return ImageTrack(
        track.name, track.time_s, pos, vel, P, track.time_s, hits, track.misses, confirmed, blob
    )


def _missed(track: ImageTrack, config: TrackerConfig) -> ImageTrack | None:
    """The track coasting through a frame without its detection, or None once it is dead."""
    if track.confirmed:
        alive = track.time_s - track.last_hit_s <= config.coast_s
    else:
        alive = track.misses + 1 < _TENTATIVE_MAX_MISSES
    return replace(track, misses=track.misses + 1) if alive else None


def predict_to(
    tracks: Iterable[ImageTrack], time_s: float, config: TrackerConfig | None = None
) -> tuple[ImageTrack, ...]:
    """The tracks moved to ``time_s`` (the control time: frames arrive late). Their covariance
    grows by the process noise when ``config`` is given; the filter's own state is untouched."""
    accel = config.accel_noise_mps2 if config is not None else 0.0
    out = []
    for t in tracks:
        pos, vel, P = cv_predict(t.position_ned_m, t.velocity_ned_mps, t.covariance, time_s - t.time_s, accel)
        out.append(replace(t, time_s=time_s, position_ned_m=pos, velocity_ned_mps=vel, covariance=P))
    return tuple(out)


def scene_obstacles(
    tracks: Iterable[ImageTrack], time_s: float, camera_axes_ned, camera_position_ned_m, focal_px: float
) -> tuple[ImageObject, ...]:
    """The confirmed tracks as the controller's obstacles, predicted to ``time_s`` and seen from
    the camera pose at that time. ``visible``: detected in the latest frame."""
    out = []
    for t in tracks:
        if not t.confirmed:
            continue
        x, y, z = _camera(t.predicted_position(time_s), camera_axes_ned, camera_position_ned_m)
        if z > _MIN_DEPTH_M:
            velocity = tuple(map(float, t.velocity_ned_mps))
            out.append(ImageObject(t.name, focal_px * x / z, focal_px * y / z, float(z), velocity, t.hit))
    return tuple(out)


# ---------------------------------------------------------------- truth scoring


@dataclass(frozen=True)
class TruthObject:
    """One object as the truth sees it in one frame. ``centroid_px``: the analytic centre of its
    image ellipse (u, v, undistorted), None when it is not in view; ``occluded``: hidden by a
    nearer object (such an object is no opportunity to detect, its miss is no miss)."""

    name: str
    kind: Kind
    centre_cam_m: np.ndarray
    radius_m: float
    centroid_px: tuple[float, float] | None
    occluded: bool = False
    contrast_dn: float = math.nan  # an obstacle's grey level less the background's behind it

    @cached_property  # asked for several times a frame: the scorer's bands, the log, radius_px
    def range_m(self) -> float:
        return norm(self.centre_cam_m)

    def radius_px(self, focal_px: float) -> float:
        """The image radius of the sphere's disc near the axis (inf with the camera inside it)."""
        d, r = self.range_m, self.radius_m
        return focal_px * r / math.sqrt(d * d - r * r) if d > r else math.inf


@dataclass(frozen=True)
class FrameScore:
    """One frame's score. ``matched``: each in-view truth's blob index (None: none);
    ``errors_px``: blob centroid vs analytic centroid, for the unoccluded truths whose blob is
    theirs alone and inside the frame (merges and clipped blobs are counted, not measured)."""

    matched: dict[str, int | None]
    errors_px: dict[str, float]
    misses: tuple[str, ...]
    false_blobs: tuple[int, ...]  # the blobs that are no truth's candidate
    merges: int
    splits: int
    swaps: tuple[str, ...]  # ids of the tracks whose majority truth changed in this frame

    @property
    def false_detections(self) -> int:
        return len(self.false_blobs)


@dataclass(frozen=True)
class BlobArrays:
    """A frame's blobs as arrays: a frame of clutter holds a hundred of them."""

    obstacle: np.ndarray  # (n,) bool: an obstacle's blob, else a beacon's (a kind test on strings costs more)
    uv: np.ndarray  # (n, 2) area centroids
    bbox: np.ndarray  # (n, 4) col, row, width, height

    @classmethod
    def of(cls, blobs: Sequence[Blob]) -> BlobArrays:
        numbers = np.array([(b.u_px, b.v_px, *b.bbox_px) for b in blobs], float).reshape(-1, 6)
        return cls(np.array([b.kind == OBSTACLE for b in blobs], bool), numbers[:, :2], numbers[:, 2:])

    def subset(self, index: np.ndarray) -> BlobArrays:
        """The blobs at ``index`` (repeats allowed), in its order."""
        return BlobArrays(self.obstacle[index], self.uv[index], self.bbox[index])


def _band(value: float, bands=RANGE_BANDS_M) -> str:
    for (_, hi), label in zip(bands, _band_labels(bands)):
        if value < hi:
            return label
    raise AssertionError(value)


@cache
def _band_labels(bands) -> tuple[str, ...]:
    return tuple(f"{lo:g}-{hi:g}" if math.isfinite(hi) else f"{lo:g}+" for lo, hi in bands)


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


@njit(cache=True)
def _candidate_hits(points, uv, bbox, obstacle, margin_px):
    """(truths, blobs): a blob of the truth's kind whose centroid lies within the truth's reach of
    its point, or whose bbox grown by ``margin_px`` holds its distorted point. ``points`` rows: u,
    v, reach, col, row, obstacle (1.0) or beacon. The arithmetic is numpy's, element by element
    (libm's hypot, as np.hypot), so it agrees with a vectorised test to the bit."""
    hits = np.zeros((points.shape[0], uv.shape[0]), np.bool_)
    for i in range(points.shape[0]):
        u, v, reach, col, row, is_obstacle = points[i]
        for j in range(uv.shape[0]):
            if obstacle[j] != (is_obstacle == 1.0):
                continue
            c0, r0, w, h = bbox[j, 0], bbox[j, 1], bbox[j, 2], bbox[j, 3]
            inside = (
                c0 - margin_px <= col <= c0 + w - 1 + margin_px
                and r0 - margin_px <= row <= r0 + h - 1 + margin_px
            )
            hits[i, j] = math.hypot(uv[j, 0] - u, uv[j, 1] - v) <= reach or inside
    return hits


class Scorer:
    """Accumulates the truth's score of the pipeline frame by frame (see ``add_frame``).

    A blob is a truth object's candidate if it has the object's kind and its bbox (in the
    distorted image, grown by ``match_px``) contains the object's analytic centroid, or its
    centroid lies within the object's image radius (or ``match_px``) of it; each object takes
    its nearest candidate. Identity: each confirmed track is labelled each frame with the
    nearest in-view obstacle within ``track_gate_px`` of its image point; a swap is a change of
    the majority label over the track's last ``swap_window`` labels."""

    def __init__(
        self, optics: Optics, match_px: float = 3.0, track_gate_px: float = 20.0, swap_window: int = 5
    ):
        self.optics, self.match_px, self.track_gate_px = optics, match_px, track_gate_px
        self.swap_window = swap_window
        self.frames = self.detections = self.false_detections = self.merges = self.splits = self.swaps = 0
        self.errors_px: dict[Kind, list[float]] = {OBSTACLE: [], BEACON: []}
        self.opportunities: Counter = Counter()  # (kind, band)
        self.missed: Counter = Counter()
        self.opportunities_by_contrast: Counter = Counter()  # (kind, |contrast| band)
        self.missed_by_contrast: Counter = Counter()
        self._labels: dict[str, deque] = {}
        self._majority: dict[str, str] = {}
        self._on_obstacle: Counter = Counter()  # per confirmed track: frames near an obstacle ...
        self._off_obstacle: Counter = Counter()  # ... and frames near none (clutter's track)
        self._first_seen_s: dict[str, float] = {}  # per obstacle: its first frame in view
        self._confirmed_after_s: dict[str, float] = {}  # ... to the first confirmed track on it

    def _distorted(self, u_px: float, v_px: float) -> tuple[float, float]:
        """(col, row) of an undistorted image point in the rendered image (radial k1, k2)."""
        o = self.optics
        cx, cy = o.principal_point_px
        if not (o.k1 or o.k2):
            return cx + u_px, cy + v_px  # s is 1 exactly
        r2 = (u_px**2 + v_px**2) / o.focal_px**2
        s = 1.0 + o.k1 * r2 + o.k2 * r2**2
        return cx + u_px * s, cy + v_px * s

    def candidates(self, truth: TruthObject, blobs: Sequence[Blob] | BlobArrays) -> list[int]:
        """The blobs that are ``truth``'s candidates (the class docstring), in index order; a blob
        that is no in-view object's candidate is a false detection."""
        return self.frame_candidates([truth], blobs)[0]

    def frame_candidates(
        self, truths: Sequence[TruthObject], blobs: Sequence[Blob] | BlobArrays
    ) -> list[list[int]]:
        """``candidates`` of each of ``truths`` (in view) among the same blobs."""
        m = self.match_px + 0.5  # pixel i covers [i - 0.5, i + 0.5]
        f = self.optics.focal_px
        if not isinstance(blobs, BlobArrays) and len(blobs) <= _FEW_BLOBS:
            # the same tests blob by blob (math.hypot may differ from np.hypot in the last bit,
            # which moves a candidate only on the reach's circle itself)
            out = []
            for truth in truths:
                u, v = truth.centroid_px
                reach = max(self.match_px, truth.radius_px(f))
                col, row = self._distorted(u, v)
                out.append(
                    [
                        j
                        for j, b in enumerate(blobs)
                        if b.kind == truth.kind
                        and (
                            math.hypot(b.u_px - u, b.v_px - v) <= reach
                            or (
                                b.bbox_px[0] - m <= col <= b.bbox_px[0] + b.bbox_px[2] - 1 + m
                                and b.bbox_px[1] - m <= row <= b.bbox_px[1] + b.bbox_px[3] - 1 + m
                            )
                        )
                    ]
                )
            return out
        if not truths:
            return []
        if not isinstance(blobs, BlobArrays):
            blobs = BlobArrays.of(blobs)
        points = np.array(
            [(*t.centroid_px, max(self.match_px, t.radius_px(f)), *self._distorted(*t.centroid_px),
              t.kind == OBSTACLE) for t in truths],
            float,
        )  # fmt: skip
        out: list[list[int]] = [[] for _ in truths]
        rows, cols = np.nonzero(_candidate_hits(points, blobs.uv, blobs.bbox, blobs.obstacle, m))
        for i, j in zip(rows.tolist(), cols.tolist()):  # row by row, each row's in index order
            out[i].append(j)
        return out

    def add_frame(
        self,
        truth: Sequence[TruthObject],
        blobs: Sequence[Blob],
        tracks: Mapping[str, tuple[float, float]] | None = None,
        time_s: float | None = None,
    ) -> FrameScore:
        """Score one frame. ``tracks``: each confirmed track's image point at the frame's capture
        time (e.g. from ``scene_obstacles`` at that time and pose); ``time_s``: that time, for the
        delay from an obstacle's first frame in view to its first confirmed track."""
        in_view = [t for t in truth if t.centroid_px is not None]
        if time_s is not None:
            for t in in_view:
                if t.kind == OBSTACLE and not t.occluded:
                    self._first_seen_s.setdefault(t.name, time_s)
        candidates = dict(zip((t.name for t in in_view), self.frame_candidates(in_view, blobs)))
        matched: dict[str, int | None] = {}
        for t in in_view:
            u, v = t.centroid_px
            dist = {j: math.hypot(blobs[j].u_px - u, blobs[j].v_px - v) for j in candidates[t.name]}
            matched[t.name] = min(dist, key=dist.get) if dist else None
        visible = [t for t in in_view if not t.occluded]
        owners = Counter(matched[t.name] for t in visible if matched[t.name] is not None)
        errors, misses, splits = {}, [], 0
        for t in visible:
            j = matched[t.name]
            self.opportunities[t.kind, _band(t.range_m)] += 1
            contrast = None if math.isnan(t.contrast_dn) else _band(abs(t.contrast_dn), CONTRAST_BANDS_DN)
            if contrast is not None:
                self.opportunities_by_contrast[t.kind, contrast] += 1
            if j is None:
                misses.append(t.name)
                self.missed[t.kind, _band(t.range_m)] += 1
                if contrast is not None:
                    self.missed_by_contrast[t.kind, contrast] += 1
                continue
            if owners[j] == 1 and not blobs[j].touches_edge:
                errors[t.name] = math.hypot(
                    blobs[j].u_px - t.centroid_px[0], blobs[j].v_px - t.centroid_px[1]
                )
                self.errors_px[t.kind].append(errors[t.name])
            others = {matched[o.name] for o in in_view if o.name != t.name}
            splits += len([k for k in candidates[t.name] if k not in others]) >= 2
        candidate_blobs = {j for js in candidates.values() for j in js}
        score = FrameScore(
            matched,
            errors,
            tuple(misses),
            tuple(j for j in range(len(blobs)) if j not in candidate_blobs),
            len([j for j, n in owners.items() if n >= 2]),
            splits,
            self._follow_tracks(in_view, tracks or {}, time_s),
        )
        self.frames += 1
        self.detections += len(blobs)
        self.false_detections += score.false_detections
        self.merges += score.merges
        self.splits += score.splits
        self.swaps += len(score.swaps)
        return score

    def _follow_tracks(
        self, in_view: Sequence[TruthObject], tracks: Mapping[str, tuple[float, float]], time_s: float | None
    ) -> tuple[str, ...]:
        """The tracks whose majority obstacle changed this frame; on the way, each in-frame track
        is counted on an obstacle or on none, and an obstacle's first confirmed track timed."""
        obstacles = [t for t in in_view if t.kind == OBSTACLE]
        half_w, half_h = self.optics.width_px / 2, self.optics.height_px / 2
        swapped = []
        for track_id, (u, v) in tracks.items():
            dist = {t.name: math.hypot(t.centroid_px[0] - u, t.centroid_px[1] - v) for t in obstacles}
            nearest = min(dist, key=dist.get) if dist else None
            if nearest is None or dist[nearest] > self.track_gate_px:
                if abs(u) <= half_w and abs(v) <= half_h:
                    self._off_obstacle[track_id] += 1
                continue
            self._on_obstacle[track_id] += 1
            if time_s is not None and nearest in self._first_seen_s:
                self._confirmed_after_s.setdefault(nearest, time_s - self._first_seen_s[nearest])
            labels = self._labels.setdefault(track_id, deque(maxlen=self.swap_window))
            labels.append(nearest)
            counts = Counter(labels)
            previous = self._majority.get(track_id)
            top = max(counts.values())
            majority = previous if counts.get(previous) == top else counts.most_common(1)[0][0]
            if previous is not None and majority != previous:
                swapped.append(track_id)
            self._majority[track_id] = majority
        return tuple(swapped)

    def summary(self) -> dict:
        """JSON-ready totals (None where there is nothing to measure)."""
        bands = [_band(lo) for lo, _ in RANGE_BANDS_M]
        rate = {
            b: (self.missed[OBSTACLE, b] / n if (n := self.opportunities[OBSTACLE, b]) else None)
            for b in bands
        }
        by_contrast = {
            b: (
                self.missed_by_contrast[OBSTACLE, b] / n
                if (n := self.opportunities_by_contrast[OBSTACLE, b])
                else None
            )
            for b in (_band(lo, CONTRAST_BANDS_DN) for lo, _ in CONTRAST_BANDS_DN)
        }
        obstacle_errors, beacon_errors = self.errors_px[OBSTACLE], self.errors_px[BEACON]
        return {
            "pixel_error_px_median": _percentile(obstacle_errors, 50),
            "pixel_error_px_p95": _percentile(obstacle_errors, 95),
            "frames": self.frames,
            "detections": self.detections,
            "misses": sum(n for (kind, _), n in self.missed.items() if kind == OBSTACLE),
            "false_detections": self.false_detections,
            "merges": self.merges,
            "splits": self.splits,
            "swaps": self.swaps,
            "miss_rate_by_range_m": rate,
            "opportunities_by_range_m": {b: self.opportunities[OBSTACLE, b] for b in bands},
            # the obstacle's contrast against what lies behind it (TruthObject.contrast_dn)
            "miss_rate_by_contrast_dn": by_contrast,
            "destination_misses": sum(n for (kind, _), n in self.missed.items() if kind == BEACON),
            "destination_frames_in_view": sum(
                n for (kind, _), n in self.opportunities.items() if kind == BEACON
            ),
            "destination_pixel_error_px_median": _percentile(beacon_errors, 50),
            "false_detections_per_frame": self.false_detections / self.frames if self.frames else None,
            # a confirmed track that spent most of its frames in view near no obstacle: clutter's
            "false_tracks_confirmed": sum(
                n > self._on_obstacle[track] for track, n in self._off_obstacle.items()
            ),
            "seen_to_confirmed_s": dict(sorted(self._confirmed_after_s.items())),
        }
