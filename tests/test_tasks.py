"""The frozen benchmark tasks: their definitions, their freezing, and what a policy may still choose."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ptc_env
from ptc_env import metrics
from ptc_env.reward import RewardConfig
from ptc_env.tasks import FREE_KEYS, TASKS, Task, get_task, list_tasks, register_task

HEADLINE = ("consensus_nominal_v0", "consensus_disturbed_v0", "consensus_delayed_v0")


def test_the_headline_tasks_are_the_specified_configurations():
    assert set(HEADLINE) <= set(list_tasks())
    for name in HEADLINE:
        t = get_task(name)
        cfg = t.make_config()
        assert t.headline and t.version == 0 and t.episodes >= 100
        assert (cfg.scenario, cfg.n_followers, cfg.order, cfg.agents.name) == ("paper_g2", 8, 3, "paper")
        assert (cfg.t_f, cfg.horizon, cfg.dt, cfg.initial_state, cfg.initial_range) == (
            5.0,
            6.0,
            0.05,
            "uniform",
            (-2, 2),
        )
        assert cfg.action_bound == 50.0 and math.isfinite(cfg.action_bound)
    nominal, disturbed, delayed = (get_task(n).make_config() for n in HEADLINE)
    assert (nominal.integrator, nominal.comm_delay, nominal.disturbance.name) == ("exact", 0, "none")
    assert (disturbed.integrator, disturbed.dt / disturbed.substeps, disturbed.disturbance.name) == (
        "rk4",
        1e-3,
        "paper",
    )
    assert delayed.comm_delay == 1 and delayed.disturbance.name == "none"


def test_generalization_tasks_reuse_the_disturbed_models():
    for name in ("consensus_disturbed_g1_v0", "consensus_disturbed_ring50_v0", "consensus_disturbed_ring200_v0",
                 "consensus_disturbed_tf3_v0", "consensus_mismatch_v0", "consensus_multisine_v0"):  # fmt: skip
        t = get_task(name)
        assert not t.headline and t.train_task == "consensus_disturbed_v0" and t.train_task in TASKS
    assert get_task("consensus_disturbed_ring200_v0").make_config().n_followers == 200
    assert get_task("consensus_disturbed_tf3_v0").make_config().t_f == 3.0


def test_broken_assumption_tasks():
    """The mismatch task's plant is not the policies' model (0.8 g, 1.2 f at a sampled state); the multisine
    task's disturbance is another class, bounded by 1; both integrate a state-dependent or time-varying input."""
    mis = get_task("consensus_mismatch_v0").make_config()
    assert mis.disturbance.name == "none" and mis.plant is not None and mis.integrator == "rk4"
    x = np.random.default_rng(0).normal(size=(8, 3, 4))
    f, g = mis.agents.f_g(x)
    fp, gp = mis.plant.f_g(x)
    np.testing.assert_allclose(gp, 0.8 * g, rtol=1e-15)
    np.testing.assert_allclose(fp, 1.2 * f, rtol=1e-15)
    assert get_task("consensus_mismatch_v0").as_dict()["config"]["plant"] == (
        "paper_mismatch(f_scale=1.2, g_scale=0.8, f_offset=0)"
    )
    multi = get_task("consensus_multisine_v0").make_config()
    assert multi.disturbance.name == "bounded_random" and multi.integrator == "rk4"
    rho = multi.disturbance.value(
        np.linspace(0, 6, 601)[:, None], multi.disturbance.sample(np.random.default_rng(1), 8)
    )
    assert 0.2 < np.abs(rho).max() <= 1.0


