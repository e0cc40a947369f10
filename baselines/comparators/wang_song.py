"""Prescribed-time tracking with time-varying gains: a *reconstruction* of the Wang & Song family.

Original: Y. Wang, Y. Song, "Leader-following control of high-order multi-agent systems under directed
graphs: pre-specified finite time approach", Automatica 87 (2018) 113-120. The original pairs a
distributed finite-time observer of the leader with an optimal-control gain matrix; neither was
available to us. What is reconstructed here (reference notes, section 5) is the family's core: a
state feedback whose gains grow like powers of 1/(t_f - t), so that the closed loop is an
Euler-type (equidimensional) ODE in s = t_f - t whose solutions are powers s^m with m > n, which
reach 0 at t = t_f with the input going to 0 too.

Time-scaled error dynamics (why the default gains are what they are). With the chain
e^{(n)} = v - u_l and v = u_l - sum_{k=1..n} a_k e_k / s^{n-k+1} (e_k = e^{(k-1)}, s = t_f - t), the
ansatz e = s^m gives, since d/dt = -d/ds,

    (-1)^n m^(n) + sum_{k=1..n} a_k (-1)^{k-1} m^(k-1) = 0,     m^(j) = m (m-1) ... (m-j+1),

a degree-n polynomial in m with leading coefficient (-1)^n. Placing its roots at m = n+1, ..., 2n
makes every mode decay like s^{n+1} or faster and v ~ s^{m-n} -> 0. Expanding
(-1)^n [prod_r (m - r) - m^(n)] in the falling-factorial basis gives a_{j+1} = (-1)^j Delta^j q(0) / j!
with q(m) = (-1)^n prod_{r=n+1}^{2n} (m - r) (:func:`tvg_gains`):
n = 1: a = (2,); n = 2: a = (12, 6) (roots 3, 4); n = 3: a = (120, 60, 12) (roots 4, 5, 6), the
reference notes' numbers.

Gain blow-up. a_1 / s^n is unbounded as t -> t_f, and a sampled controller cannot follow it: the
forward-Euler step in the log-time of the Euler ODE is dt / s, so the loop becomes inaccurate and then
unstable once s is a few dt. Users cap it, as done here, by freezing the gains at s = s_min (and,
optionally, saturating |v| <= v_max). For t >= t_f the input is the feed-forward alone (u_l, zero in
the paper's scenario): the error left at t_f is what a sampled implementation can reach.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from fractions import Fraction
from math import factorial
from typing import Any, ClassVar

import numpy as np

from ..gains import feedforward, positive_gain, real_gains
from ..policy import Policy
from ..registry import register

__all__ = ["tvg_gains", "PrescribedTimeTVG", "PrescribedTimeTVGDistributed"]

CITATION = (
    "Y. Wang, Y. Song, Leader-following control of high-order multi-agent systems under directed graphs: "
    "pre-specified finite time approach, Automatica 87 (2018) 113-120"
)


def tvg_gains(order: int, roots: Sequence[float] | None = None) -> np.ndarray:
    """Gains (a_1..a_n) placing the roots of the time-scaled error polynomial (module docstring).

    ``roots`` default to n+1, ..., 2n. Exact (rational arithmetic) for integer roots.
    """
    n = int(order)
    r = list(range(n + 1, 2 * n + 1)) if roots is None else list(roots)
    if len(r) != n:
        raise ValueError(f"need {n} roots for order {n}; got {len(r)}")
    exact = all(float(x).is_integer() for x in r)
    num = (lambda x: Fraction(int(x))) if exact else float

    def q(m: int) -> Any:
        p = num(1) * (-1) ** n
        for root in r:
            p *= m - num(root)
        return p  # m^(n) vanishes at m = 0..n-1, so q equals the full left-hand side there

    values = [q(m) for m in range(n)]
    a = []
    for j in range(n):
        delta_j = sum((-1) ** (j - i) * _binom(j, i) * values[i] for i in range(j + 1))
        a.append((-1) ** j * delta_j / factorial(j))
    return np.array([float(x) for x in a])


def _binom(n: int, k: int) -> int:
    return factorial(n) // (factorial(k) * factorial(n - k))


class _TVGBase(Policy):
    """Shared clock and gain handling of the two variants."""

    reconstruction: ClassVar[bool] = True
    citation: ClassVar[str] = CITATION
    s_min_default: ClassVar[float] = 10.0  # in control periods

    def __init__(
        self,
        env_or_spec: Any,
        *,
        a: Sequence[float] | None = None,
        roots: Sequence[float] | None = None,
        s_min: float | None = None,
        v_max: float | None = None,
    ) -> None:
        super().__init__(env_or_spec)
        n, dt = self.n, self.spec.dt
        if a is not None and roots is not None:
            raise ValueError("give either the gains a or the roots, not both")
        self.a = tvg_gains(n, roots) if a is None else real_gains("a", a)
        if self.a.shape != (n,):
            raise ValueError(f"a must have {n} entries (one per chain state); got shape {self.a.shape}")
        # Default cap: s_min_default control periods (10 here, 20 for the buffered distributed variant).
        # A cap of a few control periods is too tight: the sampled loop cannot follow gains that grow within
        # a few steps, and the residual and max|v| grow sharply (numbers: docs/measurements.md).
        why = "the gains are infinite at t = t_f"
        self.s_min = self.s_min_default * dt if s_min is None else positive_gain("s_min", s_min, why)
        self.v_max = None if v_max is None else positive_gain("v_max", v_max, "the bound |v| <= v_max; None: none")
        # Powers of 1/s multiplying e_k: s^{-(n-k+1)}, k = 1..n.
        self._powers = np.arange(n, 0, -1, dtype=float)

    def _feedback(self, err: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """sum_k a_k err_k / s^{n-k+1} with s capped at s_min, and the mask t < t_f."""
        t_f = self.spec.t_f
        active = t < t_f - 0.5 * self.spec.dt  # the sample of t_f (accumulated clock) counts as t_f
        s = np.maximum(t_f - t, self.s_min)
        gains = self.a[None, :] / s[:, None] ** self._powers[None, :]
        return np.where(active, np.sum(gains * err, axis=1), 0.0), active

    def _saturate(self, v: np.ndarray) -> np.ndarray:
        return v if self.v_max is None else np.clip(v, -self.v_max, self.v_max)


@register("prescribed_time_tvg")
class PrescribedTimeTVG(_TVGBase):
    """Prescribed-time tracking with time-varying gains, leader state known (reconstruction).

    RECONSTRUCTION of the Wang & Song (Automatica 87, 2018) family, not the original protocol (see the
    module docstring): v_i = u_l(t) - sum_k a_k e_ik / s^{n-k+1}, e_i = x_i - x_l, s = max(t_f - t, s_min)
    for t < t_f; v_i = u_l(t) afterwards; optionally clipped to |v_i| <= v_max.

    Observation fields: ``leader_relative_state`` (x_i - x_l, opt-in and NOT local: it stands in for
    the original's distributed leader observer) and ``t``.

    Gains: ``a`` (n gains; default from ``roots`` = n+1..2n, i.e. (120, 60, 12) for n = 3),
    ``s_min`` (default 10 dt), ``v_max`` (default None), ``u_l`` (callable of times ``(M,)`` -> ``(M,)``;
    default None = 0, as in the paper: the leader input is not observable for non-neighbours of the
    leader, so it must be given if it is not zero).
    """

    required_fields = ("leader_relative_state", "t")

    def __init__(
        self, env_or_spec: Any, *, u_l: Callable[[np.ndarray], np.ndarray] | None = None, **gains: Any
    ) -> None:
        """``gains``: ``a`` / ``roots``, ``s_min``, ``v_max``, as for every variant (class docstring)."""
        super().__init__(env_or_spec, **gains)
        self.u_l = feedforward("u_l", u_l)

    def act(self, obs: np.ndarray) -> np.ndarray:
        e = self.field(obs, "leader_relative_state")
        t = np.atleast_1d(self.field(obs, "t"))
        fb, _ = self._feedback(e, t)
        ff = np.zeros_like(t) if self.u_l is None else np.broadcast_to(np.asarray(self.u_l(t), float), t.shape)
        return self._saturate(ff - fb)


@register("prescribed_time_tvg_distributed")
class PrescribedTimeTVGDistributed(_TVGBase):
    """Graph-distributed variant: the same time-varying gains on the local error e^f (reconstruction).

    RECONSTRUCTION (our variant of the Wang & Song family, Automatica 87, 2018). With
    eps_i = -e_i^f = sum_j a_ij (x_i - x_j) + b_i (x_i - x_l), eps_i^{(n)} = beta_i v_i - sum_j a_ij v_j - b_i u_l,
    so v_i = (sum_j a_ij v_j + b_i u_l + sum_k a_k e^f_ik / s^{n-k+1}) / beta_i makes every eps_i follow the
    Euler-type dynamics of the leader-state version, in the form of the TBG protocols (eq. controller_lin).
    With the paper's one-step buffer the neighbours' inputs are those of the previous step; since the
    gains grow near t_f, the mismatch sum_j a_ij (v_j(k) - v_j(k-1)) grows there too (measured, reported).

    Observation fields (all local, default): ``e``, ``t``, ``neighbour_input``, ``leader_feedforward``,
    ``beta``. Gains: ``a`` / ``roots``, ``s_min`` (default 20 dt), ``v_max`` as in :class:`PrescribedTimeTVG`.
    """

    required_fields = ("e", "t", "neighbour_input", "leader_feedforward", "beta")
    s_min_default: ClassVar[float] = 20.0  # the one-step buffer needs a wider margin (measured)

    def act(self, obs: np.ndarray) -> np.ndarray:
        e = self.field(obs, "e")
        t = np.atleast_1d(self.field(obs, "t"))
        fb, _ = self._feedback(e, t)
        nbr = self.field(obs, "neighbour_input")
        lff = self.field(obs, "leader_feedforward")
        beta = self.field(obs, "beta")
        return self._saturate((nbr + lff + fb) / beta)
