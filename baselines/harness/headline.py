"""The headline benchmark: learned policies against every TBG protocol and local comparator, task by task.

``ptc-env benchmark`` (or :func:`run`) evaluates the shipped runs (``benchmarks/results/runs``) on every task;
``--train`` retrains them first, ``--quick`` is a reduced version in a few minutes (not benchmark numbers),
``--replot`` draws the figures and writes the tables of ``--out`` again from its files.

Learned methods are trained on the headline tasks only (:data:`TRAIN_PLAN`: task -> method -> how), with the
versioned hyperparameters of ``baselines/rl/hyperparams/*.yaml`` (their ``tasks:`` sections), seeds
:data:`SEEDS`, into ``<runs>/<task>/<method>/seed<k>``; the generalization tasks reuse the models of their
``train_task``. A scripted protocol whose gains were tuned on a task's own tuning or validation episodes
(:data:`TUNED`, never its test episodes) joins the protocols on that task and on the tasks that reuse its
models. Every task is evaluated with :func:`baselines.harness.benchmark.run_benchmark` on its frozen test
episodes: ``<out>/<task>/summary.{md,csv,json}``, ``episodes.csv``, ``curves.csv``, ``figures/``, and all
tables in ``<out>/headline.md``. Written into the shipped results folder, the generated docs pages and the
README's results block are rewritten from the same files.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path

from ptc_env.tasks import TASKS, get_task

from .benchmark import default_policies, replot, run_benchmark
from .pages import HEADLINE_DIR, write_pages
from .report import checked_out

__all__ = ["TRAIN_PLAN", "TUNED", "ALSO_FROM", "SEEDS", "QUICK_STEPS", "RUNS", "methods_for", "known_methods",
           "check_methods", "train_methods", "evaluate_tasks", "write_headline", "publish", "run"]  # fmt: skip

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
#: --quick's training budget per algorithm (SAC's gradient step per transition makes a step far slower:
#: docs/measurements.md)
QUICK_STEPS = {"ppo": 60_000, "sac": 6_000, "td3": 6_000, "recurrent_ppo": 30_000}
#: the shipped run folders, relative to the repository root
RUNS = Path("benchmarks/results/runs")
#: the task --quick trains and evaluates
QUICK_TASK = "consensus_disturbed_v0"


def known_methods() -> list[str]:
    """Every method name of :data:`TRAIN_PLAN` (a name may recur on several tasks)."""
    return sorted({m for plan in TRAIN_PLAN.values() for m in plan})


def check_methods(methods: Sequence[str] | None) -> None:
    """A ValueError naming the methods that :data:`TRAIN_PLAN` does not have, before anything trains."""
    unknown = sorted(set(methods or ()) - set(known_methods()))
    if unknown:
        raise ValueError(f"methods: unknown {unknown}; choose from {known_methods()}")


def methods_for(task_name: str, runs: Path) -> list[str]:
    """The learned method folders under ``runs`` trained on ``task_name``'s training task (and on the tasks of
    :data:`ALSO_FROM`)."""
    sources = (get_task(task_name).train_task, *ALSO_FROM.get(task_name, ()))
    folders = [runs / src / m for src in sources for m in TRAIN_PLAN.get(src, {})]
    return [str(f) for f in folders if f.is_dir() and any((c / "model.zip").is_file() for c in f.iterdir())]


def train_methods(
    tasks: Sequence[str], runs: Path, *, methods: Sequence[str] | None = None, seeds: Sequence[int] | None = None,
    quick: bool = False,
) -> None:  # fmt: skip
    """Train every method of :data:`TRAIN_PLAN` on ``tasks`` (only ``methods``, ``seeds`` if given) into
    ``runs``, replacing what is there: the plan regenerates its runs."""
    from ..rl.train import train

    for task_name, plan in TRAIN_PLAN.items():
        if task_name not in tasks:
            continue
        for method, kw in plan.items():
            if methods and method not in methods:
                continue
            for seed in SEEDS[:1] if quick else (seeds or SEEDS):
                hp = dict(kw.get("hyperparams") or {})
                if quick:
                    hp.update({"eval.every": 20_000, "eval.episodes": 8})
                train(
                    kw["algo"],
                    task=task_name,
                    residual=kw.get("residual"),
                    residual_gains=kw.get("gains"),
                    timesteps=(QUICK_STEPS[kw["algo"]] if quick else None),
                    seed=seed,
                    out=runs / task_name / method / f"seed{seed}",
                    overwrite=True,
                    hyperparams=hp or None,
                    progress=False,
                )


def evaluate_tasks(tasks: Sequence[str], runs: Path, out: Path, quick: bool = False, overwrite: bool = False) -> None:
    """Every policy of each task (the defaults, its tuned rows, its learned methods) on its test episodes
    (20 with ``quick``), written to ``<out>/<task>/`` (replacing what is there only with ``overwrite``) and
    printed."""
    for name in tasks:
        task = get_task(name)
        if quick:
            task = dataclasses.replace(task, episodes=20)
        policies = default_policies() + list(TUNED.get(task.train_task, ())) + methods_for(name, runs)
        result = run_benchmark(task, policies, out=out / name, overwrite=overwrite)
        print(f"## {name}\n\n{result.caption()}\n\n{result.markdown()}\n")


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


def publish(out: Path, quick: bool = False) -> None:
    """headline.md, and where ``out`` is the shipped results folder (run from the repository root) the
    generated docs pages and the README's results block, so that neither can disagree with its files."""
    print(f"tables:  {write_headline(out, quick)} and {out}/<task>/summary.md (summary.csv, episodes.csv)")
    print(f"figures: {out}/<task>/figures/")
    if out.resolve() == Path(HEADLINE_DIR).resolve():
        written = write_pages(out, "docs", readme="README.md")
        print(f"docs:    {len(written)} generated pages, figures and the README's results block rewritten")


def run(
    *, tasks: Sequence[str] | None = None, out: Path = Path("results/benchmark"), runs: Path = RUNS,
    train: bool = False, methods: Sequence[str] | None = None, seeds: Sequence[int] | None = None,
    evaluate: bool = True, quick: bool = False, replot_only: bool = False, overwrite: bool = False,
) -> None:  # fmt: skip
    """The headline pipeline (module docstring); one keyword per ``ptc-env benchmark`` option. ``tasks``
    default: every task (``--quick``: the disturbed one); ``quick`` trains into ``<out>/runs``. An ``out``
    with results already is refused before anything runs unless ``overwrite`` (``replot_only`` rewrites the
    folder's own files)."""
    if quick:
        runs = out / "runs"
    tasks = list(tasks or ([QUICK_TASK] if quick else TASKS))
    for name in tasks:
        get_task(name)  # a clear error for a wrong name before anything runs
    check_methods(methods)
    if evaluate and not replot_only:
        checked_out(out, overwrite)
    if replot_only:
        for name in tasks:
            if (out / name / "summary.json").is_file():
                replot(out / name)
        publish(out, quick=quick)
        return
    t0 = time.time()
    if train or quick:
        train_methods(tasks, runs, methods=methods, seeds=seeds, quick=quick)
    t1 = time.time()
    if not evaluate:
        print(f"training {t1 - t0:.0f} s; runs under {runs}")
        return
    evaluate_tasks(tasks, runs, out, quick=quick, overwrite=overwrite)
    print(f"training {t1 - t0:.0f} s, evaluation {time.time() - t1:.0f} s")
    publish(out, quick=quick)
