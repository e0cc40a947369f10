"""Policy specs: what a ``--policy`` (or a policy given to the harness in Python) names, resolved in one place.

A spec is one of:

* a registered policy, optionally with gains of its own: ``tbg_sampled_delay:min_horizon=50``; the
  reference policies ``zero`` and ``random`` (:mod:`baselines.references`) are registered names too;
* a run folder written by ``ptc-env train``, or its model path (:class:`~baselines.rl.learned.LearnedPolicy`);
* a folder of run folders: the independent training seeds of one learned method (:func:`resolve_policy`);
* a controller of your own: ``my_pkg.my_module:make_policy``, ``path/to/file.py:make_policy`` or, in
  Python, the factory itself (:mod:`.own_policy`).

From it come the observation fields its env needs (:func:`policy_fields`), the policy for an env
(:func:`make_eval_policy`), a row's label (:func:`spec_label`), the text a result file records
(:func:`spec_text`), the kind of row it makes (:func:`spec_kind`: ``scripted``, ``learned`` or ``own``)
and, for a learned run, the task it was trained on (:func:`training_task`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from ..policy import Policy
from ..registry import POLICIES, fields_for, make_policy, parse_policy_spec
from .own_policy import is_own_spec, make_own_policy, own_fields, own_label, own_spec_text

__all__ = [
    "PolicyLike",
    "Kind",
    "scripted_spec",
    "spec_kind",
    "spec_label",
    "spec_text",
    "policy_fields",
    "check_gains",
    "make_eval_policy",
    "is_run",
    "resolve_policy",
    "training_task",
]

#: A policy spec: a string (module docstring) or, for a controller of your own, its factory.
PolicyLike = str | Callable[..., Any]
#: The kind of row a spec makes: ``own`` (one run, intervals over episodes), ``scripted`` or ``learned``.
Kind = Literal["scripted", "learned", "own"]


def scripted_spec(spec: PolicyLike) -> tuple[str, dict[str, Any]] | None:
    """``(name, gains)`` of a registered policy's spec, None for any other spec (a path, your own factory)."""
    return None if is_own_spec(spec) else parse_policy_spec(spec)  # type: ignore[arg-type]


def spec_kind(spec: PolicyLike) -> Kind:
    """The kind of row ``spec`` makes: ``own``, ``scripted`` (every registered name) or ``learned``."""
    if is_own_spec(spec):
        return "own"
    return "scripted" if scripted_spec(spec) is not None else "learned"


def spec_label(spec: PolicyLike) -> str:
    """A row's label: a registered spec as given, your own factory by :func:`.own_policy.own_label`, a run
    folder by its name, a model file by its run folder (and its stem when that is not ``model``)."""
    kind = spec_kind(spec)
    if kind == "own":
        return own_label(spec)
    if kind == "scripted":
        return str(spec)
    p = Path(spec)  # type: ignore[arg-type]
    if p.is_dir():
        return p.name
    return p.parent.name if p.stem == "model" else f"{p.parent.name}/{p.stem}"


def spec_text(spec: PolicyLike) -> str:
    """The spec as a result file records it: a string as given, a factory as ``module:qualname``."""
    return own_spec_text(spec) if is_own_spec(spec) else str(spec)


def _unknown_policy(spec: str) -> ValueError:
    if spec.endswith(".py") and Path(spec).is_file():
        return ValueError(f"policy {spec!r}: name the factory in the file too, as {spec}:make_policy")
    return ValueError(
        f"policy {spec!r} is neither a registered policy {sorted(POLICIES)}, an existing run folder / model "
        "path, nor a factory of your own (module:factory or file.py:factory)"
    )


def _learned_path(spec: str) -> str:
    """``spec`` when it is an existing path a learned policy may be read from, else the error naming it."""
    if not spec.strip() or spec.endswith(".py") or not Path(spec).exists():  # "" is no path: not "."
        raise _unknown_policy(spec)
    return spec


def policy_fields(spec: PolicyLike) -> tuple[str, ...]:
    """The observation fields the env must have for ``spec`` (a learned run's training layout)."""
    if is_own_spec(spec):
        return own_fields(spec)
    scripted = scripted_spec(spec)
    if scripted is not None:
        return fields_for([scripted[0]])
    from ..rl.learned import read_learned_config

    return tuple(read_learned_config(_learned_path(str(spec)))["observation"]["fields"])


def check_gains(spec: PolicyLike, make_env: Callable[[tuple[str, ...]], Any]) -> None:
    """Build a scripted spec with gains, or a controller of your own, once on ``make_env(its observation
    fields)``, so that a wrong gain or a factory that fails is an error before any episode runs (other
    specs: nothing to do)."""
    if is_own_spec(spec) or (scripted_spec(spec) or ("", {}))[1]:
        make_eval_policy(spec, make_env(policy_fields(spec)))


def make_eval_policy(spec: PolicyLike, env: Any, *, allow_pickle: bool = False) -> Policy:
    """The policy named by ``spec`` (module docstring) for ``env``.

    ``allow_pickle`` lets a learned run's old pickled normalization statistics load (trusted runs only)."""
    if is_own_spec(spec):
        return make_own_policy(spec, env)
    scripted = scripted_spec(spec)
    if scripted is not None:
        name, gains = scripted
        try:
            return make_policy(name, env, **gains)
        except (TypeError, ValueError) as exc:  # an unknown gain keyword, or a gain out of its range
            raise ValueError(f"policy {spec!r}: {exc}") from None
    from ..rl.learned import LearnedPolicy

    return LearnedPolicy(env, _learned_path(str(spec)), allow_pickle=allow_pickle)


def is_run(path: Path) -> bool:
    """Whether ``path`` is a run folder of ``ptc-env train`` (config.yaml and model.zip)."""
    return (path / "config.yaml").is_file() and (path / "model.zip").is_file()


def resolve_policy(spec: PolicyLike) -> tuple[str, list[PolicyLike]]:
    """``(label, runs)``: a registered spec or a controller of your own is one run of itself; a run folder is
    one run; a folder of run folders is the training seeds of one method (sorted by name). A model file is
    labelled by its stem here (a benchmark row's label), unlike :func:`spec_label`."""
    kind = spec_kind(spec)
    if kind == "own":
        policy_fields(spec)  # a clear error for a module that does not import
        return own_label(spec), [spec]
    if kind == "scripted":
        return str(spec), [spec]
    p = Path(spec)  # type: ignore[arg-type]
    if p.is_dir() and not is_run(p):
        runs: list[PolicyLike] = sorted(str(c) for c in p.iterdir() if c.is_dir() and is_run(c))
        if not runs:
            raise ValueError(f"policy {spec!r}: a folder with neither a run (config.yaml + model.zip) nor run folders")
        return p.name, runs
    policy_fields(spec)  # a clear error for a missing path
    return (p.name if p.is_dir() else p.stem), [spec]


def training_task(spec: PolicyLike) -> str | None:
    """The benchmark task a learned spec's (first) run was trained on; None for any other spec, or a run
    trained on a scenario."""
    if spec_kind(spec) != "learned":
        return None
    from ..rl.run_folder import RunFileError, load_run_config

    _, runs = resolve_policy(spec)
    path = Path(runs[0]) / "config.yaml"  # type: ignore[arg-type]
    task = load_run_config(path).get("task") or {}
    if not isinstance(task, dict) or not isinstance(task.get("name", ""), str):
        raise RunFileError(f"{path}: its 'task' is not a task record (a mapping with a name); expected a run "
                           "configuration of ptc-env train")  # fmt: skip
    return task.get("name")
