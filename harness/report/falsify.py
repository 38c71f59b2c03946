"""The report on a falsification (harness falsify): whether the search found a run where a
requirement fails and after how many runs, where it looked, the run it found, and over
repeated searches how often each method falsifies."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import TwoSlopeNorm

from harness.campaign.sweep import toml_value
from harness.config.scenario import ScenarioError, load_scenario
from harness.falsify.records import (
    Evaluation,
    EvaluationsError,
    FalsifyJson,
    read_evaluations,
    read_falsify,
)
from harness.falsify.spec import Spec, Values
from harness.report import ReportInputError
from harness.report.campaign import polar_keys
from harness.report.document import Document, Figure, Section, Table, fmt
from harness.report.figures import los, planes
from harness.report.run import invalid_file, read_summary_json, trace_of
from harness.verdict.requirements import BY_MARGIN, MARGIN_NAMES
from harness.verdict.summary import RunSummary

SMALLEST_ROWS = 10
MARKERS = "os^Dv<>"


def read_falsify_json(path: Path) -> FalsifyJson:
    """falsify.json as its model (records.py's), or ReportInputError naming the file and the key."""
    try:
        return read_falsify(path)
    except (OSError, ValueError) as exc:
        raise invalid_file(path, exc) from None


def read_evaluation_rows(path: Path, spec: Spec) -> list[Evaluation]:
    """evaluations.csv's rows (records.py's reader), or ReportInputError naming the file and row."""
    try:
        return read_evaluations(path, spec)
    except EvaluationsError as exc:
        raise ReportInputError(str(exc)) from None


def _number(value) -> float:
    """A number of falsify.json for a table: null (no value, or not finite) shows as '-'."""
    return float("nan") if value is None else value


def _show(value):
    """A searched value for a table: a choice of true/false as written in the spec, not pass/FAIL."""
    return toml_value(value) if isinstance(value, bool) else value


def _values_text(values: dict) -> str:
    return ", ".join(f"{k} = {fmt(_show(v))}" for k, v in values.items())


def _objective(row: Evaluation) -> float:
    """A run's objective for a figure or a table: NaN where it has none (it errored: not drawn)."""
    return math.nan if row.objective is None else row.objective


def _norm(rows, scale: float) -> TwoSlopeNorm:
    """Diverging at 0: green up to +scale, red down to the smallest finite value found (at most
    -scale), so that every failing run shows red."""
    low = min((r.objective for r in rows if math.isfinite(_objective(r))), default=0.0)
    return TwoSlopeNorm(0.0, -scale if low >= 0.0 else max(low, -scale), scale)


def _coordinates(rows, key) -> tuple[np.ndarray, list[str] | None]:
    """A searched key's values as numbers, or positions with their labels (a choice)."""
    values = [r.values[key] for r in rows]
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.array(values), None
    labels = sorted({str(v) for v in values})
    return np.array([labels.index(str(v)) for v in values], float), labels


def objective_figure(rows, objective: str, scale: float) -> Figure:
    methods = list(dict.fromkeys(r.method for r in rows))
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for search in sorted({(r.method, r.search) for r in rows}):
        mine = sorted((r for r in rows if (r.method, r.search) == search), key=lambda r: r.evaluation)
        x = np.array([r.evaluation for r in mine])
        y = np.array([_objective(r) if math.isfinite(_objective(r)) else np.nan for r in mine])
        colour = f"C{methods.index(search[0])}"
        ax.plot(x, y, "o", ms=3, color=colour, alpha=0.6)
        ax.step(x, np.fmin.accumulate(y), where="post", color=colour, lw=1.3, alpha=0.8)
    for i, m in enumerate(methods):
        ax.plot([], [], "o-", ms=3, color=f"C{i}", label=m)
    ax.axhline(0.0, color="k", lw=1)
    finite = [abs(r.objective) for r in rows if math.isfinite(_objective(r))]
    symlog = max(finite, default=0.0) > 10 * scale
    if symlog:
        ax.set_yscale("symlog", linthresh=scale)
    ax.set_xlabel("evaluation (runs so far in its search)")
    ax.set_ylabel(objective)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    errors = sum(not math.isfinite(_objective(r)) for r in rows)
    return Figure(
        f"{objective} of each run (points) and its running minimum (line), per search, coloured by method; "
        "below the black line a requirement fails"
        + (f" (symmetric log scale, linear within +-{fmt(scale)})" if symlog else "")
        + (f"; {errors} run(s) without a margin (an error) are not drawn" if errors else ""),
        fig,
    )


def explored_figure(rows, keys: list[str], objective: str, scale: float, best_id: str | None) -> Figure:
    """Each pair of searched keys: the points run, coloured by the objective (a direction
    against a speed on polar axes: where the wind blows from, north up, clockwise)."""
    pairs = list(itertools.combinations(keys, 2)) or [(keys[0], None)]
    ncols = min(3, len(pairs))
    nrows = math.ceil(len(pairs) / ncols)
    fig = plt.figure(figsize=(4.4 * ncols + 1.0, 4.0 * nrows + 0.4), layout="constrained")
    norm = _norm(rows, scale)
    colour = np.clip([_objective(r) for r in rows], -2 * scale, 2 * scale)  # NaN (an error): no colour
    methods = list(dict.fromkeys(r.method for r in rows))
    axes = []
    for n, (a, b) in enumerate(pairs, 1):
        polar = polar_keys({a: [], b: []}) if b else None
        ax = fig.add_subplot(nrows, ncols, n, projection="polar" if polar else None)
        axes.append(ax)
        if polar:
            (x, _), (y, _) = _coordinates(rows, polar[0]), _coordinates(rows, polar[1])
            x = np.radians(x)
            ax.set_theta_zero_location("N")
            ax.set_theta_direction(-1)
            ax.set_title(f"{polar[0]} (angle) against {polar[1]} (radius)", fontsize=8, pad=12)
        else:
            (x, x_labels), (y, y_labels) = _coordinates(rows, a), _coordinates(rows, b) if b else (None, None)
            if y is None:
                y = np.array([_objective(r) for r in rows])
            for set_ticks, labels in ((ax.set_xticks, x_labels), (ax.set_yticks, y_labels)):
                if labels:
                    set_ticks(range(len(labels)), labels)
            ax.set_xlabel(a, fontsize=8)
            ax.set_ylabel(b or objective, fontsize=8)
        for i, m in enumerate(methods):
            mine = np.array([r.method == m for r in rows])
            ax.scatter(
                x[mine],
                y[mine],
                c=colour[mine],
                cmap="RdYlGn",
                norm=norm,
                s=18,
                marker=MARKERS[i % 7],
                edgecolors="0.3",
                linewidths=0.3,
            )
            ax.scatter([], [], marker=MARKERS[i % 7], color="0.6", edgecolors="0.3", label=m)
        best = np.array([r.run_id == best_id for r in rows])
        if best.any():
            ax.scatter(
                x[best], y[best], marker="*", s=220, facecolors="none", edgecolors="k", label="best run"
            )
        ax.tick_params(labelsize=7)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=7)
    fig.colorbar(ScalarMappable(norm, "RdYlGn"), ax=axes, fraction=0.03, extend="both", label=objective)
    return Figure(
        f"the points each search ran, coloured by {objective} (red: a requirement fails; colours clipped "
        f"to [{fmt(norm.vmin)}, {fmt(norm.vmax)}]: the smallest found or -{fmt(scale)}, to {fmt(scale)}), "
        "marker by method; the star is the run the search found",
        fig,
    )


