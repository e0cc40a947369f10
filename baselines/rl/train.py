"""Train PPO / SAC / TD3 on ptc-env with one shared policy for every follower (parameter sharing).

    ptc-env train --algo ppo --scenario paper_g2 --timesteps 6e6 --n-envs 16 --seed 0 --out runs/ppo_g2
    ptc-env train --algo ppo --residual tbg_linear --out runs/ppo_res        # learn a correction to a protocol
    ptc-env train --resume runs/ppo_g2                                      # continue it to its own target
    ptc-env train --resume runs/ppo_g2 --timesteps 8e6                      # ... or to a new one
    ptc-env train --resume runs/ppo_g2/checkpoints/rl_model_1000000_steps.zip --timesteps 8e6

or ``train("ppo", scenario="paper_g2", timesteps=..., out="runs/x", **env_config) -> Path``.

The training env is a :class:`~baselines.rl.PTCVecEnv` (B environments x N followers = B N slots), under
``VecMonitor`` and ``VecNormalize`` (observations and rewards). The networks get float32 observations: a
plain run's env has ``obs_dtype="float32"`` unless given; a residual run's env stays float64, so that its
scripted base computes exactly what it computes alone, and ``ResidualVecEnv`` casts what the network sees
(its action Box is float32 too; a plain run's keeps the env's float64 Box, whose bound may exceed float32).
Actions are normalized by the env itself (``normalize_actions=True``, v = action_bound * a) with the finite
``action_bound`` of the hyperparameter file's ``env`` section (the physical default is inf: no saturation,
as in the paper).

Hyperparameters come from the versioned ``hyperparams/<algo>.yaml`` (``default`` section, then the
scenario's section, then ``hyperparams=...``, then the env keyword arguments); the resolved values, the
rebuildable env keyword arguments, the observation layout and the package versions go into the run's
``config.yaml``. The run folder's layout is in :mod:`baselines.rl.run_folder`; one folder holds one run (and its
resumptions): a non-empty ``out`` is refused unless resuming it or ``overwrite=True``, and the folder is
locked while training (:mod:`baselines.outlock`), so a second writer is refused.

A run is one setup: its task or scenario and env options, algorithm, residual settings, hyperparameters,
n_envs, seed, folder and timesteps target are fixed when it is created. ``resume`` continues exactly that
run, in its folder, to its own target or to a ``timesteps`` given explicitly (appended to config.yaml's
``timesteps_history``); any other option that differs from the run's is refused
(:func:`~baselines.rl.run_config.resume_conflicts`), since the folder would then describe a run other than
the one trained. progress.csv gets a marked row
where each resumption starts (:func:`mark_resume`), so a log that goes back to an older checkpoint, or
skips steps that were trained but not logged, says so.

Interruption: ``stop_requested`` (a callable; the command line sets it from SIGINT / SIGTERM) stops learning
at the next step, and ``KeyboardInterrupt`` during learning is caught, saved from and re-raised; either way
a checkpoint is written (and model.zip + vecnormalize.json while the folder holds no finished run), and
the command it prints (``ptc-env train --resume ...``) continues it. Every file is written atomically.
``train()`` installs no signal handler, so it runs from any thread.

``train()`` is a sequence of steps, each a function here: the arguments become a
:class:`~baselines.rl.run_config.RunConfig` (:mod:`baselines.rl.run_config`: resolved and checked once, before
the folder is touched), :func:`resolve` builds the env configuration and checks the run's size,
:func:`build_model` the env and the model, :func:`start_logs` and :func:`write_run_files` the logs and
config.yaml / command.txt, :func:`learn` learns (saving on interruption), :func:`finish` writes the final files.

Torch runs on one thread by default: the simulator and the learner each want a core, and for these
small networks a second torch thread does not pay for the core it takes from the simulator (see
docs/measurements.md; ``torch_threads`` in the hyperparameter file changes it).
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import limits
from .._jsonable import plain
from ..outlock import is_lock_file, out_lock
from .evaluation import evaluate_model
from .hyperparams import algo_class, algo_kwargs
from .residual import ResidualConfig
from .run_config import RunConfig, RunFlags, TrainRequest, blame_config, build_run_config
from .run_folder import (
    RUN_DIRS,
    RUN_FILES,
    RunFileError,
    atomic_copy,
    atomic_open,
    check_model_archive,
    env_config_from_kwargs,
    find_resume_point,
    load_normalization,
    package_versions,
    read_csv,
    remove_partial_writes,
    repair_csv_tail,
    resolved_env,
)

__all__ = [
    "train",
    "make_train_env",
    "evaluate_model",
    "prepare_out",
    "planned_timesteps",
    "check_training_size",
    "mark_resume",
    "set_aside_evaluations",
]

#: The final files a resumed run that finishes keeps, and the names it keeps them as.
PREVIOUS_FINAL = (
    ("model.zip", "model.prev.zip"),
    ("vecnormalize.json", "vecnormalize.prev.json"),
    ("eval.json", "eval.prev.json"),
)


def _refuse_a_file(out: Path) -> None:
    """A run folder named by a file is refused before anything (the lock included) touches it."""
    if out.exists() and not out.is_dir():
        exc = FileExistsError(f"out={str(out)!r} is a file, not a run folder")
        exc.out = str(out)  # type: ignore[attr-defined]
        raise exc


def prepare_out(out: Path, *, resuming_here: bool = False, overwrite: bool = False) -> None:
    """Make ``out`` ready for a run: created if missing; a non-empty folder is refused (FileExistsError)
    unless the run resumes there or ``overwrite`` (which removes the run files and folders of
    :mod:`baselines.rl.run_folder` first and keeps anything else)."""
    _refuse_a_file(out)
    if out.is_dir() and any(not is_lock_file(p) for p in out.iterdir()) and not resuming_here:
        if not overwrite:
            exc = FileExistsError(
                f"out={str(out)!r} is not empty; resume the run there (resume={str(out)!r}) or replace it "
                f"(overwrite=True)"
            )
            exc.out = str(out)  # type: ignore[attr-defined]
            raise exc
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        for name in RUN_DIRS:
            if (out / name).is_dir():
                shutil.rmtree(out / name)
    out.mkdir(parents=True, exist_ok=True)
    if resuming_here:  # what a writer killed mid-write left (the caller holds the folder's lock)
        remove_partial_writes(out)
        for log in (out / "logs" / "progress.csv", out / "evaluations.csv"):
            repair_csv_tail(log)


def planned_timesteps(model: Any, target: int) -> tuple[int, str]:
    """``(the num_timesteps model.learn(...) stops at for a total of target, a sentence saying so and why)``.

    SB3 checks the budget only between whole collections, ``n_steps`` steps of every slot (PPO,
    RecurrentPPO) or ``train_freq`` steps of every slot (SAC, TD3), and stops after the first one that
    reaches ``target``: a run is longer than asked unless what is left is a whole number of collections. With
    a ``train_freq`` counted in episodes the count is not known before: ``target``, "at least"."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    slots, start = int(model.n_envs), int(model.num_timesteps)
    if isinstance(model, OnPolicyAlgorithm):
        steps, what = int(model.n_steps), "rollouts of n_steps"
    else:
        freq = getattr(model, "train_freq", None)
        if freq is None or getattr(freq.unit, "value", freq.unit) != "step":
            return target, f"training for at least {target - start:,} timesteps"
        steps, what = int(freq.frequency), "collections of train_freq"
    chunk = steps * slots
    planned = start + max(0, math.ceil((target - start) / chunk)) * chunk
    note = f"training for {planned - start:,} timesteps" + (f" (from {start:,} to {planned:,})" if start else "")
    if planned != target:
        note += (
            f", not the {target - start:,} asked: SB3 trains in whole {what} = {steps} steps x {slots} slots = "
            f"{chunk:,} timesteps"
        )
    return planned, note


