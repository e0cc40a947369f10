"""Figures of the reproduction that :func:`ptc_env.render.plot_trajectory` does not draw.

* :func:`sliding_surfaces` recomputes s_i(t) from a trajectory, as the paper plots it: for the robust
  protocol s_i = K_fr xi_{i,1:n-1} + xi_{in} (eq. sliding_surface), for the continuous one
  s_i = xi_{in}' + u_eq,i (eq. slidsurfFTC), with xi_i = e_i - H(t) e_i(0) (eq. tracking_error_TBG_STC).
  xi_n' is the forward difference over each control step, which is exact for forward Euler (the last
  chain state moves by dt times its held derivative); the policy itself can only use the backward one.
* :func:`plot_surfaces` (s, |s| on a log axis to show the chattering band, and v) and
  :func:`plot_sweep` use matplotlib's object-oriented API (Figure + FigureCanvasAgg), never pyplot.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ptc_env.tbg import TBG
from ptc_env.tbg import tracking_error as tbg_tracking_error
from ptc_env.trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["tracking_error", "sliding_surfaces", "plot_surfaces", "plot_sweep"]


def tracking_error(traj: Trajectory) -> np.ndarray:
    """xi_i(t_k) = e_i(t_k) - H(t_k) e_i(0), shape ``(T+1, N, n)``."""
    e = np.asarray(traj.e, dtype=float)
    H = TBG(traj.order, traj.t_f).H(np.asarray(traj.t, dtype=float))  # (T+1, n, n)
    return tbg_tracking_error(H[:, None], e, e[0])


def sliding_surfaces(traj: Trajectory, policy: Any) -> np.ndarray:
    """s_i(t_k), shape ``(T+1, N)``, for a ``tbg_robust`` or ``tbg_continuous`` policy object (its gains)."""
    xi = tracking_error(traj)
    name = getattr(policy, "name", type(policy).__name__)
    if name == "tbg_robust":
        return policy.surface(xi)
    if name == "tbg_continuous":
        T1, N, n = xi.shape
        dxi_n = np.empty((T1, N))
        dxi_n[:-1] = np.diff(xi[..., -1], axis=0) / traj.dt
        dxi_n[-1] = dxi_n[-2]
        return policy.surface(dxi_n, policy.u_eq(xi))
    raise ValueError(f"no sliding surface for policy {name!r} (tbg_robust or tbg_continuous)")


def _stride(m: int, max_points: int) -> np.ndarray:
    return np.unique(np.linspace(0, m - 1, min(m, max_points)).round().astype(int))


def plot_surfaces(traj: Trajectory, s: np.ndarray, *, title: str, max_points: int = 6000) -> Figure:
    """Three panels: s_i(t); |s_i(t)| (log, the chattering band); v_i(t). A dotted line at t_f."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(traj.t, dtype=float)
    v = np.asarray(traj.v, dtype=float)
    idx = _stride(t.size, max_points)
    iv = idx[idx < v.shape[0]]
    colors = [f"C{i % 10}" for i in range(s.shape[1])]
    fig = Figure(figsize=(8.0, 7.5), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    for i, c in enumerate(colors):
        axes[0].plot(t[idx], s[idx, i], color=c, lw=0.8, label=traj.agents[i] if s.shape[1] <= 10 else None)
        axes[1].semilogy(t[idx], np.maximum(np.abs(s[idx, i]), 1e-16), color=c, lw=0.6)
        axes[2].plot(t[iv], v[iv, i], color=c, lw=0.8)
    axes[0].set_ylabel("$s_i(t)$")
    axes[1].set_ylabel("$|s_i(t)|$")
    axes[2].set_ylabel("$v_i(t)$")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.axvline(traj.t_f, color="k", ls=":", lw=1)
        ax.grid(alpha=0.3)
    if s.shape[1] <= 10:
        axes[0].legend(ncol=4, fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


def plot_sweep(
    series: dict[str, tuple[Sequence[float], Sequence[float]]],
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    logy: bool = True,
    logx: bool = False,
    second: dict[str, tuple[Sequence[float], Sequence[float]]] | None = None,
    second_ylabel: str = "",
    second_logy: bool = False,
    hline: float | None = None,
) -> Figure:
    """One line per protocol (markers at the runs); optionally a second panel below with another metric."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 6.5 if second else 4.0), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 if second else 1, 1, sharex=True, squeeze=False)[:, 0]
    markers = "osD^vP*X"
    for panel, data, lab, log in ((axes[0], series, ylabel, logy),) + (
        ((axes[1], second, second_ylabel, second_logy),) if second else ()
    ):
        for k, (name, (xs, ys)) in enumerate(data.items()):
            ys = np.asarray(ys, dtype=float)
            panel.plot(xs, np.where(np.isfinite(ys), ys, np.nan), marker=markers[k % len(markers)], ms=4, label=name)
        panel.set_ylabel(lab)
        if log:
            panel.set_yscale("log")
        if logx:
            panel.set_xscale("log")
        panel.grid(alpha=0.3, which="both")
        panel.legend(fontsize=8)
    if second and hline is not None:
        axes[1].axhline(hline, color="k", ls=":", lw=1)
    axes[-1].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10)
    return fig
