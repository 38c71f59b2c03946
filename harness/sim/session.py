"""One run as one object: the scenario flown with its telemetry (tlog, live MAVLink), its
pacing and its video, and its outputs written. ``harness run``, ``harness validate`` and the
tests fly through ``fly`` so that every run records the same files and, on an error or an
interrupt, leaves nothing half-written behind."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

from harness.config.scenario import Scenario
from harness.sim.closed_loop import CONTROLLERS, PLANTS, RunResult, run
from harness.sim.outputs import DETECTIONS_FILE, RUN_FILES, write_run
from harness.sim.video import KEY_FRAMES_FILE, key_frame_names
from harness.telemetry.pacing import REALTIME_RANGE, Pacer
from harness.telemetry.stream import TelemetryStream
from harness.verdict.summary import RunSummary


@dataclass(frozen=True)
class RunRequest:
    """What to fly and where its outputs go. ``scenario`` is loaded (load_scenario): its
    ``--set`` overrides and its seed are in it, so a request holds one truth of each."""

    scenario: Scenario
    plant: str
    controller: str
    out_dir: Path
    tlog: Path | None = None  # default out_dir/telemetry.tlog
    mavlink: str | None = None  # a pymavlink URL to stream to live
    realtime: float | None = None  # pace to FACTOR x real time; None: as fast as possible
    sysid: int = 1
    deterministic_tlog: bool = False  # leave the wall-clock solve time out: same seed, same bytes
    video: Path | None = None  # the onboard camera's MP4 (its key frames go to out_dir/frames)

    def __post_init__(self):
        if not isinstance(self.scenario, Scenario):
            raise TypeError(f"expected a loaded Scenario, got {type(self.scenario).__name__}")
        if self.plant not in PLANTS:
            raise ValueError(f"plant: expected one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid: expected 1..255, got {self.sysid}")
        low, high = REALTIME_RANGE
        if self.realtime is not None and not low <= self.realtime <= high:
            raise ValueError(f"realtime: expected {low:g} to {high:g} x real time, got {self.realtime}")
        for name in ("out_dir", "tlog", "video"):  # str accepted, Path kept
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, Path(value))

    @property
    def tlog_path(self) -> Path:
        return self.tlog or self.out_dir / "telemetry.tlog"

    @property
    def frames_dir(self) -> Path:
        return self.out_dir / "frames"

    def outputs(self) -> tuple[Path, ...]:
        """Every file the run writes (the video's key frames only where the camera found them)."""
        files = [self.out_dir / name for name in RUN_FILES]
        if self.scenario.camera.model != "geometric":
            files.append(self.out_dir / DETECTIONS_FILE)
        files.append(self.tlog_path)
        if self.video is not None:
            frames = [self.frames_dir / f"{name}.png" for name in key_frame_names(self.scenario)]
            files += [self.video, *frames, self.frames_dir / KEY_FRAMES_FILE]
        return tuple(files)


@dataclass(frozen=True)
class FlownRun:
    """A run that flew and whose outputs are all written."""

    request: RunRequest
    result: RunResult
    outputs: tuple[Path, ...] = field(default=())

    @property
    def summary(self) -> RunSummary:
        return self.result.summary

    @property
    def trace(self):
        return self.result.trace

    @property
    def outcome(self):
        return self.result.outcome


def _missing_folders(request: RunRequest) -> list[Path]:
    """The folders the run would create, innermost first (removed again if the run fails)."""
    tops = [request.out_dir, request.tlog_path.parent, request.frames_dir]
    if request.video is not None:
        tops.append(request.video.parent)
    missing = {p for top in tops for p in (top, *top.parents) if not p.exists()}
    return sorted(missing, key=lambda p: len(p.parts), reverse=True)


def fly(request: RunRequest) -> FlownRun:
    """Fly the request: telemetry recorded (and streamed, and paced, if asked), the video if
    asked, then summary.json, trace.csv and scenario.json. The telemetry link is closed on every
    path. On any error or interrupt the open records are discarded; once writing had begun,
    this run's files are removed too (a mix of two runs' files is worse than none), as are the
    folders it made; then the error goes on."""
    created = _missing_folders(request)
    stream = onboard = None  # the records open: discarded on an error
    writing = False
    try:
        stream = telemetry = TelemetryStream(
            request.scenario,
            request.tlog_path,
            request.mavlink,
            request.sysid,
            not request.deterministic_tlog,
        )
        pacer = Pacer(request.realtime) if request.realtime else None

        def on_tick(state, result, row, scene):
            telemetry.on_tick(state, result, row, scene)
            if pacer is not None:
                pacer.wait_until(state.time_s)

        if request.video is not None:
            from harness.sim.video import OnboardVideo

            onboard = OnboardVideo(request.scenario, request.video, request.frames_dir)
        result = run(
            request.scenario,
            request.plant,
            request.controller,
            on_tick,
            on_frame=onboard.add if onboard else None,
        )
        writing = True
        stream.close(result.summary)
        stream = None  # closed: nothing left to discard
        if onboard is not None:
            onboard.close()
            onboard = None
        write_run(result, request.out_dir)
    except BaseException:  # bad input found by the plant (trim), an interrupt, a full disk
        _discard(stream, onboard)
        if writing:
            for path in request.outputs():
                with contextlib.suppress(OSError):
                    path.unlink(missing_ok=True)
        for folder in created:  # innermost first; a folder something else wrote into stays
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    return FlownRun(request, result, tuple(p for p in request.outputs() if p.exists()))


def _discard(stream, onboard) -> None:
    """Drop the records not closed (a close that failed half-way too: discarding is safe after
    it), each whatever the other does; the live link is closed with its stream."""
    try:
        if stream is not None:
            stream.discard()
    finally:
        if onboard is not None:
            onboard.discard()
