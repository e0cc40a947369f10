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

__all__ = [
    "Disturbance",
    "NoDisturbance",
    "PaperDisturbance",
    "Constant",
    "Sinusoid",
    "BoundedRandom",
    "FunctionDisturbance",
    "make_disturbance",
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

    def bound(self) -> float:
        """An upper bound on |rho_i(t)| (what a sliding-mode gain must dominate), or inf."""
        return float("inf")


class NoDisturbance(Disturbance):
    """rho_i = 0 (Theorem 1's setting); the simulator skips it entirely."""

    name = "none"
    is_zero = True

    def value(self, t: np.ndarray, params: Params) -> float:
        return 0.0

    def bound(self) -> float:
        return 0.0


def _check_range(name: str, low: float, high: float) -> None:
    if not (np.isfinite(low) and np.isfinite(high) and low <= high):
        raise ValueError(f"{name} must be a finite range (low <= high); got ({low}, {high})")


@dataclass(frozen=True)
class PaperDisturbance(Disturbance):
    """rho_i(t) = alpha_i (1 + sin(omega t)), alpha_i ~ U(alpha_low, alpha_high) per episode (Section 5.1)."""

    omega: float = 5.0
    alpha_low: float = 0.0
    alpha_high: float = 1.0
    name = "paper"

    def __post_init__(self) -> None:
        _check_range("alpha range", self.alpha_low, self.alpha_high)

    def sample(self, rng: np.random.Generator, n_followers: int) -> Params:
        return {"alpha": rng.uniform(self.alpha_low, self.alpha_high, n_followers)}

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        return params["alpha"] * (1.0 + np.sin(self.omega * t))

    def bound(self) -> float:
        return 2.0 * max(abs(self.alpha_low), abs(self.alpha_high))


@dataclass(frozen=True)
class Constant(Disturbance):
    """rho_i = c (a bias, e.g. an unmodelled constant load)."""

    c: float = 0.5
    name = "constant"

    def value(self, t: np.ndarray, params: Params) -> float:
        return self.c

    def bound(self) -> float:
        return abs(self.c)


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

    def sample(self, rng: np.random.Generator, n_followers: int) -> Params:
        phi = rng.uniform(0.0, 2 * np.pi, n_followers) if self.random_phase else np.zeros(n_followers)
        return {"cos_phi": np.cos(phi), "sin_phi": np.sin(phi)}

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        wt = self.omega * t
        return self.bias + self.amplitude * (np.sin(wt) * params["cos_phi"] + np.cos(wt) * params["sin_phi"])

    def bound(self) -> float:
        return abs(self.bias) + abs(self.amplitude)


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
        if self.components < 1:
            raise ValueError(f"components must be >= 1; got {self.components}")
        if not np.isfinite(self.bound_) or self.bound_ < 0:
            raise ValueError(f"bound must be finite and >= 0; got {self.bound_}")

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

    def bound(self) -> float:
        return self.bound_


class FunctionDisturbance(Disturbance):
    """A user callable ``rho(t)``: times ``(B,)`` to values broadcastable to ``(B, N)`` (batch axis first)."""

    name = "callable"

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], bound: float = float("inf")) -> None:
        if not callable(fn):
            raise ValueError(f"disturbance must be callable rho(t); got {fn!r}")
        self.fn = fn
        self._bound = float(bound)

    def value(self, t: np.ndarray, params: Params) -> np.ndarray:
        out = np.asarray(self.fn(t), dtype=float)
        return out.T if out.ndim == 2 else out

    def bound(self) -> float:
        return self._bound


_NAMED: dict[str, Callable[[], Disturbance]] = {
    "none": NoDisturbance,
    "paper": PaperDisturbance,
    "constant": Constant,
    "sinusoid": Sinusoid,
    "bounded_random": BoundedRandom,
}


def make_disturbance(spec: str | Disturbance | Callable[[np.ndarray], np.ndarray] | None) -> Disturbance:
    """A disturbance from a name (``'none' | 'paper' | 'constant' | 'sinusoid' | 'bounded_random'``),
    an instance, or a callable rho(t)."""
    if spec is None:
        return NoDisturbance()
    if isinstance(spec, Disturbance):
        return spec
    if isinstance(spec, str):
        if spec not in _NAMED:
            raise ValueError(f"disturbance must be one of {sorted(_NAMED)}, a Disturbance or a callable; got {spec!r}")
        return _NAMED[spec]()
    if callable(spec):
        return FunctionDisturbance(spec)
    raise ValueError(f"disturbance must be one of {sorted(_NAMED)}, a Disturbance or a callable; got {spec!r}")
