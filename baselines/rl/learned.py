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

Disturbance-gain form (``form="disturbance_gain"``, H = ``history``): the correction is linear in the agent's
own one-step disturbance estimates d̂_i (:class:`DisturbanceEstimate`) over its last H steps,

    v_i = clip( v_i^base(o_i) + beta_i^{-1} sum_{j<H} residual_scale * a_ij d̂_i(k-j),  -bound, bound ),

with a_i in [-1, 1]^H the network's action (a state-dependent gain; the network also sees the H estimates).
A gain of 1 on d̂_i(k) cancels the last period's lumped disturbance (w_i gets -d̂_i), (2, -1) extrapolates it
linearly. Where the model is right every d̂_i is zero to rounding, so the correction vanishes whatever the
network outputs and the policy is as exact as its base: the structure, not training, keeps the nominal case.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from ptc_env.chain import zoh, zoh_residual

from ..policy import Policy, PolicySpec
from ..registry import make_policy
from .hyperparams import ALGOS, algo_class
from .runs import (
    RunFileError,
    check_model_archive,
    find_run_files,
    is_real,
    load_normalization,
    load_run_config,
)

__all__ = ["LearnedPolicy", "ResidualAction", "ResidualVecEnv", "read_learned_config"]  # noqa: F822


#: Features a residual learner may see besides its observation row, computed from the agent's own history.
FEATURES: tuple[str, ...] = ("disturbance_estimate",)
#: How the network's action enters v (see the module docstring).
FORMS: tuple[str, ...] = ("additive", "disturbance_gain")


class DisturbanceEstimate:
    """d̂_i(k) = Γ⁺ (e_i(k) - Φ e_i(k-1) - Γ w_i(k-1)): the one-step prediction residual of the exact
    zero-order-hold error model e_i(k+1) = Φ e_i(k) + Γ w_i(k) (:func:`ptc_env.chain.zoh`), in units of the
    input it enters like, i.e. the period-average of the lumped matched disturbance acting on agent i's error.

    Local: w_i(k) = b_i u_l - beta_i v_i + sum_j a_ij v_j is the agent's own virtual input, known from its
    own action a_i and observation (with ``comm_delay=0`` the env applies v_i = a_i + beta_i^{-1} sum_j a_ij v_j,
    so w_i = b_i u_l - beta_i a_i exactly; through the buffer, the observed delayed sum stands in for the
    current one, and the neighbours' change over the step shows up in d̂). 0 at the first step of an episode.
    """

    size = 1

    def __init__(self, spec: PolicySpec) -> None:
        self.n = spec.order
        self.Phi, self.Gamma = zoh(self.n, spec.dt)
        self.pinv = self.Gamma / float(self.Gamma @ self.Gamma)
        self.sl = spec.slices
        self._e: np.ndarray | None = None  # e_i(k-1), (M, n); rows without history are nan
        self._w: np.ndarray | None = None

    def reset(self, rows: np.ndarray | None = None) -> None:
        if rows is None or self._e is None:
            self._e = self._w = None
        else:
            self._e[rows] = np.nan
            self._w[rows] = np.nan

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        e = obs[:, self.sl["e"]]
        if self._e is None or self._e.shape[0] != obs.shape[0]:
            return np.zeros((obs.shape[0], 1))
        d = zoh_residual(e, self._e, self._w, self.Phi, self.Gamma) @ self.pinv
        return np.where(np.isfinite(d), d, 0.0)[:, None]

    def record(self, obs: np.ndarray, a: np.ndarray) -> None:
        """Remember e_i(k) and w_i(k) after the action ``a`` (v units, the env's local part) was chosen."""
        sl = self.sl
        self._e = np.array(obs[:, sl["e"]], dtype=float)
        self._w = obs[:, sl["leader_feedforward"].start] + obs[:, sl["neighbour_input"].start]
        self._w = self._w - obs[:, sl["beta"].start] * np.asarray(a, dtype=float).reshape(-1)


class DisturbanceHistory:
    """The last H one-step disturbance estimates d̂_i(k), ..., d̂_i(k-H+1) of each row, newest first (0 before
    the episode has them): what the disturbance-gain residual multiplies and shows the network."""

    def __init__(self, spec: PolicySpec, history: int) -> None:
        self.size = int(history)
        self.estimate = DisturbanceEstimate(spec)
        self._past: np.ndarray | None = None  # d̂(k-1) .. d̂(k-H+1), (M, H-1)

    def reset(self, rows: np.ndarray | None = None) -> None:
        self.estimate.reset(rows)
        if rows is None or self._past is None:
            self._past = None
        else:
            self._past[rows] = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        d = self.estimate(obs)
        if self._past is None or self._past.shape[0] != obs.shape[0]:
            self._past = np.zeros((obs.shape[0], self.size - 1))
        return np.hstack([d, self._past])

    def record(self, obs: np.ndarray, a: np.ndarray) -> None:
        self._past = self(obs)[:, : self.size - 1]
        self.estimate.record(obs, a)


