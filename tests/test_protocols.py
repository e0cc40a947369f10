"""Tests of the scripted protocols in baselines.protocols against closed forms and measured constants.

Tolerances at t_f. The TBG protocols of Theorems 1-2 are continuous-time designs run at the control
period dt: xi_1 has no feedback, so the sampling error made over [0, t_f] is never corrected and
||e^f(t_f)|| = C dt + o(dt) (checked below: halving dt halves it). C depends on the protocol, the
graph and the initial state; each bound allows about twice the largest C measured on the graphs used here
(docs/measurements.md, "The protocol tests").
"""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env
from baselines import list_policies, make_policy
from baselines.policy import PolicySpec
from baselines.protocols import TBGContinuous, TBGLinear, TBGRobust, TBGSampled
from baselines.protocols._common import binomial_chain_gains
from baselines.registry import POLICIES
from ptc_env import Graph, metrics, rollout
from ptc_env.tbg import TBG

C_DT = {"tbg_linear": 15.0, "tbg_robust": 70.0, "tbg_continuous": 1.5, "tbg_sampled": 5.0}
SINGLE = Graph(np.zeros((1, 1)), np.ones(1), name="single")


def run(name: str, scenario: str = "paper_g2", seed: int = 0, gains: dict | None = None, **config):
    """One episode of ``name``, built from the public spec only (never from the env object)."""
    env = ptc_env.parallel_env(scenario=scenario, **config)
    policy = POLICIES[name](PolicySpec.from_env(env), **(gains or {}))
    return rollout(env, policy, seed=seed), policy


def tracking_error(traj, order: int, t_f: float = 5.0) -> np.ndarray:
    """xi(t_k) = e(t_k) - H(t_k) e(0) from the record, computed with ptc_env's own TBG (independent of the policy)."""
    return traj.e - np.einsum("tjk,ik->tij", TBG(order, t_f).H(traj.t), traj.e[0])


def test_registered() -> None:
    assert {"tbg_linear", "tbg_robust", "tbg_continuous", "tbg_sampled", "linear_consensus"} <= set(list_policies())


def test_default_gains_are_the_papers() -> None:
    spec = PolicySpec.from_env(ptc_env.parallel_env(scenario="paper_g2"))
    np.testing.assert_array_equal(TBGLinear(spec).K_fr, [1.0, 2.0])
    robust = TBGRobust(spec)
    assert robust.k1 == 2.5 and robust.K_fr.tolist() == [1.0, 2.0]
    cont = TBGContinuous(spec)
    np.testing.assert_array_equal(cont.c, [80, 66, 15])
    np.testing.assert_allclose(cont.alpha, [7 / 16, 7 / 13, 7 / 10])
    np.testing.assert_allclose(cont.beta_exp, [21 / 18, 21 / 19, 21 / 20])
    assert binomial_chain_gains(3).tolist() == [1.0, 3.0, 3.0]  # (s+1)^3 for n = 4
    assert binomial_chain_gains(3, 2.0).tolist() == [8.0, 12.0, 6.0]  # linear_consensus n = 3


@pytest.mark.parametrize("name", ["tbg_linear", "tbg_robust", "tbg_continuous", "tbg_sampled"])
@pytest.mark.parametrize("scenario,order", [("paper_g2", 3), ("paper_g2", 2), ("random_tree", 3), ("random_tree", 2)])
def test_consensus_at_t_f(name: str, scenario: str, order: int) -> None:
    dt = 1e-3
    traj, _ = run(name, scenario, order=order, dt=dt)
    e_tf = metrics.summarize(traj)["e_tf"]
    initial = float(np.linalg.norm(traj.e[0]))
    assert e_tf < C_DT[name] * dt, (e_tf, C_DT[name] * dt)
    assert e_tf < 1e-2 * initial  # and it is a real reduction of the initial error


def test_linear_error_at_t_f_is_first_order_in_dt() -> None:
    e = [metrics.summarize(run("tbg_linear", "paper_g2", dt=dt)[0])["e_tf"] for dt in (2e-3, 1e-3)]
    assert 1.9 < e[0] / e[1] < 2.1, e


