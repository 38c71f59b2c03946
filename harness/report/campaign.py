"""The report on a campaign: where the design meets its requirements and where
it stops, over what was swept."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import Normalize, TwoSlopeNorm
from matplotlib.ticker import MaxNLocator

from harness.campaign.batch import wilson_interval
from harness.campaign.records import CampaignRecord
from harness.campaign.rundirs import unreadable_runs
from harness.campaign.sweep import toml_value
from harness.config.scenario import load_scenario
from harness.report.campaign_data import SummaryRow, campaign_runs, read_campaign
from harness.report.document import Document, Figure, Section, Table, fmt, setting
from harness.report.figures import inputs, los, off_axis, planes
from harness.report.run import read_summary_json, trace_of
from harness.verdict.requirements import BY_MARGIN, LABELS, MARGIN_NAMES, REQUIREMENT_NAMES
from harness.verdict.summary import Outcome

WORST_RUNS = 5
MARKERS, LINES = ("o", "s", "^", "D", "v"), ("-", "--", ":", "-.")
FAILED_ROWS = 100


def _groups(rows, key):
    out = defaultdict(list)
    for r in rows:
        out[(r.plant, r.law, r.value(key))].append(r)
    return out


def executive_summary(rows: list[SummaryRow], grid_keys: list[str]) -> list[str]:
    """Sentences: per law and plant, for each requirement, the swept values where it fails."""
    sentences = []
    combos = sorted({(r.plant, r.law) for r in rows})
    for plant, law in combos:
        mine = [r for r in rows if r.plant == plant and r.law == law]
        n_ok = sum(r.passed for r in mine)
        lo, hi = wilson_interval(n_ok, len(mine))
        who = f"{law} on {plant}"
        sentences.append(
            f"{who}: {n_ok} of {len(mine)} runs meet every requirement "
            f"({100 * n_ok / len(mine):.0f} %, 95 % interval {100 * lo:.0f} to {100 * hi:.0f} %)."
        )
        for req in REQUIREMENT_NAMES:
            failing = [r for r in mine if not r.requirements.holds(req)]
            if not failing:
                continue
            located = False
            by_point = defaultdict(list)
            for r in mine:
                by_point[tuple(r.value(k) for k in grid_keys)].append(r.requirements.holds(req))
            bad_points = {p: float(np.mean(v)) for p, v in by_point.items() if np.mean(v) < 1.0}
            if grid_keys and len(by_point) >= 4 and len(bad_points) <= 3:
                where = "; ".join(
                    ", ".join(f"{k} = {setting(v)}" for k, v in zip(grid_keys, p))
                    + f" ({100 * rate:.0f} % hold there)"
                    for p, rate in sorted(bad_points.items())
                )
                sentences.append(
                    f"{who}: {LABELS[req]} fails only at {where}; it holds at the other "
                    f"{len(by_point) - len(bad_points)} grid points."
                )
                continue
            for key in grid_keys:
                by_value = defaultdict(list)
                for r in mine:
                    by_value[r.value(key)].append(r.requirements.holds(req))
                rates = {v: np.mean(oks) for v, oks in by_value.items()}
                bad = [
                    v
                    for v, rate in sorted(
                        rates.items(), key=lambda kv: str(kv[0]) if isinstance(kv[0], str) else kv[0]
                    )
                    if rate < 1.0
                ]
                good = [v for v in rates if rates[v] == 1.0]
                if bad and good:
                    numeric = all(isinstance(v, float) for v in rates)
                    if numeric and all(b > max(good) for b in bad):
                        where = f"above {key} = {fmt(max(good))} (from {fmt(min(bad))} on)"
                    elif numeric and all(b < min(good) for b in bad):
                        where = f"below {key} = {fmt(min(good))}"
                    else:
                        where = f"at {key} = " + ", ".join(setting(v) for v in bad)
                    worst = min(bad, key=lambda v: rates[v])
                    sentences.append(
                        f"{who}: {LABELS[req]} fails {where}; it holds in "
                        f"{100 * rates[worst]:.0f} % of the runs at {key} = {setting(worst)}."
                    )
                    located = True
            if not located:
                sentences.append(
                    f"{who}: {LABELS[req]} fails in {len(failing)} of {len(mine)} runs, "
                    "not tied to one swept value."
                )
    return sentences


def success_figure(rows, key) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 3.4))
    combos = sorted({(r.plant, r.law) for r in rows})
    for n, (plant, law) in enumerate(combos):
        groups = _groups([r for r in rows if r.plant == plant and r.law == law], key)
        values = sorted({v for (_, _, v) in groups}, key=lambda v: (isinstance(v, str), v))
        x = np.arange(len(values)) if any(isinstance(v, str) for v in values) else np.asarray(values, float)
        rate, lo, hi = [], [], []
        for v in values:
            members = groups[(plant, law, v)]
            k = sum(m.passed for m in members)
            a, b = wilson_interval(k, len(members))
            rate.append(k / len(members))
            lo.append(a)
            hi.append(b)
        # distinct markers, and the laws side by side by a small offset: equal rates do not hide one
        span = (np.ptp(x) if len(x) > 1 else 1.0) or 1.0
        shift = 0.012 * span * (n - (len(combos) - 1) / 2)
        (line,) = ax.plot(
            x + shift, rate, MARKERS[n % len(MARKERS)], ls=LINES[n % len(LINES)], ms=6, mfc="none", mew=1.5,
            label=f"{law} ({plant})",
        )  # fmt: skip
        ax.fill_between(x, lo, hi, alpha=0.12, color=line.get_color())
        if any(isinstance(v, str) for v in values):
            ax.set_xticks(x, [str(v) for v in values])
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(key)
    ax.set_ylabel("runs meeting every requirement")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return Figure(f"success rate against {key}, with its 95 % Wilson band (other swept values pooled)", fig)


def heatmaps(rows, keys) -> Figure:
    combos = sorted({(r.plant, r.law) for r in rows})
    a_vals = sorted({r.value(keys[0]) for r in rows}, key=str)
    b_vals = sorted({r.value(keys[1]) for r in rows}, key=str)
    if all(isinstance(v, float) for v in a_vals):
        a_vals = sorted(a_vals)
    if all(isinstance(v, float) for v in b_vals):
        b_vals = sorted(b_vals)
    fig, axes = plt.subplots(1, len(combos), figsize=(4.2 * len(combos), 3.6), squeeze=False)
    for ax, (plant, law) in zip(axes[0], combos):
        grid = np.full((len(b_vals), len(a_vals)), np.nan)
        for i, b in enumerate(b_vals):
            for j, a in enumerate(a_vals):
                m = [
                    r
                    for r in rows
                    if r.plant == plant and r.law == law and r.value(keys[0]) == a and r.value(keys[1]) == b
                ]
                if m:
                    grid[i, j] = np.mean([r.passed for r in m])
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn", origin="lower", aspect="auto")
        ax.set_xticks(range(len(a_vals)), [setting(v) for v in a_vals], fontsize=7)
        ax.set_yticks(range(len(b_vals)), [setting(v) for v in b_vals], fontsize=7)
        ax.set_xlabel(keys[0], fontsize=8)
        ax.set_ylabel(keys[1], fontsize=8)
        ax.set_title(f"{law} on {plant}", fontsize=9)
        for i in range(len(b_vals)):
            for j in range(len(a_vals)):
                if not np.isnan(grid[i, j]):
                    ax.text(j, i, f"{100 * grid[i, j]:.0f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="success rate")
    return Figure(f"success rate (%) over {keys[0]} and {keys[1]}", fig)


def law_keys(grid: dict) -> list[str]:
    """Grid keys that choose among variants of a law (more than one value, any of them a string
    or a boolean, e.g. nmpc.threat): the report compares their values side by side, as it
    compares controllers."""
    return [
        k
        for k, values in grid.items()
        if k != "scenario" and len(values) > 1 and any(isinstance(v, (str, bool)) for v in values)
    ]


def law_label(row: SummaryRow, keys: list[str]) -> str:
    """The controller and the values of the law keys, as written: 'NMPC threat=collision-course'."""
    return " ".join([row.controller.upper()] + [f"{k.rsplit('.', 1)[-1]}={row.values[k]}" for k in keys])


def polar_keys(grid: dict) -> tuple[str, str] | None:
    """(direction, speed) when the grid sweeps a direction in degrees against the speed of the
    same thing (wind.direction_deg and wind.speed_mps), every other grid key held at one value,
    choosing the law (one map per law) or the scenario (pooled: a cell holds every geometry)."""
    pair = next(
        ((k, k[: -len("direction_deg")] + "speed_mps") for k in grid if k.endswith("direction_deg")), None
    )
    others = [k for k, v in grid.items() if k not in pair and len(v) > 1] if pair else []
    if pair is None or pair[1] not in grid or set(others) - {*law_keys(grid), "scenario"}:
        return None
    return pair


def cell_edges(values: list[float], circular: bool = False) -> np.ndarray:
    """Edges halfway between sorted grid values; directions wrap round when they go round."""
    v = np.asarray(values, float)
    if len(v) == 1:
        return v[0] + (np.array([-180.0, 180.0]) if circular else np.array([-0.5, 0.5]))
    gaps = np.diff(v)
    if circular and v[0] + 360.0 - v[-1] <= gaps.max():  # all the way round
        ends = [(v[-1] - 360.0 + v[0]) / 2, (v[-1] + v[0] + 360.0) / 2]
    else:
        ends = [v[0] - gaps[0] / 2, v[-1] + gaps[-1] / 2]
    edges = np.concatenate([[ends[0]], v[:-1] + gaps / 2, [ends[1]]])
    return edges if circular else np.maximum(edges, 0.0)


POLAR_CLIP = 1.0  # the overall margin's colours saturate beyond +-this


def polar_maps(rows, keys: tuple[str, str]) -> list[Figure]:
    """Per plant and law: the smallest overall margin and the success rate of each cell of a
    direction x speed grid, as polar maps (the direction the wind blows from, north up, clockwise)."""
    direction, speed = keys
    d_vals = sorted({float(r.value(direction)) for r in rows})
    s_vals = sorted({float(r.value(speed)) for r in rows})
    edges, radius = cell_edges(d_vals, circular=True), cell_edges(s_vals)
    # a quad's sides are straight on polar axes: each cell is drawn as `steps` quads of <= 3 deg
    steps = max(1, math.ceil(np.diff(edges).max() / 3.0))
    theta = np.radians(np.concatenate([np.linspace(a, b, steps + 1)[:-1] for a, b in zip(edges, edges[1:])]))
    theta = np.append(theta, np.radians(edges[-1]))
    figures = []
    for plant, law in sorted({(r.plant, r.law) for r in rows}):
        worst, rate = np.full((2, len(s_vals), len(d_vals)), np.nan)
        for i, sp in enumerate(s_vals):
            for j, d in enumerate(d_vals):
                m = [
                    r
                    for r in rows
                    if (r.plant, r.law) == (plant, law)
                    and float(r.value(speed)) == sp
                    and float(r.value(direction)) == d
                ]
                if m:
                    worst[i, j] = min(r.margin("overall") for r in m)
                    rate[i, j] = np.mean([r.passed for r in m])
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.8), subplot_kw={"projection": "polar"})
        panels = (
            (worst, TwoSlopeNorm(0.0, -POLAR_CLIP, POLAR_CLIP), "smallest overall margin", "extend"),
            (rate, Normalize(0.0, 1.0), "success rate", None),
        )
        for ax, (grid, norm, label, extend) in zip(axes, panels):
            fine = np.repeat(grid, steps, axis=1)
            mesh = ax.pcolormesh(
                theta, radius, np.ma.masked_invalid(fine), cmap="RdYlGn", norm=norm, edgecolors="face", lw=0.3
            )  # edges in the face colour: no seams between a cell's quads in the PDF
            mesh.set_array(np.ma.masked_where(np.isnan(fine), fine))  # the values, -inf kept (an error)
            ax.set_theta_zero_location("N")
            ax.set_theta_direction(-1)
            ax.set_ylim(0.0, radius[-1])
            ax.set_rlabel_position(edges[1] if len(d_vals) > 1 else 22.5)
            if len(d_vals) <= 12:
                ax.set_xticks(np.radians(d_vals))
            ax.tick_params(axis="x", labelsize=7)
            ax.tick_params(axis="y", labelsize=6, labelcolor="0.35")
            ax.set_title(label, fontsize=9, pad=14)
            for i in range(len(s_vals)):
                r_mid = (radius[i] + radius[i + 1]) / 2
                for j, d in enumerate(d_vals):  # the value in each cell wide enough to hold it
                    if (
                        not np.isnan(grid[i, j])
                        and r_mid / radius[-1] * np.radians(edges[j + 1] - edges[j]) > 0.2
                    ):
                        text = f"{grid[i, j]:.2g}" if extend else f"{100 * grid[i, j]:.0f}%"
                        ink = "black" if 0.2 < norm(grid[i, j]) < 0.8 else "white"  # on the dark ends
                        ax.text(np.radians(d), r_mid, text, ha="center", va="center", fontsize=6, color=ink)
            fig.colorbar(
                mesh, ax=ax, shrink=0.7, pad=0.12, extend="both" if extend else "neither", label=label
            )
        fig.suptitle(f"{law} on {plant}", fontsize=10)
        fig.tight_layout()
        figures.append(
            Figure(
                f"{law} on {plant}: left, the smallest overall margin of each cell's runs "
                f"(red: a requirement fails, green: all hold; colours clipped to [-{fmt(POLAR_CLIP)}, "
                f"{fmt(POLAR_CLIP)}], the numbers are not); right, the share of runs meeting every "
                f"requirement. Angle: {direction}, the direction the wind blows from (0 deg = north, at the "
                f"top, clockwise); radius: {speed}.",
                fig,
            )
        )
    return figures


def distributions(rows) -> Figure:
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    for plant, law in sorted({(r.plant, r.law) for r in rows}):
        mine = [r for r in rows if r.plant == plant and r.law == law]
        sep = [r.min_separation_m for r in mine if r.min_separation_m is not None]
        los_ = [r.max_abs_los_deg for r in mine if r.max_abs_los_deg is not None]
        a.hist(sep, bins=30, alpha=0.5, label=f"{law} ({plant})")
        b.hist(los_, bins=30, alpha=0.5, label=f"{law} ({plant})")
    a.set_xlabel("closest approach to any obstacle, centre to centre [m]")
    b.set_xlabel("largest destination LOS [deg]")
    for ax in (a, b):
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return Figure("distributions over the campaign", fig)


def margin_figure(rows) -> Figure:
    keys = [k for k in MARGIN_NAMES if any(r.margin(k) > -math.inf for r in rows)]
    cols = min(3, len(keys))  # three a row: legible ticks on an A4 page
    nrows = -(-len(keys) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(9, 2.8 * nrows), squeeze=False)
    for ax in axes.flat[len(keys) :]:
        ax.axis("off")
    for ax, key in zip(axes.flat, keys):
        floor = -3.0 * (BY_MARGIN[key].scale if key in BY_MARGIN else 1.0)  # far failures pile up here
        clipped = 0
        for plant, law in sorted({(r.plant, r.law) for r in rows}):
            values = np.array([r.margin(key) for r in rows if (r.plant, r.law) == (plant, law)])
            values = values[values > -math.inf]
            clipped += int((values < floor).sum())
            if values.size:
                ax.hist(np.maximum(values, floor), bins=20, alpha=0.5, label=f"{law} ({plant})")
        ax.axvline(0.0, color="k", lw=1)
        ax.set_xlabel(key + (f"\n({clipped} below {fmt(floor)} shown at it)" if clipped else ""), fontsize=9)
        ax.tick_params(labelsize=9)
        ax.xaxis.set_major_locator(MaxNLocator(4))
    for row in axes:
        row[0].set_ylabel("runs")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return Figure("robustness margins over the campaign: left of the black line a requirement fails", fig)


def margin_tables(rows) -> list:
    """The smallest margins per plant and law, and the runs with the smallest overall margin."""
    stats = []
    for plant, law in sorted({(r.plant, r.law) for r in rows}):
        mine = [r for r in rows if (r.plant, r.law) == (plant, law)]
        for key in MARGIN_NAMES:
            values = np.array([m for r in mine if (m := r.margin(key)) > -math.inf])
            if values.size:
                stats.append(
                    [
                        f"{law} on {plant}",
                        key,
                        values.min(),
                        np.percentile(values, 5),
                        np.median(values),
                        int((values < 0).sum()),
                    ]
                )
    scales = ", ".join(f"{k} / {fmt(BY_MARGIN[k].scale)}" for k in BY_MARGIN)
    smallest = sorted(rows, key=lambda r: r.margin("overall"))[:WORST_RUNS]
    return [
        "A margin is >= 0 exactly where its requirement holds (metres, degrees, m/s^2); `overall` is the "
        f"smallest of {scales} (an input on the box's edge does not lower it). The smallest margins say "
        "how close the runs that passed came to failing.",
        Table(["law", "margin", "smallest", "5th percentile", "median", "runs below 0"], stats),
        Table(
            ["run", "overall", "outcome", "explanation"],
            [[r.run_id, r.margin("overall"), r.outcome.value, r.explanation] for r in smallest],
        ),
    ]


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k} of {n} ({100 * k / n:.0f} %, {100 * lo:.0f}-{100 * hi:.0f} %)"


def law_comparison(rows) -> list:
    """Each law (controller and law keys) on each plant over the same runs: how often each
    requirement holds, with its 95 % Wilson interval, the smallest margins and the effort."""
    series = sorted({(r.plant, r.law) for r in rows})
    table = []
    for plant, law in series:
        mine = [r for r in rows if (r.plant, r.law) == (plant, law)]
        n = len(mine)
        effort = [r.control_effort for r in mine if r.control_effort is not None]
        table.append(
            [
                f"{law} on {plant}",
                _rate(sum(r.passed for r in mine), n),
                *(
                    _rate(sum(r.requirements.holds(k) for r in mine), n)
                    for k in ("reached", "no_collision", "visibility")
                ),
                sum(r.outcome is Outcome.COLLISION for r in mine),
                min(r.margin("no_collision_m") for r in mine),
                min(r.margin("overall") for r in mine),
                float(np.median(effort)) if effort else float("nan"),
            ]
        )
    fig, ax = plt.subplots(figsize=(8.5, 0.5 + 0.45 * len(series) * 4))
    names = ["every requirement", "reached", "no collision", "visibility"]
    shares = (
        lambda r: r.passed,
        lambda r: r.requirements.reached,
        lambda r: r.requirements.no_collision,
        lambda r: r.requirements.visibility,
    )
    height = 0.8 / len(series)
    for i, (plant, law) in enumerate(series):
        mine = [r for r in rows if (r.plant, r.law) == (plant, law)]
        k = np.array([sum(share(r) for r in mine) for share in shares])
        lo, hi = np.array([wilson_interval(int(x), len(mine)) for x in k]).T
        y = np.arange(len(names)) + i * height
        rate = k / len(mine)
        error = np.maximum([rate - lo, hi - rate], 0.0)  # rounding can put an end a hair inside
        ax.barh(y, rate, height, xerr=error, label=f"{law} on {plant}", capsize=2)
    ax.set_yticks(np.arange(len(names)) + 0.4 - height / 2, names)
    ax.invert_yaxis()
    ax.set_xlim(0, 1.02)
    ax.set_xlabel("share of the runs (bars: 95 % Wilson interval)")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return [
        "The same runs flown by each law (the same conditions, seeds and draws), side by side.",
        Table(
            [
                "law",
                "every requirement",
                "reached",
                "no collision",
                "visibility",
                "collisions",
                "smallest no_collision_m",
                "smallest overall",
                "median effort",
            ],
            table,
        ),
        Figure("each requirement's hold rate per law", fig),
    ]


def _blank(value):
    return "" if value is None else value


def _distribution(dist) -> str:
    """A random key's distribution as campaign.json writes it: 'dist uniform, low 1, high 5'."""
    return ", ".join(f"{p} {fmt(v)}" for p, v in dist.model_dump(mode="json").items())


