"""Matched disturbances rho_i(t) (the lumped uncertainty of eq. chainInt_nonlinear).

A disturbance draws its per-episode parameters from the episode's RNG (``sample``) and evaluates
rho_i(t) for a batch of environments (``value``): ``t`` has shape ``(B,)``, every parameter has
shape ``(N, B)`` (one column per environment), and the result broadcasts to ``(N, B)``. Anything
shared by all agents (the paper's sin 5t) is computed once per environment, not once per agent:
at large N the per-agent ``sin`` would be the simulator's largest single cost.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .validation import ConfigTypeError, check_bool, check_int, check_real, describe

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "PaperDisturbance",
    "Constant",
    "Sinusoid",
    "BoundedRandom",
    "FunctionDisturbance",
    "make_disturbance",
    "DISTURBANCE_NAMES",
]

Params = dict[str, np.ndarray]


class Disturbance:
    """Base class. Subclasses set ``name`` and implement ``sample`` and ``value``."""

    name = "disturbance"
    is_zero = False

    def sample(self, rng: np.random.Generator, n_followers: int) -> Params:
        """Per-episode parameters, each of shape ``(N,)``."""
        return {}

    def value(self, t: np.ndarray, params: Params) -> np.ndarray | float:
        raise NotImplementedError


class NoDisturbance(Disturbance):
    """rho_i = 0 (Theorem 1's setting); the simulator skips it entirely."""

    name = "none"
    is_zero = True

    def value(self, t: np.ndarray, params: Params) -> float:
        return 0.0


def _check_range(name: str, low: float, high: float) -> tuple[float, float]:
    low = check_real(f"{name} low", low)
    high = check_real(f"{name} high", high)
    if not low <= high:
        raise ValueError(f"{name} must be a finite range (low <= high); got ({low}, {high})")
    return low, high


@dataclass(frozen=True)
class PaperDisturbance(Disturbance):
    """rho_i(t) = alpha_i (1 + sin(omega t)), alpha_i ~ U(alpha_low, alpha_high) per episode (Section 5.1)."""

    omega: float = 5.0
    alpha_low: float = 0.0
    alpha_high: float = 1.0
    name = "paper"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", check_real("omega", self.omega))
        low, high = _check_range("alpha range", self.alpha_low, self.alpha_high)
        object.__setattr__(self, "alpha_low", low)
        object.__setattr__(self, "alpha_high", high)

    def sample(self, rng: np.random.Generator, n_followers: int) -> Params:
        return {"alpha": rng.uniform(self.alpha_low, self.alpha_high, n_followers)}

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        return params["alpha"] * (1.0 + np.sin(self.omega * t))


@dataclass(frozen=True)
class Constant(Disturbance):
    """rho_i = c (a bias, e.g. an unmodelled constant load)."""

    c: float = 0.5
    name = "constant"

    def __post_init__(self) -> None:
        object.__setattr__(self, "c", check_real("c", self.c))

    def value(self, t: np.ndarray, params: Params) -> float:
        return self.c


@dataclass(frozen=True)
class Sinusoid(Disturbance):
    """rho_i(t) = bias + amplitude sin(omega t + phi_i); phi_i ~ U(0, 2 pi) per episode if ``random_phase``.

    omega is shared, so sin(omega t + phi_i) = sin(omega t) cos phi_i + cos(omega t) sin phi_i costs two
    sines per environment instead of one per agent.
    """

    amplitude: float = 0.5
    omega: float = 5.0
    bias: float = 0.0
    random_phase: bool = True
    name = "sinusoid"

    def __post_init__(self) -> None:
        for key in ("amplitude", "omega", "bias"):
            object.__setattr__(self, key, check_real(key, getattr(self, key)))
        object.__setattr__(self, "random_phase", check_bool("random_phase", self.random_phase))

    def sample(self, rng: np.random.Generator, n_followers: int) -> Params:
        phi = rng.uniform(0.0, 2 * np.pi, n_followers) if self.random_phase else np.zeros(n_followers)
        return {"cos_phi": np.cos(phi), "sin_phi": np.sin(phi)}

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        wt = self.omega * t
        return self.bias + self.amplitude * (np.sin(wt) * params["cos_phi"] + np.cos(wt) * params["sin_phi"])


@dataclass(frozen=True)
class BoundedRandom(Disturbance):
    """A smooth random signal bounded by ``bound_``: the mean of ``components`` sinusoids with
    frequencies ~ U(0, omega_max) and phases ~ U(0, 2 pi) drawn per agent and episode.

    Deterministic given the episode's seed (no RNG calls while stepping), so batched and separate
    runs agree bit for bit.
    """

    bound_: float = 0.5
    components: int = 4
    omega_max: float = 10.0
    name = "bounded_random"

    def __post_init__(self) -> None:
        object.__setattr__(self, "components", check_int("components", self.components, lo=1, hi=1000))
        object.__setattr__(self, "bound_", check_real("bound_", self.bound_, lo=0.0))
        object.__setattr__(self, "omega_max", check_real("omega_max", self.omega_max, lo=0.0))

    def sample(self, rng: np.random.Generator, n_followers: int) -> Params:
        out: Params = {}
        for c in range(self.components):
            out[f"omega{c}"] = rng.uniform(0.0, self.omega_max, n_followers)
            out[f"phi{c}"] = rng.uniform(0.0, 2 * np.pi, n_followers)
        return out

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        acc = 0.0
        for c in range(self.components):
            acc = acc + np.sin(params[f"omega{c}"] * t + params[f"phi{c}"])
        return (self.bound_ / self.components) * acc


class FunctionDisturbance(Disturbance):
    """A user callable ``rho(t)``: times ``(B,)`` to values broadcastable to ``(B, N)`` (batch axis first)."""

    name = "callable"

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray]) -> None:
        if not callable(fn):
            raise ConfigTypeError(f"disturbance must be callable rho(t); got {describe(fn)}")
        self.fn = fn

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        out = np.asarray(self.fn(t), dtype=float)
        return out.T if out.ndim == 2 else out


_NAMED: dict[str, Callable[[], Disturbance]] = {
    "none": NoDisturbance,
    "paper": PaperDisturbance,
    "constant": Constant,
    "sinusoid": Sinusoid,
    "bounded_random": BoundedRandom,
}


#: The names :func:`make_disturbance` accepts.
DISTURBANCE_NAMES: tuple[str, ...] = tuple(_NAMED)


def make_disturbance(spec: str | Disturbance | Callable[[np.ndarray], np.ndarray] | None) -> Disturbance:
    """A disturbance from a name (``'none' | 'paper' | 'constant' | 'sinusoid' | 'bounded_random'``),
    an instance, or a callable rho(t)."""
    if spec is None:
        return NoDisturbance()
    if isinstance(spec, Disturbance):
        return spec
    if isinstance(spec, str):
        if spec not in _NAMED:
            raise ValueError(
                f"disturbance must be one of {sorted(_NAMED)}, a Disturbance or a callable; got {describe(spec)}"
            )
        return _NAMED[spec]()
    if callable(spec):
        return FunctionDisturbance(spec)
    raise ConfigTypeError(
        f"disturbance must be one of {sorted(_NAMED)}, a Disturbance or a callable; got {describe(spec)}"
    )
