"""Your own controller, scored by the harness beside the shipped rows: ``MODULE:FACTORY`` or ``FILE.py:FACTORY``.

A policy spec names a factory of your own when it is ``LEFT:NAME`` with NAME a Python identifier (dots
allowed: ``Class.build``; never an ``=``, which makes a scripted spec with gains, ``tbg_sampled_delay:
min_horizon=50``) and LEFT a dotted module name or a path ending in ``.py``, LEFT not being a registered
scripted policy. The module is imported with the current directory on ``sys.path`` (a ``.py`` file with its
own folder there), so ``examples.my_controller:make_policy`` imports from the repository root even through
the ``ptc-env`` console script. In Python a factory may also be passed itself, labelled by its qualified
name.

The contract (:func:`make_own_policy`) is the one docstring the documentation quotes; every way it can be
broken is an :class:`OwnPolicyError` (a ``ValueError``) of one line that names the spec, raised before the
first episode where it can be and, for what the policy does while running, at the step where it happens.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import re
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ptc_env.observations import DEFAULT_FIELDS, FIELDS

from ..policy import Policy, PolicySpec
from ..registry import POLICIES

__all__ = ["OwnPolicyError", "OwnPolicy", "is_own_spec", "own_label", "own_spec_text", "own_fields", "make_own_policy"]

_DOTTED = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


class OwnPolicyError(ValueError):
    """A controller of your own that cannot be imported, built or run; the message names its spec."""


def _one_line(exc: BaseException) -> str:
    """``Type: message`` on one line, as the command line prints an error."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def is_own_spec(spec: Any) -> bool:
    """Whether ``spec`` names a factory of your own: a callable, or a string ``LEFT:NAME`` (module docstring)."""
    if callable(spec):
        return True
    if not isinstance(spec, str):
        return False
    left, sep, name = spec.rpartition(":")
    if not sep or left in POLICIES or not _DOTTED.fullmatch(name):
        return False
    return left.endswith(".py") or bool(_DOTTED.fullmatch(left))


def own_spec_text(spec: str | Callable[..., Any]) -> str:
    """The spec as text: a string as given, a callable as ``module:qualname`` (what a result file records)."""
    if isinstance(spec, str):
        return spec
    return f"{getattr(spec, '__module__', '?')}:{getattr(spec, '__qualname__', type(spec).__qualname__)}"


def own_label(spec: str | Callable[..., Any]) -> str:
    """A row's label: a string spec as given, a callable by its qualified name."""
    if isinstance(spec, str):
        return spec
    return str(getattr(spec, "__qualname__", type(spec).__qualname__))


def _import_file(spec: str, path: Path) -> ModuleType:
    """``path`` as a module (once per process), with its folder on ``sys.path`` while it runs, as for a script."""
    if not path.is_file():
        raise OwnPolicyError(f"policy {spec!r}: no file {str(path)!r}")
    name = f"_ptc_env_own_{path.stem}_{hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:10]}"
    if name in sys.modules:
        return sys.modules[name]
    loader_spec = importlib.util.spec_from_file_location(name, path)
    if loader_spec is None or loader_spec.loader is None:
        raise OwnPolicyError(f"policy {spec!r}: {str(path)!r} cannot be imported as a Python file")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module
    try:
        with _on_path(str(path.resolve().parent)):
            loader_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise OwnPolicyError(f"policy {spec!r}: importing {str(path)!r} raised {_one_line(exc)}") from exc
    return module


@contextmanager
def _on_path(folder: str) -> Iterator[None]:
    """``folder`` at the front of ``sys.path`` for the ``with`` block only (left alone if it is there already):
    the import sees it, and the process's path is as it was afterwards."""
    added = folder not in sys.path
    if added:
        sys.path.insert(0, folder)
    try:
        yield
    finally:
        if added and folder in sys.path:
            sys.path.remove(folder)


def _import_module(spec: str, module: str) -> ModuleType:
    try:
        with _on_path(os.getcwd()):
            return importlib.import_module(module)
    except Exception as exc:
        hint = ""
        if isinstance(exc, ModuleNotFoundError) and exc.name == module.split(".")[0]:
            hint = f" (looked in {os.getcwd()} too)"
            if "." not in module:  # perhaps a scripted name mistyped
                hint = f" (looked in {os.getcwd()} too; nor is {module!r} a registered policy {sorted(POLICIES)})"
        raise OwnPolicyError(f"policy {spec!r}: cannot import module {module!r}: {_one_line(exc)}{hint}") from exc


def load_factory(spec: str | Callable[..., Any]) -> Callable[..., Any]:
    """The factory ``spec`` names (a callable: itself)."""
    if callable(spec):
        if not isinstance(spec, type) and callable(getattr(spec, "predict", None)):
            raise OwnPolicyError(
                f"policy {own_label(spec)!r}: pass the factory that builds the policy from a PolicySpec, not a policy"
            )
        return spec
    left, _, name = spec.rpartition(":")
    module = _import_file(spec, Path(left)) if left.endswith(".py") else _import_module(spec, left)
    obj: Any = module
    for part in name.split("."):
        if not hasattr(obj, part):
            public = sorted(k for k, v in vars(module).items() if callable(v) and not k.startswith("_"))
            raise OwnPolicyError(f"policy {spec!r}: {left!r} has no attribute {name!r} (its callables: {public})")
        obj = getattr(obj, part)
    if not callable(obj):
        raise OwnPolicyError(f"policy {spec!r}: {left}:{name} is of type {type(obj).__name__}, not a callable factory")
    return obj


