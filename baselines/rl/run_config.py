"""What a training run is (:class:`RunConfig`), resolved and checked once from ``train()``'s arguments.

:func:`build_run_config` turns the arguments (:class:`TrainRequest`, :class:`RunFlags`) into a
:class:`RunConfig`: for a new run from the hyperparameter file (``default`` <- the task's or scenario's
section <- ``hyperparams``) and the env options (the task's frozen configuration or the file's ``env``
section <- the keyword arguments); for ``resume`` from the run's own config.yaml, refusing any argument
that would change the run (:func:`resume_conflicts`). Everything :func:`baselines.rl.train.train` does
afterwards reads the RunConfig, so each setting has one resolved value, and each check happens here,
before the run folder is touched. Module-level imports are light.
"""

from __future__ import annotations

import contextlib
import math
import shlex
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from .._jsonable import plain
from .hyperparams import ALGOS, deep_merge, load_hyperparams, nest
from .residual import ResidualConfig
from .run_folder import (
    RunFileError,
    find_resume_point,
    kwargs_for_yaml,
    load_run_config,
    relative_command,
    relative_to_run,
)

__all__ = [
    "TrainRequest",
    "RunFlags",
    "ResumePoint",
    "RunConfig",
    "build_run_config",
    "resume_conflicts",
    "check_settings",
    "blame_config",
]


@dataclass(frozen=True)
class TrainRequest:
    """``train()``'s arguments that say what to train, as given (None: not given). See
    :func:`baselines.rl.train.train` for each; ``env`` holds its env keyword arguments."""

    algo: str | None = None
    scenario: str | None = None
    task: str | None = None
    timesteps: int | float | str | None = None
    n_envs: int | None = None
    seed: int | None = None
    out: str | Path | None = None
    residual: str | None = None
    residual_gains: Mapping[str, Any] | None = None
    features: Sequence[str] | None = None
    hyperparams: Mapping[str, Any] | None = None
    env: Mapping[str, Any] | None = None
    resume: str | Path | None = None


@dataclass(frozen=True)
class RunFlags:
    """``train()``'s arguments that say how to run it; none changes what is trained (a resume may differ in
    them). ``command``: the line command.txt records (None: the command line of ``ptc-env``, or the Python
    call)."""

    overwrite: bool = False
    allow_pickle: bool = False
    tensorboard: bool = False
    progress: bool = True
    verbose: int = 1
    command: str | None = None
    stop_requested: Callable[[], bool] | None = None


class ResumePoint(NamedTuple):
    """The files a resumed run continues from (:func:`baselines.rl.run_folder.find_resume_point`)."""

    checkpoint: Path
    statistics: Path
    config: Path


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


# the sections of config.yaml that a resume reads, and what each must be
RESUMED_TYPES = {
    "algo": (lambda v: isinstance(v, str), "an algorithm name"),
    "hyperparams": (lambda v: isinstance(v, dict), "a mapping of hyperparameters"),
    "env.kwargs": (lambda v: isinstance(v, dict), "a mapping of env options"),
    "seed": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "n_envs": (_is_count, "an integer >= 1"),
    "timesteps": (_is_count, "an integer >= 1"),
}

# hyperparameters train() reads as numbers (YAML 1.1 may hold them as strings: 2.5e5), and their least value
SETTINGS = {"torch_threads": 1, "checkpoint_every": 0, "eval.every": 1, "eval.episodes": 1, "eval.seed": 0}


def check_settings(hp: Mapping[str, Any], config: Path | None = None) -> None:
    """The settings train() reads besides the algorithm's and the residual's: :data:`SETTINGS` numbers; a bad
    one is a ValueError naming it (and config.yaml, for a resumed run: RunFileError)."""
    where = f"{config}: hyperparameter" if config is not None else f"hyperparameter (from {hp.get('file')} or --hp)"
    error = RunFileError if config is not None else ValueError
    for key, least in SETTINGS.items():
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


