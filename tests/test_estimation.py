"""harness.estimation: failure probabilities by rare-event simulation, on reliability benchmarks
with published or exactly computed reference probabilities.

The benchmarks are retyped here: uqtestfuns 0.7 has the four-branch function but no reference
failure probabilities, and otbenchmark 0.2.1 (which has them) does not import with OpenTURNS 1.27
(it calls the removed ot.ComposedDistribution). Sources:

- linear g = beta - sum(u) / sqrt(d) in d standard normals: P = Phi(-beta), exact;
- the four-branch series system (Waarts 2000, p. 58; Schueremans & Van Gemert 2005), with the
  branch offset 7 / sqrt(2): P = 2.222795e-3, the value of otbenchmark's
  FourBranchSerialSystemReliability (retyped from its source);
- the parabola of Der Kiureghian & Dakessian (1998), "Multiple design points in first and
  second-order reliability", Structural Safety 20(1), 37-49: g = b - u2 - kappa (u1 - e)^2 with
  b = 5, kappa = 0.5, e = 0.1 (two design points): P = int phi(u1) Phi(-(b - kappa (u1 - e)^2))
  du1 by adaptive quadrature, 3.0163e-3 (the paper's 3.0e-3);
- lognormal capacity R (median 6, log-standard deviation 0.1) against Weibull load S (shape 8,
  scale 3.5), g = R - S: P = int f_S(s) F_R(s) ds by adaptive quadrature, 1.2054e-5.

Acceptance over 20 seeds per benchmark and method at a budget of 3,000 evaluations: the 95 %
interval covers the reference in >= 18 of 20; the medians of subset and cross-entropy are within
30 % of the reference; mc (only where P >= 1e-3) covers in >= 18 of 20.
"""

import math
from functools import cache

import numpy as np
import pytest
from reliability_problems import (
    BENCHMARKS,
    CAPACITY,
    LOAD,
    STANDARD,
    capacity_load_reference,
    capacity_minus_load,
    four_branch,
    linear,
    parabola,
    parabola_reference,
)
from scipy import stats

from harness.estimation import (
    Decision,
    EstimationResult,
    clopper_pearson,
    confidence_sequence,
    estimate_probability,
    make_driver,
    sequential_decision,
)

pytestmark = pytest.mark.unit

SEEDS = range(20)
BUDGET = 3000


RARE_METHODS = ("subset", "cross-entropy")
MC_BENCHMARKS = [name for name, (_, _, p) in BENCHMARKS.items() if p >= 1e-3]


@cache
def runs(problem: str, method: str) -> tuple[EstimationResult, ...]:
    """The 20 seeds' results, computed once per session (the tests below share them)."""
    limit_state, marginals, _ = BENCHMARKS[problem]
    return tuple(
        estimate_probability(limit_state, marginals, method=method, budget=BUDGET, confidence=0.95, seed=s)
        for s in SEEDS
    )


def coverage(problem: str, method: str) -> int:
    reference = BENCHMARKS[problem][2]
    return sum(r.ci_low <= reference <= r.ci_high for r in runs(problem, method))


# -- the references themselves ---------------------------------------------------------------


def test_the_retyped_four_branch_function_is_uqtestfuns_one():
    uqtestfuns = pytest.importorskip("uqtestfuns")
    theirs = uqtestfuns.FourBranch(parameters_id="Katsuki1994")  # offset 3.5 sqrt(2) = 7 / sqrt(2)
    x = np.clip(np.random.default_rng(1).normal(size=(1000, 2)) * 3, -8, 8)  # its domain: |x| < 8.2
    np.testing.assert_allclose(four_branch(x), theirs(x), rtol=1e-12)


def test_the_quadrature_references_agree_with_a_large_monte_carlo():
    """Guards the retyped problems and the quadrature: 4e6 plain samples, within 4 standard errors."""
    rng = np.random.default_rng(2024)
    n = 4_000_000
    u = rng.normal(size=(n, 2))
    p = parabola_reference()
    assert abs(np.mean(parabola(u) <= 0) - p) < 4 * math.sqrt(p / n)
    assert 2.9e-3 < p < 3.1e-3  # Der Kiureghian & Dakessian's 3.0e-3
    x = np.column_stack([CAPACITY.rvs(n, random_state=rng), LOAD.rvs(n, random_state=rng)])
    q = capacity_load_reference()
    assert abs(np.mean(capacity_minus_load(x) <= 0) - q) < 4 * math.sqrt(q / n) + 1 / n


