"""TorchRL: ptc-env through ``PettingZooWrapper`` passes ``check_env_specs``, and two PPO updates of
examples/torchrl_ppo.py (shared-parameter MultiAgentMLPs, float32 throughout) improve the deterministic
return. Skipped without torchrl (its own CI step).

The tiny task of tests/test_rl.py (a ring of 3 single integrators, 12 steps per episode). Measured (seed 0):
the deterministic return on 16 fixed episodes goes from -76.8 untrained to -12.5 after 2 updates; the test
asserts it is at least 40% better.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_script

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")

example = load_script("examples/torchrl_ppo.py")


def test_the_wrapped_env_passes_torchrl_spec_checks():
    env = example.make_env(example.QUICK_ENV, seed=0)
    check_env_specs(env)
    spec = env.observation_spec[example.GROUP, "observation"]
    assert spec.dtype == torch.float32 and spec.shape == (3, 7)  # 3 followers, one float32 row each
    assert env.group_map == {example.GROUP: ["follower_0", "follower_1", "follower_2"]}
    td = env.rollout(12, break_when_any_done=True)  # random actions, one whole episode
    assert td.batch_size == (12,) and bool(td["next", "done"][-1])


def test_the_same_seed_replays_the_same_episode():
    a, b = example.make_env(example.QUICK_ENV, seed=4), example.make_env(example.QUICK_ENV, seed=4)
    obs_a = a.reset()[example.GROUP, "observation"]
    np.testing.assert_array_equal(obs_a.numpy(), b.reset()[example.GROUP, "observation"].numpy())


def test_two_ppo_updates_improve_the_deterministic_return():
    torch.set_num_threads(1)
    res = example.train(example.QUICK_ENV, iterations=2, seed=0, hidden=32, log=False)
    assert [r["iteration"] for r in res["rows"]] == [1, 2]
    assert all(np.isfinite(r["loss"]) and np.isfinite(r["episode_return_mean"]) for r in res["rows"])
    assert res["before"] < -30.0  # measured -76.8 untrained
    assert res["after"] > 0.6 * res["before"]  # measured -12.5
    params = list(res["actor"].parameters())
    assert all(p.dtype == torch.float32 for p in params)
