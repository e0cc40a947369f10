"""The PettingZoo ParallelEnv: a B = 1 view of the batched simulator.

## Description
N followers, chains of n integrators in normal form, must reach the leader's state exactly at the
prescribed time t_f over a directed graph with a spanning tree rooted at the leader (Colunga, Becerra,
Vázquez, Gómez-Gutiérrez, IEEE Access 2020). Each follower is an agent; the leader is scripted.

## Action space
``Box(-action_bound, action_bound, (1,), float64)`` (unbounded by default): the auxiliary input v_i; the env applies
u_i = (-f_i + v_i)/g_i (eq. CLtransformation) at the physics rate. With ``normalize_actions=True``
the box is [-1, 1] and v_i = action_bound * a_i; with ``action_mode="u"`` the action is u_i itself.
Out-of-box actions are clipped and counted in ``infos[agent]["n_clipped"]`` (this episode); non-finite actions or a
wrong shape raise ``ValueError``.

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
Termination when the state diverges (non-finite or beyond ``divergence_bound``): every agent is
terminated with ``infos[agent]["diverged"] = True`` and reward ``-divergence_penalty``.

## State
``state()`` is [x_1, ..., x_N, x_l] flattened (N n + n values): followers first, then the leader.

## Rendering
``render_mode="rgb_array"``: ``render()`` returns the figure of states, consensus errors (TBG
references dashed) and inputs so far. ``"human"`` shows it, redrawn every 5% of the episode.

## Seeding
``reset(seed=s)`` seeds the episode's generator (initial states when random, disturbance
parameters); later resets without a seed continue that generator.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .core import BatchSim
from .graphs import Graph
from .observations import ObservationLayout
from .reward import compute_reward, squared_norms
from .scenarios import EnvConfig, build_sim, make_config
from .trajectory import Trajectory

__all__ = ["PrescribedTimeConsensusEnv", "ENV_NAME"]

ENV_NAME = "ptc_consensus_v0"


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
        self.sim: BatchSim = build_sim(config, n_envs=1)
        self.observation_layout = ObservationLayout(config.observation_fields, config.order, config.t_f)
        self._writer = self.observation_layout.writer(self.sim)
        self._max_steps = config.max_steps
        N = config.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(N)]
        self.agents: list[str] = []
        self._dtype = np.dtype(config.obs_dtype)
        d = self.observation_layout.size
        obs_space = spaces.Box(-np.inf, np.inf, (d,), self._dtype)
        high = 1.0 if config.normalize_actions else config.action_bound
        act_space = spaces.Box(-high, high, (1,), np.float64)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, ((N + 1) * config.order,), np.float64)
        self._scale = config.action_bound if config.normalize_actions else 1.0
        self._n_clipped = np.zeros(N, dtype=np.int64)
        self._history: list[tuple] | None = None
        self._stride = max(1, config.max_steps // 2000)

    # ----------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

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
        x0 = None
        if options and "initial_state" in options:
            x0 = np.asarray(options["initial_state"], dtype=float)[None]
        self.sim.reset(seeds=None if seed is None else [seed], x0=x0)
        self._writer.refresh()
        self.agents = self.possible_agents[:]
        self._n_clipped[:] = 0
        self._steps = 0
        if self.render_mode is not None:
            self._history = []
            self._record(None)
        obs = self._observe()
        return obs, self._infos(False, squared_norms(self.sim.e)[0])

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode (or before reset()); call reset() first")
        try:
            a = np.array([actions[agent] for agent in self.agents], dtype=float)
        except KeyError as exc:
            raise ValueError(f"actions must hold one entry per live agent; missing {exc.args[0]!r}") from None
        except (ValueError, TypeError):
            a = None
        N = len(self.agents)
        if a is None or a.size != N:
            bad = [agent for agent in self.agents if np.size(actions[agent]) != 1]
            raise ValueError(f"each action must be a single value (shape (1,)); wrong for {bad or self.agents}")
        a = a.reshape(1, N)
        if self._scale != 1.0:
            a = a * self._scale  # the core clips to action_bound, i.e. to [-1, 1] before scaling
        sim = self.sim
        sim.step(a)
        if sim.any_clipped:
            self._n_clipped += sim.clipped[0]
        self._steps += 1
        cfg = self.config
        diverged = sim.any_diverged(cfg.divergence_bound)
        if diverged:
            with np.errstate(over="ignore", invalid="ignore"):
                err2 = squared_norms(sim.e)
            r = np.full(N, -cfg.reward.divergence_penalty)
        else:
            err2 = squared_norms(sim.e)
            r = compute_reward(cfg.reward, sim.e, sim.v, sim.t, cfg.t_f, cfg.dt, err2)[0]
        truncated = self._steps >= self._max_steps and not diverged
        obs = self._observe(diverged)
        if self._history is not None and (self._steps % self._stride == 0 or diverged or truncated):
            self._record(sim.v[0].copy())
        agents = self.agents
        rewards = dict(zip(agents, r.tolist()))
        terminations = dict.fromkeys(agents, diverged)
        truncations = dict.fromkeys(agents, truncated)
        infos = self._infos(diverged, err2[0])
        if diverged or truncated:
            self.agents = []
        # A figure per step would dominate a 60,000-step episode: redraw every 5% of it and at its end.
        if self.render_mode == "human" and (self._steps % max(1, self._max_steps // 20) == 0 or not self.agents):
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _observe(self, diverged: bool = False) -> dict[str, np.ndarray]:
        # A fresh array every step: callers may keep observations, so a reused buffer would mutate them.
        out = np.empty((1, len(self.possible_agents), self.observation_layout.size), dtype=self._dtype)
        self._writer.write(out)
        if diverged:  # never hand NaN to a learner: saturate instead
            info = np.finfo(self._dtype)
            np.nan_to_num(out, copy=False, nan=0.0, posinf=info.max, neginf=info.min)
        return dict(zip(self.possible_agents, out[0]))

    def _infos(self, diverged: bool, err2: np.ndarray) -> dict[str, dict]:
        t = float(self.sim.t[0])
        norms = np.sqrt(err2).tolist()
        n_clipped = self._n_clipped.tolist()
        return {
            agent: {"t": t, "error_norm": norms[i], "n_clipped": n_clipped[i], "diverged": diverged}
            for i, agent in enumerate(self.agents)
        }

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

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if not self._history:
            return None if self.render_mode == "human" else np.zeros((1, 1, 3), dtype=np.uint8)
        from .render import figure_to_rgb, plot_trajectory, show

        fig = plot_trajectory(self.trajectory_so_far())
        if self.render_mode == "rgb_array":
            return figure_to_rgb(fig)
        show(fig)
        return None

    def close(self) -> None:
        self._history = None
