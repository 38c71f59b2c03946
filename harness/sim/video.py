"""Onboard video: the camera's view with what the guidance saw and planned.

    every tick: perceived.frame (rendered camera) or a frame rendered for the video
        -> overlays (valid area, saturation box, gate, detections, track ids, the
           destination's LOS, the NMPC's predicted image paths, time, events)
        -> MP4 (H.264 through imageio-ffmpeg, at the camera's rate)
        -> key frames as PNG in the run's folder (DIR/frames), for the run report's strip:
           per obstacle its first detection and its closest approach while in view, the start
           of avoidance, the end; their times in DIR/frames/key-frames.json

Coloured overlays are drawn 2 px wide: H.264's 4:2:0 chroma (what browsers play) halves the
colour's resolution, and a 1 px line loses its colour at the edges. A legend names them.

Written to a temporary name and renamed at the end: a run that fails to start
or is interrupted leaves no half-written video.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path

import cv2
import numpy as np

from harness.perception.camera import camera_point
from harness.perception.types import BEACON, OBSTACLE, Effects, Optics, RenderObject
from harness.sim.outputs import can_create_in
from harness.sim.trace_schema import image_columns

KEY_FRAMES = ("first-detection", "avoidance-start", "closest-approach", "end")  # the kinds
KEY_FRAMES_FILE = "key-frames.json"
_LINE_PX = 2  # coloured overlays: wide enough to keep their colour through 4:2:0 chroma


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def key_frame_names(scenario) -> tuple[str, ...]:
    """Every key frame a run's video may write: per obstacle (first detection, closest approach
    while in view), the start of avoidance, and the end."""
    names = [o.name for o in scenario.obstacles] if scenario is not None else []
    return (
        *(f"first-detection-{_safe(n)}" for n in names),
        "avoidance-start",
        *(f"closest-approach-{_safe(n)}" for n in names),
        "end",
    )


_GREEN, _YELLOW, _ORANGE, _CYAN, _RED, _WHITE = (
    (60, 200, 60),
    (0, 220, 255),
    (0, 140, 255),
    (255, 220, 0),
    (60, 60, 255),
    (255, 255, 255),
)


# H.264 codes 8 x 8 blocks (and I420 halves the chroma): frames are padded, black, right and
# below, to a multiple of this, rather than resampled by ffmpeg
_BLOCK_PX = 8
# 4K: the largest frame common H.264 decoders play (libx264 itself stops at 16384 px a side)
MAX_VIDEO_SIDE_PX = 4096


class VideoError(ValueError):
    """A video path that cannot be written, or a frame too large to encode."""


def check_video_size(width_px: int, height_px: int) -> None:
    """Refuse (VideoError) before a run a camera frame too large for the video."""
    if max(width_px, height_px) > MAX_VIDEO_SIDE_PX:
        raise VideoError(
            f"--video: expected camera.width_px and camera.height_px of at most {MAX_VIDEO_SIDE_PX} px "
            f"(4K, what H.264 players decode), got {width_px} x {height_px}"
        )


def _padded(size_px: int) -> int:
    return -(-size_px // _BLOCK_PX) * _BLOCK_PX


def check_video_path(path: Path) -> Path:
    """The video's path, refused (VideoError) before a run where it cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise VideoError(f"--video: expected a file name, but {path} is a folder")
    if path.suffix.lower() != ".mp4":
        raise VideoError(f"--video: expected a .mp4 file, got {path}")
    parent = next((p for p in (path.parent, *path.parent.parents) if p.exists()), Path("."))
    if not parent.is_dir() or not can_create_in(parent):
        raise VideoError(f"--video: cannot write under {parent}")
    return path


def _px(optics: Optics, u: float, v: float) -> tuple[int, int]:
    cx, cy = optics.principal_point_px
    return int(round(cx + u)), int(round(cy + v))


def legend_entries(scenario) -> list[tuple[str, tuple[int, int, int]]]:
    """The overlays by colour, as the frame's legend names them."""
    return [
        (f"valid area +-{scenario.requirements.visibility_deg:g} deg", _GREEN),
        (f"LOS saturation +-{scenario.nmpc.los_sat_deg:g} deg", _YELLOW),
        (f"threat gate {scenario.nmpc.los_threshold_deg:g} deg", _ORANGE),
        ("destination; its predicted path", _CYAN),
        ("obstacle detected; its predicted path", _RED),
    ]


