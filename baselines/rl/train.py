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
``config.yaml``. The run folder's layout is in :mod:`baselines.rl.runs`; one folder holds one run (and its
resumptions): a non-empty ``out`` is refused unless resuming it or ``overwrite=True``, and the folder is
locked while training (:mod:`baselines.outlock`), so a second writer is refused.

A run is one setup: its task or scenario and env options, algorithm, residual settings, hyperparameters,
n_envs, seed, folder and timesteps target are fixed when it is created. ``resume`` continues exactly that
run, in its folder, to its own target or to a ``timesteps`` given explicitly (appended to config.yaml's
``timesteps_history``); any other option that differs from the run's is refused (:func:`resume_conflicts`),
since the folder would then describe a run other than the one trained. progress.csv gets a marked row
where each resumption starts (:func:`mark_resume`), so a log that goes back to an older checkpoint, or
skips steps that were trained but not logged, says so.

Interruption: ``stop_requested`` (a callable; the command line sets it from SIGINT / SIGTERM) stops learning
at the next step, and ``KeyboardInterrupt`` during learning is caught, saved from and re-raised; either way
a checkpoint is written (and model.zip + vecnormalize.json while the folder holds no finished run), and
the command it prints (``ptc-env train --resume ...``) continues it. Every file is written atomically.
``train()`` installs no signal handler, so it runs from any thread.

Torch runs on one thread by default: the simulator and the learner each want a core, and for these
small networks a second torch thread does not pay for the core it takes from the simulator (see
docs/measurements.md; ``torch_threads`` in the hyperparameter file changes it).
"""

from __future__ import annotations

import contextlib
import json
import math
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from .. import limits
from .._jsonable import plain
from ..outlock import is_lock_file, out_lock
from .evaluation import evaluate_model
from .hyperparams import _algo_kwargs, _deep_merge, _nest, algo_class, load_hyperparams
from .runs import (
    RUN_DIRS,
    RUN_FILES,
    RunFileError,
    _kwargs_for_yaml,
    _resolved,
    _versions,
    atomic_copy,
    atomic_open,
    check_model_archive,
    env_config_from_kwargs,
    find_resume_point,
    load_normalization,
    load_run_config,
    read_csv,
    relative_command,
    relative_to_run,
    remove_partial_writes,
    repair_csv_tail,
)

__all__ = [
    "train",
    "make_train_env",
    "evaluate_model",
    "prepare_out",
    "planned_timesteps",
    "resume_conflicts",
    "check_training_size",
]


def _refuse_a_file(out: Path) -> None:
    """A run folder named by a file is refused before anything (the lock included) touches it."""
    if out.exists() and not out.is_dir():
        exc = FileExistsError(f"out={str(out)!r} is a file, not a run folder")
        exc.out = str(out)  # type: ignore[attr-defined]
        raise exc


def prepare_out(out: Path, *, resuming_here: bool = False, overwrite: bool = False) -> None:
    """Make ``out`` ready for a run: created if missing; a non-empty folder is refused (FileExistsError)
    unless the run resumes there or ``overwrite`` (which removes the run files and folders of
    :mod:`baselines.rl.runs` first and keeps anything else)."""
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


def _flag(name: str) -> str:
    """The command-line option of a ``train()`` argument or env option (what a resume conflict names)."""
    return {"hyperparams": "--hp", "residual_gains": "residual_gains"}.get(name, "--" + name.replace("_", "-"))


def resume_conflicts(
    saved: Mapping[str, Any],
    run_dir: Path,
    *,
    algo: str | None = None,
    scenario: str | None = None,
    task: str | None = None,
    residual: str | None = None,
    features: tuple[str, ...] | list[str] | None = None,
    residual_gains: Mapping[str, Any] | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    n_envs: int | None = None,
    seed: int | None = None,
    out: str | Path | None = None,
    env_config: Mapping[str, Any] | None = None,
) -> list[tuple[str, str, str]]:
    """``(option, what was given, what the run has)`` for every option given with a resume that differs from
    the run's ``config.yaml``: a run is one setup fixed at creation, so resuming it under another would
    train something its folder does not describe. An option equal to the run's own value is no conflict."""
    found: list[tuple[str, str, str]] = []
    kwargs = saved["env"]["kwargs"]
    run_task = (saved.get("task") or {}).get("name")
    res = saved.get("residual") or {}
    if algo is not None and algo != saved["algo"]:
        found.append((_flag("algo"), algo, f"algo {saved['algo']}"))
    if task is not None and task != run_task:
        found.append((_flag("task"), task, f"task {run_task}" if run_task else f"scenario {kwargs.get('scenario')}"))
    if scenario is not None and (run_task is not None or scenario != kwargs.get("scenario")):
        found.append(
            (_flag("scenario"), scenario, f"task {run_task}" if run_task else f"scenario {kwargs.get('scenario')}")
        )
    if residual is not None and residual != res.get("base"):
        found.append((_flag("residual"), residual, f"residual {res.get('base')}"))
    if features is not None and list(features) != list(res.get("features") or []):
        found.append((_flag("features"), str(list(features)), f"features {res.get('features')}"))
    if residual_gains and plain(dict(residual_gains)) != (res.get("gains") or {}):
        found.append((_flag("residual_gains"), str(dict(residual_gains)), f"gains {res.get('gains')}"))
    for key, value in dict(hyperparams or {}).items():
        if _deep_merge(saved["hyperparams"], _nest({key: value})) != saved["hyperparams"]:
            found.append((_flag("hyperparams"), f"{key}={value!r}", "other hyperparameters (its config.yaml)"))
    for key, value in _kwargs_for_yaml(dict(env_config or {})).items():
        if value != kwargs.get(key):
            found.append((_flag(key), repr(value), f"{key}={kwargs.get(key)!r}"))
    if n_envs is not None and int(n_envs) != int(saved["n_envs"]):
        found.append((_flag("n_envs"), str(n_envs), f"n_envs {saved['n_envs']}"))
    if seed is not None and int(seed) != int(saved["seed"]):
        found.append((_flag("seed"), str(seed), f"seed {saved['seed']}"))
    if out is not None and Path(out).resolve() != Path(run_dir).resolve():
        found.append((_flag("out"), str(out), "its own folder (a resumed run is continued in place)"))
    return found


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
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)  # rows as written: 1 header + rows
    later = {k for k, r in enumerate(rows) if r["timesteps"] >= steps}
    if not later:
        return 0
    aside = out / "evaluations.discarded.csv"
    header, body = lines[0], lines[1:]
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


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


