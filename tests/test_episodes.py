"""The episode engine: batched rollouts equal serial ones, and copies of envs and policies continue exactly."""

from __future__ import annotations

import copy
import pickle

import cloudpickle
import numpy as np
import pytest

import ptc_env
from baselines import make_policy
from ptc_env import metrics

ARRAYS = ("t", "x", "x_leader", "e", "v", "rho", "rewards")


def assert_same(a: ptc_env.Trajectory, b: ptc_env.Trajectory) -> None:
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.diverged == b.diverged


CASES = [
    ("tbg_linear", dict(scenario="paper_g2", dt=2e-2)),
    ("tbg_continuous", dict(scenario="paper_g2", dt=1e-2, comm_delay=0, disturbance="paper")),
    ("tbg_sampled", dict(scenario="paper_g1", dt=5e-2, integrator="exact", comm_delay=0)),
    ("tbg_robust", dict(scenario="ring", dt=1e-2, comm_delay=2, disturbance="sinusoid")),
    ("specified_time_mp", dict(scenario="paper_g2", dt=1e-2)),
    ("fixed_time", dict(scenario="star", dt=1e-2, integrator="rk4", disturbance="bounded_random")),
]


def _env(name, cfg):
    from baselines.registry import fields_for

    return ptc_env.parallel_env(**cfg, observation_fields=fields_for([name]))


@pytest.mark.parametrize("name,cfg", CASES, ids=[c[0] for c in CASES])
def test_rollouts_equal_serial_rollouts_bit_for_bit(name, cfg):
    env = _env(name, cfg)
    policy = make_policy(name, env)
    seeds = [3, 0, 11, 7]
    batched = ptc_env.rollouts(env, policy, seeds)
    for s, traj in zip(seeds, batched, strict=True):
        assert_same(traj, ptc_env.rollout(env, policy, seed=s))


@pytest.mark.parametrize(
    "cfg",
    [
        dict(scenario="paper_g2", dt=2e-2, disturbance="paper"),
        # a moving leader and no disturbance: the records the array path fills without a copy per step
        dict(scenario="paper_g2", dt=2e-2, leader_input=lambda t: 0.5 * np.ones_like(t)),
    ],
    ids=["disturbed", "moving_leader"],
)
def test_array_path_equals_the_dict_api(cfg):
    """rollout() without a render_mode skips the dicts; with one it steps env.step: the same numbers."""
    policy = make_policy("tbg_continuous", ptc_env.parallel_env(**cfg))
    fast = ptc_env.rollout(ptc_env.parallel_env(**cfg), policy, seed=5)
    env = ptc_env.parallel_env(**cfg, render_mode="rgb_array")
    slow = ptc_env.rollout(env, policy, seed=5)
    assert_same(fast, slow)
    dict_only = ptc_env.rollout(ptc_env.parallel_env(**cfg), lambda obs: policy(obs), seed=5)
    assert_same(fast, dict_only)
    assert np.ptp(fast.x_leader[:, 0]) > 0.1 if "leader_input" in cfg else np.ptp(fast.rho) > 0.1


def test_rollouts_options_per_seed_and_reduce():
    env = ptc_env.parallel_env(scenario="ring", dt=1e-2)
    policy = make_policy("tbg_linear", env)
    x0 = np.full((10, 2), 0.5)
    trajs = ptc_env.rollouts(env, policy, [1, 2], options=[None, {"initial_state": x0}])
    np.testing.assert_array_equal(trajs[1].x[0], x0)
    assert_same(trajs[0], ptc_env.rollout(env, policy, seed=1))
    assert_same(trajs[1], ptc_env.rollout(env, policy, seed=2, options={"initial_state": x0}))
    rows = ptc_env.rollouts(env, policy, [1, 2, 3], reduce=metrics.summarize, max_batch=2)
    assert rows[0] == metrics.summarize(trajs[0])
    assert len(rows) == 3
    with pytest.raises(ValueError, match="options"):
        ptc_env.rollouts(env, policy, [1, 2], options=[None])


