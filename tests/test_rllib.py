"""RLlib: multi-agent PPO with one shared policy, the env from a plain config dict through Ray's registry,
seeded creation, and render() through RLlib's wrapper. Skipped without ray[rllib] (its own CI step).

The tiny task of tests/test_rl.py (a ring of 3 single integrators, 12 steps per episode); the test asserts
the return at least 40% better than untrained (the measured returns: docs/measurements.md, "The learning
tests").
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import load_script

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from ray.rllib.env.env_context import EnvContext  # noqa: E402

import ptc_env  # noqa: E402
from baselines.rl.rllib import (  # noqa: E402
    ENV_NAME,
    SHARED_POLICY,
    RLlibPolicy,
    default_env_config,
    evaluate,
    make_env,
    ppo_config,
    register,
    shared_policy_mapping,
)

# The examples' quick task, so that the test exercises what the example runs.
example = load_script("examples/rllib_ppo.py")
TINY = example.QUICK_ENV


@pytest.fixture(scope="module")
def trained(local_ray):
    algo = ppo_config(TINY, seed=0, episodes_per_batch=16, hidden=(32, 32), lr=1e-3).build_algo()
    before = evaluate(algo)
    results = [algo.train() for _ in range(2)]
    after = evaluate(algo)
    yield algo, before, after, results
    algo.stop()


def test_two_iterations_of_shared_ppo_improve_the_deterministic_return(trained):
    algo, before, after, results = trained
    assert before["episodes"] == after["episodes"] == 16
    assert before["mean_return"] < -30.0  # measured -41.2 untrained
    assert after["mean_return"] > 0.6 * before["mean_return"]  # measured -6.5 to -8.4
    assert after["median_e_tf"] < before["median_e_tf"]
    sampled = [r["env_runners"]["num_env_steps_sampled"] for r in results]
    assert sampled == [16 * 12, 16 * 12]  # 16 whole episodes of 12 steps per iteration
    assert all(np.isfinite(r["env_runners"]["episode_return_mean"]) for r in results)


def test_one_module_is_shared_by_every_follower(trained):
    algo, *_, results = trained
    assert set(algo.config.policies) == {SHARED_POLICY}
    assert {shared_policy_mapping(a, None) for a in ptc_env.parallel_env(**TINY).possible_agents} == {SHARED_POLICY}
    trained_modules = {k for k in results[-1]["learners"] if not k.startswith("__")}
    assert trained_modules == {SHARED_POLICY}
    # The shared network acts row by row: a follower's action depends on its own observation only.
    env = ptc_env.parallel_env(**TINY)
    policy = RLlibPolicy.from_algorithm(algo, env)
    obs, _ = env.reset(seed=3)
    rows = np.stack([obs[a] for a in env.possible_agents])
    together = policy.act(rows)
    alone = np.array([policy.act(rows[i : i + 1])[0] for i in range(len(rows))])
    np.testing.assert_allclose(together, alone, rtol=1e-6, atol=1e-6)
    assert np.all(np.abs(together) <= env.config.action_bound)


def test_independent_policies_get_one_module_each(local_ray):
    config = ppo_config(TINY, parameter_sharing=False)
    agents = ptc_env.parallel_env(**TINY).possible_agents
    assert set(config.policies) == set(agents)
    assert [config.policy_mapping_fn(a, None) for a in agents] == agents


def test_env_from_a_plain_config_dict_through_the_registry(local_ray):
    from ray.tune.registry import ENV_CREATOR, _global_registry

    assert register() == ENV_NAME
    creator = _global_registry.get(ENV_CREATOR, ENV_NAME)
    plain = {
        **TINY,
        "disturbance": {"name": "constant", "c": 0.25},
        "reward": {"w_pre": 1.0, "w_post": 5.0, "w_effort": 0.0, "divergence_penalty": 100.0},
    }
    env = creator(EnvContext(json.loads(json.dumps(plain)), worker_index=0))  # survives JSON: plain values only
    cfg = env.par_env.config
    assert (cfg.n_followers, cfg.order, cfg.disturbance.name, cfg.disturbance.c) == (3, 1, "constant", 0.25)
    assert cfg.reward.w_pre == 1.0 and cfg.reward.w_post == 5.0
    assert env.agents == env.possible_agents == ["follower_0", "follower_1", "follower_2"]
    space = env.observation_space["follower_0"]
    assert space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert obs["follower_0"].dtype == np.float32 and space.contains(obs["follower_0"])
    with pytest.raises(ValueError, match="dtt"):
        make_env({**TINY, "dtt": 0.1})
    with pytest.raises(ValueError, match="seed"):
        make_env({**TINY, "seed": -1})
    with pytest.raises(ValueError, match="normalize_actions"):
        ppo_config({**TINY, "normalize_actions": False})
    assert default_env_config()["obs_dtype"] == "float32" and default_env_config()["normalize_actions"] is True


def test_a_benchmark_task_by_name_with_only_its_free_keys():
    from ptc_env.tasks import get_task

    task = get_task("consensus_nominal_v0")
    plain = default_env_config(task=task.name, seed=0)
    assert plain == {"task": task.name, "normalize_actions": True, "obs_dtype": "float32", "seed": 0}
    cfg = make_env(plain).par_env.config
    frozen = task.make_config()
    assert (cfg.dt, cfg.comm_delay, cfg.action_bound, cfg.t_f) == (frozen.dt, frozen.comm_delay, 50.0, frozen.t_f)
    assert cfg.normalize_actions and cfg.obs_dtype == "float32"
    with pytest.raises(ValueError, match=r"frozen: \['dt'\]"):
        make_env({"task": task.name, "dt": 0.1})
    with pytest.raises(ValueError, match="not both"):
        default_env_config("ring", task=task.name)
    assert ppo_config(plain).env_config["task"] == task.name  # passes the normalized, finite-bound check


def _episode(env, actions: float) -> list[np.ndarray]:
    obs, _ = env.reset()  # unseeded: continues the generator seeded at creation
    out = [np.stack(list(obs.values()))]
    for _ in range(5):
        obs, *_ = env.step({a: np.array([actions]) for a in env.agents})
        out.append(np.stack(list(obs.values())))
    return out


def test_seeded_creation_is_reproducible_and_differs_per_worker():
    seeded = {**TINY, "seed": 7}
    a, b = make_env(EnvContext(seeded, worker_index=1)), make_env(EnvContext(seeded, worker_index=1))
    for x, y in zip(_episode(a, 0.3), _episode(b, 0.3)):
        np.testing.assert_array_equal(x, y)
    first = _episode(make_env(EnvContext(seeded, worker_index=1)), 0.0)[0]
    assert not np.array_equal(first, _episode(make_env(EnvContext(seeded, worker_index=2)), 0.0)[0])
    assert not np.array_equal(first, _episode(make_env(TINY), 0.0)[0])  # unseeded: entropy from the OS
    # RLlib's own seeding (reset(seed=...)) replays the episode whatever the creation seed was.
    c = make_env(EnvContext({**TINY, "seed": 99}, worker_index=0))
    first = a.reset(seed=5)[0]
    np.testing.assert_array_equal(np.stack(list(first.values())), np.stack(list(c.reset(seed=5)[0].values())))


def test_render_through_the_rllib_wrapper():
    pytest.importorskip("matplotlib")
    env = make_env({**TINY, "render_mode": "rgb_array"})
    assert env.render_mode == "rgb_array"
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: np.array([0.1]) for a in env.agents})
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0  # a drawn figure, not the blank frame of an env without history
    with pytest.warns(UserWarning, match="render_mode"):
        assert make_env(TINY).render() is None  # no render_mode: a warning, no frame
