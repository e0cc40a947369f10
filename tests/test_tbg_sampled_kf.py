"""tbg_sampled_kf: exactly tbg_sampled without a filter, the gain table against a direct Kalman recursion
and against the estimate's empirical error, noisy episodes against tbg_sampled, and the policy contract
(gains, pickles, reset(rows), the clock). The bounds on noisy episodes leave about 4x of what was
measured (docs/measurements.md, "The noise filter"); the sweep behind the default gains is research/noise.py.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import ptc_env
from baselines import make_policy
from baselines.policy import PolicySpec
from baselines.protocols import TBGSampled, TBGSampledKF
from baselines.protocols.tbg_sampled_kf import Q_BUFFER
from baselines.registry import fields_for
from ptc_env import metrics
from ptc_env.tasks import get_task

FIELDS = fields_for(["tbg_sampled_kf"])


@pytest.fixture(scope="module")
def spec() -> PolicySpec:
    env = ptc_env.parallel_env(scenario="paper_g2", dt=0.05, t_f=5.0, comm_delay=0, integrator="exact",
                               observation_fields=FIELDS)  # fmt: skip
    return PolicySpec.from_env(env)


def observations(spec: PolicySpec, e: np.ndarray, e0: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Observation rows with errors ``e``, initial errors ``e0`` at step ``k`` and random other fields."""
    rows = e.shape[0]
    width = max(s.stop for s in spec.slices.values())
    obs = rng.normal(size=(rows, width))
    sl = spec.slices
    obs[:, sl["e"]], obs[:, sl["e0"]] = e, e0
    obs[:, sl["t"]] = k * spec.dt
    obs[:, sl["beta"]] = rng.uniform(1.0, 3.0, size=(rows, 1))
    return obs


def noisy_start(rows: int, sigma: float, seed: int) -> tuple[np.random.Generator, np.ndarray, np.ndarray, np.ndarray]:
    """``(rng, e, e0, y)``: chains at random errors, their noisy first reading as both e(0) and y(0)."""
    rng = np.random.default_rng(seed)
    e = rng.uniform(-2.0, 2.0, size=(rows, 3))
    e0 = e + sigma * rng.standard_normal(e.shape)
    return rng, e, e0, e0


def drive(policy: TBGSampledKF, spec: PolicySpec, e: np.ndarray, sigma: float, steps: int, seed: int):
    """The policy's own closed loop on exact chains e(k+1) = Phi e(k) + Gamma w(k) from ``e``, measured with
    noise ``sigma``; yields (k, true e(k), the filter's estimate) after every step."""
    rng = np.random.default_rng(seed)
    e0 = e + sigma * rng.standard_normal(e.shape)
    y = e0
    for k in range(steps):
        w = policy.virtual_input(observations(spec, y, e0, k, rng))
        yield k, e, policy._est.copy()
        e = e @ policy.Phi.T + w[:, None] * policy.Gamma
        y = e + sigma * rng.standard_normal(e.shape)


# ------------------------------------------------------------------------------- without noise


@pytest.mark.parametrize("discretization", ["zoh", "euler"])
def test_sigma_zero_is_tbg_sampled_bit_for_bit(spec: PolicySpec, discretization: str) -> None:
    rng = np.random.default_rng(0)
    kf = TBGSampledKF(spec, sigma=0.0, discretization=discretization)
    ref = TBGSampled(spec, discretization=discretization)
    if discretization == "zoh":  # what "auto" takes for the exact integrator
        assert np.array_equal(TBGSampledKF(spec).M, ref.M)
    e0 = rng.normal(size=(40, 3))
    for k in (0, 1, 2, 50, 97, 98, 99, 100, 101, 130):
        obs = observations(spec, rng.normal(size=(40, 3)), e0, k, rng)
        assert np.array_equal(kf.act(obs), ref.act(obs))


