"""PTCVecEnv against the PettingZoo ParallelEnv (bit for bit) and against SB3's own machinery.

The reference is ``ptc_env.parallel_env`` (B = 1): B separate ParallelEnvs, reset with seed s + b and fed
the same actions, must produce exactly the vectorized env's slots b N .. b N + N - 1, step for step,
including the truncation step, the terminal observation and the auto-reset that follows.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.utils import check_for_correct_spaces  # noqa: E402
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize, is_vecenv_wrapped  # noqa: E402

import ptc_env  # noqa: E402
from baselines.rl import PTCVecEnv  # noqa: E402


def pz_step(env, a: np.ndarray):
    """One ParallelEnv step with actions ``a`` (N,); returns arrays in agent order."""
    agents = list(env.agents)
    obs, rew, term, trunc, infos = env.step({ag: a[i : i + 1] for i, ag in enumerate(agents)})
    return (
        np.array([obs[ag] for ag in agents]),
        np.array([rew[ag] for ag in agents]),
        np.array([term[ag] for ag in agents]),
        np.array([trunc[ag] for ag in agents]),
        [infos[ag] for ag in agents],
    )


def pz_obs(obs: dict, env) -> np.ndarray:
    return np.array([obs[ag] for ag in env.possible_agents])


def check_episode_infos(vec_infos: list[dict], pz_infos: list[dict], truncated: bool) -> None:
    for vi, pi in zip(vec_infos, pz_infos, strict=True):
        assert vi["TimeLimit.truncated"] is truncated
        for key in ("t", "error_norm", "n_clipped", "diverged"):
            assert vi[key] == pi[key], key


def run_lockstep(config_kw: dict, B: int, seed: int, actions_fn, extra_steps: int = 5) -> int:
    """Step a PTCVecEnv and B ParallelEnvs together through one whole episode and a few steps of the next,
    asserting bit-for-bit equality; returns the episode length."""
    config = ptc_env.make_config(**config_kw)  # one config for both: a VecEnv from keywords would be float32
    vec = PTCVecEnv(config, n_envs=B, seed=seed)
    envs = [ptc_env.parallel_env(config=config) for _ in range(B)]
    N, T = vec.n_followers, vec.config.max_steps
    obs = vec.reset()
    ref = [pz_obs(env.reset(seed=seed + b)[0], env) for b, env in enumerate(envs)]
    assert obs.dtype == ref[0].dtype == np.dtype(vec.config.obs_dtype)
    assert np.array_equal(obs, np.concatenate(ref))
    for k in range(T + extra_steps):
        a = actions_fn(k, obs)  # (B N,)
        obs, rew, done, infos = vec.step(a[:, None])
        for b, env in enumerate(envs):
            sl = slice(b * N, (b + 1) * N)
            o, r, term, trunc, pinfos = pz_step(env, a[sl])
            assert np.array_equal(rew[sl], r), k
            assert not term.any()
            assert np.array_equal(done[sl], trunc), k
            if trunc.any():
                assert k == T - 1
                assert np.array_equal(np.array([infos[j]["terminal_observation"] for j in range(sl.start, sl.stop)]), o)
                check_episode_infos(infos[sl], pinfos, truncated=True)
                o = pz_obs(env.reset()[0], env)  # unseeded: the episode generator continues
            else:
                assert all(info == {} for info in infos[sl])
            assert np.array_equal(obs[sl], o), k
    return T


def test_lockstep_b1_paper_g2_feedback():
    """B = 1, the paper's scenario at dt = 1e-3: a local linear feedback of the observed error plus noise,
    raw actions; the whole 6000-step episode, the truncation step and the next episode's start."""
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.5, (7000, 8))
    gains = np.array([1.0, 3.0, 3.0])

    def actions(k, obs):
        return obs[:, 0:3] @ gains + noise[k]

    assert run_lockstep(dict(scenario="paper_g2", dt=1e-3), B=1, seed=3, actions_fn=actions) == 6000


def test_lockstep_b3_seeded_normalized_clipped():
    """B = 3 with per-environment seeds (random initial states and disturbance): environment b equals a
    ParallelEnv reset with seed s + b; normalized actions, some outside [-1, 1] (clipping counted)."""
    rng = np.random.default_rng(1)
    seq = rng.normal(0.0, 0.8, (1600, 24))
    kw = dict(
        scenario="paper_g2",
        dt=1e-3,
        t_f=1.25,
        initial_state="uniform",
        disturbance="bounded_random",
        normalize_actions=True,
        action_bound=20.0,
    )
    assert run_lockstep(kw, B=3, seed=11, actions_fn=lambda k, obs: seq[k]) == 1500


