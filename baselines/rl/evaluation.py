"""Deterministic evaluation of a model during and after training, on fixed seeds.

The model acts as the :class:`~baselines.rl.learned.LearnedPolicy` every table of the harness evaluates, its
episodes are run by :func:`ptc_env.rollouts` and each is scored by :func:`ptc_env.metrics.summarize`: a
training curve and a harness table measure a run the same way, episode for episode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ptc_env import metrics, rollouts
from ptc_env.config import EnvConfig
from ptc_env.env import PrescribedTimeConsensusEnv

from .learned import LearnedPolicy
from .residual import ResidualConfig
from .run_folder import Normalization

__all__ = ["evaluate_model", "evaluate_policy"]


def evaluate_model(
    model: Any,
    config: EnvConfig,
    vecnorm: Any | None,
    seed: int,
    episodes: int,
    residual: ResidualConfig | None = None,
) -> dict[str, Any]:
    """:func:`evaluate_policy` of ``model`` on the env of ``config`` it trains on, with the normalization
    statistics ``vecnorm`` (an SB3 ``VecNormalize``, its :class:`Normalization`, or None), not updated, and for
    a residual run the protocol ``residual`` describes under the network's correction."""
    if vecnorm is not None and not isinstance(vecnorm, Normalization):
        vecnorm = Normalization.from_vec_normalize(vecnorm)
    policy = LearnedPolicy.from_model(PrescribedTimeConsensusEnv(config), model, vecnorm, residual)
    return evaluate_policy(policy, config, seed, episodes)


def evaluate_policy(policy: Any, config: EnvConfig, seed: int, episodes: int) -> dict[str, Any]:
    """Episodes ``seed + k``, k < ``episodes``, of ``policy`` on ``config``, run as one batch.

    Per episode: the return summed over agents, ||e^f(t_f)|| (inf for an episode that diverged: infinitely
    far), divergence, and the benchmark's T_s(eps) and success(eps) for eps in
    :data:`ptc_env.metrics.BENCHMARK_EPS`; their means and medians over the episodes."""
    rows = rollouts(config, policy, range(seed, seed + episodes), max_batch=episodes, reduce=metrics.summarize)
    ret = np.array([r["return"] for r in rows])
    diverged = np.array([r["diverged"] for r in rows]) > 0
    e_tf = np.where(diverged, math.inf, [r["e_tf"] for r in rows])
    out = {
        "episodes": episodes,
        "seed": seed,
        "mean_return": float(ret.mean()),
        "std_return": float(ret.std()),
        "mean_e_tf": float(np.mean(e_tf)),
        "median_e_tf": float(np.median(e_tf)),
        "diverged": float(diverged.mean()),
    }
    for eps in metrics.BENCHMARK_EPS:
        name = metrics.eps_name(eps)
        out[f"success_{name}"] = float(np.mean([r[f"success_{name}"] for r in rows]))
        out[f"median_T_s_{name}"] = float(np.median([r[f"T_s_{name}"] for r in rows]))
    out["returns"] = ret.tolist()
    out["e_tf"] = e_tf.tolist()
    return out
