"""Theorem 1: the linear TBG protocol, eq. controller_lin, for any order n.

    v_i = beta_i^{-1} (b_i u_l + sum_j a_ij v_j - K_t(t) e_i(0) + K_fr xi_{i,2:n}),
    xi_i = e_i - H(t) e_i(0)                                  (eq. tracking_error_TBG_STC)

Why the signs: the tracking error obeys xi_n' = -beta_i v_i + sum_j a_ij v_j + b_i u_l - K_t e_i(0)
(eq. tracking_error_integrator_dynamics_lin), so this v_i leaves xi_n' = -K_fr xi_{2:n}
(eq. red_errsyst_lin): a chain of n-1 integrators on xi_2..xi_n with characteristic polynomial
s^{n-1} + K_fr[n-2] s^{n-2} + ... + K_fr[0]. The paper's K_fr = [1, 2] (n = 3) gives (s + 1)^2;
for other n the default is the same rule, the coefficients of (s + 1)^{n-1}; n = 1 has no K_fr term.
xi_1 gets no feedback (it integrates xi_2), so any sampling error in it is never corrected: this
is why the error at t_f of a sampled implementation shrinks only like O(dt).

Since xi(0) = 0 and K_t(0) = 0, v_i(0) = 0 (with the buffer empty at t = 0), and for t >= t_f
H = K_t = 0 so v_i only holds the (tiny) residual: the inputs start at 0 and vanish after t_f
(the paper's remark after Theorem 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..registry import register
from ._common import TBGProtocol

__all__ = ["TBGLinear"]


@register("tbg_linear")
class TBGLinear(TBGProtocol):
    """eq. controller_lin. Gains: ``K_fr`` (length n-1, Hurwitz; default [1, 2] for n = 3)."""

    def __init__(self, spec: Any, K_fr: Sequence[float] | np.ndarray | None = None) -> None:
        super().__init__(spec, K_fr)

    def act(self, obs: np.ndarray) -> np.ndarray:
        _, _, mu, beta = self._terms(obs)
        return mu / beta
