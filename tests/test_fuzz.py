"""Property-based fuzzing of the configuration and of the actions (deterministic: derandomized, no database).

Two corpora, each run through one classifier that ``benchmarks/fuzz_report.py`` shares:

* configurations: every field drawn valid or invalid (wrong types, NaN, inf, huge, negative, numpy
  scalars, wrong shapes). A configuration either builds an env whose reset and zero-action steps give
  finite observations of the declared shape and dtype, or raises ``ValueError`` / ``TypeError`` naming
  one of the drawn fields; a value drawn invalid must never be accepted.
* actions: per-agent values and containers over multi-step episodes of a few small envs. A step either
  raises ``ValueError`` naming the offending agent (or the container problem) and leaves the env as it
  was, or returns finite observations and rewards (saturated and flagged ``diverged`` if the state blew
  up); after a divergence, ``reset(seed)`` continues bit for bit as a fresh env.

Outcome categories: ``ok`` (a valid env that behaved), ``clean_error``, ``bad_crash`` (another
exception type, or an error that names nothing drawn), ``silent_accept`` (an invalid value taken),
``silent_nan`` (a non-finite observation or reward not flagged), ``hang`` (a case over ``HANG_S``).
"""

from __future__ import annotations

import re
import time
import warnings
from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ptc_env
from ptc_env.observations import FIELDS
from ptc_env.scenarios import SCENARIOS

HANG_S = 5.0  # a case (build, reset, a few steps) takes milliseconds; 5 s on a loaded machine is a hang
ZERO_STEPS = 3
CATEGORIES = ("ok", "clean_error", "bad_crash", "silent_accept", "silent_nan", "hang")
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
        return "bad_crash", f"{type(exc).__name__} naming none of {sorted(kwargs)}: {msg}"
    if bad:
        return "silent_accept", f"accepted { ({k: kwargs[k] for k in bad})!r}"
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
                return "bad_crash", f"ValueError not naming {culprit}: {msg}"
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


# ---------------------------------------------------------------------- the tests

N_CONFIG_CASES = 1100
N_ACTION_CASES = 550
SETTINGS = dict(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
COUNTS: Counter = Counter()

pytestmark = [
    pytest.mark.filterwarnings("ignore::RuntimeWarning"),  # overflow that diverges, on purpose
    pytest.mark.xdist_group("fuzz"),  # one worker: test_fuzz_case_counts reads what the others counted
]


@settings(max_examples=N_CONFIG_CASES, **SETTINGS)
@given(case=config_cases())
def test_fuzz_configurations(case):
    kwargs, bad = case
    COUNTS["config"] += 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        category, detail = classify_config(kwargs, bad)
    assert category in ("ok", "clean_error"), (category, detail, kwargs)


@settings(max_examples=N_ACTION_CASES, **SETTINGS)
@given(case=action_cases())
def test_fuzz_actions(case):
    COUNTS["actions"] += 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        category, detail = classify_actions(*case)
    assert category in ("ok", "clean_error"), (category, detail, case)


def test_fuzz_case_counts():
    """The corpora above were exercised in full (run after them: pytest keeps the file's order)."""
    if not COUNTS:
        pytest.skip("run with the fuzz tests above")
    assert COUNTS["config"] >= 1000 and COUNTS["actions"] >= 500, dict(COUNTS)
