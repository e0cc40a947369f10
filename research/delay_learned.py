"""Is the recurrent residual's gain on the delay tasks real? Paired, fresh-episode and open-loop checks.

    python research/delay_learned.py [--method RUNS] [--fresh 300] [--out research/results/delay_learned]

``--method``: a folder of run folders (default: the shipped
``benchmarks/results/runs/consensus_delayed_v0/rppo_residual_tbg_sampled_delay_mh50``).

The learned method is a residual on ``tbg_sampled_delay:min_horizon=50`` (its base; ``BASE`` here). The
headline table compares it with its base through IQMs with intervals over training runs and over
episodes; this script asks the sharper questions, task by task (the delayed task it was trained on, two
steps of delay, packet dropouts):

- **paired**: on the task's own episodes, per training seed, the share of episodes where its ‖e^f(t_f)‖
  is below the base's, the median ratio, and the episodes only one of the two gets within success(1e-2);
- **fresh**: ``--fresh`` episodes from seed 2,000,000 (neither the task's nor the tuning ones), the base
  and the method, with the benchmark's statistics;
- **open loop**: the base plus a constant input bias, and plus the method's own mean correction over
  time (measured on the first 20 episodes of the task, seed 0's run) applied as a schedule of t. If
  those matched the method, what it learned would be a bias a scripted rule could add;
- **untrained**: the same recurrent residual at its initialization (three seeds trained for one rollout at
  learning rate 0, so that only the observation statistics move): what the network adds before learning.

Writes ``paired.csv``, ``fresh.csv``, ``open_loop.csv``, ``untrained.csv`` and ``corrections.csv`` (the
mean and largest |v - v^base| per half second) under ``--out`` and prints them.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

import ptc_env
from baselines.harness.benchmark import run_benchmark
from baselines.harness.io import write_csv
from baselines.harness.specs import make_eval_policy, policy_fields, resolve_policy
from baselines.harness.stats import iqm
from baselines.policy import Policy
from baselines.registry import fields_for, make_policy
from ptc_env import metrics
from ptc_env.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]
METHOD = ROOT / "benchmarks" / "results" / "runs" / "consensus_delayed_v0" / "rppo_residual_tbg_sampled_delay_mh50"
BASE_NAME, BASE_GAINS = "tbg_sampled_delay", {"min_horizon": 50}
BASE = "tbg_sampled_delay:min_horizon=50"
TASKS = ("consensus_delayed_v0", "consensus_delayed2_v0", "consensus_dropout_v0")
BIN = 0.5  # [s], the corrections' time bins


class Biased(Policy):
    """``BASE`` plus an open-loop input: a constant, or a schedule of t (piecewise linear through ``profile``)."""

    def __init__(self, env: Any, bias: float = 0.0, profile: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__(env)
        self.base = make_policy(BASE_NAME, env, **BASE_GAINS)
        self.bias, self.profile = float(bias), profile
        self._t = self.spec.slices["t"].start

    def reset(self, rows: np.ndarray | None = None) -> None:
        self.base.reset(rows)

    def act(self, obs: np.ndarray) -> np.ndarray:
        v = np.asarray(self.base.act(obs), dtype=float).reshape(-1)
        if self.profile is not None:
            return v + np.interp(obs[:, self._t], *self.profile)
        return v + self.bias


def corrections(run: str, task_name: str, episodes: int = 20) -> list[dict[str, float]]:
    """The learned correction v - v^base per time bin of ``BIN`` s, over the task's first ``episodes``."""
    task = get_task(task_name)
    env = task.parallel_env(observation_fields=policy_fields(run))
    policy = make_eval_policy(run, env)
    residual, seen = policy.residual, []
    combine = residual.combine

    def recording(obs: np.ndarray, a: np.ndarray) -> np.ndarray:
        v = combine(obs, a)
        seen.append((obs[:, residual.base._t].copy(), v - residual.last_scripted))
        return v

    scripted = residual.scripted

    def keep(obs: np.ndarray) -> np.ndarray:
        residual.last_scripted = scripted(obs)
        return residual.last_scripted

    residual.scripted, residual.combine = keep, recording
    ptc_env.rollouts(env, policy, task.seeds()[:episodes], reduce=lambda traj: None)
    t = np.concatenate([s[0] for s in seen])
    c = np.concatenate([s[1] for s in seen])
    rows = []
    for lo in np.arange(0.0, float(task.config["horizon"]), BIN):
        m = (t >= lo - 1e-9) & (t < lo + BIN - 1e-9)
        rows.append({"t_low": lo, "t_high": lo + BIN, "mean": float(c[m].mean()),
                     "mean_abs": float(np.abs(c[m]).mean()), "max_abs": float(np.abs(c[m]).max())})  # fmt: skip
    return rows


