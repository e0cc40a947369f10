"""Multi-agent PPO with TorchRL on ptc-env through ``PettingZooWrapper`` (pip install 'ptc-env[torchrl]').

    python examples/torchrl_ppo.py --quick                  # a tiny task, 2 PPO updates
    python examples/torchrl_ppo.py --scenario ring --iterations 100

TorchRL's multi-agent recipe (its MAPPO/IPPO tutorial): the followers are one group, ``"follower"``, whose
tensors have an agent dimension; the actor and the critic are ``MultiAgentMLP``s with ``share_params=True``
(parameter sharing) and ``centralised=False`` (each follower sees only its own row: IPPO, distributed like
the paper's protocols; ``--centralised-critic`` gives MAPPO's critic). The env emits float32 observations
(``obs_dtype="float32"``), so the networks stay float32, and so is its action Box (the env applies actions
in float64). Writes ``progress.csv``, ``eval.json`` (the deterministic return on fixed seeds
before and after training) and ``policy.pt`` (the actor's state dict) into ``--out``, and prints where.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import torch

import ptc_env

GROUP = "follower"
# What torch learns on: float32 observations and a normalized action box.
LEARNING: dict[str, Any] = {"action_bound": 10.0, "normalize_actions": True, "obs_dtype": "float32"}
# The quick task: the smoke-test scenario (a ring of 3 single integrators, 12 control steps per episode).
QUICK_ENV: dict[str, Any] = {"scenario": "smoke", **LEARNING}
# The SB3 training env's settings (hyperparams/ppo.yaml), for a named scenario.
TRAIN_ENV: dict[str, Any] = {
    "dt": 0.1,
    "t_f": 5.0,
    "horizon": 6.0,
    "integrator": "exact",
    "initial_state": "uniform",
    **LEARNING,
}


def make_env(env_config: dict[str, Any], seed: int = 0):
    """ptc-env's ParallelEnv in TorchRL's ``PettingZooWrapper`` (all followers in one group, no action mask:
    every follower acts at every step), with the episode return summed per follower."""
    from torchrl.envs import PettingZooWrapper, RewardSum, TransformedEnv

    base = PettingZooWrapper(env=ptc_env.parallel_env(**env_config), use_mask=False)
    env = TransformedEnv(base, RewardSum(in_keys=[base.reward_key], out_keys=[(GROUP, "episode_reward")]))
    env.set_seed(seed)
    return env


def make_modules(env, hidden: int = 64, centralised_critic: bool = False):
    """(actor, critic): shared-parameter MultiAgentMLPs; the actor a TanhNormal on the [-1, 1] action box."""
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal, ValueOperator

    n_agents = len(env.group_map[GROUP])
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    act_spec = env.full_action_spec[GROUP, "action"]
    mlp = dict(n_agents=n_agents, share_params=True, depth=2, num_cells=hidden, activation_class=nn.Tanh)
    actor_net = nn.Sequential(
        MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=2 * act_spec.shape[-1], centralised=False, **mlp),
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        spec=act_spec,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": act_spec.space.low, "high": act_spec.space.high},
        return_log_prob=True,
    )
    critic = ValueOperator(
        MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=1, centralised=centralised_critic, **mlp),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "state_value")],
    )
    return actor, critic


def _max_steps(env) -> int:
    return env.base_env._env.config.max_steps  # the wrapped ParallelEnv's episode length


def deterministic_return(env, actor, seeds: range) -> float:
    """The mean episode return (summed over followers) of the actor's mode, one episode per seed."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    steps = _max_steps(env)
    total = 0.0
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for s in seeds:
            env.set_seed(s)
            td = env.rollout(steps, actor, break_when_any_done=True)
            total += float(td["next", GROUP, "reward"].sum())
    return total / len(seeds)


