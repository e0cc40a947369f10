"""The physics substeps of one control step, compiled: every substep of every agent of every environment in one call.

:class:`ptc_env.core.BatchSim` advances the follower chains ``substeps`` times per control step. In numpy
that is a Python loop of a few array operations per substep and RK4 stage, each on ``B x N`` numbers, so at
the sizes training uses the per-call overhead is the cost, not the arithmetic. This module runs the same
loop as one numba function for the configurations it knows: the models the project ships (integrator
chains, the paper's f_i, g_i and their mismatched plants), every built-in disturbance family, the three
integrators, either action mode, and a leader that moves without an input. The arithmetic is the numpy
path's, operation for operation and in the same order, so the two differ only where a math library's
``sin`` does (an ulp); ``tests/test_kernel.py`` holds them together over whole episodes.

Anything else (a user's f, g or disturbance callable, a subclass of a built-in, a leader input u_l(t)) takes
the numpy path, which stays the reference. :func:`plan` says which path a configuration takes and why;
``BatchSim.backend`` reports it, ``BatchSim(backend="numpy")`` or ``PTC_ENV_BACKEND=numpy`` forces numpy.
Without numba installed everything runs on numpy. The compiled code is cached on disk (numba's
``cache=True``), so a process compiles it only once per machine and later processes load it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .disturbances import BoundedRandom, Constant, Disturbance, NoDisturbance, PaperDisturbance, Sinusoid
from .dynamics import AgentModels, MismatchedF, MismatchedG, NormalForm, paper_f

__all__ = ["BACKENDS", "KernelPlan", "available", "plan", "advance", "free_chain", "lu_solve", "warm_up", "work_size"]

BACKENDS = ("auto", "numpy", "numba")
_ENV_VAR = "PTC_ENV_BACKEND"

# Codes the compiled loop branches on.
_INTEGRATORS = {"euler": 0, "rk4": 1, "exact": 2}
_LINEAR, _V_TRANSFORM, _RAW_U = 0, 1, 2  # w = v + rho; w = f_p + g_p (v - f)/g + rho; w = f_p + g_p u + rho
_F_ZERO, _F_PAPER = 0, 1
_D_NONE, _D_PAPER, _D_CONSTANT, _D_SINUSOID, _D_BOUNDED = 0, 1, 2, 3, 4


def available() -> bool:
    """Whether the compiled path can run here: numba is installed (it is imported at the first compiled step)."""
    return importlib.util.find_spec("numba") is not None


@dataclass(frozen=True, eq=False)
class KernelPlan:
    """What the compiled loop needs of one configuration: codes and per-agent model constants.

    ``models`` is ``(N, 8)``: follower i's (f kind, f scale, f offset, g) of the nominal model, then of the
    plant, for f_i(x) = f_scale base(x) + f_offset with a constant g_i (zeros where the plant is the
    model: the transformation cancels it). ``keys`` orders the disturbance's parameters as the kernel reads them.
    """

    integrator: int
    mode: int
    models: np.ndarray
    disturbance: int
    d_const: np.ndarray
    keys: tuple[str, ...]


def _model_constants(model: NormalForm) -> tuple[int, float, float, float] | None:
    """(f kind, f scale, f offset, g) of a model the kernel knows, or None. The scale and offset reproduce
    :class:`~ptc_env.dynamics.MismatchedF`'s ``scale * f + offset``; 1 and 0 leave f's value unchanged."""
    f, g = model.f, model.g
    scale, offset = 1.0, 0.0
    if type(f) is MismatchedF:  # one level of mismatch around a model the kernel knows
        scale, offset, f = float(f.scale), float(f.offset), f.model.f
    if type(g) is MismatchedG:
        if callable(g.model.g):
            return None
        g = float(g.scale) * g.model.g  # MismatchedG's scale * g, the same product
    if callable(g) or not (f is None or f is paper_f):
        return None
    return (_F_ZERO if f is None else _F_PAPER), scale, offset, float(g)


def _models(models: AgentModels, order: int) -> np.ndarray | None:
    """Per-follower constants ``(4, N)`` (kind, scale, offset, g), or None if a model is not one the kernel knows."""
    rows = []
    for m in models.models:
        consts = _model_constants(m)
        if consts is None or (consts[0] == _F_PAPER and order < 3):
            return None
        rows.append(consts)
    return np.array(rows, dtype=float)[models.assignment].T


def _disturbance(d: Disturbance) -> tuple[int, np.ndarray, tuple[str, ...]] | None:
    """(code, constants, parameter keys) of a built-in disturbance; None for anything else."""
    kind = type(d)
    if kind is NoDisturbance:
        return _D_NONE, np.zeros(1), ()
    if kind is PaperDisturbance:
        return _D_PAPER, np.array([d.omega]), ("alpha",)
    if kind is Constant:
        return _D_CONSTANT, np.array([d.c]), ()
    if kind is Sinusoid:
        return _D_SINUSOID, np.array([d.amplitude, d.omega, d.bias]), ("cos_phi", "sin_phi")
    if kind is BoundedRandom:
        keys = tuple(k for c in range(d.components) for k in (f"omega{c}", f"phi{c}"))
        return _D_BOUNDED, np.array([d.bound_ / d.components, float(d.components)]), keys
    return None


def plan(
    *, integrator: str, action_mode: str, agents: AgentModels, plant: AgentModels, disturbance: Disturbance,
    order: int, backend: str = "auto",
) -> tuple[KernelPlan | None, str]:  # fmt: skip
    """The compiled loop's plan for a configuration and why, or ``(None, reason)`` where numpy runs it."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    if backend == "auto":
        backend = os.environ.get(_ENV_VAR, "auto") or "auto"
        if backend not in BACKENDS:
            raise ValueError(f"{_ENV_VAR} must be one of {BACKENDS}; got {backend!r}")
    if backend == "numpy":
        return None, "numpy requested"
    if not available():
        if backend == "numba":
            raise ValueError("backend='numba' needs numba, which is not installed: pip install numba")
        return None, "numba not installed"
    dist = _disturbance(disturbance)
    linear = action_mode == "v" and plant is agents
    nominal = _models(agents, order) if not linear else np.zeros((4, agents.n_followers))
    true = _models(plant, order) if not linear else nominal
    if dist is None or nominal is None or true is None:
        what = "disturbance" if dist is None else "agent model"
        if backend == "numba":
            raise ValueError(f"backend='numba' supports the built-in models and disturbances; this {what} is not one")
        return None, f"a user {what} (callables run in numpy)"
    mode = _LINEAR if linear else (_V_TRANSFORM if action_mode == "v" else _RAW_U)
    models = np.ascontiguousarray(np.concatenate([nominal, true]).T)
    return KernelPlan(_INTEGRATORS[integrator], mode, models, dist[0], dist[1], dist[2]), "numba"


