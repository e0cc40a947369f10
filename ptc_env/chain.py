"""The n-integrator chain x' = A x + B w (eq. xiDynamic) and its exact zero-order-hold discretization."""

from __future__ import annotations

from math import factorial

import numpy as np

__all__ = ["chain_matrices", "zoh", "zoh_residual"]


def chain_matrices(order: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the Brunovsky chain of ``order`` integrators: A shifts, B feeds the last state."""
    A = np.eye(order, k=1)
    B = np.zeros(order)
    B[-1] = 1.0
    return A, B


def zoh(order: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) with x(t+h) = Phi x(t) + Gamma w for w held constant over the step.

    A is nilpotent, so e^{A h} is a finite sum: Phi[i, j] = h^{j-i}/(j-i)! (j >= i) and
    Gamma[i] = h^{n-i}/(n-i)! (1-based i). Exact, no matrix exponential needed.
    """
    Phi = np.zeros((order, order))
    for i in range(order):
        for j in range(i, order):
            Phi[i, j] = h ** (j - i) / factorial(j - i)
    Gamma = np.array([h ** (order - i) / factorial(order - i) for i in range(order)])
    return Phi, Gamma


def zoh_residual(
    x: np.ndarray, x_prev: np.ndarray, w_prev: np.ndarray, Phi: np.ndarray, Gamma: np.ndarray
) -> np.ndarray:
    """r = x(k) - Phi x(k-1) - Gamma w(k-1) for rows of states ``(M, n)`` and held inputs ``(M,)``: what the
    held input does not explain over the last period (for a chain driven by w + d, the effect of d)."""
    return x - x_prev @ Phi.T - np.asarray(w_prev)[:, None] * Gamma
