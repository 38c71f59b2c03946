"""The campaign report's polar robustness map (wind speed against direction) and the report on
a falsification folder: sections, the numbers of falsify.json in its cells, strings escaped."""

import csv
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import QuadMesh
from test_report import parse, row_of, table

from harness.report import ReportInputError, build_report
from harness.report.campaign import campaign_document, cell_edges, polar_keys
from harness.report.document import Figure, fmt, render_html
from harness.report.falsify import falsify_document

DATA = Path(__file__).parent / "data"  # committed campaign folders (tests/data/make_fixtures.py)
WIND = ("wind.direction_deg", "wind.speed_mps")
MAP = "Robustness map: wind.speed_mps against wind.direction_deg"


def harness(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "harness", *args], capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.fixture(scope="module")
def wind_campaign(tmp_path_factory):
    """tests/data/campaign-wind (a 3 x 4 wind grid, two samples a point, of 5 s runs), copied:
    summary.csv's `overall` (and `passed`) are rewritten with a different value per run, one of
    them blank (a run that raised), for the map to show them."""
    out = tmp_path_factory.mktemp("wind") / "out"
    shutil.copytree(DATA / "campaign-wind", out)
    with open(out / "summary.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        rows, header = list(reader), reader.fieldnames
    assert len(rows) == 24
    rng = np.random.default_rng(3)
    for i, r in enumerate(rows):
        r["overall"] = "" if i == 5 else repr(float(rng.uniform(-2.5, 2.5)))
        r["passed"] = str(r["overall"] != "" and float(r["overall"]) >= 0.0)
    with open(out / "summary.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)
    return out, rows


@pytest.mark.unit
def test_polar_keys_and_cell_edges():
    assert polar_keys({"wind.speed_mps": [0, 1], "wind.direction_deg": [0, 90]}) == WIND
    assert polar_keys({"wind.speed_mps": [0, 1], "wind.direction_deg": [0, 90], "duration_s": [30.0]}) == WIND
    assert polar_keys({"wind.speed_mps": [0, 1], "wind.direction_deg": [0, 90], "seed": [1, 2]}) is None
    law = {"nmpc.threat": ["paper", "collision-course"]}  # one map per law
    assert polar_keys({"wind.speed_mps": [0, 1], "wind.direction_deg": [0, 90], **law}) == WIND
    assert polar_keys({"uav.airspeed_mps": [5, 6], "wind.direction_deg": [0, 90]}) is None
    assert polar_keys({"wind.speed_mps": [0, 1, 2]}) is None
    np.testing.assert_allclose(cell_edges([0, 90, 180, 270], circular=True), [-45, 45, 135, 225, 315])
    np.testing.assert_allclose(cell_edges([0, 45, 90], circular=True), [-22.5, 22.5, 67.5, 112.5])  # a sector
    np.testing.assert_allclose(cell_edges([0, 1, 2]), [0, 0.5, 1.5, 2.5])
    np.testing.assert_allclose(cell_edges([1, 2]), [0.5, 1.5, 2.5])


@pytest.mark.campaign  # reads a committed campaign; in this tier for its figures' cost (~10 s)
def test_polar_map_colours_follow_the_margins(wind_campaign):
    """Each cell's value is the smallest `overall` of its runs from summary.csv (-inf for the run
    without one), its colour red below 0 and green above, clipped to [-1, 1]; the second panel is
    the success rate; 0 deg at the top, clockwise, edges halfway between the grid values."""
    out, rows = wind_campaign
    doc = campaign_document(out)
    section = next(s for s in doc.sections if s.title == MAP)
    (figure,) = [b for b in section.blocks if isinstance(b, Figure)]
    assert "clipped to [-1, 1]" in figure.caption and "NMPC on pointmass" in figure.caption
    speeds, directions = [0.0, 1.0, 2.0], [0.0, 90.0, 180.0, 270.0]
    worst, rate = np.zeros((3, 4)), np.zeros((3, 4))
    for i, s in enumerate(speeds):
        for j, d in enumerate(directions):
            cell = [
                r for r in rows if float(r["wind.speed_mps"]) == s and float(r["wind.direction_deg"]) == d
            ]
            assert len(cell) == 2
            worst[i, j] = min(float(r["overall"]) if r["overall"] else -math.inf for r in cell)
            rate[i, j] = np.mean([r["passed"] == "True" for r in cell])
    assert np.isneginf(worst).sum() == 1 and (worst < 0).any() and (worst > 0).any()
    margin_ax, rate_ax = [ax for ax in figure.figure.axes if ax.name == "polar"]
    for ax, expected in ((margin_ax, worst), (rate_ax, rate)):
        (mesh,) = [c for c in ax.collections if isinstance(c, QuadMesh)]
        values = np.asarray(mesh.get_array())
        steps = values.shape[1] // 4
        assert values.shape == (3, 4 * steps)
        np.testing.assert_array_equal(values, np.repeat(expected, steps, axis=1))
        edges = mesh.get_coordinates()  # (speed edge, direction edge, [theta, r])
        np.testing.assert_allclose(np.degrees(edges[0, ::steps, 0]), [-45, 45, 135, 225, 315])
        np.testing.assert_allclose(edges[:, 0, 1], [0.0, 0.5, 1.5, 2.5])
        assert ax.get_theta_offset() == pytest.approx(math.pi / 2) and ax.get_theta_direction() == -1
    norm = margin_ax.collections[0].norm
    assert (norm.vmin, norm.vcenter, norm.vmax) == (-1.0, 0.0, 1.0)
    rgba = margin_ax.collections[0].to_rgba(worst)
    assert (rgba[worst < -0.1][:, 0] > rgba[worst < -0.1][:, 1]).all()  # red over green where it fails
    assert (rgba[worst > 0.1][:, 1] > rgba[worst > 0.1][:, 0]).all()
    assert (rgba[worst <= -1] == rgba[worst <= -1][0]).all()  # clipped: one colour
    page = render_html(doc)  # the HTML only: the PDF of the same document is test_report.py's
    plt.close("all")
    assert MAP in parse(page).sections and "<img>" in parse(page).sections[MAP]


@pytest.mark.campaign  # as above
def test_no_polar_map_without_a_wind_pair(tmp_path):
    """tests/data/campaign-laws sweeps the scenario and the airspeed: no wind pair, no map."""
    out = tmp_path / "out"
    shutil.copytree(DATA / "campaign-laws", out)
    parsed = parse(render_html(campaign_document(out)))
    plt.close("all")
    assert not [t for t in parsed.sections if t.startswith("Robustness map")]
    assert "Success against each swept parameter" in parsed.sections


BEST = "cmaes-s00-e0003"
SPACE = {"uav.airspeed_mps": {"low": 4.5, "high": 6.5}, "tracker.enabled": {"values": [True, False]}}
OBJECTIVES = {  # (method, search) -> the objective of each evaluation
    ("cmaes", 0): [3.1, 1.2, -0.25, 0.7],
    ("cmaes", 1): [2.0, 0.4, 0.9, 1.1, 0.3, 0.8],
    ("random", 0): [5.0, -math.inf, 2.2, 0.9, 4.0, 1.5],
}


@pytest.fixture(scope="module")
def falsified(tmp_path_factory):
    """A falsification folder written by hand in the format of `harness falsify`, with the best
    run's folder from a real 5 s run."""
    tmp = tmp_path_factory.mktemp("falsify")
    proc = harness(
        "run", "paper", "--plant", "pointmass", "--set", "duration_s=5", "--set", "uav.airspeed_mps=5.5",
        "--out", str(tmp / "run"), "--no-figures",
    )  # fmt: skip
    assert proc.returncode in (0, 1), proc.stderr
    folder = tmp / "f"
    run = folder / "runs" / BEST
    run.mkdir(parents=True)
    summary = json.loads((tmp / "run" / "summary.json").read_text())
    summary.update(run_id=BEST, values={"uav.airspeed_mps": 5.5, "tracker.enabled": True})
    (run / "summary.json").write_text(json.dumps(summary))
    shutil.copy(tmp / "run" / "trace.csv", run / "trace.csv")
    rows = []
    for (method, search), objectives in OBJECTIVES.items():
        for k, y in enumerate(objectives, 1):
            rows.append(
                {
                    "search": search, "method": method, "evaluation": k,
                    "run_id": f"{method}-s{search:02d}-e{k:04d}",
                    "uav.airspeed_mps": 4.5 + 0.3 * k, "tracker.enabled": k % 2 == 1,
                    "outcome": "collision" if y < 0 else "reached", "passed": y >= 0, "objective": y,
                    "no_collision_m": y, "visibility_deg": 8.0, "reached_m": 9.0, "input_bounds_mps2": 0.0,
                    "overall": y / 10, "explanation": "", "seed": 100 + k,
                    "command": f"harness run paper --plant pointmass --controller nmpc --seed {100 + k}",
                }
            )  # fmt: skip
    with open(folder / "evaluations.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    stats = {
        "cmaes": dict(searches=2, falsified=1, falsification_rate=0.5, median_runs_to_falsify=3.0,
                      mean_runs_to_falsify=3.0),
        "random": dict(searches=1, falsified=1, falsification_rate=1.0, median_runs_to_falsify=2.0,
                       mean_runs_to_falsify=2.0),
    }  # fmt: skip
    report = {
        "name": "<script>alert(1)</script>",
        "spec": {"name": "x", "scenario": "paper", "plant": "pointmass", "controller": "nmpc", "budget": 6,
                 "method": "cmaes", "objective": "no_collision_m", "space": SPACE},
        "method": "cmaes",
        "objective": "no_collision_m",
        "budget": 6,
        "falsified": True,
        "evaluations": 4,
        "first_falsified_at": 3,
        "best": {"robustness": -0.25, "values": {"uav.airspeed_mps": 5.5, "tracker.enabled": True},
                 "outcome": "collision", "explanation": "It hit <b>moving</b> & stopped.", "run_id": BEST},
        "searches": [
            {"search": 0, "method": "cmaes", "seed": 0, "falsified": True, "evaluations": 4,
             "first_falsified_at": 3, "best_robustness": -0.25},
            {"search": 1, "method": "cmaes", "seed": 1, "falsified": False, "evaluations": 6,
             "first_falsified_at": None, "best_robustness": 0.3},
            {"search": 0, "method": "random", "seed": 0, "falsified": True, "evaluations": 6,
             "first_falsified_at": 2, "best_robustness": None},
        ],
        "repeat": stats,
    }  # fmt: skip
    (folder / "falsify.json").write_text(json.dumps(report))
    return folder, report, rows


@pytest.mark.cli
def test_falsify_report_sections_numbers_and_escaping(falsified):
    folder, report, rows = falsified
    html_path, pdf_path = build_report(folder, folder / "report")
    page = html_path.read_text()
    assert pdf_path is None or pdf_path.stat().st_size > 10_000  # None: WeasyPrint cannot run here
    plt.close("all")
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "<b>moving" not in page and "&lt;b&gt;moving&lt;/b&gt; &amp; stopped." in page
    parsed = parse(page)
    run_section = f"Falsifying run: {BEST}"
    for title in ("Verdict", "What was searched", "no_collision_m against evaluation", "Explored points",
                  run_section, "Repeated searches"):  # fmt: skip
        assert title in parsed.sections, (title, list(parsed.sections))
    assert parsed.sections["Verdict"].strip().startswith("Falsified: the cmaes search")
    assert "at evaluation 3 (of 4 runs, budget 6)" in parsed.sections["Verdict"]

    verdict = {r["quantity"]: r["value"] for r in table(parsed, "Verdict", "quantity")}
    best = report["best"]
    assert verdict["falsified"] == "yes" and verdict["method"] == "cmaes"
    assert verdict["budget [runs]"] == fmt(report["budget"]) and verdict["evaluations"] == fmt(
        report["evaluations"]
    )
    assert verdict["first falsified at"] == fmt(report["first_falsified_at"])
    assert verdict["best robustness"] == fmt(best["robustness"]) and verdict["best run"] == BEST
    assert verdict["best uav.airspeed_mps"] == fmt(5.5) and verdict["best tracker.enabled"] == "true"
    space = {r["key"]: r["range or values"] for r in table(parsed, "What was searched", "key")}
    assert space == {"uav.airspeed_mps": "4.5 to 6.5", "tracker.enabled": "true, false"}

    searches = table(parsed, "no_collision_m against evaluation", "search")
    assert len(searches) == len(report["searches"])
    for got, x in zip(searches, report["searches"]):
        assert got["method"] == x["method"] and got["seed"] == fmt(x["seed"])
        assert got["falsified"] == ("yes" if x["falsified"] else "no")
        assert got["first falsified at"] == (
            "-" if x["first_falsified_at"] is None else fmt(x["first_falsified_at"])
        )
        assert got["smallest no_collision_m"] == (
            "-" if x["best_robustness"] is None else fmt(x["best_robustness"])
        )

    smallest = table(parsed, "Explored points", "run")
    ordered = sorted(rows, key=lambda r: r["objective"])[: len(smallest)]
    assert [r["run"] for r in smallest] == [r["run_id"] for r in ordered]
    assert smallest[0]["no_collision_m"] == fmt(-math.inf) and smallest[1]["no_collision_m"] == fmt(-0.25)

    repeat = table(parsed, "Repeated searches", "method")
    for method, x in report["repeat"].items():
        got = row_of(repeat, "method", method)
        assert got["searches"] == fmt(x["searches"]) and got["falsified"] == fmt(x["falsified"])
        assert got["falsification rate"] == fmt(x["falsification_rate"])
        assert got["median runs to falsify"] == fmt(x["median_runs_to_falsify"])
        assert got["mean runs to falsify"] == fmt(x["mean_runs_to_falsify"])

    margins = json.loads((folder / "runs" / BEST / "summary.json").read_text())["robustness"]
    numbers = table(parsed, run_section, "quantity")
    for key in ("no_collision_m", "visibility_deg", "reached_m", "overall"):
        assert row_of(numbers, "quantity", f"margin {key}")["value"] == fmt(margins[key])
    best_row = next(r for r in rows if r["run_id"] == BEST)
    assert f"Repeat it alone: {best_row['command']}" in parsed.sections[run_section]
    assert parsed.sections[run_section].count("<img>") == 2  # planes and LOS


@pytest.mark.cli
def test_falsify_figures_follow_the_evaluations(falsified):
    """The objective figure's lines are each search's running minimum; the explored points carry
    the objectives as colours (an error at the bottom of the range)."""
    folder, _, _ = falsified
    doc = falsify_document(folder)
    objective = next(s for s in doc.sections if s.title == "no_collision_m against evaluation").blocks[0]
    steps = [
        line.get_ydata() for line in objective.figure.axes[0].lines if line.get_drawstyle() == "steps-post"
    ]
    expected = [
        np.fmin.accumulate([y if math.isfinite(y) else np.nan for y in ys]) for ys in OBJECTIVES.values()
    ]
    assert len(steps) == len(expected)
    for got, want in zip(steps, expected):
        np.testing.assert_allclose(got, want)
    explored = next(s for s in doc.sections if s.title == "Explored points").blocks[0]
    ax = explored.figure.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("uav.airspeed_mps", "tracker.enabled")
    colours = np.concatenate([c.get_array() for c in ax.collections if c.get_array() is not None])
    ys = [y for (m, _), v in OBJECTIVES.items() for y in v if m == "cmaes"] + OBJECTIVES[("random", 0)]
    np.testing.assert_allclose(sorted(colours), sorted(np.clip(ys, -20, 20)))
    norm = ax.collections[0].norm
    assert (norm.vmin, norm.vcenter, norm.vmax) == (-0.25, 0.0, 10.0)  # down to the smallest finite
    plt.close("all")


@pytest.mark.cli
def test_falsify_report_not_falsified_without_trace(falsified, tmp_path):
    folder, report, _ = falsified
    copy = tmp_path / "f"
    shutil.copytree(folder, copy)
    (copy / "runs" / BEST / "trace.csv").unlink()
    # a search not falsified runs to its budget (fewer runs: an interrupted one, reported incomplete)
    report = dict(report, falsified=False, first_falsified_at=None, repeat=None, evaluations=6)
    report["best"] = dict(report["best"], robustness=0.3, outcome="reached", explanation="")
    (copy / "falsify.json").write_text(json.dumps(report))
    proc = harness("report", str(copy), "--out", str(tmp_path / "r"))
    assert proc.returncode == 0, proc.stderr
    parsed = parse((tmp_path / "r" / "report.html").read_text())
    assert parsed.sections["Verdict"].strip().startswith("Not falsified within the budget of 6 runs")
    one = "the cmaes search found no run with no_collision_m < 0"  # of two cmaes searches: "none of"
    assert "none of 2 cmaes searches found a run with no_collision_m < 0" in parsed.sections["Verdict"]
    (copy / "falsify.json").write_text(json.dumps(dict(report, searches=report["searches"][:1])))
    assert one in falsify_document(copy).sections[0].blocks[0]
    assert "No trace was recorded for this run." in parsed.sections[f"Best run: {BEST}"]
    assert "Repeated searches" not in parsed.sections


@pytest.mark.cli
def test_falsify_report_bad_evaluations(falsified, tmp_path):
    folder, _, _ = falsified
    copy = tmp_path / "f"
    shutil.copytree(folder, copy)
    text = (copy / "evaluations.csv").read_text().splitlines()
    text[2] = text[2].replace(",1.2,", ",lots,", 1)
    (copy / "evaluations.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(
        ReportInputError, match=r"evaluations.csv: row 2: column 'objective': expected a number"
    ):
        falsify_document(copy)
    proc = harness("report", str(copy))
    assert proc.returncode == 2 and "evaluations.csv" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.cli
def test_report_of_an_interrupted_search_says_incomplete_not_pass(falsified, tmp_path):
    """falsify.json as written at the start (no evaluation yet), one run on disk: neither the pass
    colour nor 'over 0 runs', but how far it got and how to resume."""
    folder, report, _ = falsified
    copy = tmp_path / "f"
    shutil.copytree(folder, copy)
    start = dict(report, falsified=False, complete=False, evaluations=0, first_falsified_at=None,
                 best=None, repeat=None)  # fmt: skip
    start["searches"] = [dict(report["searches"][0], falsified=False, evaluations=0, first_falsified_at=None,
                              best_robustness=None)]  # fmt: skip
    (copy / "falsify.json").write_text(json.dumps(start))
    (copy / "evaluations.csv").write_text("")
    doc = falsify_document(copy)
    assert doc.passed is None and "over 0 runs" not in doc.verdict
    assert (
        doc.verdict
        == f"Incomplete: 1 of 6 runs; resume with harness falsify SPEC --out {copy} --resume (its spec and flags)"
    )
    html = build_report(copy, tmp_path / "r")[0].read_text()
    assert 'class="verdict pass"' not in html and "Incomplete: 1 of 6 runs" in parse(html).sections["Verdict"]
    plt.close("all")


BAD_FALSIFY_JSON = {
    "best a string": ({"best": "oops"}, "key 'best'"),
    "spec null": ({"spec": None}, "key 'spec'"),
    "searches of numbers": ({"searches": [1, 2]}, "key 'searches.0'"),
    "evaluations in words": ({"evaluations": "ten"}, "key 'evaluations': Input should be a valid integer"),
    "unknown objective": ({"objective": "bogus"}, "key 'objective': Input should be 'reached_m'"),
    "space entry a number": ({"spec": {"space": {"x": 5}}}, "key 'spec.space.x'"),
}  # fmt: skip


@pytest.mark.cli
@pytest.mark.parametrize("change, message", BAD_FALSIFY_JSON.values(), ids=BAD_FALSIFY_JSON.keys())
def test_report_refuses_falsify_json_of_the_wrong_types(falsified, tmp_path, change, message):
    folder, report, _ = falsified
    copy = tmp_path / "f"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("report"))
    (copy / "falsify.json").write_text(json.dumps({**report, **change}))
    with pytest.raises(ReportInputError, match="falsify.json: " + re.escape(message)):
        falsify_document(copy)


@pytest.mark.cli
def test_report_refuses_evaluations_cut_inside_their_header(falsified, tmp_path):
    folder, _, _ = falsified
    copy = tmp_path / "f"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("report"))
    (copy / "evaluations.csv").write_text("search,method,evalu")
    proc = harness("report", str(copy))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert (
        proc.stderr.strip()
        == f"error: {copy / 'evaluations.csv'}: expected the column(s) evaluation, run_id, uav.airspeed_mps, "
        "tracker.enabled, outcome, passed, objective, explanation, seed, command"
    )


@pytest.mark.cli
def test_report_of_a_search_whose_runs_all_errored_is_no_pass(falsified, tmp_path):
    folder, report, _ = falsified
    copy = tmp_path / "f"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("report"))
    search = dict(report["searches"][0], falsified=False, evaluations=6, errors=6, first_falsified_at=None,
                  best_robustness=None)  # fmt: skip
    errored = dict(report, falsified=False, complete=True, evaluations=6, errors=6, first_falsified_at=None,
                   best=None, searches=[search], repeat=None)  # fmt: skip
    (copy / "falsify.json").write_text(json.dumps(errored))
    doc = falsify_document(copy)
    assert doc.passed is None and doc.verdict.startswith("No run flew: all 6 runs errored")
