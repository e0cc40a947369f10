"""The residual action, a scripted protocol plus RL, and its configuration (:class:`ResidualConfig`).

Residual mode (``train(..., residual="tbg_robust")``): the applied input is

    v_i = clip( v_i^TBG(o_i) + residual_scale * a_i ,  -action_bound, action_bound ),   a_i in [-1, 1],

where v_i^TBG is the scripted protocol (eq. stc_control for ``tbg_robust``, eq. controller_lin for
``tbg_linear``) evaluated on the same local observation o_i, and a_i the learned correction. The
protocol is a local map of o_i, so adding it on the environment side keeps the learner distributed and
starts it at the protocol (a = 0 reproduces it exactly), from where RL can only trade effort and
accuracy under disturbance or coarse sampling, not relearn consensus. :class:`ResidualAction` is that
map; ``ResidualVecEnv`` (:func:`residual_vec_env_class`: it subclasses SB3's VecEnvWrapper, so it is built
on first use) applies it around a :class:`~baselines.rl.PTCVecEnv` for training, and
:class:`~baselines.rl.learned.LearnedPolicy` applies it at evaluation.

Disturbance-gain form (``form="disturbance_gain"``, H = ``history``): the correction is linear in the agent's
own one-step disturbance estimates d̂_i (:class:`DisturbanceEstimate`) over its last H steps,

    v_i = clip( v_i^base(o_i) + beta_i^{-1} sum_{j<H} residual_scale * a_ij d̂_i(k-j),  -bound, bound ),

with a_i in [-1, 1]^H the network's action (a state-dependent gain; the network also sees the H estimates).
A gain of 1 on d̂_i(k) cancels the last period's lumped disturbance (w_i gets -d̂_i), (2, -1) extrapolates it
linearly. Where the model is right every d̂_i is zero to rounding, so the correction vanishes whatever the
network outputs and the policy is as exact as its base: the structure, not training, keeps the nominal case.

The settings of a residual (base, gains, scale, form, history, features, network fields, whether the
estimates are seen) are one :class:`ResidualConfig`: its field defaults are the defaults of every residual
run, the hyperparameter files' ``residual_*`` keys (:data:`HYPERPARAMETERS`) and a run's config.yaml
``residual`` section set them, and it is checked once, when built. Module-level imports are light (no torch,
no SB3).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ptc_env.chain import zoh, zoh_residual

from .._jsonable import plain
from ..policy import PolicySpec
from ..registry import make_policy

__all__ = [
    "FEATURES",
    "FORMS",
    "HISTORY_RANGE",
    "HYPERPARAMETERS",
    "ResidualConfig",
    "DisturbanceEstimate",
    "DisturbanceHistory",
    "ResidualAction",
    "residual_vec_env_class",
]

#: Features a residual learner may see besides its observation row, computed from the agent's own history.
FEATURES: tuple[str, ...] = ("disturbance_estimate",)
#: How the network's action enters v (see the module docstring).
FORMS: tuple[str, ...] = ("additive", "disturbance_gain")
#: The least and the largest H of the disturbance-gain form (each past estimate is one more action).
HISTORY_RANGE: tuple[int, int] = (1, 16)
#: The hyperparameter (``hyperparams/<algo>.yaml``, ``--hp``) that sets each :class:`ResidualConfig` field.
HYPERPARAMETERS: dict[str, str] = {
    "residual_scale": "scale",
    "residual_features": "features",
    "residual_form": "form",
    "residual_history": "history",
    "residual_network_fields": "network_fields",
    "residual_show_estimates": "show_estimates",
}
_KEY = {name: key for key, name in HYPERPARAMETERS.items()}


def _named(name: str) -> str:
    """A field as an error names it: the field, and the hyperparameter that sets it."""
    return f"residual {name} ({_KEY[name]})" if name in _KEY else f"residual {name}"


def _real(value: Any, name: str) -> float:
    # YAML 1.1 reads 1e-1 (no dot, no exponent sign) as a string: a number written so is still one
    ok = isinstance(value, (int, float, np.integer, np.floating, str)) and not isinstance(value, (bool, np.bool_))
    try:
        number = float(value) if ok else math.nan
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number >= 0):
        raise ValueError(f"{_named(name)} must be a finite number >= 0; got {value!r}")
    return number


def _integer(value: Any, name: str, least: int, most: int) -> int:
    number: float = math.nan
    if not isinstance(value, (bool, np.bool_)):
        try:
            number = float(value) if isinstance(value, (int, float, np.integer, np.floating, str)) else math.nan
        except ValueError:
            number = math.nan
    if not (math.isfinite(number) and number == int(number) and least <= number <= most):
        raise ValueError(f"{_named(name)} must be an integer in {least}..{most}; got {value!r}")
    return int(number)


def _names(value: Any, name: str) -> tuple[str, ...]:
    # a string is a sequence of characters, not of names: ["tau"], not "tau"
    if isinstance(value, str) or not isinstance(value, Sequence) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{_named(name)} must be a list of names; got {value!r}")
    return tuple(value)


@dataclass(frozen=True)
class ResidualConfig:
    """The settings of a residual: what :class:`ResidualAction` adds to which scripted policy.

    The field defaults are the residual defaults of every run (a hyperparameter file's ``residual_*`` keys
    override them, :meth:`from_hyperparams`). Checked once, here: an error names the field, the
    hyperparameter that sets it and what it may be. Numbers written as strings (as YAML 1.1 reads ``1e-1``)
    become numbers.

    Args:
        base: a registered scripted policy name (``tbg_robust``, ``tbg_linear``, ...).
        gains: the scripted policy's gains (checked by the policy itself when it is built).
        scale: the correction's reach in units of v (a in [-1, 1]), finite and >= 0; 0 gives the protocol
            exactly.
        form: one of :data:`FORMS`: ``additive`` (correction = scale * a, one action per agent) or
            ``disturbance_gain`` (correction = beta_i^{-1} scale * a . d̂_i(k..k-H+1), ``history`` actions
            per agent).
        history: H, the disturbance-gain form's number of past estimates, in :data:`HISTORY_RANGE`.
        features: names from :data:`FEATURES` appended to what the network sees, in order.
        network_fields: the observation fields the network sees (None: all of them); the features follow.
            The base protocol always reads the whole row. Fewer inputs make a policy that transfers: a gain
            that depends on tau and the estimates only is the same map on any graph and size.
        show_estimates: whether the network of the disturbance-gain form sees the H estimates it weighs
            (after the ``features``); without them the gain is a map of the ``network_fields`` alone, e.g. of
            tau: one gain schedule for every agent.
    """

    base: str
    gains: Mapping[str, Any] = field(default_factory=dict)
    scale: float = 2.0
    form: str = "additive"
    history: int = 3
    features: tuple[str, ...] = ()
    network_fields: tuple[str, ...] | None = None
    show_estimates: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.base, str) or not self.base:
            raise ValueError(f"residual base must be a registered policy name; got {self.base!r}")
        if not isinstance(self.gains, Mapping) or not all(isinstance(k, str) for k in self.gains):
            raise ValueError(f"residual gains must be a mapping of gain names to values; got {self.gains!r}")
        if self.form not in FORMS:
            raise ValueError(f"{_named('form')} must be one of {list(FORMS)}; got {self.form!r}")
        if not isinstance(self.show_estimates, (bool, np.bool_)):
            raise ValueError(f"{_named('show_estimates')} must be true or false; got {self.show_estimates!r}")
        features = _names(self.features, "features")
        unknown = [f for f in features if f not in FEATURES]
        if unknown:
            raise ValueError(f"features: unknown {unknown} ({_KEY['features']}); choose from {list(FEATURES)}")
        fixed = {
            "gains": dict(self.gains),
            "scale": _real(self.scale, "scale"),
            "history": _integer(self.history, "history", *HISTORY_RANGE),
            "features": features,
            "network_fields": None if self.network_fields is None else _names(self.network_fields, "network_fields"),
            "show_estimates": bool(self.show_estimates),
        }
        for name, value in fixed.items():  # frozen: the checked values replace the given ones once, here
            object.__setattr__(self, name, value)

    @classmethod
    def from_hyperparams(
        cls,
        base: str,
        hyperparams: Mapping[str, Any],
        gains: Mapping[str, Any] | None = None,
        features: Sequence[str] | None = None,
    ) -> ResidualConfig:
        """A new run's residual: the resolved hyperparameters' ``residual_*`` keys (:data:`HYPERPARAMETERS`),
        ``features`` given to ``train()`` before the file's; a key that is absent or null keeps the default."""
        given = {name: hyperparams[key] for key, name in HYPERPARAMETERS.items() if hyperparams.get(key) is not None}
        if features is not None:
            given["features"] = features
        return cls(base, plain(dict(gains or {})), **given)  # the gains as config.yaml records them

    @classmethod
    def from_section(cls, section: Any) -> ResidualConfig:
        """The ``residual`` section of a run's config.yaml (:meth:`as_section`); a run written before a field
        existed gets its default."""
        if not isinstance(section, Mapping) or "base" not in section:
            raise ValueError(f"a residual section must be a mapping with a 'base' policy name; got {section!r}")
        names = {f.name for f in dataclasses.fields(cls)} - {"base"}
        given = {k: v for k, v in section.items() if k in names and v is not None}
        return cls(section["base"], **given)

    def options(self) -> dict[str, Any]:
        """The fields after ``base``, ``gains`` and ``scale``, as :class:`ResidualAction`'s keywords."""
        return {
            "form": self.form,
            "history": self.history,
            "features": self.features,
            "network_fields": self.network_fields,
            "show_estimates": self.show_estimates,
        }

    def as_section(self) -> dict[str, Any]:
        """What config.yaml records (plain YAML types), and :meth:`from_section` reads back."""
        return {
            "base": self.base,
            "scale": self.scale,
            "gains": plain(dict(self.gains)),
            "features": list(self.features),
            "form": self.form,
            "history": self.history,
            "network_fields": None if self.network_fields is None else list(self.network_fields),
            "show_estimates": self.show_estimates,
        }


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


