"""The benchmark: scripted and learned policies on a frozen task's seeded episodes, with confidence intervals.

    ptc-env evaluate --task consensus_disturbed_v0 --policy tbg_sampled \\
        --policy benchmarks/results/runs/consensus_disturbed_v0/ppo_residual_tbg_sampled --out DIR

or ``run_benchmark("consensus_disturbed_v0", ["tbg_sampled", "runs/ppo_res"], out="DIR")``.

Every policy runs the task's episodes (``task.seeds()``: the same x(0), disturbance draws and graph), at
the task's control period, as :func:`ptc_env.rollouts` batches. A policy spec (:mod:`.specs`) is a registered
name (optionally with gains of its own: ``tbg_sampled_delay:min_horizon=50``; the reference policies ``zero``
and ``random`` included), a run folder written by ``ptc-env train``, a folder of such run folders: the
independent training seeds of one learned method, evaluated each and aggregated across runs, or a
controller of your own (``my_pkg.my_module:make_policy``, ``path/to/file.py:make_policy``, or in Python the
factory itself: :mod:`.own_policy`), one run like a scripted row, judged on the leader. A leaderless
protocol is judged on its own objective (agreement), as in ``compare``.

Per policy the table holds, with :mod:`baselines.harness.stats`' 95 % intervals for the same runs on fresh
episodes (exact binomial over every trial for a rate; a bootstrap of runs, then episodes within each run,
for a learned method, of episodes for a scripted one): success(eps) for the task's eps
(the rate), median T_s(eps_1), the IQM of ||e^f(t_f)||, the hold error, int v^2, max|v| and int u^2 (the
physical input), and the mean total variation, the fraction of inputs at the actuator bound (clipping)
and the divergence rate. Metric definitions: :mod:`ptc_env.metrics`. Files under ``out``: summary.md
(with a caption), summary.csv, summary.json, episodes.csv, curves.csv (the figure's curves),
figures/<task>.png (the median relative error over time, and accuracy against effort) and
figures/learning_<method>.png (a learned method's training-time evaluations) and, with learned rows,
validation.csv: the scripted rows on the task's validation episodes, from which the scripted row each
learned one is compared with is chosen; that paired comparison, its verdict and the learned method's time
to solve are the learned rows' last columns (:mod:`.verdicts`). Policies that would share a
label (two run folders both named ``seed0``) are told apart by their paths (:func:`distinct_labels`).

The figures and summary.md are drawn again from the files, without evaluating anything
(:func:`replot`; ``python tools/benchmark_files.py --replot DIR [DIR ...]``); the rows' statistics
are computed again from episodes.csv with :func:`reaggregate` (``--reaggregate DIR [DIR ...]``), by the
same :func:`aggregate_row` that made them, the comparisons from episodes.csv, validation.csv and the runs'
evaluations.csv. ``--validation DIR [DIR ...]`` writes validation.csv of a folder (simulating its scripted
rows on the validation episodes). ``run_benchmark(..., split="validation")`` evaluates on the validation
split instead of the reported test split.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import ptc_env
from ptc_env import metrics
from ptc_env.tasks import Task, get_task
from ptc_env.trajectory import Trajectory

from .. import limits
from .._jsonable import json_default
from ..outlock import out_lock, out_lock_if
from ..registry import POLICIES
from ..rl.run_folder import is_real
from .figures import SeriesStyle, figure_stem, legend_below, series_styles
from .io import csv_text
from .report import checked_out, have_matplotlib, json_text, write_report
from .scoring import EpisodeScorer
from .specs import (
    PolicyLike,
    check_gains,
    is_run,
    make_eval_policy,
    policy_fields,
    resolve_policy,
    spec_kind,
    spec_text,
)
from .stats import ScoreCI, aggregate
from .verdicts import SOLVED, VERDICT_RULE, compare_learned, runs_of, strongest_scripted

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "run_benchmark",
    "estimate",
    "read_summary",
    "BenchmarkResult",
    "default_policies",
    "distinct_labels",
    "plot_task",
    "task_figure",
    "plot_learning_curves",
    "learning_figure",
    "load_result",
    "replot",
    "aggregate_row",
    "reaggregate",
    "add_comparisons",
    "validation_rows",
    "write_validation",
]

#: The file of a benchmark folder that holds the figure's curves, so that it can be drawn again from files.
CURVES_FILE = "curves.csv"

#: The TBG protocols (the paper's and the sampled-data ones) that exist in this installation, in order.
TBG_PROTOCOLS = ("tbg_linear", "tbg_robust", "tbg_continuous", "tbg_sampled", "tbg_sampled_robust", "tbg_sampled_delay")


def default_policies() -> list[str]:
    """Every TBG protocol and every comparator that runs on local information (no leader state), in order,
    except those built for one broken assumption (``Policy.specialized``: rows of their tasks) and the
    reference policies (``Policy.reference``: rows only where asked for)."""
    tbg = [p for p in TBG_PROTOCOLS if p in POLICIES]
    local = [
        name
        for name, cls in POLICIES.items()
        if name not in tbg
        and not cls.specialized
        and not cls.reference
        and "leader_relative_state" not in cls.required_fields
    ]
    return tbg + local


@dataclass
class BenchmarkResult:
    """``rows``: one per policy; ``episodes``: one per (policy, run, episode); ``curves``: the median over
    episodes of ||e^f(t_k)|| / ||e^f(0)|| per policy (its first run); ``t``: their sample times."""

    task: Task
    rows: list[dict[str, Any]] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    t: np.ndarray | None = None
    files: list[Path] = field(default_factory=list)
    split: str = "test"
    validation: list[dict[str, Any]] = field(default_factory=list)

    def has_learned(self) -> bool:
        return any(r["kind"] == "learned" for r in self.rows)

    def caption(self) -> str:
        t = self.task
        c = t.config
        e1 = metrics.eps_name(t.eps[0])
        first, n = t.split_range(self.split)
        return (
            f"Task `{t.name}` ({t.description}), {self.split} split: {n} episodes, seeds {first}..{first + n - 1}, "
            f"t_f = {c['t_f']:g} s, horizon {c['horizon']:g} s, control period {c['dt']:g} s, "
            f"|v| <= {c['action_bound']:g}. success(eps): ||e^f|| <= eps ||e^f(0)|| from the first sample at or "
            f"after t_f to the horizon; T_s(eps): the first sample time after which that holds (inf: never). "
            f"Point estimates: rate for success, median for T_s({e1}), IQM (interquartile mean) otherwise; "
            f"[low, high]: 95 % interval for the same runs on fresh episodes: exact binomial (Clopper-Pearson) "
            f"for success, the episodes its trials (a learned method's runs share them: their mean success per "
            f"episode counts); otherwise a percentile bootstrap over training runs and the episodes they share "
            f"(learned, `runs` > 1) or over episodes (one run). hold = max ||e^f|| on "
            f"[t_f, horizon]; sat = fraction of inputs at the bound; times in s, efforts in (input units)^2 s."
            + (self._comparison_caption() if self.has_learned() else "")
        )

    def _comparison_caption(self) -> str:
        """The caption's sentences on the columns of learned rows (:mod:`.verdicts`)."""
        e1 = metrics.eps_name(self.task.eps[0])
        return (
            f" Learned rows: Δ = learned (runs averaged per episode) − `vs`, paired over the test episodes, mean "
            f"and 95 % percentile bootstrap interval over episodes; Δe_tf/tol = median over episodes of Δ‖e^f(t_f)‖ "
            f"/ (eps_1 ‖e^f(0)‖); P(improve) = P(learned ‖e^f(t_f)‖ < `vs`'s on the same episode), ties half, over "
            f"runs and episodes. {VERDICT_RULE} steps / wall s to {SOLVED:g}: environment steps and wall seconds "
            f"until a run's training-time evaluations first reach success({e1}) >= {SOLVED:g}, median over its "
            f"runs (not reached: fewer than half reach it)."
        )

    def markdown(self) -> str:
        e = [metrics.eps_name(x) for x in self.task.eps]
        head = ["policy", "runs", "trained on"] + [f"success({x})" for x in e] + [
            f"median T_s({e[0]})", "IQM ‖e^f(t_f)‖", "IQM hold", "IQM ∫v²", "IQM max|v|", "IQM ∫u²", "TV", "sat",
            "diverged",
        ]  # fmt: skip
        compared = self.has_learned()
        if compared:
            head += ["vs", "Δe_tf [lo, hi]", "Δe_tf/tol", "P(improve)", "Δ∫v² [lo, hi]", "verdict",
                     f"steps to {SOLVED:g}", f"wall s to {SOLVED:g}"]  # fmt: skip
        body = []
        for r in self.rows:
            cells = [r["policy"], str(r["runs"]), r["trained_on"] or "—"]
            cells += [ScoreCI(*r[f"success_{x}"]).format(".2f") for x in e]
            cells += [ScoreCI(*r[f"T_s_{e[0]}"]).format(".3g")]
            cells += [ScoreCI(*r[k]).format(".2e") for k in ("e_tf", "hold_error")]
            cells += [ScoreCI(*r[k]).format(".3g") for k in ("int_v2", "max_abs_v", "int_u2")]
            cells += [f"{r['total_variation']:.3g}", f"{r['saturation']:.3f}", f"{r['diverged']:.2f}"]
            if compared:
                cells += _comparison_cells(r)
            body.append(cells)
        return metrics.markdown_table(head, body, left=3)

    def flat_rows(self) -> list[dict[str, Any]]:
        return [_flat_row(r) for r in self.rows]

    def summary(self) -> str:
        """summary.md: the caption, then the table."""
        return self.caption() + "\n\n" + self.markdown() + "\n"

    def curves_rows(self) -> list[dict[str, float]]:
        """curves.csv: a column ``t`` and one per policy, so that the figure can be drawn again from files."""
        if self.t is None:
            return []
        return [{"t": float(t), **{p: float(c[k]) for p, c in self.curves.items()}} for k, t in enumerate(self.t)]

    def write(self, out: str | Path, figures: bool = True) -> list[Path]:
        """The benchmark folder's files under ``out`` (:func:`.report.write_report`: locked while they are
        written)."""
        texts = {
            "summary.md": self.summary(),
            "summary.csv": csv_text(self.flat_rows()),
            "summary.json": _summary_json(self),
            "episodes.csv": csv_text(self.episodes),
        }
        if self.validation:
            texts[VALIDATION_FILE] = csv_text(self.validation)
        texts[CURVES_FILE] = csv_text(self.curves_rows())
        draw = self.write_figures if figures else None
        self.files = write_report(out, texts, draw, writer="python: BenchmarkResult.write()")
        return self.files

    def write_figures(self, out: str | Path) -> list[Path]:
        """figures/<task>.png (:func:`plot_task`) and, per learned row whose runs all have evaluations.csv,
        figures/learning_<policy>.png (:func:`plot_learning_curves`), named after the row's label."""
        files = []
        fig = plot_task(self, Path(out) / "figures" / f"{self.task.name}.png")
        if fig is not None:
            files.append(fig)
        for r in self.rows:
            if r["kind"] == "learned" and all((Path(x) / "evaluations.csv").is_file() for x in r["runs_paths"]):
                path = Path(out) / "figures" / f"learning_{figure_stem(r['policy'])}.png"
                fig = plot_learning_curves(r["spec"], path, eps=self.task.eps[0], label=r["policy"])
                if fig is not None:
                    files.append(fig)
        return files


