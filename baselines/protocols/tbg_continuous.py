"""The continuous robust TBG protocol: eq. stc_control with nu_i of eq. fixed-timeAuxCont.

    v_i  = beta_i^{-1} (mu_i + nu_i),   nu_i = u_eq,i + u_n,i,   u_n,i' = K sign(s_i),
    u_eq = sum_k c_k sig^{alpha_k}(xi_k) + b_k sig^{beta_k}(xi_k)        (sig^p(x) = |x|^p sign x),
    s_i  = xi_n' + u_eq                                                  (eq. slidsurfFTC)

Sign of u_eq (why nu = +u_eq + u_n, as printed, is the right one): xi_n' = -beta_i v_i
+ sum_j a_ij v_j + b_i u_l - K_t e_i(0) + d_i with d_i = -beta_i rho_i + sum_j a_ij rho_j
(eq. tracking_error_integrator_dynamics), so v_i = (mu_i + nu_i)/beta_i gives
xi_n' = -u_eq - u_n + d_i (without the K_fr term in mu_i). Hence s = -u_n + d_i and
s' = -K sign(s) + d_i': s reaches 0 in finite time if K > |d_i'| (the paper's condition on K), and on
s = 0, xi_n' = -u_eq(xi): the chain is closed by *negative* fractional-power feedback, whose linear
part s^3 + 15 s^2 + 66 s + 80 = (s+2)(s+5)(s+8) is Hurwitz for the paper's gains. With -u_eq the
loop would be positive feedback and diverge.

xi_n' is not observed (it contains the disturbance): it is estimated by the backward difference
(xi_n(t_k) - xi_n(t_{k-1}))/dt over the control period (0 at the first step of an episode), which
is exact for the held input in the last component of an integrator chain, and one step late.
u_n is integrated per agent by forward Euler at the control rate (u_n(0) = 0); it is policy memory,
cleared by :meth:`reset` and automatically for rows observed at t = 0.

keep_linear_feedback: whether mu_i keeps K_fr xi_{2:n} next to this nu_i (the paper does not say).
With the paper's numerics keeping it gives the smaller error at t_f on both paper graphs, with and
without the disturbance, at the same max|v|, so the default is ``True``; at coarser steps the picture
is mixed (on the undirected ring with the buffer, keeping it can diverge where dropping it does not).
The sign term makes these errors sensitive to rounding. Numbers: docs/measurements.md
(``python research/measurements.py keep_linear``).

Step size: the fractional powers alpha < 1 have unbounded slope at 0 and the gains are large (80),
so with the one-step buffer on graphs with cycles the sampled loop needs a fine step (paper_g1 is
inaccurate at dt = 1e-3 and fails at 2e-3); with instantaneous communication (comm_delay = 0) it is
well behaved at much coarser steps. Numbers: docs/measurements.md.

Defaults: n = 3, the paper's gains, c = b = (80, 66, 15), alpha = (7/16, 7/13, 7/10),
beta = (21/18, 21/19, 21/20), K = 10. n = 2 (ours, same construction one order lower):
c = b = (10, 7) (linear part (s+2)(s+5)), alpha = (7/13, 7/10), beta = (21/19, 21/20), K = 10,
verified to converge in tests/test_protocols.py. Other orders: pass c, b, alpha, beta_exp.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..gains import flag, positive_gain, real_gains
from ..registry import register
from ._common import TBGProtocol

__all__ = ["TBGContinuous", "DEFAULT_GAINS"]

# order -> (c, b, alpha, beta) for (xi_1, ..., xi_n)
DEFAULT_GAINS: dict[int, tuple[tuple[float, ...], ...]] = {
    3: ((80.0, 66.0, 15.0), (80.0, 66.0, 15.0), (7 / 16, 7 / 13, 7 / 10), (21 / 18, 21 / 19, 21 / 20)),
    2: ((10.0, 7.0), (10.0, 7.0), (7 / 13, 7 / 10), (21 / 19, 21 / 20)),
}


def _positive(name: str, value: Any, n: int) -> np.ndarray:
    arr = real_gains(name, value)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have length n = {n} (one entry per xi_1..xi_n); got {np.size(value)}: {value!r}")
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"{name} must be finite and > 0; got {arr.tolist()}")
    return arr


@register("tbg_continuous")
class TBGContinuous(TBGProtocol):
    """eq. fixed-timeAuxCont. Gains: ``c``, ``b``, ``alpha``, ``beta_exp`` (length n each; ``beta_exp``
    are the paper's exponents beta_j, renamed because beta_i is the in-degree), ``K`` > 0,
    ``K_fr`` and ``keep_linear_feedback``."""

    def __init__(
        self,
        spec: Any,
        c: Sequence[float] | None = None,
        b: Sequence[float] | None = None,
        alpha: Sequence[float] | None = None,
        beta_exp: Sequence[float] | None = None,
        K: float = 10.0,
        K_fr: Sequence[float] | np.ndarray | None = None,
        keep_linear_feedback: bool = True,
    ) -> None:
        super().__init__(spec, K_fr)
        n = self.n
        given = [g is not None for g in (c, b, alpha, beta_exp)]
        if not all(given):
            if n not in DEFAULT_GAINS:
                raise ValueError(
                    f"tbg_continuous has default gains only for n in {sorted(DEFAULT_GAINS)}; for n = {n} pass "
                    "c, b, alpha and beta_exp (length n each, e.g. from Mishra et al.'s homogeneity rule)"
                )
            dc, db, da, dbeta = DEFAULT_GAINS[n]
            c, b = (dc if c is None else c), (db if b is None else b)
            alpha, beta_exp = (da if alpha is None else alpha), (dbeta if beta_exp is None else beta_exp)
        self.c, self.b = _positive("c", c, n), _positive("b", b, n)
        self.alpha, self.beta_exp = _positive("alpha", alpha, n), _positive("beta_exp", beta_exp, n)
        self.K = positive_gain("K", K, "du_n/dt = K sign(s)")
        self.keep_linear_feedback = flag("keep_linear_feedback", keep_linear_feedback)
        self.dt = float(self.spec.dt)
        self._u_n = np.zeros(0)
        self._xi_prev = np.zeros(0)
        self._has_prev = np.zeros(0, dtype=bool)

    def reset(self, rows: np.ndarray | None = None) -> None:
        if rows is None:
            self._u_n = np.zeros(0)
            self._xi_prev = np.zeros(0)
            self._has_prev = np.zeros(0, dtype=bool)
            return
        rows = np.asarray(rows, dtype=int)
        rows = rows[rows < self._u_n.shape[0]]
        self._u_n[rows] = 0.0
        self._has_prev[rows] = False

    def u_eq(self, xi: np.ndarray) -> np.ndarray:
        """sum_k c_k sig^{alpha_k}(xi_k) + b_k sig^{beta_k}(xi_k), ``xi`` ``(..., n)`` -> ``(...)``."""
        a = np.abs(xi)
        return (np.sign(xi) * (self.c * a**self.alpha + self.b * a**self.beta_exp)).sum(axis=-1)

    @staticmethod
    def surface(dxi_n: np.ndarray, u_eq: np.ndarray) -> np.ndarray:
        """s_i = xi_n' + u_eq,i (eq. slidsurfFTC)."""
        return dxi_n + u_eq

    def act(self, obs: np.ndarray) -> np.ndarray:
        M = obs.shape[0]
        if self._u_n.shape[0] != M:
            self._u_n = np.zeros(M)
            self._xi_prev = np.zeros(M)
            self._has_prev = np.zeros(M, dtype=bool)
        fresh = obs[:, self._t] <= 0.0
        if fresh.any():
            self.reset(np.flatnonzero(fresh))
        _, xi, mu, beta = self._terms(obs, linear_feedback=self.keep_linear_feedback)
        xi_n = xi[:, -1]
        dxi_n = np.where(self._has_prev, (xi_n - self._xi_prev) / self.dt, 0.0)
        u_eq = self.u_eq(xi)
        s = self.surface(dxi_n, u_eq)
        v = (mu + u_eq + self._u_n) / beta
        self._u_n = self._u_n + self.dt * self.K * np.sign(s)
        self._xi_prev = xi_n
        self._has_prev = np.ones(M, dtype=bool)
        return v
