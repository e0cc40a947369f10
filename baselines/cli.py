"""The ``ptc-env`` command: simulate one policy, compare all scripted policies, reproduce the paper.

Thin: every subcommand parses its options and calls the library.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

import ptc_env
from ptc_env import metrics


def scenario_config(args: argparse.Namespace) -> dict:
    cfg: dict = {"scenario": args.scenario}
    for name in ("dt", "integrator", "t_f", "n_followers", "order", "comm_delay", "substeps"):
        value = getattr(args, name, None)
        if value is not None:
            cfg[name] = value
    return cfg


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="paper_g2", choices=ptc_env.list_scenarios())
    p.add_argument("--dt", type=float, help="control period [s] (paper presets: 1e-4)")
    p.add_argument("--integrator", choices=["euler", "rk4", "exact"])
    p.add_argument("--t-f", dest="t_f", type=float, help="prescribed time [s] (default 5)")
    p.add_argument("--n-followers", type=int)
    p.add_argument("--order", type=int)
    p.add_argument("--comm-delay", type=int, help="1 = the paper's buffer, 0 = instantaneous")
    p.add_argument("--substeps", type=int)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tol", type=float, default=1e-4, help="consensus tolerance on ||e^f||")


def cmd_simulate(args: argparse.Namespace) -> int:
    from .compare import run_policy

    cfg = scenario_config(args)
    traj = run_policy(args.policy, seed=args.seed, disturbance=args.disturbance, **cfg)
    summary = metrics.summarize(traj, tol=args.tol)
    per_agent = metrics.per_agent_table(traj, tol=args.tol)
    rows = {a: {k: float(v[i]) for k, v in per_agent.items()} for i, a in enumerate(traj.agents)}
    rows["overall"] = summary
    print(f"{args.policy} on {args.scenario} (disturbance: {args.disturbance}, seed {args.seed})\n")
    print(metrics.format_table(rows, index_name="agent"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = [
        traj.save_npz(out / "trajectory.npz"),
        traj.save_csv(out / "trajectory.csv", every=max(1, len(traj.t) // 5000)),
    ]
    (out / "metrics.json").write_text(json.dumps({"overall": summary, "per_agent": rows}, indent=2))
    files.append(out / "metrics.json")
    try:
        from ptc_env.render import plot_trajectory, save_figure

        files.append(
            save_figure(plot_trajectory(traj, title=f"{args.policy} on {args.scenario}"), out / "trajectory.png")
        )
    except ImportError:
        print("(matplotlib not installed: no figure; pip install 'ptc-env[plots]')")
    print("\nwrote:\n" + "\n".join(f"  {f}" for f in files))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .compare import compare

    result = compare(
        args.policies or None,
        disturbances=args.disturbances,
        seed=args.seed,
        tol=args.tol,
        out=Path(args.out),
        **scenario_config(args),
    )
    print(metrics.format_table(result.rows, index_name="policy [disturbance]"))
    print(
        f"\nwrote {len(result.files)} files under {args.out} "
        "(summary.md, summary.csv, summary.json, figures/, trajectories/)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    from .registry import list_policies

    parser = argparse.ArgumentParser(prog="ptc-env", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", help="run one policy on a scenario; print metrics, write trajectory + figure")
    add_scenario_args(p)
    p.add_argument("--policy", default="tbg_linear", choices=list_policies())
    p.add_argument("--disturbance", default="none", choices=["none", "paper", "constant", "sinusoid", "bounded_random"])
    p.add_argument("--out", default="results/simulate")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("compare", help="every scripted policy on one scenario, with and without disturbance")
    add_scenario_args(p)
    p.add_argument("--policies", nargs="*", choices=list_policies(), help="default: all")
    p.add_argument("--disturbances", nargs="+", default=["none", "paper"])
    p.add_argument("--out", default="results/compare")
    p.set_defaults(func=cmd_compare)

    # Subcommands that live with their code; those modules import heavy dependencies (torch, SB3)
    # only inside their command functions, so the CLI stays fast to start.
    for module in ("baselines.experiments.reproduce", "baselines.rl.train", "baselines.evaluate"):
        try:
            importlib.import_module(module).add_subcommand(sub)
        except ModuleNotFoundError as exc:
            if exc.name is None or not module.startswith(exc.name):
                raise

    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
