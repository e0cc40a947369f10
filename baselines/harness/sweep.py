"""Parameter sweeps: plain configurations in, one metrics row per episode out, on any executor.

    from baselines.harness.sweep import grid, sweep, write_rows

    base = {"scenario": "paper_g2", "env": {"dt": 1e-3}, "policy": "tbg_robust", "seeds": {"start": 0, "count": 20}}
    configs = grid(base, **{"env.t_f": [3, 5], "gains.k1": [1.0, 2.5]})
    rows = sweep(configs)                                   # serial, in this process
    rows = sweep(configs, ProcessPoolExecutor(4))           # or any concurrent.futures.Executor
    write_rows(rows, "results/sweep.csv")

A configuration is a dict of plain values only (str, int, float, bool, None, lists and dicts of them), so
it pickles to a worker and round-trips through JSON or YAML. Its keys (anything else is rejected):

``policy`` (required)
    a registered scripted policy (``baselines.registry.list_policies()``).
``scenario`` (default ``"paper_g2"``)
    a scenario preset (``ptc_env.list_scenarios()``).
``env`` (default ``{}``)
    :class:`~ptc_env.config.EnvConfig` overrides by field name: ``dt``, ``t_f``, ``n_followers``,
    ``order``, ``graph`` (a preset name), ``disturbance`` (a name), ``comm_delay``, ``integrator``,
    ``initial_state`` (``"paper"``, ``"uniform"`` or an (N, n) nested list), ``leader_state`` (a list),
    ``reward`` (a dict of :class:`~ptc_env.reward.RewardConfig` weights), ... The observation fields the
    policy needs are added to ``observation_fields``; ``render_mode`` is not allowed.
``gains`` (default ``{}``)
    keyword arguments of the policy (``make_policy(policy, env, **gains)``).
``seeds`` (default ``[0]``)
    a list of ints, or ``{"start": s, "count": c}`` for ``s, s+1, ..., s+c-1``. Episode k replays
    ``env.reset(seed=seeds[k])``; all of them run as one batch (``ptc_env.rollouts``). At most
    :data:`MAX_SEEDS` seeds per configuration (each episode keeps a metrics row in memory); split more
    over several configurations. :func:`estimate` gives a configuration's size before it runs.
``tol`` (default ``1e-4``, the paper's)
    the tolerance of the settling time and of the success verdict (``metrics.summarize``).
``max_steps`` (default None: the whole horizon)
    stop every episode after this many control steps.
``max_batch`` (default None: 16, fewer for long episodes)
    at most this many episodes simulated at once (memory); it does not change the results. A batch whose
    trajectories would exceed :data:`baselines.limits.MAX_BYTES` is refused.
``tags`` (default ``{}``)
    free columns copied to every row (scalars; :func:`grid` puts its axis values here).

:func:`run_config` returns one row per episode, then one aggregate row. Every row starts with
``config_id`` (a hash of the configuration without its tags and ``max_batch``), ``scenario``,
``policy``, ``objective`` (``"leader"``, or ``"agreement"`` for a leaderless policy, judged on its
disagreement: :class:`~baselines.harness.scoring.EpisodeScorer`), ``tol``, then the tags. An episode
row adds ``episode`` (k), ``seed`` and :func:`ptc_env.metrics.summarize`'s values on the policy's own
objective. The aggregate row has ``episode = "all"``, ``n_episodes``, ``success_rate`` (fraction with
``consensus_at_tf``), ``divergence_rate``, and ``<metric>.mean|median|iqm|min|max`` for every
real-valued metric (IQM: the mean of the middle 50 %, ``scipy.stats.trim_mean(x, 0.25)``; an inf
settling time counts as such).

:func:`sweep` gives the same rows, in configuration order, whatever executes it: serially (no
executor), a ``ProcessPoolExecutor``, a Dask ``Client(...).get_executor()`` or :class:`RayExecutor`.
"""

from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import hashlib
import itertools
import json
import math
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats
from tqdm.auto import tqdm

import ptc_env
from ptc_env import metrics
from ptc_env.config import SCENARIOS, EnvConfig
from ptc_env.reward import RewardConfig

from .. import limits
from ..outlock import out_lock
from ..registry import POLICIES, fields_for, list_policies, make_policy
from .io import csv_text
from .report import write_report
from .scoring import EpisodeScorer

__all__ = [
    "CONFIG_KEYS",
    "AGGREGATE_METRICS",
    "run_config",
    "validate",
    "seed_list",
    "estimate",
    "MAX_SEEDS",
    "config_id",
    "grid",
    "expand",
    "sweep",
    "to_frame",
    "write_rows",
    "RayExecutor",
]

