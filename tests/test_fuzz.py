"""Property-based fuzzing of what ptc-env accepts (deterministic: derandomized, no database).

Corpora, each run through one classifier that ``tools/fuzz_report.py`` shares:

* configurations: every field drawn valid or invalid (wrong types, NaN, inf, huge, negative, numpy
  scalars, wrong shapes). A configuration either builds an env whose reset and zero-action steps give
  finite observations of the declared shape and dtype, or raises ``ValueError`` / ``TypeError`` naming
  one of the drawn fields; a value drawn invalid must never be accepted.
* actions: per-agent values and containers over multi-step episodes of a few small envs. A step either
  raises ``ValueError`` naming the offending agent (or the container problem) and leaves the env as it
  was, or returns finite observations and rewards (saturated and flagged ``diverged`` if the state blew
  up); after a divergence, ``reset(seed)`` continues bit for bit as a fresh env.
* policy specs and scenario specs (what ``--policy`` and ``--scenario`` take): names, gains or options,
  values that are numbers, lists, strings or no YAML at all, keys unknown or repeated, items malformed.
  A spec is refused with a ValueError naming it (some also through ``ptc-env simulate``: exit 2, one
  line), or builds a policy / env whose first steps are finite or flagged diverged.
* run folders: a file that a command reads (config.yaml for a learned policy and for a resume,
  vecnormalize.json, model.zip, evaluations.csv, logs/progress.csv, a benchmark's summary.json and
  episodes.csv, a hyperparameter file) truncated, with a flipped byte, empty, replaced by another, with a
  key missing or of the wrong type. It is refused with a ValueError naming the file, or read correctly;
  a damage that leaves no valid file (a cut-off JSON, zip or row, a missing or wrong-typed key) must be
  refused.
* resume and locks: ``train(resume=...)`` with an option that would change the run (refused, naming
  the option) or equal to the run's own (nothing to train, nothing written); an output folder holding a
  lock of a live process or another host (refused, naming the holder) or of a dead one, or a lock file
  that is no record (taken over with a warning).
* sweeps: configurations with every key valid, invalid or absent (seed counts past the cap included):
  refused before anything runs naming the key, or estimated (and, when small, run) correctly.
* model callables: agent models (f, g) and leader inputs that are fine, vanish, are not finite, have the
  wrong shape or raise: refused at construction naming the agents or leader input, or an episode whose
  metrics are finite or flagged diverged.

Outcome categories: ``ok`` (correct behaviour), ``clean_error`` (a named error), ``bad_crash`` (another
exception type, or a wrong result), ``unnamed_error`` (an error that names nothing drawn),
``silent_accept`` (an invalid value taken), ``silent_nan`` (a non-finite value not flagged), ``hang`` (a
case over ``HANG_S``).
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.util
import inspect
import io
import json
import math
import os
import re
import shutil
import socket
import tempfile
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import baselines  # noqa: F401 -- registers the policies
import ptc_env
from baselines import cli, outlock
from baselines.harness import benchmark
from baselines.harness import sweep as sw
from baselines.harness.compare import run_policy
from baselines.harness.evaluate import parse_scenario
from baselines.harness.specs import make_eval_policy, policy_fields
from baselines.harness.verdicts import time_to_solve
from baselines.outlock import LOCK_NAME, out_lock, read_lock
from baselines.registry import POLICIES
from baselines.rl import train as train_module
from baselines.rl.hyperparams import load_hyperparams
from baselines.rl.learned import read_learned_config
from baselines.rl.run_folder import check_model_archive, load_normalization, repair_csv_tail
from baselines.rl.train import train
from ptc_env import metrics
from ptc_env.config import SCENARIOS
from ptc_env.dynamics import AgentModels, NormalForm
from ptc_env.observations import FIELDS

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 5.0  # a case (build, reset, a few steps) takes milliseconds; 5 s on a loaded machine is a hang
ZERO_STEPS = 3
CATEGORIES = ("ok", "clean_error", "bad_crash", "unnamed_error", "silent_accept", "silent_nan", "hang")
SCENARIO_SIZES = {name: (spec["n_followers"], spec["order"]) for name, spec in SCENARIOS.items()}

# ---------------------------------------------------------------------- value corpora

_NAN, _INF = float("nan"), float("inf")
# Wrong for every numeric field: not a real number at all.
NOT_A_NUMBER = [
    True,
    False,
    np.bool_(True),
    "1",
    "",
    b"1",
    [1],
    (1,),
    {},
    object(),
    complex(1, 0),
    np.complex128(1),
    np.array([1.0]),
    np.array(["a"]),
]
NOT_A_NAME = [1, 1.0, _NAN, True, [1], ("ring",), object(), np.float64(2.0), b"ring"]


def _ints(lo: int, hi: int) -> st.SearchStrategy:
    return st.one_of(
        st.integers(lo, hi), st.integers(lo, hi).map(np.int64), st.integers(max(lo, 0), min(hi, 255)).map(np.uint8)
    )


def _reals(lo: float, hi: float) -> st.SearchStrategy:
    floats = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    return st.one_of(floats, floats.map(np.float64), st.sampled_from([lo, hi]))


def _bad(*extra: Any, none_ok: bool = False, numeric: bool = True) -> st.SearchStrategy:
    corpus = list(extra) + (NOT_A_NUMBER if numeric else NOT_A_NAME) + ([] if none_ok else [None])
    return st.sampled_from(corpus)


_BAD_INTS = (_NAN, _INF, -_INF, 2.0, np.float64(3.0), -1, np.int64(-(2**63)), 2**63, 10**400, 1e308)
_BAD_REALS = (_NAN, _INF, -_INF, np.float64(_NAN), np.float32(_INF), 10**400, -1.0, 0.0, -0.0, -(10**9))

# field -> (valid values, invalid values); a few are drawn in the composite below, where the sizes are known.
FIELD_CORPUS: dict[str, tuple[st.SearchStrategy, st.SearchStrategy]] = {
    "n_followers": (_ints(1, 12), _bad(0, 10**7, 10**12, *_BAD_INTS)),
    "order": (_ints(1, 4), _bad(0, 21, 200, 10**6, *_BAD_INTS)),
    "graph": (
        st.sampled_from(["ring", "path", "star", "random_spanning_tree", "paper_g1", "paper_g2"]),
        _bad("torus", "Ring", " ring", np.eye(3), [(0, 1)], numeric=False),
    ),
    "graph_seed": (st.one_of(_ints(0, 10**6), st.just(2**70)), _bad(*_BAD_INTS[:5], -1, -(2**70))),
    "t_f": (st.one_of(_reals(0.05, 50.0), st.sampled_from([1e-300, 1e300])), _bad(*_BAD_REALS, 5e-324, 1e-310)),
    "dt": (st.one_of(_reals(1e-3, 0.05), st.just(np.float32(0.01))), _bad(*_BAD_REALS)),
    "substeps": (_ints(1, 4), _bad(0, 10**4 + 1, 10**9, *_BAD_INTS)),
    "integrator": (
        st.sampled_from(["euler", "rk4", "exact", np.str_("rk4")]),
        _bad("EULER", "rk45", "", numeric=False),
    ),
    "horizon": (st.one_of(st.none(), _reals(0.05, 60.0)), _bad(*_BAD_REALS, -5.0, none_ok=True)),
    "max_cycles": (st.one_of(st.none(), _ints(1, 10**8)), _bad(0, 10**8 + 1, *_BAD_INTS, none_ok=True)),
    "comm_delay": (st.one_of(_ints(0, 4), st.just(10**4)), _bad(10**4 + 1, 10**9, *_BAD_INTS)),
    "comm_dropout": (
        st.one_of(_reals(0.0, 0.95), st.sampled_from([0, np.float32(0.5), np.int64(0), float(np.nextafter(1.0, 0.0))])),
        _bad(1.0, 1, 1.5, np.float64(1.0), -0.1, -5e-324, -1, *_BAD_REALS[:5], 10**400),
    ),
    "disturbance": (
        st.sampled_from(["none", "paper", "constant", "sinusoid", "bounded_random", None]),
        _bad(
            "gaussian",
            "None",
            lambda t: np.full(np.shape(t), np.nan),
            lambda t: 1 / 0,
            lambda t: "x",
            numeric=False,
            none_ok=True,
        ),
    ),
    "initial_range": (
        st.one_of(
            st.tuples(_reals(-10.0, -0.5), _reals(0.5, 10.0)),
            st.sampled_from([[-1, 1], np.array([0.0, 1e-9]), (np.float32(-1), np.int64(3))]),
            st.sampled_from([(-1e20, 1e20), (0.0, 1e39), (-1e300, 1e300), (-8e307, 8e307), (1e308, 1.7e308)]),
        ),
        _bad(
            (1.0, 0.0),
            (0.0, 0.0),
            (_NAN, 1.0),
            (-1.0, _INF),
            (-1e308, 1e308),
            (1, 2, 3),
            ("a", "b"),
            (True, 2.0),
            np.zeros((2, 2)),
            5,
            "ab",
        ),
    ),
    "action_mode": (st.sampled_from(["v", "u"]), _bad("V", "w", numeric=False)),
    "action_bound": (
        st.one_of(_reals(1e-3, 1e6), st.just(_INF), st.just(np.float64(_INF))),
        _bad(_NAN, -1.0, 0.0, -_INF, -(10**400), np.float64(_NAN)),
    ),
    "normalize_actions": (
        st.sampled_from([True, False, np.bool_(False)]),
        st.sampled_from([0, 1, 1.0, "True", "no", _NAN, None, [True], np.array([True]), np.int64(1)]),
    ),
    "obs_dtype": (st.sampled_from(["float64", "float32"]), _bad("float16", "int64", np.float64, float, numeric=False)),
    "divergence_bound": (_reals(1e-2, 1e150), _bad(*_BAD_REALS, 1e151, 1e300, 1e308)),
}
ALWAYS_VALID = {"scenario"}  # the scenario is drawn valid or invalid in the composite


@st.composite
def config_cases(draw: st.DrawFn) -> tuple[dict[str, Any], frozenset[str]]:
    """``(kwargs for parallel_env, the names of the fields drawn invalid)``."""
    kwargs: dict[str, Any] = {}
    bad: set[str] = set()
    if draw(st.integers(0, 4)) > 0:
        if draw(st.integers(0, 19)) == 0:
            kwargs["scenario"] = draw(st.sampled_from(["ring2", "", None, 3, "RING", ["ring"]]))
            bad.add("scenario")
        else:
            kwargs["scenario"] = draw(st.sampled_from(sorted(SCENARIOS)))
    # each field: absent (the scenario's default), valid, or invalid (one field in about 30)
    for name, (good, wrong) in FIELD_CORPUS.items():
        kind = draw(st.integers(0, 29))
        if kind < 18:
            continue
        if kind == 29:
            kwargs[name] = draw(wrong)
            bad.add(name)
        else:
            kwargs[name] = draw(good)
    # the fields whose valid values depend on the sizes: drawn once the sizes are known
    default_N, default_n = SCENARIO_SIZES.get(
        "paper_g2" if "scenario" in bad else kwargs.get("scenario", "paper_g2"), SCENARIO_SIZES["paper_g2"]
    )
    N = kwargs.get("n_followers", default_N) if "n_followers" not in bad else default_N
    n = kwargs.get("order", default_n) if "order" not in bad else default_n
    N, n = int(N), int(n)
    kind = draw(st.integers(0, 15))
    if kind >= 12:
        kwargs["leader_state"] = draw(
            st.one_of(
                st.none(),
                st.lists(_reals(-5.0, 5.0), min_size=n, max_size=n),
                st.lists(_reals(-5.0, 5.0), min_size=n, max_size=n).map(np.array),
                st.sampled_from([1e39, -1e300, 1.7e308]).map(lambda x, n=n: [x] * n),
            )
        )
    elif kind == 11:
        kwargs["leader_state"] = draw(
            st.sampled_from(
                [[0.0] * (n + 1), [_NAN] * n, [_INF] * n, "abc", np.zeros((n, 1)), [True] * n, ["a"] * n, {}, 5.0]
            )
        )
        bad.add("leader_state")
    kind = draw(st.integers(0, 15))
    if kind >= 12:
        kwargs["initial_state"] = draw(
            st.sampled_from(
                [
                    "uniform",
                    np.zeros((N, n)),
                    np.full((N, n), 0.5).tolist(),
                    np.arange(N * n, dtype=np.int32).reshape(N, n),
                    np.full((N, n), 1e39),
                    np.full((N, n), -1e300),
                    np.full((N, n), 1.7e308),
                    (np.arange(N * n).reshape(N, n) % 2) * 1.7e308,
                    lambda rng, N=N, n=n: rng.uniform(-1, 1, (N, n)),
                ]
            )
        )
    elif kind == 11:
        kwargs["initial_state"] = draw(
            st.sampled_from(
                [
                    "table1",
                    "Paper",
                    np.zeros((N + 1, n)),
                    np.zeros((N, n + 1)),
                    np.full((N, n), np.nan),
                    np.full((N, n), -np.inf),
                    np.zeros((N, n), dtype=bool),
                    np.zeros((N, n), dtype=complex),
                    7,
                    None,
                    lambda rng: 1 / 0,
                    lambda rng, N=N: np.zeros((N, 99)),
                ]
            )
        )
        bad.add("initial_state")
    kind = draw(st.integers(0, 15))
    if kind >= 12:
        fields = draw(st.lists(st.sampled_from(sorted(set(FIELDS) - {"e"})), unique=True, max_size=4))
        fields.insert(draw(st.integers(0, len(fields))), "e")
        kwargs["observation_fields"] = draw(st.sampled_from([tuple, list, np.array]))(fields)
    elif kind == 11:
        kwargs["observation_fields"] = draw(
            st.sampled_from([None, 5, "e", ("e", "e"), ("t",), ("e", 5), ("e", "x"), ["e", None], ()])
        )
        bad.add("observation_fields")
    return kwargs, frozenset(bad)


def _finite(x: Any) -> bool:
    return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))


def classify_config(kwargs: dict[str, Any], bad: frozenset[str]) -> tuple[str, str]:
    """``(category, detail)`` of one configuration case (see the module docstring)."""
    t0 = time.perf_counter()
    try:
        category, detail = _run_config(kwargs, bad)
    except Exception as exc:  # noqa: BLE001 - any escape is the finding
        category, detail = "bad_crash", f"{type(exc).__name__}: {exc}"
    if time.perf_counter() - t0 > HANG_S:
        return "hang", f"{time.perf_counter() - t0:.1f} s"
    return category, detail


def _run_config(kwargs: dict[str, Any], bad: frozenset[str]) -> tuple[str, str]:
    try:
        env = ptc_env.parallel_env(**kwargs)
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        if any(name in msg for name in kwargs):
            return "clean_error", msg
        return "unnamed_error", f"{type(exc).__name__} naming none of {sorted(kwargs)}: {msg}"
    if bad:
        return "silent_accept", f"accepted { ({k: kwargs.get(k) for k in bad})!r}"
    layout_size, dtype = env.observation_layout.size, np.dtype(env.config.obs_dtype)
    obs, infos = env.reset(seed=7)
    for _ in range(ZERO_STEPS + 1):
        for agent, o in obs.items():
            if o.shape != (layout_size,) or o.dtype != dtype:
                return "bad_crash", f"{agent}: observation of shape {o.shape} dtype {o.dtype}"
            if not env.observation_space(agent).contains(o) or not _finite(o):
                return "silent_nan", f"{agent}: non-finite observation {o}"
        if not env.agents:
            break
        obs, rew, term, trunc, infos = env.step({a: np.zeros(1) for a in env.agents})
        if not _finite(list(rew.values())):
            return "silent_nan", f"non-finite rewards {rew}"
    return "ok", ""


# ---------------------------------------------------------------------- action corpora

ENV_CONFIGS: list[dict[str, Any]] = [
    dict(scenario="ring", n_followers=3, order=2, dt=1e-2),
    dict(scenario="path", n_followers=4, order=1, dt=1e-2, comm_delay=0, max_cycles=6),
    dict(scenario="paper_g1", dt=1e-3, action_mode="u", disturbance="paper"),
    dict(
        scenario="ring",
        n_followers=2,
        order=3,
        dt=1e-2,
        normalize_actions=True,
        action_bound=5.0,
        obs_dtype="float32",
        comm_delay=3,
        integrator="rk4",
        disturbance="sinusoid",
    ),  # fmt: skip
    dict(scenario="random_tree", n_followers=5, order=2, dt=0.1, integrator="exact", substeps=2, action_bound=1.0),
    dict(scenario="paper_g1", order=2, agents="integrator", dt=1e-2, comm_delay=0, comm_dropout=0.3, action_bound=50.0),
    dict(scenario="ring", n_followers=4, order=2, dt=1e-2, comm_dropout=0.5, normalize_actions=True, action_bound=3.0),
]
_ENVS: dict[int, Any] = {}


def _env(index: int) -> Any:
    if index not in _ENVS:
        _ENVS[index] = ptc_env.parallel_env(**ENV_CONFIGS[index])
    return _ENVS[index]


_FINITE = st.floats(allow_nan=False, allow_infinity=False)
GOOD_ACTIONS = st.one_of(
    _FINITE.map(lambda x: np.array([x])),
    _FINITE,
    st.integers(-(10**6), 10**6),
    st.sampled_from([1e308, -1e308, 5e-324, np.finfo(float).max, 1e39, 1e150]).map(lambda x: np.array([x])),
    _FINITE.map(np.float64),
    st.floats(-1e4, 1e4, width=32).map(np.float32),
    _FINITE.map(lambda x: np.array([[x]])),
    _FINITE.map(np.array),  # 0-d
    st.integers(-(2**63), 2**63 - 1).map(np.int64),
    st.integers(0, 2**64 - 1).map(np.uint64),
    st.sampled_from([np.array([1], dtype=np.int8), np.array([2.5], dtype=np.float16), np.array([[[0.25]]])]),
)
BAD_ACTIONS = st.one_of(
    st.sampled_from([_NAN, _INF, -_INF, np.float64(_NAN), np.float32(-_INF)]).map(lambda x: np.array([x])),
    st.sampled_from(
        [
            _NAN,
            _INF,
            True,
            False,
            np.bool_(True),
            np.array([True]),
            "0.1",
            "",
            b"0",
            1j,
            complex(1, 0),
            np.array([1 + 0j]),
            None,
            [0.5],
            (0.5,),
            {},
            object(),
            np.zeros(2),
            np.zeros((1, 2)),
            np.zeros((0,)),
            np.array(["a"]),
            np.array([0.5], dtype=object),
            np.array(["2020-01-01"], dtype="datetime64[D]"),
            np.array([1], dtype="timedelta64[s]"),
            10**400,  # beyond the float range
            -(10**400),
            np.longdouble("1e400") if np.finfo(np.longdouble).max > 1e400 else _INF,
            np.array([np.nan, 1.0]),
        ]
    ),
)


@st.composite
def action_containers(draw: st.DrawFn, agents: list[str]) -> tuple[Any, frozenset[str] | None]:
    """``(actions, the agents given an invalid value)``; the second is None for a malformed container."""
    kind = draw(st.integers(0, 19))
    if kind == 0:
        return draw(st.sampled_from([None, [0.0] * len(agents), np.zeros((len(agents), 1)), "a", 0.0, ()])), None
    actions: dict[Any, Any] = {}
    bad: set[str] = set()
    for agent in agents:
        if draw(st.integers(0, 9)) == 0:
            actions[agent] = draw(BAD_ACTIONS)
            bad.add(agent)
        else:
            actions[agent] = draw(GOOD_ACTIONS)
    if kind == 1 and agents:
        del actions[draw(st.sampled_from(agents))]
        return actions, None
    if kind == 2:
        actions[draw(st.sampled_from(["follower_99", "leader", 0, None, ("follower_0",)]))] = np.zeros(1)
        return actions, None
    return actions, frozenset(bad)


@st.composite
def action_cases(draw: st.DrawFn) -> tuple[int, int, list[tuple[Any, frozenset[str] | None]]]:
    index = draw(st.integers(0, len(ENV_CONFIGS) - 1))
    agents = _env(index).possible_agents
    steps = draw(st.lists(action_containers(agents), min_size=1, max_size=6))
    return index, draw(st.integers(0, 2**32)), steps


def _names(msg: str, agent: str) -> bool:
    return re.search(rf"\b{agent}\b", msg) is not None


def _same_obs(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a)


def classify_actions(index: int, seed: int, steps: list) -> tuple[str, str]:
    t0 = time.perf_counter()
    try:
        category, detail = _run_actions(index, seed, steps)
    except Exception as exc:  # noqa: BLE001 - any escape is the finding
        category, detail = "bad_crash", f"{type(exc).__name__}: {exc}"
    if time.perf_counter() - t0 > HANG_S:
        return "hang", f"{time.perf_counter() - t0:.1f} s"
    return category, detail


def _run_actions(index: int, seed: int, steps: list) -> tuple[str, str]:
    env = _env(index)
    env.reset(seed=seed)
    category, detail = "ok", ""
    for actions, bad in steps:
        if not env.agents:
            env.reset(seed=seed)
        before = env.state()
        try:
            obs, rew, term, trunc, infos = env.step(actions)
        except ValueError as exc:
            msg = str(exc)
            if bad is None:
                named = "actions" in msg or any(str(k) in msg for k in (actions if isinstance(actions, dict) else ()))
            else:
                # an offending agent and no other live one
                named = any(_names(msg, a) for a in bad)
                named &= not any(_names(msg, a) for a in env.agents if a not in bad)
            if not named:
                culprit = "the container" if bad is None else sorted(bad) or "nothing: every action was valid"
                return "unnamed_error", f"ValueError not naming {culprit}: {msg}"
            if not np.array_equal(before, env.state(), equal_nan=True):
                return "bad_crash", "a rejected action changed the state"
            category, detail = "clean_error", msg
            continue
        if bad is None or bad:
            return "silent_accept", f"accepted {actions!r}"
        diverged = [info["diverged"] for info in infos.values()]
        if not _finite(list(rew.values())) or not all(_finite(o) for o in obs.values()):
            return "silent_nan", f"non-finite output (diverged={diverged})"
        if any(diverged):
            if not all(diverged) or not all(term.values()):
                return "bad_crash", f"divergence flagged for some agents only: {diverged}"
            if not _resets_like_fresh(env, index, seed + 1):
                return "bad_crash", "reset after divergence differs from a fresh env"
    return category, detail


def _resets_like_fresh(env: Any, index: int, seed: int) -> bool:
    fresh = ptc_env.parallel_env(**ENV_CONFIGS[index])
    o1, i1 = env.reset(seed=seed)
    o2, i2 = fresh.reset(seed=seed)
    if not _same_obs(o1, o2) or i1 != i2:
        return False
    rng = np.random.default_rng(seed)
    for _ in range(4):
        if not env.agents:
            return not fresh.agents
        actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        r1, r2 = env.step(actions), fresh.step(actions)
        if not _same_obs(r1[0], r2[0]) or any(x != y for x, y in zip(r1[1:], r2[1:], strict=True)):
            return False
    return np.array_equal(env.state(), fresh.state())


# ---------------------------------------------------------------------- shared by the surfaces below


def _classified(run: Callable[[], tuple[str, str]]) -> tuple[str, str]:
    """``run()``'s ``(category, detail)``; an exception escaping it is a ``bad_crash``, a slow case a ``hang``."""
    t0 = time.perf_counter()
    try:
        category, detail = run()
    except Exception as exc:  # noqa: BLE001 - any escape is the finding
        category, detail = "bad_crash", f"{type(exc).__name__}: {exc}"
    if time.perf_counter() - t0 > HANG_S:
        return "hang", f"{time.perf_counter() - t0:.1f} s"
    return category, detail