def _reached(x: Any, fmt: str) -> str:
    """A time-to-solve cell: the number, "not reached" (inf) or "—" (no evaluations.csv)."""
    if x in ("", None) or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return "not reached" if math.isinf(float(x)) else format(float(x), fmt)


def _comparison_cells(r: Mapping[str, Any]) -> list[str]:
    """A row's cells of the comparison columns (:mod:`.verdicts`); "—" for a row without them."""
    if "verdict" not in r or r["verdict"] in ("", None):
        return ["—"] * 8
    return [
        r["vs"],
        ScoreCI(*r["d_e_tf"]).format(".2e"),
        f"{r['d_e_tf_rel_tol']:+.3g}",
        f"{r['p_improve']:.2f}",
        ScoreCI(*r["d_int_v2"]).format(".3g"),
        r["verdict"],
        _reached(r[f"steps_to_{SOLVED:g}"], ".3g"),
        _reached(r[f"wall_s_to_{SOLVED:g}"], ".3g"),
    ]


def add_comparisons(result: BenchmarkResult, n_resamples: int = 2000) -> None:
    """Give every learned row of a test-split ``result`` its comparison with the strongest scripted row,
    chosen on ``result.validation`` (:mod:`.verdicts`); without validation rows the rows stay as they are."""
    scripted = {r["policy"] for r in result.rows if r["kind"] == "scripted"}
    candidates = [v for v in result.validation if v["policy"] in scripted]
    if result.split != "test" or not candidates:
        return
    eps_name = metrics.eps_name(result.task.eps[0])
    vs = strongest_scripted(candidates, eps_name)["policy"]
    for k, row in enumerate(result.rows):
        if row["kind"] == "learned":
            extra = compare_learned(row, vs, result.episodes, result.task.eps[0], eps_name, n_resamples)
            result.rows[k] = {**row, **extra}


