"""A perception error model: the rendered camera's errors as statistics, fitted from the
detections tables of rendered runs and replayed without frames (the perception error models of
safety validation, after Piazzoni et al.).

    fit (``fit_error_model``), per kind of object (obstacle, beacon):
        detection   P(detected | detected in the previous frame, image radius, |contrast|,
                    off-axis angle): a logistic regression on DETECTION_FEATURES
        centroid    the measured centroid errors (u, v) by image radius and |contrast|, as samples
        false       the number of false detections in a frame (its empirical law) and where
                    they lie (u, v, area), kept as samples
        conditions  the scene, detector and camera of the runs: the model holds only there

    replay (``ErrorModelPerception``, camera.model = "error-model"): the rendered camera's
    pipeline unchanged (range sensor, frame queue, latency and drops, association, tracker,
    scorer) with one step replaced: instead of render + detect, blobs drawn from the model
    about each object's analytic image, plus drawn false detections.

Decisions where the literature leaves a choice:
- The detection law is Markov in the frame: whether the object was detected in the previous
  frame is a feature. A detector loses a low-contrast obstacle for many frames running, not
  frame by frame at random, and the tracker's confirmation and coasting see the difference.
- Range enters through the image radius (the obstacle's radius over its range): the fit then
  carries across obstacles of another size. The radius and its square are features: the
  contrast detector loses both the smallest blobs and the largest.
- Centroid errors and false detections are resampled, not fitted to a law: their tails (a
  centroid pulled by clutter, a cloud edge taken for an obstacle) are what matter to the tracker.
- Latency is not a parameter: the frame queue and the tracker are the rendered camera's own,
  so the time from the first pixel to a confirmed track follows from the detection law.
- No merges: two objects' discs that overlap are drawn as two blobs (an occluded one as none).
- A drawn false detection that falls on an object is not drawn: the scorer would take it for the
  object's blob, and the evidence counted such coincidences as detections already (a clutter blob
  on an obstacle is its detection there), so drawing them again detects twice.
"""

from __future__ import annotations

import bisect
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from harness.perception.associate import BlobArrays, Scorer, TruthObject
from harness.perception.camera import off_axis_deg
from harness.perception.rendered import RenderedPerception
from harness.perception.types import BEACON, OBSTACLE, Blob, Optics
from harness.sim.random_streams import stream

FORMAT = "ibvs-harness perception error model"
VERSION = 2  # 2: centroid errors by image radius and contrast
DETECTION_FEATURES = (
    "1", "detected before", "log r", "log r ^ 2", "|c| / 100", "(|c| / 100) ^ 2", "off-axis / 30 deg",
    "log r x |c| / 100",
)  # fmt: skip
RADIUS_BANDS_PX = (0.0, 1.5, 3.0, 6.0, 12.0, 24.0, 48.0, math.inf)
CENTROID_CONTRAST_BANDS_DN = (0.0, 20.0, 40.0, 80.0, math.inf)  # |contrast|; a beacon's (none) counts as 0
SAMPLES_KEPT = 2000  # per band (centroid errors) and per kind (false detections)
RIDGE = 1e-2  # the logistic regression's L2 weight (the intercept free): keeps separable data finite
# the conditions a model is fitted in and replayed in: exact keys, and keys within the fit's range
EXACT_KEYS = ("scene.terrain", "camera.detector", "camera.width_px", "camera.height_px", "camera.focal_px")
RANGED_KEYS = (
    "scene.cloud_cover", "scene.sun_elevation_deg", "scene.sun_azimuth_deg", "scene.haze",
    "camera.noise_dn", "camera.exposure_gain", "obstacles.albedo",
)  # fmt: skip
KINDS = (OBSTACLE, BEACON)


class ErrorModelError(ValueError):
    """A model file that cannot be read, or a scenario outside the model's conditions."""