def _last_logged(progress_csv: Path) -> int | None:
    """The ``time/total_timesteps`` of the last row of SB3's progress.csv, if any (a damaged log raises
    RunFileError naming it)."""
    if not progress_csv.exists() or progress_csv.stat().st_size == 0:  # killed before SB3's first row
        return None
    rows = read_csv(progress_csv, "the training log of SB3 (progress.csv)", numbers=("time/total_timesteps",))
    steps = [r["time/total_timesteps"] for r in rows if math.isfinite(r["time/total_timesteps"])]
    return int(steps[-1]) if steps else None


def mark_resume(csv_format: Any, progress_csv: Path, steps: int, checkpoint: Path) -> None:
    """A row in progress.csv where a resumed run starts: the log goes on from the checkpoint's step count,
    so rows logged after it (steps redone now) or steps never logged before it would otherwise look like
    one continuous run."""
    last = _last_logged(progress_csv)
    if last is None or last == steps:
        note = "resumed"
    elif last > steps:
        note = f"resumed from an older checkpoint: the rows after {steps} above are of steps redone from here"
    else:
        note = f"resumed: steps {last} to {steps} were trained but not logged"
    row = {
        "time/total_timesteps": steps,
        "resume/from_timesteps": steps,
        "resume/last_logged_timesteps": "" if last is None else last,
        "resume/checkpoint": checkpoint.name,
        "resume/note": note,
    }
    csv_format.write(row, {k: None for k in row})