def _flat_row(r: Mapping[str, Any]) -> dict[str, Any]:
    """A row as a CSV line holds it: an interval as three columns, the run paths joined by ``;``."""
    flat: dict[str, Any] = {}
    for k, v in r.items():
        if k == "runs_paths":
            flat[k] = ";".join(v)
        elif isinstance(v, tuple) and len(v) == 3:
            flat[k], flat[f"{k}_low"], flat[f"{k}_high"] = v
        else:
            flat[k] = v
    return flat


def _summary_json(result: BenchmarkResult) -> str:
    """summary.json's text: the task and the flat rows."""
    return json_text({"task": result.task.as_dict(), "split": result.split, "rows": result.flat_rows()})


def _run_episodes(
    task: Task, spec: PolicyLike, label: str, allow_pickle: bool, split: str = "test"
) -> tuple[list[dict], np.ndarray, np.ndarray, Any]:
    """One policy run on every episode of the task's ``split``: per-episode metrics, the median
    relative-error curve, its times, and the policy's training task (None for a scripted policy)."""
    env = task.parallel_env(observation_fields=policy_fields(spec))
    policy = make_eval_policy(spec, env, allow_pickle=allow_pickle)
    score = EpisodeScorer.of(policy, env.sim.graph.adjacency, action_bound=float(task.config["action_bound"]))
    rows: list[dict] = []
    rel: list[np.ndarray] = []
    t_ref: list[np.ndarray] = []

    def reduce(traj: Trajectory) -> None:
        judged = score.judged(traj)
        rows.append(score(traj, judged))
        norms = metrics.overall_error_norm(judged)
        curve = np.full(env.config.max_steps + 1, np.inf)
        curve[: norms.size] = norms / max(norms[0], 1e-300)
        rel.append(curve)
        if not t_ref:
            t_ref.append(np.arange(env.config.max_steps + 1) * env.config.dt)

    ptc_env.rollouts(env, policy, task.seeds(split), reduce=reduce, max_batch=25)
    trained = None
    run_cfg = getattr(policy, "run_config", None)
    if run_cfg is not None:
        trained = (run_cfg.get("task") or {}).get("name") or f"scenario {run_cfg['env']['resolved']['scenario']}"
    with np.errstate(invalid="ignore"):
        curve = np.median(np.stack(rel), axis=0)
    return rows, curve, t_ref[0], trained


def aggregate_row(
    per_run: Sequence[Sequence[Mapping[str, Any]]], eps_names: Sequence[str], n_resamples: int = 2000
) -> dict[str, Any]:
    """A table row's statistics from its runs' per-episode metrics (``per_run[run][episode]``, a mapping
    with every metric key): the one rule both :func:`run_benchmark` and :func:`reaggregate` apply, so that
    a row computed again from episodes.csv is the row that was written."""

    def scores(key: str) -> np.ndarray:
        return np.array([[m[key] for m in rows] for rows in per_run], dtype=float)

    def ci(key: str, stat: str) -> tuple[float, float, float]:
        return tuple(aggregate(scores(key), stat, n_resamples=n_resamples))  # type: ignore[return-value]

    row: dict[str, Any] = {f"success_{x}": ci(f"success_{x}", "mean") for x in eps_names}
    row[f"T_s_{eps_names[0]}"] = ci(f"T_s_{eps_names[0]}", "median")
    for key in ("e_tf", "hold_error", "int_v2", "max_abs_v", "int_u2"):
        row[key] = ci(key, "iqm")
    for key in ("total_variation", "saturation", "diverged"):
        row[key] = float(np.mean(scores(key)))
    return row


