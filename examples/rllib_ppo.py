"""Multi-agent PPO with RLlib: one policy shared by every follower (pip install 'ptc-env[rllib,plots]').

    python examples/rllib_ppo.py --quick                        # a tiny task, 2 iterations
    python examples/rllib_ppo.py --scenario paper_g2 --iterations 200 --num-env-runners 1
    python examples/rllib_ppo.py --address auto                 # on a running Ray cluster

The env is built in each env runner from a plain config dict through Ray's registry
(``baselines.rl.rllib.make_env``); the shared module is evaluated deterministically on fixed seeds
before and after training with the project's own metrics. Writes ``progress.csv`` (one row per
iteration), ``eval.json``, RLlib's checkpoint (``checkpoint/``) and ``episode.png`` (``render()`` of one
evaluation episode, through RLlib's wrapper) into ``--out``, and prints where.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import time
from pathlib import Path

from baselines.rl.rllib import RLlibPolicy, default_env_config, evaluate, make_env, ppo_config

# The quick task: the smoke-test scenario (a ring of 3 single integrators, 12 control steps per episode),
# with the learning settings RLlib's PPO needs.
QUICK_ENV = {"scenario": "smoke", "normalize_actions": True, "obs_dtype": "float32"}


def render_episode(algo, env_config: dict, path: Path, seed: int) -> Path | None:
    """One deterministic episode in the RLlib-wrapped env with ``render_mode="rgb_array"``, its figure saved."""
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib is not installed: no episode.png; pip install 'ptc-env[plots]')")
        return None
    env = make_env({**env_config, "render_mode": "rgb_array"})
    policy = RLlibPolicy.from_algorithm(algo, env.par_env)
    obs, _ = env.reset(seed=seed)
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(policy(obs))
        done = term["__all__"] or trunc["__all__"]
    plt.imsave(path, env.render())
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="the tiny task, 2 iterations")
    parser.add_argument("--scenario", default="paper_g2", help="the scenario (default: %(default)s; not with --quick)")
    parser.add_argument("--iterations", type=int, default=None, help="training iterations (default 2 quick, 20)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-env-runners", type=int, default=0, help="0: sample in this process (default)")
    parser.add_argument("--lr", type=float, default=None, help="learning rate (default 1e-3 quick, 3e-4)")
    parser.add_argument("--address", default=None, help="a running Ray cluster (default: start Ray locally)")
    parser.add_argument("--out", type=Path, default=None, help="default runs/rllib_ppo_<scenario>")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    args = parser.parse_args()
    iterations = args.iterations if args.iterations is not None else (2 if args.quick else 20)
    if iterations < 1:
        parser.error(f"--iterations must be an integer >= 1; got {iterations}")
    env_config = dict(QUICK_ENV) if args.quick else default_env_config(args.scenario)
    out = args.out or Path("runs") / f"rllib_ppo_{env_config['scenario']}{'_quick' if args.quick else ''}"
    if out.exists() and any(out.iterdir()):
        if not args.overwrite:
            sys.exit(f"--out {out} is not empty; pass --overwrite to replace it")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)

    import ray

    ray.init(address=args.address) if args.address else ray.init(num_cpus=2, include_dashboard=False)
    quick = {"episodes_per_batch": 16, "hidden": (32, 32)} if args.quick else {}
    lr = args.lr if args.lr is not None else (1e-3 if args.quick else 3e-4)
    config = ppo_config(env_config, seed=args.seed, num_env_runners=args.num_env_runners, lr=lr, **quick)
    algo = config.build_algo()
    t0 = time.time()
    before = evaluate(algo)
    rows = []
    for it in range(1, iterations + 1):
        result = algo.train()
        runners = result["env_runners"]
        rows.append(
            {
                "iteration": it,
                "env_steps": int(result["num_env_steps_sampled_lifetime"]),
                "episode_return_mean": float(runners["episode_return_mean"]),
                "seconds": round(time.time() - t0, 2),
            }
        )
        print(f"iteration {it}: sampled return {rows[-1]['episode_return_mean']:.3f} ({rows[-1]['seconds']:.0f} s)")
    after = evaluate(algo)
    with open(out / "progress.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (out / "eval.json").write_text(
        json.dumps({"env_config": env_config, "before": before, "after": after, "iterations": rows}, indent=2)
    )
    algo.save_to_path(str((out / "checkpoint").resolve()))
    figure = render_episode(algo, env_config, out / "episode.png", seed=10_000)
    algo.stop()
    ray.shutdown()
    print(
        f"deterministic evaluation ({after['episodes']} episodes): mean return {before['mean_return']:.3f} before, "
        f"{after['mean_return']:.3f} after; median ||e(t_f)|| {before['median_e_tf']:.3g} -> {after['median_e_tf']:.3g}"
    )
    print(f"wrote progress.csv, eval.json, checkpoint/{', episode.png' if figure else ''} to {out}")


if __name__ == "__main__":
    main()
