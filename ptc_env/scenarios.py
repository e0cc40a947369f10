"""Typed, validated configuration of an episode, and the named scenarios that fill it.

A scenario is a small dict of defaults; ``make_config(scenario, **overrides)`` layers the user's
overrides on top and validates the result, so ``make_config("paper_g2", dt=1e-3, order=2, agents="integrator")``
is the paper's graph with other numerics. ``build_sim(config, n_envs)`` turns a config into a
:class:`~ptc_env.core.BatchSim`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import graphs as graphs_mod
from .core import ACTION_MODES, INTEGRATORS, BatchSim
from .disturbances import Disturbance, make_disturbance
from .dynamics import AgentModels, Leader, integrator_chain, paper_agents
from .graphs import Graph
from .observations import DEFAULT_FIELDS, ObservationLayout
from .reward import RewardConfig

__all__ = ["EnvConfig", "SCENARIOS", "PAPER_X0", "make_config", "build_sim", "list_scenarios"]

# Table 1 of the paper: rows x_i1, x_i2, x_i3; columns followers 1..8.
PAPER_X0 = np.array(
    [
        [-1.66, 1.89, 0.60, -1.07, -0.38, -1.51, -0.92, -0.96],
        [-0.67, -1.39, -0.60, -1.51, 1.53, -1.62, 1.72, -0.40],
        [-1.81, -0.63, 0.94, 1.17, 0.17, 0.74, 1.57, -1.78],
    ]
).T  # (N, n)

_PAPER = dict(
    n_followers=8,
    order=3,
    agents="paper",
    dt=1e-4,
    integrator="euler",
    initial_state="paper",
    initial_range=(-2.0, 2.0),
)
# Integrator chains on the other graphs, at a coarser step.
_GENERIC = dict(
    n_followers=8, order=3, agents="integrator", dt=1e-3, integrator="euler", initial_state="uniform",
    initial_range=(-2.0, 2.0),
)  # fmt: skip
SCENARIOS: dict[str, dict[str, Any]] = {
    # The paper's Section 5: Table 1 states, Euler at 0.1 ms, one-step buffer, leader [-1, 0, 0].
    "paper_g1": dict(_PAPER, graph="paper_g1"),
    "paper_g2": dict(_PAPER, graph="paper_g2"),
    # The paper's scaling test: second-order agents on an undirected ring, states U(-5, 5), leader [-1, 0].
    "ring": dict(_GENERIC, n_followers=10, order=2, graph="ring", initial_range=(-5.0, 5.0)),
    "path": dict(_GENERIC, graph="path"),
    "star": dict(_GENERIC, graph="star"),
    "random_tree": dict(_GENERIC, graph="random_spanning_tree"),
}


def list_scenarios() -> list[str]:
    return list(SCENARIOS)


@dataclass(frozen=True, eq=False)
class EnvConfig:
    """Everything that defines an episode. Build it with :func:`make_config`; fields are validated here.

    Attributes:
        scenario: the preset the defaults came from (informational once built).
        n_followers: N.
        order: n, the chain length of every agent.
        graph: a :class:`Graph` or a preset name (``paper_g1``, ``paper_g2``, ``ring``, ``path``, ``star``,
            ``random_spanning_tree``) built with ``n_followers`` (and ``graph_seed``).
        graph_seed: seed of ``random_spanning_tree``.
        agents: nominal agent models: ``"paper"`` (Section 5, n = 3), ``"integrator"`` or :class:`AgentModels`.
        plant: true models if they differ from the nominal ones (model mismatch), else None.
        t_f: the prescribed time [s].
        dt: control period [s].
        substeps: physics steps per control step.
        integrator: ``"euler"`` (the paper's), ``"rk4"`` or ``"exact"`` (zero-order hold).
        horizon: episode length [s]; None means 1.2 t_f.
        max_cycles: if set, truncate after this many control steps instead of horizon / dt.
        disturbance: ``"none" | "paper" | "constant" | "sinusoid" | "bounded_random"``, a
            :class:`~ptc_env.disturbances.Disturbance`, or a callable rho(t).
        comm_delay: control steps before a neighbour sees an input (1 = the paper's buffer; 0 =
            instantaneous, the algebraic loop solved exactly, see :mod:`ptc_env.core`).
        initial_state: ``"paper"`` (Table 1), ``"uniform"`` (U(initial_range) per episode), an ``(N, n)``
            array, or a callable ``rng -> (N, n)``.
        initial_range: the range of ``"uniform"``.
        leader_state: x_l(0), length n (default [-1, 0, ..., 0]).
        leader_input: u_l(t) as a callable of times ``(B,)``, or None for u_l = 0.
        action_mode: ``"v"`` (auxiliary input, eq. CLtransformation applied by the env) or ``"u"`` (raw input).
        action_bound: actions are clipped to [-action_bound, action_bound] (default inf: no actuator
            saturation, as in the paper).
        normalize_actions: action space [-1, 1], scaled by action_bound (for RL).
        observation_fields: which fields the observation holds (see :mod:`ptc_env.observations`).
        obs_dtype: ``"float64"`` (default: the paper's accuracy needs it) or ``"float32"``.
        reward: :class:`RewardConfig`.
        divergence_bound: an episode ends, flagged ``diverged``, once any |x| exceeds this or is non-finite.
        render_mode: None, ``"rgb_array"`` or ``"human"``.
    """

    scenario: str
    n_followers: int
    order: int
    graph: Graph
    agents: AgentModels
    t_f: float = 5.0
    dt: float = 1e-4
    substeps: int = 1
    integrator: str = "euler"
    horizon: float | None = None
    max_cycles: int | None = None
    disturbance: Disturbance = field(default_factory=lambda: make_disturbance("none"))
    comm_delay: int = 1
    initial_state: Any = "uniform"
    initial_range: tuple[float, float] = (-2.0, 2.0)
    leader_state: np.ndarray | None = None
    leader_input: Callable[[np.ndarray], np.ndarray] | None = None
    plant: AgentModels | None = None
    graph_seed: int = 0
    action_mode: str = "v"
    action_bound: float = float("inf")
    normalize_actions: bool = False
    observation_fields: tuple[str, ...] = DEFAULT_FIELDS
    obs_dtype: str = "float64"
    reward: RewardConfig = field(default_factory=RewardConfig)
    divergence_bound: float = 1e6
    render_mode: str | None = None

    def __post_init__(self) -> None:
        def bad(name: str, allowed: str, got: Any) -> ValueError:
            return ValueError(f"{name} must be {allowed}; got {got!r}")

        if not isinstance(self.order, (int, np.integer)) or self.order < 1:
            raise bad("order", "an integer >= 1", self.order)
        if not isinstance(self.n_followers, (int, np.integer)) or self.n_followers < 1:
            raise bad("n_followers", "an integer >= 1", self.n_followers)
        for name in ("t_f", "dt"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating)) or not np.isfinite(value) or value <= 0:
                raise bad(name, "a finite number > 0", value)
        if self.dt > self.t_f:
            raise bad("dt", f"<= t_f = {self.t_f}", self.dt)
        if self.horizon is not None and not (np.isfinite(self.horizon) and self.horizon >= self.dt):
            raise bad("horizon", f"None or a finite time >= dt = {self.dt}", self.horizon)
        if self.max_cycles is not None and (not isinstance(self.max_cycles, (int, np.integer)) or self.max_cycles < 1):
            raise bad("max_cycles", "None or an integer >= 1", self.max_cycles)
        if not isinstance(self.comm_delay, (int, np.integer)) or self.comm_delay < 0:
            raise bad("comm_delay", "an integer >= 0 (control steps; 0 = instantaneous)", self.comm_delay)
        if self.integrator not in INTEGRATORS:
            raise bad("integrator", f"one of {INTEGRATORS}", self.integrator)
        if self.action_mode not in ACTION_MODES:
            raise bad("action_mode", f"one of {ACTION_MODES}", self.action_mode)
        if not (self.action_bound > 0):
            raise bad("action_bound", "a number > 0 (inf: no saturation)", self.action_bound)
        if self.normalize_actions and not np.isfinite(self.action_bound):
            raise bad("action_bound", "finite when normalize_actions=True (it scales [-1, 1])", self.action_bound)
        if self.obs_dtype not in ("float64", "float32"):
            raise bad("obs_dtype", "'float64' or 'float32'", self.obs_dtype)
        if self.render_mode not in (None, "rgb_array", "human"):
            raise bad("render_mode", "None, 'rgb_array' or 'human'", self.render_mode)
        if not (self.divergence_bound > 0):
            raise bad("divergence_bound", "a number > 0", self.divergence_bound)
        if self.graph.n_followers != self.n_followers:
            raise bad(
                "graph", f"a graph of n_followers = {self.n_followers} followers", f"{self.graph.n_followers} followers"
            )
        lo, hi = self.initial_range
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise bad("initial_range", "a finite (low, high) with low < high", self.initial_range)
        if isinstance(self.initial_state, str) and self.initial_state not in ("paper", "uniform"):
            raise bad("initial_state", "'paper', 'uniform', an (N, n) array or a callable", self.initial_state)
        if (
            isinstance(self.initial_state, str)
            and self.initial_state == "paper"
            and (self.n_followers, self.order) != (8, 3)
        ):
            raise ValueError(
                "initial_state='paper' (Table 1) needs n_followers=8 and order=3; use 'uniform' or an array"
            )
        if not isinstance(self.reward, RewardConfig):
            raise bad("reward", "a RewardConfig", self.reward)
        ObservationLayout(self.observation_fields, self.order, self.t_f)  # validates the field names

    @property
    def max_steps(self) -> int:
        """Control steps per episode."""
        if self.max_cycles is not None:
            return int(self.max_cycles)
        horizon = 1.2 * self.t_f if self.horizon is None else self.horizon
        return max(1, int(round(horizon / self.dt)))

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed (revalidated)."""
        return dataclasses.replace(self, **changes)

    def initial_state_sampler(self) -> np.ndarray | Callable[[np.random.Generator], np.ndarray]:
        N, n = self.n_followers, self.order
        if isinstance(self.initial_state, str):
            if self.initial_state == "paper":
                return PAPER_X0.copy()
            lo, hi = self.initial_range
            return lambda rng: rng.uniform(lo, hi, (N, n))
        return self.initial_state


_FIELD_NAMES = {f.name for f in dataclasses.fields(EnvConfig)}


def _resolve_graph(spec: Any, n_followers: int, seed: int) -> Graph:
    if isinstance(spec, Graph):
        return spec
    if spec in ("paper_g1", "paper_g2"):
        if n_followers != 8:
            raise ValueError(
                f"graph={spec!r} has 8 followers; n_followers={n_followers} needs another graph (e.g. 'ring')"
            )
        return graphs_mod.make_graph(spec)
    if spec == "random_spanning_tree":
        return graphs_mod.random_spanning_tree(n_followers, extra_edges=n_followers // 2, seed=seed)
    if isinstance(spec, str) and spec in graphs_mod.PRESETS:
        return graphs_mod.make_graph(spec, n_followers=n_followers)
    raise ValueError(f"graph must be a Graph or one of {sorted(graphs_mod.PRESETS)}; got {spec!r}")


def _resolve_agents(spec: Any, n_followers: int, order: int) -> AgentModels:
    if isinstance(spec, AgentModels):
        return spec
    if spec == "paper":
        if order != 3:
            raise ValueError(f"agents='paper' (Section 5) are third-order; order={order} needs agents='integrator'")
        return paper_agents(n_followers)
    if spec == "integrator":
        return integrator_chain(n_followers)
    raise ValueError(f"agents must be 'paper', 'integrator' or an AgentModels; got {spec!r}")


def make_config(scenario: str = "paper_g2", **overrides: Any) -> EnvConfig:
    """The scenario's defaults with ``overrides`` applied, validated. Unknown names raise ValueError."""
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {list(SCENARIOS)}; got {scenario!r}")
    unknown = sorted(set(overrides) - _FIELD_NAMES)
    if unknown:
        raise ValueError(
            f"unknown configuration field(s) {unknown}; valid fields: {sorted(_FIELD_NAMES - {'scenario'})}"
        )
    values = dict(SCENARIOS[scenario])
    values.update(overrides)
    n_followers = values["n_followers"]
    order = values["order"]
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an integer >= 1; got {order!r}")
    if not isinstance(n_followers, (int, np.integer)) or n_followers < 1:
        raise ValueError(f"n_followers must be an integer >= 1; got {n_followers!r}")
    # A preset's paper-specific defaults give way when the user changes the size they depend on.
    if (n_followers, order) != (8, 3) and "initial_state" not in overrides and values.get("initial_state") == "paper":
        values["initial_state"] = "uniform"
    if order != 3 and "agents" not in overrides and values.get("agents") == "paper":
        values["agents"] = "integrator"
    if n_followers != 8 and "graph" not in overrides and values.get("graph") in ("paper_g1", "paper_g2"):
        raise ValueError(
            f"scenario {scenario!r} has the paper's 8 followers; n_followers={n_followers} needs graph=..."
        )
    values["graph"] = _resolve_graph(values["graph"], n_followers, values.get("graph_seed", 0))
    values["agents"] = _resolve_agents(values["agents"], n_followers, order)
    values["disturbance"] = make_disturbance(values.get("disturbance", "none"))
    if "observation_fields" in values:
        values["observation_fields"] = tuple(values["observation_fields"])
    if isinstance(values.get("initial_range"), list):
        values["initial_range"] = tuple(values["initial_range"])
    return EnvConfig(scenario=scenario, **values)


def build_sim(config: EnvConfig, n_envs: int = 1) -> BatchSim:
    """The batched simulator of ``config``'s physics (observation and reward stay with the caller)."""
    leader = None
    if config.leader_state is not None or config.leader_input is not None:
        x0 = np.zeros(config.order)
        x0[0] = -1.0
        leader = Leader(x0 if config.leader_state is None else config.leader_state, config.leader_input)
    return BatchSim(
        graph=config.graph,
        order=config.order,
        dt=config.dt,
        substeps=config.substeps,
        integrator=config.integrator,  # type: ignore[arg-type]
        agents=config.agents,
        plant=config.plant,
        disturbance=config.disturbance,
        leader=leader,
        initial_state=config.initial_state_sampler(),
        comm_delay=config.comm_delay,
        action_mode=config.action_mode,  # type: ignore[arg-type]
        action_bound=config.action_bound,
        n_envs=n_envs,
    )
