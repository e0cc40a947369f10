"""Time base generators (TBGs): the polynomial references that make the consensus error vanish at t_f.

A collection of n TBGs of order r = 2n + 1 (Definition 2, eq. hfunction) satisfies
h_k^{(j)}(0) = [j = k-1] and h_k^{(j)}(t_f) = 0 for j = 0..n. In the normalized time s = t / t_f,

    h_k(t) = t_f^{k-1} phi_k(s),   phi_k(s) = s^{k-1}/(k-1)! + sum_{i=n+1}^{2n+1} d_{k,i} s^i,

so the initial conditions hold by construction and the n+1 unknowns d_{k,i} are fixed by
phi_k^{(j)}(1) = 0, j = 0..n. They are solved once per order in exact rational arithmetic, which
reproduces the paper's h_1, h_2, h_3 for n = 3 digit for digit. H(t) (eq. defH) stacks the
derivatives 0..n-1 and K_t(t) = [h_1^{(n)} ... h_n^{(n)}] (Theorem 1); both are exactly zero for
t >= t_f, and dH/dt = A H + B K_t (eq. formula_BKt).
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import cache

import numpy as np

from .time_grid import common_time

__all__ = ["TBG", "tbg_coefficients", "tracking_error", "tracking_terms"]


def _solve_exact(a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Gauss-Jordan elimination over the rationals (the systems are tiny and must be exact)."""
    m = len(b)
    rows = [row[:] + [rhs] for row, rhs in zip(a, b)]
    for col in range(m):
        pivot = next(r for r in range(col, m) if rows[r][col] != 0)
        rows[col], rows[pivot] = rows[pivot], rows[col]
        p = rows[col][col]
        rows[col] = [v / p for v in rows[col]]
        for r in range(m):
            if r != col and rows[r][col] != 0:
                f = rows[r][col]
                rows[r] = [vr - f * vc for vr, vc in zip(rows[r], rows[col])]
    return [rows[r][m] for r in range(m)]


def _falling(p: int, j: int) -> int:
    """p (p-1) ... (p-j+1): the factor d^j/ds^j brings down from s^p."""
    out = 1
    for q in range(j):
        out *= p - q
    return out


@cache
def _exact_coefficients(n: int) -> tuple[tuple[Fraction, ...], ...]:
    degree = 2 * n + 1
    free = list(range(n + 1, degree + 1))
    coeffs = []
    for k in range(1, n + 1):
        # phi_k^{(j)}(1) = 0: the fixed term s^{k-1}/(k-1)! moves to the right-hand side.
        a = [[Fraction(_falling(p, j)) for p in free] for j in range(n + 1)]
        rhs = [-Fraction(_falling(k - 1, j), math.factorial(k - 1)) for j in range(n + 1)]
        d = _solve_exact(a, rhs)
        c = [Fraction(0)] * (degree + 1)
        c[k - 1] = Fraction(1, math.factorial(k - 1))
        for p, dp in zip(free, d):
            c[p] = dp
        coeffs.append(tuple(c))
    return tuple(coeffs)


def tbg_coefficients(order: int) -> np.ndarray:
    """Coefficients of phi_k(s) in powers of s: array ``(n, 2n+2)``, entry ``[k-1, p]`` multiplies s^p."""
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an integer >= 1; got {order!r}")
    return np.array(_exact_coefficients(int(order)), dtype=float)


def _deflate(poly: list[Fraction], m: int) -> list[Fraction]:
    """p(s) / (1 - s)^m for a polynomial (ascending coefficients) with a root of order >= m at s = 1."""
    p = poly[:]
    for _ in range(m):
        # Synthetic division by (s - 1), from the top coefficient down; the remainder must vanish.
        quotient = [Fraction(0)] * (len(p) - 1)
        carry = Fraction(0)
        for i in range(len(p) - 1, 0, -1):
            carry = p[i] + carry
            quotient[i - 1] = carry
        if p[0] + carry != 0:
            raise ArithmeticError("polynomial is not divisible by (1 - s)")
        p = [-q for q in quotient]  # (s - 1) r(s) = (1 - s)(-r(s))
    return p


@cache
def _factored_derivatives(n: int) -> tuple[tuple[tuple[Fraction, ...], ...], ...]:
    """q[j][k] with phi_k^{(j)}(s) = (1 - s)^{n+1-j} q_{k,j}(s), deg q = n: the factored form is well
    conditioned near s = 1, where the power basis loses digits to cancellation (docs/measurements.md)."""
    out = []
    for j in range(n + 1):
        row = []
        for c in _exact_coefficients(n):
            d = [c[p] * _falling(p, j) for p in range(j, len(c))]
            q = _deflate(d, n + 1 - j)
            row.append(tuple(q[: n + 1]) + (Fraction(0),) * (n + 1 - len(q)))
        out.append(tuple(row))
    return tuple(out)


