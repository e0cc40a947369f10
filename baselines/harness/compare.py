"""Run scripted policies on one scenario and collect the benchmark's metrics: the main job.

:func:`run_policy` is the project's one runner (one seeded episode of a registered policy) and
:func:`run_episodes` its batched form (one episode per seed or initial state, run together through
:func:`ptc_env.rollouts`); ``compare`` and the reproduction batch further, one environment per policy
on one simulator (each run still equal to its ``run_policy``). :func:`parallel_map` spreads
independent jobs over worker processes. :func:`objective_error` is the one place that decides what a
policy is judged on: the paper's ||e^f(t)|| for leader-following protocols, the followers' disagreement
d_i = sum_j a_ij (x_j - x_i) for a leaderless one (``Policy.leaderless``: it agrees on some x*, not on
the leader), both read with the benchmark's own :func:`ptc_env.metrics.summarize`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm.auto import tqdm

import ptc_env
from ptc_env import metrics
from ptc_env.trajectory import Trajectory

from ..registry import POLICIES, fields_for, make_policy
from .io import write_csv

__all__ = [
    "run_policy",
    "run_episodes",
    "parallel_map",
    "default_workers",
    "compare",
    "CompareResult",
    "objective",
    "objective_error",
]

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


def objective(policy: str) -> str:
    """``"agreement"`` for a leaderless policy, ``"leader"`` otherwise (module docstring)."""
    return "agreement" if POLICIES[policy].leaderless else "leader"


def objective_error(traj: Trajectory, policy: str, adjacency: np.ndarray) -> Trajectory:
    """The trajectory with ``e`` replaced by the error ``policy`` is designed to null (module docstring)."""
    if objective(policy) == "agreement":
        return metrics.as_agreement(traj, adjacency)
    return traj


def _summary(name: str, traj: Trajectory, tol: float, scenario: str, config: dict[str, Any]) -> dict[str, float]:
    """The benchmark's metrics; error, settling and verdict are on the policy's own objective."""
    row = {"objective": objective(name)}
    summary = metrics.summarize(traj, tol=tol)
    if objective(name) == "agreement":
        adjacency = ptc_env.make_config(scenario, **config).graph.adjacency
        own = metrics.summarize(objective_error(traj, name, adjacency), tol=tol)
        summary.update({k: own[k] for k in ("e_tf", "settling_time", "consensus_at_tf")})
    row.update(summary)
    return row


@dataclass
class CompareResult:
    """``rows``: the metrics per ``"policy [disturbance]"``, in run order; ``trajectories``: the runs'
    trajectories when ``compare(keep_trajectories=True)``; ``files``: what was written."""

    rows: dict[str, dict[str, float]]
    trajectories: dict[str, Trajectory] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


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

    def key(self, name: str) -> str:
        return f"{name} [{self.disturbance}]"


def _compare_run(job: _CompareJob) -> list[tuple[dict[str, float], list[Path], Trajectory | None]]:
    """The runs of one job of :func:`compare`: per policy its metrics row, npz and figure (written here, in
    the worker, so that trajectories do not travel back unless they are kept). The policies share one
    simulator (``ptc_env.rollouts`` with one policy per environment) on the union of their observation
    fields; each run equals its own ``run_policy`` bit for bit."""
    config = {**job.config, "scenario": job.scenario, "disturbance": job.disturbance}
    config.setdefault("observation_fields", fields_for(list(job.names)))
    env = ptc_env.parallel_env(**config)
    policies = [make_policy(name, env) for name in job.names]
    trajs = ptc_env.rollouts(env, policies, [job.seed] * len(policies))
    out = []
    for name, traj in zip(job.names, trajs, strict=True):
        row = _summary(name, traj, job.tol, job.scenario, job.config)
        files: list[Path] = []
        if job.out is not None:
            stem = job.key(name).replace(" [", "__").rstrip("]")
            files.append(traj.save_npz(job.out / "trajectories" / f"{stem}.npz"))
            try:
                from ptc_env.render import plot_trajectory, save_figure
            except ImportError:  # matplotlib is the plots extra
                pass
            else:
                title = f"{job.key(name)} on {job.scenario}"
                files.append(save_figure(plot_trajectory(traj, title=title), job.out / "figures" / f"{stem}.png"))
        out.append((row, files, traj if job.keep else None))
    return out


def compare(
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
    **config: Any,
) -> CompareResult:
    """Every policy x disturbance on ``scenario`` with the same seed; metrics per run, files under ``out``.

    The runs are independent: they run on ``workers`` processes (default :func:`default_workers`; 1 runs
    them in this process), each writing its own trajectory npz and figure; the rows do not depend on
    ``workers``. ``keep_trajectories`` also returns every trajectory (about 35 MB each at dt = 1e-4).
    """
    names = list(POLICIES) if policies is None else list(policies)
    out = None if out is None else Path(out)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    keep = keep_trajectories
    n_workers = default_workers() if workers is None else int(workers)
    # Every disturbance's policies split into as many batches as there are workers: each batch is one
    # simulator, and the writing of files is shared out too.
    parts = max(1, min(n_workers, len(names)))
    chunks = [tuple(names[k::parts]) for k in range(parts)]
    jobs = [_CompareJob(c, d, seed, scenario, tol, dict(config), out, keep) for d in disturbances for c in chunks if c]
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
    files: list[Path] = []
    if out is not None:
        files.append(out / "summary.md")
        files[-1].write_text(metrics.format_table(rows, index_name="policy [disturbance]") + "\n")
        files.append(out / "summary.json")
        files[-1].write_text(json.dumps({"scenario": scenario, "seed": seed, "tol": tol, "rows": rows}, indent=2))
        table = []
        for k, r in rows.items():
            p, d = k.rsplit(" [", 1)
            table.append({"policy": p, "disturbance": d.rstrip("]"), **r})
        files.append(write_csv(out / "summary.csv", table))
        for _, res in ordered:
            files += res[1]
    return CompareResult(rows, trajs, files)