def test_robust_rejects_the_papers_disturbance_where_linear_does_not() -> None:
    dt = 1e-3
    out = {n: run(n, "paper_g2", dt=dt, disturbance="paper")[0] for n in ("tbg_linear", "tbg_robust", "tbg_continuous")}
    e = {n: metrics.summarize(t)["e_tf"] for n, t in out.items()}
    # Measured at dt = 1e-3, seed 0: linear 5.0, robust 0.030, continuous 7.3e-4.
    assert e["tbg_linear"] > 1.0  # the linear protocol is not robust: the error is of the order of e(0)
    assert e["tbg_linear"] / e["tbg_robust"] > 50
    assert e["tbg_linear"] / e["tbg_continuous"] > 1000
    # On the sliding surface s = K_fr xi_{1:2} + xi_3 (eq. sliding_surface): the robust protocol keeps it in a
    # band of width O(dt) (measured 29 dt) while the linear protocol's xi is O(1).
    k = out["tbg_robust"].t <= 5.0
    xi = tracking_error(out["tbg_robust"], 3)
    s = xi[..., :2] @ np.array([1.0, 2.0]) + xi[..., 2]
    assert np.abs(s[k]).max() < 60 * dt
    assert np.abs(tracking_error(out["tbg_linear"], 3)[k]).max() > 1.0


@pytest.mark.parametrize("order,C", [(2, 1.71), (3, 9.40)])
def test_single_agent_follows_the_tbg_reference(order: int, C: float) -> None:
    """N = 1, b = 1: e(t) = H(t) e0 (Theorem 1, Part II) up to the O(dt) sampling error, C measured."""
    devs = []
    for dt in (2e-3, 1e-3):
        traj, _ = run("tbg_linear", "ring", n_followers=1, graph=SINGLE, order=order, dt=dt)
        devs.append(np.abs(tracking_error(traj, order)).max())
        assert devs[-1] < 1.2 * C * dt
    assert 1.9 < devs[0] / devs[1] < 2.1


@pytest.mark.parametrize("order", [2, 3])
def test_linear_feedback_sign_against_a_constant_disturbance(order: int) -> None:
    """A constant rho = 0.5 on one agent (b = 1): eq. red_errsyst_lin with the disturbance gives
    xi_n' = -K_fr xi_{2:n} - rho, so xi_2(t) = -rho (1 - e^{-t}) (n = 2) or -rho (1 - (1 + t) e^{-t})
    (n = 3) for the default K_fr. A sign error in the K_fr term would make xi grow like e^{t}."""
    traj, _ = run("tbg_linear", "ring", n_followers=1, graph=SINGLE, order=order, dt=1e-3, disturbance="constant")
    k = metrics.index_at(traj, 5.0)
    t = traj.t[k]
    expected = -0.5 * (1 - np.exp(-t)) if order == 2 else -0.5 * (1 - (1 + t) * np.exp(-t))
    assert tracking_error(traj, order)[k, 0, 1] == pytest.approx(expected, abs=5e-3)


def test_linear_inputs_start_at_zero_and_vanish_after_t_f() -> None:
    dt = 1e-3
    traj, _ = run("tbg_linear", "paper_g2", dt=dt)
    assert np.abs(traj.v[0]).max() < 1e-12  # K_t(0) = 0 and xi(0) = 0 exactly
    # No jump at t = 0: for n = 3, K_t(t) e0 = O(t), so |v| grows linearly (measured <= 19.3 t, peak 4.09 at
    # t = 0.66), where linear_consensus jumps to ~55 at t = 0.
    k = np.arange(1, 101)
    assert np.all(np.abs(traj.v[k]).max(axis=1) <= 25.0 * traj.t[k])
    after = traj.t[:-1] >= 5.0 - 1e-9
    # after t_f only the residual O(dt) error is fed back (measured max 7.1e-3 at dt = 1e-3)
    assert np.abs(traj.v[after]).max() < 15 * dt
    assert np.abs(traj.v).max() > 1.0


@pytest.mark.parametrize("scenario,order", [("paper_g2", 3), ("ring", 2), ("random_tree", 3)])
def test_sampled_is_exact_under_zoh(scenario: str, order: int) -> None:
    traj, _ = run("tbg_sampled", scenario, order=order, dt=1e-2, integrator="exact", comm_delay=0)
    m = metrics.summarize(traj)
    assert m["e_tf"] < 1e-10  # measured 3.8e-16 on paper_g2
    assert m["max_abs_v"] < 10.0


def test_sampled_with_euler_model_is_exact_under_euler() -> None:
    traj, _ = run(
        "tbg_sampled", "paper_g2", dt=1e-2, integrator="euler", comm_delay=0, gains={"discretization": "euler"}
    )
    assert metrics.summarize(traj)["e_tf"] < 1e-10