# the sections of config.yaml that a resume reads, and what each must be
_RESUMED_TYPES = {
    "algo": (lambda v: isinstance(v, str), "an algorithm name"),
    "hyperparams": (lambda v: isinstance(v, dict), "a mapping of hyperparameters"),
    "env.kwargs": (lambda v: isinstance(v, dict), "a mapping of env options"),
    "seed": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "n_envs": (_is_count, "an integer >= 1"),
    "timesteps": (_is_count, "an integer >= 1"),
}


@contextlib.contextmanager
def _blame_config(resume_files: tuple[Path, Path, Path] | None) -> Iterator[None]:
    """While a resumed run is rebuilt from its config.yaml, an error of what the file says names the file."""
    try:
        yield
    except RunFileError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        if resume_files is None:
            raise
        why = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        raise RunFileError(
            f"{resume_files[2]}: its settings do not rebuild the run ({why}); expected the configuration that "
            "ptc-env train wrote"
        ) from exc


# hyperparameters train() reads as numbers (YAML 1.1 may hold them as strings: 2.5e5), and their least value
_SETTINGS = {"torch_threads": 1, "checkpoint_every": 0, "eval.every": 1, "eval.episodes": 1, "eval.seed": 0}
_RESIDUAL = {"base": str, "scale": (int, float), "history": int, "form": str, "features": list}


def check_settings(hp: Mapping[str, Any], residual: Mapping[str, Any] | None, config: Path | None = None) -> None:
    """The settings train() reads besides the algorithm's: :data:`_SETTINGS` numbers and a residual run's
    section; a bad one is a ValueError naming it (and config.yaml, for a resumed run: RunFileError)."""
    where = f"{config}: hyperparameter" if config is not None else f"hyperparameter (from {hp.get('file')} or --hp)"
    error = RunFileError if config is not None else ValueError
    for key, least in _SETTINGS.items():
        node: Any = hp
        for part in key.split("."):
            node = node.get(part) if isinstance(node, Mapping) else None
        if node is None:
            continue
        try:
            ok = not isinstance(node, bool) and float(node) >= least and math.isfinite(float(node))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise error(f"{where} {key} is {node!r}; expected a number >= {least}")
    if residual is not None:
        if not isinstance(residual, Mapping):
            residual = {}
        bad = [k for k, kind in _RESIDUAL.items() if k in residual and not isinstance(residual[k], kind)]
        if "base" not in residual or bad:
            what = f"{config}: its residual section" if config is not None else "residual"
            raise error(f"{what} has a missing or wrong-typed {(bad or ['base'])[0]!r}; expected {_RESIDUAL}")


