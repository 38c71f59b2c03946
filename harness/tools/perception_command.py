"""`harness perception fit CAMPAIGN_DIR`: a perception error model from a rendered campaign;
`harness perception compare RENDERED_DIR MODEL_DIR`: the model's campaign against held-out
rendered runs, by two-sample tests on the margins (the distributions, not run for run)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from harness.tools.exit_codes import UsageError
from harness.tools.finished import Finished

MODEL_FILE = "perception-model.json"  # fit's default, in the campaign folder
COMPARED_MARGINS = ("no_collision_m", "overall")
ALPHA = 0.05


def add_parser(sub, arguments) -> None:
    per = sub.add_parser(
        "perception", help="perception error models: fit one, check it against rendered runs"
    )
    verbs = per.add_subparsers(dest="verb", required=True, parser_class=type(per))
    fit = verbs.add_parser("fit", help="fit an error model from a campaign flown with the rendered camera")
    fit.add_argument("campaign", type=Path, help="a campaign folder (harness batch) of rendered runs")
    fit.add_argument("--out", type=Path, help=f"the model file (default CAMPAIGN/{MODEL_FILE})")
    cmp_ = verbs.add_parser(
        "compare", help="two-sample tests: an error-model campaign against held-out rendered runs"
    )
    cmp_.add_argument("rendered", type=Path, help="a campaign flown with camera.model = rendered")
    cmp_.add_argument("model", type=Path, help="the same campaign flown with camera.model = error-model")
    cmp_.add_argument(
        "--out", type=Path, help="the comparison's JSON (default MODEL/perception-compare.json)"
    )


def _writable(path: Path) -> None:
    """An output file's folder made; a folder in the way, or one that cannot be made, is bad input."""
    if path.is_dir():
        raise UsageError(f"--out {path}: a folder; expected a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {path}: cannot make its folder ({exc.strerror})") from None


def perception_command(args) -> Finished:
    return fit_command(args) if args.verb == "fit" else compare_command(args)


# ---------------------------------------------------------------- fit


def campaign_detections(folder: Path) -> tuple[list, list, object]:
    """The (detections table, frames) and the scenario of each run in a campaign folder that kept
    a detections table (the rendered camera's runs), and the campaign's sweep."""
    from harness.campaign.records import read_campaign_or_none
    from harness.campaign.rundirs import finished_runs
    from harness.campaign.sweep import toml_value
    from harness.config.scenario import load_scenario
    from harness.sim.outputs import read_trace

    campaign = read_campaign_or_none(folder / "campaign.json")
    if campaign is None:
        raise UsageError(f"{folder}: no campaign.json; expected a campaign folder (harness batch --out)")
    runs, scenarios = [], []
    for run_id, summary in sorted(finished_runs(folder).items()):
        path = folder / "runs" / run_id / "detections.csv.gz"
        if not path.is_file() or not summary.perception:
            continue
        table = read_trace(path)
        for key in ("object", "kind"):
            table[key] = np.asarray(table[key]).astype(str)
        values = dict(summary.values)
        spec = values.pop("scenario", None) or campaign.scenario_spec or campaign.sweep.scenario
        overrides = tuple(f"{k}={toml_value(v)}" for k, v in values.items() if k != "seed")
        runs.append((table, int(summary.perception["frames"])))
        scenarios.append(load_scenario(spec, overrides, summary.seed))
    if not runs:
        raise UsageError(
            f"{folder}: no run kept a detections table; expected a campaign flown with "
            'camera.model = "rendered"'
        )
    return runs, scenarios, campaign.sweep


def fit_command(args) -> Finished:
    from harness.perception.error_model import declared_support, fit_error_model

    folder = args.campaign
    runs, scenarios, sweep = campaign_detections(folder)
    model = fit_error_model(runs, scenarios, str(folder), declared_support(sweep))
    out = args.out or folder / MODEL_FILE
    _writable(out)
    model.save(out)
    lines = [f"perception error model from {model.runs} rendered runs ({model.frames} frames) -> {out}"]
    for kind, (n, hits) in model.detection_counts.items():
        false = sum(i * p for i, p in enumerate(model.false_count_law[kind]))
        lines.append(
            f"  {kind}: detected in {hits} of {n} frames in view ({hits / n:.1%})"
            if n
            else f"  {kind}: never in view"
        )
        lines[-1] += f"; {false:.2f} false detections a frame"
    lines.append("  holds where it was fitted: " + conditions_line(model.conditions))
    lines.append(f'  fly it: --set camera.model="error-model" --set camera.error_model="{out}"')
    return Finished(lines, 0)


def conditions_line(conditions: dict) -> str:
    from harness.perception.error_model import RANGED_KEYS

    parts = []
    for key, values in conditions.items():
        if key in RANGED_KEYS:
            lo, hi = values
            parts.append(f"{key} {lo:g}" if lo == hi else f"{key} {lo:g}-{hi:g}")
        else:
            parts.append(f"{key} {'/'.join(map(str, values))}")
    return ", ".join(parts)


# ---------------------------------------------------------------- compare