def test_linear_consensus_is_asymptotic_not_prescribed() -> None:
    """Poles at -2: e decays like t^2 e^{-2t}; it misses 1e-4 at t_f = 5 but keeps shrinking."""
    traj, _ = run("linear_consensus", "paper_g2", dt=1e-3, integrator="exact", comm_delay=0, horizon=12.0)
    norm = metrics.overall_error_norm(traj)
    e5, e12 = norm[metrics.index_at(traj, 5.0)], norm[-1]
    assert e5 > 1e-4
    assert e12 < 1e-3 * e5
    assert np.abs(traj.v[0]).max() > 10.0  # the large initial input the TBG protocols avoid


def test_missing_observation_field_is_a_clear_error() -> None:
    env = ptc_env.parallel_env(scenario="paper_g2", observation_fields=("e", "t", "beta"))
    for name in ("tbg_linear", "tbg_robust", "tbg_continuous", "tbg_sampled", "linear_consensus"):
        with pytest.raises(ValueError, match="neighbour_input"):
            make_policy(name, env)


def test_wrong_gains_are_errors() -> None:
    env = ptc_env.parallel_env(scenario="paper_g2")
    with pytest.raises(ValueError, match="K_fr"):
        make_policy("tbg_linear", env, K_fr=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="Hurwitz"):
        make_policy("tbg_linear", env, K_fr=[1.0, -2.0])
    with pytest.raises(ValueError, match="K_fr"):
        make_policy("tbg_robust", env, K_fr=[1.0])
    with pytest.raises(ValueError, match="k1"):
        make_policy("tbg_robust", env, k1=-1.0)
    with pytest.raises(ValueError, match="alpha"):
        make_policy("tbg_continuous", env, alpha=[0.5, 0.5])
    with pytest.raises(ValueError, match="K"):
        make_policy("linear_consensus", env, K=[8.0, 12.0])
    with pytest.raises(ValueError, match="Hurwitz"):
        make_policy("linear_consensus", env, K=[8.0, -12.0, 6.0])
    env4 = ptc_env.parallel_env(scenario="path", order=4)
    with pytest.raises(ValueError, match="pass"):
        make_policy("tbg_continuous", env4)
    make_policy("tbg_continuous", env4, c=[1, 4, 6, 4], b=[1, 4, 6, 4], alpha=[0.5] * 4, beta_exp=[1.1] * 4)
    env1 = ptc_env.parallel_env(scenario="path", order=1)
    with pytest.raises(ValueError, match="K_fr"):
        make_policy("tbg_linear", env1, K_fr=[1.0])
    assert make_policy("tbg_linear", env1).K_fr.shape == (0,)


def test_predict_adapter_and_episode_start() -> None:
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3, disturbance="paper")
    spec = PolicySpec.from_env(env)
    policy = TBGContinuous(spec)
    obs, _ = env.reset(seed=0)
    first = np.stack([obs[a] for a in env.possible_agents])
    a0, state = policy.predict(first, episode_start=np.ones(8, dtype=bool))
    assert a0.shape == (8, 1) and state is None
    np.testing.assert_array_equal(a0[:, 0], policy.act(first))  # act has no effect at t = 0 beyond the memory
    for _ in range(200):
        obs, *_ = env.step(policy(obs))
    later = np.stack([obs[a] for a in env.possible_agents])
    policy.predict(later)
    assert np.abs(policy._u_n).max() > 0  # the integral term has memory
    # episode_start clears the memory of the flagged rows: they now act like a fresh policy
    flags = np.zeros(8, dtype=bool)
    flags[[2, 5]] = True
    memory_before = policy._u_n.copy()
    a, _ = policy.predict(later, episode_start=flags)
    fresh, _ = TBGContinuous(spec).predict(later)
    np.testing.assert_allclose(a[flags, 0], fresh[flags, 0])
    assert not np.allclose(a[~flags, 0], fresh[~flags, 0])
    assert np.all(memory_before[flags] != 0)


def test_policy_holds_no_env_reference_and_runs_from_spec() -> None:
    """Policies are built from a PolicySpec and see only observations: one spec drives a second env."""
    env_a = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2, integrator="exact", comm_delay=0)
    spec = PolicySpec.from_env(env_a)
    del env_a
    for name in ("tbg_linear", "tbg_sampled", "tbg_continuous"):
        policy = POLICIES[name](spec)
        for value in vars(policy).values():
            assert not isinstance(value, (ptc_env.PrescribedTimeConsensusEnv, ptc_env.BatchSim))
        env_b = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2, integrator="exact", comm_delay=0)
        traj = rollout(env_b, policy, seed=0)
        assert metrics.summarize(traj)["e_tf"] < (1e-10 if name == "tbg_sampled" else 1.0)


