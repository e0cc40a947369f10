"""tbg_sampled_robust and tbg_sampled_delay: the nominal case against tbg_sampled and the closed form, the
target cells with measured margins, and the policy contract (copies, pickles, reset(rows), batching).

The target cells are the design's: paper_g2, Table 1 states, seed 3, RK4 at h = 1e-3, t_f = 5, horizon
1.2 t_f, ``comm_delay=0``. Each bound below is the design target (the sketch's number) or, where that is far
away, about 3x the measured value, so that a regression fails; the measured values are in
docs/measurements.md ("The sampled-data robust tests"), the 100-episode statistics in
research/sampled_robust.py and docs/sampled_robust.md.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

import ptc_env
from baselines import make_policy
from baselines.policy import PolicySpec
from baselines.protocols import TBGSampled, TBGSampledDelay, TBGSampledRobust
from baselines.protocols.tbg_sampled import sampled_plan
from baselines.protocols.tbg_sampled_robust import moment_predictor
from ptc_env import metrics
from ptc_env.dynamics import with_mismatch


def make_env(dt: float, disturbance: str = "none", *, g_scale: float | None = None, **over):
    kw = dict(scenario="paper_g2", dt=dt, integrator="rk4", substeps=round(dt / 1e-3), comm_delay=0,
              t_f=5.0, disturbance=disturbance)  # fmt: skip
    kw.update(over)
    env = ptc_env.parallel_env(**kw)
    if g_scale is not None:
        env = ptc_env.parallel_env(**kw, plant=with_mismatch(env.config.agents, g_scale=g_scale))
    return env


def hold(traj) -> float:
    k = metrics.index_at(traj, traj.t_f)
    return float(metrics.overall_error_norm(traj)[k:].max())


def both(env, seed: int = 3, **gains):
    """tbg_sampled_robust and tbg_sampled on the same seeded episode, in one simulator."""
    robust, ref = make_policy("tbg_sampled_robust", env, **gains), make_policy("tbg_sampled", env)
    return ptc_env.rollouts(env, [robust, ref], [seed, seed])


# ------------------------------------------------------------------------------ nominal


def test_registered_and_local() -> None:
    env = make_env(0.05)
    for name in ("tbg_sampled_robust", "tbg_sampled_delay"):
        p = make_policy(name, env)
        assert p.name == name
    assert "neighbour_input" not in TBGSampledRobust.required_fields  # it needs no neighbour input
    assert "neighbour_input" in TBGSampledDelay.required_fields
    assert not {"leader_relative_state", "disagreement"} & set(TBGSampledDelay.required_fields)


@pytest.mark.parametrize("order", [2, 3])
def test_nominal_equals_tbg_sampled_and_the_closed_form(order: int) -> None:
    """No disturbance, exact ZOH physics: every residual is rounding, so the input is tbg_sampled's; the
    first input is the plan's closed form P_0 e(0) - M_0 e(0); e(t_f) = 0 and it stays there."""
    env = ptc_env.parallel_env(scenario="paper_g2", order=order, dt=0.05, integrator="exact", comm_delay=0,
                               initial_state="paper" if order == 3 else "uniform")  # fmt: skip
    robust, ref = make_policy("tbg_sampled_robust", env), make_policy("tbg_sampled", env)
    a, b = ptc_env.rollouts(env, [robust, ref], [0, 0])
    K = metrics.index_at(a, 5.0)
    scale = float(metrics.overall_error_norm(a)[0])  # 10.5 (Table 1), 7.9 (n = 2)
    assert np.abs(a.e[: K + 1] - b.e[: K + 1]).max() < 1e-12 * scale  # measured 2e-14 (n = 3), 8e-13 (n = 2)
    assert np.abs(a.v[:K] - b.v[:K]).max() < 1e-10 * scale
    assert metrics.error_at(a)[1] < 1e-12 and hold(a) < 1e-12  # measured <= 1.5e-13
    P, M, K_f = sampled_plan(order, 5.0, 0.05)
    e0 = a.e[0]
    w0 = P[0] @ e0.T - M[0] @ e0.T  # the closed form of the first period's chain input
    graph = env.config.graph
    loop = np.diag(graph.beta) - graph.adjacency  # with comm_delay=0: (L + M) v = beta a = -w
    np.testing.assert_allclose(a.v[0], np.linalg.solve(loop, -w0), rtol=1e-12, atol=1e-14)


def test_no_estimator_is_tbg_sampled_before_t_f() -> None:
    env = make_env(0.05, "paper")
    a, b = ptc_env.rollouts(
        env, [make_policy("tbg_sampled_robust", env, estimator=False), make_policy("tbg_sampled", env)], [3, 3]
    )
    K = metrics.index_at(a, 5.0)
    np.testing.assert_array_equal(a.v[:K], b.v[:K])  # bit for bit: the same tables, the same rounding


