"""Command line (CONTRACTS.md). Exit status: 0 every requirement met, 1 a
requirement failed, 2 bad input (one message, no traceback), 3 internal error."""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from pathlib import Path

import numpy as np

from harness.campaign.batch import SchedulerError
from harness.config.scenario import ScenarioError, builtin_names, load_scenario
from harness.plants.jsbsim_model import AirframeError
from harness.plants.sections import check_plant_keys, override_keys
from harness.sim.closed_loop import PLANTS

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
VALIDATION_GEOMETRIES = ("mirror", "head-on", "slalom", "heading-off")


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit 2 with one line, as for any bad input
        raise UsageError(f"{self.prog}: {message}")


def _controllers(text: str) -> list[str]:
    from harness.sim.closed_loop import CONTROLLERS

    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONTROLLERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"expected one or more of {', '.join(CONTROLLERS)} separated by commas, got {text!r}"
        )
    return names


def _first_existing(path: Path) -> Path | None:
    return next((p for p in (path, *path.parents) if p.exists()), None)


def _check_creatable(found: Path | None) -> None:
    """Refuse an output whose nearest existing folder takes nothing new (read-only, /proc)."""
    from harness.sim.outputs import can_create_in

    if found is not None and not can_create_in(found):
        raise argparse.ArgumentTypeError(f"expected a place to write, but nothing can be created in {found}")


def _out_folder(text: str) -> Path:
    """An output folder: an existing folder, or one that can be made (no file in the way)."""
    path = Path(text)
    found = _first_existing(path)
    if found is not None and not found.is_dir():
        raise argparse.ArgumentTypeError(f"expected a folder, but {found} is a file")
    _check_creatable(found)
    return path


