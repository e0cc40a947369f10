"""Run scripted policies on one scenario and collect the benchmark's metrics: the main job.

:func:`run_policy` is the project's one runner (one seeded episode of a registered policy); every
harness module goes through it. :func:`objective_error` is the one place that decides what a policy is
judged on: the paper's ||e^f(t)|| for leader-following protocols, the followers' disagreement
d_i = sum_j a_ij (x_j - x_i) for a leaderless one (``Policy.leaderless``: it agrees on some x*, not on
the leader), both read with the benchmark's own :func:`ptc_env.metrics.summarize`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import ptc_env
from ptc_env import metrics
from ptc_env.trajectory import Trajectory

from ..registry import POLICIES, fields_for, make_policy
from .io import write_csv

__all__ = ["run_policy", "compare", "CompareResult", "objective", "objective_error"]


def run_policy(name: str, *, seed: int = 0, gains: dict[str, Any] | None = None, **config: Any) -> Trajectory:
    """One seeded episode of policy ``name`` on an env built from ``config`` (opt-in fields added as needed)."""
    config.setdefault("observation_fields", fields_for([name]))
    env = ptc_env.parallel_env(**config)
    policy = make_policy(name, env, **(gains or {}))
    return ptc_env.rollout(env, policy, seed=seed)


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
    rows: dict[str, dict[str, float]]
    trajectories: dict[str, Trajectory]
    files: list[Path]


def compare(
    policies: Sequence[str] | None = None,
    *,
    scenario: str = "paper_g2",
    disturbances: Sequence[str] = ("none", "paper"),
    seed: int = 0,
    tol: float = 1e-4,
    out: Path | None = None,
    progress: bool = True,
    **config: Any,
) -> CompareResult:
    """Every policy x disturbance on ``scenario`` with the same seed; metrics per run, files under ``out``."""
    names = list(POLICIES) if policies is None else list(policies)
    rows: dict[str, dict[str, float]] = {}
    trajs: dict[str, Trajectory] = {}
    runs = [(p, d) for d in disturbances for p in names]
    for name, dist in tqdm(runs, desc=f"compare on {scenario}", disable=not progress):
        key = f"{name} [{dist}]"
        traj = run_policy(name, seed=seed, scenario=scenario, disturbance=dist, **config)
        rows[key] = _summary(name, traj, tol, scenario, config)
        trajs[key] = traj
    files: list[Path] = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        files.append(out / "summary.md")
        files[-1].write_text(metrics.format_table(rows, index_name="policy [disturbance]") + "\n")
        files.append(out / "summary.json")
        files[-1].write_text(json.dumps({"scenario": scenario, "seed": seed, "tol": tol, "rows": rows}, indent=2))
        table = []
        for k, r in rows.items():
            p, d = k.rsplit(" [", 1)
            table.append({"policy": p, "disturbance": d.rstrip("]"), **r})
        files.append(write_csv(out / "summary.csv", table))
        try:
            from ptc_env.render import plot_trajectory, save_figure
        except ImportError:  # matplotlib is the plots extra
            plot_trajectory = None
        for key, traj in trajs.items():
            stem = key.replace(" [", "__").rstrip("]")
            files.append(traj.save_npz(out / "trajectories" / f"{stem}.npz"))
            if plot_trajectory is not None:
                files.append(
                    save_figure(plot_trajectory(traj, title=f"{key} on {scenario}"), out / "figures" / f"{stem}.png")
                )
    return CompareResult(rows, trajs, files)
