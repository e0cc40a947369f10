"""Ray Tune over train(): two tiny trials on the local machine, each a complete run folder. Skipped without
ray[tune] (its own CI step)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import load_script

ray = pytest.importorskip("ray")
tune = pytest.importorskip("ray.tune")
pytest.importorskip("stable_baselines3")

from baselines.rl.run_folder import env_config_from_kwargs, find_run_files, load_run_config  # noqa: E402
from baselines.rl.tune import (  # noqa: E402
    TRIAL_KEYS,
    _train_kwargs,
    check_trial_config,
    load_space,
    search_space,
    tune_train,
)

# The examples' quick task, so that the test exercises what the example runs.
example = load_script("examples/tune_ppo.py")
TINY = example.QUICK_ENV
HP = {"n_envs": 2, "n_steps": 12, "batch_size": 72, "n_epochs": 2, "eval.every": 10**6, "eval.episodes": 4}


def test_two_trials_write_run_folders(local_ray, tmp_path):
    out = tmp_path / "tune_ppo"
    space = {
        "scenario": example.QUICK_SCENARIO,
        "timesteps": 144,
        "seed": 3,
        "hyperparams": {**HP, "learning_rate": tune.grid_search([3e-4, 1e-3]), "checkpoint_every": 0},
        "env": TINY,
    }
    grid = tune_train(space, out=out, verbose=0)
    assert len(grid) == 2 and not grid.errors, grid.errors
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert sorted(float(r["config.hyperparams.learning_rate"]) for r in rows) == [3e-4, 1e-3]
    for r in rows:
        run = Path(r["run_folder"])
        assert run.parent.parent == out.resolve()  # <out>/trial_<id>/run: kept where Tune keeps the trial
        find_run_files(run)  # model.zip, vecnormalize.json, config.yaml: loadable by LearnedPolicy / evaluate
        cfg = load_run_config(run)
        env = env_config_from_kwargs(cfg["env"]["kwargs"])  # the smoke scenario with the quick clock
        assert cfg["seed"] == 3 and (env.n_followers, env.t_f, env.max_steps) == (3, 1.0, 12)
        assert cfg["hyperparams"]["algo"]["learning_rate"] == float(r["config.hyperparams.learning_rate"])
        final = json.loads((run / "eval.json").read_text())
        assert final["num_timesteps"] == 144
        assert float(r["mean_return"]) == pytest.approx(final["final_eval"]["mean_return"])
    best = grid.get_best_result()
    assert best.metrics["mean_return"] == max(float(r["mean_return"]) for r in rows)
    # A non-empty out is refused; overwrite replaces only an earlier experiment (one with trials.csv).
    with pytest.raises(FileExistsError, match="not empty"):
        tune_train(space, out=out, verbose=0)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        tune_train(space, out=tmp_path / "other", overwrite=True, verbose=0)
    assert (tmp_path / "other" / "notes.txt").exists()


def test_a_bad_trial_key_is_one_line_naming_it():
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['lr'\]") as exc:
        check_trial_config({"lr": 1e-3, "scenario": "ring"})
    assert "\n" not in str(exc.value) and all(k in str(exc.value) for k in TRIAL_KEYS)
    with pytest.raises(ValueError, match="param_space.env must be a dict"):
        check_trial_config({"env": [1, 2]})


def test_a_plain_search_space_from_yaml(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text(
        "scenario: {grid_search: [paper_g2, ring]}\n"
        "timesteps: 1000\n"
        "seed: {randint: [0, 100]}\n"
        "hyperparams: {learning_rate: {loguniform: [1.0e-4, 1.0e-3]}, n_steps: 24}\n"
        "env: {disturbance: {choice: [none, paper]}, dt: 0.1}\n"
    )
    space = load_space(path)
    assert space["scenario"] == {"grid_search": ["paper_g2", "ring"]}  # Tune's own grid marker
    assert isinstance(space["seed"], tune.search.sample.Integer)
    assert isinstance(space["hyperparams"]["learning_rate"], tune.search.sample.Float)
    assert space["hyperparams"]["n_steps"] == 24 and space["env"]["dt"] == 0.1
    assert isinstance(space["env"]["disturbance"], tune.search.sample.Categorical)
    with pytest.raises(ValueError, match=r"param_space.hyperparams.learning_rate.uniform needs \[low, high\]"):
        search_space({"hyperparams": {"learning_rate": {"uniform": [1.0]}}})
    with pytest.raises(ValueError, match="unknown key"):
        search_space({"lr": {"choice": [1, 2]}})


def test_a_trial_configuration_becomes_train_arguments():
    kw = _train_kwargs(
        {
            "task": "consensus_disturbed_v0",
            "timesteps": 1e5,
            "seed": 7.0,
            "residual": "tbg_sampled",
            "features": ["e_prev"],
            "hyperparams": {"learning_rate": 1e-3},
            "env": {"obs_dtype": "float32"},
        }
    )
    assert kw == {
        "task": "consensus_disturbed_v0",
        "timesteps": 100000,
        "seed": 7,
        "residual": "tbg_sampled",
        "features": ["e_prev"],
        "hyperparams": {"learning_rate": 1e-3},
        "obs_dtype": "float32",
    }
