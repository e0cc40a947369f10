"""Run specifications, a cached runner with one progress bar, and the per-run metrics of the reproduction.

Why a cache: the summary table (f) contains the runs of the trajectory experiments (a) and (b); a run is
identified by its policy, scenario, overrides, gains and seed, so it is simulated once. Trajectories
(35 MB each at dt = 1e-4) are kept only when an experiment asks for them (figures), metrics always.

:meth:`Runner.prefetch` simulates a whole plan up front: runs that differ only by seed or by a fixed
policy, gains, seed or a fixed initial state form one group, one :func:`ptc_env.rollouts` batch; independent
groups run on worker processes, which return the rows (and only the trajectories asked for). A row does
not depend on the grouping or on the number of workers.

Objective of a run: :func:`baselines.harness.scoring.objective_error`. The leader-following protocols
are judged on the paper's ||e^f(t)|| (eq. follower_error). The specified-time comparator (Zhao et al.
family) is leaderless: it agrees on x* = e^{A t_f} (weighted average of x(0)), not on the leader, so it
is judged on the leaderless disagreement d_i = sum_j a_ij (x_j - x_i) instead (``objective =
"agreement"``). Both are evaluated with the benchmark's own definitions (:func:`ptc_env.metrics.summarize`
on the trajectory with ``e`` replaced by ``d``), so settling time and "consensus at t_f" mean the same
thing for every protocol.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import ptc_env
from ptc_env import metrics
from ptc_env.config import make_config
from ptc_env.trajectory import Trajectory

from .._jsonable import json_default
from ..policy import Policy
from ..registry import fields_for, make_policy
from .compare import parallel_map
from .scoring import EpisodeScorer, objective

__all__ = ["Run", "Runner", "run_metrics"]


@dataclass(frozen=True, eq=False)
class Run:
    """One seeded episode: ``run_policy(policy, seed=seed, gains=gains, scenario=scenario, **overrides)``.

    ``tol`` is the success criterion on the objective error at t_f; ``tags`` are extra CSV columns
    (e.g. the swept value) that do not identify the run.
    """

    policy: str
    scenario: str
    overrides: dict[str, Any] = field(default_factory=dict)
    gains: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    tol: float = 1e-4
    tags: dict[str, Any] = field(default_factory=dict)

    def key(self) -> str:
        return json.dumps(
            [self.policy, self.scenario, self.overrides, self.gains, self.seed, self.tol],
            sort_keys=True,
            default=json_default,
        )

    def config(self) -> dict[str, Any]:
        return {"scenario": self.scenario, **self.overrides}

    def fixed_initial_state(self) -> bool:
        """Whether x(0) is given as an array (then the run can share a batch with runs that differ only there)."""
        x0 = self.overrides.get("initial_state")
        return x0 is not None and not isinstance(x0, str)

    def group_key(self) -> str:
        """Runs with the same group key differ only by policy, gains, seed or fixed initial state (and
        ``tol``, ``tags``): they share one simulator, one environment each."""
        overrides = dict(self.overrides)
        if self.fixed_initial_state():
            overrides["initial_state"] = "fixed"
        return json.dumps([self.scenario, overrides], sort_keys=True, default=json_default)


def run_metrics(traj: Trajectory, run: Run, adjacency: np.ndarray) -> dict[str, Any]:
    """One CSV row: identification and numerics, the benchmark's metrics (:class:`.scoring.EpisodeScorer` on the
    leader) and the rows of the objective the policy is judged on, at the run's tolerance and at 1e-2."""
    cfg = make_config(**run.config())
    base = EpisodeScorer()(traj)
    v = np.asarray(traj.v, dtype=float)
    scorer = EpisodeScorer.of(run.policy, adjacency, tol=run.tol)
    obj = scorer.judged(traj)
    own = scorer(traj, obj)
    own_loose = dataclasses.replace(scorer, tol=1e-2)(traj, obj)
    d_norm = metrics.overall_error_norm(metrics.as_agreement(traj, adjacency))
    try:
        k_f = metrics.index_at(traj, traj.t_f)
        mean_tf = np.asarray(traj.x[k_f], dtype=float).mean(axis=0)
        d_tf = float(d_norm[k_f])
    except ValueError:  # diverged before t_f
        mean_tf, d_tf = np.full(traj.order, np.nan), float("nan")
    row: dict[str, Any] = {
        "policy": run.policy,
        "scenario": run.scenario,
        "graph": cfg.graph.name,
        "disturbance": str(run.overrides.get("disturbance", "none")),
        "N": cfg.n_followers,
        "order": cfg.order,
        "t_f": cfg.t_f,
        "dt": cfg.dt,
        "integrator": cfg.integrator,
        "comm_delay": cfg.comm_delay,
        "comm_dropout": cfg.comm_dropout,
        "seed": run.seed,
        "gains": json.dumps(run.gains, sort_keys=True, default=json_default) if run.gains else "default",
        **run.tags,
        "objective": objective(run.policy),
        "e_tf": base["e_tf"],
        "objective_err_tf": own["e_tf"],
        "disagreement_tf": d_tf,
        "settling_time": own["settling_time"],
        "settling_time_1e-2": own_loose["settling_time"],
        "max_abs_v": base["max_abs_v"],
        "int_v2": base["int_v2"],
        "total_variation": base["total_variation"],
        "abs_v0": float(np.max(np.abs(v[0]))) if v.shape[0] else float("nan"),
        "max_abs_dv": float(np.max(np.abs(np.diff(v, axis=0)))) if v.shape[0] > 1 else float("nan"),
        "tol": run.tol,
        "consensus_at_tf": own["consensus_at_tf"],
        "diverged": base["diverged"],
    }
    for j, m in enumerate(mean_tf):
        row[f"mean_x{j + 1}_tf"] = float(m)
    return row


