"""The report on an estimate folder (harness estimate), built from the committed
tests/data/estimate-small (tests/data/make_fixtures.py): the numbers of estimate.json in its
cells, the running Clopper-Pearson estimate recomputed from evaluations.csv, the failure
samples over the envelope's density, the most likely failure and its command; an adaptive
method's stages, errored runs shown apart, and malformed inputs refused naming the file."""

import csv
import json
import math
import shutil
import tomllib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import PathCollection, QuadMesh
from test_report import parse, row_of, table

from harness.estimation import clopper_pearson
from harness.estimation.envelope import Envelope
from harness.estimation.records import estimate_json as estimate_json_text
from harness.estimation.records import read_estimate
from harness.report import ReportInputError
from harness.report.document import Figure, fmt, render_html
from harness.report.estimate import (
    estimate_document,
    influence,
    influential_keys,
    is_estimate,
    law_of,
    read_evaluation_rows,
    running_mc,
)

DATA = Path(__file__).parent / "data"
FIXTURE = DATA / "estimate-small"
KEYS = ["wind.speed_mps", "wind.direction_deg"]
PROGRESS = "The estimate against the runs spent"
SAMPLES = "Where the failures lie"
PER_REQUIREMENT = "Probability per requirement"


def estimate_json(folder=FIXTURE) -> dict:
    return json.loads((folder / "estimate.json").read_text())


