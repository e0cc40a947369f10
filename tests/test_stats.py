"""IQM, binomial and bootstrap intervals (baselines.harness.stats) against closed forms, and their coverage.

Coverage is of "the fresh value": the population value of what a row claims, the statistic of the same
runs on fresh episodes (stats' module docstring). For a scripted-like row (one run) that is the success
probability p, or the IQM of the score distribution; for a learned-like row (three runs, each with a success
probability and an error scale of its own drawn from a between-run distribution, all three on the same
episodes, whose difficulty they share) it is the mean of the
three runs' success probabilities, or the IQM of the equal mixture of their score distributions: what
evaluating those three trained models on unlimited other seeds would give. Both are computed exactly
(closed forms for lognormal scores), so a miss is the interval's, not a Monte-Carlo error's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import optimize
from scipy import stats as sps

from baselines.harness.stats import aggregate, iqm, rate_interval


def test_iqm_closed_form():
    assert iqm(np.arange(8.0)) == pytest.approx(np.mean([2, 3, 4, 5]))  # drops 0, 1 and 6, 7
    assert iqm([1.0, 1.0, 1.0, 100.0]) == 1.0  # an outlier a mean would follow
    assert iqm(np.r_[np.ones(70), np.full(30, np.inf)]) == math.inf  # a quarter or more never settled
    assert iqm(np.r_[np.ones(80), np.full(20, np.inf)]) == 1.0


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1e6), min_size=4, max_size=60))
def test_iqm_lies_between_the_quartiles(xs):
    x = np.asarray(xs)
    q1, q3 = np.percentile(x, [25, 75], method="lower"), np.percentile(x, [25, 75], method="higher")
    assert q1[0] - 1e-9 * (1 + abs(q1[0])) <= iqm(x) <= q3[1] + 1e-9 * (1 + abs(q3[1]))


def test_interval_covers_the_mean_of_a_known_distribution():
    rng = np.random.default_rng(0)
    hits = 0
    for k in range(40):  # 95 % intervals of the mean of 100 U(0, 1) draws: ~38 of 40 cover 0.5
        lo, hi = aggregate(rng.uniform(size=100), "mean", n_resamples=500, seed=k)[1:]
        hits += lo <= 0.5 <= hi
    assert 33 <= hits <= 40


def test_runs_are_the_resampling_unit_when_there_are_several():
    # three runs, each internally constant: only the between-run spread can widen the interval
    runs = np.array([[1.5] * 50, [2.5] * 50, [3.5] * 50])
    point, lo, hi = aggregate(runs, "mean", n_resamples=1000)
    assert point == 2.5 and lo == pytest.approx(1.5) and hi == pytest.approx(3.5)
    one = aggregate(runs[:1], "mean")
    assert tuple(one) == (1.5, 1.5, 1.5)  # one run: its episodes, here constant


def test_success_rate_and_infinite_settling_times():
    succ = np.r_[np.ones(90), np.zeros(10)]
    p, lo, hi = aggregate(succ, "mean", n_resamples=2000)
    # Clopper-Pearson's closed form: beta quantiles
    assert p == 0.9 and (lo, hi) == pytest.approx((sps.beta.ppf(0.025, 90, 11), sps.beta.ppf(0.975, 91, 10)))
    assert (lo, hi) == pytest.approx((0.8238, 0.9510), abs=1e-4)
    ts = np.r_[np.full(60, 4.9), np.full(40, np.inf)]
    p, lo, hi = aggregate(ts, "median", n_resamples=500)
    assert p == 4.9 and lo == 4.9 and (hi == math.inf or hi == 4.9)
    assert not any(map(math.isnan, aggregate(np.r_[np.full(50, 4.9), np.full(50, np.inf)], "median")))


def test_a_rate_at_one_or_zero_has_an_interval_of_nonzero_width():
    p, lo, hi = aggregate(np.ones(100), "mean")
    assert p == 1.0 and hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 100)) and lo == pytest.approx(0.9638, abs=1e-4)
    assert tuple(aggregate(np.zeros(100), "mean")) == pytest.approx((0.0, 0.0, 1 - 0.025 ** (1 / 100)))


def test_a_learned_rate_counts_the_shared_episodes_not_runs_times_episodes():
    # three runs that agree on the same 100 episodes are 100 trials, not 300
    p, lo, hi = aggregate(np.array([[1.0] * 95 + [0.0] * 5] * 3), "mean")
    assert p == pytest.approx(0.95) and (lo, hi) == pytest.approx(rate_interval(95, 100))
    assert (lo, hi) == pytest.approx((0.8872, 0.9836), abs=1e-4)
    # runs that disagree: 95 + 96 + 97 successes, a mean of 0.96 per episode, rounded outward
    runs = np.array([[1.0] * k + [0.0] * (100 - k) for k in (95, 96, 97)])
    assert tuple(aggregate(runs, "mean")) == pytest.approx((0.96, rate_interval(96, 100)[0], rate_interval(96, 100)[1]))


SIGMA = 1.0  # the log-scale spread of an episode's score: a skewed continuous score, like an error norm


def mixture_iqm(scales: np.ndarray, sigma: float = SIGMA) -> float:
    """The population IQM of an equal mixture of lognormal(log s, sigma) scores, one per run scale ``s``:
    its quartiles by root finding on the mixture's CDF, the mean between them from the lognormal's partial
    expectation E[X; X < q] = s exp(sigma^2 / 2) Phi((log q - log s - sigma^2) / sigma)."""
    mu = np.log(np.asarray(scales, dtype=float))

    def cdf(v: float) -> float:
        return float(np.mean(sps.norm.cdf((np.log(v) - mu) / sigma)))

    q1, q3 = (optimize.brentq(lambda v, p=p: cdf(v) - p, 1e-12, 1e12) for p in (0.25, 0.75))
    below = lambda q: np.exp(mu + sigma**2 / 2) * sps.norm.cdf((np.log(q) - mu - sigma**2) / sigma)  # noqa: E731
    return float(2 * np.mean(below(q3) - below(q1)))


def test_the_population_iqm_is_that_of_a_large_sample():
    rng = np.random.default_rng(3)
    scales = np.array([0.5, 1.0, 3.0])
    sample = (scales[:, None] * rng.lognormal(0, SIGMA, size=(3, 200_000))).ravel()
    assert mixture_iqm(scales) == pytest.approx(iqm(sample), rel=5e-3)
    assert mixture_iqm([1.0]) == pytest.approx(iqm(rng.lognormal(0, SIGMA, 400_000)), rel=5e-3)


TRIALS = 200  # simulated evaluations per case; a 95 % interval misses ~10 of them, 90 % is ~3.2 sigma below


def coverage(draw, n_resamples: int = 500) -> float:
    """The fraction of ``TRIALS`` evaluations whose interval holds the fresh value; ``draw(rng)`` gives
    ``(scores, statistic, fresh_value)``."""
    rng = np.random.default_rng(20240)
    hits = 0
    for k in range(TRIALS):
        scores, statistic, fresh = draw(rng)
        _, lo, hi = aggregate(scores, statistic, n_resamples=n_resamples, seed=k)
        hits += lo <= fresh <= hi
    return hits / TRIALS


@pytest.mark.parametrize("p", [1.0, 0.97])
def test_a_scripted_rate_interval_covers_the_fresh_success_probability(p):
    def draw(rng):
        return (rng.uniform(size=100) < p).astype(float), "mean", p

    assert coverage(draw) >= 0.90
    if p == 1.0:  # every episode succeeds: the interval holds 1 and is not a point
        _, lo, hi = aggregate(np.ones(100), "mean")
        assert lo < hi == 1.0


def test_a_scripted_iqm_interval_covers_the_fresh_iqm_of_a_skewed_score():
    fresh = mixture_iqm([1.0])

    def draw(rng):
        return rng.lognormal(0, SIGMA, size=100), "iqm", fresh

    assert coverage(draw) >= 0.90


#: Between-run distributions: (beta a, beta b) of a run's success probability, the log-sd of its error
#: scale. ``close``: runs that nearly agree, where resampling three runs alone gives a near-zero width.
SPREADS = {"wide": (19.0, 1.0, 0.5), "close": (390.0, 10.0, 0.05)}


def learned_row(rng: np.random.Generator, spread: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Three training runs on the *same* 100 episodes, as a task evaluates them: each run's success
    probability (beta) and error scale (lognormal) drawn from the ``spread`` between-run distribution, and each
    episode's difficulty shared by the runs (an episode hard for one run is hard for all: its uniform draw
    and its log-error are common to the three). Returns the runs' 0/1 successes, their errors and the two
    per-run parameters; each run's marginal success probability and error distribution are its own."""
    a, b, log_sd = SPREADS[spread]
    p = rng.beta(a, b, size=3)
    scale = np.exp(rng.normal(0.0, log_sd, size=3))
    hardness = rng.uniform(size=100)  # shared by the runs
    success = (hardness[None, :] < p[:, None]).astype(float)
    error = scale[:, None] * np.exp(SIGMA * rng.normal(size=100))[None, :]
    return success, error, p, scale


@pytest.mark.parametrize("spread", SPREADS)
def test_a_learned_rate_interval_covers_the_runs_fresh_success_probability(spread):
    def draw(rng):
        success, _, p, _ = learned_row(rng, spread)
        return success, "mean", float(p.mean())

    assert coverage(draw) >= 0.90


@pytest.mark.parametrize("spread", SPREADS)
def test_a_learned_iqm_interval_covers_the_runs_fresh_iqm(spread):
    def draw(rng):
        _, error, _, scale = learned_row(rng, spread)
        return error, "iqm", mixture_iqm(scale)

    assert coverage(draw) >= 0.90


def test_a_learned_interval_holds_the_episode_noise_of_each_run():
    """Runs that agree still leave episode noise: the two-level bootstrap is not the width of three points."""
    rng = np.random.default_rng(5)
    one = rng.lognormal(0, SIGMA, size=100)
    _, lo, hi = aggregate(np.stack([one, one, one]), "iqm", n_resamples=1000)
    assert lo < iqm(one) < hi and hi - lo > 0.1 * iqm(one)
