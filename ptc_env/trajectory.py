"""The record of one rollout: what the metrics, the figures and the files are computed from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """One episode of the multi-agent system, sampled at the control period.

    Attributes:
        t: sample times, shape ``(T+1,)``; ``t[0] = 0``.
        x: follower states, shape ``(T+1, N, n)``.
        x_leader: leader state, shape ``(T+1, n)``.
        e: consensus errors e_i^f (eq. follower_error), shape ``(T+1, N, n)``.
        v: applied auxiliary inputs (after clipping), shape ``(T, N)``; ``v[k]`` acts on ``[t[k], t[k+1])``.
        rho: matched disturbance at the start of each control step, shape ``(T, N)``.
        rewards: per-agent rewards, shape ``(T, N)``.
        t_f: the prescribed time.
        dt: the control period.
        agents: agent names, length N.
        diverged: whether the episode ended on a diverging or non-finite state.
    """

    t: np.ndarray
    x: np.ndarray
    x_leader: np.ndarray
    e: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    rewards: np.ndarray
    t_f: float
    dt: float
    agents: tuple[str, ...]
    diverged: bool = False

    @property
    def n_followers(self) -> int:
        return self.x.shape[1]

    @property
    def order(self) -> int:
        return self.x.shape[2]

    @property
    def n_steps(self) -> int:
        return self.v.shape[0]
