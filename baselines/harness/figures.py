"""Figures of the reproduction that :func:`ptc_env.render.plot_trajectory` does not draw.

* :func:`sliding_surfaces` recomputes s_i(t) from a trajectory, as the paper plots it: for the robust
  protocol s_i = K_fr xi_{i,1:n-1} + xi_{in} (eq. sliding_surface), for the continuous one
  s_i = xi_{in}' + u_eq,i (eq. slidsurfFTC), with xi_i = e_i - H(t) e_i(0) (eq. tracking_error_TBG_STC).
  xi_n' is the forward difference over each control step, which is exact for forward Euler (the last
  chain state moves by dt times its held derivative); the policy itself can only use the backward one.
* :func:`plot_overlay`: every protocol's run of one disturbance on one figure, from
  :func:`overlay_curve` (a few thousand samples of each run, cheap to send between processes): the
  objective error on a log axis with the tolerance and the TBG reference, and max_i |v_i(t)|.
* :func:`plot_surfaces` (s, |s| on a log axis to show the chattering band, and v), :func:`plot_sweep` and
  :func:`plot_overlay` use matplotlib's object-oriented API (Figure + FigureCanvasAgg), never pyplot.
* :func:`series_styles` is the one rule for how the labels of a figure (policies, training runs) are told
  apart, used by every figure of the harness: a legend of 13 rows or more otherwise repeats matplotlib's
  ten colours. :func:`legend_below` puts a long legend under the axes, :func:`figure_stem` makes a label a
  file name.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ptc_env import metrics
from ptc_env.tbg import TBG
from ptc_env.tbg import tracking_error as tbg_tracking_error
from ptc_env.trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "tracking_error",
    "sliding_surfaces",
    "plot_surfaces",
    "plot_sweep",
    "OverlayCurve",
    "overlay_curve",
    "envelope_indices",
    "reference_norm",
    "plot_overlay",
    "format_number",
    "PALETTE",
    "MARKERS",
    "LINESTYLES",
    "SeriesStyle",
    "series_styles",
    "legend_below",
    "figure_stem",
]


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
    hline_label: str | None = None,
) -> Figure:
    """One line per protocol (markers at the runs, :func:`series_styles`: the k-th series of both panels
    alike); optionally a second panel below with another metric.

    ``hline``: a horizontal line on the second panel (a tolerance), in its legend as ``hline_label``
    (default ``"tolerance <hline>"``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 6.5 if second else 4.0), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 if second else 1, 1, sharex=True, squeeze=False)[:, 0]
    for panel, data, lab, log in ((axes[0], series, ylabel, logy),) + (
        ((axes[1], second, second_ylabel, second_logy),) if second else ()
    ):
        styles = series_styles(list(data))  # by place: the k-th series of both panels alike, named alike or not
        for name, (xs, ys) in data.items():
            ys = np.asarray(ys, dtype=float)
            st = styles[name]
            panel.plot(xs, np.where(np.isfinite(ys), ys, np.nan), color=st.color, ls=st.linestyle, marker=st.marker,
                       ms=4, label=name)  # fmt: skip
        panel.set_ylabel(lab)
        if log:
            panel.set_yscale("log")
        if logx:
            panel.set_xscale("log")
        panel.grid(alpha=0.3, which="both")
        panel.legend(fontsize=8)
    if second and hline is not None:
        label = f"tolerance {hline:g}" if hline_label is None else hline_label
        axes[1].axhline(hline, color="k", ls=":", lw=1, label=label, gid="tolerance")
        axes[1].legend(fontsize=8)
    axes[-1].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------------------ series styles

#: Twenty colours: matplotlib's ten (``C0`` .. ``C9``, what a short legend has always shown), then ten
#: darker or more saturated ones.
PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
    "#000075", "#800000", "#469990", "#f032e6", "#ffc20a", "#4b0092", "#fa8072", "#3b5e2b", "#56b4e9", "#2f4f4f",
)  # fmt: skip
#: Nine markers: 9 and 20 share no factor, so colour and marker together repeat only after 180 labels.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">")
#: The dashes a figure tells kinds of series apart by (``series_styles(kinds=...)``).
LINESTYLES = ("-", "--", "-.", ":")