def run_benchmark(
    task: str | Task,
    policies: Sequence[PolicyLike] | None = None,
    *,
    out: str | Path | None = None,
    figures: bool = True,
    progress: bool = True,
    allow_pickle: bool = False,
    n_resamples: int = 2000,
    split: str = "test",
    compare: bool = True,
    overwrite: bool = False,
) -> BenchmarkResult:
    """Evaluate ``policies`` (default: :func:`default_policies`; specs as in the module docstring, a factory of
    your own included) on ``task``'s ``split`` (``test``: what is reported; ``validation``: for choices);
    write the files to ``out`` if given (a non-empty one only with ``overwrite``). With learned rows on the
    test split and ``compare``, the scripted rows also run the validation episodes (validation.csv), to
    choose the row each learned one is compared with (:func:`add_comparisons`)."""
    from tqdm.auto import tqdm

    task = get_task(task) if isinstance(task, str) else task
    specs = [p if callable(p) else str(p) for p in (policies or default_policies())]
    resolved = [resolve_policy(p) for p in specs]  # errors before any episode
    resolved = _distinct(resolved, specs)  # two run folders both named seed0 are two rows
    for p in specs:  # ... a wrong gain too
        check_gains(p, lambda fields: task.parallel_env(observation_fields=fields))
    spec_of = {label: spec_text(p) for (label, _), p in zip(resolved, specs, strict=True)}
    size = estimate(task, sum(len(r) for _, r in resolved), split)  # an unknown split or too many episodes fail here
    if size.episodes > limits.LARGE_EPISODES:
        limits.announce(f"{task.name}: a large benchmark", size)
    out = checked_out(out, overwrite)
    result = BenchmarkResult(task=task, split=split)
    eps_names = [metrics.eps_name(x) for x in task.eps]
    with out_lock_if(out, "python: run_benchmark()"):
        with tqdm(total=sum(len(r) for _, r in resolved), desc=task.name, unit="run", disable=not progress) as bar:
            for label, runs in resolved:
                row, per_run = _benchmark_row(result, label, runs, spec_of[label], allow_pickle, split, bar)
                result.rows.append({**row, **aggregate_row(per_run, eps_names, n_resamples)})
        if compare and split == "test" and result.has_learned():
            result.validation = validation_rows(task, result.rows, n_resamples, progress)
            add_comparisons(result, n_resamples)
        if out is not None:
            result.write(out, figures=figures)
    return result


def estimate(task: Task, runs: int, split: str = "test") -> limits.Estimate:
    """What :func:`run_benchmark` of ``runs`` policy runs on ``task``'s ``split`` costs, before any episode:
    the episodes, their control steps and the bytes held (an episode row and a relative-error curve per
    episode, one batch of trajectories). Past :data:`baselines.limits.MAX_EPISODES` episode rows or
    :data:`baselines.limits.MAX_BYTES` it raises :class:`baselines.limits.LimitError` naming the task's
    episodes."""
    _, n = task.split_range(split)
    total = n * runs
    option = f"task {task.name}: episodes ({split})"
    limits.check_at_most(total, limits.MAX_EPISODES, option, "episode rows per benchmark",
                         "each keeps a metrics row in memory", "give the task fewer episodes or evaluate fewer runs",
                         shown=f"{n} episodes x {runs} runs = {total}")  # fmt: skip
    cfg = task.parallel_env().config
    steps = cfg.max_steps
    trajectory = limits.trajectory_bytes(steps, cfg.n_followers, cfg.order)
    held = total * limits.ROW_BYTES + n * 8 * (steps + 1) + min(25, n) * trajectory
    size = limits.Estimate(total, total * steps, held, memory="rows, curves and trajectories")
    limits.check_memory(size, option, f"{n} episodes of {steps} steps", "give the task fewer or shorter episodes")
    return size


def _benchmark_row(
    result: BenchmarkResult, label: str, runs: list[PolicyLike], spec: Any, allow_pickle: bool, split: str, bar: Any
) -> tuple[dict[str, Any], list[list[dict]]]:
    """One row of :func:`run_benchmark` without its statistics, and its runs' episode metrics: every run of
    ``label`` on the episodes of ``split`` (added to ``result.episodes``, the first run's curve to
    ``result.curves``)."""
    seeds = result.task.seeds(split)
    per_run: list[list[dict]] = []
    trained_on = None
    for k, one in enumerate(runs):
        rows, curve, t, trained_on = _run_episodes(result.task, one, label, allow_pickle, split)
        per_run.append(rows)
        if k == 0:
            result.curves[label], result.t = curve, t
        run = label if spec_kind(one) == "own" else Path(one).name
        for j, m in enumerate(rows):
            result.episodes.append({"policy": label, "run": run, "episode": j, "seed": seeds[j], **m})
        bar.update()
    row = {
        "policy": label,
        "kind": spec_kind(runs[0]),
        "runs": len(runs),
        "spec": spec,
        "runs_paths": [spec_text(r) for r in runs],
        "episodes": len(seeds),
        "trained_on": trained_on,
    }
    return row, per_run


def _figure(width: float, height: float) -> Figure | None:
    """A constrained-layout Figure on the Agg canvas (no pyplot state to leak between figures), or None
    without matplotlib."""
    if not have_matplotlib(announce=True):
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_task(result: BenchmarkResult, path: Path) -> Path | None:
    """:func:`task_figure` as a PNG at ``path`` (None without matplotlib)."""
    from ptc_env.render import save_figure

    fig = task_figure(result)
    return None if fig is None else save_figure(fig, path)