CONFIG_KEYS: tuple[str, ...] = ("scenario", "env", "policy", "gains", "seeds", "tol", "max_steps", "max_batch", "tags")
_DEFAULTS: dict[str, Any] = {
    "scenario": "paper_g2",
    "env": {},
    "gains": {},
    "seeds": [0],
    "tol": 1e-4,
    "max_steps": None,
    "max_batch": None,
    "tags": {},
}
_ENV_FIELDS = {f.name for f in dataclasses.fields(EnvConfig)} - {"scenario", "render_mode"}
_ROW_COLUMNS = ("config_id", "scenario", "policy", "objective", "tol", "episode", "seed", "n_episodes")
# The real-valued metrics of metrics.summarize (the two verdicts are aggregated as rates).
AGGREGATE_METRICS: tuple[str, ...] = tuple(k for k in metrics.SUMMARY_KEYS if k not in ("consensus_at_tf", "diverged"))
_SCALARS = (str, int, float, bool, type(None))
# One configuration keeps a metrics row per episode until it returns (baselines.limits: the cap and the
# estimate are the evaluations' too); checked before any list is built.
MAX_SEEDS = limits.MAX_EPISODES
_ROW_BYTES = limits.ROW_BYTES
# Above this many episodes run_config prints its estimate first (minutes of simulation, not seconds).
LARGE_EPISODES = limits.LARGE_EPISODES
_WHY = "each keeps a metrics row in memory"


# --------------------------------------------------------------------------- the schema


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_plain(value: Any, where: str) -> None:
    if isinstance(value, _SCALARS):
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"{where}: keys must be strings; got {k!r}")
            _check_plain(v, f"{where}.{k}")
        return
    raise ValueError(
        f"{where}: must be a plain value (str, int, float, bool, None, or a list/dict of them); "
        f"got {type(value).__name__}"
    )


def seed_list(seeds: Any) -> list[int]:
    """The episode seeds of a configuration's ``seeds`` entry (a list, or ``{"start": s, "count": c}``)."""
    if isinstance(seeds, Mapping):
        unknown = sorted(set(seeds) - {"start", "count"})
        if unknown:
            raise ValueError(f"seeds: unknown key(s) {unknown}; allowed: ['count', 'start']")
        start, count = seeds.get("start", 0), seeds.get("count")
        if not _is_int(start) or start < 0:
            raise ValueError(f"seeds.start: must be an integer >= 0; got {start!r}")
        if not _is_int(count) or count < 1:
            raise ValueError(f"seeds.count: must be an integer >= 1; got {count!r}")
        limits.check_at_most(count, MAX_SEEDS, "seeds.count", "episodes per configuration", _WHY,
                             "split the seeds over several configurations")  # fmt: skip
        return list(range(start, start + count))
    if isinstance(seeds, (list, tuple)):
        if not seeds:
            raise ValueError("seeds: must not be empty")
        limits.check_at_most(len(seeds), MAX_SEEDS, "seeds", "seeds per configuration", _WHY,
                             "split them over several configurations", shown=f"a list of {len(seeds)}")  # fmt: skip
        bad = [s for s in seeds if not _is_int(s) or s < 0]
        if bad:
            raise ValueError(f"seeds: must be integers >= 0; got {bad[0]!r}")
        return [int(s) for s in seeds]
    raise ValueError(f"seeds: must be a list of integers or {{'start': s, 'count': c}}; got {seeds!r}")


