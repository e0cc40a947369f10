"""Figures of one rollout: follower and leader states, consensus errors against the TBG reference, inputs.

matplotlib is imported lazily inside the functions, so ``import ptc_env.render`` (and the package)
works without it. Figures are built with the object-oriented API (``matplotlib.figure.Figure`` on a
``FigureCanvasAgg``), never through pyplot's global state, so rendering to an RGB array or a file is
headless-safe and thread-safe; pyplot is only touched inside :func:`show` (render_mode="human").
:func:`animate` (in :mod:`ptc_env.animation`) writes a GIF / MP4 of a rollout.

Layout of :func:`plot_trajectory`, for n state components shown::

    x_{i1}(t) + leader   |  e^f_{i1}(t) + TBG reference H(t) e^f_i(0)
    ...                  |  ...
    x_{in}(t) + leader   |  e^f_{in}(t) + reference
    ---------- v_i(t) (spanning both columns) ----------

with a dotted vertical line at t_f in every panel. The reference is dashed, in a darker shade of each
agent's colour and drawn over the errors: a protocol that tracks it exactly (the TBG protocols without
disturbance) would otherwise hide it under its own solid line.
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .animation import animate  # re-exported: figures and animations of a trajectory from one module
from .tbg import TBG
from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "plot_trajectory", "figure_to_rgb", "save_figure", "show", "close_window", "animate", "agent_colors",
    "reference_colors", "decimation_indices",
]  # fmt: skip

_LEGEND_MAX_AGENTS = 10
_NON_INTERACTIVE_BACKENDS = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}


def decimation_indices(t: np.ndarray, max_points: int, t_f: float) -> np.ndarray:
    """At most ~max_points sorted sample indices of ``t``, keeping the first, the last and the one nearest t_f."""
    m = t.shape[0]
    if m == 0:
        return np.zeros(0, dtype=int)
    max_points = max(int(max_points), 2)
    if m <= max_points:
        return np.arange(m)
    idx = np.unique(np.round(np.linspace(0, m - 1, max_points - 1)).astype(int))
    if t[0] <= t_f <= t[-1]:
        k_f = int(np.clip(np.searchsorted(t, t_f), 0, m - 1))
        # nearest sample to t_f, and the first sample at or after it (where the error must be ~0)
        near = k_f if k_f == 0 or abs(t[k_f] - t_f) <= abs(t[k_f - 1] - t_f) else k_f - 1
        idx = np.union1d(idx, [near, k_f])
    return idx


def _finite(a: np.ndarray) -> np.ndarray:
    """Float copy with +-inf replaced by NaN (drawn as gaps, ignored by autoscaling)."""
    a = np.array(a, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


def agent_colors(n_agents: int) -> np.ndarray:
    """One RGBA colour per agent: tab10 for small teams, a sampled continuous map otherwise."""
    from matplotlib import colormaps

    if n_agents <= _LEGEND_MAX_AGENTS:
        return np.asarray(colormaps["tab10"](np.arange(n_agents) % 10))
    return np.asarray(colormaps["turbo"](np.linspace(0.05, 0.95, n_agents)))


#: The TBG reference's colour: each agent's colour times this factor (darker), so that it shows over the error.
REFERENCE_SHADE = 0.68


def reference_colors(colors: np.ndarray) -> np.ndarray:
    """A darker shade of each agent's colour (same alpha), for its TBG reference."""
    out = np.array(colors, dtype=float)
    out[:, :3] *= REFERENCE_SHADE
    return out


def _lines(
    ax,
    t: np.ndarray,
    y: np.ndarray,
    colors: np.ndarray,
    *,
    lw: float,
    alpha: float = 1.0,
    ls: str = "solid",
    zorder: float = 2.0,
    gid: str | None = None,
):
    """Draw the columns of ``y`` (T, N) against ``t`` as one LineCollection (fast for many agents)."""
    from matplotlib.collections import LineCollection

    if t.shape[0] == 0 or y.shape[1] == 0:
        return None
    segs = np.stack([np.broadcast_to(t[:, None], y.shape), y], axis=-1).transpose(1, 0, 2)  # (N, T, 2)
    lc = LineCollection(segs, colors=colors, linewidths=lw, linestyles=ls, alpha=alpha, zorder=zorder)
    if gid is not None:
        lc.set_gid(gid)
    ax.add_collection(lc)
    return lc


def _autoscale(ax, t_lo: float, t_hi: float, *arrays: np.ndarray) -> None:
    ax.set_xlim(t_lo, t_hi)
    vals = [a[np.isfinite(a)] for a in arrays if a is not None and a.size]
    vals = [v for v in vals if v.size]
    if not vals:
        ax.set_ylim(-1.0, 1.0)
        return
    lo = min(float(v.min()) for v in vals)
    hi = max(float(v.max()) for v in vals)
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    ax.set_ylim(lo - pad, hi + pad)


