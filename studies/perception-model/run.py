"""The perception error model against the rendered camera, on held-out runs: for each pair of
sweeps (light wind over fields: train.toml, heldout.toml; where the rendered camera loses the
static obstacle: train-lost.toml, heldout-lost.toml), the training runs flown with the rendered
camera, the model fitted from them (`harness perception fit`), the held-out runs flown with the
rendered camera, the fitted error model and the geometric camera, and the two comparisons
(`harness perception compare`). The tables of docs/results/perception-model.md. Each campaign
resumes where its folder holds runs; about five minutes on two idle cores. Writes results.md
beside this file.

    python studies/perception-model/run.py [--out reports/studies/perception-model] [--workers 2]
        [--samples N]

--samples N flies N samples of each sweep instead of its own number: a smoke test of the
script, not the study (the comparisons need the sweeps' own sizes), and it writes no results.
"""

import argparse
import csv
import gzip
import json
import math
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from campaigns import fly_sweep, harness  # noqa: E402
from provenance import write_results  # noqa: E402

PAIRS = {  # title -> (training sweep, held-out sweep)
    "Light wind over fields": ("train", "heldout"),
    "Where the rendered camera loses the static obstacle": ("train-lost", "heldout-lost"),
}
CAMERAS = {
    "rendered": ('camera.model="rendered"',),
    "model": ('camera.model="error-model"',),
    "geometric": ('camera.model="geometric"',),
}
PERCEPTION = {
    "false_detections_per_frame": "false detections a frame, median of runs",
    "misses": "obstacle misses a run, median",
    "pixel_error_px_median": "centroid error, median of runs' medians (px)",
    "false_tracks_confirmed": "false tracks confirmed, median",
}


def compare(rendered: Path, other: Path) -> dict:
    out = other / "perception-compare.json"
    harness("perception", "compare", str(rendered), str(other), "--out", str(out))
    return json.loads(out.read_text())


def fly_pair(train: str, heldout: str, out: Path, workers: int, samples: tuple[str, ...]) -> dict:
    """The pair's held-out rows by camera, and the comparisons of the model and of the geometric
    camera with the rendered one."""
    fly_sweep(str(HERE / f"{train}.toml"), out / train, workers, CAMERAS["rendered"], samples)
    model_file = out / train / "perception-model.json"
    if not model_file.is_file():
        harness("perception", "fit", str(out / train), ok=(0,))
    settings = dict(CAMERAS)
    settings["model"] = (*CAMERAS["model"], f'camera.error_model="{model_file}"')
    rows = {
        camera: fly_sweep(str(HERE / f"{heldout}.toml"), out / f"{heldout}-{camera}", workers, sets, samples)
        for camera, sets in settings.items()
    }
    comparisons = {
        c: compare(out / f"{heldout}-rendered", out / f"{heldout}-{c}") for c in ("model", "geometric")
    }
    return {"rows": rows, "comparisons": comparisons}


def ks(comparison: dict, quantity: str) -> str:
    """'median (KS p = ...)' of the compared campaign; '-' where compare had too few runs."""
    test = next((t for t in comparison["tests"] if t.get("quantity") == quantity), None)
    return "-" if test is None else f"{test['model_median']:.2f} (KS p = {test['p_value']:.2f})"


def rendered_median(rows: list[dict], quantity: str) -> str:
    values = sorted(float(r[quantity]) for r in rows if r[quantity] != "")
    return f"{statistics.median(values):.2f}" if values else "-"