def test_spaces_match_parallel_env_and_slot_layout():
    for dtype in ("float64", "float32"):
        vec = PTCVecEnv(
            n_envs=2, scenario="ring", n_followers=5, normalize_actions=True, action_bound=10.0, obs_dtype=dtype
        )
        env = ptc_env.parallel_env(
            scenario="ring", n_followers=5, normalize_actions=True, action_bound=10.0, obs_dtype=dtype
        )
        assert vec.num_envs == 10
        assert vec.observation_space == env.observation_space("follower_0")
        assert vec.action_space == env.action_space("follower_0")
        assert vec.reset().dtype == np.dtype(dtype)
    assert vec.get_attr("agent", [0, 4, 5, 9]) == ["follower_0", "follower_4", "follower_0", "follower_4"]
    assert vec.get_attr("env_index") == [0] * 5 + [1] * 5
    assert vec.get_attr("dt") == [vec.config.dt] * 10  # from the config
    assert vec.get_attr("render_mode", 3) == [None]
    assert vec.has_attr("max_steps") and not vec.has_attr("no_such_thing")
    assert vec.env_is_wrapped(VecMonitor) == [False] * 10
    with pytest.raises(ValueError, match="share one simulator"):
        vec.set_attr("foo", 1, indices=[0])
    vec.set_attr("foo", 1)
    assert vec.get_attr("foo", [2]) == [1]
    assert vec.env_method("seed", 7, indices=[0, 1]) == [[7] * 5 + [8] * 5] * 2  # called once, repeated
    with pytest.raises(ValueError, match="one value per slot"):
        vec.step(np.zeros((9, 1)))
    for bad in (np.array([["7.5"]] * 10), np.ones((10, 1), dtype=bool), np.ones((10, 1)) * (1 + 5j)):
        with pytest.raises(ValueError, match="real numbers"):  # refused as the ParallelEnv refuses them
            vec.step(bad)


def test_keyword_vec_env_is_float32_and_a_config_keeps_its_dtype():
    # The learning path's default: float32 observations and action Box (what SB3's networks take), the same
    # numbers as the float64 ParallelEnv's cast; a config (float64 by default) is used as it is.
    vec = PTCVecEnv(n_envs=2, seed=3, scenario="paper_g2", dt=1e-2, normalize_actions=True, action_bound=10.0)
    assert vec.observation_space.dtype == vec.action_space.dtype == np.float32
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2, normalize_actions=True, action_bound=10.0)
    obs = vec.reset()
    ref = [pz_obs(env.reset(seed=3 + b)[0], env) for b in range(2)]
    assert obs.dtype == np.float32 and np.array_equal(obs, np.concatenate(ref).astype(np.float32))
    a = np.linspace(-1, 1, 16)[:, None].astype(np.float32)
    obs, rew, *_ = vec.step(a)
    assert obs.dtype == np.float32 and rew.dtype == np.float64
    cfg = ptc_env.make_config("paper_g2", dt=1e-2)
    assert PTCVecEnv(cfg, n_envs=1).reset().dtype == np.float64
    assert PTCVecEnv(n_envs=1, scenario="paper_g2", obs_dtype="float64").observation_space.dtype == np.float64


def test_step_before_reset_raises():
    vec = PTCVecEnv(n_envs=2, dt=1e-3)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((16, 1)))


# ----------------------------------------------------------------------------- SB3's own machinery
def test_sb3_wrappers_monitor_returns_and_nan_check():
    """VecCheckNan sees no NaN; VecMonitor's episode returns equal the per-slot sums of the rewards;
    VecNormalize runs on top (and normalizes terminal observations too)."""
    venv = PTCVecEnv(
        n_envs=2, seed=0, scenario="ring", n_followers=4, max_cycles=20, normalize_actions=True, action_bound=10.0
    )
    mon = VecMonitor(VecCheckNan(venv, raise_exception=True))
    norm = VecNormalize(mon, norm_obs=True, norm_reward=True)
    assert is_vecenv_wrapped(norm, VecMonitor) and norm.unwrapped is venv
    norm.reset()
    rng = np.random.default_rng(0)
    total = np.zeros(8)
    for k in range(20):
        _, _, done, infos = norm.step(rng.uniform(-1, 1, (8, 1)))
        total += norm.get_original_reward()
        assert done.all() == (k == 19) and done.any() == (k == 19)
    for j, info in enumerate(infos):
        assert info["episode"]["l"] == 20
        assert info["episode"]["r"] == pytest.approx(total[j], rel=1e-5)  # VecMonitor rounds to 6 digits
        assert info["terminal_observation"].shape == (venv.observation_space.shape[0],)


