"""A disturbance-rejecting sampled-data TBG protocol: ``tbg_sampled``'s plan with a one-step residual estimator.

With the known input u_i = b_i u_l - beta_i a_i held over a period, the local error obeys exactly
e_i(k+1) = Phi e_i(k) + Gamma u_i(k) + r_i(k), the residual r_i carrying the lumped local disturbance
delta_i. The residual of the last period is local; its period average and first moment are extrapolated
one period ahead (a Hermite-Birkhoff predictor, :func:`moment_predictor`) and ``tbg_sampled``'s least-norm
plan cancels the predicted average and keeps the terminal condition with the predicted intra-period shapes
(:func:`disturbance_gains`); an unmodelled input gain is estimated and solved for. After t_f a receding-horizon
law over ``hold_steps`` periods holds consensus. Without a disturbance the input is ``tbg_sampled``'s
to rounding.

The action is a_i = (b_i u_l - u_i)/beta_i. The agent uses only its own observation row (e, e0, t, b_i u_l,
beta_i), its own past inputs and errors and public constants, and no neighbour input, so it runs with any
``comm_delay``. Public: :class:`TBGSampledRobust` (registered as ``tbg_sampled_robust``), :func:`moment_predictor`,
:func:`disturbance_gains`.

The model and its derivation (the residual, the predictor, the plan, the hold law, the error orders):
docs/sampled_robust.md.
"""

from __future__ import annotations

from math import factorial
from typing import Any

import numpy as np

from ptc_env.chain import zoh, zoh_residual
from ptc_env.time_grid import sample_index
from ptc_env.validation import check_int

from ..gains import flag
from ..policy import Policy, PolicySpec
from ..registry import register
from .tbg_sampled import plan_tables, window_plan

__all__ = ["TBGSampledRobust", "moment_predictor", "disturbance_gains", "plant_model"]

#: The least 1 + theta - lam phi that u_i(k) is divided by: near t_f, where lam (the plan's weight on the
#: period's own first moment) is large, a first-moment coupling could otherwise cancel the input's authority.
DEN_MIN = 0.5


def _interval_moments(n: int, h: float, start: float, degree: int) -> np.ndarray:
    """``(n + 1, degree + 1)``: what the monomials tau^i (tau = (t - t_k)/h) give over the period
    [start, start + 1] (in periods): rows 0..n-1 the residual components r_l = h^{n-l+1} int_0^1
    (1-s)^{n-l}/(n-l)! tau^i ds (l = 1..n; row n-1 is h times the period average), row n the
    normalized first moment mu = int_0^1 (s - 1/2) tau^i ds. Exact (Gauss-Legendre)."""
    x, wq = np.polynomial.legendre.leggauss(degree + n + 2)
    s, wq = (x + 1.0) / 2.0, wq / 2.0
    tau = (start + s)[None, :] ** np.arange(degree + 1)[:, None]  # (degree+1, nodes)
    out = np.empty((n + 1, degree + 1))
    for l in range(1, n + 1):
        m = n - l
        out[l - 1] = h ** (m + 1) * (tau * ((1.0 - s) ** m / factorial(m) * wq)).sum(axis=1)
    out[n] = (tau * ((s - 0.5) * wq)).sum(axis=1)
    return out


