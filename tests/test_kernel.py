"""The compiled substep loop against the numpy reference: whole episodes of every built-in model, disturbance,
integrator, action mode, delay and dropout setting, the shipped tasks, and which path a configuration takes."""

import itertools
import pickle

import numpy as np
import pytest

from ptc_env import graphs, kernel
from ptc_env.config import build_sim
from ptc_env.core import BatchSim
from ptc_env.disturbances import BoundedRandom, Constant, FunctionDisturbance, NoDisturbance, PaperDisturbance, Sinusoid
from ptc_env.dynamics import AgentModels, Leader, NormalForm, integrator_chain, paper_agents, with_mismatch
from ptc_env.tasks import get_task, list_tasks

compiled = pytest.mark.skipif(not kernel.available(), reason="numba is not installed")

N = 8
MODELS = {
    "integrator": (integrator_chain(N), None),
    "paper": (paper_agents(N), None),
    "paper_mismatch": (paper_agents(N), with_mismatch(paper_agents(N), f_scale=1.2, g_scale=0.8, f_offset=0.1)),
    "integrator_mismatch": (integrator_chain(N), with_mismatch(integrator_chain(N), g_scale=0.9, f_offset=0.05)),
}
DISTURBANCES = {
    "none": NoDisturbance(),
    "paper": PaperDisturbance(),
    "constant": Constant(0.3),
    "sinusoid": Sinusoid(amplitude=0.4, bias=0.1),
    "bounded_random": BoundedRandom(bound_=0.6, components=3),
}
TOL = 1e-12  # relative to the episode's state scale


def episode(backend, *, steps=30, seed=3, **kw):
    """States ``(steps + 1, B, N, n)`` of one episode closed by a stabilizing local feedback plus a seeded dither."""
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=0.05, n_envs=3, action_bound=20.0, backend=backend,
                   initial_state=lambda rng: rng.uniform(-1, 1, (N, 3)), **kw)  # fmt: skip
    sim.seed(seed)
    sim.reset()
    dither = np.random.default_rng(seed).normal(0.0, 0.3, (steps, 3, N))
    xs = [sim.x.copy()]
    for k in range(steps):
        e = sim.e
        v = (sim.neighbour_input + 1.0 * e[..., 0] + 2.0 * e[..., 1] + 1.5 * e[..., 2]) / sim.beta + dither[k]
        sim.step(np.clip(v, -20.0, 20.0))
        xs.append(sim.x.copy())
    return np.array(xs), sim


def relative_gap(a, b):
    assert np.all(np.isfinite(a)), "the reference episode must stay finite for the comparison to mean anything"
    return float(np.abs(a - b).max() / max(1.0, np.abs(a).max()))


@compiled
@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("action_mode", ["v", "u"])
def test_compiled_equals_numpy_for_every_builtin_combination(model, action_mode):
    agents, plant = MODELS[model]
    delays = (1, 2) if action_mode == "u" else (0, 1, 2)
    combos = list(itertools.product(DISTURBANCES, ("euler", "rk4", "exact"), delays))
    for c, (dist, integrator, delay) in enumerate(combos):
        kw = dict(agents=agents, plant=plant, disturbance=DISTURBANCES[dist], integrator=integrator, substeps=3,
                  comm_delay=delay, comm_dropout=0.3 if c % 2 else 0.0, action_mode=action_mode)  # fmt: skip
        ref, sim_ref = episode("numpy", **kw)
        got, sim = episode("numba", **kw)
        assert (sim_ref.backend, sim.backend) == ("numpy", "numba")
        assert relative_gap(ref, got) <= TOL, (model, action_mode, dist, integrator, delay)
        np.testing.assert_allclose(sim.v, sim_ref.v, rtol=0, atol=TOL * max(1.0, np.abs(sim_ref.v).max()))


@compiled
@pytest.mark.parametrize("name", list_tasks())
def test_every_task_takes_the_compiled_path_and_matches_numpy_over_a_whole_episode(name, monkeypatch):
    config = get_task(name).make_config()
    runs = {}
    for backend in ("numpy", "auto"):
        monkeypatch.setenv("PTC_ENV_BACKEND", backend)
        sim = build_sim(config, n_envs=2)
        sim.seed(11)
        sim.reset()
        xs = []
        for _ in range(int(round(config.horizon / config.dt))):
            e = sim.e
            sim.step((sim.neighbour_input + 2.0 * e[..., 0] + 3.0 * e[..., 1] + 2.0 * e[..., 2]) / sim.beta)
            xs.append(sim.x.copy())
        runs[backend] = (np.array(xs), sim.backend)
    assert runs["auto"][1] == "numba" and runs["numpy"][1] == "numpy"
    assert relative_gap(runs["numpy"][0], runs["auto"][0]) <= TOL


