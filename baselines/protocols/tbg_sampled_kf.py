"""The sampled TBG plan on a Kalman-filtered error: ``tbg_sampled`` for noisy measurements.

``tbg_sampled``'s rows M_k grow as t -> t_f (a dead-beat end game, gains like h^{-n}), so a measured
e_i(k) = e_i^f(t_k) + sigma n(k) (:mod:`ptc_env.sensors`) is amplified into the input and the error at t_f.
Here each agent feeds the plan a Kalman estimate of its own error on the exact one-period model
e(k+1) = Phi e(k) + Gamma w(k) + d(k), y(k) = e(k) + v(k) (w(k) its own last virtual input, known with
``comm_delay=0``; v ~ N(0, sigma^2 I); d ~ N(0, q Gamma Gamma^T + q_state I), what the model misses).
The gain table is the same for every agent and computed once (in units of sigma^2; with q = q_state = 0 the
filter is the recursive least-squares fit of the chain to every measurement so far). A normalized
innovation above its chi-square ``gate`` quantile (a missed input: the actuator clipped it) restarts the
agent's filter at the measurement. The law is ``tbg_sampled``'s on the estimate; ``sigma=0`` is
``tbg_sampled`` exactly. An episode's start is read from the clock, so ``reset`` need not be called.
Row i uses only row i and its own memory.

The model, the filter (K1)-(K5), the gate, the choice of e_i(0) and the buffer case:
docs/protocols/sampled.md, section ``tbg_sampled_kf``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.special import gammainccinv

from ptc_env.validation import check_choice, check_real

from ..policy import PolicySpec
from ..registry import register
from .tbg_sampled import TBGSampled, plan_tables, step_model
from .tbg_sampled_robust import plant_model

__all__ = ["TBGSampledKF", "KalmanTable", "kalman_table", "gate_threshold", "E0_CHOICES"]

#: Where the plan's e_i(0) comes from (module docstring).
E0_CHOICES: tuple[str, ...] = ("measured", "filtered")
#: The largest assumed sigma and process-noise variances: their squares and ratios stay in the float range.
MAX_SIGMA = 1e3
MAX_Q = 1e6
#: The least positive sigma (q / sigma^2 stays a number the gain table can be computed with).
MIN_SIGMA = 1e-9
#: The first size of the gain table (it grows on demand).
TABLE_START = 64
#: Gains that change by less than this from one step to the next are the filter's steady state.
STEADY_ATOL = 1e-15
#: The default q through a buffer (``comm_delay >= 1``), where the neighbours' input changes enter the
#: chain through the input channel every period: large against sigma^2, so that the filter takes the
#: last component's innovation as input it did not know of rather than as noise.
Q_BUFFER = 1.0


class KalmanTable:
    """The data-free part of the filter (K2)-(K5), in units of sigma^2: ``K[c]`` the gain, ``P[c]`` the
    covariance after the measurement, ``S_inv[c]`` sigma^2 S^{-1} of (K5), for c = 0, 1, ... measurements
    since the start (entry 0: K = I, P = I, S^{-1} unused). Grown on demand by :meth:`extend`, until the
    gain reaches its steady state (Q > 0: the Riccati recursion converges); entry c is then
    ``rows(c)``, the last one for every c past the table."""

    def __init__(self, Phi: np.ndarray, Gamma: np.ndarray, q: float, q_state: float) -> None:
        n = Gamma.shape[0]
        self.Phi = Phi
        self.Q = q * np.outer(Gamma, Gamma) + q_state * np.eye(n)
        self.K = np.eye(n)[None].copy()
        self.P = np.eye(n)[None].copy()
        self.S_inv = np.zeros((1, n, n))
        self.steady = False

    def __len__(self) -> int:
        return self.K.shape[0]

    def rows(self, c: np.ndarray) -> np.ndarray:
        """The entries of filters that have taken c + 1 measurements."""
        return np.minimum(c, len(self) - 1) if self.steady else c

    def extend(self, size: int) -> None:
        """At least ``size`` entries, or the steady state (the table doubles: a long episode costs
        O(log length) calls)."""
        have = len(self)
        if size <= have or self.steady:
            return
        K, P, S_inv = kalman_table(self.Phi, self.Q, max(size, 2 * have) - have, self.P[-1])
        self.K = np.concatenate([self.K, K])
        self.P = np.concatenate([self.P, P])
        self.S_inv = np.concatenate([self.S_inv, S_inv])
        # Steady when the last gains agree to rounding (never with Q = 0, where K ~ 1/c keeps falling).
        self.steady = bool(np.abs(self.K[-1] - self.K[-2]).max() <= STEADY_ATOL)


def kalman_table(
    Phi: np.ndarray, Q: np.ndarray, steps: int, P: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K, P, S_inv)``, each ``(steps, n, n)``: the next ``steps`` entries of (K2)-(K5) after the
    covariance ``P``, with unit measurement noise (``Q`` already divided by sigma^2).

    K = P^-(P^- + I)^{-1} is computed as I - (P^- + I)^{-1}: every eigenvalue of P^- + I is >= 1, so its
    inverse is bounded however large P^- grows (a large q), and (K4) keeps P symmetric positive definite."""
    n = Phi.shape[0]
    eye = np.eye(n)
    Ks, Ps, Ss = np.empty((steps, n, n)), np.empty((steps, n, n)), np.empty((steps, n, n))
    Pk = P
    for c in range(steps):
        prior = Phi @ Pk @ Phi.T + Q  # (K2)
        S_inv = np.linalg.inv(0.5 * (prior + prior.T) + eye)  # (K5): S / sigma^2 = P^- + I
        S_inv = 0.5 * (S_inv + S_inv.T)
        K = eye - S_inv  # (K3)
        IK = eye - K
        Pk = IK @ prior @ IK.T + K @ K.T  # (K4), Joseph form
        Pk = 0.5 * (Pk + Pk.T)
        Ks[c], Ps[c], Ss[c] = K, Pk, S_inv
    return Ks, Ps, Ss