def test_without_noise_the_episode_is_tbg_sampled(spec: PolicySpec) -> None:
    env = ptc_env.parallel_env(scenario="paper_g2", dt=0.05, t_f=5.0, comm_delay=0, integrator="exact",
                               observation_fields=FIELDS)  # fmt: skip
    policies = [make_policy("tbg_sampled_kf", env, sigma=0.0), make_policy("tbg_sampled", env)]
    policies.append(make_policy("tbg_sampled_kf", env))
    a, b, c = ptc_env.rollouts(env, policies, [3, 3, 3])
    assert np.array_equal(a.v, b.v)
    # With the filter on exact measurements the estimate is the measurement up to rounding.
    np.testing.assert_allclose(c.v, b.v, rtol=0, atol=1e-9)
    assert metrics.error_at(c)[1] < 1e-12


@pytest.mark.parametrize("substeps", [1, 5])
def test_auto_takes_the_envs_euler_substeps(substeps: int) -> None:
    env = ptc_env.parallel_env(scenario="paper_g2", dt=0.05, t_f=5.0, comm_delay=0, integrator="euler",
                               substeps=substeps, observation_fields=FIELDS)  # fmt: skip
    policy = make_policy("tbg_sampled_kf", env)
    assert (policy.discretization, policy.substeps) == ("euler", substeps)
    assert metrics.error_at(ptc_env.rollout(env, policy, seed=3))[1] < 1e-12  # its model is the plant's


def test_the_default_q_follows_the_buffer() -> None:
    for delay, q in ((0, 0.0), (1, Q_BUFFER), (2, Q_BUFFER)):
        env = ptc_env.parallel_env(scenario="paper_g2", dt=0.05, comm_delay=delay, observation_fields=FIELDS)
        assert make_policy("tbg_sampled_kf", env).q == q
        assert make_policy("tbg_sampled_kf", env, q=0.5).q == 0.5


# ------------------------------------------------------------------------------- the filter


def direct_covariances(Phi, Gamma, sigma, q, q_state, steps):
    """The textbook recursion: P^- = Phi P Phi^T + Q, K = P^- (P^- + R)^{-1}, P = (I - K) P^-, P(0) = R."""
    n = Gamma.shape[0]
    R = sigma**2 * np.eye(n)
    Q = q * np.outer(Gamma, Gamma) + q_state * np.eye(n)
    P, out = R.copy(), [R.copy()]
    for _ in range(steps - 1):
        prior = Phi @ P @ Phi.T + Q
        K = prior @ np.linalg.inv(prior + R)
        P = (np.eye(n) - K) @ prior
        out.append(P)
    return np.array(out)


@pytest.mark.parametrize("q, q_state", [(0.0, 0.0), (1e-4, 0.0), (1.0, 1e-8)])
def test_gain_table_is_the_kalman_recursion(spec: PolicySpec, q: float, q_state: float) -> None:
    kf = TBGSampledKF(spec, sigma=0.01, q=q, q_state=q_state)
    steps = 1700  # past the first table: it grows and continues the recursion
    ours = kf.covariance(steps)
    ref = direct_covariances(kf.Phi, kf.Gamma, 0.01, q, q_state, steps)
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-14 * 0.01**2)
    if q > 0.0:  # the gain converges: past its steady state the table's last entry stands for every step
        assert kf.table.steady
        later = direct_covariances(kf.Phi, kf.Gamma, 0.01, q, q_state, 3000)[-1]
        np.testing.assert_allclose(kf.covariance(3000)[-1], later, rtol=1e-6, atol=1e-14 * 0.01**2)
    if q == q_state == 0.0:  # the closed form: P(k)^{-1} = sigma^{-2} sum_{j<=k} Phi^{-j T} Phi^{-j} (least squares)
        inv = np.linalg.inv(kf.Phi)
        for k in (1, 25, 100, 400):
            info = sum(np.linalg.matrix_power(inv, j).T @ np.linalg.matrix_power(inv, j) for j in range(k + 1))
            np.testing.assert_allclose(ours[k], 0.01**2 * np.linalg.inv(info), rtol=1e-6, atol=1e-16)
        # the position variance tends to n^2 sigma^2 / k: the end point of a least-squares quadratic
        assert 0.95 < ours[1600, 0, 0] * 1600 / (9 * 0.01**2) < 1.0


