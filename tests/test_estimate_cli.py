"""`harness estimate ENVELOPE` end to end on the point-mass plant: what estimate.json and
evaluations.csv hold, most_likely.toml repeating its failure alone, the sequential stop, SIGKILL
and --resume, Dask against local processes, refusals, and the adaptive methods on a small budget.

The envelope: the paper scenario started 200 m from the destination with 42 s to arrive, in a
Weibull wind from a uniform direction. A headwind above about half a metre a second makes the
UAV too slow to arrive (a timeout, failing `reached`); others arrive, so some runs fail and some
do not. Each run is 42 s of flight, a few seconds of wall time."""

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from harness.cli import main

ENVELOPE = """
name = "{name}"
scenario = "paper"
plant = "pointmass"
controller = "pid"
method = "{method}"
budget = {budget}
batch = {batch}
failure = ["any"]
score = "overall"
[fixed]
"duration_s" = {duration}
"uav.position_m" = [-200.0, 0.0, 100.0]
[distributions]
"wind.speed_mps" = {{dist = "weibull", shape = 2.0, scale = {scale}, high = 3.0}}
"wind.direction_deg" = {{dist = "uniform", low = 0.0, high = 360.0}}
"""
CONTRACT = [
    "probability", "ci_low", "ci_high", "confidence", "method", "evaluations", "effective_sample_size",
    "by_requirement", "target", "decision", "seed",
]  # fmt: skip
BUDGET = 12  # the base estimate: two batches of 6


def envelope_file(tmp_path, name="pm", method="mc", budget=BUDGET, batch=6, duration=42.0, scale=1.5):
    path = tmp_path / f"{name}.toml"
    text = ENVELOPE.format(
        name=name, method=method, budget=budget, batch=batch, duration=duration, scale=scale
    )
    path.write_text(text)
    return path


def evaluations(folder, drop=()):
    with open(folder / "evaluations.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(fh)]


def estimate(folder, drop=("wall_time_s",)):
    return {k: v for k, v in json.loads((folder / "estimate.json").read_text()).items() if k not in drop}


def run_folders(folder):
    return sorted(d.name for d in (folder / "runs").iterdir())


@pytest.fixture(scope="module")
def base(harness_cli, tmp_path_factory):
    """The uninterrupted mc estimate on 2 local workers: (envelope file, its folder, the process)."""
    tmp = tmp_path_factory.mktemp("estimate")
    path, out = envelope_file(tmp), tmp / "base"
    proc = harness_cli("estimate", path, "--out", out, "--workers", "2")
    return path, out, proc


@pytest.mark.campaign
def test_an_mc_estimate_writes_the_contract(base):
    from harness.estimation.monte_carlo import clopper_pearson

    _, out, proc = base
    assert proc.returncode == 0, proc.stderr
    report = estimate(out)
    assert all(k in report for k in CONTRACT) and list(report)[: len(CONTRACT)] == CONTRACT
    rows = evaluations(out)
    assert report["evaluations"] == len(rows) == len(run_folders(out)) == BUDGET
    assert [r["run_id"] for r in rows] == run_folders(out) == [f"e{k:05d}" for k in range(1, BUDGET + 1)]
    failures = sum(r["failed"] == "1" for r in rows)
    assert 0 < failures < BUDGET, rows  # some fail, some arrive: the estimate had to count
    assert report["failures"] == failures and report["probability"] == failures / BUDGET
    assert (report["ci_low"], report["ci_high"]) == pytest.approx(clopper_pearson(failures, BUDGET, 0.95))
    assert report["ci_low"] <= report["probability"] <= report["ci_high"]
    assert report["method"] == "mc" and report["confidence"] == 0.95 and report["seed"] == 0
    assert report["target"] is None and report["decision"] is None and report["stopped_early"] is False
    assert report["effective_sample_size"] == BUDGET and report["complete"] is True and report["errored"] == 0
    assert report["by_requirement"]["reached"] == pytest.approx(
        sum("reached" in r["failed_requirements"].split() for r in rows) / BUDGET
    )
    for r in rows:
        summary = json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())
        assert summary["outcome"] == r["outcome"]
        assert (r["failed"] == "1") == bool(r["failed_requirements"]) == (not summary["passed"])
        assert float(r["weight"]) == 1.0 and r["stage"].startswith("batch ")
        assert float(r["reached_m"]) == pytest.approx(summary["robustness"]["reached_m"], rel=1e-12)
        assert summary["values"]["duration_s"] == 42.0  # the fixed keys flew
        assert 0.0 <= float(r["wind.speed_mps"]) <= 3.0 and 0.0 <= float(r["wind.direction_deg"]) <= 360.0
        assert r["command"].startswith("harness run paper --plant pointmass --controller pid --seed ")
    assert "P(failure) = " in proc.stdout and "most likely failure: " in proc.stdout