def _own(traj: Trajectory) -> Trajectory:
    """A copy that owns its arrays (a batch's trajectories are views of the batch's arrays)."""
    names = ("t", "x", "x_leader", "e", "v", "rho", "rewards")
    return dataclasses.replace(traj, **{k: np.array(getattr(traj, k)) for k in names})


#: ``post(run, row, traj) -> (extra columns, files)``: what an experiment does with a run's trajectory
#: (figures, time series), done where the run was simulated so that the trajectory need not travel.
Post = Callable[[Run, dict[str, Any], Trajectory], tuple[dict[str, Any], list[Path]]]


@dataclass
class _Done:
    row: dict[str, Any]
    traj: Trajectory | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


def _run_group(job: tuple[list[Run], list[bool], list[Post | None]]) -> tuple[list[_Done], float]:
    """Simulate a group of runs (one :func:`ptc_env.rollouts` batch): each run's row, its ``post`` results and,
    where asked, its trajectory; and the simulation's wall time (without the ``post`` work)."""
    runs, keep, posts = job
    first = runs[0]
    adjacency = make_config(**first.config()).graph.adjacency
    x0s = [r.overrides["initial_state"] if r.fixed_initial_state() else None for r in runs]
    done: list[_Done] = []
    post_s = 0.0

    def reduce(traj: Trajectory) -> None:
        nonlocal post_s
        t1 = time.perf_counter()
        k = len(done)
        d = _Done(run_metrics(traj, runs[k], adjacency))
        if posts[k] is not None:
            d.extra, d.files = posts[k](runs[k], {**d.row, **runs[k].tags}, traj)
        if keep[k]:
            d.traj = traj if len(runs) == 1 else _own(traj)
        done.append(d)
        post_s += time.perf_counter() - t1

    t0 = time.perf_counter()
    # One environment per run, each driven by its own policy (a policy object per distinct policy and
    # gains, so runs that share it stack their rows) on the union of the policies' observation fields.
    env = ptc_env.parallel_env(**{**first.config(), "observation_fields": fields_for(sorted({r.policy for r in runs}))})
    made: dict[str, Policy] = {}
    policies = []
    for r in runs:
        pkey = json.dumps([r.policy, r.gains], sort_keys=True, default=json_default)
        if pkey not in made:
            made[pkey] = make_policy(r.policy, env, **r.gains)
        policies.append(made[pkey])
    options = None
    if any(x is not None for x in x0s):
        options = [None if x is None else {"initial_state": np.asarray(x, dtype=float)} for x in x0s]
    ptc_env.rollouts(env, policies, [r.seed for r in runs], options=options, reduce=reduce)
    return done, time.perf_counter() - t0 - post_s


