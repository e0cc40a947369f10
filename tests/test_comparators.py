"""Tests of the literature comparators (baselines.comparators) against closed forms and the paper's numbers.

Most rollouts use dt = 1e-3 and t_f = 5 (the paper's dt = 1e-4 is ten times slower); each test states what
it checks and the numbers it expects, so that a wrong sign, gain or sampling rule makes it fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

import ptc_env
from baselines import make_policy
from baselines.comparators import (
    FixedTime,
    PrescribedTimeTVG,
    PrescribedTimeTVGDistributed,
    SpecifiedTimeMP,
    gramian,
    homogeneous_exponents,
    sample_times,
    tvg_gains,
)
from ptc_env import metrics
from ptc_env.chain import chain_matrices
from ptc_env.config import PAPER_X0
from ptc_env.observations import DEFAULT_FIELDS

LEADER = DEFAULT_FIELDS + ("leader_relative_state",)
LEADERLESS = DEFAULT_FIELDS + ("disagreement", "leader_weight")


def _falling(m: float, j: int) -> float:
    out = 1.0
    for i in range(j):
        out *= m - i
    return out


# ----------------------------------------------------------------------------- registry and labels


@pytest.mark.parametrize("cls", [PrescribedTimeTVG, PrescribedTimeTVGDistributed, SpecifiedTimeMP, FixedTime])
def test_labelled_as_reconstructions(cls):
    assert cls.reconstruction is True
    assert "Automatica" in cls.citation or "IEEE" in cls.citation
    assert "RECONSTRUCTION" in cls.__doc__


@pytest.mark.parametrize(
    ("name", "field"),
    [
        ("prescribed_time_tvg", "leader_relative_state"),
        ("fixed_time", "leader_relative_state"),
        ("specified_time_mp", "disagreement"),
    ],
)
def test_opt_in_field_required(name, field):
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)
    with pytest.raises(ValueError, match=field):
        make_policy(name, env)


def test_distributed_tvg_runs_on_default_fields():
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)
    assert isinstance(make_policy("prescribed_time_tvg_distributed", env), PrescribedTimeTVGDistributed)


# ----------------------------------------------------------------------------- Wang & Song family


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_tvg_gains_place_the_euler_roots(n):
    """(-1)^n m^(n) + sum_k a_k (-1)^{k-1} m^(k-1) must vanish exactly at m = n+1..2n."""
    a = tvg_gains(n)
    for m in range(n + 1, 2 * n + 1):
        value = (-1) ** n * _falling(m, n) + sum(a[k] * (-1) ** k * _falling(m, k) for k in range(n))
        assert value == pytest.approx(0.0, abs=1e-9 * math.factorial(2 * n))
    # and nowhere else: the polynomial at m = 0 is a_1 = prod (r) > 0
    assert a[0] == pytest.approx(math.prod(range(n + 1, 2 * n + 1)))


def test_tvg_gains_known_values():
    np.testing.assert_array_equal(tvg_gains(3), [120.0, 60.0, 12.0])
    np.testing.assert_array_equal(tvg_gains(2), [12.0, 6.0])
    np.testing.assert_allclose(tvg_gains(2, roots=[2.5, 3.5]), [2.5 * 3.5, 2.5 + 3.5 - 1.0])


def test_tvg_closed_form_single_agent():
    """Scalar n = 1, e' = -2 e / (t_f - t): e(t) = e0 (1 - t/t_f)^2; the sampled loop tracks it to O(dt)."""
    dt = 1e-3
    env = ptc_env.parallel_env(
        scenario="path",
        n_followers=1,
        order=1,
        dt=dt,
        initial_state=np.array([[2.0]]),
        leader_state=[0.0],
        observation_fields=LEADER,
        horizon=5.0,
    )
    traj = ptc_env.rollout(env, make_policy("prescribed_time_tvg", env))
    k = metrics.index_at(traj, 2.5)
    assert traj.x[k, 0, 0] == pytest.approx(2.0 * 0.25, rel=2e-3)