def own_fields(spec: str | Callable[..., Any]) -> tuple[str, ...]:
    """The env's observation fields: the default (local) ones plus the factory's ``required_fields``, if any."""
    extra = tuple(getattr(load_factory(spec), "required_fields", ()) or ())
    unknown = [f for f in extra if f not in FIELDS]
    if unknown:
        raise OwnPolicyError(
            f"policy {own_label(spec)!r}: required_fields {unknown} are no observation fields; "
            f"choose from {list(FIELDS)}"
        )
    return tuple(DEFAULT_FIELDS) + tuple(f for f in extra if f not in DEFAULT_FIELDS)


def make_own_policy(spec: str | Callable[..., Any], env: Any) -> OwnPolicy:
    """The contract: ``factory(spec: PolicySpec)`` returns the policy of every agent of one env.

    The factory receives :class:`~baselines.policy.PolicySpec` (the env's public description: order, t_f, the
    control period dt, the observation layout ``spec.slices``, the action bound) and returns either a
    :class:`~baselines.policy.Policy` (implement ``act(obs) -> v``: ``obs`` ``(M, obs_dim)``, one row per agent
    of every episode of a batch, ``v`` ``(M,)``, row i from row i alone) or any object with SB3's
    ``predict(observation, state=None, episode_start=None, deterministic=True) -> (actions, state)``, which
    gets the same rows and returns M actions (shape ``(M,)`` or ``(M, 1)``) in the env's action units: v itself,
    or v / action_bound when ``spec.normalize_actions``; the benchmark tasks act in v, clipped to the bound.
    ``reset()`` and ``seed_episodes(seeds)`` are called before each batch of episodes when the object has them.
    The env holds the default (local) observation fields, plus those in the factory's ``required_fields``
    attribute (a Policy subclass passed as the factory has its own). The factory may be called more than once
    (once to check it before any episode, then once per env). Breaking the contract raises
    :class:`OwnPolicyError` naming the spec."""
    factory = load_factory(spec)
    label = own_label(spec)
    try:
        inner = factory(PolicySpec.from_env(env))
    except Exception as exc:
        raise OwnPolicyError(f"policy {label!r}: the factory raised {_one_line(exc)}") from exc
    if not callable(getattr(inner, "predict", None)):
        raise OwnPolicyError(
            f"policy {label!r}: the factory returned an object of type {type(inner).__name__}, not a policy (a "
            "baselines.policy.Policy or an object with predict(observation, state=None, episode_start=None, "
            "deterministic=True))"
        )
    return OwnPolicy(env, inner, label)


class OwnPolicy(Policy):
    """Your policy as the harness runs it: every call checked, every failure one :class:`OwnPolicyError` line."""

    name = "own"

    def __init__(self, env: Any, inner: Any, label: str) -> None:
        super().__init__(env)
        self.inner, self.label = inner, label
        self._t = self.spec.slices.get("t")

    def _fail(self, what: str, obs: np.ndarray | None = None) -> OwnPolicyError:
        when = ""
        if obs is not None and self._t is not None and obs.ndim == 2 and obs.shape[0]:
            when = f" at t = {float(obs[0, self._t.start]):.6g} s"
        return OwnPolicyError(f"policy {self.label!r}{when}: {what}")

    def reset(self, rows: np.ndarray | None = None) -> None:
        if callable(getattr(self.inner, "reset", None)):
            try:
                self.inner.reset() if rows is None else self.inner.reset(rows)
            except Exception as exc:
                raise self._fail(f"reset() raised {_one_line(exc)}") from exc

    def seed_episodes(self, seeds: list[int]) -> None:
        if callable(getattr(self.inner, "seed_episodes", None)):
            try:
                self.inner.seed_episodes(seeds)
            except Exception as exc:
                raise self._fail(f"seed_episodes() raised {_one_line(exc)}") from exc

    def predict(
        self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        if isinstance(observation, Mapping):
            return self(observation), state
        obs = np.atleast_2d(np.asarray(observation, dtype=float))
        try:
            out = self.inner.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        except Exception as exc:
            raise self._fail(f"predict() raised {_one_line(exc)}", obs) from exc
        if not (isinstance(out, tuple) and len(out) == 2):
            raise self._fail(
                f"predict() returned an object of type {type(out).__name__}; expected the pair (actions, state)", obs
            )
        return self._checked(out[0], obs), out[1]

    def _checked(self, actions: Any, obs: np.ndarray) -> np.ndarray:
        """``actions`` as ``(M, 1)`` floats, refused unless there is one finite action per observation row."""
        M = obs.shape[0]
        try:
            a = np.asarray(actions, dtype=float)
        except (TypeError, ValueError) as exc:
            raise self._fail(f"actions are not numbers ({_one_line(exc)})", obs) from None
        if a.shape not in ((M,), (M, 1)):
            raise self._fail(
                f"actions of shape {a.shape} for {M} observation rows (one per agent of each episode of the batch); "
                f"expected ({M},) or ({M}, 1)",
                obs,
            )
        bad = np.flatnonzero(~np.isfinite(a.reshape(M)))
        if bad.size:
            raise self._fail(f"non-finite action {a.reshape(M)[bad[0]]} in row {bad[0]} ({bad.size} of {M} rows)", obs)
        return a.reshape(M, 1)

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(observations)
        a = self.predict(np.stack([observations[k] for k in agents]).astype(float))[0]
        return {k: a[i] for i, k in enumerate(agents)}

    def act(self, obs: np.ndarray) -> np.ndarray:
        """v per row, in v's units whatever the action scaling (the harness itself calls :meth:`predict`)."""
        a = self.predict(obs)[0][:, 0]
        return a * self.spec.action_bound if self.spec.normalize_actions else a
