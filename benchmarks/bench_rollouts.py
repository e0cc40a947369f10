"""Whole episodes: one batched ``rollouts`` call against serial ``rollout`` calls, same episodes, same numbers.

    python benchmarks/bench_rollouts.py [--seeds 20] [--steps STEPS] [--policy tbg_linear]
        [--scenario paper_g2] [--dt 1e-4] [--rounds 5] [--reduce] [--out results/bench]

``--seeds`` episodes (seeds 0, 1, ...) of a scripted policy on a scenario at the scenario's step (paper_g2:
dt = 1e-4, 60,000 control steps per episode; ``--steps`` stops every episode earlier), in one process,
each path keeping what it returns as a user's code would:

* ``rollouts``: ``ptc_env.rollouts(env, policy, seeds)``, one batch of all the episodes (``--max-batch``
  splits it);
* serial, array path: ``[ptc_env.rollout(env, policy, seed=s) for s in seeds]`` (the policy has
  ``predict``: no dicts, one environment at a time);
* serial, dict path: the same with ``DictOnly(policy)``, through the ParallelEnv's ``reset`` / ``step``
  with observation and action dicts (the wrapper forwards ``__call__`` and ``reset`` only, so the
  policy's memory is reset per episode as in the other paths).

After an untimed warm-up of each path, ``--rounds`` rounds (default 5) interleave the two timed paths:
each round runs the whole batch once and the next chunk of the serial array path's episodes (20 / 5 = 4),
so both sample the same minutes of a machine whose speed drifts (a single 5 s batch against one 50 s
serial run compares two different periods). The batch's time is the mean of its runs, the array path's
the sum of its chunks (every episode once): the speed-up is their ratio, and each round's own ratio is
printed too. The dict path, about twice as slow again, runs once after the rounds (``--no-dict`` skips it).

The trajectories must be the same: every array of every episode of every run is compared with the first
batch's, and the max abs difference printed and asserted <= ``--atol`` (default 0: bit for bit).
``--reduce`` instead maps every episode through :func:`ptc_env.metrics.summarize` inside the timing
(``rollouts(..., reduce=...)`` and ``[summarize(rollout(...)) ...]``: only the metrics are kept) and
compares the metrics. Prints a table (median wall seconds, microseconds per episode-step, speed-up) and
writes ``bench_rollouts.json`` (``bench_rollouts_reduce.json`` with ``--reduce``) under ``--out``, with
every round's times.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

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


ARRAYS = ("t", "x", "x_leader", "e", "v", "rho", "rewards", "u")


def _max_diff(a: list[Any], b: list[Any]) -> float:
    """The largest |a_k[m] - b_k[m]| over episodes k and metrics (or trajectory arrays) m; equal values, inf
    and nan included, give 0."""
    worst = 0.0
    for x, y in zip(a, b, strict=True):
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            pairs = [(np.asarray(float(x[k])), np.asarray(float(y[k]))) for k in x]
        else:
            assert x.diverged == y.diverged
            pairs = [(np.asarray(getattr(x, k)), np.asarray(getattr(y, k))) for k in ARRAYS]
        for u, v in pairs:
            assert u.shape == v.shape
            same = (u == v) | (np.isnan(u) & np.isnan(v))
            if not same.all():
                d = np.abs(u[~same] - v[~same])
                worst = max(worst, float(d.max()) if np.isfinite(d).all() else math.inf)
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
        "--rounds", type=int, default=5, help="interleaved rounds: one batch and 1/rounds of the serial episodes each"
    )
    parser.add_argument("--no-dict", action="store_true", help="skip the serial dict path")
    parser.add_argument("--reduce", action="store_true", help="keep only each episode's metrics (summarize)")
    parser.add_argument("--atol", type=float, default=0.0, help="allowed max abs difference")
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()

    cfg: dict[str, Any] = {"scenario": args.scenario, "observation_fields": fields_for([args.policy])}
    if args.dt is not None:
        cfg["dt"] = args.dt
    env = ptc_env.parallel_env(**cfg)  # render_mode None: rollout() takes the array path for a predict policy
    policy = make_policy(args.policy, env)
    seeds = list(range(args.seeds))
    steps = env.config.max_steps if args.steps is None else min(args.steps, env.config.max_steps)

    reduce = metrics.summarize if args.reduce else None
    batch = args.max_batch or len(seeds)

    def batched() -> list[Any]:
        return ptc_env.rollouts(env, policy, seeds, max_steps=steps, reduce=reduce, max_batch=batch)

    def serial(p: Any, chunk: Sequence[int]) -> list[Any]:
        runs = (ptc_env.rollout(env, p, seed=s, max_steps=steps) for s in chunk)
        return [reduce(r) for r in runs] if reduce else list(runs)

    for p in (policy, DictOnly(policy)):  # warm-up: both the batch's and a single env's first use, untimed
        ptc_env.rollouts(env, p, seeds[:2], max_steps=min(steps, 100))
    names = ("rollouts (one batch)", "serial rollout, array path", "serial rollout, dict path")
    times: dict[str, list[float]] = {name: [] for name in names}
    diffs: dict[str, float] = {}
    found: list[Any] = []

    def timed(name: str, fn: Callable[[], list[Any]], ids: Sequence[int]) -> None:
        nonlocal found
        t0 = time.perf_counter()
        out = fn()
        took = time.perf_counter() - t0
        times[name].append(took)
        print(f"  {name}, {len(ids)} episode(s): {took:.2f} s", flush=True)
        if not found:
            found = out
        else:
            diffs[name] = max(diffs.get(name, 0.0), _max_diff([found[k] for k in ids], out))

    rounds = max(1, min(args.rounds, len(seeds)))
    chunks = [list(c) for c in np.array_split(np.arange(len(seeds)), rounds)]
    for r, ids in enumerate(chunks):
        print(f"round {r + 1} of {rounds}", flush=True)
        timed(names[0], batched, range(len(seeds)))
        timed(names[1], lambda ids=ids: serial(policy, [seeds[k] for k in ids]), ids)
    if not args.no_dict:
        timed(names[2], lambda: serial(DictOnly(policy), seeds), range(len(seeds)))
    # Every path's time for all the episodes: the mean batch, the serial chunks' sum (the same conditions).
    wall = {
        names[0]: statistics.fmean(times[names[0]]),
        names[1]: sum(times[names[1]]),
        **({names[2]: times[names[2]][0]} if times[names[2]] else {}),
    }
    episode_steps = len(seeds) * steps
    rows = {
        name: {
            "wall_s": wall[name],
            "wall_s_runs": times[name],
            "us_per_episode_step": 1e6 * wall[name] / episode_steps,
            "batched_speedup": wall[name] / wall[names[0]],
            "max_abs_metric_diff": diffs.get(name, 0.0),
        }
        for name in wall
    }
    per_round = [len(seeds) * s_ / (len(ids) * b_) for ids, b_, s_ in zip(chunks, times[names[0]], times[names[1]])]
    rows[names[1]]["batched_speedup_per_round"] = per_round
    print(
        f"\n{args.policy} on {args.scenario}, dt = {env.config.dt:g}, {len(seeds)} episodes x {steps} control steps, "
        f"{rounds} round(s)\n"
    )
    width = max(len(n) for n in rows)
    print(f"{'path':<{width}}  {'wall s':>8}  {'us/ep-step':>10}  {'rollouts is x faster':>20}  {'max |diff|':>10}")
    for name, row in rows.items():
        print(
            f"{name:<{width}}  {row['wall_s']:>8.2f}  {row['us_per_episode_step']:>10.1f}  "
            f"{row['batched_speedup']:>20.1f}  {row['max_abs_metric_diff']:>10.3g}"
        )
    batch_runs = times[names[0]]
    print(
        f"batch: mean of {len(batch_runs)} runs ({min(batch_runs):.2f} .. {max(batch_runs):.2f} s); array path: "
        f"the sum of its {rounds} chunks, each run after a batch. Per round (the chunk scaled to {len(seeds)} "
        f"episodes over that round's batch): {', '.join(f'{x:.1f}' for x in per_round)}"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / ("bench_rollouts_reduce.json" if args.reduce else "bench_rollouts.json")
    info = {
        "kept": "metrics (summarize)" if args.reduce else "trajectories",
        "policy": args.policy,
        "scenario": args.scenario,
        "dt": env.config.dt,
        "episodes": len(seeds),
        "steps_per_episode": steps,
        "rounds": rounds,
        "rows": rows,
        "cpus": os.cpu_count(),
        "loadavg": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
    }
    path.write_text(json.dumps(info, indent=2))
    print(f"wrote {path}")
    bad = {n: d for n, d in diffs.items() if not d <= args.atol}
    assert not bad, f"the episodes differ from the batched ones by more than {args.atol:g}: {bad}"


if __name__ == "__main__":
    main()