def _scenario(folder: Path, report: FalsifyJson, summary: RunSummary):
    """The run's scenario: the spec's with the run's values (as campaign.py rebuilds its worst
    runs), else falsifying.toml for the falsifying run."""
    spec = report.scenario_spec or report.spec.scenario
    try:
        return load_scenario(spec, tuple(f"{k}={toml_value(v)}" for k, v in summary.values.items()))
    except ScenarioError:
        toml = folder / "falsifying.toml"
        if summary.run_id != report.best.run_id or not toml.is_file():
            raise
        return load_scenario(str(toml))


def _margin(summary: RunSummary, key: str) -> float:
    """A margin of the run for a table ('-' where it has none: it never flew, or no obstacle)."""
    return _number(None if summary.robustness is None else getattr(summary.robustness, key))


def run_section(folder: Path, report: FalsifyJson, rows: list[Evaluation]) -> Section:
    best = report.best
    falsified = report.falsified
    s = Section(f"{'Falsifying' if falsified else 'Best'} run: {best.run_id}")
    s.blocks.append(f"Outcome: {best.outcome}. {best.explanation}".strip())
    row = next((r for r in rows if r.run_id == best.run_id), None)
    if row is not None and row.command:
        s.blocks.append(f"Repeat it alone: {row.command}")
    if falsified and (folder / "falsifying.toml").is_file():
        s.blocks.append(
            "Or from the scenario file with every searched key written out: harness run "
            f"{folder / 'falsifying.toml'} --plant {report.spec.plant} "
            f"--controller {report.spec.controller}"
        )
    run_dir = folder / "runs" / best.run_id
    if not (run_dir / "summary.json").is_file():
        s.blocks.append(f"No summary.json in {run_dir}.")
        return s
    summary = read_summary_json(run_dir / "summary.json")
    s.blocks.append(
        Table(
            ["quantity", "value"],
            [[f"margin {k}", _margin(summary, k)] for k in MARGIN_NAMES]
            + [[k, _show(v)] for k, v in summary.values.items()]
            + [["seed", summary.seed]],
        )
    )
    trace = trace_of(run_dir)
    if trace is None:
        s.blocks.append("No trace was recorded for this run.")
        return s
    try:
        sc = _scenario(folder, report, summary)
    except ScenarioError as exc:
        s.blocks.append(f"The run's scenario could not be rebuilt for its figures: {exc}")
        return s
    s.blocks.append(Figure("x-y and x-z planes", planes(sc, {summary.controller: trace})))
    s.blocks.append(Figure("destination line of sight", los(sc, {summary.controller: trace})))
    return s


