"""Typed, validated configuration of an episode, and the named scenarios that fill it.

A scenario is a small dict of defaults; ``make_config(scenario, **overrides)`` layers the user's
overrides on top and validates the result, so ``make_config("paper_g2", dt=1e-3, order=2, agents="integrator")``
is the paper's graph with other numerics. ``build_sim(config, n_envs)`` turns a config into a
:class:`~ptc_env.core.BatchSim`.

Every field has one rule in :data:`FIELD_RULES` that validates it and resolves names
(``graph="ring"``, ``agents="paper"``, ``disturbance="paper"``) into objects; ``EnvConfig.__post_init__``
applies them, so construction, :func:`make_config` and :meth:`EnvConfig.replace` all go through the
same checks. The checks themselves live in :mod:`ptc_env.validation`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import graphs as graphs_mod
from .core import BatchSim
from .disturbances import Disturbance, make_disturbance
from .dynamics import (
    AgentModels,
    FixedInitialState,
    Leader,
    UniformInitialState,
    default_leader,
    integrator_chain,
    paper_agents,
)
from .graphs import Graph
from .observations import DEFAULT_FIELDS, ObservationLayout
from .reward import RewardConfig
from .time_grid import sample_index
from .validation import (
    GIB,
    MAX_COMM_DELAY,
    MAX_FOLLOWERS,
    MAX_ORDER,
    MAX_SUBSTEPS,
    ConfigTypeError,
    check_action_bound,
    check_action_mode,
    check_array,
    check_bool,
    check_buffer_size,
    check_callable,
    check_choice,
    check_comm_delay,
    check_comm_dropout,
    check_comm_recovery,
    check_input_hold,
    check_int,
    check_integrator,
    check_measurement_noise,
    check_names,
    check_order,
    check_output,
    check_range,
    check_real,
    check_substeps,
    check_vector,
    describe,
)

__all__ = [
    "EnvConfig",
    "FIELD_RULES",
    "SCENARIOS",
    "PAPER_X0",
    "make_config",
    "build_sim",
    "list_scenarios",
    "MAX_FOLLOWERS",
    "MAX_ORDER",
    "MAX_SUBSTEPS",
    "MAX_COMM_DELAY",
    "MAX_STEPS",
    "MAX_DIVERGENCE_BOUND",
    "MAX_DELAY_BUFFER_BYTES",
    "MIN_T_F",
]

# Table 1 of the paper: rows x_i1, x_i2, x_i3; columns followers 1..8.
PAPER_X0 = np.array(
    [
        [-1.66, 1.89, 0.60, -1.07, -0.38, -1.51, -0.92, -0.96],
        [-0.67, -1.39, -0.60, -1.51, 1.53, -1.62, 1.72, -0.40],
        [-1.81, -0.63, 0.94, 1.17, 0.17, 0.74, 1.57, -1.78],
    ]
).T  # (N, n)
PAPER_X0.setflags(write=False)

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
    # A smoke-test task (the RLlib, Tune and TorchRL examples' --quick, and their tests): a ring of 3 single
    # integrators, t_f = 1 s at a control period of 0.1 s with zero-order hold, 12 control steps per episode.
    "smoke": dict(
        _GENERIC,
        n_followers=3,
        order=1,
        graph="ring",
        dt=0.1,
        t_f=1.0,
        horizon=1.2,
        integrator="exact",
        action_bound=10.0,
    ),
}

# The ranges of the fields that had none (see the EnvConfig docstring for the reasons); the physics
# fields' ranges live with their validators in ptc_env.validation.
MAX_STEPS = 10**8
MAX_DIVERGENCE_BOUND = 1e150
MAX_DELAY_BUFFER_BYTES = GIB
# The observation tau = t / t_f is t times 1 / t_f: below the smallest normal float the reciprocal is inf.
MIN_T_F = float(np.finfo(float).tiny)

_PAPER_GRAPHS = ("paper_g1", "paper_g2")
_INITIAL_STATE_NAMES = ("paper", "uniform")
_RENDER_MODES = (None, "rgb_array", "human")
_OBS_DTYPES = ("float64", "float32")
_PROBE_T = np.zeros(2)  # the times user callables are probed at: two environments at t = 0


def list_scenarios() -> list[str]:
    return list(SCENARIOS)


@dataclass(frozen=True, eq=False)
class EnvConfig:
    """Everything that defines an episode. Build it with :func:`make_config`; fields are validated here.

    Every field goes through its rule in :data:`FIELD_RULES` at construction (and so also in
    :func:`make_config` and :meth:`replace`); a bad value raises ``ValueError`` naming the field and
    what it allows, a value of the wrong type a ``TypeError`` that is also a ``ValueError``
    (:class:`~ptc_env.validation.ConfigTypeError`). Numbers are ``int``/``float`` or numpy scalars,
    never ``bool`` or strings; names are resolved into objects, so after construction ``graph`` is a
    :class:`Graph`, ``agents`` an :class:`AgentModels` and ``disturbance`` a :class:`Disturbance`
    (passing those objects again is a no-op).

    Attributes:
        scenario: the preset the defaults came from (informational once built).
        n_followers: N, an integer in [1, 1_000_000] (a cap far above the paper's 200 and the tests' 10,000
            that keeps a typo such as ``10**12`` from becoming a MemoryError).
        order: n, the chain length of every agent, an integer in [1, 20]: well inside what the exact ZOH
            and the TBG references of order 2n+1 handle (docs/measurements.md, "Configuration caps").
        graph: a :class:`Graph` or a preset name (``paper_g1``, ``paper_g2``, ``ring``, ``path``, ``star``,
            ``random_spanning_tree``) built with ``n_followers`` (and ``graph_seed``). Arrays and edge lists
            are rejected, not guessed at: an adjacency matrix says nothing about which followers hear the
            leader, so build the graph with ``Graph.from_adjacency(A, b)`` or ``Graph.from_edges(N, edges,
            leader)``. Weights are at most 1e100 (see :data:`ptc_env.graphs.MAX_WEIGHT`).
        graph_seed: seed of ``random_spanning_tree``, an integer >= 0.
        agents: nominal agent models: ``"paper"`` (Section 5, n = 3), ``"integrator"`` or :class:`AgentModels`.
        plant: true models if they differ from the nominal ones (model mismatch), else None; the same
            names as ``agents``.
        t_f: the prescribed time [s], finite and > 0; at least the smallest normal float (2.2e-308), so
            that the observation's 1 / t_f is finite.
        dt: control period [s], finite, > 0 and <= t_f.
        substeps: physics steps per control step, an integer in [1, 10_000] (docs/measurements.md,
            "Configuration caps").
        integrator: ``"euler"`` (the paper's), ``"rk4"`` or ``"exact"`` (zero-order hold).
        horizon: episode length [s], finite and >= dt; None means 1.2 t_f.
        max_cycles: if set, truncate after this many control steps instead of horizon / dt; an integer in
            [1, 1e8]. Either way an episode has at most 1e8 control steps (``max_steps``): a trajectory of
            that many steps is already gigabytes.
        disturbance: ``"none" | "paper" | "constant" | "sinusoid" | "bounded_random"``, a
            :class:`~ptc_env.disturbances.Disturbance`, or a callable rho(t). Probed once at t = 0 for two
            environments: it must give finite values broadcastable to ``(N, B)``.
        comm_delay: control steps before a neighbour sees an input (1 = the paper's buffer; 0 =
            instantaneous, the algebraic loop solved exactly, see docs/simulator.md); an integer in
            [0, 10_000], and the delay buffer of one environment, ``comm_delay * N`` float64 values, must
            fit in 1 GiB.
        comm_dropout: packet dropouts, the probability p in [0, 1) that a link j -> i (a_ij != 0) loses its
            message at a control step, independently per link, step and environment, drawn from the
            episode's seed. The receiver keeps the last value it received (0 before the first); agent i
            observes sum_j a_ij of those values as ``neighbour_input`` (comm_delay >= 1: the buffered
            v_j(k - comm_delay) where delivered), and with comm_delay = 0 the loop is solved with the
            delivered same-step v_j and the held values of the lost links, the observation staying 0
            (equations in docs/simulator.md). 0 (the default) is the env without dropouts, bit for bit.
        comm_recovery: None (the default: losses independent over steps) or persistent outages, the
            probability r in (0, 1] that a link which lost the last message delivers the next; a working link
            then fails with probability ``comm_dropout`` per step, an outage lasts 1/r steps on average and a
            link is down a share p / (p + r) of the time (:mod:`ptc_env.links`). Needs ``comm_dropout > 0``.
        initial_state: ``"paper"`` (Table 1), ``"uniform"`` (U(initial_range) per episode), a finite
            ``(N, n)`` array, or a callable ``rng -> (N, n)`` (probed once with a seeded generator).
        initial_range: the range of ``"uniform"``: a pair of finite numbers low < high whose width is
            finite too (``(-1e308, 1e308)`` would overflow when sampled).
        leader_state: x_l(0), a finite vector of length n, or None for [-1, 0, ..., 0].
        leader_input: u_l(t) as a callable of times ``(B,)`` (probed once at t = 0: finite, broadcastable
            to ``(B,)``), or None for u_l = 0.
        action_mode: ``"v"`` (auxiliary input, eq. CLtransformation applied by the env) or ``"u"`` (raw input).
        input_hold: what the actuator holds over a control period with v actions: ``"v"`` (the default: the
            transformation runs at the physics rate, the ideal the paper assumes) or ``"u"`` (u_i computed from
            v_i and the nominal f_i, g_i at the sample and held, so f_i, g_i drift within the period; see
            docs/simulator.md). With ``action_mode="u"`` the raw input is held either way.
        measurement_noise: sigma >= 0, the standard deviation of the Gaussian noise on every measured channel
            of an agent (its error e_i, the e_i(0) it read, the received neighbour inputs), drawn per sample
            from the episode's seed (:mod:`ptc_env.sensors`); at most 1e6. The physics, reward and metrics use
            the true errors. 0 (the default) is the env without noise, bit for bit.
        action_bound: actions are clipped to [-action_bound, action_bound]: a number > 0, inf (the default)
            meaning no actuator saturation, as in the paper.
        normalize_actions: action space [-1, 1], scaled by action_bound (for RL); True or False only.
        observation_fields: a sequence of field names (see :mod:`ptc_env.observations`).
        obs_dtype: ``"float64"`` (default: the paper's accuracy needs it) or ``"float32"``.
        reward: :class:`RewardConfig`.
        divergence_bound: an episode ends, flagged ``diverged``, once any |x| exceeds this or is non-finite;
            finite, > 0 and <= 1e150, so that the square of an error below it cannot overflow to inf.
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
    comm_dropout: float = 0.0
    comm_recovery: float | None = None
    input_hold: str = "v"
    measurement_noise: float = 0.0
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
        given = {name: getattr(self, name) for name in _FIELD_NAMES}
        for name, rule in FIELD_RULES.items():  # in dependency order: each rule sees the fields before it resolved
            object.__setattr__(self, name, rule(self, getattr(self, name)))
        _check_together(self)
        # What the config was built from, so that replace() can rebuild it the same way (see replace).
        object.__setattr__(self, "_given", given)
        object.__setattr__(self, "_made_by", None)

    @property
    def max_steps(self) -> int:
        """Control steps per episode."""
        if self.max_cycles is not None:
            return int(self.max_cycles)
        horizon = 1.2 * self.t_f if self.horizon is None else self.horizon
        return max(1, sample_index(horizon, self.dt))  # the first sample at or after the horizon

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with some fields changed, resolved and validated like a new config.

        A config from :func:`make_config` is rebuilt by ``make_config`` with the changes added to its
        overrides, so ``make_config(s, **a).replace(**b)`` is ``make_config(s, **a, **b)`` (names such as
        ``graph="ring"`` are resolved for the new ``n_followers``; the paper's defaults give way as there).
        Any other config is rebuilt from the values it was constructed with, names included.
        """
        unknown = sorted(set(changes) - _FIELD_NAMES)
        if unknown:
            raise ValueError(f"unknown configuration field(s) {unknown}; valid fields: {sorted(_FIELD_NAMES)}")
        made_by = getattr(self, "_made_by", None)
        if made_by is not None:
            scenario, overrides = made_by
            changes = dict(changes)
            scenario = changes.pop("scenario", scenario)
            return make_config(scenario, **{**overrides, **changes})
        given = getattr(self, "_given", None) or {name: getattr(self, name) for name in _FIELD_NAMES}
        return EnvConfig(**{**given, **changes})

    def initial_state_sampler(self) -> Callable[[np.random.Generator], np.ndarray]:
        """The initial states as a picklable callable ``rng -> (N, n)``."""
        if isinstance(self.initial_state, str):
            if self.initial_state == "paper":
                return FixedInitialState(PAPER_X0)
            lo, hi = self.initial_range
            return UniformInitialState(lo, hi, (self.n_followers, self.order))
        if isinstance(self.initial_state, np.ndarray):
            return FixedInitialState(self.initial_state)
        return self.initial_state


_FIELD_NAMES = frozenset(f.name for f in dataclasses.fields(EnvConfig))


# ---------------------------------------------------------------------- one rule per field
# A rule takes the config (whose earlier fields are already resolved) and the value given, and returns
# the value to store or raises. The order of FIELD_RULES is the order they run in.


def _scenario(cfg: EnvConfig, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigTypeError(f"scenario must be a str (a label once built); got {describe(value)}")
    return value


def _resolve_graph(cfg: EnvConfig, spec: Any) -> Graph:
    N = cfg.n_followers
    presets = sorted(graphs_mod.PRESETS)
    if isinstance(spec, Graph):
        graph = spec
    elif isinstance(spec, str) and spec in graphs_mod.PRESETS:
        if spec in _PAPER_GRAPHS:
            if N != 8:
                raise ValueError(f"graph={spec!r} has 8 followers; n_followers={N} needs another graph (e.g. 'ring')")
            graph = graphs_mod.make_graph(spec)
        elif spec == "random_spanning_tree":
            graph = graphs_mod.random_spanning_tree(N, extra_edges=N // 2, seed=cfg.graph_seed)
        else:
            graph = graphs_mod.make_graph(spec, n_followers=N)
    else:
        kind = ValueError if isinstance(spec, str) else ConfigTypeError
        hint = ""
        if isinstance(spec, (np.ndarray, list, tuple)):
            hint = (
                " (an adjacency matrix or edge list does not say which followers hear the leader: build it with"
                " Graph.from_adjacency(A, b) or Graph.from_edges(N, edges, leader))"
            )
        raise kind(f"graph must be a Graph or one of {presets}{hint}; got {describe(spec)}")
    if graph.n_followers != N:
        raise ValueError(f"graph must be a graph of n_followers = {N} followers; got {graph.n_followers} followers")
    return graph


def _resolve_models(name: str, spec: Any, cfg: EnvConfig) -> AgentModels:
    N, n = cfg.n_followers, cfg.order
    if isinstance(spec, AgentModels):
        models = spec
    elif isinstance(spec, str) and spec == "paper":
        if n != 3:
            raise ValueError(f"{name}='paper' (Section 5) are third-order; order={n} needs {name}='integrator'")
        models = paper_agents(N)
    elif isinstance(spec, str) and spec == "integrator":
        models = integrator_chain(N)
    else:
        kind = ValueError if isinstance(spec, str) else ConfigTypeError
        raise kind(f"{name} must be 'paper', 'integrator' or an AgentModels; got {describe(spec)}")
    if models.n_followers != N:
        raise ValueError(f"{name} describes {models.n_followers} followers; n_followers = {N}")
    try:
        models.check_order(n)
    except Exception as exc:
        raise ValueError(f"{name}: {exc}") from exc
    return models


def _agents(cfg: EnvConfig, spec: Any) -> AgentModels:
    return _resolve_models("agents", spec, cfg)


def _plant(cfg: EnvConfig, spec: Any) -> AgentModels | None:
    return None if spec is None else _resolve_models("plant", spec, cfg)


def _probe_disturbance(dist: Disturbance, n_followers: int) -> Any:
    rng = np.random.default_rng(0)
    per_env = [dist.sample(rng, n_followers) for _ in range(_PROBE_T.size)]
    params = {key: np.stack([p[key] for p in per_env], axis=1) for key in per_env[0]}
    return dist.value(_PROBE_T.copy(), params)


def _disturbance(cfg: EnvConfig, spec: Any) -> Disturbance:
    dist = make_disturbance(spec)
    if dist.is_zero:
        return dist
    N = cfg.n_followers
    signature = "rho(t): times (B,) -> values broadcastable to (B, N)"
    try:
        out = _probe_disturbance(dist, N)
    except Exception as exc:
        raise ValueError(f"disturbance ({signature}) raised {type(exc).__name__} on a probe call: {exc}") from exc
    check_output("disturbance", out, (N, _PROBE_T.size), signature=signature)
    return dist


def _initial_state(cfg: EnvConfig, value: Any) -> Any:
    N, n = cfg.n_followers, cfg.order
    if isinstance(value, str):
        check_choice("initial_state", value, _INITIAL_STATE_NAMES)
        if value == "paper" and (N, n) != (8, 3):
            raise ValueError(
                "initial_state='paper' (Table 1) needs n_followers=8 and order=3; use 'uniform' or an array"
            )
        return value
    if isinstance(value, FixedInitialState):
        return check_array("initial_state", value.state, (N, n))
    if callable(value):
        signature = f"a callable rng -> finite array of shape ({N}, {n})"
        try:
            out = value(np.random.default_rng(0))
        except Exception as exc:
            raise ValueError(f"initial_state ({signature}) raised {type(exc).__name__} on a probe call: {exc}") from exc
        try:
            check_array("initial_state", out, (N, n))
        except ValueError as exc:
            raise ValueError(f"initial_state must be {signature}; on a probe call: {exc}") from None
        return value
    try:
        return check_array("initial_state", value, (N, n))
    except ConfigTypeError:
        raise ConfigTypeError(
            f"initial_state must be 'paper', 'uniform', a finite array of shape ({N}, {n}) or a callable"
            f" rng -> (N, n); got {describe(value)}"
        ) from None


def _leader_state(cfg: EnvConfig, value: Any) -> np.ndarray | None:
    return None if value is None else check_vector("leader_state", value, cfg.order)


def _leader_input(cfg: EnvConfig, value: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    if value is None:
        return None
    signature = "None or a callable u_l(t): times (B,) -> inputs (B,)"
    return check_callable("leader_input", value, lambda fn: fn(_PROBE_T.copy()), _PROBE_T.shape, signature=signature)


def _observation_fields(cfg: EnvConfig, value: Any) -> tuple[str, ...]:
    fields = check_names("observation_fields", value, example=str(DEFAULT_FIELDS))
    ObservationLayout(fields, cfg.order, cfg.t_f)  # unknown, repeated, or no 'e'
    return fields


def _reward(cfg: EnvConfig, value: Any) -> RewardConfig:
    if not isinstance(value, RewardConfig):
        raise ConfigTypeError(f"reward must be a RewardConfig; got {describe(value)}")
    return value


FIELD_RULES: dict[str, Callable[[EnvConfig, Any], Any]] = {
    "scenario": _scenario,
    "n_followers": lambda cfg, v: check_int("n_followers", v, 1, MAX_FOLLOWERS),
    "order": lambda cfg, v: check_order(v),
    "graph_seed": lambda cfg, v: check_int("graph_seed", v, 0),
    "t_f": lambda cfg, v: check_real(
        "t_f", v, MIN_T_F, allowed=f"a finite number > 0 (>= {MIN_T_F:.6g}, so that 1 / t_f is finite)"
    ),
    "dt": lambda cfg, v: check_real(
        "dt", v, 0.0, cfg.t_f, lo_open=True, allowed=f"a finite number > 0 and <= t_f = {cfg.t_f:g}"
    ),
    "substeps": lambda cfg, v: check_substeps(v),
    "integrator": lambda cfg, v: check_integrator(v),
    "horizon": lambda cfg, v: check_real(
        "horizon", v, cfg.dt, allow_none=True, allowed=f"None or a finite time >= dt = {cfg.dt:g}"
    ),
    "max_cycles": lambda cfg, v: check_int("max_cycles", v, 1, MAX_STEPS, allow_none=True),
    "comm_delay": lambda cfg, v: check_comm_delay(v),
    "comm_dropout": lambda cfg, v: check_comm_dropout(v),
    "comm_recovery": lambda cfg, v: check_comm_recovery(v),
    "input_hold": lambda cfg, v: check_input_hold(v),
    "measurement_noise": lambda cfg, v: check_measurement_noise(v),
    "action_mode": lambda cfg, v: check_action_mode(v),
    "action_bound": lambda cfg, v: check_action_bound(v),
    "normalize_actions": lambda cfg, v: check_bool("normalize_actions", v),
    "obs_dtype": lambda cfg, v: check_choice("obs_dtype", v, _OBS_DTYPES),
    "render_mode": lambda cfg, v: check_choice("render_mode", v, _RENDER_MODES),
    "divergence_bound": lambda cfg, v: check_real("divergence_bound", v, 0.0, MAX_DIVERGENCE_BOUND, lo_open=True),
    "graph": _resolve_graph,
    "agents": _agents,
    "plant": _plant,
    "disturbance": _disturbance,
    "initial_range": lambda cfg, v: check_range("initial_range", v),
    "initial_state": _initial_state,
    "leader_state": _leader_state,
    "leader_input": _leader_input,
    "observation_fields": _observation_fields,
    "reward": _reward,
}
assert set(FIELD_RULES) == _FIELD_NAMES, sorted(set(FIELD_RULES) ^ _FIELD_NAMES)


def _check_together(cfg: EnvConfig) -> None:
    """The constraints between fields (each field is valid on its own by now)."""
    if cfg.normalize_actions and not np.isfinite(cfg.action_bound):
        raise ValueError(
            f"action_bound must be finite when normalize_actions=True (it scales [-1, 1]); got {cfg.action_bound!r}"
        )
    if cfg.comm_delay == 0 and cfg.action_mode != "v":
        raise ValueError("comm_delay=0 (the loop solved exactly) needs action_mode='v'")
    if cfg.comm_recovery is not None and cfg.comm_dropout == 0.0:
        raise ValueError(
            f"comm_recovery={cfg.comm_recovery!r} needs comm_dropout > 0 (the probability that a working link fails)"
        )
    if cfg.max_cycles is None:
        horizon = 1.2 * cfg.t_f if cfg.horizon is None else cfg.horizon
        steps = horizon / cfg.dt
        if not steps <= MAX_STEPS:
            which = "horizon" if cfg.horizon is not None else "t_f"
            raise ValueError(
                f"{which} / dt gives {steps:.3g} control steps per episode, more than the {MAX_STEPS:.0e} allowed"
                f" (horizon = {horizon:g} s, dt = {cfg.dt:g} s); shorten the horizon, raise dt or set max_cycles"
            )
    check_buffer_size(
        "comm_delay",
        cfg.comm_delay * cfg.n_followers * 8,
        MAX_DELAY_BUFFER_BYTES,
        what=f"the delay buffer of one environment (comm_delay x N = {cfg.comm_delay} x {cfg.n_followers} float64)",
    )


# ---------------------------------------------------------------------- scenarios


def make_config(scenario: str = "paper_g2", **overrides: Any) -> EnvConfig:
    """The scenario's defaults with ``overrides`` applied, validated. Unknown names raise ValueError.

    The paper's defaults give way when the user changes the size they depend on: with ``n_followers``
    or ``order`` other than 8 and 3, ``initial_state='paper'`` becomes ``'uniform'`` and (for another
    order) ``agents='paper'`` becomes ``'integrator'``, unless the user asked for them.
    """
    if not isinstance(scenario, str) or scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {list(SCENARIOS)}; got {describe(scenario)}")
    unknown = sorted(set(overrides) - _FIELD_NAMES)
    if unknown:
        raise ValueError(
            f"unknown configuration field(s) {unknown}; valid fields: {sorted(_FIELD_NAMES - {'scenario'})}"
        )
    values = dict(SCENARIOS[scenario])
    values.update(overrides)
    # The sizes first, with their own rules, so the defaults below compare valid integers.
    n_followers = FIELD_RULES["n_followers"](None, values["n_followers"])  # type: ignore[arg-type]
    order = FIELD_RULES["order"](None, values["order"])  # type: ignore[arg-type]

    def default(name: str) -> Any:  # a scenario default the user did not override, or None
        value = values.get(name) if name not in overrides else None
        return value if isinstance(value, str) else None

    if (n_followers, order) != (8, 3) and default("initial_state") == "paper":
        values["initial_state"] = "uniform"
    if order != 3 and default("agents") == "paper":
        values["agents"] = "integrator"
    if n_followers != 8 and default("graph") in _PAPER_GRAPHS:
        raise ValueError(
            f"scenario {scenario!r} has the paper's 8 followers; n_followers={n_followers} needs graph=..."
        )
    cfg = EnvConfig(scenario=scenario, **values)
    object.__setattr__(cfg, "_made_by", (scenario, dict(overrides)))
    return cfg


def build_sim(config: EnvConfig, n_envs: int = 1) -> BatchSim:
    """The batched simulator of ``config``'s physics (observation and reward stay with the caller)."""
    leader = None
    if config.leader_state is not None or config.leader_input is not None:
        x0 = default_leader(config.order).x0 if config.leader_state is None else config.leader_state
        leader = Leader(x0, config.leader_input)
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
        comm_dropout=config.comm_dropout,
        comm_recovery=config.comm_recovery,
        input_hold=config.input_hold,  # type: ignore[arg-type]
    )
