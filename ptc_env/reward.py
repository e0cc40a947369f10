"""The benchmark's task as a local reward: be at consensus from t_f on, with little control effort.

    r_i(k) = -dt * ( w_pre ||e_i^f||^2 [t < t_f]  +  w_post ||e_i^f|| [t >= t_f]  +  w_effort v_i(k)^2 ),

with e_i^f taken after the step (at t = t_{k+1}). The transient is free by default (w_pre = 0): the
problem statement asks only for consensus at and after t_f, and penalizing the transient error would
favour fast asymptotic protocols over ones that arrive exactly on time. From t_f on the error is
penalized through its norm, not its square, so 1e-2 and 1e-4 still differ by a factor 100. Set
w_pre > 0 to shape learning. A step that diverges earns -divergence_penalty.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .time_grid import common_time, time_threshold

__all__ = ["RewardConfig", "compute_reward", "squared_norms"]

RewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the default reward, or ``fn(e (B,N,n), v (B,N), t (B,), t_f) -> (B,N)`` to replace it."""

    w_pre: float = 0.0
    w_post: float = 10.0
    w_effort: float = 0.01
    divergence_penalty: float = 100.0
    fn: RewardFn | None = None

    def __post_init__(self) -> None:
        for name in ("w_pre", "w_post", "w_effort", "divergence_penalty"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"reward.{name} must be a finite number >= 0; got {value!r}")
        if self.fn is not None and not callable(self.fn):
            raise ValueError(f"reward.fn must be callable fn(e, v, t, t_f); got {self.fn!r}")


def compute_reward(
    cfg: RewardConfig,
    e: np.ndarray,
    v: np.ndarray,
    t: np.ndarray,
    t_f: float,
    dt: float,
    err2: np.ndarray | None = None,
) -> np.ndarray:
    """Per-agent rewards ``(B, N)`` for errors ``e`` after the step, inputs ``v`` over it, times ``t`` after it.

    ``err2`` (``(B, N)`` squared error norms) may be passed when the caller already has it."""
    if cfg.fn is not None:
        return np.asarray(cfg.fn(e, v, t, t_f), dtype=float)
    if err2 is None:
        err2 = squared_norms(e)
    # In place, in the order -dt (w e_term + w_effort v^2): every step of the hot path allocates once.
    effort = np.multiply(v, v)
    effort *= cfg.w_effort
    t0 = common_time(t.reshape(-1))
    if t0 is not None:  # one clock (one env, or a batch in lockstep): one branch instead of a masked blend
        if t0 >= time_threshold(t_f):  # t = k dt: the samples from the one of t_f on
            error = np.sqrt(err2)
            error *= cfg.w_post
        else:
            error = err2 * cfg.w_pre
    else:
        after = t >= time_threshold(t_f)
        error = np.where(after[:, None], cfg.w_post * np.sqrt(err2), cfg.w_pre * err2)
    error += effort
    error *= -dt
    return error


def squared_norms(e: np.ndarray) -> np.ndarray:
    """||e_i||^2 over the last axis, summed component by component: the same rounding for any memory
    layout (a reduction would vectorize differently on strided and contiguous views)."""
    sq = np.multiply(e, e)
    if e.shape[-1] == 1:
        return sq[..., 0]
    acc = sq[..., 0] + sq[..., 1]
    for k in range(2, e.shape[-1]):
        acc += sq[..., k]
    return acc