def set_aside_evaluations(out: Path, steps: int) -> int:
    """Move the rows of evaluations.csv at ``steps`` or later to evaluations.discarded.csv, returning how many.

    A run resumed from an older checkpoint redoes those steps and evaluates again at ``steps``: the old rows
    describe models this run no longer continues from, and kept in place they would repeat step counts
    (a resume from the newest checkpoint moves at most the row of ``steps`` itself, which is evaluated again).
    """
    path = out / "evaluations.csv"
    if not path.exists() or path.stat().st_size == 0:
        return 0
    rows = read_csv(path, "the periodic evaluations of ptc-env train", columns=("timesteps",), numbers=("timesteps",))
    header, *body = path.read_text(encoding="utf-8").splitlines(keepends=True)  # rows as written
    body = [line for line in body if line.strip()]  # read_csv's rows: blank lines skipped, as csv does
    later = {k for k, r in enumerate(rows) if r["timesteps"] >= steps}
    if not later:
        return 0
    aside = out / "evaluations.discarded.csv"
    with atomic_open(aside) as fh:
        previous = aside.read_text(encoding="utf-8") if aside.exists() else header
        fh.write(previous + "".join(body[k] for k in sorted(later)))
    with atomic_open(path) as fh:
        fh.write(header + "".join(line for k, line in enumerate(body) if k not in later))
    return len(later)


def check_training_size(algo: str, hp: Mapping[str, Any], n_envs: int, cfg: Any, timesteps: int) -> limits.Estimate:
    """What a run of ``timesteps`` slot-steps on ``n_envs`` x N slots costs, before anything is built: its
    control steps and the bytes of the learner's buffer plus the env's observation arrays
    (:class:`baselines.limits.Estimate`). Past :data:`baselines.limits.MAX_TIMESTEPS` or
    :data:`baselines.limits.MAX_BYTES` it raises :class:`baselines.limits.LimitError` naming ``timesteps``
    or ``n_envs``."""
    from ptc_env.observations import ObservationLayout

    if timesteps < 1:
        raise ValueError(f"timesteps: must be an integer >= 1; got {timesteps}")
    limits.check_at_most(timesteps, limits.MAX_TIMESTEPS, "timesteps", "slot-steps per run",
                         "the length of a run that one machine finishes; docs/reliability.md",
                         "train in several runs, or resume this one to a new target later")  # fmt: skip
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs: must be an integer >= 1; got {n_envs!r}")
    slots = n_envs * cfg.n_followers
    obs_size = ObservationLayout(cfg.observation_fields, cfg.order, cfg.t_f).size
    itemsize = 4 if cfg.obs_dtype == "float32" else 8
    buffer = limits.learner_buffer_bytes(algo, dict(hp.get("algo") or {}), slots, obs_size, itemsize)
    env = 4 * 8 * slots * (obs_size + 2 * cfg.order + 4)  # observations, states and their copies, float64
    size = limits.Estimate(0, limits.control_steps(timesteps, slots), buffer + env, "learner buffer and env arrays",
                           timesteps)  # fmt: skip
    limits.check_memory(size, "n_envs", f"{n_envs} environments x {cfg.n_followers} followers = {slots} slots",
                        "lower n_envs, or n_steps (PPO) / buffer_size (SAC, TD3)")  # fmt: skip
    return size