class ZeroModel:
    """The least an SB3 policy is: predict() -> zero actions."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((observation.shape[0], 1)), None


def test_evaluate_policy_matches_parallel_env_returns():
    """evaluate_policy over one episode per slot: the mean and std of the N agents' returns of the
    ParallelEnv's zero-action episode (the paper's fixed Table 1 states, so every episode is the same)."""
    kw = dict(scenario="paper_g2", dt=1e-3, max_cycles=50)
    venv = VecMonitor(PTCVecEnv(n_envs=1, **kw))
    rewards, lengths = evaluate_policy(ZeroModel(), venv, n_eval_episodes=8, return_episode_rewards=True)
    env = ptc_env.parallel_env(**kw)
    env.reset(seed=0)
    ret = np.zeros(8)
    for _ in range(50):
        ret += pz_step(env, np.zeros(8))[1]
    assert lengths == [50] * 8
    assert sorted(rewards) == pytest.approx(sorted(ret), rel=1e-5)


def test_ppo_smoke_run_and_spaces_check():
    venv = PTCVecEnv(
        n_envs=2, seed=0, scenario="paper_g2", dt=1e-3, max_cycles=10, normalize_actions=True, action_bound=10.0
    )
    model = PPO("MlpPolicy", VecMonitor(venv), n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    check_for_correct_spaces(venv, model.observation_space, model.action_space)
    model.learn(256)
    assert model.num_timesteps == 256  # 16 slots x 16 steps: episodes of 10 steps ended (and bootstrapped) inside
    assert len(model.ep_info_buffer) == 16


# ----------------------------------------------------------------------------------------- seeding
def test_seed_then_reset_is_deterministic_and_seeds_differ():
    vec = PTCVecEnv(n_envs=3, scenario="ring", obs_dtype="float64")
    seeds = vec.seed(5)
    N = vec.n_followers
    assert len(seeds) == vec.num_envs and seeds[::N] == [5, 6, 7] and seeds[N + 1] == 6
    first = vec.reset()
    unseeded = vec.reset()  # continues the generators
    vec.seed(5)
    again = vec.reset()
    vec.seed(6)
    other = vec.reset()
    assert np.array_equal(first, again)
    assert not np.array_equal(first, unseeded)
    assert not np.array_equal(first, other)
    assert np.array_equal(other[: 2 * N], first[N:])  # seed 6 + b: env b of seed(6) = env b + 1 of seed(5)
    env = ptc_env.parallel_env(scenario="ring")
    assert np.array_equal(pz_obs(env.reset(seed=7)[0], env), first[2 * N :])
    # the constructor's seed, and SB3's seed(None), which draws one
    assert np.array_equal(PTCVecEnv(n_envs=3, scenario="ring", seed=5, obs_dtype="float64").reset(), first)
    assert len(set(vec.seed(None)[::N])) == 3


# ---------------------------------------------------------------------- episode end and auto-reset
def test_truncation_at_horizon_terminal_observation():
    kw = dict(scenario="random_tree", max_cycles=5, obs_dtype="float64")
    vec = PTCVecEnv(n_envs=2, seed=0, **kw)
    envs = [ptc_env.parallel_env(**kw) for _ in range(2)]
    vec.reset()
    for b, env in enumerate(envs):
        env.reset(seed=b)
    a = np.linspace(-1.0, 1.0, 16)
    for k in range(5):
        obs, rew, done, infos = vec.step(a[:, None])
        assert done.all() == (k == 4) and done.any() == (k == 4)
        last = [pz_step(env, a[8 * b : 8 * b + 8]) for b, env in enumerate(envs)]
    assert all(info["TimeLimit.truncated"] is True and info["diverged"] is False for info in infos)
    terminal = np.array([info["terminal_observation"] for info in infos])
    assert np.array_equal(terminal, np.concatenate([o for o, *_ in last]))
    assert all(trunc.all() for _, _, _, trunc, _ in last)
    assert np.array_equal(vec.sim.steps, [0, 0]) and not np.array_equal(obs, terminal)
    assert np.array_equal(obs, np.concatenate([pz_obs(env.reset()[0], env) for env in envs]))
    assert vec.reset_infos[0] == {
        "t": 0.0,
        "error_norm": pytest.approx(np.linalg.norm(obs[0, :3])),
        "n_clipped": 0,
        "diverged": False,
    }


@pytest.mark.parametrize("obs_dtype", ["float64", "float32"])
def test_divergence_done_not_truncated_saturated(obs_dtype):
    """A huge constant input diverges in one step: done, TimeLimit.truncated False, reward -penalty, and a
    finite terminal observation equal to the ParallelEnv's (float32: the 1e300 inputs saturate to finfo.max)."""
    value = 1e6 if obs_dtype == "float64" else 1e300
    kw = dict(scenario="paper_g2", dt=1e-3, action_bound=1e301, divergence_bound=1e3, obs_dtype=obs_dtype)
    vec = PTCVecEnv(n_envs=1, **kw)
    env = ptc_env.parallel_env(**kw)
    vec.reset()
    env.reset(seed=0)
    a = np.full(8, value)
    with np.errstate(all="ignore"):  # the ParallelEnv's reward of a 1e300 input overflows before it is replaced
        obs, rew, done, infos = vec.step(a[:, None])
        o, r, term, trunc, pinfos = pz_step(env, a)
    assert done.all() and term.all() and not trunc.any()
    assert np.array_equal(rew, np.full(8, -100.0)) and np.array_equal(rew, r)
    assert all(info["TimeLimit.truncated"] is False and info["diverged"] is True for info in infos)
    terminal = np.array([info["terminal_observation"] for info in infos])
    assert np.array_equal(terminal, o) and np.isfinite(terminal).all()
    if obs_dtype == "float32":
        assert (terminal == np.finfo(np.float32).max).any()
    assert np.array_equal(obs, pz_obs(env.reset()[0], env))  # the new episode


