"""`harness falsify SPEC --objective most-likely`: with a spec's [distributions] (an envelope's),
the search finds the failure of highest density (Corso et al. 2021's most-likely failure): the
objective orders failures by density and puts every pass behind them, the density reported is
the envelope's, the failure repeats alone, and it is refused without a density."""

import csv
import json
import math

import numpy as np
import pytest
from scipy import stats

from harness.cli import main

# The paper scenario shortened: the UAV starts 120 m from the destination and has 27 s to arrive
# (10 m of arrival radius: 110 m at 5 m/s takes 22 s), so a headwind above about 0.9 m/s makes it
# too slow (probed: a 1.6 m/s headwind fails at 30 s and 1.2 m/s arrives; at 27 s the threshold is
# 5 - 110/27 = 0.93 m/s). Under a light Weibull wind from any direction about 12 % of the
# conditions fail; the most likely failure is a headwind just above that threshold (the Weibull's
# density falls above its mode, 0.78 m/s; the direction's is flat).
SPEC = """
name = "{name}"
scenario = "paper"
plant = "pointmass"
controller = "nmpc"
budget = {budget}
method = "{method}"
objective = "{objective}"
seed = {seed}
[space]
"duration_s" = {{values = [27.0]}}
"uav.position_m" = {{values = [[-120.0, -5.0, 98.0]]}}
{distributions}"""
WIND = """[distributions]
"wind.speed_mps" = {dist = "weibull", shape = 2.0, scale = 1.1, high = 3.0}
"wind.direction_deg" = {dist = "uniform", low = -180.0, high = 180.0}
"""
SPEED = stats.weibull_min(2.0, scale=1.1)
BUDGET = 24


def spec_file(tmp_path, name="ml", budget=BUDGET, method="cmaes", objective="most-likely", seed=0,
              distributions=WIND):  # fmt: skip
    path = tmp_path / f"{name}.toml"
    path.write_text(
        SPEC.format(
            name=name,
            budget=budget,
            method=method,
            objective=objective,
            seed=seed,
            distributions=distributions,
        )
    )
    return path


def reference_log_density(values: dict) -> float:
    """The joint log-density by scipy alone: the Weibull cut at 3 m/s (renormalised) times a
    uniform direction over 360 degrees."""
    speed, direction = values["wind.speed_mps"], values["wind.direction_deg"]
    assert 0.0 <= speed <= 3.0 and -180.0 <= direction <= 180.0
    return float(SPEED.logpdf(speed) - SPEED.logcdf(3.0) + stats.uniform(-180.0, 360.0).logpdf(direction))


def evaluations(folder):
    with open(folder / "evaluations.csv", newline="") as fh:
        return list(csv.DictReader(fh))


# -- (a) the objective ------------------------------------------------------------------------


def summary(requirements_failed=(), overall=1.0, reached=1.0, errored=False):
    """A synthetic RunSummary: the requirements named failed, the margins given."""
    from harness.verdict.summary import Requirements, Robustness, error_summary

    base = error_summary("paper", "pointmass", "nmpc", 0, "", 1.0)
    if errored:
        return base
    holds = {name: name not in requirements_failed for name in Requirements.model_fields}
    robustness = Robustness(
        no_collision_m=5.0, visibility_deg=3.0, reached_m=reached, input_bounds_mps2=0.1, overall=overall
    )
    outcome = type(base.outcome)("timeout" if "reached" in requirements_failed else "reached")
    return base.model_copy(
        update={
            "outcome": outcome,
            "passed": not requirements_failed,
            "requirements": Requirements(**holds),
            "robustness": robustness,
        }
    )


def wind_spec(**fields):
    import tomllib

    from harness.falsify.spec import Spec

    data = tomllib.loads(WIND)
    return Spec.model_validate(
        {"plant": "pointmass", "objective": "most-likely", "distributions": data["distributions"], **fields}
    )


