"""Aggregate statistics of benchmark scores, as RL benchmarks report them, with intervals that hold on fresh episodes.

The point estimates follow Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS
2021, the ``rliable`` library): the interquartile mean (IQM, the mean of the middle 50 %), robust to the
few outlying episodes or runs that a mean follows and more efficient than a median; the median for
settling times; the rate for a success.

What an interval is an interval of. A row's scores ``(runs, episodes)`` are its runs (one for a scripted
policy, the training seeds for a learned method) on the task's episodes. Its 95 % interval is for the
same statistic of *the same runs on fresh episodes* (the population of episodes the task draws from):
the value a reader gets by evaluating the row's policies on other seeds. Not of a fresh training seed's
value: three seeds cannot bound the spread between seeds (a bootstrap of three runs has ten distinct
resamples), and the rows are of the trained models they name.

- A success rate (a mean of 0/1 scores) gets the exact Clopper-Pearson binomial interval of
  :func:`rate_interval`, whose trials are the episodes. Exact rather than Wilson: its coverage is at
  least nominal at every p, at p = 1 (every episode a success) included, where a bootstrap of the
  episodes is [1, 1]; Wilson's dips below nominal near 0 and 1. The runs of a learned row are evaluated
  on the *same* episodes, so their trials are not independent (runs that agree are one trial per
  episode, not three): the count is the runs' mean success per episode summed over the episodes, rounded
  outward, of as many trials as episodes. A mean of per-episode means varies no more than a binomial of
  that mean, so the interval stays conservative whatever the runs' agreement.
- An IQM, median or mean of a row with two or more runs gets a two-level percentile bootstrap: the runs
  resampled, then the episodes, one draw of episode indices shared by every drawn run (the runs share
  the episodes; resampling them per run would count a hard episode as three independent ones). Its width
  holds the episodes' noise and the spread between the runs: it covers the same runs' value and is wider
  than that needs by the between-run term. A row with one run gets
  :func:`scipy.stats.bootstrap` over its episodes (percentile intervals: they stay defined for infinite
  settling times, where BCa's jackknife is degenerate).

Infinite values (a settling time that never came, a diverged episode's error) are kept: they rank above
every finite value, so an IQM or median that reaches them is inf, which is the honest answer.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import stats as sps

__all__ = ["iqm", "median", "mean", "ScoreCI", "aggregate", "rate_interval", "STATISTICS"]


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

#: The statistics along the last axis, so that every bootstrap resample is reduced in one call.
_ALONG_AXIS: dict[Callable[[np.ndarray], float], Callable[..., np.ndarray]] = {
    iqm: lambda a, axis=-1: sps.trim_mean(a, 0.25, axis=axis),
    median: lambda a, axis=-1: np.median(a, axis=axis),
    mean: lambda a, axis=-1: np.mean(a, axis=axis),
}


class ScoreCI(tuple):
    """``(point, low, high)``: the statistic and its 95 % interval (module docstring: of what)."""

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


def rate_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a success probability from ``successes`` of ``trials``:
    nonzero width at 0 and at every trial a success, where no resampling of the trials can move."""
    ci = sps.binomtest(int(successes), int(trials)).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def _from_finite(bounds: np.ndarray) -> tuple[float, float]:
    """Interval ends computed with :data:`_BIG` standing in for inf, mapped back (a mean that took in a
    stand-in is far above any finite score)."""
    lo, hi = (math.inf if b > _BIG / 1e50 else float(b) for b in bounds)
    return lo, hi


def _two_level(
    x: np.ndarray, fn: Callable[[np.ndarray], float], n_resamples: int, confidence: float, seed: int
) -> tuple[float, float]:
    """Percentile interval of ``fn`` over resamples that draw ``x``'s runs (rows) with replacement and then
    its episodes (columns) with replacement, the same for every drawn run; all resamples at once."""
    rng = np.random.default_rng(seed)
    runs, episodes = x.shape
    finite = np.where(np.isposinf(x), _BIG, x)  # percentiles interpolate, and inf - inf is nan
    drawn = rng.integers(runs, size=(n_resamples, runs, 1))
    within = rng.integers(episodes, size=(n_resamples, 1, episodes))  # the same episodes for every run
    pooled = finite[drawn, within].reshape(n_resamples, runs * episodes)
    along = _ALONG_AXIS.get(fn)
    with np.errstate(over="ignore", invalid="ignore"):
        values = along(pooled, axis=-1) if along is not None else np.apply_along_axis(fn, -1, pooled)
        alpha = 100 * (1 - confidence) / 2
        return _from_finite(np.percentile(values, [alpha, 100 - alpha]))


def _over_episodes(
    x: np.ndarray, fn: Callable[[np.ndarray], float], n_resamples: int, confidence: float, seed: int
) -> tuple[float, float]:
    """:func:`scipy.stats.bootstrap`'s percentile interval of ``fn`` over one run's episodes."""
    finite = np.where(np.isposinf(x), _BIG, x)
    along = _ALONG_AXIS.get(fn)
    with np.errstate(over="ignore", invalid="ignore"):  # the stand-in squared in scipy's standard error
        res = sps.bootstrap(
            (finite,),
            along if along is not None else fn,
            n_resamples=n_resamples,
            confidence_level=confidence,
            method="percentile",
            vectorized=along is not None,
            random_state=np.random.default_rng(seed),
        )
    return _from_finite(np.asarray(res.confidence_interval))


def aggregate(
    scores: np.ndarray,
    statistic: str | Callable[[np.ndarray], float] = "iqm",
    *,
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> ScoreCI:
    """The statistic of all ``scores`` ``(runs, episodes)`` (a 1-D array is one run) and its interval for
    the same runs on fresh episodes (module docstring): binomial for the mean of 0/1 scores, a two-level
    bootstrap with two or more runs, a bootstrap of the episodes with one. A constant sample that is not
    a rate gets the degenerate interval [point, point]: there is no spread to resample."""
    fn = STATISTICS[statistic] if isinstance(statistic, str) else statistic
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    point = fn(x)
    if fn is mean and x.size and np.all((x == 0) | (x == 1)):
        k = x.mean(axis=0).sum()  # the runs share the episodes: one trial per episode (module docstring)
        low = rate_interval(math.floor(k + 1e-9), x.shape[1], confidence)[0]
        high = rate_interval(math.ceil(k - 1e-9), x.shape[1], confidence)[1]
        return ScoreCI(point, low, high)
    if x.size < 2 or np.all(x == x.flat[0]):
        return ScoreCI(point, point, point)
    if x.shape[0] > 1:
        return ScoreCI(point, *_two_level(x, fn, n_resamples, confidence, seed))
    return ScoreCI(point, *_over_episodes(x[0], fn, n_resamples, confidence, seed))