def test_predictor_is_exact_for_polynomials() -> None:
    """The Hermite-Birkhoff predictor of degree slopes reproduces a cubic delta's next average and shapes."""
    from baselines.protocols.tbg_sampled_robust import _interval_moments

    n, h = 3, 0.05
    A, Mu, Q = moment_predictor(n, h, 1, 3, 2)
    c = np.array([0.3, -1.2, 0.7, 0.25])  # delta(t_k + h tau) = sum c_i tau^i
    data = [(_interval_moments(n, h, -1.0, 3)[n - 1] / h) @ c] + [
        _interval_moments(n, h, -j, 3)[n] @ c for j in (1, 2, 3)
    ]
    now = _interval_moments(n, h, 0.0, 3)
    assert A[3] @ data == pytest.approx((now[n - 1] / h) @ c, rel=1e-12)
    assert Mu[3] @ data == pytest.approx(now[n] @ c, rel=1e-12)
    nxt = _interval_moments(n, h, 1.0, 3)[:n] @ c
    gamma = np.array([h**3 / 6, h**2 / 2, h])
    np.testing.assert_allclose(Q[3, 1] @ data, nxt - gamma * nxt[-1] / h, rtol=1e-10, atol=1e-18)
    np.testing.assert_allclose(A[1], [1.0, 12.0, 0.0, 0.0], rtol=1e-13, atol=1e-13)  # abar + 12 mu


# ------------------------------------------------------------------------- target cells


def test_paper_disturbance_at_dt_005() -> None:
    a, b = both(make_env(0.05, "paper"))
    assert metrics.error_at(a)[1] < 1.5e-4  # sketch 6.4e-4; measured 4.5e-5 (tbg_sampled 3.8e-2)
    assert hold(a) < 1.5e-3  # sketch 2.2e-3; measured 4.5e-4 (tbg_sampled 0.63)
    # Total variation: sketch 104, measured 101.3 (tbg_sampled 148); 104.8 with the cancellation applied in
    # full from the first estimate (onset=0), where the input jumps by the whole disturbance at k = 1 (docs).
    assert metrics.total_variation(a) < min(104.0, 0.75 * metrics.total_variation(b))
    assert metrics.error_at(b)[1] > 100 * metrics.error_at(a)[1]


def test_paper_disturbance_at_dt_001() -> None:
    a, b = both(make_env(0.01, "paper"))
    assert metrics.error_at(a)[1] < 2e-8  # sketch 1.5e-6; measured 5.3e-9 (tbg_sampled 8.6e-3)
    assert hold(a) < 3e-5  # sketch 3.7e-5; measured 9.9e-6 (tbg_sampled 0.61)
    # sketch 106, measured 103.7 (tbg_sampled 168); 106.4 with onset=0
    assert metrics.total_variation(a) < min(106.0, 0.7 * metrics.total_variation(b))


def test_the_onset_lowers_the_total_variation_and_keeps_the_accuracy() -> None:
    env = make_env(0.05, "paper")
    ramp, jump = ptc_env.rollouts(
        env, [make_policy("tbg_sampled_robust", env), make_policy("tbg_sampled_robust", env, onset=0.0)], [3, 3]
    )
    assert metrics.total_variation(ramp) < metrics.total_variation(jump) - 2.0  # measured 101.3 against 104.8
    assert metrics.error_at(ramp)[1] < 1.1 * metrics.error_at(jump)[1]  # measured 4.5e-5 both
    env = make_env(0.05, "constant")  # what is not cancelled during the onset the plan removes, exactly
    assert metrics.error_at(ptc_env.rollout(env, make_policy("tbg_sampled_robust", env, onset=0.5), seed=3))[1] < 1e-13


@pytest.mark.parametrize("setting", ["constant", "none", "g0.9"])
def test_other_cells_at_dt_005(setting: str) -> None:
    env = make_env(0.05, "none" if setting == "g0.9" else setting, g_scale=0.9 if setting == "g0.9" else None)
    a, b = both(env)
    if setting == "g0.9":  # an input-gain error: the coupling estimate theta = -0.1
        assert metrics.error_at(a)[1] < 1.5e-5  # sketch 1.5e-4; measured 4.4e-6 (tbg_sampled 1.7e-2)
        assert hold(a) < 2e-5  # sketch 4.2e-3; measured 6.5e-6
    else:
        assert metrics.error_at(a)[1] < 1e-13 and hold(a) < 1e-13  # measured <= 3.7e-15
    assert metrics.total_variation(a) <= metrics.total_variation(b) * (1 + 1e-9)


