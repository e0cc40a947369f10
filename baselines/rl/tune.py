"""Ray Tune over :func:`baselines.rl.train.train`: a search space over hyperparameters and task, one run folder
per trial.

    from ray import tune
    from baselines.rl.tune import tune_train
    space = {
        "scenario": tune.grid_search(["paper_g2", "ring"]),           # or "task": a benchmark task
        "timesteps": 200_000,
        "seed": tune.randint(0, 1000),
        "hyperparams": {"learning_rate": tune.loguniform(1e-4, 1e-3)},  # train(hyperparams=...)
        "env": {"disturbance": "paper"},                                 # train(**env_config)
    }
    grid = tune_train(space, out="runs/tune_ppo", num_samples=2)       # 4 trials on this machine
    grid = tune_train(space, out="/shared/tune_ppo", address="auto")   # the same on a running Ray cluster

The same space as plain values (a YAML or JSON file: ``scenario: {grid_search: [paper_g2, ring]}``,
``hyperparams: {learning_rate: {loguniform: [1.0e-4, 1.0e-3]}}``) goes through :func:`search_space` /
:func:`load_space`.

A trial's configuration names :func:`train` arguments (:data:`TRIAL_KEYS`); each trial calls ``train()``
with them, writes its run folder to ``<trial dir>/run`` (the layout of :mod:`baselines.rl.run_folder`: model.zip,
vecnormalize.json, config.yaml, eval.json, ...; ``ptc-env evaluate --policy <it>`` loads it), and
reports the final evaluation (``mean_return``, ``median_e_tf``, ``diverged``, ...) to Tune once, at the end:
``train()`` has no per-iteration hook, so early-stopping schedulers (ASHA, PBT) have nothing to act on;
searchers (random, grid, Optuna, ...) work. ``out/trials.csv`` has one row per trial: its id, run folder,
configuration and final evaluation.

Local by default: Ray starts on this machine with ``num_cpus`` CPUs, and each trial takes
``cpus_per_trial`` (train() runs torch on one thread beside the simulator). ``address`` joins a running
cluster instead (``"auto"``, ``"ray://head:10001"``); then ``out`` must be a path that every node writes
to (a shared filesystem), since each trial writes its run folder on the node that runs it, and the
nodes need this package installed. Ray is imported by the functions that use it.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["TRIAL_KEYS", "SAMPLERS", "run_trial", "tune_train", "check_trial_config", "search_space", "load_space"]

TRIAL_KEYS = ("algo", "scenario", "task", "timesteps", "n_envs", "seed", "residual", "features", "hyperparams", "env")
"""The keys of a trial's configuration: ``train()``'s arguments; ``hyperparams`` and ``env`` are dicts
(``train(hyperparams=...)`` and the env keyword arguments). ``task`` (a benchmark task) replaces ``scenario``;
on a task, ``env`` may set only the task's free keys, as ``train()`` checks."""
SAMPLERS = ("grid_search", "choice", "uniform", "loguniform", "randint")
"""The samplers a plain (YAML / JSON) search space may use: a leaf ``{name: arguments}``."""
_SUMMARY = "trials.csv"
_REPORTED = ("mean_return", "std_return", "mean_e_tf", "median_e_tf", "diverged", "episodes")


def check_trial_config(config: Mapping[str, Any]) -> None:
    """One-line ValueError for a key that is not a trial key, or a ``hyperparams`` / ``env`` that is no dict."""
    unknown = sorted(map(str, set(config) - set(TRIAL_KEYS)))
    if unknown:
        raise ValueError(f"param_space: unknown key(s) {unknown}; allowed: {list(TRIAL_KEYS)}")
    for key in ("hyperparams", "env"):
        if key in config and not isinstance(config[key], Mapping):
            raise ValueError(f"param_space.{key} must be a dict; got {type(config[key]).__name__}")


def search_space(plain: Mapping[str, Any]) -> dict[str, Any]:
    """Tune's search space from plain values: a dict with the single key of a :data:`SAMPLERS` name becomes
    that sampler (``{"grid_search": [3e-4, 1e-3]}``, ``{"choice": [...]}``, ``{"uniform": [lo, hi]}``,
    ``{"loguniform": [lo, hi]}``, ``{"randint": [lo, hi]}``); everything else is kept. So a search space can
    live in a YAML or JSON file (what a command line takes)."""
    from ray import tune

    def convert(value: Any, where: str) -> Any:
        if isinstance(value, Mapping):
            if len(value) == 1 and next(iter(value)) in SAMPLERS:
                name, args = next(iter(value.items()))
                if not isinstance(args, (list, tuple)) or not args:
                    raise ValueError(f"{where}.{name} needs a non-empty list; got {args!r}")
                if name in ("grid_search", "choice"):
                    return getattr(tune, name)(list(args))
                if len(args) != 2:
                    raise ValueError(f"{where}.{name} needs [low, high]; got {args!r}")
                return getattr(tune, name)(*args)
            return {k: convert(v, f"{where}.{k}") for k, v in value.items()}
        return value

    space = {k: convert(v, f"param_space.{k}") for k, v in plain.items()}
    check_trial_config(space)
    return space


def load_space(path: str | Path) -> dict[str, Any]:
    """:func:`search_space` of a YAML (``.yaml``, ``.yml``) or JSON file; a file that does not parse, or is
    no mapping, raises RunFileError naming it."""
    from .run_folder import RunFileError, read_json, read_yaml

    path = Path(path)
    what = f"a search space: a mapping of train() arguments ({', '.join(TRIAL_KEYS)})"
    doc = read_json(path, what) if path.suffix == ".json" else read_yaml(path, what)
    if not isinstance(doc, Mapping):
        raise RunFileError(f"{path}: not {what}; got {type(doc).__name__}")
    return search_space(doc)