def advance(  # many parameters by design: a compiled kernel takes plain arrays and scalars, no objects
    p: KernelPlan, S: np.ndarray, rows: int, B: int, n: int, V: np.ndarray, U: np.ndarray, P: np.ndarray,
    t0: np.ndarray, k: np.ndarray, dt: float, substeps: int, Phi: np.ndarray, Gamma: np.ndarray, work: np.ndarray,
) -> None:  # fmt: skip
    """All ``substeps`` physics steps of one control step for ``rows`` chains of ``B`` environments, in place.

    ``S`` is the ``(rows, n * B)`` state buffer (x_{i,j} of environment b at ``S[i, j * B + b]``), ``V`` and
    ``U`` ``(rows, >= B)`` the held inputs, ``P`` ``(len(keys), rows, >= B)`` the disturbance's parameters,
    ``work`` scratch of :func:`work_size` floats, kept by the caller: a fresh megabyte per step would cost
    more page faults than the step's arithmetic.
    """
    _compiled("loop")(S, rows, B, n, V, U, P, t0, k, float(dt), int(substeps), p.integrator, p.mode, p.models,
                      p.disturbance, p.d_const, Phi, Gamma, work)  # fmt: skip


def work_size(n: int, B: int) -> int:
    """Floats of scratch :func:`advance` needs for chains of order n in B environments."""
    return (14 + 4 * n) * B


