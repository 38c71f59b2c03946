"""The report on one run, or on several runs of one scenario side by side
(``harness run --controller nmpc,pid`` writes DIR/nmpc and DIR/pid)."""

from __future__ import annotations

import csv
import gzip
import json
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydantic import ValidationError

from harness.config.scenario import ScenarioError, validate_scenario
from harness.report import ReportInputError
from harness.report.document import Document, Figure, Section, Table, Video, setting
from harness.report.figures import paper_figures
from harness.sim.outputs import read_trace
from harness.sim.trace_schema import Trace, separation_column
from harness.verdict.requirements import MARGIN_NAMES, REQUIREMENT_NAMES
from harness.verdict.summary import RunSummary, SummaryError, read_summary

# trace.csv (docs/reference/trace-columns.md): the columns a report needs, numbers in every row (and sep_<obstacle>_m)
TRACE_COLUMNS = [
    *("t_s", "x_m", "y_m", "z_m", "airspeed_mps", "gamma_deg", "psi_deg", "phi_deg", "theta_deg"),
    *("u_gamma_cmd", "u_psi_cmd", "dest_lat_deg", "dest_lon_deg", "dest_visible", "solve_ms"),
]


def read_json(path: Path, keys: tuple[str, ...] = ()) -> dict:
    """A JSON object with at least ``keys``, or ReportInputError naming the file."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ReportInputError(f"{path}: expected a JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise ReportInputError(f"{path}: expected a JSON object, got a {type(data).__name__}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise ReportInputError(f"{path}: expected the key(s) {', '.join(missing)}")
    return data


def invalid_file(path: Path, exc: Exception, required: tuple[str, ...] = ()) -> ReportInputError:
    """The error of a file its model's reader refused (OSError, no JSON, or pydantic's
    ValidationError), naming the file and the key; ``required``: the keys that make it one of its
    kind, named together when missing."""
    if not isinstance(exc, ValidationError):
        return ReportInputError(f"{path}: expected a JSON file ({exc})")
    errors = exc.errors()
    missing = [e["loc"][0] for e in errors if e["type"] == "missing" and e["loc"] in [(k,) for k in required]]
    if missing:
        return ReportInputError(f"{path}: expected the key(s) {', '.join(missing)}")
    first = errors[0]
    if not first["loc"]:
        return ReportInputError(f"{path}: expected a JSON object ({first['msg']})")
    key = ".".join(str(part) for part in first["loc"])
    return ReportInputError(f"{path}: key '{key}': {first['msg'].removeprefix('Value error, ')}")


def read_csv_table(path: Path, columns: tuple[str, ...], empty_ok: bool = False) -> list[dict]:
    """A CSV file's rows with at least ``columns``, one field per column, or ReportInputError
    naming the file. ``empty_ok``: a file without rows is an empty table, whatever its header."""
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows, header = list(reader), reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ReportInputError(f"{path}: expected a CSV table ({exc})") from None
    if empty_ok and not rows:
        return []
    missing = [k for k in columns if k not in header]
    if missing:
        raise ReportInputError(f"{path}: expected the column(s) {', '.join(missing)}")
    ragged = next((i for i, r in enumerate(rows, 1) if None in r or None in r.values()), None)
    if ragged is not None:
        raise ReportInputError(f"{path}: row {ragged}: expected one field per column of the header")
    return rows


def read_summary_json(path: Path) -> RunSummary:
    """A run's summary.json as its model (harness.verdict.summary), or ReportInputError naming the file."""
    try:
        return read_summary(path)
    except SummaryError as exc:
        raise ReportInputError(str(exc)) from None


def read_scenario_json(path: Path):
    try:
        return validate_scenario(read_json(path), str(path))
    except ScenarioError as exc:
        raise ReportInputError(str(exc)) from None


