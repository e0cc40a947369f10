"""Watching an episode: a frame redrawn in place as the episode runs, and animations of a rollout.

:class:`EpisodeFrame` is one figure whose time axis is fixed to the whole episode, so that successive
frames have one size and show progress; :meth:`PrescribedTimeConsensusEnv.render` draws it at every call
and :func:`animate` turns a :class:`~ptc_env.trajectory.Trajectory` into a GIF or an MP4 of it. Layout,
for n state components::

    x_{i1}(t) + leader   |
    ...                  |  ||e^f_i(t)|| (log) + TBG reference ||H(t) e^f_i(0)|| (eq. defH), dashed
    x_{in}(t) + leader   |
    ---------------- v_i(t) (spanning both columns) ----------------

with a dotted line at t_f in every panel. The error panel is logarithmic because the point of a
prescribed-time protocol is the error's fall by orders of magnitude by t_f, which a linear axis shows as
a flat line at zero. Up to :data:`LINES_MAX_AGENTS` followers are one line each; a larger team is drawn as
bands over the followers (min-max, interquartile range, median), because hundreds of lines are unreadable.

Cheap redraws: the axes, labels, legend and t_f markers are drawn once into a cached background; a new
frame restores it and draws only the curves (blitting), so one frame costs about as much as its curves.
matplotlib is imported lazily, as in :mod:`ptc_env.render`.
"""

from __future__ import annotations

import math
import pathlib
import subprocess
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .tbg import TBG
from .trajectory import Trajectory

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.figure import Figure

__all__ = [
    "EpisodeFrame",
    "animate",
    "animation_formats",
    "check_animation_path",
    "LINES_MAX_AGENTS",
    "DEFAULT_FPS",
    "DEFAULT_MAX_FRAMES",
]

#: Teams up to this size are drawn one line per follower; larger ones as bands over the followers.
LINES_MAX_AGENTS = 12
#: Frames per second of :func:`animate` unless given (a GIF's delay is a whole number of hundredths of a second:
#: 20 fps is exact).
DEFAULT_FPS = 20
#: Frames of :func:`animate` unless given: enough for smooth progress, few enough for a small file.
DEFAULT_MAX_FRAMES = 120
#: Samples per curve that :func:`animate` keeps: finer than a frame's pixels across the time axis.
ANIMATION_POINTS = 900
#: How long the last frame of an animation stays up before it loops [s]: time to read the outcome.
HOLD_LAST_S = 2.0

_FOLLOWER_BAND = "tab:blue"
_QUANTILES = (0.0, 25.0, 50.0, 75.0, 100.0)  # min, q1, median, q3, max over the followers
_FONT = {"tick": 8, "label": 9.5, "title": 9.5, "legend": 8.5, "suptitle": 11}


# ------------------------------------------------------------------ formats
def _ffmpeg() -> str | None:
    """The ffmpeg binary matplotlib would use, or None when it is not installed."""
    from matplotlib import animation as mpl_animation

    if not mpl_animation.writers.is_available("ffmpeg"):
        return None
    return str(mpl_animation.FFMpegWriter.bin_path())


def animation_formats() -> tuple[str, ...]:
    """The extensions :func:`animate` can write here: ``.gif`` always (Pillow ships with matplotlib),
    ``.mp4`` where matplotlib finds ffmpeg."""
    return (".gif", ".mp4") if _ffmpeg() is not None else (".gif",)


def check_animation_path(path: str | pathlib.Path) -> pathlib.Path:
    """``path`` as a Path if :func:`animate` can write it; a one-line ValueError naming the extension otherwise."""
    path = pathlib.Path(path)
    ext = path.suffix.lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"an animation must end in .gif or .mp4; got {ext or 'no extension'!r} ({path})")
    if ext == ".mp4" and _ffmpeg() is None:
        raise ValueError(f"'.mp4' needs ffmpeg (matplotlib's FFMpegWriter), which is not installed: install ffmpeg, "
                         f"or write a .gif ({path})")  # fmt: skip
    return path