def _named(exc: BaseException, names: Iterable[str]) -> tuple[str, str]:
    """A refusal: ``clean_error`` if it is a ValueError naming one of ``names`` (the option, the file),
    ``unnamed_error`` if it names none, ``bad_crash`` for any other exception."""
    msg = " ".join(str(exc).split())
    if not isinstance(exc, ValueError):
        return "bad_crash", f"{type(exc).__name__} (not a ValueError): {msg}"
    if any(n and n in msg for n in names):
        return "clean_error", msg
    return "unnamed_error", f"naming none of {sorted(n for n in names if n)}: {msg}"


# the metrics defined for an episode of any length (the others need it to reach t_f)
RUN_METRICS = ("e0", "max_abs_v", "int_v2", "int_abs_v", "total_variation", "max_abs_u", "int_u2", "return")


def _judge_episode(traj: Any) -> tuple[str, str]:
    """An episode: its :data:`RUN_METRICS` are not NaN and its state is finite, unless it is flagged diverged."""
    m = metrics.summarize(traj)
    nan = [k for k in RUN_METRICS if math.isnan(m[k])]
    if (nan or not np.all(np.isfinite(traj.x))) and not m["diverged"]:
        return "silent_nan", f"NaN metrics {nan} (or a non-finite state) without diverged"
    return "ok", ""


