"""The control grid: which sample stands for a time such as t_f. One home for the look-up.

Sample k is at t_k = k dt, computed as a product (never accumulated), and a time is represented by the
first sample at or after it, with a relative slack of ``TIME_RTOL`` so that a t_f that is a multiple of
dt in exact arithmetic is found at its own sample however dt rounds (t_f = 5, dt = 0.1: 50 dt).
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["TIME_RTOL", "time_threshold", "sample_index", "common_time"]

#: Relative slack of a time look-up on the grid.
TIME_RTOL: float = 1e-9


def time_threshold(time: float) -> float:
    """The smallest sample time that still counts as ``time``: samples t_k >= this represent it."""
    return _threshold(float(time))


@functools.lru_cache(maxsize=256)  # the reward asks for t_f's every control step
def _threshold(time: float) -> float:
    return time - TIME_RTOL * max(1.0, abs(time))


def sample_index(time: float, dt: float) -> int:
    """The first k >= 0 with k dt >= ``time_threshold(time)``: the sample of ``time`` on the grid k dt."""
    thr = time_threshold(time)
    if thr <= 0.0:
        return 0
    k = max(0, math.ceil(thr / dt))
    while k > 0 and (k - 1) * dt >= thr:  # the division may round up or down by one
        k -= 1
    while k * dt < thr:
        k += 1
    return k


def common_time(t: np.ndarray) -> float | None:
    """The time every entry of the 1-d clock ``t`` holds (environments in lockstep), or None."""
    if t.shape[0] == 1:  # one environment: the hot path of the ParallelEnv
        return float(t[0])
    if t.shape[0] <= 64:  # a Python scan is cheaper for a few entries
        row = t.tolist()
        t0 = row[0]
        return t0 if row.count(t0) == len(row) else None
    return float(t[0]) if t[0] == t[-1] and (t == t[0]).all() else None
