"""The headline benchmark: learned policies against every TBG protocol and local comparator, task by task.

    python examples/train_and_compare.py                 # evaluate the shipped runs (benchmarks/results/runs)
    python examples/train_and_compare.py --train         # retrain them first (3 seeds per method, ~30 min each)
    python examples/train_and_compare.py --train --methods ppo_gain_tbg_sampled --seeds 1 --no-eval   # one run
    python examples/train_and_compare.py --quick         # a reduced version in a few minutes (not benchmark numbers)
    python examples/train_and_compare.py --replot --out benchmarks/results/headline   # figures and tables again

Learned methods are trained on the headline tasks only (``TRAIN_PLAN``: task -> method -> how), with the
versioned hyperparameters of ``baselines/rl/hyperparams/ppo.yaml`` (its ``tasks:`` section), seeds 0, 1, 2,
into ``<runs>/<task>/<method>/seed<k>``; the generalization tasks reuse the models of their ``train_task``.
A scripted protocol whose gains were tuned on a training task (``TUNED``, on episodes that are not the
task's) joins the protocols on that task and on the tasks that reuse its models.
Every task is then evaluated with :func:`baselines.harness.benchmark.run_benchmark` on its own frozen
episodes: ``<out>/<task>/summary.{md,csv,json}``, ``episodes.csv``, ``curves.csv``, ``figures/``, and all
tables in ``<out>/headline.md``. ``--replot`` draws the figures and writes the tables again from those files
(:func:`baselines.harness.benchmark.replot`), evaluating nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from baselines.harness.benchmark import default_policies, replot, run_benchmark
from baselines.harness.pages import write_pages
from ptc_env.tasks import TASKS, get_task

#: task -> method name -> train() keyword arguments (the rest comes from the hyperparameter file's task section)
TRAIN_PLAN: dict[str, dict[str, dict]] = {
    "consensus_disturbed_v0": {
        "ppo_residual_tbg_sampled": dict(algo="ppo", residual="tbg_sampled"),
        # the same with a reward on the error after t_f only, a tenth of the effort weight, less exploration
        "ppo_residual_tbg_sampled_post": dict(
            algo="ppo",
            residual="tbg_sampled",
            hyperparams={
                "env": {"reward": {"w_pre": 0.0, "w_post": 30.0, "w_effort": 0.001}},
                "algo": {"policy_kwargs": {"log_std_init": -2.0}},
            },
        ),
        # a gain on the agent's own disturbance estimates (zero where the model is right: exact on the nominal
        # task by construction), scheduled by a network of tau alone (the same map on any graph and size)
        "ppo_gain_tbg_sampled": dict(
            algo="ppo",
            residual="tbg_sampled",
            hyperparams={
                "timesteps": 3_000_000,
                "residual_form": "disturbance_gain",
                "residual_history": 3,
                "residual_scale": 4.0,
                "residual_features": [],
                "residual_network_fields": ["tau"],
                "residual_show_estimates": False,
                "env": {"reward": {"w_pre": 0.0, "w_post": 30.0, "w_effort": 0.01}},
                "eval": {"every": 250_000},
                "algo": {"policy_kwargs": {"log_std_init": -2.0}},
            },
        ),
        # the same residual with SAC (its settings: the tasks section of sac.yaml)
        "sac_gain_tbg_sampled": dict(algo="sac", residual="tbg_sampled"),
    },
    "consensus_delayed_v0": {
        "ppo_residual_tbg_linear": dict(algo="ppo", residual="tbg_linear"),
        # a residual with memory (sb3-contrib's RecurrentPPO: one LSTM state per agent) on the delay-aware
        # protocol; its settings: the tasks section of recurrent_ppo.yaml
        "rppo_residual_tbg_sampled_delay": dict(algo="recurrent_ppo", residual="tbg_sampled_delay"),
        # the same on the protocol with its end-game horizon tuned on this task's training seeds
        # (research/delay_horizon.py), with a quarter of the reach: the exploration noise in v shrinks with it
        "rppo_residual_tbg_sampled_delay_mh50": dict(
            algo="recurrent_ppo",
            residual="tbg_sampled_delay",
            gains={"min_horizon": 50},
            hyperparams={"residual_scale": 0.25},
        ),
        # its memoryless twin (PPO, an MLP on the row and the one-step estimate): does the memory matter?
        "ppo_residual_tbg_sampled_delay_mh50": dict(
            algo="ppo",
            residual="tbg_sampled_delay",
            gains={"min_horizon": 50},
            hyperparams={
                "residual_scale": 0.25,
                "env": {"reward": {"w_pre": 0.0, "w_post": 30.0, "w_effort": 0.01}},
                "algo": {"policy_kwargs": {"log_std_init": -3.0}},
            },
        ),
    },
    # The tasks that break an assumption (their settings: the tasks sections of ppo.yaml and recurrent_ppo.yaml):
    # a residual on the task's tuned scripted row, and PPO from scratch (v = 50 a, the network alone).
    "consensus_noisy_v0": {
        "ppo_residual_tbg_sampled_kf": dict(algo="ppo", residual="tbg_sampled_kf"),
        # memory where it can filter what the Kalman filter leaves (recurrent_ppo.yaml's section)
        "rppo_residual_tbg_sampled_kf": dict(algo="recurrent_ppo", residual="tbg_sampled_kf"),
        "ppo_scratch": dict(algo="ppo", hyperparams={"algo": {"policy_kwargs": {"log_std_init": -3.0}}}),
    },
    "consensus_saturated_v0": {
        # the residual on the unaware plan: can a network learn to plan within the bound? (the aware plan,
        # tbg_sampled_sat, solves a bounded least squares per agent and step: too slow to train on)
        "ppo_residual_tbg_sampled": dict(algo="ppo", residual="tbg_sampled"),
        "ppo_scratch": dict(algo="ppo", hyperparams={"algo": {"policy_kwargs": {"log_std_init": -3.0}}}),
    },
    "consensus_outage_v0": {
        "ppo_residual_tbg_sampled_delay_mh30": dict(
            algo="ppo", residual="tbg_sampled_delay", gains={"min_horizon": 30}
        ),
        # a quarter of the reach: the same correction where it helps, a quarter of the harm where it does not
        "ppo_residual_tbg_sampled_delay_mh30_r025": dict(
            algo="ppo", residual="tbg_sampled_delay", gains={"min_horizon": 30}, hyperparams={"residual_scale": 0.25}
        ),
        "ppo_scratch": dict(algo="ppo", hyperparams={"algo": {"policy_kwargs": {"log_std_init": -3.0}}}),
        # the same network alone for 20 M slot-steps: is 3 M a plateau or a budget?
        "ppo_scratch_20m": dict(
            algo="ppo",
            hyperparams={
                "timesteps": 20_000_000,
                "eval": {"every": 1_000_000},
                "algo": {"policy_kwargs": {"log_std_init": -3.0}},
            },
        ),
    },
    "consensus_held_input_v0": {
        "ppo_residual_tbg_sampled_robust_s4": dict(
            algo="ppo", residual="tbg_sampled_robust", gains={"slopes": 4, "gain_adaptation": False}
        ),
        "ppo_scratch": dict(algo="ppo", hyperparams={"algo": {"policy_kwargs": {"log_std_init": -3.0}}}),
    },
}
#: scripted protocols with gains tuned on a training task's tuning episodes (not its evaluation seeds), shown
#: on that task and on the tasks that reuse its models: the strongest scripted baseline there
TUNED: dict[str, tuple[str, ...]] = {
    "consensus_delayed_v0": ("tbg_sampled_delay:min_horizon=50",),  # python research/delay_horizon.py
    # on their validation episodes: python research/task_baselines.py
    "consensus_outage_v0": ("tbg_sampled_delay:min_horizon=30",),
    "consensus_held_input_v0": ("tbg_sampled_robust:slopes=4,gain_adaptation=False",),
    "consensus_noisy_v0": ("tbg_sampled_kf",),  # its defaults: python research/noise.py
    "consensus_saturated_v0": ("tbg_sampled_sat",),  # margin 1: python research/saturation.py
}
#: explicit cross-task evaluations: models of another training task, labelled with it in the table
ALSO_FROM: dict[str, tuple[str, ...]] = {"consensus_nominal_v0": ("consensus_disturbed_v0",)}
SEEDS = (0, 1, 2)
#: --quick's training budget per algorithm (SAC's one gradient step per transition is ~80x slower per step)
QUICK_STEPS = {"ppo": 60_000, "sac": 6_000, "td3": 6_000, "recurrent_ppo": 30_000}
RUNS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "runs"


def methods_for(task_name: str, runs: Path) -> list[str]:
    """The learned method folders under ``runs`` trained on ``task_name``'s training task (and on the tasks of
    ``ALSO_FROM``)."""
    sources = (get_task(task_name).train_task, *ALSO_FROM.get(task_name, ()))
    folders = [runs / src / m for src in sources for m in TRAIN_PLAN.get(src, {})]
    return [str(f) for f in folders if f.is_dir() and any((c / "model.zip").is_file() for c in f.iterdir())]


def write_headline(out: Path, quick: bool = False) -> Path:
    """``<out>/headline.md``: the summary.md of every task evaluated under ``out`` so far, in the registry's
    order, each under its name."""
    tables = [
        f"## {name}\n\n" + (out / name / "summary.md").read_text()
        for name in TASKS
        if (out / name / "summary.md").is_file()
    ]
    path = out / "headline.md"
    path.write_text(
        ("(quick: reduced training and 20 episodes; not the benchmark's numbers)\n\n" if quick else "")
        + "\n".join(tables)
    )
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--train", action="store_true", help="(re)train every method of TRAIN_PLAN first")
    ap.add_argument(
        "--methods",
        nargs="+",
        help="with --train: only these methods of TRAIN_PLAN (of every task that has them, or of --tasks)",
    )
    ap.add_argument("--seeds", nargs="+", type=int, help=f"with --train: only these seeds (default {list(SEEDS)})")
    ap.add_argument("--no-eval", action="store_true", help="with --train: train only, evaluate nothing")
    ap.add_argument(
        "--quick", action="store_true", help="one seed, 60k PPO / 6k SAC steps, 20 episodes, the disturbed task only"
    )
    ap.add_argument("--runs", default=str(RUNS), help=f"the run folders (default {RUNS})")
    ap.add_argument(
        "--tasks", nargs="*", help="train (with --train) and evaluate only these tasks (default: every task)"
    )
    ap.add_argument("--out", default="results/train_and_compare", help="results folder")
    ap.add_argument("--replot", action="store_true", help="only draw the figures and write the tables of --out again")
    args = ap.parse_args()
    out, runs = Path(args.out), Path(args.runs)
    if args.quick:
        runs = out / "runs"
    tasks = args.tasks or (["consensus_disturbed_v0"] if args.quick else list(TASKS))
    for name in tasks:
        get_task(name)  # a clear error for a wrong name before anything runs
    if args.replot:
        for name in tasks:
            if (out / name / "summary.json").is_file():
                replot(out / name)
        publish(out, quick=args.quick)
        return
    known = {m for plan in TRAIN_PLAN.values() for m in plan}
    unknown = sorted(set(args.methods or ()) - known)
    if unknown:
        ap.error(f"--methods: unknown {unknown}; choose from {sorted(known)}")

    t0 = time.time()
    if args.train or args.quick:
        from baselines.rl.train import train

        for task_name, plan in TRAIN_PLAN.items():
            if (args.quick or args.tasks) and task_name not in tasks:
                continue
            for method, kw in plan.items():
                if args.methods and method not in args.methods:
                    continue
                for seed in SEEDS[:1] if args.quick else (args.seeds or SEEDS):
                    hp = dict(kw.get("hyperparams") or {})
                    if args.quick:
                        hp.update({"eval.every": 20_000, "eval.episodes": 8})
                    train(
                        kw["algo"],
                        task=task_name,
                        residual=kw.get("residual"),
                        residual_gains=kw.get("gains"),
                        timesteps=(QUICK_STEPS[kw["algo"]] if args.quick else None),
                        seed=seed,
                        out=runs / task_name / method / f"seed{seed}",
                        overwrite=True,  # the example regenerates its runs
                        hyperparams=hp or None,
                        progress=False,
                    )
    t1 = time.time()
    if args.no_eval:
        print(f"training {t1 - t0:.0f} s; runs under {runs}")
        return
    for name in tasks:
        task = get_task(name)
        if args.quick:
            task = dataclasses.replace(task, episodes=20)
        policies = default_policies() + list(TUNED.get(task.train_task, ())) + methods_for(name, runs)
        result = run_benchmark(task, policies, out=out / name)
        print(f"## {name}\n\n{result.caption()}\n\n{result.markdown()}\n")
    print(f"training {t1 - t0:.0f} s, evaluation {time.time() - t1:.0f} s")
    publish(out, quick=args.quick)


def publish(out: Path, quick: bool = False) -> None:
    """headline.md, and where ``out`` is the shipped results folder the generated docs pages and the README's
    results block, so that neither can disagree with the files they are read from."""
    print(f"tables:  {write_headline(out, quick)} and {out}/<task>/summary.md (summary.csv, episodes.csv)")
    print(f"figures: {out}/<task>/figures/")
    root = RUNS.parents[2]
    if out.resolve() == (RUNS.parent / "headline").resolve():
        written = write_pages(out, root / "docs", readme=root / "README.md")
        print(f"docs:    {len(written)} generated pages, figures and the README's results block rewritten")


if __name__ == "__main__":
    main()
