"""Reports: numbers equal the summaries, strings escaped, failures named, the
HTML renders in headless Chromium and the PDF converts with pdftoppm."""

import csv
import html
import json
import re
import shutil
import subprocess
import sys

import pytest

from harness.report import build_report
from harness.report.document import fmt


def harness(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "harness", *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def cells(page: str) -> list[str]:
    return [html.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", page, flags=re.S)]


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
    """A small campaign with a failing run (a collision) and a run with no trace (a hang)."""
    tmp = tmp_path_factory.mktemp("campaign")
    sweep = tmp / "sweep.toml"
    sweep.write_text(
        'name = "<script>alert(1)</script>"\nplants = ["pointmass"]\ncontrollers = ["nmpc"]\n'
        'samples = 2\ntimeout_s = 6\n[grid]\n"uav.airspeed_mps" = [5.0, 6.0]\n'
        '"nmpc.max_iterations" = [100, 100000000]\n"nmpc.gradient_tol" = [1e-300]\n'
        '"nmpc.solver" = ["gd"]\n'
    )
    proc = harness("batch", str(sweep), "--out", str(tmp / "out"), "--workers", "2")
    assert proc.returncode == 1, proc.stderr
    html_path, pdf_path = build_report(tmp / "out", tmp / "report")
    return tmp / "out", html_path, pdf_path


def test_run_report_numbers_equal_the_summaries(compared_runs):
    out, html_path, _ = compared_runs
    page_cells = cells(html_path.read_text())
    for controller in ("nmpc", "pid"):
        s = json.loads((out / controller / "summary.json").read_text())
        for value in (
            s["min_separation_m"]["static"],
            s["min_separation_m"]["moving"],
            s["visibility"]["max_abs_lat_deg"],
            s["control_effort"],
            s["final_distance_m"],
        ):
            assert fmt(value) in page_cells, (controller, value)
        assert page_cells.count("pass") >= sum(s["requirements"].values())
    assert html_path.read_text().count('src="data:image/png;base64,') >= 5  # figures embedded
    assert "http://" not in html_path.read_text() and "https://" not in html_path.read_text()


def test_campaign_report_numbers_names_failures_and_escapes(campaign):
    out, html_path, _ = campaign
    page = html_path.read_text()
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    page_cells = cells(page)
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    points = json.loads((out / "campaign.json").read_text())["points"]
    for p in points:
        members = [r for r in rows if int(r["point"]) == p["point"]]
        rate = sum(r["passed"] == "True" for r in members) / len(members)
        assert fmt(rate) in page_cells and rate == p["success_rate"]
    failed = [r for r in rows if r["passed"] != "True"]
    assert failed
    for r in failed:
        assert r["run_id"] in page_cells
    assert "No trace was recorded for this run." in page
    assert "collision" in page or "hung" in page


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


def test_pdf_converts_and_holds_the_sections(campaign, tmp_path):
    if shutil.which("pdftoppm") is None or shutil.which("pdftotext") is None:
        pytest.skip("no poppler-utils on this machine (.ci/run installs them)")
    _, html_path, pdf_path = campaign
    subprocess.run(
        ["pdftoppm", "-r", "30", "-png", str(pdf_path), str(tmp_path / "page")], check=True, timeout=120
    )
    assert len(list(tmp_path.glob("page*.png"))) >= 6
    text = subprocess.run(
        ["pdftotext", str(pdf_path), "-"], capture_output=True, text=True, check=True
    ).stdout
    for title in (
        "Executive summary",
        "What was swept and what was held",
        "Success against each swept parameter",
        "Distributions",
        "NMPC against PID, per grid point",
        "Failed runs",
        "Worst run 1",
    ):
        assert title in text, title
        assert title in html_path.read_text()


def test_report_command(compared_runs, tmp_path):
    out, _, _ = compared_runs
    proc = harness("report", str(out / "nmpc"), "--out", str(tmp_path / "r"))
    assert (
        proc.returncode == 0
        and (tmp_path / "r" / "report.html").is_file()
        and (tmp_path / "r" / "report.pdf").is_file()
    )
    bad = harness("report", str(tmp_path / "nothing"))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
