"""Run scripted policies on one scenario and collect the benchmark's metrics: the main job.

:func:`run_policy` is the project's one runner (one seeded episode of a registered policy) and
:func:`run_episodes` its batched form (one episode per seed or initial state, run together through
:func:`ptc_env.rollouts`); ``compare`` and the reproduction batch further, one environment per policy
on one simulator (each run still equal to its ``run_policy``). :func:`parallel_map` spreads
independent jobs over worker processes. Each run is scored on its policy's own objective by
:class:`.scoring.EpisodeScorer`: the paper's ||e^f(t)|| for leader-following protocols, the followers'
disagreement for a leaderless one.

Files of :func:`compare` under ``out``: ``summary.md`` (a caption saying the numerics, what the rows and
columns are, then the table, booleans as yes/no), ``summary.csv`` and ``summary.json`` (the same
numbers, booleans as 1/0) and ``figures/overlay__<disturbance>.png`` (every protocol of one disturbance
on one figure: :func:`overlay_figure`); ``per_run_figures=True`` adds ``figures/<policy>__<disturbance>.png``
(:func:`ptc_env.render.plot_trajectory` of each run), and ``save_trajectories=True`` every run's whole
record, ``trajectories/<policy>__<disturbance>.npz`` (opt-in: at the paper's step they are most of the
run's output and of its time).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from tqdm.auto import tqdm

import ptc_env
from ptc_env import metrics
from ptc_env.trajectory import Trajectory

from ..limits import Estimate, check_memory, trajectory_bytes
from ..outlock import out_lock_if
from ..registry import POLICIES, fields_for, make_policy
from .figures import OverlayCurve, format_number, overlay_curve, plot_overlay
from .io import csv_text
from .report import checked_out, have_matplotlib, json_text, save_figures, write_report
from .scoring import EpisodeScorer

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "BOOLEAN_COLUMNS",
    "run_policy",
    "run_episodes",
    "parallel_map",
    "default_workers",
    "compare",
    "CompareResult",
    "overlay_figure",
    "yes_no",
    "describe_disturbance",
    "describe_numerics",
]

#: The metrics that are verdicts (1.0 / 0.0 in :func:`ptc_env.metrics.summarize`): yes / no in tables; so is
#: every ``success_<eps>`` column.
BOOLEAN_COLUMNS = ("consensus_at_tf", "diverged")

J = TypeVar("J")
R = TypeVar("R")


def run_policy(name: str, *, seed: int = 0, gains: dict[str, Any] | None = None, **config: Any) -> Trajectory:
    """One seeded episode of policy ``name`` on an env built from ``config`` (opt-in fields added as needed)."""
    return run_episodes(name, [seed], gains=gains, **config)[0]


def run_episodes(
    name: str,
    seeds: Sequence[int],
    *,
    initial_states: Sequence[np.ndarray | None] | None = None,
    gains: dict[str, Any] | None = None,
    reduce: Callable[[Trajectory], R] | None = None,
    max_batch: int | None = None,
    **config: Any,
) -> list[Trajectory] | list[R]:
    """Episode k of policy ``name``: ``run_policy(name, seed=seeds[k], **config)``, with x(0) =
    ``initial_states[k]`` where given; all of them in one :func:`ptc_env.rollouts` batch (``reduce`` and
    ``max_batch`` as there). Element k equals the single run bit for bit (a scripted policy's rows are
    independent)."""
    config.setdefault("observation_fields", fields_for([name]))
    env = ptc_env.parallel_env(**config)
    policy = make_policy(name, env, **(gains or {}))
    options = None
    if initial_states is not None:
        options = [None if x is None else {"initial_state": np.asarray(x, dtype=float)} for x in initial_states]
    return ptc_env.rollouts(env, policy, list(seeds), options=options, reduce=reduce, max_batch=max_batch)


def default_workers() -> int:
    """Two worker processes where there are two cores or more, else one."""
    return max(1, min(2, os.cpu_count() or 1))


def parallel_map(fn: Callable[[J], R], jobs: Iterable[J], workers: int | None = None) -> Iterator[tuple[int, R]]:
    """``(index, fn(job))`` for every job, in completion order: in this process when ``workers`` is 1 (or
    there is one job), else on a pool of ``workers`` processes (default :func:`default_workers`). ``fn``
    and the jobs must be picklable; jobs are submitted in the given order (put the longest first)."""
    jobs = list(jobs)
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1; got {workers}")
    if workers == 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            yield i, fn(job)
        return
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def yes_no(
    rows: dict[str, dict[str, Any]], columns: Sequence[str] = BOOLEAN_COLUMNS, prefixes: Sequence[str] = ("success_",)
) -> dict[str, dict[str, Any]]:
    """A copy of ``rows`` with the verdicts - ``columns`` and the columns starting with one of ``prefixes`` -
    as ``"yes"`` / ``"no"`` (nan and missing stay as they are)."""
    out = {}
    for key, row in rows.items():
        row = dict(row)
        for c, value in row.items():
            verdict = c in columns or any(c.startswith(p) for p in prefixes)
            if verdict and isinstance(value, (bool, int, float, np.bool_, np.number)) and value == value:
                row[c] = "yes" if value else "no"
        out[key] = row
    return out


def describe_disturbance(disturbance: Any) -> str:
    """One line saying what a disturbance (a :class:`ptc_env.disturbances.Disturbance`) does."""
    import dataclasses

    name = getattr(disturbance, "name", type(disturbance).__name__)
    if name == "none":
        return "no disturbance"
    if name == "paper":
        d = disturbance
        return (
            f"the paper's matched disturbance ρ_i(t) = α_i (1 + sin {d.omega:g}t), α_i ~ U({d.alpha_low:g}, "
            f"{d.alpha_high:g}) drawn per follower from the seed (Section 5.1)"
        )
    doc = (type(disturbance).__doc__ or "").strip().split("\n\n")[0]
    doc = " ".join(doc.split()).rstrip(".").replace("``", "`")
    params = ""
    if dataclasses.is_dataclass(disturbance):
        params = ", ".join(f"{f.name} = {getattr(disturbance, f.name)!r}" for f in dataclasses.fields(disturbance))
    return f"{doc}" + (f" ({params})" if params else "")


_INTEGRATORS = {"euler": "forward Euler", "rk4": "classical Runge-Kutta (RK4)", "exact": "exact zero-order hold"}


def describe_numerics(cfg: Any) -> str:
    """One sentence of an :class:`ptc_env.EnvConfig`'s numerics: integrator, dt, t_f, record, buffer."""
    steps = cfg.max_steps
    sub = f", {cfg.substeps} physics substeps per control step" if cfg.substeps != 1 else ""
    if cfg.comm_delay == 0:
        buffer = "instantaneous communication (comm_delay = 0)"
    elif cfg.comm_delay == 1:
        buffer = "the paper's one-step buffer of the neighbours' inputs (comm_delay = 1)"
    else:
        buffer = f"the neighbours' inputs delayed {cfg.comm_delay} steps (comm_delay = {cfg.comm_delay})"
    return (
        f"{_INTEGRATORS.get(cfg.integrator, cfg.integrator)} (integrator = {cfg.integrator}{sub}), control step "
        f"dt = {format_number(cfg.dt)} s, prescribed time t_f = {cfg.t_f:g} s, record 0 to {steps * cfg.dt:g} s "
        f"({steps:,} steps), {buffer}"
    )