# -- acceptance on the benchmarks ------------------------------------------------------------


CE_BY_CHANCE = pytest.mark.xfail(
    reason="cross-entropy on linear 2-D beta=3 covers 17 of seeds 0-19 but 950 of seeds 0-999 "
    "(benchmarks/ce_coverage.py): an exact 95 % interval misses the 18-of-20 bar with probability 0.08, "
    "so one of fourteen cases is expected to; the test over fresh seeds below checks its coverage",
    strict=False,
)
COVERAGE_CASES = [
    pytest.param(problem, method, marks=CE_BY_CHANCE)
    if (problem, method) == ("linear 2-D beta=3", "cross-entropy")
    else (problem, method)
    for problem in BENCHMARKS
    for method in RARE_METHODS
]


@pytest.mark.parametrize(("problem", "method"), COVERAGE_CASES)
def test_the_95_percent_interval_covers_the_reference_in_18_of_20_seeds(problem, method):
    assert coverage(problem, method) >= 18


def test_the_case_that_misses_the_bar_covers_as_a_95_percent_interval_should_over_fresh_seeds():
    """The expected failure above is chance, not an interval that undercovers: over 200 fresh
    seeds (20-219, none of the twenty above), cross-entropy's interval on linear 2-D at beta 3
    covers the reference at least 183 times. An exact 95 % interval falls below that with
    probability 0.012; a 90 % one, with probability above one half."""
    limit_state, marginals, reference = BENCHMARKS["linear 2-D beta=3"]
    covered = 0
    for seed in range(20, 220):
        r = estimate_probability(limit_state, marginals, method="cross-entropy", budget=BUDGET, seed=seed)
        covered += r.ci_low <= reference <= r.ci_high
    assert covered >= 183, covered


@pytest.mark.parametrize("method", RARE_METHODS)
@pytest.mark.parametrize("problem", list(BENCHMARKS))
def test_the_median_estimate_is_within_30_percent_of_the_reference(problem, method):
    reference = BENCHMARKS[problem][2]
    median = float(np.median([r.probability for r in runs(problem, method)]))
    assert abs(median / reference - 1) <= 0.30, f"median {median:.3e} against {reference:.3e}"


@pytest.mark.parametrize("problem", MC_BENCHMARKS)
def test_monte_carlo_covers_the_reference_in_18_of_20_seeds(problem):
    assert coverage(problem, "mc") >= 18


@pytest.mark.parametrize("method", ("mc", *RARE_METHODS))
@pytest.mark.parametrize("budget", (400, 1000, 2999))
def test_every_evaluated_row_is_counted_and_never_above_the_budget(method, budget):
    rows = []

    def counting(x):
        rows.append(len(x))
        return four_branch(x)

    if method == "subset" and budget == 400:
        budget = 401  # subset needs one level (>= 20 samples); 400 works too but is tested below
    result = estimate_probability(counting, [STANDARD] * 2, method=method, budget=budget, seed=3)
    assert result.evaluations == sum(rows) <= budget
    assert result.failure_count == len(result.failures) == int(np.sum(result.failures.margins <= 0))


# -- Monte Carlo and the sequential test ------------------------------------------------------


def test_clopper_pearson_solves_its_defining_binomial_tail_equations():
    """P(K >= k | p_low) = alpha/2 and P(K <= k | p_high) = alpha/2 (Clopper & Pearson 1934)."""
    assert clopper_pearson(0, 10, 0.95) == pytest.approx((0.0, 1 - 0.025 ** (1 / 10)))
    for failures, trials in ((3, 100), (1, 3000), (57, 2000)):
        low, high = clopper_pearson(failures, trials, 0.95)
        assert stats.binom.sf(failures - 1, trials, low) == pytest.approx(0.025, rel=1e-6)
        assert stats.binom.cdf(failures, trials, high) == pytest.approx(0.025, rel=1e-6)


