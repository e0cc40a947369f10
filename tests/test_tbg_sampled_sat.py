"""tbg_sampled_sat: tbg_sampled where the bound is loose, inside its local box where it is not, better than
clipped tbg_sampled on the saturated configuration, its gains checked, and it pickles.

The saturated configuration is the nominal task's with ``action_bound=3`` (research/saturation.py has the
100-episode table); the episode bounds below sit between the measured errors (docs/measurements.md, "The
saturation-aware plan").
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import ptc_env
from baselines import make_policy
from baselines.harness.specs import make_eval_policy
from baselines.protocols import TBGSampled, TBGSampledSat
from ptc_env import metrics
from ptc_env.tasks import _BASE


def make_env(bound: float):
    return ptc_env.parallel_env(**dict(_BASE, action_bound=bound))


def random_rows(env, M: int = 160, scale: float = 2.0, seed: int = 0) -> np.ndarray:
    """Observation rows with random errors, initial errors, times on the control grid (before and after t_f),
    feed-forwards, neighbour inputs and beta."""
    rng = np.random.default_rng(seed)
    sl = env.observation_layout.slices
    obs = np.zeros((M, env.observation_layout.size))
    obs[:, sl["e"]] = rng.uniform(-scale, scale, (M, 3))
    obs[:, sl["e0"]] = rng.uniform(-scale, scale, (M, 3))
    obs[:, sl["t"].start] = rng.integers(0, env.config.max_steps + 1, M) * env.config.dt
    obs[:, sl["neighbour_input"].start] = rng.uniform(-0.5, 0.5, M)
    obs[:, sl["leader_feedforward"].start] = rng.uniform(-0.5, 0.5, M)
    obs[:, sl["beta"].start] = rng.choice([1.0, 2.0, 3.0], M)
    return obs


@pytest.mark.parametrize("bound", [np.inf, 1e9])
def test_loose_bound_is_tbg_sampled(bound: float) -> None:
    env = make_env(bound)  # random rows late in an episode ask for inputs of thousands: 1e9 is loose for them
    sat, ref = make_policy("tbg_sampled_sat", env), make_policy("tbg_sampled", env)
    obs = random_rows(env)
    assert np.array_equal(sat.act(obs), ref.act(obs))


def test_nominal_task_is_tbg_sampled() -> None:
    env = make_env(_BASE["action_bound"])  # the nominal task's bound, loose on its episodes
    sat, ref = make_policy("tbg_sampled_sat", env), make_policy("tbg_sampled", env)
    seeds = [500000, 500001]
    trajs = ptc_env.rollouts(env, [sat, sat, ref, ref], seeds + seeds)
    for a, b in zip(trajs[:2], trajs[2:], strict=True):
        assert np.array_equal(a.v, b.v) and np.array_equal(a.e, b.e)


def test_open_loop_plan_starts_with_tbg_sampled() -> None:
    env = make_env(3.0)
    sat = make_policy("tbg_sampled_sat", env)
    obs = random_rows(env)
    k = np.rint(obs[:, env.observation_layout.slices["t"].start] / env.config.dt).astype(np.int64)
    before = k < sat.K_f
    plan, _, _ = sat.open_loop_plan(obs[before], k[before])
    first = plan[np.arange(plan.shape[0]), k[before]]
    np.testing.assert_allclose(first, TBGSampled.virtual_input(sat, obs[before]), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("margin", [0.5, 1.0])
def test_inside_the_local_box(margin: float) -> None:
    env = make_env(3.0)
    sat, ref = make_policy("tbg_sampled_sat", env, margin=margin), make_policy("tbg_sampled", env)
    obs = random_rows(env, scale=3.0)
    centre, half = sat.box(obs)
    w, w_ref = sat.virtual_input(obs), ref.virtual_input(obs)
    assert np.all(np.abs(w - centre) <= half * (1 + 1e-12))
    assert np.mean(np.abs(w_ref - centre) > half) > 0.2  # the box binds on many rows: the check is not empty
    assert np.all(np.abs(sat.act(obs)) <= margin * 3.0 * (1 + 1e-12))  # the action the core would clip


def test_beats_clipped_tbg_sampled() -> None:
    env = make_env(3.0)
    seeds = [500000, 500002]
    ref = ptc_env.rollouts(env, make_policy("tbg_sampled", env), seeds)
    sat = ptc_env.rollouts(env, make_policy("tbg_sampled_sat", env), seeds)

    def rel(trajs) -> float:
        return float(np.median([metrics.summarize(t)["e_tf"] / metrics.summarize(t)["e0"] for t in trajs]))

    assert rel(ref) > 0.6  # measured 0.73
    assert rel(sat) < 0.15  # measured 0.093


@pytest.mark.parametrize(
    ("gains", "match"),
    [
        ({"margin": 0.0}, r"margin must be a number in \(0, 1\]"),
        ({"margin": 1.5}, r"margin must be a number in \(0, 1\]"),
        ({"margin": "abc"}, r"margin must be real"),
        ({"margin": [0.5, 0.6]}, r"margin must be a number in \(0, 1\]"),
        ({"terminal_weight": 0.0}, r"terminal_weight must be a finite number > 0"),
        ({"terminal_weight": np.inf}, r"terminal_weight must be a finite number > 0"),
        ({"K_fr": [1.0, -2.0]}, r"K_fr"),
    ],
)
def test_bad_gains(gains: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_policy("tbg_sampled_sat", make_env(3.0), **gains)


def test_bad_gain_in_a_spec() -> None:
    with pytest.raises(ValueError, match=r"tbg_sampled_sat:margin=2.*margin must be a number in \(0, 1\]"):
        make_eval_policy("tbg_sampled_sat:margin=2", make_env(3.0))


def test_pickles() -> None:
    env = make_env(3.0)
    p = make_policy("tbg_sampled_sat", env, margin=0.8)
    q = pickle.loads(pickle.dumps(p))
    assert isinstance(q, TBGSampledSat) and q.margin == 0.8
    obs = random_rows(env, scale=3.0, seed=1)
    assert np.array_equal(p.act(obs), q.act(obs))


def test_a_plan_too_long_to_tabulate_is_refused_by_name() -> None:
    """The tables grow as K_f^2 n: a fine period under a finite bound is refused; an infinite bound needs none."""
    import ptc_env
    from baselines import make_policy

    fine = ptc_env.parallel_env(scenario="paper_g2", action_bound=50.0)  # dt = 1e-4: K_f = 50,000
    with pytest.raises(ValueError, match=r"tbg_sampled_sat plans over K_f = 50000 control periods.*GiB"):
        make_policy("tbg_sampled_sat", fine)
    assert not hasattr(make_policy("tbg_sampled_sat", ptc_env.parallel_env(scenario="paper_g2")), "inverses")
