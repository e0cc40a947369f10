"""Tune ``tbg_sampled_delay``'s end-game horizon on the delayed task's tuning episodes, then evaluate it.

    python research/delay_horizon.py [--horizons 30 40 44 ... 70] [--tuning-seed 0]
        [--out research/results/delay_horizon]

Through the buffer the protocol never plans over fewer than ``min_horizon`` periods (its default, 40,
was chosen for stability at three control periods, docs/sampled_robust.md section 6). Too few and the
delayed network loop of the end-game is unstable; too many and e(t_f) = 0 is met later. This script
picks it for ``consensus_delayed_v0`` as a tuned baseline should be picked: on episodes that are not the
task's (seeds ``--tuning-seed`` .. +99, drawn like the task's; the task's own start at 1,000,000), by
success(1e-2) and then IQM ||e^f(t_f)||, and only then runs the pick and the default on the frozen
episodes of the delayed task and of its generalization tasks (two steps of delay, packet dropouts).

Writes ``tuning.csv`` (one row per horizon on the tuning episodes), ``evaluation.csv`` (the pick and
the default on each task's episodes), ``delay_horizon.json`` (the pick) and ``delay_horizon.png`` under
``--out`` and prints both tables.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import ptc_env
from baselines.harness.io import write_csv
from baselines.harness.stats import iqm
from baselines.protocols.tbg_sampled_delay import MIN_HORIZON
from baselines.registry import fields_for, make_policy
from ptc_env import metrics
from ptc_env.tasks import get_task

POLICY = "tbg_sampled_delay"
TUNE_TASK = "consensus_delayed_v0"
EVAL_TASKS = ("consensus_delayed_v0", "consensus_delayed2_v0", "consensus_dropout_v0")


def score(task_name: str, horizon: int, seeds: list[int]) -> dict[str, float]:
    """``POLICY`` with ``min_horizon=horizon`` on ``task_name``'s env, episodes ``seeds``."""
    task = get_task(task_name)
    env = ptc_env.parallel_env(**dict(task.config), observation_fields=fields_for([POLICY]))
    found = ptc_env.rollouts(env, make_policy(POLICY, env, min_horizon=horizon), seeds, reduce=metrics.summarize)
    return {
        "min_horizon": horizon,
        "success_1e-2": float(np.mean([r["success_1e-2"] for r in found])),
        "iqm_e_tf": float(iqm(np.array([r["e_tf"] for r in found]))),
        "iqm_hold": float(iqm(np.array([r["hold_error"] for r in found]))),
        "median_int_v2": float(np.median([r["int_v2"] for r in found])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--horizons", type=int, nargs="+", default=[30, 36, 40, 44, 46, 48, 50, 52, 54, 56, 60, 70])
    ap.add_argument("--tuning-seed", type=int, default=0, help="the tuning episodes' first seed (default 0)")
    ap.add_argument("--out", type=Path, default=Path("research/results/delay_horizon"))
    args = ap.parse_args()
    task = get_task(TUNE_TASK)
    K_f = int(round(task.config["t_f"] / task.config["dt"]))
    for h in args.horizons:
        if not 1 <= h <= K_f:
            ap.error(f"--horizons: each must be an integer in [1, {K_f}] (periods up to t_f); got {h}")
    tuning_seeds = list(range(args.tuning_seed, args.tuning_seed + task.episodes))
    if set(tuning_seeds) & set(task.seeds()):
        ap.error(f"--tuning-seed: the tuning episodes must not overlap the task's seeds {task.seed}..")

    tuning = []
    for h in args.horizons:
        tuning.append(score(TUNE_TASK, h, tuning_seeds))
        r = tuning[-1]
        print(
            f"tuning  min_horizon {h:>3}  success(1e-2) {r['success_1e-2']:.2f}  IQM e_tf {r['iqm_e_tf']:.3g}  "
            f"median int v^2 {r['median_int_v2']:.4g}",
            flush=True,
        )
    pick = max(tuning, key=lambda r: (r["success_1e-2"], -r["iqm_e_tf"]))["min_horizon"]
    print(f"picked min_horizon = {pick} (default {MIN_HORIZON})")

    evaluation = []
    for name in EVAL_TASKS:
        for h in dict.fromkeys((pick, MIN_HORIZON)):
            evaluation.append({"task": name, **score(name, h, get_task(name).seeds())})
            r = evaluation[-1]
            print(
                f"{name:<24} min_horizon {h:>3}  success(1e-2) {r['success_1e-2']:.2f}  "
                f"IQM e_tf {r['iqm_e_tf']:.3g}  median int v^2 {r['median_int_v2']:.4g}",
                flush=True,
            )
    files = [write_csv(args.out / "tuning.csv", tuning), write_csv(args.out / "evaluation.csv", evaluation)]
    meta = {"policy": POLICY, "tuned_on": TUNE_TASK, "tuning_seeds": [tuning_seeds[0], tuning_seeds[-1]]}
    (args.out / "delay_horizon.json").write_text(json.dumps({**meta, "min_horizon": pick}, indent=2) + "\n")
    files.append(args.out / "delay_horizon.json")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # the plots extra is optional
        plt = None
    if plt is not None:
        hs = [r["min_horizon"] for r in tuning]
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
        a1.plot(hs, [r["success_1e-2"] for r in tuning], "o-")
        a1.set(xlabel="min_horizon [periods]", ylabel="success(1e-2)", title="tuning episodes")
        a2.semilogy(hs, [r["iqm_e_tf"] for r in tuning], "o-")
        a2.set(xlabel="min_horizon [periods]", ylabel="IQM ‖e^f(t_f)‖", title=f"{TUNE_TASK}, seeds {tuning_seeds[0]}..")
        for a in (a1, a2):
            a.axvline(pick, color="k", lw=0.8, ls="--")
            a.axvline(MIN_HORIZON, color="0.6", lw=0.8, ls=":")
        fig.savefig(args.out / "delay_horizon.png", dpi=120)
        plt.close(fig)
        files.append(args.out / "delay_horizon.png")
    print("wrote " + ", ".join(str(f) for f in files))


if __name__ == "__main__":
    main()
