"""Learned policies behind the scripted policies' interface: a trained run folder as a :class:`Policy`.

:class:`LearnedPolicy` loads a run folder written by :func:`baselines.rl.train.train` (model.zip,
vecnormalize.json, config.yaml) and acts through :class:`~baselines.policy.Policy`: local observation
rows in, auxiliary inputs v out, one row per agent. The network is shared by all agents and sees only
the agent's own row, so a policy trained on 8 followers runs unchanged on 200 (the distributed
structure of Section 4 is the parameter sharing); what must match is the observation *layout* (fields
and order n), which is checked at construction.

Residual runs (``train(..., residual="tbg_robust")``): the policy adds the network's correction to the
scripted protocol the run was trained on, as in training (:mod:`baselines.rl.residual`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..policy import Policy
from .hyperparams import ALGOS, algo_class
from .residual import ResidualAction, ResidualConfig
from .run_folder import (
    Normalization,
    RunFileError,
    check_model_archive,
    find_run_files,
    is_real,
    load_normalization,
    load_run_config,
)

__all__ = ["LearnedPolicy", "read_learned_config"]


def _layout(slices: dict[str, Any]) -> dict[str, tuple[int, int]]:
    out = {}
    for k, s in slices.items():
        out[k] = (s.start, s.stop) if isinstance(s, slice) else (int(s[0]), int(s[1]))
    return out


class LearnedPolicy(Policy):
    """A trained SB3 model as a :class:`Policy` (obs dict -> action dict) on any env with its layout.

    Args:
        env_or_spec: the env (or :class:`PolicySpec`) it will act on; its observation layout must equal
            the training layout (same fields in the same order and the same order n), else ValueError.
        path: run folder (model.zip + vecnormalize.json + config.yaml), model path or checkpoint path.
        deterministic: the policy's mean action (default) or a sample.
        allow_pickle: also read an older run's ``vecnormalize.pkl`` (a pickle, which can run arbitrary code
            when loaded; with a warning). The statistics are otherwise JSON, read without pickle.

    The model.zip is SB3's format, which holds cloudpickle data (loading it can run arbitrary code): load
    only run folders from a trusted source.

    The saved VecNormalize statistics normalize each row as in training; the network's action in
    [-1, 1] becomes v = action_bound * a with the *training* action_bound (or, for residual runs,
    v = clip(v^scripted + residual_scale * a, +-action_bound)); the base class then maps v to this env's
    action convention. Rows are independent: any number of agents (a recurrent model, ``recurrent_ppo``, keeps
    one memory per row, from the row's episode start).
    """

    name = "learned"
    required_fields: tuple[str, ...] = ("e",)

    def __init__(
        self, env_or_spec: Any, path: str | Path, deterministic: bool = True, allow_pickle: bool = False
    ) -> None:
        super().__init__(env_or_spec)
        self.path = Path(path)
        model_path, vecnorm_path, config_path = find_run_files(path, allow_pickle)
        self.run_config = read_learned_config(config_path)
        trained = _layout(self.run_config["observation"]["slices"])
        here = _layout(dict(self.spec.slices))
        if (
            list(trained.items()) != list(here.items())
            or self.run_config["env"]["resolved"]["order"] != self.spec.order
        ):
            raise ValueError(
                f"learned policy {str(path)!r} was trained on observation layout {trained} (order "
                f"{self.run_config['env']['resolved']['order']}); this env has {here} (order {self.spec.order}). "
                f"Build the env with observation_fields={list(trained)} and order="
                f"{self.run_config['env']['resolved']['order']}"
            )
        model = _load_model(self.run_config["algo"], model_path)
        vecnorm = load_normalization(vecnorm_path, allow_pickle)  # the statistics, not updated
        seen = tuple(getattr(model.observation_space, "shape", ()) or ())
        if vecnorm.norm_obs and vecnorm.obs_mean.shape != seen:
            raise RunFileError(
                f"{vecnorm_path}: normalization statistics of shape {vecnorm.obs_mean.shape} for the model's "
                f"observations of shape {seen}; expected the statistics of this run"
            )
        resolved = self.run_config["env"]["resolved"]
        residual = _residual_of(config_path, self.run_config) if self.run_config.get("residual") else None
        # Not checked against this env's dt: a learned policy is a map of observations, but it was tuned to
        # one control period; the evaluation harness reports train_dt next to the evaluation dt.
        self._take(model, vecnorm, float(resolved["action_bound"]), float(resolved["dt"]), residual, deterministic)

    @classmethod
    def from_model(
        cls, env_or_spec: Any, model: Any, vecnorm: Normalization | None, residual: ResidualConfig | None = None
    ) -> LearnedPolicy:
        """The policy of a model in memory (training's own evaluations), on the env it trains on: its action
        bound and control period are the training ones; ``vecnorm`` None: observations not normalized."""
        self = cls.__new__(cls)
        Policy.__init__(self, env_or_spec)
        self.path, self.run_config = None, None
        self._take(model, vecnorm, self.spec.action_bound, self.spec.dt, residual, True)
        return self

    def _take(
        self, model: Any, vecnorm: Normalization | None, bound: float, dt: float, residual: ResidualConfig | None,
        deterministic: bool,
    ) -> None:  # fmt: skip
        self.model, self.vecnorm, self.deterministic = model, vecnorm, bool(deterministic)
        self.train_bound, self.train_dt = bound, dt
        self.residual = None if residual is None else ResidualAction.from_config(residual, self.spec, bound)
        # A recurrent model's hidden state per row (None: every row at its start); unused by the others.
        self._state: Any = None
        self._starts: np.ndarray | None = None

    def reset(self, rows: np.ndarray | None = None) -> None:
        if self.residual is not None:
            self.residual.reset(rows)
        if rows is None or self._starts is None:  # a recurrent policy's memory: per row, from the row's start
            self._state = self._starts = None
        else:
            self._starts[rows] = True

    def correction(self, obs: np.ndarray) -> np.ndarray:
        """The network's action a in [-1, 1] for raw observation rows ``(M, d)``, flat ``(M * action_dim,)``."""
        if self.residual is not None:
            obs = self.residual.observe(obs)
        if self.vecnorm is not None and self.vecnorm.norm_obs:
            obs = self.vecnorm.normalize_obs(np.asarray(obs, dtype=np.float64))
        if self._starts is None or self._starts.shape[0] != obs.shape[0]:  # new rows: every memory starts
            self._state, self._starts = None, np.ones(obs.shape[0], dtype=bool)
        a, self._state = self.model.predict(
            np.asarray(obs, dtype=np.float32), state=self._state, episode_start=self._starts,
            deterministic=self.deterministic,
        )  # fmt: skip
        self._starts[:] = False
        return np.clip(np.asarray(a, dtype=float).reshape(-1), -1.0, 1.0)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = self.correction(obs)
        if self.residual is not None:
            return self.residual.combine(obs, a)
        return a * self.train_bound


def _is_slices(value: Any) -> bool:
    return isinstance(value, dict) and all(
        isinstance(k, str) and isinstance(v, list) and len(v) == 2 and all(isinstance(i, int) for i in v)
        for k, v in value.items()
    )


def _is_order(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


# the sections of config.yaml that LearnedPolicy reads, and what each must be
_READ_TYPES = {
    "observation.fields": (lambda v: isinstance(v, list) and all(isinstance(f, str) for f in v), "a list of names"),
    "observation.slices": (_is_slices, "a mapping of field names to [start, stop]"),
    "env.resolved.order": (_is_order, "an integer >= 1"),
    "env.resolved.action_bound": (is_real, "a number"),
    "env.resolved.dt": (is_real, "a number"),
    "algo": (lambda v: v in ALGOS, f"one of {list(ALGOS)}"),
}


def read_learned_config(path: str | Path) -> dict[str, Any]:
    """config.yaml of a learned run (a run folder, model or checkpoint path, or the file), with the sections
    a learned policy reads checked for their types: a damaged or foreign file is RunFileError naming it."""
    return load_run_config(path, types=_READ_TYPES)


def _residual_of(path: Path, run_config: dict[str, Any]) -> ResidualConfig:
    """The run's residual settings; a section that does not describe one is RunFileError naming config.yaml."""
    try:
        return ResidualConfig.from_section(run_config["residual"])
    except (TypeError, ValueError) as exc:
        raise RunFileError(
            f"{path}: its residual section does not describe a residual ({exc}); expected the section that "
            "ptc-env train wrote"
        ) from exc


def _load_model(algo: str, path: Path) -> Any:
    """The SB3 (or sb3-contrib) model of ``algo`` saved at ``path``, on the CPU (the archive checked first)."""
    return algo_class(algo).load(str(check_model_archive(path)), device="cpu")
