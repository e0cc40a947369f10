"""Size limits: work too large for memory or for its caps is refused before it allocates or simulates
anything, with a message naming the parameter to change; a large but allowed evaluation prints its estimate."""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env


def test_a_record_too_large_fails_early_with_its_size():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3, dt=1e-4, t_f=4e3)  # 4.8e7 steps: a 9 GiB record
    with pytest.raises(ValueError, match=r"needs \d+\.\d GiB"):
        ptc_env.rollout(env, lambda obs: {a: np.zeros(1) for a in obs}, seed=0)


def _refused_fast(call, match):
    """``call()`` raises LimitError matching ``match`` before it allocates or simulates anything."""
    import time

    from baselines.limits import LimitError

    t0 = time.perf_counter()
    with pytest.raises(LimitError, match=match) as exc:
        call()
    assert time.perf_counter() - t0 < 2.0 and isinstance(exc.value, ValueError)
    return str(exc.value)


def test_an_evaluation_past_the_episode_cap_is_refused_naming_episodes():
    from baselines.harness.evaluate import estimate, evaluate
    from baselines.limits import MAX_EPISODES

    msg = _refused_fast(
        lambda: evaluate(
            ["zero", "tbg_linear"], scenario="ring", episodes=MAX_EPISODES // 2 + 1, dt=0.1, progress=False
        ),
        r"^episodes: at most 100000 episode rows per evaluation",
    )
    assert "50001 x 2 policies x 1 scenarios x 1 disturbances = 100002" in msg
    size = estimate(["ring"], ["none"], 2, MAX_EPISODES // 2, {"dt": 0.1})  # at the cap: estimated, not refused
    cfg = ptc_env.make_config("ring", dt=0.1)
    assert size.episodes == MAX_EPISODES and size.control_steps == MAX_EPISODES * cfg.max_steps
    assert size.approx_bytes > MAX_EPISODES * 2_000


def test_a_training_batch_past_the_memory_cap_is_refused_naming_n_envs():
    pytest.importorskip("stable_baselines3")
    from baselines.rl.train import train

    msg = _refused_fast(lambda: train("ppo", scenario="ring", n_envs=10**6, timesteps=10**6, out="unused", verbose=0),
                        r"^n_envs: 1000000 environments x \d+ followers = \d+ slots hold about [\d.]+ GB")  # fmt: skip
    assert "at most 4 GB at once; lower n_envs, or n_steps" in msg


def test_a_comparison_of_too_long_episodes_is_refused_before_it_runs():
    from baselines.harness.compare import compare

    _refused_fast(
        lambda: compare(["tbg_linear"], scenario="ring", dt=1e-7, progress=False, figures=False),
        r"^the episode length \(dt, t_f, horizon\): 1 policies x 2 disturbances of 60000000 steps",
    )


def test_a_benchmark_past_the_episode_cap_is_refused_before_its_seed_list():
    import dataclasses

    from baselines.harness.benchmark import run_benchmark
    from ptc_env.tasks import get_task

    big = dataclasses.replace(get_task("consensus_nominal_v0"), episodes=200_000)
    _refused_fast(
        lambda: run_benchmark(big, ["zero"], progress=False), r"^task consensus_nominal_v0: episodes \(test\)"
    )


def test_a_sweep_batch_is_fitted_to_memory_and_an_explicit_one_past_it_refused():
    from baselines import limits
    from baselines.harness import sweep as sw

    _refused_fast(lambda: sw.run_config({"policy": "tbg_linear", "env": {"dt": 1e-5}, "max_batch": 16, "seeds": [0]}),
                  r"^max_batch: at most 9 episodes at once")  # fmt: skip
    _refused_fast(lambda: sw.run_config({"policy": "tbg_linear", "env": {"dt": 1e-6}, "seeds": [0]}),
                  r"^env\.dt / env\.horizon: one episode records about 4\.0 GB")  # fmt: skip
    one = limits.trajectory_bytes(60_000, 8, 3)
    assert limits.fit_batch(one, None, "max_batch", "dt") == limits.BATCH_BYTES // one < 16  # the default shrinks
    assert limits.fit_batch(limits.trajectory_bytes(10, 3, 1), None, "max_batch", "dt") == 16


def test_a_large_evaluation_prints_its_estimate_first(monkeypatch, capsys):
    from baselines import limits
    from baselines.harness.evaluate import evaluate

    monkeypatch.setattr(limits, "LARGE_EPISODES", 2)
    evaluate(["zero"], scenario="ring", episodes=3, dt=0.1, progress=False)
    err = capsys.readouterr().err
    assert "evaluate: a large evaluation: 3 episodes, 180 control steps, about 1 MB of rows and trajectories" in err
