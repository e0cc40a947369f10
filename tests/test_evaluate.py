"""The evaluation harness: same seeded episodes for every policy, deterministic tables, correct aggregates."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import TINY

import ptc_env
from baselines.harness.evaluate import evaluate, parse_scenario
from baselines.references import RandomPolicy, ZeroPolicy
from baselines.registry import parse_policy_spec
from ptc_env import metrics

# Coarse and short: 12 control steps per episode.
FAST = dict(dt=0.1, t_f=1.0, horizon=1.2, integrator="exact", action_bound=10.0)
RING = "ring:n_followers=4,order=1"


def test_evaluation_is_deterministic_for_a_fixed_seed(tmp_path):
    kw = dict(
        scenario=[RING, "ring:n_followers=3,order=2"],
        episodes=3,
        seed=7,
        disturbances=["none", "paper"],
        progress=False,
        **FAST,
    )
    a = evaluate(["tbg_linear", "zero", "random"], out=tmp_path / "a", **kw)
    b = evaluate(["tbg_linear", "zero", "random"], out=tmp_path / "b", **kw)
    for f in ("summary.csv", "summary.md", "episodes.csv"):
        assert (tmp_path / "a" / f).read_text() == (tmp_path / "b" / f).read_text()
    assert len(a.rows) == 2 * 2 * 3 and len(a.episodes) == 2 * 2 * 3 * 3
    assert sorted(p.name for p in (tmp_path / "a" / "figures").glob("*.png")) == sorted(
        f"{s}__{d}.png" for s in ("ring_n_followers-4_order-1", "ring_n_followers-3_order-2") for d in ("none", "paper")
    )
    c = evaluate(["random"], **{**kw, "seed": 8, "scenario": RING, "disturbances": ["none"]})
    assert c.episodes[0]["return"] != b.episodes[[e["policy"] for e in b.episodes].index("random")]["return"]


def test_every_policy_sees_the_same_episodes_and_zero_input_drifts_as_the_open_loop():
    # fixed_time needs an opt-in field: another observation layout, the same episodes.
    ring2 = "ring:n_followers=4,order=2"
    res = evaluate(
        ["tbg_robust", "zero", "fixed_time"],
        scenario=ring2,
        episodes=4,
        seed=3,
        disturbances=["none"],
        progress=False,
        **FAST,
    )
    x0 = list(res.initial_states.values())
    assert len(x0) == 3
    for other in x0[1:]:
        for k in range(4):
            assert np.array_equal(x0[0][k], other[k])
    assert not np.array_equal(x0[0][0], x0[0][1])  # episodes differ from each other
    # Independent check: episode k's initial state is parallel_env(...).reset(seed=3 + k)'s.
    env = ptc_env.parallel_env(scenario="ring", n_followers=4, order=2, **FAST)
    env.reset(seed=5)
    assert np.array_equal(env.sim.x[0], x0[0][2])
    # v = 0 on double integrators: e_2 stays, e_1 drifts linearly: e(t_f) = (e_1(0) + t_f e_2(0), e_2(0)).
    traj0 = res.trajectories[(ring2, "none", "zero")]
    e0 = traj0.e[0]
    expected = np.sqrt(np.sum((e0[:, 0] + 1.0 * e0[:, 1]) ** 2 + e0[:, 1] ** 2))
    zero = [e for e in res.episodes if e["policy"] == "zero"]
    assert zero[0]["e_tf"] == pytest.approx(expected, rel=1e-9)
    assert all(e["max_abs_v"] == 0.0 and e["int_v2"] == 0.0 for e in zero)


def test_aggregates_match_the_episodes():
    res = evaluate(
        ["tbg_linear"],
        scenario="ring:n_followers=3,order=2",
        episodes=5,
        seed=0,
        progress=False,
        tol=0.5,
        dt=0.05,
        t_f=2.0,
        horizon=2.4,
        integrator="exact",
    )
    row, eps = res.rows[0], res.episodes
    for k in ("e_tf", "return", "int_v2", "max_abs_v", "total_variation"):
        x = np.array([e[k] for e in eps])
        assert row[f"{k}_mean"] == pytest.approx(x.mean()) and row[f"{k}_std"] == pytest.approx(x.std())
    st = np.array([e["settling_time"] for e in eps])
    assert row["settled_frac"] == np.isfinite(st).mean() and row["settling_median"] == np.median(st)
    assert row["success_rate"] == np.mean([e["e_tf"] < 0.5 and e["consensus_at_tf"] for e in eps])
    assert 0 < row["success_rate"] <= 1  # tol 0.5 is reachable at dt = 0.05
    assert "| ring:n_followers=3,order=2 | none | tbg_linear |" in res.markdown()


def test_scenario_specs_and_policy_specs():
    assert parse_scenario("ring:n_followers=200,order=3,initial_range=[-2,2]") == (
        "ring:n_followers=200,order=3,initial_range=[-2,2]",
        {"scenario": "ring", "n_followers": 200, "order": 3, "initial_range": [-2, 2]},
    )
    assert parse_scenario("paper_g1") == ("paper_g1", {"scenario": "paper_g1"})
    assert parse_policy_spec("tbg_sampled_delay:min_horizon=50,memory=1.5") == (
        "tbg_sampled_delay",
        {"min_horizon": 50, "memory": 1.5},
    )
    assert parse_policy_spec("tbg_linear") == ("tbg_linear", {})
    assert parse_policy_spec("runs/tbg_linear:x=1") is None  # not a registered name: a path
    with pytest.raises(ValueError, match="gain=value"):
        parse_policy_spec("tbg_linear:k1")
    with pytest.raises(ValueError, match="neither a registered policy"):
        evaluate(["no_such_policy"], scenario=RING, episodes=1, progress=False, **FAST)


def test_random_policy_is_seeded_and_inside_the_box():
    env = ptc_env.parallel_env(scenario="ring", n_followers=4, order=1, **FAST)
    p, q = RandomPolicy(env), RandomPolicy(env)
    p.seed(4)
    q.seed(4)
    obs = np.zeros((4, env.observation_layout.size))
    a = p.act(obs)
    assert np.array_equal(a, q.act(obs)) and np.all(np.abs(a) <= 10.0) and np.ptp(a) > 0
    assert RandomPolicy(ptc_env.parallel_env(scenario="ring", n_followers=4, order=1, dt=0.1)).bound == 10.0
    assert np.array_equal(ZeroPolicy(env).act(obs), np.zeros(4))


def test_random_policy_batched_episodes_equal_serial_seeded_ones():
    env = ptc_env.parallel_env(scenario="ring", n_followers=4, order=1, **FAST)
    p = RandomPolicy(env)
    batched = ptc_env.rollouts(env, p, [5, 6, 7])
    for k, traj in enumerate(batched):
        q = RandomPolicy(env)
        q.seed(5 + k)
        serial = ptc_env.rollout(env, lambda obs, q=q: q(obs), seed=5 + k)  # the dict path, one episode
        assert np.array_equal(traj.v, serial.v) and np.array_equal(traj.x, serial.x)
    assert not np.array_equal(batched[0].v, batched[1].v)
    res = evaluate(["random"], scenario=RING, episodes=3, seed=5, progress=False, **FAST)
    for e, traj in zip(res.episodes, batched, strict=True):  # the harness replays exactly these episodes
        assert {k: e[k] for k in ("e_tf", "max_abs_v", "return")} == {
            k: metrics.summarize(traj)[k] for k in ("e_tf", "max_abs_v", "return")
        }


def test_learned_policy_runs_in_the_harness_on_the_same_episodes_and_on_another_n(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.rl.train import train

    hp = {"n_envs": 4, "n_steps": 12, "batch_size": 144, "n_epochs": 1, "eval.every": 10**6, "eval.episodes": 2}
    hp["checkpoint_every"] = 0
    run = train("ppo", scenario="ring", timesteps=200, seed=0, out=tmp_path / "ppo", hyperparams=hp, progress=False,
                verbose=0, **TINY)  # fmt: skip
    res = evaluate(
        ["tbg_linear", "zero", str(run)],
        scenario=[RING, "ring:n_followers=200,order=1"],
        episodes=2,
        seed=1,
        progress=False,
        out=tmp_path / "eval",
        **FAST,
    )
    assert [r["policy"] for r in res.rows] == ["tbg_linear", "zero", "ppo"] * 2
    for s in (RING, "ring:n_followers=200,order=1"):
        x = [res.initial_states[(s, "none", p)] for p in ("tbg_linear", "zero", "ppo")]
        assert all(np.array_equal(x[0][k], xi[k]) for xi in x[1:] for k in range(2))
    big = res.trajectories[("ring:n_followers=200,order=1", "none", "ppo")]
    assert big.v.shape == (12, 200) and np.all(np.abs(big.v) <= 10.0)
    with pytest.raises(ValueError, match="observation layout"):  # order 2: another observation size
        evaluate([str(run)], scenario="ring:n_followers=3,order=2", episodes=1, progress=False, **FAST)
    assert res.rows[2]["trained_dt"] == 0.1 and "trained_dt" not in res.rows[0]
    with pytest.warns(UserWarning, match="trained at dt = 0.1 and is evaluated at dt = 0.05"):
        evaluate([str(run)], scenario=RING, episodes=1, progress=False, **{**FAST, "dt": 0.05})


def test_cli_evaluate_writes_the_tables(tmp_path, capsys):
    from baselines.cli import main

    assert (
        main(
            [
                "evaluate",
                "--policy",
                "tbg_linear",
                "--policy",
                "zero",
                "--scenario",
                RING,
                "--episodes",
                "2",
                "--dt",
                "0.1",
                "--t-f",
                "1",
                "--horizon",
                "1.2",
                "--disturbance",
                "none",
                "--disturbance",
                "constant",
                "--no-figures",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| ring:n_followers=4,order=1 | constant | zero |" in text
    assert (tmp_path / "summary.csv").read_text().count("\n") == 1 + 4


def test_summary_caption_and_the_figures_labelled_tolerance(tmp_path):
    from baselines.harness.evaluate import overlay_figures

    res = evaluate(
        ["tbg_linear", "zero"],
        scenario=RING,
        episodes=2,
        disturbances=["none", "paper"],
        progress=False,
        out=tmp_path,
        **FAST,
    )
    text = (tmp_path / "summary.md").read_text()
    caption, table = text.split("\n\n| scenario |")
    for needle in ("dt = 0.1 s", "t_f = 1 s", "tolerance 0.01", "exact zero-order hold", "`paper`", "seconds"):
        assert needle in caption, needle
    header = ("| scenario |" + table).splitlines()[0]
    assert "max\\|v\\|" in header and header.count(" | ") == 11  # 12 columns, the | in max|v| escaped
    figs = overlay_figures(res)
    assert sorted(figs) == [(RING, "none"), (RING, "paper")]
    for fig in figs.values():
        ax_e, ax_v = fig.axes
        tol = [ln for ln in ax_e.get_lines() if ln.get_gid() == "tolerance"]
        assert len(tol) == 1 and tol[0].get_label() == "tolerance 0.01" and np.allclose(tol[0].get_ydata(), 0.01)
        assert "tolerance 0.01" in [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        assert sorted(ln.get_gid() for ln in ax_e.get_lines() if ln.get_gid().startswith("error:")) == [
            "error:tbg_linear",
            "error:zero",
        ]