@dataclass(frozen=True)
class ErrorModel:
    detection: dict[str, list[float]]  # kind -> coefficients on DETECTION_FEATURES
    detection_counts: dict[str, list[int]]  # kind -> [opportunities, detected]
    centroid_errors_px: dict[str, list[list[list[float]]]]  # kind -> cell (_cell) -> [[du, dv], ...]
    false_count_law: dict[str, list[float]]  # kind -> P(n false detections in a frame), n = 0, 1, ...
    false_blobs: dict[str, list[list[float]]]  # kind -> [[u, v, area], ...]
    conditions: dict[str, list]  # key -> the values seen (EXACT_KEYS) or [min, max] (RANGED_KEYS)
    runs: int
    frames: int
    source: str = ""

    def save(self, path: Path) -> None:
        from harness.sim.outputs import write_atomic

        write_atomic(Path(path), json.dumps({"format": FORMAT, "version": VERSION, **asdict(self)}) + "\n")

    def detection_probability(self, kind: str, features: np.ndarray) -> np.ndarray:
        return _sigmoid(features @ np.asarray(self.detection[kind]))

    def outside(self, scenario) -> list[str]:
        """The scenario's settings that lie outside the conditions the model was fitted in."""
        out = []
        for key in EXACT_KEYS:
            value = _setting(scenario, key)
            if value not in self.conditions[key]:
                seen = ", ".join(map(repr, self.conditions[key]))
                out.append(f"{key} = {value!r} (the model saw {seen})")
        for key in RANGED_KEYS:
            lo, hi = self.conditions[key]
            values = _setting(scenario, key)
            for v in values if isinstance(values, list) else [values]:
                if not lo - 1e-9 <= v <= hi + 1e-9:
                    out.append(f"{key} = {v:g} (the model saw {lo:g} to {hi:g})")
        return out


def _setting(scenario, key: str):
    if key == "obstacles.albedo":
        return [o.albedo for o in scenario.obstacles]
    section, name = key.split(".")
    return getattr(getattr(scenario, section), name)


def conditions_of(scenarios: Sequence, declared: Mapping[str, tuple[float, float]] = {}) -> dict[str, list]:
    """The settings of the runs: each exact key's values, each ranged key's [min, max], widened
    to the range the campaign declared for it (``declared``: the support its draws came from)."""
    out = {key: sorted({_setting(s, key) for s in scenarios}) for key in EXACT_KEYS}
    for key in RANGED_KEYS:
        values = [float(v) for s in scenarios for v in np.atleast_1d(_setting(s, key))]
        values += list(declared.get(key, ()))
        out[key] = [min(values), max(values)] if values else [0.0, 0.0]
    return out


def declared_support(sweep) -> dict[str, tuple[float, float]]:
    """The range of each ranged key that a sweep grids or draws uniformly (an obstacle's albedo,
    "obstacles.N.albedo", counts for "obstacles.albedo"); a normal law declares no bounds."""
    out: dict[str, tuple[float, float]] = {}

    def widen(key: str, lo: float, hi: float) -> None:
        key = "obstacles.albedo" if key.startswith("obstacles.") and key.endswith(".albedo") else key
        if key in RANGED_KEYS:
            old = out.get(key, (lo, hi))
            out[key] = (min(old[0], lo), max(old[1], hi))

    for key, values in sweep.grid.items():
        numbers = [float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
        if numbers:
            widen(key, min(numbers), max(numbers))
    for key, dist in sweep.random.items():
        if dist.dist in ("uniform", "loguniform"):
            widen(key, dist.low, dist.high)
    return out


@lru_cache(maxsize=8)
def _read(path: str, _mtime_ns: int) -> ErrorModel:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ErrorModelError(f"cannot read it ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ErrorModelError("not a perception error model (`harness perception fit` writes them)")
    if data.get("version") != VERSION:
        raise ErrorModelError(f"model version {data.get('version')!r}, expected {VERSION}: fit it again")
    data = {k: v for k, v in data.items() if k not in ("format", "version")}
    try:
        model = ErrorModel(**data)
    except TypeError as exc:
        raise ErrorModelError(f"a damaged perception error model ({exc})") from None
    for kind in KINDS:  # the replay draws from these laws as they stand
        law = model.false_count_law.get(kind) if isinstance(model.false_count_law, dict) else None
        if not _is_probability_law(law):
            raise ErrorModelError(
                f"a damaged perception error model: false_count_law[{kind!r}] = {law!r}, expected "
                "the probabilities of 0, 1, 2, ... false detections in a frame, summing to 1"
            )
    return model


def _is_probability_law(law) -> bool:
    try:
        p = np.asarray(law, float)
    except (TypeError, ValueError):
        return False
    return p.ndim == 1 and p.size > 0 and bool(np.all(p >= 0.0)) and math.isclose(p.sum(), 1.0, abs_tol=1e-8)


def load_error_model(path) -> ErrorModel:
    """A model file (cached while the file is unchanged); ErrorModelError says what is wrong with it."""
    p = Path(path)
    try:
        mtime = p.stat().st_mtime_ns
    except OSError:
        raise ErrorModelError("no such file (fit a model: harness perception fit CAMPAIGN_DIR)") from None
    return _read(str(p.resolve()), mtime)


# ---------------------------------------------------------------- features and the fit


def detection_features(previous, radius_px, contrast_dn, off_axis_deg) -> np.ndarray:
    """The rows of DETECTION_FEATURES (a beacon's contrast, NaN, counts as 0)."""
    previous = np.asarray(previous, float)
    lr = np.log(np.clip(np.asarray(radius_px, float), 0.05, 1e4))
    c = np.nan_to_num(np.abs(np.asarray(contrast_dn, float))) / 100.0
    o = np.asarray(off_axis_deg, float) / 30.0
    return np.column_stack([np.ones_like(lr), previous, lr, lr * lr, c, c * c, o, lr * c])


def _sigmoid(z):
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, float)))