def untrained(folder: Path) -> str:
    """Three runs of the shipped method's settings at initialization (learning rate 0, one rollout)."""
    from baselines.rl.train import train

    hp = {"residual_scale": 0.25, "algo.learning_rate": 0.0, "eval.every": 10**9, "checkpoint_every": 0}
    for seed in (0, 1, 2):
        out = folder / f"seed{seed}"
        train("recurrent_ppo", task=TASKS[0], residual=BASE_NAME, residual_gains=BASE_GAINS, timesteps=15_360,
              seed=seed, out=out, hyperparams=hp, progress=False, verbose=0, overwrite=True)  # fmt: skip
    return str(folder)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", default=str(METHOD), help="a folder of run folders (default: %(default)s)")
    ap.add_argument("--fresh", type=int, default=300, help="episodes of the fresh check, >= 1 (default 300)")
    ap.add_argument("--out", type=Path, default=Path("research/results/delay_learned"))
    args = ap.parse_args()
    if args.fresh < 1:
        ap.error(f"--fresh must be an integer >= 1; got {args.fresh}")
    label, runs = resolve_policy(args.method)

    paired, fresh, open_loop, initial = [], [], [], []
    import tempfile

    scratch = tempfile.TemporaryDirectory()
    at_init = untrained(Path(scratch.name) / "untrained")
    prof_rows = corrections(runs[0], TASKS[0])
    profile = (np.array([r["t_low"] + BIN / 2 for r in prof_rows]), np.array([r["mean"] for r in prof_rows]))
    for name in TASKS:
        task = get_task(name)
        r = run_benchmark(task, [BASE, args.method], progress=False, figures=False)
        base_eps = {e["seed"]: e for e in r.episodes if e["policy"] == BASE}
        for run in runs:
            eps = [e for e in r.episodes if e["policy"] == label and e["run"] == Path(run).name]
            le = np.array([e["e_tf"] for e in eps])
            be = np.array([base_eps[e["seed"]]["e_tf"] for e in eps])
            ls = np.array([e["success_1e-2"] for e in eps], dtype=bool)
            bs = np.array([base_eps[e["seed"]]["success_1e-2"] for e in eps], dtype=bool)
            paired.append({"task": name, "run": Path(run).name, "smaller_e_tf": float(np.mean(le < be)),
                           "median_ratio": float(np.median(le / be)), "only_learned_succeeds": int((ls & ~bs).sum()),
                           "only_base_succeeds": int((bs & ~ls).sum())})  # fmt: skip
            print("paired  ", paired[-1], flush=True)
        more = dataclasses.replace(task, seed=2_000_000, episodes=args.fresh)
        for row in run_benchmark(more, [BASE, args.method], progress=False, figures=False).rows:
            fresh.append({"task": name, "policy": row["policy"], "episodes": args.fresh})
            for k in ("success_1e-2", "e_tf", "int_v2"):  # point estimate and 95 % interval
                fresh[-1].update({k: row[k][0], f"{k}_low": row[k][1], f"{k}_high": row[k][2]})
            print("fresh   ", fresh[-1], flush=True)
        for row in run_benchmark(task, [at_init], progress=False, figures=False).rows:
            initial.append({"task": name, "policy": "untrained (3 seeds)"})
            for k in ("success_1e-2", "e_tf", "int_v2"):
                initial[-1].update({k: row[k][0], f"{k}_low": row[k][1], f"{k}_high": row[k][2]})
            print("untrained", initial[-1], flush=True)
        env = ptc_env.parallel_env(**dict(task.config), observation_fields=fields_for([BASE_NAME]))
        variants = [("constant", b, None) for b in (0.0, 0.003, -0.003, 0.01, -0.01)]
        variants.append(("mean correction of t", float("nan"), profile))
        for kind, b, prof in variants:
            policy = Biased(env, 0.0 if prof is not None else b, prof)
            found = ptc_env.rollouts(env, policy, task.seeds(), reduce=metrics.summarize)
            open_loop.append({"task": name, "bias": kind, "value": b,
                              "success_1e-2": float(np.mean([m["success_1e-2"] for m in found])),
                              "iqm_e_tf": float(iqm(np.array([m["e_tf"] for m in found])))})  # fmt: skip
            print("open loop", open_loop[-1], flush=True)
    files = [
        write_csv(args.out / "paired.csv", paired),
        write_csv(args.out / "fresh.csv", fresh),
        write_csv(args.out / "open_loop.csv", open_loop),
        write_csv(args.out / "untrained.csv", initial),
        write_csv(args.out / "corrections.csv", prof_rows),
    ]
    scratch.cleanup()
    print(f"{label}: wrote " + ", ".join(str(f) for f in files))


if __name__ == "__main__":
    main()