@pytest.mark.unit
def test_failures_are_ordered_by_density_and_every_pass_is_worse():
    """Failing runs: the denser the better (-log p); passing runs: always behind every failure
    any point of the clipped search can be, and the nearer the failure boundary the better;
    an errored run: no value, no failure."""
    from harness.falsify.most_likely import PASS_GAP, most_likely_objective, objective_of_run

    spec = wind_spec()
    bound = spec.density_bound()
    rng = np.random.default_rng(1)
    points = [spec.values_at(x) for x in rng.uniform(0.0, 1.0, (400, 2))]
    points += [spec.values_at(np.array(c, dtype=float)) for c in ((0, 0), (0, 1), (1, 0), (1, 1))]
    densities = np.array([spec.log_density(v) for v in points])
    assert np.all(np.isfinite(densities)) and -densities.min() <= bound  # the bound holds
    assert -densities.min() == pytest.approx(bound, abs=1e-9)  # and is attained (a corner)

    failing = [objective_of_run(spec, summary(["reached"], -0.5, -5.0), ld, bound) for ld in densities]
    assert all(failed for _, failed in failing)
    values = np.array([v for v, _ in failing])
    assert np.array_equal(np.argsort(values, kind="stable"), np.argsort(-densities, kind="stable"))
    margins = [0.0, 1e-9, 0.3, 2.0, 1e12, math.inf]
    passing = [objective_of_run(spec, summary((), m, 10.0), densities[0], bound) for m in margins]
    assert not any(failed for _, failed in passing)
    passing_values = [v for v, _ in passing]
    assert min(passing_values) >= values.max() + PASS_GAP and all(map(math.isfinite, passing_values))
    assert passing_values == sorted(passing_values) and passing_values[0] < passing_values[2]
    # a pass's value does not depend on its density: only the margin pulls it
    assert objective_of_run(spec, summary((), 0.3), densities[1], bound)[0] == passing_values[2]
    assert objective_of_run(spec, summary(errored=True), densities[0], bound) == (None, False)
    # a failure is a requirement failing, even at a margin that reads 0 (the boundary)
    assert most_likely_objective(-3.0, True, 0.0, bound) == 3.0
    assert most_likely_objective(-3.0, False, None, bound) is None


@pytest.mark.unit
def test_the_margin_names_the_requirement_that_counts():
    """margin = "reached_m": only a run failing `reached` is a failure; one failing visibility
    alone passes, pulled by its reached_m (over its 10 m scale)."""
    from harness.falsify.most_likely import PASS_GAP, objective_of_run

    spec = wind_spec(margin="reached_m")
    bound = spec.density_bound()
    value, failed = objective_of_run(spec, summary(["visibility"], -0.2, 25.0), -4.0, bound)
    assert not failed and value == pytest.approx(bound + PASS_GAP + 2.5)
    assert objective_of_run(spec, summary(["reached"], -0.2, -1.0), -4.0, bound) == (4.0, True)


@pytest.mark.unit
def test_the_log_density_is_the_envelopes_and_scipys():
    """The density of a searched point is the estimate's (the envelope's transform) and scipy's
    (an independent reference); the unit box maps through u = sigmas (2x - 1)."""
    from harness.estimation.transform import StandardNormalTransform

    spec = wind_spec()
    transform = StandardNormalTransform.of(spec.envelope().marginals())
    for x in np.random.default_rng(2).uniform(0.0, 1.0, (50, 2)):
        values = spec.values_at(x)
        u = spec.sigmas * (2.0 * x - 1.0)
        speed = SPEED.ppf(stats.norm.cdf(u[0]) * SPEED.cdf(3.0))
        assert values["wind.speed_mps"] == pytest.approx(speed, rel=1e-12)
        assert values["wind.direction_deg"] == pytest.approx(-180.0 + 360.0 * stats.norm.cdf(u[1]), abs=1e-9)
        reference = reference_log_density(values)
        assert spec.log_density(values) == pytest.approx(reference, abs=1e-9)
        row = [values["wind.speed_mps"], values["wind.direction_deg"]]
        assert spec.log_density(values) == transform.log_density(row)[0]