def test_the_estimate_error_has_the_tabulated_covariance(spec: PolicySpec) -> None:
    """Many rows of the closed loop on exact chains: the empirical covariance of e^ - e is P(k)."""
    sigma, rows = 0.01, 4000
    kf = TBGSampledKF(spec, sigma=sigma, gate=0.0)
    rng = np.random.default_rng(1)
    e = rng.uniform(-2.0, 2.0, size=(rows, 3))
    P = kf.covariance(kf.K_f + 20)
    checked = 0
    for k, truth, est in drive(kf, spec, e, sigma, kf.K_f + 20, seed=2):
        if k in (0, 1, 5, 30, kf.K_f - 1, kf.K_f + 19):
            err = est - truth
            emp = err.T @ err / rows
            d = np.sqrt(np.diag(P[k]))
            # relative to the tabulated standard deviations: the sampling error of 4000 rows is ~2 %
            np.testing.assert_allclose(emp / np.outer(d, d), P[k] / np.outer(d, d), atol=0.08)
            assert np.abs(err.mean(axis=0)).max() < 4 * d.max() / np.sqrt(rows) + 1e-15
            checked += 1
    assert checked == 6
    assert np.sqrt(P[kf.K_f - 1][0, 0]) < 0.25 * sigma  # the filter beats the raw measurement near t_f


def test_the_filtered_initial_error_beats_the_measured_one(spec: PolicySpec) -> None:
    sigma, rows = 0.01, 2000
    kf = TBGSampledKF(spec, sigma=sigma, e0="filtered", gate=0.0)
    rng = np.random.default_rng(3)
    e_true0 = rng.uniform(-2.0, 2.0, size=(rows, 3))
    *_, (k, _, est) = drive(kf, spec, e_true0, sigma, 40, seed=9)
    back = np.einsum("ij,mj->mi", np.linalg.inv(np.linalg.matrix_power(kf.Phi, k)), est - kf._inputs)
    assert np.sqrt(np.mean((back - e_true0) ** 2, axis=0)).max() < 0.5 * sigma  # a raw reading's is sigma


def test_the_gate_restarts_a_filter_whose_input_was_not_applied(spec: PolicySpec) -> None:
    sigma, rows = 0.01, 64
    kf = TBGSampledKF(spec, sigma=sigma)
    rng, e, e0, y = noisy_start(rows, sigma, 4)
    for k in range(60):
        w = kf.virtual_input(observations(spec, y, e0, k, rng))
        error = np.abs(kf._est - e).max(axis=1)
        if k == 40:
            w = w.copy()
            w[:8] += 30.0  # the actuator gave the first 8 agents another input than w
        e = e @ kf.Phi.T + w[:, None] * kf.Gamma
        y = e + sigma * rng.standard_normal(e.shape)
    assert np.all(kf.restarts[:8] >= 1) and kf.restarts[8:].sum() <= 1
    assert error.max() < 5 * sigma  # the restarted filters have recovered


def test_an_applied_input_told_to_the_filter_keeps_its_model_right(spec: PolicySpec) -> None:
    """A residual adds to the protocol's v: told the applied v (Policy.applied), the filter predicts with the
    input that moved e and never restarts; untold, it reads the added input as faults."""
    sigma, rows = 0.01, 32
    restarts = {}
    for told in (True, False):
        kf = TBGSampledKF(spec, sigma=sigma)
        rng, e, e0, y = noisy_start(rows, sigma, 5)
        for k in range(60):
            obs = observations(spec, y, e0, k, rng)
            v = kf.act(obs) + 0.5 * np.sin(0.3 * k)  # the residual's correction
            if told:
                kf.applied(obs, v)
            w = obs[:, kf._ff] + obs[:, kf._nbr] - obs[:, kf._beta] * v
            e = e @ kf.Phi.T + w[:, None] * kf.Gamma
            y = e + sigma * rng.standard_normal(e.shape)
        restarts[told] = int(kf.restarts.sum())
        if told:
            assert np.abs(kf._est - e).max() < 0.5  # the estimate before the last step's measurement
    assert restarts[True] == 0 and restarts[False] >= rows


