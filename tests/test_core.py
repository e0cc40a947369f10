"""The batched core: accuracy against solve_ivp, batch-size independence, the Lemma, buffering, errors."""

import numpy as np
import pytest

from ptc_env import graphs
from ptc_env.core import BatchSim
from ptc_env.disturbances import BoundedRandom, FunctionDisturbance, PaperDisturbance, Sinusoid
from ptc_env.dynamics import Leader, paper_agents, with_mismatch
from ptc_env.reference import chain_feedback as feedback
from ptc_env.reference import solve_ivp_reference

N_PAPER = 8


def make_sim(integrator, dt, *, plant=None, disturbance=None, n_envs=1, substeps=1):
    x0 = np.random.default_rng(1).uniform(-1, 1, (N_PAPER, 3))
    sim = BatchSim(
        graph=graphs.paper_g2(),
        order=3,
        dt=dt,
        substeps=substeps,
        integrator=integrator,
        agents=paper_agents(),
        plant=plant,
        disturbance=disturbance,
        initial_state=x0,
        n_envs=n_envs,
    )
    sim.seed(0)
    sim.reset()
    return sim


def reference_closed_loop(sim: BatchSim, T: float):
    return solve_ivp_reference(sim, feedback, T)


def run_core(sim: BatchSim, T: float):
    for _ in range(int(round(T / sim.dt))):
        sim.step(feedback(sim.x - sim.x_leader[:, None, :]))
    return sim.x[0].copy()


def test_exact_integrator_is_exact_for_the_linearized_chain():
    """Plant = nominal: x_n' = v exactly, so the ZOH transition matches solve_ivp to its tolerance."""
    sim = make_sim("exact", 1e-2)
    ref = reference_closed_loop(sim, 0.5)
    np.testing.assert_allclose(run_core(sim, 0.5), ref, atol=1e-10)


@pytest.mark.parametrize("integrator,order", [("euler", 1), ("rk4", 4)])
def test_convergence_order_under_mismatch_and_disturbance(integrator, order):
    """With model mismatch and the paper's disturbance the derivative is state and time dependent:
    the error against solve_ivp falls like h^order (measured between dt = 1e-2 and 2.5e-3)."""
    nominal = paper_agents()
    plant = with_mismatch(nominal, f_scale=1.3, g_scale=0.8, f_offset=0.2)
    errs = []
    for dt in (1e-2, 2.5e-3):
        sim = make_sim("euler", 1e-2, plant=plant, disturbance=PaperDisturbance())  # sampled-data loop at 1e-2
        ref = reference_closed_loop(sim, 0.3)
        sim2 = make_sim(integrator, 1e-2, plant=plant, disturbance=PaperDisturbance(), substeps=int(round(1e-2 / dt)))
        errs.append(np.abs(run_core(sim2, 0.3) - ref).max())
    ratio = errs[0] / errs[1]
    assert ratio == pytest.approx(4.0**order, rel=0.35), (errs, ratio)


def test_exact_integrator_first_order_under_time_varying_disturbance():
    """The ZOH transition holds rho over a physics step: exact for constant rho, O(h) otherwise."""
    errs = []
    for substeps in (1, 4):
        sim = make_sim("exact", 1e-2, disturbance=PaperDisturbance(), substeps=substeps)
        ref = reference_closed_loop(sim, 0.3)
        errs.append(np.abs(run_core(sim, 0.3) - ref).max())
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.2)


@pytest.mark.parametrize(
    "graph,disturbance,integrator,substeps",
    [
        (graphs.random_spanning_tree(8, extra_edges=5, seed=3), PaperDisturbance(), "euler", 1),
        (graphs.paper_g1(), Sinusoid(), "rk4", 2),
        (graphs.ring(300), BoundedRandom(), "exact", 3),  # CSR coupling
        (graphs.path(5), None, "euler", 1),
    ],
)
def test_batch_equals_separate_runs_bit_for_bit(graph, disturbance, integrator, substeps):
    B = 4
    seeds = [11, 12, 13, 14]
    kw = dict(graph=graph, order=3, dt=1e-2, substeps=substeps, integrator=integrator, disturbance=disturbance)
    batched = BatchSim(n_envs=B, **kw)
    batched.reset(seeds=seeds)
    singles = [BatchSim(n_envs=1, **kw) for _ in range(B)]
    for s, seed in zip(singles, seeds):
        s.reset(seeds=[seed])
    for _ in range(60):
        batched.step(feedback(batched.leader_relative_state()) + 0.3 * batched.neighbour_input)
        for s in singles:
            s.step(feedback(s.leader_relative_state()) + 0.3 * s.neighbour_input)
    for b, s in enumerate(singles):
        assert np.array_equal(batched.x[b], s.x[0])
        assert np.array_equal(batched.e[b], s.e[0])
        assert np.array_equal(batched.neighbour_input[b], s.neighbour_input[0])