@pytest.mark.unit
def test_a_space_beside_distributions_and_a_choice():
    """[space] beside [distributions]: the box's coordinates are the space's searched keys, then
    the distributed ones (a choice by its probability's slab of u, its density the pmf); a
    space key adds nothing to the density (it is searched, not drawn)."""
    from harness.falsify.spec import Spec

    spec = Spec.model_validate(
        {
            "plant": "pointmass",
            "objective": "most-likely",
            "space": {"duration_s": {"values": [27.0]}, "uav.heading_deg": {"low": -20.0, "high": 20.0}},
            "distributions": {
                "wind.speed_mps": {"dist": "lognormal", "median": 1.0, "sigma": 0.5, "high": 4.0},
                "pointmass.substeps": {"dist": "choice", "values": [2, 4, 8], "p": [0.2, 0.7, 0.1]},
            },
        }
    )
    assert spec.searched == ["uav.heading_deg", "wind.speed_mps", "pointmass.substeps"]
    assert spec.keys == ["duration_s", "uav.heading_deg", "wind.speed_mps", "pointmass.substeps"]
    speed = stats.lognorm(0.5, scale=1.0)
    for x, substeps, p in (([0.0, 0.5, 0.5], 4, 0.7), ([1.0, 0.6, 0.01], 2, 0.2), ([0.5, 0.1, 0.99], 8, 0.1)):
        values = spec.values_at(np.array(x))
        assert values["duration_s"] == 27.0 and values["uav.heading_deg"] == -20.0 + 40.0 * x[0]
        assert values["pointmass.substeps"] == substeps
        reference = speed.logpdf(values["wind.speed_mps"]) - speed.logcdf(4.0) + math.log(p)
        assert spec.log_density(values) == pytest.approx(reference, abs=1e-9)
    assert spec.density_bound() == pytest.approx(
        max(-speed.logpdf(spec.values_at(np.array([0.5, e, 0.5]))["wind.speed_mps"]) for e in (0.0, 1.0))
        + speed.logcdf(4.0)
        - math.log(0.1),
        abs=1e-9,
    )


@pytest.mark.unit
def test_evaluations_with_a_density_read_back_as_written(tmp_path):
    """A most-likely search's evaluations.csv (its failure and log_density columns, its
    distributed keys) reads back as the rows written: --resume and the report rely on it."""
    from harness.falsify.records import Evaluation, evaluations_csv, read_evaluations

    spec = wind_spec()
    rows = [
        Evaluation(search=0, method="cmaes", evaluation=k, run_id=f"cmaes-s00-e{k:04d}",
                   values={"wind.speed_mps": 0.1 * k + 1e-17, "wind.direction_deg": -170.0 + k / 3},
                   outcome="timeout", passed=False, objective=2.0 + k, margins={"overall": -0.25, "reached_m": None},
                   explanation="too slow", seed=k, command="harness run x", log_density=-2.0 - k, failure=k % 2 == 0)
        for k in (1, 2)
    ]  # fmt: skip
    (tmp_path / "evaluations.csv").write_text(evaluations_csv(rows))
    assert read_evaluations(tmp_path / "evaluations.csv", spec) == rows
    assert rows[1].falsifying and not rows[0].falsifying  # a failure, whatever the sign of -log p


@pytest.mark.unit
def test_the_cli_offers_the_specs_objectives():
    import harness.cli
    from harness.falsify.spec import OBJECTIVES

    assert harness.cli.OBJECTIVES == OBJECTIVES and "most-likely" in OBJECTIVES


# -- (d) refused -------------------------------------------------------------------------------

NO_DENSITY = """
plant = "pointmass"
[space]
"wind.speed_mps" = {low = 0.0, high = 2.0}
"""