def _train_kwargs(config: Mapping[str, Any]) -> dict[str, Any]:
    check_trial_config(config)
    names = ("algo", "scenario", "task", "timesteps", "n_envs", "seed", "residual", "features")
    kw = {k: config[k] for k in names if k in config}
    if "timesteps" in kw:
        kw["timesteps"] = int(float(kw["timesteps"]))
    if "seed" in kw:
        kw["seed"] = int(kw["seed"])
    kw["hyperparams"] = dict(config.get("hyperparams") or {})
    return {**kw, **dict(config.get("env") or {})}


def run_trial(config: dict[str, Any]) -> None:
    """Tune's function trainable: ``train()`` with the trial's configuration, its run folder in the trial
    directory (``<trial dir>/run``, which Tune then keeps under ``out``); reports the final evaluation."""
    from ray import tune

    from .run_folder import read_json
    from .train import train

    out = Path(tune.get_context().get_trial_dir()) / "run"
    run = train(out=out, progress=False, verbose=0, overwrite=True, **_train_kwargs(config))
    summary = read_json(run / "eval.json", "a final evaluation of ptc-env train")
    final = summary["final_eval"]
    tune.report(
        {
            **{k: final[k] for k in _REPORTED},
            "num_timesteps": summary["num_timesteps"],
            "train_seconds": summary["train_seconds"],
        }
    )


def tune_train(  # one keyword per option of ptc-env tune, most of them Tune's own
    param_space: Mapping[str, Any],
    *,
    out: str | Path = "runs/tune",
    num_samples: int = 1,
    metric: str = "mean_return",
    mode: str = "max",
    address: str | None = None,
    num_cpus: int | None = None,
    cpus_per_trial: float = 1.0,
    max_concurrent_trials: int | None = None,
    search_alg: Any = None,
    overwrite: bool = False,
    verbose: int = 1,
) -> Any:
    """Run the trials of ``param_space`` (Tune's search-space dict over :data:`TRIAL_KEYS`); returns Tune's
    ``ResultGrid`` and writes ``out/trials.csv``.

    Args:
        out: the experiment folder (Tune's ``storage_path/name``); a non-empty one is refused unless it
            holds an earlier ``trials.csv`` and ``overwrite=True`` (which removes it first).
        num_samples: Tune's ``num_samples`` (each grid point sampled this often).
        metric, mode: what ``ResultGrid.get_best_result()`` and a ``search_alg`` optimize.
        address: a running Ray cluster (``"auto"``, ``"ray://host:10001"``); None starts Ray locally.
        num_cpus: CPUs of the local Ray (default: all); ignored with ``address``.
        cpus_per_trial: CPUs Tune reserves per trial (at most ``num_cpus / cpus_per_trial`` run at once).
        max_concurrent_trials, search_alg: passed to ``TuneConfig``.
    """
    import ray
    from ray import tune

    check_trial_config(param_space)
    if mode not in ("max", "min"):
        raise ValueError(f"mode must be 'max' or 'min'; got {mode!r}")
    if not (isinstance(num_samples, int) and num_samples >= 1):
        raise ValueError(f"num_samples must be an integer >= 1; got {num_samples!r}")
    if not (math.isfinite(cpus_per_trial) and cpus_per_trial > 0):
        raise ValueError(f"cpus_per_trial must be a number > 0; got {cpus_per_trial!r}")
    out = Path(out).resolve()
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        if not (overwrite and (out / _SUMMARY).is_file()):
            raise FileExistsError(
                f"out={str(out)!r} is not empty; choose another folder (overwrite=True replaces only an earlier "
                f"tune_train experiment, one with a {_SUMMARY})"
            )
        shutil.rmtree(out)
    if not ray.is_initialized():
        if address is not None:
            ray.init(address=address)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False)
    tuner = tune.Tuner(
        tune.with_resources(run_trial, {"cpu": cpus_per_trial}),
        param_space=dict(param_space),
        tune_config=tune.TuneConfig(
            metric=metric,
            mode=mode,
            num_samples=num_samples,
            max_concurrent_trials=max_concurrent_trials,
            search_alg=search_alg,
            trial_dirname_creator=lambda trial: f"trial_{trial.trial_id}",
        ),
        run_config=tune.RunConfig(name=out.name, storage_path=str(out.parent), verbose=verbose),
    )
    grid = tuner.fit()
    rows = [_summary_row(r) for r in grid]
    _write_rows(rows, out / _SUMMARY)
    if verbose:
        errors = sum(1 for r in grid if r.error is not None)
        print(f"{len(rows)} trials ({errors} failed); run folders and {_SUMMARY} in {out}")
    return grid


def _flat(prefix: str, value: Any) -> dict[str, Any]:
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_flat(f"{prefix}.{k}" if prefix else str(k), v))
        return out
    return {prefix: value if isinstance(value, (int, float, str, bool)) or value is None else json.dumps(value)}


def _summary_row(result: Any) -> dict[str, Any]:
    metrics = result.metrics or {}
    row = {
        "trial_id": metrics.get("trial_id", Path(result.path).name.removeprefix("trial_")),
        "run_folder": str(Path(result.path) / "run"),  # where Tune keeps the trial directory
        "error": "" if result.error is None else str(result.error).strip().splitlines()[-1][:200],
    }
    row.update(_flat("config", result.config or {}))
    row.update({k: metrics[k] for k in (*_REPORTED, "num_timesteps", "train_seconds") if k in metrics})
    return row


def _write_rows(rows: list[dict[str, Any]], path: Path) -> None:
    from .run_folder import atomic_open

    columns: list[str] = []
    for r in rows:
        columns += [k for k in r if k not in columns]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "w") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
