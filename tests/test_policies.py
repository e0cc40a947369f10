"""Every registered scripted policy through the common interface, on several orders."""

import numpy as np
import pytest

import baselines
import ptc_env
from ptc_env import metrics


def _fresh(policy: baselines.Policy) -> None:
    """Forget the episode; a stochastic policy (``random``) also draws again from the same seed."""
    policy.reset()
    if callable(getattr(policy, "seed", None)):
        policy.seed(0)


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("name", baselines.list_policies())
def test_every_policy_runs_through_the_interface(name, order):
    if name == "tbg_continuous" and order == 1:
        pytest.skip("tbg_continuous needs user gains for n = 1 (documented)")
    env = ptc_env.parallel_env(
        scenario="path", order=order, n_followers=4, dt=1e-2, observation_fields=baselines.registry.fields_for([name])
    )
    policy = baselines.make_policy(name, env)
    obs, _ = env.reset(seed=0)
    actions = policy(obs)
    assert set(actions) == set(env.agents) and all(a.shape == (1,) for a in actions.values())
    traj = ptc_env.rollout(env, policy, seed=0)
    assert not traj.diverged and np.isfinite(traj.v).all()
    # predict() adapter: the same actions from the stacked observations
    stacked = np.stack(list(obs.values()))
    _fresh(policy)
    pred, _ = policy.predict(stacked)
    _fresh(policy)
    called = policy(obs)
    np.testing.assert_allclose(pred[:, 0], [called[a][0] for a in obs])
    if name not in ("specified_time_mp", "linear_consensus") and not baselines.POLICIES[name].reference:
        # leaderless / asymptotic / the reference policies, which are not meant to reach consensus
        assert metrics.error_at(traj)[1] < 0.5


def test_unknown_policy_and_missing_field():
    env = ptc_env.parallel_env(scenario="ring")
    with pytest.raises(ValueError, match="unknown policy"):
        baselines.make_policy("tbg_quadratic", env)
    with pytest.raises(ValueError, match="leader_relative_state"):
        baselines.make_policy("fixed_time", env)