class TBG:
    """The n TBGs of order 2n+1 for settling time ``t_f``, evaluated on arrays of times.

    ``derivatives(t, m)[..., j, k-1] = h_k^{(j)}(t)``; ``H(t)`` is ``(..., n, n)`` (eq. defH),
    ``K_t(t)`` is ``(..., n)`` (Theorem 1) and ``reference(t, e0) = H(t) e0`` is the TBG reference
    trajectory e^{f*}_i(t) of the consensus error. Times outside ``[0, t_f)`` give exact zeros (for
    ``t >= t_f``, Definition 1); negative times are treated as 0.
    """

    def __init__(self, order: int, t_f: float, dt: float | None = None) -> None:
        if not np.isfinite(t_f) or t_f <= 0:
            raise ValueError(f"t_f must be a finite number > 0; got {t_f!r}")
        if dt is not None and not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 or None; got {dt!r}")
        self.order = int(order)
        self.t_f = float(t_f)
        # With the control period: rows that share one grid time k dt are read from blocks of the grid
        # evaluated at once (a control loop asks for one time per step; a block costs about one step).
        self.dt = None if dt is None else float(dt)
        self._blocks: dict[int, tuple[int, np.ndarray]] = {}
        n = self.order
        self._phi = tbg_coefficients(order)  # (n, 2n+2): phi_k in powers of s
        # h_k^{(j)}(t) = t_f^{k-1-j} phi_k^{(j)}(s) = t_f^{k-1-j} (1 - s)^{n+1-j} q_{k,j}(s): stored as
        # coef[j, p, k] (the t_f factors folded in) for one contraction with the powers of s.
        q = np.array(_factored_derivatives(n), dtype=float)  # (n+1, n, n+1): [j, k, p]
        scale = self.t_f ** (np.arange(n)[None, :] - np.arange(n + 1)[:, None])  # [j, k]
        coef = (q * scale[:, :, None]).transpose(2, 0, 1)  # [p, j, k]
        self._coef = [np.ascontiguousarray(coef[:, : m + 1, :].reshape(n + 1, (m + 1) * n)) for m in range(n + 1)]
        self._mult = np.arange(n + 1, 0, -1, dtype=float)[:, None]  # multiplicity n+1-j of the root at s = 1
        self._powers = np.arange(n + 1, dtype=float)

    def derivatives(self, t: np.ndarray | float, m: int | None = None) -> np.ndarray:
        """``h_k^{(j)}(t)`` for j = 0..m (default m = n), shape ``t.shape + (m+1, n)`` (read-only: it may be a
        broadcast view)."""
        m = self.order if m is None else m
        if not 0 <= m <= self.order:
            raise ValueError(f"m must be in [0, {self.order}]; got {m}")
        t = np.asarray(t, dtype=float)
        t0 = common_time(t) if t.ndim == 1 and t.shape[0] > 2 else None
        if t0 is not None:
            # Every row at one time (all agents of environments in lockstep): read the row from a block of
            # the control grid, or evaluate two rows, which round exactly as many do (one row would take
            # another matmul kernel); then repeat it.
            row = self._grid_row(t0, m) if self.dt is not None else None
            if row is None:
                row = self.derivatives(t[:2], m)[0]
            view = np.ndarray(t.shape + row.shape, row.dtype, row, 0, (0,) + row.strides)
            view.flags.writeable = False
            return view
        s = np.minimum(np.maximum(t / self.t_f, 0.0), 1.0)  # divided: t_f / t_f is exactly 1
        # One matmul per call (cheap enough for every control step of a 60,000-step rollout). For
        # t >= t_f, s = 1 and the factor (1 - s)^{n+1-j} >= 1 of every row is an exact zero.
        out = ((s[..., None] ** self._powers) @ self._coef[m]).reshape(t.shape + (m + 1, self.order))
        out *= (1.0 - s)[..., None, None] ** self._mult[: m + 1]
        return out

    def _grid_row(self, t0: float, m: int) -> np.ndarray | None:
        """``derivatives`` at ``t0`` from its block of the grid k dt (the general path on distinct times, whose
        rows round as the two-row evaluation does), or None if ``t0`` is not a grid time."""
        dt = self.dt
        if not math.isfinite(t0):
            return None
        k = round(t0 / dt)
        if k < 0 or k * dt != t0:  # the environment's clock is k dt, a product: a grid time matches exactly
            return None
        start, block = self._blocks.get(m, (-1, None))
        if block is None or not start <= k < start + block.shape[0]:
            rows = max(8, min(1024, 65536 // ((m + 1) * self.order)))
            start = k - k % rows
            block = self.derivatives(np.arange(start, start + rows) * dt, m)
            self._blocks[m] = (start, block)
        return block[k - start]

    def H(self, t: np.ndarray | float) -> np.ndarray:
        """H(t), eq. defH: row j holds the j-th derivatives of h_1..h_n."""
        return self.derivatives(t, self.order - 1)

    def K_t(self, t: np.ndarray | float) -> np.ndarray:
        """K_t(t) = [h_1^{(n)}(t), ..., h_n^{(n)}(t)] (Theorem 1)."""
        return self.derivatives(t, self.order)[..., self.order, :]

    def reference(self, t: np.ndarray | float, e0: np.ndarray) -> np.ndarray:
        """TBG reference H(t) e0 for initial errors ``e0`` of shape ``(..., n)``: shape ``t.shape + e0.shape``."""
        H = self.H(t)
        return np.einsum("...jk,ik->...ij", H, np.asarray(e0, dtype=float).reshape(-1, self.order)).reshape(
            np.shape(t) + np.shape(e0)
        )


def tracking_terms(D: np.ndarray, e: np.ndarray, e0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(xi, K_t(t) e(0))`` from ``D = derivatives(t)`` ``(..., n+1, n)``: the tracking error of
    :func:`tracking_error` and the feed-forward term of Theorem 1, from one contraction of D with e(0)
    (its rows round as the two separate products do)."""
    HE = np.einsum("...jk,...k->...j", D, e0)
    return e - HE[..., :-1], HE[..., -1]


def tracking_error(H: np.ndarray, e: np.ndarray, e0: np.ndarray) -> np.ndarray:
    """xi = e - H(t) e(0) (eq. tracking_error_TBG_STC): the error's distance from its TBG reference.

    ``H`` ``(..., n, n)`` from :meth:`TBG.H` (or the first n rows of :meth:`TBG.derivatives`), ``e`` and
    ``e0`` ``(..., n)`` broadcastable against it (one row per agent, or times x agents)."""
    return e - np.einsum("...jk,...k->...j", H, e0)
