"""Train PPO (one policy shared by all followers) and compare it with the paper's TBG protocols.

    python examples/train_and_compare.py                     # ~10 min on 2 cores
    python examples/train_and_compare.py --timesteps 1e6     # a quick look
    python examples/train_and_compare.py --residual-timesteps 3e6   # also learn a correction to tbg_linear

Training: paper_g2's graph (8 followers, n = 3) with random initial states U(-2, 2), the control period
dt = 0.1 (60 steps per episode, t_f = 5, horizon 1.2 t_f), the exact zero-order hold of the chain, the
paper's one-step buffer, |v| <= 10, and the paper's disturbance alpha_i (1 + sin 5t), alpha_i ~ U(0, 1)
(so the easy alpha ~ 0 episodes are in the training distribution too). Evaluation: the learned policy,
tbg_linear (eq. controller_lin), tbg_robust (eq. stc_control) and v = 0 on the same seeded episodes,
with and without the disturbance, on the training graph and on unseen ones (paper_g1; a ring of 50 and
of 200 followers; another prescribed time t_f = 3) - the observation is local, so the same network runs
on any N. Every policy gets the same actuator bound |v| <= 10.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from baselines.harness.evaluate import evaluate
from baselines.rl.train import train

TRAIN_ENV = dict(
    dt=0.1,
    t_f=5.0,
    horizon=6.0,
    integrator="exact",
    action_bound=10.0,
    normalize_actions=True,
    initial_state="uniform",
    disturbance="paper",
)
EVAL_ENV = dict(dt=0.1, t_f=5.0, horizon=6.0, integrator="exact", action_bound=10.0)
SCENARIOS = [
    "paper_g2:initial_state=uniform",  # the training graph
    "paper_g1:initial_state=uniform",  # unseen graph
    "ring:order=3,n_followers=50,initial_range=[-2,2]",  # unseen graph and N
    "ring:order=3,n_followers=200,initial_range=[-2,2]",  # N = 200
    "paper_g2:initial_state=uniform,t_f=3.0,horizon=3.6",  # unseen prescribed time
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--timesteps", type=float, default=12e6, help="PPO slot-steps (default 12e6: ~8 min on 2 cores)")
    ap.add_argument("--residual-timesteps", type=float, default=0, help="also train a residual PPO on tbg_linear")
    ap.add_argument("--residual-base", default="tbg_linear")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/train_and_compare")
    ap.add_argument("--run", help="skip training: evaluate this existing run folder")
    ap.add_argument("--residual-run", help="skip the residual training: evaluate this existing residual run folder")
    args = ap.parse_args()
    out = Path(args.out)

    t0 = time.time()
    run = (
        Path(args.run)
        if args.run
        else train(
            "ppo",
            scenario="paper_g2",
            timesteps=int(args.timesteps),
            n_envs=16,
            seed=args.seed,
            out=out / "runs" / "ppo_paper_g2",
            overwrite=True,  # the example regenerates its runs
            **TRAIN_ENV,
        )
    )
    policies = [str(run)]
    if args.residual_run:
        policies.append(args.residual_run)
    elif args.residual_timesteps > 0:
        res = train(
            "ppo",
            scenario="paper_g2",
            timesteps=int(args.residual_timesteps),
            n_envs=16,
            seed=args.seed,
            out=out / "runs" / f"ppo_residual_{args.residual_base}",
            overwrite=True,
            residual=args.residual_base,
            hyperparams={"policy_kwargs": {"log_std_init": -2.0}},
            **TRAIN_ENV,
        )
        policies.append(str(res))
    t1 = time.time()
    policies += ["tbg_linear", "tbg_robust", "zero"]
    result = evaluate(
        policies,
        scenario=SCENARIOS,
        episodes=args.episodes,
        seed=args.seed,
        disturbances=["none", "paper"],
        tol=1e-2,
        out=out / "comparison",
        **EVAL_ENV,
    )
    t2 = time.time()
    print(result.markdown())
    print(f"\ntraining {t1 - t0:.0f} s, evaluation {t2 - t1:.0f} s")
    print(f"table:   {out / 'comparison' / 'summary.md'} (and summary.csv, episodes.csv)")
    print(f"figures: {out / 'comparison' / 'figures'}")
    print(f"run:     {run}")


if __name__ == "__main__":
    main()