@pytest.mark.parametrize(("scenario", "order"), [("paper_g2", 3), ("ring", 2)])
def test_tvg_reaches_leader_at_t_f(scenario, order):
    dt = 1e-3
    env = ptc_env.parallel_env(scenario=scenario, dt=dt, observation_fields=LEADER, max_cycles=int(5 / dt) + 1)
    assert env.config.order == order
    traj = ptc_env.rollout(env, make_policy("prescribed_time_tvg", env), seed=1)
    e0 = float(np.linalg.norm(traj.x[0] - traj.x_leader[0]))
    k = metrics.index_at(traj, traj.t_f)
    e_tf = float(np.linalg.norm(traj.x[k] - traj.x_leader[k]))
    # Measured ~5e-7 relative; the sampled loop's residual scales like dt^2 (2.6e-6 at 1e-3, 2.8e-8 at 1e-4).
    assert e_tf < 10 * dt**2 * e0
    # It does go somewhere: the error halfway is still of the order of e0 (1 - 1/2)^{n+1}.
    kh = metrics.index_at(traj, traj.t_f / 2)
    assert np.linalg.norm(traj.x[kh] - traj.x_leader[kh]) > 1e-3 * e0


def test_tvg_input_blows_up_as_s_min_shrinks():
    """With a disturbance the input must cancel it through gains ~ a_1 / s_min^n: max|v| grows as s_min -> 0."""
    dt = 1e-3
    peaks = []
    for mult in (1, 2, 4):
        env = ptc_env.parallel_env(
            scenario="paper_g2", dt=dt, disturbance="paper", observation_fields=LEADER, max_cycles=int(5 / dt) + 1
        )
        traj = ptc_env.rollout(env, make_policy("prescribed_time_tvg", env, s_min=mult * dt), seed=0)
        late = (traj.t[:-1] > traj.t_f - 0.5) & (traj.t[:-1] < traj.t_f - dt / 2)
        peaks.append(float(np.abs(traj.v[late]).max()))  # the start's peak (8.0) does not depend on s_min
    # measured 12.1, 6.2, 1.7 (without a disturbance the exact loop has v -> 0 and the residual is tiny)
    assert peaks[0] > 1.5 * peaks[1] > 1.5 * peaks[2]
    # v_max caps it
    env = ptc_env.parallel_env(
        scenario="paper_g2", dt=dt, disturbance="paper", observation_fields=LEADER, max_cycles=200
    )
    traj = ptc_env.rollout(env, make_policy("prescribed_time_tvg", env, v_max=0.5), seed=0)
    assert metrics.max_abs_input(traj) <= 0.5 + 1e-12


def test_tvg_distributed_converges_on_paper_g2():
    dt = 1e-3
    env = ptc_env.parallel_env(scenario="paper_g2", dt=dt, max_cycles=int(5 / dt) + 1)
    traj = ptc_env.rollout(env, make_policy("prescribed_time_tvg_distributed", env))
    e_tf = metrics.error_at(traj)[1]
    assert e_tf < 1e-3 * float(np.linalg.norm(traj.e[0]))  # measured 1.2e-4 (the buffer's mismatch)


# ----------------------------------------------------------------------------- Zhao et al. family


@pytest.mark.parametrize(("n", "h"), [(1, 0.7), (2, 0.3), (3, 1.9), (4, 0.05)])
def test_gramian_closed_form_matches_quadrature(n, h):
    A, B = chain_matrices(n)
    W, _ = quad_vec(lambda tau: np.outer(expm(A * tau) @ B, expm(A * tau) @ B), 0.0, h, epsabs=1e-14, epsrel=1e-12)
    np.testing.assert_allclose(gramian(n, h), W, rtol=1e-10, atol=1e-300)


def test_sample_times():
    np.testing.assert_allclose(sample_times(5.0)[:4], [0.0, 2.5, 10 / 3, 3.75])
    np.testing.assert_allclose(sample_times(4.0, "geometric", ratio=0.5)[:4], [0.0, 2.0, 3.0, 3.5])
    assert sample_times(5.0)[-1] < 5.0


def test_zhao_samples_on_the_grid():
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3, observation_fields=LEADERLESS)
    p = make_policy("specified_time_mp", env)
    J = p.sample_index
    assert J[0] == 0 and np.all(np.diff(J) >= env.config.order)
    np.testing.assert_array_equal(J[:4], [0, 2500, 3333, 3750])


