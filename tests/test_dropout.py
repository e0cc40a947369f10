"""Packet dropouts (``comm_dropout``): statistics, seeding, batching, the loop solve with losses, copies."""

from __future__ import annotations

import copy
import math
import pickle

import cloudpickle
import numpy as np
import pytest
import scipy.sparse as sp

import ptc_env
from ptc_env import graphs, links
from ptc_env.batch_env import BatchEnv
from ptc_env.config import make_config
from ptc_env.core import BatchSim
from ptc_env.validation import check_comm_dropout

ERRORS = (ValueError, TypeError)


def _random_actions(seed: int, steps: int, B: int, N: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, B, N))


def _run_batch(cfg, seeds, actions):
    """Observations, rewards and states of every step of a BatchEnv of len(seeds) environments."""
    env = BatchEnv(cfg, len(seeds))
    out = [env.reset(seeds=list(seeds))]
    for a in actions:
        obs, r, *_ = env.step(a)
        out += [obs, r, env.sim.x.copy(), env.sim.v.copy()]
    return out, env


# ---------------------------------------------------------------------- p = 0 is the env without dropouts


@pytest.mark.parametrize(
    "scenario,kw",
    [
        ("paper_g2", dict(dt=1e-3)),
        ("paper_g2", dict(dt=1e-3, comm_delay=0)),
        ("paper_g1", dict(dt=1e-3, comm_delay=3, disturbance="paper")),
        ("ring", dict(n_followers=300, dt=1e-2, comm_delay=0)),  # sparse graph, sparse loop solve
        ("path", dict(dt=1e-2, action_mode="u", comm_delay=2)),
    ],
)
@pytest.mark.parametrize("p", [0, 0.0, -0.0, np.float64(0.0)])
def test_zero_dropout_is_bit_equal_to_no_dropout(scenario, kw, p):
    base = make_config(scenario, max_cycles=80, **kw)
    zero = make_config(scenario, max_cycles=80, comm_dropout=p, **kw)
    assert zero.comm_dropout == 0.0 and math.copysign(1.0, zero.comm_dropout) == 1.0
    actions = _random_actions(1, 80, 2, base.n_followers)
    ref, env_ref = _run_batch(base, [3, 4], actions)
    got, env_zero = _run_batch(zero, [3, 4], actions)
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not env_zero.sim._dropout  # nothing drawn, nothing held, nothing on the hot path
    assert env_zero.sim._links is None
    assert "n_dropped" not in env_zero.agent_infos(0)[0]
    # the generators after the episode are where they would be without the field: the next unseeded
    # reset draws the same initial states
    env_ref.reset()
    env_zero.reset()
    np.testing.assert_array_equal(env_ref.sim.x, env_zero.sim.x)


# ---------------------------------------------------------------------- the drop rate


@pytest.mark.parametrize("p", [0.1, 0.3])
@pytest.mark.parametrize("delay", [1, 0])
def test_measured_drop_rate_matches_p(p, delay):
    """Over L x steps x B link-steps the loss count is binomial(n, p): within 4 sigma. Losses at consecutive
    steps of a link, and at two links of one step, are independent (their joint rate is p^2, within 4 sigma)."""
    steps, B = 250, 2
    cfg = make_config("ring", n_followers=300, order=2, dt=1e-2, comm_delay=delay, comm_dropout=p, max_cycles=steps)
    env = BatchEnv(cfg, B)
    env.reset(seeds=[11, 12])
    sim = env.sim
    L = sim.links[0].size
    assert L == 600  # the undirected ring: two links per follower, and nothing allocated N x N
    masks = np.empty((steps, B, L), dtype=bool)
    zeros = np.zeros((B, cfg.n_followers))
    for k in range(steps):
        env.step(zeros)
        masks[k] = sim.dropped
    n = masks.size
    rate = masks.mean()
    sigma = math.sqrt(p * (1 - p) / n)
    assert abs(rate - p) < 4 * sigma, (rate, p, sigma)
    # per-agent counts (the info) add up to the same losses, link by link
    receivers = sim.links[0]
    per_agent = np.stack([np.bincount(receivers, weights=masks[:, b].sum(0), minlength=300) for b in range(B)])
    np.testing.assert_array_equal(sim.dropped_messages, per_agent.astype(np.int64))
    infos = env.agent_infos(1)
    assert [i["n_dropped"] for i in infos] == sim.dropped_messages[1].tolist()
    # independence over time and over links: pairs of consecutive steps, and of neighbouring links, are both lost
    # at the rate p^2 (overlapping pairs: variance p^2 (1 - p^2) + 2 (p^3 - p^4) per pair)
    for joint in (masks[1:] & masks[:-1], masks[:, :, 1:] & masks[:, :, :-1]):
        s2 = math.sqrt((p * p * (1 - p * p) + 2 * (p**3 - p**4)) / joint.size)
        assert abs(joint.mean() - p * p) < 4 * s2, (joint.mean(), p * p)
    # the two environments draw different losses
    assert (masks[:, 0] != masks[:, 1]).mean() > 0.5 * 2 * p * (1 - p)