def read_run_trace(path: Path) -> dict:
    """A trace.csv(.gz) as columns, or ReportInputError naming the file: one header,
    every row as long as it, the documented columns numbers."""
    opener = gzip.open if str(path).endswith(".gz") else open
    try:
        with opener(path, "rt", newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, EOFError, UnicodeDecodeError, csv.Error) as exc:
        raise ReportInputError(f"{path}: expected a CSV trace ({exc})") from None
    if len(rows) < 2:
        raise ReportInputError(f"{path}: expected a header and one row per control step")
    ragged = next((i for i, r in enumerate(rows[1:], 2) if len(r) != len(rows[0])), None)
    if ragged is not None:
        raise ReportInputError(
            f"{path}: line {ragged} has {len(rows[ragged - 1])} fields, expected {len(rows[0])} as in the header"
        )
    trace = read_trace(path)
    required = [*TRACE_COLUMNS, *map(separation_column, Trace(trace).obstacles())]
    for key in required:
        if key not in trace:
            raise ReportInputError(f"{path}: expected a column '{key}'")
        if trace[key].dtype.kind not in "fiub":
            raise ReportInputError(f"{path}: column '{key}': expected numbers in every row")
    return trace


def find_runs(folder: Path) -> dict[str, Path]:
    """label -> run folder: the folder itself, or its sub-folders that hold a summary.json."""
    if (folder / "summary.json").is_file():
        return {read_summary_json(folder / "summary.json").controller: folder}
    runs = {d.name: d for d in sorted(folder.iterdir()) if d.is_dir() and (d / "summary.json").is_file()}
    if not runs:
        raise FileNotFoundError(f"{folder}: no summary.json here or in its sub-folders, and no campaign.json")
    return runs


def trace_of(folder: Path) -> dict | None:
    for name in ("trace.csv", "trace.csv.gz"):
        if (folder / name).is_file():
            return read_run_trace(folder / name)
    return None


def _flatten(node, prefix="") -> list[tuple[str, str]]:
    if isinstance(node, dict):
        return [kv for k, v in node.items() for kv in _flatten(v, f"{prefix}{k}.")]
    if isinstance(node, list) and node and isinstance(node[0], dict):
        return [kv for i, v in enumerate(node) for kv in _flatten(v, f"{prefix}{i}.")]
    return [(prefix[:-1], json.dumps(node) if isinstance(node, list) else node)]


def parameter_tables(scenario) -> list[Table]:
    """The scenario's keys in two tables: those that differ from the built-in defaults first,
    then every key grouped by its section (one row a section: its keys and values), true and
    false as settings, not as verdicts."""
    from harness.config.scenario import Scenario

    defaults = dict(_flatten(Scenario().model_dump(mode="json")))
    keys = _flatten(scenario.model_dump(mode="json"))
    changed = [
        [k, setting(v), setting(defaults[k]) if k in defaults else "-"]
        for k, v in keys
        if defaults.get(k) != v or k not in defaults
    ]
    groups: dict[str, list[str]] = {}
    for k, v in keys:
        section, _, rest = k.partition(".")
        groups.setdefault(section if rest else "(top level)", []).append(f"{rest or k} = {setting(v)}")
    return [
        Table(
            ["key", "value", "built-in default"],
            changed,
            "Keys that differ from the built-in defaults (the paper scenario's)"
            + ("" if changed else ": none"),
        ),
        Table(
            ["section", "keys"],
            [[g, "; ".join(items)] for g, items in groups.items()],
            "Every key, by section",
        ),
    ]


def _part(group, field: str):
    """A field of a summary's group (visibility, inputs, solver, robustness), or "" where a run
    that never flew has none."""
    return "" if group is None else _blank(getattr(group, field))


def _fmt_all(template: str, *values) -> str:
    """The values in the template, or "" where any is missing."""
    return "" if "" in values else template.format(*values)