def _runs_done(folder: Path, report: FalsifyJson) -> int | None:
    """The runs of the first search done so far where it is neither falsified nor finished (an
    interrupted search: its runs on disk may be ahead of its evaluations), else None."""
    n, budget = report.evaluations, report.budget
    if report.falsified or (report.complete and n >= budget):
        return None
    on_disk = [d for d in (folder / "runs").glob(f"{report.method}-s00-e*") if (d / "summary.json").is_file()]
    return max(n, len(on_disk))


def falsify_document(folder: Path) -> Document:
    folder = Path(folder)
    report = read_falsify_json(folder / "falsify.json")
    rows = read_evaluation_rows(folder / "evaluations.csv", report.spec)
    spec, objective, best, method = report.spec, report.objective, report.best, report.method
    likely = spec.most_likely  # the objective is -log p: the figures show the margin instead
    shown = objective if not likely else spec.margin
    scale = BY_MARGIN[shown].scale if shown in BY_MARGIN else 1.0
    space = spec.ranges
    keys = spec.keys

    first, n, budget = report.first_falsified_at, report.evaluations, report.budget
    n_searches = sum(x.method == method for x in report.searches)
    over = f" over its {n_searches} searches (seeds)" if n_searches > 1 else ""
    errors = report.errors
    done = _runs_done(folder, report)
    resume = f"resume with harness falsify SPEC --out {folder} --resume (its spec and flags)"
    if done is not None:  # neither falsified nor finished: say so, never a pass
        verdict = [f"Incomplete: {done} of {budget} runs; {resume}. None so far has {objective} < 0."]
    elif best is None:
        verdict = [
            f"No run flew: all {errors} runs errored (a harness error, not a verdict on the law)."
            if errors
            else f"No run was evaluated (budget {budget})."
        ]
    if best is not None:
        robustness = fmt(float(best.robustness)) if best.robustness is not None else "not finite"
        smallest = (
            f"The smallest {objective}{over}: {robustness} at {_values_text(best.values)} "
            f"({best.run_id}, {best.outcome}). {best.explanation}".strip()
        )
        if done is not None:
            verdict.append(smallest)
        elif not report.falsified:
            who = (
                f"none of {n_searches} {method} searches found a run"
                if n_searches > 1
                else f"the {method} search found no run"
            )
            verdict = [
                f"Not falsified within the budget of {budget} runs: {who} with {objective} < 0 "
                f"(where a requirement fails). {smallest}"
            ]
        elif first is not None:
            verdict = [
                f"Falsified: the {method} search, minimising {objective}, found a run where a requirement "
                f"fails at evaluation {first} (of {n} runs, budget {budget}). {smallest}"
            ]
        else:
            verdict = [
                f"Falsified, but not by the first {method} search ({n} runs, budget {budget}): one of its "
                f"{n_searches} searches found a run where a requirement fails. {smallest}"
            ]
    if likely and best is not None and report.falsified:
        verdict = [
            f"Most likely failure found: the {method} search over the density of [distributions], "
            f"among the runs failing {spec.failure_text}, found the densest at log-density "
            f"{fmt(best.log_density)}: {_values_text(best.values)} ({best.run_id}, {best.outcome}; "
            f"{spec.margin} = {fmt(_number(best.robustness))}), after its first failure at evaluation "
            f"{fmt(_number(first))} of {n} runs (budget {budget}). {best.explanation}".strip()
        ]
    if errors and best is not None:
        verdict.append(
            f"{errors} run(s) errored (never flew): not counterexamples, and not in the search's minimum."
        )
    summary_rows = [
        ["falsified", "yes" if report.falsified else "no"],
        ["method", method],
        ["objective", objective if not likely else f"most-likely (a failure: {spec.failure_text})"],
        ["budget [runs]", budget],
        ["evaluations", n],
        ["first falsified at", _number(first)],
    ]
    if best is not None:
        summary_rows += [["best robustness", _number(best.robustness)], ["best run", best.run_id]]
        if best.log_density is not None:
            summary_rows.append(["best log-density", best.log_density])
        summary_rows += [
            ["outcome", best.outcome],
            *([f"best {k}", _show(v)] for k, v in best.values.items()),
        ]
    sections = [Section("Verdict", [*verdict, Table(["quantity", "value"], summary_rows)])]

    ranges = {
        k: ", ".join(fmt(_show(v)) for v in d.values)
        if isinstance(d, Values)
        else f"{fmt(d.low)} to {fmt(d.high)}"
        for k, d in space.items()
    }
    for k, d in (spec.distributions or {}).items():  # a distributed key: its law, as written
        ranges[k] = ", ".join(f"{name} = {_show(v)}" for name, v in d.model_dump().items() if v is not None)
    minimises = (
        f"{objective} (< 0: a requirement fails)"
        if not likely
        else f"minus the log-density of the runs failing {spec.failure_text} (a passing run "
        f"ranks behind every failure, by its {spec.margin}), in the distributions' standard-normal "
        f"space clipped to +-{fmt(spec.sigmas)} sigma,"
    )
    sections.append(
        Section(
            "What was searched",
            [
                f"Scenario '{spec.scenario}' on {spec.plant} with "
                f"{spec.controller}; everything not searched is held at the scenario's value. The "
                f"{method} search minimises {minimises} over {len(keys)} "
                f"key(s), at most {budget} runs a search.",
                Table(
                    ["key", "range or values" if not spec.distributions else "range, values or distribution"],
                    [[k, ranges[k]] for k in keys],
                ),
            ],
        )
    )

    searches = [
        [
            x.search,
            x.method,
            x.seed,
            "yes" if x.falsified else "no",
            x.evaluations,
            _number(x.first_falsified_at),
            _number(x.best_robustness),
        ]
        for x in report.searches
    ]
    header = ["search", "method", "seed", "falsified", "evaluations", "first falsified at"]
    table = Table([*header, f"smallest {shown}" if not likely else f"{shown} of its best"], searches)
    if rows:
        drawn = (
            rows if not likely else [r.model_copy(update={"objective": r.margins.get(shown)}) for r in rows]
        )
        sections.append(
            Section(f"{shown} against evaluation", [objective_figure(drawn, shown, scale), table])
        )
        smallest = sorted(rows, key=lambda r: (r.objective is None, _objective(r)))[:SMALLEST_ROWS]
        sections.append(
            Section(
                "Explored points",
                [
                    explored_figure(drawn, keys, shown, scale, best and best.run_id),
                    Table(
                        ["run", "method", "evaluation", *keys, "outcome", objective]
                        + (["log-density", shown] if likely else []),
                        [
                            [
                                r.run_id,
                                r.method,
                                r.evaluation,
                                *(_show(r.values[k]) for k in keys),
                            ]
                            + [r.outcome, _objective(r)]
                            + ([_number(r.log_density), _number(r.margins.get(shown))] if likely else [])
                            for r in smallest
                        ],
                        f"The {len(smallest)} runs with the smallest {objective}"
                        + (" (the densest failures first)" if likely else ""),
                    ),
                ],
            )
        )
    else:
        sections.append(Section(f"{shown} against evaluation", ["evaluations.csv holds no runs.", table]))
    if best is not None:
        sections.append(run_section(folder, report, rows))

    if report.repeat:
        stats = [
            [
                m,
                x.searches,
                x.falsified,
                x.falsification_rate,
                _number(x.median_runs_to_falsify),
                _number(x.mean_runs_to_falsify),
            ]
            for m, x in report.repeat.items()
        ]
        sections.append(
            Section(
                "Repeated searches",
                [
                    f"Independent searches (seeds) of each method, at a budget of {budget} runs each: how "
                    "often a method finds a run where a requirement fails, and how many runs it takes to the "
                    "first ('-' where no search falsified).",
                    Table(
                        ["method", "searches", "falsified", "falsification rate", "median runs to falsify"]
                        + ["mean runs to falsify"],
                        stats,
                    ),
                ],
            )
        )
    title = f"Falsification report: '{report.name}'"
    subtitle = (
        f"{spec.controller} on {spec.plant}, scenario '{spec.scenario}'; "
        f"{method} minimising {objective}; {'FALSIFIED' if report.falsified else 'not falsified'}; "
        f"from {folder}"
    )
    if report.falsified and likely:
        line = f"MOST LIKELY FAILURE: log-density {fmt(best.log_density)} ({best.run_id}) within {n} runs"
        passed = False
    elif report.falsified:
        line, passed = f"FALSIFIED: {objective} < 0 found within {n} runs", False
    elif done is not None:
        line, passed = f"Incomplete: {done} of {budget} runs; {resume}", None
    elif best is None:  # nothing flew: no verdict on the law either way
        line, passed = verdict[0], None
    else:
        lost = next((x.errors for x in report.searches if x.method == method), 0)  # its own
        flew = f"{n - lost} runs that flew ({lost} errored)" if lost else f"{n} runs"
        line, passed = f"Not falsified: {objective} stayed >= 0 over {flew} (a search, not a proof)", True
    return Document(title, subtitle, sections, line, passed)