class _PositiveFeedback:
    """v_i = 100 e_i1: unstable unless the error is exactly zero."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return 100.0 * np.asarray(observation)[:, :1], state


def test_a_diverging_episode_ends_alone():
    """One environment of the batch diverges; the other runs to the horizon, unchanged."""
    env = ptc_env.parallel_env(scenario="ring", n_followers=4, order=2, dt=1e-2, divergence_bound=50.0)
    opts = [{"initial_state": np.full((4, 2), 0.5)}, {"initial_state": np.tile([-1.0, 0.0], (4, 1))}]  # e = 0
    trajs = ptc_env.rollouts(env, _PositiveFeedback(), [0, 1], options=opts)
    serial = [ptc_env.rollout(env, _PositiveFeedback(), seed=s, options=o) for s, o in zip((0, 1), opts)]
    assert trajs[0].diverged and not trajs[1].diverged
    assert trajs[0].n_steps < trajs[1].n_steps == env.config.max_steps
    for a, b in zip(trajs, serial, strict=True):
        assert_same(a, b)
    assert np.all(np.isfinite(trajs[0].rewards))


# --------------------------------------------------------------------------------------------- copies
COPIERS = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda o: pickle.loads(pickle.dumps(o)),
    "cloudpickle": lambda o: cloudpickle.loads(cloudpickle.dumps(o)),
}


@pytest.mark.parametrize("how", list(COPIERS))
@pytest.mark.parametrize(
    "cfg",
    [
        dict(scenario="paper_g2", dt=1e-3),
        dict(scenario="ring", dt=1e-2, comm_delay=0, disturbance="paper"),
        dict(scenario="path", dt=1e-2, comm_delay=3, integrator="rk4", disturbance="bounded_random"),
        dict(scenario="ring", n_followers=300, dt=1e-2, comm_delay=0),  # sparse coupling, sparse LU
    ],
    ids=["paper_g2", "ring-delay0", "path-delay3", "ring300-sparse"],
)
def test_env_copies_continue_exactly(how, cfg):
    env = ptc_env.parallel_env(**cfg)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(3):
        env.step({a: rng.uniform(-1, 1, 1) for a in env.agents})
    twin = COPIERS[how](env)
    for _ in range(5):
        actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        o1, r1, *_ = env.step(actions)
        o2, r2, *_ = twin.step(actions)
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
            assert r1[a] == r2[a]
    np.testing.assert_array_equal(env.state(), twin.state())
    # and the copy is independent: stepping it leaves the original where it was
    before = env.state().copy()
    twin.step({a: np.ones(1) for a in twin.agents})
    np.testing.assert_array_equal(env.state(), before)
    # the next seeded episode is the same too
    assert_same(*(ptc_env.rollout(e, make_policy("tbg_linear", e), seed=9) for e in (env, twin)))


@pytest.mark.parametrize("how", list(COPIERS))
@pytest.mark.parametrize("name", ["tbg_continuous", "specified_time_mp", "tbg_sampled"])
def test_policy_copies_act_exactly(how, name):
    from baselines.registry import fields_for

    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2, observation_fields=fields_for([name]))
    policy = make_policy(name, env)
    ptc_env.rollout(env, policy, seed=0, max_steps=30)  # policy memory mid-episode
    twin = COPIERS[how](policy)
    assert_same(ptc_env.rollout(env, policy, seed=2), ptc_env.rollout(env, twin, seed=2))


@pytest.mark.parametrize("how", list(COPIERS))
def test_vec_env_copies_continue_exactly(how):
    from baselines.rl import PTCVecEnv

    vec = PTCVecEnv(n_envs=3, seed=1, scenario="ring", dt=0.1, action_bound=2.0, normalize_actions=True)
    vec.reset()
    rng = np.random.default_rng(1)
    for _ in range(4):
        vec.step(rng.uniform(-1, 1, (vec.num_envs, 1)))
    twin = COPIERS[how](vec)
    for _ in range(80):  # crosses an episode end (auto-reset)
        a = rng.uniform(-1, 1, (vec.num_envs, 1))
        o1, r1, d1, _ = vec.step(a)
        o2, r2, d2, _ = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)


def test_one_policy_per_environment_in_one_batch():
    """Several policies on the same seeded episode share one simulator; each equals its own rollout."""
    from baselines.registry import fields_for

    names = ["tbg_linear", "tbg_continuous", "fixed_time", "specified_time_mp", "tbg_linear"]
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2, disturbance="paper", observation_fields=fields_for(names))
    policies = [make_policy(n, env) for n in names[:-1]]
    policies.append(policies[0])  # a policy object driving two environments sees both row blocks
    trajs = ptc_env.rollouts(env, policies, [4, 4, 4, 4, 5])
    for p, s, traj in zip(policies, [4, 4, 4, 4, 5], trajs, strict=True):
        assert_same(traj, ptc_env.rollout(env, p, seed=s))
    with pytest.raises(ValueError, match="one per seed"):
        ptc_env.rollouts(env, policies, [1, 2])


def test_learned_policy_batched_equals_serial(tmp_path):
    """A torch policy on stacked rows: equal to its serial rollouts within float32 rounding (measured: exactly)."""
    pytest.importorskip("stable_baselines3")
    from baselines.rl.learned import LearnedPolicy
    from baselines.rl.run_folder import load_run_config
    from baselines.rl.train import train

    hp = {"n_envs": 2, "n_steps": 12, "batch_size": 48, "n_epochs": 1, "eval.every": 10**6, "eval.episodes": 2}
    tiny = dict(n_followers=3, order=2, dt=0.1, t_f=1.0, horizon=1.2, integrator="exact")
    run = train(
        "ppo", scenario="ring", timesteps=100, out=tmp_path / "ppo", hyperparams=hp, progress=False, verbose=0, **tiny
    )
    fields = load_run_config(run)["observation"]["fields"]
    env = ptc_env.parallel_env(
        scenario="ring", n_followers=8, order=2, dt=0.05, integrator="exact", observation_fields=fields
    )
    policy = LearnedPolicy(env, run)
    seeds = [0, 1, 2, 3]
    for s, traj in zip(seeds, ptc_env.rollouts(env, policy, seeds), strict=True):
        serial = ptc_env.rollout(env, policy, seed=s)
        np.testing.assert_allclose(traj.x, serial.x, rtol=0, atol=1e-6)
        np.testing.assert_allclose(traj.v, serial.v, rtol=0, atol=1e-6)


def test_environments_at_different_times_match_single_environments():
    """A batch in lockstep takes the one-clock branches (reward, observed clock); once one environment restarts,
    the batch is not in lockstep and takes the general ones. Either way, each environment observes and is
    rewarded exactly as it is alone, on both sides of t_f."""
    from ptc_env.batch_env import BatchEnv

    env = ptc_env.parallel_env(
        scenario="paper_g2", dt=0.1, disturbance="paper", observation_fields=("e", "t", "tau", "neighbour_input")
    )
    cfg, B = env.config, 3
    batch = BatchEnv(cfg, n_envs=B)
    alone = [BatchEnv(cfg, n_envs=1) for _ in range(B)]
    batch.reset(seeds=[0, 1, 2])
    for b, single in enumerate(alone):
        single.reset(seeds=[b])
    rng = np.random.default_rng(0)
    seen = set()
    restart = cfg.max_steps - 8  # after t_f
    for k in range(cfg.max_steps):
        if k == restart:  # environment 1 starts over: from here on the batch holds two clocks
            batch.reset([1], seeds=[5])
            alone[1].reset(seeds=[5])
        a = rng.uniform(-1.0, 1.0, (B, cfg.n_followers))
        obs, r, term, trunc = batch.step(a)
        for b, single in enumerate(alone):
            obs_b, r_b, term_b, trunc_b = single.step(a[b : b + 1])
            np.testing.assert_array_equal(obs[b], obs_b[0])
            np.testing.assert_array_equal(r[b], r_b[0])
            assert (term[b], trunc[b]) == (term_b[0], trunc_b[0]) == (False, k == cfg.max_steps - 1 and b != 1)
        seen.add((k < restart, tuple(batch.sim.t >= cfg.t_f)))
    # lockstep before and after t_f, then environments on both sides of it in one step
    assert {(True, (False,) * 3), (True, (True,) * 3), (False, (True, False, True))} <= seen
    np.testing.assert_array_equal(trunc, [True, False, True])  # each at its own time limit


@pytest.mark.parametrize("size", [10, (1 << 22) // 8])  # below and at numpy's huge-page advice
def test_records_small_and_large(size):
    """Records below 4 MiB live on the heap, larger ones in an anonymous mapping; both are writable float64,
    and zeros=True (a zero disturbance's record, never written) reads as zeros either way."""
    import mmap

    from ptc_env.records import record

    for zeros in (False, True):
        r = record(2, size, zeros=zeros)
        assert r.shape == (2, size) and r.dtype == np.float64 and r.flags.writeable and r.flags.c_contiguous
        owner = r
        while isinstance(owner, (np.ndarray, memoryview)):
            owner = owner.base if isinstance(owner, np.ndarray) else owner.obj
        assert isinstance(owner, mmap.mmap) == (16 * size >= 1 << 22)
        if zeros:
            assert not r.any()
        r[...] = 1.5
        assert pickle.loads(pickle.dumps(r)).sum() == 3.0 * size


class _Zero:
    def predict(self, obs, **kw):
        return np.zeros((obs.shape[0], 1)), None


def test_no_prefault_thread_outlives_a_rollout(monkeypatch):
    """However slow the populating call, rollouts returns only after its thread has ended."""
    import importlib
    import threading
    import time

    module = importlib.import_module("ptc_env.records")
    sizes = []

    def slow_madvise(addr: int, size: int, advice: int) -> int:
        time.sleep(0.2)
        sizes.append(size)
        return 0

    monkeypatch.setattr(module, "_MADVISE", slow_madvise)
    before = threading.active_count()
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2)
    ptc_env.rollouts(env, _Zero(), list(range(200)), max_steps=400)  # x, e, v, rewards, u: 5 records >= 4 MiB
    assert len(sizes) == 5 and threading.active_count() == before  # a second of populating, all done