def validate(cfg: Any) -> dict[str, Any]:
    """``cfg`` with its defaults filled in, or ValueError naming the offending key (module docstring)."""
    if not isinstance(cfg, Mapping):
        raise ValueError(f"config: must be a dict; got {type(cfg).__name__}")
    unknown = sorted(map(str, set(cfg) - set(CONFIG_KEYS)))
    if unknown:
        raise ValueError(f"config: unknown key(s) {unknown}; allowed: {sorted(CONFIG_KEYS)}")
    _check_plain(dict(cfg), "config")
    out = copy.deepcopy(_DEFAULTS)
    out.update(copy.deepcopy(dict(cfg)))
    if "policy" not in cfg:
        raise ValueError(f"policy: required; choose from {list_policies()}")
    if not isinstance(out["policy"], str) or out["policy"] not in POLICIES:
        raise ValueError(f"policy: unknown policy {out['policy']!r}; choose from {list_policies()}")
    if not isinstance(out["scenario"], str) or out["scenario"] not in SCENARIOS:
        raise ValueError(f"scenario: unknown scenario {out['scenario']!r}; choose from {list(SCENARIOS)}")
    for key in ("env", "gains", "tags"):
        if not isinstance(out[key], dict):
            raise ValueError(f"{key}: must be a dict; got {type(out[key]).__name__}")
    bad_env = sorted(set(out["env"]) - _ENV_FIELDS)
    if bad_env:
        raise ValueError(f"env.{bad_env[0]}: not an EnvConfig field; valid: {sorted(_ENV_FIELDS)}")
    if "reward" in out["env"] and not isinstance(out["env"]["reward"], dict):
        raise ValueError("env.reward: must be a dict of RewardConfig weights")
    seed_list(out["seeds"])
    tol = out["tol"]
    if not _is_number(tol) or not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a finite number > 0; got {tol!r}")
    for key in ("max_steps", "max_batch"):
        v = out[key]
        if v is not None and (not _is_int(v) or v < 1):
            raise ValueError(f"{key}: must be None or an integer >= 1; got {v!r}")
    for k, v in out["tags"].items():
        if k in _ROW_COLUMNS or k in metrics.SUMMARY_KEYS:
            raise ValueError(f"tags.{k}: clashes with a row column of the same name")
        if not isinstance(v, _SCALARS):
            raise ValueError(f"tags.{k}: must be a scalar (str, int, float, bool or None); got {type(v).__name__}")
    return out


def config_id(cfg: Mapping[str, Any]) -> str:
    """A short stable hash of what defines the episodes (the configuration without ``tags`` and ``max_batch``)."""
    full = validate(cfg)
    key = {k: v for k, v in full.items() if k not in ("tags", "max_batch")}
    key["seeds"] = seed_list(key["seeds"])
    return hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]


def _env_config(cfg: dict[str, Any]) -> EnvConfig:
    env = dict(cfg["env"])
    if "reward" in env:
        try:
            env["reward"] = RewardConfig(**env["reward"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"env.reward: {exc}") from None
    for key in ("leader_state", "initial_state"):
        if isinstance(env.get(key), list):
            env[key] = np.asarray(env[key], dtype=float)
    base = tuple(env["observation_fields"]) if "observation_fields" in env else None
    env["observation_fields"] = fields_for([cfg["policy"]], base=base)
    try:
        return ptc_env.make_config(cfg["scenario"], **env)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"env: {exc}") from None


# --------------------------------------------------------------------------- one configuration


def _aggregate(summaries: Sequence[Mapping[str, float]]) -> dict[str, Any]:
    row: dict[str, Any] = {
        "n_episodes": len(summaries),
        "success_rate": float(np.mean([s["consensus_at_tf"] for s in summaries])),
        "divergence_rate": float(np.mean([s["diverged"] for s in summaries])),
    }
    for key in AGGREGATE_METRICS:
        x = np.array([s[key] for s in summaries], dtype=float)
        with np.errstate(invalid="ignore"):  # inf - inf in a mean of several inf settling times
            row[f"{key}.mean"] = float(np.mean(x))
            row[f"{key}.median"] = float(np.median(x))
            row[f"{key}.iqm"] = float(stats.trim_mean(x, 0.25))
        row[f"{key}.min"] = float(np.min(x))
        row[f"{key}.max"] = float(np.max(x))
    return row


def _steps_per_episode(full: Mapping[str, Any], config: EnvConfig) -> int:
    return config.max_steps if full["max_steps"] is None else min(int(full["max_steps"]), config.max_steps)


def _estimate(full: Mapping[str, Any], config: EnvConfig) -> limits.Estimate:
    episodes = len(seed_list(full["seeds"]))
    steps = _steps_per_episode(full, config)
    return limits.Estimate(episodes, episodes * steps, episodes * _ROW_BYTES)


def estimate(cfg: Mapping[str, Any]) -> dict[str, int]:
    """What running ``cfg`` costs, before running it: ``episodes``, ``control_steps`` (all episodes
    together) and ``approx_bytes`` (the episode rows it keeps), so that a large configuration can be
    split or shortened up front instead of after minutes of simulation."""
    full = validate(cfg)
    return _estimate(full, _env_config(full)).as_dict()