def task_figure(result: BenchmarkResult) -> Figure | None:
    """Left: the median over episodes of ||e^f(t)|| / ||e^f(0)|| (semilog; a learned method's first training
    run), the eps lines and t_f marked. Right: IQM ||e^f(t_f)|| against IQM int v^2 with their 95 %
    intervals, one point per policy. Each policy in its :func:`.figures.series_styles` colour and marker in
    both panels (dashed: scripted, solid: learned), one legend under them; hollow markers, so that policies
    on the same point all show. A policy without a curve (``result.curves``) is only a point."""
    fig = _figure(13.0, 7.0)
    if fig is None:
        return None
    ax1, ax2 = fig.subplots(1, 2)
    rows = result.rows
    styles = series_styles([r["policy"] for r in rows], kinds=[0 if r["kind"] == "learned" else 1 for r in rows])
    floor = 1e-17
    for r in rows:
        st = styles[r["policy"]]
        curve = result.curves.get(r["policy"])
        if curve is not None and result.t is not None:
            gid = f"curve:{r['policy']}"
            ax1.semilogy(result.t, np.maximum(curve, floor), lw=1.4, gid=gid, **st.line(curve.size))
        e, v = r["e_tf"], r["int_v2"]
        ax2.errorbar(
            v[0],
            max(e[0], floor),
            xerr=[[v[0] - v[1]], [v[2] - v[0]]] if np.isfinite(v).all() else None,
            yerr=[[max(e[0] - e[1], 0)], [e[2] - e[0]]] if np.isfinite(e).all() else None,
            capsize=3,
            gid=f"point:{r['policy']}",
            **st.point(),
        )
    t_f = result.task.config["t_f"]
    for x in result.task.eps:
        ax1.axhline(x, color="gray", ls=":", lw=1)
        ax1.annotate(f"eps = {metrics.eps_name(x)}", xy=(0.0, x), xycoords=("axes fraction", "data"),
                     xytext=(4, 2), textcoords="offset points", va="bottom", fontsize=8, color="0.35")  # fmt: skip
    ax1.axvline(t_f, color="k", ls=":", lw=1)
    ax1.annotate(f"$t_f$ = {t_f:g} s", xy=(t_f, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -12),
                 textcoords="offset points", fontsize=8)  # fmt: skip
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("median over episodes of ‖e$^f$(t)‖ / ‖e$^f$(0)‖")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("IQM ∫Σv² dt")
    ax2.set_ylabel("IQM ‖e$^f$(t$_f$)‖ (95 % CI)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.25)
    legend_below(fig, [styles[r["policy"]].handle() for r in rows], [r["policy"] for r in rows])
    fig.suptitle(
        f"{result.task.name}: {result.task.episodes} episodes; dashed: scripted, solid: learned (on the left, a "
        "learned method's first training run)"
    )
    return fig


def _evaluations(run: Path) -> dict[str, np.ndarray]:
    """A run's evaluations.csv as columns of floats (inf where it never settled; nan where a cell is empty)."""
    from ..rl.run_folder import read_csv

    rows = read_csv(run / "evaluations.csv", "the periodic evaluations of ptc-env train", numbers=True)
    keys = rows[0].keys() if rows else []
    return {k: np.array([r[k] for r in rows]) for k in keys}


def _draw_settling(ax: Axes, steps: np.ndarray, t_s: np.ndarray, style: SeriesStyle) -> None:
    """T_s where it is finite as a curve; where it is inf (never settled), a hollow marker on the top edge."""
    finite = np.isfinite(t_s)
    ax.plot(steps, np.where(finite, t_s, np.nan), lw=1.3, **style.line(steps.size))
    never = np.isinf(t_s)
    if never.any():
        top = ax.get_xaxis_transform()  # x in steps, y in axes fractions: 1 is the top edge
        ax.plot(steps[never], np.ones(int(never.sum())), transform=top, ls="none", marker=style.marker, mfc="none",
                color=style.color, ms=6, clip_on=False, gid="never_settled")  # fmt: skip


def _finish_settling(ax: Axes, name: str, t_s: list[np.ndarray], env: dict[str, Any]) -> None:
    """The T_s panel's scale (0 to the horizon, t_f marked: success is settling by t_f) and its words: what
    the markers on the top edge mean and, where no run ever settled, that in place of an empty axis."""
    every = np.concatenate(t_s) if t_s else np.zeros(0)
    if env.get("horizon"):
        ax.set_ylim(0.0, 1.04 * float(env["horizon"]))
    if env.get("t_f"):
        ax.axhline(float(env["t_f"]), color="k", ls=":", lw=1)
        ax.annotate("$t_f$", xy=(0.0, float(env["t_f"])), xycoords=("axes fraction", "data"), xytext=(3, 3),
                    textcoords="offset points", fontsize=8)  # fmt: skip
    if not np.isfinite(every).any():
        text = f"never settled:\nT_s({name}) = inf at every evaluation of every run"
        if not np.isinf(every).any():
            text = f"no T_s({name}) in evaluations.csv"
        ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=10, color="0.3",
                gid="never_settled_text")  # fmt: skip
    if np.isinf(every).any():  # above the axes, where no curve runs
        ax.set_title("markers on the top edge: never settled (T$_s$ = inf)", fontsize=8, color="0.3", pad=9)
    ax.set_ylabel(f"median T$_s$({name}) [s]")


def plot_learning_curves(
    method_folder: str | Path, path: str | Path, eps: float = 1e-2, label: str | None = None
) -> Path | None:
    """:func:`learning_figure` as a PNG at ``path`` (None without matplotlib)."""
    from ptc_env.render import save_figure

    fig = learning_figure(method_folder, eps, label)
    return None if fig is None else save_figure(fig, path)


