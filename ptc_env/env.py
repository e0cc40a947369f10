"""The PettingZoo ParallelEnv: a B = 1 view of the batched simulator.

## Description
N followers, chains of n integrators in normal form, must reach the leader's state exactly at the
prescribed time t_f over a directed graph with a spanning tree rooted at the leader (Colunga, Becerra,
Vázquez, Gómez-Gutiérrez, IEEE Access 2020). Each follower is an agent; the leader is scripted.

## Action space
``Box(-action_bound, action_bound, (1,), obs_dtype)`` (unbounded by default; float64 unless the observations are
float32, the learning configuration; actions are applied in float64 either way): the auxiliary input v_i; the env
applies u_i = (-f_i + v_i)/g_i (eq. CLtransformation) at the physics rate. With ``normalize_actions=True``
the box is [-1, 1] and v_i = action_bound * a_i; with ``action_mode="u"`` the action is u_i itself.
Out-of-box actions are clipped and counted in ``infos[agent]["n_clipped"]`` (this episode). An action must be
one real number per live agent (shape ``(1,)`` or a scalar); a non-finite, complex, string or boolean action,
a wrong shape, a missing or an unknown agent raise ``ValueError`` naming the agent.

## Observation space
A flat float64 Box (``obs_dtype`` may be float32). ``env.observation_layout`` maps field names to
slices; the default fields are ``e`` (e_i^f(t), eq. follower_error), ``e0`` (e_i^f(0)), ``t``,
``tau`` (t/t_f), ``neighbour_input`` (sum_j a_ij v_j of the previous step: the paper's buffer),
``leader_feedforward`` (b_i u_l) and ``beta`` (beta_i). All of them are local to the agent.

## Rewards
Local, see :mod:`ptc_env.reward`: -dt (w_pre ||e_i^f||^2 before t_f, w_post ||e_i^f|| from t_f on,
plus w_effort v_i^2); the transient is free by default (w_pre = 0).

## Episode end
Truncation after ``max_steps`` control steps (horizon 1.2 t_f by default, or ``max_cycles``).
Termination when the state diverges (non-finite or beyond ``divergence_bound``) or an observation or
reward would be non-finite: every agent is terminated with ``infos[agent]["diverged"] = True``, reward
``-divergence_penalty`` and saturated (finite) observations; the next ``reset()`` starts clean. The
episode rules live in :class:`ptc_env.batch_env.BatchEnv`; this class converts them to dicts.

## State
``state()`` is [x_1, ..., x_N, x_l] flattened (N n + n values): followers first, then the leader.

## Rendering
``render_mode="rgb_array"``: ``render()`` returns the current frame, an (H, W, 3) uint8 image of the
episode up to now: every state component with the leader's, the per-agent consensus-error norms on a log
axis against the TBG reference ||H(t) e^f_i(0)||, the inputs, t_f marked; its time axis covers the whole
episode, so frames share one shape and show progress (a team of more than 12 followers is drawn as bands
over the followers). ``"human"`` shows the same frame in a window, updated every 5% of the episode.
``render_trajectory()`` returns the whole-record figure (:func:`ptc_env.render.plot_trajectory`: every
component of states and errors); :func:`ptc_env.render.animate` writes a GIF / MP4 of a trajectory.

## Seeding
``reset(seed=s)`` (an integer >= 0) seeds the episode's generator (initial states when random,
disturbance parameters); later resets without a seed continue that generator.

## Copies
``copy.deepcopy``, ``pickle`` and ``cloudpickle`` round trips give an independent env that continues
exactly as the original would.
"""

from __future__ import annotations

import operator
import sys
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .batch_env import BatchEnv
from .config import EnvConfig, make_config
from .core import BatchSim
from .graphs import Graph
from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover - typing only (matplotlib is imported at the first render)
    from matplotlib.figure import Figure

    from .animation import EpisodeFrame

__all__ = ["PrescribedTimeConsensusEnv", "ENV_NAME"]

ENV_NAME = "ptc_consensus_v0"
_OPTIONS = ("initial_state",)
_NDARRAY = {np.ndarray}
_REAL_DTYPES = {np.dtype(t) for t in ("float64", "float32", "float16", "int64", "int32", "int16", "int8")}
_dtype = operator.attrgetter("dtype")