# ------------------------------------------------------------------------------- noisy episodes


def test_noisy_episodes_beat_tbg_sampled() -> None:
    task = get_task("consensus_noisy_v0")
    env = task.parallel_env(observation_fields=FIELDS)
    seeds = task.seeds("validation")[:4]
    kf = ptc_env.rollouts(env, make_policy("tbg_sampled_kf", env), seeds, reduce=metrics.summarize)
    ref = ptc_env.rollouts(env, make_policy("tbg_sampled", env), seeds, reduce=metrics.summarize)

    def med(rows, key):
        return float(np.median([r[key] for r in rows]))

    assert med(kf, "e_tf") < 0.1 * med(ref, "e_tf")
    assert med(kf, "int_v2") < 0.25 * med(ref, "int_v2")
    assert sum(r["success_1e-2"] for r in kf) >= 3 and sum(r["success_1e-2"] for r in ref) == 0


# ------------------------------------------------------------------------------- contract


@pytest.mark.parametrize(
    "gains, name",
    [
        (dict(sigma=-0.1), "sigma"), (dict(sigma=1e-12), "sigma"), (dict(sigma="abc"), "sigma"),
        (dict(sigma=float("nan")), "sigma"), (dict(sigma=1e4), "sigma"), (dict(q=-1.0), "q"),
        (dict(q=float("inf")), "q"), (dict(q=True), "q"), (dict(q_state=-1e-9), "q_state"),
        (dict(gate=1.0), "gate"), (dict(gate=-0.1), "gate"), (dict(e0="smoothed"), "e0"),
        (dict(K_fr=[1.0, -2.0]), "K_fr"), (dict(discretization="rk4"), "discretization"),
    ],
)  # fmt: skip
def test_bad_gains_name_the_gain(spec: PolicySpec, gains: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        TBGSampledKF(spec, **gains)


def test_pickle_and_copy_continue_exactly(spec: PolicySpec) -> None:
    policy = TBGSampledKF(spec, q=1e-4)
    rng = np.random.default_rng(5)
    e = rng.uniform(-2.0, 2.0, size=(16, 3))
    run = drive(policy, spec, e, 0.01, 30, seed=6)
    for _ in range(30):
        next(run)
    twins = [copy.deepcopy(policy), pickle.loads(pickle.dumps(policy))]
    obs_rng = np.random.default_rng(7)
    for k in range(30, 110):
        obs = observations(spec, rng.normal(size=(16, 3)), e, k, obs_rng)
        a = policy.act(obs)
        for twin in twins:
            assert np.array_equal(twin.act(obs), a)


def test_reset_rows_and_the_clock_forget_the_estimate(spec: PolicySpec) -> None:
    rng = np.random.default_rng(8)
    e0 = rng.normal(size=(6, 3))
    policy = TBGSampledKF(spec, gate=0.0)  # these rows follow no chain: the gate would restart them
    for k in range(10):
        policy.act(observations(spec, e0 + 0.01 * rng.normal(size=(6, 3)), e0, k, rng))
    obs = observations(spec, e0, e0, 10, rng)
    policy.reset(np.array([0, 3]))
    a = policy.act(obs)
    fresh = TBGSampledKF(spec, gate=0.0).act(obs)  # a filter seen first at step 10 starts at its measurement
    assert np.array_equal(a[[0, 3]], fresh[[0, 3]])
    assert not np.allclose(a[[1, 2, 4, 5]], fresh[[1, 2, 4, 5]], rtol=0, atol=1e-12)
    # A new episode (the clock back at 0) restarts every row without reset().
    start = observations(spec, e0, e0, 0, rng)
    assert np.array_equal(policy.act(start), TBGSampledKF(spec, gate=0.0).act(start))
    policy.reset()
    assert np.array_equal(policy.act(obs), fresh)