def summary_table(pair: dict) -> list[str]:
    rows, model, geometric = pair["rows"], pair["comparisons"]["model"], pair["comparisons"]["geometric"]
    passed = {c: sum(r["passed"] == "True" for r in rows[c]) for c in rows}
    n = {c: len(rows[c]) for c in rows}
    lines = [
        "| | rendered | error model | geometric |",
        "|---|---|---|---|",
        f"| passed | {passed['rendered']} of {n['rendered']} | {passed['model']} of {n['model']} "
        f"| {passed['geometric']} of {n['geometric']} |",
    ]
    for quantity in ("no_collision_m", "overall"):
        lines.append(
            f"| `{quantity}`, median | {rendered_median(rows['rendered'], quantity)} | {ks(model, quantity)} "
            f"| {ks(geometric, quantity)} |"
        )
    for key, label in PERCEPTION.items():
        v = model["perception"][key]
        cells = ["-" if x is None else f"{x:.3g}" for x in (v["rendered"], v["model"])]
        lines.append(f"| {label} | {cells[0]} | {cells[1]} | - |")
    wall = model["wall_time_s"]
    lines.append(
        f"| wall time, sum of the runs | {wall['rendered']:,.0f} s | {wall['model']:,.0f} s "
        f"({model['speedup']:.1f}x less) | {geometric['wall_time_s']['model']:,.0f} s |"
    )
    for camera, c in (("error model", model), ("geometric camera", geometric)):
        differ = c["run_for_run"]["passed_differently"]
        lines.append("")
        lines.append(
            f"`harness perception compare` with the {camera}: **{'MATCH' if c['matches'] else 'MISMATCH'}**; "
            f"run for run, {c['run_for_run']['shared'] - len(differ)} of {c['run_for_run']['shared']} pass or fail "
            "alike" + (f" (not {', '.join(differ)})" if differ else "") + "."
        )
    return lines


def run_table(pair: dict) -> list[str]:
    by_camera = {c: {r["run_id"]: r for r in rows} for c, rows in pair["rows"].items()}
    lines = [
        "| held-out run | rendered: outcome, `no_collision_m` | error model | geometric |",
        "|---|---|---|---|",
    ]
    for run_id in sorted(by_camera["rendered"]):
        cells = []
        for camera in ("rendered", "model", "geometric"):
            r = by_camera[camera].get(run_id)
            cells.append("-" if r is None else f"{r['outcome']}, {float(r['no_collision_m']):.1f}")
        lines.append(f"| {run_id} | " + " | ".join(cells) + " |")
    return lines


RADIUS_BANDS_PX = (0.0, 6.0, 12.0, 24.0, 48.0, 84.0, float("inf"))  # 84 px: half the coarse top-hat's 168


def misses_by_radius(folders: list[Path]) -> list[str]:
    """The rendered camera's obstacle misses by the obstacle's image radius, over the frames of
    the runs in ``folders`` where it was in view and unoccluded (their detections tables)."""
    rows = []
    for folder in folders:
        for path in sorted((folder / "runs").glob("*/detections.csv.gz")):
            with gzip.open(path, "rt", newline="") as f:
                rows += [r for r in csv.DictReader(f) if r["object"] and r["kind"] == "obstacle"]
    lines = [
        "| image radius | frames | missed | range | median contrast |",
        "|---|---|---|---|---|",
    ]
    for lo, hi in zip(RADIUS_BANDS_PX, RADIUS_BANDS_PX[1:]):
        band = [r for r in rows if lo <= float(r["radius_px"]) < hi]
        if not band:
            continue
        missed = sum(float(r["detected"]) < 0.5 for r in band) / len(band)
        ranges = [float(r["range_m"]) for r in band]
        contrasts = [abs(float(r["contrast_dn"])) for r in band]
        contrast = statistics.median(c for c in contrasts if math.isfinite(c))  # NaN: not measured
        label = f"{lo:g}-{hi:g} px" if hi < float("inf") else f"{lo:g} px and more"
        lines.append(
            f"| {label} | {len(band)} | {missed:.0%} | {min(ranges):.0f}-{max(ranges):.0f} m | {contrast:.0f} DN |"
        )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("reports/studies/perception-model"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--samples", type=int, help="a smoke test: N samples of each sweep, no results")
    args = parser.parse_args()
    samples = ("--samples", str(args.samples)) if args.samples else ()
    started = time.perf_counter()
    body = []
    for title, (train, heldout) in PAIRS.items():
        pair = fly_pair(train, heldout, args.out, args.workers, samples)
        body += [f"**{title}** (`{train}.toml`, `{heldout}.toml`):", "", *summary_table(pair), ""]
        body += ["Run for run:", "", *run_table(pair), ""]
        body += [
            "The rendered camera's obstacle misses by image radius (its training and held-out runs, "
            "the frames with an obstacle in view):",
            "",
            *misses_by_radius([args.out / train, args.out / f"{heldout}-rendered"]),
            "",
        ]
    text = "\n".join(body)
    print(text)
    if not args.samples:
        write_results(
            HERE / "results.md", "python studies/perception-model/run.py", time.perf_counter() - started, text
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
