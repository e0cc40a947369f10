"""RLlib: ptc-env as a multi-agent env of Ray's registry, trained with one PPO policy shared by every follower.

    from baselines.rl.rllib import ppo_config, RLlibPolicy
    algo = ppo_config({"scenario": "ring"}, seed=0).build_algo()   # registers the env, starts a local Ray
    for _ in range(10):
        result = algo.train()
    policy = RLlibPolicy.from_algorithm(algo, env)                   # back into the project's policy interface

The pieces, each usable on its own:

- :func:`make_env` is the env creator: a *plain* config dict (the keyword arguments of
  :func:`ptc_env.make_config`, as YAML or JSON can hold them, plus an optional ``seed``) -> the
  ParallelEnv wrapped for RLlib. A plain dict is what RLlib ships to every env runner (and Tune puts in
  its search space), so no env object has to be pickled. :func:`register` puts it into Ray's registry
  under :data:`ENV_NAME` (the PettingZoo name); RLlib then builds the env in each runner by name.
- :func:`shared_policy_mapping` maps every agent to :data:`SHARED_POLICY`: parameter sharing, as the SB3
  path does (every follower is one slot of one network). The network sees one agent's local row, so the
  learned map is distributed and runs unchanged on any number of followers.
  ``ppo_config(parameter_sharing=False)`` gives each follower its own module instead (mapping = identity).
- Seeding: ``seed`` in the config dict seeds the env at creation (``seed + worker_index``, so runners
  differ), which makes even unseeded resets reproducible; :func:`ppo_config` also sets RLlib's own
  ``debugging(seed=...)``, which seeds each runner's first reset (and torch / numpy).
- Rendering: RLlib's ``ParallelPettingZooEnv.render()`` calls ``par_env.render(self.render_mode)``, the
  pre-1.0 PettingZoo signature, with its own ``render_mode`` (never set, so None); PettingZoo's
  ``render()`` takes no mode (the mode is fixed at construction). :class:`PTCMultiAgentEnv` is the
  wrapper with ``render()`` forwarded as PettingZoo defines it and ``render_mode`` taken from the env.
- :class:`RLlibPolicy` runs a trained module through :class:`~baselines.policy.Policy`, so
  ``ptc_env.rollouts``, ``metrics`` and the evaluation harness judge it like any scripted protocol.

The default env is the SB3 training env (the ``env`` section of ``hyperparams/ppo.yaml``: coarse dt,
exact zero-order hold, normalized actions with a finite bound) with float32 observations, which is
what a torch network takes. Ray is imported inside the functions that need it: this module imports
without ray, and the rest of the package never imports it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..policy import Policy

__all__ = [
    "ENV_NAME",
    "SHARED_POLICY",
    "default_env_config",
    "make_env",
    "register",
    "shared_policy_mapping",
    "independent_policy_mapping",
    "ppo_config",
    "RLlibPolicy",
    "evaluate",
    "PTCMultiAgentEnv",  # noqa: F822  (created on first access: it subclasses RLlib's wrapper)
]

ENV_NAME = "ptc_consensus_v0"
SHARED_POLICY = "shared_policy"
_NOT_ENV_KEYS = ("seed",)


def default_env_config(scenario: str | None = None, *, task: str | None = None, **overrides: Any) -> dict[str, Any]:
    """The plain config dict of the training env: the ``env`` section of ``hyperparams/ppo.yaml`` (the
    scenario's section applied), float32 observations, then ``overrides``. With ``task`` (a benchmark task
    of :mod:`ptc_env.tasks`) it is the task's frozen env instead, with normalized actions and float32
    observations; ``overrides`` may then set only the task's free keys."""
    if task is not None:
        if scenario is not None:
            raise ValueError("give a task or a scenario to train on, not both")
        return {"task": task, "normalize_actions": True, "obs_dtype": "float32", **overrides}
    from .hyperparams import load_hyperparams

    hp = load_hyperparams("ppo", scenario)
    return {"scenario": hp["scenario"], **dict(hp.get("env") or {}), "obs_dtype": "float32", **overrides}


def _parallel_env(config: Mapping[str, Any]):
    """The ParallelEnv of a plain config dict: make_config keyword arguments, or ``task`` and its free keys."""
    import ptc_env

    from .run_folder import env_config_from_kwargs

    kwargs = {k: v for k, v in config.items() if k not in _NOT_ENV_KEYS}
    if "task" in kwargs:
        from ptc_env.tasks import FREE_KEYS, get_task

        task = get_task(kwargs.pop("task"))
        fixed = sorted(set(kwargs) - set(FREE_KEYS))
        if fixed:
            raise ValueError(f"task {task.name!r} is frozen: {fixed} cannot be set (only {list(FREE_KEYS)})")
        kwargs = {**task.config, **kwargs}
    return ptc_env.PrescribedTimeConsensusEnv(env_config_from_kwargs(kwargs))


