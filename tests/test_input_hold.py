"""The actuator's hold (``input_hold``): u computed at the sample and held over the period, against an
independent integration; integrator chains unchanged; the compiled loop against numpy; validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ptc_env import graphs
from ptc_env.config import make_config
from ptc_env.core import BatchSim
from ptc_env.dynamics import paper_agents


def _sim(**kw) -> BatchSim:
    base = dict(graph=graphs.paper_g2(), order=3, dt=0.05, substeps=50, integrator="rk4", comm_delay=0,
                agents=paper_agents(8), n_envs=2)  # fmt: skip
    return BatchSim(**{**base, **kw})


@pytest.mark.parametrize("integrator,substeps", [("exact", 1), ("rk4", 10), ("euler", 5)])
def test_integrator_chains_hold_the_same_input_either_way(integrator, substeps):
    """For f = 0, g = 1 the held u is v: both holds give the same states, bit for bit."""
    kw = dict(agents=None, integrator=integrator, substeps=substeps)
    a, b = _sim(**kw, input_hold="v"), _sim(**kw, input_hold="u")
    a.reset(seeds=[1, 2])
    b.reset(seeds=[1, 2])
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 2, 8))
    for act in actions:
        a.step(act)
        b.step(act)
        np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.physical_input(), b.physical_input())


def test_a_held_step_matches_an_independent_integration():
    """One control period from the same state: RK4 at h = 1 ms against solve_ivp (rtol 1e-12) of
    x_n' = f_i(x_i) + g_i u_i(k) with u_i(k) = (v_i - f_i(x_i(t_k))) / g_i computed at the sample."""
    sim = _sim(input_hold="u", n_envs=1)
    sim.reset(seeds=[3])
    rng = np.random.default_rng(4)
    for _ in range(5):
        sim.step(rng.uniform(-1, 1, (1, 8)))
    x0, v = sim.x[0].copy(), rng.uniform(-1, 1, 8)
    sim.step(v[None])  # comm_delay = 0: the v the plant gets is the loop's solution
    v_applied = sim.v[0]
    models = paper_agents(8)
    u = models.physical_input(x0[:, :, None], v_applied[:, None])[:, 0]
    np.testing.assert_allclose(sim.physical_input()[0], u, rtol=0, atol=1e-15)

    def rhs(_t, y):
        x = y.reshape(8, 3)
        f, g = models.f_g(x[:, :, None])
        return np.column_stack([x[:, 1], x[:, 2], f[:, 0] + g[:, 0] * u]).ravel()

    ref = solve_ivp(rhs, (0.0, 0.05), x0.ravel(), method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(sim.x[0].ravel(), ref, rtol=0, atol=1e-10)
    # ... and the continuous transformation (v held) is a different plant over the same period
    cont = _sim(input_hold="v", n_envs=1)
    cont.reset(seeds=[3])
    rng = np.random.default_rng(4)
    for _ in range(5):
        cont.step(rng.uniform(-1, 1, (1, 8)))
    cont.step(v[None])
    assert np.abs(cont.x[0].ravel() - ref).max() > 1e-6


def test_the_compiled_loop_agrees_with_numpy_over_an_episode():
    from ptc_env.disturbances import make_disturbance

    kw = dict(input_hold="u", disturbance=make_disturbance("paper"), dt=0.1, substeps=20)
    fast, ref = _sim(**kw), _sim(**kw, backend="numpy")
    assert ref.backend == "numpy"
    fast.reset(seeds=[5, 6])
    ref.reset(seeds=[5, 6])
    for act in np.random.default_rng(1).uniform(-1, 1, (60, 2, 8)):
        fast.step(act)
        ref.step(act)
    np.testing.assert_allclose(fast.x, ref.x, rtol=1e-12, atol=1e-12)


def test_holding_u_is_what_breaks_the_exact_sampled_plan():
    """The sampled TBG plan lands at the floating-point floor with the continuous transformation, and
    misses by orders of magnitude more when the actuator holds u (the drift of f_i within the period)."""
    import ptc_env
    from baselines import make_policy

    errors = {}
    for hold in ("v", "u"):
        cfg = make_config("paper_g2", dt=0.05, integrator="rk4", substeps=50, comm_delay=0, t_f=5.0, horizon=5.0,
                          initial_state="uniform", input_hold=hold)  # fmt: skip
        env = ptc_env.parallel_env(config=cfg)
        (traj,) = ptc_env.rollouts(env, make_policy("tbg_sampled", env), seeds=[500_000])
        errors[hold] = np.linalg.norm(traj.e[100]) / np.linalg.norm(traj.e[0])
    assert errors["v"] < 1e-9
    assert errors["u"] > 1e3 * errors["v"] and errors["u"] > 1e-7


@pytest.mark.parametrize("bad", ["w", "", None, 1, "U"])
def test_bad_hold_is_rejected_with_its_name_and_choices(bad):
    with pytest.raises((ValueError, TypeError), match="input_hold"):
        make_config("paper_g2", input_hold=bad)
