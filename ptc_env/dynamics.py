"""Follower and leader dynamics: agents in normal form and the input transformation that linearizes them.

Each follower is a chain of n integrators in normal form (eq. chainInt_nonlinear, no zero dynamics)

    x_i1' = x_i2, ..., x_in' = f_i(x_i) + g_i(x_i) u_i + rho_i(t),

and the input transformation u_i = (-f_i + v_i) / g_i (eq. CLtransformation) turns it into
x_in' = v_i + rho_i (eq. chain_integrators). The transformation uses the *nominal* f_i, g_i; the plant
may differ from them (model mismatch), and what is left over acts as a state-dependent matched
disturbance. The leader is a pure chain x_l' = A x_l + B u_l(t) (eq. dyn_leader).

Models are vectorized: ``f(x)`` and ``g(x)`` receive the state stacked along axis 0, so ``x[0]`` is
x_{i1} for every agent and environment of the group (any trailing shape), and return an array of
that trailing shape (or a scalar).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .validation import check_array, check_real

__all__ = [
    "NormalForm",
    "AgentModels",
    "Leader",
    "integrator_chain",
    "paper_agents",
    "paper_f",
    "with_mismatch",
    "MismatchedF",
    "MismatchedG",
    "default_leader",
    "FixedInitialState",
    "UniformInitialState",
]

StateFn = Callable[[np.ndarray], "np.ndarray | float"]


@dataclass(frozen=True)
class NormalForm:
    """One agent model x_n' = f(x) + g(x) u. ``f=None`` means f = 0; ``g`` may be a nonzero constant."""

    f: StateFn | None = None
    g: StateFn | float = 1.0
    name: str = "integrator"

    def __post_init__(self) -> None:
        if not callable(self.g):
            allowed = "a finite nonzero constant or a callable (relative degree n)"
            g = check_real("g", self.g, allowed=allowed)
            if g == 0:
                raise ValueError(f"g must be {allowed}; got 0")
        if self.f is not None and not callable(self.f):
            raise ValueError(f"f must be None or a callable f(x); got {self.f!r}")

    def eval_f(self, x: np.ndarray) -> np.ndarray | float:
        return 0.0 if self.f is None else self.f(x)

    def eval_g(self, x: np.ndarray) -> np.ndarray | float:
        return self.g(x) if callable(self.g) else self.g

    @property
    def is_integrator(self) -> bool:
        return self.f is None and not callable(self.g) and self.g == 1.0