def moment_predictor(
    n: int, h: float, means: int, slopes: int, preview: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The residual predictor: weights ``(A, Mu, Q)`` with, for a row with c residuals so far,

        abar^(k) = A[c] . d,   mu^(k) = Mu[c] . d,   q^(k + l) = Q[c, l] d   (Q[c, l] is ``(n, means + slopes)``),

    where d = [abar(k-1) .. abar(k-means), mu(k-1) .. mu(k-slopes)] are the period averages and the
    normalized first moments of delta_i over the last periods. The model is the polynomial in t of
    degree means' + slopes' - 1 that matches the available data (means' = min(means, c), slopes' =
    min(slopes, c)): a Hermite-Birkhoff extrapolation. With ``means = 1`` the last average enters
    with weight 1 and everything else through first moments, which a piecewise-constant signal (an
    input through an unmodelled gain) does not have: the extrapolation then amplifies no input jump.
    """
    width = means + slopes
    cmax = max(means, slopes)
    A = np.zeros((cmax + 1, width))
    Mu = np.zeros((cmax + 1, width))
    Q = np.zeros((cmax + 1, preview, n, width))
    _, Gamma = zoh(n, h)
    for c in range(1, cmax + 1):
        m, s = min(means, c), min(slopes, c)
        degree = m + s - 1
        rows = [_interval_moments(n, h, -j, degree)[n - 1] / h for j in range(1, m + 1)]
        rows += [_interval_moments(n, h, -j, degree)[n] for j in range(1, s + 1)]
        cols = list(range(m)) + list(range(means, means + s))
        G = np.linalg.inv(np.array(rows))  # polynomial coefficients from the data
        now = _interval_moments(n, h, 0.0, degree)
        A[c, cols] = (now[n - 1] / h) @ G
        Mu[c, cols] = now[n] @ G
        for ell in range(preview):
            mom = _interval_moments(n, h, float(ell), degree)[:n]
            shape = mom - Gamma[:, None] * (mom[n - 1] / h)[None, :]  # r - Gamma abar: last row 0
            shape[n - 1] = 0.0
            Q[c, ell][:, cols] = shape @ G
    return A, Mu, Q


def disturbance_gains(L: np.ndarray, powers: np.ndarray, R: np.ndarray, preview: int, tail: bool = False) -> np.ndarray:
    """``Lam`` ``(len(R), preview, n)`` with L_k Q_k = sum_l Lam[k, l] . q^(k + l): Q with ``R[k]`` steps to go
    and the predictions q^(k + l) of the next ``preview`` periods (rows with l >= R are 0: the window
    ends first), Lam[k, l] = L_k Phi^{R-1-l}. Beyond the preview q^ is taken as 0 or, with ``tail``,
    as q^(k + preview - 1) held to the end of the window (then Lam[k, preview-1] = L_k sum_{j<=R-preview} Phi^j)."""
    n = L.shape[1]
    partial = np.cumsum(powers, axis=0)  # partial[m] = sum_{j<=m} Phi^j
    Lam = np.zeros((R.shape[0], preview, n))
    for ell in range(preview):
        ok = R > ell
        mats = partial if (tail and ell == preview - 1) else powers
        Lam[ok, ell] = np.einsum("ki,kij->kj", L[ok], mats[R[ok] - 1 - ell])
    return Lam


@register("tbg_sampled_robust")
class TBGSampledRobust(Policy):
    """Sampled-data TBG tracking with the one-step residual disturbance estimator (docs/sampled_robust.md).

    Gains: ``slopes`` (first moments in the extrapolation, 0..8; the default 3 gives a predictor of
    degree 3), ``means`` (period averages in it; 1, the default, keeps the estimator free of input
    jumps; more make it more accurate for smooth disturbances and less robust to a wrong input gain),
    ``estimator`` (False: no disturbance estimate, ``tbg_sampled``'s plan with the hold law),
    ``gain_adaptation`` (estimate the input coupling theta, phi; default: on with instantaneous
    communication, off through a buffer, where the neighbours' inputs change with the agent's own and
    would be read as a gain; a bare :class:`PolicySpec` counts as instantaneous) and ``gain_bound``
    (|theta|, |phi| are clipped to it, in [0, 1)), ``preview`` (periods the intra-period shape is
    extrapolated; default n), ``tail`` (hold the last predicted shape to the end of the plan's window
    instead of dropping it), ``hold_steps`` (the window of the hold law after t_f, >= n; default one
    t_f), ``onset`` (the share of t_f over which the cancellation ramps in, in [0, 1); default 0.2, see
    below) and ``discretization``: the one-period model, ``"zoh"`` (exact for a continuous plant),
    ``"euler"`` (the env's Euler substeps) or ``"auto"`` (default: the env's integrator when the policy
    is built from an env, else ``"zoh"``). An Euler-integrated plant shows no intra-period shape, so
    there the estimator uses no first moments.

    Onset: before the first residual no causal agent knows delta_i, so a cancellation applied in full
    from the first estimate on is a jump of the input by the whole disturbance at k = 1. The prediction
    is instead weighted by min(1, t / (onset t_f)): what is not cancelled yet is error that the plan,
    which replans from e_i(k), removes by t_f, spread over the remaining periods (docs/sampled_robust.md,
    section 3). With no disturbance the estimates are rounding, so the weight changes nothing there.
    """

    required_fields = ("e", "e0", "t", "leader_feedforward", "beta")

    def __init__(  # one keyword per gain of the protocol (docs/protocols/sampled.md)
        self,
        spec: Any,
        slopes: int = 3,
        means: int = 1,
        estimator: bool = True,
        gain_adaptation: bool | None = None,
        gain_bound: float = 0.5,
        preview: int | None = None,
        tail: bool = False,
        hold_steps: int | None = None,
        onset: float = 0.2,
        discretization: str = "auto",
    ) -> None:
        super().__init__(spec)
        model, substeps = plant_model(self.spec, discretization)
        n = self.n
        self.discretization, self.substeps = model, substeps
        # The first moment needs the period's inside: n = 1 has none, an Euler-integrated plant shows none.
        self.slopes = check_int("slopes", slopes, 0, 8) if n > 1 and model == "zoh" else 0
        self.means = check_int("means", means, 1, 8)
        self.estimator = flag("estimator", estimator)
        if gain_adaptation is None:  # through a buffer the neighbours' inputs would be read as a gain
            gain_adaptation = (self.spec.comm_delay or 0) == 0
        self.gain_adaptation = flag("gain_adaptation", gain_adaptation)
        if isinstance(gain_bound, bool) or not isinstance(gain_bound, (int, float, np.floating, np.integer)):
            raise ValueError(f"gain_bound must be a number in [0, 1); got {gain_bound!r}")
        self.gain_bound = float(gain_bound)
        if not 0.0 <= self.gain_bound < 1.0:
            raise ValueError(f"gain_bound must be in [0, 1); got {gain_bound!r}")
        self.preview = check_int("preview", n if preview is None else preview, 1, 1_000)
        self.tail = flag("tail", tail)
        self.h = h = float(self.spec.dt)
        if hold_steps is None:  # the window of the hold law: one prescribed time
            hold_steps = max(n, sample_index(self.spec.t_f, h))
        self.hold_steps = check_int("hold_steps", hold_steps, n, 10**8)
        if isinstance(onset, bool) or not isinstance(onset, (int, float, np.floating, np.integer)):
            raise ValueError(f"onset must be a number in [0, 1) (a share of t_f); got {onset!r}")
        if not 0.0 <= float(onset) < 1.0:
            raise ValueError(f"onset must be in [0, 1) (a share of t_f); got {onset!r}")
        self.onset = float(onset)
        self._onset_time = self.onset * float(self.spec.t_f)
        sl = self.spec.slices
        self._e, self._e0 = sl["e"], sl["e0"]
        self._t, self._ff, self._beta = sl["t"].start, sl["leader_feedforward"].start, sl["beta"].start

        tab = plan_tables(n, self.spec.t_f, h, model, substeps)
        self.Phi, self.Gamma, self.K_f = tab.Phi, tab.Gamma, tab.K_f
        self.Kbar = tab.Kbar
        K_f, P = tab.K_f, self.preview
        R = K_f - np.arange(K_f)
        self.M = np.einsum("ki,kij->kj", tab.L, tab.powers[R])  # the plan's rows (tbg_sampled's, same rounding)
        self.P = tab.Kbar - np.einsum("ki,kij->kj", tab.L, tab.F)
        Lam = disturbance_gains(tab.L, tab.powers, R, P, self.tail)
        # The hold law: the plan over a sliding window of N periods to e = 0, zero reference.
        N = self.hold_steps
        L_hold, _, powers = window_plan(self.Phi, self.Gamma, N)
        self.M_hold = (L_hold @ powers[N])[0]
        Lam_hold = disturbance_gains(L_hold, powers, np.array([N]), P, self.tail)[0]
        # The predictor, folded into the laws: u gets -A[c] . d - G[k, c] . d.
        self.A, self.Mu, Q = moment_predictor(n, h, self.means, self.slopes, P)
        self._Q = Q
        self.G_plan = np.einsum("kli,clid->kcd", Lam, Q)
        self.G_hold = np.einsum("li,clid->cd", Lam_hold, Q)
        # The weight of the first moment of u's own period in L_k Q_k (the phi part, solved for u).
        j = max(n - 2, 0)
        self.lam_plan = h * h * Lam[:, :, j].sum(axis=1) if n > 1 else np.zeros(K_f)
        self.lam_hold = h * h * float(Lam_hold[:, j].sum()) if n > 1 else 0.0
        self._rows = 0
        self._alloc(0)

    # ----------------------------------------------------------------- memory
    def _alloc(self, rows: int) -> None:
        n, depth = self.n, max(self.means, self.slopes) + 1
        self._rows = rows
        self._k_prev = np.full(rows, -1, dtype=np.int64)  # step of the last action, -1: none
        self._e_prev = np.zeros((rows, n))  # e_i at that step
        self._u_hist = np.zeros((rows, depth))  # the known inputs u_i(k-1), u_i(k-2), ...
        self._data = np.zeros((rows, self.means + self.slopes))  # [abar newest first | mu newest first]
        self._count = np.zeros(rows, dtype=np.int64)  # residuals seen in this episode (capped)
        self._normal = np.zeros((rows, 2, 2))  # least-squares normal equations of (theta, phi) ...
        self._rhs = np.zeros((rows, 2))
        self._ss = np.zeros(rows)  # ... the sum of squared innovations and the number of equations
        self._neq = np.zeros(rows)

    def reset(self, rows: np.ndarray | None = None) -> None:
        """Forget the residual history of every row (or of ``rows``): the next step starts a new episode."""
        if rows is None:
            self._alloc(self._rows)
            return
        rows = np.asarray(rows, dtype=np.int64)
        self._k_prev[rows] = -1
        self._count[rows] = 0
        self._data[rows] = 0.0
        self._normal[rows] = 0.0
        self._rhs[rows] = 0.0
        self._ss[rows] = 0.0
        self._neq[rows] = 0.0

    # ------------------------------------------------------------- estimator
    def _update(self, e: np.ndarray, k: np.ndarray) -> None:
        """Push the residual r_i(k-1) of every row whose last action was at step k - 1; restart the others.

        A row seen at any other step (a new episode, a skipped step) has no usable residual: its
        history is cleared, so the clock alone tells an episode's start (``reset`` need not be called)."""
        cont = (self._k_prev >= 0) & (k == self._k_prev + 1)
        every = bool(cont.all())
        if not every:
            restart = ~cont
            self._count[restart] = 0
            self._normal[restart] = 0.0
            self._rhs[restart] = 0.0
            self._ss[restart] = 0.0
            self._neq[restart] = 0.0
        if not self.estimator or not (every or cont.any()):
            return
        idx = slice(None) if every else np.flatnonzero(cont)
        h, n, m, s = self.h, self.n, self.means, self.slopes
        U = self._u_hist[idx]
        r = zoh_residual(e[idx], self._e_prev[idx], U[:, 0], self.Phi, self.Gamma)
        abar = r[:, n - 1] / h  # the period average of delta_i
        mu = (0.5 * h * r[:, n - 1] - r[:, n - 2]) / (h * h) if s else None  # its first moment
        data = self._data[idx]
        if self.gain_adaptation:
            self._accumulate(idx, data, U, abar, mu)
        data[:, 1:m] = data[:, : m - 1].copy()
        data[:, 0] = abar
        if s:
            data[:, m + 1 :] = data[:, m:-1].copy()
            data[:, m] = mu
        self._data[idx] = data
        self._count[idx] = np.minimum(self._count[idx] + 1, self.A.shape[0] - 1)

    def _accumulate(self, idx: Any, data: np.ndarray, U: np.ndarray, abar: np.ndarray, mu: np.ndarray | None) -> None:
        """Add the last period's equations for (theta, phi) (docs/sampled_robust.md, section 2): the full-order
        prediction's innovations, whose input-driven part is theta and phi times the known input's own innovation."""
        m, s, c = self.means, self.slopes, self.A.shape[0] - 1
        full = self._count[idx] >= c  # only a full-order prediction's error is the coupling's, not its order's
        if not full.any():
            return
        A, Mu = self.A[c], self.Mu[c]
        Ua, Us = U[:, 1 : 1 + m], U[:, 1 : 1 + s]  # the inputs of the data's periods
        x1 = np.stack([U[:, 0] - Ua @ A[:m], -(Us @ A[m:])], axis=1)
        y1 = abar - data @ A
        normal = x1[:, :, None] * x1[:, None, :]
        rhs = x1 * y1[:, None]
        ss = y1 * y1
        if s:
            x2 = np.stack([-(Ua @ Mu[:m]), U[:, 0] - Us @ Mu[m:]], axis=1)
            y2 = mu - data @ Mu
            normal += x2[:, :, None] * x2[:, None, :]
            rhs += x2 * y2[:, None]
            ss += y2 * y2
        normal[~full] = 0.0
        rhs[~full] = 0.0
        ss[~full] = 0.0
        self._normal[idx] += normal
        self._rhs[idx] += rhs
        self._ss[idx] += ss
        self._neq[idx] += np.where(full, 2.0 if s else 1.0, 0.0)

    def coupling(self) -> np.ndarray:
        """``(M, 2)``: (theta^, phi^) per row, the least-squares estimates of the input coupling
        delta_i = theta u_i + (smooth) over a period and mu_i = phi u_i + (smooth) for its first moment,
        clipped to [-gain_bound, gain_bound]; 0 without adaptation or data."""
        out = np.zeros((self._rows, 2))
        if not (self.estimator and self.gain_adaptation):
            return out
        N, b = self._normal, self._rhs
        a, d, off = N[:, 0, 0], N[:, 1, 1], N[:, 0, 1]
        ridge = 1e-12 * (a + d)  # keeps an unexcited direction at 0 rather than at noise / noise
        a, d = a + ridge, d + ridge
        det = a * d - off * off
        ok = det > 0.0
        safe = np.where(ok, det, 1.0)
        out[:, 0] = np.where(ok, (d * b[:, 0] - off * b[:, 1]) / safe, 0.0)
        out[:, 1] = np.where(ok, (a * b[:, 1] - off * b[:, 0]) / safe, 0.0)
        # Shrunk by the share of the innovations the input explains beyond what p regressors explain of
        # pure noise (R^2 - p / m over 1 - p / m, m equations): a coupling that explains nothing (rounding,
        # a smooth disturbance's prediction error, too few equations) is not applied.
        explained = np.einsum("mi,mi->m", out, b)
        r2 = np.divide(explained, self._ss, out=np.zeros_like(explained), where=self._ss > 0.0)
        p = 2.0 if self.slopes else 1.0
        chance = np.divide(p, self._neq, out=np.ones_like(r2), where=self._neq > p)
        share = np.clip((r2 - chance) / (1.0 - np.minimum(chance, 0.5)), 0.0, 1.0)
        return np.clip(out * share[:, None], -self.gain_bound, self.gain_bound)

    # ------------------------------------------------------------------ law
    def known_change(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        """A change of delta_i from period k-1 to period k known from a model rather than extrapolated
        (0 here; the delay-aware protocol predicts its neighbours' inputs with it), ``(M,)``."""
        return np.zeros(obs.shape[0])

    def control_input(self, obs: np.ndarray) -> np.ndarray:
        """u_i(k) for every row ``(M,)`` (eq. (3) of docs/sampled_robust.md); updates the residual history."""
        if obs.shape[0] != self._rows:
            self._alloc(obs.shape[0])
        e, e0 = obs[:, self._e], obs[:, self._e0]
        k = np.rint(obs[:, self._t] / self.h).astype(np.int64)
        self._update(e, k)
        before = k < self.K_f
        kk = np.minimum(np.maximum(k, 0), self.K_f - 1)  # np.clip is slower on small int arrays
        plan = np.einsum("mk,mk->m", self.P[kk], e0) - np.einsum("mk,mk->m", self.M[kk], e)
        hold = -(e @ self.M_hold)
        u = np.where(before, plan, hold)
        if self.estimator:
            c, d = self._count, self._data
            m, s = self.means, self.slopes
            if self.gain_adaptation:  # the input-driven part of the data, removed before extrapolating
                th = self.coupling()
                d = d - np.concatenate([th[:, :1] * self._u_hist[:, :m], th[:, 1:] * self._u_hist[:, :s]], axis=1)
            G = np.where(before[:, None], self.G_plan[kk, c], self.G_hold[c])
            predicted = np.einsum("md,md->m", G, d) + np.einsum("md,md->m", self.A[c], d)
            if self._onset_time > 0.0:  # the cancellation ramps in (class docstring)
                predicted = predicted * np.minimum(1.0, k * self.h / self._onset_time)
            u = u - predicted - self.known_change(obs, k)
            if self.gain_adaptation:  # ... and put back for u(k) itself: solve u = rest - theta u + lam phi u
                lam = np.where(before, self.lam_plan[kk], self.lam_hold)
                u = np.where(c >= 1, u / np.maximum(1.0 + th[:, 0] - lam * th[:, 1], DEN_MIN), u)
        self._k_prev[:] = k
        self._e_prev[...] = e
        self._u_hist[:, 1:] = self._u_hist[:, :-1].copy()
        self._u_hist[:, 0] = u
        return u

    def act(self, obs: np.ndarray) -> np.ndarray:
        u = self.control_input(obs)
        return (obs[:, self._ff] - u) / obs[:, self._beta]


def plant_model(spec: PolicySpec, discretization: str) -> tuple[str, int]:
    """``(model, substeps)`` of the one-period model: ``"auto"`` takes the spec's integrator (Euler: its
    substeps; RK4 and the exact integrator: the zero-order hold), and the zero-order hold where the spec
    does not know it."""
    integrator = spec.integrator
    substeps = int(spec.substeps or 1)
    if discretization == "auto":
        return ("euler", substeps) if integrator == "euler" else ("zoh", 1)
    if discretization == "zoh":
        return "zoh", 1
    if discretization == "euler":
        return "euler", substeps if integrator == "euler" else 1
    raise ValueError(f"discretization must be 'auto', 'zoh' or 'euler'; got {discretization!r}")