def test_partial_auto_reset_only_resets_the_diverged_env():
    kw = dict(
        scenario="paper_g2",
        dt=1e-3,
        initial_state="uniform",
        action_bound=1e9,
        divergence_bound=1e3,
        obs_dtype="float64",
    )
    B, N = 3, 8
    vec = PTCVecEnv(n_envs=B, seed=20, **kw)
    envs = [ptc_env.parallel_env(**kw) for _ in range(B)]
    obs = vec.reset()
    for b, env in enumerate(envs):
        env.reset(seed=20 + b)
    rng = np.random.default_rng(2)
    for k in range(15):
        a = rng.uniform(-1, 1, B * N)
        if k == 9:
            a[:N] = 1e7  # env 0 only
        obs, rew, done, infos = vec.step(a[:, None])
        for b, env in enumerate(envs):
            sl = slice(b * N, (b + 1) * N)
            o, r, term, trunc, _ = pz_step(env, a[sl])
            assert np.array_equal(done[sl], term | trunc) and np.array_equal(rew[sl], r)
            if term.any():
                assert np.array_equal(np.array([infos[j]["terminal_observation"] for j in range(N)]), o)
                o = pz_obs(env.reset()[0], env)
            assert np.array_equal(obs[sl], o), (k, b)
        assert done[:N].all() == (k == 9) and not done[N:].any()
        if k == 9:
            assert all(info["diverged"] and not info["TimeLimit.truncated"] for info in infos[:N])
            assert all(info == {} for info in infos[N:])
            assert np.array_equal(vec.sim.steps, [0, 10, 10])
    assert np.array_equal(vec.sim.steps, [5, 15, 15])


def test_blank_infos_survive_a_consumer_writing_into_them():
    vec = PTCVecEnv(n_envs=1, dt=1e-3)
    vec.reset()
    _, _, _, infos = vec.step(np.zeros((8, 1)))
    infos[3]["scribble"] = 1
    _, _, _, infos = vec.step(np.zeros((8, 1)))
    assert all(info == {} for info in infos)


def test_set_options_initial_state_as_parallel_env_reset_options():
    """set_options({"initial_state": x0}) fixes the next reset's states for every environment (a list fixes
    them per slot block), as the ParallelEnv's reset(options=...); the options are used once."""
    x0 = 0.5 * ptc_env.config.PAPER_X0
    vec = PTCVecEnv(n_envs=2, seed=0, scenario="paper_g2", dt=1e-3, obs_dtype="float64")
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)
    ref_x0 = pz_obs(env.reset(seed=0, options={"initial_state": x0})[0], env)
    ref_paper = pz_obs(env.reset(seed=0)[0], env)
    vec.set_options({"initial_state": x0})
    assert np.array_equal(vec.reset(), np.concatenate([ref_x0, ref_x0]))
    vec.set_options([{}] * 8 + [{"initial_state": x0}] * 8)
    assert np.array_equal(vec.reset(), np.concatenate([ref_paper, ref_x0]))
    assert np.array_equal(vec.reset(), np.concatenate([ref_paper, ref_paper]))
