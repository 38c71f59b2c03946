"""`harness validate` states the failure probability over an operational envelope: its verdict
gains the line `P(failure) in envelope 'NAME' <= U (95 %); estimate P from N runs (METHOD)`,
and READY needs every run to hold and U <= requirements.max_failure_probability.

Both directions fly a small validate plan (the paper scenario on the point-mass, no campaign,
no rendered camera) with a point-mass envelope written here and the target 0.3 set by --set, so
that each is decided in a dozen runs: an envelope where the law collides every time (NOT READY
after 10 runs, exit 1) and one it flies through (READY after the 15 failure-free runs that show
P <= 0.3, exit 0). What needs no simulation (the verdict's words, the budget, the refusals) is
checked on made-up evidence below them."""

import time
from pathlib import Path

import pytest

import harness.report
from harness.cli import main
from harness.estimation.monte_carlo import confidence_sequence, mixture_prior
from harness.validation import plan as validation
from harness.validation.envelope import prepare_envelope, zero_failure_runs
from harness.validation.plan import Status, ValidationPlan, default_plan
from harness.validation.text import result_lines
from harness.verdict.readiness import EnvelopeEvidence, readiness
from harness.verdict.summary import RunSummary, error_summary

TARGET = ("requirements.max_failure_probability=0.3",)
ENVELOPE = """
name = "{name}"
scenario = "{scenario}"
plant = "pointmass"
controller = "nmpc"
batch = 5
[fixed]
{fixed}
[distributions]
"camera.pixel_noise_px" = {{dist = "lognormal", median = 0.2, sigma = 0.3, high = 1.0}}
"""
# calm: the paper scenario from 100 m short of the destination, past the obstacles (it arrives
# in 18 s); blind: the law hits the obstacle it cannot see at 39 s, every time
CALM = dict(
    name="calm", scenario="paper", fixed='"duration_s" = 60.0\n"uav.position_m" = [-100.0, 0.0, 95.0]'
)
BLIND = dict(name="blind", scenario="blind-collision", fixed='"duration_s" = 60.0')


def _upper(failures, runs, target, confidence):
    """U: the upper end of the sequential test's confidence sequence."""
    return confidence_sequence(failures, runs, confidence, mixture_prior(target))[1]