@pytest.mark.campaign
def test_most_likely_repeats_its_failure_alone(base, harness_cli, tmp_path):
    """The repeat is the same run (values, fixed keys, seed) on the same machine, so its margins
    are bit-identical in practice; 1e-6 relative leaves room for a libm that differs in the
    last bit, far below the metres a requirement is judged by."""
    _, out, _ = base
    report = estimate(out)
    best = report["most_likely"]
    rows = {r["run_id"]: r for r in evaluations(out)}
    failing = [r for r in rows.values() if r["failed"] == "1"]
    assert best["run_id"] == max(failing, key=lambda r: float(r["log_density"]))["run_id"]
    again = tmp_path / "again"
    proc = harness_cli("run", out / "most_likely.toml", "--plant", "pointmass", "--controller", "pid",
                       "--no-figures", "--out", again)  # fmt: skip
    assert proc.returncode == 1, proc.stderr  # a failing run
    summary = json.loads((again / "summary.json").read_text())
    row = rows[best["run_id"]]
    assert summary["outcome"] == row["outcome"] == best["outcome"]
    from harness.verdict.summary import read_summary

    assert read_summary(again / "summary.json").failed_requirements == best["failed_requirements"]
    for margin, value in summary["robustness"].items():
        if margin in row:
            expected = None if row[margin] == "" else float(row[margin])
            assert value == (None if expected is None else pytest.approx(expected, rel=1e-6, abs=1e-9)), (
                margin
            )
    resolved = json.loads((again / "scenario.json").read_text())
    assert resolved["duration_s"] == 42.0 and resolved["uav"]["position_m"] == [-200.0, 0.0, 100.0]
    assert resolved["wind"]["speed_mps"] == best["values"]["wind.speed_mps"]


@pytest.mark.campaign
def test_a_target_far_below_the_rate_stops_early_not_ready(harness_cli, tmp_path):
    """20 s to fly 200 m: every run times out. Against P <= 0.001 the confidence sequence
    decides at 4 failures in 4 (2 batches of 2), long before the budget of 40."""
    path, out = envelope_file(tmp_path, "slow", budget=40, batch=2, duration=20.0), tmp_path / "s"
    proc = harness_cli("estimate", path, "--out", out, "--workers", "2", "--target", "0.001")
    assert proc.returncode == 1, proc.stderr
    report = estimate(out)
    assert report["decision"] == "NOT READY" and report["stopped_early"] is True and report["target"] == 0.001
    assert report["evaluations"] == len(evaluations(out)) == len(run_folders(out)) == 4
    assert report["probability"] == 1.0 and report["complete"] is True
    assert "NOT READY (the sequential test (a confidence sequence) decided after 4 runs)" in proc.stdout
    # undecided within the budget: exit 1 as well, with no decision
    # (and without --out: reports/estimate/NAME under the working folder)
    proc = harness_cli("estimate", path, "--workers", "2", "--target", "0.001", "--budget", "2", cwd=tmp_path)
    out2 = tmp_path / "reports" / "estimate" / "slow"
    assert proc.returncode == 1, proc.stderr
    report = estimate(out2)
    assert report["decision"] is None and report["stopped_early"] is False and report["evaluations"] == 2
    assert "UNDECIDED within the budget" in proc.stdout