def free_chain(p: KernelPlan) -> KernelPlan:
    """The plan of a chain with no input and no disturbance (a leader without u_l), same integrator."""
    return dataclasses.replace(p, mode=_LINEAR, disturbance=_D_NONE)


def warm_up() -> None:
    """Compile the loop, or load it from numba's on-disk cache, so that no control step pays for it."""
    if available():
        _compiled("loop")


_COMPILED: dict[str, Callable[..., None]] = {}


def _compiled(name: str) -> Callable[..., None]:
    """A compiled function of this module, made at the first call of a process (numba is imported only where it
    runs) and loaded from numba's on-disk cache when an earlier process compiled it."""
    if not _COMPILED:
        import numba

        def jit(fn: Any, inline: str = "never") -> Any:
            return numba.njit(cache=True, nogil=True, error_model="numpy", inline=inline)(fn)

        # The loop's helpers are resolved as module globals when it compiles: they must be compiled first.
        module = globals()
        for helper in ("_rho", "_w", "_env_trig", "_times", "_input"):
            module[helper] = jit(module[helper], inline="always")
        loop, solve = jit(_loop), jit(_lu_solve)
        z, i64 = np.zeros((1, 2)), np.zeros(2, dtype=np.int64)
        loop(z, 1, 2, 1, z, z, np.zeros((1, 1, 2)), np.zeros(2), i64, 1.0, 1, 1, 0, np.zeros((1, 8)), 0,
             np.zeros(1), np.ones((1, 1)), np.ones(1), np.zeros(work_size(1, 2)))  # fmt: skip
        solve(np.ones((1, 1)), np.zeros(1, dtype=np.int32), z, z.copy(), 2)  # the types BatchSim passes
        _COMPILED.update(loop=loop, solve=solve)
    return _COMPILED[name]


def lu_solve(lu: np.ndarray, piv: np.ndarray, rhs: np.ndarray, out: np.ndarray, B: int) -> None:
    """out[:, :B] = A^{-1} rhs[:, :B] from ``scipy.linalg.lu_factor``'s (lu, piv) of A, compiled.

    The loop solve of ``comm_delay=0`` is a few hundred flops per step; through LAPACK it runs on a BLAS thread
    pool that, beside torch's, can stall for milliseconds on two cores. Substitution needs no pool.
    """
    _compiled("solve")(lu, piv, rhs, out, B)


def _lu_solve(lu, piv, rhs, out, B):  # noqa: ANN001, ANN202 - compiled
    """LAPACK getrs's three steps, each over the contiguous environment axis: the row interchanges of getrf in
    order, L y = P b (unit diagonal), then U x = y."""
    N = lu.shape[0]
    for i in range(N):
        for c in range(B):
            out[i, c] = rhs[i, c]
    for i in range(N):
        p = piv[i]
        if p != i:
            for c in range(B):
                out[i, c], out[p, c] = out[p, c], out[i, c]
    for i in range(N):
        for j in range(i):
            for c in range(B):
                out[i, c] = out[i, c] - lu[i, j] * out[j, c]
    for i in range(N - 1, -1, -1):
        for j in range(i + 1, N):
            for c in range(B):
                out[i, c] = out[i, c] - lu[i, j] * out[j, c]
        for c in range(B):
            out[i, c] = out[i, c] / lu[i, i]