def evaluations(folder=FIXTURE) -> list[dict]:
    with open(folder / "evaluations.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def write_evaluations(folder: Path, rows: list[dict]) -> None:
    with open(folder / "evaluations.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def copy_fixture(tmp_path: Path) -> Path:
    copy = tmp_path / "estimate-small"
    shutil.copytree(FIXTURE, copy, ignore=shutil.ignore_patterns("report"))
    return copy


def figures(doc, title: str) -> list[Figure]:
    return [b for s in doc.sections if s.title == title for b in s.blocks if isinstance(b, Figure)]


@pytest.fixture(scope="module")
def report():
    """The fixture's document and its HTML page, parsed (built once: its figures cost ~1 s)."""
    doc = estimate_document(FIXTURE)
    page = render_html(doc)
    yield doc, parse(page)
    plt.close("all")


@pytest.mark.unit
def test_fixture_is_a_small_mc_estimate_with_failures():
    est, rows = estimate_json(), evaluations()
    assert is_estimate(FIXTURE) and est["method"] == "mc" and est["complete"]
    assert 0 < est["failures"] < est["evaluations"] == len(rows) <= 60
    assert not list(FIXTURE.glob("runs/*/trace.csv*"))  # no traces: the folder stays small
    assert len(list(FIXTURE.glob("runs/*/summary.json"))) == len(rows)
    assert (FIXTURE / "most_likely.toml").is_file()


@pytest.mark.unit
def test_fixture_reads_and_writes_back_byte_identically():
    """The committed estimate.json is in the format harness estimate writes today (else
    regenerate it: python tests/data/make_fixtures.py estimate-small)."""
    record = read_estimate(FIXTURE / "estimate.json")
    assert estimate_json_text(record) == (FIXTURE / "estimate.json").read_text()


@pytest.mark.unit
def test_verdict_numbers_equal_estimate_json(report):
    doc, parsed = report
    est = estimate_json()
    title = f"P(failure) = {fmt(est['probability'])} [{fmt(est['ci_low'])}, {fmt(est['ci_high'])}] at 95% confidence"
    assert doc.verdict.startswith(title) and doc.passed is None  # undecided against the target: neutral
    assert list(parsed.sections)[:5] == [
        "Verdict", PROGRESS, SAMPLES, PER_REQUIREMENT, f"The most likely failure: {est['most_likely']['run_id']}"
    ]  # fmt: skip
    verdict = parsed.sections["Verdict"]
    assert "exact Clopper-Pearson interval, mc" in verdict
    assert f"from {est['evaluations']} runs of a budget of 40: {est['failures']} failed." in verdict
    assert "Undecided against the target 0.5" in verdict
    assert (
        "the law PID" in verdict
        and "wind.speed_mps: Weibull, shape 2, scale 1.1, truncated to [0, 3]" in verdict
    )
    assert "wind.direction_deg: uniform on [0, 360]" in verdict and "Fixed: duration_s = 140.0" in verdict
    numbers = table(parsed, "Verdict", "quantity")
    expected = {
        "P(failure)": est["probability"], "lower bound (95%)": est["ci_low"],
        "upper bound (95%)": est["ci_high"], "confidence": est["confidence"], "method": "mc",
        "runs spent": est["evaluations"], "failures": est["failures"], "errored": est["errored"],
        "effective sample size": est["effective_sample_size"],
        "coefficient of variation": est["coefficient_of_variation"], "target": est["target"],
        "decision": "undecided", "seed": est["seed"],
    }  # fmt: skip
    for quantity, value in expected.items():
        assert row_of(numbers, "quantity", quantity)["value"] == fmt(value), quantity
    assert row_of(numbers, "quantity", "interval kind")["value"] == "exact Clopper-Pearson binomial interval"
    keys = table(parsed, "Verdict", "key")
    assert [r["key"] for r in keys] == [*KEYS, "duration_s"]


@pytest.mark.unit
def test_running_estimate_is_clopper_pearson_over_the_evaluations(report):
    doc, parsed = report
    est, rows = estimate_json(), evaluations()
    failed = np.cumsum([r["failed"] == "1" for r in rows])
    at, p, low, high = running_mc(read_evaluation_rows(FIXTURE / "evaluations.csv", KEYS), 0.95)
    np.testing.assert_array_equal(at, np.arange(1, len(rows) + 1))
    np.testing.assert_allclose(p, failed / at)
    for n in (1, 7, len(rows)):
        assert (low[n - 1], high[n - 1]) == clopper_pearson(int(failed[n - 1]), n, 0.95)
    assert (p[-1], low[-1], high[-1]) == pytest.approx((est["probability"], est["ci_low"], est["ci_high"]))
    (figure,) = figures(doc, PROGRESS)
    ax = figure.figure.axes[0]
    (estimate_line,) = [line for line in ax.lines if line.get_label().startswith("estimate")]
    np.testing.assert_allclose(estimate_line.get_ydata(), failed / at)
    assert ax.get_xlabel() == "runs spent" and "Clopper-Pearson" in figure.caption
    batches = table(parsed, PROGRESS, "batch")
    assert [b["runs so far"] for b in batches] == ["20", "40"]
    assert batches[-1]["estimate so far"] == fmt(est["probability"]) and batches[-1]["CP high"] == fmt(
        est["ci_high"]
    )
    assert parsed.sections[PROGRESS].count("<img>") == 1


@pytest.mark.unit
def test_failure_samples_over_the_joint_density(report):
    """Failing runs as crosses at their values, the most likely failure starred, the shading the
    product of the two marginals' densities."""
    doc, parsed = report
    est, rows = estimate_json(), evaluations()
    (figure,) = figures(doc, SAMPLES)
    ax = figure.figure.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == tuple(KEYS)  # both keys, the more influential on x
    points = {c.get_label(): c.get_offsets() for c in ax.collections if isinstance(c, PathCollection)}
    failing = sorted((float(r[KEYS[0]]), float(r[KEYS[1]])) for r in rows if r["failed"] == "1")
    np.testing.assert_allclose(sorted(map(tuple, points["failed"])), failing)
    assert len(points["passed"]) == len(rows) - len(failing) and "errored (no verdict)" not in points
    best = est["most_likely"]["values"]
    np.testing.assert_allclose(points["most likely failure"], [[best[KEYS[0]], best[KEYS[1]]]])
    (mesh,) = [c for c in ax.collections if isinstance(c, QuadMesh)]
    speed, direction = Envelope.model_validate(est["envelope"]).marginals()
    edges = mesh.get_coordinates()  # (direction edge, speed edge, [x, y])
    xs, ys = (edges[0, :-1, 0] + edges[0, 1:, 0]) / 2, (edges[:-1, 0, 1] + edges[1:, 0, 1]) / 2
    expected = np.outer(direction.pdf(ys), np.exp(speed.logpdf(xs)))
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(expected.shape), expected, rtol=1e-9)
    assert edges[0, 0, 0] == 0.0 and edges[0, -1, 0] == 3.0  # the speed's support: cut at 3 m/s
    assert parsed.sections[SAMPLES].count("<img>") == 1
    ranks = table(parsed, SAMPLES, "key")
    assert [r["drawn"] for r in ranks] == ["yes", "yes"]


@pytest.mark.unit
def test_probability_per_requirement_and_most_likely_failure(report):
    doc, parsed = report
    est, rows = estimate_json(), evaluations()
    per = table(parsed, PER_REQUIREMENT, "requirement")
    for name, p in est["by_requirement"].items():
        got = row_of(per, "requirement", name)
        assert got["P(failing it)"] == fmt(p)
        assert got["runs failing it"] == str(sum(name in r["failed_requirements"].split() for r in rows))
    best = est["most_likely"]
    title = f"The most likely failure: {best['run_id']}"
    text = parsed.sections[title]
    repeat = f"harness run {FIXTURE / 'most_likely.toml'} --plant pointmass --controller pid"
    assert f"Repeat it: {repeat}" in text and f"Or with its own command: {best['command']}" in text
    assert f"log-density {fmt(best['log_density'])}" in text and best["explanation"] in text
    # the file it names repeats the run: the envelope's fixed keys are in it
    assert tomllib.loads((FIXTURE / "most_likely.toml").read_text())["duration_s"] == 140.0
    values = table(parsed, title, "quantity")
    for key in KEYS:
        assert row_of(values, "quantity", key)["value"] == fmt(best["values"][key])
    assert row_of(values, "quantity", "outcome")["value"] == best["outcome"]
    first = table(parsed, title, "run")
    by_density = sorted((r for r in rows if r["failed"] == "1"), key=lambda r: -float(r["log_density"]))
    assert [r["run"] for r in first] == [r["run_id"] for r in by_density[:10]]
    assert first[0]["run"] == best["run_id"]


@pytest.mark.unit
def test_influence_ranks_the_key_that_separates_the_failures():
    env = Envelope.model_validate(
        {"plant": "pointmass", "distributions": {
            "a": {"dist": "uniform", "low": 0.0, "high": 1.0},
            "b": {"dist": "normal", "mean": 0.0, "std": 1.0},
            "c": {"dist": "choice", "values": ["x", "y"]}}}
    )  # fmt: skip
    rng = np.random.default_rng(0)
    rows = []
    for i in range(60):
        b = float(rng.normal())
        rows.append({"a": float(rng.uniform()), "b": b, "c": "xy"[i % 2], "failed": b > 0.5, "outcome": "x"})
    rows.append({"a": 0.5, "b": 9.0, "c": "x", "failed": False, "outcome": "error"})  # left out
    scores = influence(env, rows)
    assert max(scores, key=scores.get) == "b" and scores["b"] > 3 * max(scores["a"], scores["c"])
    assert influential_keys(env, rows)[0][0] == "b"
    none_fail = [dict(r, failed=False) for r in rows]
    assert influential_keys(env, none_fail)[0] == ["a", "b"]  # no measure: the file's order
    assert all(math.isnan(s) for s in influence(env, none_fail).values())


@pytest.mark.unit
def test_law_variant_named_from_the_nmpc_fixed_keys():
    base = {
        "plant": "pointmass",
        "distributions": {"wind.speed_mps": {"dist": "uniform", "low": 0.0, "high": 1.0}},
    }
    assert law_of(Envelope.model_validate({**base, "controller": "pid"})) == "PID"
    assert law_of(Envelope.model_validate(base)) == "NMPC (the paper's law)"
    remedy = {**base, "fixed": {"duration_s": 400.0, "nmpc.threat": "collision-course"}}
    assert law_of(Envelope.model_validate(remedy)) == 'NMPC variant nmpc.threat = "collision-course"'


@pytest.mark.unit
def test_subset_stages_and_cumulative_product(tmp_path):
    """The fixture's runs relabelled as two subset levels: the levels' table and figure follow
    estimate.json's stages, the product of the conditional probabilities accumulates."""
    folder = copy_fixture(tmp_path)
    est = estimate_json(folder)
    stages = [
        {"stage": "level 0", "level": 2.5, "conditional_probability": 0.1, "coefficient_of_variation": 0.3,
         "samples": 20},
        {"stage": "level 1", "level": 0.0, "conditional_probability": 0.25, "coefficient_of_variation": 0.4,
         "samples": 20},
    ]  # fmt: skip
    est.update(method="subset", stages=stages, probability=0.025, ci_low=0.011, ci_high=0.057, converged=True)
    est["envelope"]["method"] = "subset"
    (folder / "estimate.json").write_text(json.dumps(est))
    rows = evaluations(folder)
    for i, r in enumerate(rows):
        r["stage"] = "level 0" if i < 20 else "level 1"
    write_evaluations(folder, rows)
    doc = estimate_document(folder)
    parsed = parse(render_html(doc))
    assert "approximate interval, subset" in parsed.sections["Verdict"]
    levels = table(parsed, PROGRESS, "level")
    assert [r["threshold b_i"] for r in levels] == ["2.5", "0"]
    assert [r["runs so far"] for r in levels] == ["20", "40"]
    assert [r["product so far"] for r in levels] == [fmt(0.1), fmt(0.025)]
    (figure,) = figures(doc, PROGRESS)
    left, right = figure.figure.axes
    np.testing.assert_allclose(left.lines[0].get_xdata(), [20, 40])
    np.testing.assert_allclose(right.lines[0].get_ydata(), [0.1, 0.025])
    assert right.get_yscale() == "log"
    plt.close("all")


@pytest.mark.unit
def test_errored_runs_shown_apart_neither_failure_nor_pass(tmp_path):
    folder = copy_fixture(tmp_path)
    rows = evaluations(folder)
    passing = next(r for r in rows if r["failed"] == "0")
    passing.update(outcome="error", score="", failed_requirements="")
    write_evaluations(folder, rows)
    est = estimate_json(folder)
    est["errored"] = 1
    (folder / "estimate.json").write_text(json.dumps(est))
    doc = estimate_document(folder)
    parsed = parse(render_html(doc))
    verdict = parsed.sections["Verdict"]
    assert ", 1 errored." in verdict and "a harness error, not the law's failure" in verdict
    assert row_of(table(parsed, "Verdict", "quantity"), "quantity", "errored")["value"] == "1"
    assert [r["run"] for r in table(parsed, "Errored runs", "run")] == [passing["run_id"]]
    ax = figures(doc, SAMPLES)[0].figure.axes[0]
    points = {c.get_label(): c.get_offsets() for c in ax.collections if isinstance(c, PathCollection)}
    assert len(points["errored (no verdict)"]) == 1 and len(points["failed"]) == est["failures"]
    plt.close("all")


BAD_ESTIMATE_JSON = {
    "not JSON": ("{probability: 0.2", "expected a JSON file"),
    "probability in words": ({"probability": "low"}, "key 'probability'"),
    "no method": ({"method": None}, "key 'method'"),
    "stages of numbers": ({"stages": [1]}, "key 'stages.0'"),
}


@pytest.mark.unit
@pytest.mark.parametrize("change, message", BAD_ESTIMATE_JSON.values(), ids=BAD_ESTIMATE_JSON.keys())
def test_malformed_estimate_json_refused_naming_the_file(tmp_path, change, message):
    folder = copy_fixture(tmp_path)
    text = change if isinstance(change, str) else json.dumps({**estimate_json(folder), **change})
    (folder / "estimate.json").write_text(text)
    with pytest.raises(ReportInputError, match=f"^{folder / 'estimate.json'}: .*{message}"):
        estimate_document(folder)


@pytest.mark.unit
def test_malformed_evaluations_refused_naming_the_file_and_row(tmp_path):
    folder = copy_fixture(tmp_path)
    rows = evaluations(folder)
    rows[2]["weight"] = "lots"
    write_evaluations(folder, rows)
    path = folder / "evaluations.csv"
    with pytest.raises(
        ReportInputError, match=rf"^{path}: row 3: column 'weight': expected a number, got 'lots'"
    ):
        estimate_document(folder)
    path.write_text("evaluation,run_id,sta")
    with pytest.raises(ReportInputError, match=rf"^{path}: expected the column\(s\) stage, wind.speed_mps"):
        estimate_document(folder)
    path.unlink()
    with pytest.raises(ReportInputError, match=rf"^{path}: expected a CSV table"):
        estimate_document(folder)


@pytest.mark.cli
def test_harness_report_on_the_estimate_folder(harness_cli, tmp_path):
    """One `harness report` of a copy of the fixture: the HTML and the PDF, its figures, and the
    verdict's numbers as estimate.json has them."""
    folder = copy_fixture(tmp_path)
    proc = harness_cli("report", folder, "--out", tmp_path / "r", timeout=300)
    assert proc.returncode == 0, proc.stderr
    page = (tmp_path / "r" / "report.html").read_text()
    pdf = tmp_path / "r" / "report.pdf"
    assert not pdf.exists() or pdf.stat().st_size > 10_000  # absent: WeasyPrint cannot run here
    parsed = parse(page)
    est = estimate_json(folder)
    assert page.count("<img ") == 2 and len(page) < 1_000_000  # the density raster, not 25 600 SVG cells
    numbers = table(parsed, "Verdict", "quantity")
    assert row_of(numbers, "quantity", "P(failure)")["value"] == fmt(est["probability"])
    assert (
        est["most_likely"]["command"]
        in parsed.sections[f"The most likely failure: {est['most_likely']['run_id']}"]
    )


@pytest.mark.cli
def test_harness_report_on_a_malformed_estimate_json_exits_2(harness_cli, tmp_path):
    folder = copy_fixture(tmp_path)
    (folder / "estimate.json").write_text(json.dumps({**estimate_json(folder), "evaluations": "forty"}))
    proc = harness_cli("report", folder, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {folder / 'estimate.json'}: key 'evaluations'")


def relabel(tmp_path: Path, change: dict, stage_of, envelope: dict | None = None) -> Path:
    """A copy of the fixture with estimate.json's fields changed and each run's stage relabelled
    (``stage_of(index)``), as another method's folder would hold them."""
    folder = copy_fixture(tmp_path)
    est = estimate_json(folder)
    est.update(change)
    est["envelope"].update(method=est["method"], **(envelope or {}))
    (folder / "estimate.json").write_text(json.dumps(est))
    rows = evaluations(folder)
    for i, r in enumerate(rows):
        r["stage"] = stage_of(i)
    write_evaluations(folder, rows)
    return folder


@pytest.mark.unit
def test_cross_entropy_iterations_and_decision(tmp_path):
    stages = [{"stage": f"iteration {i}", "level": lv, "effective_sample_size": 9.0, "samples": 15}
              for i, lv in enumerate((3.0, 0.0))]  # fmt: skip
    change = dict(method="cross-entropy", stages=stages, probability=0.2, ci_low=0.05, ci_high=0.35,
                  converged=True, target=0.1, decision="NOT READY")  # fmt: skip
    folder = relabel(
        tmp_path, change, lambda i: "iteration 0" if i < 15 else "iteration 1" if i < 30 else "final"
    )
    doc = estimate_document(folder)
    assert doc.passed is False and doc.verdict.startswith("NOT READY: P(failure) = 0.2 [0.05, 0.35]")
    parsed = parse(render_html(doc))
    assert "decided by the final interval (approximate)" in parsed.sections["Verdict"]
    iterations = table(parsed, PROGRESS, "iteration")
    assert [r["iteration"] for r in iterations] == ["iteration 0", "iteration 1", "final"]
    assert [r["runs so far"] for r in iterations] == ["15", "30", "40"]
    assert [r["level gamma_t"] for r in iterations] == ["3", "0", "0"]
    (figure,) = figures(doc, PROGRESS)
    np.testing.assert_allclose(figure.figure.axes[0].lines[0].get_xdata(), [15, 30])
    plt.close("all")


@pytest.mark.unit
def test_incomplete_adaptive_estimate_is_no_verdict(tmp_path):
    change = dict(method="subset", stages=[], probability=None, ci_low=None, ci_high=None, complete=False)
    folder = relabel(tmp_path, change, lambda i: "level 0")
    doc = estimate_document(folder)
    assert doc.passed is None and doc.verdict.startswith(
        "Incomplete: 40 of 40 runs; resume with harness estimate"
    )
    parsed = parse(render_html(doc))
    assert "no stages yet" in parsed.sections[PROGRESS]
    assert row_of(table(parsed, "Verdict", "quantity"), "quantity", "P(failure)")["value"] == "-"
    plt.close("all")


@pytest.mark.unit
def test_one_key_draws_the_runs_against_it_with_its_density(tmp_path):
    folder = copy_fixture(tmp_path)
    est = estimate_json(folder)
    est["envelope"]["distributions"].pop("wind.direction_deg")
    est["most_likely"]["values"].pop("wind.direction_deg")
    (folder / "estimate.json").write_text(json.dumps(est))
    rows = evaluations(folder)
    for r in rows:
        r.pop("wind.direction_deg")
    write_evaluations(folder, rows)
    doc = estimate_document(folder)
    (figure,) = figures(doc, SAMPLES)
    ax, density = figure.figure.axes
    assert ax.get_xlabel() == "wind.speed_mps" and density.get_ylabel() == "density of wind.speed_mps"
    points = {c.get_label(): c.get_offsets() for c in ax.collections if isinstance(c, PathCollection)}
    failing = sorted((float(r["wind.speed_mps"]), float(r["score"])) for r in rows if r["failed"] == "1")
    np.testing.assert_allclose(sorted(map(tuple, points["failed"])), failing)
    plt.close("all")