def test_act_is_row_local() -> None:
    """Row i's action depends only on row i: permuting rows permutes actions (no cross-row coupling)."""
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(make_policy("tbg_linear", env)(obs))
    O = np.stack([obs[a] for a in env.possible_agents])
    perm = np.random.default_rng(0).permutation(8)
    for name in ("tbg_linear", "tbg_robust", "tbg_sampled", "linear_consensus"):
        p = make_policy(name, env)
        np.testing.assert_allclose(p.act(O[perm]), p.act(O)[perm], rtol=0, atol=1e-14)


def test_tbg_linear_act_matches_controller_lin_by_hand() -> None:
    env = ptc_env.parallel_env(scenario="paper_g2")
    p = TBGLinear(PolicySpec.from_env(env))
    sl = env.observation_layout.slices
    rng = np.random.default_rng(1)
    O = rng.normal(size=(4, env.observation_layout.size))
    O[:, sl["t"].start] = 1.3
    O[:, sl["beta"].start] = [1.0, 2.0, 3.0, 1.0]
    tbg = TBG(3, 5.0)
    e, e0 = O[:, sl["e"]], O[:, sl["e0"]]
    xi = e - e0 @ tbg.H(1.3).T
    num = (
        O[:, sl["leader_feedforward"].start]
        + O[:, sl["neighbour_input"].start]
        - e0 @ tbg.K_t(1.3)
        + xi[:, 1:] @ [1, 2]
    )
    np.testing.assert_allclose(p.act(O), num / O[:, sl["beta"].start], rtol=1e-12)
    assert isinstance(TBGSampled(PolicySpec.from_env(env)).K_f, int)


def test_order_one_by_hand() -> None:
    """n = 1 (no K_fr; s = xi_1). Built from a hand-made PolicySpec: ptc_env's observation writer cannot
    build order-1 observations (see the report), so this checks act on synthetic rows."""
    slices = {
        "e": slice(0, 1),
        "e0": slice(1, 2),
        "t": slice(2, 3),
        "neighbour_input": slice(3, 4),
        "leader_feedforward": slice(4, 5),
        "beta": slice(5, 6),
    }
    spec = PolicySpec(
        order=1,
        t_f=5.0,
        dt=1e-3,
        slices=slices,
        action_bound=1e3,
        normalize_actions=False,
        agents=("follower_0", "follower_1"),
    )
    O = np.array([[0.3, 1.0, 1.0, 0.2, 0.0, 2.0], [-0.4, -1.0, 6.0, 0.0, 0.1, 1.0]])
    tbg = TBG(1, 5.0)
    xi = O[:, 0] - tbg.H(O[:, 2])[:, 0, 0] * O[:, 1]
    lin = (O[:, 4] + O[:, 3] - tbg.K_t(O[:, 2])[:, 0] * O[:, 1]) / O[:, 5]
    np.testing.assert_allclose(TBGLinear(spec).act(O), lin, rtol=1e-12)
    np.testing.assert_allclose(TBGRobust(spec, k1=2.0).act(O), lin + 2.0 * np.sign(xi) / O[:, 5], rtol=1e-12)
    assert TBGSampled(spec).act(O).shape == (2,)


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_sampled_lands_on_zero_in_an_independent_simulation(order: int) -> None:
    """One agent (beta = 1, no neighbours) stepped by hand with the exact ZOH map e <- Phi e + Gamma w,
    w = -v: the plan lands on e(K_f) = 0 to rounding, for any order."""
    from ptc_env.chain import zoh

    dt, t_f = 1e-2, 5.0
    n = order
    slices = {
        "e": slice(0, n),
        "e0": slice(n, 2 * n),
        "t": slice(2 * n, 2 * n + 1),
        "neighbour_input": slice(2 * n + 1, 2 * n + 2),
        "leader_feedforward": slice(2 * n + 2, 2 * n + 3),
        "beta": slice(2 * n + 3, 2 * n + 4),
    }
    spec = PolicySpec(
        order=n, t_f=t_f, dt=dt, slices=slices, action_bound=1e3, normalize_actions=False, agents=("follower_0",)
    )
    policy = TBGSampled(spec)
    Phi, Gamma = zoh(n, dt)
    e0 = np.random.default_rng(n).uniform(-2, 2, n)
    e = e0.copy()
    for k in range(policy.K_f):
        obs = np.concatenate([e, e0, [k * dt, 0.0, 0.0, 1.0]])[None]
        e = Phi @ e + Gamma * (-policy.act(obs)[0])
    assert np.abs(e).max() < 1e-11 * max(1.0, np.abs(e0).max())
