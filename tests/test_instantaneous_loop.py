"""Instantaneous communication (comm_delay=0): the loop solved within a step is independent of the batch size."""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env
from ptc_env.batch_env import BatchEnv


@pytest.mark.parametrize("scenario", ["ring", "paper_g1"])
def test_instantaneous_loop_is_batch_size_independent(scenario):
    """comm_delay=0 on graphs with cycles: one environment equals environment 0 of three, bit for bit."""
    cfg = ptc_env.make_config(scenario, dt=1e-2, comm_delay=0)
    one, three = BatchEnv(cfg, 1), BatchEnv(cfg, 3)
    one.reset(seeds=[5])
    three.reset(seeds=[5, 6, 7])
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, (3, cfg.n_followers))
        o1, r1, *_ = one.step(a[:1])
        o3, r3, *_ = three.step(a)
        np.testing.assert_array_equal(o1[0], o3[0])
        np.testing.assert_array_equal(r1[0], r3[0])
