"""Whole episodes: one batched ``rollouts`` call against serial ``rollout`` calls, same episodes, same numbers.

    python benchmarks/bench_rollouts.py [--seeds 20] [--steps STEPS] [--policy tbg_linear]
        [--scenario paper_g2] [--dt 1e-4] [--out results/bench]

``--seeds`` episodes (seeds 0, 1, ...) of a scripted policy on a scenario at the scenario's step (paper_g2:
dt = 1e-4, 60,000 control steps per episode; ``--steps`` stops every episode earlier), three ways, in
one process, one after the other:

* ``rollouts``: ``ptc_env.rollouts(env, policy, seeds, reduce=metrics.summarize)``, one batch of all
  the episodes (``--max-batch`` splits it), the best of ``--batch-repeats`` runs;
* serial, array path: ``ptc_env.rollout(env, policy, seed=s)`` per seed (the policy has ``predict``:
  no dicts, one environment at a time);
* serial, dict path: ``ptc_env.rollout(env, DictOnly(policy), seed=s)`` per seed, through the
  ParallelEnv's ``reset`` / ``step`` with observation and action dicts (the wrapper forwards
  ``__call__`` and ``reset`` only, so the policy's memory is reset per episode as in the other paths).

Every metric of :func:`ptc_env.metrics.summarize` must agree between the three (the max abs difference
is printed and asserted <= ``--atol``, default 0: the episodes are the same bit for bit). Prints a table
(wall seconds, microseconds per episode-step, speed-up over each serial path) and writes
``bench_rollouts.json`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import ptc_env
from baselines.registry import fields_for, make_policy
from ptc_env import metrics


class DictOnly:
    """The policy seen through the dict API only (no ``predict``): ``rollout`` then steps ``env.step``."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def reset(self) -> None:
        self.policy.reset()

    def __call__(self, observations: Any) -> Any:
        return self.policy(observations)


def _max_diff(a: list[dict[str, float]], b: list[dict[str, float]]) -> float:
    """The largest |a_k[m] - b_k[m]| over episodes k and metrics m (equal values, inf included, give 0)."""
    worst = 0.0
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            u, v = float(x[k]), float(y[k])
            if u == v or (math.isnan(u) and math.isnan(v)):
                continue
            worst = max(worst, abs(u - v) if math.isfinite(u - v) else math.inf)
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20, help="episodes (seeds 0 .. seeds-1)")
    parser.add_argument("--steps", type=int, help="control steps per episode (default: the whole episode)")
    parser.add_argument("--policy", default="tbg_linear")
    parser.add_argument("--scenario", default="paper_g2")
    parser.add_argument("--dt", type=float, help="control period (default: the scenario's)")
    parser.add_argument("--max-batch", type=int, help="episodes per rollouts batch (default: all)")
    parser.add_argument(
        "--batch-repeats",
        type=int,
        default=2,
        help="runs of the batch, the best kept (default 2: the first pays for touching its fresh record memory, "
        "which the serial calls reuse from one episode to the next)",
    )
    parser.add_argument("--atol", type=float, default=0.0, help="allowed max abs metric difference")
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()

    cfg: dict[str, Any] = {"scenario": args.scenario, "observation_fields": fields_for([args.policy])}
    if args.dt is not None:
        cfg["dt"] = args.dt
    env = ptc_env.parallel_env(**cfg)  # render_mode None: rollout() takes the array path for a predict policy
    policy = make_policy(args.policy, env)
    seeds = list(range(args.seeds))
    steps = env.config.max_steps if args.steps is None else min(args.steps, env.config.max_steps)

    def batched() -> list[dict[str, float]]:
        return ptc_env.rollouts(
            env, policy, seeds, max_steps=steps, reduce=metrics.summarize, max_batch=args.max_batch or len(seeds)
        )

    def serial(p: Any) -> list[dict[str, float]]:
        return [metrics.summarize(ptc_env.rollout(env, p, seed=s, max_steps=steps)) for s in seeds]

    cases = {
        "rollouts (one batch)": batched,
        "serial rollout, array path": lambda: serial(policy),
        "serial rollout, dict path": lambda: serial(DictOnly(policy)),
    }
    wall: dict[str, float] = {}
    found: dict[str, list[dict[str, float]]] = {}
    for name, fn in cases.items():
        for _ in range(max(1, args.batch_repeats) if fn is batched else 1):
            t0 = time.perf_counter()
            found[name] = fn()
            took = time.perf_counter() - t0
            wall[name] = min(wall.get(name, math.inf), took)
            print(f"  {name}: {took:.2f} s", flush=True)

    ref = "rollouts (one batch)"
    diffs = {name: _max_diff(found[ref], found[name]) for name in cases if name != ref}
    episode_steps = len(seeds) * steps
    rows = {
        name: {
            "wall_s": wall[name],
            "us_per_episode_step": 1e6 * wall[name] / episode_steps,
            "batched_speedup": wall[name] / wall[ref],
            "max_abs_metric_diff": diffs.get(name, 0.0),
        }
        for name in cases
    }
    print(
        f"\n{args.policy} on {args.scenario}, dt = {env.config.dt:g}, {len(seeds)} episodes x {steps} control steps\n"
    )
    width = max(len(n) for n in rows)
    print(f"{'path':<{width}}  {'wall s':>8}  {'us/ep-step':>10}  {'rollouts is x faster':>20}  {'max |diff|':>10}")
    for name, r in rows.items():
        print(
            f"{name:<{width}}  {r['wall_s']:>8.2f}  {r['us_per_episode_step']:>10.1f}  "
            f"{r['batched_speedup']:>20.1f}  {r['max_abs_metric_diff']:>10.3g}"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_rollouts.json"
    info = {
        "policy": args.policy,
        "scenario": args.scenario,
        "dt": env.config.dt,
        "episodes": len(seeds),
        "steps_per_episode": steps,
        "rows": rows,
        "cpus": os.cpu_count(),
        "loadavg": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
    }
    path.write_text(json.dumps(info, indent=2))
    print(f"wrote {path}")
    bad = {n: d for n, d in diffs.items() if not d <= args.atol}
    assert not bad, f"metrics differ from the batched episodes by more than {args.atol:g}: {bad}"


if __name__ == "__main__":
    main()