_SCRATCH: list[Path] = []


def scratch() -> Path:
    """A fresh folder under one temporary root of this process (removed at exit)."""
    if not _SCRATCH:
        _SCRATCH.append(Path(tempfile.mkdtemp(prefix="ptc-fuzz-")))
        atexit.register(shutil.rmtree, _SCRATCH[0], True)
    return Path(tempfile.mkdtemp(dir=_SCRATCH[0]))


# ---------------------------------------------------------------------- CLI specs

GAINS = {name: tuple(inspect.signature(cls.__init__).parameters)[2:] for name, cls in POLICIES.items()}
SPEC_VALUES = ["1", "0.5", "2.5", "1e-3", "-1", "0", "10", "1e300", "[1, 2]", "[0.5, 0.5]", "[1, 2, 3]", "true",
               "null", "abc", "'1'", "nan", "inf", "1+5j", "{a: 1}", "[]", "[1, 2, x]", "-0.0", "5e-324"]  # fmt: skip
UNPARSABLE = ["[1,2", "{a: 1", "a: b: c", "'open", "@x", "`x`", "]", "*x"]
MALFORMED = ["K_fr", "=1", " =2", "x y"]
SPEC_ENV = dict(scenario="paper_g1", dt=1e-2)
SPEC_STEPS = 4
# key -> (values valid for every scenario, values invalid for every scenario), as a spec writes them
SCENARIO_VALUES: dict[str, tuple[list[str], list[str]]] = {
    "n_followers": (["2", "3", "5"], ["0", "-1", "1.5", "abc", "true", "[3]", "1e12"]),
    "order": (["1", "2", "3"], ["0", "21", "x", "2.5", "true"]),
    "dt": (["0.01", "1e-2", "0.05"], ["0", "-1", "nan", "inf", "abc", "true", "[0.1]", "1+5j"]),
    "t_f": (["1", "2.5"], ["0", "-1", "nan", "abc", "false"]),
    "horizon": (["0.5", "1.5", "null"], ["0", "-1", "abc", "nan"]),
    "integrator": (["euler", "rk4", "exact"], ["EULER", "rk45", "1", "true"]),
    "comm_delay": (["0", "1", "2"], ["-1", "1.5", "x", "true"]),
    "comm_dropout": (["0", "0.3"], ["1", "1.5", "-0.1", "x"]),
    "initial_range": (["[-1, 1]", "[-2,2]"], ["[2, 1]", "[nan, 1]", "abc", "[1, 2, 3]", "5"]),
    "disturbance": (["none", "paper", "constant"], ["gaussian", "1", "true"]),
    "action_bound": (["10", "1e3", "inf"], ["0", "-1", "nan", "abc"]),
}


