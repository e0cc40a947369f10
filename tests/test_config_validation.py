"""Configuration validation: every field has one rule, every bad value a named error, names resolve everywhere."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ptc_env
from ptc_env import graphs
from ptc_env.config import (
    MAX_COMM_DELAY,
    MAX_DIVERGENCE_BOUND,
    MAX_ORDER,
    MAX_STEPS,
    MAX_SUBSTEPS,
    EnvConfig,
    build_sim,
    make_config,
)
from ptc_env.disturbances import Constant, Disturbance, PaperDisturbance
from ptc_env.dynamics import (
    FixedInitialState,
    UniformInitialState,
    integrator_chain,
    paper_agents,
    with_mismatch,
)
from ptc_env.validation import (
    ConfigTypeError,
    check_bool,
    check_choice,
    check_int,
    check_range,
    check_real,
)

ERRORS = (ValueError, TypeError)


def raises_named(name: str, **kwargs):
    scenario = kwargs.pop("scenario", "ring")
    with pytest.raises(ERRORS, match=name):
        make_config(scenario, **kwargs)


# ---------------------------------------------------------------------- the validators themselves


def test_check_int_rules():
    assert check_int("k", np.int64(3), 1) == 3 and type(check_int("k", np.int64(3), 1)) is int
    assert check_int("k", None, 1, allow_none=True) is None
    for bad in (True, np.bool_(True), 3.0, "3", None, [3], np.array([3])):
        with pytest.raises(ConfigTypeError, match="k must be an integer"):
            check_int("k", bad, 1)
    with pytest.raises(ValueError, match=r"k must be an integer >= 1 and <= 5; got 6"):
        check_int("k", 6, 1, 5)


def test_check_real_rules():
    assert check_real("x", np.int64(5), 0.0, lo_open=True) == 5.0
    assert type(check_real("x", np.float32(0.5))) is float
    assert check_real("x", float("inf"), 0.0, lo_open=True, finite=False) == float("inf")
    for bad in (True, np.bool_(False), "1", None, [1.0], np.array([1.0])):
        with pytest.raises(ConfigTypeError, match="x must be"):
            check_real("x", bad)
    for bad in (float("nan"), float("inf"), 10**400, 0.0):
        with pytest.raises(ValueError, match="x must be"):
            check_real("x", bad, 0.0, lo_open=True)
    with pytest.raises(ValueError, match="x must be a number"):
        check_real("x", float("nan"), finite=False)


def test_check_bool_and_choice():
    assert check_bool("b", np.bool_(True)) is True
    for bad in ("no", 0, 1, None, 1.0):
        with pytest.raises(ConfigTypeError, match="b must be True or False"):
            check_bool("b", bad)
    assert check_choice("c", np.str_("euler"), ("euler", "rk4")) == "euler"
    assert check_choice("c", None, (None, "human")) is None
    with pytest.raises(ValueError, match="c must be one of 'euler', 'rk4'"):
        check_choice("c", "leapfrog", ("euler", "rk4"))
    with pytest.raises(ConfigTypeError, match="c must be one of"):
        check_choice("c", np.zeros(3), ("euler", "rk4"))  # no "truth value is ambiguous"


def test_check_range():
    assert check_range("r", [1, 2]) == (1.0, 2.0)
    assert check_range("r", np.array([-1.0, 1.0])) == (-1.0, 1.0)
    for bad in (5, "ab", (1, 2, 3), (2, 1), (0, np.inf), (-1e308, 1e308), (np.nan, 1)):
        with pytest.raises(ERRORS, match="r"):
            check_range("r", bad)


def test_config_type_errors_are_value_errors_too():
    with pytest.raises(ValueError):
        make_config("ring", order=True)
    with pytest.raises(TypeError):
        make_config("ring", order=True)


# ---------------------------------------------------------------------- one regression per defect


@pytest.mark.parametrize(
    "name,value",
    [
        # bool is not a number
        ("order", True),
        ("t_f", True),
        ("dt", True),
        ("substeps", True),
        ("horizon", True),
        ("max_cycles", True),
        ("comm_delay", True),
        ("comm_dropout", True),
        ("comm_dropout", "0.1"),
        ("comm_dropout", None),
        ("n_followers", np.bool_(True)),
        # strings, None, containers are not numbers
        ("horizon", "5"),
        ("action_bound", "10"),
        ("divergence_bound", "x"),
        ("action_bound", None),
        ("t_f", None),
        ("dt", [1e-3]),
        # only real booleans for boolean fields
        ("normalize_actions", "no"),
        ("normalize_actions", 1),
        # names and sequences
        ("observation_fields", None),
        ("observation_fields", 5),
        ("observation_fields", "e"),
        ("observation_fields", ("e", 5)),
        ("initial_range", 5),
        ("initial_range", (1, 2, 3)),
        ("initial_range", (-1e308, 1e308)),  # width overflows: OverflowError at reset before
        ("initial_range", ("a", "b")),
        ("leader_state", "abc"),
        ("leader_state", [1.0, np.nan]),
        ("leader_state", [1.0, 2.0, 3.0]),
        ("graph_seed", -1),
        ("graph_seed", 1.5),
        ("graph", np.eye(10)),  # "truth value of an array is ambiguous" before
        ("graph", [(0, 1)]),
        ("graph", "torus"),
        ("graph", 5),
        ("agents", 5),
        ("agents", "nonlinear"),
        ("plant", "nonlinear"),
        ("plant", 3),
        ("disturbance", 5),
        ("disturbance", "gaussian"),
        ("initial_state", "table1"),
        ("initial_state", np.zeros((3, 3))),
        ("initial_state", np.full((10, 2), np.inf)),
        ("initial_state", 7),
        ("integrator", 1),
        ("action_mode", None),
        ("obs_dtype", np.float64),
        ("render_mode", "ansi"),
        ("reward", {"w_post": 1.0}),
        ("scenario", 3),
        # ranges where there were none
        ("order", 200),  # OverflowError in chain.zoh before
        ("substeps", 10**7),  # 110 s per step before
        ("comm_delay", 10**9),  # MemoryError (59.6 GiB) before
        ("comm_dropout", 1.0),  # every message lost: not a dropout probability
        ("comm_dropout", float("nan")),
        ("divergence_bound", float("inf")),  # an inf state was never flagged
        ("divergence_bound", 1e300),  # NaN rewards
        ("divergence_bound", 0.0),
        ("max_cycles", 0),
        ("n_followers", 10**7),
    ],
)
def test_bad_value_names_the_parameter(name, value):
    if name == "scenario":
        with pytest.raises(ERRORS, match="scenario"):
            EnvConfig(scenario=value, n_followers=2, order=1, graph="path", agents="integrator")
        return
    raises_named(name, **{name: value})


@pytest.mark.parametrize("t_f", [5e-324, 1e-310])
def test_subnormal_t_f_is_rejected(t_f):
    """1 / t_f was inf: tau = 0 * inf = NaN at reset and every step ended as diverged."""
    with pytest.raises(ValueError, match=r"t_f must be .*1 / t_f is finite"):
        make_config("ring", t_f=t_f, dt=t_f)


def test_smallest_normal_t_f_gives_finite_observations():
    from ptc_env.config import MIN_T_F

    env = ptc_env.parallel_env(scenario="ring", n_followers=3, order=2, t_f=MIN_T_F, dt=MIN_T_F)
    obs, _ = env.reset(seed=0)
    assert all(np.isfinite(o).all() for o in obs.values())
    obs, _, term, _, _ = env.step({a: np.zeros(1) for a in env.agents})
    assert not any(term.values()) and all(np.isfinite(o).all() for o in obs.values())


def test_plant_paper_is_resolved():
    cfg = make_config("paper_g2", plant="paper")  # AttributeError before
    assert cfg.plant.name == "paper" and cfg.plant.n_followers == 8
    assert make_config("ring", plant="integrator").plant.is_integrator


def test_long_episode_is_rejected_with_the_step_count():
    with pytest.raises(ValueError, match=r"t_f / dt gives 1.2e\+10 control steps"):
        make_config("ring", t_f=1e6, dt=1e-4)  # MemoryError later before
    with pytest.raises(ValueError, match="horizon / dt"):
        make_config("ring", horizon=1e6, dt=1e-3)
    assert make_config("ring", t_f=1e6, dt=1e-4, max_cycles=100).max_steps == 100


def test_delay_buffer_memory_is_checked():
    # 8192 x 16384 float64 = exactly 1 GiB: accepted; one more follower is not.
    assert make_config("path", n_followers=16384, comm_delay=8192).comm_delay == 8192
    with pytest.raises(ValueError, match=r"comm_delay is too large.*1 GiB"):
        make_config("path", n_followers=16385, comm_delay=8192)


class _NaNDisturbance(Disturbance):
    def value(self, t, params):
        return np.full_like(t, np.nan)


def test_callables_are_probed():
    with pytest.raises(ValueError, match="leader_input"):
        make_config("ring", leader_input=lambda t: np.full_like(t, np.nan))  # NaN observations before
    with pytest.raises(ValueError, match="leader_input"):
        make_config("ring", leader_input=lambda t: np.zeros(3))
    with pytest.raises(ValueError, match="leader_input.*ZeroDivisionError"):
        make_config("ring", leader_input=lambda t: 1 / 0)
    with pytest.raises(ERRORS, match="leader_input"):
        make_config("ring", leader_input=3.0)
    with pytest.raises(ValueError, match="disturbance"):
        make_config("ring", disturbance=lambda t: np.full((t.size, 10), np.inf))
    with pytest.raises(ValueError, match="disturbance"):
        make_config("ring", disturbance=lambda t: np.zeros((t.size, 3)))
    with pytest.raises(ValueError, match="disturbance"):
        make_config("ring", disturbance=_NaNDisturbance())
    with pytest.raises(ValueError, match="c must be a finite number"):
        Constant(c=float("inf"))  # the built-in disturbances check their own parameters
    with pytest.raises(ValueError, match="initial_state"):
        make_config("ring", initial_state=lambda rng: np.zeros(3))
    with pytest.raises(ValueError, match="initial_state"):
        make_config("ring", initial_state=lambda rng: np.full((10, 2), np.nan))
    cfg = make_config(
        "ring",
        leader_input=lambda t: np.sin(t),
        disturbance=lambda t: np.cos(t)[:, None] * np.ones(10),
        initial_state=lambda rng: rng.normal(size=(10, 2)),
    )
    env = ptc_env.parallel_env(config=cfg)
    obs, _ = env.reset(seed=0)
    assert all(np.all(np.isfinite(o)) for o in obs.values())


@pytest.mark.parametrize(
    "fn,match",
    [
        (lambda e, v, t, t_f: 0.0, "shape"),
        (lambda e, v, t, t_f: np.zeros(3), "shape"),
        (lambda e, v, t, t_f: 1 / 0, "failed"),
    ],
)
def test_reward_function_is_probed_at_construction(fn, match):
    from ptc_env.reward import RewardConfig

    with pytest.raises(ValueError, match=f"reward.fn.*{match}"):
        ptc_env.parallel_env(scenario="ring", n_followers=3, reward=RewardConfig(fn=fn))


def test_graph_weights_are_capped():
    ok = graphs.Graph.from_edges(2, [(1, 0, graphs.MAX_WEIGHT)], leader={0: graphs.MAX_WEIGHT})
    assert ok.adjacency[1, 0] == 1e100
    above = np.nextafter(graphs.MAX_WEIGHT, np.inf)
    with pytest.raises(ValueError, match=r"adjacency weights must be <= 1e\+100"):
        graphs.Graph.from_edges(2, [(1, 0, above)], leader=[0])
    with pytest.raises(ValueError, match=r"leader_weights must be <= 1e\+100"):
        graphs.Graph.from_adjacency(np.zeros((1, 1)), [above])


def test_t_f_numpy_integer_is_accepted():
    cfg = make_config("ring", t_f=np.int64(5))  # rejected before
    assert cfg.t_f == 5.0 and type(cfg.t_f) is float
    cfg = make_config("ring", order=np.int32(3), n_followers=np.int64(4), substeps=np.uint8(2))
    assert (type(cfg.order), type(cfg.n_followers), type(cfg.substeps)) == (int, int, int)


def test_normalize_actions_accepts_numpy_bool_only():
    assert make_config("ring", normalize_actions=np.bool_(True), action_bound=2.0).normalize_actions is True
    with pytest.raises(ValueError, match="action_bound must be finite when normalize_actions=True"):
        make_config("ring", normalize_actions=True)


def test_comm_delay_zero_needs_v_actions():
    with pytest.raises(ValueError, match="comm_delay=0"):
        make_config("ring", comm_delay=0, action_mode="u")


# ---------------------------------------------------------------------- the range edges


@pytest.mark.parametrize(
    "name,ok,bad",
    [
        ("order", MAX_ORDER, MAX_ORDER + 1),
        ("order", 1, 0),
        ("substeps", MAX_SUBSTEPS, MAX_SUBSTEPS + 1),
        ("substeps", 1, 0),
        ("comm_delay", MAX_COMM_DELAY, MAX_COMM_DELAY + 1),
        ("comm_delay", 0, -1),
        ("comm_dropout", 0.0, -5e-324),
        ("comm_dropout", float(np.nextafter(1.0, 0.0)), 1.0),
        ("max_cycles", MAX_STEPS, MAX_STEPS + 1),
        ("max_cycles", 1, 0),
        ("divergence_bound", MAX_DIVERGENCE_BOUND, float(np.nextafter(MAX_DIVERGENCE_BOUND, np.inf))),
        ("divergence_bound", 5e-324, 0.0),
        ("graph_seed", 0, -1),
        ("dt", 5.0, float(np.nextafter(5.0, np.inf))),  # dt <= t_f = 5
        ("horizon", 1e-3, float(np.nextafter(1e-3, 0.0))),  # horizon >= dt
    ],
)
def test_range_edges(name, ok, bad):
    kwargs = dict(t_f=5.0, dt=1e-3) if name not in ("dt",) else dict(t_f=5.0)
    assert getattr(make_config("ring", **kwargs, **{name: ok}), name) == ok
    raises_named(name, **kwargs, **{name: bad})


def test_max_order_builds_and_steps_with_every_integrator():
    for integrator in ("euler", "rk4", "exact"):
        env = ptc_env.parallel_env(scenario="path", n_followers=3, order=MAX_ORDER, dt=1e-3, integrator=integrator)
        env.reset(seed=0)
        obs, *_ = env.step({a: np.zeros(1) for a in env.agents})
        assert all(np.all(np.isfinite(o)) for o in obs.values())


def test_max_steps_edge():
    dt = 2.0**-10  # exact, so horizon / dt is exactly the step count
    assert make_config("ring", dt=dt, horizon=MAX_STEPS * dt).max_steps == MAX_STEPS
    with pytest.raises(ValueError, match="horizon / dt"):
        make_config("ring", dt=dt, horizon=(MAX_STEPS + 1) * dt)


# ---------------------------------------------------------------------- names resolved by replace too


def test_replace_resolves_disturbance_name():
    cfg = make_config("ring")
    env = ptc_env.parallel_env(config=cfg, disturbance="paper")  # AttributeError: 'str' ... 'sample' before
    assert isinstance(env.config.disturbance, PaperDisturbance)
    env.reset(seed=0)
    env.step({a: np.zeros(1) for a in env.agents})
    assert isinstance(cfg.replace(disturbance="paper").disturbance, PaperDisturbance)


def _same_config(a: EnvConfig, b: EnvConfig) -> None:
    assert a.n_followers == b.n_followers and a.order == b.order and a.scenario == b.scenario
    assert a.graph.name == b.graph.name
    np.testing.assert_array_equal(a.graph.to_dense(), b.graph.to_dense())
    np.testing.assert_array_equal(a.graph.leader_weights, b.graph.leader_weights)
    assert a.agents.name == b.agents.name
    np.testing.assert_array_equal(a.agents.assignment, b.agents.assignment)
    assert type(a.disturbance) is type(b.disturbance) and vars(a.disturbance) == vars(b.disturbance)
    for name in ("t_f", "dt", "initial_state", "initial_range", "comm_delay", "observation_fields", "max_steps"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    np.testing.assert_array_equal(a.initial_state_sampler()(rng_a), b.initial_state_sampler()(rng_b))


@pytest.mark.parametrize("scenario", ["paper_g2", "ring", "random_tree"])
def test_replace_graph_and_size_is_make_config(scenario):
    changes = dict(graph="ring", n_followers=6)
    replaced = make_config(scenario, dt=1e-3).replace(**changes)
    _same_config(replaced, make_config(scenario, dt=1e-3, **changes))
    assert replaced.graph.n_followers == 6 and replaced.agents.n_followers == 6
    env = ptc_env.parallel_env(config=make_config(scenario), **changes)
    assert env.config.graph.n_followers == 6


def test_replace_size_rebuilds_a_named_graph():
    cfg = make_config("random_tree", graph_seed=3)
    _same_config(cfg.replace(n_followers=12), make_config("random_tree", graph_seed=3, n_followers=12))
    _same_config(cfg.replace(graph_seed=4), make_config("random_tree", graph_seed=4))
    # The paper's defaults give way in replace as in make_config.
    paper = make_config("paper_g2").replace(order=2)
    assert paper.agents.name == "integrator" and paper.initial_state == "uniform"


def test_replace_of_a_directly_built_config_resolves_names():
    cfg = EnvConfig(scenario="custom", n_followers=4, order=2, graph="ring", agents="integrator", dt=1e-3)
    bigger = cfg.replace(n_followers=7)
    assert bigger.graph.n_followers == 7 and bigger.agents.n_followers == 7
    assert cfg.replace(disturbance="paper").disturbance.name == "paper"
    with pytest.raises(ValueError, match="unknown configuration field"):
        cfg.replace(typo=1)


def test_resolution_is_idempotent():
    cfg = make_config("ring", disturbance="paper", plant="integrator")
    again = EnvConfig(**{name: getattr(cfg, name) for name in vars(cfg) if not name.startswith("_")})
    for name in ("graph", "agents", "plant", "disturbance", "reward"):
        assert getattr(again, name) is getattr(cfg, name), name
    _same_config(again, cfg)


def test_make_config_paper_defaults_give_way():
    cfg = make_config("paper_g2", order=2)
    assert cfg.agents.name == "integrator" and cfg.initial_state == "uniform"
    cfg = make_config("paper_g2", n_followers=5, graph="ring")
    assert cfg.initial_state == "uniform" and cfg.agents.name == "paper"
    with pytest.raises(ValueError, match="needs graph="):
        make_config("paper_g2", n_followers=5)
    with pytest.raises(ValueError, match="Table 1"):
        make_config("paper_g2", order=2, initial_state="paper")
    with pytest.raises(ValueError, match="third-order"):
        make_config("paper_g2", order=2, agents="paper")
    with pytest.raises(ERRORS, match="n_followers"):
        make_config("paper_g2", n_followers=np.array([8, 8]))  # no "truth value is ambiguous"


def test_build_sim_uses_the_default_leader():
    sim = build_sim(make_config("ring", leader_input=lambda t: np.zeros_like(t)))
    np.testing.assert_array_equal(sim.leader.x0, ptc_env.dynamics.default_leader(2).x0)


# ---------------------------------------------------------------------- copy / pickle


@pytest.mark.parametrize("scenario", ptc_env.list_scenarios())
def test_configs_pickle_and_deepcopy(scenario):
    cfg = make_config(scenario, disturbance="paper")
    for twin in (pickle.loads(pickle.dumps(cfg)), copy.deepcopy(cfg)):
        _same_config(twin, cfg)
        sampler = pickle.loads(pickle.dumps(twin.initial_state_sampler()))
        np.testing.assert_array_equal(
            sampler(np.random.default_rng(7)), cfg.initial_state_sampler()(np.random.default_rng(7))
        )
        assert twin.replace(dt=2e-3).dt == 2e-3  # what it was made from travels with it


def test_samplers_and_mismatch_plants_pickle():
    fixed = FixedInitialState(np.ones((2, 3)))
    assert np.array_equal(pickle.loads(pickle.dumps(fixed))(None), np.ones((2, 3)))
    uniform = UniformInitialState(-1.0, 1.0, (2, 3))
    assert pickle.loads(pickle.dumps(uniform)) == uniform
    plant = with_mismatch(paper_agents(8), f_scale=1.5, g_scale=0.5, f_offset=0.1)
    twin = pickle.loads(pickle.dumps(plant))
    x = np.random.default_rng(0).normal(size=(8, 3, 2))
    for a, b in zip(plant.f_g(x), twin.f_g(x)):
        np.testing.assert_array_equal(a, b)
    cfg = make_config("paper_g2", plant=plant, initial_state=np.zeros((8, 3)))
    _same_config(pickle.loads(pickle.dumps(cfg)), cfg)
    with pytest.raises(ERRORS, match="g_scale"):
        with_mismatch(integrator_chain(2), g_scale="2")


# ---------------------------------------------------------------------- property: no other exception

NUMERIC_FIELDS = [
    "n_followers",
    "order",
    "graph_seed",
    "t_f",
    "dt",
    "substeps",
    "horizon",
    "max_cycles",
    "comm_delay",
    "comm_dropout",
    "action_bound",
    "divergence_bound",
    "normalize_actions",
    "initial_range",
    "leader_state",
]
_FLOATS = st.floats(allow_nan=True, allow_infinity=True)
VALUES = st.one_of(
    st.integers(-3, 40),
    st.sampled_from([10**7, 10**12, 2**63, 10**400, -(10**9), 1 << 31]),
    _FLOATS,
    st.sampled_from([1e-300, 5e-324, 1e300, 1e150, 1e-3, 0.5, 2.0, -0.0]),
    st.booleans(),
    st.sampled_from([np.bool_(True), np.int64(3), np.float32(0.25), np.float64(np.nan), np.uint8(2)]),
    st.text(max_size=3),
    st.none(),
    st.lists(st.one_of(_FLOATS, st.integers(-3, 3), st.text(max_size=1)), max_size=3),
    st.tuples(_FLOATS, _FLOATS),
    st.builds(np.asarray, st.lists(_FLOATS, max_size=3)),
    st.sampled_from([np.zeros((2, 2)), np.array(1.0), np.array(["a", "b"]), {"a": 1}, object()]),
)


@settings(derandomize=True, max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(NUMERIC_FIELDS), value=VALUES)
def test_any_value_gives_a_config_or_a_named_error(name, value):
    try:
        cfg = make_config("ring", dt=1e-3, **{name: value})
    except (ValueError, TypeError) as exc:
        assert name in str(exc), (name, value, str(exc))
        return
    assert isinstance(cfg, EnvConfig)
    assert 1 <= cfg.max_steps <= MAX_STEPS
    assert np.isfinite(cfg.divergence_bound) and cfg.divergence_bound**2 < np.inf


@pytest.mark.parametrize(
    "model,named",
    [
        (dict(g=lambda x: 0.0 * x[0]), "at x = \\[0.0, 0.0, 0.0\\] has f = 0.0, g = 0.0"),
        (dict(f=lambda x: np.nan * x[0]), "has f = nan"),
        (dict(g=lambda x: x[0] - 1.0), "at x = \\[1.0, 1.0, 1.0\\] has f = 0.0, g = 0.0"),  # vanishes off 0 only
        (dict(f=lambda x: np.ones(7)), "one value per state column"),
    ],
)
def test_agent_models_are_probed_on_a_few_states_at_construction(model, named) -> None:
    from ptc_env.dynamics import AgentModels, NormalForm

    agents = AgentModels((NormalForm(**model),), np.zeros(4, dtype=int))
    with pytest.raises(ValueError, match=named):
        ptc_env.parallel_env(scenario="path", n_followers=4, agents=agents)
    good = AgentModels((NormalForm(f=lambda x: x[0] * x[1], g=lambda x: 2.0 + 0 * x[0]),), np.zeros(4, dtype=int))
    assert ptc_env.parallel_env(scenario="path", n_followers=4, agents=good).config.agents is good