def _cost(runs: Sequence[Run]) -> float:
    """A rough relative run time of a group: control steps times a per-step cost growing with the rows."""
    cfg = make_config(**runs[0].config())
    return cfg.max_steps * (1.0 + len(runs) * cfg.n_followers / 100.0)


class Runner:
    """Runs :class:`Run` s once each, with one tqdm bar: :meth:`prefetch` a plan (batched, on ``workers``
    processes), then :meth:`get` each run's row (a run not prefetched is simulated then, in-process)."""

    def __init__(self, total: int, *, progress: bool = True, workers: int | None = None) -> None:
        self.bar = tqdm(total=total, desc="reproduce", unit="run", disable=not progress)
        self.rows: dict[str, dict[str, Any]] = {}
        self.trajs: dict[str, Trajectory] = {}
        self._posted: dict[str, tuple[dict[str, Any], list[Path]]] = {}
        self.seconds = 0.0
        self.workers = workers

    def prefetch(self, runs: Sequence[Run], keep: Collection[str] = (), post: Mapping[str, Post] | None = None) -> None:
        """Simulate every run of ``runs`` not yet cached, keeping the trajectories of the run keys in ``keep``
        and applying ``post[key]`` to the runs that have one (:meth:`posted` returns its results)."""
        post = post or {}
        groups: dict[str, list[Run]] = {}
        seen: set[str] = set()
        for run in runs:
            key = run.key()
            if key in seen or not self._missing(key, key in keep, key in post):
                continue
            seen.add(key)
            groups.setdefault(run.group_key(), []).append(run)
        jobs = sorted(groups.values(), key=_cost, reverse=True)  # longest first: the workers end together
        payload = [(g, [r.key() in keep for r in g], [post.get(r.key()) for r in g]) for g in jobs]
        for i, (done, wall) in parallel_map(_run_group, payload, self.workers):
            for run, d in zip(jobs[i], done, strict=True):
                self._store(run, d, wall / len(jobs[i]), post=run.key() in post)
            self.seconds += wall

    def _missing(self, key: str, keep: bool, post: bool) -> bool:
        return key not in self.rows or (keep and key not in self.trajs) or (post and key not in self._posted)

    def _store(self, run: Run, d: _Done, wall: float, *, post: bool) -> None:
        key = run.key()
        d.row["wall_s"] = round(wall, 3)
        if key not in self.rows:
            self.bar.update(1)
        self.rows[key] = d.row
        if d.traj is not None:
            self.trajs[key] = d.traj
        if post:
            self._posted[key] = (d.extra, d.files)

    def get(
        self, run: Run, *, keep: bool = False, post: Post | None = None
    ) -> tuple[dict[str, Any], Trajectory | None]:
        """The row of ``run`` (with its tags) and, if ``keep``, its trajectory; simulated here if not cached
        (applying ``post``, whose results :meth:`posted` returns)."""
        key = run.key()
        if self._missing(key, keep, post is not None):
            self.bar.set_postfix_str(f"{run.policy} {run.scenario} {run.tags or ''}"[:60])
            done, wall = _run_group(([run], [keep], [post]))
            self.seconds += wall
            self._store(run, done[0], wall, post=post is not None)
        row = {**self.rows[key], **run.tags}
        return row, self.trajs.get(key) if keep else None

    def posted(self, run: Run) -> tuple[dict[str, Any], list[Path]]:
        """What the run's ``post`` returned: (extra columns, files)."""
        return self._posted[run.key()]

    def close(self) -> None:
        self.bar.close()