def _caption(scenario: str, config: dict[str, Any], disturbances: Sequence[str], seed: int, tol: float) -> str:
    """The Markdown caption of compare's summary.md: numerics, rows, units, columns."""
    cfg = ptc_env.make_config(scenario, **config)
    dists = "; ".join(
        f"`[{d}]`: {describe_disturbance(ptc_env.make_config(scenario, **{**config, 'disturbance': d}).disturbance)}"
        for d in disturbances
    )
    tol_s = format_number(tol)
    eps = ", ".join(f"`T_s_{metrics.eps_name(e)}`" for e in getattr(metrics, "BENCHMARK_EPS", ()))
    return "\n".join(
        [
            f"**Every scripted protocol on {scenario}** ({cfg.n_followers} followers of order {cfg.order}, graph "
            f"{cfg.graph.name}): one episode per protocol and disturbance, all from the same initial state and "
            f"disturbance draw (seed {seed}).",
            "",
            f"- **Numerics**: {describe_numerics(cfg)}.",
            f"- **Rows** `policy [disturbance]`, the disturbance the run had: {dists}.",
            "- **Units**: time in seconds; states, errors and inputs in the model's own units (the paper gives "
            "none). v_i is the auxiliary input: the env applies u_i = (−f_i + v_i) / g_i.",
            "- `objective`: the error the row is judged on. `leader`: ‖e^f(t)‖, the stacked consensus error to the "
            "leader (the paper's eq. follower_error); `agreement`: ‖d(t)‖, the followers' disagreement "
            "d_i = Σ_j a_ij (x_j − x_i), for a leaderless protocol (it agrees on some x*, not on the leader).",
            "- `e_tf`: that error at t = t_f; `e0`: at t = 0. `settling_time` [s]: the first sample time from which "
            f"that error stays below the tolerance {tol_s} to the end of the record (inf: it does not).",
            f"- `T_s_<eps>` [s] ({eps}): the first sample time from which that error stays at or below eps times its "
            "value at t = 0 (relative, so one eps means the same for every x(0) and graph size); "
            "`success_<eps>`: yes if T_s_<eps> is at or before t_f. `hold_error`: the largest error from t_f to "
            "the end of the record.",
            "- `max_abs_v`: max over followers and steps of |v_i|. `int_v2`: Σ_i ∫ v_i² dt. `int_abs_v`: "
            "Σ_i ∫ |v_i| dt. `total_variation`: Σ_i Σ_k |v_i(t_k+1) − v_i(t_k)| (chattering). `max_abs_u`, `int_u2`, "
            "`total_variation_u`: the same of the physical input u_i.",
            "- `return`: the env's reward summed over steps and followers (on the leader error ‖e^f‖ for every "
            "protocol, the leaderless one included).",
            f"- `consensus_at_tf`: yes if that error is below the tolerance {tol_s} at t_f and at every later "
            f"sample. `diverged`: yes if the state left |x| ≤ {format_number(cfg.divergence_bound)} or became "
            "non-finite.",
            "- **Figures**: `figures/overlay__<disturbance>.png`, every protocol on one figure: its error on its own "
            "objective (log axis) with the tolerance and the TBG reference, and max_i |v_i(t)|.",
        ]
    )


