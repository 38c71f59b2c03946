"""Envelopes (harness estimate's input): load_envelope / check_envelope refuse bad files with one
ScenarioError naming the file and the key, and the marginals are the distributions written."""

import math

import numpy as np
import pytest
from scipy import stats

from harness.config.loading import ScenarioError
from harness.estimation.envelope import (
    Choice,
    Truncated,
    builtin_envelopes,
    load_envelope,
)

pytestmark = pytest.mark.unit

GOOD = """
name = "small"
scenario = "paper"
plant = "pointmass"
controller = "nmpc"
method = "mc"
budget = 20
failure = ["any"]
[fixed]
"duration_s" = 45.0
[distributions]
"wind.speed_mps" = {dist = "weibull", shape = 2.0, scale = 1.5, high = 3.0}
"wind.direction_deg" = {dist = "uniform", low = 0.0, high = 360.0}
"""
WEIBULL = '"wind.speed_mps" = {dist = "weibull", shape = 2.0, scale = 1.5, high = 3.0}'


def write(tmp_path, text, name="env.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(tmp_path, text, key, *expected, overrides=None):
    """The ScenarioError of loading ``text``: it names the file and ``key`` and says ``expected``."""
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as caught:
        load_envelope(str(path), overrides)
    err = caught.value
    assert str(path) in str(err), str(err)
    assert err.key is not None and key in err.key, str(err)
    for words in expected:
        assert words in err.message, str(err)
    return err


def test_good_envelope_loads_with_its_keys_and_fixed_values(tmp_path):
    envelope, source, scenario_spec = load_envelope(str(write(tmp_path, GOOD)))
    assert source == str(tmp_path / "env.toml")
    assert envelope.keys == ["wind.speed_mps", "wind.direction_deg"]
    assert envelope.fixed == {"duration_s": 45.0}
    assert envelope.budget == 20 and envelope.method == "mc" and envelope.plant == "pointmass"
    values = envelope.values_of(np.array([1.25, 90.0]))
    assert values == {"duration_s": 45.0, "wind.speed_mps": 1.25, "wind.direction_deg": 90.0}


BAD = {  # how GOOD is spoilt, the key the error names, what it says
    "unknown top-level key": (lambda t: 'colour = "red"\n' + t, "colour", ["unknown key"]),
    "unknown scenario key": (
        lambda t: t + '"wind.colour" = {dist = "uniform", low = 0.0, high = 1.0}\n',
        "distributions.wind.colour",
        [],
    ),
    "unknown fixed key": (
        lambda t: t.replace('"duration_s" = 45.0', '"duration_s" = 45.0\n"uav.colour" = 1.0'),
        "fixed",
        [],
    ),
    "unknown distribution": (
        lambda t: t.replace('dist = "weibull"', 'dist = "gamma"'),
        "wind.speed_mps",
        ["weibull"],
    ),
    "std <= 0": (
        lambda t: t.replace(WEIBULL, '"wind.speed_mps" = {dist = "truncnormal", mean = 1.0, std = 0.0, low = 0.0, high = 3.0}'),
        "wind.speed_mps",
        ["greater than 0"],
    ),
    "p not summing to 1": (
        lambda t: t + '"camera.model" = {dist = "choice", values = ["geometric", "rendered"], p = [0.5, 0.6]}\n',
        "camera.model",
        ["sum to 1"],
    ),
    "p of another length than values": (
        lambda t: t + '"camera.model" = {dist = "choice", values = ["geometric", "rendered"], p = [1.0]}\n',
        "camera.model",
        ["one probability per value", "2 values, 1 p"],
    ),
    "low >= high": (
        lambda t: t.replace("low = 0.0, high = 360.0", "low = 360.0, high = 360.0"),
        "wind.direction_deg",
        ["expected low < high"],
    ),
    "low >= high on a truncated marginal": (
        lambda t: t.replace("high = 3.0}", "low = 3.0, high = 2.0}"),
        "wind.speed_mps",
        ["expected low < high, got low = 3, high = 2"],
    ),
    "mass outside the key's range": (
        lambda t: t.replace(WEIBULL, '"wind.speed_mps" = {dist = "normal", mean = 1.0, std = 0.5}'),
        "distributions.wind.speed_mps",
        ["0.0228 of its mass outside the key's range [0, 30]", "low and high"],
    ),
    "a truncation outside the key's range": (
        lambda t: t.replace(WEIBULL, '"wind.speed_mps" = {dist = "normal", mean = 1.0, std = 0.5, low = -1.0}'),
        "distributions.wind.speed_mps",
        ["outside the key's range", "low and high"],
    ),
    "a budget of 0": (lambda t: t.replace("budget = 20", "budget = 0"), "budget", ["greater than 0"]),
    "an unknown failure requirement": (
        lambda t: t.replace('failure = ["any"]', 'failure = ["no_crash"]'),
        "failure",
        ["unknown requirement 'no_crash'", "no_collision"],
    ),
    "'any' with another": (
        lambda t: t.replace('failure = ["any"]', 'failure = ["any", "reached"]'),
        "failure",
        ["give it alone"],
    ),
    "a key both fixed and distributed": (
        lambda t: t.replace('"duration_s" = 45.0', '"duration_s" = 45.0\n"wind.speed_mps" = 1.0'),
        "wind.speed_mps",
        ["both fixed and distributed"],
    ),
    "a key the plant does not read": (
        lambda t: t + '"aircraft.mass_scale" = {dist = "uniform", low = 0.9, high = 1.1}\n',
        "distributions.aircraft.mass_scale",
        ["only the jsbsim plant reads it"],
    ),
    "an integer key drawn from a continuous law": (
        lambda t: t + '"pointmass.substeps" = {dist = "uniform", low = 1.0, high = 5.0}\n',
        "distributions.pointmass.substeps",
        ["use choice"],
    ),
    "a choice the scenario refuses": (
        lambda t: t + '"camera.model" = {dist = "choice", values = ["geometric", "hologram"]}\n',
        "distributions.camera.model",
        [],
    ),
    "a distributed seed": (
        lambda t: t + '"seed" = {dist = "choice", values = [1, 2]}\n',
        "distributions.seed",
        ["runs draw their own seeds"],
    ),
    "a truncation keeping no mass": (
        lambda t: t.replace(WEIBULL, '"wind.speed_mps" = {dist = "normal", mean = 1.0, std = 0.01, low = 2.0, high = 3.0}'),
        "wind.speed_mps",
        ["keep", "widen them"],
    ),
    "a negative lognormal median": (
        lambda t: t.replace(WEIBULL, '"wind.speed_mps" = {dist = "lognormal", median = -1.0, sigma = 0.5}'),
        "wind.speed_mps",
        ["greater than 0"],
    ),
    "an empty choice": (
        lambda t: t + '"camera.model" = {dist = "choice", values = []}\n',
        "camera.model",
        ["at least 1 item"],
    ),
    "a negative probability": (
        lambda t: t + '"camera.model" = {dist = "choice", values = ["geometric", "rendered"], p = [1.5, -0.5]}\n',
        "camera.model",
        [">= 0"],
    ),
    "no distributions": (lambda t: t[: t.index("[distributions]")] + "[distributions]\n", "distributions", []),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_envelope_is_one_scenario_error_naming_the_file_and_key(tmp_path, case):
    spoil, key, expected = BAD[case]
    refused(tmp_path, spoil(GOOD), key, *expected)


def test_mass_outside_says_how_much_and_suggests_low_high(tmp_path):
    text = GOOD.replace(WEIBULL, '"wind.speed_mps" = {dist = "normal", mean = 1.0, std = 0.5}')
    err = refused(tmp_path, text, "wind.speed_mps")
    assert f"{stats.norm.cdf(0, 1, 0.5):.3g} of its mass" in err.message
    ok = text.replace("std = 0.5}", "std = 0.5, low = 0.0}")  # truncated inside the range: loads
    envelope, _, _ = load_envelope(str(write(tmp_path, ok, "ok.toml")))
    assert envelope.marginals()[0].ppf(0.0) == 0.0


def test_an_open_range_end_is_mass_outside(tmp_path):
    """uav.airspeed_mps > 0 (open): a uniform from 0 would fly a run at exactly 0."""
    text = GOOD.replace(WEIBULL, '"uav.airspeed_mps" = {dist = "uniform", low = 0.0, high = 6.0}')
    err = refused(tmp_path, text, "distributions.uav.airspeed_mps", "reaches 0, which the key's range (0, ")
    assert "strictly inside" in err.message and "0 of its mass" not in err.message
    ok = text.replace("low = 0.0, high = 6.0", "low = 0.5, high = 6.0")
    load_envelope(str(write(tmp_path, ok, "ok.toml")))


@pytest.mark.parametrize(
    "flag, value, words",
    [("budget", 0, "greater than 0"), ("method", "annealing", "mc"), ("confidence", 1.5, "less than 1")],
)
def test_a_bad_flag_names_the_flag(tmp_path, flag, value, words):
    path = write(tmp_path, GOOD)
    with pytest.raises(ScenarioError) as caught:
        load_envelope(str(path), {flag: value})
    assert caught.value.source == f"--{flag}" and words in caught.value.message, str(caught.value)


def test_flags_override_the_file(tmp_path):
    flags = {"budget": 40, "method": "subset", "target": 0.01, "confidence": 0.9, "seed": 3}
    envelope, _, _ = load_envelope(str(write(tmp_path, GOOD)), {**flags, "scenario": None})
    assert (envelope.budget, envelope.method, envelope.target, envelope.confidence, envelope.seed) == (
        40, "subset", 0.01, 0.9, 3
    )  # fmt: skip


def test_integers_in_toml_are_accepted_as_floats(tmp_path):
    text = GOOD.replace("low = 0.0, high = 360.0", "low = 0, high = 360").replace("45.0", "45")
    envelope, _, _ = load_envelope(str(write(tmp_path, text)))
    assert envelope.distributions["wind.direction_deg"].high == 360.0


def marginal_of(tmp_path, spec: str, key="wind.speed_mps"):
    text = GOOD.replace(
        WEIBULL
        if key == "wind.speed_mps"
        else '"wind.direction_deg" = {dist = "uniform", low = 0.0, high = 360.0}',
        "",
    )
    text += f'"{key}" = {spec}\n'
    envelope, _, _ = load_envelope(str(write(tmp_path, text, "m.toml")))
    return envelope.marginals()[envelope.keys.index(key)]


def test_truncated_weibull_against_the_renormalised_formula(tmp_path):
    k, lam, a, b = 2.0, 1.5, 0.2, 3.0
    m = marginal_of(tmp_path, f'{{dist = "weibull", shape = {k}, scale = {lam}, low = {a}, high = {b}}}')
    assert isinstance(m, Truncated)
    F = lambda x: 1.0 - np.exp(-((x / lam) ** k))
    x = np.linspace(a, b, 41)
    expected = (F(x) - F(a)) / (F(b) - F(a))
    np.testing.assert_allclose(m.cdf(x), expected, rtol=1e-12, atol=1e-14)
    q = np.linspace(0.0, 1.0, 41)
    ppf = lam * (-np.log(1.0 - (F(a) + q * (F(b) - F(a))))) ** (1.0 / k)
    np.testing.assert_allclose(m.ppf(q), ppf, rtol=1e-10)
    np.testing.assert_allclose(m.isf(1.0 - q), ppf, rtol=1e-9)
    pdf = (k / lam) * (x / lam) ** (k - 1) * np.exp(-((x / lam) ** k)) / (F(b) - F(a))
    np.testing.assert_allclose(np.exp(m.logpdf(x)), pdf, rtol=1e-10)
    assert m.logpdf(np.array([a - 0.1, b + 0.1])).tolist() == [-math.inf, -math.inf]
    assert m.cdf(np.array([0.0, 10.0])).tolist() == [0.0, 1.0]


def test_the_upper_tail_keeps_its_precision(tmp_path):
    """isf near 0 goes through the survival function, not 1 - cdf."""
    m = marginal_of(tmp_path, '{dist = "weibull", shape = 2.0, scale = 1.0, high = 30.0}')
    base = stats.weibull_min(2.0, scale=1.0)
    assert float(m.isf(1e-12)) == pytest.approx(float(base.isf(1e-12 * (1 - base.sf(30.0)))), rel=1e-12)


def test_vonmises_is_in_degrees_centred_on_its_mean(tmp_path):
    m = marginal_of(tmp_path, '{dist = "vonmises", mean_deg = 90.0, kappa = 4.0}', "wind.direction_deg")
    ref = stats.vonmises(4.0)  # radians, centred on 0
    q = np.array([0.01, 0.25, 0.5, 0.75, 0.99])
    np.testing.assert_allclose(m.ppf(q), 90.0 + np.degrees(ref.ppf(q)), rtol=1e-9)
    assert float(m.ppf(0.5)) == pytest.approx(90.0)
    lo, hi = float(m.ppf(0.0)), float(m.ppf(1.0))
    assert lo == pytest.approx(-90.0) and hi == pytest.approx(270.0)  # scipy's own: -inf, inf
    assert m.cdf(np.array([-90.0, 270.0, 300.0])).tolist() == [0.0, 1.0, 1.0]  # scipy's own: 1.00016 at 300
    assert m.logpdf(np.array([-100.0, 280.0])).tolist() == [-math.inf, -math.inf]
    # the density per degree integrates to 1 over the turn
    x = np.linspace(-90.0, 270.0, 20001)
    assert np.trapezoid(np.exp(m.logpdf(x)), x) == pytest.approx(1.0, rel=1e-6)


def test_vonmises_truncated_on_a_half_turn(tmp_path):
    m = marginal_of(
        tmp_path,
        '{dist = "vonmises", mean_deg = 0.0, kappa = 1.0, low = -90.0, high = 90.0}',
        "wind.direction_deg",
    )
    x = np.linspace(-90.0, 90.0, 20001)
    assert np.trapezoid(np.exp(m.logpdf(x)), x) == pytest.approx(1.0, rel=1e-6)
    assert float(m.ppf(0.5)) == pytest.approx(0.0, abs=1e-9)


def test_lognormal_median_and_sigma(tmp_path):
    m = marginal_of(tmp_path, '{dist = "lognormal", median = 0.5, sigma = 0.5}', "camera.pixel_noise_px")
    assert float(m.median()) == pytest.approx(0.5)
    assert float(m.ppf(stats.norm.cdf(1.0))) == pytest.approx(0.5 * math.exp(0.5))
    t = marginal_of(
        tmp_path, '{dist = "lognormal", median = 0.5, sigma = 0.5, high = 5.0}', "camera.pixel_noise_px"
    )
    base = stats.lognorm(0.5, scale=0.5)
    assert float(t.ppf(0.5)) == pytest.approx(float(base.ppf(0.5 * base.cdf(5.0))))


def test_normal_and_truncnormal_and_uniform(tmp_path):
    u = marginal_of(tmp_path, '{dist = "uniform", low = 0.5, high = 2.5}')
    assert (float(u.ppf(0.0)), float(u.ppf(1.0)), float(u.pdf(1.0))) == pytest.approx((0.5, 2.5, 0.5))
    t = marginal_of(tmp_path, '{dist = "truncnormal", mean = 1.0, std = 0.5, low = 0.0, high = 3.0}')
    ref = stats.truncnorm(-2.0, 4.0, loc=1.0, scale=0.5)
    q = np.linspace(0.01, 0.99, 9)
    np.testing.assert_allclose(t.ppf(q), ref.ppf(q), rtol=1e-12)
    n = marginal_of(tmp_path, '{dist = "normal", mean = 2.0, std = 0.5, low = 0.0}')
    base = stats.norm(2.0, 0.5)
    expected = base.ppf(base.cdf(0.0) + 0.5 * base.sf(0.0))
    assert float(n.ppf(0.5)) == pytest.approx(float(expected))


def test_choice_maps_an_index_to_its_value(tmp_path):
    text = GOOD + '"camera.model" = {dist = "choice", values = ["geometric", "rendered"], p = [0.25, 0.75]}\n'
    envelope, _, _ = load_envelope(str(write(tmp_path, text)))
    choice = envelope.distributions["camera.model"]
    assert isinstance(choice, Choice) and choice.probabilities == [0.25, 0.75]
    m = envelope.marginals()[2]
    assert m.pmf(0) == pytest.approx(0.25) and m.pmf(1) == pytest.approx(0.75)
    assert float(m.ppf(0.2)) == 0.0 and float(m.ppf(0.3)) == 1.0
    for index, value in [(0.0, "geometric"), (1.0, "rendered")]:
        assert envelope.values_of(np.array([1.0, 10.0, index]))["camera.model"] == value
    equal = Choice(dist="choice", values=[1, 2, 3, 4])
    assert equal.probabilities == [0.25] * 4


def test_choice_through_the_standard_normal_transform(tmp_path):
    """Each value takes the slab of u whose normal mass is its probability."""
    from harness.estimation.transform import StandardNormalTransform

    text = GOOD + '"camera.model" = {dist = "choice", values = ["geometric", "rendered"], p = [0.25, 0.75]}\n'
    envelope, _, _ = load_envelope(str(write(tmp_path, text)))
    transform = StandardNormalTransform.of(envelope.marginals())
    u = np.random.default_rng(1).standard_normal((20000, 3))
    x = transform.to_physical(u)
    assert set(np.unique(x[:, 2])) == {0.0, 1.0}
    assert np.mean(x[:, 2] == 0.0) == pytest.approx(0.25, abs=0.015)
    assert np.all((x[:, 0] >= 0.0) & (x[:, 0] <= 3.0))
    density = transform.log_density(x[:3])
    assert np.all(np.isfinite(density))


def test_the_builtin_envelopes_load():
    assert {"light-wind", "light-wind-remedy"} <= set(builtin_envelopes())
    for name in builtin_envelopes():
        envelope, source, scenario_spec = load_envelope(name)
        assert envelope.name == name and envelope.budget > 0 and envelope.keys
        assert all(math.isfinite(float(m.ppf(0.5))) for m in envelope.marginals())


def test_a_missing_envelope_is_a_scenario_error():
    with pytest.raises(ScenarioError, match="no-such-envelope"):
        load_envelope("no-such-envelope")


def test_named_requirements_are_accepted(tmp_path):
    text = GOOD.replace('failure = ["any"]', 'failure = ["no_collision", "reached"]')
    envelope, _, _ = load_envelope(str(write(tmp_path, text)))
    assert envelope.failure == ["no_collision", "reached"]
    assert envelope.counts_as_failure(["reached"]) and not envelope.counts_as_failure(["visibility"])


@pytest.mark.parametrize(
    "method, budget, words",
    [("subset", 19, "below one level of 20 samples"), ("cross-entropy", 29, "at least 30 runs")],
)
def test_a_budget_the_method_cannot_run_on_is_refused_before_anything_flies(tmp_path, method, budget, words):
    text = GOOD.replace('method = "mc"', f'method = "{method}"').replace("budget = 20", f"budget = {budget}")
    refused(tmp_path, text, "budget", words)


@pytest.mark.parametrize(
    "budget, step", [(30, 10), (140, 46), (149, 100), (150, 100), (600, 100), (1200, 200)]
)
def test_cross_entropy_steps_fit_a_small_budget(tmp_path, budget, step):
    text = GOOD.replace('method = "mc"', 'method = "cross-entropy"').replace(
        "budget = 20", f"budget = {budget}"
    )
    envelope, _, _ = load_envelope(str(write(tmp_path, text)))
    assert envelope.driver_options() == {"samples_per_iteration": step}


@pytest.mark.parametrize(
    "spec, key",
    [
        ('{dist = "weibull", shape = -2.0, scale = 1.5}', "distributions.wind.speed_mps.shape"),
        ('{dist = "weibull", shape = 2.0, scale = 1.5, colour = 1}', "distributions.wind.speed_mps.colour"),
        ("{shape = 2.0, scale = 1.5}", "distributions.wind.speed_mps"),
    ],
)
def test_a_parameter_error_names_the_key_and_parameter_not_the_union_tag(tmp_path, spec, key):
    err = refused(tmp_path, GOOD.replace(WEIBULL, f'"wind.speed_mps" = {spec}'), key)
    assert err.key == key