def _margins(runs: dict, name: str) -> list[float]:
    out = []
    for s in runs.values():
        value = getattr(s.robustness, name, None) if s.robustness is not None else None
        if value is not None and math.isfinite(value):
            out.append(float(value))
    return out


def _perception_median(runs: dict, key: str) -> float | None:
    values = [s.perception[key] for s in runs.values() if s.perception and s.perception.get(key) is not None]
    return float(np.median(values)) if values else None


PERCEPTION_KEYS = ("false_detections_per_frame", "pixel_error_px_median", "misses", "false_tracks_confirmed")


def compare_campaigns(rendered: dict, model: dict) -> dict:
    """Two-sample tests of the margins (Kolmogorov-Smirnov) and of success (Fisher's exact test),
    and the perception metrics' medians side by side."""
    from scipy.stats import fisher_exact, ks_2samp

    tests = []
    for name in COMPARED_MARGINS:
        a, b = _margins(rendered, name), _margins(model, name)
        if len(a) < 2 or len(b) < 2:
            continue
        ks = ks_2samp(a, b)
        tests.append(
            dict(
                test="Kolmogorov-Smirnov", quantity=name, statistic=float(ks.statistic), p_value=float(ks.pvalue),
                rendered_median=float(np.median(a)), model_median=float(np.median(b)), n_rendered=len(a),
                n_model=len(b),
            )
        )  # fmt: skip
    ok_a = sum(s.passed for s in rendered.values())
    ok_b = sum(s.passed for s in model.values())
    _, p = fisher_exact([[ok_a, len(rendered) - ok_a], [ok_b, len(model) - ok_b]])
    tests.append(
        dict(
            test="Fisher exact", quantity="passed", p_value=float(p), rendered=f"{ok_a}/{len(rendered)}",
            model=f"{ok_b}/{len(model)}",
        )
    )  # fmt: skip
    # the same sweep on both cameras shares run ids (and seeds, and draws): outcomes run for run
    shared = sorted(set(rendered) & set(model))
    differ = [k for k in shared if rendered[k].passed != model[k].passed]
    wall_a = sum(s.wall_time_s for s in rendered.values())
    wall_b = sum(s.wall_time_s for s in model.values())
    return dict(
        alpha=ALPHA,
        matches=all(t["p_value"] >= ALPHA for t in tests),
        tests=tests,
        perception={
            key: dict(rendered=_perception_median(rendered, key), model=_perception_median(model, key))
            for key in PERCEPTION_KEYS
        },
        run_for_run=dict(shared=len(shared), passed_differently=differ),
        wall_time_s=dict(rendered=wall_a, model=wall_b),
        speedup=wall_a / wall_b if wall_b > 0 else None,
    )


def compare_command(args) -> Finished:
    from harness.campaign.rundirs import finished_runs
    from harness.sim.outputs import write_atomic

    runs = {}
    for which in ("rendered", "model"):
        folder = getattr(args, which)
        runs[which] = {k: s for k, s in finished_runs(folder).items() if s.robustness is not None}
        if not runs[which]:
            raise UsageError(f"{folder}: no finished run with margins; expected a campaign folder")
    result = compare_campaigns(runs["rendered"], runs["model"])
    out = args.out or args.model / "perception-compare.json"
    _writable(out)
    write_atomic(out, json.dumps(result, indent=2) + "\n")
    lines = [f"the runs of {args.model} against the rendered runs of {args.rendered}:"]
    for t in result["tests"]:
        if t["test"] == "Fisher exact":
            lines.append(
                f"  passed: rendered {t['rendered']}, model {t['model']}; Fisher p = {t['p_value']:.3f}"
            )
        else:
            lines.append(
                f"  {t['quantity']}: median rendered {t['rendered_median']:+.2f}, model {t['model_median']:+.2f}; "
                f"KS D = {t['statistic']:.2f}, p = {t['p_value']:.3f} ({t['n_rendered']} vs {t['n_model']} runs)"
            )
    r4r = result["run_for_run"]
    if r4r["shared"]:
        differ = r4r["passed_differently"]
        lines.append(
            f"  run for run: {r4r['shared'] - len(differ)} of {r4r['shared']} shared runs pass or fail alike"
            + (f" (not {', '.join(differ)})" if differ else "")
        )
    for key, v in result["perception"].items():
        rendered, model = ("-" if x is None else f"{x:.3g}" for x in (v["rendered"], v["model"]))
        lines.append(f"  {key} (median a run): rendered {rendered}, model {model}")
    if result["speedup"]:
        lines.append(f"  wall time: rendered {result['wall_time_s']['rendered']:.0f} s, model "
                     f"{result['wall_time_s']['model']:.0f} s ({result['speedup']:.1f}x)")  # fmt: skip
    verdict = "MATCH" if result["matches"] else "MISMATCH"
    lines.append(
        f"{verdict}: {'no' if result['matches'] else 'a'} test rejects at {ALPHA:g} (a match is no proof of "
        "equality: it says the runs cannot tell the two cameras apart)"
    )
    lines.append(f"written: {out}")
    return Finished(lines, 0 if result["matches"] else 1)
