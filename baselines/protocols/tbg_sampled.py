"""A sampled-data TBG protocol: the TBG reference tracked on the exact discrete error dynamics.

Over one control period h = dt with the input held (zero-order hold), the local error of an
integrator chain obeys exactly e_i(k+1) = Phi e_i(k) + Gamma w_i(k) (:func:`ptc_env.chain.zoh`),
with the virtual input w_i = -beta_i v_i + sum_j a_ij v_j + b_i u_l (eq. dot_follower_error_lin).
The continuous protocols of Theorems 1-2 ignore this, so their error at t_f is O(dt) (xi_1 has no
feedback). Here each agent plans w_i for the sampled chain instead:

    minimize  sum_{m=k}^{K_f-1} (w(m) - w*(m))^2   subject to   e(K_f) = 0,

where K_f is the sample of t_f (the first k with k dt >= t_f, as :func:`ptc_env.metrics.index_at`
reads it) and w*(m) = K̄_m e_i(0), K̄_m = (H_{n-1,:}(t_{m+1}) - H_{n-1,:}(t_m))/h, is the TBG
reference input averaged over the period (exact for the last component of H(t) e0, eq. formula_BKt).
So w stays as close as possible to the TBG reference in the least-squares sense while landing
exactly on 0 at t_f. It is re-planned at every step (receding horizon), which makes it a feedback
on the current e_i(k); by the principle of optimality the nominal closed loop applies the same
inputs as the open-loop plan. With R = K_f - k steps to go, G_R = [Phi^{R-1} Gamma ... Gamma] and
W_R = G_R G_R^T, the first input is

    w(k) = w*(k) - (Phi^{R-1} Gamma)^T W_R^{-1} (Phi^R e(k) + F_k e_i(0)),  F_k = sum_m Phi^{K_f-1-m} Gamma K̄_m,

i.e. w(k) = P_k e_i(0) - M_k e_i(k) with row tables P, M precomputed at construction (W_R is
Jacobi-scaled before solving: its entries span many decades at fine dt; for R < n the pseudo-inverse
of G_R is used). After t_f, w = -K_fr e_{2:n} (what the linear protocol does there). The action is
v_i = (b_i u_l + sum_j a_ij v_j - w_i)/beta_i, which realizes exactly this w_i when communication is
instantaneous (``comm_delay=0``); with the paper's buffer the mismatch sum_j a_ij (v_j(k) - v_j(k-1))
remains, and under Euler integration the model (Phi, Gamma) is wrong unless ``discretization="euler"``
(Phi = I + h A, Gamma = h B) is chosen to match it. The plan needs the control period
(``spec.dt``, public) and the clock; it is distributed like Theorem 1 (row i uses only row i).

In its design case (exact integrator, ``comm_delay=0``) the error at t_f is at the floating-point
floor at every dt; the buffer and a mismatched model leave an error that shrinks with dt. The numbers
per case are in docs/measurements.md (``python research/measurements.py sampled``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ptc_env.chain import chain_matrices, zoh
from ptc_env.tbg import TBG
from ptc_env.time_grid import sample_index

from ..registry import register
from ._common import TBGProtocol

__all__ = ["TBGSampled", "PlanTables", "plan_tables", "sampled_plan", "step_model", "first_input_rows"]


class PlanTables(NamedTuple):
    """The pieces of the sampled plan (module docstring), shared with the protocols built on it.

    ``Phi``, ``Gamma``: the one-step model; ``K_f``: the sample of t_f; ``Kbar`` ``(K_f, n)``: the
    period-averaged TBG reference rows; ``L`` ``(K_f, n)``: L[k], the first row of G_R^+ (R = K_f - k);
    ``powers`` ``(K_f + 1, n, n)``: Phi^R; ``F`` ``(K_f, n, n)``: F_k.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    K_f: int
    Kbar: np.ndarray
    L: np.ndarray
    powers: np.ndarray
    F: np.ndarray


