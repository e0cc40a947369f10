"""Theorem 2: the robust (sliding-mode) TBG protocol, eq. stc_control.

    v_i = beta_i^{-1} (mu_i + nu_i),   mu_i = the linear protocol's numerator (eq. controller_lin),
    nu_i = k1 sign(s_i),               s_i = K_fr xi_{i,1:n-1} + xi_{in}   (eq. sliding_surface)

Why the signs: s_i' = K_fr xi_{2:n} + xi_n' and xi_n' = -beta_i v_i + sum_j a_ij v_j + b_i u_l
- K_t e_i(0) - beta_i rho_i + sum_j a_ij rho_j (eq. tracking_error_integrator_dynamics); with
v_i = (mu_i + nu_i)/beta_i this is s_i' = -k1 sign(s_i) - beta_i rho_i + sum_j a_ij rho_j, so nu_i
enters with a plus sign and s_i = 0 is invariant when k1 >= beta_i|rho_i| - sum_j a_ij|rho_j|
(eq. gainCondition). On s = 0, xi_{n-1}' = -K_fr xi_{1:n-1} (eq. red_errsyst): K_fr must make
s^{n-1} + K_fr[n-2] s^{n-2} + ... + K_fr[0] Hurwitz, checked at construction. For n = 1, s_i = xi_1.

Sampled at dt, the sign term chatters: s stays in a band of width ~ k1 dt, and with the one-step
buffer the neighbours' chattering inputs re-enter through sum_j a_ij v_j. So the error at t_f is of
order dt rather than 0, but it barely changes under the disturbance (where the linear protocol's does),
at a larger max|v| than the linear protocol's; the chattering does not stop at t_f, and most of the
error is the buffer (it drops several-fold with comm_delay = 0). Numbers: docs/measurements.md
(``python research/measurements.py paper``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..gains import positive_gain
from ..registry import register
from ._common import TBGProtocol

__all__ = ["TBGRobust"]


@register("tbg_robust")
class TBGRobust(TBGProtocol):
    """eq. stc_control. Gains: ``k1`` > 0 (default 2.5, the paper's) and ``K_fr`` (default [1, 2] for n = 3)."""

    def __init__(self, spec: Any, k1: float = 2.5, K_fr: Sequence[float] | np.ndarray | None = None) -> None:
        super().__init__(spec, K_fr)
        self.k1 = positive_gain("k1", k1, "eq. gainCondition")

    def surface(self, xi: np.ndarray) -> np.ndarray:
        """s_i = K_fr xi_{i,1:n-1} + xi_{in} (eq. sliding_surface), ``xi`` ``(..., n)`` -> ``(...)``."""
        return xi[..., :-1] @ self.K_fr + xi[..., -1]

    def act(self, obs: np.ndarray) -> np.ndarray:
        _, xi, mu, beta = self._terms(obs)
        return (mu + self.k1 * np.sign(self.surface(xi))) / beta