def test_losses_are_the_documented_stream():
    """The losses of an episode come from default_rng(rng.integers(2**63)), rng = the episode's generator after
    its initial-state draws, one rng.random(L) per step in link order, lost where < p."""
    p, seed, N, n, steps = 0.3, 1234, 4, 2, 40
    cfg = make_config("path", n_followers=N, order=n, dt=1e-2, comm_dropout=p, max_cycles=steps)
    env = ptc_env.parallel_env(config=cfg)
    env.reset(seed=seed)
    sim = env.sim
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-2.0, 2.0, (N, n))
    np.testing.assert_array_equal(sim.x[0], x0)
    drops = np.random.default_rng(int(rng.integers(2**63)))
    receivers, senders = sim.links
    np.testing.assert_array_equal(receivers, [1, 2, 3])
    np.testing.assert_array_equal(senders, [0, 1, 2])
    for _ in range(steps):
        env.step({a: np.zeros(1) for a in env.agents})
        np.testing.assert_array_equal(sim.dropped[0], drops.random(3) < p)


# ---------------------------------------------------------------------- what is received and observed


def test_received_value_is_held_closed_form():
    """leader -> 0 -> 1 -> 2 with weights a_10 = 2, a_21 = 0.5, one-step buffer, v_i(k) = 100 i + k: after step
    k the link j -> i holds v_j(m), m the last step <= k at which it delivered (0 if none), and agent i observes
    a_ij times it."""
    p, steps = 0.5, 60
    graph = graphs.Graph.from_edges(3, [(1, 0, 2.0), (2, 1, 0.5)], leader=[0])
    cfg = make_config("path", n_followers=3, order=1, graph=graph, dt=1e-2, comm_dropout=p, max_cycles=steps)
    env = BatchEnv(cfg, 1)
    env.reset(seeds=[5])
    sim = env.sim
    weights = np.array([2.0, 0.5])  # links in order: 0 -> 1, 1 -> 2
    last = np.zeros(2)
    delivered_any = np.zeros(2, dtype=bool)
    for k in range(1, steps + 1):
        v = np.array([[100.0 * i + k for i in range(3)]])
        env.step(v)
        lost = sim.dropped[0]
        sent = np.array([v[0, 0], v[0, 1]])  # comm_delay = 1: the value sent is this step's input
        last = np.where(lost, last, sent)
        delivered_any |= ~lost
        np.testing.assert_array_equal(sim.received[0], last)
        np.testing.assert_array_equal(sim.neighbour_input[0], [0.0, weights[0] * last[0], weights[1] * last[1]])
        obs = env.observe()[0, :, env.layout["neighbour_input"].start]
        np.testing.assert_array_equal(obs, sim.neighbour_input[0])
    assert delivered_any.all() and 0.3 < sim.dropped_messages.sum() / (2 * steps) < 0.7