@contextlib.contextmanager
def blame_config(resume: ResumePoint | None) -> Iterator[None]:
    """While a resumed run is rebuilt from its config.yaml, an error of what the file says names the file."""
    try:
        yield
    except RunFileError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        if resume is None:
            raise
        why = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        raise RunFileError(
            f"{resume.config}: its settings do not rebuild the run ({why}); expected the configuration that "
            "ptc-env train wrote"
        ) from exc


@dataclass(frozen=True)
class RunConfig:
    """One run's setup, fixed when the run is created (what its config.yaml records), and how it is run.

    Args:
        algo: one of :data:`baselines.rl.hyperparams.ALGOS`.
        seed: torch / numpy / SB3 and the envs (env b gets seed + b).
        n_envs: B environments.
        timesteps: the target, in slot-steps.
        out: the run folder.
        hyperparams: the resolved hyperparameters (``version``, ``file`` and ``scenario`` included).
        env_kwargs: the env keyword arguments the run is built and rebuilt from (the task's or the file's,
            then the given env options, then what the network and the residual need).
        residual: the residual's settings; None for a plain run.
        task: the benchmark task's description (:meth:`ptc_env.tasks.Task.as_dict`); None for a scenario run.
        timesteps_history: the targets set at creation and by every resume that gave one.
        resume: the files a resumed run continues from; None for a new run.
        flags: how it is run (:class:`RunFlags`).
        request: the arguments it was built from (command.txt records them for a Python call).

    Checked when built: the algorithm and :data:`SETTINGS` (for a resumed run an error names its config.yaml);
    :class:`~baselines.rl.residual.ResidualConfig` checks its own fields.
    """

    algo: str
    seed: int
    n_envs: int
    timesteps: int
    out: Path
    hyperparams: dict[str, Any]
    env_kwargs: dict[str, Any]
    residual: ResidualConfig | None
    task: dict[str, Any] | None
    timesteps_history: tuple[dict[str, Any], ...]
    resume: ResumePoint | None
    flags: RunFlags
    request: TrainRequest

    def __post_init__(self) -> None:
        config = None if self.resume is None else self.resume.config
        if self.algo not in ALGOS:
            where = "" if config is None else f"{config}: "
            error = ValueError if config is None else RunFileError
            raise error(f"{where}algo must be one of {ALGOS}; got {self.algo!r}")
        check_settings(self.hyperparams, config)

    @property
    def scenario(self) -> str | None:
        """The scenario of a scenario run (None on a task: the task names its own)."""
        return None if self.task is not None else self.env_kwargs.get("scenario")

    @property
    def resumed_from(self) -> str | None:
        """The checkpoint a resumed run continues from, relative to the run folder (None for a new run)."""
        return None if self.resume is None else relative_to_run(self.resume.checkpoint, self.out)

    def command_line(self, scenario: str) -> str:
        """The line command.txt records: the given ``command`` or the ``ptc-env`` command line, its paths
        relative to the run folder, or else the Python call (``scenario``: the env's, for a scenario run)."""
        command = self.flags.command
        if command is None and Path(sys.argv[0]).name in ("ptc-env", "cli.py"):
            command = shlex.join(sys.argv)
        if command is not None:
            return relative_command(command, self.out)
        req = self.request
        return (
            f"# python API ({shlex.join(sys.argv)})\n"
            f"train({self.algo!r}, "
            + (f"task={self.task['name']!r}, " if self.task else f"scenario={scenario!r}, ")
            + f"timesteps={self.timesteps}, "
            f"n_envs={self.n_envs}, seed={self.seed}, out='.', residual={req.residual!r}, "
            f"hyperparams={dict(req.hyperparams or {})!r}"
            + (f", residual_gains={dict(req.residual_gains)!r}" if req.residual_gains else "")
            + (f", features={list(req.features)!r}" if req.features is not None else "")
            + (f", resume={relative_to_run(req.resume, self.out)!r}" if req.resume is not None else "")
            + "".join(f", {k}={v!r}" for k, v in (req.env or {}).items())
            + ")"
        )


