"""compare(): the same rows and files on one process and on two; run_episodes() equals run_policy()."""

from __future__ import annotations

import math

import numpy as np

from baselines.harness.compare import compare, parallel_map, run_episodes, run_policy

COARSE = dict(dt=1e-2, integrator="euler", comm_delay=1)


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(a.values(), b.values())
    )


def test_compare_rows_do_not_depend_on_the_workers(tmp_path):
    names = ["tbg_robust", "specified_time_mp", "tbg_linear"]  # three policies: batches of 2 and 1
    kw = dict(scenario="paper_g2", disturbances=("none", "paper"), progress=False, **COARSE)
    one = compare(names, out=tmp_path / "one", workers=1, **kw)
    two = compare(names, out=tmp_path / "two", workers=2, keep_trajectories=True, **kw)
    assert list(one.rows) == list(two.rows) == [f"{p} [{d}]" for d in ("none", "paper") for p in names]
    for key in one.rows:
        assert _same(one.rows[key], two.rows[key]), key
    assert [f.relative_to(tmp_path / "one") for f in one.files] == [f.relative_to(tmp_path / "two") for f in two.files]
    assert (tmp_path / "one" / "summary.csv").read_text() == (tmp_path / "two" / "summary.csv").read_text()
    assert not one.trajectories and set(two.trajectories) == set(two.rows)
    assert two.trajectories["tbg_robust [none]"].v.shape[0] == 600
    # the policies share a simulator; each run still equals its own single run
    for d in ("none", "paper"):
        for p in names:
            single = run_policy(p, seed=0, scenario="paper_g2", disturbance=d, **COARSE)
            for name in ("x", "e", "v", "rewards"):
                assert np.array_equal(getattr(two.trajectories[f"{p} [{d}]"], name), getattr(single, name)), (p, d)


def test_run_episodes_equals_run_policy_per_seed_and_initial_state():
    x0 = np.linspace(-1.0, 1.0, 24).reshape(8, 3)
    cfg = dict(scenario="paper_g1", horizon=1.0, disturbance="paper", **COARSE)
    trajs = run_episodes("tbg_robust", [0, 1, 1], initial_states=[None, None, x0], **cfg)
    singles = [
        run_policy("tbg_robust", seed=0, **cfg),
        run_policy("tbg_robust", seed=1, **cfg),
        run_policy("tbg_robust", seed=1, **{**cfg, "initial_state": x0}),
    ]
    for a, b in zip(trajs, singles, strict=True):
        for name in ("t", "x", "e", "v", "rho", "rewards"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(trajs[2].x[0], x0)


def test_parallel_map_returns_every_index_once():
    for workers in (1, 2):
        got = dict(parallel_map(abs, [-3, 1, -2], workers))
        assert got == {0: 3, 1: 1, 2: 2}