@pytest.mark.parametrize("delay", [1, 2, 4])
def test_delayed_buffer_values_are_what_is_dropped(delay):
    """comm_delay = d: the link carries v_j(k - d); the receiver holds the last delivered one."""
    p, steps = 0.4, 50
    cfg = make_config("ring", n_followers=5, order=2, dt=1e-2, comm_delay=delay, comm_dropout=p, max_cycles=steps)
    env = BatchEnv(cfg, 2)
    env.reset(seeds=[0, 1])
    sim = env.sim
    receivers, senders = sim.links
    A = cfg.graph.to_dense()
    history = [np.zeros((2, 5))] * delay
    held = np.zeros((2, receivers.size))
    for a in _random_actions(3, steps, 2, 5):
        env.step(a)
        history.append(sim.v.copy())
        sent = history[-1 - (delay - 1)][:, senders]  # v(k - d + 1) after step k: observed at t_{k+1}
        held = np.where(sim.dropped, held, sent)
        np.testing.assert_array_equal(sim.received, held)
        expect = np.stack([(A[receivers, senders] * held[b]) @ np.eye(5)[receivers] for b in range(2)])
        np.testing.assert_allclose(sim.neighbour_input, expect, rtol=1e-15, atol=0)


_G1 = graphs.paper_g1()
_SPARSE_G1 = graphs.Graph(sp.csr_array(_G1.adjacency), _G1.leader_weights, name="paper_g1 (sparse)")


def _loop_solve_reference(A, b, a, held, lost, receivers, senders):
    """(diag(beta) - A_delta) v = diag(beta) a + c, dense: the equations of ptc_env.core, written out again."""
    beta = b + A.sum(axis=1)
    A_delta = A.copy()
    A_delta[receivers[lost], senders[lost]] = 0.0
    c = np.zeros_like(beta)
    np.add.at(c, receivers[lost], A[receivers[lost], senders[lost]] * held[lost])
    return np.linalg.solve(np.diag(beta) - A_delta, beta * a + c)