#: Room between the upper panels and the input panel [in]: their tick labels and ``t [s]`` labels, whatever
#: the number of rows (a gap relative to the panels' height clipped them for a single row).
_XLABEL_GAP_IN = 0.72


def _hspace_for_gap(gap: float, available: float, rows: int) -> float:
    """GridSpec ``hspace`` (a fraction of the mean row height) that leaves ``gap`` inches between rows
    sharing ``available`` inches."""
    gap = min(gap, 0.5 * available)
    mean_row = (available - gap * (rows - 1)) / rows
    return gap / mean_row


@dataclass(frozen=True)
class _AgentLook:
    """How the agents' curves are drawn: thinner and more transparent as the team grows, so that a large
    team stays readable; ``few`` teams (up to ``_LEGEND_MAX_AGENTS``) get a legend."""

    colors: np.ndarray
    lw: float
    alpha: float
    few: bool


def _agent_look(n_agents: int) -> _AgentLook:
    """The :class:`_AgentLook` of a team of ``n_agents``."""
    few = n_agents <= _LEGEND_MAX_AGENTS
    lw = 1.3 if few else (0.8 if n_agents <= 50 else 0.45)
    alpha = 1.0 if few else (0.8 if n_agents <= 50 else 0.6)
    return _AgentLook(agent_colors(n_agents), lw, alpha, few)


def _time_limit(t_end: float, t_f: float) -> float:
    """Right end of every panel's time axis: the whole window [0, max(t_end, t_f)] and a 2 % margin, so
    that the t_f marker of a short episode still shows."""
    t_hi = max(t_end, t_f)
    if not t_hi > 0:
        t_hi = 1.0
    return t_hi * 1.02