def learning_figure(method_folder: str | Path, eps: float = 1e-2, label: str | None = None) -> Figure | None:
    """The training-time evaluations (evaluations.csv) of ``method_folder`` (a folder of run folders, or one
    run folder) against environment steps: the mean return (± one std over the evaluation episodes),
    success(eps) and the median T_s(eps), one line per training run, labelled by its path relative to the
    method folder (so that two runs named alike in different sub-folders stay apart).

    A T_s of inf (never settled) has no height: it is a hollow marker on the panel's top edge, and a panel
    where every T_s is inf says "never settled" in words instead of being an empty axis."""
    from ..rl.run_folder import load_run_config

    fig = _figure(15.0, 5.0)
    if fig is None:
        return None
    from matplotlib.ticker import EngFormatter

    folder = Path(method_folder)
    runs = [folder] if is_run(folder) else sorted(c for c in folder.iterdir() if c.is_dir() and is_run(c))
    names = [folder.name if run == folder else run.relative_to(folder).as_posix() for run in runs]
    styles = series_styles(names)
    name = metrics.eps_name(eps)
    ax_r, ax_s, ax_t = fig.subplots(1, 3, sharex=True)
    t_s_all = []
    for run, label_k in zip(runs, names, strict=True):
        st, ev = styles[label_k], _evaluations(run)
        steps = ev.get("timesteps", np.zeros(0))
        nan = np.full(steps.shape, np.nan)
        ret, std = ev.get("mean_return", nan), ev.get("std_return", nan)
        ax_r.plot(steps, ret, lw=1.3, **st.line(steps.size))
        ax_r.fill_between(steps, ret - std, ret + std, color=st.color, alpha=0.1, lw=0)
        ax_s.plot(steps, ev.get(f"success_{name}", nan), lw=1.3, **st.line(steps.size))
        t_s_all.append(ev.get(f"median_T_s_{name}", nan))
        _draw_settling(ax_t, steps, t_s_all[-1], st)
    env = (load_run_config(runs[0]).get("env") or {}).get("resolved") or {} if runs else {}
    _finish_settling(ax_t, name, t_s_all, env)
    ax_r.set_ylabel("mean return ± std (evaluation episodes)")
    ax_s.set_ylabel(f"success({name})")
    ax_s.set_ylim(-0.05, 1.05)
    for ax in (ax_r, ax_s, ax_t):
        ax.set_xlabel("environment steps (slot-steps)")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 750k, not 750000 running into its neighbour
        ax.grid(True, alpha=0.3)
    legend_below(fig, [styles[n].handle() for n in names], names)
    fig.suptitle(f"learning curves of {label or folder.name}: the training-time evaluations on fixed seeds")
    return fig


# ------------------------------------------------------------------------------------ labels, files, replot


def distinct_labels(labels: Sequence[str], specs: Sequence[Any]) -> list[str]:
    """``labels`` (one per spec) made distinct, so that every policy has its own table row, curve and figure
    file. Labels that are unique stay. Run folders sharing a label (``method/a/seed0`` and ``method/b/seed0``,
    both ``seed0``) are labelled by their path relative to where their paths part (``a/seed0``, ``b/seed0``);
    what is still shared (one spec given twice) gets `` #2``, `` #3``, ..."""
    out = list(labels)
    for label in {x for x in out if out.count(x) > 1}:
        group = [k for k, x in enumerate(out) if x == label]
        paths = {k: Path(specs[k]).absolute() for k in group if isinstance(specs[k], str) and Path(specs[k]).exists()}
        if len(paths) > 1:
            root = Path(os.path.commonpath(list(paths.values())))
            for k, p in paths.items():
                rel = p.relative_to(root)
                if p.is_file():  # a model file: its run folder, or the run folder and its name
                    rel = rel.parent if rel.stem == "model" else rel.with_suffix("")
                if rel.as_posix() not in ("", "."):
                    out[k] = rel.as_posix()
    for k, label in enumerate(out):
        n = out[:k].count(label)
        if n:
            out[k] = f"{label} #{n + 1}"
    return out


def _distinct(resolved: list[tuple[str, list[Any]]], specs: Sequence[Any]) -> list[tuple[str, list[Any]]]:
    """:func:`resolve_policy`'s ``(label, runs)`` pairs with :func:`distinct_labels`."""
    labels = distinct_labels([label for label, _ in resolved], specs)
    return [(label, runs) for label, (_, runs) in zip(labels, resolved, strict=True)]


def _task_from_dict(d: dict[str, Any]) -> Task:
    """The task a result file records (:meth:`Task.as_dict`). Where the registered task of that name has the
    recorded configuration, it is that task's (agent models as objects, tuples as tuples) with the record's
    episodes, seed and eps (a quick run's fewer episodes); else it is rebuilt from the record."""
    keys = ("description", "episodes", "seed", "train_task", "validation_episodes", "validation_seed")
    fields = {k: d[k] for k in keys if k in d} | {"eps": tuple(d["eps"])}
    try:
        registered = get_task(d["name"])
    except (KeyError, ValueError):
        registered = None
    recorded = None if registered is None else json.dumps(registered.as_dict()["config"], default=json_default)
    if recorded is not None and json.loads(recorded) == d["config"]:
        return dataclasses.replace(registered, **fields)
    config = {k: tuple(v) if isinstance(v, list) else v for k, v in d["config"].items()}
    return Task(name=d["name"], config=config, **fields)


