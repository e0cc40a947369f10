"""Specified-time leaderless consensus by sampled motion planning: a *reconstruction* of the Zhao et al. family.

Original: Y. Zhao, Y. Liu, G. Wen, W. Ren, G. Chen, "Designing distributed specified-time consensus
protocols for linear multiagent systems over directed graphs", IEEE Trans. Automatic Control 64(7)
(2019) 2945-2952. Reconstructed from the structure in the reference notes (section 5), not from the
original text.

Idea (why it reaches agreement by t_f). Sample at t_0 = 0 < t_1 < ... -> t_f, h_k = t_{k+1} - t_k, and
on [t_k, t_{k+1}) apply the minimum-energy input

    v_i(t) = -c B^T e^{A^T (t_{k+1} - t)} W(h_k)^{-1} e^{A h_k} sum_j a_ij (x_i(t_k) - x_j(t_k)),
    W(h) = int_0^h e^{A tau} B B^T e^{A^T tau} dtau   (controllability Gramian of the chain).

It steers x_i(t_{k+1}) = e^{A h_k} (x_i(t_k) + c d_i(t_k)), d_i = sum_j a_ij (x_j - x_i). In the free-motion
coordinates z_i = e^{-A t} x_i this is one step of discrete consensus z(k+1) = (I - c L) z(k), a stochastic
matrix for 0 < c < 1 / (max in-degree); infinitely many steps happen before t_f, so z_i(t_f) = the
left-null-vector average of z(0), x_i(t_f) = e^{A t_f} of it. The leader plays no part: the
``disagreement`` field excludes the leader's edge.

Gramian of the chain (closed form, 1-based i, j): W_ij(h) = h^{2n-i-j+1} / ((n-i)! (n-j)! (2n-i-j+1)),
since e^{A tau} B = [tau^{n-1}/(n-1)!, ..., tau, 1]^T. W(h) = S W(1) S with S = diag(h^{n-i+1/2}), which is
how it is inverted here (W(1) is a scaled Hilbert matrix; the h-scaling is kept out of the solve).

Sampled implementation choices (ours, exposed):
* the sample times are snapped to the control grid (an agent acts at multiples of dt) and sampling stops
  once an interval is shorter than ``min_steps`` control periods (default n: a single-input chain needs n
  held inputs to reach an arbitrary state); from then on v = 0;
* ``discretization`` says what the plan assumes between control instants:
  ``"continuous"`` is the formula above, evaluated once per control step (at its middle, ``evaluate="mid"``,
  or its start, ``"left"``) and held; ``"euler"`` / ``"zoh"`` are the same minimum-energy plan for the
  sampled chain x+ = Phi x + Gamma v (forward Euler: Phi = I + dt A, Gamma = dt B, the paper's numerics and
  the env's default; or the exact zero-order hold), with the discrete Gramian
  W_d = sum_l Phi^l Gamma Gamma^T Phi^{lT} and v_l = c Gamma^T Phi^{T(m-1-l)} W_d^{-1} Phi^m d_i(t_k).
  Default ``"euler"``. Why: the plan's inputs grow like d / h_k^n, and the continuous formula's
  sampling error, relative to the disagreement, grows like dt / h_k, so on the paper's graphs it diverges
  unless sampling is cut early with a coarse ``eps_stop``, while ``"euler"`` lands close to x* (the
  remainder is Euler's own free-motion error, (I + dt A)^m != e^{A m dt}); numbers in docs/measurements.md;
* once an agent's sampled disagreement ||d_i(t_k)|| < ``eps_stop`` it applies v_i = 0 on that interval.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from math import factorial
from typing import Any, ClassVar

import numpy as np

from ptc_env.chain import chain_matrices, zoh

from ..policy import Policy
from ..registry import register

__all__ = ["DISCRETIZATIONS", "gramian", "sample_times", "SpecifiedTimeMP"]

DISCRETIZATIONS = ("continuous", "euler", "zoh")

CITATION = (
    "Y. Zhao, Y. Liu, G. Wen, W. Ren, G. Chen, Designing distributed specified-time consensus protocols for "
    "linear multiagent systems over directed graphs, IEEE Trans. Automatic Control 64(7) (2019) 2945-2952"
)


def gramian(order: int, h: float) -> np.ndarray:
    """Controllability Gramian W(h) of the n-integrator chain, closed form (module docstring)."""
    n = int(order)
    i = np.arange(1, n + 1)
    p = 2 * n - i[:, None] - i[None, :] + 1
    fact = np.array([factorial(n - k) for k in i], dtype=float)
    return h**p / (fact[:, None] * fact[None, :] * p)


def _expA(order: int, h: float) -> np.ndarray:
    """e^{A h} of the chain: [i, j] = h^{j-i}/(j-i)!, j >= i."""
    n = int(order)
    E = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            E[i, j] = h ** (j - i) / factorial(j - i)
    return E


def _step_model(order: int, dt: float, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """One control step of the chain under a held input: x+ = Phi x + Gamma v (Euler or exact ZOH)."""
    if kind == "euler":
        A, B = chain_matrices(order)
        return np.eye(order) + dt * A, dt * B
    return zoh(order, dt)


def sample_times(
    t_f: float,
    kind: str | Callable[[int], float] | Sequence[float] = "harmonic",
    *,
    ratio: float = 0.5,
    k_max: int = 100_000,
) -> np.ndarray:
    """Continuous-time sampling sequence t_0 = 0 < t_1 < ... < t_f (before snapping to the grid).

    ``"harmonic"``: t_k = t_f k / (k+1). ``"geometric"``: t_k = t_f (1 - ratio^k); its h_k = t_f ratio^k (1 - ratio)
    shrinks so fast that W(h_k)^{-1} ~ h_k^{-(2n-1)} overflows double precision after a few hundred samples
    (here it is only cut by the grid). A callable k -> t_k or an explicit increasing sequence is used as given.
    Generation stops at k_max samples or when t_k stops increasing in floating point.
    """
    if isinstance(kind, str):
        if kind == "harmonic":

            def f(k: int) -> float:
                return t_f * k / (k + 1)
        elif kind == "geometric":
            if not 0 < ratio < 1:
                raise ValueError(f"geometric sampling needs 0 < ratio < 1; got {ratio!r}")

            def f(k: int) -> float:
                return t_f * (1.0 - ratio**k)
        else:
            raise ValueError(f"sampling must be 'harmonic', 'geometric', a callable or a sequence; got {kind!r}")
    elif callable(kind):
        f = kind  # type: ignore[assignment]
    else:
        ts = np.asarray(kind, dtype=float)
        if ts.ndim != 1 or ts[0] != 0 or np.any(np.diff(ts) <= 0) or ts[-1] > t_f:
            raise ValueError("an explicit sampling sequence must start at 0, increase strictly and stay <= t_f")
        return ts
    out = [0.0]
    for k in range(1, k_max):
        tk = float(f(k))
        if not tk > out[-1] or tk >= t_f:
            break
        out.append(tk)
    return np.array(out)


@register("specified_time_mp")
class SpecifiedTimeMP(Policy):
    """Leaderless specified-time consensus by sampled Gramian motion planning (reconstruction).

    RECONSTRUCTION of the Zhao, Liu, Wen, Ren, Chen (IEEE TAC 2019) family, not the original protocol
    (module docstring). Leaderless: the followers agree, at t_f, on e^{A t_f} times the left-null-vector
    average of their initial states, not on the leader.

    Observation fields: ``disagreement`` (opt-in: sum_j a_ij (x_j - x_i), the leaderless error; note the sign
    is opposite to the sum in the formula), ``t``, ``beta`` (the in-degree check), and optionally
    ``leader_weight`` (b_i, for the exact in-degree beta_i - b_i).

    Gains and numerics: ``c`` (default 0.45, valid for in-degree <= 2; checked per agent at the first call:
    c * in-degree_i >= 1 raises ValueError when b_i is observed, c * beta_i >= 1 only warns otherwise),
    ``sampling`` (``"harmonic"`` default, ``"geometric"`` with ``ratio``, a callable or a sequence),
    ``min_steps`` (shortest interval in control periods, default n), ``eps_stop`` (default 1e-9),
    ``discretization`` (``"euler"`` default, ``"zoh"`` or ``"continuous"``, module docstring) and
    ``evaluate`` (``"mid"`` default or ``"left"``, for ``"continuous"`` only).

    Inputs are large (max_abs_v in the main job's table, results/compare/summary.md): an env with a finite
    ``action_bound`` below that clips the plan, and the clipped plan diverges.
    """

    required_fields = ("disagreement", "t", "beta")
    leaderless: ClassVar[bool] = True
    reconstruction: ClassVar[bool] = True
    citation: ClassVar[str] = CITATION

    def __init__(
        self,
        env_or_spec: Any,
        *,
        c: float = 0.45,
        sampling: str | Callable[[int], float] | Sequence[float] = "harmonic",
        ratio: float = 0.5,
        min_steps: int | None = None,
        eps_stop: float = 1e-9,
        evaluate: str = "mid",
        discretization: str = "euler",
    ) -> None:
        super().__init__(env_or_spec)
        if not c > 0:
            raise ValueError(f"c must be > 0; got {c!r}")
        if evaluate not in ("mid", "left"):
            raise ValueError(f"evaluate must be 'mid' or 'left'; got {evaluate!r}")
        min_steps = self.n if min_steps is None else int(min_steps)
        if min_steps < 1:
            raise ValueError(f"min_steps must be >= 1; got {min_steps!r}")
        self.c, self.eps_stop, self.evaluate = float(c), float(eps_stop), evaluate
        self.min_steps = int(min_steps)
        if discretization not in DISCRETIZATIONS:
            raise ValueError(f"discretization must be one of {DISCRETIZATIONS}; got {discretization!r}")
        self.discretization = discretization
        n, dt, t_f = self.n, self.spec.dt, self.spec.t_f
        # Snap to the control grid; keep only intervals of at least min_steps periods.
        grid = np.round(sample_times(t_f, sampling, ratio=ratio) / dt).astype(np.int64)
        J = [int(grid[0])]
        for j in grid[1:]:
            if j - J[-1] < self.min_steps:
                break  # h_k < min_steps * dt: the sampled controller cannot realise the plan; stop
            J.append(int(j))
        self.sample_index = np.array(J, dtype=np.int64)  # J_k: t_k = J_k dt
        # Per interval k: M_k = c W_k^{-1} e^{A h_k} (so q_i = M_k d_i(t_k) is held), and per control step j
        # the row G_j with v_i(j) = G_j . q_i: G_j = B^T e^{A^T (t_{k+1} - t_j)} for the continuous formula.
        self._M = np.zeros((max(len(J) - 1, 0), n, n))
        self._G = np.zeros((int(self.sample_index[-1]), n))
        powers = n - np.arange(n) - 0.5  # W(h) = S W(1) S, S = diag(h^{n-i+1/2}), 1-based i
        fact = np.array([factorial(n - 1 - k) for k in range(n)], dtype=float)
        for k in range(len(J) - 1):
            m = J[k + 1] - J[k]
            h = m * dt
            S = h**powers
            if discretization == "continuous":
                sigma = (m - np.arange(m)) * dt - (0.5 * dt if evaluate == "mid" else 0.0)
                G = sigma[:, None] ** np.arange(n - 1, -1, -1)[None, :] / fact[None, :]
                W_scaled = gramian(n, 1.0)
                drift = _expA(n, h)
            else:
                Phi, Gamma = _step_model(n, dt, discretization)
                G = np.empty((m, n))
                row = Gamma.copy()  # Gamma^T (Phi^T)^p, p = m-1-l, built from the end of the interval
                for p in range(m):
                    G[m - 1 - p] = row
                    row = row @ Phi.T
                # W_d = sum_l Phi^{m-1-l} Gamma Gamma^T Phi^{T(m-1-l)} = sum_l G_l^T G_l (rows are Gamma^T Phi^{Tp})
                W_scaled = (G / S[None, :]).T @ (G / S[None, :])
                drift = np.linalg.matrix_power(Phi, m)
            self._M[k] = self.c * (np.linalg.solve(W_scaled, np.diag(1.0 / S)) / S[:, None]) @ drift
            self._G[J[k] : J[k + 1]] = G
        self._checked = False
        self._k = np.zeros(0, dtype=np.int64)
        self._q = np.zeros((0, n))

    def reset(self, rows: np.ndarray | None = None) -> None:
        if rows is None:
            self._k = np.zeros(0, dtype=np.int64)
            self._q = np.zeros((0, self.n))
        elif self._k.size:
            self._k[rows] = -1

    def _check_c(self, obs: np.ndarray) -> None:
        beta = np.atleast_1d(self.field(obs, "beta"))
        if "leader_weight" in self.spec.slices:
            indeg = beta - np.atleast_1d(self.field(obs, "leader_weight"))
            if np.any(self.c * indeg >= 1):
                raise ValueError(
                    f"specified_time_mp needs 0 < c < 1/(max in-degree); c = {self.c} but an agent has in-degree "
                    f"{indeg.max():g} (c * in-degree = {self.c * indeg.max():g} >= 1)"
                )
        elif np.any(self.c * beta >= 1):
            warnings.warn(
                f"specified_time_mp: c * beta_i = {self.c * beta.max():g} >= 1 for some agent; the condition is "
                "c < 1/in-degree with in-degree = beta_i - b_i (add observation field 'leader_weight' to check it)",
                stacklevel=3,
            )
        self._checked = True

    def act(self, obs: np.ndarray) -> np.ndarray:
        M = obs.shape[0]
        if not self._checked:
            self._check_c(obs)
        if self._k.shape[0] != M:
            self._k = np.full(M, -1, dtype=np.int64)
            self._q = np.zeros((M, self.n))
        dt = self.spec.dt
        j = np.rint(np.atleast_1d(self.field(obs, "t")) / dt).astype(np.int64)
        # Interval of each row: J_k <= j < J_{k+1}; -1 / n_intervals mean outside the planned samples.
        k = np.searchsorted(self.sample_index, j, side="right") - 1
        n_int = self._M.shape[0]
        inside = (k >= 0) & (k < n_int)
        new = inside & (k != self._k)
        if np.any(new):  # sample d_i(t_k) and hold q_i = c M_k d_i for the interval
            d = self.field(obs, "disagreement")[new]
            q = np.einsum("mab,mb->ma", self._M[k[new]], d)
            small = np.linalg.norm(d, axis=1) < self.eps_stop
            q[small] = 0.0
            self._q[new] = q
            self._k[new] = k[new]
        # minimum/maximum: np.clip is slower on small int arrays
        G = self._G[np.minimum(np.maximum(j, 0), self._G.shape[0] - 1)] if self._G.shape[0] else np.zeros_like(self._q)
        v = np.sum(G * self._q, axis=1)
        return np.where(inside, v, 0.0)
