"""Pieces shared by the TBG protocols: gain checks and the tracking error xi.

Every TBG protocol needs, per control step, H(t) and K_t(t) (eq. defH, Theorem 1), evaluated by
:class:`ptc_env.tbg.TBG`, and the tracking error xi_i = e_i - H(t) e_i(0) (eq. tracking_error_TBG_STC).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ptc_env.tbg import TBG, tracking_terms

from ..gains import binomial_chain_gains, real_gains
from ..policy import Policy

__all__ = [
    "binomial_chain_gains",
    "check_chain_gains",
    "TBGProtocol",
]


def check_chain_gains(name: str, K: Any, length: int, *, what: str) -> np.ndarray:
    """Validate the gains of a chain of ``length`` integrators closed by feedback ``-K z``.

    The closed loop z' = (companion matrix) z has the characteristic polynomial
    s^m + K[m-1] s^{m-1} + ... + K[0] (m = length); it must be Hurwitz, else the chain diverges.
    """
    arr = real_gains(name, K)
    if arr.shape != (length,):
        raise ValueError(f"{name} must have length {length} ({what}); got {np.size(K)} value(s): {K!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; got {K!r}")
    if length:
        roots = np.roots(np.concatenate([[1.0], arr[::-1]]))
        if not np.all(roots.real < 0):
            raise ValueError(
                f"{name}={arr.tolist()} is not Hurwitz: s^{length} + ... has roots {np.round(roots, 4).tolist()} "
                f"({what}); choose gains with all roots in the open left half-plane, e.g. "
                f"{binomial_chain_gains(length).tolist()}"
            )
    return arr


class TBGProtocol(Policy):
    """Base of the TBG protocols: K_fr, the TBG table, and the per-step terms of eq. controller_lin.

    ``_terms(obs)`` returns ``(e, xi, mu)`` where ``mu`` is the linear part of eq. stc_control,
    mu_i = b_i u_l + sum_j a_ij v_j - K_t(t) e_i(0) + K_fr xi_{i,2:n}, with K_fr entering with a
    plus sign: substituted in eq. tracking_error_integrator_dynamics_lin it gives
    xi_n' = -K_fr xi_{2:n} (eq. red_errsyst_lin).
    """

    required_fields = ("e", "e0", "t", "neighbour_input", "leader_feedforward", "beta")

    def __init__(self, spec: Any, K_fr: Sequence[float] | np.ndarray | None = None) -> None:
        super().__init__(spec)
        n = self.n
        if K_fr is None:
            K_fr = self.default_K_fr(n)
        self.K_fr = check_chain_gains(
            "K_fr",
            K_fr,
            n - 1,
            what=f"one gain per xi_2..xi_n of the order-{n} chain; the reduced error system "
            "is a chain of n-1 integrators",
        )
        self.tbg = TBG(n, self.spec.t_f, dt=self.spec.dt)
        sl = self.spec.slices
        self._e, self._e0 = sl["e"], sl["e0"]
        self._t = sl["t"].start
        self._nbr, self._ff, self._beta = sl["neighbour_input"].start, sl["leader_feedforward"].start, sl["beta"].start

    @staticmethod
    def default_K_fr(n: int) -> np.ndarray:
        """The paper's K_fr = [1, 2] for n = 3, else the coefficients of (s + 1)^{n-1} (same rule)."""
        return binomial_chain_gains(n - 1)

    def _terms(self, obs: np.ndarray, linear_feedback: bool = True) -> tuple[np.ndarray, ...]:
        """``(e, xi, mu, beta)`` of every row (``linear_feedback=False`` drops K_fr xi_{2:n} from mu)."""
        e, e0 = obs[:, self._e], obs[:, self._e0]
        xi, K_t_e0 = tracking_terms(self.tbg.derivatives(obs[:, self._t]), e, e0)
        mu = obs[:, self._ff] + obs[:, self._nbr] - K_t_e0
        if self.n > 1 and linear_feedback:
            mu = mu + xi[:, 1:] @ self.K_fr
        return e, xi, mu, obs[:, self._beta]