def residual_options(res: dict[str, Any]) -> dict[str, Any]:
    """The :class:`ResidualAction` keywords (``features``, ``form``, ...) of a run's ``residual`` section
    (config.yaml); a run written before a keyword existed gets its default."""
    return {
        "features": tuple(res.get("features") or ()),
        "form": res.get("form", "additive"),
        "history": int(res.get("history", 3)),
        "network_fields": res.get("network_fields"),
        "show_estimates": bool(res.get("show_estimates", True)),
    }


class ResidualAction:
    """v = clip(v^scripted(obs) + correction, -bound, bound), row by row (see the module docstring).

    Args:
        base: a registered scripted policy name (``tbg_robust``, ``tbg_linear``, ...).
        spec: the environment's public description (observation slices) for the scripted policy.
        scale: the correction's reach in units of v (a in [-1, 1]); 0 gives the protocol exactly.
        bound: the actuator bound of the training env (the core clips there), inf for none.
        gains: the scripted policy's gains.
        features: names from :data:`FEATURES` appended to what the network sees (:meth:`observe`), in order.
        form: ``additive`` (correction = scale * a, one action per agent) or ``disturbance_gain`` (correction
            = beta_i^{-1} scale * a . d̂_i(k..k-H+1), ``history`` actions per agent).
        history: H, the disturbance-gain form's number of past estimates, >= 1.
        show_estimates: whether the network of the disturbance-gain form sees the H estimates it weighs
            (after the ``features``); without them the gain is a map of the ``network_fields`` alone, e.g. of
            tau: one gain schedule for every agent.
        network_fields: the observation fields the network sees (default: all of them); the features follow.
            The base protocol always reads the whole row. Fewer inputs make a policy that transfers: a gain
            that depends on tau and the estimates only is the same map on any graph and size.
    """

    def __init__(
        self,
        base: str,
        spec: PolicySpec,
        scale: float,
        bound: float = float("inf"),
        gains: dict[str, Any] | None = None,
        features: tuple[str, ...] | list[str] = (),
        form: str = "additive",
        history: int = 3,
        network_fields: tuple[str, ...] | list[str] | None = None,
        show_estimates: bool = True,
    ) -> None:
        if not (np.isfinite(scale) and scale >= 0):
            raise ValueError(f"residual_scale must be a finite number >= 0; got {scale!r}")
        unknown = [f for f in features if f not in FEATURES]
        if unknown:
            raise ValueError(f"features: unknown {unknown}; choose from {list(FEATURES)}")
        if form not in FORMS:
            raise ValueError(f"residual form must be one of {list(FORMS)}; got {form!r}")
        if isinstance(history, bool) or int(history) != history or not 1 <= history <= 16:
            raise ValueError(f"residual history must be an integer in 1..16; got {history!r}")
        self.base_name = base
        self.base = make_policy(base, spec, **(gains or {}))
        self.scale = float(scale)
        self.bound = float(bound)
        self.feature_names = tuple(features)
        self.features: list[Any] = [
            DisturbanceEstimate(spec) for f in self.feature_names if f == "disturbance_estimate"
        ]
        self.form = form
        self.gate: DisturbanceHistory | None = None
        self.action_dim = 1
        self.show_estimates = bool(show_estimates)
        if form == "disturbance_gain":
            self.gate = DisturbanceHistory(spec, int(history))
            if self.show_estimates:
                self.features.append(self.gate)
            self.action_dim = self.gate.size
            self._beta = spec.slices["beta"].start
        # what keeps per-row history: the seen features and the gate, seen or not
        self._tracked = self.features + ([self.gate] if self.gate is not None and not self.show_estimates else [])
        self.n_features = sum(f.size for f in self.features)
        self.network_fields: tuple[str, ...] | None = None
        self._cols: np.ndarray | None = None
        if network_fields is not None:
            missing = [f for f in network_fields if f not in spec.slices]
            if missing:
                raise ValueError(f"network_fields: {missing} not in the observation (it has {list(spec.slices)})")
            self.network_fields = tuple(network_fields)
            idx = np.arange(max(sl.stop for sl in spec.slices.values()))
            self._cols = np.concatenate([idx[spec.slices[f]] for f in self.network_fields] or [idx[:0]])

    @property
    def transforms(self) -> bool:
        """Whether :meth:`observe` differs from the observation row (features or a field selection)."""
        return bool(self.features) or self._cols is not None

    def reset(self, rows: np.ndarray | None = None) -> None:
        self.base.reset(rows)
        for f in self._tracked:
            f.reset(rows)

    def scripted(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.base.act(obs), dtype=float).reshape(-1)

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """What the network sees: the observation rows (or their ``network_fields``) with the features appended,
        ``(M, n_inputs)``."""
        seen = obs if self._cols is None else obs[:, self._cols]
        if not self.features:
            return seen
        return np.hstack([seen] + [f(obs).astype(obs.dtype, copy=False) for f in self.features])

    def n_inputs(self, obs_dim: int) -> int:
        """The width of :meth:`observe`'s rows for observation rows of width ``obs_dim``."""
        return (obs_dim if self._cols is None else self._cols.size) + self.n_features

    def combine(self, obs: np.ndarray, a: np.ndarray) -> np.ndarray:
        """v ``(M,)`` for raw observation rows ``obs`` ``(M, d)`` and corrections ``a`` ``(M, action_dim)``."""
        a = np.clip(np.asarray(a, dtype=float).reshape(obs.shape[0], self.action_dim), -1.0, 1.0)
        if self.gate is None:
            correction = self.scale * a[:, 0]
        else:  # zero wherever the model predicts the error exactly, whatever a is
            correction = self.scale * np.einsum("ij,ij->i", a, self.gate(obs)) / obs[:, self._beta]
        v = np.clip(self.scripted(obs) + correction, -self.bound, self.bound)
        for f in self._tracked:
            f.record(obs, v)
        return v