def make_env(config: Mapping[str, Any] | None = None) -> Any:
    """The env creator of Ray's registry: a plain config dict -> :class:`PTCMultiAgentEnv`.

    ``config`` holds :func:`ptc_env.make_config` keyword arguments (reward and disturbance as dicts, as
    in a run's config.yaml), or ``task`` (a benchmark task's name) with only the task's free keys, and
    optionally ``seed`` (an integer >= 0). RLlib passes an ``EnvContext``, a
    dict that also carries the runner's ``worker_index``: with a seed, runner w's env is seeded with
    ``seed + w``. An empty config is :func:`default_env_config`."""
    worker = int(getattr(config, "worker_index", 0) or 0)  # an EnvContext attribute, not a key
    config = dict(config) if config else default_env_config()
    seed = config.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be an integer >= 0; got {seed!r}")
    env = _parallel_env(config)
    if seed is not None:
        env.reset(seed=int(seed) + worker)
    return _wrapper_class()(env)


def register(name: str = ENV_NAME) -> str:
    """Register :func:`make_env` in Ray's registry as ``name`` (idempotent); returns the name.

    Call it before ``ray.init`` or after: Ray copies the registry to every worker it starts."""
    from ray.tune.registry import register_env

    register_env(name, make_env)
    return name


def shared_policy_mapping(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """Every follower -> :data:`SHARED_POLICY` (parameter sharing)."""
    return SHARED_POLICY


def independent_policy_mapping(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """Each follower -> its own module, named after the agent (``follower_0``, ...)."""
    return str(agent_id)


def ppo_config(
    env_config: Mapping[str, Any] | None = None,
    *,
    seed: int | None = 0,
    parameter_sharing: bool = True,
    num_env_runners: int = 0,
    num_envs_per_env_runner: int = 1,
    episodes_per_batch: int = 4,
    hidden: tuple[int, ...] = (64, 64),
    **training: Any,
) -> Any:
    """An RLlib ``PPOConfig`` for ptc-env (new API stack), the env registered as :data:`ENV_NAME`.

    Args:
        env_config: the env's plain config dict (default :func:`default_env_config`); must give
            ``normalize_actions=True`` and a finite ``action_bound``, as for SB3 training.
        seed: RLlib's seed (runner w's first reset gets ``seed + w``) and the env creator's; None leaves
            both unseeded.
        parameter_sharing: one module for all followers (:func:`shared_policy_mapping`), or one each.
        num_env_runners: 0 samples in the driver process (the lightest); more start Ray actors.
        episodes_per_batch: the train batch is this many whole episodes per env (``max_steps`` each);
            ``rollout_fragment_length`` is one episode.
        hidden: the policy and value networks' hidden layers (tanh; separate networks).
        training: further ``PPOConfig.training`` arguments (``lr``, ``num_epochs``, ``minibatch_size``,
            ``gamma``, ...), replacing the defaults taken from ``hyperparams/ppo.yaml``.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    env_config = dict(env_config) if env_config is not None else default_env_config()
    if seed is not None:
        env_config.setdefault("seed", int(seed))
    cfg = _parallel_env(env_config).config
    if not (cfg.normalize_actions and math.isfinite(cfg.action_bound)):
        raise ValueError("env_config: RLlib training needs normalize_actions=True and a finite action_bound")
    if episodes_per_batch < 1:
        raise ValueError(f"episodes_per_batch must be an integer >= 1; got {episodes_per_batch!r}")
    steps = cfg.max_steps
    runners = max(1, num_env_runners) * num_envs_per_env_runner
    batch = episodes_per_batch * steps * runners
    agents = [f"follower_{i}" for i in range(cfg.n_followers)]
    defaults = {
        "lr": 3e-4,
        "gamma": 0.99,
        "lambda_": 0.95,
        "clip_param": 0.2,
        "num_epochs": 10,
        "train_batch_size_per_learner": batch,
        # A multi-agent batch counts env steps; its minibatches count each module's agent steps.
        "minibatch_size": max(1, batch * (cfg.n_followers if parameter_sharing else 1) // 4),
        # Returns here are sums of -dt ||e|| over an episode, not O(1): RLlib's default value clip (10)
        # would stall the critic, and SB3's runs normalize rewards instead.
        "vf_clip_param": float("inf"),
        "grad_clip": 0.5,
    }
    register()
    config = (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            rollout_fragment_length=steps,
            batch_mode="complete_episodes",
        )
        .multi_agent(
            policies={SHARED_POLICY} if parameter_sharing else set(agents),
            policy_mapping_fn=shared_policy_mapping if parameter_sharing else independent_policy_mapping,
        )
        .rl_module(
            model_config=DefaultModelConfig(fcnet_hiddens=list(hidden), fcnet_activation="tanh", vf_share_layers=False)
        )
        .training(**{**defaults, **training})
    )
    if seed is not None:
        config = config.debugging(seed=int(seed))
    return config


class RLlibPolicy(Policy):
    """A trained RLlib module behind :class:`~baselines.policy.Policy`: local rows in, v out.

    The module's deterministic action (the Gaussian's mean) is clipped to [-1, 1], as the training env
    clipped it, and scaled by the *training* ``action_bound``; the base class then maps v to the
    evaluation env's own action convention, so it may be unnormalized, finer or larger."""

    name = "rllib"
    required_fields: tuple[str, ...] = ("e",)

    def __init__(self, env_or_spec: Any, module: Any, action_bound: float, deterministic: bool = True) -> None:
        super().__init__(env_or_spec)
        self.module = module
        self.train_bound = float(action_bound)
        self.deterministic = bool(deterministic)

    @classmethod
    def from_algorithm(cls, algo: Any, env_or_spec: Any, module_id: str = SHARED_POLICY, **kwargs: Any) -> RLlibPolicy:
        """The module ``module_id`` of a built (or restored) algorithm, with its training env's bound."""
        env_config = dict(algo.config.env_config)
        bound = _parallel_env(env_config).config.action_bound
        return cls(env_or_spec, algo.get_module(module_id), bound, **kwargs)

    def correction(self, obs: np.ndarray) -> np.ndarray:
        """The module's action a in [-1, 1] for observation rows ``(M, d)``."""
        import torch

        with torch.no_grad():
            batch = {"obs": torch.as_tensor(np.asarray(obs, dtype=np.float32))}
            out = self.module.forward_inference(batch)
            dist = self.module.get_inference_action_dist_cls().from_logits(out["action_dist_inputs"])
            if self.deterministic:
                dist = dist.to_deterministic()
            a = dist.sample().numpy()
        return np.clip(np.asarray(a, dtype=float).reshape(-1), -1.0, 1.0)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.correction(obs) * self.train_bound


def evaluate(algo: Any, seeds: Any = range(16), module_id: str = SHARED_POLICY) -> dict[str, Any]:
    """Deterministic episodes of the trained module on its training env (the algorithm's env config), one
    per seed, through :func:`ptc_env.rollouts`: the mean return (summed over agents, as SB3 runs report
    it), ||e^f(t_f)|| and the divergence rate."""
    import ptc_env
    from ptc_env import metrics

    env_config = {k: v for k, v in dict(algo.config.env_config).items() if k != "render_mode"}
    env = _parallel_env(env_config)
    rows = ptc_env.rollouts(
        env, RLlibPolicy.from_algorithm(algo, env, module_id), list(seeds), reduce=metrics.summarize
    )
    return {
        "episodes": len(rows),
        "mean_return": float(np.mean([r["return"] for r in rows])),
        "median_e_tf": float(np.median([r["e_tf"] for r in rows])),
        "diverged": float(np.mean([r["diverged"] for r in rows])),
    }


_WRAPPER: type | None = None


def _wrapper_class() -> type:
    global _WRAPPER
    if _WRAPPER is None:
        from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

        class PTCMultiAgentEnv(ParallelPettingZooEnv):
            """RLlib's ``ParallelPettingZooEnv`` with PettingZoo's ``render()`` (no mode argument), the
            wrapped env's ``render_mode``, and the agents in the env's order."""

            def __init__(self, env: Any) -> None:
                super().__init__(env)
                self.render_mode = env.render_mode
                # The base class lists the agents from a set, in string-hash order (PYTHONHASHSEED's).
                self.agents = list(env.possible_agents)
                self.possible_agents = list(env.possible_agents)

            def render(self) -> Any:
                return self.par_env.render()

        PTCMultiAgentEnv.__module__ = __name__
        _WRAPPER = PTCMultiAgentEnv
    return _WRAPPER


def __getattr__(name: str) -> Any:
    if name == "PTCMultiAgentEnv":
        return _wrapper_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