def _tlog_file(text: str) -> Path:
    """A telemetry file name: not a folder, and no file in the way of its folder."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"expected a file name, but {path} is a folder")
    found = _first_existing(path.parent)
    if found is not None and not found.is_dir():
        raise argparse.ArgumentTypeError(f"expected a file in a folder, but {found} is a file")
    _check_creatable(found)
    return path


def _factor(text: str) -> float:
    from harness.telemetry.pacing import REALTIME_RANGE

    try:
        value = float(text)
    except ValueError:
        value = math.nan
    low, high = REALTIME_RANGE
    if not low <= value <= high:  # nan fails too
        raise argparse.ArgumentTypeError(
            f"expected a factor of real time from {low:g} to {high:g}, got {text!r}"
        )
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}")
    return value


WORKERS_PER_CORE = 4  # more local workers than this per core only thrash


def _workers(text: str) -> int:
    """--workers: a positive whole number, at most WORKERS_PER_CORE x the cores of this machine."""
    cores = os.cpu_count() or 1
    limit = WORKERS_PER_CORE * cores
    value = _positive_int(text)
    if value > limit:
        raise argparse.ArgumentTypeError(
            f"expected at most {limit} local worker processes ({WORKERS_PER_CORE} x the {cores} cores here), "
            f"got {value}; use --scheduler for more"
        )
    return value


def _video_file(text: str) -> str:
    if text:
        from harness.sim.video import VideoError, check_video_path

        try:
            check_video_path(Path(text))
        except VideoError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("--video: ")) from None
    return text


def _mavlink_url(text: str) -> str:
    from harness.telemetry.link import network_address

    try:
        address = network_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    # pymavlink would start a program given as a path ("--mavlink /bin/ls"): only devices pass
    if address is None and not text.startswith("/dev/") and not text.upper().startswith("COM"):
        raise argparse.ArgumentTypeError(
            f"expected udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or a serial device /dev/..., got {text!r}"
        )
    return text


def _scheduler_address(text: str) -> str:
    """A Dask scheduler address: tcp://HOST:PORT, tls://HOST:PORT (its certificates from the Dask
    configuration), or HOST:PORT (tcp). Whether one answers is checked before a campaign starts."""
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    host, _, port = rest.rpartition(":")
    if not (scheme in ("tcp", "tls") and host and port.isdigit() and 1 <= int(port) <= 65535):
        raise argparse.ArgumentTypeError(
            f"expected tcp://HOST:PORT (or tls://HOST:PORT) or HOST:PORT, got {text!r}"
        )
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="harness", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="one closed-loop run (or one per controller, overlaid)")
    run.add_argument("scenario", help=f"built-in name ({', '.join(builtin_names())}) or TOML path")
    run.add_argument("--plant", choices=PLANTS, default="jsbsim")
    run.add_argument(
        "--controller",
        type=_controllers,
        default=["nmpc"],
        help="nmpc, pid, or nmpc,pid to run both and overlay their figures",
    )
    run.add_argument("--out", type=_out_folder, help="output folder (default reports/runs/SCENARIO-PLANT)")
    run.add_argument("--seed", type=int)
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key by its dotted path (repeatable)",
    )
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument(
        "--video",
        nargs="?",
        const="",
        type=_video_file,
        metavar="PATH",
        help="an MP4 of the onboard camera with overlays (default DIR/camera.mp4)",
    )
    _telemetry_arguments(run)
    run.add_argument("--tlog", type=_tlog_file, help="telemetry record (default DIR/telemetry.tlog)")
    run.add_argument(
        "--sysid",
        type=int,
        default=1,
        choices=range(1, 256),
        metavar="1..255",
        help="MAVLink system id (component id is 1)",
    )
    run.add_argument(
        "--deterministic-tlog",
        action="store_true",
        help="leave the wall-clock solve time out of the telemetry: same seed, same bytes",
    )

    bat = sub.add_parser("batch", help="a campaign over model mismatch (local processes or Dask)")
    bat.add_argument("sweep", help="built-in sweep name or a sweep TOML file")
    bat.add_argument("--out", type=_out_folder, help="campaign folder (default reports/campaigns/NAME)")
    bat.add_argument(
        "--workers", type=_workers, help="local worker processes (default: every core; at most the runs)"
    )
    bat.add_argument(
        "--scheduler",
        type=_scheduler_address,
        metavar="ADDRESS",
        help="run on a Dask cluster, e.g. tcp://10.0.0.5:8786",
    )
    bat.add_argument("--resume", action="store_true", help="complete an interrupted campaign in --out")
    bat.add_argument(
        "--yes", action="store_true", help="run a campaign larger than the limit of 100,000 runs"
    )

    fal = sub.add_parser("falsify", help="search for the conditions where the law fails")
    fal.add_argument("spec", help="built-in spec name or a falsification spec TOML file")
    fal.add_argument("--out", type=_out_folder, help="folder (default reports/falsify/NAME)")
    fal.add_argument("--budget", type=_positive_int, help="runs per search (default: the spec's)")
    fal.add_argument("--method", choices=("cmaes", "random"), help="default: the spec's")
    fal.add_argument("--workers", type=_workers, help="local worker processes (default: every core)")
    fal.add_argument("--scheduler", type=_scheduler_address, metavar="ADDRESS", help="a Dask cluster")
    fal.add_argument("--resume", action="store_true", help="continue an interrupted search in --out")
    fal.add_argument("--seed", type=int, help="the first search's seed (default: the spec's)")
    fal.add_argument(
        "--repeat", type=_positive_int, default=1, metavar="K", help="K searches, and K of random search"
    )
    fal.add_argument(
        "--minimise", action="store_true", help="go on to the budget: the worst case, not the first"
    )

    rpt = sub.add_parser("report", help="HTML and PDF report of a run or campaign folder")
    rpt.add_argument(
        "dir", type=Path, help="a run folder, a folder of runs (nmpc/, pid/) or a campaign folder"
    )
    rpt.add_argument(
        "--out", type=_out_folder, help="where report.html and report.pdf go (default DIR/report)"
    )

    ben = sub.add_parser("bench", help="solver and closed-loop benchmarks")
    ben.add_argument("--json", action="store_true", help="print the results as JSON")
    ben.add_argument("--no-ipopt", action="store_true", help="skip CasADi + IPOPT even if installed")

    rep = sub.add_parser("replay", help="stream a recorded telemetry.tlog again")
    rep.add_argument("tlog", type=Path)
    _telemetry_arguments(rep)

    val = sub.add_parser("validate", help="the main job: paper scenario and held-out geometries")
    val.add_argument("--out", type=_out_folder, default=Path("reports/latest"))
    val.add_argument(
        "--quick",
        action="store_true",
        help="the paper scenario only, and no campaign unless --sweep is given",
    )
    val.add_argument(
        "--sweep",
        metavar="SWEEP",
        help="the campaign to judge (built-in name or file; default paper-robustness)",
    )
    val.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="validate a variant: set a scenario key in every run, the campaign's too (repeatable)",
    )
    return parser


def _telemetry_arguments(parser) -> None:
    from harness.telemetry.link import DEFAULT_URL

    parser.add_argument(
        "--mavlink",
        nargs="?",
        const=DEFAULT_URL,
        type=_mavlink_url,
        metavar="URL",
        help=f"stream MAVLink to a pymavlink URL (udpout:, udpin:, tcp:; default {DEFAULT_URL})",
    )
    parser.add_argument(
        "--realtime",
        nargs="?",
        type=_factor,
        const=1.0,
        metavar="FACTOR",
        help="pace to the wall clock (FACTOR x real time; default 1); default: as fast as possible",
    )


def _video_path(flag: str | None, out_dir: Path, controller: str | None) -> Path | None:
    """--video: absent, DIR/camera.mp4, or PATH (PATH-CONTROLLER.mp4 when several laws fly)."""
    if flag is None:
        return None
    if not flag:
        return out_dir / "camera.mp4"
    return Path(flag) if controller is None else Path(flag).with_stem(f"{Path(flag).stem}-{controller}")


def _describe(summary: dict) -> str:
    seps = ", ".join(f"{k} {v:.1f} m" for k, v in summary["min_separation_m"].items()) or "none"
    vis = summary["visibility"]
    failed = [k for k, ok in summary["requirements"].items() if not ok]
    return (
        f"{summary['controller']:>4} on {summary['plant']}: {summary['outcome']} "
        f"at {summary['sim_time_s']:.1f} s | min separation {seps} | "
        f"max LOS lat {vis['max_abs_lat_deg']:.1f} lon {vis['max_abs_lon_deg']:.1f} deg | "
        f"effort {summary['control_effort']:.2f} | "
        f"{'PASS' if summary['passed'] else 'FAIL: ' + ', '.join(failed)}"
    )


def _run_plan(args, base: Path) -> dict[str, tuple[Path, Path, Path | None]]:
    """Each controller's (folder, tlog, video) for ``harness run``."""
    single = len(args.controller) == 1
    plan = {}
    for controller in args.controller:
        out_dir = base if single else base / controller
        tlog = args.tlog
        if tlog is not None and not single:
            tlog = tlog.with_stem(f"{tlog.stem}-{controller}")
        video = _video_path(args.video, out_dir, None if single else controller)
        plan[controller] = (out_dir, tlog or out_dir / "telemetry.tlog", video)
    return plan


