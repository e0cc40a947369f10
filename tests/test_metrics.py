"""Tests of ptc_env.metrics against closed forms and invariants."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ptc_env import metrics as M
from ptc_env.trajectory import Trajectory


def make_traj(
    t: np.ndarray,
    e: np.ndarray | None = None,
    v: np.ndarray | None = None,
    rewards: np.ndarray | None = None,
    *,
    t_f: float | None = None,
    dt: float | None = None,
    diverged: bool = False,
    n_agents: int | None = None,
    order: int = 2,
) -> Trajectory:
    """A synthetic Trajectory; missing arrays are zeros of the right shape."""
    t = np.asarray(t, dtype=float)
    T = t.shape[0] - 1
    if n_agents is None:
        if e is not None:
            n_agents = np.asarray(e).shape[1]
        elif v is not None:
            n_agents = np.asarray(v).shape[1]
        else:
            n_agents = 1
    if e is None:
        e = np.zeros((T + 1, n_agents, order))
    e = np.asarray(e, dtype=float)
    n = e.shape[2]
    if v is None:
        v = np.zeros((T, n_agents))
    if rewards is None:
        rewards = np.zeros((T, n_agents))
    return Trajectory(
        t=t,
        x=np.zeros((T + 1, n_agents, n)),
        x_leader=np.zeros((T + 1, n)),
        e=e,
        v=np.asarray(v, dtype=float),
        rho=np.zeros((T, n_agents)),
        rewards=np.asarray(rewards, dtype=float),
        t_f=float(t[-1]) if t_f is None else float(t_f),
        dt=float(t[1] - t[0]) if dt is None and T > 0 else float(dt or 0.0),
        agents=tuple(f"follower_{i}" for i in range(n_agents)),
        diverged=diverged,
    )


def grid(t_end: float, dt: float) -> np.ndarray:
    return np.arange(int(round(t_end / dt)) + 1) * dt


# ----------------------------------------------------------------- error norms


def test_error_norms_of_known_vectors():
    t = np.array([0.0, 1.0])
    e = np.array([[[3.0, 4.0], [0.0, 12.0]], [[0.0, 0.0], [1.0, 0.0]]])
    tr = make_traj(t, e)
    np.testing.assert_allclose(M.error_norms(tr), [[5.0, 12.0], [0.0, 1.0]])
    np.testing.assert_allclose(M.overall_error_norm(tr), [13.0, 1.0])
    per, overall = M.error_at(tr, 0.0)
    np.testing.assert_allclose(per, [5.0, 12.0])
    assert overall == pytest.approx(13.0)
    per, overall = M.error_at(tr)  # default: t_f = 1
    np.testing.assert_allclose(per, [0.0, 1.0])
    assert overall == pytest.approx(1.0)


def test_overall_norm_is_stacked_vector_norm():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(7, 4, 3))
    tr = make_traj(np.arange(7.0), e)
    expected = np.array([np.linalg.norm(e[k].ravel()) for k in range(7)])
    np.testing.assert_allclose(M.overall_error_norm(tr), expected, rtol=1e-12)
    np.testing.assert_allclose(M.overall_error_norm(tr), np.sqrt((M.error_norms(tr) ** 2).sum(axis=1)), rtol=1e-12)


# ----------------------------------------------------------------- index_at


def test_index_at_on_accumulated_float_grid():
    dt = 1e-4
    t = np.concatenate([[0.0], np.cumsum(np.full(10000, dt))])  # accumulated rounding
    tr = make_traj(t, n_agents=1)
    assert t[5000] != 0.5  # the grid is genuinely off the decimal values
    assert M.index_at(tr, 0.5) == 5000
    assert M.index_at(tr, 0.3) == 3000
    assert M.index_at(tr, 1.0) == 10000
    assert M.index_at(tr, 0.0) == 0
    assert M.index_at(tr, 0.50005) == 5001  # between samples -> the next one
    assert M.index_at(tr, 0.50004) == 5001
    assert M.index_at(tr, t[-1]) == 10000


def test_index_at_beyond_record_raises_naming_time():
    tr = make_traj(grid(1.0, 0.1), n_agents=1)
    with pytest.raises(ValueError, match="time"):
        M.index_at(tr, 1.5)
    with pytest.raises(ValueError):
        M.error_at(tr, 1.2)


# ----------------------------------------------------------------- settling time


def test_settling_time_exponential_decay():
    dt = 1e-3
    t = grid(12.0, dt)
    direction = np.array([0.6, 0.8])  # unit vector
    scales = np.array([1.0, 0.1, 3.0])
    e = scales[None, :, None] * np.exp(-t)[:, None, None] * direction[None, None, :]
    tr = make_traj(t, e)
    tol = 1e-3
    # per agent: c_i exp(-t) < tol  <=>  t > ln(c_i / tol)
    expected = np.log(scales / tol)
    got = M.settling_time(tr, tol, per_agent=True)
    assert got.shape == (3,)
    assert np.all(got > expected) and np.all(got <= expected + dt + 1e-12)
    # overall: ||c|| exp(-t) < tol
    c = np.linalg.norm(scales)
    st_all = M.settling_time(tr, tol)
    assert math.log(c / tol) < st_all <= math.log(c / tol) + dt + 1e-12
    # overall norm dominates every agent's
    assert st_all >= got.max()
    # unit-scale agent alone reproduces -ln(tol)
    assert got[0] == pytest.approx(-math.log(tol), abs=dt)


def test_settling_time_dip_then_rise_takes_later_crossing():
    t = grid(4.0, 0.5)  # 0, .5, ..., 4
    norm = np.where((t >= 1.0) & (t < 2.0), 1e-6, 1.0)
    norm = np.where(t >= 3.0, 1e-6, norm)
    e = norm[:, None, None] * np.array([1.0, 0.0])[None, None, :]
    tr = make_traj(t, e)
    assert M.settling_time(tr, 1e-4) == 3.0
    np.testing.assert_array_equal(M.settling_time(tr, 1e-4, per_agent=True), [3.0])
    # tolerance above every value: settled from the start
    assert M.settling_time(tr, 10.0) == 0.0


def test_settling_time_inf_when_last_sample_not_below():
    t = grid(2.0, 0.5)
    norm = np.array([1.0, 1e-6, 1e-6, 1e-6, 1e-3])
    e = np.stack([norm, np.full_like(norm, 1e-9)], axis=1)[:, :, None]
    tr = make_traj(t, e)
    per = M.settling_time(tr, 1e-4, per_agent=True)
    assert per[0] == np.inf and per[1] == 0.0
    assert M.settling_time(tr, 1e-4) == np.inf
    # exactly at tol is not below (strict)
    assert M.settling_time(tr, 1e-3) == np.inf


def test_settling_time_nonfinite_sample_is_not_settled():
    t = grid(2.0, 0.5)
    norm = np.array([1.0, 1e-6, np.nan, 1e-6, 1e-6])
    tr = make_traj(t, norm[:, None, None])
    assert M.settling_time(tr, 1e-4) == 1.5


# ----------------------------------------------------------------- inputs


def test_input_metrics_small_exact_case():
    t = np.array([0.0, 0.5, 1.0, 1.5])
    v = np.array([[1.0, 0.0], [-2.0, 0.5], [3.0, 0.5]])
    tr = make_traj(t, v=v)
    assert M.max_abs_input(tr) == 3.0
    np.testing.assert_allclose(M.max_abs_input(tr, per_agent=True), [3.0, 0.5])
    np.testing.assert_allclose(M.input_energy(tr, per_agent=True), [7.0, 0.25])
    assert M.input_energy(tr) == pytest.approx(7.25)
    np.testing.assert_allclose(M.input_l1(tr, per_agent=True), [3.0, 0.5])
    assert M.input_l1(tr) == pytest.approx(3.5)
    np.testing.assert_allclose(M.total_variation(tr, per_agent=True), [8.0, 0.5])
    assert M.total_variation(tr) == pytest.approx(8.5)


def test_input_metrics_sinusoid_closed_forms():
    dt = 1e-3
    periods = 3
    t = grid(float(periods), dt)  # w = 2 pi: period 1
    tk = t[:-1]
    amps = np.array([2.0, -0.5])
    v = amps[None, :] * np.sin(2 * np.pi * tk)[:, None]
    tr = make_traj(t, v=v)
    a = np.abs(amps)
    # max |v| = |A| (the peaks t = 1/4 + m/2 lie on the grid)
    np.testing.assert_allclose(M.max_abs_input(tr, per_agent=True), a, rtol=1e-9)
    assert M.max_abs_input(tr) == pytest.approx(2.0, rel=1e-9)
    # int A^2 sin^2 = A^2 * periods / 2
    np.testing.assert_allclose(M.input_energy(tr, per_agent=True), a**2 * periods / 2, atol=10 * dt)
    assert M.input_energy(tr) == pytest.approx(float((a**2).sum()) * periods / 2, abs=10 * dt)
    # int |A sin| = |A| * 2/pi * periods
    np.testing.assert_allclose(M.input_l1(tr, per_agent=True), a * 2 / np.pi * periods, atol=10 * dt)
    # TV = 4 |A| per period (extremes on the grid), minus the last, unsampled, climb from
    # v(t_f - dt) = -|A| sin(2 pi dt) back to 0: within O(dt) of the continuous 4 |A| periods
    tv = M.total_variation(tr, per_agent=True)
    np.testing.assert_allclose(tv, 4 * a * periods - a * np.sin(2 * np.pi * dt), rtol=1e-9)
    np.testing.assert_allclose(tv, 4 * a * periods, atol=2 * np.pi * a.max() * dt * 1.01)
    assert M.total_variation(tr) == pytest.approx(float(tv.sum()), rel=1e-12)


def test_input_energy_uses_zero_order_hold_not_samples_times_count():
    # halving dt with the same held signal leaves the integral unchanged
    t1 = grid(1.0, 0.25)
    v1 = np.array([[1.0], [2.0], [3.0], [4.0]])
    t2 = grid(1.0, 0.125)
    v2 = np.repeat(v1, 2, axis=0)
    e1, e2 = M.input_energy(make_traj(t1, v=v1)), M.input_energy(make_traj(t2, v=v2))
    assert e1 == pytest.approx(7.5) and e2 == pytest.approx(7.5)
    # TV is unchanged by the repetition too
    assert M.total_variation(make_traj(t1, v=v1)) == M.total_variation(make_traj(t2, v=v2)) == 3.0


def test_inputs_empty_record():
    tr = make_traj(np.array([0.0]), n_agents=2, dt=0.1)
    assert M.max_abs_input(tr) == 0.0
    assert M.input_energy(tr) == 0.0
    assert M.total_variation(tr) == 0.0
    np.testing.assert_array_equal(M.max_abs_input(tr, per_agent=True), [0.0, 0.0])


# ----------------------------------------------------------------- return


def test_episode_return():
    t = grid(1.0, 0.25)
    r = np.array([[-1.0, 0.5], [-2.0, 0.5], [0.0, 1.0], [-0.5, 0.0]])
    tr = make_traj(t, rewards=r)
    np.testing.assert_allclose(M.episode_return(tr, per_agent=True), [-3.5, 2.0])
    assert M.episode_return(tr) == pytest.approx(-1.5)


# ----------------------------------------------------------------- consensus / diverged


def _decaying(t_end: float = 8.0, dt: float = 0.01, t_f: float = 5.0, **kw) -> Trajectory:
    t = grid(t_end, dt)
    # zero from t_f on, linear decay before it
    norm = np.clip(1.0 - t / t_f, 0.0, None)
    e = norm[:, None, None] * np.ones((1, 2, 2))
    return make_traj(t, e, t_f=t_f, **kw)


def test_consensus_reached_true_and_rise_after_tf_false():
    tr = _decaying()
    assert M.consensus_reached(tr)
    e = tr.e.copy()
    e[-10:] = 1.0  # rises again after t_f
    tr2 = make_traj(tr.t, e, t_f=5.0)
    assert M.error_at(tr2)[1] == 0.0  # at t_f still zero ...
    assert not M.consensus_reached(tr2)  # ... but it does not stay
    # error at t_f above tol
    tr3 = make_traj(tr.t, tr.e + 1e-3, t_f=5.0)
    assert not M.consensus_reached(tr3)
    assert M.consensus_reached(tr3, tol=1e-2)


def test_diverged_trajectory():
    t = grid(2.0, 0.1)  # ended early, before t_f = 5
    e = np.full((t.shape[0], 2, 2), 1e-9)  # even tiny errors: diverged wins
    v = np.ones((t.shape[0] - 1, 2))
    tr = make_traj(t, e, v=v, t_f=5.0, diverged=True)
    assert M.settling_time(tr, 1e-4) == np.inf
    np.testing.assert_array_equal(M.settling_time(tr, 1e-4, per_agent=True), [np.inf, np.inf])
    assert not M.consensus_reached(tr)
    s = M.summarize(tr)
    assert math.isnan(s["e_tf"])
    assert s["diverged"] == 1.0 and s["consensus_at_tf"] == 0.0
    assert s["settling_time"] == np.inf
    assert s["int_v2"] == pytest.approx(2 * 2.0)
    table = M.per_agent_table(tr)
    assert np.all(np.isnan(table["e_tf"]))
    # diverged even when t_f is inside the record
    tr_in = make_traj(t, e, t_f=1.0, diverged=True)
    assert not M.consensus_reached(tr_in)
    assert M.summarize(tr_in)["e_tf"] == pytest.approx(2e-9)


def test_tf_beyond_record_not_diverged():
    t = grid(2.0, 0.1)
    tr = make_traj(t, np.zeros((t.shape[0], 1, 2)), t_f=5.0)
    assert not M.consensus_reached(tr)
    assert math.isnan(M.summarize(tr)["e_tf"])
    assert M.summarize(tr)["settling_time"] == 0.0


# ----------------------------------------------------------------- summaries


@pytest.mark.parametrize("diverged", [False, True])
def test_summarize_equals_each_metric_on_its_own(diverged):
    """summarize reads the error norm once and hands it to every verdict: the same values as each call alone."""
    t = grid(6.0, 0.1)
    rng = np.random.default_rng(3)
    e = rng.standard_normal((t.shape[0], 3, 2)) * np.exp(-2.0 * t)[:, None, None]
    tr = make_traj(t, e, v=rng.standard_normal((t.shape[0] - 1, 3)), t_f=5.0, diverged=diverged)
    s = M.summarize(tr, tol=1e-3)
    assert s["e_tf"] == M.error_at(tr)[1] and s["e0"] == M.overall_error_norm(tr)[0]
    for eps in M.BENCHMARK_EPS:
        assert s[f"T_s_{M.eps_name(eps)}"] == M.relative_settling_time(tr, eps)
        assert s[f"success_{M.eps_name(eps)}"] == float(M.success(tr, eps))
    assert s["hold_error"] == M.hold_error(tr)
    assert s["settling_time"] == M.settling_time(tr, 1e-3)
    assert s["consensus_at_tf"] == float(M.consensus_reached(tr, 1e-3))


def test_summarize_keys_and_values():
    tr = _decaying(v=None)
    s = M.summarize(tr)
    assert list(s) == list(M.SUMMARY_KEYS)
    assert list(s)[:8] == [
        "e_tf",
        "e0",
        "T_s_1e-2",
        "T_s_1e-4",
        "success_1e-2",
        "success_1e-4",
        "hold_error",
        "settling_time",
    ]
    assert all(isinstance(x, float) for x in s.values())
    assert s["e_tf"] == 0.0 and s["hold_error"] == 0.0
    assert s["consensus_at_tf"] == 1.0 and s["diverged"] == 0.0
    # overall norm = 2 (1 - t/5) < 1e-4  <=>  t > 5 (1 - 5e-5) = 4.99975 -> first sample 5.0
    assert s["settling_time"] == pytest.approx(5.0)
    # relative: 2 (1 - t/5) <= eps * 2  <=>  t >= 5 (1 - eps): 4.95 for 1e-2 (the sample there or, by the
    # rounding of 1 - 4.95/5, the next one), 4.9995 -> 5.0 for 1e-4
    assert s["e0"] == pytest.approx(2.0)
    assert 4.95 - 1e-12 <= s["T_s_1e-2"] <= 4.96 + 1e-12 and s["T_s_1e-4"] == pytest.approx(5.0)
    assert s["success_1e-2"] == 1.0 and s["success_1e-4"] == 1.0


def test_relative_settling_success_and_hold_error_closed_form():
    t = grid(6.0, 0.1)
    # ||e^f(t)|| = 3 exp(-t): below eps * 3 from t = ln(1/eps) on; a bump of 0.5 at t = 5.5
    norm = 3.0 * np.exp(-t)
    norm[55] = 0.5
    e = np.zeros((t.size, 1, 2))
    e[:, 0, 0] = norm
    tr = make_traj(t, e, t_f=5.0)
    # the bump at 5.5 is above 0.01 * 3 = 0.03: T_s(1e-2) is the sample after it
    assert M.relative_settling_time(tr, 1e-2) == pytest.approx(5.6)
    assert not M.success(tr, 1e-2)
    assert M.hold_error(tr) == pytest.approx(0.5)
    e[55, 0, 0] = 3.0 * np.exp(-5.5)
    tr = make_traj(t, e, t_f=5.0)
    assert M.relative_settling_time(tr, 1e-2) == pytest.approx(np.ceil(10 * np.log(100)) / 10)  # 4.7
    assert M.success(tr, 1e-2)
    assert M.relative_settling_time(tr, 1e-4) == math.inf  # 3e-4 needs t >= 9.2 > horizon
    assert not M.success(tr, 1e-4)
    assert M.hold_error(tr) == pytest.approx(3.0 * np.exp(-5.0))
    # t_f beyond the record: no success, nan hold error; a diverged episode: inf everywhere
    late = make_traj(t, e, t_f=7.0)
    assert not M.success(late, 1e-2) and math.isnan(M.hold_error(late))
    bad = make_traj(t, e, t_f=5.0, diverged=True)
    assert M.relative_settling_time(bad, 1e-2) == math.inf and M.hold_error(bad) == math.inf


def test_physical_input_metrics_read_u_and_fall_back_to_v():
    t = grid(1.0, 0.25)
    v = np.array([[1.0], [-2.0], [3.0], [0.5]])
    tr = make_traj(t, None, v=v)
    for f in (M.max_abs_input, M.input_energy, M.total_variation, M.input_l1):
        assert f(tr, signal="u") == f(tr)  # no u recorded: u = v
    tr = dataclasses.replace(tr, u=2.0 * v)
    assert M.max_abs_input(tr, signal="u") == 6.0
    assert M.input_energy(tr, signal="u") == pytest.approx(4 * (1 + 4 + 9 + 0.25) * 0.25)
    assert M.total_variation(tr, signal="u") == pytest.approx(2 * (3 + 5 + 2.5))
    with pytest.raises(ValueError, match="signal"):
        M.input_energy(tr, signal="w")


def test_recorded_u_is_the_input_transformation_of_the_paper_agents():
    import ptc_env
    from baselines.registry import make_policy

    env = ptc_env.parallel_env(scenario="paper_g2", dt=0.05, integrator="exact", comm_delay=0, horizon=6.0)
    tr = ptc_env.rollout(env, make_policy("tbg_sampled", env), seed=0)
    f, g = env.sim.agents.f_g(np.ascontiguousarray(tr.x[:-1].transpose(1, 2, 0)))  # (N, T) each
    np.testing.assert_allclose(tr.u, ((tr.v.T - f) / g).T, rtol=1e-12, atol=1e-12)
    assert not np.allclose(tr.u, tr.v)  # the paper's agents have nonlinear f_i, g_i
    d = ptc_env.rollout(env, lambda o: make_policy("tbg_sampled", env)(o), seed=0)
    assert d.u is not None and d.u.shape == tr.u.shape


def test_per_agent_table_consistent_with_overall():
    rng = np.random.default_rng(1)
    t = grid(3.0, 0.01)
    T = t.shape[0] - 1
    e = rng.normal(size=(T + 1, 3, 2)) * np.exp(-3 * t)[:, None, None]
    v = rng.normal(size=(T, 3))
    r = rng.normal(size=(T, 3))
    tr = make_traj(t, e, v=v, rewards=r, t_f=2.0)
    s, p = M.summarize(tr, tol=1e-2), M.per_agent_table(tr, tol=1e-2)
    assert set(p) < set(M.SUMMARY_KEYS)
    assert all(arr.shape == (3,) for arr in p.values())
    assert s["max_abs_v"] == pytest.approx(p["max_abs_v"].max())
    for key in ("int_v2", "int_abs_v", "total_variation", "return"):
        assert s[key] == pytest.approx(p[key].sum()), key
    assert s["e_tf"] == pytest.approx(np.sqrt((p["e_tf"] ** 2).sum()))
    assert s["settling_time"] >= p["settling_time"].max()


def test_format_table_exact():
    rows = {
        "tbg": {"e_tf": 1.23456e-5, "max_abs_v": 12.0},
        "zero": {"max_abs_v": 0.0, "settling_time": math.inf, "e_tf": math.nan},
    }
    out = M.format_table(rows)
    assert out == "\n".join(
        [
            "|  | e_tf | max_abs_v | settling_time |",
            "|---|---:|---:|---:|",
            "| tbg | 1.23e-05 | 12 |  |",
            "| zero | nan | 0 | inf |",
        ]
    )
    out2 = M.format_table({"a|b": {"x": 1.0}}, floatfmt=".2f", index_name="policy")
    assert out2.splitlines()[0] == "| policy | x |"
    assert out2.splitlines()[2] == "| a\\|b | 1.00 |"


# ----------------------------------------------------------------- properties


@st.composite
def input_trajs(draw):
    T = draw(st.integers(1, 40))
    N = draw(st.integers(1, 4))
    dt = draw(st.sampled_from([1e-3, 0.01, 0.1, 0.5]))
    v = draw(hnp.arrays(float, (T, N), elements=st.floats(-1e3, 1e3, allow_nan=False)))
    return make_traj(np.arange(T + 1) * dt, v=v, dt=dt)


@settings(max_examples=60, deadline=None)
@given(input_trajs())
def test_tv_bounds_endpoint_difference(tr):
    tv = M.total_variation(tr, per_agent=True)
    assert np.all(tv >= np.abs(tr.v[-1] - tr.v[0]) - 1e-9 * (1 + np.abs(tr.v).max()))
    assert M.total_variation(tr) == pytest.approx(tv.sum())


@settings(max_examples=60, deadline=None)
@given(input_trajs(), st.floats(-10, 10, allow_nan=False).filter(lambda c: abs(c) > 1e-3))
def test_energy_nonnegative_and_quadratic(tr, c):
    en = M.input_energy(tr)
    assert en >= 0.0
    scaled = make_traj(tr.t, v=c * tr.v, dt=tr.dt)
    assert M.input_energy(scaled) == pytest.approx(c * c * en, rel=1e-9, abs=1e-12)
    assert M.input_l1(scaled) == pytest.approx(abs(c) * M.input_l1(tr), rel=1e-9, abs=1e-12)
    # energy <= max|v|^2 * duration
    dur = tr.t[-1] - tr.t[0]
    assert en <= M.max_abs_input(tr) ** 2 * dur * tr.n_followers * (1 + 1e-9) + 1e-12


@settings(max_examples=60, deadline=None)
@given(input_trajs())
def test_max_abs_input_sign_flip_invariant(tr):
    flipped = make_traj(tr.t, v=-tr.v, dt=tr.dt)
    assert M.max_abs_input(flipped) == M.max_abs_input(tr)
    np.testing.assert_array_equal(M.max_abs_input(flipped, per_agent=True), M.max_abs_input(tr, per_agent=True))
    assert M.max_abs_input(tr) == np.abs(tr.v).max()


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(float, st.tuples(st.integers(1, 30), st.integers(1, 3)), elements=st.floats(0, 10, allow_nan=False)),
    st.floats(1e-3, 5),
    st.floats(1e-3, 5),
)
def test_settling_time_definition_and_monotone_in_tol(norms, tol_a, tol_b):
    t = np.arange(norms.shape[0]) * 0.1
    tr = make_traj(t, norms[:, :, None])
    lo, hi = sorted((tol_a, tol_b))
    s_lo = M.settling_time(tr, lo, per_agent=True)
    s_hi = M.settling_time(tr, hi, per_agent=True)
    assert np.all(s_hi <= s_lo)
    for i, s in enumerate(s_lo):
        if np.isfinite(s):
            k = M.index_at(tr, s)
            assert np.all(norms[k:, i] < lo)
            if k > 0:
                assert norms[k - 1, i] >= lo
        else:
            assert norms[-1, i] >= lo


def test_disagreement_matches_the_leaderless_sum_dense_and_sparse():
    import scipy.sparse as sp

    from ptc_env import graphs

    g = graphs.paper_g1()
    rng = np.random.default_rng(4)
    T, N, n = 5, 8, 3
    x = rng.normal(size=(T + 1, N, n))
    tr = Trajectory(t=np.arange(T + 1) * 0.1, x=x, x_leader=np.zeros((T + 1, n)), e=np.zeros_like(x),
                    v=np.zeros((T, N)), rho=np.zeros((T, N)), rewards=np.zeros((T, N)), t_f=0.3, dt=0.1,
                    agents=tuple(f"follower_{i}" for i in range(N)))  # fmt: skip
    A = g.adjacency
    expected = np.array(
        [[sum(A[i, j] * (x[k, j] - x[k, i]) for j in range(N)) for i in range(N)] for k in range(T + 1)]
    )
    np.testing.assert_allclose(M.disagreement(tr, A), expected, atol=1e-12)
    np.testing.assert_allclose(M.disagreement(tr, sp.csr_array(A)), expected, atol=1e-12)
    agree = M.as_agreement(tr, A)
    np.testing.assert_allclose(agree.e, expected, atol=1e-12)
    assert agree.x is tr.x


def test_saturation_is_the_fraction_of_inputs_at_the_bound():
    v = np.array([[3.0, -3.0], [1.0, 2.999999999999999], [0.0, -1.0]])  # 3, -3 and 3 - 1e-15 count
    assert M.saturation(SimpleNamespace(v=v), 3.0) == pytest.approx(3 / 6)
    assert M.saturation(SimpleNamespace(v=v), np.inf) == 0.0
    assert M.saturation(SimpleNamespace(v=np.zeros((0, 2))), 3.0) == 0.0