def _unflatten(flat: dict[str, Any]) -> dict[str, Any]:
    """A row of :meth:`BenchmarkResult.rows` from its :meth:`~BenchmarkResult.flat_rows` form."""
    row: dict[str, Any] = {}
    for k, v in flat.items():
        if k.endswith(("_low", "_high")) and k.rsplit("_", 1)[0] in row:
            continue
        if k == "runs_paths":
            row[k] = v.split(";") if v else []
        elif f"{k}_low" in flat and f"{k}_high" in flat:
            row[k] = (v, flat[f"{k}_low"], flat[f"{k}_high"])
        else:
            row[k] = v
    return row


def _csv_rows(
    path: Path, what: str, text_columns: Sequence[str] = (), columns: tuple[str, ...] = ()
) -> list[dict[str, Any]]:
    """The rows :func:`.io.csv_text` wrote: numbers back as the int or float they were (``text_columns``
    stay text), so that writing them again gives the same file; a damaged file raises RunFileError naming
    it (``what`` says what it should be)."""
    from ..rl.run_folder import read_csv

    def value(key: str, text: str) -> Any:
        if key in text_columns or text == "":
            return text
        try:
            return int(text)
        except ValueError:
            pass
        try:
            return float(text)
        except ValueError:
            return text

    return [{k: value(k, v) for k, v in r.items()} for r in read_csv(path, what, columns=columns)]


def _is_count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


#: What summary.json of a benchmark folder must hold for :func:`load_result` (and the docs pages) to read it.
SUMMARY_TYPES = {
    "task.name": (lambda v: isinstance(v, str) and bool(v), "a task name"),
    "task.config": (lambda v: isinstance(v, dict), "a mapping of env options"),
    "task.eps": (lambda v: isinstance(v, list) and bool(v) and all(map(is_real, v)), "a list of tolerances"),
    "task.episodes": (_is_count, "an integer >= 1"),
    "rows": (lambda v: isinstance(v, list) and all(isinstance(r, dict) for r in v), "a list of table rows"),
}


def read_summary(path: str | Path) -> dict[str, Any]:
    """summary.json of a benchmark folder, checked: valid JSON whose :data:`SUMMARY_TYPES` sections have
    their types; else RunFileError naming the file."""
    from ..rl.run_folder import read_json, require_types

    data = read_json(path, "a benchmark summary of ptc-env evaluate --task")
    require_types(data, path, "the benchmark summary", SUMMARY_TYPES)
    return data


def load_result(out: str | Path) -> BenchmarkResult:
    """The :class:`BenchmarkResult` a benchmark folder's files record: the task and rows of summary.json,
    the episodes of episodes.csv and, where the folder has curves.csv, the curves of the figure. Writing it
    again gives the same summary.md, summary.csv, summary.json and episodes.csv. A damaged or foreign file
    raises RunFileError naming it."""
    from ..rl.run_folder import RunFileError

    out = Path(out)
    data = read_summary(out / "summary.json")
    try:
        task = _task_from_dict(data["task"])
        rows = [_unflatten(r) for r in data["rows"]]
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise RunFileError(
            f"{out / 'summary.json'}: not a benchmark summary of ptc-env evaluate --task ({exc})"
        ) from exc
    result = BenchmarkResult(task=task, rows=rows, split=data.get("split", "test"))
    result.episodes = _csv_rows(out / "episodes.csv", "the episodes of a benchmark", text_columns=("policy", "run"),
                                columns=("policy", "run", "episode", "seed"))  # fmt: skip
    if (out / VALIDATION_FILE).is_file():
        result.validation = _csv_rows(out / VALIDATION_FILE, "the validation rows of a benchmark",
                                      text_columns=("policy", "spec", "split"))  # fmt: skip
    if (out / CURVES_FILE).is_file():
        columns = _csv_rows(out / CURVES_FILE, "the curves of a benchmark figure")
        if columns:
            try:
                result.t = np.array([float(r["t"]) for r in columns])
                result.curves = {k: np.array([float(r[k]) for r in columns]) for k in columns[0] if k != "t"}
            except (KeyError, ValueError) as exc:
                raise RunFileError(f"{out / CURVES_FILE}: not the curves of a benchmark figure ({exc})") from exc
    return result


#: How closely a policy run again must reproduce episodes.csv. Each episode's e0 depends on its seed alone:
#: it must match, or these are other episodes. The median over the episodes of e_tf (the figure's own
#: quantity) says whether it is the same policy; it is a warning only, because other rounding (another
#: machine, a reordered simulator step) is amplified by a closed loop that chatters or grows, whose median
#: error then moves by percents while the episodes and the policy are the same.
RERUN_E0_RTOL, RERUN_MEDIAN_RTOL, RERUN_ATOL = 1e-9, 1e-2, 1e-12


def _same_episodes(label: str, found: list[dict], recorded: list[dict]) -> None:
    """Raise unless ``found`` (episodes run again) are episodes.csv's ``recorded`` ones; warn where their
    median e_tf differs by more than :data:`RERUN_MEDIAN_RTOL`."""
    import warnings

    if len(found) != len(recorded):
        raise ValueError(f"{label}: {len(found)} episodes run again, {len(recorded)} in episodes.csv")

    def column(rows: list[dict], key: str) -> np.ndarray:
        return np.array([r[key] for r in rows], dtype=float)

    e0, e0_rec = column(found, "e0"), column(recorded, "e0")
    if not np.allclose(e0, e0_rec, rtol=RERUN_E0_RTOL, atol=RERUN_ATOL):
        j = int(np.argmax(~np.isclose(e0, e0_rec, rtol=RERUN_E0_RTOL, atol=RERUN_ATOL)))
        raise ValueError(f"{label}: episode {j} run again starts at e0 = {e0[j]!r}, episodes.csv {e0_rec[j]!r}")
    with np.errstate(invalid="ignore"):
        a, b = float(np.median(column(found, "e_tf"))), float(np.median(column(recorded, "e_tf")))
    if not np.isclose(a, b, rtol=RERUN_MEDIAN_RTOL, atol=RERUN_ATOL, equal_nan=True):
        warnings.warn(
            f"{label}: run again, the median e_tf is {a:.4g}, episodes.csv's {b:.4g} ({abs(a - b) / abs(b):.1%} "
            "apart): the figure's curve is of the same episodes, the table's numbers of an earlier run",
            stacklevel=3,
        )