class ResidualAction:
    """v = clip(v^scripted(obs) + correction, -bound, bound), row by row (see the module docstring).

    Args:
        base: a registered scripted policy name (``tbg_robust``, ``tbg_linear``, ...).
        spec: the environment's public description (observation slices) for the scripted policy.
        scale: the correction's reach in units of v (a in [-1, 1]); 0 gives the protocol exactly.
        bound: the actuator bound of the training env (the core clips there), inf for none.
        gains: the scripted policy's gains.
        options: the other :class:`ResidualConfig` fields (``features``, ``form``, ``history``,
            ``network_fields``, ``show_estimates``; their defaults are that class's); the ``network_fields``
            must be fields of ``spec``'s observation.

    :meth:`from_config` builds it from a :class:`ResidualConfig`.
    """

    def __init__(
        self,
        base: str,
        spec: PolicySpec,
        scale: float,
        bound: float = float("inf"),
        gains: Mapping[str, Any] | None = None,
        **options: Any,
    ) -> None:
        config = ResidualConfig(base, dict(gains or {}), scale, **options)
        self.config = config
        self.base_name = config.base
        self.base = make_policy(config.base, spec, **config.gains)
        self.scale = config.scale
        self.bound = float(bound)
        self.feature_names = config.features
        self.features: list[Any] = [
            DisturbanceEstimate(spec) for f in self.feature_names if f == "disturbance_estimate"
        ]
        self.form = config.form
        self.gate: DisturbanceHistory | None = None
        self.action_dim = 1
        self.show_estimates = config.show_estimates
        if self.form == "disturbance_gain":
            self.gate = DisturbanceHistory(spec, config.history)
            if self.show_estimates:
                self.features.append(self.gate)
            self.action_dim = self.gate.size
            self._beta = spec.slices["beta"].start
        # what keeps per-row history: the seen features and the gate, seen or not
        self._tracked = self.features + ([self.gate] if self.gate is not None and not self.show_estimates else [])
        self.n_features = sum(f.size for f in self.features)
        self.network_fields = config.network_fields
        self._cols: np.ndarray | None = None
        if self.network_fields is not None:
            missing = [f for f in self.network_fields if f not in spec.slices]
            if missing:
                raise ValueError(f"network_fields: {missing} not in the observation (it has {list(spec.slices)})")
            idx = np.arange(max(sl.stop for sl in spec.slices.values()))
            self._cols = np.concatenate([idx[spec.slices[f]] for f in self.network_fields] or [idx[:0]])

    @classmethod
    def from_config(cls, config: ResidualConfig, spec: PolicySpec, bound: float = float("inf")) -> ResidualAction:
        """The residual that ``config`` describes, on ``spec``'s observation, clipped at ``bound``."""
        return cls(config.base, spec, config.scale, bound, config.gains, **config.options())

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
        self.base.applied(obs, v)  # a protocol that models its own inputs learns what was applied
        for f in self._tracked:
            f.record(obs, v)
        return v


@functools.cache
def residual_vec_env_class() -> type:
    """``ResidualVecEnv``, a PTCVecEnv whose action is a correction a in [-1, 1] added to a scripted protocol's
    v. It subclasses SB3's VecEnvWrapper, so the class is made (SB3 imported) on the first call, not when
    this module is imported; ``baselines.rl.ResidualVecEnv`` is the same class.

    ``ResidualVecEnv(venv, base, scale, gains=None, **options)`` takes :class:`ResidualAction`'s arguments
    (``options``: ``features``, ``form``, ...); ``ResidualVecEnv.from_config(venv, config)`` a
    :class:`ResidualConfig`."""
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
            gains: Mapping[str, Any] | None = None,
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
            self.residual = residual
            self._obs: np.ndarray | None = None
            # v / bound, as Policy._to_action: the env's a * bound then rounds exactly as for the protocol alone
            self._bound = cfg.action_bound if cfg.normalize_actions else 1.0

        @classmethod
        def from_config(cls, venv: Any, config: ResidualConfig) -> ResidualVecEnv:
            """The residual ``config`` describes around ``venv``, clipped at the env's action bound."""
            return cls(venv, config.base, config.scale, config.gains, **config.options())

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