@dataclass
class CompareResult:
    """``rows``: the metrics per ``"policy [disturbance]"``, in run order; ``trajectories``: the runs'
    trajectories when ``compare(keep_trajectories=True)``; ``files``: what was written; ``curves``: what
    the overlay figures draw of each run (:func:`overlay_figure`); ``caption``: summary.md's caption."""

    rows: dict[str, dict[str, float]]
    trajectories: dict[str, Trajectory] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    curves: dict[str, OverlayCurve] = field(default_factory=dict)
    scenario: str = "paper_g2"
    tol: float = 1e-4
    caption: str = ""
    numerics: str = ""

    def table(self) -> str:
        """The Markdown table of :attr:`rows`, verdicts as yes / no."""
        return metrics.format_table(yes_no(self.rows), index_name="policy [disturbance]")

    def markdown(self) -> str:
        """summary.md: the caption, then :meth:`table`."""
        return (self.caption + "\n\n" if self.caption else "") + self.table() + "\n"


def overlay_figure(result: CompareResult, disturbance: str) -> Figure:
    """Every protocol's run under ``disturbance`` on one figure (:func:`.figures.plot_overlay`): each on its
    own objective (the leaderless one on its disagreement), the tolerance, the TBG reference, t_f, and
    max_i |v_i(t)|. Needs ``result.curves`` (filled when ``compare`` draws figures or keeps trajectories)."""
    curves = [c for key, c in result.curves.items() if key.rsplit(" [", 1)[1] == f"{disturbance}]"]
    if not curves:
        raise ValueError(f"no runs with disturbance {disturbance!r} in this result (curves: {sorted(result.curves)})")
    title = f"every protocol on {result.scenario}, disturbance {disturbance}: the error on its own objective, the input"
    if result.numerics:
        title += f"\n{result.numerics}"
    return plot_overlay(curves, tol=result.tol, title=title, error_label="‖e$^f$(t)‖, or ‖d(t)‖ (leaderless)")