def _refuse_colliding_outputs(args, base: Path, plan: dict) -> None:
    """Two outputs of one command on one path: the later would silently replace the earlier."""
    from harness.report.figures import FIGURES
    from harness.sim.outputs import RUN_FILES
    from harness.sim.video import KEY_FRAMES

    claimed: dict[Path, str] = {}

    def claim(path: Path, what: str) -> None:
        key = path.resolve()  # absolute, '..' and existing symlinks followed
        if key in claimed:
            raise UsageError(f"{what} and {claimed[key]} are both {path}: expected separate files")
        claimed[key] = what

    figures = (*FIGURES, "fig_autopilot.png") if not args.no_figures else ()
    for name in figures if len(plan) > 1 else ():
        claim(base / name, f"the overlaid figure {name}")
    for out_dir, tlog, video in plan.values():
        for name in (*RUN_FILES, *figures):
            claim(out_dir / name, f"the run's {name}")
        claim(tlog, "--tlog" if args.tlog else "the run's telemetry.tlog")
        if video is not None:
            claim(video, "--video" if args.video else "the run's camera.mp4")
            claim(out_dir / "frames", "the video's frames folder")
            for name in KEY_FRAMES:
                claim(out_dir / "frames" / f"{name}.png", f"the video's key frame {name}.png")


