"""Divergence: a state, action or observation that overflows ends the episode as diverged with finite
observations and rewards, and the next episode starts as in a fresh env."""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env

# The overflow that makes a state diverge warns once where it happens; these tests provoke it on purpose.
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")


def _step_all(env, value):
    return env.step({a: np.array([value]) for a in env.agents})


@pytest.mark.parametrize("n_followers", [10, 40])
def test_huge_finite_actions_diverge_whatever_the_batch_size(n_followers):
    env = ptc_env.parallel_env(scenario="ring", n_followers=n_followers, dt=1e-2)
    env.reset(seed=0)
    for _ in range(3):
        obs, rew, term, trunc, infos = _step_all(env, 1e308)
        if any(term.values()):
            break
    assert all(term.values()) and all(i["diverged"] for i in infos.values())
    assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(list(rew.values())))


@pytest.mark.parametrize("n_followers", [10, 300])  # dense and sparse loop solve
def test_instantaneous_loop_diverges_on_a_huge_action(n_followers):
    env = ptc_env.parallel_env(scenario="ring", n_followers=n_followers, dt=1e-2, comm_delay=0)
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.agents}
    actions["follower_0"] = np.array([1e308])
    for _ in range(3):
        obs, rew, term, trunc, infos = env.step(actions)
        if any(term.values()):
            break
        actions = {a: np.zeros(1) for a in env.agents}
        actions["follower_0"] = np.array([1e308])
    assert all(term.values())
    assert all(np.isfinite(o).all() for o in obs.values())


@pytest.mark.parametrize("obs_dtype", ["float64", "float32"])
def test_non_finite_observations_or_rewards_are_flagged(obs_dtype):
    """A state within the bound whose observation overflows (float32) or whose inputs overflow ends the
    episode as diverged, with finite observations and rewards."""
    env = ptc_env.parallel_env(scenario="ring", n_followers=4, order=2, dt=1.0, t_f=10.0, obs_dtype=obs_dtype)
    env.reset(seed=0)
    obs, rew, term, trunc, infos = _step_all(env, 1e300 if obs_dtype == "float64" else 1e39)
    assert all(term.values()) and all(i["diverged"] for i in infos.values())
    assert all(np.isfinite(o).all() for o in obs.values())
    assert all(np.isfinite(r) for r in rew.values())


@pytest.mark.parametrize("bound,value", [(5.0, 1e308), (1e308, 2.0), (1.7e308, -1.5)])
def test_normalized_actions_whose_scaling_overflows_are_clipped(bound, value):
    """With normalize_actions a finite action beyond max / action_bound would scale to inf; it is clipped at the
    bound and counted like any out-of-box action, not rejected as non-finite."""
    env = ptc_env.parallel_env(
        scenario="ring", n_followers=3, order=2, dt=1e-2, normalize_actions=True, action_bound=bound
    )
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.agents}
    actions["follower_0"] = np.array([value])
    obs, rew, term, trunc, infos = env.step(actions)
    assert [i["n_clipped"] for i in infos.values()] == [1, 0, 0]
    assert env.sim.v[0, 0] == np.copysign(bound, value)
    assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(list(rew.values())))
    env.reset(seed=0)
    for bad in (np.inf, np.nan):  # a non-finite one is still rejected, by name, and only it
        actions = {"follower_0": np.array([bad]), "follower_1": np.array([value]), "follower_2": np.array([-np.inf])}
        with pytest.raises(ValueError, match="follower_0") as exc:
            env.step(actions)
        assert "follower_1" not in str(exc.value) and "follower_2" in str(exc.value)


@pytest.mark.parametrize(
    "kw",
    [
        dict(initial_state=(np.arange(6).reshape(3, 2) % 2) * 1.7e308),  # e = -(L + M) x overflows
        dict(leader_state=[1.7e308, 1.7e308], initial_state=np.full((3, 2), -1e300)),
        dict(initial_range=(-8e307, 8e307)),
        dict(initial_state=np.full((3, 2), 1e39), obs_dtype="float32", divergence_bound=1e150),
    ],
)
def test_reset_observations_are_finite(kw):
    """Initial states whose consensus error overflows (float64, or the float32 cast) give finite observations at
    reset, saturated as a diverging step's are, and the first step ends the episode as diverged."""
    env = ptc_env.parallel_env(scenario="ring", n_followers=3, order=2, dt=1e-2, **kw)
    obs, _ = env.reset(seed=0)
    assert all(np.isfinite(o).all() for o in obs.values())
    obs, rew, term, trunc, infos = _step_all(env, 0.0)
    assert all(term.values()) and all(i["diverged"] for i in infos.values())
    assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(list(rew.values())))


def test_reset_after_divergence_equals_a_fresh_env():
    kw = dict(scenario="ring", n_followers=4, order=2, dt=1e-2, comm_delay=2)
    env = ptc_env.parallel_env(**kw)
    env.reset(seed=1)
    while env.agents:
        _, _, term, _, _ = _step_all(env, 1e300)
    assert all(term.values())
    fresh = ptc_env.parallel_env(**kw)
    o1, _ = env.reset(seed=3)
    o2, _ = fresh.reset(seed=3)
    rng = np.random.default_rng(2)
    for _ in range(30):
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
        actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        o1, *_ = env.step(actions)
        o2, *_ = fresh.step(actions)
    np.testing.assert_array_equal(env.state(), fresh.state())