@dataclass(frozen=True)
class _CompareJob:
    """Policies ``names`` on one disturbance: one batch, one environment per policy, the same seed."""

    names: tuple[str, ...]
    disturbance: str
    seed: int
    scenario: str
    tol: float
    config: dict[str, Any]
    out: Path | None
    keep: bool
    curves: bool = False
    per_run_figures: bool = False
    save: bool = False

    def key(self, name: str) -> str:
        return f"{name} [{self.disturbance}]"


def _compare_run(job: _CompareJob) -> list[tuple[dict[str, float], list[Path], Trajectory | None, OverlayCurve | None]]:
    """The runs of one job of :func:`compare`: per policy its metrics row, overlay curve and, if asked, npz
    and figure (written here, in the worker, so that trajectories do not travel back unless they are kept).
    The policies share one simulator (``ptc_env.rollouts`` with one policy per environment) on the union
    of their observation fields; each run equals its own ``run_policy`` bit for bit."""
    config = {**job.config, "scenario": job.scenario, "disturbance": job.disturbance}
    config.setdefault("observation_fields", fields_for(list(job.names)))
    env = ptc_env.parallel_env(**config)
    policies = [make_policy(name, env) for name in job.names]
    trajs = ptc_env.rollouts(env, policies, [job.seed] * len(policies))
    adjacency = env.config.graph.adjacency
    out = []
    for name, traj in zip(job.names, trajs, strict=True):
        scorer = EpisodeScorer.of(name, adjacency, tol=job.tol)
        judged = scorer.judged(traj)
        row = {"objective": scorer.objective, **scorer(traj, judged)}
        files: list[Path] = []
        curve = None
        if job.curves:
            curve = overlay_curve(traj, name, judged=judged, objective=scorer.objective)
        if job.out is not None:
            stem = job.key(name).replace(" [", "__").rstrip("]")
            if job.save:
                files.append(traj.save_npz(job.out / "trajectories" / f"{stem}.npz"))
            if job.per_run_figures:
                try:
                    from ptc_env.render import plot_trajectory, save_figure
                except ImportError:  # matplotlib is the plots extra
                    pass
                else:
                    title = f"{job.key(name)} on {job.scenario}"
                    fig = plot_trajectory(traj, title=title)
                    files.append(save_figure(fig, job.out / "figures" / f"{stem}.png"))
        out.append((row, files, traj if job.keep else None, curve))
    return out