def test_prefault_keeps_contents_and_skips_small_records():
    """Populating a mapped record from another thread leaves what the loop already wrote, and what it writes
    later, as written (Linux populates pages, it never rewrites them); heap records are left alone."""
    import platform
    import re
    import sys

    from ptc_env.records import _HUGE_ADVICE, _MADV_POPULATE_WRITE, _MADVISE, prefault, record

    big = record(4, _HUGE_ADVICE // 8)  # 16 MiB, mapped
    small = record(3, 10)
    big[0] = np.arange(big.shape[1])
    small[...] = 2.0
    assert prefault([small]) is None  # nothing to populate: no thread
    thread = prefault([big, small])
    big[1] = -1.0  # while the thread may be populating
    if thread is not None:
        thread.join(10)
    np.testing.assert_array_equal(big[0], np.arange(big.shape[1]))
    assert (big[1] == -1.0).all() and not big[2:].any() and (small == 2.0).all()
    kernel = tuple(int(p) for p in re.findall(r"\d+", platform.release())[:2])
    if sys.platform.startswith("linux") and kernel >= (5, 14):  # the advice exists: the call must succeed
        other = record(1, _HUGE_ADVICE // 8)
        assert _MADVISE(other.ctypes.data, other.nbytes, _MADV_POPULATE_WRITE) == 0
        assert not other.any()
