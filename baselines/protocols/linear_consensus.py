"""Asymptotic linear consensus: the protocol a practitioner would try first. No prescribed time.

    v_i = beta_i^{-1} (b_i u_l + sum_j a_ij v_j + K e_i^f)

Derivation: the local error obeys e_i' = A e_i + B(-beta_i v_i + sum_j a_ij v_j + b_i u_l)
(eq. dot_follower_error_lin); the bracket becomes -K e_i, so e_i' = (A - B K) e_i with
A - B K in companion form, characteristic polynomial s^n + K[n-1] s^{n-1} + ... + K[0]. The gain
enters v_i with a plus sign because e_i^f points from agent i towards its neighbours/leader
(eq. follower_error). Default: all poles at -2, i.e. K = coefficients of (s + 2)^n; n = 3 gives
K = [8, 12, 6]. The error decays like t^{n-1} e^{-2 t}: it never reaches 0 at any finite time, and
the input peaks at t = 0 (v_i(0) = K e_i(0)/beta_i), the two things the TBG protocols avoid.
The cancellation of the neighbours' inputs is exact only with instantaneous communication; with the
paper's one-step buffer the mismatch sum_j a_ij (v_j(k) - v_j(k-1)) is O(dt).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..gains import positive_gain
from ..policy import Policy
from ..registry import register
from ._common import binomial_chain_gains, check_chain_gains

__all__ = ["LinearConsensus"]


@register("linear_consensus")
class LinearConsensus(Policy):
    """Gains: ``K`` (length n, Hurwitz) or ``pole`` (> 0: all closed-loop poles at -pole; default 2)."""

    required_fields = ("e", "neighbour_input", "leader_feedforward", "beta")

    def __init__(self, spec: Any, K: Sequence[float] | np.ndarray | None = None, pole: float = 2.0) -> None:
        super().__init__(spec)
        pole = positive_gain("pole", pole, "closed-loop poles at -pole")
        if K is None:
            K = binomial_chain_gains(self.n, pole)
        self.K = check_chain_gains("K", K, self.n, what=f"one gain per error component e_1..e_{self.n}")
        sl = self.spec.slices
        self._e = sl["e"]
        self._nbr, self._ff, self._beta = sl["neighbour_input"].start, sl["leader_feedforward"].start, sl["beta"].start

    def act(self, obs: np.ndarray) -> np.ndarray:
        return (obs[:, self._ff] + obs[:, self._nbr] + obs[:, self._e] @ self.K) / obs[:, self._beta]