def fit_logistic(x: np.ndarray, detected: np.ndarray) -> np.ndarray:
    """Maximum likelihood with a small ridge on all but the intercept (scipy's L-BFGS)."""
    y = np.where(np.asarray(detected) > 0.5, 1.0, -1.0)
    scale = np.ones(x.shape[1])
    scale[0] = 0.0

    def cost(w):
        z = y * (x @ w)
        loss = np.logaddexp(0.0, -z).sum() + 0.5 * RIDGE * np.sum(scale * w * w)
        grad = -(x.T @ (y * _sigmoid(-z))) + RIDGE * scale * w
        return loss, grad

    start = np.zeros(x.shape[1])
    start[0] = math.log((np.sum(y > 0) + 0.5) / (np.sum(y < 0) + 0.5))
    return minimize(cost, start, jac=True, method="L-BFGS-B").x


def previous_detected(table: Mapping[str, np.ndarray]) -> np.ndarray:
    """For each object row: 1 when the same object was detected in the frame before."""
    seen = {
        (int(f), o) for f, o, d in zip(table["frame"], table["object"], table["detected"]) if o and d > 0.5
    }
    return np.array([float((int(f) - 1, o) in seen) for f, o in zip(table["frame"], table["object"])])


def _bands(radius_px: float, contrast_dn: float) -> tuple[int, int]:
    """The (image-radius, |contrast|) band of an object."""
    c = 0.0 if math.isnan(contrast_dn) else abs(contrast_dn)
    return (
        bisect.bisect_right(RADIUS_BANDS_PX, radius_px) - 1,
        bisect.bisect_right(CENTROID_CONTRAST_BANDS_DN, c) - 1,
    )


N_CONTRAST = len(CENTROID_CONTRAST_BANDS_DN) - 1
N_CELLS = (len(RADIUS_BANDS_PX) - 1) * N_CONTRAST


def _cell(radius_px: float, contrast_dn: float) -> int:
    rb, cb = _bands(radius_px, contrast_dn)
    return rb * N_CONTRAST + cb


def _kept(rows: list, rng: np.random.Generator) -> list:
    if len(rows) <= SAMPLES_KEPT:
        return rows
    return [rows[i] for i in sorted(rng.choice(len(rows), SAMPLES_KEPT, replace=False))]


