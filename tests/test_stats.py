"""IQM and bootstrap intervals (baselines.harness.stats) against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.harness.stats import aggregate, iqm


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
    runs = np.array([[1.0] * 50, [2.0] * 50, [3.0] * 50])
    point, lo, hi = aggregate(runs, "mean", n_resamples=1000)
    assert point == 2.0 and lo == pytest.approx(1.0) and hi == pytest.approx(3.0)
    one = aggregate(runs[:1], "mean")
    assert tuple(one) == (1.0, 1.0, 1.0)  # one run: its episodes, here constant


def test_success_rate_and_infinite_settling_times():
    succ = np.r_[np.ones(90), np.zeros(10)]
    p, lo, hi = aggregate(succ, "mean", n_resamples=2000)
    assert p == 0.9 and 0.82 <= lo < 0.9 < hi <= 0.96
    ts = np.r_[np.full(60, 4.9), np.full(40, np.inf)]
    p, lo, hi = aggregate(ts, "median", n_resamples=500)
    assert p == 4.9 and lo == 4.9 and (hi == math.inf or hi == 4.9)
    assert not any(map(math.isnan, aggregate(np.r_[np.full(50, 4.9), np.full(50, np.inf)], "median")))