def stub_report(source: Path, out: Path):
    """A page in place of the report (its figures and PDF take a minute on a busy machine)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.html").write_text(f"<html>{source}</html>")
    return out / "report.html", None


def validate_with(folder: Path, envelope: dict):
    """run_validation of paper on the point-mass and the envelope, at the target 0.3, the report
    a stub: the result and the lines it told as it went (the same as it prints)."""
    spec = folder / f"{envelope['name']}.toml"
    spec.write_text(ENVELOPE.format(**envelope))
    plan = ValidationPlan(
        ("paper",), folder / "o", plants=("pointmass",), rendered_camera=False, sweep=None,
        envelope=str(spec), overrides=TARGET,
    )  # fmt: skip
    told = []
    start = time.perf_counter()
    with pytest.MonkeyPatch.context() as mp:  # the reports are test_validate.py's: here a page
        mp.setattr(harness.report, "build_report", stub_report)
        result = validation.run_validation(plan, on_line=told.append)
    print(f"validate of envelope {envelope['name']}: {time.perf_counter() - start:.0f} s", *told, sep="\n")
    assert told == result_lines(result)
    return result, told


@pytest.fixture(scope="module")
def failing(tmp_path_factory):
    return validate_with(tmp_path_factory.mktemp("blind"), BLIND)


@pytest.fixture(scope="module")
def passing(tmp_path_factory):
    return validate_with(tmp_path_factory.mktemp("calm"), CALM)


def verdict_of(lines: list[str]) -> list[str]:
    return lines[next(i for i, line in enumerate(lines) if line.startswith("VERDICT")) :]


@pytest.mark.campaign
@pytest.mark.slow
def test_an_envelope_that_fails_is_not_ready_with_its_probability_and_most_likely_failure(failing):
    result, lines = failing
    assert result.exit_status == 1, "\n".join(lines)
    verdict = verdict_of(lines)
    assert verdict[0].startswith("VERDICT: NMPC with requirements.max_failure_probability=0.3 NOT READY: ")
    assert "10 of 10 runs of envelope 'blind' fail a requirement" in verdict[0]
    assert "is not shown to be <= 0.3" in verdict[0]
    # the sequential test decided after two looks of 5 runs: the estimate stopped there
    e = result.envelope
    assert (e.runs, e.failures, e.decision, e.budget) == (10, 10, "NOT READY", 15)
    assert verdict[1] == "P(failure) in envelope 'blind' <= 1 (95 %); estimate 1 from 10 runs (mc)"
    text = "\n".join(verdict)
    assert "the sequential test decided P(failure) > 0.3 after 10 runs" in text
    most = next(line for line in verdict if "Its most likely failure" in line)
    assert (
        "camera.pixel_noise_px = " in most
        and "fails collision avoidance, reaching the destination (collision)" in most
    )
    assert "It hit '" in most  # the explanation travels with it
    repeat = (
        f"harness run {result.plan.out / 'envelope' / 'most_likely.toml'} --plant pointmass --controller nmpc"
    )
    assert f"  Repeat it alone: {repeat}" in verdict
    assert (result.plan.out / "envelope" / "most_likely.toml").is_file()
    checks = {c.name: c.status for c in result.checks}
    assert checks == {
        "paper/pointmass/nmpc": Status.PASSED,  # the scenario held: the failure is the envelope's
        "envelope blind": Status.FAILED,
        "reports written": Status.PASSED,
    }


@pytest.mark.campaign
@pytest.mark.slow
def test_an_envelope_that_holds_within_the_bound_is_ready(passing):
    result, lines = passing
    assert result.exit_status == 0, "\n".join(lines)
    e = result.envelope
    # the fewest failure-free runs that show P <= 0.3 are 14: three looks of 5
    assert (e.runs, e.failures, e.errored, e.decision, e.budget) == (15, 0, (), "READY", 15)
    assert e.bound <= 0.3 and e.bound == pytest.approx(_upper(0, 15, 0.3, 0.95))
    verdict = verdict_of(lines)
    assert verdict[0].startswith("VERDICT: NMPC with requirements.max_failure_probability=0.3 READY")
    assert "15 runs of envelope 'calm'" in verdict[0]
    assert f"the bound {e.bound:.3g} meets the target 0.3" in verdict[0]
    assert (
        verdict[1] == f"P(failure) in envelope 'calm' <= {e.bound:.3g} (95 %); estimate 0 from 15 runs (mc)"
    )
    assert {c.name: c.status for c in result.checks}["envelope calm"] == Status.PASSED


@pytest.mark.campaign
@pytest.mark.slow
def test_the_envelope_is_a_normal_estimate_folder_that_harness_estimate_resumes(passing, capsys):
    """DIR/envelope holds an estimate with envelope.toml: `harness estimate` reads every run back
    (none flown again) and reaches the same decision; a second validate may replace it."""
    result, _ = passing
    out = result.plan.out / "envelope"
    assert {p.name for p in out.iterdir()} >= {"estimate.json", "evaluations.csv", "envelope.toml", "runs"}
    code = main(["estimate", str(out / "envelope.toml"), "--out", str(out), "--resume"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "from 15 runs; 0 failed" in printed and "target P <= 0.3: READY" in printed
    again = prepare_envelope(result.plan.envelope, "nmpc", TARGET, out)
    assert out / "runs" / "e00001" in again.previous  # validate's own output: replaced, not refused
    (out / "notes.txt").write_text("precious\n")
    with pytest.raises(Exception, match="holds files the harness did not write"):
        prepare_envelope(result.plan.envelope, "nmpc", TARGET, out)


# -- no simulation below ---------------------------------------------------------------------


def reached(plant="pointmass") -> RunSummary:
    """A run that held every requirement (an errored one's record, made to have flown)."""
    data = error_summary("paper", plant, "nmpc", 0, "", 1.0).model_dump()
    held = dict.fromkeys(data["requirements"], True)
    return RunSummary.model_validate({**data, "outcome": "reached", "reason": "reached", "passed": True,
                                      "requirements": held})  # fmt: skip


def evidence(failures=0, runs=100, errored=(), decision=None, target=0.05, **extra) -> EnvelopeEvidence:
    flown = runs - len(errored)
    return EnvelopeEvidence(
        name="light-wind", conditions="wind.speed_mps weibull(shape 2, scale 1.1)", plant="jsbsim",
        method="mc", confidence=0.95, target=target, budget=100, runs=flown, failures=failures,
        errored=tuple(errored), probability=failures / flown, bound=_upper(failures, flown, target, 0.95),
        decision=decision, zero_failure_runs=93, resume="harness estimate E --out D --resume", **extra,
    )  # fmt: skip


@pytest.mark.unit
def test_the_default_bound_is_shown_by_93_failure_free_runs_and_validate_budgets_100():
    assert zero_failure_runs(0.05, 0.95) == 93
    assert _upper(0, 93, 0.05, 0.95) <= 0.05 < _upper(0, 92, 0.05, 0.95)
    plan = default_plan(quick=False)
    assert plan.envelope == "light-wind" and default_plan(quick=True).envelope is None
    assert default_plan(True, envelope="my.toml").envelope == "my.toml"
    prepared = prepare_envelope("light-wind", "nmpc", (), Path("nowhere/envelope"))
    e = prepared.envelope
    assert (e.method, e.target, e.budget, e.batch, e.controller) == ("mc", 0.05, 100, 20, "nmpc")


@pytest.mark.unit
def test_validate_flies_the_variant_in_the_envelope_and_refuses_a_setting_it_distributes():
    variant = ("nmpc.threat=collision-course", "nmpc.los_reference=terminal")
    e = prepare_envelope("light-wind", "nmpc", variant, Path("nowhere/envelope")).envelope
    assert e.fixed == {
        "duration_s": 400.0,
        "nmpc.threat": "collision-course",
        "nmpc.los_reference": "terminal",
    }
    with pytest.raises(Exception, match="the envelope 'light-wind' distributes this key"):
        prepare_envelope("light-wind", "nmpc", ("wind.speed_mps=1",), Path("nowhere/envelope"))
    stricter = prepare_envelope(
        "light-wind", "nmpc", ("requirements.max_failure_probability=0.2",), Path("n")
    )
    assert (stricter.envelope.target, stricter.envelope.budget) == (0.2, 40)  # 22 runs, two looks


@pytest.mark.unit
def test_an_envelope_not_decided_within_its_budget_is_not_ready_and_says_the_bound_was_not_shown():
    e = evidence(failures=0, runs=40)  # 40 failure-free runs cannot show 0.05
    verdict = readiness("nmpc", {"paper on jsbsim": reached("jsbsim")}, None, [], (), e)
    assert not verdict.ready and not verdict.inconclusive and e.status == "failed"
    assert verdict.lines[0] == (
        "VERDICT: NMPC NOT READY: P(failure) in envelope 'light-wind' is not shown to be <= 0.05."
    )
    assert (
        verdict.lines[1]
        == f"P(failure) in envelope 'light-wind' <= {e.bound:.3g} (95 %); estimate 0 from 40 runs (mc)"
    )
    assert (
        "the bound was not shown" in verdict.lines[2]
        and "undecided within its budget of 100" in verdict.lines[2]
    )
    assert "93 runs would show it" in verdict.lines[3]


@pytest.mark.unit
def test_errored_envelope_runs_make_the_verdict_inconclusive_not_a_failure_of_the_law():
    hung = error_summary("paper", "jsbsim", "nmpc", 0, "timed out", 1.0).model_copy(
        update={"run_id": "e00007"}
    )
    e = evidence(failures=0, runs=100, errored=[("e00007", hung)])
    verdict = readiness("nmpc", {"paper on jsbsim": reached("jsbsim")}, None, [], (), e)
    assert not verdict.ready and verdict.inconclusive and e.status == "error"
    assert verdict.lines[0].startswith("VERDICT: NMPC NOT READY (inconclusive): 1 of 101 runs errored")
    assert verdict.lines[1].startswith("P(failure) in envelope 'light-wind' <= ")
    assert "e00007: timed out" in "\n".join(verdict.lines)
    assert validation.run_checks("nmpc", (), None, [], [], e)[0].status == Status.ERROR


@pytest.mark.unit
def test_ready_needs_every_run_to_hold_as_well_as_the_bound():
    shown = evidence(failures=0, runs=100, decision="READY")
    assert shown.shown and shown.status == "passed"
    ready = readiness("nmpc", {"paper on jsbsim": reached("jsbsim")}, None, [], (), shown)
    assert ready.ready and ready.lines[1] == shown.line
    # a failure in the envelope is NOT READY even where (a laxer target) the bound is still met
    lax = evidence(failures=1, runs=100, target=0.3, decision="READY")
    assert lax.shown and lax.status == "failed"
    verdict = readiness("nmpc", {"paper on jsbsim": reached("jsbsim")}, None, [], (), lax)
    assert not verdict.ready
    assert (
        verdict.lines[0]
        == "VERDICT: NMPC NOT READY: 1 of 100 runs of envelope 'light-wind' fail a requirement."
    )


@pytest.mark.cli
def test_validate_refuses_a_setting_its_envelope_distributes_before_anything_flies(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(
        [
            "validate",
            "--quick",
            "--envelope",
            "light-wind",
            "--set",
            "wind.direction_deg=90",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err == (
        "error: --set wind.direction_deg: the envelope 'light-wind' distributes this key; "
        "choose another envelope with --envelope\n"
    )