def _legend(img: np.ndarray, entries) -> None:
    """A swatch and a label a line, top left, on a dark box so that it reads on any scene."""
    h, w = img.shape[:2]
    if h < 120 or w < 240:  # a frame too small for it: the report's caption names the colours
        return
    line_px, width_px = 14, 250
    box = img[4 : 8 + line_px * len(entries), 4 : 4 + width_px]
    box[:] = (box * 0.35).astype(img.dtype)
    for k, (label, colour) in enumerate(entries):
        y = 4 + line_px * (k + 1)
        cv2.line(img, (10, y - 4), (28, y - 4), colour, _LINE_PX)
        cv2.putText(img, label, (34, y), cv2.FONT_HERSHEY_SIMPLEX, 0.38, _WHITE, 1, cv2.LINE_AA)


class OnboardVideo:
    """``add(state, result, perceived)`` every tick (the closed loop's ``on_frame``), then
    ``close()`` to finish the file (and the key frames in ``frames_dir``), or ``discard()`` to
    leave nothing."""

    def __init__(self, scenario, path: Path, frames_dir: Path):
        import imageio_ffmpeg

        self.scenario, self.path, self.frames_dir = scenario, check_video_path(path), Path(frames_dir)
        cam = scenario.camera
        check_video_size(cam.width_px, cam.height_px)
        self._size = (_padded(cam.width_px), _padded(cam.height_px))
        self.optics = Optics(cam.focal_px, cam.width_px, cam.height_px, cam.k1, cam.k2)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=".mp4")
        os.close(fd)
        fps = round(cam.rate_hz)
        self._writer = imageio_ffmpeg.write_frames(
            self._tmp,
            self._size,
            fps=fps,
            codec="libx264",
            pix_fmt_in="yuv420p",  # converted here (OpenCV, SIMD): half the bytes through the pipe
            macro_block_size=_BLOCK_PX,
            output_params=["-loglevel", "error", "-preset", "ultrafast", "-tune", "zerolatency"],
        )
        self._writer.send(None)
        self.frames = 0
        self.key_frames: dict[str, np.ndarray] = {}
        self.key_times: dict[str, float] = {}
        self._closest: dict[str, float] = {}  # per obstacle, over the frames it is in view
        self._detected: set[str] = set()
        self._avoiding = False

    # -- one tick ----------------------------------------------------------------------------
    def _grey(self, state, perceived) -> np.ndarray:
        if perceived.frame is not None and perceived.frame.image is not None:
            return perceived.frame.image  # the rendered camera's own (the error model draws none)
        from harness.perception.render import render
        from harness.perception.scene import scene_spec
        from harness.sim.closed_loop import obstacle_position

        sc, axes, pos = self.scenario, state.camera_axes_ned, state.position_ned_m
        objects = [
            RenderObject(
                OBSTACLE,
                o.name,
                camera_point(axes, pos, obstacle_position(o, state.time_s)),
                o.radius_m,
                o.albedo,
            )
            for o in sc.obstacles
        ]
        objects.append(
            RenderObject(
                BEACON,
                "destination",
                camera_point(axes, pos, sc.destination.position_m),
                sc.camera.beacon_radius_m,
            )
        )
        return render(self.optics, Effects(), axes, objects, scene=scene_spec(sc), camera_position_ned_m=pos)

    def _annotate(self, image: np.ndarray, state, result, perceived) -> np.ndarray:
        o, sc = self.optics, self.scenario
        f = o.focal_px
        img = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        centre = _px(o, 0.0, 0.0)
        for deg, colour in ((sc.requirements.visibility_deg, _GREEN), (sc.nmpc.los_sat_deg, _YELLOW)):
            h = f * math.tan(math.radians(deg))
            cv2.rectangle(img, _px(o, -h, -h), _px(o, h, h), colour, _LINE_PX)
        cv2.circle(img, centre, int(f * math.tan(math.radians(sc.nmpc.los_threshold_deg))), _ORANGE, _LINE_PX)
        overlay = perceived.overlay or {}
        for blob in overlay.get("blobs", ()):
            x, y, w, h = blob.bbox_px
            cv2.rectangle(img, (x - 1, y - 1), (x + w, y + h), _WHITE if blob.kind == BEACON else _RED, 1)
        S = result.predicted_states
        if S is not None:  # the NMPC's predicted image path of each object over its horizon
            for j in range((S.shape[1] - 2) // 3):
                path = np.array([_px(o, uv[0], uv[1]) for uv in S[:, 2 + 3 * j : 4 + 3 * j]], np.int32)
                cv2.polylines(img, [path], False, _CYAN if j == 0 else _RED, _LINE_PX)
        for ob in perceived.scene.obstacles:
            p = _px(o, ob.u_px, ob.v_px)
            cv2.drawMarker(img, p, _RED, cv2.MARKER_TILTED_CROSS, 10, _LINE_PX)
            cv2.putText(img, ob.name, (p[0] + 6, p[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _RED, 1)
        dest = perceived.scene.destination
        cv2.drawMarker(img, _px(o, dest.u_px, dest.v_px), _CYAN, cv2.MARKER_CROSS, 14, _LINE_PX)
        lat, lon = (math.degrees(math.atan(x / f)) for x in (dest.u_px, dest.v_px))
        events = []
        if result.threat > 0.0:
            events.append("AVOIDING")
        if not perceived.destination_detected:
            events.append("DESTINATION NOT DETECTED")
        text = f"t = {state.time_s:6.2f} s   LOS lat {lat:+5.1f} lon {lon:+5.1f} deg   {'  '.join(events)}"
        cv2.putText(img, text, (8, o.height_px - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _WHITE, 1, cv2.LINE_AA)
        _legend(img, legend_entries(sc))
        return img

    def add(self, state, result, perceived) -> None:
        img = self._annotate(self._grey(state, perceived), state, result, perceived)
        self._writer.send(cv2.cvtColor(self._pad(img), cv2.COLOR_BGR2YUV_I420))
        self.frames += 1
        t = float(state.time_s)
        in_view = self._detected_now(perceived)
        for name in sorted(in_view - self._detected):
            self._detected.add(name)
            self._keep(f"first-detection-{_safe(name)}", img, t)
        if not self._avoiding and result.threat > 0.0:
            self._avoiding = True
            self._keep("avoidance-start", img, t)
        for o, p in zip(self.scenario.obstacles, self._obstacles_now(state)):
            sep = float(np.linalg.norm(np.asarray(p) - state.position_ned_m))
            if o.name in in_view and sep < self._closest.get(o.name, math.inf):
                self._closest[o.name] = sep
                self._keep(f"closest-approach-{_safe(o.name)}", img, t)
        self._last, self._last_t = img, t

    def _detected_now(self, perceived) -> set[str]:
        """The obstacles perception detected in this tick's frame, by their true names: its trace
        columns' detected image points (the rendered camera's scene holds track ids, "T1", ...)."""
        out = set()
        for o in self.scenario.obstacles:
            u = perceived.columns.get(image_columns(o.name, "det")[0])
            if u is not None and math.isfinite(u):
                out.add(o.name)
        return out

    def _keep(self, name: str, img: np.ndarray, t_s: float) -> None:
        self.key_frames[name], self.key_times[name] = img, t_s

    def _pad(self, img: np.ndarray) -> np.ndarray:
        (width, height), (h, w) = self._size, img.shape[:2]
        if (w, h) == (width, height):
            return img
        return cv2.copyMakeBorder(img, 0, height - h, 0, width - w, cv2.BORDER_CONSTANT, value=0)

    def _obstacles_now(self, state):
        from harness.sim.closed_loop import obstacle_position

        return [obstacle_position(o, state.time_s) for o in self.scenario.obstacles]

    # -- the end -----------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the MP4 (renamed into place) and write the key frames."""
        self._writer.close()
        os.chmod(self._tmp, 0o644)  # mkstemp's 0600 is for the temporary name only
        os.replace(self._tmp, self.path)
        if self.frames:
            self._keep("end", self._last, self._last_t)
        folder = self.frames_dir
        folder.mkdir(parents=True, exist_ok=True)
        written = {}
        for name in key_frame_names(self.scenario):
            if name in self.key_frames:
                cv2.imwrite(str(folder / f"{name}.png"), self.key_frames[name])
                written[name] = round(self.key_times[name], 3)
        (folder / KEY_FRAMES_FILE).write_text(json.dumps(written, indent=1) + "\n")

    def discard(self) -> None:
        try:
            self._writer.close()
        finally:
            Path(self._tmp).unlink(missing_ok=True)