def key_numbers(summaries: dict[str, RunSummary]) -> Table:
    labels = list(summaries)
    rows = []

    def add(name, get):
        rows.append([name] + [get(summaries[c]) for c in labels])

    add("outcome", lambda s: s.outcome.value)
    add("reason", lambda s: s.reason)
    add("simulated time [s]", lambda s: _blank(s.sim_time_s))
    add("final distance to the destination [m]", lambda s: _blank(s.final_distance_m))
    for obstacle in summaries[labels[0]].min_separation_m:
        add(
            f"closest approach to '{obstacle}', centre to centre [m]",
            lambda s, o=obstacle: s.min_separation_m.get(o, float("nan")),
        )
    add("largest lateral LOS [deg]", lambda s: _part(s.visibility, "max_abs_lat_deg"))
    add("largest longitudinal LOS [deg]", lambda s: _part(s.visibility, "max_abs_lon_deg"))
    add("time outside the valid area [s]", lambda s: _part(s.visibility, "time_outside_s"))
    add("control effort", lambda s: _blank(s.control_effort))
    add(
        "u_gamma min / max [m/s^2]",
        lambda s: _fmt_all("{:.4g} / {:.4g}", _part(s.inputs, "u_gamma_min"), _part(s.inputs, "u_gamma_max")),
    )
    add("largest |u_psi| [m/s^2]", lambda s: _part(s.inputs, "u_psi_max_abs"))
    add(
        "time at an input limit [%]",
        lambda s: "" if s.inputs is None else 100 * s.inputs.saturated_fraction,
    )
    add(
        "solve time median / p99 / max [ms]",
        lambda s: _fmt_all(
            "{:.3g} / {:.3g} / {:.3g}", *(_part(s.solver, k) for k in ("median_ms", "p99_ms", "max_ms"))
        ),
    )
    add("solver failures", lambda s: _part(s.solver, "failures"))
    add("realtime factor", lambda s: _blank(s.realtime_factor))
    for key in MARGIN_NAMES:  # >= 0 exactly where the requirement holds
        add(f"margin {key}{MARGIN_WORDS.get(key, '')}", lambda s, k=key: _part(s.robustness, k))
    return Table(["quantity"] + labels, rows)


MARGIN_WORDS = {  # what each margin measures, beside the closest approach (centre to centre)
    "no_collision_m": " (least distance to an obstacle's surface)",
    "reached_m": " (arrival radius less the closest approach to the destination)",
    "overall": " (the smallest margin, each scaled: set by whichever is least)",
}


def _blank(value):
    return "" if value is None else value


def key_frames(folder: Path) -> list[tuple[str, Path, float | None]]:
    """The video's key frames written in ``folder`` (DIR/frames): (name, png, time or None), in
    time order where key-frames.json gives it, else in the older fixed order."""
    from harness.sim.video import KEY_FRAMES, KEY_FRAMES_FILE

    times = {}
    if (folder / KEY_FRAMES_FILE).is_file():
        try:
            times = {str(k): float(v) for k, v in json.loads((folder / KEY_FRAMES_FILE).read_text()).items()}
        except (OSError, ValueError, TypeError, AttributeError):
            times = {}
    names = sorted(times, key=lambda n: (times[n], n)) if times else list(KEY_FRAMES)
    return [(n, folder / f"{n}.png", times.get(n)) for n in names if (folder / f"{n}.png").is_file()]