def _reference_curves(
    td: np.ndarray, e: np.ndarray, t_end: float, t_f: float, max_points: int
) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """Sample times and values (T', N, n) of the TBG reference H(t) e^f_i(0), or ``(None, None)`` where
    e^f(0) is not finite (nothing to draw a reference from).

    The reference is defined by e^f_i(0) alone: it is drawn on the whole window [0, max(t_end, t_f)], so a
    shorter-than-t_f episode still shows where its errors were meant to go."""
    if not (td.size and np.all(np.isfinite(e[0]))):
        return None, None
    ref_t = td
    if t_end < t_f:
        extra = np.linspace(t_end, t_f, max(2, min(int(max_points) // 4, 500)))
        ref_t = np.concatenate([td, extra[1:]])
    return ref_t, TBG(e.shape[2], t_f).reference(ref_t, e[0])


def _trajectory_axes(n_rows: int, few: bool) -> tuple[Figure, list[Axes], list[Axes], Axes]:
    """The figure and its axes: ``n_rows`` state panels, as many error panels beside them, and the input
    panel under both columns, all sharing the time axis. The top margin leaves room for the legend of a
    ``few``-agent team."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height = 1.9 * n_rows + 2.6
    fig = Figure(figsize=(11.0, height), dpi=100)
    FigureCanvasAgg(fig)
    top_margin, bottom_margin = (1.0 if few else 0.7), 0.55
    outer = fig.add_gridspec(
        2,
        1,
        height_ratios=[n_rows, 1.0],
        hspace=_hspace_for_gap(_XLABEL_GAP_IN, height - top_margin - bottom_margin, rows=2),
        left=0.07,
        right=0.985,
        bottom=bottom_margin / height,
        top=1.0 - top_margin / height,
    )
    gs = outer[0].subgridspec(n_rows, 2, hspace=0.12, wspace=0.18)
    axes_x = [fig.add_subplot(gs[k, 0]) for k in range(n_rows)]
    axes_e = [fig.add_subplot(gs[k, 1], sharex=axes_x[0]) for k in range(n_rows)]
    ax_v = fig.add_subplot(outer[1])
    for ax in axes_x[1:]:
        ax.sharex(axes_x[0])
    return fig, axes_x, axes_e, ax_v


def _draw_states(
    axes_x: Sequence[Axes], td: np.ndarray, xd: np.ndarray, xld: np.ndarray, look: _AgentLook, t_hi: float
) -> None:
    """Component k of every follower's state in panel k, the leader's black dashed over them."""
    for k, ax in enumerate(axes_x):
        _lines(ax, td, xd[:, :, k], look.colors, lw=look.lw, alpha=look.alpha)
        ax.plot(td, xld[:, k], color="black", lw=2.4, ls=(0, (4, 2)), zorder=3)
        _autoscale(ax, 0.0, t_hi, xd[:, :, k], xld[:, k])
        ax.set_ylabel(f"$x_{{i{k + 1}}}$")


def _draw_errors(
    axes_e: Sequence[Axes],
    td: np.ndarray,
    ed: np.ndarray,
    ref_t: np.ndarray | None,
    ref: np.ndarray | None,
    look: _AgentLook,
    t_hi: float,
) -> None:
    """Component k of every consensus error in panel k, with its TBG reference (when given) dashed and
    darker on top: over the errors (zorder 2), a reference that is tracked exactly is not hidden under
    its own error."""
    for k, ax in enumerate(axes_e):
        _lines(ax, td, ed[:, :, k], look.colors, lw=look.lw, alpha=look.alpha)
        if ref is not None:
            _lines(
                ax,
                ref_t,
                ref[:, :, k],
                reference_colors(look.colors),
                lw=max(look.lw * 0.85, 0.4),
                alpha=min(look.alpha, 0.95),
                ls=(0, (3, 2)),
                zorder=3.0,
                gid="tbg_reference",
            )
        _autoscale(ax, 0.0, t_hi, ed[:, :, k], None if ref is None else ref[:, :, k])
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=1)
        ax.set_ylabel(f"$e^f_{{i{k + 1}}}$")


def _draw_inputs(
    ax_v: Axes, t: np.ndarray, v: np.ndarray, look: _AgentLook, t_hi: float, t_f: float, max_points: int
) -> None:
    """Every follower's input: as a step where ``v`` holds one value per control step (v[k] acts on
    [t[k], t[k+1])), a note where there is no input yet."""
    vt = t[: v.shape[0]]
    v_idx = decimation_indices(vt, max_points, t_f)
    vtd, vd = vt[v_idx], _finite(v[v_idx])
    if vd.size:
        if v.shape[0] == t.shape[0] - 1 and vd.shape[0] >= 1:
            step_t = np.append(vtd, t[-1])  # closed at the final time
            step_v = np.vstack([vd, vd[-1:]])
            step_t = np.repeat(step_t, 2)[1:]
            step_v = np.repeat(step_v, 2, axis=0)[:-1]
            _lines(ax_v, step_t, step_v, look.colors, lw=look.lw, alpha=look.alpha)
            _autoscale(ax_v, 0.0, t_hi, step_v)
        else:
            _lines(ax_v, vtd, vd, look.colors, lw=look.lw, alpha=look.alpha)
            _autoscale(ax_v, 0.0, t_hi, vd)
    else:
        ax_v.set_xlim(0.0, t_hi)
        ax_v.text(0.5, 0.5, "no inputs yet", transform=ax_v.transAxes, ha="center", va="center", color="0.4")
    ax_v.axhline(0.0, color="0.6", lw=0.6, zorder=1)
    ax_v.set_ylabel("$v_i$")
    ax_v.set_xlabel("t [s]")


def _mark_t_f(axes: Sequence[Axes], t_f: float) -> None:
    """The dotted vertical line at t_f in every panel, labelled once, at the top of the first."""
    for ax in axes:
        ax.axvline(t_f, color="0.25", lw=1.0, ls=":", zorder=4)
    axes[0].annotate(
        "$t_f$",
        xy=(t_f, 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(-3, -10),
        textcoords="offset points",
        fontsize=8,
        color="0.25",
        ha="right",
    )


def _label_panels(axes_x: Sequence[Axes], axes_e: Sequence[Axes], ax_v: Axes, reference: bool) -> None:
    """Grids, tick labels and column titles. The time axis is shared: it is labelled under the last row of
    each column only, so that the rows can sit close together."""
    for ax in [*axes_x, *axes_e, ax_v]:
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
    for ax in [*axes_x[:-1], *axes_e[:-1]]:
        ax.tick_params(labelbottom=False)
    axes_x[-1].set_xlabel("t [s]")
    axes_e[-1].set_xlabel("t [s]")
    axes_x[0].set_title("states (leader: black dashed)", fontsize=10)
    axes_e[0].set_title(
        "consensus errors" + (" (TBG reference $H(t)e^f_i(0)$: dashed, darker, on top)" if reference else ""),
        fontsize=10,
    )


def _summary_title(traj: Trajectory, n_agents: int, n: int, t_end: float) -> str:
    """The default figure title: team size, order, t_f, how far the episode got and how it ended."""
    t_f = float(traj.t_f)
    status = "diverged" if traj.diverged else ("running" if t_end < t_f else "finished")
    return f"prescribed-time consensus: N={n_agents}, n={n}, $t_f$={t_f:g} s, t={t_end:.3g} s ({status})"


def _agent_legend(fig: Figure, look: _AgentLook, agents: Sequence[str], reference: bool) -> None:
    """One legend entry per agent, the leader's and the reference's, in a row above the panels (only for a
    team small enough that its entries fit there)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, lw=1.6) for c in look.colors]
    handles.append(Line2D([], [], color="black", lw=2.4, ls=(0, (4, 2))))
    labels = [str(a) for a in agents] + ["leader"]
    if reference:
        handles.append(Line2D([], [], color="0.35", lw=1.2, ls=(0, (3, 2))))
        labels.append("TBG reference")
    fig.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 1.0 - 0.36 / fig.get_figheight()),
        ncol=min(len(labels), 11),
        fontsize=8,
        frameon=False,
        handlelength=2.2,
        columnspacing=1.2,
    )


