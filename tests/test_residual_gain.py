"""The disturbance-gain residual: a correction linear in the agent's own disturbance estimates.

Closed forms: with no disturbance every estimate is zero to rounding, so any gain leaves the base protocol
exact; a constant disturbance is estimated exactly after one step, so a gain of 1 on the newest estimate
cancels it and ``tbg_sampled`` (which replans from the current error) is exact again at t_f.
"""

from __future__ import annotations

import numpy as np
import pytest

import ptc_env
from baselines.policy import Policy, PolicySpec
from baselines.rl.residual import ResidualAction
from ptc_env import metrics
from ptc_env.disturbances import Constant


class FixedGain(Policy):
    """The residual with a fixed network output ``a`` (one gain per past estimate)."""

    required_fields = ("e", "beta")

    def __init__(self, env, a, scale: float = 4.0, history: int = 3) -> None:
        super().__init__(env)
        self.res = ResidualAction("tbg_sampled", self.spec, scale, 50.0, form="disturbance_gain", history=history)
        self.a = np.asarray(a, dtype=float)

    def reset(self, rows=None) -> None:
        self.res.reset(rows)

    def act(self, obs):
        seen = self.res.observe(obs)  # what the network would see: the rows, then the H estimates
        assert seen.shape == (obs.shape[0], obs.shape[1] + self.res.action_dim)
        return self.res.combine(obs, np.tile(self.a, (obs.shape[0], 1)))


def _env(disturbance=None):
    return ptc_env.parallel_env(scenario="paper_g2", dt=0.05, integrator="exact", comm_delay=0, t_f=5.0,
                                horizon=6.0, initial_state="uniform", disturbance=disturbance)  # fmt: skip


def _e_tf(env, policy, seeds=(0, 1, 2)):
    rows = []
    ptc_env.rollouts(env, policy, list(seeds), reduce=lambda tr: rows.append(metrics.summarize(tr)))
    return np.array([r["e_tf"] for r in rows]), np.array([r["hold_error"] for r in rows])


@pytest.mark.parametrize("a", [(0.0, 0.0, 0.0), (1.0, -0.5, 0.25), (-1.0, 1.0, -1.0)])
def test_no_disturbance_no_correction_whatever_the_gain(a):
    env = _env()
    e_tf, hold = _e_tf(env, FixedGain(env, a))
    assert np.all(e_tf < 1e-14) and np.all(hold < 1e-14)


def test_a_unit_gain_cancels_a_constant_disturbance_exactly():
    env = _env(Constant(c=0.7))
    base, base_hold = _e_tf(env, FixedGain(env, (0.0, 0.0, 0.0)))
    fixed, hold = _e_tf(env, FixedGain(env, (0.25, 0.0, 0.0)))  # scale 4: gain 1 on d̂(k)
    assert np.all(base > 1e-3) and np.all(base_hold > 1e-2)
    assert np.all(fixed < 1e-12) and np.all(hold < 1e-12)


def test_linear_extrapolation_beats_holding_the_paper_disturbance():
    env = _env("paper")
    held, _ = _e_tf(env, FixedGain(env, (0.25, 0.0, 0.0)))
    extrapolated, _ = _e_tf(env, FixedGain(env, (0.5, -0.25, 0.0)))
    none, _ = _e_tf(env, FixedGain(env, (0.0, 0.0, 0.0)))
    assert np.all(extrapolated < held) and np.all(held < none)


def test_bad_form_and_history_are_named():
    spec = PolicySpec.from_env(_env())
    with pytest.raises(ValueError, match="residual form"):
        ResidualAction("tbg_sampled", spec, 1.0, form="multiplicative")
    for h in (0, 17, 2.5, True):
        with pytest.raises(ValueError, match="residual history"):
            ResidualAction("tbg_sampled", spec, 1.0, form="disturbance_gain", history=h)


def test_a_trained_gain_residual_stays_as_exact_as_its_base(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.rl.learned import LearnedPolicy
    from baselines.rl.train import train
    from ptc_env.tasks import get_task

    hp = {"n_envs": 2, "n_steps": 120, "batch_size": 480, "n_epochs": 1, "eval.every": 10**9, "eval.episodes": 2,
          "checkpoint_every": 0, "residual_form": "disturbance_gain", "residual_history": 2, "residual_scale": 3.0,
          "residual_network_fields": ["tau"], "residual_features": [],
          "algo": {"policy_kwargs": {"log_std_init": 0.0}}}  # fmt: skip
    run = train("ppo", task="consensus_disturbed_v0", residual="tbg_sampled", timesteps=1920, seed=0,
                out=tmp_path / "run", hyperparams=hp, progress=False, verbose=0)  # fmt: skip
    nominal = get_task("consensus_nominal_v0")
    env = nominal.parallel_env(observation_fields=list(ptc_env.parallel_env().observation_layout.slices))
    policy = LearnedPolicy(env, run)
    assert policy.residual.form == "disturbance_gain" and policy.residual.action_dim == 2
    assert policy.model.action_space.shape == (2,)
    assert policy.model.observation_space.shape == (3,)  # tau and the two estimates: nothing graph-specific
    e_tf, hold = _e_tf(env, policy, seeds=nominal.seeds()[:3])
    assert np.all(e_tf < 1e-14) and np.all(hold < 1e-14)
    disturbed = get_task("consensus_disturbed_v0").parallel_env(observation_fields=list(env.observation_layout.slices))
    assert np.all(_e_tf(disturbed, LearnedPolicy(disturbed, run), seeds=[1_000_000])[0] > 1e-8)  # it does act there


def test_network_fields_choose_what_the_network_sees():
    env = _env()
    spec = PolicySpec.from_env(env)
    res = ResidualAction("tbg_sampled", spec, 1.0, form="disturbance_gain", history=2, network_fields=("tau", "e"))
    obs, _ = env.reset(seed=0)
    rows = np.stack([obs[a] for a in env.agents])
    seen = res.observe(rows)
    sl = spec.slices
    np.testing.assert_array_equal(seen[:, :1], rows[:, sl["tau"]])
    np.testing.assert_array_equal(seen[:, 1:4], rows[:, sl["e"]])
    assert seen.shape == (8, 1 + 3 + 2) and res.n_inputs(rows.shape[1]) == 6
    with pytest.raises(ValueError, match="network_fields"):
        ResidualAction("tbg_sampled", spec, 1.0, network_fields=("leader_relative_state",))
    hidden = ResidualAction(
        "tbg_sampled", spec, 1.0, form="disturbance_gain", history=2, network_fields=("tau",), show_estimates=False
    )
    assert hidden.observe(rows).shape == (8, 1) and hidden.transforms
    a = np.full((8, 2), 0.5)
    first = hidden.combine(rows, a)  # no history yet: d̂ = 0, the base protocol's input
    np.testing.assert_array_equal(first, hidden.scripted(rows))
    # The same rows again are not what the model predicts from them: the hidden estimates still act
    assert not np.allclose(hidden.combine(rows, a), hidden.scripted(rows))