def make_train_env(config, n_envs: int, seed: int | None, residual: ResidualConfig | None = None):
    """The raw (unnormalized) training env: a PTCVecEnv, wrapped in ResidualVecEnv for residual runs
    (``residual``: its settings)."""
    from .residual import residual_vec_env_class
    from .vec_env import PTCVecEnv

    venv = PTCVecEnv(config, n_envs=n_envs, seed=seed)
    if residual is not None:
        venv = residual_vec_env_class().from_config(venv, residual)
    return venv


def train(  # the public entry: one keyword per option of ptc-env train, validated once into a RunConfig
    algo: str | None = None,
    scenario: str | None = None,
    timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int | None = None,
    out: str | Path | None = None,
    residual: str | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    *,
    resume: str | Path | None = None,
    overwrite: bool = False,
    allow_pickle: bool = False,
    stop_requested: Callable[[], bool] | None = None,
    tensorboard: bool = False,
    progress: bool = True,
    verbose: int = 1,
    command: str | None = None,
    residual_gains: Mapping[str, Any] | None = None,
    task: str | None = None,
    features: tuple[str, ...] | list[str] | None = None,
    **env_config: Any,
) -> Path:
    """Train ``algo`` on ``scenario`` and write the run folder ``out``; returns ``out``.

    Args:
        algo: ``ppo``, ``sac``, ``td3`` or ``recurrent_ppo`` (sb3-contrib).
        scenario: a ptc-env scenario (default: the hyperparameter file's ``default_scenario``).
        timesteps: total slot-steps (SB3 timesteps = control steps x B x N; default: the file's; resuming: a
            new total, recorded in ``timesteps_history``, default the run's own). Learning ends at the first
            whole rollout at or past it (:func:`planned_timesteps`, recorded in config.yaml).
        n_envs: B (default from the file).
        seed: seeds torch / numpy / SB3 (``set_random_seed``) and the envs (env b gets seed + b); default 0.
        out: the run folder (default ``runs/<algo>_<scenario>``; when resuming, the checkpoint's run, and no
            other). A non-empty folder raises FileExistsError unless the run resumes there or ``overwrite``.
        residual: a scripted policy name: learn a correction to it (see :mod:`baselines.rl.residual`; the
            correction's settings are the file's ``residual_*`` hyperparameters, their defaults
            :class:`~baselines.rl.residual.ResidualConfig`'s).
        hyperparams: overrides, nested (``{"algo": {"n_steps": 64}}``) or flat / dotted
            (``{"n_steps": 64, "eval.every": 1000}``); plain names go to the SB3 constructor.
        resume: a checkpoint (``checkpoints/rl_model_X_steps.zip``) or run folder (its newest checkpoint):
            continue it with the setup of its config.yaml (an argument that differs raises ValueError naming
            it: :func:`~baselines.rl.run_config.resume_conflicts`); the logs are appended to and the final
            files replaced when it finishes (the previous ones kept as ``*.prev.*``, :func:`finish`). The
            model.zip holds cloudpickle data: resume only from a trusted source.
        overwrite: remove the run files of a non-empty ``out`` first (see :func:`prepare_out`).
        allow_pickle: when resuming, read an older run's ``vecnormalize.pkl`` (a pickle; with a warning).
        stop_requested: polled every step; once true, learning stops and the run saves a checkpoint
            (:func:`save_interrupted`), without a final evaluation.
        tensorboard: also log to ``out/logs`` for TensorBoard (skipped with a message if not installed).
        task: a benchmark task (:mod:`ptc_env.tasks`) instead of a scenario, its env as frozen, recorded in
            config.yaml; the file's ``env`` and ``env_config`` may set only :data:`ptc_env.tasks.FREE_KEYS`.
        features: residual runs only: features of the agent's own history appended to what the network
            sees (:data:`baselines.rl.residual.FEATURES`; default: the file's ``residual_features``).
        env_config: env options on top of the file's ``env`` section (``dt``, ``action_bound``,
            ``disturbance``, ``reward`` (a RewardConfig or a dict of weights), ...).
    """
    started = time.time()
    request = TrainRequest(
        algo=algo, scenario=scenario, task=task, timesteps=timesteps, n_envs=n_envs, seed=seed, out=out,
        residual=residual, residual_gains=residual_gains, features=features, hyperparams=hyperparams,
        env=env_config, resume=resume,
    )  # fmt: skip
    flags = RunFlags(overwrite=overwrite, allow_pickle=allow_pickle, tensorboard=tensorboard, progress=progress,
                     verbose=verbose, command=command, stop_requested=stop_requested)  # fmt: skip
    run = build_run_config(request, flags)
    env, statistics = resolve(run)
    _refuse_a_file(run.out)
    with out_lock(run.out, "ptc-env train"):  # one writer per run folder
        prepare_out(run.out, resuming_here=run.resume is not None, overwrite=flags.overwrite)
        training = build_model(run, env, statistics)
        if training is None:  # a resumed run already at its target
            return run.out
        try:
            start_logs(training)
            write_run_files(training)
            if learn(training):
                finish(training, started)
        finally:
            training.venv.close()
    return run.out