@dataclass(frozen=True, eq=False)
class AgentModels:
    """Which model each follower has: ``models[assignment[i]]`` is follower i's normal form."""

    models: tuple[NormalForm, ...]
    assignment: np.ndarray
    name: str = "custom"
    _groups: tuple[np.ndarray, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        assignment = np.asarray(self.assignment, dtype=int)
        if assignment.ndim != 1 or assignment.size == 0:
            raise ValueError(
                f"assignment must be a 1-D array with one model index per follower; got shape {assignment.shape}"
            )
        if assignment.min() < 0 or assignment.max() >= len(self.models):
            raise ValueError(f"assignment entries must be in [0, {len(self.models) - 1}] (indices into models)")
        object.__setattr__(self, "models", tuple(self.models))
        object.__setattr__(self, "assignment", assignment)
        groups = tuple(np.flatnonzero(assignment == m) for m in range(len(self.models)))
        object.__setattr__(self, "_groups", groups)

    @property
    def n_followers(self) -> int:
        return self.assignment.size

    @property
    def is_integrator(self) -> bool:
        return all(m.is_integrator for m, g in zip(self.models, self._groups) if g.size)

    def f_g(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f_i(x_i), g_i(x_i) for states ``x`` of shape ``(N, n, B)``: two arrays ``(N, B)``."""
        N, _, B = x.shape
        f = np.empty((N, B))
        g = np.empty((N, B))
        for model, idx in zip(self.models, self._groups):
            if idx.size == 0:
                continue
            xs = x[idx].transpose(1, 0, 2)  # axis 0 = state component, as the models expect
            f[idx] = model.eval_f(xs)
            g[idx] = model.eval_g(xs)
        return f, g

    def physical_input(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """u_i = (v_i - f_i(x_i)) / g_i(x_i) (eq. CLtransformation) for states ``x`` ``(N, n, B)`` and inputs ``v``
        ``(N, B)``: a new ``(N, B)`` array. An integrator's u is its v, copied without arithmetic (the same
        value: v - 0 and v / 1 round to v), so only the other models are evaluated."""
        u = np.array(v, dtype=float)
        for model, idx in zip(self.models, self._groups):
            if idx.size == 0 or model.is_integrator:
                continue
            xs = x[idx].transpose(1, 0, 2)  # axis 0 = state component, as the models expect
            u[idx] = (u[idx] - model.eval_f(xs)) / model.eval_g(xs)
        return u

    def check_order(self, order: int) -> None:
        """Evaluate every model on a few states (0, ±1 per component and two seeded draws in [-2, 2]) so that a
        wrong-order model, a wrong-shaped output, a non-finite f or a g that vanishes fails at construction
        rather than as NaN inputs mid-episode."""
        rng = np.random.default_rng(0)
        probes = np.stack([np.zeros(order), np.ones(order), -np.ones(order), *rng.uniform(-2, 2, (2, order))], -1)
        x = np.broadcast_to(probes, (self.n_followers, order, probes.shape[1])).copy()
        try:
            f, g = self.f_g(x)
        except IndexError as exc:
            raise ValueError(f"agent model {self.name!r} does not fit order n = {order}: {exc}") from exc
        except ValueError as exc:
            raise ValueError(
                f"agent model {self.name!r}: f and g must return one value per state column (shape (B,)) or a "
                f"scalar; evaluating them on states of shape (n, B) = ({order}, {x.shape[2]}) failed: {exc}"
            ) from exc
        for model, idx in zip(self.models, self._groups):  # f_g casts to real: look at the raw outputs
            xs = x[idx].transpose(1, 0, 2)
            if idx.size and (np.iscomplexobj(model.eval_f(xs)) or np.iscomplexobj(model.eval_g(xs))):
                what = f"agent model {self.name!r} ({model.name})"
                raise ValueError(f"{what}: f and g must return real values, not complex")
        bad = ~np.isfinite(f) | ~np.isfinite(g) | (g == 0)
        if np.any(bad):
            i, k = np.argwhere(bad)[0]
            raise ValueError(
                f"agent model {self.name!r} needs finite f and finite nonzero g (relative degree n); follower {i} "
                f"at x = {x[i, :, k].round(3).tolist()} has f = {float(f[i, k])}, g = {float(g[i, k])}"
            )


def integrator_chain(n_followers: int) -> AgentModels:
    """Plain chains of integrators (f = 0, g = 1)."""
    return AgentModels((NormalForm(),), np.zeros(n_followers, dtype=int), name="integrator")


def paper_f(x: np.ndarray) -> np.ndarray:
    """The paper's drift of its nonlinear followers (Section 5), f(x) = x1 x2 sin(x3) + 0.1 x1 x3; the compiled
    physics knows it by identity (:mod:`ptc_env.kernel`)."""
    return x[0] * x[1] * np.sin(x[2]) + 0.1 * x[0] * x[2]


def paper_agents(n_followers: int = 8) -> AgentModels:
    """The paper's third-order agents (Section 5): followers 1, 3, 5, ... (1-based) have
    f = x1 x2 sin(x3) + 0.1 x1 x3 and g = -2; followers 2, 4, 6, ... have f = 0 and g = 1."""
    models = (NormalForm(paper_f, -2.0, name="paper_nonlinear"), NormalForm(name="integrator"))
    return AgentModels(models, np.arange(n_followers) % 2, name="paper")


@dataclass(frozen=True)
class MismatchedF:
    """f_p(x) = scale f(x) + offset of a nominal model: a module-level callable, so plants pickle."""

    model: NormalForm
    scale: float = 1.0
    offset: float = 0.0

    def __call__(self, x: np.ndarray) -> np.ndarray | float:
        return self.scale * self.model.eval_f(x) + self.offset


@dataclass(frozen=True)
class MismatchedG:
    """g_p(x) = scale g(x) of a nominal model."""

    model: NormalForm
    scale: float = 1.0

    def __call__(self, x: np.ndarray) -> np.ndarray | float:
        return self.scale * self.model.eval_g(x)


def with_mismatch(
    nominal: AgentModels, *, f_scale: float = 1.0, g_scale: float = 1.0, f_offset: float = 0.0
) -> AgentModels:
    """A plant that differs from ``nominal``: f_p = f_scale f + f_offset, g_p = g_scale g."""
    f_scale = check_real("f_scale", f_scale)
    f_offset = check_real("f_offset", f_offset)
    g_scale = check_real("g_scale", g_scale)
    if g_scale == 0:
        raise ValueError("g_scale must be nonzero (the plant must keep relative degree n)")

    def wrap(m: NormalForm) -> NormalForm:
        return NormalForm(MismatchedF(m, f_scale, f_offset), MismatchedG(m, g_scale), name=f"{m.name}_mismatch")

    name = f"{nominal.name}_mismatch(f_scale={f_scale:g}, g_scale={g_scale:g}, f_offset={f_offset:g})"
    return AgentModels(tuple(wrap(m) for m in nominal.models), nominal.assignment, name=name)


@dataclass(frozen=True, eq=False)
class Leader:
    """The leader x_l' = A x_l + B u_l(t) (eq. dyn_leader). ``u_l(t)`` maps times ``(B,)`` to inputs ``(B,)``."""

    x0: np.ndarray
    u_l: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        x0 = np.asarray(self.x0, dtype=float)
        if x0.ndim != 1 or x0.size < 1 or not np.all(np.isfinite(x0)):
            raise ValueError(f"leader_state must be a finite vector of length n; got {self.x0!r}")
        object.__setattr__(self, "x0", x0)
        if self.u_l is not None and not callable(self.u_l):
            raise ValueError(f"leader_input must be None or a callable u_l(t); got {self.u_l!r}")

    def input(self, t: np.ndarray) -> np.ndarray:
        if self.u_l is None:
            return np.zeros_like(t)
        return np.broadcast_to(np.asarray(self.u_l(t), dtype=float), t.shape)


def default_leader(order: int) -> Leader:
    """x_l = [-1, 0, ..., 0], u_l = 0 as in the paper's simulations."""
    x0 = np.zeros(order)
    x0[0] = -1.0
    return Leader(x0)


# ---------------------------------------------------------------------- initial-state samplers
# Module-level callables ``rng -> (N, n)`` (not lambdas), so a sampler, and the config that made it, pickle.


class FixedInitialState:
    """The same initial state every episode: ``FixedInitialState(x0)(rng)`` is ``x0`` (read-only, float64)."""

    def __init__(self, state: np.ndarray) -> None:
        arr = np.asarray(state, dtype=float)
        self.state = check_array("initial_state", arr, arr.shape)

    def __call__(self, rng: np.random.Generator) -> np.ndarray:
        return self.state

    def __repr__(self) -> str:
        return f"FixedInitialState(shape={self.state.shape})"


@dataclass(frozen=True)
class UniformInitialState:
    """Every entry ~ U(low, high), drawn from the episode's generator: ``rng.uniform(low, high, shape)``."""

    low: float
    high: float
    shape: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))

    def __call__(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.low, self.high, self.shape)
