"""Throughput of this tree against another checkout of the project, side by side in one run.

    git worktree add /tmp/base <commit>
    python benchmarks/bench_side_by_side.py --baseline /tmp/base [--rounds 5] [--out results/bench]

Each round runs the same measurement code, in a fresh subprocess per tree, alternating the trees so
that a busy machine slows both alike; the table gives the medians and the ratio this / baseline.

* ParallelEnv: paper_g2 (N = 8, n = 3), one physics step per control step, prebuilt action dict;
* PTCVecEnv: paper_g2 at dt = 1e-3, B = 128 (1,024 slots), zero actions;
* rollout: tbg_linear episode prefixes of 10,000 steps on paper_g2 (dt = 1e-4) through ``ptc_env.rollout``
  with the policy itself, per control step (the array path where the tree has it), the best of 5;
* the disturbed task (``consensus_disturbed_v0``: RK4, 50 substeps per control step): the PTCVecEnv step at
  16 x 8 (the training batch), ``ptc_env.rollouts`` of 100 ``tbg_sampled`` episodes, and PPO training with
  the shipped disturbance-gain residual's settings (153,600 slot-steps with its evaluations; torch and SB3
  imported before the clock starts), end to end;
* the nominal core: ``bench_env.bench_core`` at N = 8 x B = 12,500 (agent-steps/s);
* first step: a fresh process's first disturbed control step (imports done; the compiled loop loaded from
  its on-disk cache where the tree has one), in ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

PROBE = r"""
import sys, time, json
sys.path.insert(0, sys.argv[1])  # the tree measured: its ptc_env and baselines
sys.path.insert(1, sys.argv[2])  # this tree's benchmarks: the same measuring code for both trees
import numpy as np
import ptc_env
from baselines.registry import make_policy
from baselines.rl.vec_env import PTCVecEnv
from bench_env import bench_parallel_env as parallel_env

def vec_env(B=128, steps=300):
    v = PTCVecEnv(n_envs=B, seed=0, scenario="paper_g2", dt=1e-3, action_bound=10.0, normalize_actions=True,
                  obs_dtype="float64")  # one dtype for every tree
    v.reset()
    a = np.zeros((v.num_envs, 1))
    t0 = time.perf_counter()
    for _ in range(steps):
        v.step(a)
    return v.num_envs * steps / (time.perf_counter() - t0)

def rollout(steps=10000, repeats=5):
    env = ptc_env.parallel_env(scenario="paper_g2")
    policy = make_policy("tbg_linear", env)
    ptc_env.rollout(env, policy, seed=0, max_steps=500)  # warm-up
    best = float("inf")
    for _ in range(repeats):  # the best of a few episode prefixes: the step's own cost, not the machine's noise
        t0 = time.perf_counter()
        ptc_env.rollout(env, policy, seed=0, max_steps=steps)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
    return best

def first_step():
    from ptc_env.tasks import get_task
    env = PTCVecEnv(get_task("consensus_disturbed_v0").make_config(), n_envs=16, seed=0)
    env.reset()
    a = np.zeros((env.num_envs, 1))
    t0 = time.perf_counter()
    env.step(a)
    return (time.perf_counter() - t0) * 1e3

def disturbed_vec_env(steps=200):
    from ptc_env.tasks import get_task
    env = PTCVecEnv(get_task("consensus_disturbed_v0").make_config(), n_envs=16, seed=0)
    env.reset()
    a = np.zeros((env.num_envs, 1))
    env.step(a)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return (time.perf_counter() - t0) / steps * 1e6

def disturbed_rollouts(episodes=100):
    from ptc_env.tasks import get_task
    config = get_task("consensus_disturbed_v0").make_config()
    policy = make_policy("tbg_sampled", ptc_env.parallel_env(config=config))
    t0 = time.perf_counter()
    ptc_env.rollouts(config, policy, list(range(episodes)))
    return time.perf_counter() - t0

def ppo_fps(timesteps=153_600):
    import tempfile
    import stable_baselines3, torch._dynamo  # noqa: F401 - imported before the clock starts: a per-process cost
    from baselines.rl.train import train
    gain = {"residual_form": "disturbance_gain", "residual_history": 3, "residual_scale": 4.0,
            "residual_features": [], "residual_network_fields": ["tau"], "residual_show_estimates": False,
            "env": {"reward": {"w_pre": 0.0, "w_post": 30.0, "w_effort": 0.01}}, "eval": {"every": 250_000},
            "algo": {"policy_kwargs": {"log_std_init": -2.0}}}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train("ppo", task="consensus_disturbed_v0", residual="tbg_sampled", timesteps=timesteps, seed=0,
              out=f"{tmp}/run", hyperparams=gain, progress=False, verbose=0)
        return timesteps / (time.perf_counter() - t0)

def nominal_core():
    from bench_env import bench_core
    from ptc_env import graphs
    return bench_core(graphs.paper_g2(), 12_500)

first = first_step()
print(json.dumps({"parallel_env": parallel_env(), "vec_env": vec_env(), "rollout_us": rollout(),
                  "disturbed_vec_env_us": disturbed_vec_env(), "disturbed_rollouts_s": disturbed_rollouts(),
                  "ppo_fps": ppo_fps(), "nominal_core": nominal_core(), "first_step_ms": first}))
"""

METRICS = {
    "parallel_env": "ParallelEnv env.step/s",
    "vec_env": "PTCVecEnv agent-steps/s (1,024 slots)",
    "rollout_us": "rollout tbg_linear, us per control step",
    "disturbed_vec_env_us": "disturbed PTCVecEnv step 16 x 8, us",
    "disturbed_rollouts_s": "disturbed rollouts, 100 tbg_sampled episodes, s",
    "ppo_fps": "PPO on the disturbed task, slot-steps/s",
    "nominal_core": "nominal core N = 8 x B = 12,500, agent-steps/s",
    "first_step_ms": "first disturbed control step of a process, ms",
}


def measure(tree: Path) -> dict[str, float]:
    here = Path(__file__).resolve().parent
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(tree), str(here)], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _commit(tree: Path) -> str | None:
    """The checkout's commit (``git rev-parse HEAD``, with ``+changes`` for a dirty tree), or None outside git."""
    try:
        sha = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(tree), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True)  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    return sha.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--baseline", required=True, help="path of the other checkout (e.g. a git worktree)")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--out", default="results/bench")
    args = p.parse_args(argv)
    here, base = Path(__file__).resolve().parents[1], Path(args.baseline).resolve()
    if not (base / "ptc_env").is_dir():
        print(f"error: --baseline {base} has no ptc_env/ package", file=sys.stderr)
        return 2
    runs: dict[str, list[dict[str, float]]] = {"this": [], "baseline": []}
    for k in range(args.rounds):
        for name, tree in (("baseline", base), ("this", here)) if k % 2 == 0 else (("this", here), ("baseline", base)):
            runs[name].append(measure(tree))
        print(f"round {k + 1}/{args.rounds} done", file=sys.stderr)
    med = {name: {m: statistics.median(r[m] for r in rs) for m in METRICS} for name, rs in runs.items()}
    print("| what | baseline | this | this / baseline |\n|---|---:|---:|---:|")
    for m, label in METRICS.items():
        b, t = med["baseline"][m], med["this"][m]
        print(f"| {label} | {b:,.1f} | {t:,.1f} | {t / b:.2f} |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "side_by_side.json"
    info = {"baseline": str(base), "baseline_commit": _commit(base), "this_commit": _commit(here)}
    path.write_text(json.dumps({**info, "medians": med, "runs": runs}, indent=2))
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
