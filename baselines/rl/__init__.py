"""Reinforcement-learning adapters: ptc-env as a native Stable-Baselines3 VecEnv (needs stable-baselines3).

``PTCVecEnv(config, n_envs=B)`` exposes the N followers of B batched environments as B N slots of one
shared (parameter-sharing) policy, without SuperSuit. ``baselines.rl.train.train(algo, ...)`` trains
PPO / SAC / TD3 on it (:mod:`baselines.rl.train`), ``LearnedPolicy(env, run_folder)`` runs a trained
model through the scripted policies' interface (:mod:`baselines.rl.learned`).

Modules: :mod:`.vec_env` (the VecEnv), :mod:`.residual` (the residual action and its settings),
:mod:`.learned` (a trained run as a policy), :mod:`.run_folder` (run folders, config.yaml, the env
configuration's YAML round trip), :mod:`.hyperparams` (the hyperparameter files), :mod:`.evaluation` (a
model's deterministic evaluation: the LearnedPolicy the harness evaluates, through ``ptc_env.rollouts``),
:mod:`.callbacks` (the SB3 callbacks; imports SB3), :mod:`.run_config` (what a training run is, resolved and
checked from ``train()``'s arguments or a run's config.yaml), :mod:`.train` (``train()``). Nothing here
imports the harness or the CLI.

The exports are resolved lazily (PEP 562): importing this package does not import torch or
stable-baselines3, so ``ptc-env`` starts fast; the first access to ``PTCVecEnv`` does.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PTCVecEnv", "LearnedPolicy", "ResidualAction", "ResidualVecEnv"]


def __getattr__(name: str) -> Any:
    if name == "PTCVecEnv":
        from .vec_env import PTCVecEnv

        return PTCVecEnv
    if name == "LearnedPolicy":
        from .learned import LearnedPolicy

        return LearnedPolicy
    if name == "ResidualAction":
        from .residual import ResidualAction

        return ResidualAction
    if name == "ResidualVecEnv":
        from .residual import residual_vec_env_class

        return residual_vec_env_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