def test_estimator_is_what_rejects() -> None:
    """Off, the same law holds the disturbance's error: the test above could fail."""
    env = make_env(0.05, "paper")
    a, b = ptc_env.rollouts(
        env, [make_policy("tbg_sampled_robust", env), make_policy("tbg_sampled_robust", env, estimator=False)], [3, 3]
    )
    assert metrics.error_at(b)[1] > 100 * metrics.error_at(a)[1]
    assert hold(b) > 100 * hold(a)


def test_error_falls_with_the_predictor_order() -> None:
    """e_tf ~ h (h omega)^(slopes+1) (docs): at Delta = 0.05 (h omega = 1/4) three first moments instead of
    none gain about (1/4)^-3; the Delta-orders themselves are measured in research/sampled_robust.py."""
    env = make_env(0.05, "paper")
    policies = [make_policy("tbg_sampled_robust", env, slopes=j) for j in (0, 1, 3)]
    e = [metrics.error_at(t)[1] for t in ptc_env.rollouts(env, policies, [3, 3, 3])]
    assert e[0] > 3 * e[1] > 9 * e[2]  # measured 1.2e-2, 6.1e-4, 4.5e-5


# ------------------------------------------------------------------------------- delay


def test_delay_protocol_at_dt_001() -> None:
    """comm_delay = 1, Delta = 0.01, no disturbance: tbg_sampled ends at 1.75e-2 through the buffer."""
    env = make_env(0.01, comm_delay=1)
    policies = [make_policy("tbg_sampled_delay", env), make_policy("tbg_sampled_delay", env, min_horizon=3),
                make_policy("tbg_sampled", env)]  # fmt: skip
    a, a3, b = ptc_env.rollouts(env, policies, [3, 3, 3])
    assert metrics.error_at(b)[1] > 1e-2  # measured 1.75e-2
    assert metrics.error_at(a)[1] < 1.5e-3  # measured 5.2e-4 (34x)
    assert metrics.error_at(a3)[1] < 1.75e-4  # tbg_sampled's end-game: measured 1.1e-5 (1600x)
    assert hold(a) < 2e-3 and hold(a3) < 1e-3  # measured 5.4e-4, 1.6e-4 (tbg_sampled 1.75e-2)
    assert policies[0].comm_delay == 1 and policies[0].min_horizon == 40


def test_delay_protocol_at_dt_005() -> None:
    """Delta = 0.05: tbg_sampled's shrinking-horizon end-game is unstable through the buffer (19); the
    minimum horizon keeps the delayed network loop stable."""
    env = make_env(0.05, comm_delay=1)
    a, b = ptc_env.rollouts(env, [make_policy("tbg_sampled_delay", env), make_policy("tbg_sampled", env)], [3, 3])
    assert metrics.error_at(b)[1] > 5.0  # measured 19
    assert metrics.error_at(a)[1] < 4e-2  # measured 1.2e-2


@pytest.mark.parametrize("over", [dict(comm_delay=2), dict(comm_delay=0, comm_dropout=0.3),
                                  dict(integrator="euler", substeps=50, comm_delay=1)])  # fmt: skip
def test_built_from_a_policy_spec_it_knows_the_networks_constants(over) -> None:
    """A residual's base is built from a PolicySpec, not the env: it must still see D, the integrator and
    the substeps, and act exactly as the protocol built from the env (a spec without them would take D = 1
    on a network of two steps or none)."""
    env = make_env(0.05, **over)
    spec = PolicySpec.from_env(env)
    cfg = env.config
    assert (spec.comm_delay, spec.integrator, spec.substeps) == (cfg.comm_delay, cfg.integrator, cfg.substeps)
    for name in ("tbg_sampled_delay", "tbg_sampled_robust"):
        from_env, from_spec = make_policy(name, env), make_policy(name, spec)
        adapts = name == "tbg_sampled_robust" and cfg.comm_delay == 0  # the delay protocol's default: off
        assert from_env.gain_adaptation == from_spec.gain_adaptation == adapts
        assert from_env.discretization == from_spec.discretization and from_env.substeps == from_spec.substeps
        if name == "tbg_sampled_delay":
            assert from_env.comm_delay == from_spec.comm_delay == cfg.comm_delay
        a, b = ptc_env.rollouts(env, [from_env, from_spec], [3, 3])
        np.testing.assert_array_equal(a.v, b.v)
    assert make_policy("tbg_sampled_delay", dataclasses.replace(spec, comm_delay=None)).comm_delay == 1