def key_frame_strip(folder: Path) -> Figure | None:
    """The onboard video's key frames (harness run --video), three a row, each with its time."""
    frames = key_frames(folder)
    if not frames:
        return None
    cols = min(3, len(frames))
    rows = -(-len(frames) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.3 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, (name, path, t) in zip(axes.flat, frames):
        ax.imshow(plt.imread(path))
        ax.set_title(name.replace("-", " ", 2) + ("" if t is None else f" (t = {t:.1f} s)"), fontsize=9)
    fig.tight_layout()
    return Figure(
        "the camera's view with its overlays (legend in the frame) at each obstacle's first detection and "
        "closest approach while in view, at the start of avoidance and at the end",
        fig,
    )


def detection_error_figure(traces: dict[str, dict]) -> Figure | None:
    """Detection error (detected minus true image point) against range and time, per object;
    None where every error is zero (a geometric camera without pixel noise)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    drawn = False
    for label, columns in traces.items():
        tr = Trace(columns)
        for name in tr.imaged():
            (du, dv), (tu, tv) = tr.image_point(name, "det"), tr.image_point(name, "true")
            err = np.hypot(du - tu, dv - tv)
            ok = np.isfinite(err)
            if not ok.any():
                continue
            rng = tr["dest_range_m"] if name == "destination" else tr.separation(name)
            a.plot(rng[ok], err[ok], ".", ms=2, label=f"{label.upper()} {name}")
            b.plot(tr["t_s"][ok], err[ok], ".", ms=2)
            drawn = drawn or bool(np.any(err[ok] > 0.0))
    if not drawn:  # no detection, or none in error (the geometric camera without noise): nothing to show
        plt.close(fig)
        return None
    a.set_xlabel("range [m]")
    b.set_xlabel("t [s]")
    for ax in (a, b):
        ax.set_ylabel("detection error [px]")
        ax.set_yscale("symlog", linthresh=0.1)
    a.legend(fontsize=7, markerscale=4)
    fig.tight_layout()
    return Figure("detected minus true image point of each object (the centre's projection)", fig)


def solver_histogram(traces: dict[str, dict]) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for label, tr in traces.items():
        t = np.asarray(tr["solve_ms"], float)
        ax.hist(
            t,
            bins=np.logspace(np.log10(max(t.min(), 1e-3)), np.log10(t.max() + 1e-9), 40),
            alpha=0.6,
            label=label.upper(),
        )
    ax.set_xscale("log")
    ax.set_xlabel("solve time per control step [ms]")
    ax.set_ylabel("steps")
    ax.legend()
    fig.tight_layout()
    return Figure("controller time per control step", fig)


def run_document(folder: Path, out_dir: Path | None = None) -> Document:
    runs = find_runs(folder)
    summaries = {label: read_summary_json(d / "summary.json") for label, d in runs.items()}
    first = next(iter(runs.values()))
    scenario = read_scenario_json(first / "scenario.json") if (first / "scenario.json").is_file() else None
    s0 = next(iter(summaries.values()))
    verdict = [
        f"{label.upper()}: {_judged(s)} ({s.outcome}: {s.reason}). {s.explanation}".rstrip()
        for label, s in summaries.items()
    ]
    sections = [Section("Verdict", verdict)]
    sections.append(
        Section(
            "Requirements",
            [
                Table(
                    ["requirement"] + list(summaries),
                    [[r] + [s.requirements.holds(r) for s in summaries.values()] for r in REQUIREMENT_NAMES],
                    "Reached: within the arrival radius. No collision: every obstacle's centre farther than its radius, "
                    "checked between ticks. Visibility: the destination in view and within the valid area while farther "
                    "than the terminal range. Input bounds: Table II's ranges. Solver: no failure.",
                )
            ],
        )
    )
    sections.append(Section("Key numbers", [key_numbers(summaries)]))
    traces = {label: tr for label, d in runs.items() if (tr := trace_of(d)) is not None}
    missing = [label for label in runs if label not in traces]
    figures = Section("Figures", [f"No trace was recorded for {', '.join(missing)}."] if missing else [])
    if traces and scenario is not None:
        figures.blocks += [Figure(caption, fig) for caption, fig in paper_figures(scenario, traces)]
        figures.blocks.append(solver_histogram(traces))
        errors = detection_error_figure(traces)
        if errors is not None:
            figures.blocks.append(errors)
    sections.append(figures)
    base = Path(out_dir) if out_dir is not None else folder / "report"
    for label, d in runs.items():
        blocks = []
        if (d / "camera.mp4").is_file():
            href = os.path.relpath((d / "camera.mp4").resolve(), base.resolve())
            blocks.append(Video(href, f"the onboard camera of {label.upper()}, with its overlays"))
        strip = key_frame_strip(d / "frames")
        if strip is not None:
            blocks.append(strip)
        if blocks:
            sections.append(Section(f"Onboard camera at the key events ({label.upper()})", blocks))
    if scenario is not None:
        sections.append(Section("Scenario parameters", parameter_tables(scenario)))
    plants = sorted({s.plant for s in summaries.values()})
    title = f"Run report: scenario '{s0.scenario}' on {', '.join(plants)}"
    subtitle = f"{', '.join(c.upper() for c in summaries)}; seed {s0.seed}; from {folder}"
    line, passed = _run_verdict(summaries)
    return Document(title, subtitle, sections, line, passed)


def _judged(summary: RunSummary) -> str:
    if summary.errored:
        return "did not fly (a harness error, not the law's)"
    if summary.passed:
        return "meets every requirement"
    return "FAILS: " + ", ".join(summary.requirements.failed())


def _run_verdict(summaries: dict[str, RunSummary]) -> tuple[str, bool | None]:
    """Red for a law that failed a requirement; neutral for a run that never flew (no evidence)."""
    failing = [label.upper() for label, s in summaries.items() if s.failed_a_requirement]
    errored = [label.upper() for label, s in summaries.items() if s.errored]
    errors = f"{', '.join(errored)} did not fly (harness error, not the law's)"
    if failing:
        verb = "fails" if len(failing) == 1 else "fail"
        return f"FAIL: {', '.join(failing)} {verb} a requirement" + (f"; {errors}" if errored else ""), False
    if errored:
        return f"INCONCLUSIVE: {errors}", None
    verb = "meets" if len(summaries) == 1 else "meet"
    return f"PASS: {', '.join(c.upper() for c in summaries)} {verb} every requirement", True