def test_zhao_lands_on_x_star_on_paper_g2():
    """Leaderless: agreement on e^{A t_f} mean(x_1, x_3, x_7)(0) = [3.01, 1.32, 0.23] (the paper's x*)."""
    dt = 1e-3
    env = ptc_env.parallel_env(
        scenario="paper_g2", dt=dt, observation_fields=LEADERLESS, action_bound=1e12, max_cycles=int(5 / dt) + 1
    )
    traj = ptc_env.rollout(env, make_policy("specified_time_mp", env))
    assert not traj.diverged
    x = traj.x[metrics.index_at(traj, traj.t_f)]
    A, _ = chain_matrices(3)
    x_star = expm(A * 5.0) @ PAPER_X0[[0, 2, 6]].mean(axis=0)
    np.testing.assert_allclose(x_star, [3.01, 1.32, 0.23], atol=5e-3)
    assert np.abs(x - x_star).max() < 2e-2  # measured 5.8e-4 = Euler's free-motion error
    assert np.abs(x - x.mean(axis=0)).max() < 1e-6  # measured 8e-9


def test_zhao_c_condition_checked_locally():
    env = ptc_env.parallel_env(scenario="paper_g1", dt=1e-3, observation_fields=LEADERLESS)  # in-degree 3
    obs, _ = env.reset()
    with pytest.raises(ValueError, match="in-degree"):
        make_policy("specified_time_mp", env, c=0.45)(obs)
    make_policy("specified_time_mp", env, c=0.3)(obs)  # 0.9 < 1: fine
    env = ptc_env.parallel_env(scenario="paper_g1", dt=1e-3, observation_fields=DEFAULT_FIELDS + ("disagreement",))
    obs, _ = env.reset()
    with pytest.warns(UserWarning, match="leader_weight"):
        make_policy("specified_time_mp", env, c=0.3)(obs)  # only beta observed: 0.3 * 4 >= 1 warns


# ----------------------------------------------------------------------------- Zuo et al. family


def test_homogeneous_exponents_are_the_papers():
    np.testing.assert_allclose(homogeneous_exponents(3, 0.7), [7 / 16, 7 / 13, 7 / 10])
    np.testing.assert_allclose(homogeneous_exponents(3, 1.05), [21 / 18, 21 / 19, 21 / 20])
    np.testing.assert_allclose(homogeneous_exponents(2, 0.7), [7 / 13, 7 / 10])


def test_fixed_time_gains():
    env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3, observation_fields=LEADER)
    p = make_policy("fixed_time", env, lam=2.0)
    np.testing.assert_allclose(p.l, [8.0, 12.0, 6.0])
    obs = np.zeros((1, env.observation_layout.size))
    obs[0, env.observation_layout.slices["leader_relative_state"]] = [1.0, -4.0, 0.0]
    # v = -(8 (1 + 1) + 12 (-(4^{7/13}) - 4^{21/19}))
    expected = -(8 * 2 + 12 * (-(4 ** (7 / 13)) - 4 ** (21 / 19)))
    assert p.act(obs)[0] == pytest.approx(expected)


def _settling(lam: float, scale: float) -> float:
    dt = 1e-3
    direction = np.random.default_rng(3).normal(size=(1, 3))
    x0 = scale * direction / np.linalg.norm(direction)
    env = ptc_env.parallel_env(
        scenario="path",
        n_followers=1,
        dt=dt,
        initial_state=x0,
        observation_fields=LEADER,
        leader_state=[0.0, 0.0, 0.0],
        horizon=12.0,
    )
    return metrics.settling_time(ptc_env.rollout(env, make_policy("fixed_time", env, lam=lam)), 1e-4)


def test_fixed_time_settling_grows_with_x0_and_shrinks_with_lambda():
    t_small, t_large = _settling(2.3, 1.0), _settling(2.3, 10.0)
    assert 2.0 < t_small < t_large < 12.0  # unlike the TBG protocols, settling moves with x(0)
    assert _settling(4.0, 10.0) < t_large  # a larger lambda settles faster