def fit_error_model(
    runs: Sequence[tuple[Mapping[str, np.ndarray], int]],
    scenarios: Sequence,
    source: str = "",
    declared: Mapping[str, tuple[float, float]] = {},
) -> ErrorModel:
    """The model of runs given as (detections table, frames in the run), one scenario per run;
    ``declared``: the ranges their campaign drew the ranged keys from (``declared_support``)."""
    rng = stream(0, "perception_errors")  # which samples are kept: the same fit every time
    x_rows: dict[str, list] = {k: [] for k in KINDS}
    y_rows: dict[str, list] = {k: [] for k in KINDS}
    errors: dict[str, list[list]] = {k: [[] for _ in range(N_CELLS)] for k in KINDS}
    false_counts: dict[str, list[int]] = {k: [] for k in KINDS}
    false_blobs: dict[str, list] = {k: [] for k in KINDS}
    frames_total = 0
    for table, frames in runs:
        frames_total += frames
        objects = table["object"] != ""
        prev = previous_detected(table)
        for kind in KINDS:
            rows = objects & (table["kind"] == kind)
            x_rows[kind].append(
                detection_features(
                    prev[rows],
                    table["radius_px"][rows],
                    table["contrast_dn"][rows],
                    table["off_axis_deg"][rows],
                )
            )
            y_rows[kind].append(table["detected"][rows])
            measured = rows & np.isfinite(table["error_u_px"])
            for r, c, du, dv in zip(
                table["radius_px"][measured], table["contrast_dn"][measured],
                table["error_u_px"][measured], table["error_v_px"][measured],
            ):  # fmt: skip
                errors[kind][_cell(r, c)].append([float(du), float(dv)])
            false = ~objects & (table["kind"] == kind)
            counts = np.bincount(table["frame"][false].astype(int), minlength=frames)[:frames]
            false_counts[kind].extend(counts.tolist())
            false_blobs[kind] += [
                [float(u), float(v), float(a)]
                for u, v, a in zip(table["u_px"][false], table["v_px"][false], table["area_px"][false])
            ]
    detection, counts_out = {}, {}
    for kind in KINDS:
        x = np.concatenate(x_rows[kind]) if x_rows[kind] else np.zeros((0, len(DETECTION_FEATURES)))
        y = np.concatenate(y_rows[kind]) if y_rows[kind] else np.zeros(0)
        detection[kind] = fit_logistic(x, y).tolist() if len(y) else [-20.0] + [0.0] * (x.shape[1] - 1)
        counts_out[kind] = [int(len(y)), int(np.sum(y > 0.5))]
    law = {}
    for kind in KINDS:
        n = np.bincount(false_counts[kind]) if false_counts[kind] else np.array([1])
        law[kind] = (n / n.sum()).tolist()
    return ErrorModel(
        detection,
        counts_out,
        {k: [_kept(band, rng) for band in errors[k]] for k in KINDS},
        law,
        {k: _kept(false_blobs[k], rng) for k in KINDS},
        conditions_of(scenarios, declared),
        len(runs),
        frames_total,
        source,
    )


# ---------------------------------------------------------------- the replay


def _blob(
    kind: str, u: float, v: float, u_centre: float, v_centre: float, area: float, optics: Optics
) -> Blob:
    """A drawn detection: its bbox a square of the blob's area about its point (undistorted)."""
    half = max(math.sqrt(max(area, 1.0) / math.pi), 0.5)
    cx, cy = optics.principal_point_px
    c0, r0 = math.floor(cx + u - half), math.floor(cy + v - half)
    c1, r1 = math.ceil(cx + u + half), math.ceil(cy + v + half)
    edge = c0 <= 0 or r0 <= 0 or c1 >= optics.width_px - 1 or r1 >= optics.height_px - 1
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, optics.width_px - 1), min(r1, optics.height_px - 1)
    bbox = (c0, r0, max(c1 - c0 + 1, 1), max(r1 - r0 + 1, 1))
    return Blob(kind, u, v, u_centre, v_centre, area, bbox, edge)


@dataclass(frozen=True)
class _KindDraws:
    """One kind's part of a model, in the form a frame's draws read it."""

    coefficients: tuple[float, ...]  # on DETECTION_FEATURES
    false_cdf: list[float]  # P(n false detections or fewer), as Generator.choice builds it from the law
    false_blobs: tuple[Blob, ...]
    false_arrays: BlobArrays
    centroid_cells: tuple[list | None, ...]  # per cell: the samples drawn for it (its own or the nearest's)


@dataclass(frozen=True)
class ModelDraws:
    """A model prepared for a run's draws (``model_draws``): the per-frame work is then a few
    random numbers and plain floats."""

    kinds: dict[str, _KindDraws]


