"""Arguments of step() and reset(): a bad action, action container or seed is a ValueError naming it, an
unknown reset option a warning naming it."""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env


@pytest.mark.parametrize(
    "value,match",
    [
        (0.5, None),  # a scalar is one value: accepted
        (np.array([[0.5]]), None),  # so is (1, 1)
        (np.zeros(2), "follower_1"),
        ("0.1", "follower_1"),
        (np.array([True]), "follower_1"),
        (np.bool_(True), "follower_1"),
        (np.array([1 + 1j]), "follower_1"),
        (np.array(["2020-01-01"], dtype="datetime64[D]"), "follower_1"),
        (np.array([np.nan]), "follower_1"),
        (None, "follower_1"),
        pytest.param(10**400, "follower_1", id="int-beyond-float"),  # a ValueError, no OverflowError
        pytest.param(-(10**400), "follower_1", id="negative-int-beyond-float"),
    ],
)
def test_one_bad_action_names_its_agent_only(value, match):
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.agents}
    actions["follower_1"] = value
    if match is None:
        env.step(actions)
        return
    with pytest.raises(ValueError, match=match) as exc:
        env.step(actions)
    assert "follower_0" not in str(exc.value) and "follower_2" not in str(exc.value)


def test_action_containers_are_checked():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="dict"):
        env.step(np.zeros((3, 1)))
    actions = {a: np.zeros(1) for a in env.agents}
    with pytest.raises(ValueError, match="unknown or finished agent.*follower_9"):
        env.step({**actions, "follower_9": np.zeros(1)})
    with pytest.raises(ValueError, match="missing 'follower_2'"):
        env.step({a: np.zeros(1) for a in env.agents[:2]})


@pytest.mark.parametrize("seed", [-1, 1.5, "abc", True])
def test_bad_seed_names_seed(seed):
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=seed)


def test_unknown_reset_options_warn():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    with pytest.warns(UserWarning, match="initial_stat"):
        env.reset(seed=0, options={"initial_stat": np.zeros((3, 2))})