@dataclass(frozen=True)
class SeriesStyle:
    """How one label of a figure is drawn. ``index`` is its place among the figure's labels: it staggers the
    markers along a curve, so that curves lying on top of each other still show every marker."""

    color: str
    marker: str
    linestyle: str
    index: int

    def line(self, n: int) -> dict[str, Any]:
        """``Axes.plot`` keywords for a curve of ``n`` samples: the colour and dash, and the marker on about
        a dozen evenly spaced samples (on every sample a dense curve would be all marker; spaced along the
        drawn length, a chattering one would be too). Markers are hollow throughout, so that series on the
        same spot all show."""
        step = max(1, int(n) // 12)
        return {"color": self.color, "ls": self.linestyle, "marker": self.marker, "ms": 4.5, "mfc": "none",
                "markevery": ((3 * self.index * step // 10) % step, step)}  # fmt: skip

    def point(self) -> dict[str, Any]:
        """``Axes.plot`` / ``Axes.errorbar`` keywords for isolated points: the colour and marker, no line."""
        return {"color": self.color, "marker": self.marker, "ls": "none", "ms": 7, "mfc": "none", "mew": 1.4}

    def handle(self) -> Any:
        """A legend entry showing both the dash and the marker, for a legend of series drawn as curves in one
        panel and as points in another."""
        from matplotlib.lines import Line2D

        return Line2D([], [], color=self.color, ls=self.linestyle, marker=self.marker, mfc="none", ms=6, lw=1.4)


def series_styles(labels: Sequence[str], kinds: Sequence[int] | None = None) -> dict[str, SeriesStyle]:
    """One :class:`SeriesStyle` per distinct label, in first-seen order.

    Label k gets colour k mod 20 of :data:`PALETTE` and marker k mod 9 of :data:`MARKERS`: no two of the
    first 20 labels share a colour, and no two of the first 180 share colour and marker. The dash is
    ``LINESTYLES[kinds[j]]`` (``kinds`` parallel to ``labels``) where a figure tells kinds of series apart
    by it (scripted and learned, leader and agreement objective), else the next dash at every turn of the
    palette. A label given twice keeps its first style: a figure that draws a label in two panels draws it
    alike."""
    if kinds is not None and len(kinds) != len(labels):
        raise ValueError(f"kinds: {len(kinds)} for {len(labels)} labels")
    styles: dict[str, SeriesStyle] = {}
    for j, label in enumerate(labels):
        if label in styles:
            continue
        k = len(styles)
        dash = kinds[j] if kinds is not None else k // len(PALETTE)
        styles[label] = SeriesStyle(
            PALETTE[k % len(PALETTE)], MARKERS[k % len(MARKERS)], LINESTYLES[dash % len(LINESTYLES)], k
        )
    return styles


def legend_below(fig: Figure, handles: Sequence[Any], labels: Sequence[str], *, max_rows: int = 6) -> Any:
    """The figure's legend under its axes (``fig`` in constrained layout, which makes room for it), in as
    many columns (3 to 5) as keep it to ``max_rows`` rows: a legend of a dozen policies inside an axes
    covers the curves it explains."""
    ncol = max(1, min(len(labels), max(3, min(5, math.ceil(len(labels) / max_rows)))))
    return fig.legend(list(handles), list(labels), loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)


def figure_stem(name: str) -> str:
    """A file name (without suffix) for a figure of ``name`` (a label, a scenario spec): path separators and
    spec punctuation replaced; a long one cut, with a hash of the whole, so that it stays unique and under
    file systems' 255 bytes."""
    stem = name.replace("/", "_").replace(":", "_").replace(",", "_").replace("=", "-")
    if len(stem) > 120:
        stem = f"{stem[:100]}__{hashlib.sha1(stem.encode()).hexdigest()[:12]}"
    return stem


# ----------------------------------------------------------------------------------------------- overlays


@dataclass(frozen=True)
class OverlayCurve:
    """What :func:`plot_overlay` draws of one run, decimated (:func:`envelope_indices`).

    ``err[k]`` is the norm of the error the run is judged on at ``t[k]``: ||e^f(t)|| (``objective``
    ``"leader"``) or the leaderless disagreement ||d(t)|| (``"agreement"``); ``max_v[k]`` is
    max_i |v_i| on the control step starting at ``t_v[k]``. ``e0`` = e^f(0), shape (N, n), from which
    the TBG reference H(t) e^f(0) is drawn."""

    label: str
    objective: str
    t: np.ndarray
    err: np.ndarray
    t_v: np.ndarray
    max_v: np.ndarray
    t_f: float
    t_end: float
    e0: np.ndarray
    diverged: bool = False


def envelope_indices(y: np.ndarray, max_points: int = 4000) -> np.ndarray:
    """Sorted indices of at most about ``max_points`` samples of ``y`` that keep its envelope: the first,
    the last, and the smallest and largest sample of each of ``max_points // 2`` equal buckets (a
    non-finite sample counts as the largest). All indices when ``y`` is that short already.

    A stride would alias a chattering input or an error's dips on a log axis; these samples are exact
    values of ``y``, so the drawn curve passes through the run's own numbers."""
    y = np.asarray(y, dtype=float)
    m = y.shape[0]
    max_points = max(int(max_points), 4)
    if m <= max_points:
        return np.arange(m)
    n_buckets = max_points // 2
    bucket = np.repeat(np.arange(n_buckets), np.diff(np.linspace(0, m, n_buckets + 1).astype(int)))
    order = np.lexsort((np.where(np.isfinite(y), y, np.inf), bucket))  # by bucket, then by value
    starts = np.searchsorted(bucket[order], np.arange(n_buckets))
    ends = np.append(starts[1:], m) - 1
    return np.unique(np.concatenate([[0, m - 1], order[starts], order[ends]]))


def overlay_curve(
    traj: Trajectory,
    label: str,
    *,
    judged: Trajectory | None = None,
    objective: str = "leader",
    max_points: int = 4000,
) -> OverlayCurve:
    """The :class:`OverlayCurve` of one run. ``judged``: the trajectory whose ``e`` is the error the run
    is judged on (default ``traj``; for a leaderless protocol ``metrics.as_agreement(traj, adjacency)``),
    ``objective`` says which. ``e0`` is always the leader error e^f(0) of ``traj``."""
    judged = traj if judged is None else judged
    t = np.asarray(traj.t, dtype=float)
    err = metrics.overall_error_norm(judged)
    v = np.abs(np.asarray(traj.v, dtype=float))
    with np.errstate(invalid="ignore"):
        max_v = v.max(axis=1) if v.shape[1] else np.zeros(v.shape[0])
    max_v = np.where(np.all(np.isfinite(v), axis=1), max_v, np.nan)
    ie = envelope_indices(err, max_points)
    iv = envelope_indices(max_v, max_points)
    return OverlayCurve(
        label=label,
        objective=objective,
        t=t[ie],
        err=np.asarray(err[ie], dtype=float),
        t_v=t[: v.shape[0]][iv],
        max_v=np.asarray(max_v[iv], dtype=float),
        t_f=float(traj.t_f),
        t_end=float(t[-1]) if t.size else 0.0,
        e0=np.array(np.asarray(traj.e, dtype=float)[0]) if t.size else np.zeros((0, traj.order)),
        diverged=bool(traj.diverged),
    )


def reference_norm(t: np.ndarray, e0: np.ndarray, t_f: float) -> np.ndarray:
    """||H(t) e^f(0)||, the norm of the stacked TBG reference the paper's protocols track (0 from t_f on)."""
    e0 = np.asarray(e0, dtype=float)
    ref = TBG(e0.shape[-1], float(t_f)).reference(np.asarray(t, dtype=float), e0)  # (T, N, n)
    return np.sqrt(np.sum(ref * ref, axis=(-2, -1)))


def format_number(x: float) -> str:
    """``1e-4`` for a power of ten, else ``format(x, "g")``: how tolerances and steps are written."""
    x = float(x)
    if x > 0 and np.isfinite(x):
        k = round(float(np.log10(x)))
        if abs(x - 10.0**k) <= 1e-12 * x and abs(k) >= 3:
            return f"1e{k}"
    return f"{x:g}"


#: max_i |v_i| is drawn on a symmetric-log axis, linear below this value.
V_LINTHRESH = 1e-3


def _draw_runs(ax_e: Axes, ax_v: Axes, curves: Sequence[OverlayCurve], styles: dict[str, SeriesStyle]) -> None:
    """Each run's error (top) and max_i |v_i| (bottom) in its own style; a leaderless run's error is its
    disagreement and is labelled so, a diverged run is labelled so."""
    for c in curves:
        label = f"{c.label}: agreement error ‖d(t)‖" if c.objective == "agreement" else c.label
        if c.diverged:
            label += " (diverged)"
        st = styles[c.label]
        ax_e.plot(c.t, c.err, label=label, gid=f"error:{c.label}", lw=1.25, zorder=2, **st.line(c.t.size))
        if c.t_v.size:
            tv = np.append(c.t_v, c.t_end)  # v[k] acts on [t_k, t_k+1): close the last step at the end
            ax_v.plot(tv, np.append(c.max_v, c.max_v[-1]), drawstyle="steps-post", gid=f"max_v:{c.label}", lw=1.25,
                      zorder=2, **st.line(tv.size))  # fmt: skip


def _error_limits(curves: Sequence[OverlayCurve], tol: float) -> tuple[float, float] | None:
    """The log axis's range: every run's positive finite errors and the tolerance, with a factor 3 of room
    either side; None where no run has a positive finite error (matplotlib's own range then)."""
    positive = [ok for c in curves if (ok := c.err[np.isfinite(c.err) & (c.err > 0)]).size]
    if not positive:
        return None
    lo = max(min(float(p.min()) for p in positive), 1e-16)
    hi = max(float(p.max()) for p in positive)
    return min(lo, tol) / 3.0, max(hi, tol) * 3.0


def _draw_reference(ax_e: Axes, curves: Sequence[OverlayCurve], t_f: float, lo: float | None) -> None:
    """The TBG reference ||H(t) e^f(0)|| of the first leader-objective run, dashed black over the runs (a
    protocol that tracks it exactly does not hide it); nothing where no run has a leader objective. It falls
    to 0 at t_f: it stops where the axis does (``lo``)."""
    leader = [c for c in curves if c.objective == "leader" and c.e0.size]
    if not leader:
        return
    tr = np.linspace(0.0, t_f, 1500, endpoint=False)
    ref = reference_norm(tr, leader[0].e0, t_f)
    if lo is not None:
        ref = np.where(ref >= lo, ref, np.nan)
    ax_e.plot(
        tr,
        ref,
        color="black",
        lw=1.7,
        ls=(0, (5, 3)),
        zorder=5,
        label="TBG reference ‖H(t) e$^f$(0)‖ (leader)",
        gid="tbg_reference",
    )


def _draw_tolerance(ax_e: Axes, tol: float) -> None:
    """The tolerance as a dotted horizontal line, in the legend and written at the right end of the line."""
    tol_label = f"tolerance {format_number(tol)}"
    ax_e.axhline(tol, color="0.1", lw=1.3, ls=(0, (1, 1.2)), zorder=4, label=tol_label, gid="tolerance")
    ax_e.annotate(
        tol_label,
        xy=(1.0, tol),
        xycoords=("axes fraction", "data"),
        xytext=(-4, 3),
        textcoords="offset points",
        ha="right",
        va="bottom",
        fontsize=8,
        color="0.3",
    )


def _overlay_scales(ax_e: Axes, ax_v: Axes, limits: tuple[float, float] | None, error_label: str) -> None:
    """The error's log axis (its range ``limits``) and the input's symmetric-log one (see
    :func:`plot_overlay` for why), with their labels."""
    ax_e.set_yscale("log")
    if limits is not None:
        ax_e.set_ylim(*limits)
    ax_e.set_ylabel(f"{error_label} (log)")
    ax_v.set_yscale("symlog", linthresh=V_LINTHRESH, linscale=0.4)
    ax_v.set_ylim(bottom=0.0)
    ax_v.set_ylabel(f"max$_i$ |v$_i$(t)| (symlog, linear below {format_number(V_LINTHRESH)})")
    ax_v.set_xlabel("t [s]")


def _overlay_time_axes(ax_e: Axes, ax_v: Axes, t_f: float, t_hi: float) -> None:
    """The dotted line at t_f in both panels, labelled in place at the top (not in the legend), the grids,
    and the time range [0, t_hi] with 1 % room."""
    for ax in (ax_e, ax_v):
        ax.axvline(t_f, color="0.2", lw=1.0, ls=":", zorder=4, gid="t_f")
        ax.grid(True, which="major", lw=0.4, alpha=0.5)
        ax.set_xlim(0.0, t_hi * 1.01)
        ax.tick_params(labelsize=8)
    ax_e.annotate(
        f"$t_f$ = {t_f:g} s",
        xy=(t_f, 1.0),
        xycoords=("data", "axes fraction"),
        xytext=(3, -12),
        textcoords="offset points",
        fontsize=8,
        color="0.2",
    )


def plot_overlay(
    curves: Sequence[OverlayCurve],
    *,
    tol: float,
    title: str,
    reference: bool = True,
    error_label: str = "error",
) -> Figure:
    """Every run of ``curves`` on one figure: two panels sharing the time axis.

    * top, log axis: each run's error on its own objective (``OverlayCurve.err``; a leaderless run's
      disagreement dash-dotted and labelled so), the tolerance as a labelled horizontal line, and the TBG
      reference ||H(t) e^f(0)|| (from the first leader-objective curve) dashed black on top of the runs,
      so that a protocol that tracks it exactly does not hide it;
    * bottom: max_i |v_i(t)| on a symmetric-log axis (linear below :data:`V_LINTHRESH`): the peaks span
      several decades between protocols (max_abs_v in the comparison's summary table),
      which a linear axis would flatten to zero, and several protocols switch the input off exactly
      (v = 0 from t_f on), which a log axis would not draw at all;
    * a dotted vertical line at t_f in both, labelled;
    * each run in its own :func:`series_styles` colour and marker, in both panels, the legend under them
      (:func:`legend_below`).

    Lines carry a ``gid``: ``"error:<label>"``, ``"max_v:<label>"``, ``"tolerance"``, ``"tbg_reference"``,
    ``"t_f"``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    curves = list(curves)
    fig = Figure(figsize=(11.5, 8.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax_e, ax_v = fig.subplots(2, 1, sharex=True, height_ratios=[1.35, 1.0])
    styles = series_styles([c.label for c in curves], kinds=[2 if c.objective == "agreement" else 0 for c in curves])
    t_f = curves[0].t_f if curves else 1.0
    t_hi = max([c.t_end for c in curves] + [t_f])
    _draw_runs(ax_e, ax_v, curves, styles)
    limits = _error_limits(curves, tol)
    if reference:
        _draw_reference(ax_e, curves, t_f, None if limits is None else limits[0])
    _draw_tolerance(ax_e, tol)
    _overlay_scales(ax_e, ax_v, limits, error_label)
    _overlay_time_axes(ax_e, ax_v, t_f, t_hi)
    legend_below(fig, *ax_e.get_legend_handles_labels())
    fig.suptitle(title, fontsize=11)
    return fig