@pytest.mark.cli
@pytest.mark.parametrize(
    "case",
    [
        "flag without distributions",
        "file without distributions",
        "bad distribution",
        "a key twice",
        "nothing",
    ],
)
def test_refused_in_one_line_before_anything_runs(tmp_path, capsys, case):
    path = tmp_path / "s.toml"
    flags, expected = [], None
    if case == "flag without distributions":
        path.write_text(NO_DENSITY)
        flags, expected = ["--objective", "most-likely"], "error: --objective: most-likely needs a density"
    elif case == "file without distributions":
        path.write_text('objective = "most-likely"\n' + NO_DENSITY)
        expected = f"error: {path}: key 'objective': most-likely needs a density"
    elif case == "bad distribution":  # a normal wind speed puts mass below 0 m/s
        spec_file(tmp_path, name="s", distributions=WIND.replace('{dist = "weibull", shape = 2.0, scale = 1.1,',
                                                                  '{dist = "normal", mean = 1.0, std = 1.0,'))  # fmt: skip
        expected = f"error: {path}: key 'distributions.wind.speed_mps': normal puts 0.162 of its mass outside"
    elif case == "a key twice":
        path.write_text(NO_DENSITY + WIND)
        expected = f"error: {path}: wind.speed_mps in both [space] and [distributions]"
    else:
        path.write_text('plant = "pointmass"\n')
        expected = f"error: {path}: expected a [space] or a [distributions] section"
    code = main(["falsify", str(path), "--out", str(tmp_path / "o"), *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(expected), err
    assert "density" in err[0] or case not in ("flag without distributions", "file without distributions")
    assert not (tmp_path / "o").exists()


# -- (b) and (c): end to end on point-mass runs ------------------------------------------------


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    """The most-likely search (CMA-ES) and a random search of the same budget and seed: their
    folders, exit statuses and stdout."""
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("most-likely")
    out = {}
    for method in ("cmaes", "random"):
        path = spec_file(tmp, name=f"ml-{method}", method=method, objective="overall")
        folder = tmp / method
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):  # the objective by the flag, the spec's is overall
            code = main(
                ["falsify", str(path), "--out", str(folder), "--workers", "2", "--objective", "most-likely"]
            )
        out[method] = (folder, code, buf.getvalue())
    return out


@pytest.mark.campaign
def test_finds_the_most_likely_failure_which_repeats_alone(searched, harness_cli, tmp_path):
    folder, code, stdout = searched["cmaes"]
    assert code == 1, stdout
    report = json.loads((folder / "falsify.json").read_text())
    rows = evaluations(folder)
    assert report["objective"] == "most-likely" and report["falsified"] and report["complete"]
    assert report["evaluations"] == len(rows) == BUDGET  # on to the budget past the first failure
    failing = [r for r in rows if r["failure"] == "True"]
    passing = [r for r in rows if r["failure"] == "False"]
    assert failing and passing and report["first_falsified_at"] < BUDGET
    for r in rows:  # every run's density is scipy's; a failure's objective is -log p
        values = {k: float(r[k]) for k in ("wind.speed_mps", "wind.direction_deg")}
        assert float(r["log_density"]) == pytest.approx(reference_log_density(values), abs=1e-9)
        if r["failure"] == "True":
            assert r["passed"] == "False" and float(r["objective"]) == -float(r["log_density"])
    assert min(float(r["objective"]) for r in passing) > max(float(r["objective"]) for r in failing)
    best = report["best"]
    densest = max(failing, key=lambda r: float(r["log_density"]))
    assert best["run_id"] == densest["run_id"] and best["failure"] is True
    assert best["log_density"] == pytest.approx(reference_log_density(best["values"]), abs=1e-9)
    assert best["robustness"] < 0 and best["outcome"] == "timeout" and best["explanation"]
    # physics: no wind below the headwind threshold (0.93 m/s) can make the UAV late
    assert best["values"]["wind.speed_mps"] > 0.85, best["values"]
    assert "MOST LIKELY FAILURE found: log-density" in stdout and "falsifying.toml" in stdout
    from harness.report.falsify import falsify_document

    document = falsify_document(folder)  # the report says what was found, not "most-likely < 0"
    assert document.verdict.startswith(f"MOST LIKELY FAILURE: log-density {best['log_density']:.4g}")
    text = (folder / "falsifying.toml").read_text()
    assert "the most likely failure found, log-density" in text
    again = harness_cli(
        "run", folder / "falsifying.toml", "--plant", "pointmass", "--no-figures", "--out", tmp_path / "again"
    )
    assert again.returncode == 1, again.stderr
    summary_json = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert summary_json["outcome"] == best["outcome"] and summary_json["requirements"]["reached"] is False
    assert summary_json["robustness"]["overall"] == pytest.approx(best["robustness"], abs=1e-9)
    resolved = json.loads((tmp_path / "again" / "scenario.json").read_text())
    assert resolved["wind"]["speed_mps"] == best["values"]["wind.speed_mps"]
    assert resolved["wind"]["direction_deg"] == best["values"]["wind.direction_deg"]


@pytest.mark.campaign
def test_at_least_as_dense_as_random_searchs_densest_failure(searched):
    """The same budget and seed, uniform random search over the same unit box: its densest
    failure (if it found one) is no denser than CMA-ES's. Measured at this budget over seeds
    0-4 (log-densities of the densest failure): CMA-ES -6.66, -6.58, -6.93, -7.33, -6.87;
    random -7.29, -8.44, -7.00, -9.27, -10.56; the optimum is about -6.18 (a 0.95 m/s
    headwind: 0.9 m/s arrives, 1.0 m/s does not). Seed 0 is held here: a search is
    deterministic given its seed."""
    (ml, _, _), (rnd, code, stdout) = searched["cmaes"], searched["random"]
    found = json.loads((ml / "falsify.json").read_text())["best"]["log_density"]
    failing = [float(r["log_density"]) for r in evaluations(rnd) if r["failure"] == "True"]
    assert len(evaluations(rnd)) == BUDGET
    assert code == (1 if failing else 0), stdout
    assert found >= max(failing, default=-math.inf), (found, failing)
