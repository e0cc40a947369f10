"""Under a tight actuator bound: which protocols still reach consensus at t_f, and how close is a local one to
what any controller could do?

    python research/saturation.py                                   # 100 validation episodes
    python research/saturation.py --episodes 20 --out /tmp/sat      # a quick look

The configuration is the nominal task's (paper G2, eight third-order nonlinear agents, x(0) ~ U(-2, 2),
t_f = 5 s, horizon 6 s, dt = 0.05 s, exact zero-order-hold physics, ``comm_delay=0``) with
``action_bound=3``: the core clips every action a_i and every solved input v_i to [-3, 3]. Every policy runs
the same seeded episodes through the benchmark's own machinery (:func:`baselines.harness.benchmark.run_benchmark`
on an unregistered :class:`ptc_env.tasks.Task`), validation split by default (episode k:
``reset(seed=500000 + k)``). Per policy: success(1e-2), the median of ||e^f(t_f)|| / ||e^f(0)||, the IQM of
int v^2, the fraction of inputs at the bound (:func:`ptc_env.metrics.saturation`), the divergence rate and
the wall time of its episodes. ``tbg_sampled_sat`` runs at several ``margin`` values.

The last row, ``bounded plan exists``, is no controller: per episode it solves the linear program (HiGHS)
for the least peak max(|v_i(k)|, |a_i(k)|) over all agents and steps of a centralized input sequence that
lands every agent on the leader exactly at t_f (v_i drives x_i - x_0 through the exact sampled chain;
a = beta^{-1} (L + M) v, the local part each action would be). Its success column is the share of episodes
where that peak is at most the bound, i.e. where any policy, centralized or not, can land exactly at t_f
without clipping; success(1e-2) asks a little less (1 % of the initial error), so this is a close, not a
strict, upper estimate of any policy's success. Writes summary.csv (one row per policy), episodes.csv (one
row per policy and episode), summary.json and summary.md under --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

import ptc_env
from baselines.harness.benchmark import run_benchmark
from baselines.harness.io import write_csv
from baselines.harness.stats import iqm
from baselines.protocols.tbg_sampled import plan_tables
from baselines.references import ZeroPolicy
from ptc_env.tasks import Task, get_task

TASK = get_task("consensus_saturated_v0")
CONFIG: dict[str, Any] = dict(TASK.config)
BOUND = float(CONFIG["action_bound"])
MARGINS = (0.6, 0.8, 0.9, 0.95, 1.0)
POLICIES = (
    "tbg_sampled",
    "tbg_sampled_robust",
    "prescribed_time_tvg_distributed",
    "linear_consensus",
    "tbg_linear",
    *(f"tbg_sampled_sat:margin={m:g}" for m in MARGINS),
)
CEILING = "bounded plan exists"


def saturated_task(episodes: int) -> Task:
    """The saturated configuration as a task whose splits both hold ``episodes`` episodes."""
    return dataclasses.replace(TASK, episodes=episodes, validation_episodes=episodes)


def evaluate(task: Task, spec: str, split: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One policy on every episode of ``split``: its table row and its episode rows."""
    t0 = time.perf_counter()
    result = run_benchmark(task, [spec], split=split, figures=False, progress=False, compare=False, n_resamples=500)
    wall = time.perf_counter() - t0
    eps = result.episodes
    rel = np.array([m["e_tf"] / m["e0"] for m in eps])
    row = {
        "policy": spec,
        "episodes": len(eps),
        "success_1e-2": float(np.mean([m["success_1e-2"] for m in eps])),
        "success_low": result.rows[0]["success_1e-2"][1],
        "success_high": result.rows[0]["success_1e-2"][2],
        "median_rel_e_tf": float(np.median(rel)),
        "iqm_int_v2": iqm(np.array([m["int_v2"] for m in eps])),
        "saturation": float(np.mean([m["saturation"] for m in eps])),
        "diverged": float(np.mean([m["diverged"] for m in eps])),
        "wall_s": wall,
    }
    episodes = [{"policy": spec, "seed": m["seed"], "rel_e_tf": m["e_tf"] / m["e0"], **m} for m in eps]
    return row, episodes


def least_peak(x_rel: np.ndarray, H: np.ndarray, beta: np.ndarray, G: np.ndarray, PK: np.ndarray) -> float:
    """The least max(|v|, |a|) of a centralized plan landing every agent on the leader at t_f (module
    docstring): ``x_rel`` ``(N, n)`` the initial x_i - x_0, ``H`` = L + M, ``G`` ``(n, K)`` the sampled
    chain's input-to-final-state map, ``PK`` = Phi^K."""
    N, K = x_rel.shape[0], G.shape[1]
    nv = N * K  # v_i(k) at i K + k, then the peak t
    A_eq = sp.hstack([sp.kron(sp.eye(N), sp.csr_matrix(G)), sp.csr_matrix((G.shape[0] * N, 1))])
    b_eq = -(x_rel @ PK.T).ravel()
    local = sp.kron(sp.csr_matrix(H / beta[:, None]), sp.eye(K))  # a = beta^{-1} (L + M) v
    M = sp.vstack([sp.eye(nv), -sp.eye(nv), local, -local])
    A_ub = sp.hstack([M, -sp.csr_matrix(np.ones((M.shape[0], 1)))])
    cost = np.zeros(nv + 1)
    cost[-1] = 1.0
    res = linprog(cost, A_ub=A_ub, b_ub=np.zeros(M.shape[0]), A_eq=A_eq, b_eq=b_eq,
                  bounds=[(None, None)] * nv + [(0, None)], method="highs")  # fmt: skip
    return float(res.fun) if res.status == 0 else float("inf")