def _rho(code: int, c: np.ndarray, P: np.ndarray, i: int, b: int, t: float, sw: float, cw: float) -> float:
    """rho_i(t) of environment b; ``sw``, ``cw`` = sin, cos of omega t, computed once per environment."""
    if code == _D_PAPER:
        return P[0, i, b] * (1.0 + sw)
    if code == _D_CONSTANT:
        return c[0]
    if code == _D_SINUSOID:
        return c[2] + c[0] * (sw * P[0, i, b] + cw * P[1, i, b])
    if code == _D_BOUNDED:
        acc = 0.0
        for m in range(int(c[1])):
            acc = acc + np.sin(P[2 * m, i, b] * t + P[2 * m + 1, i, b])
        return c[0] * acc
    return 0.0


def _w(mode: int, m: np.ndarray, i: int, y0: float, y1: float, y2: float, v: float, u: float) -> float:
    """x_n' without the disturbance: f_p + g_p (v - f)/g (eq. CLtransformation) or f_p + g_p u.

    ``m[i]`` holds agent i's (kind, scale, offset, g) of the nominal model (0:4) and the plant (4:8); each f is
    scale base(x) + offset with base the paper's x1 x2 sin x3 + 0.1 x1 x3 or 0, evaluated once for both.
    """
    plant_paper, nominal_paper = m[i, 4] == _F_PAPER, mode == _V_TRANSFORM and m[i, 0] == _F_PAPER
    base = y0 * y1 * np.sin(y2) + 0.1 * y0 * y2 if plant_paper or nominal_paper else 0.0
    fp = m[i, 5] * (base if plant_paper else 0.0) + m[i, 6]
    if mode == _V_TRANSFORM:
        u = (v - (m[i, 1] * (base if nominal_paper else 0.0) + m[i, 2])) / m[i, 3]
    return fp + m[i, 7] * u


def _env_trig(code: int, c: np.ndarray, t: float) -> tuple[float, float]:
    """sin and cos of the disturbance's shared omega t (one per environment and time, as the numpy path)."""
    if code == _D_PAPER:
        return np.sin(c[0] * t), 0.0
    if code == _D_SINUSOID:
        wt = c[1] * t
        return np.sin(wt), np.cos(wt)
    return 0.0, 0.0


def _times(code, c, t0, k, dt, s, substeps, times, trig):  # noqa: ANN001, ANN202 - compiled
    """Substep s's stage times t, t + h/2, t + h of every environment, as the numpy loop computes them, and
    the disturbance's shared sines there (one per environment and time, as in numpy)."""
    h = dt / substeps
    for b in range(times.shape[1]):
        t = t0[b] if s == 0 else (k[b] + s / substeps) * dt
        if s > 0 and t == times[2, b]:  # this substep starts where the last ended: the same sines, reused
            trig[0, 0, b], trig[0, 1, b] = trig[2, 0, b], trig[2, 1, b]
        else:
            trig[0, 0, b], trig[0, 1, b] = _env_trig(code, c, t)
        times[0, b], times[1, b], times[2, b] = t, t + 0.5 * h, t + h
        for q in range(1, 3):
            trig[q, 0, b], trig[q, 1, b] = _env_trig(code, c, times[q, b])


# Compiled (nopython): the state, inputs and scratch arrive as plain arrays, one parameter each.
def _input(W, q, S, Y, i, B, n, V, U, P, mode, m, code, c, tq, times, trig, R, reuse):  # noqa: ANN001, ANN202
    """W[q] = x_n' = w + rho of agent i in every environment, at the state (q = 0: ``S``'s row i) or at RK4
    stage q's (``Y[q]``); ``R`` keeps this call's rho (``reuse``: take it from the last call, the same time).
    Indexes the buffers directly: a view per agent and call would cost more than the arithmetic."""
    j1, j2 = min(1, n - 1), min(2, n - 1)  # the paper's f reads x3 (its models need n >= 3)
    for b in range(B):
        w = V[i, b]
        if mode != _LINEAR:
            if q == 0:
                y0, y1, y2 = S[i, b], S[i, j1 * B + b], S[i, j2 * B + b]
            else:
                y0, y1, y2 = Y[q, 0, b], Y[q, j1, b], Y[q, j2, b]
            w = _w(mode, m, i, y0, y1, y2, V[i, b], U[i, b])
        if code != _D_NONE:
            if not reuse:
                R[b] = _rho(code, c, P, i, b, times[tq, b], trig[tq, 0, b], trig[tq, 1, b])
            w = w + R[b]
        W[q, b] = w


