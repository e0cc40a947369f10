"""Run a policy for one episode and keep everything the metrics and figures need."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .env import PrescribedTimeConsensusEnv
from .trajectory import Trajectory

__all__ = ["rollout", "Policy"]

Policy = Callable[[Mapping[str, np.ndarray]], Mapping[str, Any]]


def rollout(
    env: PrescribedTimeConsensusEnv,
    policy: Policy,
    *,
    seed: int | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
) -> Trajectory:
    """Reset ``env`` (with ``seed``), call ``policy.reset()`` if it has one, and step until the episode ends.

    ``policy`` maps the observation dict to the action dict. Returns a :class:`Trajectory` sampled at
    every control step. ``max_steps`` stops early (the trajectory then ends before the horizon).
    """
    obs, _ = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    sim = env.sim
    T = env.config.max_steps if max_steps is None else min(max_steps, env.config.max_steps)
    N, n = env.config.n_followers, env.config.order
    t = np.empty(T + 1)
    x = np.empty((T + 1, N, n))
    xl = np.empty((T + 1, n))
    e = np.empty((T + 1, N, n))
    v = np.empty((T, N))
    rho = np.empty((T, N))
    rewards = np.empty((T, N))
    t[0], x[0], xl[0], e[0] = sim.t[0], sim.x[0], sim.x_leader[0], sim.e[0]
    agents = env.possible_agents
    k = 0
    diverged = False
    while k < T:
        actions = policy(obs)
        obs, rew, term, trunc, infos = env.step(actions)
        v[k] = sim.v[0]
        rho[k] = sim.rho[0]
        rewards[k] = [rew[a] for a in agents]
        k += 1
        t[k], x[k], xl[k], e[k] = sim.t[0], sim.x[0], sim.x_leader[0], sim.e[0]
        if any(term.values()) or any(trunc.values()):
            diverged = any(info["diverged"] for info in infos.values())
            break
    return Trajectory(
        t=t[: k + 1],
        x=x[: k + 1],
        x_leader=xl[: k + 1],
        e=e[: k + 1],
        v=v[:k],
        rho=rho[:k],
        rewards=rewards[:k],
        t_f=env.config.t_f,
        dt=env.config.dt,
        agents=tuple(agents),
        diverged=diverged,
    )