def train(
    env_config: dict[str, Any],
    *,
    iterations: int,
    seed: int = 0,
    episodes_per_batch: int = 16,
    epochs: int = 4,
    minibatches: int = 4,
    lr: float = 1e-3,
    hidden: int = 64,
    centralised_critic: bool = False,
    eval_seeds: range = range(10_000, 10_016),
    log: bool = True,
) -> dict[str, Any]:
    """PPO (TorchRL's ClipPPOLoss and GAE) for ``iterations`` collector batches; returns the actor, the
    per-iteration rows and the deterministic returns before and after."""
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    torch.manual_seed(seed)
    env = make_env(env_config, seed)
    actor, critic = make_modules(env, hidden, centralised_critic)
    steps = _max_steps(env)
    frames = episodes_per_batch * steps
    collector = Collector(
        env, actor, frames_per_batch=frames, total_frames=frames * iterations, auto_register_policy_transforms=False
    )
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(), batch_size=frames // minibatches
    )
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2, entropy_coeff=0.0)
    loss.set_keys(
        reward=(GROUP, "reward"),
        action=(GROUP, "action"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr)
    eval_env = make_env(env_config, seed)
    before = deterministic_return(eval_env, actor, eval_seeds)
    rows: list[dict[str, Any]] = []
    t0 = time.time()
    for it, data in enumerate(collector, start=1):
        with torch.no_grad():
            loss.value_estimator(
                data, params=loss.critic_network_params, target_params=loss.target_critic_network_params
            )
        buffer.extend(data.reshape(-1))
        for _ in range(epochs):
            for _ in range(minibatches):
                terms = loss(buffer.sample())
                total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 0.5)
                optim.step()
        collector.update_policy_weights_()
        done = data["next", GROUP, "done"].any(-2).squeeze(-1)
        returns = data["next", GROUP, "episode_reward"].sum(-2).squeeze(-1)[done]
        rows.append(
            {
                "iteration": it,
                "frames": it * frames,
                "episode_return_mean": float(returns.mean()) if returns.numel() else float("nan"),
                "loss": float(total.detach()),
                "seconds": round(time.time() - t0, 2),
            }
        )
        if log:
            print(f"iteration {it}: sampled return {rows[-1]['episode_return_mean']:.3f} ({rows[-1]['seconds']:.0f} s)")
    collector.shutdown()
    after = deterministic_return(eval_env, actor, eval_seeds)
    return {"actor": actor, "critic": critic, "rows": rows, "before": before, "after": after}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="the tiny task, 2 PPO updates")
    parser.add_argument("--scenario", default="paper_g2", help="the scenario (default: %(default)s; not with --quick)")
    parser.add_argument("--iterations", type=int, default=None, help="collector batches (default 2 quick, 50)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--centralised-critic", action="store_true", help="MAPPO: the critic sees every follower")
    parser.add_argument("--out", type=Path, default=None, help="default runs/torchrl_ppo_<scenario>")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    args = parser.parse_args()
    iterations = args.iterations if args.iterations is not None else (2 if args.quick else 50)
    if iterations < 1:
        parser.error(f"--iterations must be an integer >= 1; got {iterations}")
    env_config = dict(QUICK_ENV) if args.quick else {"scenario": args.scenario, **TRAIN_ENV}
    out = args.out or Path("runs") / f"torchrl_ppo_{env_config['scenario']}{'_quick' if args.quick else ''}"
    if out.exists() and any(out.iterdir()):
        if not args.overwrite:
            sys.exit(f"--out {out} is not empty; pass --overwrite to replace it")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    res = train(
        env_config,
        iterations=iterations,
        seed=args.seed,
        hidden=32 if args.quick else 64,
        centralised_critic=args.centralised_critic,
    )
    with open(out / "progress.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(res["rows"][0]))
        writer.writeheader()
        writer.writerows(res["rows"])
    summary = {"env_config": env_config, "before": res["before"], "after": res["after"], "iterations": res["rows"]}
    (out / "eval.json").write_text(json.dumps(summary, indent=2, default=list))
    torch.save(res["actor"].state_dict(), out / "policy.pt")
    print(f"deterministic return on 16 fixed episodes: {res['before']:.3f} before, {res['after']:.3f} after")
    print(f"wrote progress.csv, eval.json, policy.pt to {out}")


if __name__ == "__main__":
    main()
