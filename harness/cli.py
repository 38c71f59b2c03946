"""Command line (docs/reference/cli.md is generated from this parser): parses the flags, calls
the workflow of the command, prints what it returns. Exit status: 0 every requirement met, 1 a requirement failed, 2 bad input
(one message, no traceback), 3 internal error."""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from harness.campaign.runtime import SchedulerError
from harness.config.scenario import ScenarioError, builtin_names
from harness.plants.jsbsim_model import AirframeError
from harness.sim.closed_loop import PLANTS
from harness.tools import arguments
from harness.tools.exit_codes import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, UsageError
from harness.tools.finished import Finished, Interrupted
from harness.verdict.requirements import MARGIN_NAMES

OBJECTIVES = (*MARGIN_NAMES, "most-likely")  # harness.falsify.spec.OBJECTIVES, without its imports
FALSIFY_METHODS = ("portfolio", "cmaes", "random")  # harness.falsify.spec.METHODS, likewise


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit 2 with one line, as for any bad input
        raise UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="harness", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="one closed-loop run (or one per controller, overlaid)")
    run.add_argument("scenario", help=f"built-in name ({', '.join(builtin_names())}) or TOML path")
    run.add_argument("--plant", choices=PLANTS, default="jsbsim", help="the aircraft model flown")
    run.add_argument(
        "--controller",
        type=arguments.controllers,
        default=["nmpc"],
        help="nmpc, pid, or nmpc,pid to run both and overlay their figures",
    )
    run.add_argument(
        "--out", type=arguments.out_folder, help="output folder (default reports/runs/SCENARIO-PLANT)"
    )
    run.add_argument("--seed", type=int, help="the run's seed (default: the scenario's `seed`)")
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
        type=arguments.video_file,
        metavar="PATH",
        help="an MP4 of the onboard camera with overlays (default DIR/camera.mp4)",
    )
    _telemetry_arguments(run)
    run.add_argument("--tlog", type=arguments.tlog_file, help="telemetry record (default DIR/telemetry.tlog)")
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
    bat.add_argument(
        "--out", type=arguments.out_folder, help="campaign folder (default reports/campaigns/NAME)"
    )
    bat.add_argument(
        "--workers",
        type=arguments.workers,
        help="local worker processes (default: every core; at most the runs)",
    )
    bat.add_argument(
        "--scheduler",
        type=arguments.scheduler_address,
        metavar="ADDRESS",
        help="run on a Dask cluster, e.g. tcp://10.0.0.5:8786",
    )
    bat.add_argument("--resume", action="store_true", help="complete an interrupted campaign in --out")
    bat.add_argument(
        "--samples", type=arguments.positive_int, metavar="N", help="Monte Carlo draws per grid point"
    )
    bat.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="hold a scenario key the sweep does not vary at one value in every run (repeatable)",
    )
    bat.add_argument(
        "--yes", action="store_true", help="run a campaign larger than the limit of 100,000 runs"
    )

    fal = sub.add_parser("falsify", help="search for the conditions where the law fails")
    fal.add_argument("spec", help="built-in spec name or a falsification spec TOML file")
    fal.add_argument("--out", type=arguments.out_folder, help="folder (default reports/falsify/NAME)")
    fal.add_argument("--budget", type=arguments.positive_int, help="runs per search (default: the spec's)")
    fal.add_argument("--method", choices=FALSIFY_METHODS, help="default: the spec's")
    fal.add_argument(
        "--objective",
        choices=OBJECTIVES,
        help="a margin to minimise, or most-likely: the densest failure under the spec's "
        "[distributions] (default: the spec's)",
    )
    fal.add_argument("--workers", type=arguments.workers, help="local worker processes (default: every core)")
    fal.add_argument(
        "--scheduler", type=arguments.scheduler_address, metavar="ADDRESS", help="a Dask cluster"
    )
    fal.add_argument("--resume", action="store_true", help="continue an interrupted search in --out")
    fal.add_argument("--seed", type=int, help="the first search's seed (default: the spec's)")
    fal.add_argument(
        "--repeat",
        type=arguments.positive_int,
        default=1,
        metavar="K",
        help="K searches, and K of random search",
    )
    fal.add_argument(
        "--minimise", action="store_true", help="go on to the budget: the worst case, not the first"
    )

    from harness.tools.estimate_command import add_parser as add_estimate

    add_estimate(sub, arguments)

    from harness.tools.perception_command import add_parser as add_perception

    add_perception(sub, arguments)

    rpt = sub.add_parser("report", help="HTML and PDF report of a run, campaign, falsify or estimate folder")
    rpt.add_argument(
        "dir",
        type=Path,
        help="a run folder, a folder of runs (nmpc/, pid/), a campaign, falsify or estimate folder",
    )
    rpt.add_argument(
        "--out", type=arguments.out_folder, help="where report.html and report.pdf go (default DIR/report)"
    )

    ben = sub.add_parser("bench", help="solver and closed-loop benchmarks")
    ben.add_argument("--json", action="store_true", help="print the results as JSON")
    ben.add_argument("--no-ipopt", action="store_true", help="skip CasADi + IPOPT even if installed")

    rep = sub.add_parser("replay", help="stream a recorded telemetry.tlog again")
    rep.add_argument("tlog", type=Path, help="a telemetry.tlog written by harness run")
    _telemetry_arguments(rep)

    val = sub.add_parser("validate", help="the main job: paper scenario and held-out geometries")
    val.add_argument(
        "--out", type=arguments.out_folder, default=Path("reports/latest"), help="the dossier's folder"
    )
    val.add_argument(
        "--quick",
        action="store_true",
        help="the paper scenario only, and no campaign or envelope unless --sweep or --envelope is given",
    )
    val.add_argument(
        "--sweep",
        metavar="SWEEP",
        help="the campaign to judge (built-in name or file; default paper-robustness)",
    )
    val.add_argument(
        "--envelope",
        metavar="ENVELOPE",
        help="the operational envelope whose P(failure) must be shown <= requirements.max_failure_probability "
        "(built-in name or file; default light-wind)",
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
        type=arguments.mavlink_url,
        metavar="URL",
        help=f"stream MAVLink to a pymavlink URL (udpout:, udpin:, tcp:; default {DEFAULT_URL})",
    )
    parser.add_argument(
        "--realtime",
        nargs="?",
        type=arguments.factor,
        const=1.0,
        metavar="FACTOR",
        help="pace to the wall clock (FACTOR x real time; default 1); default: as fast as possible",
    )


