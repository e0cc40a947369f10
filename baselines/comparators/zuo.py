"""Fixed-time tracking with bi-limit homogeneous feedback: a *reconstruction* of the Zuo et al. family.

Original: Z. Zuo, B. Tian, M. Defoort, Z. Ding, "Fixed-time consensus tracking for multiagent systems with
high-order integrator dynamics", IEEE Trans. Automatic Control 63(2) (2018) 563-570. The original is
distributed and uses a fixed-time observer of the leader; here (reference notes, section 5) the leader
state is assumed known and there is no observer.

    v_i = u_l - sum_{k=1..n} l_k (sig^{alpha_k}(e_ik) + sig^{beta_k}(e_ik)),   sig^p(x) = |x|^p sign(x),

e_i = x_i - x_l. The alpha-part is homogeneous of negative degree (finite time, dominant near 0), the beta-part
of positive degree (dominant far from 0), which bounds the settling time uniformly in x(0) -- but the bound
is conservative: the actual settling time still grows with ||x(0)|| (measured), unlike a TBG protocol's t_f.

Exponents (why these): the chain of Bhat & Bernstein, alpha_{k-1} = alpha_k alpha_{k+1} / (2 alpha_{k+1} - alpha_k)
with alpha_{n+1} = 1, from alpha_n; likewise beta. For n = 3, alpha_3 = 7/10 and beta_3 = 21/20 give the
paper's (7/16, 7/13, 7/10) and (21/18, 21/19, 21/20) (:func:`homogeneous_exponents`); for other n the same
recursion from alpha_n = 7/10, beta_n = 21/20 is our documented default (n = 2: (7/13, 7/10), (21/19, 21/20)).
Gains: l_k = C(n, k-1) lambda^{n-k+1}, the coefficients of (p + lambda)^n (n = 3: (lambda^3, 3 lambda^2, 3 lambda)),
so that the linear part of the closed loop has all poles at -lambda.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any, ClassVar

import numpy as np

from ..gains import binomial_chain_gains, feedforward, positive_gain, real_gains, sig
from ..policy import Policy
from ..registry import register

__all__ = ["homogeneous_exponents", "sig", "FixedTime"]

CITATION = (
    "Z. Zuo, B. Tian, M. Defoort, Z. Ding, Fixed-time consensus tracking for multiagent systems with high-order "
    "integrator dynamics, IEEE Trans. Automatic Control 63(2) (2018) 563-570"
)


def homogeneous_exponents(order: int, last: float | Fraction) -> np.ndarray:
    """(p_1..p_n) with p_n = ``last`` and p_{k-1} = p_k p_{k+1} / (2 p_{k+1} - p_k), p_{n+1} = 1."""
    n = int(order)
    p = [Fraction(1), Fraction(last).limit_denominator(10**6)]
    while len(p) < n + 1:
        nxt, cur = p[-2], p[-1]
        p.append(cur * nxt / (2 * nxt - cur))
    return np.array([float(x) for x in reversed(p[1:])])


@register("fixed_time")
class FixedTime(Policy):
    """Fixed-time tracking, leader state known, no observer (reconstruction).

    RECONSTRUCTION of the Zuo, Tian, Defoort, Ding (IEEE TAC 63(2), 2018) family, not the original protocol
    (module docstring): v_i = u_l(t) - sum_k l_k (sig^{alpha_k}(e_ik) + sig^{beta_k}(e_ik)), e_i = x_i - x_l.

    Observation fields: ``leader_relative_state`` (x_i - x_l; opt-in and NOT local) and ``t`` (for u_l).

    Gains: ``lam`` (lambda, default 2.3, the reference notes' value), or ``l`` (n gains, overrides ``lam``);
    ``alpha`` and ``beta`` (n exponents each; default from the recursion above, the paper's for n = 3);
    ``u_l`` (callable of times ``(M,)`` -> ``(M,)``, default None = 0 as in the paper).
    """

    required_fields = ("leader_relative_state", "t")
    reconstruction: ClassVar[bool] = True
    citation: ClassVar[str] = CITATION

    def __init__(
        self,
        env_or_spec: Any,
        *,
        lam: float = 2.3,
        l: Sequence[float] | None = None,  # noqa: E741 -- the paper's name
        alpha: Sequence[float] | None = None,
        beta: Sequence[float] | None = None,
        u_l: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        super().__init__(env_or_spec)
        n = self.n
        self.lam = positive_gain("lam", lam, "the pole of the default gains l")
        self.l = binomial_chain_gains(n, self.lam) if l is None else real_gains("l", l)
        self.alpha = homogeneous_exponents(n, Fraction(7, 10)) if alpha is None else real_gains("alpha", alpha)
        self.beta = homogeneous_exponents(n, Fraction(21, 20)) if beta is None else real_gains("beta", beta)
        for name, arr in (("l", self.l), ("alpha", self.alpha), ("beta", self.beta)):
            if arr.shape != (n,):
                raise ValueError(f"{name} must have {n} entries (one per chain state); got shape {arr.shape}")
        if not (np.all(self.alpha > 0) and np.all(self.alpha < 1) and np.all(self.beta > 1)):
            raise ValueError(f"need 0 < alpha_k < 1 < beta_k; got alpha={self.alpha}, beta={self.beta}")
        self.u_l = feedforward("u_l", u_l)

    def act(self, obs: np.ndarray) -> np.ndarray:
        e = self.field(obs, "leader_relative_state")
        fb = np.sum(self.l[None, :] * (sig(e, self.alpha[None, :]) + sig(e, self.beta[None, :])), axis=1)
        if self.u_l is None:
            return -fb
        t = np.atleast_1d(self.field(obs, "t"))
        return np.broadcast_to(np.asarray(self.u_l(t), float), fb.shape) - fb