# ------------------------------------------------------------------------ policy contract


def _obs_rows(env, seed: int = 1):
    obs, _ = env.reset(seed=seed)
    return env, np.stack([obs[a] for a in env.agents])


@pytest.mark.parametrize("name", ["tbg_sampled_robust", "tbg_sampled_delay"])
def test_copy_and_pickle_continue_exactly(name: str) -> None:
    env = make_env(0.05, "paper", initial_state="uniform", comm_delay=1 if name == "tbg_sampled_delay" else 0)
    policy = make_policy(name, env)
    obs, _ = env.reset(seed=1)
    for _ in range(12):  # mid-episode: history, coupling sums and basis sums are populated
        obs, *_ = env.step(policy(obs))
    twins = [copy.deepcopy(policy), pickle.loads(pickle.dumps(policy))]
    for _ in range(6):  # the copies continue exactly where the original goes on
        act = policy(obs)
        for twin in twins:
            twin_act = twin(obs)
            assert all(twin_act[a].tobytes() == act[a].tobytes() for a in act)
        obs, *_ = env.step(act)


def test_reset_rows_forgets_only_those_rows() -> None:
    env = make_env(0.05, "paper", initial_state="uniform")
    policy = make_policy("tbg_sampled_robust", env)
    obs, _ = env.reset(seed=2)
    for _ in range(8):
        obs, *_ = env.step(policy(obs))
    rows = np.stack([obs[a] for a in env.agents])
    kept, again = copy.deepcopy(policy), copy.deepcopy(policy)
    policy.reset(np.array([2, 5]))
    out, kept_out = policy.act(rows), kept.act(rows)  # act() advances the memory: one call each
    fresh_out = TBGSampledRobust(PolicySpec.from_env(env)).act(rows)  # no history: the plain plan
    others = [0, 1, 3, 4, 6, 7]
    np.testing.assert_array_equal(out[others], kept_out[others])
    np.testing.assert_array_equal(out[[2, 5]], fresh_out[[2, 5]])
    assert np.all(out[[2, 5]] != kept_out[[2, 5]])
    again.reset()  # all rows
    np.testing.assert_array_equal(again.act(rows), fresh_out)


def test_the_clock_restarts_a_row() -> None:
    """A row seen at t = 0 again starts over even without reset(): its history is not carried across."""
    env = make_env(0.05, "paper", initial_state="uniform")
    policy = make_policy("tbg_sampled_robust", env)
    first = ptc_env.rollout(env, policy, seed=4, max_steps=12)
    again = ptc_env.rollout(env, policy, seed=4, max_steps=12)  # rollout calls reset(); the clock alone would do
    np.testing.assert_array_equal(first.v, again.v)
    obs, _ = env.reset(seed=4)
    rows = np.stack([obs[a] for a in env.agents])
    np.testing.assert_array_equal(policy.act(rows), make_policy("tbg_sampled_robust", env).act(rows))


@pytest.mark.parametrize("name", ["tbg_sampled_robust", "tbg_sampled_delay"])
def test_batched_rollouts_equal_serial(name: str) -> None:
    env = make_env(0.05, "paper", initial_state="uniform", integrator="exact", substeps=1,
                   comm_delay=1 if name == "tbg_sampled_delay" else 0)  # fmt: skip
    policy = make_policy(name, env)
    batch = ptc_env.rollouts(env, policy, [0, 1])
    for s, traj in zip([0, 1], batch, strict=True):
        one = ptc_env.rollout(env, policy, seed=s)
        np.testing.assert_array_equal(traj.e, one.e)
        np.testing.assert_array_equal(traj.v, one.v)


def test_bad_gains_are_named() -> None:
    env = make_env(0.05)
    with pytest.raises(ValueError, match="slopes"):
        make_policy("tbg_sampled_robust", env, slopes=-1)
    with pytest.raises(ValueError, match="gain_bound"):
        make_policy("tbg_sampled_robust", env, gain_bound=1.5)
    with pytest.raises(ValueError, match="hold_steps"):
        make_policy("tbg_sampled_robust", env, hold_steps=1)
    for onset in (-0.1, 1.0, "0.2", True):
        with pytest.raises(ValueError, match="onset"):
            make_policy("tbg_sampled_robust", env, onset=onset)
    with pytest.raises(ValueError, match="discretization"):
        make_policy("tbg_sampled_robust", env, discretization="rk4")
    with pytest.raises(ValueError, match="comm_delay"):
        make_policy("tbg_sampled_delay", env, comm_delay=-1)
    assert isinstance(TBGSampled(PolicySpec.from_env(env)).K_f, int)
