"""Small gain formulas shared by the protocols and the comparators (pure numpy, no registration)."""

from __future__ import annotations

from math import comb
from typing import Any

import numpy as np

__all__ = ["binomial_chain_gains", "sig", "real_gains", "positive_gain", "feedforward", "flag"]


def binomial_chain_gains(m: int, pole: float = 1.0) -> np.ndarray:
    """Gains ``K`` (length m) with s^m + K[m-1] s^{m-1} + ... + K[0] = (s + pole)^m: all roots at -pole; a
    ``ValueError`` where they exceed the float range."""
    with np.errstate(over="ignore"):
        gains = np.array([comb(m, k) * np.float64(pole) ** (m - k) for k in range(m)], dtype=float)
    if not np.all(np.isfinite(gains)):
        raise ValueError(f"a pole of {pole!r} makes the gains of (s + pole)^{m} exceed the float range")
    return gains


def sig(x: np.ndarray, p: np.ndarray | float) -> np.ndarray:
    """sig^p(x) = |x|^p sign(x)."""
    return np.abs(x) ** p * np.sign(x)


def real_gains(name: str, value: Any) -> np.ndarray:
    """``value`` as a float vector, or a ``ValueError`` naming the gain: strings, booleans and complex numbers
    are refused rather than cast (``"abc"``, ``True`` or ``1+5j`` read as a gain is a typo, not a number)."""
    items = np.ravel(np.asarray(value, dtype=object)) if not isinstance(value, str) else [value]
    bad = [x for x in items if isinstance(x, (str, bool, np.bool_, complex, np.complexfloating)) or x is None]
    try:
        arr = np.asarray(value, dtype=float).reshape(-1) if not bad else None
    except (TypeError, ValueError):
        arr = None
    if arr is None:
        raise ValueError(f"{name} must be real (a number or a list of numbers); got {value!r}")
    return arr


def positive_gain(name: str, value: Any, why: str) -> float:
    """One finite real gain > 0, or a ``ValueError`` naming it and ``why`` it must be positive."""
    arr = real_gains(name, value)
    if arr.shape != (1,) or not (np.isfinite(arr[0]) and arr[0] > 0):
        raise ValueError(f"{name} must be a finite number > 0 ({why}); got {value!r}")
    return float(arr[0])


def feedforward(name: str, u_l: Any) -> Any:
    """``u_l``, a leader's input known to the followers: None, or a callable of times ``(M,)`` returning
    finite inputs of that shape (or a scalar), probed on two times; else a ``ValueError`` naming it, here
    rather than mid-episode."""
    if u_l is None:
        return None
    what = f"{name} must be None or a callable u_l(t): times (M,) -> finite inputs (M,)"
    if not callable(u_l):
        raise ValueError(f"{what}; got {u_l!r}")
    t = np.array([0.0, 0.5])
    try:
        out = np.broadcast_to(np.asarray(u_l(t), dtype=float), t.shape)
    except Exception as exc:  # noqa: BLE001 - any failure of the user's callable is this error
        raise ValueError(f"{what}; on a probe call it raised {type(exc).__name__}: {exc}") from None
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{what}; on a probe call it returned non-finite values")
    return u_l


def flag(name: str, value: Any) -> bool:
    """A switch: ``True`` or ``False`` (numpy's too); a ``ValueError`` naming it otherwise (``bool("no")`` is
    True, so a string read from a spec is refused rather than taken for a yes)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false; got {value!r}")
    return bool(value)