def campaign_document(folder: Path) -> Document:
    folder = Path(folder)
    campaign = read_campaign(folder / "campaign.json")
    sweep = campaign.sweep
    every_run, points = campaign_runs(folder, campaign)
    laws = law_keys(sweep.grid)
    every_run = [r.model_copy(update={"law": law_label(r, laws)}) for r in every_run]
    # a run that never flew (a harness error) says nothing about the law: it is left out of
    # every rate and figure, and listed apart
    rows = [r for r in every_run if not r.errored]
    errored = [r for r in every_run if r.errored]
    grid_keys = [k for k in sweep.grid if k not in laws]
    summary = executive_summary(rows, grid_keys) or ["No run flew." if errored else "No finished runs."]
    incomplete = _incomplete(campaign, folder, len(every_run))
    summary = [*([f"The campaign is {incomplete}."] if incomplete else []), *summary]
    sections = [Section("Executive summary", [*_errored_sentence(errored, len(every_run)), *summary])]
    unreadable = unreadable_runs(folder)
    if unreadable:  # a truncated summary.json: the run is unfinished, and said so
        sections[0].blocks.append(
            f"{len(unreadable)} run folder(s) hold no readable summary.json and are left out (complete them "
            f"with harness batch ... --resume): " + ", ".join(d.name for d in unreadable[:20])
        )
    swept = [[k, ", ".join(setting(v) for v in vs)] for k, vs in sweep.grid.items()]
    swept += [[k, _distribution(d)] for k, d in sweep.random.items()]
    held = (
        f"Everything else is held at the scenario '{sweep.scenario}': plants {', '.join(sweep.plants)}, "
        f"controllers {', '.join(sweep.controllers)}, {sweep.samples} sample(s) per grid point, "
        f"campaign seed {sweep.seed}."
    )
    sections.append(
        Section("What was swept and what was held", [held, Table(["key", "values or distribution"], swept)])
    )
    by_param = Section("Success against each swept parameter")
    for key in grid_keys if rows else ():
        by_param.blocks.append(success_figure(rows, key))
    if len(grid_keys) == 2 and rows:
        by_param.blocks.append(heatmaps(rows, grid_keys))
    if not grid_keys:
        by_param.blocks.append("Nothing was swept on a grid.")
    sections.append(by_param)
    polar = polar_keys(sweep.grid)
    if polar is not None and rows:
        sections.append(
            Section(
                f"Robustness map: {polar[1]} against {polar[0]}",
                [
                    "Where the law holds over the swept wind, one cell per grid point: a cell's colour is "
                    "its worst run, so a single failure there shows red"
                    + (
                        f" (each cell pools the {len(sweep.grid['scenario'])} scenarios swept)."
                        if len(sweep.grid.get("scenario", [])) > 1
                        else "."
                    ),
                    *polar_maps(rows, polar),
                ],
            )
        )
    if len({(r.plant, r.law) for r in rows}) > 1:
        sections.insert(1, Section("Laws compared", law_comparison(rows)))
    if rows:
        sections.append(Section("Distributions", [distributions(rows)]))
    if any(r.margins["overall"] is not None for r in rows):
        sections.append(Section("Robustness margins", [margin_figure(rows), *margin_tables(rows)]))

    table = []
    for p in points:
        values = ", ".join(f"{k}={setting(v)}" for k, v in p.values.items()) or "nominal"
        table.append(
            [
                values,
                p.plant,
                p.controller,
                p.runs,
                p.errored,
                math.nan if p.success_rate is None else p.success_rate,
                f"{fmt(p.success_ci95[0])} - {fmt(p.success_ci95[1])}",
                # statistics of the runs that have the number (None where none has: shown "-")
                math.nan if p.min_separation_m is None else p.min_separation_m.median,
                math.nan if p.max_abs_los_deg is None else p.max_abs_los_deg.max,
                math.nan if p.control_effort is None else p.control_effort.median,
            ]
        )
    sections.append(
        Section(
            "Each law per grid point",
            [
                Table(
                    [
                        "grid point",
                        "plant",
                        "controller",
                        "runs",
                        "errored",
                        "success rate (of the runs that flew)",
                        "95 % interval",
                        "median closest approach, centre to centre [m]",
                        "largest LOS [deg]",
                        "median effort",
                    ],
                    table,
                )
            ],
        )
    )

    failed = [r for r in rows if not r.passed]
    failed_rows = [
        [r.run_id, r.outcome.value, ", ".join(r.requirements.failed()), r.explanation or r.reason]
        for r in failed[:FAILED_ROWS]
    ]
    blocks = [
        f"{len(failed)} of {len(rows)} runs failed a requirement."
        + (f" The first {FAILED_ROWS} are listed." if len(failed) > FAILED_ROWS else "")
    ]
    if failed_rows:
        blocks.append(Table(["run", "outcome", "failed", "explanation"], failed_rows))
    sections.append(Section("Failed runs", blocks))
    if errored:
        sections.append(_errored_section(errored))

    scenario_cache = {}
    for rank, r in enumerate(worst_runs(rows, WORST_RUNS), 1):
        run_dir = folder / "runs" / r.run_id
        first = first_failed_margin(r)
        s = Section(
            f"Worst run {rank}: {r.run_id}",
            [
                f"{r.controller.upper()} on {r.plant}: {r.outcome} ({r.reason}). " + r.explanation,
                f"Repeat it alone: {r.command}",
                Table(
                    ["quantity", "value"],
                    [
                        *(
                            [
                                [
                                    f"margin of the requirement that failed first ({first})",
                                    _blank(r.margins[first]),
                                ]
                            ]
                            if first
                            else []
                        ),
                        ["overall margin (the smallest margin, scaled)", _blank(r.margins["overall"])],
                        ["closest approach, centre to centre [m]", _blank(r.min_separation_m)],
                        ["largest LOS [deg]", _blank(r.max_abs_los_deg)],
                        ["control effort", _blank(r.control_effort)],
                        ["seed", _blank(r.seed)],
                    ],
                ),
            ],
        )
        trace = trace_of(run_dir) if (run_dir / "summary.json").is_file() else None
        if trace is None:
            s.blocks.append("No trace was recorded for this run.")
        else:
            values = dict(read_summary_json(run_dir / "summary.json").values)
            spec = values.pop("scenario", None) or campaign.scenario_spec or sweep.scenario
            overrides = tuple(f"{k}={toml_value(v)}" for k, v in values.items())
            if (spec, overrides) not in scenario_cache:
                scenario_cache[spec, overrides] = load_scenario(spec, overrides)
            sc = scenario_cache[spec, overrides]
            s.blocks.append(Figure("x-y and x-z planes", planes(sc, {r.controller: trace})))
            angles = off_axis(sc, {r.controller: trace})
            if angles is not None:  # what a threat explanation rests on
                s.blocks.append(Figure("each obstacle's off-axis angle against the threat gate", angles))
            s.blocks.append(Figure("destination line of sight", los(sc, {r.controller: trace})))
            s.blocks.append(Figure("inputs and their ranges", inputs(sc, {r.controller: trace})))
        sections.append(s)
    title = f"Campaign report: '{campaign.name}'"
    n_failed = sum(not r.passed for r in rows)
    subtitle = (
        f"{len(every_run)} runs ({n_failed} failed a requirement, {len(errored)} errored) in "
        f"{campaign.time_taken_s:.0f} s; harness {campaign.version}; from {folder}"
    )
    line, passed = _verdict(n_failed, len(rows), len(errored), incomplete)
    line += by_law(rows) if n_failed else ""  # the count a reader compares with validate's verdict
    return Document(title, subtitle, sections, line, passed)


