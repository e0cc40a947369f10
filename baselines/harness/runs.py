"""Run specifications, a cached runner with one progress bar, and the per-run metrics of the reproduction.

Why a cache: the summary table (f) contains the runs of the trajectory experiments (a) and (b); a run is
identified by its policy, scenario, overrides, gains and seed, so it is simulated once. Trajectories
(25 MB each at dt = 1e-4) are kept only when an experiment asks for them (figures), metrics always.

Objective of a run: :func:`baselines.harness.compare.objective_error`. The leader-following protocols
are judged on the paper's ||e^f(t)|| (eq. follower_error). The specified-time comparator (Zhao et al.
family) is leaderless: it agrees on x* = e^{A t_f} (weighted average of x(0)), not on the leader, so it
is judged on the leaderless disagreement d_i = sum_j a_ij (x_j - x_i) instead (``objective =
"agreement"``). Both are evaluated with the benchmark's own definitions (:func:`ptc_env.metrics.summarize`
on the trajectory with ``e`` replaced by ``d``), so settling time and "consensus at t_f" mean the same
thing for every protocol.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from ptc_env import metrics
from ptc_env.scenarios import make_config
from ptc_env.trajectory import Trajectory

from .._jsonable import json_default
from .compare import objective, objective_error, run_policy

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


def run_metrics(traj: Trajectory, run: Run, adjacency: np.ndarray) -> dict[str, Any]:
    """One CSV row: identification and numerics, the benchmark's metrics, and the objective's verdict."""
    cfg = make_config(**run.config())
    base = metrics.summarize(traj, tol=1e-4)
    v = np.asarray(traj.v, dtype=float)
    obj = objective_error(traj, run.policy, adjacency)
    own = metrics.summarize(obj, tol=run.tol)
    own_loose = metrics.summarize(obj, tol=1e-2)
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


class Runner:
    """Runs :class:`Run` s through :func:`baselines.harness.compare.run_policy` once each, with one tqdm bar."""

    def __init__(self, total: int, *, progress: bool = True) -> None:
        self.bar = tqdm(total=total, desc="reproduce", unit="run", disable=not progress)
        self.rows: dict[str, dict[str, Any]] = {}
        self.trajs: dict[str, Trajectory] = {}
        self.seconds = 0.0

    def get(self, run: Run, *, keep: bool = False) -> tuple[dict[str, Any], Trajectory | None]:
        """The row of ``run`` (with its tags) and, if ``keep``, its trajectory."""
        key = run.key()
        if key not in self.rows or (keep and key not in self.trajs):
            self.bar.set_postfix_str(f"{run.policy} {run.scenario} {run.tags or ''}"[:60])
            t0 = time.perf_counter()
            traj = run_policy(run.policy, seed=run.seed, gains=run.gains or None, **run.config())
            wall = time.perf_counter() - t0
            self.seconds += wall
            adjacency = make_config(**run.config()).graph.adjacency
            row = run_metrics(traj, run, adjacency)
            row["wall_s"] = round(wall, 3)
            if key not in self.rows:
                self.bar.update(1)
            self.rows[key] = row
            if keep:
                self.trajs[key] = traj
        row = {**self.rows[key], **run.tags}
        return row, self.trajs.get(key) if keep else None

    def close(self) -> None:
        self.bar.close()
