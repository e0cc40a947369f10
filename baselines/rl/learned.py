"""Learned policies behind the scripted policies' interface, and the residual action a scripted protocol + RL.

:class:`LearnedPolicy` loads a run folder written by :func:`baselines.rl.train.train` (model.zip,
vecnormalize.json, config.yaml) and acts through :class:`~baselines.policy.Policy`: local observation
rows in, auxiliary inputs v out, one row per agent. The network is shared by all agents and sees only
the agent's own row, so a policy trained on 8 followers runs unchanged on 200 (the distributed
structure of Section 4 is the parameter sharing); what must match is the observation *layout* (fields
and order n), which is checked at construction.

Residual mode (``train(..., residual="tbg_robust")``): the applied input is

    v_i = clip( v_i^TBG(o_i) + residual_scale * a_i ,  -action_bound, action_bound ),   a_i in [-1, 1],

where v_i^TBG is the scripted protocol (eq. stc_control for ``tbg_robust``, eq. controller_lin for
``tbg_linear``) evaluated on the same local observation o_i, and a_i the learned correction. The
protocol is a local map of o_i, so adding it on the environment side keeps the learner distributed and
starts it at the protocol (a = 0 reproduces it exactly), from where RL can only trade effort and
accuracy under disturbance or coarse sampling, not relearn consensus. :class:`ResidualAction` is that
map; ``ResidualVecEnv`` (created lazily: it subclasses SB3's VecEnvWrapper) applies it around a
:class:`~baselines.rl.PTCVecEnv` for training, and :class:`LearnedPolicy` applies it at evaluation.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from ..policy import Policy, PolicySpec
from ..registry import make_policy
from .hyperparams import algo_class
from .runs import find_run_files, load_normalization, load_run_config

__all__ = ["LearnedPolicy", "ResidualAction", "ResidualVecEnv"]  # noqa: F822


class ResidualAction:
    """v = clip(v^scripted(obs) + scale * a, -bound, bound), row by row (see the module docstring).

    Args:
        base: a registered scripted policy name (``tbg_robust``, ``tbg_linear``, ...).
        spec: the environment's public description (observation slices) for the scripted policy.
        scale: the correction's reach in units of v (a in [-1, 1]); 0 gives the protocol exactly.
        bound: the actuator bound of the training env (the core clips there), inf for none.
        gains: the scripted policy's gains.
    """

    def __init__(
        self,
        base: str,
        spec: PolicySpec,
        scale: float,
        bound: float = float("inf"),
        gains: dict[str, Any] | None = None,
    ) -> None:
        if not (np.isfinite(scale) and scale >= 0):
            raise ValueError(f"residual_scale must be a finite number >= 0; got {scale!r}")
        self.base_name = base
        self.base = make_policy(base, spec, **(gains or {}))
        self.scale = float(scale)
        self.bound = float(bound)

    def reset(self, rows: np.ndarray | None = None) -> None:
        self.base.reset(rows)

    def scripted(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.base.act(obs), dtype=float).reshape(-1)

    def combine(self, obs: np.ndarray, a: np.ndarray) -> np.ndarray:
        """v ``(M,)`` for raw observation rows ``obs`` ``(M, d)`` and corrections ``a`` ``(M,)``."""
        a = np.clip(np.asarray(a, dtype=float).reshape(-1), -1.0, 1.0)
        return np.clip(self.scripted(obs) + self.scale * a, -self.bound, self.bound)


@functools.cache
def _residual_vec_env_class() -> type:
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ResidualVecEnv(VecEnvWrapper):
        """A PTCVecEnv whose action is a correction a in [-1, 1] added to a scripted protocol's v.

        The scripted v is computed from the raw (unnormalized) observations the wrapped env returned, so
        this wrapper sits directly on the PTCVecEnv, under VecMonitor / VecNormalize."""

        def __init__(self, venv: Any, base: str, scale: float, gains: dict[str, Any] | None = None) -> None:
            cfg = venv.config
            super().__init__(venv, action_space=spaces.Box(-1.0, 1.0, (1,), np.float64))
            self.config = cfg
            self.residual = ResidualAction(base, PolicySpec.from_env(venv), scale, cfg.action_bound, gains)
            self._obs: np.ndarray | None = None
            # v / bound, as Policy._to_action: the env's a * bound then rounds exactly as for the protocol alone
            self._bound = cfg.action_bound if cfg.normalize_actions else 1.0

        @property
        def sim(self):  # the training code's read-outs (eval callback); policies never read it
            return self.venv.sim

        def reset(self) -> np.ndarray:
            obs = self.venv.reset()
            self.residual.reset()
            self._obs = obs
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            if self._obs is None:
                raise RuntimeError("step() called before reset(); call reset() first")
            v = self.residual.combine(self._obs.astype(float, copy=False), actions)
            self.venv.step_async((v / self._bound)[:, None])

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            if done.any():
                self.residual.reset(np.flatnonzero(done))
            self._obs = obs
            return obs, rew, done, infos

    return ResidualVecEnv


def __getattr__(name: str) -> Any:  # ResidualVecEnv without importing SB3 with this module
    if name == "ResidualVecEnv":
        return _residual_vec_env_class()
    raise AttributeError(name)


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
    action convention. Rows are independent: any number of agents.
    """

    name = "learned"
    required_fields: tuple[str, ...] = ("e",)

    def __init__(
        self, env_or_spec: Any, path: str | Path, deterministic: bool = True, allow_pickle: bool = False
    ) -> None:
        super().__init__(env_or_spec)
        self.path = Path(path)
        model_path, vecnorm_path, config_path = find_run_files(path, allow_pickle)
        self.run_config = load_run_config(config_path)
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
        self.algo = self.run_config["algo"]
        self.model = _load_model(self.algo, model_path)
        self.vecnorm = load_normalization(vecnorm_path, allow_pickle)  # the statistics, not updated
        self.deterministic = bool(deterministic)
        resolved = self.run_config["env"]["resolved"]
        self.train_bound = float(resolved["action_bound"])
        res = self.run_config.get("residual")
        self.residual: ResidualAction | None = None
        if res:
            self.residual = ResidualAction(
                res["base"], self.spec, float(res["scale"]), self.train_bound, res.get("gains") or None
            )
        # Not checked against this env's dt: a learned policy is a map of observations, but it was tuned to
        # one control period; the evaluation harness reports train_dt next to the evaluation dt.
        self.train_dt = float(resolved["dt"])

    def reset(self, rows: np.ndarray | None = None) -> None:
        if self.residual is not None:
            self.residual.reset(rows)

    def correction(self, obs: np.ndarray) -> np.ndarray:
        """The network's action a in [-1, 1] for raw observation rows ``(M, d)``."""
        o = self.vecnorm.normalize_obs(np.asarray(obs, dtype=np.float64)) if self.vecnorm.norm_obs else obs
        a, _ = self.model.predict(np.asarray(o, dtype=np.float32), deterministic=self.deterministic)
        return np.clip(np.asarray(a, dtype=float).reshape(-1), -1.0, 1.0)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = self.correction(obs)
        if self.residual is not None:
            return self.residual.combine(obs, a)
        return a * self.train_bound


def _load_model(algo: str, path: Path) -> Any:
    return algo_class(algo).load(str(path), device="cpu")
