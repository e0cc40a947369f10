"""The episode rules over B environments, written once.

:class:`BatchEnv` sits on the physics (:class:`~ptc_env.core.BatchSim`) as a VMAS environment sits on its
world: it owns what turns a simulator into a benchmark task, for all B environments at once, on
``(B, N, ...)`` arrays:

* observations (:mod:`ptc_env.observations`): a fresh ``(B, N, d)`` array of ``obs_dtype`` per call, with
  the measurement noise of :mod:`ptc_env.sensors` added where ``measurement_noise > 0``;
* actions: scaled by ``action_bound`` when ``normalize_actions`` (the core clips at the bound, i.e. at
  [-1, 1] before scaling) and the clipped ones counted per agent and episode (``n_clipped``);
* reward (:mod:`ptc_env.reward`), per agent;
* divergence: a state beyond ``divergence_bound`` or non-finite, and any non-finite observation or
  reward, ends that environment's episode: its agents are terminated with reward
  ``-divergence_penalty`` and observations saturated to finite values, so nothing non-finite leaves
  unflagged;
* truncation after ``config.max_steps`` control steps;
* the per-agent infos (``t``, ``error_norm``, ``n_clipped``, ``diverged``; with ``comm_dropout > 0`` also
  ``n_dropped``, the messages lost on the agent's incoming links this episode).

The PettingZoo :class:`~ptc_env.env.PrescribedTimeConsensusEnv` (B = 1, dicts), the SB3 VecEnv
(B x N slots) and :func:`ptc_env.rollout.rollouts` (one batch of seeded episodes) are converters over
this class; none of them re-implements a rule.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .config import EnvConfig, build_sim
from .core import BatchSim
from .observations import ObservationLayout, ObservationWriter
from .reward import compute_reward, squared_norms
from .sensors import MeasurementNoise

__all__ = ["BatchEnv"]

_sum = np.add.reduce  # without ndarray.sum's Python wrapper: this runs every step


class BatchEnv:
    """B environments of one :class:`~ptc_env.config.EnvConfig` under the episode rules (module docstring).

    Args:
        config: the episode definition (``render_mode`` is ignored here: rendering belongs to the
            ParallelEnv).
        n_envs: B.
    """

    def __init__(self, config: EnvConfig, n_envs: int = 1) -> None:
        self.config = config
        self.sim: BatchSim = build_sim(config, n_envs=n_envs)  # validates n_envs
        self.n_envs = B = self.sim.n_envs
        self.n_followers = N = config.n_followers
        self.layout = ObservationLayout(config.observation_fields, config.order, config.t_f)
        self._writer = ObservationWriter(self.layout, self.sim)
        self.noise = None
        if config.measurement_noise > 0.0:
            self.noise = MeasurementNoise(config.measurement_noise, B, N, config.order, config.comm_delay >= 1)
        self.obs_dim = self.layout.size
        self.obs_dtype = np.dtype(config.obs_dtype)
        info = np.finfo(self.obs_dtype)  # kept as numbers: an finfo object does not copy
        self._sat = (float(info.max), float(info.min))
        self.max_steps = config.max_steps
        self.action_scale = config.action_bound if config.normalize_actions else 1.0
        # The action Box of every view: in the observations' dtype (float32 observations are a learning
        # configuration, and a float32 learner wants a float32 action space); a bound beyond that dtype is none.
        high = 1.0 if config.normalize_actions else float(config.action_bound)
        self.action_high = high if high <= float(info.max) else math.inf
        # The largest action whose scaled value is finite: > 1 (so that the core still clips and counts it) unless
        # action_bound is the largest float itself.
        self._max_action = float(np.finfo(float).max) / self.action_scale
        while not math.isfinite(self._max_action * self.action_scale):
            self._max_action = float(np.nextafter(self._max_action, 0.0))
        self.n_clipped = np.zeros((B, N), dtype=np.int64)
        self.err2 = np.zeros((B, N))  # ||e_i^f||^2 after the last reset or step
        self.any_diverged = False  # whether the last step ended some environment's episode by divergence
        self._none_diverged = np.zeros(B, dtype=bool)
        self._none_diverged.setflags(write=False)  # returned by every step without divergence: shared
        self._probe_reward()

    def _probe_reward(self) -> None:
        """A custom reward function is called once on zeros so that a wrong return fails here, by name."""
        fn = self.config.reward.fn
        if fn is None:
            return
        N, n = self.n_followers, self.config.order
        try:
            r = np.asarray(fn(np.zeros((2, N, n)), np.zeros((2, N)), np.zeros(2), self.config.t_f), dtype=float)
        except Exception as exc:  # noqa: BLE001 - any failure of the user's function is reported by name
            raise ValueError(f"reward.fn failed on a probe call fn(e (2,N,n), v (2,N), t (2,), t_f): {exc!r}") from exc
        if r.shape != (2, N):
            raise ValueError(f"reward.fn must return per-agent rewards of shape (B, N) = (2, {N}); got shape {r.shape}")

    # ------------------------------------------------------------------ episode
    def reset(
        self,
        env_ids: Sequence[int] | np.ndarray | None = None,
        *,
        seeds: Sequence[int | None] | None = None,
        x0: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start new episodes in ``env_ids`` (default all; ``seeds`` and ``x0`` as :meth:`BatchSim.reset`).

        Returns the observations of every environment, ``(B, N, d)``."""
        sim = self.sim
        sim.reset(env_ids, seeds=seeds, x0=x0)
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, dtype=int).reshape(-1)
        self.n_clipped[ids] = 0
        if self.noise is not None:  # drawn after the simulator's own draws of the episode
            self.noise.reset(ids, [sim.episode_generator(b) for b in ids], sim.e0)
        self._writer.refresh(sim, None if self.noise is None else self.noise.e0)
        self.err2 = squared_norms(sim.e)
        obs = self.observe()
        if not math.isfinite(float(obs.sum())):  # an initial error that overflows: saturated, as a step's are
            with np.errstate(invalid="ignore"):
                np.nan_to_num(obs, copy=False, nan=0.0, posinf=self._sat[0], neginf=self._sat[1])
        return obs

    def observe(self) -> np.ndarray:
        """Every agent's observation, ``(B, N, d)``: a fresh array (callers may keep it)."""
        obs = self._writer.write(self.sim, self.obs_dtype)
        return obs if self.noise is None else self.noise.apply(obs, self.layout)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance every environment one control step under ``actions`` ``(B, N)`` (the env's convention:
        v, or a in [-1, 1] when ``normalize_actions``).

        Returns ``(obs (B, N, d), rewards (B, N), terminated (B,), truncated (B,))``; ``terminated`` is
        divergence (a read-only array when no environment diverged; ``truncated`` too, while no environment is at
        its time limit)."""
        cfg, sim = self.config, self.sim
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise ValueError(f"actions must be real numbers; got dtype {a.dtype}")
        if self.action_scale == 1.0:
            sim.step(a)
        else:
            with np.errstate(over="ignore"):  # a finite action beyond max / scale: clipped below, not rejected
                scaled = a * self.action_scale
            try:
                sim.step(scaled)
            except ValueError:  # again with the finite actions clipped: the core then names only non-finite ones
                sim.step(np.where(np.isinf(a), a, np.clip(a, -self._max_action, self._max_action)) * self.action_scale)
        if sim.any_clipped:
            self.n_clipped += sim.clipped
        if self.noise is not None:
            self.noise.advance()
        bad_state = sim.any_diverged(cfg.divergence_bound)
        if bad_state:  # already flagged: the arithmetic on inf / NaN below need not warn
            with np.errstate(all="ignore"):
                err2, r, obs, finite = self._outputs()
        else:  # an overflow here still ends the episode, through the finiteness check
            err2, r, obs, finite = self._outputs()
        self.err2 = err2
        self.any_diverged = bad_state or not finite
        if self.any_diverged:
            diverged = sim.diverged(cfg.divergence_bound)
            diverged |= ~np.isfinite(r).all(axis=1)
            diverged |= ~np.isfinite(obs).all(axis=(1, 2))
            r = np.array(r, dtype=float)  # a custom reward function may return a read-only view
            r[diverged] = -cfg.reward.divergence_penalty
            rows = obs[diverged]  # never hand NaN or inf to a learner: saturate instead
            np.nan_to_num(rows, copy=False, nan=0.0, posinf=self._sat[0], neginf=self._sat[1])
            obs[diverged] = rows
            self.any_diverged = bool(diverged.any())
            truncated = sim.steps >= self.max_steps
            truncated &= ~diverged
            return obs, r, diverged, truncated
        if sim.most_steps < self.max_steps:  # the shared all-False array: nothing ended
            return obs, r, self._none_diverged, self._none_diverged
        return obs, r, self._none_diverged, sim.steps >= self.max_steps

    def _outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(err2, rewards, obs, all finite)`` after a step."""
        cfg, sim = self.config, self.sim
        e = sim.e
        err2 = squared_norms(e)
        r = compute_reward(cfg.reward, e, sim.v, sim.t, cfg.t_f, cfg.dt, err2)
        obs = self.observe()
        return err2, r, obs, math.isfinite(float(_sum(r, None)) + float(_sum(obs, None)))

    # ------------------------------------------------------------------ infos
    def agent_infos(self, env_id: int, diverged: bool = False) -> list[dict[str, Any]]:
        """The per-agent infos of environment ``env_id`` after the last reset or step, agent order."""
        t = float(self.sim.t[env_id])
        norms = np.sqrt(self.err2[env_id]).tolist()
        clipped = self.n_clipped[env_id].tolist()
        diverged = bool(diverged)
        if self.config.comm_dropout > 0.0:
            lost = self.sim.dropped_messages[env_id].tolist()
            return [
                {"t": t, "error_norm": norms[i], "n_clipped": clipped[i], "diverged": diverged, "n_dropped": lost[i]}
                for i in range(self.n_followers)
            ]
        return [
            {"t": t, "error_norm": norms[i], "n_clipped": clipped[i], "diverged": diverged}
            for i in range(self.n_followers)
        ]