def test_int_seed_gives_seed_plus_index():
    kw = dict(graph=graphs.ring(6), order=2, dt=1e-2, disturbance=PaperDisturbance())
    batched = BatchSim(n_envs=3, **kw)
    batched.seed(100)
    batched.reset()
    single = BatchSim(n_envs=1, **kw)
    single.reset(seeds=[102])
    assert np.array_equal(batched.x[2], single.x[0])


@pytest.mark.parametrize("seed", range(8))
def test_lemma_zero_error_means_consensus(seed):
    """Lemma 1: e^f = 0 implies x_i = x_l. The core's e^f is -((L+M) (x) I) x + (b (x) I) x_l; inverting it
    recovers x, and at e^f = 0 that is 1 (x) x_l."""
    g = graphs.random_spanning_tree(12, extra_edges=seed, seed=seed)
    rng = np.random.default_rng(seed)
    x0 = rng.normal(size=(12, 3))
    xl = rng.normal(size=3)
    sim = BatchSim(graph=g, order=3, dt=1e-3, leader=Leader(xl), initial_state=x0)
    sim.reset()
    Lp = np.asarray(g.pinned_laplacian, dtype=float)
    b = g.leader_weights
    x_back = np.linalg.solve(Lp, b[:, None] * xl[None, :] - sim.e[0])
    np.testing.assert_allclose(x_back, x0, atol=1e-10)
    x_at_zero = np.linalg.solve(Lp, b[:, None] * xl[None, :])
    np.testing.assert_allclose(x_at_zero, np.tile(xl, (12, 1)), atol=1e-12)
    # and the core agrees: at x = 1 (x) x_l its error is zero
    sim.reset(x0=np.tile(xl, (1, 12, 1)))
    np.testing.assert_allclose(sim.e[0], 0.0, atol=1e-12)


def test_consensus_error_matches_the_papers_sum():
    g = graphs.paper_g1()
    rng = np.random.default_rng(0)
    x = rng.normal(size=(8, 3))
    sim = BatchSim(graph=g, order=3, dt=1e-3, initial_state=x)
    sim.reset()
    A, b, xl = g.adjacency, g.leader_weights, sim.leader.x0
    e = np.array([sum(A[i, j] * (x[j] - x[i]) for j in range(8)) - b[i] * (x[i] - xl) for i in range(8)])
    np.testing.assert_allclose(sim.e[0], e, atol=1e-14)


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_buffer_delivers_inputs_comm_delay_steps_late(delay):
    g = graphs.paper_g2()
    sim = BatchSim(graph=g, order=3, dt=1e-3, comm_delay=delay)
    sim.reset()
    history = []
    rng = np.random.default_rng(0)
    for _ in range(6):
        v = rng.normal(size=(1, 8))
        sim.step(v)
        history.append(v[0])
        k = len(history)
        expected = g.adjacency @ history[k - delay] if k >= delay else np.zeros(8)
        np.testing.assert_allclose(sim.neighbour_input[0], expected, atol=1e-14)


def test_instantaneous_communication_solves_the_loop():
    """comm_delay=0: v_i = a_i + beta_i^{-1} sum_j a_ij v_j with the same-step v_j (Remark 3's loop)."""
    g = graphs.paper_g1()  # undirected: the loop has cycles
    sim = BatchSim(graph=g, order=3, dt=1e-3, comm_delay=0)
    sim.reset()
    a = np.random.default_rng(0).normal(size=(1, 8))
    sim.step(a)
    v = sim.v[0]
    np.testing.assert_allclose(v, a[0] + (g.adjacency @ v) / g.beta, atol=1e-13)
    assert np.all(sim.neighbour_input == 0)


def test_raw_input_mode_applies_u_to_the_plant():
    agents = paper_agents()
    x0 = np.random.default_rng(2).normal(size=(8, 3))
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=1e-3, agents=agents, initial_state=x0, action_mode="u")
    sim.reset()
    u = np.random.default_rng(3).normal(size=(1, 8))
    sim.step(u)
    f, g = agents.f_g(x0[:, :, None])
    np.testing.assert_allclose(sim.x[0, :, 2], x0[:, 2] + 1e-3 * (f[:, 0] + g[:, 0] * u[0]), atol=1e-15)
    np.testing.assert_allclose(sim.v[0], f[:, 0] + g[:, 0] * u[0])  # what neighbours receive


