"""Deterministic evaluation of a model during and after training, on fixed seeds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ptc_env.grid import sample_index

__all__ = ["evaluate_model"]


def evaluate_model(model: Any, raw_env: Any, vecnorm: Any | None, seed: int) -> dict[str, Any]:
    """Deterministic episodes of ``model`` on ``raw_env`` (B = episodes environments, replayed from ``seed``).

    Observations are normalized with ``vecnorm``'s current statistics (not updated). Per episode: the
    return summed over agents (as :func:`ptc_env.metrics.episode_return`), ||e^f(t_f)|| and divergence."""
    N = raw_env.config.n_followers
    B = raw_env.num_envs // N
    cfg = raw_env.config
    k_f = sample_index(cfg.t_f, cfg.dt)  # the sample of t_f, as the metrics read it
    raw_env.seed(seed)
    obs = raw_env.reset()
    ret = np.zeros(B)
    alive = np.ones(B, dtype=bool)
    e_tf = np.full(B, np.nan)
    for k in range(cfg.max_steps):
        o = vecnorm.normalize_obs(obs) if vecnorm is not None and vecnorm.norm_obs else obs
        a, _ = model.predict(o, deterministic=True)
        obs, r, done, infos = raw_env.step(a)
        ret += np.where(alive, r.reshape(B, N).sum(axis=1), 0.0)
        done_env = done.reshape(B, N)[:, 0]
        if k + 1 == k_f:  # ||e^f(t_f)||: the simulator's error, or the episode-end infos of a finished env
            e = raw_env.sim.e
            e_tf = np.sqrt((e * e).sum(axis=(1, 2)))
            for b in np.flatnonzero(done_env):
                e_tf[b] = math.sqrt(sum(infos[b * N + i]["error_norm"] ** 2 for i in range(N)))
        alive &= ~(done_env & (k + 1 < cfg.max_steps))  # done before the horizon: diverged
    diverged = ~alive
    e_tf[diverged] = np.inf
    return {
        "episodes": B,
        "seed": seed,
        "mean_return": float(ret.mean()),
        "std_return": float(ret.std()),
        "mean_e_tf": float(np.mean(e_tf)),
        "median_e_tf": float(np.median(e_tf)),
        "diverged": float(diverged.mean()),
        "returns": ret.tolist(),
        "e_tf": e_tf.tolist(),
    }
