"""The reference policies: what a controller is measured against when it does nothing, or nothing useful.

``zero`` (v = 0, the open loop) and ``random`` (v uniform in the action box) are registered like every
protocol, so a spec names them the same way (``random:bound=5`` included), but they are
``Policy.reference``: rows a comparison has only when they are asked for, never default ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .gains import positive_gain
from .policy import Policy
from .registry import register

__all__ = ["ZeroPolicy", "RandomPolicy"]


@register("zero")
class ZeroPolicy(Policy):
    """v = 0: the open loop, what the error does with no control at all."""

    reference = True

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(obs.shape[0])


@register("random")
class RandomPolicy(Policy):
    """v_i ~ U(-bound, bound) i.i.d. per agent and step; ``bound`` = the env's action_bound, or 10 if that is inf.

    ``seed(s)`` restarts the generator. ``seed_episodes(seeds)`` (called by :func:`ptc_env.rollouts` before
    a batch) gives each episode of the batch its own generator ``default_rng(seeds[b])``, from which that
    episode's N rows are drawn: episode b of a batch sees what a single episode after ``seed(seeds[b])``
    sees."""

    reference = True

    def __init__(self, spec: Any, bound: float | None = None, seed: int = 0) -> None:
        super().__init__(spec)
        b = self.spec.action_bound if bound is None else positive_gain("bound", bound, "the half-width of the box")
        self.bound = float(b) if math.isfinite(b) else 10.0
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0; got {seed!r}")
        self.seed(int(seed))

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.rngs: list[np.random.Generator] | None = None

    def seed_episodes(self, seeds: Sequence[int]) -> None:
        self.rngs = [np.random.default_rng(int(s)) for s in seeds]

    def act(self, obs: np.ndarray) -> np.ndarray:
        M = obs.shape[0]
        if self.rngs is None:
            return self.rng.uniform(-self.bound, self.bound, M)
        B = len(self.rngs)
        if M % B:
            raise ValueError(f"{M} observation rows do not split into the {B} seeded episodes")
        return np.concatenate([g.uniform(-self.bound, self.bound, M // B) for g in self.rngs])