def gate_threshold(gate: float, order: int) -> float:
    """The upper ``gate`` quantile of the chi-square law with ``order`` degrees of freedom (K5); inf for 0."""
    return float(2.0 * gammainccinv(0.5 * order, gate)) if gate > 0.0 else float("inf")


def _bounded(name: str, value: Any, hi: float, what: str, hi_open: bool = False) -> float:
    """A finite real gain in [0, hi] ([0, hi) with ``hi_open``), or a ``ValueError`` naming it."""
    bracket = ")" if hi_open else "]"
    out = check_real(name, value, 0.0, hi, hi_open=hi_open, allowed=f"a number in [0, {hi:g}{bracket} ({what})")
    assert out is not None
    return out + 0.0


@register("tbg_sampled_kf")
class TBGSampledKF(TBGSampled):
    """``tbg_sampled``'s plan on a Kalman-filtered error (module docstring).

    Gains: ``sigma`` (the measurement noise's standard deviation the filter assumes, 0 or in
    [1e-9, 1e3]; default 0.01, the noisy task's sensors; 0: no filter, ``tbg_sampled`` exactly), ``q``
    (the variance of the input-like process noise, Q = q Gamma Gamma^T + q_state I, in [0, 1e6]; default:
    0 with instantaneous communication, where the model is exact and the gate catches where the input
    was not applied, :data:`Q_BUFFER` through a buffer; a bare :class:`PolicySpec` counts as
    instantaneous), ``q_state`` (the white part, in [0, 1e6]), ``gate`` (the false-alarm probability per
    step of the fault gate (K5), in [0, 1); 0: never restart), ``e0`` (``"measured"``: the plan's e_i(0)
    is the measured one; ``"filtered"``: the filter's estimate of it), ``K_fr`` (the hold law's gains
    after t_f) and ``discretization`` (the one-period model of the plan and the filter: ``"auto"``, the
    default, the env's integrator where the spec knows it (Euler: its substeps), else the zero-order
    hold; ``"zoh"``; ``"euler"``).
    """

    specialized = True

    def __init__(
        self,
        spec: Any,
        sigma: float = 0.01,
        q: float | None = None,
        q_state: float = 0.0,
        gate: float = 1e-6,
        e0: str = "measured",
        K_fr: Sequence[float] | np.ndarray | None = None,
        discretization: str = "auto",
    ) -> None:
        spec = spec if isinstance(spec, PolicySpec) else PolicySpec.from_env(spec)
        model, substeps = plant_model(spec, discretization)  # "auto": the env's integrator
        super().__init__(spec, K_fr, model)
        self.substeps = substeps
        if substeps > 1:  # the plan on the env's Euler substeps (tbg_sampled builds it for one step)
            tab = plan_tables(self.n, self.spec.t_f, self.h, model, substeps)
            R = tab.K_f - np.arange(tab.K_f)
            self.M = np.einsum("ki,kij->kj", tab.L, tab.powers[R])
            self.P = tab.Kbar - np.einsum("ki,kij->kj", tab.L, tab.F)
        sig = _bounded("sigma", sigma, MAX_SIGMA, "the assumed measurement noise's standard deviation; 0: no filter")
        if 0.0 < sig < MIN_SIGMA:
            raise ValueError(f"sigma must be 0 (no filter) or in [{MIN_SIGMA:g}, {MAX_SIGMA:g}]; got {sigma!r}")
        self.sigma = sig
        if q is None:  # the model is exact with instantaneous communication (a bare spec counts as such)
            q = Q_BUFFER if (self.spec.comm_delay or 0) >= 1 else 0.0
        self.q = _bounded("q", q, MAX_Q, "the variance of the input-like process noise")
        self.q_state = _bounded("q_state", q_state, MAX_Q, "the variance of the white process noise per component")
        self.gate = _bounded("gate", gate, 1.0, "the fault gate's false-alarm probability per step; 0: off", True)
        self.e0 = check_choice("e0", e0, E0_CHOICES)
        self.threshold = gate_threshold(self.gate, self.n)
        self.Phi, self.Gamma = step_model(self.n, self.h, model, substeps)
        s2 = max(sig, MIN_SIGMA) ** 2
        self.table = KalmanTable(self.Phi, self.Gamma, self.q / s2, self.q_state / s2)
        self._inv_powers = np.eye(self.n)[None]  # Phi^{-c}, c = 0, 1, ... (e0="filtered")
        self._extend(TABLE_START)
        self._rows = 0
        self._alloc(0)

    # ------------------------------------------------------------------ tables
    def _extend(self, size: int) -> None:
        """The gain table (and, for ``e0="filtered"``, Phi^{-c}) with at least ``size`` entries."""
        self.table.extend(size)
        have = self._inv_powers.shape[0]
        if self.e0 == "filtered" and size > have:
            size = max(size, 2 * have)
            inv = np.linalg.inv(self.Phi)
            more = np.empty((size - have, self.n, self.n))
            last = self._inv_powers[-1]
            for c in range(size - have):
                last = inv @ last
                more[c] = last
            self._inv_powers = np.concatenate([self._inv_powers, more])

    def covariance(self, steps: int) -> np.ndarray:
        """``(steps, n, n)``: P(0), ..., P(steps - 1) of (K4), the estimate's error covariance after each
        measurement of an episode without restarts."""
        self._extend(steps)
        return self.table.P[self.table.rows(np.arange(steps))] * self.sigma**2

    # ------------------------------------------------------------------ memory
    def _alloc(self, rows: int) -> None:
        n = self.n
        self._rows = rows
        self._k_prev = np.full(rows, -1, dtype=np.int64)  # step of the last action, -1: none
        self._age = np.zeros(rows, dtype=np.int64)  # measurements in the filter since its start, minus one
        self._est = np.zeros((rows, n))  # e^(k)
        self._w_prev = np.zeros(rows)  # w(k-1), the input that moved e over the last period
        self._inputs = np.zeros((rows, n))  # s(k), the inputs' effect since the episode started
        self._at_start = np.zeros(rows, dtype=bool)  # whether s(k) and the age count from k = 0
        self.restarts = np.zeros(rows, dtype=np.int64)  # fault-gate restarts in the episode

    def reset(self, rows: np.ndarray | None = None) -> None:
        """Forget every row's estimate (or ``rows``'): the next step starts a new filter."""
        if rows is None:
            self._alloc(self._rows)
            return
        self._k_prev[np.asarray(rows, dtype=np.int64)] = -1

    def _filter(self, y: np.ndarray, k: np.ndarray) -> None:
        """One step of (K2)-(K5) for every row. A row not seen at step k - 1 (a new episode) or whose
        measurement fails the gate restarts at e^ = y."""
        cont = (self._k_prev >= 0) & (k == self._k_prev + 1)
        new = ~cont
        age = np.where(cont, self._age + 1, 0)
        self._extend(int(max(age.max(), k.max() if self.e0 == "filtered" else 0)) + 1)
        rows = self.table.rows(age)
        prior = self._est @ self.Phi.T + self._w_prev[:, None] * self.Gamma  # (K2)
        nu = y - prior
        if self.threshold < np.inf:
            d2 = np.einsum("mi,mij,mj->m", nu, self.table.S_inv[rows], nu) / self.sigma**2  # (K5)
            fault = cont & (d2 > self.threshold)
            if fault.any():
                self.restarts += fault
                age = np.where(fault, 0, age)
                rows = self.table.rows(age)
                self._at_start &= ~fault
        restart = age == 0
        if restart.any():
            prior[restart] = y[restart]  # K_0 = I: the estimate is the measurement itself
            nu[restart] = 0.0
        self._est = prior + np.einsum("mij,mj->mi", self.table.K[rows], nu)  # (K3)
        if self.e0 == "filtered":  # s(k) and whether it counts from k = 0: only the filtered e(0) reads them
            self._inputs = np.where(new[:, None], 0.0, self._inputs @ self.Phi.T + self._w_prev[:, None] * self.Gamma)
            self._at_start = np.where(new, k == 0, self._at_start)
        if new.any():
            self.restarts[new] = 0
        self._age = age

    def applied(self, obs: np.ndarray, v: np.ndarray) -> None:
        """The filter's model moves e by the input the row applied: w = b_i u_l + sum_j a_ij v_j - beta_i v."""
        if self.sigma == 0.0 or obs.shape[0] != self._rows:
            return
        v = np.asarray(v, dtype=float).reshape(-1)
        self._w_prev[:] = obs[:, self._ff] + obs[:, self._nbr] - obs[:, self._beta] * v

    # ---------------------------------------------------------------------- law
    def virtual_input(self, obs: np.ndarray) -> np.ndarray:
        """w_i(k) for every row, ``(M,)``: ``tbg_sampled``'s law on the estimate; updates the filter."""
        if self.sigma == 0.0:
            return super().virtual_input(obs)
        if obs.shape[0] != self._rows:
            self._alloc(obs.shape[0])
        k = np.rint(obs[:, self._t] / self.h).astype(np.int64)
        self._filter(obs[:, self._e], k)
        e, e0 = self._est, obs[:, self._e0]
        if self.e0 == "filtered":  # Phi^{-k} (e^(k) - s(k)), rows whose filter ran from k = 0 unbroken
            back = np.einsum("mij,mj->mi", self._inv_powers[np.maximum(k, 0) * self._at_start], e - self._inputs)
            e0 = np.where(self._at_start[:, None], back, e0)
        before = k < self.K_f
        kk = np.minimum(np.maximum(k, 0), self.K_f - 1)
        w_plan = np.einsum("mk,mk->m", self.P[kk], e0) - np.einsum("mk,mk->m", self.M[kk], e)
        w_after = -(e[:, 1:] @ self.K_fr) if self.n > 1 else np.zeros(obs.shape[0])
        w = np.where(before, w_plan, w_after)
        self._k_prev[:] = k
        self._w_prev[:] = w
        return w