@st.composite
def policy_spec_cases(draw: st.DrawFn) -> tuple[str, frozenset[str]]:
    """``(a --policy spec, what in it is invalid)``: a name (registered or not) and up to three gains, each
    a known, an unknown or a repeated key with a value from :data:`SPEC_VALUES` or :data:`UNPARSABLE`."""
    culprits: set[str] = set()
    if draw(st.integers(0, 11)) == 0:
        name = draw(st.sampled_from(["nope", "TBG_LINEAR", "tbg_linear ", "tbg", ""]))
        culprits.add(name.strip() or "policy")
    else:
        name = draw(st.sampled_from(sorted(POLICIES)))
    gains = GAINS.get(name, ())
    items: list[str] = []
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.integers(0, 11))
        if kind == 0:
            items.append(draw(st.sampled_from(MALFORMED)))
            culprits.add(items[-1].strip() or "policy")
            continue
        if kind == 1 or not gains:
            key = draw(st.sampled_from(["gain", "k_fr", "K", "lam", "pole", "c"]))
        elif kind == 2 and items:
            key = items[-1].partition("=")[0]  # the previous key again
        else:
            key = draw(st.sampled_from(gains))
        if key not in gains or key in [i.partition("=")[0] for i in items]:
            culprits.add(key)
        if draw(st.integers(0, 7)) == 0:
            value = draw(st.sampled_from(UNPARSABLE))
            culprits.add(key)
        else:
            value = draw(st.sampled_from(SPEC_VALUES))
        items.append(f"{key}={value}")
    return name + (":" + ",".join(items) if items else ""), frozenset(culprits)


def _run_policy_spec(spec: str, culprits: frozenset[str]) -> tuple[str, str]:
    try:
        env = ptc_env.parallel_env(**SPEC_ENV, observation_fields=policy_fields(spec))
        policy = make_eval_policy(spec, env)
    except Exception as exc:  # noqa: BLE001 - classified
        return _named(exc, {spec, *culprits})
    if culprits:
        return "silent_accept", f"accepted {spec!r} (invalid: {sorted(culprits)})"
    return _judge_episode(ptc_env.rollouts(env, policy, [0], max_steps=SPEC_STEPS)[0])


def classify_policy_spec(spec: str, culprits: frozenset[str]) -> tuple[str, str]:
    return _classified(lambda: _run_policy_spec(spec, culprits))


