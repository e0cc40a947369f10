"""Aggregate statistics of benchmark scores, as RL benchmarks report them.

The practice of Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021, the
``rliable`` library): the interquartile mean (IQM, the mean of the middle 50 %) as the point estimate,
robust to the few outlying episodes or runs that a mean follows and more efficient than a median, and
95 % bootstrap confidence intervals whose resampling unit is the independent one. For a learned method
that is the training run (episodes of one run are not independent of its seed), so its scores
``(runs, episodes)`` are resampled by run; a scripted policy has one "run" and its episodes are resampled.
The bootstrap is :func:`scipy.stats.bootstrap` (percentile intervals: they stay defined for the 0/1
scores of a success rate and for infinite settling times, where BCa's jackknife is degenerate).

Infinite values (a settling time that never came, a diverged episode's error) are kept: they rank above
every finite value, so an IQM or median that reaches them is inf, which is the honest answer.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import stats as sps

__all__ = ["iqm", "median", "mean", "ScoreCI", "aggregate", "STATISTICS"]


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the values between the 25th and 75th percentiles (scipy's
    ``trim_mean(x, 0.25)``); inf when the middle half holds an inf."""
    x = np.asarray(x, dtype=float).ravel()
    return float(sps.trim_mean(x, 0.25)) if x.size else float("nan")


def median(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float).ravel()
    return float(np.median(x)) if x.size else float("nan")


def mean(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float).ravel()
    return float(np.mean(x)) if x.size else float("nan")


_BIG = 1e300

STATISTICS: dict[str, Callable[[np.ndarray], float]] = {"iqm": iqm, "median": median, "mean": mean}


class ScoreCI(tuple):
    """``(point, low, high)``: the statistic and its 95 % bootstrap interval."""

    __slots__ = ()

    def __new__(cls, point: float, low: float, high: float) -> ScoreCI:
        return super().__new__(cls, (float(point), float(low), float(high)))

    @property
    def point(self) -> float:
        return self[0]

    @property
    def low(self) -> float:
        return self[1]

    @property
    def high(self) -> float:
        return self[2]

    def format(self, fmt: str = ".3g") -> str:
        return f"{format(self.point, fmt)} [{format(self.low, fmt)}, {format(self.high, fmt)}]"


def aggregate(
    scores: np.ndarray,
    statistic: str | Callable[[np.ndarray], float] = "iqm",
    *,
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> ScoreCI:
    """The statistic of all ``scores`` ``(runs, episodes)`` (a 1-D array is one run) and its bootstrap CI.

    With two or more runs the runs are resampled (each resample pools the episodes of the drawn runs);
    with one run, its episodes are. A constant sample gets the degenerate interval [point, point].
    """
    fn = STATISTICS[statistic] if isinstance(statistic, str) else statistic
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    point = fn(x)
    units = x if x.shape[0] > 1 else x.T  # rows are the resampling units
    if units.shape[0] < 2 or np.all(x == x.flat[0]):
        return ScoreCI(point, point, point)

    # percentiles interpolate, and inf - inf is nan: resample with a finite stand-in for inf, map it back
    finite = np.where(np.isposinf(units), _BIG, units)

    def stat(idx: np.ndarray) -> float:
        return fn(finite[idx.astype(int)])

    with np.errstate(over="ignore", invalid="ignore"):  # the stand-in squared in scipy's standard error
        res = sps.bootstrap(
            (np.arange(units.shape[0]),),
            stat,
            n_resamples=n_resamples,
            confidence_level=confidence,
            method="percentile",
            vectorized=False,
            random_state=np.random.default_rng(seed),
        )
    lo, hi = (math.inf if b > _BIG / 1e50 else float(b) for b in res.confidence_interval)
    return ScoreCI(point, lo, hi)
