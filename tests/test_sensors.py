"""Measurement noise (``measurement_noise``): its law, which channels carry it, that the physics never sees it,
seeding, batching, copies and the validation of the field."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import ptc_env
from ptc_env import sensors
from ptc_env.batch_env import BatchEnv
from ptc_env.config import make_config

SIGMA = 0.02


def _cfg(**kw):
    base = dict(dt=0.05, integrator="exact", comm_delay=0, t_f=5.0, horizon=6.0, initial_state="uniform")
    return make_config("paper_g2", **{**base, **kw})


def _run(cfg, seeds, steps=60, action_seed=1):
    """Observations, true errors and states of a BatchEnv under fixed random actions."""
    env = BatchEnv(cfg, len(seeds))
    actions = np.random.default_rng(action_seed).uniform(-0.5, 0.5, (steps, len(seeds), cfg.n_followers))
    obs = [env.reset(seeds=list(seeds))]
    e, x = [env.sim.e.copy()], [env.sim.x.copy()]
    for a in actions:
        o, *_ = env.step(a)
        obs.append(o)
        e.append(env.sim.e.copy())
        x.append(env.sim.x.copy())
    return env, np.stack(obs), np.stack(e), np.stack(x)


def test_the_noise_is_gaussian_with_the_configured_deviation_on_every_component():
    env, obs, e, _ = _run(_cfg(measurement_noise=SIGMA), seeds=range(20), steps=100)
    noise = obs[..., env.layout["e"]] - e  # (steps, B, N, n)
    n = noise.size
    assert abs(noise.mean()) < 4 * SIGMA / np.sqrt(n)
    assert abs(noise.std() / SIGMA - 1.0) < 4 / np.sqrt(2 * n)
    for c in range(3):  # every component of the chain
        assert abs(noise[..., c].std() / SIGMA - 1.0) < 4 / np.sqrt(2 * n / 3)
    # independent over samples: the lag-one correlation is that of white noise
    flat = noise.reshape(noise.shape[0], -1)
    lag1 = np.mean(flat[1:] * flat[:-1]) / SIGMA**2
    assert abs(lag1) < 4 / np.sqrt(flat[1:].size)


def test_e0_is_the_first_reading_and_stays_fixed():
    env, obs, e, _ = _run(_cfg(measurement_noise=SIGMA), seeds=[3, 4])
    e_sl, e0_sl = env.layout["e"], env.layout["e0"]
    np.testing.assert_array_equal(obs[0][..., e0_sl], obs[0][..., e_sl])
    for k in range(1, obs.shape[0]):
        np.testing.assert_array_equal(obs[k][..., e0_sl], obs[0][..., e0_sl])
    assert not np.array_equal(obs[0][..., e0_sl], env.sim.e0)


def test_the_physics_reward_and_clock_never_see_the_noise():
    """Open-loop actions: the states are those of the noise-free env bit for bit; only the measured fields move."""
    env_n, obs_n, e_n, x_n = _run(_cfg(measurement_noise=SIGMA), seeds=[7, 8])
    env_0, obs_0, e_0, x_0 = _run(_cfg(), seeds=[7, 8])
    np.testing.assert_array_equal(x_n, x_0)
    np.testing.assert_array_equal(e_n, e_0)
    for name in ("t", "tau", "neighbour_input", "leader_feedforward", "beta"):
        sl = env_n.layout[name]
        np.testing.assert_array_equal(obs_n[..., sl], obs_0[..., sl], err_msg=name)


@pytest.mark.parametrize("delay,noisy", [(0, False), (1, True), (2, True)])
def test_the_received_neighbour_inputs_are_a_measured_channel_through_a_buffer(delay, noisy):
    env_n, obs_n, *_ = _run(_cfg(measurement_noise=SIGMA, comm_delay=delay), seeds=[1, 2])
    env_0, obs_0, *_ = _run(_cfg(comm_delay=delay), seeds=[1, 2])
    sl = env_n.layout["neighbour_input"]
    diff = obs_n[..., sl] - obs_0[..., sl]
    if noisy:
        assert abs(diff.std() / SIGMA - 1.0) < 0.1
    else:
        np.testing.assert_array_equal(diff, 0.0)


def test_zero_noise_is_the_env_without_noise():
    env, obs, *_ = _run(_cfg(measurement_noise=0.0), seeds=[5])
    assert env.noise is None
    _, ref, *_ = _run(_cfg(), seeds=[5])
    np.testing.assert_array_equal(obs, ref)


def test_seeded_episodes_repeat_and_seeds_differ():
    cfg = _cfg(measurement_noise=SIGMA)
    _, a, *_ = _run(cfg, seeds=[11])
    _, b, *_ = _run(cfg, seeds=[11])
    _, c, *_ = _run(cfg, seeds=[12])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[1:, ..., :3], c[1:, ..., :3])


def test_a_batch_equals_separate_envs_through_partial_resets_and_block_refills(monkeypatch):
    """B = 3 together equals three alone, environment 1 reseeded mid-episode, with the default block and with
    blocks of 5 samples (the draws go on from each environment's own generator across a refill)."""
    cfg = _cfg(measurement_noise=SIGMA)
    actions = np.random.default_rng(2).uniform(-0.5, 0.5, (30, 3, 8))

    def batched():
        env = BatchEnv(cfg, 3)
        out = [env.reset(seeds=[5, 6, 7])]
        for k, a in enumerate(actions):
            out.append(env.step(a)[0])
            if k == 12:
                out.append(env.reset([1], seeds=[99]))
        return np.concatenate(out)

    def separate():
        envs = [BatchEnv(cfg, 1) for _ in range(3)]
        out = [np.concatenate([env.reset(seeds=[s]) for env, s in zip(envs, [5, 6, 7], strict=True)])]
        for k, a in enumerate(actions):
            out.append(np.concatenate([env.step(a[b : b + 1])[0] for b, env in enumerate(envs)]))
            if k == 12:
                envs[1].reset(seeds=[99])
                out.append(np.concatenate([env.observe() for env in envs]))
        return np.concatenate(out)

    ref = separate()
    np.testing.assert_array_equal(batched(), ref)
    monkeypatch.setattr(sensors, "_BLOCK_NUMBERS", 5 * 3 * 8 * 3)
    assert BatchEnv(cfg, 3).noise._block.shape[0] == 5
    np.testing.assert_array_equal(batched(), ref)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copy_mid_episode_reads_the_same_noise(how):
    env = ptc_env.parallel_env(config=_cfg(measurement_noise=SIGMA))
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        env.step({a: rng.uniform(-0.5, 0.5, 1) for a in env.agents})
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    for _ in range(40):
        act = {a: rng.uniform(-0.5, 0.5, 1) for a in env.agents}
        o1, *_ = env.step(act)
        o2, *_ = twin.step(act)
        for agent in o1:
            np.testing.assert_array_equal(o1[agent], o2[agent])


def test_noise_breaks_the_deadbeat_end_game_and_not_the_asymptotic_protocol():
    """The reason for the noisy task: at sigma = 0.01 the sampled plan's end-game gains turn the noise into
    inputs beyond the actuator bound (its error at t_f is far above the 0.01 tolerance) while linear consensus
    stays near it."""
    from baselines import make_policy

    env = ptc_env.parallel_env(config=_cfg(measurement_noise=0.01, action_bound=50.0))
    finals = {}
    for name in ("tbg_sampled", "linear_consensus"):
        trajs = ptc_env.rollouts(env, make_policy(name, env), seeds=range(500_000, 500_006))
        finals[name] = np.median([np.linalg.norm(t.e[-1]) / np.linalg.norm(t.e[0]) for t in trajs])
    assert finals["tbg_sampled"] > 0.03
    assert finals["linear_consensus"] < 0.015


@pytest.mark.parametrize("bad", [-1e-3, float("nan"), float("inf"), 2e6, "0.1", True, None])
def test_bad_noise_is_rejected_with_its_name_and_range(bad):
    with pytest.raises((ValueError, TypeError), match="measurement_noise"):
        _cfg(measurement_noise=bad)