# Compiled (nopython): the whole control step's data as plain arrays and scalars (advance's arguments).
def _loop(S, rows, B, n, V, U, P, t0, k, dt, substeps, integ, mode, models, code, c, Phi, Gamma, work):  # noqa: ANN001, ANN202
    """The substep loop of BatchSim.step, substep by substep and agent by agent, each over all environments
    at once (the contiguous axis of ``S``: x_{i,j} of environment b is ``S[i, j * B + b]``, so the arithmetic
    vectorizes); agents are uncoupled within a control step.

    RK4 keeps each stage's state (stage 0: the state itself) and last derivative ``W[q]``: the other derivatives
    are the stage state shifted (x_j' = x_{j+1}), so the update below is BatchSim._rk4's, value for value. Every
    in-place update runs over ascending j, so it reads the not-yet-updated x_m, m > j, as numpy's do.
    """
    h = dt / substeps
    half, sixth = 0.5 * h, h / 6.0
    times, trig = work[: 3 * B].reshape((3, B)), work[3 * B : 9 * B].reshape((3, 2, B))
    R, W = work[9 * B : 10 * B], work[10 * B : 14 * B].reshape((4, B))
    Y = work[14 * B : (14 + 4 * n) * B].reshape((4, n, B))
    last, o_last = n - 1, (n - 1) * B
    for s in range(substeps):
        if code != _D_NONE:  # the times only feed rho
            _times(code, c, t0, k, dt, s, substeps, times, trig)
        for i in range(rows):
            _input(W, 0, S, Y, i, B, n, V, U, P, mode, models, code, c, 0, times, trig, R, False)
            if integ == 0:  # forward Euler
                for j in range(last):
                    for b in range(B):
                        S[i, j * B + b] = S[i, j * B + b] + S[i, (j + 1) * B + b] * h
                for b in range(B):
                    S[i, o_last + b] = S[i, o_last + b] + W[0, b] * h
                continue
            if integ == 2:  # the exact ZOH transition
                for j in range(n):
                    for q in range(j + 1, n):
                        for b in range(B):
                            S[i, j * B + b] = S[i, j * B + b] + Phi[j, q] * S[i, q * B + b]
                    for b in range(B):
                        S[i, j * B + b] = S[i, j * B + b] + Gamma[j] * W[0, b]
                continue
            for q in range(1, 4):  # classical RK4, as BatchSim._rk4
                cq = h if q == 3 else half
                for j in range(last):
                    if q == 1:
                        for b in range(B):
                            Y[1, j, b] = S[i, j * B + b] + cq * S[i, (j + 1) * B + b]
                    else:
                        for b in range(B):
                            Y[q, j, b] = S[i, j * B + b] + cq * Y[q - 1, j + 1, b]
                for b in range(B):
                    Y[q, last, b] = S[i, o_last + b] + cq * W[q - 1, b]
                tq = 2 if q == 3 else 1  # t + h/2 (twice: the same rho), t + h
                _input(W, q, S, Y, i, B, n, V, U, P, mode, models, code, c, tq, times, trig, R, q == 2)
            for j in range(last):
                for b in range(B):
                    d = ((S[i, (j + 1) * B + b] + 2.0 * Y[1, j + 1, b]) + 2.0 * Y[2, j + 1, b]) + Y[3, j + 1, b]
                    S[i, j * B + b] = S[i, j * B + b] + sixth * d
            for b in range(B):
                S[i, o_last + b] = S[i, o_last + b] + sixth * (((W[0, b] + 2.0 * W[1, b]) + 2.0 * W[2, b]) + W[3, b])
