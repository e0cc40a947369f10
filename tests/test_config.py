"""The configuration (ptc_env/config.py): names resolved by make_config and replace, the accepted edge values
that build and step, configs and samplers that pickle and deep-copy."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import ptc_env
from ptc_env.config import MAX_ORDER, EnvConfig, build_sim, make_config
from ptc_env.disturbances import PaperDisturbance
from ptc_env.dynamics import (
    FixedInitialState,
    UniformInitialState,
    integrator_chain,
    paper_agents,
    with_mismatch,
)

# --- accepted values: numpy numbers and booleans, the smallest t_f, the largest order


def test_t_f_numpy_integer_is_accepted():
    cfg = make_config("ring", t_f=np.int64(5))  # rejected before
    assert cfg.t_f == 5.0 and type(cfg.t_f) is float
    cfg = make_config("ring", order=np.int32(3), n_followers=np.int64(4), substeps=np.uint8(2))
    assert (type(cfg.order), type(cfg.n_followers), type(cfg.substeps)) == (int, int, int)


def test_normalize_actions_accepts_numpy_bool_only():
    assert make_config("ring", normalize_actions=np.bool_(True), action_bound=2.0).normalize_actions is True
    with pytest.raises(ValueError, match="action_bound must be finite when normalize_actions=True"):
        make_config("ring", normalize_actions=True)


def test_smallest_normal_t_f_gives_finite_observations():
    from ptc_env.config import MIN_T_F

    env = ptc_env.parallel_env(scenario="ring", n_followers=3, order=2, t_f=MIN_T_F, dt=MIN_T_F)
    obs, _ = env.reset(seed=0)
    assert all(np.isfinite(o).all() for o in obs.values())
    obs, _, term, _, _ = env.step({a: np.zeros(1) for a in env.agents})
    assert not any(term.values()) and all(np.isfinite(o).all() for o in obs.values())


def test_max_order_builds_and_steps_with_every_integrator():
    for integrator in ("euler", "rk4", "exact"):
        env = ptc_env.parallel_env(scenario="path", n_followers=3, order=MAX_ORDER, dt=1e-3, integrator=integrator)
        env.reset(seed=0)
        obs, *_ = env.step({a: np.zeros(1) for a in env.agents})
        assert all(np.all(np.isfinite(o)) for o in obs.values())


# --- names resolved, by make_config and by replace


def test_plant_paper_is_resolved():
    cfg = make_config("paper_g2", plant="paper")  # AttributeError before
    assert cfg.plant.name == "paper" and cfg.plant.n_followers == 8
    assert make_config("ring", plant="integrator").plant.is_integrator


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
    with pytest.raises((ValueError, TypeError), match="n_followers"):
        make_config("paper_g2", n_followers=np.array([8, 8]))  # no "truth value is ambiguous"


def test_build_sim_uses_the_default_leader():
    sim = build_sim(make_config("ring", leader_input=lambda t: np.zeros_like(t)))
    np.testing.assert_array_equal(sim.leader.x0, ptc_env.dynamics.default_leader(2).x0)


# --- copy / pickle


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
    with pytest.raises((ValueError, TypeError), match="g_scale"):
        with_mismatch(integrator_chain(2), g_scale="2")