def test_the_tasks_that_break_the_planners_assumptions_hard():
    """Each is the nominal (or disturbed) task with one assumption broken, trained on itself."""
    nominal = get_task("consensus_nominal_v0").make_config()
    expected = {
        "consensus_noisy_v0": dict(measurement_noise=0.01),
        "consensus_saturated_v0": dict(action_bound=3.0),
        "consensus_outage_v0": dict(comm_dropout=0.05, comm_recovery=0.1),
    }
    for name, changed in expected.items():
        t = get_task(name)
        cfg = t.make_config()
        assert t.headline and t.version == 0
        for field in ("graph", "agents", "t_f", "dt", "horizon", "integrator", "comm_delay", "initial_range"):
            if field not in changed:
                assert getattr(cfg, field) == getattr(nominal, field) or field in ("graph", "agents"), (name, field)
        for field, value in changed.items():
            assert getattr(cfg, field) == value, (name, field)
        others = {"measurement_noise": 0.0, "comm_recovery": None, "input_hold": "v", "action_bound": 50.0}
        for field, value in others.items():
            if field not in changed:
                assert getattr(cfg, field) == value, (name, field)
    held = get_task("consensus_held_input_v0").make_config()
    assert (held.input_hold, held.dt, held.dt / held.substeps, held.disturbance.name) == ("u", 0.1, 1e-3, "paper")
    assert get_task("consensus_held_input_v0").headline


def test_a_task_is_frozen():
    t = get_task("consensus_nominal_v0")
    with pytest.raises(ValueError, match=r"frozen: \['dt'\]"):
        t.make_config(dt=0.01)
    with pytest.raises(TypeError):
        t.config["dt"] = 0.01  # read-only mapping
    with pytest.raises(ValueError, match="already registered"):
        register_task(Task("consensus_nominal_v0", "changed", dict(t.config, dt=0.01)))
    with pytest.raises(ValueError, match="version suffix"):
        Task("consensus_nominal", "no version", dict(t.config))
    with pytest.raises(ValueError, match="chosen by the policy"):
        Task("x_v0", "fixes a free key", dict(t.config, observation_fields=("e",)))
    with pytest.raises(ValueError, match="task must be one of"):
        get_task("nope_v0")


def test_free_choices_do_not_change_the_episode():
    t = get_task("consensus_disturbed_v0")
    assert set(FREE_KEYS) >= {"observation_fields", "obs_dtype", "reward", "normalize_actions"}
    a = ptc_env.rollouts(t.parallel_env(), _Zero(), [t.seed, t.seed + 1])
    b = ptc_env.rollouts(t.parallel_env(observation_fields=("e", "t"), normalize_actions=True,
                                        reward=RewardConfig(w_pre=1.0)), _Zero(), [t.seed, t.seed + 1])  # fmt: skip
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.x, y.x)
        assert metrics.summarize(x)["e_tf"] == metrics.summarize(y)["e_tf"]


def test_evaluation_seeds_and_json():
    t = get_task("consensus_delayed_v0")
    assert t.seeds() == list(range(t.seed, t.seed + t.episodes))
    d = t.as_dict()
    assert d["name"] == t.name and d["config"]["comm_delay"] == 1 and d["eps"] == [1e-2, 1e-4]
    import json

    assert json.loads(json.dumps(d)) == d


def test_every_task_has_a_validation_split_disjoint_from_its_test_split():
    for name in list_tasks():
        t = get_task(name)
        test, validation = t.seeds(), t.seeds(split="validation")
        assert test == t.seeds("test") == list(range(1_000_000, 1_000_100))  # the _v0 episodes, unchanged
        assert validation == list(range(500_000, 500_100))
        assert not set(test) & set(validation)
        assert max(validation) < 1_000_000 and min(validation) >= 100  # clear of the tuning seeds 0-99
        d = t.as_dict()
        assert (d["seed"], d["episodes"], d["validation_seed"], d["validation_episodes"]) == (
            1_000_000, 100, 500_000, 100)  # fmt: skip
    with pytest.raises(ValueError, match="split must be one of"):
        get_task("consensus_nominal_v0").seeds("train")
    with pytest.raises(ValueError, match="overlap"):
        dataclasses.replace(get_task("consensus_nominal_v0"), validation_seed=1_000_050)


class _Zero:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((obs.shape[0], 1)), state
