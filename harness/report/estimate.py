"""The report on an estimate (harness estimate): the probability that the law fails over the
envelope, with its interval, first; how the estimate and its interval came to be against the
runs spent; where in the envelope the failures lie, over the density they are drawn from; the
probability of each requirement; and the most likely failure, to repeat alone.

"Most influential" keys (the failure-samples figure draws the two that rank first): each
distributed key's value is mapped to the standard-normal space of the estimate (u =
Phi^-1(F(x)); a choice at the middle of its value's slab), and a key scores the absolute
difference of the mean u of the failing runs and of the passing runs (errored runs left out),
over their pooled standard deviation. It is a descriptive measure of the samples (unweighted:
for subset and cross-entropy the samples are where the method looked, not draws of the
envelope), and it sees a shift of the failures, not a spread: a key whose failures lie at both
ends of its range (a direction that fails in two opposite sectors) can score low.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy import stats

from harness.campaign.sweep import toml_value
from harness.estimation import clopper_pearson
from harness.estimation.envelope import (
    Choice,
    Envelope,
    LogNormal,
    Normal,
    TruncNormal,
    Uniform,
    VonMises,
    Weibull,
)
from harness.estimation.records import EstimateJson, read_estimate, read_evaluations
from harness.report import ReportInputError
from harness.report.document import Document, Figure, Section, Table, fmt
from harness.report.run import invalid_file
from harness.verdict.requirements import REQUIREMENT_NAMES

FAILURE_ROWS = 10  # the failures by density in the most likely failure's section
RUNNING_POINTS = 400  # at most this many points of the running Monte Carlo estimate are drawn
GRID = 160  # density grid points per continuous axis
EXACT = {"mc": "exact Clopper-Pearson"}
INTERVAL = {
    "mc": "exact Clopper-Pearson binomial interval",
    "subset": "approximate: log-normal about the estimate with Au & Beck's coefficient of variation "
    "(an upper bound summed over the levels)",
    "cross-entropy": "approximate: normal, from the importance weights of the final sample",
}


# -- reading ---------------------------------------------------------------------------------


def is_estimate(folder: Path) -> bool:
    return (Path(folder) / "estimate.json").is_file()


def read_estimate_json(path: Path) -> EstimateJson:
    """estimate.json as its model (records.py's), or ReportInputError naming the file and the key."""
    try:
        return read_estimate(path)
    except (OSError, ValueError) as exc:
        raise invalid_file(path, exc) from None


def read_evaluation_rows(path: Path, keys: list[str]) -> list[dict]:
    """evaluations.csv's rows (records.py's reader, which checks each row), or ReportInputError
    naming the file and the row."""
    try:
        return read_evaluations(path, keys)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ReportInputError(f"{path}: expected a CSV table ({exc})") from None
    except ValueError as exc:
        raise ReportInputError(str(exc)) from None


# -- the envelope in words -------------------------------------------------------------------


def _num(x: float) -> str:
    return fmt(float(x))


def describe(d) -> str:
    """A distribution in words, with its truncation."""
    if isinstance(d, Choice):
        values = ", ".join(fmt(toml_value(v) if isinstance(v, bool) else v) for v in d.values)
        p = "equally likely" if d.p is None else "with probabilities " + ", ".join(_num(x) for x in d.p)
        return f"one of {values}, {p}"
    if isinstance(d, Uniform):
        return f"uniform on [{_num(d.low)}, {_num(d.high)}]"
    if isinstance(d, TruncNormal):
        return f"normal, mean {_num(d.mean)}, std {_num(d.std)}, truncated to [{_num(d.low)}, {_num(d.high)}]"
    if isinstance(d, Normal):
        text = f"normal, mean {_num(d.mean)}, std {_num(d.std)}"
    elif isinstance(d, LogNormal):
        text = f"log-normal, median {_num(d.median)}, sigma {_num(d.sigma)} (of the log)"
    elif isinstance(d, Weibull):
        text = f"Weibull, shape {_num(d.shape)}, scale {_num(d.scale)}"
    elif isinstance(d, VonMises):
        text = f"von Mises, mean {_num(d.mean_deg)} deg, concentration {_num(d.kappa)}"
    else:
        text = d.dist
    if d.low is not None or d.high is not None:
        lo, hi = d.support
        text += f", truncated to [{_num(lo)}, {_num(hi)}] (renormalised)"
    return text


def law_of(envelope: Envelope) -> str:
    """The law flown: the controller and the variant its nmpc.* fixed keys choose."""
    variant = {k: v for k, v in envelope.fixed.items() if k.startswith("nmpc.")}
    law = envelope.controller.upper()
    if variant:
        law += " variant " + ", ".join(f"{k} = {toml_value(v)}" for k, v in variant.items())
    elif envelope.controller == "nmpc":
        law += " (the paper's law)"
    drawn = [k for k in envelope.distributions if k.startswith("nmpc.")]
    if drawn:
        law += f"; drawn per run: {', '.join(drawn)}"
    return law


def _failure_rule(envelope: Envelope) -> str:
    if envelope.failure == ["any"]:
        return "a run fails when it fails any requirement"
    return f"a run fails when it fails {' or '.join(envelope.failure)}"


# -- numbers ---------------------------------------------------------------------------------


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def _flew(r: dict) -> bool:
    return r["outcome"] != "error"


def _requirements(r: dict) -> list[str]:
    return r["failed_requirements"].split() if r["failed_requirements"] else []


def running_mc(rows: list[dict], confidence: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(runs, estimate, CP low, CP high) after each run (at most RUNNING_POINTS of them, the last
    always): the estimate of the first n runs, as estimate.json has it after n."""
    failed = np.cumsum([r["failed"] for r in rows])
    n = len(rows)
    at = np.unique(np.r_[np.linspace(1, n, min(n, RUNNING_POINTS)).round().astype(int), n]) if n else []
    at = np.asarray(at, int)
    bounds = np.array([clopper_pearson(int(failed[k - 1]), int(k), confidence) for k in at]).reshape(-1, 2)
    return at, failed[at - 1] / at if n else np.array([]), bounds[:, 0], bounds[:, 1]


def runs_by_stage(rows: list[dict]) -> dict[str, int]:
    """Runs per stage, in the order the method ran them (evaluations.csv's)."""
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["stage"]] = counts.get(r["stage"], 0) + 1
    return counts


def _u_of(d, marginal, values) -> np.ndarray:
    """Values of a key in the standard-normal space of the estimate (a choice: its slab's middle)."""
    if isinstance(d, Choice):
        k = np.array([_choice_index(d, v) for v in values], float)
        mid = (marginal.cdf(k) + marginal.cdf(k - 1)) / 2
        return stats.norm.ppf(np.clip(mid, 1e-12, 1 - 1e-12))
    return stats.norm.ppf(np.clip(marginal.cdf(np.asarray(values, float)), 1e-12, 1 - 1e-12))


def _choice_index(d: Choice, value) -> int:
    for i, v in enumerate(d.values):
        if value == v or str(value) == str(v) or str(value) == toml_value(v):
            return i
        if isinstance(v, int | float) and not isinstance(v, bool) and isinstance(value, float) and value == v:
            return i
    return -1


def influence(envelope: Envelope, rows: list[dict]) -> dict[str, float]:
    """Each key's |mean u failing - mean u passing| / pooled std (module docstring); NaN where
    the runs that flew are not both failing and passing."""
    flew = [r for r in rows if _flew(r)]
    failing = np.array([r["failed"] for r in flew], bool)
    out = {}
    for key, d, m in zip(envelope.keys, envelope.distributions.values(), envelope.marginals()):
        if failing.all() or not failing.any():
            out[key] = math.nan
            continue
        u = _u_of(d, m, [r[key] for r in flew])
        a, b = u[failing], u[~failing]
        pooled = math.sqrt((a.var() + b.var()) / 2)
        diff = abs(a.mean() - b.mean())
        out[key] = diff / pooled if pooled > 0 else (math.inf if diff > 0 else 0.0)
    return out


def influential_keys(envelope: Envelope, rows: list[dict]) -> tuple[list[str], dict[str, float]]:
    """The (at most) two keys that rank first by influence(); in the file's order where it has none."""
    scores = influence(envelope, rows)
    keys = envelope.keys
    if all(math.isnan(s) for s in scores.values()):
        return keys[:2], scores
    ranked = sorted(keys, key=lambda k: (-(scores[k] if not math.isnan(scores[k]) else -1), keys.index(k)))
    return ranked[:2], scores


# -- figures ---------------------------------------------------------------------------------


def mc_figure(rows: list[dict], record: EstimateJson) -> Figure:
    at, p, low, high = running_mc(rows, record.confidence)
    fig, ax = plt.subplots(figsize=(8, 3.8))
    pct = f"{record.confidence:.0%}"
    ax.fill_between(at, low, high, step=None, color="C0", alpha=0.2, label=f"{pct} Clopper-Pearson interval")
    ax.plot(at, p, color="C0", lw=1.6, label="estimate (failures / runs)")
    if record.target is not None:
        ax.axhline(record.target, color="k", ls="--", lw=1, label=f"target {fmt(record.target)}")
    ends = np.cumsum(list(runs_by_stage(rows).values()))
    for n in ends[:-1]:
        ax.axvline(n, color="0.6", ls=":", lw=0.8)
    ax.set_xlim(0, max(len(rows), 1))
    ax.set_ylim(0, min(1.0, max(float(high.max()) if len(high) else 1.0, record.target or 0.0) * 1.1))
    ax.set_xlabel("runs spent")
    ax.set_ylabel("P(failure)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return Figure(
        f"the running Monte Carlo estimate of P(failure) over the first n runs (recomputed from "
        f"evaluations.csv) and its {pct} Clopper-Pearson interval; dotted lines: the ends of the batches"
        + (" (where the sequential test looked)" if record.target is not None else "")
        + (f"; dashed: the target {fmt(record.target)}" if record.target is not None else ""),
        fig,
    )


def adaptive_figure(rows: list[dict], record: EstimateJson) -> Figure:
    """Subset: each level's threshold and the product of the conditional probabilities so far;
    cross-entropy: each iteration's level; both with the final estimate and its interval."""
    counts = runs_by_stage(rows)
    spent = dict(zip(counts, np.cumsum(list(counts.values()))))
    stages = [s for s in record.stages if s.stage in spent]
    x = np.array([spent[s.stage] for s in stages], float)
    subset = record.method == "subset"
    fig, (ax_level, ax_p) = plt.subplots(1, 2, figsize=(9, 3.8), sharex=True)
    ax_level.plot(x, [s.level for s in stages], "o-", color="C1")
    ax_level.axhline(0.0, color="k", lw=1)
    ax_level.set_xlabel("runs spent")
    ax_level.set_ylabel(f"{'threshold b_i' if subset else 'level gamma_t'} on {record.envelope.score}")
    ax_level.set_title("subset levels" if subset else "cross-entropy levels", fontsize=9)
    ax_level.grid(alpha=0.3)
    if subset:
        product = np.cumprod([_number(s.conditional_probability) for s in stages])
        ax_p.plot(x, product, "o-", color="C0", label="product of the conditional probabilities")
    total = len(rows)
    if record.probability is not None and record.probability > 0:
        lo, hi = _number(record.ci_low), _number(record.ci_high)
        ax_p.errorbar(
            [total], [record.probability], yerr=[[record.probability - lo], [hi - record.probability]],
            fmt="s", color="C3", capsize=4, label=f"estimate, {record.confidence:.0%} interval (approximate)",
        )  # fmt: skip
        if lo <= 0:
            ax_p.annotate("lower bound 0", (total, record.probability), fontsize=7, xytext=(4, -12),
                          textcoords="offset points")  # fmt: skip
    if record.target is not None:
        ax_p.axhline(record.target, color="k", ls="--", lw=1, label=f"target {fmt(record.target)}")
    if ax_p.has_data():
        ax_p.set_yscale("log")
        ax_p.legend(fontsize=7)
    ax_p.set_xlim(0, total * 1.05)
    ax_p.set_xlabel("runs spent")
    ax_p.set_ylabel("P(failure)")
    ax_p.set_title("the estimate", fontsize=9)
    ax_p.grid(alpha=0.3, which="both")
    fig.tight_layout()
    caption = (
        "left: the threshold b_i of each subset level on the score (the last is 0: the failure "
        "domain); right: the product of the levels' conditional probabilities P(g <= b_i | g <= "
        "b_i-1) so far, and the final estimate with its approximate interval"
        if subset
        else "left: the level gamma_t of each cross-entropy iteration (it reaches 0 when the proposal "
        "covers the failure domain); right: the final estimate from the last (fresh) sample with its "
        "approximate interval"
    )
    return Figure(caption + ", against the runs spent (log scale)", fig)


def _axis(d, marginal, values) -> tuple[np.ndarray, np.ndarray, list[str] | None]:
    """(cell edges, density at the cell centres, tick labels or None) along a key."""
    if isinstance(d, Choice):
        k = np.arange(len(d.values))
        labels = [str(toml_value(v)) if isinstance(v, bool) else str(v) for v in d.values]
        return np.r_[k - 0.5, k[-1] + 0.5], np.exp(marginal.logpmf(k)), labels
    lo, hi = (float(x) for x in marginal.support())
    data = np.asarray([v for v in values if isinstance(v, int | float)], float)
    if not math.isfinite(lo):
        lo = min(float(marginal.ppf(0.001)), *(data.min(initial=math.inf),))
    if not math.isfinite(hi):
        hi = max(float(marginal.ppf(0.999)), *(data.max(initial=-math.inf),))
    edges = np.linspace(lo, hi, GRID + 1)
    centres = (edges[:-1] + edges[1:]) / 2
    return edges, np.exp(marginal.logpdf(centres)), None


def _positions(d, values) -> np.ndarray:
    if isinstance(d, Choice):
        return np.array([_choice_index(d, v) for v in values], float)
    return np.array([v if isinstance(v, int | float) else np.nan for v in values], float)


def samples_figure(record: EstimateJson, rows: list[dict], keys: list[str]) -> Figure:
    """The runs over the two most influential keys (a 1-D version with one key), passing faint,
    failing marked, errored hollow, the most likely failure starred, over the joint density of
    the two keys (the product of their marginals) shaded."""
    envelope = record.envelope
    dists = envelope.distributions
    marginal = dict(zip(envelope.keys, envelope.marginals()))
    best = record.most_likely.run_id if record.most_likely else None
    failing = np.array([r["failed"] for r in rows], bool)
    errored = np.array([not _flew(r) for r in rows], bool)
    passing = ~failing & ~errored
    starred = np.array([r["run_id"] == best for r in rows], bool)
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    a = keys[0]
    ea, da, la = _axis(dists[a], marginal[a], [r[a] for r in rows])
    xa = _positions(dists[a], [r[a] for r in rows])
    if len(keys) == 2:
        b = keys[1]
        eb, db, lb = _axis(dists[b], marginal[b], [r[b] for r in rows])
        xb = _positions(dists[b], [r[b] for r in rows])
        density = np.outer(db, da)  # rows: key b, columns: key a
        mesh = ax.pcolormesh(ea, eb, density, cmap="Blues", shading="flat", alpha=0.7, rasterized=True)
        fig.colorbar(mesh, ax=ax, label="joint density of the two keys")
        y = xb
        ax.set_ylabel(b)
        if lb:
            ax.set_yticks(range(len(lb)), lb)
        what = f"{b} against {a}"
        shade = f"the joint density of {a} and {b} (the product of their marginals: independent), shaded"
    else:
        centres = (ea[:-1] + ea[1:]) / 2 if la is None else np.arange(len(la))
        twin = ax.twinx()
        twin.fill_between(centres, da, step="mid" if la else None, color="C0", alpha=0.25)
        twin.set_ylim(0, da.max() * 1.15 if da.max() > 0 else 1)
        twin.set_ylabel(f"density of {a}")
        ax.set_zorder(twin.get_zorder() + 1)
        ax.patch.set_visible(False)
        y = np.array([_number(r["score"]) for r in rows])
        y = np.where(np.isnan(y), 0.0, y)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(f"{envelope.score} (score; errored runs at 0)")
        what = f"{envelope.score} against {a}"
        shade = f"the density of {a}, shaded"
    ax.scatter(xa[passing], y[passing], s=16, color="0.25", alpha=0.45, edgecolors="white", linewidths=0.4,
               label="passed")  # fmt: skip
    ax.scatter(xa[failing], y[failing], s=36, marker="x", color="C3", label="failed", linewidths=1.4)
    if errored.any():
        ax.scatter(xa[errored], y[errored], s=30, marker="s", facecolors="none", edgecolors="k",
                   linewidths=0.8, label="errored (no verdict)")  # fmt: skip
    if starred.any():
        ax.scatter(xa[starred], y[starred], s=320, marker="*", facecolors="gold", edgecolors="k",
                   linewidths=1.0, label="most likely failure", zorder=5)  # fmt: skip
    ax.set_xlabel(a)
    if la:
        ax.set_xticks(range(len(la)), la)
    ax.set_xlim(ea[0], ea[-1])
    ax.legend(fontsize=8, loc="upper right", framealpha=0.9)
    fig.tight_layout()
    adaptive = (
        ""
        if record.method == "mc"
        else f"; the {record.method} runs are where the method looked (levels or proposals), not "
        "draws of the envelope, so their crowding is not the density"
    )
    return Figure(
        f"the runs, {what}: passing faint, failing as red crosses, errored (a harness error, no "
        f"verdict) hollow squares, the most likely failure starred; {shade}{adaptive}",
        fig,
    )


# -- sections --------------------------------------------------------------------------------


def _interval(record: EstimateJson) -> str:
    if record.probability is None:
        return "no estimate yet"
    return (
        f"{fmt(record.probability)} [{fmt(_number(record.ci_low))}, {fmt(_number(record.ci_high))}] "
        f"at {record.confidence:.0%} confidence"
    )


def _values_text(values: dict) -> str:
    return ", ".join(f"{k} = {fmt(toml_value(v) if isinstance(v, bool) else v)}" for k, v in values.items())


def verdict_section(folder: Path, record: EstimateJson, rows: list[dict]) -> tuple[Section, str, bool | None]:
    env, method = record.envelope, record.method
    kind = EXACT.get(method, "approximate")
    n, budget = record.evaluations, env.budget
    blocks = []
    resume = f"resume with harness estimate ENVELOPE --out {folder} --resume (its envelope and flags)"
    if not record.complete:
        if record.probability is None:
            head = f"Incomplete: {n} of {budget} runs; {resume}. The {method} estimate has no value until it ends."
        else:
            head = f"Incomplete: {n} of {budget} runs; {resume}. The running estimate: P(failure) = {_interval(record)}."
    elif record.probability is None:
        head = f"No estimate: {n} runs (budget {budget})."
    else:
        head = (
            f"P(failure) = {_interval(record)} ({kind} interval, {method}), from {n} runs"
            f"{' (stopped early: the sequential test decided)' if record.stopped_early else ''}"
            f" of a budget of {budget}: {record.failures} failed"
            + (f", {record.errored} errored" if record.errored else "")
            + "."
        )
    blocks.append(head)
    if record.target is not None:
        decided = {
            "READY": f"READY: P(failure) is below the target {fmt(record.target)} at {record.confidence:.0%} confidence",
            "NOT READY": f"NOT READY: P(failure) is above the target {fmt(record.target)} at "
            f"{record.confidence:.0%} confidence",
            None: f"Undecided against the target {fmt(record.target)}: the interval holds it"
            + (" (or errored runs withhold a READY)" if record.errored else ""),
        }[record.decision]
        how = (
            "the anytime-valid sequential test after each batch"
            if method == "mc"
            else "the final interval (approximate)"
        )
        blocks.append(f"{decided} (decided by {how}).")
    if record.errored:
        blocks.append(
            f"{record.errored} run(s) errored (never flew: a harness error, not the law's failure): counted "
            "neither as failures nor as passes of the law, and with any a READY is withheld."
        )
    if method != "mc" and record.converged is False:
        blocks.append(
            f"The {method} estimate did not converge within the budget (it did not reach the failure "
            "domain): a biased, likely low estimate."
        )
    dists = "; ".join(f"{k}: {describe(d)}" for k, d in env.distributions.items())
    fixed = ", ".join(f"{k} = {toml_value(v)}" for k, v in env.fixed.items()) or "none"
    blocks.append(
        f"The envelope '{env.name}': scenario '{record.scenario_spec}' on {record.plant}, the law "
        f"{law_of(env)}. Drawn independently for each run: {dists}. Fixed: {fixed}; everything else "
        f"at the scenario's value, each run with its own seed. {_failure_rule(env).capitalize()}; "
        f"the adaptive methods are guided by the {env.score} margin."
    )
    summary = [
        ["P(failure)", _number(record.probability)],
        [f"lower bound ({record.confidence:.0%})", _number(record.ci_low)],
        [f"upper bound ({record.confidence:.0%})", _number(record.ci_high)],
        ["confidence", record.confidence],
        ["method", method],
        ["interval kind", INTERVAL.get(method, kind)],
        ["runs spent", n],
        ["budget [runs]", budget],
        ["failures", record.failures],
        ["errored", record.errored],
        ["effective sample size", _number(record.effective_sample_size)],
        ["coefficient of variation", _number(record.coefficient_of_variation)],
        ["target", _number(record.target)],
        ["decision", record.decision or ("-" if record.target is None else "undecided")],
        ["complete", "yes" if record.complete else "no"],
        ["seed", record.seed],
        ["wall time [s]", record.wall_time_s],
    ]
    if method != "mc":
        summary.insert(
            12, ["converged", "-" if record.converged is None else "yes" if record.converged else "no"]
        )
    if method == "mc":
        summary.insert(12, ["stopped early", "yes" if record.stopped_early else "no"])
    blocks.append(Table(["quantity", "value"], summary))
    blocks.append(
        Table(
            ["key", "distribution"],
            [[k, describe(d)] for k, d in env.distributions.items()]
            + [[k, f"fixed at {toml_value(v)}"] for k, v in env.fixed.items()],
            "The envelope's keys",
        )
    )
    if not record.complete:
        line, passed = head.split(". ")[0], None
    elif record.decision == "READY":
        line, passed = f"READY: P(failure) = {_interval(record)} < target {fmt(record.target)}", True
    elif record.decision == "NOT READY":
        line, passed = f"NOT READY: P(failure) = {_interval(record)} > target {fmt(record.target)}", False
    else:
        against = f"; undecided against the target {fmt(record.target)}" if record.target is not None else ""
        line, passed = f"P(failure) = {_interval(record)}, {method}, {n} runs{against}", None
    return Section("Verdict", blocks), line, passed


def progress_section(record: EstimateJson, rows: list[dict]) -> Section:
    title = "The estimate against the runs spent"
    if not rows:
        return Section(title, ["evaluations.csv holds no runs."])
    counts = runs_by_stage(rows)
    if record.method == "mc":
        blocks = [mc_figure(rows, record)]
        table_rows, spent, failed = [], 0, 0
        for stage, count in counts.items():
            mine = [r for r in rows if r["stage"] == stage]
            spent += count
            failed += sum(r["failed"] for r in mine)
            low, high = clopper_pearson(failed, spent, record.confidence)
            table_rows.append(
                [stage, count, sum(r["failed"] for r in mine), spent, failed / spent, low, high]
            )
        blocks.append(
            Table(
                ["batch", "runs", "failures", "runs so far", "estimate so far", "CP low", "CP high"],
                table_rows,
                "Each batch: the running estimate and its Clopper-Pearson interval at its end",
            )
        )
        return Section(title, blocks)
    spent_at = dict(zip(counts, np.cumsum(list(counts.values()))))
    if not record.stages:
        return Section(title, [f"The {record.method} estimate has no stages yet ({len(rows)} runs so far)."])
    blocks: list = [adaptive_figure(rows, record)]
    if record.method == "subset":
        product = np.cumprod([_number(s.conditional_probability) for s in record.stages])
        table_rows = [
            [s.stage, s.level, _number(s.conditional_probability), _number(s.coefficient_of_variation),
             s.samples, int(spent_at.get(s.stage, 0)), float(p)]
            for s, p in zip(record.stages, product)
        ]  # fmt: skip
        header = ["level", "threshold b_i", "conditional probability", "c.o.v.", "samples", "runs so far"]
        blocks.append(Table([*header, "product so far"], table_rows, "The subset levels"))
    else:
        table_rows = [
            [s.stage, s.level, _number(s.effective_sample_size), s.samples, int(spent_at.get(s.stage, 0))]
            for s in record.stages
        ]
        if "final" in counts:
            table_rows.append(
                ["final", 0.0, _number(record.effective_sample_size), counts["final"], len(rows)]
            )
        header = ["iteration", "level gamma_t", "effective sample size", "samples", "runs so far"]
        blocks.append(Table(header, table_rows, "The cross-entropy iterations and the final sample"))
    blocks.append(
        f"Final estimate: P(failure) = {_interval(record)} (approximate interval), from {len(rows)} runs."
    )
    return Section(title, blocks)


def samples_section(record: EstimateJson, rows: list[dict]) -> Section:
    env = record.envelope
    keys, scores = influential_keys(env, rows)
    title = "Where the failures lie"
    if not rows:
        return Section(title, ["evaluations.csv holds no runs."])
    measured = not all(math.isnan(s) for s in scores.values())
    if len(env.keys) == 1:
        chosen = f"The envelope draws one key, {keys[0]}: the runs against it, with its score."
    elif measured:
        chosen = (
            f"Over the two most influential of the {len(env.keys)} drawn keys, {' and '.join(keys)}: each key "
            "is ranked by how far its failing runs sit from its passing runs in the estimate's "
            "standard-normal space (|mean u failing - mean u passing| / pooled std, errored runs left "
            "out; a shift of the failures, not a spread: a key failing at both ends of its range can "
            "rank low)."
        )
    else:
        chosen = (
            f"The runs are not both failing and passing: no key ranks above another, the first two "
            f"drawn ({', '.join(keys)}) are drawn."
        )
    blocks: list = [chosen, samples_figure(record, rows, keys)]
    if len(env.keys) > 1:
        blocks.append(
            Table(
                ["key", "influence", "drawn"],
                [[k, scores[k], "yes" if k in keys else "no"] for k in env.keys],
                "Each key's standardized difference between failing and passing runs ('-': no measure)",
            )
        )
    return Section(title, blocks)


def requirements_section(record: EstimateJson, rows: list[dict]) -> Section:
    counted = set(record.by_requirement)
    table_rows = []
    for name in [*record.by_requirement, *(n for n in REQUIREMENT_NAMES if n not in counted)]:
        runs = sum(1 for r in rows if name in _requirements(r))
        table_rows.append(
            [name, _number(record.by_requirement.get(name)), runs, "yes" if name in counted else "no"]
        )
    final = (
        "all runs"
        if record.method == "mc"
        else "the last subset level's runs"
        if record.method == "subset"
        else "the final (fresh) sample"
    )
    return Section(
        "Probability per requirement",
        [
            f"P(failing the requirement) = P(failure) times the weighted share of the requirement among "
            f"the failing runs of {final} (a run can fail more than one: the rows need not add up). "
            "'runs failing it' counts every run of evaluations.csv; a requirement the envelope does not "
            "count shows '-'.",
            Table(["requirement", "P(failing it)", "runs failing it", "counted"], table_rows),
        ],
    )


def most_likely_section(folder: Path, record: EstimateJson, rows: list[dict]) -> Section:
    best = record.most_likely
    if best is None:
        return Section("The most likely failure", ["No run failed: there is no failure to repeat."])
    s = Section(f"The most likely failure: {best.run_id}")
    s.blocks.append(
        f"Of the failing runs, the one of highest joint density under the envelope: {_values_text(best.values)} "
        f"(log-density {fmt(best.log_density)}). Outcome: {best.outcome}; failed "
        f"{', '.join(best.failed_requirements) or '-'}. {best.explanation or ''}".strip()
    )
    toml = folder / "most_likely.toml"
    repeat = f"harness run {toml} --plant {record.plant} --controller {record.controller}"
    if toml.is_file():
        s.blocks.append(f"Repeat it: {repeat}")
    else:
        s.blocks.append(f"No most_likely.toml in {folder}.")
    s.blocks.append(f"Or with its own command: {best.command}")
    s.blocks.append(
        Table(
            ["quantity", "value"],
            [[k, toml_value(v) if isinstance(v, bool) else v] for k, v in best.values.items()]
            + [["outcome", best.outcome], ["failed requirements", " ".join(best.failed_requirements)]]
            + [["log-density", best.log_density]],
        )
    )
    keys = record.envelope.keys
    failing = sorted((r for r in rows if r["failed"]), key=lambda r: -r["log_density"])[:FAILURE_ROWS]
    s.blocks.append(
        Table(
            ["run", "stage", *keys, "outcome", "failed requirements", "log-density", record.envelope.score],
            [
                [
                    r["run_id"],
                    r["stage"],
                    *(r[k] for k in keys),
                    r["outcome"],
                    r["failed_requirements"],
                    r["log_density"],
                    _number(r["score"]),
                ]
                for r in failing
            ],  # fmt: skip
            f"The {len(failing)} failing runs of highest density (of {sum(r['failed'] for r in rows)})",
        )
    )
    return s


def errored_section(rows: list[dict]) -> Section | None:
    errored = [r for r in rows if not _flew(r)]
    if not errored:
        return None
    return Section(
        "Errored runs",
        [
            f"{len(errored)} run(s) never flew (a harness error, not the law's failure): neither a failure "
            "nor a pass. Repeat one alone with its command to see the error.",
            Table(
                ["run", "stage", "command"],
                [[r["run_id"], r["stage"], r["command"]] for r in errored[:FAILURE_ROWS]],
            ),
        ],
    )


def estimate_document(folder: Path) -> Document:
    folder = Path(folder)
    record = read_estimate_json(folder / "estimate.json")
    rows = read_evaluation_rows(folder / "evaluations.csv", record.envelope.keys)
    verdict, line, passed = verdict_section(folder, record, rows)
    sections = [
        verdict,
        progress_section(record, rows),
        samples_section(record, rows),
        requirements_section(record, rows),
        most_likely_section(folder, record, rows),
    ]
    errored = errored_section(rows)
    if errored is not None:
        sections.append(errored)
    env = record.envelope
    title = f"Estimate report: '{record.name}'"
    subtitle = (
        f"{law_of(env)} on {record.plant}, scenario '{record.scenario_spec}'; {record.method}, "
        f"{record.evaluations} runs; from {folder}"
    )
    return Document(title, subtitle, sections, line, passed)
