"""Small gain formulas shared by the protocols and the comparators (pure numpy, no registration)."""

from __future__ import annotations

from math import comb

import numpy as np

__all__ = ["binomial_chain_gains", "sig"]


def binomial_chain_gains(m: int, pole: float = 1.0) -> np.ndarray:
    """Gains ``K`` (length m) with s^m + K[m-1] s^{m-1} + ... + K[0] = (s + pole)^m: all roots at -pole."""
    return np.array([comb(m, k) * pole ** (m - k) for k in range(m)], dtype=float)


def sig(x: np.ndarray, p: np.ndarray | float) -> np.ndarray:
    """sig^p(x) = |x|^p sign(x)."""
    return np.abs(x) ** p * np.sign(x)
