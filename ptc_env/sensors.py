"""Measurement noise: what an agent reads is the true local signal plus Gaussian noise.

With ``measurement_noise = sigma > 0`` every measured channel of an agent carries i.i.d. zero-mean Gaussian
noise of standard deviation sigma, drawn anew at every sample (reset and each control step), independently
per component, agent and environment:

* the consensus error: the observed e_i is e_i^f(t_k) + sigma n_i(k) (every component of the chain);
* its initial value: the observed e_i(0) is the reset sample's noisy reading, the same numbers the first
  observed e_i carries (an agent knows its initial error only as it measured it);
* the neighbours' inputs where they are received (``comm_delay >= 1``): sum_j a_ij v_j read with noise.
  With ``comm_delay = 0`` they are exchanged inside the loop solve as exact messages and not observed.

The noise is a property of the sensors, not of the plant: the physics, the reward and the metrics use the
true errors. The draws come from a generator of each environment seeded from its episode generator at reset
(after the simulator's own draws), so seeded episodes repeat bit for bit and a batch of environments with
seeds s_b equals separate environments with those seeds. ``sigma = 0`` is the env without noise: nothing is
drawn and nothing is added.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .observations import ObservationLayout

__all__ = ["MeasurementNoise"]

# The draws are made ahead, in blocks of at most this many numbers (and 256 steps): one generator call per
# environment and block rather than per step.
_BLOCK_NUMBERS = 1 << 20


class MeasurementNoise:
    """The noise of B environments' measurements (module docstring).

    Args:
        sigma: the standard deviation, > 0.
        n_envs: B.
        n_followers: N.
        order: n, the components of e_i.
        neighbour_input: whether the received neighbour inputs are a measured channel (``comm_delay >= 1``).
    """

    def __init__(self, sigma: float, n_envs: int, n_followers: int, order: int, neighbour_input: bool) -> None:
        self.sigma = float(sigma)
        self.n_envs, self.n_followers, self.order = n_envs, n_followers, order
        self.channels = order + (1 if neighbour_input else 0)  # e's components, then the neighbour sum
        per_step = n_followers * self.channels
        chunk = int(min(256, max(1, _BLOCK_NUMBERS // (per_step * n_envs))))
        self._block = np.zeros((chunk, n_envs, n_followers, self.channels))
        self._pos = 0  # the row of the current sample
        self._rngs = [np.random.default_rng() for _ in range(n_envs)]
        self.e0 = np.zeros((n_envs, n_followers, order))  # the noisy reading of e_i(0)

    def reset(self, ids: Sequence[int] | np.ndarray, generators: Sequence[np.random.Generator], e0: np.ndarray) -> None:
        """New episodes in environments ``ids`` with their noise ``generators``; ``e0`` ``(B, N, n)`` the true e(0)."""
        for b, rng in zip(ids, generators, strict=True):
            self._rngs[b] = rng
        self._refill(ids, self._pos)
        current = self._block[self._pos]
        self.e0[ids] = e0[ids] + current[ids, :, : self.order]

    def advance(self) -> None:
        """A new sample: the next row of draws for every environment."""
        self._pos += 1
        if self._pos == self._block.shape[0]:
            self._refill(range(self.n_envs), 0)
            self._pos = 0

    def _refill(self, ids: Sequence[int] | np.ndarray, start: int) -> None:
        """Rows ``start:`` of the draw block for environments ``ids``, each from its own generator in order."""
        rows = self._block.shape[0] - start
        shape = (rows, self.n_followers, self.channels)
        for b in ids:
            self._block[start:, b] = self._rngs[b].standard_normal(shape) * self.sigma

    def apply(self, obs: np.ndarray, layout: ObservationLayout) -> np.ndarray:
        """The observations ``(B, N, d)`` as measured: the current sample's noise added to e and the received
        neighbour inputs (the reading of e(0), :attr:`e0`, is part of the observation writer's template)."""
        current = self._block[self._pos]
        n = self.order
        obs[..., layout["e"]] += current[..., :n]
        if self.channels > n and "neighbour_input" in layout:
            obs[..., layout["neighbour_input"].start] += current[..., n]
        return obs
