"""``harness run``: one run per law of a scenario, their outputs each apart (refused where two
would share a path), their figures, and the lines and exit status to print."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from harness.config.scenario import load_scenario
from harness.plants.sections import check_plant_keys, override_keys
from harness.tools.arguments import out_folder
from harness.tools.exit_codes import EXIT_FAILED, EXIT_INTERNAL, EXIT_OK, UsageError
from harness.tools.finished import Finished

if TYPE_CHECKING:
    from harness.verdict.summary import RunSummary


def run_command(args, on_line: Callable[[str], None] | None = None) -> Finished:
    """``args``: the parsed flags of ``harness run``; ``on_line``: told each line as soon as it
    is known (a run's line when it has flown: the CLI prints it then); Finished holds them all."""
    from harness.report.figures import write_figures
    from harness.sim.session import fly

    scenario, base, requests = prepare_runs(args)
    results = {}
    lines = []

    def tell(line: str) -> None:
        lines.append(line)
        if on_line is not None:
            on_line(line)

    for request in requests:
        results[request.controller] = flown = fly(request)
        tell(describe(flown.summary))
        if not args.no_figures:
            write_figures(scenario, {request.controller: flown.trace}, request.out_dir)
    if len(results) > 1 and not args.no_figures:
        write_figures(scenario, {c: r.trace for c, r in results.items()}, base)
    if len(results) == 2:
        ratio = results["nmpc"].summary.control_effort / max(results["pid"].summary.control_effort, 1e-12)
        tell(f"control effort NMPC / PID = {ratio:.4f}")
    tell(f"outputs in {base}")
    for request in requests:
        if request.video is not None and Path(request.video).is_file():
            tell(f"video: {request.video} (key frames in {request.frames_dir})")
    for c, r in results.items():
        if not r.summary.passed:
            tell(f"{c} FAILED: {r.summary.explanation}")
    # as batch and validate: a law that flew and failed is the verdict (1); an errored run
    # (never flew) is the harness's (3) only where nothing flew and failed
    summaries = [r.summary for r in results.values()]
    if any(s.failed_a_requirement for s in summaries):
        return Finished(lines, EXIT_FAILED)
    return Finished(lines, EXIT_INTERNAL if any(s.errored for s in summaries) else EXIT_OK)


def prepare_runs(args):
    """The scenario, the base folder and each law's RunRequest; bad input raises before any run."""
    scenario = load_scenario(args.scenario, tuple(args.overrides), args.seed)
    check_plant_keys(override_keys(args.overrides), [args.plant], "--set")
    if args.video is not None:
        from harness.sim.video import VideoError, check_video_size

        try:
            check_video_size(scenario.camera.width_px, scenario.camera.height_px)
        except VideoError as exc:
            raise UsageError(str(exc)) from None
    base = args.out or Path("reports/runs") / f"{scenario.name}-{args.plant}"
    try:
        out_folder(str(base))
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"output folder: {exc}") from None
    requests = run_requests(args, scenario, base)
    refuse_colliding_outputs(args, base, requests)
    return scenario, base, requests


def run_requests(args, scenario, base: Path) -> tuple:
    """Each law's request: in ``base`` alone, or in base/LAW with PATH-LAW tlog and video."""
    from harness.sim.session import RunRequest

    single = len(args.controller) == 1
    requests = []
    for controller in args.controller:
        out_dir = base if single else base / controller
        tlog = (
            args.tlog
            if args.tlog is None or single
            else args.tlog.with_stem(f"{args.tlog.stem}-{controller}")
        )
        video = video_path(args.video, out_dir, None if single else controller)
        requests.append(
            RunRequest(
                scenario,
                args.plant,
                controller,
                out_dir,
                tlog,
                args.mavlink,
                args.realtime,
                args.sysid,
                args.deterministic_tlog,
                video,
            )
        )
    return tuple(requests)


def video_path(flag: str | None, out_dir: Path, controller: str | None) -> Path | None:
    """--video: absent, DIR/camera.mp4, or PATH (PATH-CONTROLLER.mp4 when several laws fly)."""
    if flag is None:
        return None
    if not flag:
        return out_dir / "camera.mp4"
    return Path(flag) if controller is None else Path(flag).with_stem(f"{Path(flag).stem}-{controller}")


def describe(summary: RunSummary) -> str:
    """A flown run in one line: how it ended, its closest passes, its effort and its verdict."""
    seps = ", ".join(f"{k} {v:.1f} m" for k, v in summary.min_separation_m.items()) or "none"
    vis = summary.visibility
    return (
        f"{summary.controller:>4} on {summary.plant}: {summary.outcome} "
        f"at {summary.sim_time_s:.1f} s | min separation {seps} | "
        f"max LOS lat {vis.max_abs_lat_deg:.1f} lon {vis.max_abs_lon_deg:.1f} deg | "
        f"effort {summary.control_effort:.2f} | "
        f"{'PASS' if summary.passed else 'FAIL: ' + ', '.join(summary.requirements.failed())}"
    )


def refuse_colliding_outputs(args, base: Path, requests) -> None:
    """Two outputs of one command on one path: the later would silently replace the earlier."""
    from harness.report.figures import FIGURES
    from harness.sim.outputs import RUN_FILES
    from harness.sim.video import key_frame_names

    claimed: dict[Path, str] = {}

    def claim(path: Path, what: str) -> None:
        key = path.resolve()  # absolute, '..' and existing symlinks followed
        if key in claimed:
            raise UsageError(f"{what} and {claimed[key]} are both {path}: expected separate files")
        claimed[key] = what

    figures = (*FIGURES, "fig_autopilot.png") if not args.no_figures else ()
    for name in figures if len(requests) > 1 else ():
        claim(base / name, f"the overlaid figure {name}")
    for r in requests:
        for name in (*RUN_FILES, *figures):
            claim(r.out_dir / name, f"the run's {name}")
        claim(r.tlog_path, "--tlog" if args.tlog else "the run's telemetry.tlog")
        if r.video is not None:
            claim(r.video, "--video" if args.video else "the run's camera.mp4")
            claim(r.frames_dir, "the video's frames folder")
            for name in key_frame_names(r.scenario):
                claim(r.frames_dir / f"{name}.png", f"the video's key frame {name}.png")