def test_physical_input_inverts_the_normal_form():
    """u = (v - f(x)) / g(x) (eq. CLtransformation): f + g u gives v back, an integrator's u is its v bit for bit
    (-0.0 and non-finite values included), and the plant's own physical input is that of its last step."""
    agents = paper_agents()
    rng = np.random.default_rng(4)
    x = rng.normal(size=(8, 3, 5))
    v = rng.normal(size=(8, 5))
    v[1, 0], v[3, 1], v[5, 2] = -0.0, np.inf, np.nan  # integrators (followers 2, 4, 6)
    u = agents.physical_input(x, v)
    f, g = agents.f_g(x)
    finite = np.isfinite(v)
    np.testing.assert_allclose((f + g * u)[finite], v[finite], rtol=1e-14, atol=1e-14)
    integ = np.arange(8) % 2 == 1
    assert u[integ].tobytes() == v[integ].tobytes()
    assert not np.shares_memory(u, v)
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=1e-3, agents=agents, initial_state=x[:, :, 0], n_envs=2)
    sim.reset()
    sim.step(rng.normal(size=(2, 8)))
    fn, gn = agents.f_g(sim.x.transpose(1, 2, 0))
    np.testing.assert_array_equal(sim.physical_input(), ((sim.v.T - fn) / gn).T)


def test_most_steps_follows_steps_and_resets():
    sim = BatchSim(graph=graphs.path(2), order=1, dt=0.1, n_envs=3)
    sim.reset()
    for k in range(4):
        assert sim.most_steps == int(sim.steps.max()) == k
        sim.step(np.zeros((3, 2)))
    sim.reset([0, 2])  # the others keep their count
    assert sim.most_steps == int(sim.steps.max()) == 4
    sim.reset([1])
    assert sim.most_steps == 0


def test_clipping_and_bad_actions():
    sim = BatchSim(graph=graphs.path(3), order=2, dt=1e-3, action_bound=2.0)
    sim.reset()
    sim.step(np.array([[5.0, -1.0, -7.0]]))
    np.testing.assert_array_equal(sim.v[0], [2.0, -1.0, -2.0])
    np.testing.assert_array_equal(sim.clipped[0], [True, False, True])
    with pytest.raises(ValueError, match=r"non-finite action for follower_1 \(env 0\)"):
        sim.step(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="action must have shape"):
        sim.step(np.zeros((1, 4)))


def test_divergence_is_flagged_per_environment_and_reset_clears_it():
    sim = BatchSim(graph=graphs.path(2), order=1, dt=1.0, n_envs=2)
    sim.reset()
    sim.step(np.array([[1e300, 0.0], [0.0, 0.0]]))
    sim.step(np.array([[1e300, 0.0], [0.0, 0.0]]))
    np.testing.assert_array_equal(sim.diverged(1e6), [True, False])
    assert np.isfinite(sim.x[1]).all()  # the other environment is untouched
    sim.reset([0])
    assert not sim.diverged(1e6).any()


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(order=0), "order"),
        (dict(dt=0.0), "dt"),
        (dict(substeps=0), "substeps"),
        (dict(integrator="midpoint"), "integrator"),
        (dict(comm_delay=-1), "comm_delay"),
        (dict(action_mode="w"), "action_mode"),
        (dict(n_envs=0), "n_envs"),
        (dict(initial_state=np.zeros((3, 2))), "initial_state"),
    ],
)
def test_constructor_validation(kwargs, match):
    base = dict(graph=graphs.path(4), order=3, dt=1e-3)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        BatchSim(**base)


def test_user_callable_disturbance_and_leader_input():
    """A moving leader (u_l = 1) and rho(t) = t for every agent: with v = 0 and exact ZOH, both follow
    closed forms: x_l1 = t^2/2 - 1 for n = 2; x_i2(t) = x_i2(0) + t^2/2 (rho held over each step -> O(h))."""
    sim = BatchSim(
        graph=graphs.path(3),
        order=2,
        dt=1e-3,
        integrator="exact",
        leader=Leader(np.array([-1.0, 0.0]), lambda t: np.ones_like(t)),
        disturbance=FunctionDisturbance(lambda t: t[:, None] * np.ones((1, 3))),
        initial_state=np.zeros((3, 2)),
    )
    sim.reset()
    for _ in range(1000):
        sim.step(np.zeros((1, 3)))
    np.testing.assert_allclose(sim.x_leader[0], [0.5 - 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(sim.x[0, :, 1], 0.5, atol=2e-3)
    np.testing.assert_allclose(sim.rho[0], 0.999, atol=1e-12)