def cmd_run(args) -> int:
    from harness.report.figures import write_figures
    from harness.sim.session import RunRequest, fly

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
        _out_folder(str(base))
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"output folder: {exc}") from None
    single = len(args.controller) == 1
    plan = _run_plan(args, base)
    _refuse_colliding_outputs(args, base, plan)
    results = {}
    for controller, (out_dir, tlog, video) in plan.items():
        request = RunRequest(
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
        results[controller] = fly(request)
        print(_describe(results[controller].summary))
        if not args.no_figures:
            write_figures(scenario, {controller: results[controller].trace}, out_dir)
    if not single and not args.no_figures:
        write_figures(scenario, {c: r.trace for c, r in results.items()}, base)
    if len(results) == 2:
        ratio = results["nmpc"].summary["control_effort"] / max(
            results["pid"].summary["control_effort"], 1e-12
        )
        print(f"control effort NMPC / PID = {ratio:.4f}")
    print(f"outputs in {base}")
    for controller, r in results.items():  # the last lines: why a run failed
        if not r.summary.passed:
            print(f"{controller} FAILED: {r.summary.explanation}")
    if any(r.outcome.value == "error" for r in results.values()):
        return EXIT_INTERNAL
    return EXIT_OK if all(r.summary["passed"] for r in results.values()) else EXIT_FAILED


def max_deviation_m(a: dict, b: dict) -> float:
    """Largest distance between two runs' positions at the same times."""
    n = min(len(a["t_s"]), len(b["t_s"]))
    pa = np.column_stack([a[k][:n] for k in ("x_m", "y_m", "z_m")])
    pb = np.column_stack([b[k][:n] for k in ("x_m", "y_m", "z_m")])
    return float(np.max(np.linalg.norm(pa - pb, axis=1))) if n else 0.0


def _effort_ratio(results: dict) -> float:
    return results["nmpc"].summary["control_effort"] / max(results["pid"].summary["control_effort"], 1e-12)


def _short(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def _with_settings(sweep, overrides: tuple[str, ...]):
    """The sweep with each --set KEY=VALUE as a one-value grid key (every run gets it, and its
    repeat command says so); a key the sweep varies, or a part or a whole of one
    (uav.position_m against uav.position_m.1), is refused: applied after, it would cancel it."""
    from harness.config.scenario import _parse_value

    grid = dict(sweep.grid)
    for assignment in overrides:
        key, text = assignment.split("=", 1)
        key = key.strip()
        varied = next((k for k in (*sweep.grid, *sweep.random) if _overlaps(key, k)), None)
        if varied is not None:
            what = "this key" if varied == key else f"{varied}"
            raise UsageError(
                f"--set {key}: the campaign '{sweep.name}' varies {what}; set it in a sweep file"
            )
        grid[key] = [_parse_value(text.strip())]
    return sweep.model_copy(update={"grid": grid})


def _overlaps(key: str, other: str) -> bool:
    """The same scenario key, or one inside the other (`wind` and `wind.speed_mps`)."""
    return key == other or key.startswith(other + ".") or other.startswith(key + ".")


def _check_campaign_runs(sweep, scenario_spec: str) -> None:
    """Every run of the campaign, with the settings, makes a valid scenario: bad input is found
    before anything flies, not as errored runs at the end (each distinct scenario loaded once)."""
    from harness.campaign.sweep import expand

    checked = set()
    for spec in expand(sweep, scenario_spec):
        if (spec.scenario, spec.overrides) in checked:
            continue
        checked.add((spec.scenario, spec.overrides))
        try:
            load_scenario(spec.scenario, spec.overrides, spec.seed)
        except ScenarioError as exc:
            source = f"--set, in run {spec.run_id} of campaign '{sweep.name}'"
            raise ScenarioError(source, exc.key, exc.message) from None


def _previous_campaign(sweep, scenario_spec: str, out: Path) -> list[Path]:
    """validate's own previous output of this campaign in `out` (replaced); anything else there
    is refused (exit 2), before anything runs."""
    from harness.campaign.batch import CampaignError, previous_outputs

    try:
        return previous_outputs(out, sweep, scenario_spec)
    except CampaignError as exc:
        raise UsageError(f"--out {out.parent}: {exc}") from None


def _validation_campaign(
    sweep, scenario_spec: str, out: Path, previous: list[Path]
) -> tuple[dict, list[dict]]:
    """A campaign afresh, over `previous` (its own earlier output); its failures are findings."""
    from harness.campaign.batch import batch, finished_runs, remove_outputs

    remove_outputs(previous)
    campaign = batch(sweep, scenario_spec, out)
    print(f"campaign '{sweep.name}': {_tally(campaign)}, {campaign['time_taken_s']:.0f} s")
    for point in campaign["points"]:
        print(f"  {_point_values(point, _short):<40} {point['controller']:<5} {_success(point)}")
    return campaign, list(finished_runs(out).values())


def cmd_validate(args) -> int:
    from harness.report import build_report
    from harness.report.figures import write_figures
    from harness.sim.session import RunRequest, fly
    from harness.verdict.readiness import readiness

    names = ("paper",) if args.quick else ("paper", *VALIDATION_GEOMETRIES)
    settings = tuple(args.overrides)
    # every scenario and the campaign take the settings: all are loaded, and bad input refused,
    # before anything runs
    scenarios = {name: load_scenario(name, settings) for name in names}
    campaign_sweep = None
    if args.sweep or not args.quick:
        from harness.campaign.sweep import load_sweep

        sweep, _, campaign_scenario = load_sweep(args.sweep or "paper-robustness")
        campaign_sweep = _with_settings(sweep, settings)
        check_plant_keys(override_keys(settings), sweep.plants, f"--set, campaign '{sweep.name}'")
        _check_campaign_runs(campaign_sweep, campaign_scenario)
        previous = _previous_campaign(campaign_sweep, campaign_scenario, args.out / "campaign")
    rows = []
    for name, scenario in scenarios.items():
        for plant in PLANTS:
            results = {
                c: fly(RunRequest(scenario, plant, c, args.out / name / f"{plant}-{c}"))
                for c in ("nmpc", "pid")
            }
            write_figures(scenario, {c: r.trace for c, r in results.items()}, args.out / name / plant)
            rows.append((name, plant, results))
    rendered = load_scenario("paper", (*settings, 'camera.model="rendered"'))  # the camera in the loop
    results = {
        c: fly(RunRequest(rendered, "jsbsim", c, args.out / "paper-rendered" / f"jsbsim-{c}"))
        for c in ("nmpc", "pid")
    }
    write_figures(rendered, {c: r.trace for c, r in results.items()}, args.out / "paper-rendered" / "jsbsim")
    rows.append(("paper-rendered", "jsbsim", results))
    print(
        f"{'scenario':<15} {'plant':<9} {'ctrl':<5} {'outcome':<9} {'min sep [m]':>11} {'max LOS [deg]':>13} "
        f"{'effort':>7} {'saturated':>9} {'solve p99 [ms]':>14} {'overall':>7} {'passed':>6}"
    )
    for name, plant, results in rows:
        for c, r in results.items():
            s = r.summary
            print(
                f"{name:<15} {plant:<9} {c:<5} {s.outcome:<9} "
                f"{min(s.min_separation_m.values(), default=0):>11.1f} "
                f"{max(s.visibility.max_abs_lat_deg, s.visibility.max_abs_lon_deg):>13.1f} "
                f"{s.control_effort:>7.2f} {100 * s.inputs.saturated_fraction:>8.1f}% "
                f"{s.solver.p99_ms:>14.2f} {s.robustness.overall:>7.2f} {s.passed!s:>6}"
            )
        print(
            f"{'':<15} control effort NMPC / PID = {_effort_ratio(results):.4f} (paper, its scenario: 0.5334)"
        )
    by_key = {(name, plant): results for name, plant, results in rows}
    geo, ren = (
        by_key[("paper", "jsbsim")]["nmpc"].summary,
        by_key[("paper-rendered", "jsbsim")]["nmpc"].summary,
    )
    quality = ren.perception or {}
    px = lambda key: "-" if quality.get(key) is None else f"{quality[key]:.3f}"  # no detection: no error
    print(
        f"paper on JSBSim, rendered camera against geometric: min separation {min(ren.min_separation_m.values()):.1f} "
        f"vs {min(geo.min_separation_m.values()):.1f} m, max LOS {max(ren.visibility.max_abs_lat_deg, ren.visibility.max_abs_lon_deg):.1f} "
        f"vs {max(geo.visibility.max_abs_lat_deg, geo.visibility.max_abs_lon_deg):.1f} deg, effort {ren.control_effort:.2f} "
        f"vs {geo.control_effort:.2f}; detection error median {px('pixel_error_px_median')} px, "
        f"p95 {px('pixel_error_px_p95')} px, {quality.get('swaps')} identity swaps, "
        f"{quality.get('merges')} merged frames"
    )
    for name in names:
        pm, js = by_key[(name, "pointmass")]["nmpc"], by_key[(name, "jsbsim")]["nmpc"]
        print(
            f"{name}: NMPC on JSBSim deviates from its point-mass trajectory by at most "
            f"{max_deviation_m(pm.trace, js.trace):.1f} m"
        )
    reports = [build_report(args.out / "paper", args.out / "report" / "paper")]  # both plants and laws
    campaign, campaign_runs = None, []
    if campaign_sweep is not None:
        campaign, campaign_runs = _validation_campaign(
            campaign_sweep, campaign_scenario, args.out / "campaign", previous
        )
        reports.insert(0, build_report(args.out / "campaign", args.out / "report"))
    print(f"outputs in {args.out}")
    for html_path, pdf_path in reports:
        print(f"report: {html_path}" + (f" (and {pdf_path.name})" if pdf_path else " (no PDF: see above)"))
    verdict = readiness(
        "nmpc",
        {f"{name} on {plant}": results["nmpc"].summary.model_dump() for name, plant, results in rows},
        campaign,
        campaign_runs,
        settings,
    )
    print("the PID is the paper's baseline: reported above, not required to pass")
    print("\n".join(verdict.lines))
    if verdict.inconclusive:  # runs errored and none failed: a harness error, not the law's
        return EXIT_INTERNAL
    return EXIT_OK if verdict.ready else EXIT_FAILED


def cmd_batch(args) -> int:
    from harness.campaign.batch import CampaignError, batch
    from harness.campaign.sweep import MAX_RUNS, load_sweep

    sweep, source, scenario_spec = load_sweep(args.sweep, max_runs=None if args.yes else MAX_RUNS)
    out = args.out or Path("reports/campaigns") / sweep.name
    try:
        campaign = batch(sweep, scenario_spec, out, args.workers, args.scheduler, args.resume, args.sweep)
    except (FileExistsError, CampaignError) as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        print(
            f"interrupted: the finished runs are in {out}; complete the campaign with\n"
            f"  harness batch {args.sweep} --out {out} --resume",
            file=sys.stderr,
        )
        return 130
    print(f"campaign '{sweep.name}' ({source}): {_tally(campaign)}, {campaign['time_taken_s']:.0f} s")
    for point in campaign["points"]:
        print(
            f"  {_point_values(point, str):<40} {point['plant']:<9} {point['controller']:<5} {_success(point)}"
        )
    print(f"outputs in {out} (summary.csv, campaign.json, runs/)")
    return _campaign_status(campaign)


def _campaign_status(campaign: dict) -> int:
    """1 where a run that flew failed a requirement (a finding about the law, whatever the
    errored runs would have shown); else 3 where a run errored (a harness error: the campaign
    holds no pass to claim); else 0."""
    if campaign["runs_failed"]:
        return EXIT_FAILED
    return EXIT_INTERNAL if campaign.get("runs_errored") else EXIT_OK


def _tally(campaign: dict) -> str:
    errored = campaign.get("runs_errored", 0)
    return f"{campaign['runs_finished']} runs, {campaign['runs_failed']} failed a requirement" + (
        f", {errored} runs errored (harness errors, not the law's)" if errored else ""
    )


def _point_values(point: dict, show) -> str:
    return ", ".join(f"{k}={show(v)}" for k, v in point["values"].items()) or "nominal"


def _success(point: dict) -> str:
    """A grid point's success rate over the runs that flew, and its errored runs apart."""
    errored = point.get("errored", 0)
    flown = point["runs"] - errored
    if not flown:
        return f"no run flew ({errored} errored)"
    lo, hi = point["success_ci95"]
    return f"success {100 * point['success_rate']:5.1f} % [{100 * lo:.0f}, {100 * hi:.0f}] of {flown}" + (
        f" ({errored} errored)" if errored else ""
    )


def cmd_falsify(args) -> int:
    from harness.falsify.search import falsify, load_spec

    spec, source, scenario_spec = load_spec(
        args.spec, {"budget": args.budget, "method": args.method, "seed": args.seed}
    )
    out = args.out or Path("reports/falsify") / spec.name
    try:
        report = falsify(
            spec, scenario_spec, out, args.workers, args.scheduler, args.resume, args.repeat, args.minimise
        )
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        print(
            f"interrupted: the finished runs are in {out}; continue the search with\n"
            f"  harness falsify {args.spec} --out {out} --resume (and the same flags)",
            file=sys.stderr,
        )
        return 130
    best = report["best"]
    print(
        f"falsify '{spec.name}' ({source}): {spec.method}, objective {spec.objective}, budget {spec.budget} runs"
    )
    for s in report["searches"]:
        found = f"falsified at run {s['first_falsified_at']}" if s["falsified"] else "not falsified"
        print(
            f"  search {s['search']} ({s['method']}, seed {s['seed']}): {found}; best {s['best_robustness']}"
        )
    for method, st in (report["repeat"] or {}).items():
        runs = (
            f"runs to the first falsifying case: median {st['median_runs_to_falsify']:g}, "
            f"mean {st['mean_runs_to_falsify']:.3g}"
            if st["falsified"]
            else "no falsifying case"
        )
        print(
            f"  {method}: falsified {st['falsified']} of {st['searches']} "
            f"({100 * st['falsification_rate']:.0f} %), {runs}"
        )
    errors, runs = report["errors"], sum(s["evaluations"] for s in report["searches"])
    if errors:
        print(f"{errors} runs errored (never flew; not counterexamples): see their summary.json 'reason'")
    if runs and errors == runs:
        print(f"every run errored: a harness error, not a verdict on {spec.controller}; outputs in {out}")
        return EXIT_INTERNAL
    if report["falsified"]:
        values = ", ".join(f"{k} = {v}" for k, v in best["values"].items())
        print(
            f"FALSIFIED: {spec.objective} = {best['robustness']:.4g} at {values} ({best['outcome']}). {best['explanation']}"
        )
        print(
            f"repeat it alone: harness run {out / 'falsifying.toml'} --plant {spec.plant} --controller {spec.controller}"
        )
    else:
        print(
            f"not falsified within {spec.budget} runs; the smallest {spec.objective} was {best['robustness'] if best else None}"
        )
    print(
        f"outputs in {out} (evaluations.csv, falsify.json{', falsifying.toml' if report['falsified'] else ''}, runs/)"
    )
    return EXIT_FAILED if report["falsified"] else EXIT_OK  # any search's counterexample


def cmd_report(args) -> int:
    from harness.report import ReportInputError, build_report

    if not args.dir.is_dir():
        raise UsageError(f"{args.dir}: no such folder")
    try:
        html_path, pdf_path = build_report(args.dir, args.out or args.dir / "report")
    except (FileNotFoundError, ReportInputError) as exc:
        raise UsageError(str(exc)) from None
    print(f"report: {html_path}" + (f"\n        {pdf_path}" if pdf_path else ""))
    return EXIT_OK


def cmd_bench(args) -> int:
    import json

    from harness.tools.bench import bench, table

    result = bench(with_ipopt=not args.no_ipopt)
    print(json.dumps(result, indent=2) if args.json else table(result))
    return EXIT_OK


def cmd_replay(args) -> int:
    from harness.telemetry.link import LinkError
    from harness.telemetry.replay import ReplayError, replay

    if not args.tlog.is_file():
        raise UsageError(f"{args.tlog}: no such telemetry file")
    if args.mavlink is None:
        raise UsageError("replay needs --mavlink [URL]")
    try:
        sent = replay(args.tlog, args.mavlink, args.realtime)
    except (ReplayError, LinkError) as exc:
        raise UsageError(str(exc)) from None
    print(f"replayed {sent} messages from {args.tlog} to {args.mavlink}")
    return EXIT_OK


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return {
            "run": cmd_run,
            "validate": cmd_validate,
            "replay": cmd_replay,
            "bench": cmd_bench,
            "batch": cmd_batch,
            "falsify": cmd_falsify,
            "report": cmd_report,
        }[args.command](args)
    except (ScenarioError, UsageError, AirframeError, SchedulerError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception:
        print("internal error (please report):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