def step_model(order: int, h: float, discretization: str = "zoh", substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of one control period: the exact zero-order hold, or ``substeps`` forward-Euler steps
    of h / substeps each (one step: Phi = I + h A, Gamma = h B)."""
    n = int(order)
    if discretization == "zoh":
        return zoh(n, h)
    if discretization == "euler":
        A, B = chain_matrices(n)
        if substeps == 1:
            return np.eye(n) + h * A, h * B
        step = np.eye(n) + (h / substeps) * A
        Phi, Gamma = np.eye(n), np.zeros(n)
        for _ in range(int(substeps)):
            Phi, Gamma = step @ Phi, step @ Gamma + (h / substeps) * B
        return Phi, Gamma
    raise ValueError(f"discretization must be 'zoh' or 'euler'; got {discretization!r}")


def first_input_rows(g: np.ndarray, W: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rows L with L[k] = first row of G_R^+ for R = ``R[k]``: the least-norm input sequence that moves
    the state by x in R steps starts with L[k] x. ``g[m] = Phi^m Gamma``, ``W[R-1] = G_R G_R^T``.

    For R >= n, G_R^+ = G_R^T W_R^{-1} and W_R is Jacobi-scaled before the solve (its entries span many
    decades at fine dt); for R < n the pseudo-inverse of G_R is used."""
    n = g.shape[1]
    L = np.empty((R.shape[0], n))
    big = R >= n
    if big.any():
        Wr, gr = W[R[big] - 1], g[R[big] - 1]
        d = 1.0 / np.sqrt(np.einsum("rii->ri", Wr))
        Ws = Wr * d[:, :, None] * d[:, None, :]
        L[big] = np.linalg.solve(Ws, (gr * d)[:, :, None])[:, :, 0] * d
    for k in np.flatnonzero(~big):
        G = g[: R[k]][::-1].T  # n x R: columns Phi^{R-1} Gamma ... Gamma
        L[k] = np.linalg.pinv(G)[0]
    return L


def window_plan(Phi: np.ndarray, Gamma: np.ndarray, R: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-norm plan over a fixed window of R periods: ``(L (1, n), g (R, n), powers (R + 1, n, n))``
    with L the first row of G_R^+ (:func:`first_input_rows`), ``g[m] = Phi^m Gamma`` and ``powers[m] = Phi^m``."""
    n = Gamma.shape[0]
    g = np.empty((R, n))
    g[0] = Gamma
    for m in range(1, R):
        g[m] = Phi @ g[m - 1]
    powers = np.empty((R + 1, n, n))
    powers[0] = np.eye(n)
    for m in range(1, R + 1):
        powers[m] = Phi @ powers[m - 1]
    W = np.cumsum(g[:, :, None] * g[:, None, :], axis=0)
    return first_input_rows(g, W, np.array([R])), g, powers


def plan_tables(order: int, t_f: float, h: float, discretization: str = "zoh", substeps: int = 1) -> PlanTables:
    """The sampled plan's tables (module docstring) for chains of ``order`` at control period ``h``
    (``substeps``: Euler steps per period of the ``"euler"`` model)."""
    n = int(order)
    Phi, Gamma = step_model(n, h, discretization, substeps)
    K_f = sample_index(t_f, h)
    tbg = TBG(n, t_f)
    last = tbg.derivatives(np.arange(K_f + 1) * h)[:, n - 1, :]  # H_{n-1,:}(t_m), m = 0..K_f
    Kbar = np.diff(last, axis=0) / h  # (K_f, n)

    g = np.empty((K_f, n))  # g[m] = Phi^m Gamma
    Pw = np.empty((K_f + 1, n, n))  # Pw[R] = Phi^R
    g[0], Pw[0] = Gamma, np.eye(n)
    for m in range(1, K_f):
        g[m] = Phi @ g[m - 1]
    for R in range(1, K_f + 1):
        Pw[R] = Phi @ Pw[R - 1]
    W = np.cumsum(g[:, :, None] * g[:, None, :], axis=0)  # W[R-1] = W_R
    outer = g[::-1, :, None] * Kbar[:, None, :]  # outer[m] = Phi^{K_f-1-m} Gamma Kbar_m
    F = np.cumsum(outer[::-1], axis=0)[::-1]  # F[k] = sum_{m >= k} outer[m]
    L = first_input_rows(g, W, K_f - np.arange(K_f))  # L[k] = first row of G_R^+, R = K_f - k
    return PlanTables(Phi, Gamma, K_f, Kbar, L, Pw, F)


def sampled_plan(order: int, t_f: float, h: float, discretization: str = "zoh") -> tuple[np.ndarray, np.ndarray, int]:
    """Row tables ``(P, M, K_f)``: w(k) = P[k] . e(0) - M[k] . e(k) for k < K_f (see the module docstring)."""
    tab = plan_tables(order, t_f, h, discretization)
    K_f, L, F = tab.K_f, tab.L, tab.F
    R = K_f - np.arange(K_f)
    Mrow = np.einsum("ki,kij->kj", L, tab.powers[R])
    Prow = tab.Kbar - np.einsum("ki,kij->kj", L, F)
    return Prow, Mrow, K_f


@register("tbg_sampled")
class TBGSampled(TBGProtocol):
    """Sampled-data TBG tracking (see the module docstring). Gains: ``K_fr`` (used after t_f) and
    ``discretization`` (``"zoh"``: the exact model, default; ``"euler"``: matches an Euler-integrated env)."""

    def __init__(
        self, spec: Any, K_fr: Sequence[float] | np.ndarray | None = None, discretization: str = "zoh"
    ) -> None:
        super().__init__(spec, K_fr)
        self.discretization = discretization
        self.h = float(self.spec.dt)
        self.P, self.M, self.K_f = sampled_plan(self.n, self.spec.t_f, self.h, discretization)

    def virtual_input(self, obs: np.ndarray) -> np.ndarray:
        """w_i(k) for every row, ``(M,)``."""
        e, e0 = obs[:, self._e], obs[:, self._e0]
        k = np.rint(obs[:, self._t] / self.h).astype(np.int64)
        before = k < self.K_f
        kk = np.minimum(np.maximum(k, 0), self.K_f - 1)  # np.clip is slower on small int arrays
        w_plan = np.einsum("mk,mk->m", self.P[kk], e0) - np.einsum("mk,mk->m", self.M[kk], e)
        w_after = -(e[:, 1:] @ self.K_fr) if self.n > 1 else np.zeros(obs.shape[0])
        return np.where(before, w_plan, w_after)

    def act(self, obs: np.ndarray) -> np.ndarray:
        w = self.virtual_input(obs)
        return (obs[:, self._ff] + obs[:, self._nbr] - w) / obs[:, self._beta]
