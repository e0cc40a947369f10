"""Persistent link outages (``comm_recovery``): the two-state chain's statistics, its start, seeding, batching
through block refills, copies, and the validation of the field."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import ptc_env
from ptc_env import graphs, links
from ptc_env.config import make_config
from ptc_env.core import BatchSim


def _losses(p: float, r: float, steps: int, B: int = 4, seed: int = 0, delay: int = 1) -> np.ndarray:
    """The loss pattern ``(steps, links, B)`` of a BatchSim on G2 under zero actions."""
    sim = BatchSim(graph=graphs.paper_g2(), order=2, dt=1e-2, comm_delay=delay, comm_dropout=p, comm_recovery=r,
                   n_envs=B)  # fmt: skip
    sim.reset(seeds=list(range(seed, seed + B)))
    out = []
    for _ in range(steps):
        sim.step(np.zeros((B, 8)))
        out.append(sim.dropped.T.copy() if sim.dropped.shape[0] == B else sim.dropped.copy())
    return np.stack(out)


def _runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive losses of every link and environment (a run cut by the end counts)."""
    lengths = []
    for series in lost.reshape(lost.shape[0], -1).T:
        edges = np.diff(np.concatenate([[0], series.astype(int), [0]]))
        lengths += list(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))
    return np.array(lengths)


@pytest.mark.parametrize("p,r", [(0.05, 0.1), (0.2, 0.5), (0.1, 1.0)])
def test_outage_statistics_match_the_two_state_chain(p, r):
    """The share of time down is p / (p + r) and an outage lasts 1/r steps on average (geometric lengths)."""
    lost = _losses(p, r, 3000)
    n = lost[200:].size  # past the start, where the chain is near its stationary law
    down = lost[200:].mean()
    se = np.sqrt(down * (1 - down) / n) * np.sqrt((2 - p - r) / (p + r))  # the chain's correlation inflates it
    assert abs(down - p / (p + r)) < 5 * se + 1e-3
    lengths = _runs(lost)
    assert abs(lengths.mean() - 1 / r) <= 6 * np.sqrt((1 - r) / r**2 / lengths.size)
    # recovery 1 is independent losses in distribution: no two consecutive losses are more likely than p^2
    if r == 1.0:
        assert lengths.max() == 1


def test_every_link_starts_an_episode_working():
    """At a reset the chain restarts with all links up: the first step's losses are Bernoulli(p), not the
    chain's stationary share (here p = 0.05 against a stationary 0.33)."""
    first = np.concatenate([_losses(0.05, 0.1, 1, B=50, seed=s)[0].ravel() for s in range(8)])
    assert first.mean() < 0.12


@pytest.mark.parametrize("steps", [5, 1023, 1024, 1025, 2048])
def test_a_reseeded_episode_repeats_whatever_the_draw_block_position(steps):
    """A reset with a seed replays that seed's losses wherever the block of draws stands, at its last row
    included (the next refill then starts the new episode's chain with every link working)."""

    def sim():
        s = BatchSim(graph=graphs.paper_g1(), order=2, dt=1e-2, comm_delay=1, comm_dropout=0.3, comm_recovery=0.05,
                     n_envs=1)  # fmt: skip
        s.reset(seeds=[3])
        return s

    used, fresh = sim(), sim()
    for _ in range(steps):
        used.step(np.zeros((1, 8)))
    used.reset(seeds=[7])
    fresh.reset(seeds=[7])
    for _ in range(40):
        used.step(np.zeros((1, 8)))
        fresh.step(np.zeros((1, 8)))
        assert np.array_equal(used.dropped, fresh.dropped)


def test_independent_losses_are_unchanged_by_the_recovery_field():
    """comm_recovery=None is the independent model, bit for bit: the draws are the documented ones."""
    a = _losses(0.3, None, 50)  # type: ignore[arg-type]
    sim = BatchSim(graph=graphs.paper_g2(), order=2, dt=1e-2, comm_delay=1, comm_dropout=0.3, n_envs=4)
    assert sim.comm_recovery is None and sim._links.recovery is None
    sim.reset(seeds=[0, 1, 2, 3])
    for k in range(50):
        sim.step(np.zeros((4, 8)))
        np.testing.assert_array_equal(sim.dropped.T if sim.dropped.shape[0] == 4 else sim.dropped, a[k])


@pytest.mark.parametrize("delay", [1, 0])
def test_batch_equals_separate_sims_through_resets_and_block_refills(delay, monkeypatch):
    """Three environments together equal three alone, with one reseeded mid-episode, for the default block
    and for a block of 7 steps (the chain goes on across a refill from the last row it drew)."""
    kw = dict(graph=graphs.paper_g2(), order=2, dt=1e-2, comm_delay=delay, comm_dropout=0.1, comm_recovery=0.2)
    actions = np.random.default_rng(3).uniform(-1, 1, (40, 3, 8))

    def batched():
        sim = BatchSim(**kw, n_envs=3)
        sim.reset(seeds=[5, 6, 7])
        rows = []
        for k, a in enumerate(actions):
            if k == 17:
                sim.reset([1], seeds=[99])
            sim.step(a)
            rows.append(sim.v.copy())
        return np.stack(rows)

    def separate():
        sims = [BatchSim(**kw, n_envs=1) for _ in range(3)]
        for s, sim in zip([5, 6, 7], sims, strict=True):
            sim.reset(seeds=[s])
        rows = []
        for k, a in enumerate(actions):
            if k == 17:
                sims[1].reset(seeds=[99])
            for b, sim in enumerate(sims):
                sim.step(a[b : b + 1])
            rows.append(np.concatenate([sim.v for sim in sims]))
        return np.stack(rows)

    ref = separate()
    np.testing.assert_array_equal(batched(), ref)
    n_links = int(np.count_nonzero(graphs.paper_g2().adjacency))
    monkeypatch.setattr(links, "_DROP_BLOCK_BOOLS", 7 * 3 * n_links)
    assert BatchSim(**kw, n_envs=3)._links._block.shape[0] == 7
    np.testing.assert_array_equal(batched(), ref)


def test_a_pickled_env_continues_its_outages_bit_for_bit():
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-2, comm_delay=0, comm_dropout=0.1, comm_recovery=0.2,
                               max_cycles=300)  # fmt: skip
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step({a: rng.uniform(-1, 1, 1) for a in env.agents})
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(80):
        act = {a: rng.uniform(-1, 1, 1) for a in env.agents}
        o1, *_ = env.step(act)
        o2, *_ = twin.step(act)
        np.testing.assert_array_equal(o1["follower_3"], o2["follower_3"])
    np.testing.assert_array_equal(env.sim.dropped, twin.sim.dropped)


@pytest.mark.parametrize("bad", [0, 0.0, -0.1, 1.5, float("nan"), "0.5", True])
def test_bad_recovery_is_rejected_with_its_name_and_range(bad):
    with pytest.raises((ValueError, TypeError), match="comm_recovery"):
        make_config("paper_g2", comm_dropout=0.1, comm_recovery=bad)


def test_recovery_needs_dropouts():
    with pytest.raises(ValueError, match="comm_recovery=0.5 needs comm_dropout > 0"):
        make_config("paper_g2", comm_recovery=0.5)
    assert make_config("paper_g2", comm_dropout=0.1, comm_recovery=1).comm_recovery == 1.0
