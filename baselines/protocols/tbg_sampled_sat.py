"""A saturation-aware sampled TBG protocol: ``tbg_sampled``'s plan, re-planned inside the actuator bound.

Under an actuator bound A the env clips what ``tbg_sampled``'s plan (S1) asks beyond it, and the plan's
end-game gains, growing like R^-n, then ask for ever larger inputs. This protocol knows A (public) and keeps
its own input inside the local box (S2) |w_i - c_i| <= margin beta_i A, c_i = b_i u_l + s_i: the core clips
the action a_i = (c_i - w_i)/beta_i to [-A, A] before it solves the loop, so that box is what the agent can
command unclipped (the neighbours' same-step inputs, which it does not see, can still clip v_i). If the
whole open-loop plan stays in the box it is used unchanged (a loose bound gives ``tbg_sampled`` exactly);
otherwise the first input of the box-constrained least squares (S3), the plan closest to the reference that
lands e(K_f) = 0 inside the box when one exists and else leaves the least scaled terminal error, solved by
:func:`scipy.optimize.lsq_linear` for the rows that need it. After t_f: the hold law, clipped to the box.
Row i uses only row i.

The equations (S1)-(S3) and the gains: docs/protocols/sampled.md, section ``tbg_sampled_sat``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from scipy.optimize import lsq_linear

from ..gains import positive_gain, real_gains
from ..registry import register
from .tbg_sampled import TBGSampled, plan_tables

__all__ = ["TBGSampledSat", "PlanInverses", "plan_inverses", "MAX_TABLE_BYTES"]

#: The most memory the plan's tables (K_f^2 n floats, twice) may take: a fine control period over a long t_f
#: would otherwise ask for tens of gigabytes.
MAX_TABLE_BYTES = 2**29


class PlanInverses(NamedTuple):
    """The per-step tables of (S1) and (S3) for k < K_f (R = K_f - k periods to go; module docstring).

    ``Gplus`` ``(K_f, K_f, n)``: ``Gplus[k, m]`` is row m - k of G_R^+ (0 for m < k), so the plan (S1) at the
    absolute step m is w*(m) - Gplus[k, m] . c_k; ``DG[k]`` ``(n, R)``: D_R G_R, G_R with its rows scaled to
    unit norm; ``D`` ``(K_f, n)``: the diagonals of D_R."""

    Gplus: np.ndarray
    DG: list[np.ndarray]
    D: np.ndarray


def plan_inverses(Phi: np.ndarray, Gamma: np.ndarray, K_f: int) -> PlanInverses:
    """:class:`PlanInverses` of the model (Phi, Gamma) up to the sample K_f of t_f. For R >= n, G_R^+ is
    computed as (D_R G_R)^+ D_R: the rows of G_R span many decades, its scaled rows do not."""
    n = Gamma.shape[0]
    g = np.empty((K_f, n))  # g[m] = Phi^m Gamma
    g[0] = Gamma
    for m in range(1, K_f):
        g[m] = Phi @ g[m - 1]
    Gplus = np.zeros((K_f, K_f, n))
    DG: list[np.ndarray] = []
    D = np.empty((K_f, n))
    for k in range(K_f):
        G = g[: K_f - k][::-1].T  # n x R: columns Phi^{R-1} Gamma ... Gamma
        D[k] = 1.0 / np.linalg.norm(G, axis=1)
        DG.append(G * D[k][:, None])
        # (D G)^+ D = G^+ where G has full row rank (R >= n); with fewer periods than states the scaled
        # pseudo-inverse would weigh the residual, so G^+ is taken as tbg_sampled takes it.
        Gplus[k, k:] = np.linalg.pinv(DG[k]) * D[k][None, :] if G.shape[1] >= n else np.linalg.pinv(G)
    return PlanInverses(Gplus, DG, D)


def _share(name: str, value: Any, what: str) -> float:
    """One real number in (0, 1], or a ValueError naming it."""
    arr = real_gains(name, value)
    if arr.shape != (1,) or not 0.0 < arr[0] <= 1.0:
        raise ValueError(f"{name} must be a number in (0, 1] ({what}); got {value!r}")
    return float(arr[0])


@register("tbg_sampled_sat")
class TBGSampledSat(TBGSampled):
    """``tbg_sampled`` re-planned inside the actuator bound (module docstring). Gains: ``margin`` (the share of
    the action box (S2) the plan may use, in (0, 1]; default 1: the whole box), ``terminal_weight`` (rho of
    (S3), > 0; default 1e8) and those of ``tbg_sampled`` (``K_fr``, ``discretization``). With an infinite
    ``action_bound`` it is ``tbg_sampled``."""

    specialized = True

    def __init__(
        self,
        spec: Any,
        margin: float = 1.0,
        terminal_weight: float = 1e8,
        K_fr: Sequence[float] | np.ndarray | None = None,
        discretization: str = "zoh",
    ) -> None:
        super().__init__(spec, K_fr=K_fr, discretization=discretization)
        self.margin = _share("margin", margin, "the share of the action box the plan may use")
        self.terminal_weight = positive_gain(
            "terminal_weight", terminal_weight, "the weight of the terminal error against the reference in (S3)"
        )
        self.bound = float(self.spec.action_bound)
        if not np.isfinite(self.bound):  # nothing to re-plan: tbg_sampled, without the tables
            return
        need = self.K_f * self.K_f * self.n * 8 * 2  # Gplus and the scaled G_R, float64
        if need > MAX_TABLE_BYTES:
            raise ValueError(
                f"tbg_sampled_sat plans over K_f = {self.K_f} control periods: its tables need {need / 2**30:.3g} GiB, "
                f"more than the {MAX_TABLE_BYTES / 2**30:g} GiB allowed (they grow as K_f^2 n); use a longer control "
                f"period dt (K_f = t_f / dt) or action_bound=inf"
            )
        tab = plan_tables(self.n, self.spec.t_f, self.h, discretization)
        self.Kbar, self._powers, self._F = tab.Kbar, tab.powers, tab.F
        self.inverses = plan_inverses(tab.Phi, tab.Gamma, self.K_f)

    def box(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(c_i, W_i)`` of (S2) per row: the centre b_i u_l + s_i and the half-width margin beta_i A."""
        return obs[:, self._ff] + obs[:, self._nbr], self.margin * self.bound * obs[:, self._beta]

    def open_loop_plan(self, obs: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(w, w*, c)`` of (S1) for rows at steps ``k`` < K_f: the plan and the reference over the absolute
        steps ``(M, K_f)`` (entries m < k are not part of the plan) and c_k ``(M, n)``."""
        e, e0 = obs[:, self._e], obs[:, self._e0]
        w_ref = e0 @ self.Kbar.T
        c = np.einsum("mij,mj->mi", self._powers[self.K_f - k], e) + np.einsum("mij,mj->mi", self._F[k], e0)
        return w_ref - np.einsum("mjn,mn->mj", self.inverses.Gplus[k], c), w_ref, c

    def constrained_first_input(self, w_ref: np.ndarray, c: np.ndarray, k: int, lo: float, hi: float) -> float:
        """The first input of (S3) for one row at step ``k`` < K_f: ``w_ref`` ``(R,)`` the reference over the
        steps to go, ``c`` ``(n,)`` c_k, ``[lo, hi]`` the box (S2)."""
        if not hi > lo:
            return 0.5 * (lo + hi)
        DG, D = self.inverses.DG[k], self.inverses.D[k]
        R = DG.shape[1]
        root = np.sqrt(self.terminal_weight)
        A = np.vstack([root * DG, np.eye(R)])
        b = np.concatenate([-root * D * c, np.zeros(R)])
        u = lsq_linear(A, b, bounds=(lo - w_ref, hi - w_ref), method="bvls").x
        return float(np.clip(w_ref[0] + u[0], lo, hi))

    def virtual_input(self, obs: np.ndarray) -> np.ndarray:
        """w_i(k) for every row, ``(M,)``: ``tbg_sampled``'s where its plan (S1) stays in the box (S2), the
        first input of (S3) where it does not, the hold law clipped to the box after t_f."""
        w = super().virtual_input(obs)
        if not np.isfinite(self.bound):
            return w
        centre, half = self.box(obs)
        k = np.rint(obs[:, self._t] / self.h).astype(np.int64)
        after = k >= self.K_f
        w[after] = np.clip(w[after], centre[after] - half[after], centre[after] + half[after])
        rows = np.flatnonzero(~after & (k >= 0))
        if rows.size == 0:
            return w
        kk = k[rows]
        plan, w_ref, c = self.open_loop_plan(obs[rows], kk)
        to_go = np.arange(self.K_f)[None, :] >= kk[:, None]
        peak = np.max(np.where(to_go, np.abs(plan - centre[rows, None]), 0.0), axis=1)
        for r in np.flatnonzero(peak > half[rows]):  # only the rows whose plan leaves the box
            i, ki = rows[r], int(kk[r])
            w[i] = self.constrained_first_input(w_ref[r, ki:], c[r], ki, centre[i] - half[i], centre[i] + half[i])
        return w