def resolve(run: RunConfig) -> tuple[Any, Any]:
    """``(the env configuration, a resumed run's normalization statistics or None)``: what the run is built
    from, checked for what training needs and for its size before the run folder is touched."""
    with blame_config(run.resume):
        env = env_config_from_kwargs(run.env_kwargs)
    if not (env.normalize_actions and math.isfinite(env.action_bound)):
        raise ValueError("training needs normalize_actions=True and a finite action_bound (e.g. action_bound=10)")
    size = check_training_size(run.algo, run.hyperparams, run.n_envs, env, run.timesteps)
    if run.flags.verbose and (size.timesteps > limits.LARGE_TIMESTEPS or size.approx_bytes > limits.BATCH_BYTES):
        limits.announce(f"{run.algo}: a large run", size)
    if run.resume is None:
        return env, None
    return env, load_normalization(run.resume.statistics, run.flags.allow_pickle)


@dataclass
class Training:
    """What the steps of :func:`train` share once the model is built (each step fills in what it makes)."""

    run: RunConfig
    env: Any  # the EnvConfig
    raw: Any  # the PTCVecEnv (in a ResidualVecEnv for a residual run)
    venv: Any  # raw under VecMonitor and VecNormalize: what the model trains on
    model: Any
    planned: int = 0  # where learning stops (planned_timesteps)
    note: str = ""
    evaluator: Any = None  # the PTCEval callback
    start_steps: int = 0
    train_seconds: float = 0.0


def build_model(run: RunConfig, env: Any, statistics: Any) -> Training | None:
    """The training env and the model, new or loaded from the resume checkpoint; None (with a message) when a
    resumed run is already at its target. The global seed is set first: the env and the model draw from it."""
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor

    torch.set_num_threads(int(run.hyperparams.get("torch_threads", 1)))
    set_random_seed(run.seed)
    with blame_config(run.resume):
        raw = make_train_env(env, run.n_envs, run.seed, run.residual)
    if run.resume is None:
        venv, model = _new_model(run, VecMonitor(raw))
        return Training(run, env, raw, venv, model)
    venv, model = _loaded_model(run, VecMonitor(raw), statistics)
    if model.num_timesteps >= run.timesteps:
        if run.flags.verbose:
            print(
                f"{run.resume.checkpoint} is at {model.num_timesteps} timesteps, the target is {run.timesteps}: "
                f"nothing to train (pass a larger timesteps)"
            )
        venv.close()
        return None
    return Training(run, env, raw, venv, model)


def _new_model(run: RunConfig, venv: Any) -> tuple[Any, Any]:
    """``(VecNormalize(venv), a new model on it)``, as the hyperparameters say."""
    from stable_baselines3.common.vec_env import VecNormalize

    hp = run.hyperparams
    norm = dict(hp.get("normalize") or {})
    algo_hp = dict(hp["algo"])
    venv = VecNormalize(
        venv,
        norm_obs=norm.get("norm_obs", True),
        norm_reward=norm.get("norm_reward", True),
        clip_obs=float(norm.get("clip_obs", 10.0)),
        clip_reward=float(norm.get("clip_reward", 10.0)),
        gamma=float(algo_hp.get("gamma", 0.99)),
    )
    model = algo_class(run.algo)(
        algo_hp.get("policy", "MlpPolicy"), venv, seed=run.seed, device="cpu", verbose=0,
        **algo_kwargs(algo_hp, venv.num_envs),
    )  # fmt: skip
    return venv, model


