"""Hyperparameters of the training runs: the versioned ``hyperparams/<algo>.yaml`` files, merged and resolved.

``load_hyperparams(algo, scenario, overrides)`` resolves ``default`` <- the scenario's (or benchmark task's) section <-
``overrides`` (flat, dotted or nested); ``algo_class`` names the SB3 class; ``algo_kwargs`` turns the
``algo`` section into the SB3 constructor's keyword arguments. Module-level imports are light (yaml,
torch and SB3 are imported by the functions that need them).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .residual import HYPERPARAMETERS as RESIDUAL_HYPERPARAMETERS

__all__ = [
    "ALGOS",
    "HYPERPARAMS_DIR",
    "load_hyperparams",
    "read_hyperparams_file",
    "algo_class",
    "algo_kwargs",
    "deep_merge",
    "nest",
]

ALGOS = ("ppo", "sac", "td3", "recurrent_ppo")
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
_SECTIONS = (
    "default_scenario",
    "timesteps",
    "n_envs",
    "torch_threads",
    "env",
    "normalize",
    *RESIDUAL_HYPERPARAMETERS,  # residual_scale, residual_form, ...
    "eval",
    "checkpoint_every",
    "algo",
)


def deep_merge(base: dict, extra: Mapping) -> dict:
    """A copy of ``base`` with ``extra`` merged in: nested mappings key by key, anything else replaced."""
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def nest(flat: Mapping[str, Any]) -> dict:
    """``{"algo.n_steps": 64, "learning_rate": 1e-3, "eval": {...}}`` -> nested sections; names that are not
    a section go to ``algo`` (the SB3 constructor's keyword arguments)."""
    out: dict = {}
    for key, value in flat.items():
        parts = key.split(".")
        if parts[0] not in _SECTIONS:
            parts = ["algo"] + parts
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if isinstance(value, Mapping) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]] = deep_merge(node[parts[-1]], value)
        else:
            node[parts[-1]] = value
    return out


def read_hyperparams_file(file: str | Path) -> dict[str, Any]:
    """A hyperparameter file, checked: YAML with ``version`` and a ``default`` mapping, its ``scenarios`` and
    ``tasks`` (if any) mappings of mappings; else RunFileError naming the file and the section."""
    from .run_folder import RunFileError, read_yaml, require_sections

    what = "a hyperparameter file (version, default, scenarios, tasks)"
    doc = read_yaml(file, what)
    require_sections(doc, file, "the hyperparameter file", ("version", "default"))
    for key in ("default", "scenarios", "tasks"):
        section = doc.get(key) if key != "default" else doc[key]
        if key != "default" and section is None:
            continue
        if not isinstance(section, Mapping) or (
            key != "default" and not all(isinstance(v, Mapping) or v is None for v in section.values())
        ):
            raise RunFileError(f"{file}: its {key!r} section is not a mapping of settings; expected {what}")
    return doc


def load_hyperparams(
    algo: str, scenario: str | None = None, overrides: Mapping[str, Any] | None = None, path: str | Path | None = None
) -> dict[str, Any]:
    """Resolved hyperparameters: ``default`` <- ``scenarios[scenario]`` <- ``overrides`` (see :func:`nest`).

    The result holds ``version`` and ``file`` besides the sections, and ``scenario`` (the given one or the
    file's ``default_scenario``)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
    file = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yaml"
    doc = read_hyperparams_file(file)
    hp = copy.deepcopy(doc["default"])
    scenario = scenario or hp.get("default_scenario", "paper_g2")
    # a benchmark task's section (``tasks:``) or a scenario's (``scenarios:``)
    section = (doc.get("tasks") or {}).get(scenario) or (doc.get("scenarios") or {}).get(scenario) or {}
    hp = deep_merge(hp, section)
    if overrides:
        hp = deep_merge(hp, nest(overrides))
    hp["version"] = doc["version"]
    hp["file"] = file.name
    hp["scenario"] = scenario
    return hp


def algo_class(algo: str) -> type:
    import stable_baselines3 as sb3

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
    if algo == "recurrent_ppo":  # sb3-contrib's PPO with an LSTM policy (the rl extra installs it)
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError as exc:
            raise ValueError("algo 'recurrent_ppo' needs sb3-contrib: pip install 'ptc-env[rl]'") from exc
        return RecurrentPPO
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def algo_kwargs(algo_hp: Mapping[str, Any], num_envs: int) -> dict[str, Any]:
    """SB3 constructor arguments from the YAML's ``algo`` section (strings -> torch / SB3 objects)."""
    import torch.nn as nn

    kw = copy.deepcopy(dict(algo_hp))
    kw.pop("policy", None)
    pk = kw.get("policy_kwargs") or {}
    act = pk.get("activation_fn")
    if isinstance(act, str):
        acts = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU, "gelu": nn.GELU}
        if act.lower() not in acts:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {list(acts)}; got {act!r}")
        pk["activation_fn"] = acts[act.lower()]
    if pk:
        kw["policy_kwargs"] = pk
    noise = kw.pop("action_noise", None)
    if noise:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        cls = {"normal": NormalActionNoise, "ou": OrnsteinUhlenbeckActionNoise}[noise.get("type", "normal")]
        kw["action_noise"] = cls(mean=np.zeros(1), sigma=float(noise.get("sigma", 0.1)) * np.ones(1))
    if "batch_size" in kw and "n_steps" in kw:  # PPO: a minibatch no larger than the rollout
        kw["batch_size"] = int(min(kw["batch_size"], kw["n_steps"] * num_envs))
    return kw