def cmd_validate(args) -> int:
    """Each line printed as soon as it is known: validate flies for minutes."""
    from harness.validation.plan import default_plan, run_validation

    plan = default_plan(args.quick, args.sweep, tuple(args.overrides), args.out, args.envelope)
    return run_validation(plan, on_line=_say).exit_status


def cmd_run(args) -> int:
    """Each run's line printed as soon as it has flown."""
    from harness.tools.run_command import run_command

    return run_command(args, on_line=_say).status


def _say(line: str) -> None:
    """A line printed now, not when the buffer fills (stdout piped to a file or `tee`)."""
    print(line, flush=True)


def _print(finished: Finished) -> int:
    for line in finished.lines:
        print(line)
    return finished.status


def _command(args):
    """The workflow of the parsed command (imported only when called: a slow import each)."""
    from harness.tools import commands
    from harness.tools.estimate_command import estimate_command
    from harness.tools.perception_command import perception_command

    return {
        "perception": perception_command,
        "estimate": estimate_command,
        "replay": commands.replay_command,
        "bench": commands.bench_command,
        "batch": commands.batch_command,
        "falsify": commands.falsify_command,
        "report": commands.report_command,
    }[args.command]


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.command == "validate":
            return cmd_validate(args)
        if args.command == "run":
            return cmd_run(args)
        return _print(_command(args)(args))
    except (ScenarioError, UsageError, AirframeError, SchedulerError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Interrupted as exc:  # a campaign or a search: how to go on
        print(exc, file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:
        print("internal error (please report):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
