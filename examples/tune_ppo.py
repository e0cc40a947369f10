"""Ray Tune over the project's train(): PPO learning rate x task, one run folder per trial (pip install
'ptc-env[rl,rllib]').

    python examples/tune_ppo.py --quick                         # 2 tiny trials on this machine
    python examples/tune_ppo.py --samples 2                     # 2 scenarios x 2 sampled learning rates
    python examples/tune_ppo.py --address auto --out /shared/runs/tune_ppo   # the same on a Ray cluster

Each trial is ``train(...)`` with the trial's configuration; its run folder is ``<out>/trial_<id>/run``
(``ptc-env evaluate --policy <it>`` loads it) and ``<out>/trials.csv`` has one row per trial. On a
cluster, ``--out`` must be a folder every node writes to (a shared filesystem) and every node needs this
package installed. Prints the best trial and where it wrote.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from baselines.rl.tune import tune_train
from ptc_env import make_config

# The quick task: the smoke-test scenario (a ring of 3 single integrators, 12 control steps per episode),
# and a one-rollout run. The hyperparameter file's env sets the paper task's clock (t_f = 5 s): the quick
# trials keep the scenario's.
QUICK_SCENARIO = "smoke"
_SMOKE = make_config(QUICK_SCENARIO)
QUICK_ENV = {"t_f": _SMOKE.t_f, "horizon": _SMOKE.horizon}
QUICK_HP = {"n_envs": 2, "n_steps": 12, "batch_size": 72, "n_epochs": 2, "eval.episodes": 4, "checkpoint_every": 0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="2 tiny trials (a learning-rate grid on a 3-agent ring)")
    parser.add_argument("--samples", type=int, default=2, help="learning rates sampled per scenario (default 2)")
    parser.add_argument("--timesteps", type=float, default=None, help="per trial (default 144 quick, 5e5)")
    parser.add_argument("--address", default=None, help="a running Ray cluster (default: start Ray locally)")
    parser.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray (default 2; one per trial)")
    parser.add_argument("--out", type=Path, default=None, help="default runs/tune_ppo (runs/tune_ppo_quick)")
    parser.add_argument("--overwrite", action="store_true", help="replace an earlier experiment in --out")
    args = parser.parse_args()
    if args.samples < 1:
        parser.error(f"--samples must be an integer >= 1; got {args.samples}")
    from ray import tune

    if args.quick:
        space = {
            "scenario": QUICK_SCENARIO,
            "timesteps": args.timesteps or 144,
            "seed": 0,
            "hyperparams": {**QUICK_HP, "learning_rate": tune.grid_search([3e-4, 1e-3])},
            "env": QUICK_ENV,
        }
        samples = 1
    else:
        space = {
            "scenario": tune.grid_search(["paper_g2", "ring"]),
            "timesteps": args.timesteps or 5e5,
            "seed": tune.randint(0, 10_000),
            "hyperparams": {"learning_rate": tune.loguniform(1e-4, 1e-3)},
        }
        samples = args.samples
    out = args.out or Path("runs") / ("tune_ppo_quick" if args.quick else "tune_ppo")
    grid = tune_train(
        space,
        out=out,
        num_samples=samples,
        address=args.address,
        num_cpus=None if args.address else args.cpus,
        overwrite=args.overwrite,
        verbose=0,
    )
    if grid.errors:
        print(f"{len(grid.errors)} trial(s) failed; the first: {grid.errors[0]}")
    best = grid.get_best_result()
    cfg = best.config
    print(
        f"best trial: {cfg['scenario']}, learning_rate {cfg['hyperparams']['learning_rate']:.3g}: mean return "
        f"{best.metrics['mean_return']:.3f}, median ||e(t_f)|| {best.metrics['median_e_tf']:.3g}; run folder "
        f"{Path(best.path) / 'run'}"
    )
    print(f"wrote {len(grid)} run folders and trials.csv to {out.resolve()}")


if __name__ == "__main__":
    main()