def make_train_env(config, n_envs: int, seed: int | None, residual: Mapping[str, Any] | None = None):
    """The raw (unnormalized) training env: a PTCVecEnv, wrapped in ResidualVecEnv for residual runs."""
    from .learned import ResidualVecEnv, residual_options
    from .vec_env import PTCVecEnv

    venv = PTCVecEnv(config, n_envs=n_envs, seed=seed)
    if residual:
        venv = ResidualVecEnv(
            venv,
            residual["base"],
            float(residual["scale"]),
            residual.get("gains") or None,
            **residual_options(residual),
        )
    return venv


def train(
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
        algo: ``ppo``, ``sac`` or ``td3``.
        scenario: a ptc-env scenario (default: the hyperparameter file's ``default_scenario``).
        timesteps: total slot-steps (SB3 timesteps = control steps x B x N; default: the file's). When
            resuming: a new total to reach, recorded in ``timesteps_history``; default: the run's own target
            (the run continues from the checkpoint's count; nothing is done if it is reached).
            Learning ends at the first whole rollout at or past it (:func:`planned_timesteps`): printed at the
            start, and recorded in config.yaml as ``timesteps_planned`` and ``timesteps_note``.
        n_envs: B (default from the file).
        seed: seeds torch / numpy / SB3 (``set_random_seed``) and the envs (env b gets seed + b); default 0.
        out: the run folder (default ``runs/<algo>_<scenario>``; when resuming, the checkpoint's run, and no
            other). A non-empty folder raises FileExistsError unless the run resumes there or ``overwrite``.
        residual: a scripted policy name: learn a correction to it (see :mod:`baselines.rl.learned`).
        hyperparams: overrides, nested (``{"algo": {"n_steps": 64}}``) or flat / dotted
            (``{"n_steps": 64, "eval.every": 1000}``); plain names go to the SB3 constructor.
        resume: a checkpoint (``checkpoints/rl_model_X_steps.zip``) or run folder (its newest checkpoint):
            load the model and its normalization and continue ``learn(reset_num_timesteps=False)``; the
            setup comes from the saved config.yaml, and any other argument that differs from it raises
            ValueError naming it (see :func:`resume_conflicts`). logs/progress.csv and evaluations.csv
            are appended to; the final model.zip / vecnormalize.json / eval.json are replaced only when the
            resumed run finishes, the previous ones kept as model.prev.zip / vecnormalize.prev.json /
            eval.prev.json. The model.zip is SB3's format, which holds cloudpickle data: resume only from a
            trusted source.
        overwrite: remove the run files of a non-empty ``out`` first (see :func:`prepare_out`).
        allow_pickle: when resuming, read an older run's ``vecnormalize.pkl`` (a pickle; with a warning).
        stop_requested: polled every step; once true, learning stops and the run saves a checkpoint (and
            model.zip + vecnormalize.json while the folder holds no finished run), without a final
            evaluation.
        tensorboard: also log to ``out/logs`` for TensorBoard (skipped with a message if not installed).
        task: a benchmark task (:mod:`ptc_env.tasks`) to train on instead of a scenario: its frozen env
            configuration is used as is; the file's ``env`` section and ``env_config`` may set only what a
            learner chooses (:data:`ptc_env.tasks.FREE_KEYS`: observation fields and dtype, the reward,
            ``normalize_actions``). The run's config.yaml records the task.
        features: residual runs only: features of the agent's own history appended to what the network
            sees (:data:`baselines.rl.learned.FEATURES`; default: the file's ``residual_features``).
        env_config: env options on top of the file's ``env`` section (``dt``, ``action_bound``,
            ``disturbance``, ``reward`` (a RewardConfig or a dict of weights), ...).
    """
    t_start = time.time()
    resume_files = None
    if resume is None:
        algo = algo or "ppo"
        seed = 0 if seed is None else seed
    if resume is not None:
        if overwrite:
            raise ValueError(
                "--overwrite / overwrite=True cannot be given with --resume: it would remove the run it resumes"
            )
        resume_files = find_resume_point(resume, allow_pickle)
        saved = load_run_config(resume_files[2], types=_RESUMED_TYPES)
        run_dir = resume_files[2].parent
        conflicts = resume_conflicts(
            saved,
            run_dir,
            algo=algo,
            scenario=scenario,
            task=task,
            residual=residual,
            features=features,
            residual_gains=residual_gains,
            hyperparams=hyperparams,
            n_envs=n_envs,
            seed=seed,
            out=out,
            env_config=env_config,
        )
        if conflicts:
            option, given, fixed = conflicts[0]
            raise ValueError(
                f"{option} {given} conflicts with --resume {run_dir}: the run has {fixed}, fixed when it was "
                f"created (only --timesteps may change on resume; start a new run in another --out)"
            )
        algo = saved["algo"]
        hp = saved["hyperparams"]
        env_kwargs = saved["env"]["kwargs"]
        res_cfg = saved.get("residual")
        task_info = saved.get("task")
        seed = saved["seed"]
        n_envs = saved["n_envs"]
        out = run_dir
        resuming_here = True
        timesteps_history = list(
            saved.get("timesteps_history") or [{"timesteps": saved["timesteps"], "set_by": "created"}]
        )
        if timesteps is None:
            timesteps = saved["timesteps"]  # the run's own target, not the hyperparameter file's
        else:
            timesteps_history.append(
                {
                    "timesteps": int(float(timesteps)),
                    "set_by": "resume",
                    "from": relative_to_run(resume_files[0], run_dir),
                }
            )
    elif task is not None:
        from ptc_env.tasks import FREE_KEYS, get_task

        if scenario is not None:
            raise ValueError("give a task or a scenario to train on, not both")
        the_task = get_task(task)
        fixed = sorted(set(env_config) - set(FREE_KEYS))
        if fixed:
            raise ValueError(f"task {task!r} is frozen: {fixed} cannot be set (only {list(FREE_KEYS)})")
        hp = load_hyperparams(algo, task, hyperparams)
        hp_env = {k: v for k, v in (hp.get("env") or {}).items() if k in FREE_KEYS}
        env_kwargs = {
            **_kwargs_for_yaml(dict(the_task.config)),
            "normalize_actions": True,
            **_kwargs_for_yaml(hp_env),
            **_kwargs_for_yaml(env_config),
        }
        task_info = the_task.as_dict()
    else:
        hp = load_hyperparams(algo, scenario, hyperparams)
        env_kwargs = {
            "scenario": hp["scenario"],
            **_kwargs_for_yaml(hp.get("env") or {}),
            **_kwargs_for_yaml(env_config),
        }
        task_info = None
    if resume is None:
        res_cfg = None
        if residual:
            res_cfg = {
                "base": residual,
                "scale": float(hp.get("residual_scale", 2.0)),
                "gains": plain(dict(residual_gains or {})),
                "features": list(features if features is not None else hp.get("residual_features") or ()),
                "form": str(hp.get("residual_form", "additive")),
                "history": int(hp.get("residual_history", 3)),
                "network_fields": None
                if hp.get("residual_network_fields") is None
                else list(hp["residual_network_fields"]),
                "show_estimates": bool(hp.get("residual_show_estimates", True)),
            }
        elif features:
            raise ValueError("features are computed for residual runs only (give residual=...)")
        out = Path(out) if out is not None else Path("runs") / f"{algo}_{task or hp['scenario']}"
        resuming_here = False
        timesteps_history = [{"timesteps": int(float(timesteps if timesteps is not None else hp["timesteps"])),
                              "set_by": "created"}]  # fmt: skip
    check_settings(hp, res_cfg, None if resume_files is None else resume_files[2])
    if not res_cfg:  # the network's input in float32 (a residual run's env stays float64 for its exact base)
        env_kwargs.setdefault("obs_dtype", "float32")
    timesteps = int(float(timesteps if timesteps is not None else hp["timesteps"]))
    n_envs = int(n_envs or hp["n_envs"])
    with _blame_config(resume_files):
        if res_cfg:
            from ..registry import fields_for

            fields = fields_for([res_cfg["base"]], tuple(env_kwargs.get("observation_fields") or ()) or None)
            env_kwargs["observation_fields"] = list(fields)
        cfg = env_config_from_kwargs(env_kwargs)
    if not (cfg.normalize_actions and math.isfinite(cfg.action_bound)):
        raise ValueError("training needs normalize_actions=True and a finite action_bound (e.g. action_bound=10)")
    size = check_training_size(algo, hp, n_envs, cfg, timesteps)
    if verbose and (size.timesteps > limits.LARGE_TIMESTEPS or size.approx_bytes > limits.BATCH_BYTES):
        limits.announce(f"{algo}: a large run", size)
    stats = load_normalization(resume_files[1], allow_pickle) if resume_files is not None else None
    _refuse_a_file(out)
    with out_lock(out, "ptc-env train"):  # one writer per run folder
        prepare_out(out, resuming_here=resuming_here, overwrite=overwrite)

        import torch
        import yaml
        from stable_baselines3.common.logger import Logger, make_output_format
        from stable_baselines3.common.utils import set_random_seed
        from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

        from .callbacks import (
            AppendingCSVOutputFormat,
            Checkpoint,
            ProgressBar,
            PTCEval,
            StopOnRequest,
            save_checkpoint,
        )
        from .runs import Normalization, save_model

        torch.set_num_threads(int(hp.get("torch_threads", 1)))
        set_random_seed(seed)

        with _blame_config(resume_files):
            raw = make_train_env(cfg, n_envs, seed, res_cfg)
        venv = VecMonitor(raw)
        norm = dict(hp.get("normalize") or {})
        cls = algo_class(algo)
        algo_hp = dict(hp["algo"])
        if resume_files is not None:
            archive = str(check_model_archive(resume_files[0]))
            try:
                venv = stats.to_vec_normalize(venv, training=True)
                model = cls.load(archive, env=venv, device="cpu")
            except (TypeError, ValueError, KeyError) as exc:
                raise RunFileError(
                    f"{resume_files[0]}: does not fit the env and statistics that {resume_files[2]} and "
                    f"{resume_files[1]} describe ({' '.join(str(exc).split())}); expected the files of one run"
                ) from exc
            if model.num_timesteps >= timesteps:
                if verbose:
                    print(
                        f"{resume_files[0]} is at {model.num_timesteps} timesteps, the target is {timesteps}: nothing "
                        f"to train (pass a larger timesteps)"
                    )
                venv.close()
                return out
        else:
            venv = VecNormalize(
                venv,
                norm_obs=norm.get("norm_obs", True),
                norm_reward=norm.get("norm_reward", True),
                clip_obs=float(norm.get("clip_obs", 10.0)),
                clip_reward=float(norm.get("clip_reward", 10.0)),
                gamma=float(algo_hp.get("gamma", 0.99)),
            )
            model = cls(
                algo_hp.get("policy", "MlpPolicy"),
                venv,
                seed=seed,
                device="cpu",
                verbose=0,
                **_algo_kwargs(algo_hp, venv.num_envs),
            )
        (out / "logs").mkdir(exist_ok=True)
        formats = [AppendingCSVOutputFormat(out / "logs" / "progress.csv")]  # SB3's configure() truncates it
        if tensorboard:
            try:
                import torch.utils.tensorboard  # noqa: F401

                formats.append(make_output_format("tensorboard", str(out / "logs")))
            except ImportError:
                print("(tensorboard is not installed: no TensorBoard logs; pip install tensorboard)")
        model.set_logger(Logger(str(out / "logs"), formats))
        if resume_files is not None:
            mark_resume(formats[0], out / "logs" / "progress.csv", int(model.num_timesteps), resume_files[0])
            set_aside_evaluations(out, int(model.num_timesteps))

        planned, timesteps_note = planned_timesteps(model, timesteps)
        if verbose:
            print(f"{algo}: {timesteps_note}", flush=True)
        layout = raw.observation_layout if hasattr(raw, "observation_layout") else raw.venv.observation_layout
        run_config = {
            "algo": algo,
            "seed": seed,
            "timesteps": timesteps,
            "timesteps_planned": planned,
            "timesteps_note": timesteps_note,
            "n_envs": n_envs,
            "num_slots": venv.num_envs,
            "residual": res_cfg,
            "task": task_info,
            "env": {"kwargs": env_kwargs, "resolved": _resolved(cfg)},
            "observation": {
                "fields": list(layout.fields),
                "size": layout.size,
                "slices": {k: [s.start, s.stop] for k, s in layout.slices.items()},
            },
            "hyperparams": hp,
            "hyperparams_file": hp.get("file"),
            "hyperparams_version": hp.get("version"),
            "versions": _versions(),
            "resumed_from": relative_to_run(resume_files[0], out) if resume_files is not None else None,
            "timesteps_history": timesteps_history,
        }
        with atomic_open(out / "config.yaml") as fh:
            fh.write(yaml.safe_dump(plain(run_config), sort_keys=False))
        if command is None and Path(sys.argv[0]).name in ("ptc-env", "cli.py"):
            command = shlex.join(sys.argv)
        if command is not None:
            command = relative_command(command, out)
        else:
            command = (
                f"# python API ({shlex.join(sys.argv)})\n"
                f"train({algo!r}, "
                + (f"task={task_info['name']!r}, " if task_info else f"scenario={cfg.scenario!r}, ")
                + f"timesteps={timesteps}, "
                f"n_envs={n_envs}, seed={seed}, out='.', residual={residual!r}, "
                f"hyperparams={dict(hyperparams or {})!r}"
                + (f", residual_gains={dict(residual_gains)!r}" if residual_gains else "")
                + (f", features={list(features)!r}" if features is not None else "")
                + (f", resume={relative_to_run(resume, out)!r}" if resume is not None else "")
                + "".join(f", {k}={v!r}" for k, v in env_config.items())
                + ")"
            )
        with open(out / "command.txt", "a") as fh:
            fh.write(command + "\n")

        ev = dict(hp.get("eval") or {})
        eval_raw = make_train_env(cfg, int(ev.get("episodes", 16)), None, res_cfg)
        evaluator = PTCEval(eval_raw, int(ev.get("seed", 10_000)), int(float(ev.get("every", 250_000))), out, verbose)
        callbacks = [evaluator]
        if stop_requested is not None:
            callbacks.insert(0, StopOnRequest(stop_requested))
        ckpt_every = int(float(hp.get("checkpoint_every", 0) or 0))
        if ckpt_every > 0:
            callbacks.append(Checkpoint(ckpt_every, out))
        if progress:
            callbacks.append(ProgressBar(planned))  # where learning stops, so that the bar ends full
        t0 = time.time()
        start_steps = model.num_timesteps
        remaining = timesteps - model.num_timesteps

        def save_interrupted(why: str) -> None:
            ckpt = save_checkpoint(model, out)
            saved = [str(ckpt)]
            if not (out / "eval.json").exists():  # no finished run here: model.zip is the newest interrupted one
                Normalization.from_vec_normalize(venv).save(out / "vecnormalize.json")
                save_model(model, out / "model.zip")
                saved.append(str(out / "model.zip"))
            model.logger.close()
            where = out if find_resume_point(out)[0].resolve() == ckpt.resolve() else ckpt
            print(
                f"{why} at {model.num_timesteps} of {timesteps} timesteps: saved {' and '.join(saved)}; continue to "
                f"{timesteps} with: ptc-env train --resume {shlex.quote(str(where))}",
                file=sys.stderr,
                flush=True,
            )

        try:
            if remaining > 0 and not (stop_requested is not None and stop_requested()):
                model.learn(remaining, callback=callbacks, reset_num_timesteps=resume_files is None)
        except KeyboardInterrupt:
            save_interrupted("interrupted")
            venv.close()
            raise
        train_s = time.time() - t0
        if model.num_timesteps < timesteps and stop_requested is not None and stop_requested():
            save_interrupted("stopped")
            venv.close()
            return out

        final = evaluate_model(model, eval_raw, venv, int(ev.get("seed", 10_000)))
        summary = {
            "final_eval": final,
            "history": evaluator.history,
            "num_timesteps": int(model.num_timesteps),
            "train_seconds": round(train_s, 2),
            "total_seconds": round(time.time() - t_start, 2),
            "fps": round((model.num_timesteps - start_steps) / max(train_s, 1e-9), 1),
            "resumed_from": run_config["resumed_from"],
        }
        save_checkpoint(model, out)  # --resume of the folder continues from here
        if (out / "eval.json").exists():  # a resumed run finished: keep the previous final model
            for cur, prev in (
                ("model.zip", "model.prev.zip"),
                ("vecnormalize.json", "vecnormalize.prev.json"),
                ("eval.json", "eval.prev.json"),
            ):
                if (out / cur).exists():
                    atomic_copy(out / cur, out / prev)
        Normalization.from_vec_normalize(venv).save(out / "vecnormalize.json")
        save_model(model, out / "model.zip")
        with atomic_open(out / "eval.json") as fh:
            json.dump(summary, fh, indent=2)
        model.logger.close()
        if verbose:
            print(
                f"trained {algo} for {model.num_timesteps} timesteps in {train_s:.0f} s "
                f"({summary['fps']:.0f} steps/s); "
                f"final eval return {final['mean_return']:.3f}, median ||e(t_f)|| {final['median_e_tf']:.3g}\n"
                f"run folder: {out}"
            )
        venv.close()
        return out