def _loaded_model(run: RunConfig, venv: Any, statistics: Any) -> tuple[Any, Any]:
    """``(venv normalized with the saved statistics, the checkpoint's model on it)``; files that do not fit
    together are RunFileError naming them."""
    resume = run.resume
    assert resume is not None
    archive = str(check_model_archive(resume.checkpoint))
    try:
        venv = statistics.to_vec_normalize(venv, training=True)
        model = algo_class(run.algo).load(archive, env=venv, device="cpu")
    except (TypeError, ValueError, KeyError) as exc:
        raise RunFileError(
            f"{resume.checkpoint}: does not fit the env and statistics that {resume.config} and "
            f"{resume.statistics} describe ({' '.join(str(exc).split())}); expected the files of one run"
        ) from exc
    return venv, model


def start_logs(training: Training) -> None:
    """SB3's log in logs/ (appended to, a resume marked in it, the evaluations it redoes set aside), and
    where learning will stop (:func:`planned_timesteps`), printed."""
    from stable_baselines3.common.logger import Logger, make_output_format

    from .callbacks import AppendingCSVOutputFormat

    run, model, logs = training.run, training.model, training.run.out / "logs"
    logs.mkdir(exist_ok=True)
    formats = [AppendingCSVOutputFormat(logs / "progress.csv")]  # SB3's configure() truncates it
    if run.flags.tensorboard:
        try:
            import torch.utils.tensorboard  # noqa: F401

            formats.append(make_output_format("tensorboard", str(logs)))
        except ImportError:
            print("(tensorboard is not installed: no TensorBoard logs; pip install tensorboard)")
    model.set_logger(Logger(str(logs), formats))
    if run.resume is not None:
        mark_resume(formats[0], logs / "progress.csv", int(model.num_timesteps), run.resume.checkpoint)
        set_aside_evaluations(run.out, int(model.num_timesteps))
    training.planned, training.note = planned_timesteps(model, run.timesteps)
    if run.flags.verbose:
        print(f"{run.algo}: {training.note}", flush=True)


def run_document(training: Training) -> dict[str, Any]:
    """What config.yaml records: the run's setup, where learning stops, the observation layout, the versions."""
    run, raw = training.run, training.raw
    layout = raw.observation_layout  # a ResidualVecEnv forwards it from its PTCVecEnv
    return {
        "algo": run.algo,
        "seed": run.seed,
        "timesteps": run.timesteps,
        "timesteps_planned": training.planned,
        "timesteps_note": training.note,
        "n_envs": run.n_envs,
        "num_slots": training.venv.num_envs,
        "residual": None if run.residual is None else run.residual.as_section(),
        "task": run.task,
        "env": {"kwargs": run.env_kwargs, "resolved": resolved_env(training.env)},
        "observation": {
            "fields": list(layout.fields),
            "size": layout.size,
            "slices": {k: [s.start, s.stop] for k, s in layout.slices.items()},
        },
        "hyperparams": run.hyperparams,
        "hyperparams_file": run.hyperparams.get("file"),
        "hyperparams_version": run.hyperparams.get("version"),
        "versions": package_versions(),
        "resumed_from": run.resumed_from,
        "timesteps_history": list(run.timesteps_history),
    }


def write_run_files(training: Training) -> None:
    """config.yaml (replaced, atomically) and a line of command.txt (appended) for the run about to learn."""
    import yaml

    out = training.run.out
    with atomic_open(out / "config.yaml") as fh:
        fh.write(yaml.safe_dump(plain(run_document(training)), sort_keys=False))
    with open(out / "command.txt", "a") as fh:
        fh.write(training.run.command_line(training.env.scenario) + "\n")