def build_run_config(request: TrainRequest, flags: RunFlags) -> RunConfig:
    """The run ``request`` asks for: a new one, or the run ``request.resume`` continues (see the module
    docstring). Raises ValueError naming the argument at fault (RunFileError naming a resumed run's file)."""
    if request.resume is not None:
        return _resumed_run(request, flags)
    return _new_run(request, flags)


def _task_setup(algo: str, request: TrainRequest) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``(hyperparameters, env keyword arguments, task description)`` of a run on a benchmark task."""
    from ptc_env.tasks import FREE_KEYS, get_task

    if request.scenario is not None:
        raise ValueError("give a task or a scenario to train on, not both")
    task = get_task(request.task)
    env_config = dict(request.env or {})
    fixed = sorted(set(env_config) - set(FREE_KEYS))
    if fixed:
        raise ValueError(f"task {request.task!r} is frozen: {fixed} cannot be set (only {list(FREE_KEYS)})")
    hp = load_hyperparams(algo, request.task, request.hyperparams)
    hp_env = {k: v for k, v in (hp.get("env") or {}).items() if k in FREE_KEYS}
    env_kwargs = {
        **kwargs_for_yaml(dict(task.config)),
        "normalize_actions": True,
        **kwargs_for_yaml(hp_env),
        **kwargs_for_yaml(env_config),
    }
    return hp, env_kwargs, task.as_dict()


def _new_run(request: TrainRequest, flags: RunFlags) -> RunConfig:
    algo = request.algo or "ppo"
    if request.task is not None:
        hp, env_kwargs, task = _task_setup(algo, request)
    else:
        hp = load_hyperparams(algo, request.scenario, request.hyperparams)
        env_kwargs = {
            "scenario": hp["scenario"],
            **kwargs_for_yaml(hp.get("env") or {}),
            **kwargs_for_yaml(dict(request.env or {})),
        }
        task = None
    residual = None
    if request.residual:
        residual = ResidualConfig.from_hyperparams(request.residual, hp, request.residual_gains, request.features)
    elif request.features:
        raise ValueError("features are computed for residual runs only (give residual=...)")
    out = Path(request.out) if request.out is not None else Path("runs") / f"{algo}_{request.task or hp['scenario']}"
    timesteps = int(float(request.timesteps if request.timesteps is not None else hp["timesteps"]))
    return _complete(
        algo, 0 if request.seed is None else request.seed, request.n_envs or hp["n_envs"], timesteps, out, hp,
        env_kwargs, residual, task, ({"timesteps": timesteps, "set_by": "created"},), None, flags, request,
    )  # fmt: skip


def _resumed_run(request: TrainRequest, flags: RunFlags) -> RunConfig:
    if flags.overwrite:
        raise ValueError(
            "--overwrite / overwrite=True cannot be given with --resume: it would remove the run it resumes"
        )
    resume = ResumePoint(*find_resume_point(request.resume, flags.allow_pickle))
    saved = load_run_config(resume.config, types=RESUMED_TYPES)
    run_dir = resume.config.parent
    conflicts = resume_conflicts(
        saved, run_dir, algo=request.algo, scenario=request.scenario, task=request.task, residual=request.residual,
        features=request.features, residual_gains=request.residual_gains, hyperparams=request.hyperparams,
        n_envs=request.n_envs, seed=request.seed, out=request.out, env_config=request.env,
    )  # fmt: skip
    if conflicts:
        option, given, fixed = conflicts[0]
        raise ValueError(
            f"{option} {given} conflicts with --resume {run_dir}: the run has {fixed}, fixed when it was "
            f"created (only --timesteps may change on resume; start a new run in another --out)"
        )
    history = list(saved.get("timesteps_history") or [{"timesteps": saved["timesteps"], "set_by": "created"}])
    if request.timesteps is None:
        timesteps = saved["timesteps"]  # the run's own target, not the hyperparameter file's
    else:
        timesteps = int(float(request.timesteps))
        where = relative_to_run(resume.checkpoint, run_dir)
        history.append({"timesteps": timesteps, "set_by": "resume", "from": where})
    with blame_config(resume):
        residual = None if saved.get("residual") is None else ResidualConfig.from_section(saved["residual"])
    return _complete(
        saved["algo"], saved["seed"], saved["n_envs"], timesteps, run_dir, saved["hyperparams"],
        dict(saved["env"]["kwargs"]), residual, saved.get("task"), tuple(history), resume, flags, request,
    )  # fmt: skip


def _complete(  # the parts of one RunConfig, each resolved by its own step of train()
    algo: str,
    seed: int,
    n_envs: int,
    timesteps: int,
    out: Path,
    hp: dict[str, Any],
    env_kwargs: dict[str, Any],
    residual: ResidualConfig | None,
    task: dict[str, Any] | None,
    history: tuple[dict[str, Any], ...],
    resume: ResumePoint | None,
    flags: RunFlags,
    request: TrainRequest,
) -> RunConfig:
    """The RunConfig of a new or resumed run, with the env options the network and the residual need."""
    if residual is None:  # the network's input in float32 (a residual run's env stays float64 for its exact base)
        env_kwargs.setdefault("obs_dtype", "float32")
    else:  # what the scripted base reads, besides what the run asked for
        from ..registry import fields_for

        with blame_config(resume):
            fields = fields_for([residual.base], tuple(env_kwargs.get("observation_fields") or ()) or None)
        env_kwargs["observation_fields"] = list(fields)
    return RunConfig(
        algo=algo, seed=seed, n_envs=int(n_envs), timesteps=int(float(timesteps)), out=out, hyperparams=hp,
        env_kwargs=env_kwargs, residual=residual, task=task, timesteps_history=tuple(history), resume=resume,
        flags=flags, request=request,
    )  # fmt: skip


def _flag(name: str) -> str:
    """The command-line option of a ``train()`` argument or env option (what a resume conflict names)."""
    return {"hyperparams": "--hp", "residual_gains": "residual_gains"}.get(name, "--" + name.replace("_", "-"))


def resume_conflicts(  # one keyword per option train() takes, named as train() names it
    saved: Mapping[str, Any],
    run_dir: Path,
    *,
    algo: str | None = None,
    scenario: str | None = None,
    task: str | None = None,
    residual: str | None = None,
    features: Sequence[str] | None = None,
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
    where = f"task {run_task}" if run_task else f"scenario {kwargs.get('scenario')}"
    if algo is not None and algo != saved["algo"]:
        found.append((_flag("algo"), algo, f"algo {saved['algo']}"))
    if task is not None and task != run_task:
        found.append((_flag("task"), task, where))
    if scenario is not None and (run_task is not None or scenario != kwargs.get("scenario")):
        found.append((_flag("scenario"), scenario, where))
    if residual is not None and residual != res.get("base"):
        found.append((_flag("residual"), residual, f"residual {res.get('base')}"))
    if features is not None and list(features) != list(res.get("features") or []):
        found.append((_flag("features"), str(list(features)), f"features {res.get('features')}"))
    if residual_gains and plain(dict(residual_gains)) != (res.get("gains") or {}):
        found.append((_flag("residual_gains"), str(dict(residual_gains)), f"gains {res.get('gains')}"))
    for key, value in dict(hyperparams or {}).items():
        if deep_merge(saved["hyperparams"], nest({key: value})) != saved["hyperparams"]:
            found.append((_flag("hyperparams"), f"{key}={value!r}", "other hyperparameters (its config.yaml)"))
    for key, value in kwargs_for_yaml(dict(env_config or {})).items():
        if value != kwargs.get(key):
            found.append((_flag(key), repr(value), f"{key}={kwargs.get(key)!r}"))
    if n_envs is not None and int(n_envs) != int(saved["n_envs"]):
        found.append((_flag("n_envs"), str(n_envs), f"n_envs {saved['n_envs']}"))
    if seed is not None and int(seed) != int(saved["seed"]):
        found.append((_flag("seed"), str(seed), f"seed {saved['seed']}"))
    if out is not None and Path(out).resolve() != Path(run_dir).resolve():
        found.append((_flag("out"), str(out), "its own folder (a resumed run is continued in place)"))
    return found
