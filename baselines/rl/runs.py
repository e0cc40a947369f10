"""Run folders of ``baselines.rl.train.train``: finding their files, reading config.yaml, and the env
configuration's YAML round trip.

A run folder holds model.zip, vecnormalize.pkl and config.yaml (plus logs and checkpoints); the env is
saved as the keyword arguments of :func:`ptc_env.make_config` (``_kwargs_for_yaml``) and rebuilt from them
(:func:`env_config_from_kwargs`); ``_resolved`` records what the env actually was, ``_versions`` the
package versions. Module-level imports are light.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._jsonable import plain

__all__ = ["find_run_files", "load_run_config", "env_config_from_kwargs"]


def find_run_files(path: str | Path) -> tuple[Path, Path, Path]:
    """(model.zip, vecnormalize.pkl, config.yaml) of a run folder, a model path or a checkpoint path.

    A checkpoint ``runs/X/checkpoints/rl_model_1000_steps.zip`` pairs with
    ``rl_model_vecnormalize_1000_steps.pkl`` next to it and with ``runs/X/config.yaml``."""
    p = Path(path)
    if p.is_dir():
        model, vecnorm, run = p / "model.zip", p / "vecnormalize.pkl", p
    else:
        model = p if p.suffix == ".zip" else p.with_suffix(".zip")
        stem = model.stem
        if stem.endswith("_steps") and "_model_" in stem:  # SB3 CheckpointCallback naming
            prefix, rest = stem.split("_model_", 1)
            vecnorm = model.with_name(f"{prefix}_model_vecnormalize_{rest}.pkl")
        elif stem.startswith("best_model"):
            vecnorm = model.with_name("best_vecnormalize.pkl")
        else:
            vecnorm = model.with_name("vecnormalize.pkl")
        run = model.parent.parent if model.parent.name == "checkpoints" else model.parent
    config = run / "config.yaml"
    for f in (model, vecnorm, config):
        if not f.exists():
            raise FileNotFoundError(f"learned policy {str(path)!r}: missing {f}")
    return model, vecnorm, config


def load_run_config(path: str | Path) -> dict[str, Any]:
    """The resolved config.yaml of a run (folder, model or checkpoint path)."""
    import yaml

    p = Path(path)
    cfg = p if p.suffix in (".yaml", ".yml") else find_run_files(p)[2]
    with open(cfg) as fh:
        return yaml.safe_load(fh)


def _kwargs_for_yaml(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Env keyword arguments that ``ptc_env.make_config`` can rebuild from YAML (names, numbers, lists)."""
    from ptc_env.disturbances import Disturbance
    from ptc_env.reward import RewardConfig

    out: dict[str, Any] = {}
    for k, v in kwargs.items():
        if k == "reward" and isinstance(v, RewardConfig):
            if v.fn is not None:
                raise ValueError("a reward with a custom fn cannot be saved in config.yaml; use the weights")
            v = {f.name: getattr(v, f.name) for f in fields(v) if f.name != "fn"}
        elif k == "disturbance" and isinstance(v, Disturbance):
            if not is_dataclass(v):
                raise ValueError(f"disturbance {v!r} cannot be saved in config.yaml; use a name or a dataclass one")
            v = {"name": v.name, **asdict(v)}
        elif callable(v) and not isinstance(v, (str, bytes)):
            raise ValueError(f"env option {k}={v!r} (a callable) cannot be saved in config.yaml")
        elif hasattr(v, "adjacency"):
            raise ValueError(f"env option {k}: pass a graph preset name, not a Graph object, to train()")
        out[k] = plain(v)
    return out


def env_config_from_kwargs(kwargs: Mapping[str, Any]):
    """``ptc_env.make_config`` of saved (YAML) env keyword arguments: reward and disturbance dicts rebuilt."""
    import ptc_env
    from ptc_env.disturbances import _NAMED
    from ptc_env.reward import RewardConfig

    kw = dict(kwargs)
    if isinstance(kw.get("reward"), Mapping):
        kw["reward"] = RewardConfig(**kw["reward"])
    dist = kw.get("disturbance")
    if isinstance(dist, Mapping):
        d = dict(dist)
        kw["disturbance"] = _NAMED[d.pop("name")](**d)
    for key in ("initial_range",):
        if isinstance(kw.get(key), list):
            kw[key] = tuple(kw[key])
    if isinstance(kw.get("initial_state"), list):
        kw["initial_state"] = np.asarray(kw["initial_state"], dtype=float)
    if isinstance(kw.get("leader_state"), list):
        kw["leader_state"] = np.asarray(kw["leader_state"], dtype=float)
    return ptc_env.make_config(**kw)


def _resolved(cfg) -> dict[str, Any]:
    """What the env actually is (informational; the rebuild uses the keyword arguments)."""
    return plain(
        {
            "scenario": cfg.scenario,
            "n_followers": cfg.n_followers,
            "order": cfg.order,
            "t_f": cfg.t_f,
            "dt": cfg.dt,
            "substeps": cfg.substeps,
            "integrator": cfg.integrator,
            "horizon": cfg.horizon,
            "max_steps": cfg.max_steps,
            "comm_delay": cfg.comm_delay,
            "disturbance": cfg.disturbance.name,
            "initial_state": cfg.initial_state if isinstance(cfg.initial_state, str) else "array/callable",
            "initial_range": list(cfg.initial_range),
            "action_mode": cfg.action_mode,
            "action_bound": cfg.action_bound,
            "normalize_actions": cfg.normalize_actions,
            "observation_fields": list(cfg.observation_fields),
            "obs_dtype": cfg.obs_dtype,
            "reward": {f.name: getattr(cfg.reward, f.name) for f in fields(cfg.reward) if f.name != "fn"},
            "graph": {"adjacency": cfg.graph.adjacency, "leader_weights": cfg.graph.leader_weights},
            "divergence_bound": cfg.divergence_bound,
        }
    )


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import ptc_env

    return {
        "ptc_env": ptc_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": str(torch.__version__),
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "python": sys.version.split()[0],
    }