@pytest.mark.parametrize(
    "scenario,kw,p",
    [
        ("paper_g1", {}, 0.3),  # undirected: loops everywhere
        ("paper_g2", {}, 0.1),
        ("random_tree", dict(n_followers=12), 0.9),  # nearly everything lost: still nonsingular
        ("ring", dict(n_followers=300), 0.3),  # sparse: one sparse LU per environment and step
        ("paper_g1", dict(graph=_SPARSE_G1), 0.3),  # the same graph as the first case, stored sparse
    ],
)
def test_instantaneous_loop_with_losses_matches_a_dense_solve(scenario, kw, p):
    steps, B = (8 if scenario == "ring" else 30), 2
    cfg = make_config(scenario, dt=1e-2, comm_delay=0, comm_dropout=p, max_cycles=steps, **kw)
    assert cfg.graph.is_sparse == (scenario == "ring" or "graph" in kw)
    N = cfg.n_followers
    env = BatchEnv(cfg, B)
    env.reset(seeds=[7, 8])
    sim = env.sim
    A, b = cfg.graph.to_dense(), np.asarray(cfg.graph.leader_weights)
    receivers, senders = sim.links
    n_lost = 0
    for a in _random_actions(4, steps, B, N):
        before = sim.received
        env.step(a)
        lost = sim.dropped
        n_lost += lost.sum()
        for e in range(B):
            v_ref = _loop_solve_reference(A, b, a[e], before[e], lost[e], receivers, senders)
            np.testing.assert_allclose(sim.v[e], v_ref, rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(sim.received[e], np.where(lost[e], before[e], sim.v[e][senders]))
        np.testing.assert_array_equal(sim.neighbour_input, 0.0)  # the coupling stays inside the env
    assert 0.5 * p < n_lost / (steps * B * receivers.size) < min(1.0, 1.5 * p)


def test_instantaneous_loop_closed_form_two_agents():
    """Followers 0 and 1 hear each other (a_01 = a_10 = 1), the leader pins 0: beta = (2, 1). Delivered both ways,
    v_0 = a_0 + v_1 / 2 and v_1 = a_1 + v_0; the link 0 -> 1 lost: v_1 = a_1 + h_10, v_0 = a_0 + v_1 / 2; the
    link 1 -> 0 lost: v_0 = a_0 + h_01 / 2, v_1 = a_1 + v_0; both lost: v_0 = a_0 + h_01 / 2, v_1 = a_1 + h_10."""
    graph = graphs.Graph.from_edges(2, [(0, 1), (1, 0)], leader=[0])
    cfg = make_config("path", n_followers=2, order=1, graph=graph, dt=1e-2, comm_delay=0, comm_dropout=0.5)
    env = BatchEnv(cfg, 1)
    env.reset(seeds=[2])
    sim = env.sim
    receivers, senders = sim.links
    np.testing.assert_array_equal(receivers, [0, 1])  # link 0: 1 -> 0 (h_01), link 1: 0 -> 1 (h_10)
    seen = set()
    h01 = h10 = 0.0
    for a0, a1 in np.random.default_rng(0).uniform(-3, 3, (40, 2)):
        env.step(np.array([[a0, a1]]))
        lost_01, lost_10 = sim.dropped[0]
        if not lost_01 and not lost_10:
            v0 = (a0 + a1 / 2) / (1 - 1 / 2)
            v1 = a1 + v0
        elif lost_10 and not lost_01:
            v1 = a1 + h10
            v0 = a0 + v1 / 2
        elif lost_01 and not lost_10:
            v0 = a0 + h01 / 2
            v1 = a1 + v0
        else:
            v0, v1 = a0 + h01 / 2, a1 + h10
        seen.add((bool(lost_01), bool(lost_10)))
        np.testing.assert_allclose(sim.v[0], [v0, v1], rtol=1e-14, atol=1e-14)
        h01 = h01 if lost_01 else sim.v[0, 1]
        h10 = h10 if lost_10 else sim.v[0, 0]
        np.testing.assert_array_equal(sim.received[0], [h01, h10])
    assert len(seen) == 4  # every case happened


def test_an_action_bound_clips_the_loop_and_the_links_hold_the_clipped_value():
    cfg = make_config("paper_g1", dt=1e-2, comm_delay=0, comm_dropout=0.3, action_bound=0.2, max_cycles=20)
    env = BatchEnv(cfg, 1)
    env.reset(seeds=[0])
    sim = env.sim
    receivers, senders = sim.links
    clipped = 0
    for a in _random_actions(5, 20, 1, 8):
        before = sim.received
        env.step(a)
        assert np.abs(sim.v).max() <= 0.2
        np.testing.assert_array_equal(sim.received[0], np.where(sim.dropped[0], before[0], sim.v[0][senders]))
        clipped += int(sim.clipped.sum())
    assert clipped > 0 and env.n_clipped.sum() == clipped


def test_a_graph_without_follower_links_has_nothing_to_drop():
    graph = graphs.Graph.from_adjacency(np.zeros((2, 2)), [1.0, 2.0])
    base = make_config("path", n_followers=2, order=2, graph=graph, dt=1e-2, max_cycles=10)
    lossy = base.replace(comm_dropout=0.5)
    actions = _random_actions(0, 10, 1, 2)
    for x, y in zip(_run_batch(base, [1], actions)[0], _run_batch(lossy, [1], actions)[0], strict=True):
        np.testing.assert_array_equal(x, y)
    env = BatchEnv(lossy, 1)
    env.reset(seeds=[1])
    assert env.sim.links[0].size == 0 and env.agent_infos(0)[0]["n_dropped"] == 0


# ---------------------------------------------------------------------- seeding, batching, block boundaries


@pytest.mark.parametrize("delay", [1, 0])
def test_seeded_replays_are_exact(delay):
    cfg = make_config("paper_g2", dt=1e-3, comm_delay=delay, comm_dropout=0.3, max_cycles=120)
    actions = _random_actions(6, 120, 1, 8)
    first, env = _run_batch(cfg, [42], actions)
    again, _ = _run_batch(cfg, [42], actions)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    lost = env.sim.dropped_messages.copy()
    # the same env, reset with the seed again, replays too
    env.reset(seeds=[42])
    for k, a in enumerate(actions):
        obs, r, *_ = env.step(a)
        np.testing.assert_array_equal(obs, first[1 + 4 * k])
    np.testing.assert_array_equal(env.sim.dropped_messages, lost)
    # another seed loses other messages; an unseeded reset continues the generator (a new pattern)
    other, env2 = _run_batch(cfg, [43], actions)
    assert not np.array_equal(env2.sim.dropped_messages, lost)
    env.reset()
    for a in actions:
        env.step(a)
    assert not np.array_equal(env.sim.dropped_messages, lost)


@pytest.mark.parametrize(
    "scenario,kw",
    [("paper_g2", dict(comm_delay=1)), ("paper_g1", dict(comm_delay=0)), ("ring", dict(n_followers=300, comm_delay=0))],
)
def test_batched_rollouts_equal_separate_rollouts(scenario, kw):
    from baselines import make_policy

    env = ptc_env.parallel_env(scenario=scenario, dt=1e-2, comm_dropout=0.3, max_cycles=60, **kw)
    policy = make_policy("tbg_linear", env)
    seeds = [3, 1, 4]
    batched = ptc_env.rollouts(env, policy, seeds)
    for s, traj in zip(seeds, batched, strict=True):
        single = ptc_env.rollout(env, policy, seed=s)
        for name in ("t", "x", "e", "v", "rewards"):
            np.testing.assert_array_equal(getattr(traj, name), getattr(single, name), err_msg=name)
    assert not np.array_equal(batched[0].v, batched[1].v)


@pytest.mark.parametrize("delay", [2, 0])
def test_batch_equals_separate_sims_through_partial_resets_and_block_boundaries(delay, monkeypatch):
    """BatchSim(n_envs=3) equals three BatchSims of one environment, with environment 1 reset (reseeded)
    mid-episode, whatever the size of the block the losses are drawn in (7 steps here, 1024 by default) and
    however many environments one dense loop solve takes (2 here, all by default)."""
    graph, steps = graphs.paper_g1(), 40
    kw = dict(graph=graph, order=2, dt=1e-2, comm_delay=delay, comm_dropout=0.3)
    actions = _random_actions(8, steps, 3, 8)

    def run(make):
        sims = make()
        rows = []
        for k, a in enumerate(actions):
            if k == 17:
                sims.reset_one(1, 99)
            sims.step(a)
            rows.append((sims.v(), sims.received(), sims.nbr()))
        return rows

    class Batched:
        def __init__(self):
            self.sim = BatchSim(**kw, n_envs=3)
            self.sim.reset(seeds=[5, 6, 7])

        def reset_one(self, b, s):
            self.sim.reset([b], seeds=[s])

        def step(self, a):
            self.sim.step(a)

        def v(self):
            return self.sim.v.copy()

        def received(self):
            return self.sim.received

        def nbr(self):
            return self.sim.neighbour_input.copy()

    class Separate:
        def __init__(self):
            self.sims = [BatchSim(**kw, n_envs=1) for _ in range(3)]
            for s, sim in zip([5, 6, 7], self.sims, strict=True):
                sim.reset(seeds=[s])

        def reset_one(self, b, s):
            self.sims[b].reset(seeds=[s])

        def step(self, a):
            for b, sim in enumerate(self.sims):
                sim.step(a[b : b + 1])

        def v(self):
            return np.concatenate([s.v for s in self.sims])

        def received(self):
            return np.concatenate([s.received for s in self.sims])

        def nbr(self):
            return np.concatenate([s.neighbour_input for s in self.sims])

    default = run(Batched)
    separate = run(Separate)
    assert BatchSim(**kw, n_envs=3)._links._block.shape[0] == 1024
    monkeypatch.setattr(links, "_DROP_BLOCK_BOOLS", 7 * 3 * graph.adjacency.astype(bool).sum())
    monkeypatch.setattr(links, "_SOLVE_GROUP_ENTRIES", 2 * 8 * 8)
    small = BatchSim(**kw, n_envs=3)
    assert small._links._block.shape[0] == 7
    if delay == 0:
        small.reset(seeds=[0, 1, 2])
        small.step(actions[0])
        assert small._links._loop_mats.shape == (2, 8, 8)
    small_blocks = run(Batched)
    for rows in (separate, small_blocks):
        for ref, got in zip(default, rows, strict=True):
            for x, y in zip(ref, got, strict=True):
                np.testing.assert_array_equal(x, y)


# ---------------------------------------------------------------------- copies


@pytest.mark.parametrize("delay", [1, 0])
@pytest.mark.parametrize("scenario,kw", [("paper_g2", {}), ("ring", dict(n_followers=300))])
@pytest.mark.parametrize("how", ["deepcopy", "pickle", "cloudpickle"])
def test_copies_mid_episode_continue_bit_for_bit(delay, scenario, kw, how):
    cfg = make_config(scenario, dt=1e-2, comm_delay=delay, comm_dropout=0.3, max_cycles=400, **kw)
    N = cfg.n_followers
    env = ptc_env.parallel_env(config=cfg)
    env.reset(seed=9)
    rng = np.random.default_rng(0)
    for _ in range(37):
        env.step({a: rng.uniform(-1, 1, 1) for a in env.agents})
    twin = {
        "deepcopy": copy.deepcopy,
        "pickle": lambda e: pickle.loads(pickle.dumps(e)),
        "cloudpickle": lambda e: cloudpickle.loads(cloudpickle.dumps(e)),
    }[how](env)
    assert twin.sim._links.held is not env.sim._links.held and twin.sim._links._rngs[0] is not env.sim._links._rngs[0]
    for _ in range(60):
        actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        o1, r1, _, _, i1 = env.step(actions)
        o2, r2, _, _, i2 = twin.step(actions)
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
        assert r1 == r2 and i1 == i2
        np.testing.assert_array_equal(env.sim.received, twin.sim.received)
    np.testing.assert_array_equal(env.state(), twin.state())
    assert sum(i["n_dropped"] for i in i1.values()) > 0 and len(i1) == N
    # the copy's next episode is the original's too (the episode generator travelled with it)
    env.reset()
    twin.reset()
    for _ in range(5):
        actions = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        np.testing.assert_array_equal(env.step(actions)[0]["follower_0"], twin.step(actions)[0]["follower_0"])
    np.testing.assert_array_equal(env.sim.dropped, twin.sim.dropped)


def test_a_copy_continues_across_a_block_boundary(monkeypatch):
    """The draws made ahead travel with the copy: a copy taken two steps before the block is refilled
    continues exactly, through the refill."""
    graph = graphs.paper_g2()
    L = int(np.count_nonzero(graph.adjacency))
    monkeypatch.setattr(links, "_DROP_BLOCK_BOOLS", 5 * L)  # 5 steps per block
    sim = BatchSim(graph=graph, order=3, dt=1e-3, comm_dropout=0.3)
    sim.reset(seeds=[1])
    assert sim._links._block.shape == (5, L, 1)
    actions = _random_actions(2, 30, 1, 8)
    for a in actions[:13]:
        sim.step(a)
    twin = pickle.loads(pickle.dumps(sim))
    for a in actions[13:]:
        sim.step(a)
        twin.step(a)
        np.testing.assert_array_equal(sim.dropped, twin.dropped)
        np.testing.assert_array_equal(sim.x, twin.x)
        np.testing.assert_array_equal(sim.neighbour_input, twin.neighbour_input)


# ---------------------------------------------------------------------- validation


@pytest.mark.parametrize("bad", [-0.1, 1, 1.0, 1.5, float("nan"), float("inf"), -np.inf, "x", "0.1", True, None, [0.1]])
def test_bad_dropout_is_rejected_with_its_name_and_range(bad):
    for build in (
        lambda: make_config("ring", comm_dropout=bad),
        lambda: ptc_env.parallel_env(scenario="ring", comm_dropout=bad),
        lambda: make_config("ring").replace(comm_dropout=bad),
        lambda: BatchSim(graph=graphs.ring(3), order=2, dt=1e-2, comm_dropout=bad),
        lambda: check_comm_dropout(bad),
    ):
        with pytest.raises(ERRORS, match=r"comm_dropout must be a probability in \[0, 1\)") as exc:
            build()
        assert isinstance(exc.value, ValueError)  # a ConfigTypeError is a ValueError too


@pytest.mark.parametrize(
    "ok,expect",
    [(0, 0.0), (0.5, 0.5), (np.float32(0.25), 0.25), (np.int64(0), 0.0), (float(np.nextafter(1.0, 0)), None)],
)
def test_good_dropout_values(ok, expect):
    cfg = make_config("ring", comm_dropout=ok)
    assert type(cfg.comm_dropout) is float
    assert cfg.comm_dropout == (float(ok) if expect is None else expect)
    env = ptc_env.parallel_env(config=cfg, dt=1e-2, max_cycles=3)
    env.reset(seed=0)
    obs, *_ = env.step({a: np.zeros(1) for a in env.agents})
    assert all(np.isfinite(o).all() for o in obs.values())