def _centroid_cells(cells: list[list]) -> tuple[list | None, ...]:
    """Each cell's samples, or of an empty cell those of the nearest cell that holds any (by band
    steps, radius first); None for every cell when no cell holds any."""
    filled = [i for i, samples in enumerate(cells) if samples]
    if not filled:
        return (None,) * len(cells)

    def nearest(cell: int) -> int:
        rb, cb = divmod(cell, N_CONTRAST)
        return min(
            filled,
            key=lambda i: (abs(i // N_CONTRAST - rb) + abs(i % N_CONTRAST - cb), abs(i // N_CONTRAST - rb)),
        )

    return tuple(samples if samples else cells[nearest(i)] for i, samples in enumerate(cells))


def model_draws(model: ErrorModel, optics: Optics) -> ModelDraws:
    """The model's tables for a run's draws, built once a run (``draw_blobs``)."""
    out = {}
    for kind in KINDS:
        cdf = np.asarray(model.false_count_law[kind], float).cumsum()  # a law load_error_model checked
        blobs = tuple(_blob(kind, u, v, u, v, a, optics) for u, v, a in model.false_blobs[kind])
        out[kind] = _KindDraws(
            tuple(float(w) for w in model.detection[kind]),
            (cdf / cdf[-1]).tolist(),
            blobs,
            BlobArrays.of(blobs),
            _centroid_cells(model.centroid_errors_px[kind]),
        )
    return ModelDraws(out)


def _detection_probability(
    w: tuple[float, ...], before: float, radius_px: float, contrast_dn: float, off_deg: float
) -> float:
    """``ErrorModel.detection_probability`` of one object, in plain floats (DETECTION_FEATURES)."""
    lr = math.log(min(max(radius_px, 0.05), 1e4))
    c = 0.0 if math.isnan(contrast_dn) else abs(contrast_dn) / 100.0
    x = (1.0, before, lr, lr * lr, c, c * c, off_deg / 30.0, lr * c)
    return 0.5 * (1.0 + math.tanh(0.5 * math.fsum(wi * xi for wi, xi in zip(w, x))))


def draw_blobs(
    model: ErrorModel,
    truth: Sequence[TruthObject],
    optics: Optics,
    rng: np.random.Generator,
    detected_before: set[str],
    draws: ModelDraws | None = None,
    scorer: Scorer | None = None,
) -> tuple[tuple[Blob, ...], set[str]]:
    """One frame's blobs drawn from the model, and the objects detected in it (``draws``:
    ``model_draws`` of the model, if already built; ``scorer``: the run's, whose candidate test
    decides what lies on an object)."""
    draws = model_draws(model, optics) if draws is None else draws
    blobs, detected = [], set()
    f = optics.focal_px
    for t in truth:
        if t.centroid_px is None or t.occluded:
            continue
        kind = draws.kinds[t.kind]
        r = t.radius_px(f)
        p = _detection_probability(
            kind.coefficients,
            float(t.name in detected_before),
            r,
            t.contrast_dn,
            off_axis_deg(t.centre_cam_m),
        )
        if rng.random() >= p:
            continue
        detected.add(t.name)
        du = dv = 0.0
        if (samples := kind.centroid_cells[_cell(r, t.contrast_dn)]) is not None:
            du, dv = samples[int(rng.integers(len(samples)))]
        u, v = t.centroid_px
        c = t.centre_cam_m
        blobs.append(
            _blob(t.kind, u + du, v + dv, f * c[0] / c[2] + du, f * c[1] / c[2] + dv, math.pi * r * r, optics)
        )
    # the false detections, by kind; a drawn one on an object would be scored as the object's:
    # the evidence counted such coincidences as detections already (in the detection law), so
    # they are not drawn twice
    scorer = scorer or Scorer(optics)
    false = []
    for name in KINDS:
        kind = draws.kinds[name]
        n = bisect.bisect_right(kind.false_cdf, rng.random()) if kind.false_blobs else 0
        if not n:
            continue
        picked = rng.integers(len(kind.false_blobs), size=n)
        arrays = kind.false_arrays.subset(picked)
        in_view = [t for t in truth if t.centroid_px is not None and t.kind == name]
        on_objects = {j for js in scorer.frame_candidates(in_view, arrays) for j in js}
        false += [kind.false_blobs[i] for j, i in enumerate(picked.tolist()) if j not in on_objects]
    return (*blobs, *false), detected


class ErrorModelPerception(RenderedPerception):
    """``camera.model = "error-model"``: the rendered camera's pipeline with the frame and the
    detector replaced by draws from the model in ``camera.error_model``."""

    def __init__(self, scenario):
        self.model = load_error_model(scenario.camera.error_model)
        super().__init__(scenario)
        self.draws = model_draws(self.model, self.optics)  # fixed for the run: built once, not each reset

    def reset(self) -> None:
        super().reset()
        self.error_rng = stream(self.scenario.seed, "perception_errors")
        self._detected_before: set[str] = set()

    def _detect(self, state, believed, objects, rates, truth):
        blobs, self._detected_before = draw_blobs(
            self.model, truth, self.optics, self.error_rng, self._detected_before, self.draws,
            self.scorer,
        )  # fmt: skip
        return None, blobs