def by_law(rows) -> str:
    """'; by law: NMPC 4 of 48, PID 4 of 48' where more than one law flew: the campaign's count is
    over every law, validate's verdict over the law under validation alone."""
    laws = sorted({r.controller for r in rows})
    if len(laws) < 2:
        return ""
    parts = [
        f"{law.upper()} {sum(not r.passed for r in rows if r.controller == law)} of "
        f"{sum(r.controller == law for r in rows)}"
        for law in laws
    ]
    return "; by law: " + ", ".join(parts)


# the cause first: a run that collides or loses the destination does not reach it either
CAUSE_FIRST = ("no_collision", "visibility", "input_bounds", "solver", "reached")


def first_failed_margin(row) -> str | None:
    """The margin of the requirement a failed run failed first in cause order (a collision's,
    not the distance still to go that ``overall`` may be set by), or None."""
    for req in CAUSE_FIRST:
        if not row.requirements.holds(req):
            margin = next((m for m, r in BY_MARGIN.items() if r.name == req), None)
            if margin is not None and margin in row.margins:
                return margin
    return None


def _cell(row) -> tuple[str, str]:
    """A run's grid point and plant (run ids are pPPP-sSSSS-PLANT-LAW)."""
    return row.run_id.split("-")[0], row.plant


def _draw(row) -> tuple[str, str]:
    """A run's grid point and sample: NMPC and PID fly the same draws."""
    parts = row.run_id.split("-")
    return parts[0], parts[1] if len(parts) > 1 else ""


