"""The ParallelEnv: PettingZoo's own API tests on every preset, determinism, the reward, errors."""

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test

import ptc_env
from ptc_env import graphs, metrics
from ptc_env.tbg import TBG

SCENARIOS = ptc_env.list_scenarios()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_parallel_api(scenario):
    parallel_api_test(ptc_env.parallel_env(scenario=scenario), num_cycles=300)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_aec_api(scenario):
    api_test(ptc_env.env(scenario=scenario), num_cycles=30)


def test_pettingzoo_max_cycles():
    max_cycles_test(ptc_env)


@pytest.mark.parametrize("scenario", ["paper_g2", "ring"])
def test_pettingzoo_render(scenario, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    render_test(lambda render_mode=None: ptc_env.env(scenario=scenario, render_mode=render_mode, max_cycles=40))


def test_registered_with_pettingzoo():
    import pettingzoo

    env = pettingzoo.make("parallel", ptc_env.ENV_NAME, scenario="ring", n_followers=4)
    assert env.possible_agents == [f"follower_{i}" for i in range(4)]
    aec = pettingzoo.make("aec", ptc_env.ENV_NAME)
    aec.reset(seed=0)
    assert aec.agent_selection == "follower_0"


def _random_rollout(scenario, seed, steps=400, **kw):
    env = ptc_env.parallel_env(scenario=scenario, **kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [np.stack(list(obs.values()))]
    for _ in range(steps):
        actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        obs, rew, term, trunc, info = env.step(actions)
        out.append(np.stack(list(obs.values())))
        out.append(np.array(list(rew.values()))[:, None])
        if not env.agents:
            break
    return np.concatenate([o.ravel() for o in out]), env.state()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_multi_step_seed_determinism(scenario):
    """Whole multi-step rollouts: same seed -> identical; a different seed -> different wherever the
    episode has randomness (random initial states, random disturbance parameters)."""
    kw = dict(disturbance="paper")
    a, sa = _random_rollout(scenario, 7, **kw)
    b, sb = _random_rollout(scenario, 7, **kw)
    assert np.array_equal(a, b) and np.array_equal(sa, sb)
    c, _ = _random_rollout(scenario, 8, **kw)
    assert not np.array_equal(a, c)


def test_unseeded_reset_continues_the_generator():
    env = ptc_env.parallel_env(scenario="ring")
    o1, _ = env.reset(seed=3)
    o2, _ = env.reset()
    env.reset(seed=3)
    o3, _ = env.reset()
    assert not np.array_equal(o1["follower_0"], o2["follower_0"])
    assert np.array_equal(o2["follower_0"], o3["follower_0"])


def test_observation_layout_and_values():
    env = ptc_env.parallel_env(scenario="paper_g2", leader_input=lambda t: 0.5 * np.ones_like(t))
    obs, infos = env.reset(seed=0)
    lay = env.observation_layout
    assert list(lay.slices)[0] == "e" and lay["e"] == slice(0, 3)
    g = env.graph
    x = ptc_env.config.PAPER_X0
    xl = np.array([-1.0, 0.0, 0.0])
    e = g.adjacency @ x - g.beta[:, None] * x + g.leader_weights[:, None] * xl
    for i, a in enumerate(env.possible_agents):
        np.testing.assert_allclose(obs[a][lay["e"]], e[i], atol=1e-14)
        np.testing.assert_allclose(obs[a][lay["e0"]], e[i], atol=1e-14)
        assert obs[a][lay["beta"]][0] == g.beta[i]
        assert obs[a][lay["leader_feedforward"]][0] == 0.5 * g.leader_weights[i]
        assert infos[a]["error_norm"] == pytest.approx(np.linalg.norm(e[i]))
    v = np.arange(8, dtype=float)
    obs, *_ = env.step({a: v[i : i + 1] for i, a in enumerate(env.possible_agents)})
    nbr = g.adjacency @ v
    for i, a in enumerate(env.possible_agents):
        assert obs[a][lay["neighbour_input"]][0] == pytest.approx(nbr[i])
        assert obs[a][lay["t"]][0] == pytest.approx(1e-4)
        assert obs[a][lay["tau"]][0] == pytest.approx(1e-4 / 5.0)
    state = env.state()
    assert state.shape == (27,)
    np.testing.assert_allclose(state[-3:], env.sim.x_leader[0])
    np.testing.assert_allclose(state[:24].reshape(8, 3), env.sim.x[0])


def test_observations_are_fresh_arrays():
    env = ptc_env.parallel_env(scenario="ring")
    obs0, _ = env.reset(seed=0)
    keep = obs0["follower_0"].copy()
    env.step({a: np.ones(1) for a in env.agents})
    assert np.array_equal(obs0["follower_0"], keep)


def test_optional_fields_and_float32():
    env = ptc_env.parallel_env(
        scenario="ring", observation_fields=("e", "t", "leader_relative_state"), obs_dtype="float32"
    )
    obs, _ = env.reset(seed=0)
    assert env.observation_space("follower_0").dtype == np.float32 and obs["follower_0"].dtype == np.float32
    sl = env.observation_layout["leader_relative_state"]
    np.testing.assert_allclose(obs["follower_3"][sl], env.sim.x[0, 3] - env.sim.x_leader[0], rtol=1e-6)


class TBGLinear:
    """Theorem 1 (eq. controller_lin), written here independently of the baselines package."""

    def __init__(self, env, K_fr=(1.0, 2.0)):
        self.lay, self.tbg, self.K_fr = env.observation_layout, TBG(env.config.order, env.config.t_f), np.array(K_fr)

    def __call__(self, obs):
        O = np.stack(list(obs.values()))
        lay = self.lay
        e, e0, t = O[:, lay["e"]], O[:, lay["e0"]], O[0, lay["t"].start]
        xi = e - e0 @ self.tbg.H(t).T
        num = O[:, lay["leader_feedforward"].start] + O[:, lay["neighbour_input"].start] - e0 @ self.tbg.K_t(t)
        v = (num + xi[:, 1:] @ self.K_fr) / O[:, lay["beta"].start]
        return {a: v[i : i + 1] for i, a in enumerate(obs)}


def test_reward_ranks_a_prescribed_time_controller_first():
    """On the default scenario, TBG-linear earns a far better return than zero input and random input."""
    env = ptc_env.parallel_env()
    rng = np.random.default_rng(0)

    class Constant:  # array policies: all three share one simulator
        def __init__(self, draw):
            self.draw = draw

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return self.draw((obs.shape[0], 1)), state

    policies = [TBGLinear(env), Constant(np.zeros), Constant(lambda shape: rng.uniform(-5, 5, shape))]
    tbg, zero, rand = ptc_env.rollouts(env, policies, [0, 0, 0])
    r_tbg, r_zero, r_rand = (metrics.episode_return(tr) for tr in (tbg, zero, rand))
    assert r_tbg > 5 * r_zero and r_tbg > 5 * r_rand  # returns are negative
    # and the paper's numbers: consensus at t_f to within the Euler step's O(dt) error (about 7e-4 at 0.1 ms)
    assert metrics.error_at(tbg)[1] < 2e-3
    assert tbg.t[-1] == pytest.approx(1.2 * 5.0)
    assert metrics.max_abs_input(tbg) == pytest.approx(4.09, abs=0.05)


def test_truncation_at_horizon():
    env = ptc_env.parallel_env(scenario="ring", dt=1e-2, horizon=0.5)
    env.reset(seed=0)
    for k in range(50):
        obs, rew, term, trunc, info = env.step({a: np.zeros(1) for a in env.agents})
        assert all(trunc.values()) == (k == 49) and not any(term.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_divergence_ends_the_episode_without_poisoning_the_next():
    env = ptc_env.parallel_env(scenario="path", dt=1.0, t_f=10.0, action_bound=1e300, divergence_bound=1e6)
    env.reset(seed=0)
    info = None
    for _ in range(5):
        obs, rew, term, trunc, info = env.step({a: np.full(1, 1e200) for a in env.agents})
        if any(term.values()):
            break
    assert all(term.values()) and all(i["diverged"] for i in info.values())
    assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(r) for r in rew.values())
    assert rew["follower_0"] == -env.config.reward.divergence_penalty
    obs, _ = env.reset(seed=0)
    assert all(np.isfinite(o).all() for o in obs.values())
    _, _, term, _, info = env.step({a: np.zeros(1) for a in env.agents})
    assert not any(term.values()) and not info["follower_0"]["diverged"]


def test_clipping_is_counted_and_normalized_actions_scale():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3, action_bound=2.0, normalize_actions=True)
    assert env.action_space("follower_0").high[0] == 1.0
    env.reset(seed=0)
    env.step({"follower_0": np.array([0.5]), "follower_1": np.array([3.0]), "follower_2": np.array([-1.0])})
    np.testing.assert_allclose(env.sim.v[0], [1.0, 2.0, -2.0])
    _, _, _, _, info = env.step({a: np.array([1.5]) for a in env.agents})
    assert [info[a]["n_clipped"] for a in env.possible_agents] == [1, 2, 1]


@pytest.mark.parametrize(
    "action,match",
    [
        (np.array([np.nan]), "non-finite action for follower_0"),
        (np.array([np.inf]), "non-finite"),
        (np.zeros(2), "single value"),
    ],
)
def test_bad_actions_raise(action, match):
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.agents}
    actions["follower_0"] = action
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_missing_agent_action_raises():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="follower_2"):
        env.step({"follower_0": np.zeros(1), "follower_1": np.zeros(1)})


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(scenario="paper_g3"), "scenario must be one of"),
        (dict(t_f=0.0), "t_f must be a finite number > 0"),
        (dict(t_f=-1.0), "t_f"),
        (dict(order=0), "order must be an integer >= 1"),
        (dict(scenario="ring", order=2, n_followers=0), "n_followers"),
        (dict(dt=-1e-3), "dt"),
        (dict(integrator="leapfrog"), "integrator"),
        (dict(render_mode="ansi"), "render_mode"),
        (dict(observation_fields=("t",)), "must include 'e'"),
        (dict(observation_fields=("e", "rho")), "unknown field"),
        (dict(typo_field=1), "unknown configuration field"),
        (dict(order=2, initial_state="paper"), "Table 1"),
        (dict(agents="paper", order=2), "third-order"),
    ],
)
def test_bad_config_names_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ptc_env.parallel_env(**kwargs)


