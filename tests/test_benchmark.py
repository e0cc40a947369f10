"""The benchmark harness on the frozen tasks: scripted and learned rows, statistics, the CLI and training on a task."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import load_script

import ptc_env
from baselines.cli import main
from baselines.harness.benchmark import reaggregate, run_benchmark
from baselines.harness.specs import resolve_policy
from baselines.harness.stats import iqm
from baselines.policy import PolicySpec
from baselines.registry import fields_for, make_policy
from baselines.rl.residual import DisturbanceEstimate, ResidualAction
from ptc_env import metrics
from ptc_env.disturbances import Constant
from ptc_env.tasks import get_task

pytestmark = pytest.mark.xdist_group("benchmark")  # one worker builds the module fixture (pyproject addopts)
pytest.importorskip("stable_baselines3")

NOMINAL = "consensus_nominal_v0"
TINY_HP = {
    "n_envs": 2,
    "n_steps": 120,
    "batch_size": 480,
    "n_epochs": 1,
    "eval.every": 10**9,
    "eval.episodes": 2,
    "checkpoint_every": 0,
}


@pytest.fixture(scope="module")
def method(tmp_path_factory):
    from baselines.rl.train import train

    folder = tmp_path_factory.mktemp("runs") / "ppo_residual"
    for seed in (0, 1):
        train("ppo", task=NOMINAL, residual="tbg_sampled", features=["disturbance_estimate"], timesteps=1920,
              seed=seed, out=folder / f"seed{seed}", hyperparams=TINY_HP, progress=False, verbose=0)  # fmt: skip
    return folder


def test_scripted_rows_are_on_the_same_episodes_with_their_statistics(tmp_path):
    r = run_benchmark(NOMINAL, ["tbg_sampled", "zero"], out=tmp_path, progress=False, n_resamples=200)
    sampled, zero = r.rows
    every = pytest.approx((1.0, 0.025 ** (1 / 100), 1.0))  # 100/100: Clopper-Pearson's [0.964, 1], not [1, 1]
    assert sampled["success_1e-2"] == every and sampled["success_1e-4"] == every
    assert sampled["e_tf"][0] < 1e-13 and sampled["diverged"] == 0.0 and sampled["saturation"] == 0.0
    assert zero["success_1e-2"][0] == 0.0 and zero["int_v2"][0] == 0.0
    eps = [e for e in r.episodes if e["policy"] == "tbg_sampled"]
    assert len(eps) == get_task(NOMINAL).episodes
    assert sampled["e_tf"][0] == pytest.approx(iqm([e["e_tf"] for e in eps]))
    assert [e["e0"] for e in eps] == [e["e0"] for e in r.episodes if e["policy"] == "zero"]  # same x(0)
    assert sampled["e_tf"][1] <= sampled["e_tf"][0] <= sampled["e_tf"][2]
    text = (tmp_path / "summary.md").read_text()
    assert "exact binomial (Clopper-Pearson)" in text and "| tbg_sampled | 1 |" in text and NOMINAL in text
    assert json.loads((tmp_path / "summary.json").read_text())["task"]["name"] == NOMINAL
    assert (tmp_path / "figures" / f"{NOMINAL}.png").stat().st_size > 10_000


def test_a_scripted_spec_with_gains_is_that_policy_on_the_same_episodes(tmp_path):
    """``name:gain=value`` is ``make_policy(name, env, gain=value)``: its episodes equal independent rollouts."""
    task = dataclasses.replace(get_task("consensus_delayed_v0"), episodes=6)
    r = run_benchmark(task, ["tbg_sampled_delay:min_horizon=50", "tbg_sampled_delay"], progress=False, n_resamples=50)
    tuned, default = r.rows
    assert tuned["policy"] == "tbg_sampled_delay:min_horizon=50" and tuned["kind"] == "scripted"
    env = task.parallel_env(observation_fields=fields_for(["tbg_sampled_delay"]))
    for h, row in ((50, tuned), (40, default)):
        found = ptc_env.rollouts(env, make_policy("tbg_sampled_delay", env, min_horizon=h), task.seeds(),
                                 reduce=metrics.summarize)  # fmt: skip
        got = [e["e_tf"] for e in r.episodes if e["policy"] == row["policy"]]
        assert got == [m["e_tf"] for m in found]
    assert tuned["e_tf"][0] != default["e_tf"][0]  # the gain reached the policy


def test_a_residual_on_a_tuned_protocol_keeps_its_gains(tmp_path):
    """The base's gains reach the run's config, its command line and the policy evaluation rebuilds."""
    from baselines.harness.specs import make_eval_policy, policy_fields
    from baselines.rl.train import train

    run = train("ppo", task="consensus_delayed_v0", residual="tbg_sampled_delay", residual_gains={"min_horizon": 50},
                timesteps=240, seed=0, out=tmp_path / "r", hyperparams=TINY_HP, progress=False, verbose=0)  # fmt: skip
    assert (run / "command.txt").read_text().count("residual_gains={'min_horizon': 50}") == 1
    env = get_task("consensus_delayed_v0").parallel_env(observation_fields=policy_fields(str(run)))
    assert make_eval_policy(str(run), env).residual.base.min_horizon == 50


def test_a_learned_method_is_its_training_runs(method, tmp_path):
    label, runs = resolve_policy(str(method))
    assert label == "ppo_residual" and [p.rsplit("/", 1)[-1] for p in runs] == ["seed0", "seed1"]
    r = run_benchmark(NOMINAL, [str(method)], out=tmp_path, progress=False, n_resamples=200)
    (row,) = r.rows
    assert row["kind"] == "learned" and row["runs"] == 2 and row["trained_on"] == NOMINAL
    assert len(r.episodes) == 2 * get_task(NOMINAL).episodes
    assert (tmp_path / "figures" / "learning_ppo_residual.png").is_file()
    header = (method / "seed0" / "evaluations.csv").read_text().splitlines()[0]
    assert "success_1e-2" in header and "median_T_s_1e-2" in header


def test_reaggregating_a_folder_from_its_episodes_writes_the_same_summaries(method, tmp_path):
    task = dataclasses.replace(get_task(NOMINAL), episodes=6)
    r = run_benchmark(task, ["tbg_sampled", "zero", str(method)], out=tmp_path, figures=False, progress=False,
                      n_resamples=50)  # fmt: skip
    assert r.rows[2]["runs"] == 2 and r.rows[2]["e_tf"][1] < r.rows[2]["e_tf"][2]  # the two-level bootstrap
    names = ("summary.md", "summary.csv", "summary.json")
    written = {n: (tmp_path / n).read_bytes() for n in names}
    data = json.loads(written["summary.json"])
    data["rows"][2]["e_tf_low"] = data["rows"][0]["success_1e-2_low"] = -1.0  # statistics that are not the episodes'
    (tmp_path / "summary.json").write_text(json.dumps(data, indent=2))
    (tmp_path / "summary.md").write_text("")
    (tmp_path / "summary.csv").write_text("")
    again = reaggregate(tmp_path, n_resamples=50)
    assert [(row["policy"], row["runs"]) for row in again.rows] == [
        ("tbg_sampled", 1),
        ("zero", 1),
        ("ppo_residual", 2),
    ]
    assert {n: (tmp_path / n).read_bytes() for n in names} == written
    tool = load_script("tools/benchmark_files.py")
    assert tool.main(["--reaggregate", str(tmp_path)]) == 0  # the default 2,000 resamples: other bootstrap ends
    assert json.loads((tmp_path / "summary.json").read_text())["rows"][2]["e_tf"] == data["rows"][2]["e_tf"]


def test_two_runs_both_named_seed0_are_two_rows_with_their_own_figures(method, tmp_path):
    import shutil

    for sub in ("a", "b"):
        shutil.copytree(method / "seed0", tmp_path / "runs" / sub / "seed0")
    task = dataclasses.replace(get_task(NOMINAL), episodes=3)
    specs = [str(tmp_path / "runs" / sub / "seed0") for sub in ("a", "b")]
    r = run_benchmark(task, specs, out=tmp_path / "out", progress=False, n_resamples=50)
    assert [row["policy"] for row in r.rows] == ["a/seed0", "b/seed0"] and sorted(r.curves) == ["a/seed0", "b/seed0"]
    assert [e["policy"] for e in r.episodes] == ["a/seed0"] * 3 + ["b/seed0"] * 3
    assert "| a/seed0 | 1 |" in (tmp_path / "out" / "summary.md").read_text()
    for sub in ("a", "b"):
        assert (tmp_path / "out" / "figures" / f"learning_{sub}_seed0.png").is_file()


def test_evaluate_a_run_without_task_uses_its_training_task(method, tmp_path, capsys):
    assert main(["evaluate", "--policy", str(method / "seed0"), "--out", str(tmp_path / "e")]) == 0
    assert f"training task {NOMINAL}" in capsys.readouterr().out
    assert json.loads((tmp_path / "e" / "summary.json").read_text())["task"]["name"] == NOMINAL


def test_evaluate_on_the_validation_split_writes_its_seeds_and_says_so(tmp_path, capsys):
    assert main(["evaluate", "--task", NOMINAL, "--policy", "tbg_sampled", "--split", "validation",
                 "--out", str(tmp_path), "--no-figures"]) == 0  # fmt: skip
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["split"] == "validation" and data["task"]["validation_seed"] == 500_000
    seeds = [int(line.split(",")[3]) for line in (tmp_path / "episodes.csv").read_text().splitlines()[1:]]
    assert seeds == get_task(NOMINAL).seeds("validation") == list(range(500_000, 500_100))
    assert "validation split: 100 episodes, seeds 500000..500099" in (tmp_path / "summary.md").read_text()
    assert main(["evaluate", "--policy", "tbg_sampled", "--split", "validation", "--out", str(tmp_path / "x")]) == 2
    assert "--split chooses a task's seed set: it needs --task" in capsys.readouterr().err


def test_a_learned_row_gets_its_verdict_against_the_strongest_scripted_row(method, tmp_path):
    r = run_benchmark(NOMINAL, ["zero", "tbg_sampled", str(method)], out=tmp_path, progress=False, n_resamples=200,
                      figures=False)  # fmt: skip
    learned = r.rows[-1]
    assert [v["policy"] for v in r.validation] == ["zero", "tbg_sampled"]  # the scripted rows, on validation
    assert {v["first_seed"] for v in r.validation} == {500_000}
    assert learned["vs"] == "tbg_sampled" and learned["verdict"] in ("wins", "ties", "loses")
    eps = {e["policy"]: [] for e in r.episodes}
    for e in r.episodes:
        eps[e["policy"]].append(e["e_tf"])
    per_episode = np.mean(np.reshape(eps[learned["policy"]], (2, -1)), axis=0)  # two runs, averaged per episode
    assert learned["d_e_tf"][0] == pytest.approx(np.mean(per_episode - np.array(eps["tbg_sampled"])))
    assert (tmp_path / "validation.csv").is_file()
    assert "verdict" in (tmp_path / "summary.md").read_text()


def test_a_task_is_frozen_on_the_command_line_and_in_train(tmp_path, capsys):
    from baselines.rl.train import train

    assert main(["evaluate", "--task", NOMINAL, "--dt", "0.1", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--dt" in err and "fixes the environment" in err
    assert main(["train", "--task", NOMINAL, "--dt", "0.1", "--out", str(tmp_path / "b")]) == 2
    assert "--dt" in capsys.readouterr().err
    with pytest.raises(ValueError, match="frozen"):
        train("ppo", task=NOMINAL, out=tmp_path / "c", dt=0.1, progress=False, verbose=0)
    assert main(["tasks"]) == 0
    assert "consensus_disturbed_v0" in capsys.readouterr().out


def test_disturbance_estimate_is_the_lumped_constant_disturbance():
    # rho_i = c for all i: agent i's error obeys e^(n) = w_i - (beta_i - sum_j a_ij) c = w_i - b_i c exactly, and
    # a constant enters like a held input, so the one-step ZOH residual recovers -b_i c to rounding
    c = 0.7
    env = ptc_env.parallel_env(scenario="paper_g2", dt=0.05, integrator="exact", comm_delay=0,
                               disturbance=Constant(c=c), initial_state="uniform")  # fmt: skip
    res = ResidualAction("tbg_sampled", PolicySpec.from_env(env), 0.0, features=["disturbance_estimate"])
    obs, _ = env.reset(seed=3)
    b = env.sim.beta - np.asarray(env.sim.graph.adjacency.sum(axis=1)).ravel()
    for k in range(5):
        rows = np.stack([obs[a] for a in env.agents])
        d = res.observe(rows)[:, -1]
        if k == 0:
            assert np.all(d == 0.0)  # no history yet
        else:
            np.testing.assert_allclose(d, -b * c, atol=1e-9)
        v = res.combine(rows, np.zeros(len(rows)))
        obs, *_ = env.step({a: v[i : i + 1] for i, a in enumerate(env.agents)})
    res.reset(np.array([0]))
    assert res.observe(np.stack([obs[a] for a in env.agents]))[0, -1] == 0.0  # a reset row forgets its history


def test_the_disturbance_estimate_needs_no_global_information():
    spec = PolicySpec.from_env(ptc_env.parallel_env(scenario="paper_g2", dt=0.05))
    est = DisturbanceEstimate(spec)
    assert set(spec.slices) >= {"e", "beta", "leader_feedforward", "neighbour_input"}
    assert "leader_relative_state" not in spec.slices
    with pytest.raises(ValueError, match="features: unknown"):
        ResidualAction("tbg_sampled", spec, 1.0, features=["oracle"])
    assert est.size == 1
