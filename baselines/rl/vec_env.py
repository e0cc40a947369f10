"""A native parameter-sharing Stable-Baselines3 VecEnv over the batched simulator.

Every follower of every environment is one SB3 "env" (a slot): ``num_envs = B * N`` and slot
``b * N + i`` is follower i of environment b, so one shared policy acts for all agents from their local
observations (the distributed protocols of Section 4 are such shared maps). The B environments are one
:class:`~ptc_env.core.BatchSim`, stepped in a single numpy call, which is why this is an order of
magnitude faster than SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` (one
ParallelEnv and one dict round trip per environment and step).

The episode rules (observation, action scaling and clipping counts, reward, divergence, truncation,
infos) are those of :class:`ptc_env.batch_env.BatchEnv`, which the ParallelEnv views too, so both agree
environment by environment, bit for bit. SB3 conventions on top:

- an environment whose episode ends marks all its N slots done; their infos hold
  ``terminal_observation``, ``TimeLimit.truncated`` (True for the time limit only, False for
  divergence) and the ParallelEnv's per-agent infos (``t``, ``error_norm``, ``n_clipped``, ``diverged``);
  only those environments are reset (``sim.reset(env_ids)``), and the returned observations are the new
  episode's;
- slots of environments still running get empty info dicts (no per-slot Python work on the hot path);
- ``seed(s)`` seeds environment b with s + b (as ``BatchSim.seed``), i.e. environment b then replays
  ``parallel_env(...).reset(seed=s + b)``; the seeds are used by the next ``reset()`` only, later
  episodes continue each environment's generator (as the ParallelEnv's unseeded resets do).
- rewards are float64, as the ParallelEnv's (SB3's buffers cast them).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

import ptc_env
from ptc_env.batch_env import BatchEnv
from ptc_env.config import EnvConfig
from ptc_env.core import BatchSim

__all__ = ["PTCVecEnv"]

# Attributes that differ between the slots of one simulator; everything else is shared by all slots.
_SLOT_ATTRS = ("agent", "env_index", "agent_index")


class PTCVecEnv(VecEnv):
    """B environments x N followers as ``B * N`` parameter-sharing SB3 slots (see the module docstring).

    Args:
        config: the episode definition; built with ``ptc_env.make_config(**config_overrides)`` when None
            (``config_overrides`` may then name the ``scenario``; observations are then float32, with a
            float32 action Box, unless ``obs_dtype="float64"`` is given), else
            ``config.replace(**config_overrides)`` (the config's own dtype, float64 by default).
        n_envs: B, the number of simultaneous environments.
        seed: if given, ``seed(seed)`` before the first ``reset()`` (environment b gets seed + b).
    """

    def __init__(
        self, config: EnvConfig | None = None, n_envs: int = 1, seed: int | None = None, **config_overrides: Any
    ) -> None:
        if config is None:  # a learning path: the networks take float32 (a config keeps its own dtype)
            config_overrides.setdefault("obs_dtype", "float32")
            config = ptc_env.make_config(**config_overrides)
        elif config_overrides:
            config = config.replace(**config_overrides)
        if config.render_mode is not None:
            warnings.warn(
                "PTCVecEnv does not render; render_mode is ignored (render a ptc_env.parallel_env instead)",
                stacklevel=2,
            )
        self.batch = BatchEnv(config, n_envs=n_envs)
        self.config = config
        self.render_mode = None
        self.n_envs = B = self.batch.n_envs
        self.n_followers = N = config.n_followers
        self.possible_agents = [f"follower_{i}" for i in range(N)]
        self.observation_layout = self.batch.layout
        self._d = d = self.batch.obs_dim
        self._actions: np.ndarray | None = None
        self._reset_called = False
        # SB3 wants one dict per slot and step. Running slots share these empty dicts; they are checked
        # (one C-level any()) and rebuilt should a consumer ever have written into one.
        self._blank: list[dict[str, Any]] = [{} for _ in range(B * N)]
        high = self.batch.action_high
        super().__init__(
            num_envs=B * N,
            observation_space=spaces.Box(-np.inf, np.inf, (d,), self.batch.obs_dtype),
            action_space=spaces.Box(-high, high, (1,), self.batch.obs_dtype),
        )
        if seed is not None:
            self.seed(seed)

    @property
    def sim(self) -> BatchSim:
        """The simulator of the B environments (global state: for evaluation code, never for policies)."""
        return self.batch.sim

    # ------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seeds for the next ``reset()``: environment b (slots b N .. b N + N - 1) gets ``seed + b``.

        Stored slot-wise in ``self._seeds`` as SB3's base class does; ``reset()`` reads slot b N."""
        if seed is None:  # as SB3: draw one, so that the environments still get distinct seeds
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        N = self.n_followers
        self._seeds = [int(seed) + b for b in range(self.n_envs) for _ in range(N)]
        return self._seeds

    # --------------------------------------------------------------- episode
    def reset(self) -> VecEnvObs:
        """Reset every environment (with the pending seeds and options); returns obs ``(B N, d)``.

        ``set_options({"initial_state": (N, n) array})`` (or a list per slot; slot b N counts for env b)
        fixes the initial states, as the ParallelEnv's ``reset(options=...)``."""
        N, batch = self.n_followers, self.batch
        seeds = self._seeds[::N]
        options = self._options[::N]
        fixed = [b for b, opt in enumerate(options) if opt and "initial_state" in opt]
        if not fixed:
            obs = batch.reset(seeds=seeds)
        else:
            free = [b for b in range(self.n_envs) if b not in fixed]
            if free:
                batch.reset(free, seeds=[seeds[b] for b in free])
            x0 = np.stack([np.asarray(options[b]["initial_state"], dtype=float) for b in fixed])
            obs = batch.reset(fixed, seeds=[seeds[b] for b in fixed], x0=x0)
        self._reset_seeds()
        self._reset_options()
        self._reset_called = True
        self.reset_infos = self._episode_infos(range(self.n_envs))
        return obs.reshape(-1, self._d)

    def step_async(self, actions: np.ndarray) -> None:
        B, N = self.n_envs, self.n_followers
        raw = np.asarray(actions)
        if raw.dtype.kind not in "fiu":  # as the ParallelEnv: strings, booleans and complex are no input
            raise ValueError(f"actions must be real numbers (float or int); got an array of {raw.dtype}")
        a = raw.astype(float, copy=False)
        if a.size != B * N:
            raise ValueError(
                f"actions must hold one value per slot (num_envs = {B * N}, shape ({B * N}, 1)); got shape {a.shape}"
            )
        self._actions = a.reshape(B, N)

    def step_wait(self) -> VecEnvStepReturn:
        if not self._reset_called:
            raise RuntimeError("step() called before reset(); call reset() first")
        if self._actions is None:
            raise RuntimeError("step_wait() without a pending step_async()")
        batch = self.batch
        obs, r, diverged, truncated = batch.step(self._actions)
        self._actions = None
        done = diverged | truncated
        infos = self._infos()
        if done.any():
            ids = np.flatnonzero(done)
            terminal = obs[ids]  # a copy: obs is rewritten with the new episodes below
            summary = self._episode_infos(ids, diverged)
            N = self.n_followers
            for k, b in enumerate(ids.tolist()):
                trunc = bool(truncated[b])
                for i in range(N):
                    info = summary[k * N + i]
                    info["terminal_observation"] = terminal[k, i]
                    info["TimeLimit.truncated"] = trunc
                    infos[b * N + i] = info
            obs = batch.reset(ids)  # the other environments' rows are rewritten unchanged
            fresh = self._episode_infos(ids)
            for k, b in enumerate(ids.tolist()):
                self.reset_infos[b * N : (b + 1) * N] = fresh[k * N : (k + 1) * N]
        return obs.reshape(-1, self._d), r.reshape(-1), np.repeat(done, self.n_followers), infos

    def _infos(self) -> list[dict[str, Any]]:
        if any(self._blank):
            self._blank = [{} for _ in range(self.num_envs)]
        return self._blank.copy()

    def _episode_infos(self, ids: Sequence[int] | np.ndarray, diverged: np.ndarray | None = None) -> list[dict]:
        """The ParallelEnv's per-agent infos for the slots of environments ``ids``, slot order."""
        out: list[dict[str, Any]] = []
        for b in ids:
            out += self.batch.agent_infos(int(b), bool(diverged[b]) if diverged is not None else False)
        return out

    # ---------------------------------------------------------- slot access
    def _slot_attr(self, name: str, j: int) -> Any:
        b, i = divmod(j, self.n_followers)
        return {"agent": self.possible_agents[i], "env_index": b, "agent_index": i}[name]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per slot: ``agent`` (its follower name), ``env_index`` (b), ``agent_index`` (i); any other name
        is looked up on this object, then on ``config``, and is the same for every slot."""
        idx = list(self._get_indices(indices))
        if attr_name in _SLOT_ATTRS:
            return [self._slot_attr(attr_name, j) for j in idx]
        if attr_name in self.__dict__ or hasattr(type(self), attr_name):
            value = getattr(self, attr_name)
        elif hasattr(self.config, attr_name):
            value = getattr(self.config, attr_name)
        else:
            raise AttributeError(f"PTCVecEnv slots have no attribute {attr_name!r}")
        return [value] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set a shared attribute; the slots share one simulator, so ``indices`` must cover every slot."""
        idx = set(self._get_indices(indices))
        if attr_name in _SLOT_ATTRS:
            raise AttributeError(f"{attr_name!r} is fixed by the slot layout")
        if idx != set(range(self.num_envs)):
            raise ValueError(f"all {self.num_envs} slots share one simulator: set_attr({attr_name!r}) must target all")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method of the shared environment once; its result is repeated for every requested slot."""
        idx = list(self._get_indices(indices))
        method = getattr(self, method_name)
        result = method(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No gymnasium wrappers live inside: always False (wrap with VecMonitor, not Monitor)."""
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def close(self) -> None:
        self._actions = None