def test_unreachable_follower_is_named():
    adjacency = np.zeros((4, 4))
    adjacency[1, 0] = 1.0  # 1 hears 0; 2 and 3 hear nobody
    with pytest.raises(ValueError, match=r"\[2, 3\].*follower_2, follower_3"):
        graphs.Graph.from_adjacency(adjacency, [1.0, 0, 0, 0])


def test_custom_graph_and_public_graph_attributes():
    g = graphs.star(5)
    env = ptc_env.parallel_env(scenario="star", n_followers=5, graph=g)
    assert env.graph is g
    np.testing.assert_array_equal(env.graph.leader_weights, [1, 0, 0, 0, 0])
    big = ptc_env.parallel_env(scenario="ring", n_followers=10_000, dt=1e-2)
    assert big.graph.is_sparse and big.graph.adjacency.nnz == 20_000
    obs, _ = big.reset(seed=0)
    obs, *_ = big.step({a: np.zeros(1) for a in big.agents})
    assert len(obs) == 10_000


def test_render_rgb_array_shows_the_episode(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    env = ptc_env.parallel_env(scenario="ring", n_followers=4, dt=1e-2, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step({a: np.zeros(1) for a in env.agents})
    img = env.render()
    assert (
        img.dtype == np.uint8
        and img.ndim == 3
        and img.shape[2] == 3
        and len(np.unique(img.reshape(-1, 3), axis=0)) > 20
    )
    assert env.trajectory_so_far().t[-1] == pytest.approx(0.2)


def test_first_order_agents():
    env = ptc_env.parallel_env(scenario="path", order=1, n_followers=3, dt=1e-2)
    parallel_api_test(env, num_cycles=20)
    obs, _ = env.reset(seed=0)
    assert obs["follower_0"].shape == (2 + 5,)


def test_trajectory_files_round_trip(tmp_path):
    env = ptc_env.parallel_env(scenario="ring", n_followers=3, dt=1e-2, horizon=0.3)
    traj = ptc_env.rollout(env, lambda obs: {a: np.ones(1) for a in obs}, seed=0)
    back = ptc_env.Trajectory.load_npz(traj.save_npz(tmp_path / "t.npz"))
    for name in ("t", "x", "x_leader", "e", "v", "rho", "rewards"):
        assert np.array_equal(getattr(back, name), getattr(traj, name))
    assert (back.t_f, back.dt, back.agents, back.diverged) == (traj.t_f, traj.dt, traj.agents, traj.diverged)
    table = np.genfromtxt(traj.save_csv(tmp_path / "t.csv"), delimiter=",", names=True)
    np.testing.assert_allclose(table["follower_2x2"], traj.x[:, 2, 1], rtol=1e-9)
    np.testing.assert_allclose(table["t"], traj.t, rtol=1e-9)


def test_physical_input_is_the_input_transformation():
    """u_i = (-f_i + v_i) / g_i (eq. CLtransformation) with the paper's agents, at the step's end state."""
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)
    env.reset(seed=0)
    v = np.linspace(-1, 1, 8)
    env.step({a: v[i : i + 1] for i, a in enumerate(env.agents)})
    x = env.sim.x[0]
    f = np.where(np.arange(8) % 2 == 0, x[:, 0] * x[:, 1] * np.sin(x[:, 2]) + 0.1 * x[:, 0] * x[:, 2], 0.0)
    g = np.where(np.arange(8) % 2 == 0, -2.0, 1.0)
    np.testing.assert_allclose(env.sim.physical_input()[0], (-f + v) / g, rtol=1e-12)
    np.testing.assert_array_equal(env.sim.applied_action[0], v)


def test_versioned_module_and_dict_predict():
    """PettingZoo's convention: a versioned module with env / parallel_env / raw_env; predict() takes the dict."""
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    from baselines import make_policy
    from ptc_env import ptc_consensus_v0

    par = ptc_consensus_v0.parallel_env(scenario="ring", dt=1e-2)
    assert isinstance(par, ptc_env.PrescribedTimeConsensusEnv)
    assert isinstance(ptc_consensus_v0.env(scenario="ring"), OrderEnforcingWrapper)
    assert not isinstance(ptc_consensus_v0.raw_env(scenario="ring"), OrderEnforcingWrapper)
    obs, _ = par.reset(seed=0)
    policy = make_policy("tbg_linear", par)
    actions, _ = policy.predict(obs)
    assert actions.keys() == obs.keys()
    rows = np.stack([obs[a] for a in par.agents])
    np.testing.assert_array_equal(np.concatenate(list(actions.values())), policy.predict(rows)[0][:, 0])