@st.composite
def scenario_spec_cases(draw: st.DrawFn) -> tuple[str, frozenset[str], bool]:
    """``(a --scenario spec, what in it is invalid, whether to run it through the command line too)``."""
    culprits: set[str] = set()
    if draw(st.integers(0, 11)) == 0:
        name = draw(st.sampled_from(["nope", "RING", "ring2", ""]))
        culprits.add("scenario")
    else:
        name = draw(st.sampled_from(sorted(SCENARIOS)))
    items: list[str] = []
    for key in draw(st.lists(st.sampled_from(sorted(SCENARIO_VALUES)), max_size=3)):
        good, bad = SCENARIO_VALUES[key]
        kind = draw(st.integers(0, 9))
        if kind == 0:
            value = draw(st.sampled_from(UNPARSABLE))
        elif kind <= 2:
            value = draw(st.sampled_from(bad))
        else:
            value = draw(st.sampled_from(good))
        if kind <= 2 or key in [i.partition("=")[0] for i in items]:
            culprits.add(key)
        items.append(f"{key}={value}")
    if draw(st.integers(0, 9)) == 0:
        items.insert(draw(st.integers(0, len(items))), item := draw(st.sampled_from(MALFORMED + ["foo=1", "dtt=0.1"])))
        culprits.add(item.partition("=")[0].strip() or item)
    spec = name + (":" + ",".join(items) if items else "")
    return spec, frozenset(culprits), bool(culprits) and draw(st.integers(0, 7)) == 0


def _cli_refuses(spec: str) -> tuple[str, str] | None:
    """``ptc-env simulate --scenario <spec>`` of an invalid spec: None if it exits 2 with one error line."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(["simulate", "--scenario", spec, "--out", str(scratch() / "out")])
        except SystemExit as exc:
            code = exc.code
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    if code != 2 or len(lines) != 1 or "error:" not in lines[0]:
        return "bad_crash", f"ptc-env simulate --scenario {spec!r}: exit {code}, stderr {lines[-3:]}"
    return None


def _run_scenario_spec(spec: str, culprits: frozenset[str], via_cli: bool) -> tuple[str, str]:
    try:
        _, kwargs = parse_scenario(spec)
    except Exception as exc:  # noqa: BLE001 - classified
        found = _named(exc, {spec, *culprits})
    else:
        found = _run_config(kwargs, culprits)
    if found[0] == "clean_error" and via_cli:
        return _cli_refuses(spec) or found
    return found


def classify_scenario_spec(spec: str, culprits: frozenset[str], via_cli: bool = False) -> tuple[str, str]:
    return _classified(lambda: _run_scenario_spec(spec, culprits, via_cli))


# ---------------------------------------------------------------------- run folders

SHIPPED_RUN = ROOT / "benchmarks/results/runs/consensus_disturbed_v0/ppo_gain_tbg_sampled/seed0"
SHIPPED_BENCHMARK = ROOT / "benchmarks/results/headline/consensus_nominal_v0"
HYPERPARAMS = ROOT / "baselines/rl/hyperparams/ppo.yaml"
EPISODE_ROWS = 40  # of the shipped episodes.csv: enough to read, quick to parse
WRONG = {
    "str": [5, None, [], {}],
    "num": ["abc", None, [], {}, True],
    "int": ["abc", 2.5, None, True, []],
    "list": ["abc", 5, {}, None],
    "map": ["abc", 5, [], None],
    "bool": ["yes", 1, None],
}


class RunFile(NamedTuple):
    """A file that a command reads: where its intact copy is, its format, the keys (or CSV columns, or zip
    entries) its reader needs with their type, and whether every truncation of it must be refused."""

    folder: str  # "run", "benchmark" or "hp": the case folder it is read in
    name: str
    kind: str  # "yaml", "json", "csv" or "zip"
    keys: dict[str, str]
    always_whole: bool


RUN_FILES = {
    "config.yaml": RunFile("run", "config.yaml", "yaml", {"observation.fields": "list", "observation.slices": "map",
                           "env.resolved.order": "int", "env.resolved.action_bound": "num", "env.resolved.dt": "num",
                           "algo": "str"}, False),
    "config.yaml@resume": RunFile("run", "config.yaml", "yaml", {"algo": "str", "hyperparams": "map",
                                  "env.kwargs": "map", "seed": "int", "n_envs": "int", "timesteps": "int"}, False),
    "vecnormalize.json": RunFile("run", "vecnormalize.json", "json", {"format": "str", "obs_rms.mean": "list",
                                 "obs_rms.var": "list", "obs_rms.count": "num", "ret_rms.var": "num",
                                 "clip_obs": "num", "gamma": "num", "norm_obs": "bool"}, True),
    "model.zip": RunFile("run", "model.zip", "zip", {"data": "entry", "policy.pth": "entry"}, True),
    "evaluations.csv": RunFile("run", "evaluations.csv", "csv", {"timesteps": "num", "wall_s": "num",
                               "success_1e-2": "num"}, True),
    "progress.csv": RunFile("run", "logs/progress.csv", "csv", {"time/total_timesteps": "num"}, False),
    "summary.json": RunFile("benchmark", "summary.json", "json", {"task.name": "str", "task.config": "map",
                            "task.eps": "list", "task.episodes": "int", "rows": "list"}, True),
    "episodes.csv": RunFile("benchmark", "episodes.csv", "csv", {"policy": "text", "run": "text"}, True),
    "ppo.yaml": RunFile("hp", "ppo.yaml", "yaml", {"default": "map", "version": "any"}, False),
}  # fmt: skip
DAMAGES = ("truncate", "flip", "empty", "foreign", "drop", "wrong_type")
HAVE_SB3 = importlib.util.find_spec("stable_baselines3") is not None
NEEDS_SB3 = ("model.zip", "config.yaml@resume")  # read through SB3's loader


def _intact() -> Path:
    """The intact folders every case starts from (made once): a copy of a shipped run and of a shipped
    benchmark (its episodes.csv cut to :data:`EPISODE_ROWS` rows), and the PPO hyperparameter file."""
    if not _INTACT:
        root = scratch()
        shutil.copytree(SHIPPED_RUN, root / "run")
        (root / "benchmark").mkdir()
        for name in ("summary.json", "curves.csv", "validation.csv"):
            shutil.copy(SHIPPED_BENCHMARK / name, root / "benchmark" / name)
        lines = (SHIPPED_BENCHMARK / "episodes.csv").read_text().splitlines(keepends=True)
        (root / "benchmark" / "episodes.csv").write_text("".join(lines[: EPISODE_ROWS + 1]))
        (root / "hp").mkdir()
        shutil.copy(HYPERPARAMS, root / "hp" / "ppo.yaml")
        _INTACT.append(root)
    return _INTACT[0]


_INTACT: list[Path] = []


@st.composite
def run_file_cases(draw: st.DrawFn) -> tuple[str, str, int, int]:
    """``(target, damage, a position or key index, a byte or a choice)``: which file of :data:`RUN_FILES`,
    how it is damaged, and where."""
    target = draw(st.sampled_from([t for t in sorted(RUN_FILES) if HAVE_SB3 or t not in NEEDS_SB3]))
    damage = draw(st.sampled_from(DAMAGES))
    return target, damage, draw(st.integers(0, 2**31)), draw(st.integers(1, 255))


def _structured(f: RunFile, data: bytes, damage: str, where: int, pick: int) -> bytes:
    """``data`` with one of ``f.keys`` removed (``drop``) or given a value of another type (``wrong_type``)."""
    keys = [k for k, t in f.keys.items() if damage == "drop" or t not in ("any", "text", "entry")]
    if not keys:  # nothing typed to get wrong: a required entry goes missing instead
        damage, keys = "drop", list(f.keys)
    key = keys[where % len(keys)]
    if f.kind == "zip":
        import zipfile

        src, out = zipfile.ZipFile(io.BytesIO(data)), io.BytesIO()
        with zipfile.ZipFile(out, "w") as zf:
            for item in src.infolist():
                if item.filename != key:
                    zf.writestr(item, src.read(item))
        return out.getvalue()
    if f.kind == "csv":
        lines = data.decode().splitlines(keepends=True)
        header = lines[0].rstrip("\n").split(",")
        col = header.index(key)
        if damage == "drop":
            header[col] += "_x"
            return (",".join(header) + "\n" + "".join(lines[1:])).encode()
        row = 1 + pick % (len(lines) - 1)
        cells = lines[row].rstrip("\n").split(",")
        cells[col] = "abc"
        lines[row] = ",".join(cells) + "\n"
        return "".join(lines).encode()
    doc = json.loads(data) if f.kind == "json" else yaml.safe_load(data)
    *parents, last = key.split(".")
    node = doc
    for part in parents:
        node = node[part]
    if damage == "drop":
        del node[last]
    else:
        choices = WRONG[f.keys[key]]
        node[last] = choices[pick % len(choices)]
    return (json.dumps(doc) if f.kind == "json" else yaml.safe_dump(doc, sort_keys=False)).encode()


def _damaged(target: str, damage: str, where: int, pick: int) -> tuple[bytes, bool]:
    """The damaged bytes, and whether the reader must refuse them."""
    f = RUN_FILES[target]
    data = (_intact() / f.folder / f.name).read_bytes()
    if damage == "truncate":
        cut = 1 + where % (len(data) - 1)
        at_line_end = data[cut - 1 : cut] == b"\n"
        if f.kind == "csv":  # a row cut off is refused; fewer whole rows are a shorter file
            must = f.always_whole and not at_line_end
        elif f.name == "config.yaml":  # written with a line end: a cut line is refused
            must = not at_line_end
        else:  # a JSON object or a zip: no prefix is one
            must = f.always_whole
        return data[:cut], must
    if damage == "flip":
        k = where % len(data)
        return data[:k] + bytes([data[k] ^ pick]) + data[k + 1 :], False
    if damage == "empty":
        return b"", target != "progress.csv"
    if damage == "foreign":
        others = sorted({(g.folder, g.name) for g in RUN_FILES.values()} - {(f.folder, f.name)})
        folder, name = others[where % len(others)]
        return (_intact() / folder / name).read_bytes(), True
    return _structured(f, data, damage, where, pick), True


def _case_folder(f: RunFile, data: bytes) -> Path:
    """A case folder: links to the intact files of ``f.folder``, and ``f.name`` holding ``data``."""
    case = scratch()
    src = _intact() / f.folder
    for p in src.rglob("*"):
        if p.is_file():
            (case / p.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
            (case / p.relative_to(src)).symlink_to(p)
    (case / f.name).unlink()
    (case / f.name).write_bytes(data)
    return case


def _read(target: str, case: Path) -> Any:
    """What a command does with the file: the reader it goes through."""
    if target == "config.yaml":
        return read_learned_config(case / "config.yaml")
    if target == "config.yaml@resume":  # a target below the run's steps: nothing to train, whatever the file says
        return train(resume=case, timesteps=1, progress=False, verbose=0, stop_requested=lambda: True)
    if target == "vecnormalize.json":
        return load_normalization(case / "vecnormalize.json")
    if target == "model.zip":
        from stable_baselines3 import PPO

        return PPO.load(str(check_model_archive(case / "model.zip")), device="cpu")
    if target == "evaluations.csv":
        return time_to_solve(case / "evaluations.csv"), benchmark._evaluations(case)
    if target == "progress.csv":  # what a resume does: end a cut-off log, then find its last row
        repair_csv_tail(case / "logs" / "progress.csv")
        return train_module._last_logged(case / "logs" / "progress.csv")
    if target in ("summary.json", "episodes.csv"):
        return benchmark.load_result(case)
    return load_hyperparams("ppo", path=case / "ppo.yaml")


def _last_whole_row(data: bytes) -> int | None:
    """The time/total_timesteps of the last whole row (one with its line end) of a progress.csv's bytes."""
    lines = data[: data.rfind(b"\n") + 1].decode(errors="replace").splitlines()
    if not lines or "time/total_timesteps" not in lines[0].split(","):
        return None
    col = lines[0].split(",").index("time/total_timesteps")
    steps = [r.split(",")[col] for r in lines[1:]]
    return int(float(steps[-1])) if steps and steps[-1] else None


