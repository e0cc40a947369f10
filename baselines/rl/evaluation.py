"""Deterministic evaluation of a model during and after training, on fixed seeds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ptc_env import metrics
from ptc_env.time_grid import sample_index

__all__ = ["evaluate_model"]


def evaluate_model(model: Any, raw_env: Any, vecnorm: Any | None, seed: int) -> dict[str, Any]:
    """Deterministic episodes of ``model`` on ``raw_env`` (B = episodes environments, replayed from ``seed``).

    Observations are normalized with ``vecnorm``'s current statistics (not updated). Per episode: the
    return summed over agents (as :func:`ptc_env.metrics.episode_return`), ||e^f(t_f)||, divergence, and the
    benchmark's T_s(eps) and success(eps) for eps in :data:`ptc_env.metrics.BENCHMARK_EPS` (the metrics'
    own definitions on the recorded ||e^f(t_k)||: :func:`~ptc_env.metrics.settling_of_norms`,
    :func:`~ptc_env.metrics.success_of_norms`)."""
    N = raw_env.config.n_followers
    B = raw_env.num_envs // N
    cfg = raw_env.config
    k_f = sample_index(cfg.t_f, cfg.dt)  # the sample of t_f, as the metrics read it
    T = cfg.max_steps
    raw_env.seed(seed)
    obs = raw_env.reset()
    ret = np.zeros(B)
    alive = np.ones(B, dtype=bool)
    norms = np.full((T + 1, B), np.inf)  # ||e^f(t_k)||; a diverged episode stays inf from its end on
    norms[0] = _norm(raw_env.sim.e)
    state, starts = None, np.ones(raw_env.num_envs, dtype=bool)  # a recurrent policy's memory, per slot
    for k in range(T):
        o = vecnorm.normalize_obs(obs) if vecnorm is not None and vecnorm.norm_obs else obs
        a, state = model.predict(o, state=state, episode_start=starts, deterministic=True)
        obs, r, done, infos = raw_env.step(a)
        starts = np.asarray(done, dtype=bool)
        ret += np.where(alive, r.reshape(B, N).sum(axis=1), 0.0)
        done_env = done.reshape(B, N)[:, 0]
        now = _norm(raw_env.sim.e)  # a finished env has been reset: read its episode-end infos instead
        for b in np.flatnonzero(done_env):
            now[b] = math.sqrt(sum(infos[b * N + i]["error_norm"] ** 2 for i in range(N)))
        norms[k + 1] = np.where(alive, now, np.inf)
        alive &= ~(done_env & (k + 1 < T))  # done before the horizon: diverged
    diverged = ~alive
    e_tf = np.where(diverged, np.inf, norms[k_f])
    t = np.arange(T + 1) * cfg.dt
    out = {
        "episodes": B,
        "seed": seed,
        "mean_return": float(ret.mean()),
        "std_return": float(ret.std()),
        "mean_e_tf": float(np.mean(e_tf)),
        "median_e_tf": float(np.median(e_tf)),
        "diverged": float(diverged.mean()),
    }
    with np.errstate(invalid="ignore"):
        for eps in metrics.BENCHMARK_EPS:
            name = metrics.eps_name(eps)
            t_s = np.where(diverged, np.inf, metrics.settling_of_norms(t, norms, eps))
            out[f"success_{name}"] = float(np.mean(metrics.success_of_norms(t, norms, eps, cfg.t_f, diverged)))
            out[f"median_T_s_{name}"] = float(np.median(t_s))
    out["returns"] = ret.tolist()
    out["e_tf"] = e_tf.tolist()
    return out


def _norm(e: np.ndarray) -> np.ndarray:
    return np.sqrt((e * e).sum(axis=(1, 2)))
