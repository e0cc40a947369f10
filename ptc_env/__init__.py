"""ptc-env: prescribed-time consensus of high-order multi-agent systems as a PettingZoo benchmark.

``parallel_env(**config)`` builds the ParallelEnv (``scenario="paper_g2"`` by default; any
:class:`EnvConfig` field can be overridden), ``env(**config)`` the AEC version, and
``rollout(env, policy)`` runs a policy into a :class:`Trajectory` for :mod:`ptc_env.metrics`, and
``rollouts(env, policy, seeds)`` runs one episode per seed as one batch. :class:`BatchEnv` is the
batched episode layer (observations, actions, reward, divergence, truncation) that both build on.
"""

from __future__ import annotations

from typing import Any

from . import metrics, tasks
from .batch_env import BatchEnv
from .config import EnvConfig, list_scenarios, make_config
from .core import BatchSim
from .env import ENV_NAME, PrescribedTimeConsensusEnv
from .graphs import Graph
from .rollout import rollout, rollouts
from .tasks import Task, get_task, list_tasks
from .tbg import TBG
from .trajectory import Trajectory

__version__ = "0.1.0"

__all__ = [
    "BatchEnv",
    "BatchSim",
    "ENV_NAME",
    "EnvConfig",
    "Graph",
    "PrescribedTimeConsensusEnv",
    "TBG",
    "Task",
    "Trajectory",
    "env",
    "get_task",
    "list_scenarios",
    "list_tasks",
    "make_config",
    "metrics",
    "parallel_env",
    "raw_env",
    "rollout",
    "rollouts",
    "tasks",
]


def parallel_env(**config: Any) -> PrescribedTimeConsensusEnv:
    """The ParallelEnv; keyword arguments are :class:`EnvConfig` fields plus ``scenario``."""
    return PrescribedTimeConsensusEnv(**config)


def raw_env(**config: Any):
    """The AEC version without wrappers (agents act in turn; the step happens once all have acted)."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper

    return parallel_to_aec_wrapper(parallel_env(**config))


def env(**config: Any):
    """The AEC version with PettingZoo's order-enforcing wrapper (once: ``parallel_to_aec`` adds it)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**config))


def _register() -> None:
    try:
        from pettingzoo import register
    except ImportError:  # pettingzoo without a registry
        return
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        register("parallel", ENV_NAME, entry_point="ptc_env:parallel_env")
        register("aec", ENV_NAME, entry_point="ptc_env:env")


_register()
