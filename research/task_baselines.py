"""Tune the strongest scripted protocol of the outage and held-input tasks on their validation episodes.

    python research/task_baselines.py [--tasks consensus_outage_v0 consensus_held_input_v0] [--episodes 100]
        [--out research/results/task_baselines]

A fair baseline on a task that breaks an assumption is the protocol best placed for it with its knob
chosen on the task's validation split (never its test split), by success(1e-2) and then the IQM of
||e^f(t_f)||: on persistent link outages, ``tbg_sampled_delay``'s end-game horizon (the plan's gains grow
as the periods to go shrink, and every unplanned input a failed link holds reaches the neighbours as a
disturbance); on the held input, ``tbg_sampled_robust``'s residual estimator (its intra-period shape
terms and its input-gain adaptation: the drift of f_i within the period is a matched residual the
estimator removes). Writes ``<task>.csv`` (one row per candidate) and ``picks.json`` under ``--out`` and
prints the tables; the picks are the tuned rows of ``baselines.harness.headline.TUNED``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import ptc_env
from baselines.harness.io import write_csv
from baselines.harness.stats import iqm
from baselines.registry import fields_for, make_policy, parse_policy_spec
from ptc_env import metrics
from ptc_env.tasks import get_task

CANDIDATES: dict[str, list[str]] = {
    "consensus_outage_v0": [f"tbg_sampled_delay:min_horizon={m}" for m in (10, 20, 30, 40, 50, 60, 80)]
    + ["tbg_sampled_robust", "tbg_sampled_robust:gain_adaptation=False"],
    "consensus_held_input_v0": ["tbg_sampled_robust", "tbg_sampled_robust:gain_adaptation=False"]
    + [f"tbg_sampled_robust:slopes={s}" for s in (1, 2, 4)]
    + [f"tbg_sampled_robust:slopes={s},gain_adaptation=False" for s in (1, 2, 4)],
}


def score(task_name: str, spec: str, seeds: list[int]) -> dict[str, float | str]:
    """One candidate on ``seeds`` of the task's env."""
    name, gains = parse_policy_spec(spec)
    env = get_task(task_name).parallel_env(observation_fields=fields_for([name]))
    found = ptc_env.rollouts(env, make_policy(name, env, **gains), seeds, reduce=metrics.summarize)
    return {
        "policy": spec,
        "success_1e-2": float(np.mean([r["success_1e-2"] for r in found])),
        "iqm_e_tf": float(iqm(np.array([r["e_tf"] for r in found]))),
        "iqm_int_v2": float(iqm(np.array([r["int_v2"] for r in found]))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=list(CANDIDATES), choices=list(CANDIDATES))
    ap.add_argument("--episodes", type=int, default=100, help="validation episodes per candidate (default 100)")
    ap.add_argument("--out", type=Path, default=Path("research/results/task_baselines"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    picks = {}
    for task_name in args.tasks:
        seeds = get_task(task_name).seeds("validation")[: args.episodes]
        rows = [score(task_name, spec, seeds) for spec in CANDIDATES[task_name]]
        best = max(rows, key=lambda r: (r["success_1e-2"], -float(r["iqm_e_tf"])))
        picks[task_name] = {"policy": best["policy"], "validation_episodes": len(seeds)}
        write_csv(args.out / f"{task_name}.csv", rows)
        print(f"\n{task_name} (validation seeds {seeds[0]}..{seeds[-1]})")
        for r in rows:
            mark = "  <- pick" if r is best else ""
            print(f"  {r['policy']:48s} success {r['success_1e-2']:.2f}  IQM e_tf {r['iqm_e_tf']:.3g}{mark}")
    (args.out / "picks.json").write_text(json.dumps(picks, indent=2) + "\n")
    print(f"\nwrote {args.out}/<task>.csv and {args.out}/picks.json")


if __name__ == "__main__":
    main()