class PrescribedTimeConsensusEnv(ParallelEnv):
    """Prescribed-time leader-follower consensus as a PettingZoo ParallelEnv (see the module docstring)."""

    metadata = {"name": ENV_NAME, "render_modes": ["human", "rgb_array"], "is_parallelizable": True, "render_fps": 10}

    def __init__(self, config: EnvConfig | None = None, **overrides: Any) -> None:
        if config is None:
            config = make_config(**overrides)
        elif overrides:
            config = config.replace(**overrides)
        self.config = config
        self.render_mode = config.render_mode
        self.batch = BatchEnv(config, n_envs=1)
        self.observation_layout = self.batch.layout
        self._max_steps = config.max_steps
        N = config.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(N)]
        self.agents: list[str] = []
        d = self.observation_layout.size
        obs_space = spaces.Box(-np.inf, np.inf, (d,), self.batch.obs_dtype)
        high = self.batch.action_high
        act_space = spaces.Box(-high, high, (1,), self.batch.obs_dtype)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, ((N + 1) * config.order,), np.float64)
        self._history: list[tuple] | None = None
        self._frame: EpisodeFrame | None = None  # the render figure, built at the first render()
        self._stride = max(1, config.max_steps // 2000)
        self._steps = 0

    # ----------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    @property
    def sim(self) -> BatchSim:
        """The simulator (B = 1): its read-outs are global state, for metrics and figures, never for policies."""
        return self.batch.sim

    @property
    def graph(self) -> Graph:
        """The communication graph: ``graph.adjacency`` (a_ij) and ``graph.leader_weights`` (b)."""
        return self.config.graph

    @property
    def t_f(self) -> float:
        return self.config.t_f

    # --------------------------------------------------------------- episode
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode. ``options={"initial_state": (N, n) array}`` fixes this episode's states."""
        if seed is not None and (
            isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0
        ):
            raise ValueError(f"seed must be None or an integer >= 0; got {seed!r}")
        x0 = None
        if options:
            if not isinstance(options, dict):
                raise ValueError(f"options must be a dict (keys {list(_OPTIONS)}); got {options!r}")
            unknown = sorted(map(str, set(options) - set(_OPTIONS)))
            if unknown:  # PettingZoo's API test passes arbitrary options, so these warn rather than raise
                warnings.warn(
                    f"reset(options=...): ignoring unknown key(s) {unknown}; known: {list(_OPTIONS)}", stacklevel=2
                )
            if "initial_state" in options:
                x0 = np.asarray(options["initial_state"], dtype=float)[None]
        obs = self.batch.reset(seeds=None if seed is None else [int(seed)], x0=x0)
        self.agents = self.possible_agents[:]
        self._steps = 0
        if self.render_mode is not None:
            self._history = []
            self._record(None)
        return dict(zip(self.possible_agents, obs[0])), self._infos(False)

    def _actions_array(self, actions: Any) -> np.ndarray:
        """The live agents' actions as a ``(1, N)`` float array; every malformed entry is named."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}; got {type(actions).__name__}")
        agents = self.agents
        try:
            vals = [actions[agent] for agent in agents]
        except KeyError as exc:
            raise ValueError(f"actions must hold one entry per live agent; missing {exc.args[0]!r}") from None
        if len(actions) != len(agents):
            extra = sorted(map(str, set(actions) - set(agents)))
            raise ValueError(f"actions for unknown or finished agent(s) {extra}; live agents: {agents}")
        # The common case in two C-level passes: numpy arrays only, of real dtypes only.
        if set(map(type, vals)) == _NDARRAY and set(map(_dtype, vals)) <= _REAL_DTYPES:
            try:
                a = np.array(vals, dtype=float)
                if a.size == len(agents):
                    return a.reshape(1, len(agents))
            except ValueError:  # size-1 arrays of different shapes, e.g. (1,) and (1, 1)
                pass
        bad = [agent for agent, x in zip(agents, vals, strict=True) if not _is_real_scalar(x)]
        if bad:
            raise ValueError(f"each action must be a single value, one real number of shape (1,); wrong for {bad}")
        return np.array([np.asarray(x, dtype=float).reshape(()) for x in vals]).reshape(1, len(agents))

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode (or before reset()); call reset() first")
        a = self._actions_array(actions)
        try:
            obs, r, term, trunc = self.batch.step(a)
        except ValueError as exc:  # the core names environment 0's follower: name the agent instead
            raise ValueError(str(exc).replace(" (env 0)", "")) from None
        self._steps += 1
        diverged, truncated = bool(term[0]), bool(trunc[0])
        if self._history is not None and (self._steps % self._stride == 0 or diverged or truncated):
            self._record(self.sim.v[0].copy())
        agents = self.agents
        rewards = dict(zip(agents, r[0].tolist()))
        terminations = dict.fromkeys(agents, diverged)
        truncations = dict.fromkeys(agents, truncated)
        infos = self._infos(diverged)
        if diverged or truncated:
            self.agents = []
        # A figure per step would dominate a 60,000-step episode: redraw every 5% of it and at its end.
        if self.render_mode == "human" and (self._steps % max(1, self._max_steps // 20) == 0 or not self.agents):
            self.render()
        return dict(zip(self.possible_agents, obs[0])), rewards, terminations, truncations, infos

    def _infos(self, diverged: bool) -> dict[str, dict]:
        return dict(zip(self.agents, self.batch.agent_infos(0, diverged)))

    def state(self) -> np.ndarray:
        """[x_1, ..., x_N, x_l] flattened: followers (N n values), then the leader (n values)."""
        return np.concatenate([self.sim.x[0].ravel(), self.sim.x_leader[0]])

    # ------------------------------------------------------------- rendering
    def _record(self, v: np.ndarray | None) -> None:
        sim = self.sim
        assert self._history is not None
        self._history.append((float(sim.t[0]), sim.x[0].copy(), sim.x_leader[0].copy(), sim.e[0].copy(), v))

    def trajectory_so_far(self) -> Trajectory:
        """The (decimated) record kept for rendering, as a Trajectory (rewards and rho not kept)."""
        if not self._history:
            raise RuntimeError("no history: create the env with render_mode='rgb_array' or 'human' and reset() it")
        t, x, xl, e, v = zip(*self._history)
        N = len(self.possible_agents)
        vs = np.array(v[1:]) if len(v) > 1 else np.zeros((0, N))
        return Trajectory(
            t=np.array(t),
            x=np.array(x),
            x_leader=np.array(xl),
            e=np.array(e),
            v=vs,
            rho=np.zeros_like(vs),
            rewards=np.zeros_like(vs),
            t_f=self.config.t_f,
            dt=self.config.dt,
            agents=tuple(self.possible_agents),
            diverged=bool(self.agents == [] and self._steps < self._max_steps),
        )

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The current frame: states, consensus-error norms against the TBG reference and inputs up to now,
        on a time axis fixed to the whole episode (``rgb_array``: an (H, W, 3) uint8 image, one shape for
        every call; ``human``: shown in a window, updated in place). One figure serves the env's lifetime and
        each call draws only what the curves gained, so rendering every step stays cheap. ``mode`` is for
        wrappers written against the pre-1.0 PettingZoo signature (RLlib's ``ParallelPettingZooEnv`` calls
        ``render(self.render_mode)`` with its own, unset mode): None or this env's own ``render_mode``."""
        if mode is not None and mode != self.render_mode:
            raise ValueError(
                f"render(mode={mode!r}): the render mode is fixed at construction; this env has "
                f"render_mode={self.render_mode!r}"
            )
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        frame = self._sync_frame()
        if self.render_mode == "rgb_array":
            return frame.render()
        from .render import show

        frame.render()
        show(frame.figure)
        return None

    def _sync_frame(self) -> EpisodeFrame:
        """The render figure, fed the samples recorded since the last call (a new episode starts it over)."""
        if self._frame is None:
            from .animation import EpisodeFrame

            self._frame = EpisodeFrame(
                self.possible_agents,
                self.config.order,
                self.config.t_f,
                self._max_steps * self.config.dt,
                capacity=self._max_steps // self._stride + 3,
                blit=self.render_mode == "rgb_array",
            )
        frame, history = self._frame, self._history or []
        if frame.token is not history:
            frame.restart(history[0][3] if history else None, token=history)
        new = history[frame.size :]
        if new:
            t, x, xl, e, v = zip(*new)
            nan = np.full(len(self.possible_agents), np.nan)  # no input has acted at the reset sample
            vs = np.array([nan if a is None else a for a in v])
            frame.extend(np.array(t), np.array(x), np.array(xl), np.array(e), vs)
        return frame

    def render_trajectory(self, **kwargs: Any) -> Figure:
        """The whole-record figure of the episode so far, every state and error component
        (:func:`ptc_env.render.plot_trajectory`, whose keyword arguments it takes): a
        ``matplotlib.figure.Figure``, for a report rather than for watching."""
        from .render import plot_trajectory

        return plot_trajectory(self.trajectory_so_far(), **kwargs)

    def close(self) -> None:
        if self._frame is not None:
            from .render import close_window

            close_window(self._frame.figure)
            self._frame.close()
            self._frame = None
        self._history = None


def _is_real_scalar(x: Any) -> bool:
    """One real number: a Python int/float or a real numeric array of one element (never bool, str, complex)."""
    if isinstance(x, (bool, np.bool_)):
        return False
    if isinstance(x, float):
        return True
    if isinstance(x, int):  # beyond the float range (10**400) it is no float64 at all
        return abs(x) <= sys.float_info.max
    if isinstance(x, (np.ndarray, np.generic)):
        return x.size == 1 and x.dtype.kind in "fiu"
    return False