def run_config(cfg: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per episode of ``cfg`` plus one aggregate row (``episode = "all"``); module docstring.

    All seeds run through one :func:`ptc_env.rollouts` call, reduced to their metrics on the fly, in batches
    of ``max_batch`` episodes (default: 16, fewer where their trajectories would exceed
    :data:`baselines.limits.BATCH_BYTES`). Above ``LARGE_EPISODES`` episodes, :func:`estimate`'s numbers are
    printed on stderr first and a progress bar follows the episodes.
    """
    full = validate(cfg)
    config = _env_config(full)
    size = _estimate(full, config)
    large = size.episodes > LARGE_EPISODES
    if large:
        limits.announce("sweep: a large configuration", size)
    name = full["policy"]
    env = ptc_env.parallel_env(config=config)
    try:
        policy = make_policy(name, env, **full["gains"])
    except TypeError as exc:
        raise ValueError(f"gains: {exc}") from None
    seeds = seed_list(full["seeds"])
    steps = _steps_per_episode(full, config)
    batch = limits.fit_batch(limits.trajectory_bytes(steps, config.n_followers, config.order), full["max_batch"],
                             "max_batch", "env.dt / env.horizon")  # fmt: skip
    score = EpisodeScorer.of(name, config.graph.adjacency, tol=float(full["tol"]))
    with tqdm(total=size.episodes, desc=f"sweep {config_id(full)}", unit="ep", disable=not large) as bar:

        def reduce(traj: Any) -> dict[str, float]:
            bar.update()
            return score(traj)

        summaries = ptc_env.rollouts(env, policy, seeds, max_steps=full["max_steps"], max_batch=batch, reduce=reduce)
    head = {
        "config_id": config_id(full),
        "scenario": full["scenario"],
        "policy": name,
        "objective": score.objective,
        "tol": float(full["tol"]),
        **full["tags"],
    }
    rows = [{**head, "episode": k, "seed": s, **summary} for k, (s, summary) in enumerate(zip(seeds, summaries))]
    rows.append({**head, "episode": "all", **_aggregate(summaries)})
    return rows


# --------------------------------------------------------------------------- grids


def _set_path(cfg: dict[str, Any], path: str, value: Any) -> None:
    parts = path.split(".")
    node = cfg
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ValueError(f"grid: axis {path!r}: {'.'.join(parts[: i + 1])} is not a dict")
        node = child
    node[parts[-1]] = copy.deepcopy(value)


def _tag_value(value: Any) -> Any:
    return value if isinstance(value, _SCALARS) else json.dumps(value, sort_keys=True)


def grid(base: Mapping[str, Any], axes: Mapping[str, Sequence[Any]] | None = None, /, **more: Sequence[Any]) -> list:
    """The Cartesian product of ``axes`` over ``base``: one configuration per combination, last axis fastest.

    An axis key addresses a configuration entry, nested ones with dots (``"env.t_f": [3, 5]``,
    ``"gains.k1": [1, 2.5]``, ``"policy": [...]``); keys with dots go in a dict (``grid(base, {"env.dt":
    [...]})``) or as ``**{...}``. Each configuration gets its axis values as tags named by the axis key
    (a non-scalar value as its JSON text), except ``scenario``, ``policy`` and ``tol``, columns of every
    row already.
    """
    all_axes = {**(axes or {}), **more}
    for key, values in all_axes.items():
        top = key.split(".")[0]
        if top not in CONFIG_KEYS:
            raise ValueError(f"grid: axis {key!r}: unknown config key {top!r}; allowed: {sorted(CONFIG_KEYS)}")
        if key == "tags" or key.startswith("tags."):
            raise ValueError(f"grid: axis {key!r}: axis values become tags already")
        if not isinstance(values, (list, tuple)) or not values:
            raise ValueError(f"grid: axis {key!r}: needs a non-empty list of values; got {values!r}")
    out = []
    for combo in itertools.product(*all_axes.values()):
        cfg = copy.deepcopy(dict(base))
        tags = dict(cfg.get("tags") or {})
        for key, value in zip(all_axes, combo):
            _set_path(cfg, key, value)
            if key not in _ROW_COLUMNS:  # scenario, policy, tol: a column of every row already
                tags[key] = _tag_value(value)
        cfg["tags"] = tags
        out.append(cfg)
    return out


expand = grid


# --------------------------------------------------------------------------- many configurations


def sweep(
    configs: Iterable[Mapping[str, Any]],
    executor: concurrent.futures.Executor | Any | None = None,
    *,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """:func:`run_config` of every configuration; all rows, in configuration order.

    ``executor``: None runs them one after the other in this process; otherwise anything with the
    ``concurrent.futures.Executor`` interface (``submit``, or else ``map``). Every configuration is
    validated here first, so a bad one fails before anything is dispatched. The rows do not depend on
    the executor nor on the order in which the configurations complete.
    """
    configs = [dict(c) for c in configs]
    for i, c in enumerate(configs):
        try:
            validate(c)
        except ValueError as exc:
            raise ValueError(f"configs[{i}]: {exc}") from None
    bar = tqdm(total=len(configs), desc="sweep", unit="config", disable=not progress)
    try:
        if executor is None:
            results = []
            for c in configs:
                results.append(run_config(c))
                bar.update()
        elif callable(getattr(executor, "submit", None)):
            futures = [executor.submit(run_config, c) for c in configs]
            if all(isinstance(f, concurrent.futures.Future) for f in futures):
                for _ in concurrent.futures.as_completed(futures):
                    bar.update()
            results = []
            for f in futures:
                results.append(f.result())
                if not isinstance(f, concurrent.futures.Future):
                    bar.update()
        else:
            results = []
            for r in executor.map(run_config, configs):
                results.append(r)
                bar.update()
    finally:
        bar.close()
    return [row for rows in results for row in rows]


def to_frame(rows: Sequence[Mapping[str, Any]]) -> Any:
    """The rows as a pandas DataFrame (pandas is optional: ``pip install 'ptc-env[sweep]'``)."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("to_frame needs pandas: pip install 'ptc-env[sweep]' (or pandas)") from None
    return pd.DataFrame.from_records(list(rows))


def write_rows(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """Write the rows to ``path``: Parquet if it ends in ``.parquet`` (pandas + pyarrow), else CSV. The folder
    is locked while writing (:mod:`baselines.outlock`), so a sweep does not write into a folder that another
    command is filling."""
    path = Path(path)
    if path.suffix != ".parquet":
        return write_report(path.parent, {path.name: csv_text(rows)}, writer="sweep write_rows")[0]
    with out_lock(path.parent, "sweep write_rows"):
        frame = to_frame(rows)
        for col in frame.columns:  # a column mixing types (episode: k and "all") is stored as text
            if frame[col].dtype == object and len({type(v) for v in frame[col] if v is not None}) > 1:
                frame[col] = frame[col].map(lambda v: v if v is None else str(v))
        frame.to_parquet(path, index=False)
    return path


# --------------------------------------------------------------------------- Ray


def _apply(fn: Callable[..., Any], args: tuple, kwargs: dict[str, Any]) -> Any:
    """The one Ray task: any callable (a builtin too, which ``ray.remote`` cannot wrap itself)."""
    return fn(*args, **kwargs)


class RayExecutor(concurrent.futures.Executor):
    """A ``concurrent.futures.Executor`` over Ray tasks: ``sweep(configs, RayExecutor())``.

    Ray is optional (``pip install 'ptc-env[ray]'``) and imported here, when the executor is made.
    ``address``: a running cluster (``"auto"``, ``"ray://host:10001"``); None starts a local Ray unless
    one is initialised already. ``init_kwargs`` go to ``ray.init`` (e.g. ``runtime_env`` so that the
    workers of a remote cluster can import ``baselines``); ``num_cpus`` is reserved per task. ``submit``
    returns a ``concurrent.futures.Future`` completed from the task's ObjectRef; ``shutdown`` waits for
    (or cancels) the pending tasks and stops the Ray this executor started.
    """

    def __init__(
        self, address: str | None = None, *, num_cpus: float = 1, init_kwargs: Mapping[str, Any] | None = None
    ) -> None:
        try:
            import ray
        except ImportError:
            raise ImportError("RayExecutor needs ray: pip install 'ptc-env[ray]' (or ray)") from None
        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            ray.init(address=address, **dict(init_kwargs or {}))
            self._owns = True
        self._num_cpus = num_cpus
        self._remote: Any = None  # the Ray task running _apply
        self._pending: dict[Any, concurrent.futures.Future] = {}
        self._lock = threading.Lock()
        self._closed = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future:
        with self._lock:
            if self._closed:
                raise RuntimeError("cannot submit after shutdown")
            if self._remote is None:
                self._remote = self._ray.remote(num_cpus=self._num_cpus)(_apply)
            ref = self._remote.remote(fn, args, kwargs)
            future = ref.future()
            self._pending[ref] = future
        future.add_done_callback(lambda _f, ref=ref: self._forget(ref))
        return future

    def _forget(self, ref: Any) -> None:
        with self._lock:
            self._pending.pop(ref, None)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        with self._lock:
            self._closed = True
            pending = dict(self._pending)
        if cancel_futures:
            for ref, future in pending.items():
                future.cancel()
                self._ray.cancel(ref, force=False)
        if wait:
            concurrent.futures.wait(list(pending.values()))
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns = False