def ceiling(task: Task, split: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The ``bounded plan exists`` row (module docstring) and its episode rows."""
    t0 = time.perf_counter()
    env = task.parallel_env()
    seeds = task.seeds(split)
    starts = ptc_env.rollouts(env, ZeroPolicy(env), seeds, max_steps=1)
    graph, cfg = env.sim.graph, env.config
    H = graph.pinned_laplacian
    H = np.asarray(H.todense() if sp.issparse(H) else H, dtype=float)
    tab = plan_tables(cfg.order, cfg.t_f, cfg.dt)
    g = [tab.Gamma]
    for _ in range(1, tab.K_f):
        g.append(tab.Phi @ g[-1])
    G = np.array(g[::-1]).T  # columns Phi^{K-1} Gamma ... Gamma
    peaks = np.array([least_peak(tr.x[0] - tr.x_leader[0], H, graph.beta, G, tab.powers[tab.K_f]) for tr in starts])
    ok = peaks <= BOUND * (1 + 1e-9)
    row = {"policy": CEILING, "episodes": len(seeds), "success_1e-2": float(ok.mean()),
           "median_least_peak": float(np.median(peaks)), "wall_s": time.perf_counter() - t0}  # fmt: skip
    return row, [{"policy": CEILING, "seed": s, "least_peak": p} for s, p in zip(seeds, peaks, strict=True)]


def markdown(rows: list[dict[str, Any]], split: str, first: int) -> str:
    """The table of summary.md."""
    n = rows[0]["episodes"]
    lines = [
        f"Saturated configuration (nominal task, action_bound = {BOUND:g}), {split} split: {n} episodes, seeds "
        f"{first}..{first + n - 1}. success(1e-2) with its exact 95 % interval; rel e(t_f) = median over episodes "
        "of ||e^f(t_f)|| / ||e^f(0)||; IQM int v^2; sat = fraction of inputs at the bound; wall = seconds for "
        f"the {n} episodes. `{CEILING}`: the share of episodes where a centralized plan within the bound lands "
        "exactly at t_f (and the median least peak), not a controller.",
        "",
        "| policy | success(1e-2) | rel e(t_f) | IQM ∫v² | sat | diverged | wall s |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["policy"] == CEILING:
            lines.append(f"| {CEILING} | {r['success_1e-2']:.2f} | (median least peak {r['median_least_peak']:.2f}) "
                         f"| | | | {r['wall_s']:.1f} |")  # fmt: skip
            continue
        lines.append(
            f"| {r['policy']} | {r['success_1e-2']:.2f} [{r['success_low']:.2f}, {r['success_high']:.2f}] | "
            f"{r['median_rel_e_tf']:.3g} | {r['iqm_int_v2']:.3g} | {r['saturation']:.3f} | {r['diverged']:.2f} | "
            f"{r['wall_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100, help="episodes per policy (default 100)")
    ap.add_argument("--split", choices=("validation", "test"), default="validation",
                    help="seed set: validation (500000 + k, for choices; default) or test (1000000 + k)")  # fmt: skip
    ap.add_argument("--out", default="research/results/saturation", help="output folder")
    ap.add_argument("--no-ceiling", action="store_true", help="skip the centralized bounded-plan row")
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1; got {args.episodes}")
    task = saturated_task(args.episodes)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    episodes: list[dict[str, Any]] = []
    for spec in POLICIES:
        row, eps = evaluate(task, spec, args.split)
        rows.append(row)
        episodes += eps
        print(f"{spec:40s} success {row['success_1e-2']:.2f}  rel e(t_f) {row['median_rel_e_tf']:.3g}  "
              f"sat {row['saturation']:.3f}  {row['wall_s']:.1f} s", flush=True)  # fmt: skip
    if not args.no_ceiling:
        row, eps = ceiling(task, args.split)
        rows.append(row)
        episodes += eps
    first = task.split_range(args.split)[0]
    write_csv(out / "summary.csv", rows)
    write_csv(out / "episodes.csv", episodes)
    summary = {"config": {k: list(v) if isinstance(v, tuple) else v for k, v in CONFIG.items()},
               "split": args.split, "first_seed": first, "rows": rows}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    table = markdown(rows, args.split, first)
    (out / "summary.md").write_text(table)
    print("\n" + table)
    print(f"wrote {out / 'summary.csv'}, {out / 'episodes.csv'}, {out / 'summary.json'}, {out / 'summary.md'}")


if __name__ == "__main__":
    main()