def _fill_curves(result: BenchmarkResult, allow_pickle: bool = False, progress: bool = True) -> None:
    """The figure's curve of every row that has none: its first run on the task's episodes again, checked
    against that run's rows of episodes.csv (:func:`_same_episodes`: the curve is of the table's episodes).
    A row whose policy cannot be rebuilt here (a factory given in Python) stays without one."""
    import warnings

    for r in result.rows:
        if r["policy"] in result.curves:
            continue
        if progress:
            print(f"{result.task.name}: {r['policy']}: its first run again, for the figure's curve")
        try:
            found, curve, t, _ = _run_episodes(result.task, r["runs_paths"][0], r["policy"], allow_pickle)
        except (ValueError, ImportError) as exc:
            warnings.warn(f"{r['policy']}: no curve ({exc})", stacklevel=2)
            continue
        _same_episodes(r["policy"], found, [e for e in result.episodes if e["policy"] == r["policy"]][: len(found)])
        result.curves[r["policy"]], result.t = curve, t


def replot(out: str | Path, *, allow_pickle: bool = False, progress: bool = True) -> BenchmarkResult:
    """Draw a benchmark folder's figures and write its summary.md again from its files (:func:`load_result`),
    without evaluating the policies: a folder written before curves.csv existed runs each row's first run
    once for its curve (:func:`_fill_curves`) and keeps it in curves.csv. summary.csv, summary.json and
    episodes.csv are left as they are."""
    out = Path(out)
    with out_lock(out, "python: replot()"):
        result = load_result(out)
        _fill_curves(result, allow_pickle, progress)
        texts = {"summary.md": result.summary(), CURVES_FILE: csv_text(result.curves_rows())}
        result.files = write_report(out, texts, result.write_figures, writer="python: replot()")
    return result


def reaggregate(out: str | Path, *, n_resamples: int = 2000) -> BenchmarkResult:
    """Compute every row's statistics of a benchmark folder again from its episodes.csv (:func:`aggregate_row`)
    and write summary.md, summary.csv and summary.json; the rows' other fields (kind, runs, spec, runs_paths,
    trained_on, ...) are summary.json's. Evaluates nothing: the way a change of the statistics reaches
    shipped results. ``n_resamples`` must be the benchmark's for the bootstrap ends to be the same."""
    out = Path(out)
    with out_lock(out, "python: reaggregate()"):
        result = load_result(out)
        eps_names = [metrics.eps_name(x) for x in result.task.eps]
        for k, row in enumerate(result.rows):
            per_run = runs_of(result.episodes, row["policy"])
            if len(per_run) != row["runs"]:
                raise ValueError(
                    f"{out}: {row['policy']}: {len(per_run)} runs in episodes.csv, summary.json {row['runs']}"
                )
            result.rows[k] = {**row, **aggregate_row(per_run, eps_names, n_resamples)}
        add_comparisons(result, n_resamples)
        texts = {"summary.md": result.summary(), "summary.csv": csv_text(result.flat_rows()),
                 "summary.json": _summary_json(result)}  # fmt: skip
        result.files = write_report(out, texts, writer="python: reaggregate()")
    return result


#: The file of a benchmark folder that holds its scripted rows' statistics on the validation split.
VALIDATION_FILE = "validation.csv"


def write_validation(out: str | Path, *, n_resamples: int = 2000, progress: bool = True) -> Path:
    """validation.csv of a benchmark folder: each scripted row of its summary.json run on the task's
    validation episodes, one line of :func:`aggregate_row`'s statistics per row. The strongest scripted
    row a learned one is compared with is chosen from this file (:func:`.verdicts.strongest_scripted`),
    so that the choice is not fitted to the test episodes the comparison then reports."""
    out = Path(out)
    with out_lock(out, "python: write_validation()"):
        result = load_result(out)
        path = out / VALIDATION_FILE
        path.write_text(csv_text(validation_rows(result.task, result.rows, n_resamples, progress)))
    return path


def validation_rows(
    task: Task, rows: Sequence[Mapping[str, Any]], n_resamples: int = 2000, progress: bool = True
) -> list[dict[str, Any]]:
    """validation.csv's lines: each scripted one of ``rows`` on ``task``'s validation episodes, with
    :func:`aggregate_row`'s statistics (flat: an interval as three columns)."""
    first, n = task.split_range("validation")
    eps_names = [metrics.eps_name(x) for x in task.eps]
    lines = []
    for r in rows:
        if r["kind"] != "scripted":
            continue
        if progress:
            print(f"{task.name}: {r['policy']} on the validation split", flush=True)
        found, _, _, _ = _run_episodes(task, r["runs_paths"][0], r["policy"], False, "validation")
        stats = aggregate_row([found], eps_names, n_resamples)
        lines.append(_flat_row({"policy": r["policy"], "spec": r["spec"], "split": "validation",
                                "first_seed": first, "episodes": n, **stats}))  # fmt: skip
    return lines