@compiled
def test_a_moving_leader_free_or_driven_matches_numpy():
    for leader in (Leader(np.array([-1.0, 0.5, 0.0])), Leader(np.array([-1.0, 0.0, 0.0]), u_l=np.sin)):
        for integrator in ("euler", "rk4", "exact"):
            ref, _ = episode("numpy", leader=leader, integrator=integrator, substeps=4)
            got, sim = episode("numba", leader=leader, integrator=integrator, substeps=4)
            assert sim.backend == "numba"
            assert relative_gap(ref, got) <= TOL
            assert np.abs(got[-1]).max() > 0.5  # the leader moved the followers along


@compiled
def test_user_callables_take_the_numpy_path_and_say_why():
    custom = AgentModels((NormalForm(lambda x: 0.1 * x[0], 2.0, name="mine"),), np.zeros(N, dtype=int))
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, agents=paper_agents(N), plant=custom)
    assert sim.backend == "numpy" and "agent model" in sim.backend_reason
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, disturbance=FunctionDisturbance(lambda t: 0.1 * t))
    assert sim.backend == "numpy" and "disturbance" in sim.backend_reason
    # the nominal plant cancels f and g, so a user model alone still runs compiled
    assert BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, agents=custom).backend == "numba"
    with pytest.raises(ValueError, match="backend='numba' supports the built-in"):
        BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, agents=paper_agents(N), plant=custom, backend="numba")


@compiled
def test_backend_choice_by_argument_and_environment_variable(monkeypatch):
    assert BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1).backend == "numba"
    assert BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, backend="numpy").backend == "numpy"
    monkeypatch.setenv("PTC_ENV_BACKEND", "numpy")
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1)
    assert sim.backend == "numpy" and sim.backend_reason == "numpy requested"
    monkeypatch.setenv("PTC_ENV_BACKEND", "fortran")
    with pytest.raises(ValueError, match=r"PTC_ENV_BACKEND must be one of \('auto', 'numpy', 'numba'\); got 'fortran'"):
        BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1)
    with pytest.raises(ValueError, match="backend must be one of"):
        BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, backend="gpu")


@compiled
def test_a_pickled_compiled_simulator_continues_the_same_episode():
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=0.05, substeps=5, integrator="rk4", n_envs=2,
                   agents=paper_agents(N), disturbance=BoundedRandom(), initial_state=np.ones((N, 3)))  # fmt: skip
    sim.seed(0)
    sim.reset()
    v = np.full((2, N), 0.2)
    sim.step(v)
    twin = pickle.loads(pickle.dumps(sim))
    for _ in range(10):
        sim.step(v)
        twin.step(v)
    assert twin.backend == "numba"
    np.testing.assert_array_equal(twin.x, sim.x)


def test_without_numba_everything_runs_on_numpy(monkeypatch):
    monkeypatch.setattr(kernel, "available", lambda: False)
    sim = BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, agents=paper_agents(N), disturbance=PaperDisturbance())
    assert (sim.backend, sim.backend_reason) == ("numpy", "numba not installed")
    sim.reset()
    sim.step(np.zeros((1, N)))  # the numpy path steps it
    with pytest.raises(ValueError, match="backend='numba' needs numba, which is not installed"):
        BatchSim(graph=graphs.paper_g2(), order=3, dt=0.1, backend="numba")


@compiled
def test_the_compiled_loop_solve_is_lapacks_and_lets_inf_through():
    import scipy.linalg as sla

    rng = np.random.default_rng(4)
    A = rng.uniform(-1, 1, (9, 9)) + 10.0 * np.eye(9)
    lu, piv = sla.lu_factor(A)
    rhs = rng.normal(size=(9, 5))
    out = np.empty_like(rhs)
    kernel.lu_solve(np.ascontiguousarray(lu), piv.astype(np.int32), rhs, out, 5)
    np.testing.assert_allclose(out, np.linalg.solve(A, rhs), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(out, sla.lu_solve((lu, piv), rhs), rtol=1e-14, atol=1e-16)
    rhs[3, 2] = np.inf
    kernel.lu_solve(np.ascontiguousarray(lu), piv.astype(np.int32), rhs, out, 5)
    assert not np.all(np.isfinite(out[:, 2])) and np.all(np.isfinite(out[:, [0, 1, 3, 4]]))


@compiled
@pytest.mark.parametrize("order", [1, 2, 4])
@pytest.mark.parametrize("n_envs", [1, 5])
def test_low_and_high_orders_and_a_single_environment_match_numpy(order, n_envs):
    runs = {}
    for backend in ("numpy", "numba"):
        plant = with_mismatch(integrator_chain(5), g_scale=0.7, f_offset=0.2)
        sim = BatchSim(graph=graphs.ring(5), order=order, dt=0.05, substeps=3, integrator="rk4", n_envs=n_envs,
                       disturbance=Sinusoid(), plant=plant, agents=integrator_chain(5), backend=backend,
                       initial_state=lambda rng, order=order: rng.normal(size=(5, order)))  # fmt: skip
        sim.seed(2)
        sim.reset()
        xs = []
        for _ in range(40):
            sim.step(np.clip(sim.neighbour_input + sim.e[..., 0], -5, 5) / sim.beta)
            xs.append(sim.x.copy())
        runs[backend] = np.array(xs)
    assert relative_gap(runs["numpy"], runs["numba"]) <= TOL