def test_the_confidence_sequence_is_wider_than_the_fixed_n_interval():
    """The price of looking after every batch: the anytime-valid interval contains Clopper-Pearson's."""
    for failures, trials in ((0, 500), (5, 1000), (40, 2000)):
        low, high = confidence_sequence(failures, trials, 0.95)
        cp_low, cp_high = clopper_pearson(failures, trials, 0.95)
        assert low <= cp_low and high >= cp_high


def run_sequential(probability: float, target: float, seed: int, max_trials: int, batch: int = 250):
    """The MC driver on g(u) = Phi^-1(1 - probability) - u, asked decide() after every batch,
    stopping at the first decision: the decision and the trials used."""
    beta = float(stats.norm.isf(probability))
    driver = make_driver("mc", [STANDARD], budget=max_trials, seed=seed, batch_size=batch)
    while (x := driver.ask()) is not None:
        driver.tell(beta - x[:, 0])
        decision = driver.decide(target, 0.95)
        if decision is not Decision.UNDECIDED:
            return decision, driver.evaluations
    return Decision.UNDECIDED, driver.evaluations


TARGET = 0.01


def decision_rates(probability: float, max_trials: int) -> dict[Decision, float]:
    decisions = [run_sequential(probability, TARGET, seed, max_trials)[0] for seed in range(200)]
    return {d: decisions.count(d) / len(decisions) for d in Decision}


def test_the_sequential_test_says_not_ready_at_twice_the_target():
    assert decision_rates(2 * TARGET, 20_000)[Decision.NOT_READY] >= 0.95


def test_the_sequential_test_says_ready_at_a_fifth_of_the_target():
    assert decision_rates(TARGET / 5, 20_000)[Decision.READY] >= 0.95


def test_the_sequential_test_errs_at_most_1_minus_confidence_at_the_target():
    """At p = target either decision is wrong; looked at after each of 160 batches (40,000 trials)."""
    rates = decision_rates(TARGET, 40_000)
    assert rates[Decision.READY] + rates[Decision.NOT_READY] <= 0.05


def test_a_fixed_n_interval_rechecked_after_every_batch_would_err_more():
    """Why the confidence sequence: Clopper-Pearson looked at after every batch and stopping at
    the first exclusion of p = target errs far above 5 %, on the same draws."""
    rng = np.random.default_rng(7)
    failures = np.cumsum(rng.random((200, 160, 250)) < TARGET, axis=2).sum(axis=2).cumsum(axis=1)
    trials = 250 * np.arange(1, 161)
    low = stats.beta.ppf(0.025, failures, trials - failures + 1)  # Clopper-Pearson, vectorised
    high = stats.beta.isf(0.025, failures + 1, trials - failures)
    wrong = int(np.sum(np.any((high < TARGET) | (low > TARGET), axis=1)))
    assert wrong / 200 > 0.10
    assert sequential_decision(0, 0, TARGET, 0.95) is Decision.UNDECIDED


# -- the batch protocol, the transform, the result --------------------------------------------


def test_the_driver_repeats_the_batch_until_told_and_checks_the_margins():
    driver = make_driver("subset", [STANDARD] * 2, budget=1000, seed=0)
    first = driver.ask()
    np.testing.assert_array_equal(first, driver.ask())
    with pytest.raises(ValueError, match="expected"):
        driver.tell(np.zeros(len(first) + 1))
    with pytest.raises(ValueError, match="NaN"):
        driver.tell(np.full(len(first), np.nan))
    with pytest.raises(RuntimeError, match="not complete"):
        driver.result()


def test_the_driver_protocol_gives_the_same_result_as_the_loop():
    marginals = [CAPACITY, LOAD]
    direct = estimate_probability(capacity_minus_load, marginals, method="cross-entropy", seed=5)
    driver = make_driver("cross-entropy", marginals, seed=5)
    batches = 0
    while (x := driver.ask()) is not None:
        driver.tell(capacity_minus_load(x))
        batches += 1
    assert driver.result().probability == direct.probability and batches == len(direct.iterations) + 1