def learn(training: Training) -> bool:
    """``model.learn`` to the target, with the periodic evaluations, checkpoints and progress bar; True when it
    got there. Stopped on request it saves (:func:`save_interrupted`) and returns False; KeyboardInterrupt saves
    and is re-raised."""
    from .callbacks import Checkpoint, ProgressBar, PTCEval, StopOnRequest

    run, model = training.run, training.model
    hp, stop = run.hyperparams, run.flags.stop_requested
    ev = dict(hp.get("eval") or {})
    training.evaluator = PTCEval(training.env, run.residual, int(ev.get("episodes", 16)), int(ev.get("seed", 10_000)),
                                 int(float(ev.get("every", 250_000))), run.out, run.flags.verbose)  # fmt: skip
    callbacks: list[Any] = [training.evaluator]
    if stop is not None:
        callbacks.insert(0, StopOnRequest(stop))
    ckpt_every = int(float(hp.get("checkpoint_every", 0) or 0))
    if ckpt_every > 0:
        callbacks.append(Checkpoint(ckpt_every, run.out))
    if run.flags.progress:
        callbacks.append(ProgressBar(training.planned))  # where learning stops, so that the bar ends full
    t0 = time.time()
    training.start_steps = model.num_timesteps
    remaining = run.timesteps - model.num_timesteps
    try:
        if remaining > 0 and not (stop is not None and stop()):
            model.learn(remaining, callback=callbacks, reset_num_timesteps=run.resume is None)
    except KeyboardInterrupt:
        save_interrupted(training, "interrupted")
        raise
    training.train_seconds = time.time() - t0
    if model.num_timesteps < run.timesteps and stop is not None and stop():
        save_interrupted(training, "stopped")
        return False
    return True


def save_interrupted(training: Training, why: str) -> None:
    """A checkpoint of the interrupted run (and model.zip + vecnormalize.json while the folder holds no finished
    run), and the command that continues it, printed."""
    from .callbacks import save_checkpoint
    from .run_folder import Normalization, save_model

    run, model, out = training.run, training.model, training.run.out
    ckpt = save_checkpoint(model, out)
    saved = [str(ckpt)]
    if not (out / "eval.json").exists():  # no finished run here: model.zip is the newest interrupted one
        Normalization.from_vec_normalize(training.venv).save(out / "vecnormalize.json")
        save_model(model, out / "model.zip")
        saved.append(str(out / "model.zip"))
    model.logger.close()
    where = out if find_resume_point(out)[0].resolve() == ckpt.resolve() else ckpt
    print(
        f"{why} at {model.num_timesteps} of {run.timesteps} timesteps: saved {' and '.join(saved)}; continue to "
        f"{run.timesteps} with: ptc-env train --resume {shlex.quote(str(where))}",
        file=sys.stderr,
        flush=True,
    )


def finish(training: Training, started: float) -> None:
    """The final evaluation, a last checkpoint, and the final model.zip / vecnormalize.json / eval.json (a
    resumed run that finishes keeps the previous ones as ``*.prev.*``)."""
    from .callbacks import save_checkpoint
    from .run_folder import Normalization, save_model

    run, model, venv, out = training.run, training.model, training.venv, training.run.out
    ev = training.evaluator
    final = evaluate_model(model, training.env, venv, ev.seed, ev.episodes, run.residual)
    summary = {
        "final_eval": final,
        "history": training.evaluator.history,
        "num_timesteps": int(model.num_timesteps),
        "train_seconds": round(training.train_seconds, 2),
        "total_seconds": round(time.time() - started, 2),
        "fps": round((model.num_timesteps - training.start_steps) / max(training.train_seconds, 1e-9), 1),
        "resumed_from": run.resumed_from,
    }
    save_checkpoint(model, out)  # --resume of the folder continues from here
    if (out / "eval.json").exists():  # a resumed run finished: keep the previous final model
        for cur, prev in PREVIOUS_FINAL:
            if (out / cur).exists():
                atomic_copy(out / cur, out / prev)
    Normalization.from_vec_normalize(venv).save(out / "vecnormalize.json")
    save_model(model, out / "model.zip")
    with atomic_open(out / "eval.json") as fh:
        json.dump(summary, fh, indent=2)
    model.logger.close()
    if run.flags.verbose:
        print(
            f"trained {run.algo} for {model.num_timesteps} timesteps in {training.train_seconds:.0f} s "
            f"({summary['fps']:.0f} steps/s); "
            f"final eval return {final['mean_return']:.3f}, median ||e(t_f)|| {final['median_e_tf']:.3g}\n"
            f"run folder: {out}"
        )
