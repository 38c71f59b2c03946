"""Reports: numbers equal the summaries, strings escaped, failures named, the
HTML renders in headless Chromium and the PDF converts with pdftoppm."""

import csv
import json
import math
import re
import shutil
import statistics
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from harness.report import build_report
from harness.report.campaign import campaign_document
from harness.report.document import fmt, render_html

DATA = Path(__file__).parent / "data"  # committed campaign folders (tests/data/make_fixtures.py)


def harness(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "harness", *args], capture_output=True, text=True, timeout=timeout, check=False
    )


class _Tables(HTMLParser):
    """The tables of a report page: for each, the title of its section (the <h2> above it),
    its header and its rows of cell texts (unescaped)."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tables: list[dict] = []
        self.sections: dict[str, str] = {}  # section title -> its text, "<img>" for each figure
        self._section, self._text, self._row, self._in_head = "", None, None, False

    def handle_starttag(self, tag, attrs):
        if tag in ("h2", "td", "th"):
            self._text = []
        elif tag == "table":
            self.tables.append({"section": self._section, "header": [], "rows": []})
        elif tag == "thead":
            self._in_head = True
        elif tag == "tr":
            self._row = []
        if self._section and tag == "img":
            self.sections[self._section] += "<img>"

    def handle_data(self, data):
        if self._text is not None:
            self._text.append(data)
        if self._section:
            self.sections[self._section] += data

    def handle_endtag(self, tag):
        if tag == "h2":
            self._section = "".join(self._text).strip()
            self.sections[self._section] = ""
            self._text = None
        elif tag in ("td", "th"):
            self._row.append("".join(self._text))
            self._text = None
        elif tag == "thead":
            self._in_head = False
        elif tag == "tr":
            table = self.tables[-1]
            if self._in_head:
                table["header"] = self._row
            else:
                table["rows"].append(self._row)


def parse(page: str) -> _Tables:
    parser = _Tables()
    parser.feed(page)
    parser.close()
    return parser


def table(parsed: _Tables, section: str, first_column: str) -> list[dict[str, str]]:
    """The rows, as {header: cell}, of the table in ``section`` whose first column is
    ``first_column`` (looked up by name, so that added columns do not break the tests)."""
    found = [t for t in parsed.tables if t["section"] == section and t["header"][:1] == [first_column]]
    assert len(found) == 1, (section, first_column, [(t["section"], t["header"]) for t in parsed.tables])
    return [dict(zip(found[0]["header"], row)) for row in found[0]["rows"]]


def row_of(rows: list[dict[str, str]], column: str, starts_with: str) -> dict[str, str]:
    hits = [r for r in rows if r[column].startswith(starts_with)]
    assert len(hits) == 1, (starts_with, [r[column] for r in rows])
    return hits[0]


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The textbook 95 % Wilson score interval, written out here so that the report's
    interval column is checked against an independent computation."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


@pytest.fixture(scope="module")
def compared_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    proc = harness(
        "run", "paper", "--plant", "pointmass", "--controller", "nmpc,pid", "--out", str(out), "--no-figures"
    )
    assert proc.returncode == 0, proc.stderr
    html_path, pdf_path = build_report(out, out / "report")
    return out, html_path, pdf_path


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small campaign with a passing run (5 m/s), a failing run (a collision at 6 m/s) and
    runs with no trace (the paper's gradient descent with no stopping tolerance hangs).

    One sample per point: the point-mass plant has no noise, so more samples repeat the
    same run. Ten descent steps per tick fly the same outcomes as a hundred at a third of
    the cost, and the per-run timeout, which is what each hang costs, leaves them room on a
    loaded machine: the 5 m/s run flies 118 s of simulated time, and at a 12 s timeout it
    hung in 2 of 3 runs of this file on two shared cores, leaving the report no passing run."""
    tmp = tmp_path_factory.mktemp("campaign")
    sweep = tmp / "sweep.toml"
    scenario = tmp / "<script>alert(1)</script>.toml"  # a name the report must escape
    scenario.parent.mkdir()
    scenario.write_text("")
    sweep.write_text(
        'name = "escapes"\nscenario = "<script>alert(1)</script>.toml"\n'
        'plants = ["pointmass"]\ncontrollers = ["nmpc"]\n'
        'samples = 1\ntimeout_s = 30\n[grid]\n"uav.airspeed_mps" = [5.0, 6.0]\n'
        '"nmpc.max_iterations" = [10, 100000000]\n"nmpc.gradient_tol" = [1e-300]\n'
        '"nmpc.solver" = ["gd"]\n'
    )
    proc = harness("batch", str(sweep), "--out", str(tmp / "out"), "--workers", "2")
    assert proc.returncode == 1, proc.stderr
    with open(tmp / "out" / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    outcomes = sorted(
        (float(r["uav.airspeed_mps"]), int(r["nmpc.max_iterations"]), r["outcome"]) for r in rows
    )
    # the campaign the tests below rely on: one run of each kind
    assert [o for *_, o in outcomes] == ["reached", "error", "collision", "error"], outcomes
    html_path, pdf_path = build_report(tmp / "out", tmp / "report")
    return tmp / "out", html_path, pdf_path


@pytest.fixture(scope="module")
def laws_campaign(tmp_path_factory):
    """tests/data/campaign-laws copied, and its report (HTML and, where WeasyPrint runs, PDF)."""
    out = tmp_path_factory.mktemp("laws") / "out"
    shutil.copytree(DATA / "campaign-laws", out)
    html_path, pdf_path = build_report(out, out.parent / "report")
    return out, html_path, pdf_path


@pytest.mark.cli
def test_run_report_numbers_equal_the_summaries(compared_runs):
    """Each cell of the requirements and key-numbers tables, in its controller's column,
    holds the number of that controller's summary.json."""
    out, html_path, _ = compared_runs
    parsed = parse(html_path.read_text())
    requirements = table(parsed, "Requirements", "requirement")
    numbers = table(parsed, "Key numbers", "quantity")
    summaries = {c: json.loads((out / c / "summary.json").read_text()) for c in ("nmpc", "pid")}
    # the two laws fly differently: a swapped column would show
    assert fmt(summaries["nmpc"]["control_effort"]) != fmt(summaries["pid"]["control_effort"])
    for controller, s in summaries.items():
        for name, ok in s["requirements"].items():
            assert row_of(requirements, "requirement", name)[controller] == fmt(ok), (controller, name)
        expected = {
            "outcome": s["outcome"],
            "simulated time": fmt(s["sim_time_s"]),
            "final distance to the destination": fmt(s["final_distance_m"]),
            "closest approach to 'static'": fmt(s["min_separation_m"]["static"]),
            "closest approach to 'moving'": fmt(s["min_separation_m"]["moving"]),
            "largest lateral LOS": fmt(s["visibility"]["max_abs_lat_deg"]),
            "largest longitudinal LOS": fmt(s["visibility"]["max_abs_lon_deg"]),
            "control effort": fmt(s["control_effort"]),
            "largest |u_psi|": fmt(s["inputs"]["u_psi_max_abs"]),
            "solver failures": fmt(s["solver"]["failures"]),
        }
        for label, value in expected.items():
            assert row_of(numbers, "quantity", label)[controller] == value, (controller, label)
    assert html_path.read_text().count('src="data:image/svg+xml;base64,') >= 5  # figures embedded, vector
    assert "http://" not in html_path.read_text() and "https://" not in html_path.read_text()


@pytest.mark.campaign
def test_campaign_report_numbers_names_failures_and_escapes(campaign):
    """The per-point, failed-run and worst-run tables hold what summary.csv says of the runs
    they were built from (recomputed here from the csv rows, not read back from campaign.json)."""
    out, html_path, _ = campaign
    page = html_path.read_text()
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    parsed = parse(page)
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    requirement_names = [c.removeprefix("req_") for c in rows[0] if c.startswith("req_")]
    points = json.loads((out / "campaign.json").read_text())["points"]
    per_point = table(parsed, "Each law per grid point", "grid point")
    assert len(per_point) == len(points)
    for p in points:
        members = [r for r in rows if int(r["point"]) == p["point"]]
        flown = [r for r in members if r["outcome"] != "error"]  # the rates are over the runs that flew
        label = ", ".join(f"{k}={fmt(v)}" for k, v in p["values"].items())
        row = row_of(per_point, "grid point", label)
        n, k = len(flown), sum(r["passed"] == "True" for r in flown)
        seps = [float(r["min_separation_m"]) for r in members if r["min_separation_m"] != ""]
        los = [float(r["max_abs_los_deg"]) for r in members if r["max_abs_los_deg"] != ""]
        lo, hi = wilson(k, n) if n else (0.0, 1.0)
        assert (row["plant"], row["controller"]) == (members[0]["plant"], members[0]["controller"])
        assert (row["runs"], row["errored"]) == (str(len(members)), str(len(members) - n))
        assert row["success rate (of the runs that flew)"] == (fmt(k / n) if n else "-"), (label, row)
        assert row["95 % interval"] == f"{fmt(lo)} - {fmt(hi)}", (label, row)
        assert row["median closest approach, centre to centre [m]"] == (
            fmt(statistics.median(seps)) if seps else "-"
        )
        assert row["largest LOS [deg]"] == (fmt(max(los)) if los else "-")
    assert {r["success rate (of the runs that flew)"] for r in per_point} == {fmt(1.0), fmt(0.0), "-"}

    # a run that errored (hung) is no requirement failure: it is listed apart, with its reason
    flown = [r for r in rows if r["outcome"] != "error"]
    errored = [r for r in rows if r["outcome"] == "error"]
    failed = [r for r in flown if r["passed"] != "True"]
    assert f"{len(failed)} of {len(flown)} runs failed a requirement." in page
    listed = table(parsed, "Failed runs", "run")
    assert sorted(r["run"] for r in listed) == sorted(r["run_id"] for r in failed)
    for r in failed:
        row = row_of(listed, "run", r["run_id"])
        assert row["outcome"] == r["outcome"]
        assert set(row["failed"].split(", ")) == {k for k in requirement_names if r[f"req_{k}"] != "True"}
    hung = table(parsed, "Runs that errored", "run")
    assert sorted(r["run"] for r in hung) == sorted(r["run_id"] for r in errored)
    assert all(row_of(hung, "run", r["run_id"])["reason"] == r["reason"] for r in errored)
    passed = sum(r["passed"] == "True" for r in flown)
    assert f"NMPC on pointmass: {passed} of {len(flown)} runs meet every requirement" in page  # hangs apart
    assert f"{len(errored)} of {len(rows)} runs errored (harness errors, not the law&#x27;s" in page

    # the worst runs: every failed one before the one that passed, each with its own numbers and figures
    worst = [(title.split(": ", 1)[1], title) for title in parsed.sections if title.startswith("Worst run")]
    by_id = {r["run_id"]: r for r in rows}
    assert [by_id[run_id]["passed"] for run_id, _ in worst] == ["False"] * len(failed) + ["True"]
    for run_id, title in worst:
        r = by_id[run_id]
        numbers = table(parsed, title, "quantity")
        sep = row_of(numbers, "quantity", "closest approach")["value"]
        assert sep == (fmt(float(r["min_separation_m"])) if r["min_separation_m"] else "")
        assert row_of(numbers, "quantity", "seed")["value"] == r["seed"]
        assert "<img>" in parsed.sections[title], title
    collision = next(r for r in rows if r["outcome"] == "collision")
    assert float(collision["min_separation_m"]) < 5.0  # inside the moving obstacle's 5 m radius


@pytest.mark.cli
def test_html_renders_in_headless_chromium(compared_runs, tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no chromium on this machine (.ci/run installs Debian's chromium)")
    _, html_path, _ = compared_runs
    shot = tmp_path / "shot.png"
    proc = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1200,3000",
            f"--screenshot={shot}",
            html_path.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert shot.is_file() and shot.stat().st_size > 50_000, proc.stderr[-2000:]
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    assert not console, console


NO_PDF = "WeasyPrint cannot run here: no PDF (.ci/run installs Pango)"


def _pdf_pages_and_outline(pdf_path):
    if pdf_path is None:
        pytest.skip(NO_PDF)
    pypdf = pytest.importorskip("pypdf")
    reader = pypdf.PdfReader(str(pdf_path))

    def titles(items):
        for item in items:
            if isinstance(item, list):
                yield from titles(item)
            else:
                yield item.title

    return [page.extract_text() for page in reader.pages], list(titles(reader.outline))


@pytest.mark.campaign
def test_pdf_is_the_paginated_document(laws_campaign, tmp_path):
    """The campaign PDF: page 1 holds the title block, the verdict and the executive summary;
    every page has at least 40 words or a figure; the outline lists every section; every page
    is numbered 'page N of M'; pdftoppm renders every page."""
    if shutil.which("pdftoppm") is None:
        pytest.skip("no poppler-utils on this machine (.ci/run installs them)")
    out, html_path, pdf_path = laws_campaign
    pages, outline = _pdf_pages_and_outline(pdf_path)
    n = len(pages)
    assert n >= 4
    first = " ".join(pages[0].split())
    assert "Campaign report" in first and "Executive summary" in first
    # the verdict, in the title block: the hung runs apart
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    flown = [r for r in rows if r["outcome"] != "error"]
    failed, errored = sum(r["passed"] != "True" for r in flown), len(rows) - len(flown)
    assert failed and errored  # the fixture's kinds
    verdict = (
        f"FAIL: {failed} of {len(flown)} runs fail a requirement; {errored} runs errored (harness errors"
    )
    assert verdict in first, first
    sections = list(parse(html_path.read_text()).sections)
    assert "Contents" not in sections and sections[0] == "Executive summary"
    for title in sections:
        assert title in outline, (title, outline)
    for k, text in enumerate(pages, 1):
        words = len(text.split())
        assert words >= 40 or re.search(r"Figure \d+\.", text), f"page {k} of {n}: {words} words, no figure"
        assert f"page {k} of {n}" in " ".join(text.split()), f"page {k}: no page number"
    subprocess.run(
        ["pdftoppm", "-r", "20", "-png", str(pdf_path), str(tmp_path / "page")], check=True, timeout=300
    )
    assert len(list(tmp_path.glob("page*.png"))) == n


@pytest.mark.campaign
def test_contents_and_figure_numbers_are_the_same_in_html_and_pdf(laws_campaign):
    _, html_path, pdf_path = laws_campaign
    page = html_path.read_text()
    figures = re.findall(r"<figcaption>Figure (\d+)\. ", page)
    assert figures and [int(x) for x in figures] == list(range(1, len(figures) + 1))
    assert re.findall(r'<nav class="toc">.*?</nav>', page, re.S), "no contents list"
    anchors = re.findall(r'<li><a href="#(section-\d+)">', page)
    assert anchors and all(f'<section id="{a}">' in page for a in anchors)
    pages, _ = _pdf_pages_and_outline(pdf_path)
    text = " ".join(" ".join(pages).split())
    assert all(f"Figure {n}." in text for n in figures)
    assert "Contents" in text and "What was swept and what was held" in text


@pytest.mark.cli
def test_without_a_pdf_engine_the_html_is_still_written(compared_runs, tmp_path, monkeypatch, capsys):
    import builtins

    real_import = builtins.__import__

    def no_weasyprint(name, *args, **kwargs):
        if name == "weasyprint":
            raise OSError("cannot load library 'libpango-1.0-0'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_weasyprint)
    out, _, _ = compared_runs
    html_path, pdf_path = build_report(out, tmp_path / "r")
    assert pdf_path is None and html_path.is_file() and not (tmp_path / "r" / "report.pdf").exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and "no PDF: WeasyPrint cannot run here (cannot load library 'libpango-1.0-0')" in err[0]
    )


@pytest.mark.cli
def test_report_command(compared_runs, tmp_path):
    out, _, pdf_path = compared_runs
    proc = harness("report", str(out / "nmpc"), "--out", str(tmp_path / "r"))
    assert proc.returncode == 0 and (tmp_path / "r" / "report.html").is_file()
    assert (tmp_path / "r" / "report.pdf").is_file() or pdf_path is None
    bad = harness("report", str(tmp_path / "nothing"))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


@pytest.mark.campaign  # reads a committed campaign; in this tier for its figures' cost
def test_campaign_report_compares_laws_side_by_side(laws_campaign):
    """Each law is compared over the same runs: one row per law, each number recomputed here from
    summary.csv (tests/data/campaign-laws: NMPC and PID, runs that pass, fail and error; the
    comparison is of the runs that flew)."""
    out, html_path, _ = laws_campaign
    parsed = parse(html_path.read_text())
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    compared = table(parsed, "Laws compared", "law")
    assert len(compared) == 2
    for controller in ("nmpc", "pid"):
        mine = [r for r in rows if r["controller"] == controller and r["outcome"] != "error"]
        row = row_of(compared, "law", f"{controller.upper()} on pointmass")
        k = sum(r["passed"] == "True" for r in mine)
        lo, hi = wilson(k, len(mine))
        assert (
            row["every requirement"]
            == f"{k} of {len(mine)} ({100 * k / len(mine):.0f} %, {100 * lo:.0f}-{100 * hi:.0f} %)"
        )
        assert row["collisions"] == str(sum(r["outcome"] == "collision" for r in mine))
        assert row["smallest overall"] == fmt(min(float(r["overall"]) for r in mine))
        efforts = [float(r["control_effort"]) for r in mine if r["control_effort"]]
        assert row["median effort"] == fmt(statistics.median(efforts))
    assert {r["outcome"] for r in rows} >= {"reached", "collision", "error"}  # the fixture's kinds


@pytest.mark.unit
def test_run_report_of_a_run_that_errored_is_neutral_and_blames_no_requirement(tmp_path):
    """A run that never flew (a harness error) has no metrics: its report says so in a neutral
    colour, neither FAIL nor a list of failed requirements."""
    from harness.verdict.summary import error_summary

    error_summary("paper", "pointmass", "nmpc", 0, "hung: cut off", 1.0).write(
        tmp_path / "run" / "summary.json"
    )
    html_path, _ = build_report(tmp_path / "run", tmp_path / "report")
    page = html_path.read_text()
    assert (
        '<div class="verdict">INCONCLUSIVE: NMPC did not fly (harness error, not the law&#x27;s)</div>'
        in page
    )
    assert "FAIL" not in page.split("Requirements")[0]


@pytest.mark.campaign  # reads a committed campaign; in this tier for its figures' cost
@pytest.mark.parametrize("stop", ["interrupted", "killed"])
def test_report_of_an_incomplete_campaign_says_so_in_a_neutral_colour(tmp_path, stop):
    """tests/data/campaign-laws stopped with only its passing runs on disk: Ctrl-C rebuilds
    summary.csv from the runs on disk, SIGKILL leaves summary.csv and campaign.json as they were
    written at the start (no rows, runs_finished 0). The report reads the runs on disk, says
    'incomplete: N of 8 runs' with the resume command, and is neither green nor 'PASS'."""
    from harness.campaign.batch import rebuild_summaries
    from harness.campaign.sweep import load_sweep

    sweep = DATA / "campaign-laws.toml"
    out = tmp_path / "out"
    shutil.copytree(DATA / "campaign-laws", out)
    for summary in (out / "runs").glob("*/summary.json"):  # those not yet flown when it stopped
        if not json.loads(summary.read_text())["passed"]:
            shutil.rmtree(summary.parent)
    loaded, _, scenario = load_sweep(str(sweep))
    rebuild_summaries(out, loaded, None, loaded.run_count, scenario, sweep_spec=str(sweep))
    if stop == "killed":  # the summaries as written at the start, before any run finished
        (out / "summary.csv").write_text("")
        at_start = {**json.loads((out / "campaign.json").read_text()), "runs_finished": 0, "points": []}
        (out / "campaign.json").write_text(json.dumps(at_start))
    page = render_html(campaign_document(out))
    resume = f"complete it with harness batch {sweep} --out {out} --resume"
    on_disk = len(list((out / "runs").iterdir()))
    assert 0 < on_disk < loaded.run_count
    assert f'<div class="verdict">INCOMPLETE: {on_disk} of {loaded.run_count} runs; {resume}</div>' in page
    assert (
        "PASS" not in page
        and f"The campaign is incomplete: {on_disk} of {loaded.run_count} runs; {resume}." in page
    )
    per_point = table(parse(page), "Each law per grid point", "grid point")
    assert sorted((r["grid point"], r["controller"]) for r in per_point) == sorted(
        (
            f"scenario={s['values']['scenario']}, uav.airspeed_mps={fmt(s['values']['uav.airspeed_mps'])}",
            s["controller"],
        )
        for s in map(json.loads, map(Path.read_text, (out / "runs").glob("*/summary.json")))
    )  # a row for each point of a run on disk, none for the others