def _cause(row) -> tuple:
    return (str(row.outcome), tuple(row.requirements.failed()))


def worst_runs(rows, n: int) -> list:
    """Up to ``n`` runs, worst first by (failed, overall margin), spread over distinct failures:
    first runs each of a new cause (outcome and requirements failed) in a new grid cell, then of a
    new draw (grid point and sample: NMPC and PID share them), then the worst left."""
    ordered = sorted(rows, key=lambda r: (r.passed, r.margin("overall")))
    failing = [r for r in ordered if not r.passed]
    chosen, causes, cells, draws = [], set(), set(), set()
    tests = (
        lambda r: _cause(r) not in causes and _cell(r) not in cells,
        lambda r: _draw(r) not in draws and _cell(r) not in cells,
        lambda r: _draw(r) not in draws,
        lambda r: True,
    )
    for k, test in enumerate(tests):
        for r in ordered if k == len(tests) - 1 else failing:  # spread the failures, then the rest
            if len(chosen) >= n:
                return chosen
            if r in chosen or not test(r):
                continue
            chosen.append(r)
            causes.add(_cause(r))
            cells.add(_cell(r))
            draws.add(_draw(r))
    return chosen


def _incomplete(campaign: CampaignRecord, folder: Path, finished: int) -> str | None:
    """'incomplete: N of M runs; complete it with ...' for an interrupted campaign, else None."""
    expected = campaign.runs_expected
    if not expected or finished >= expected:
        return None
    sweep = campaign.sweep_spec or "SWEEP.toml"
    return f"incomplete: {finished} of {expected} runs; complete it with harness batch {sweep} --out {folder} --resume"