@pytest.mark.campaign
def test_sigkill_then_resume_evaluates_no_run_twice(base, harness_cli, tmp_path):
    path, base_out, _ = base
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "harness", "estimate", str(path), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list((out / "runs").glob("e*"))) < 3:
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {d.name: (d / "summary.json").stat().st_mtime_ns for d in (out / "runs").glob("e*")}
    assert 3 <= len(before) < BUDGET
    assert estimate(out)["complete"] is False  # the record says so
    resumed = harness_cli("estimate", path, "--out", out, "--workers", "2", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    rows = evaluations(out)
    assert len(rows) == BUDGET and len({r["run_id"] for r in rows}) == BUDGET == len(run_folders(out))
    for name, mtime in before.items():  # read back, not flown again
        assert (out / "runs" / name / "summary.json").stat().st_mtime_ns == mtime
    assert estimate(out) == estimate(base_out)  # the same estimate, interrupted or not
    assert evaluations(out) == evaluations(base_out)
    assert (out / "most_likely.toml").read_text() == (base_out / "most_likely.toml").read_text()


@pytest.mark.campaign
def test_resume_and_folder_refusals(base, tmp_path, capsys):
    """A changed envelope on --resume, an estimate's folder without --resume, a folder of another
    kind, runs without estimate.json: each exit 2 with one line, and nothing flown or written."""
    path, base_out, _ = base
    out = tmp_path / "copy"
    shutil.copytree(base_out, out)
    snapshot = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def refused(args, words):
        assert main(["estimate", *map(str, args)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err

    changed = tmp_path / "changed.toml"
    changed.write_text(path.read_text().replace("scale = 1.5", "scale = 1.6"))
    refused([changed, "--out", out, "--resume"], "--resume with a changed envelope (distributions differ)")
    refused([path, "--out", out, "--resume", "--seed", "1"], "--resume with a changed envelope (seed differ)")
    refused([path, "--out", out], f"holds {BUDGET} finished runs; pass --resume")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == snapshot
    # an unchanged --resume of a complete estimate reads every run back and flies none
    assert main(["estimate", str(path), "--out", str(out), "--workers", "2", "--resume"]) == 0
    capsys.readouterr()
    assert estimate(out) == estimate(base_out) and evaluations(out) == evaluations(base_out)
    assert all(p.read_bytes() == b for p, b in snapshot.items() if "runs" in p.parts)
    run = out / "runs" / "e00002" / "summary.json"
    summary = json.loads(run.read_text())
    run.write_text(json.dumps({**summary, "values": {**summary["values"], "wind.speed_mps": 2.5}}))
    refused([path, "--out", out, "--resume"], "e00002/summary.json: was flown with another values")
    run.write_text(json.dumps(summary))
    (out / "estimate.json").write_text("{")
    refused([path, "--out", out, "--resume"], "no readable estimate.json")
    (out / "estimate.json").unlink()
    refused([path, "--out", out, "--resume"], "no readable estimate.json")
    for marker in ("campaign.json", "falsify.json", "summary.json", "verdict.json"):
        other = tmp_path / marker.split(".")[0]
        other.mkdir()
        (other / marker).write_text("{}")
        for extra in ([], ["--resume"]):
            refused([path, "--out", other, *extra], "not an estimate's: choose another --out")
        assert sorted(p.name for p in other.iterdir()) == [marker]


@pytest.mark.campaign
def test_dask_gives_the_same_estimate_as_local_processes(base, harness_cli, tmp_path, dask_cluster):
    path, base_out, _ = base
    out = tmp_path / "dask"
    proc = harness_cli("estimate", path, "--out", out, "--scheduler", dask_cluster)
    assert proc.returncode == 0, proc.stderr
    local, dask = estimate(base_out), estimate(out)
    for key in ("probability", "ci_low", "ci_high", "evaluations", "failures", "by_requirement"):
        assert dask[key] == local[key], key
    assert dask == local
    assert evaluations(out) == evaluations(base_out)


WEIBULL = '"wind.speed_mps" = {dist = "weibull", shape = 2.0, scale = 1.5, high = 3.0}'
BAD = {  # how the file is spoilt (or the flags), the key the one line names, what it says
    "unknown key": (lambda t: 'colour = "red"\n' + t, [], "colour", "unknown key"),
    "unknown scenario key": (
        lambda t: t + '"wind.colour" = {dist = "uniform", low = 0.0, high = 1.0}\n',
        [], "distributions.wind.colour", "",
    ),
    "unknown distribution": (
        lambda t: t.replace('dist = "weibull"', 'dist = "gamma"'), [], "distributions.wind.speed_mps",
        "expected dist = one of uniform, normal, truncnormal, lognormal, weibull, vonmises, choice",
    ),
    "bad parameters": (
        lambda t: t.replace("shape = 2.0", "shape = -2.0"), [], "distributions.wind.speed_mps.shape",
        "greater than 0; got -2.0",
    ),
    "mass outside the key's range": (
        lambda t: t.replace(WEIBULL, '"wind.speed_mps" = {dist = "normal", mean = 1.0, std = 0.5}'),
        [], "distributions.wind.speed_mps", "of its mass outside the key's range [0, 30]",
    ),
    "a budget subset cannot run on": (
        lambda t: t.replace('method = "mc"', 'method = "subset"'), [], "budget", "below one level",
    ),
    "an unknown failure requirement": (
        lambda t: t.replace('["any"]', '["no_crash"]'), [], "failure", "unknown requirement 'no_crash'",
    ),
}  # fmt: skip


@pytest.mark.cli
@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_envelope_is_one_line_and_nothing_runs(tmp_path, capsys, case):
    spoil, flags, key, expected = BAD[case]
    path = envelope_file(tmp_path)
    path.write_text(spoil(path.read_text()))
    code = main(["estimate", str(path), "--out", str(tmp_path / "o"), *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    prefix = f"error: {path}: key '{key}': "
    assert err[0].startswith(prefix) and expected in err[0][len(prefix) :], err
    assert not (tmp_path / "o").exists()


@pytest.mark.cli
@pytest.mark.parametrize(
    "flags, words",
    [
        (["--budget", "0"], "expected a positive whole number, got '0'"),
        (["--target", "1.5"], "expected a probability strictly between 0 and 1"),
        (["--method", "annealing"], "invalid choice"),
        (["--method", "subset", "--budget", "5"], "below one level of 20 samples"),
    ],
)
def test_bad_flags_are_one_line_and_nothing_runs(tmp_path, capsys, flags, words):
    code = main(["estimate", str(envelope_file(tmp_path)), "--out", str(tmp_path / "o"), *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.cli
def test_a_bad_flag_in_a_subprocess_is_one_line_without_a_traceback(harness_cli, tmp_path):
    """As a user meets it: exit 2, one line on stderr."""
    proc = harness_cli("estimate", envelope_file(tmp_path), "--out", tmp_path / "o", "--budget", "0")
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and "positive whole number" in err[0], proc.stderr


@pytest.mark.campaign
@pytest.mark.parametrize(
    "method, budget, stage, target, decision, status",
    [("subset", 40, "level 1", "0.05", None, 1), ("cross-entropy", 30, "iteration 1", "0.5", "READY", 0)],
)
def test_the_adaptive_methods_run_end_to_end(
    harness_cli, tmp_path, method, budget, stage, target, decision, status
):
    """A lighter wind (scale 0.8 m/s) and 50 s to arrive (a headwind above about 1.2 m/s fails),
    where a failure is rarer than subset's p0 = 0.1 (at scale 1 m/s and 42 s, 4 of subset's first
    20 runs failed: it stopped at level 0): subset takes a second level (20 + up to 18 runs);
    cross-entropy two steps of 10 and a final 10. Each writes its stages; the runs are the rows,
    within the budget. Against a target, their (approximate) interval decides: subset's
    [0, P(level 1)] straddles 0.05 (undecided, exit 1), cross-entropy's lies below 0.5 (READY)."""
    name = method.replace("-", "")
    path, out = envelope_file(tmp_path, name, method, budget, duration=50.0, scale=0.8), tmp_path / "o"
    proc = harness_cli("estimate", path, "--out", out, "--workers", "2", "--target", target)
    assert proc.returncode == status, proc.stderr
    report = estimate(out)
    rows = evaluations(out)
    assert report["method"] == method and report["complete"] is True
    assert report["decision"] == decision and report["stopped_early"] is False
    assert report["evaluations"] == len(rows) == len(run_folders(out)) <= budget
    assert 0.0 <= report["ci_low"] <= report["probability"] <= report["ci_high"] <= 1.0
    stages = [s["stage"] for s in report["stages"]]
    assert stage in stages, report["stages"]
    assert {r["stage"] for r in rows} >= {stage}
    assert report["failures"] == sum(r["failed"] == "1" for r in rows)
    if method == "cross-entropy":
        assert stages == ["iteration 0", "iteration 1"] and rows[-1]["stage"] == "final"
        keys = list(report["envelope"]["distributions"])  # the proposal named by the envelope's keys
        assert all(list(s["proposal_mean"]) == keys == list(s["proposal_std"]) for s in report["stages"])
        assert all(sd > 0 for s in report["stages"] for sd in s["proposal_std"].values())
        assert sum(r["stage"] == "final" for r in rows) == 10
    else:
        assert report["stages"][0]["samples"] == 20 and all(s["samples"] == 20 for s in report["stages"])
        level1 = [r for r in rows if r["stage"] == "level 1"]
        assert level1 and all(float(r["weight"]) == pytest.approx(0.1) for r in level1)
    assert all(math.isfinite(float(r["log_density"])) for r in rows)
    if report["converged"] is False:  # what is left of the estimate, said for the method
        said = "final sample's estimate is unbiased" if report["failures"] and method == "cross-entropy" else (
            "a likely low estimate"
        )  # fmt: skip
        assert said in proc.stdout, proc.stdout


@pytest.mark.campaign
def test_runs_that_errored_are_inconclusive(harness_cli, tmp_path):
    """Every run cut off by the harness's timeout: no failure counted, no most_likely.toml, exit 3
    (inconclusive) with a plain line, not a traceback; a READY is never given on errored runs."""
    path = envelope_file(tmp_path, budget=2, batch=2)
    path.write_text(path.read_text().replace("[fixed]", "timeout_s = 0.05\n[fixed]"))
    out = tmp_path / "e"
    proc = harness_cli("estimate", path, "--out", out, "--workers", "1", "--target", "0.5")
    assert proc.returncode == 3 and "Traceback" not in proc.stderr, proc.stderr
    assert "2 runs errored" in proc.stdout
    report = estimate(out)
    assert report["errored"] == 2 and report["failures"] == 0 and report["probability"] == 0.0
    assert report["decision"] is None and report["most_likely"] is None
    assert not (out / "most_likely.toml").exists()
    rows = evaluations(out)
    assert len(rows) == 2 and all(
        r["outcome"] == "error" and r["failed"] == "0" and r["score"] == "" for r in rows
    )


@pytest.mark.cli
def test_a_scheduler_that_does_not_answer_leaves_nothing_behind(tmp_path, capsys, monkeypatch):
    import socket

    pytest.importorskip("distributed")  # without it: test_batch.py's test of that

    from harness.campaign import runtime

    monkeypatch.setattr(runtime, "SCHEDULER_TIMEOUT_S", 1.0)  # the wait, not the refusal, is what costs

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    out = tmp_path / "o"
    assert main(["estimate", str(envelope_file(tmp_path)), "--out", str(out), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        f"error: --scheduler {address}: no Dask scheduler answered ("
    ), err
    assert not out.exists()


def summary_with(failed: list[str], overall: float, outcome="reached"):
    from harness.verdict.requirements import REQUIREMENT_NAMES
    from harness.verdict.summary import Requirements, Robustness, error_summary

    margins = Robustness(no_collision_m=None, visibility_deg=1.0, reached_m=1.0, input_bounds_mps2=1.0,
                         overall=overall)  # fmt: skip
    verdicts = Requirements(**{n: n not in failed for n in REQUIREMENT_NAMES})
    return error_summary("paper", "pointmass", "nmpc", 0, "", 1.0).model_copy(
        update={"outcome": outcome, "passed": not failed, "robustness": margins, "requirements": verdicts}
    )


@pytest.mark.unit
def test_the_limit_state_counts_the_requirement_failures_the_envelope_counts(tmp_path):
    from harness.estimation.envelope import load_envelope
    from harness.estimation.runs import ERRORED_SCORE, TOLD_EPSILON, limit_state
    from harness.verdict.summary import error_summary

    any_, _, _ = load_envelope(str(envelope_file(tmp_path)))
    collision = any_.model_copy(update={"failure": ["no_collision"]})
    timeout = summary_with(["reached"], 0.4, "timeout")  # a failure whose score says it passed
    assert limit_state(any_, timeout) == (-TOLD_EPSILON, True)
    assert limit_state(collision, timeout) == (0.4, False)  # not counted: not a failure
    assert limit_state(any_, summary_with([], -0.2)) == (TOLD_EPSILON, False)  # a pass stays > 0
    assert limit_state(any_, summary_with(["reached"], -0.3)) == (-0.3, True)
    by_miss = collision.model_copy(update={"score": "no_collision_m"})  # no such margin in these runs
    assert limit_state(by_miss, summary_with(["no_collision"], 0.5)) == (-TOLD_EPSILON, True)
    assert limit_state(by_miss, summary_with([], 0.5)) == (1.0, False)
    assert limit_state(any_, error_summary("paper", "pointmass", "nmpc", 0, "boom", 1.0)) == (
        ERRORED_SCORE,
        False,
    )


@pytest.mark.unit
@pytest.mark.parametrize(
    "target, decision, errored, status",
    [
        (None, None, 0, 0), (0.1, "READY", 0, 0), (0.1, "NOT READY", 0, 1), (0.1, None, 0, 1),
        (None, None, 2, 3), (0.1, None, 2, 3), (0.1, "NOT READY", 2, 1),
    ],
)  # fmt: skip
def test_exit_status(target, decision, errored, status):
    from types import SimpleNamespace

    from harness.estimation.runs import exit_status

    assert exit_status(SimpleNamespace(target=target, decision=decision, errored=errored)) == status


@pytest.mark.unit
def test_no_ready_on_errored_runs_and_the_adaptive_interval_decides(tmp_path):
    from types import SimpleNamespace

    from harness.estimation.envelope import load_envelope
    from harness.estimation.results import Decision
    from harness.estimation.runs import decision_of

    envelope, _, _ = load_envelope(str(envelope_file(tmp_path)))
    envelope = envelope.model_copy(update={"target": 0.1})
    result = SimpleNamespace(ci_low=0.01, ci_high=0.05)
    assert decision_of(envelope, result, Decision.READY, 0) == "READY"
    assert decision_of(envelope, result, Decision.READY, 1) is None
    assert decision_of(envelope, result, Decision.NOT_READY, 1) == "NOT READY"
    assert decision_of(envelope, result, Decision.UNDECIDED, 0) is None
    assert decision_of(envelope, result, None, 0) == "READY"
    assert decision_of(envelope, SimpleNamespace(ci_low=0.2, ci_high=0.5), None, 0) == "NOT READY"
    assert decision_of(envelope, SimpleNamespace(ci_low=0.05, ci_high=0.5), None, 0) is None
    assert decision_of(envelope.model_copy(update={"target": None}), result, None, 0) is None


@pytest.mark.unit
def test_monte_carlo_counts_only_the_runs_that_flew_and_reports_the_anytime_interval(tmp_path):
    """An errored run is no trial: 2 failures in 8 flown runs (and 2 errored) is 0.25, with the
    Clopper-Pearson interval of 2 in 8 and the confidence sequence of the sequential test."""
    from harness.estimation.envelope import load_envelope
    from harness.estimation.monte_carlo import clopper_pearson, confidence_sequence, mixture_prior
    from harness.estimation.records import EvaluationRow
    from harness.estimation.runs import estimate_record

    envelope, _, _ = load_envelope(str(envelope_file(tmp_path)))
    envelope = envelope.model_copy(update={"target": 0.1})

    def row(k, outcome, failed):
        return EvaluationRow(
            evaluation=k, run_id=f"e{k:05d}", stage="batch 0", values={}, weight=1.0, log_density=-1.0,
            score=None, failed=failed, failed_requirements=["reached"] if failed else [], margins={},
            outcome=outcome, seed=k, command="",
        )  # fmt: skip

    rows = [row(k, "error", False) for k in (1, 2)] + [
        row(k, "timeout" if k < 5 else "reached", k < 5) for k in range(3, 11)
    ]
    record = estimate_record(envelope, "paper", rows, {}, None, None, False, 0.0)
    assert (record.evaluations, record.errored, record.failures) == (10, 2, 2)
    assert record.probability == 0.25 and record.effective_sample_size == 8
    assert (record.ci_low, record.ci_high) == pytest.approx(clopper_pearson(2, 8, 0.95))
    anytime = confidence_sequence(2, 8, 0.95, mixture_prior(0.1))
    assert (record.anytime_ci_low, record.anytime_ci_high) == pytest.approx(anytime)
    assert record.anytime_ci_high > record.ci_high  # valid at any n, so wider