def compare(  # one keyword per option of ptc-env compare (and the env's own, in config)
    policies: Sequence[str] | None = None,
    *,
    scenario: str = "paper_g2",
    disturbances: Sequence[str] = ("none", "paper"),
    seed: int = 0,
    tol: float = 1e-4,
    out: Path | None = None,
    progress: bool = True,
    workers: int | None = None,
    keep_trajectories: bool = False,
    save_trajectories: bool = False,
    figures: bool = True,
    per_run_figures: bool = False,
    overwrite: bool = False,
    **config: Any,
) -> CompareResult:
    """Every policy x disturbance on ``scenario`` with the same seed; metrics per run, files under ``out``.

    The runs are independent: they run on ``workers`` processes (default :func:`default_workers`; 1 runs
    them in this process), each writing its own files; the rows do not depend on ``workers``.
    With ``out``, ``summary.{md,csv,json}`` and, when ``figures`` (and matplotlib is installed), one
    overlay figure per disturbance, ``figures/overlay__<disturbance>.png`` (:func:`overlay_figure`);
    ``per_run_figures`` also draws each run on its own (``figures/<policy>__<disturbance>.png``), and
    ``save_trajectories`` writes each run's record (``trajectories/<policy>__<disturbance>.npz``).
    ``keep_trajectories`` also returns every trajectory (in memory: 8 (2 N n + n + 1 + 4 N) bytes a step).
    A non-empty ``out`` is refused before anything runs unless ``overwrite`` (:func:`.report.checked_out`);
    ``out`` is locked while the runs simulate and write (:func:`baselines.outlock.out_lock_if`: another
    writer of that folder is refused); a comparison whose trajectories would exceed
    :data:`baselines.limits.MAX_BYTES` is refused before it runs (:func:`check_compare_size`).
    """
    if policies is None:  # neither the protocols built for one broken assumption nor the reference policies
        names = [n for n, cls in POLICIES.items() if not cls.specialized and not cls.reference]
    else:
        names = list(policies)
    out = None if out is None else Path(out)
    keep = keep_trajectories
    draw = out is not None and figures and have_matplotlib()
    want_curves = draw or keep
    n_workers = default_workers() if workers is None else int(workers)
    cfg = ptc_env.make_config(scenario, **config)
    check_compare_size(len(names), len(disturbances), cfg, keep)
    out = checked_out(out, overwrite)
    # Every disturbance's policies split into as many batches as there are workers: each batch is one
    # simulator, and the writing of files is shared out too.
    parts = max(1, min(n_workers, len(names)))
    chunks = [tuple(names[k::parts]) for k in range(parts)]
    jobs = [
        _CompareJob(
            c, d, seed, scenario, tol, dict(config), out, keep, want_curves, per_run_figures and draw, save_trajectories
        )
        for d in disturbances
        for c in chunks
        if c
    ]
    with out_lock_if(out, "python: compare()"):
        results: list[Any] = [None] * len(jobs)
        with tqdm(total=len(names) * len(disturbances), desc=f"compare on {scenario}", disable=not progress) as bar:
            for i, res in parallel_map(_compare_run, jobs, workers):
                results[i] = dict(zip(jobs[i].names, res, strict=True))
                bar.update(len(res))
        ordered = [
            (job.key(p), results[jobs.index(job)][p])
            for d in disturbances
            for p in names
            for job in jobs
            if job.disturbance == d and p in job.names
        ]
        rows = {key: res[0] for key, res in ordered}
        trajs = {key: res[2] for key, res in ordered if res[2] is not None}
        curves = {key: res[3] for key, res in ordered if res[3] is not None}
        numerics = (
            f"{_INTEGRATORS.get(cfg.integrator, cfg.integrator)}, dt = {format_number(cfg.dt)} s, t_f = "
            f"{cfg.t_f:g} s, seed {seed}, tolerance {format_number(tol)}"
        )
        caption = _caption(scenario, config, disturbances, seed, tol)
        result = CompareResult(rows, trajs, [], curves, scenario, tol, caption, numerics)
        if out is not None:
            _write_compare(result, out, seed, disturbances, [res[1] for _, res in ordered], draw)
    return result


def check_compare_size(n_policies: int, n_disturbances: int, cfg: Any, keep: bool) -> Estimate:
    """The size of a comparison (:class:`baselines.limits.Estimate`: its runs, their control steps and the
    trajectories held at once: one per policy while a disturbance's runs simulate, plus every run's when
    they are kept), refused past :data:`baselines.limits.MAX_BYTES` naming what sets the length."""
    runs = n_policies * n_disturbances
    held = n_policies + (runs if keep else 0)
    size = Estimate(runs, runs * cfg.max_steps, held * trajectory_bytes(cfg.max_steps, cfg.n_followers, cfg.order),
                    memory="trajectories")  # fmt: skip
    check_memory(
        size,
        "the episode length (dt, t_f, horizon)",
        f"{n_policies} policies x {n_disturbances} disturbances of {cfg.max_steps} steps (N = {cfg.n_followers})"
        + (", kept," if keep else ""),
        "raise dt, shorten the horizon, or compare fewer policies at a time",
    )
    return size


def _write_compare(
    result: CompareResult, out: Path, seed: int, disturbances: Sequence[str], run_files: list[list[Path]], draw: bool
) -> None:
    """summary.{md,json,csv} and the overlay figures of ``result`` under ``out`` (:func:`.report.write_report`);
    ``run_files``: the files the runs wrote themselves."""
    summary = {"scenario": result.scenario, "seed": seed, "tol": result.tol, "caption": result.caption,
               "rows": result.rows}  # fmt: skip
    table = []
    for k, r in result.rows.items():
        p, d = k.rsplit(" [", 1)
        table.append({"policy": p, "disturbance": d.rstrip("]"), **r})
    texts = {"summary.md": result.markdown(), "summary.json": json_text(summary), "summary.csv": csv_text(table)}

    def overlays(folder: Path) -> list[Path]:
        return save_figures(folder / "figures", ((f"overlay__{d}", overlay_figure(result, d)) for d in disturbances))

    result.files += write_report(out, texts, overlays if draw else None, writer="python: compare()")
    for f in run_files:
        result.files += f