# ------------------------------------------------------------------ data reductions
def _finite(a: np.ndarray) -> np.ndarray:
    """Float copy with +-inf replaced by NaN (a gap in a curve, ignored by the limits)."""
    a = np.array(a, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


def _quantiles(a: np.ndarray) -> np.ndarray:
    """Min, quartiles and max over the followers (last axis) of ``a``: shape ``a.shape[:-1] + (5,)``."""
    if a.shape[-1] == 0:
        return np.full(a.shape[:-1] + (5,), np.nan)
    if np.isnan(a).any():
        with warnings.catch_warnings():  # an all-NaN column (every follower diverged) is NaN, no warning
            warnings.simplefilter("ignore", RuntimeWarning)
            q = np.nanpercentile(a, _QUANTILES, axis=-1)
    else:
        q = np.percentile(a, _QUANTILES, axis=-1)
    return np.moveaxis(q, 0, -1)


def _reference_norms(
    order: int, t_f: float, t_end: float, e0: np.ndarray, points: int
) -> tuple[np.ndarray, np.ndarray]:
    """Times on [0, t_f) and ||H(t) e^f_i(0)|| (eq. defH) there, shape (G, N): the norm is exactly zero from t_f on,
    which a log axis cannot show, so the curve ends at t_f."""
    hi = min(t_f, t_end)
    t = np.linspace(0.0, hi, max(2, points))
    if hi >= t_f:
        t = t[:-1]
    ref = TBG(order, t_f).reference(t, np.asarray(e0, dtype=float))  # (G, N, n)
    return t, np.linalg.norm(ref, axis=-1)


# ------------------------------------------------------------------ limits
def _span(*arrays: np.ndarray, positive: bool = False) -> tuple[float, float] | None:
    """(min, max) of the finite (and, if ``positive``, > 0) entries of ``arrays``, or None if there are none."""
    lo, hi = math.inf, -math.inf
    for a in arrays:
        a = np.asarray(a, dtype=float)
        a = a[np.isfinite(a)]
        if positive:
            a = a[a > 0]
        if a.size:
            lo, hi = min(lo, float(a.min())), max(hi, float(a.max()))
    return None if lo > hi else (lo, hi)


def _linear_limits(span: tuple[float, float] | None, headroom: float) -> tuple[float, float]:
    if span is None:
        return -1.0, 1.0
    lo, hi = span
    pad = headroom * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.5
    return lo - pad, hi + pad


def _log_limits(span: tuple[float, float] | None, decades: float, room: float) -> tuple[float, float]:
    """Log limits around ``span``, a factor ``room`` beyond its ends, at most ``decades`` decades deep: an error
    that settles at round-off would otherwise squash the transient into the top of the axis."""
    if span is None:
        return 1e-6, 10.0
    lo, hi = span
    top = hi * min(room, 3.0)
    return max(lo / room, top * 10.0 ** (-decades)), top


# ------------------------------------------------------------------ layout
class _Layout:
    """Axes rectangles in inches, turned into figure fractions: every tick label, axis label and title
    gets its own room, whatever the number of rows, so that none is clipped or overlapped."""

    width = 9.6
    left, mid, right = 0.78, 0.95, 0.22
    row_gap = 0.14
    below_upper = 0.82  # x tick labels, the "t [s]" label of the upper panels, the input panel's title
    bottom = 0.62
    input_height = 1.45

    def __init__(self, order: int, legend_rows: int) -> None:
        self.row_height = max(1.1, 2.4 / order)
        self.top = 0.42 + 0.24 * legend_rows + 0.4
        upper = order * self.row_height + (order - 1) * self.row_gap
        self.height = self.top + upper + self.below_upper + self.input_height + self.bottom
        self.col_width = (self.width - self.left - self.mid - self.right) / 2.0
        self.order = order

    def _rect(self, x: float, y_top: float, w: float, h: float) -> list[float]:
        return [x / self.width, 1.0 - (y_top + h) / self.height, w / self.width, h / self.height]

    def state(self, k: int) -> list[float]:
        return self._rect(self.left, self.top + k * (self.row_height + self.row_gap), self.col_width, self.row_height)

    def error(self) -> list[float]:
        h = self.order * self.row_height + (self.order - 1) * self.row_gap
        return self._rect(self.left + self.col_width + self.mid, self.top, self.col_width, h)

    def inputs(self) -> list[float]:
        y = self.height - self.bottom - self.input_height
        return self._rect(self.left, y, self.width - self.left - self.right, self.input_height)

    def frac_y(self, inches_from_top: float) -> float:
        return 1.0 - inches_from_top / self.height


# ------------------------------------------------------------------ the frame
class EpisodeFrame:
    """One figure of an episode, on a time axis fixed to [0, max(t_end, t_f)], redrawn in place.

    Feed it samples with :meth:`extend` (the env feeds its render record, :func:`animate` a decimated
    trajectory) and draw the first ``upto`` of them with :meth:`render`. With ``blit=True`` (the default)
    the figure stays on an Agg canvas and :meth:`render` returns the RGB image, redrawing only the curves;
    ``blit=False`` draws nothing itself, for a GUI window that redraws the whole figure
    (``render_mode="human"``).

    Args:
        agents: the followers' names (their number N chooses lines or bands).
        order: n, the state components shown.
        t_f: the prescribed time (a dotted line; the reference ends there).
        t_end: the episode's end: the time axis covers [0, max(t_end, t_f)] from the first frame.
        title: the figure's title; default a summary line.
        capacity: samples to allocate room for (more are accepted: the buffers grow).
        dpi: pixels per inch of the image.
        blit: see above.
    """

    def __init__(
        self,
        agents: Sequence[str],
        order: int,
        t_f: float,
        t_end: float,
        *,
        title: str | None = None,
        capacity: int = 1024,
        dpi: int = 90,
        blit: bool = True,
    ) -> None:
        self._kwargs = dict(agents=tuple(agents), order=int(order), t_f=float(t_f), t_end=float(t_end), title=title,
                            capacity=int(capacity), dpi=int(dpi), blit=bool(blit))  # fmt: skip
        self.agents = tuple(str(a) for a in agents)
        self.n_agents, self.order, self.t_f = len(self.agents), int(order), float(t_f)
        self.t_end = max(float(t_end), self.t_f)
        self.lines = self.n_agents <= LINES_MAX_AGENTS
        self.blit = bool(blit)
        self.token: Any = None  # which episode the samples belong to (the env's record), see restart()
        self._live = True  # limits grow with the data; fixed by fit_limits()
        self._k = 0
        self._alloc(max(int(capacity), 2))
        self._build(title, int(dpi))
        self._background = None

    # ---- pickling: a copy is a fresh, empty frame (its owner refeeds it: its token is None)
    def __getstate__(self) -> dict:
        return dict(self._kwargs)

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state)

    @property
    def figure(self) -> Figure:
        return self._fig

    @property
    def size(self) -> int:
        """Samples held."""
        return self._k

    # ---- data
    def _alloc(self, cap: int) -> None:
        N, n = self.n_agents, self.order
        self._t = np.full(cap, np.nan)
        self._xl = np.full((cap, n), np.nan)
        # per follower for a small team; min, quartiles and max over the followers for a large one
        x_shape, per = ((cap, N, n), (cap, N)) if self.lines else ((cap, n, 5), (cap, 5))
        self._x, self._en, self._v = np.full(x_shape, np.nan), np.full(per, np.nan), np.full(per, np.nan)

    def _grow(self, need: int) -> None:
        cap = self._t.shape[0]
        if need <= cap:
            return
        new = max(need, 2 * cap)
        for name in ("_t", "_xl", "_x", "_en", "_v"):
            old = getattr(self, name)
            buf = np.full((new,) + old.shape[1:], np.nan)
            buf[: self._k] = old[: self._k]
            setattr(self, name, buf)

    def restart(self, e0: np.ndarray | None, token: Any = None) -> None:
        """Forget the samples and start an episode whose initial errors are ``e0`` (N, n) (None: unknown,
        no reference drawn); ``token`` names the episode for the caller."""
        self._k = 0
        self.token = token
        self._live = True
        self._set_reference(None if e0 is None else np.asarray(e0, dtype=float))
        self._limits = {}
        self._background = None

    def extend(self, t: np.ndarray, x: np.ndarray, x_leader: np.ndarray, e: np.ndarray, v: np.ndarray) -> None:
        """Append samples: times (k,), follower states (k, N, n), leader (k, n), errors e^f (k, N, n) and the
        inputs (k, N) acting at those times (NaN where none acted yet)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = t.shape[0]
        if k == 0:
            return
        self._grow(self._k + k)
        sl = slice(self._k, self._k + k)
        x, e, v = _finite(x).reshape(k, self.n_agents, self.order), _finite(e), _finite(v).reshape(k, self.n_agents)
        en = np.linalg.norm(e.reshape(k, self.n_agents, self.order), axis=-1)
        self._t[sl] = t
        self._xl[sl] = _finite(x_leader).reshape(k, self.order)
        if self.lines:
            self._x[sl], self._en[sl], self._v[sl] = x, en, v
        else:
            self._x[sl] = _quantiles(np.swapaxes(x, 1, 2))  # (k, n, 5)
            self._en[sl], self._v[sl] = _quantiles(en), _quantiles(v)
        self._k += k

    def fit_limits(self) -> None:
        """Fix every axis to all the samples held (an animation's frames then share one scale)."""
        self._live = False
        self._limits = {}
        self._update_limits(self._k, headroom=0.05)
        self._background = None

    # ---- drawing
    def render(self, upto: int | None = None) -> np.ndarray | None:
        """Draw the first ``upto`` samples (default all): the RGB image (H, W, 3) uint8 with ``blit``,
        else None (the caller's window redraws the figure)."""
        k = self._k if upto is None else int(np.clip(upto, 0, self._k))
        self._set_data(k)
        if self._live and self._update_limits(k, headroom=0.25):
            self._background = None
        if not self.blit:
            return None
        canvas = self._fig.canvas
        if self._background is None:
            canvas.draw()  # everything but the animated curves
            self._background = canvas.copy_from_bbox(self._fig.bbox)
        else:
            canvas.restore_region(self._background)
        for artist in self._dynamic:
            self._fig.draw_artist(artist)
        return np.array(np.asarray(canvas.buffer_rgba())[..., :3])

    def close(self) -> None:
        """Drop the cached background and the samples (the figure is garbage once unreferenced)."""
        self._background = None
        self._k = 0
        self.token = None

    # ---- artists
    def _build(self, title: str | None, dpi: int) -> None:
        """The figure, its static parts (drawn into the background) and the curves (redrawn per frame)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from .render import agent_colors

        n, N = self.order, self.n_agents
        labels, handles = self._legend_entries(agent_colors(N))
        ncol = math.ceil(len(labels) / math.ceil(len(labels) / 7))
        lay = _Layout(n, math.ceil(len(labels) / ncol))
        fig = Figure(figsize=(lay.width, lay.height), dpi=dpi)
        FigureCanvasAgg(fig)
        self._fig, self._dynamic = fig, []
        axes_x = [fig.add_axes(lay.state(k)) for k in range(n)]
        ax_e = fig.add_axes(lay.error(), sharex=axes_x[0])
        ax_v = fig.add_axes(lay.inputs(), sharex=axes_x[0])
        for ax in axes_x[1:]:
            ax.sharex(axes_x[0])
        ax_e.set_yscale("log")
        axes_x[0].set_xlim(0.0, self.t_end * 1.02)
        self._axes_x, self._ax_e, self._ax_v = axes_x, ax_e, ax_v
        self._build_curves(agent_colors(N))
        self._decorate(lay)
        if title is None:
            title = f"prescribed-time consensus: N={N}, n={n}, $t_f$={self.t_f:g} s"
        fig.suptitle(title, x=lay.left / lay.width, ha="left", y=lay.frac_y(0.12), va="top", fontsize=_FONT["suptitle"])
        self._clock = fig.text(1.0 - lay.right / lay.width, lay.frac_y(0.12), "", ha="right", va="top",
                               fontsize=_FONT["suptitle"], family="monospace", animated=self.blit)  # fmt: skip
        self._dynamic.append(self._clock)
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, lay.frac_y(0.42)), ncol=ncol,
                   fontsize=_FONT["legend"], frameon=False, handlelength=2.4, columnspacing=1.4)  # fmt: skip
        self._limits: dict[str, tuple[float, float]] = {}
        self.restart(None)

    def _legend_entries(self, colors: np.ndarray) -> tuple[list[str], list]:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        dashed = (0, (4, 2))
        if self.lines:
            handles = [Line2D([], [], color=colors[i], lw=1.8) for i in range(self.n_agents)]
            labels = list(self.agents)
        else:
            handles = [Patch(color=_FOLLOWER_BAND, alpha=0.18), Patch(color=_FOLLOWER_BAND, alpha=0.45),
                       Line2D([], [], color=_FOLLOWER_BAND, lw=1.6)]  # fmt: skip
            labels = [f"{self.n_agents} followers: min-max", "interquartile range", "median"]
        handles += [
            Line2D([], [], color="black", lw=2.2, ls=dashed),
            Line2D([], [], color="0.3", lw=1.3, ls=(0, (3, 2))),
        ]
        labels += ["leader", "TBG reference $\\|H(t)e^f_i(0)\\|$" + ("" if self.lines else " (median)")]
        return labels, handles

    def _curve(self, ax, **style: Any):
        """An empty curve of ``ax`` redrawn every frame."""
        from matplotlib.lines import Line2D

        line = Line2D([], [], animated=self.blit, **style)
        ax.add_line(line)
        self._dynamic.append(line)
        return line

    def _band(self, ax) -> tuple:
        """Min-max and interquartile polygons and the median line of a band, redrawn every frame."""
        from matplotlib.patches import Polygon

        out = []
        for alpha in (0.18, 0.45):
            poly = Polygon(np.full((1, 2), np.nan), closed=True, facecolor=_FOLLOWER_BAND, edgecolor="none",
                           alpha=alpha, animated=self.blit, zorder=1.5)  # fmt: skip
            ax.add_patch(poly)
            self._dynamic.append(poly)
            out.append(poly)
        out.append(self._curve(ax, color=_FOLLOWER_BAND, lw=1.4, zorder=2.5))
        return tuple(out)

    def _build_curves(self, colors: np.ndarray) -> None:
        from .render import reference_colors

        N = self.n_agents
        few = N <= 6
        lw = 1.5 if few else 1.1
        if self.lines:
            self._a_x = [[self._curve(ax, color=colors[i], lw=lw) for i in range(N)] for ax in self._axes_x]
            self._a_e = [self._curve(self._ax_e, color=colors[i], lw=lw) for i in range(N)]
            self._a_v = [self._curve(self._ax_v, color=colors[i], lw=lw) for i in range(N)]
            ref_colors = reference_colors(colors)
        else:
            self._a_x = [self._band(ax) for ax in self._axes_x]
            self._a_e = self._band(self._ax_e)
            self._a_v = self._band(self._ax_v)
            ref_colors = np.array([[0.0, 0.0, 0.0, 1.0]])
        self._a_xl = [self._curve(ax, color="black", lw=2.2, ls=(0, (4, 2)), zorder=3) for ax in self._axes_x]
        # the reference depends on e^f(0) only: drawn whole from the start, dashed and over the errors, which
        # hide it otherwise where a protocol tracks it exactly
        style = dict(lw=max(lw * 0.85, 1.0), ls=(0, (3, 2)), zorder=3.0, gid="tbg_reference")
        self._a_ref = [self._curve(self._ax_e, color=c, **style) for c in ref_colors]
        self._dynamic.sort(key=lambda artist: artist.get_zorder())  # blitting draws them in this order

    def _decorate(self, lay: _Layout) -> None:
        """Labels, titles, grids and the t_f markers: the static parts of the figure."""
        axes = self._axes_x + [self._ax_e, self._ax_v]
        for ax in axes:
            ax.axvline(self.t_f, color="0.25", lw=1.0, ls=":", zorder=4)
            ax.grid(True, lw=0.4, alpha=0.5)
            ax.tick_params(labelsize=_FONT["tick"])
        for ax in self._axes_x[:-1]:
            ax.tick_params(labelbottom=False)
        for k, ax in enumerate(self._axes_x):
            ax.set_ylabel(f"$x_{{i{k + 1}}}$", fontsize=_FONT["label"])
        for ax in (self._axes_x[-1], self._ax_e, self._ax_v):
            ax.set_xlabel("t [s]", fontsize=_FONT["label"], labelpad=2)
        self._ax_e.set_ylabel("$\\|e^f_i(t)\\|$", fontsize=_FONT["label"])
        self._ax_v.set_ylabel("$v_i$", fontsize=_FONT["label"])
        self._ax_v.axhline(0.0, color="0.6", lw=0.6, zorder=1)
        self._axes_x[0].set_title("states $x_{ik}$ (leader: black dashed)", fontsize=_FONT["title"])
        self._ax_e.set_title("consensus error $\\|e^f_i(t)\\|$, log scale", fontsize=_FONT["title"])
        self._ax_v.set_title("inputs $v_i$", fontsize=_FONT["title"])
        for ax in (self._axes_x[0], self._ax_e):
            ax.annotate("$t_f$", xy=(self.t_f, 1.0), xycoords=("data", "axes fraction"), xytext=(-3, -11),
                        textcoords="offset points", fontsize=_FONT["label"], color="0.25", ha="right")  # fmt: skip

    def _set_reference(self, e0: np.ndarray | None) -> None:
        self._ref_span = None
        if e0 is None or not np.all(np.isfinite(e0)):
            for line in self._a_ref:
                line.set_data([], [])
            return
        t, norms = _reference_norms(self.order, self.t_f, self.t_end, e0.reshape(self.n_agents, self.order), 400)
        if self.lines:
            for i, line in enumerate(self._a_ref):
                line.set_data(t, norms[:, i])
        else:
            self._a_ref[0].set_data(t, np.median(norms, axis=1))
        self._ref_span = _span(norms, positive=True)

    def _set_data(self, k: int) -> None:
        """Point every curve at the first ``k`` samples."""
        t = self._t[:k]
        if self.lines:
            for c, lines in enumerate(self._a_x):
                for i, line in enumerate(lines):
                    line.set_data(t, self._x[:k, i, c])
            for i, line in enumerate(self._a_e):
                line.set_data(t, self._en[:k, i])
            for i, line in enumerate(self._a_v):
                line.set_data(t, self._v[:k, i])
        else:
            for c, band in enumerate(self._a_x):
                _set_band(band, t, self._x[:k, c])
            _set_band(self._a_e, t, self._en[:k])
            _set_band(self._a_v, t, self._v[:k])
        for c, line in enumerate(self._a_xl):
            line.set_data(t, self._xl[:k, c])
        self._clock.set_text(f"t = {t[-1]:6.3f} s" if k else "")

    def _update_limits(self, k: int, headroom: float) -> bool:
        """Set the y limits to hold the first ``k`` samples; in live mode only ever widen them, with room to
        spare, so that the cached background is redrawn a few times an episode, not every frame."""
        changed = False
        sources = [(f"x{c}", ax, _span(self._x[:k, ..., c] if self.lines else self._x[:k, c], self._xl[:k, c]), False)
                   for c, ax in enumerate(self._axes_x)]  # fmt: skip
        sources += [("e", self._ax_e, _span(self._en[:k], *(() if self._ref_span is None else (self._ref_span,)),
                                            positive=True), True),
                    ("v", self._ax_v, _span(self._v[:k]), False)]  # fmt: skip
        for key, ax, span, log in sources:
            cur = self._limits.get(key)
            if cur is not None and (span is None or (cur[0] <= span[0] and span[1] <= cur[1])):
                continue
            if log:
                new = _log_limits(span, decades=12.0, room=10.0 if self._live else 2.0)
            else:
                new = _linear_limits(span, headroom)
            if cur is not None:
                new = (min(new[0], cur[0]), max(new[1], cur[1]))
            ax.set_ylim(*new)
            self._limits[key] = new
            changed = True
        return changed


def _set_band(band: tuple, t: np.ndarray, q: np.ndarray) -> None:
    """Point a band (min-max polygon, interquartile polygon, median line) at quantiles ``q`` (k, 5)."""
    outer, inner, median = band
    for poly, lo, hi in ((outer, 0, 4), (inner, 1, 3)):
        if t.size:
            poly.set_xy(np.concatenate([np.stack([t, q[:, lo]], 1), np.stack([t[::-1], q[::-1, hi]], 1)]))
        else:
            poly.set_xy(np.full((1, 2), np.nan))
    median.set_data(t, q[:, 2])


# ------------------------------------------------------------------ animations
def _frame_ends(t: np.ndarray, n_frames: int) -> np.ndarray:
    """Sample counts shown by each frame: frames evenly spaced in time, the last showing every sample."""
    if t.size <= 1 or n_frames <= 1:
        return np.array([t.size])
    targets = np.linspace(t[0], t[-1], int(n_frames))
    ends = np.searchsorted(t, targets, side="right")
    ends = np.unique(np.clip(ends, 1, t.size))
    ends[-1] = t.size
    return ends


def _frame_of_trajectory(traj: Trajectory, title: str | None, dpi: int) -> tuple[EpisodeFrame, np.ndarray]:
    """An EpisodeFrame holding ``traj`` decimated to about :data:`ANIMATION_POINTS` samples, limits fixed."""
    from .render import decimation_indices

    t = np.asarray(traj.t, dtype=float)
    v = np.asarray(traj.v, dtype=float)
    N, n = traj.n_followers, traj.order
    t_end = float(t[-1]) if t.size else 0.0
    idx = decimation_indices(t, ANIMATION_POINTS, float(traj.t_f))
    frame = EpisodeFrame(traj.agents or [f"agent_{i}" for i in range(N)], n, traj.t_f, t_end, title=title,
                         capacity=idx.size + 1, dpi=dpi)  # fmt: skip
    frame.restart(np.asarray(traj.e[0]) if t.size else None)
    # v[k] acts on [t[k], t[k+1]): the last state sample shows the input still acting, closing the step
    v_at = v[np.minimum(idx, v.shape[0] - 1)] if v.shape[0] else np.full((idx.size, N), np.nan)
    frame.extend(t[idx], traj.x[idx], traj.x_leader[idx], traj.e[idx], v_at)
    frame.fit_limits()
    return frame, t[idx]


def _write_gif(render: Callable[[int], np.ndarray], ends: np.ndarray, path: pathlib.Path, fps: int) -> None:
    """Pillow GIF with one palette for all frames, taken from the last (which holds every colour): colours do
    not flicker, and each frame differs from the previous one only where the curves grew, which Pillow stores
    as a small changed rectangle."""
    from PIL import Image

    cut = Image.fromarray(render(int(ends[-1]))).quantize(colors=254, method=Image.Quantize.MEDIANCUT)
    # Median cut averages the white page with the anti-aliased pixels around it, and Pillow's mapping onto a
    # palette cannot tell colours a few levels apart: near-white entries become pure white.
    colours = np.array(cut.getpalette()[: 3 * 254], dtype=int).reshape(-1, 3)
    colours[(colours >= 248).all(axis=1)] = 255
    palette = Image.new("P", (1, 1))
    palette.putpalette(colours.ravel().tolist() + [255, 255, 255, 0, 0, 0])
    images = [Image.fromarray(render(int(e))).quantize(palette=palette, dither=Image.Dither.NONE) for e in ends]
    # a GIF stores delays in hundredths of a second
    durations = [10 * max(2, round(100 / fps))] * (len(images) - 1) + [round(1000 * HOLD_LAST_S)]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)


def _write_mp4(render: Callable[[int], np.ndarray], ends: np.ndarray, path: pathlib.Path, fps: int) -> None:
    """H.264 through ffmpeg (the binary matplotlib's FFMpegWriter uses), fed raw RGB frames as they are drawn;
    the last frame is repeated for :data:`HOLD_LAST_S` seconds."""
    first = render(int(ends[0]))
    h, w = first.shape[:2]
    cmd = [_ffmpeg() or "ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white", "-vcodec", "libx264",
           "-pix_fmt", "yuv420p", "-f", "mp4", str(path)]  # fmt: skip
    hold = max(1, round(HOLD_LAST_S * fps))
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None and proc.stderr is not None
    try:
        proc.stdin.write(first.tobytes())
        for e in list(ends[1:]) + [ends[-1]] * hold:
            proc.stdin.write(render(int(e)).tobytes())
    except BrokenPipeError:  # ffmpeg stopped: its message is read below
        pass
    finally:
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace")
        proc.wait()
    if proc.returncode != 0:
        raise OSError(f"ffmpeg could not write {path}: {' '.join(err.split()) or proc.returncode}")


def _count(name: str, value: int | None, default: int) -> int:
    if value is None:
        return default
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1 or None; got {value!r}")
    return int(value)


def animate(
    traj: Trajectory,
    path: str | pathlib.Path,
    *,
    fps: int | None = None,
    max_frames: int | None = None,
    title: str | None = None,
) -> pathlib.Path:
    """Write an animation of ``traj`` (the layout of :class:`EpisodeFrame`) to ``path``: a ``.gif`` (Pillow)
    or an ``.mp4`` (where matplotlib finds ffmpeg; see :func:`animation_formats`).

    Frames are evenly spaced in time, at most ``max_frames`` of them (default :data:`DEFAULT_MAX_FRAMES`); the
    last one, the whole episode, stays up for :data:`HOLD_LAST_S` seconds. ``fps`` defaults to
    :data:`DEFAULT_FPS`; ``title`` to a summary line. Another extension, or ``.mp4`` without ffmpeg, is a
    ValueError naming it. The file is written under a temporary name, then renamed. Returns the path.
    """
    path = check_animation_path(path)
    fps = _count("fps", fps, DEFAULT_FPS)
    max_frames = _count("max_frames", max_frames, DEFAULT_MAX_FRAMES)
    frame, td = _frame_of_trajectory(traj, title, dpi=90)
    ends = _frame_ends(td, max_frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        (_write_gif if path.suffix.lower() == ".gif" else _write_mp4)(frame.render, ends, tmp, fps)
        tmp.replace(path)
    finally:
        frame.close()
        tmp.unlink(missing_ok=True)
    return path
