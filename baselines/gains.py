"""Small gain formulas shared by the protocols and the comparators (pure numpy, no registration)."""

from __future__ import annotations

from math import comb
from typing import Any

import numpy as np

__all__ = ["binomial_chain_gains", "sig", "real_gains", "positive_gain"]


def binomial_chain_gains(m: int, pole: float = 1.0) -> np.ndarray:
    """Gains ``K`` (length m) with s^m + K[m-1] s^{m-1} + ... + K[0] = (s + pole)^m: all roots at -pole."""
    return np.array([comb(m, k) * pole ** (m - k) for k in range(m)], dtype=float)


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