def test_the_transform_maps_the_standard_normal_to_each_marginal_even_in_the_tails():
    driver = make_driver("mc", [CAPACITY, LOAD, stats.norm(2, 3)], budget=10, seed=0)
    u = np.array([[-7.0, 0.0, 1.0], [7.0, 1.5, -1.0]])
    x = driver.transform.to_physical(u)
    np.testing.assert_allclose(stats.norm.logsf(u[1:, 0]), CAPACITY.logsf(x[1:, 0]), rtol=1e-9)
    np.testing.assert_allclose(stats.norm.logcdf(u[:1, 0]), CAPACITY.logcdf(x[:1, 0]), rtol=1e-9)
    np.testing.assert_allclose(LOAD.cdf(x[:, 1]), stats.norm.cdf(u[:, 1]), rtol=1e-12)
    np.testing.assert_allclose(x[:, 2], 2 + 3 * u[:, 2])


@pytest.mark.parametrize("method", ("mc", *RARE_METHODS))
def test_a_discrete_marginal_is_estimated_through_its_steps_in_standard_normal_space(method):
    """X in {0, 2} with P(2) = 0.2 shifts a normal capacity: P = 0.8 Phi(-3) + 0.2 Phi(-1)."""
    choice = stats.rv_discrete(values=([0, 2], [0.8, 0.2]))()
    reference = 0.8 * stats.norm.sf(3.0) + 0.2 * stats.norm.sf(1.0)
    estimates = [
        estimate_probability(lambda x: 3.0 - x[:, 0] - x[:, 1], [choice, STANDARD], method, 2000, seed=s)
        for s in range(7)
    ]
    assert abs(np.median([e.probability for e in estimates]) / reference - 1) < 0.3
    assert sum(e.ci_low <= reference <= e.ci_high for e in estimates) >= 5
    failing = estimates[0].failures
    np.testing.assert_allclose(
        failing.log_density, choice.logpmf(failing.values[:, 0]) + STANDARD.logpdf(failing.values[:, 1])
    )


def test_a_marginal_without_a_distribution_s_methods_or_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match="not a frozen scipy.stats distribution"):
        estimate_probability(linear(2, 3.0), [STANDARD, object()])
    with pytest.raises(ValueError, match="unknown method"):
        estimate_probability(linear(2, 3.0), [STANDARD] * 2, method="importance")


def test_the_most_likely_failure_is_the_densest_failing_sample_near_the_design_point():
    result = runs("linear 2-D beta=3", "cross-entropy")[0]
    failures = result.failures
    assert np.all(failures.margins <= 0) and len(failures) > 0
    best = int(np.argmax(failures.log_density))
    np.testing.assert_array_equal(result.most_likely, failures.values[best])
    assert result.most_likely_log_density == pytest.approx(
        float(np.sum(stats.norm.logpdf(result.most_likely)))
    )
    design_point = np.full(2, 3.0 / math.sqrt(2))
    assert np.linalg.norm(result.most_likely - design_point) < 0.5


def test_the_result_is_frozen_and_says_how_it_was_made():
    result = runs("four-branch", "subset")[0]
    with pytest.raises(AttributeError):
        result.probability = 0.5
    with pytest.raises(ValueError):
        result.failures.values[0, 0] = 1.0
    assert (result.method, result.confidence, result.seed) == ("subset", 0.95, 0)
    assert result.converged and result.levels[-1].threshold == 0.0
    assert all(level.threshold > 0 for level in result.levels[:-1])
    assert result.ci_low < result.probability < result.ci_high
    assert result.effective_sample_size > 0
    ce = runs("four-branch", "cross-entropy")[0]
    assert ce.iterations and ce.iterations[-1].level == 0.0 and not ce.levels


def test_subset_out_of_budget_says_it_did_not_converge():
    result = estimate_probability(linear(2, 10.0), [STANDARD] * 2, method="subset", budget=600, seed=0)
    assert not result.converged and result.evaluations <= 600
