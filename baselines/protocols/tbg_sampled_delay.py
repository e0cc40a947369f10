"""A delay-aware sampled TBG protocol: ``tbg_sampled_robust`` with the neighbours' inputs predicted on the TBG basis.

Through a buffer of D >= 1 control periods (``comm_delay``) agent i acts before it knows what its
neighbours apply: its chain input over [t_k, t_k+1) is w_i = -beta_i v_i + s_i(k) + b_i u_l with
s_i(k) = sum_j a_ij v_j(k), and it observes s_i(k - D) only. ``tbg_sampled`` uses s_i(k - D) for
s_i(k), an error of order D dt ds/dt per period (large in the TBG's final phase, where the inputs
fall fast), which the last periods before t_f can no longer correct.

Extrapolating s_i from its own past does not work on a graph with a directed cycle: the predictions
feed back through the neighbours' inputs, and the network loop v(k) = beta^{-1} A F(z) v(k) is
unstable as soon as the predictor F has a phase lead (docs/sampled_robust.md).

The TBG gives a better model than extrapolation. Without mismatch every agent applies the period-
averaged TBG input w_j(k) = Kbar_k e_j(0) (``tbg_sampled``'s reference), so v = (L + M)^{-1}(b u_l - w)
and, for a constant leader, every neighbour-input sum is a combination of the n known sequences
Kbar_k[c]:

    s_i(k) = Kbar_k . gamma_i,   gamma_i = - sum_j a_ij [(L + M)^{-1} E(0)]_j   (unknown, constant).

Agent i fits gamma_i by least squares to the sums it receives (s_i(m) = nbr_i(m + D), paired with
Kbar_m), with an exponential ``memory`` and only once the fit is determined (early in an episode the n
basis sequences are nearly collinear). The rest is ``tbg_sampled_robust`` unchanged: the action is
v_i = (b_i u_l - u_i)/beta_i, so the neighbours' inputs are part of delta_i, and the residual gives
their last value s_i(k-1) (plus the disturbance's average) one period after it was applied, whatever
D is. The basis adds the change the TBG predicts for the coming period, (Kbar_k - Kbar_{k-1}) . gamma^_i
(:meth:`TBGSampledDelay.known_change`), to that held value. A single received value moves gamma^ by
about the reciprocal of the samples so far, so the prediction adds almost no gain to the network loop.
What the basis misses (the plan's corrections, a disturbance's cancellation by the neighbours, a
moving leader) is held from the last period, as in ``tbg_sampled_robust``. The input-gain adaptation
is off by default: the neighbours' inputs change with the agent's own and would be read as a gain.

The delay D is a public constant of the network (the spec's ``comm_delay``, which an env or a VecEnv
fills in; 1 where the spec does not know it; or the ``comm_delay`` gain). Local information only: the
agent's own row (with ``neighbour_input``), its past actions, and dt, t_f, n, D.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ptc_env.validation import check_int

from ..gains import flag, real_gains
from ..registry import register
from .tbg_sampled import window_plan
from .tbg_sampled_robust import TBGSampledRobust, disturbance_gains

__all__ = ["TBGSampledDelay", "MIN_HORIZON"]

#: The fewest periods the plan is solved over (default of ``min_horizon``; see the class docstring).
MIN_HORIZON = 40


@register("tbg_sampled_delay")
class TBGSampledDelay(TBGSampledRobust):
    """``tbg_sampled_robust`` through a D-period buffer with the TBG-basis prediction of the neighbours'
    inputs (module docstring). Gains: ``comm_delay`` (D; default: the spec's, else 1), ``basis``
    (False: predict s_i(k) by the last received value, as ``tbg_sampled``), ``max_condition`` (the fit
    is used once its condition number is below this), ``memory`` (its exponential memory [s]; default
    0.2 t_f), ``min_horizon`` (the fewest periods the plan is solved over; default 40, at most K_f) and
    every gain of ``tbg_sampled_robust`` (``gain_adaptation`` defaults to False, as there through a buffer,
    and ``onset`` to 0: through a buffer the residual holds the neighbours' unpredicted inputs, a loop that
    a late cancellation lets grow; measured in docs/sampled_robust.md).

    Why a minimum horizon: the plan's end-game gains grow like R^-n as the R periods to go shrink, and
    through a buffer every correction reaches the neighbours one period late, as an input they did not
    predict; with few periods left that delayed network loop is unstable. In the last ``min_horizon``
    periods the terminal time therefore slides past t_f (the reference is 0 there): e(t_f) = 0 is then met
    only as the plan converges, not exactly, which through a buffer no protocol achieves anyway.
    ``min_horizon=n`` restores ``tbg_sampled``'s end-game (better at some steps, unstable at others; docs).
    The best value depends on the control period and the graph: tune it on episodes of the task at hand
    (``research/delay_horizon.py``; the headline's delay tasks show the tuned protocol beside the default).
    """

    required_fields = ("e", "e0", "t", "neighbour_input", "leader_feedforward", "beta")

    def __init__(
        self,
        spec: Any,
        comm_delay: int | None = None,
        basis: bool = True,
        max_condition: float = 1e6,
        memory: float | None = None,
        min_horizon: int | None = None,
        gain_adaptation: bool = False,
        onset: float = 0.0,
        **gains: Any,
    ) -> None:
        super().__init__(spec, gain_adaptation=gain_adaptation, onset=onset, **gains)
        if comm_delay is None:
            comm_delay = 1 if self.spec.comm_delay is None else self.spec.comm_delay
        self.comm_delay = check_int("comm_delay", comm_delay, 0, 10_000)
        self.basis = flag("basis", basis)
        self.max_condition = _above("max_condition", max_condition, 1.0, "a condition number")
        self.memory = 0.2 * self.spec.t_f if memory is None else _above("memory", memory, 0.0, "a time [s]; inf: none")
        self._forget = float(np.exp(-self.h / self.memory)) if self.memory < np.inf else 1.0
        self._nbr = self.spec.slices["neighbour_input"].start
        # Kbar_k at row k + 1, with zero rows before (k < 0: nothing received) and after (from t_f on the
        # reference input is 0); and its differences Kbar_k - Kbar_{k-1} at row k + 1, zero outside.
        zero = np.zeros((1, self.n))
        self._Kb = np.vstack([zero, self.Kbar, zero])
        self._dKb = np.vstack([zero, self._Kb[1:] - self._Kb[:-1], zero])
        if min_horizon is None:
            min_horizon = min(MIN_HORIZON, self.K_f)
        self.min_horizon = check_int("min_horizon", min_horizon, 1, self.K_f)
        if self.min_horizon > 1:
            self._soften_end()

    def _soften_end(self) -> None:
        """Never plan over fewer than ``min_horizon`` periods: in the last ones the terminal time slides past
        t_f (the reference is 0 there), so the end-game gains stay those of a ``min_horizon``-period plan."""
        n, K_f, R = self.n, self.K_f, self.min_horizon
        L, g, powers = window_plan(self.Phi, self.Gamma, R)
        ks = np.arange(max(K_f - R, 0), K_f)
        Kb = np.vstack([self.Kbar, np.zeros((R, n))])
        F = np.zeros((ks.size, n, n))
        for j in range(R):  # F'_k = sum_j Phi^{R-1-j} Gamma Kbar_{k+j}
            F += g[R - 1 - j][None, :, None] * Kb[ks + j][:, None, :]
        self.M[ks] = (L @ powers[R])[0]
        self.P[ks] = self.Kbar[ks] - np.einsum("i,kij->kj", L[0], F)
        Lam = disturbance_gains(L, powers, np.array([R]), self.preview, self.tail)[0]
        self.G_plan[ks] = np.einsum("li,clid->cd", Lam, self._Q)
        if n > 1:
            self.lam_plan[ks] = self.h * self.h * Lam[:, max(n - 2, 0)].sum()

    def _alloc(self, rows: int) -> None:
        super()._alloc(rows)
        self._bn = np.zeros((rows, self.n, self.n))  # sum Kbar Kbar^T over the received samples
        self._br = np.zeros((rows, self.n))  # sum Kbar s_i

    def reset(self, rows: np.ndarray | None = None) -> None:
        super().reset(rows)
        if rows is not None:
            self._bn[rows] = 0.0
            self._br[rows] = 0.0

    def _kbar(self, k: np.ndarray) -> np.ndarray:
        """Kbar_k per row ``(M, n)`` (0 for k < 0 and k >= K_f)."""
        return self._Kb[np.minimum(np.maximum(k + 1, 0), self.K_f + 1)]

    def basis_coefficients(self) -> np.ndarray:
        """gamma^_i per row ``(M, n)``: the least-squares fit of the received sums on the TBG basis, 0 while
        the fit does not determine it (condition number above ``max_condition``: early in an episode the n
        basis sequences are nearly collinear, and an undetermined direction would be extrapolated)."""
        N, b = self._bn, self._br
        lam = np.linalg.eigvalsh(N)  # ascending
        ok = lam[:, -1] > 0.0
        ok &= lam[:, 0] * self.max_condition >= lam[:, -1]
        if ok.all():  # every row determined (most of an episode): no masked copies
            return np.linalg.solve(N, b[:, :, None])[:, :, 0]
        gamma = np.zeros_like(b)
        if ok.any():
            gamma[ok] = np.linalg.solve(N[ok], b[ok][:, :, None])[:, :, 0]
        return gamma

    def known_change(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        """(Kbar_k - Kbar_{k-1}) . gamma^_i: the change of s_i from period k-1 to k the TBG basis predicts."""
        if not self.basis or self.comm_delay == 0:
            return np.zeros(obs.shape[0])
        change = self._dKb[np.minimum(np.maximum(k + 1, 0), self.K_f + 2)]  # Kbar_k - Kbar_{k-1}
        return np.einsum("mc,mc->m", change, self.basis_coefficients())

    def act(self, obs: np.ndarray) -> np.ndarray:
        if obs.shape[0] != self._rows:
            self._alloc(obs.shape[0])
        k = np.rint(obs[:, self._t] / self.h).astype(np.int64)
        restart = (self._k_prev < 0) | (k != self._k_prev + 1)
        if restart.any():
            self._bn[restart] = 0.0
            self._br[restart] = 0.0
        D = self.comm_delay
        if D > 0 and self.basis:  # the sum received now, s_i(k - D), against its basis row
            got = k - D >= 0
            x = self._kbar(k - D) * got[:, None]
            self._bn *= self._forget
            self._br *= self._forget
            self._bn += x[:, :, None] * x[:, None, :]
            self._br += x * obs[:, self._nbr, None]
        return super().act(obs)


def _above(name: str, value: Any, low: float, what: str) -> float:
    """One real number > ``low`` (inf allowed), or a ValueError naming it."""
    arr = real_gains(name, value)
    if arr.shape != (1,) or not arr[0] > low:
        raise ValueError(f"{name} must be a number > {low:g} ({what}); got {value!r}")
    return float(arr[0])
