"""An independent reference for the simulator: the same sampled-data loop, each control interval
integrated by scipy's ``solve_ivp`` (DOP853, tight tolerances) on the continuous plant.

Used by the tests and by ``benchmarks/integrator_accuracy.py`` to measure the core's integrators.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .core import BatchSim
from .time_grid import sample_index

__all__ = ["solve_ivp_reference", "chain_feedback"]


def chain_feedback(x_rel: np.ndarray) -> np.ndarray:
    """v = -(x1 + 3 x2 + 3 x3) on x_i - x_l: places the third-order chain's poles at -1 ((s + 1)^3),
    shape ``(..., N, 3) -> (..., N)``; the closed loop the accuracy checks integrate."""
    return -(x_rel[..., 0] + 3 * x_rel[..., 1] + 3 * x_rel[..., 2])


def solve_ivp_reference(
    sim: BatchSim, feedback: Callable[[np.ndarray], np.ndarray], T: float, *, rtol: float = 1e-12, atol: float = 1e-13
) -> np.ndarray:
    """Follower states at time ``T`` for environment 0 of a freshly reset ``sim``.

    ``feedback(x_rel)`` maps x_i - x_l ``(N, n)`` to v ``(N,)``; it is evaluated at every control instant
    and held (zero-order hold), while the input transformation u = (-f_nom + v)/g_nom, the plant's
    f, g and the disturbance act continuously inside the interval. The leader must be static.
    """
    if sim.leader.u_l is not None or np.any(sim.leader.x0[1:]):
        raise ValueError("solve_ivp_reference supports a static leader only")
    N, n = sim.n_followers, sim.order
    nominal, plant, dist = sim.agents, sim.plant, sim.disturbance
    params = {k: v[:, None] for k, v in sim.disturbance_params(0).items()}
    x = sim.x[0].copy()
    xl = sim.x_leader[0].copy()
    for k in range(sample_index(T, sim.dt)):
        v = feedback(x - xl)[:, None]

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            X = y.reshape(N, n)
            fn, gn = nominal.f_g(X[:, :, None])
            fp, gp = plant.f_g(X[:, :, None])
            w = fp + gp * (v - fn) / gn
            if not dist.is_zero:
                w = w + np.broadcast_to(dist.value(np.array([t]), params), (N, 1))
            d = np.empty((N, n))
            d[:, : n - 1] = X[:, 1:]
            d[:, n - 1] = w[:, 0]
            return d.ravel()

        t0 = k * sim.dt
        sol = solve_ivp(rhs, (t0, t0 + sim.dt), x.ravel(), method="DOP853", rtol=rtol, atol=atol)
        x = sol.y[:, -1].reshape(N, n)
    return x
