"""Reinforcement-learning adapters: ptc-env as a native Stable-Baselines3 VecEnv (needs stable-baselines3).

``PTCVecEnv(config, n_envs=B)`` exposes the N followers of B batched environments as B N slots of one
shared (parameter-sharing) policy, without SuperSuit.
"""

from __future__ import annotations

from .vec_env import PTCVecEnv

__all__ = ["PTCVecEnv"]