def plot_trajectory(
    traj: Trajectory,
    *,
    reference: bool = True,
    components: int | None = None,
    title: str | None = None,
    max_points: int = 2000,
) -> Figure:
    """Figure of one rollout (see the module docstring for the layout).

    Args:
        traj: the rollout; it may end before ``t_f`` (episode still running or diverged).
        reference: draw the TBG reference H(t) e^f_i(0) dashed, in a darker shade of each agent's colour,
            over the errors (its collections have ``gid="tbg_reference"``).
        components: number of state components (rows) to show, default all n.
        title: figure title; default a summary line (N, n, t_f, divergence).
        max_points: decimate every curve to at most about this many samples (first, last and t_f kept).

    Returns:
        a ``matplotlib.figure.Figure`` attached to an Agg canvas (use :func:`figure_to_rgb`,
        :func:`save_figure` or :func:`show`).
    """
    t = np.asarray(traj.t, dtype=float)
    x = np.asarray(traj.x, dtype=float)
    e = np.asarray(traj.e, dtype=float)
    n_agents, n = x.shape[1], x.shape[2]
    t_f = float(traj.t_f)
    n_rows = n if components is None else int(np.clip(components, 1, n))
    agents = tuple(traj.agents) if traj.agents is not None else tuple(f"agent_{i}" for i in range(n_agents))
    look = _agent_look(n_agents)

    idx = decimation_indices(t, max_points, t_f)
    td, xd, xld, ed = t[idx], _finite(x[idx]), _finite(np.asarray(traj.x_leader, dtype=float)[idx]), _finite(e[idx])
    t_end = float(t[-1]) if t.size else 0.0
    t_hi = _time_limit(t_end, t_f)
    ref_t, ref = _reference_curves(td, e, t_end, t_f, max_points) if reference else (None, None)

    fig, axes_x, axes_e, ax_v = _trajectory_axes(n_rows, look.few)
    _draw_states(axes_x, td, xd, xld, look, t_hi)
    _draw_errors(axes_e, td, ed, ref_t, ref, look, t_hi)
    _draw_inputs(ax_v, t, np.asarray(traj.v, dtype=float), look, t_hi, t_f, max_points)
    _mark_t_f([*axes_x, *axes_e, ax_v], t_f)
    _label_panels(axes_x, axes_e, ax_v, reference=ref is not None)
    if title is None:
        title = _summary_title(traj, n_agents, n, t_end)
    fig.suptitle(title, fontsize=11, y=1.0 - 0.08 / fig.get_figheight())
    if look.few:
        _agent_legend(fig, look, agents, reference=ref is not None)
    return fig


def figure_to_rgb(fig: Figure) -> np.ndarray:
    """Render ``fig`` with Agg and return an (H, W, 3) uint8 RGB array (a copy)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3]).copy()


def save_figure(fig: Figure, path: str | pathlib.Path) -> pathlib.Path:
    """Write ``fig`` as a PNG (dpi 120) at ``path``, creating parent folders; return the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.savefig(path, format="png", dpi=120)
    return path


def close_window(fig: Figure) -> None:
    """Close the pyplot window :func:`show` opened for ``fig``; nothing if it has none (pyplot stays unloaded)."""
    import sys

    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None and getattr(fig.canvas, "manager", None) is not None:
        plt.close(fig)


def show(fig: Figure) -> None:
    """Display ``fig`` in a pyplot window without blocking (render_mode="human").

    Under a non-interactive backend (Agg, pdf, svg, ...) this does nothing. The figure is shown in a
    window of its own, reusing it when the same figure is shown again.
    """
    import matplotlib
    import matplotlib.pyplot as plt

    backend = str(matplotlib.get_backend()).lower()
    if backend in _NON_INTERACTIVE_BACKENDS:
        return
    manager = getattr(fig.canvas, "manager", None)
    if manager is None:
        # Hand the OO figure to a pyplot-managed window: create one, then swap its figure for ours.
        holder = plt.figure(figsize=fig.get_size_inches(), dpi=fig.dpi)
        manager = holder.canvas.manager
        manager.canvas.figure = fig
        fig.set_canvas(manager.canvas)
    try:
        fig.canvas.draw_idle()
        plt.show(block=False)
        plt.pause(0.001)
    except Exception:  # pragma: no cover - interactive display problems must not kill an episode
        pass
