"""Faults found by fuzzing the env, each pinned by a regression test."""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env
from ptc_env.batch_env import BatchEnv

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
        pytest.param(10**400, "follower_1", id="int-beyond-float"),  # OverflowError before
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


@pytest.mark.parametrize(
    "fn,match",
    [
        (lambda e, v, t, t_f: 0.0, "shape"),
        (lambda e, v, t, t_f: np.zeros(3), "shape"),
        (lambda e, v, t, t_f: 1 / 0, "failed"),
    ],
)
def test_reward_function_is_probed_at_construction(fn, match):
    from ptc_env.reward import RewardConfig

    with pytest.raises(ValueError, match=f"reward.fn.*{match}"):
        ptc_env.parallel_env(scenario="ring", n_followers=3, reward=RewardConfig(fn=fn))


def test_a_record_too_large_fails_early_with_its_size():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3, dt=1e-4, t_f=4e3)  # 4.8e7 steps: a 9 GiB record
    with pytest.raises(ValueError, match=r"needs \d+\.\d GiB"):
        ptc_env.rollout(env, lambda obs: {a: np.zeros(1) for a in obs}, seed=0)


@pytest.mark.parametrize("bound,value", [(5.0, 1e308), (1e308, 2.0), (1.7e308, -1.5)])
def test_normalized_actions_whose_scaling_overflows_are_clipped(bound, value):
    """With normalize_actions a finite action beyond max / action_bound was scaled to inf and rejected as
    non-finite; it is clipped at the bound and counted like any out-of-box action."""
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
    """Initial states whose consensus error overflows (float64, or the float32 cast) gave inf observations at
    reset; they are saturated as a diverging step's are, and the first step ends the episode as diverged."""
    env = ptc_env.parallel_env(scenario="ring", n_followers=3, order=2, dt=1e-2, **kw)
    obs, _ = env.reset(seed=0)
    assert all(np.isfinite(o).all() for o in obs.values())
    obs, rew, term, trunc, infos = _step_all(env, 0.0)
    assert all(term.values()) and all(i["diverged"] for i in infos.values())
    assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(list(rew.values())))


# ------------------------------------------------------------------ limits with estimates (baselines.limits)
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


def test_the_command_line_names_the_flag_of_a_cap(tmp_path, capsys):
    from baselines.cli import main

    assert main(["evaluate", "--policy", "zero", "--episodes", "200000", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --episodes: at most 100000 episode rows" in err[0], err
    assert main(["train", "--scenario", "ring", "--timesteps", "1e11", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --timesteps: at most 10000000000 slot-steps per run" in err[0], err
    assert not (tmp_path / "e").exists() and not (tmp_path / "t").exists()  # refused before anything is written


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