def _run_run_file(target: str, damage: str, where: int, pick: int) -> tuple[str, str]:
    f = RUN_FILES[target]
    data, must_refuse = _damaged(target, damage, where, pick)
    case = _case_folder(f, data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got = _read(target, case)
    except Exception as exc:  # noqa: BLE001 - classified
        return _named(exc, {str(case / f.name)})
    finally:
        shutil.rmtree(case, ignore_errors=True)
    if must_refuse:
        return "silent_accept", f"{target} ({damage} at {where}) was read"
    if target == "progress.csv" and damage == "truncate" and got != _last_whole_row(data):
        return "silent_accept", f"progress.csv cut at {where}: the resume found {got}, the last whole row is another"
    return "ok", ""


def classify_run_file(target: str, damage: str, where: int, pick: int) -> tuple[str, str]:
    return _classified(lambda: _run_run_file(target, damage, where, pick))


# ---------------------------------------------------------------------- resume and locks

RESUME_OPTIONS: dict[str, tuple[list[Any], Any]] = {
    # option -> (values, the run's own value: None where it is read from config.yaml)
    "algo": (["sac", "td3", "ppo"], "ppo"),
    "scenario": (["ring", "paper_g2"], None),
    "task": (["consensus_nominal_v0", "consensus_disturbed_v0"], "consensus_disturbed_v0"),
    "residual": (["tbg_linear", "tbg_sampled"], None),
    "n_envs": ([1, 3, "own"], None),
    "seed": ([0, 5, "own"], None),
    "hyperparams": ([{"n_steps": 24}, {"learning_rate": 1e-3}], None),
    "dt": ([0.2, 1e-3], None),
}
LOCK_RECORDS = ("dead", "alive", "other_host", "bad_pid", "garbage", "empty", "list")
# every case of this corpus, each distinct (the resumes need SB3)
RESUME_LOCK_CASES = HAVE_SB3 * sum(len(values) for values, _ in RESUME_OPTIONS.values()) + len(LOCK_RECORDS)


@st.composite
def resume_lock_cases(draw: st.DrawFn) -> tuple[str, str, Any]:
    """``("resume", option, value)``: train(resume=<the run>) with one option, or ``("lock", record, None)``:
    out_lock of a folder holding a lock file of that kind (:data:`LOCK_RECORDS`)."""
    if HAVE_SB3 and draw(st.booleans()):
        option = draw(st.sampled_from(sorted(RESUME_OPTIONS)))
        return "resume", option, draw(st.sampled_from(RESUME_OPTIONS[option][0]))
    return "lock", draw(st.sampled_from(LOCK_RECORDS)), None


def _resume_run() -> Path:
    """A copy of the shipped run, at its target (a resume of it has nothing to train)."""
    if not _RESUMABLE:
        _RESUMABLE.append(scratch() / "run")
        shutil.copytree(SHIPPED_RUN, _RESUMABLE[0])
    return _RESUMABLE[0]


_RESUMABLE: list[Path] = []


def _run_resume(option: str, value: Any) -> tuple[str, str]:
    run = _resume_run()
    saved = yaml.safe_load((run / "config.yaml").read_text())
    own = {"n_envs": saved["n_envs"], "seed": saved["seed"]}
    value = own[option] if value == "own" else value
    conflict = {
        "algo": value != saved["algo"],
        "task": value != (saved.get("task") or {}).get("name"),
        "residual": value != (saved.get("residual") or {}).get("base"),
        "n_envs": value != saved["n_envs"],
        "seed": value != saved["seed"],
    }.get(option, True)  # a task run: any scenario, env option or other hyperparameter changes it
    before = {n: (run / n).read_bytes() for n in ("config.yaml", "command.txt")}
    kwargs = {"hyperparams": value} if option == "hyperparams" else {option: value}
    flag = "--hp" if option == "hyperparams" else f"--{option.replace('_', '-')}"
    try:
        train(resume=run, progress=False, verbose=0, stop_requested=lambda: True, **kwargs)
    except Exception as exc:  # noqa: BLE001 - classified
        found = _named(exc, {flag})
        if found[0] == "clean_error" and not conflict:
            return "bad_crash", f"{option}={value!r}, the run's own, was refused: {found[1]}"
        return found
    if conflict:
        return "silent_accept", f"resume accepted {option}={value!r}, which the run does not have"
    if {n: (run / n).read_bytes() for n in before} != before:
        return "bad_crash", "a resume with nothing to train changed config.yaml or command.txt"
    return "ok", ""


def _lock_record(kind: str) -> str:
    gone = 2**22 + 12345  # above the default pid_max: no such process
    host = socket.gethostname()
    records = {
        "dead": {"pid": gone, "host": host, "command": "x", "started": time.time()},
        "alive": {"pid": os.getppid(), "host": host, "command": "x", "started": time.time()},
        "other_host": {"pid": os.getpid(), "host": host + "-elsewhere", "command": "x", "started": 0.0},
        "bad_pid": {"pid": "123", "host": host, "command": "x", "started": "yesterday"},
    }
    if kind in records:
        return json.dumps(records[kind])
    return {"garbage": '{"pid": 12', "empty": "", "list": "[1, 2]"}[kind]


def _run_lock(kind: str) -> tuple[str, str]:
    out = scratch()
    (out / LOCK_NAME).write_text(_lock_record(kind))
    takes_over = kind in ("dead", "garbage", "empty", "list")  # gone, or never a complete record
    wait, outlock.INCOMPLETE_S = outlock.INCOMPLETE_S, 0.05  # how long an incomplete record is waited for
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with out_lock(out, "fuzz"):
                held = read_lock(out) or {}
        except Exception as exc:  # noqa: BLE001 - classified
            if takes_over:
                return "bad_crash", f"a {kind} lock was not taken over: {exc}"
            return _named(exc, {LOCK_NAME, "pid"})
        finally:
            outlock.INCOMPLETE_S = wait
    if not takes_over:
        return "silent_accept", f"a {kind} lock was overridden"
    if held.get("pid") != os.getpid() or not any("took over" in str(w.message) for w in caught):
        return "bad_crash", f"a {kind} lock: held by {held}, warnings {[str(w.message) for w in caught]}"
    if (out / LOCK_NAME).exists():
        return "bad_crash", "the lock was left after its block"
    return "ok", ""


def classify_resume_lock(what: str, option: str, value: Any) -> tuple[str, str]:
    return _classified(lambda: _run_resume(option, value) if what == "resume" else _run_lock(option))


# ---------------------------------------------------------------------- sweeps

SWEEP_KEYS: dict[str, tuple[list[Any], list[Any]]] = {
    "scenario": (["paper_g2", "ring", "paper_g1"], ["nope", 5, None, ["ring"], {"a": 1}]),
    "env": ([{}, {"dt": 0.05}, {"t_f": 1.0, "dt": 0.05}], [{"dtt": 1}, {"dt": "abc"}, "abc", {"render_mode": "human"},
                                                          {"dt": -1.0}, {"reward": 5}]),
    "seeds": ([[0], [0, 1, 2], {"start": 3, "count": 4}, {"count": sw.MAX_SEEDS}],
              [{"count": 10**12}, {"count": 10**9}, {"count": 0}, {"count": -1}, {"count": 1.5}, {"count": True},
               {"start": -1, "count": 2}, {"foo": 1}, [], [0, -1], [0, 1.5], [True], "abc", 5,
               {"count": sw.MAX_SEEDS + 1}]),
    "tol": ([1e-4, 0.1], [0, -1.0, _NAN, _INF, "abc", True]),
    "max_steps": ([None, 3, 40], [0, -1, 1.5, "3", True]),
    "max_batch": ([None, 2, 16], [0, -1, 2.5]),
    "tags": ([{}, {"a": 1}], [{"seed": 1}, {"a": [1]}, "abc"]),
    "gains": ([{}], ["abc", [1]]),
}  # fmt: skip
SWEEP_RUN_STEPS = 400  # a valid configuration of at most this many control steps in all is also run


@st.composite
def sweep_cases(draw: st.DrawFn) -> tuple[dict[str, Any], frozenset[str]]:
    """``(a sweep configuration, its keys drawn invalid)``: every key absent, valid or invalid (one in eight),
    the policy registered or not, and now and then a key that is not one."""
    bad: set[str] = set()
    if draw(st.integers(0, 11)) == 0:
        cfg: dict[str, Any] = {"policy": draw(st.sampled_from(["nope", 5, None, "TBG_LINEAR", ["tbg_linear"]]))}
        bad.add("policy")
    elif draw(st.integers(0, 19)) == 0:
        cfg, _ = {}, bad.add("policy")
    else:
        cfg = {"policy": draw(st.sampled_from(["tbg_linear", "tbg_robust", "linear_consensus", "fixed_time"]))}
    for key, (good, wrong) in SWEEP_KEYS.items():
        kind = draw(st.integers(0, 15))
        if kind < 8:
            continue
        if kind >= 14:
            cfg[key] = draw(st.sampled_from(wrong))
            bad.add(key)
        else:
            cfg[key] = draw(st.sampled_from(good))
    if draw(st.integers(0, 19)) == 0:
        cfg[draw(st.sampled_from(["foo", "seed", "Policy"]))] = 1
        bad.add("config")
    return cfg, frozenset(bad)


def _run_sweep(cfg: dict[str, Any], bad: frozenset[str]) -> tuple[str, str]:
    try:
        size = sw.estimate(cfg)
    except Exception as exc:  # noqa: BLE001 - classified
        return _named(exc, set(bad) | set(map(str, cfg)))
    if bad:
        return "silent_accept", f"estimated {sorted(bad)} of {cfg!r}"
    episodes = len(sw.seed_list(cfg.get("seeds", [0])))
    if size["episodes"] != episodes or size["approx_bytes"] != episodes * sw._ROW_BYTES:
        return "bad_crash", f"estimate {size} for {episodes} episodes"
    if size["control_steps"] > SWEEP_RUN_STEPS:
        return "ok", ""
    rows = sw.run_config(cfg)
    if len(rows) != episodes + 1 or rows[-1]["n_episodes"] != episodes:
        return "bad_crash", f"{len(rows)} rows for {episodes} episodes"
    for row in rows[:-1]:
        nan = [k for k in RUN_METRICS if math.isnan(row[k])]
        if nan and not row["diverged"]:
            return "silent_nan", f"NaN {nan} in an episode row, not diverged"
    return "ok", ""


def classify_sweep(cfg: dict[str, Any], bad: frozenset[str]) -> tuple[str, str]:
    return _classified(lambda: _run_sweep(cfg, bad))


# ---------------------------------------------------------------------- model callables

GOOD_F = [None, lambda x: -x[0], lambda x: 0.1 * x[0] * x[-1], lambda x: np.sin(x[0]), lambda x: 0.0]
GOOD_G = [1.0, -2.0, 0.5, lambda x: 1 + x[0] ** 2, lambda x: 2.0 + 0 * x[0], lambda x: -3.0]
BAD_F = [lambda x: np.nan * x[0], lambda x: np.inf + 0 * x[0], lambda x: np.zeros(3), lambda x: 1 / 0, lambda x: "a",
         lambda x: None, lambda x: x[99], lambda x: np.zeros((2, 2, 2)), lambda x: [1.0, 2.0]]  # fmt: skip
BAD_G = [lambda x: x[0], lambda x: 0 * x[0], lambda x: np.nan + 0 * x[0], lambda x: np.ones(7), lambda x: 1 / 0,
         lambda x: 0.0, lambda x: np.inf + 0 * x[0]]  # fmt: skip
BAD_G_CONSTANT = [0.0, _NAN, _INF, -_INF, np.float64(0.0)]
GOOD_U = [None, lambda t: np.zeros_like(t), lambda t: np.sin(t), lambda t: 0.5]
BAD_U = [lambda t: 1 / 0, lambda t: np.nan * t, lambda t: np.zeros(5), lambda t: "a", 5, "sin", lambda t: np.inf * t]
MODEL_NAMES = ("agents", "agent model", "leader_input", "g must", "f must", "assignment", "followers")


@st.composite
def model_cases(draw: st.DrawFn) -> tuple[int, int, list[tuple[Any, Any]], list[int], Any, bool]:
    """``(N, n, [(f, g) per model], assignment, leader input, whether something is invalid)``."""
    N, n = draw(st.integers(2, 4)), draw(st.integers(1, 3))
    bad = False
    models = []
    for _ in range(draw(st.integers(1, min(3, N)))):
        kind = draw(st.integers(0, 9))
        f, g = draw(st.sampled_from(GOOD_F)), draw(st.sampled_from(GOOD_G))
        if kind == 0:
            f, bad = draw(st.sampled_from(BAD_F)), True
        elif kind == 1:
            g, bad = draw(st.sampled_from(BAD_G)), True
        elif kind == 2:
            g, bad = draw(st.sampled_from(BAD_G_CONSTANT)), True
        models.append((f, g))
    assignment = [draw(st.integers(0, len(models) - 1)) for _ in range(N)]
    for m in range(len(models)):  # every model is used, so that a bad one is probed
        assignment[m % N] = m
    if draw(st.integers(0, 11)) == 0:
        assignment = assignment + [0] if draw(st.booleans()) else assignment[:-1]
        bad = True
    u = draw(st.sampled_from(GOOD_U))
    if draw(st.integers(0, 9)) == 0:
        u, bad = draw(st.sampled_from(BAD_U)), True
    return N, n, models, assignment, u, bad


def _run_models(N: int, n: int, models: list, assignment: list[int], u: Any, bad: bool) -> tuple[str, str]:
    try:
        agents = AgentModels(tuple(NormalForm(f, g) for f, g in models), np.array(assignment))
        config = dict(scenario="ring", n_followers=N, order=n, dt=1e-2, t_f=0.5, agents=agents, leader_input=u)
        ptc_env.parallel_env(**config)
    except Exception as exc:  # noqa: BLE001 - classified
        return _named(exc, MODEL_NAMES)
    if bad:
        return "silent_accept", f"accepted models {models} / leader input {u}"
    return _judge_episode(run_policy("tbg_linear", **config))


def classify_models(N: int, n: int, models: list, assignment: list[int], u: Any, bad: bool) -> tuple[str, str]:
    with np.errstate(all="ignore"):
        return _classified(lambda: _run_models(N, n, models, assignment, u, bad))


# ---------------------------------------------------------------------- the tests

SETTINGS = dict(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
# corpus -> (its cases, their classifier, how many the test runs)
CORPORA: dict[str, tuple[Callable[[], st.SearchStrategy], Callable[..., tuple[str, str]], int]] = {
    "configurations": (config_cases, classify_config, 1100),
    "actions": (action_cases, classify_actions, 550),
    "policy specs": (policy_spec_cases, classify_policy_spec, 300),
    "scenario specs": (scenario_spec_cases, classify_scenario_spec, 300),
    "run folders": (run_file_cases, classify_run_file, 240),
    "resume and locks": (resume_lock_cases, classify_resume_lock, RESUME_LOCK_CASES),
    "sweeps": (sweep_cases, classify_sweep, 300),
    "model callables": (model_cases, classify_models, 200),
}
COUNTS: dict[str, Counter] = {name: Counter() for name in CORPORA}

pytestmark = [
    pytest.mark.filterwarnings("ignore::RuntimeWarning"),  # overflow that diverges, on purpose
    pytest.mark.filterwarnings("ignore::UserWarning"),  # a taken-over lock, a learned run's dt: expected here
    pytest.mark.xdist_group("fuzz"),  # one worker: test_fuzz_case_counts reads what the others counted
]


def check(corpus: str, case: tuple) -> None:
    """Classify one case of ``corpus``, count it, and fail on anything but correct behaviour or a named error."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        category, detail = CORPORA[corpus][1](*case)
    COUNTS[corpus][category] += 1
    assert category in ("ok", "clean_error"), (category, detail, case)


@settings(max_examples=CORPORA["configurations"][2], **SETTINGS)
@given(case=config_cases())
def test_fuzz_configurations(case):
    check("configurations", case)


@settings(max_examples=CORPORA["actions"][2], **SETTINGS)
@given(case=action_cases())
def test_fuzz_actions(case):
    check("actions", case)


@settings(max_examples=CORPORA["policy specs"][2], **SETTINGS)
@given(case=policy_spec_cases())
def test_fuzz_policy_specs(case):
    check("policy specs", case)


@settings(max_examples=CORPORA["scenario specs"][2], **SETTINGS)
@given(case=scenario_spec_cases())
def test_fuzz_scenario_specs(case):
    check("scenario specs", case)


@settings(max_examples=CORPORA["run folders"][2], **SETTINGS)
@given(case=run_file_cases())
def test_fuzz_run_folders(case):
    check("run folders", case)


@settings(max_examples=CORPORA["resume and locks"][2], **SETTINGS)
@given(case=resume_lock_cases())
def test_fuzz_resume_and_locks(case):
    check("resume and locks", case)


@settings(max_examples=CORPORA["sweeps"][2], **SETTINGS)
@given(case=sweep_cases())
def test_fuzz_sweeps(case):
    check("sweeps", case)


@settings(max_examples=CORPORA["model callables"][2], **SETTINGS)
@given(case=model_cases())
def test_fuzz_model_callables(case):
    check("model callables", case)


def test_fuzz_case_counts():
    """Every corpus ran its cases (run after them: pytest keeps the file's order), and each had both
    outcomes: cases behaving correctly and named errors (a corpus of one kind only tests half a surface)."""
    if not any(COUNTS.values()):
        pytest.skip("run with the fuzz tests above")
    for corpus, (_, _, examples) in CORPORA.items():
        got = COUNTS[corpus]
        # hypothesis stops early once it has tried every case of a small space (resume and locks: all)
        assert sum(got.values()) >= (examples if corpus == "resume and locks" else 0.9 * examples), (corpus, got)
        assert got["ok"] > 0 and got["clean_error"] > 0, (corpus, dict(got))


# Found by the model corpus in ptc_env.dynamics.
def test_a_complex_model_output_is_refused():
    agents = AgentModels((NormalForm(lambda x: 1j * x[0], 1.0),), np.zeros(3, dtype=int))
    with pytest.raises(ValueError, match="agent"):
        ptc_env.parallel_env(scenario="ring", n_followers=3, order=2, dt=1e-2, agents=agents)


@pytest.mark.parametrize("g", ["1", None])
def test_a_constant_g_that_is_no_number_is_a_named_value_error(g):
    with pytest.raises(ValueError, match="g must be"):
        NormalForm(None, g)