def _verdict(n_failed: int, n_flown: int, n_errored: int, incomplete: str | None) -> tuple[str, bool | None]:
    """The title block's line and colour: red for a requirement that failed; neutral where the
    campaign is incomplete or runs errored and none failed (evidence is missing); green only
    when every run of the campaign flew and held."""
    errors = f"{n_errored} runs errored (harness errors, not the law's)" if n_errored else None
    notes = "".join(f"; {note}" for note in (errors, incomplete) if note)
    if n_failed:
        return f"FAIL: {n_failed} of {n_flown} runs fail a requirement{notes}", False
    if incomplete:
        return f"INCOMPLETE: {incomplete.removeprefix('incomplete: ')}" + (
            f"; {errors}" if errors else ""
        ), None
    if errors:
        held = f"every requirement held in the other {n_flown}" if n_flown else "no run flew"
        return f"INCONCLUSIVE: {errors}; {held}", None
    if n_flown:
        return f"PASS: all {n_flown} runs meet every requirement", True
    return "No finished runs", None


def _errored_sentence(errored: list[SummaryRow], total: int) -> list[str]:
    if not errored:
        return []
    return [
        f"{len(errored)} of {total} runs errored (harness errors, not the law's: they never flew) and are "
        "left out of every rate and figure below; see 'Runs that errored'."
    ]


def _errored_section(errored: list[SummaryRow]) -> Section:
    listed = [[r.run_id, r.reason, r.command] for r in errored[:FAILED_ROWS]]
    return Section(
        "Runs that errored",
        [
            f"{len(errored)} runs did not fly: a harness error (a run past the per-run timeout, a crash, a "
            "setting found bad late), not a failure of the law. Fix the cause and run them again."
            + (f" The first {FAILED_ROWS} are listed." if len(errored) > FAILED_ROWS else ""),
            Table(["run", "reason", "repeat it alone"], listed),
        ],
    )