@functools.cache
def _residual_vec_env_class() -> type:
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ResidualVecEnv(VecEnvWrapper):
        """A PTCVecEnv whose action is a correction a in [-1, 1] added to a scripted protocol's v.

        The scripted v is computed from the raw (unnormalized) observations the wrapped env returned, so
        this wrapper sits directly on the PTCVecEnv, under VecMonitor / VecNormalize."""

        def __init__(
            self,
            venv: Any,
            base: str,
            scale: float,
            gains: dict[str, Any] | None = None,
            **options: Any,
        ) -> None:
            """``options``: :class:`ResidualAction`'s keywords after ``gains`` (``features``, ``form``, ...)."""
            cfg = venv.config
            residual = ResidualAction(base, PolicySpec.from_env(venv), scale, cfg.action_bound, gains, **options)
            box = venv.observation_space
            # the network sees float32; the scripted base keeps reading the env's float64 rows (exactness)
            obs_space = spaces.Box(-np.inf, np.inf, (residual.n_inputs(box.shape[0]),), np.float32)
            act_space = spaces.Box(-1.0, 1.0, (residual.action_dim,), np.float32)
            super().__init__(venv, observation_space=obs_space, action_space=act_space)
            self.config = cfg
            self.residual = residual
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
            return self.residual.observe(obs).astype(np.float32)

        def step_async(self, actions: np.ndarray) -> None:
            if self._obs is None:
                raise RuntimeError("step() called before reset(); call reset() first")
            v = self.residual.combine(self._obs.astype(float, copy=False), actions)
            self.venv.step_async((v / self._bound)[:, None])

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            if done.any():
                ended = np.flatnonzero(done)
                if self.residual.transforms:  # the terminal observation is seen with the episode's own history
                    last = np.array(obs)
                    last[ended] = np.stack([infos[i]["terminal_observation"] for i in ended])
                    seen = self.residual.observe(last).astype(np.float32)
                    for i in ended:
                        infos[i]["terminal_observation"] = seen[i]
                self.residual.reset(ended)
            self._obs = obs
            return self.residual.observe(obs).astype(np.float32), rew, done, infos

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
        self.algo = self.run_config["algo"]
        self.model = _load_model(self.algo, model_path)
        self.vecnorm = load_normalization(vecnorm_path, allow_pickle)  # the statistics, not updated
        seen = tuple(getattr(self.model.observation_space, "shape", ()) or ())
        if self.vecnorm.norm_obs and self.vecnorm.obs_mean.shape != seen:
            raise RunFileError(
                f"{vecnorm_path}: normalization statistics of shape {self.vecnorm.obs_mean.shape} for the model's "
                f"observations of shape {seen}; expected the statistics of this run"
            )
        self.deterministic = bool(deterministic)
        resolved = self.run_config["env"]["resolved"]
        self.train_bound = float(resolved["action_bound"])
        res = self.run_config.get("residual")
        self.residual: ResidualAction | None = None
        if res:
            self.residual = ResidualAction(
                res["base"], self.spec, float(res["scale"]), self.train_bound, res.get("gains") or None,
                **residual_options(res),
            )  # fmt: skip
        # Not checked against this env's dt: a learned policy is a map of observations, but it was tuned to
        # one control period; the evaluation harness reports train_dt next to the evaluation dt.
        self.train_dt = float(resolved["dt"])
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
        o = self.vecnorm.normalize_obs(np.asarray(obs, dtype=np.float64)) if self.vecnorm.norm_obs else obs
        if self._starts is None or self._starts.shape[0] != obs.shape[0]:  # new rows: every memory starts
            self._state, self._starts = None, np.ones(obs.shape[0], dtype=bool)
        a, self._state = self.model.predict(
            np.asarray(o, dtype=np.float32), state=self._state, episode_start=self._starts,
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


def _load_model(algo: str, path: Path) -> Any:
    return algo_class(algo).load(str(check_model_archive(path)), device="cpu")
