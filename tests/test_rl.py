"""Training, saving, loading, resuming and the residual mode on a tiny, easy configuration.

The tiny task: a ring of 3 single integrators (n = 1), dt = 0.1, t_f = 1, 12 steps per episode; the learning
thresholds and the returns they were set against are in docs/measurements.md ("The learning tests").
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.xdist_group("rl")  # one worker builds the module fixture (pyproject addopts)
pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

from conftest import TINY  # noqa: E402

import ptc_env  # noqa: E402
from baselines import make_policy  # noqa: E402
from baselines.rl import PTCVecEnv, ResidualVecEnv  # noqa: E402
from baselines.rl.hyperparams import ALGOS, algo_class, load_hyperparams  # noqa: E402
from baselines.rl.learned import LearnedPolicy  # noqa: E402
from baselines.rl.run_folder import (  # noqa: E402
    env_config_from_kwargs,
    find_resume_point,
    find_run_files,
    load_normalization,
    load_run_config,
)
from baselines.rl.train import evaluate_model, train  # noqa: E402

HP = {
    "n_envs": 8,
    "n_steps": 24,
    "batch_size": 192,
    "n_epochs": 5,
    "learning_rate": 1e-3,
    "eval.every": 1000,
    "eval.episodes": 16,
    "checkpoint_every": 0,
    "policy_kwargs": {"net_arch": {"pi": [32, 32], "vf": [32, 32]}},
}


def tiny_env(**kw):
    return ptc_env.parallel_env(scenario="ring", **{**TINY, "action_bound": 10.0, **kw})


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ppo_tiny"
    return train(
        "ppo", scenario="ring", timesteps=4000, seed=0, out=out, hyperparams=HP, progress=False, verbose=0, **TINY
    )


def test_training_improves_the_evaluation_return(run):
    rows = list(__import__("csv").DictReader(open(run / "evaluations.csv")))
    first, last = float(rows[0]["mean_return"]), float(rows[-1]["mean_return"])
    assert int(rows[0]["timesteps"]) == 0
    assert first < -10.0  # measured -21.0 untrained
    assert last > 0.4 * first  # measured -3.3 at 4,000 steps: the return at least more than halved
    for f in (
        "model.zip",
        "vecnormalize.json",
        "best_vecnormalize.json",
        "config.yaml",
        "command.txt",
        "eval.json",
        "evaluations.csv",
        "best_model.zip",
        "logs/progress.csv",
    ):
        assert (run / f).exists(), f


def test_run_config_records_the_resolved_setup(run):
    cfg = load_run_config(run)
    assert cfg["algo"] == "ppo" and cfg["seed"] == 0 and cfg["hyperparams_version"] == 2
    assert cfg["env"]["resolved"]["max_steps"] == 12 and cfg["env"]["resolved"]["action_bound"] == 10.0
    assert cfg["hyperparams"]["algo"]["n_steps"] == 24 and cfg["num_slots"] == 24
    assert cfg["observation"]["slices"]["e"] == [0, 1] and cfg["observation"]["size"] == 7
    assert set(cfg["versions"]) >= {"stable_baselines3", "torch", "ptc_env"}
    # The saved keyword arguments rebuild the same env.
    rebuilt = env_config_from_kwargs(cfg["env"]["kwargs"])
    assert (rebuilt.dt, rebuilt.t_f, rebuilt.order, rebuilt.n_followers, rebuilt.normalize_actions) == (
        0.1,
        1.0,
        1,
        3,
        True,
    )
    assert "train(" in (run / "command.txt").read_text()


def test_save_load_round_trip_gives_identical_actions(run):
    """The final evaluation in eval.json used the in-memory model and normalization; the loaded ones replay it."""
    import json

    final = json.loads((run / "eval.json").read_text())["final_eval"]
    cfg = load_run_config(run)
    model = algo_class("ppo").load(run / "model.zip", device="cpu")
    config, vn = env_config_from_kwargs(cfg["env"]["kwargs"]), load_normalization(run / "vecnormalize.json")
    again = evaluate_model(model, config, vn, final["seed"], final["episodes"])
    assert again["returns"] == final["returns"]

    # LearnedPolicy = normalize with the saved statistics, deterministic action, times the training bound.
    env = tiny_env()
    pol = LearnedPolicy(env, run)
    obs = np.random.default_rng(1).normal(size=(5, env.observation_layout.size))
    a, _ = model.predict(vn.normalize_obs(obs).astype(np.float32), deterministic=True)
    assert a.dtype == np.float32  # the float32 action space; the policy scales in float64
    assert np.array_equal(pol.act(obs), np.clip(a.astype(float).reshape(-1), -1, 1) * 10.0)
    # Rows are independent: any number of agents, in any grouping (up to float32 matmul rounding, which
    # depends on the batch size).
    assert np.allclose(pol.act(obs), np.concatenate([pol.act(obs[i : i + 1]) for i in range(5)]), rtol=0, atol=1e-5)


def test_learned_policy_refuses_another_observation_layout(run):
    with pytest.raises(ValueError, match="observation layout"):
        LearnedPolicy(tiny_env(order=2), run)
    with pytest.raises(ValueError, match="observation layout"):
        LearnedPolicy(
            tiny_env(
                observation_fields=(
                    "e",
                    "e0",
                    "t",
                    "tau",
                    "neighbour_input",
                    "leader_feedforward",
                    "beta",
                    "leader_weight",
                )
            ),
            run,
        )
    with pytest.raises(ValueError, match="observation layout"):  # same size, other order of fields
        LearnedPolicy(
            tiny_env(observation_fields=("e", "e0", "tau", "t", "neighbour_input", "leader_feedforward", "beta")), run
        )
    LearnedPolicy(tiny_env(n_followers=11), run)  # another N is fine: the observation is local


def test_learned_policy_runs_on_a_larger_ring_through_rollout(run):
    env = tiny_env(n_followers=40)
    traj = ptc_env.rollout(env, LearnedPolicy(env, run), seed=3)
    assert traj.v.shape == (12, 40) and np.all(np.abs(traj.v) <= 10.0) and not traj.diverged


def _csv_rows(path):
    with open(path) as fh:
        return list(csv.reader(fh))


def test_resume_from_a_checkpoint_continues_num_timesteps(tmp_path):
    out = tmp_path / "ppo_resume"
    hp = {**HP, "checkpoint_every": 576, "eval.every": 100000}
    train("ppo", scenario="ring", timesteps=1152, seed=0, out=out, hyperparams=hp, progress=False, verbose=0, **TINY)
    ckpts = sorted((out / "checkpoints").glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[2]))
    assert [c.name for c in ckpts] == ["rl_model_576_steps.zip", "rl_model_1152_steps.zip"]
    assert (out / "checkpoints" / "rl_model_vecnormalize_576_steps.json").exists()
    final_model, final_eval = (out / "model.zip").read_bytes(), (out / "eval.json").read_text()
    progress = _csv_rows(out / "logs" / "progress.csv")
    assert len(progress) == 3  # a header and one row per rollout

    # Resumed from the older checkpoint and stopped: a new checkpoint, the finished run's final files untouched.
    calls = []
    stop = lambda: len(calls) > 30 or calls.append(1)  # noqa: E731  (False 31 times: before learning, 30 steps)
    train(resume=ckpts[0], timesteps=2304, progress=False, verbose=0, stop_requested=stop)
    assert (out / "model.zip").read_bytes() == final_model and (out / "eval.json").read_text() == final_eval
    stopped = out / "checkpoints" / "rl_model_1320_steps.zip"  # 576 + 31 steps of 24 slots
    assert algo_class("ppo").load(stopped, device="cpu").num_timesteps == 1320
    progress2 = _csv_rows(out / "logs" / "progress.csv")
    width = len(progress[0])
    assert [r[:width] for r in progress2[: len(progress)]] == progress  # appended, not truncated
    mark = dict(zip(progress2[0], progress2[len(progress)]))  # the resume is marked where the log goes back
    assert (mark["resume/from_timesteps"], mark["resume/last_logged_timesteps"]) == ("576", "1152")
    assert "older checkpoint" in mark["resume/note"]

    train(resume=ckpts[0], timesteps=2304, progress=False, verbose=0)
    model = algo_class("ppo").load(out / "model.zip", device="cpu")
    assert model.num_timesteps == 2304  # 576 from the checkpoint + 3 rollouts of 576
    assert (out / "model.prev.zip").read_bytes() == final_model and (out / "eval.prev.json").read_text() == final_eval
    assert json.loads((out / "eval.json").read_text())["num_timesteps"] == 2304
    rows = list(csv.DictReader(open(out / "evaluations.csv")))
    assert [int(r["timesteps"]) for r in rows] == [0, 576]  # each resumed run evaluates at its start ...
    aside = list(csv.DictReader(open(out / "evaluations.discarded.csv")))
    assert [int(r["timesteps"]) for r in aside] == [576]  # ... and the row it redoes is set aside
    progress3 = _csv_rows(out / "logs" / "progress.csv")
    assert [r[: len(progress2[0])] for r in progress3[: len(progress2)]] == progress2 and len(progress3) == len(
        progress2
    ) + 4  # a marked row, then 3 rollouts
    vn = load_normalization(out / "vecnormalize.json")
    vn0 = load_normalization(out / "checkpoints" / "rl_model_vecnormalize_576_steps.json")
    assert vn.obs_count > vn0.obs_count  # the normalization continued too
    assert len((out / "command.txt").read_text().strip().splitlines()) >= 3
    # A run folder resumes from its newest checkpoint; reaching the target already does nothing.
    assert find_resume_point(out)[0].name == "rl_model_2304_steps.zip"
    train(resume=out, timesteps=2304, progress=False, verbose=0)
    assert (out / "model.prev.zip").read_bytes() == final_model


@pytest.mark.parametrize("base", ["tbg_linear", "tbg_robust"])
def test_residual_with_zero_correction_is_the_scripted_protocol(base):
    cfg = ptc_env.make_config(
        "paper_g2", dt=0.1, initial_state="uniform", action_bound=10.0, normalize_actions=True, disturbance="paper"
    )
    ref = PTCVecEnv(cfg, n_envs=3, seed=5)
    res = ResidualVecEnv(PTCVecEnv(cfg, n_envs=3, seed=5), base, scale=2.0)
    scripted = make_policy(base, ref)
    o_ref, o_res = ref.reset(), res.reset()
    for _ in range(cfg.max_steps + 3):  # through the auto-reset
        # the network sees float32; the base acted on the env's float64 rows, the same as the reference's
        assert o_res.dtype == np.float32 and np.array_equal(o_ref.astype(np.float32), o_res)
        assert np.array_equal(o_ref, res._obs)
        a, _ = scripted.predict(o_ref)
        o_ref, r_ref, d_ref, _ = ref.step(a)
        o_res, r_res, d_res, _ = res.step(np.zeros((res.num_envs, 1)))
        assert np.array_equal(r_ref, r_res) and np.array_equal(d_ref, d_res)
    # A correction moves v by scale * a (before the actuator bound).
    res.reset()
    v0 = res.residual.scripted(res._obs)
    res.step(np.full((res.num_envs, 1), 0.5))
    assert np.allclose(res.venv.sim.v.reshape(-1), np.clip(v0 + 1.0, -10, 10))


def test_residual_learned_policy_with_zero_scale_replays_the_protocol(tmp_path):
    out = train(
        "ppo",
        scenario="ring",
        timesteps=200,
        seed=0,
        out=tmp_path / "res",
        residual="tbg_linear",
        hyperparams={**HP, "residual_scale": 0.0, "eval.every": 10**6},
        progress=False,
        verbose=0,
        **TINY,
    )
    assert load_run_config(out)["residual"] == {
        "base": "tbg_linear",
        "scale": 0.0,
        "gains": {},
        "features": [],
        "form": "additive",
        "history": 3,
        "network_fields": None,
        "show_estimates": True,
    }
    env = tiny_env()
    learned = ptc_env.rollout(env, LearnedPolicy(env, out), seed=2)
    scripted = ptc_env.rollout(env, make_policy("tbg_linear", env), seed=2)
    assert np.array_equal(learned.v, scripted.v) and np.array_equal(learned.e, scripted.e)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_algorithms_train_save_and_load(tmp_path, algo, capsys):
    hp = {
        "n_envs": 2,
        "learning_starts": 60,
        "batch_size": 32,
        "gradient_steps": 1,
        "buffer_size": 5000,
        "eval.every": 10**6,
        "eval.episodes": 2,
        "checkpoint_every": 0,
        "policy_kwargs": {"net_arch": [16, 16]},
    }
    out = train(
        algo,
        scenario="ring",
        timesteps=182,  # not a whole number of train_freq steps of the 6 slots: learning goes on to 186
        seed=0,
        out=tmp_path / algo,
        hyperparams=hp,
        progress=False,
        verbose=0,
        tensorboard=True,
        **TINY,
    )
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        assert "tensorboard is not installed" in capsys.readouterr().out
    cfg = load_run_config(out)
    assert cfg["timesteps"] == 182 and cfg["timesteps_planned"] == 186
    assert json.loads((out / "eval.json").read_text())["num_timesteps"] == 186
    env = tiny_env(n_followers=5)
    v = LearnedPolicy(env, out).act(np.zeros((5, env.observation_layout.size)))
    assert v.shape == (5,) and np.all(np.abs(v) <= 10.0)


def test_recurrent_ppo_trains_and_keeps_one_memory_per_row(tmp_path):
    """sb3-contrib's RecurrentPPO through the same train(): each row (agent) carries its own LSTM state from
    its episode start, so a batch acts as separate episodes do, and reset(rows) restarts only those rows."""
    pytest.importorskip("sb3_contrib")
    hp = {**HP, "n_envs": 4, "n_steps": 12, "batch_size": 48, "n_epochs": 2, "eval.every": 100, "eval.episodes": 4}
    hp["policy_kwargs"] = {"net_arch": {"pi": [16], "vf": [16]}, "lstm_hidden_size": 8}
    out = train("recurrent_ppo", scenario="ring", timesteps=300, seed=0, out=tmp_path / "rppo", hyperparams=hp,
                progress=False, verbose=0, **TINY)  # fmt: skip
    assert load_run_config(out / "config.yaml")["algo"] == "recurrent_ppo"
    assert (out / "evaluations.csv").is_file()
    env = tiny_env()
    policy = LearnedPolicy(env, out)
    batch = ptc_env.rollouts(env, policy, [0, 1, 2])
    for seed, traj in zip([0, 1, 2], batch):
        alone = ptc_env.rollout(env, policy, seed=seed)
        np.testing.assert_allclose(alone.v, traj.v, rtol=0, atol=1e-5)  # float32 network, other batch shapes
    obs = np.tile(np.linspace(-1.0, 1.0, env.observation_layout.size), (3, 1))
    policy.reset()
    first = policy.act(obs)
    second = policy.act(obs)
    assert not np.allclose(first, second)  # the same row one step later: the memory changed the action
    policy.reset(np.array([1]))
    third = policy.act(obs)
    assert third[1] == first[1] and third[0] != first[0]  # row 1 starts over, rows 0 and 2 go on


def test_hyperparameter_files_are_versioned_and_overridable():
    for algo in ALGOS:
        hp = load_hyperparams(algo)
        assert hp["version"] >= 1 and hp["scenario"] == "paper_g2"
        assert hp["env"]["normalize_actions"] is True and np.isfinite(hp["env"]["action_bound"])
    hp = load_hyperparams("ppo", "ring", {"n_steps": 7, "eval.every": 5, "n_envs": 3})
    assert hp["algo"]["n_steps"] == 7 and hp["eval"]["every"] == 5 and hp["n_envs"] == 3
    assert hp["env"]["initial_range"] == [-2.0, 2.0]  # the ring section
    assert hp["algo"]["batch_size"] == load_hyperparams("ppo")["algo"]["batch_size"]  # untouched
    with pytest.raises(ValueError, match="normalize_actions"):
        train("ppo", scenario="ring", timesteps=10, out="/nonexistent", normalize_actions=False, **TINY)


def test_find_run_files_pairs_checkpoints_with_their_normalization(tmp_path):
    (tmp_path / "checkpoints").mkdir()
    for f in ("config.yaml", "checkpoints/rl_model_96_steps.zip", "checkpoints/rl_model_vecnormalize_96_steps.json"):
        (tmp_path / f).write_text("")
    m, v, c = find_run_files(tmp_path / "checkpoints" / "rl_model_96_steps.zip")
    assert v.name == "rl_model_vecnormalize_96_steps.json" and c == tmp_path / "config.yaml"
    with pytest.raises(FileNotFoundError, match="model.zip"):
        find_run_files(tmp_path)


def test_the_cli_does_not_import_torch():
    code = (
        "import sys, baselines.cli as c, baselines.rl.train, baselines.harness.evaluate, baselines.rl.learned; "
        "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------------- run folders: one run, atomic, no pickle
SMALL = {**HP, "n_steps": 12, "batch_size": 144, "n_epochs": 1, "eval.every": 144, "eval.episodes": 4}


def _small(out, **kw):
    return train(
        "ppo", scenario="ring", timesteps=288, out=out, hyperparams=SMALL, progress=False, verbose=0, **{**TINY, **kw}
    )


def test_the_timesteps_trained_are_printed_and_recorded_when_sb3_rounds_them_up(tmp_path, capsys):
    """SB3 learns in whole rollouts (n_steps 12 x 24 slots = 288 timesteps): 100 asked trains 288, and a
    resumption to 300 from there trains one more rollout, to 576. Both are said before training and kept."""
    out = train("ppo", scenario="ring", timesteps=100, out=tmp_path / "r", hyperparams=SMALL, progress=False,
                verbose=1, **TINY)  # fmt: skip
    said = capsys.readouterr().out
    assert "training for 288 timesteps, not the 100 asked" in said and "12 steps x 24 slots = 288" in said
    cfg = load_run_config(out)
    assert (cfg["timesteps"], cfg["timesteps_planned"]) == (100, 288) and "not the 100 asked" in cfg["timesteps_note"]
    assert json.loads((out / "eval.json").read_text())["num_timesteps"] == 288
    train(resume=out, timesteps=300, progress=False, verbose=1)
    assert "training for 288 timesteps (from 288 to 576), not the 12 asked" in capsys.readouterr().out
    assert load_run_config(out)["timesteps_planned"] == 576
    assert json.loads((out / "eval.json").read_text())["num_timesteps"] == 576
    _small(tmp_path / "whole", seed=0)  # 288 asked: a whole rollout, nothing to explain
    assert load_run_config(tmp_path / "whole")["timesteps_note"] == "training for 288 timesteps"


def test_a_non_empty_out_is_refused_unless_overwrite(tmp_path, capsys):
    from baselines.cli import main

    out = _small(tmp_path / "run", seed=0)
    with pytest.raises(FileExistsError, match="not empty"):
        _small(out, seed=1)
    argv = ["train", "--scenario", "ring", "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--out {out}" in err and "--overwrite" in err and "--resume" in err
    (out / "notes.txt").write_text("mine")
    _small(out, seed=1, overwrite=True)
    assert (out / "notes.txt").read_text() == "mine"  # only the run's own files are removed
    rows = list(csv.DictReader(open(out / "evaluations.csv")))
    assert [int(r["timesteps"]) for r in rows] == [0, 144, 288]  # run 2's evaluations only
    assert load_run_config(out)["seed"] == 1
    # best_model.zip is run 2's best: replaying it gives the best return of evaluations.csv
    cfg = load_run_config(out)
    config = env_config_from_kwargs(cfg["env"]["kwargs"])
    best = algo_class("ppo").load(out / "best_model.zip", device="cpu")
    stats = load_normalization(out / "best_vecnormalize.json")
    again = evaluate_model(best, config, stats, cfg["hyperparams"]["eval"]["seed"], 4)
    assert again["mean_return"] == max(float(r["mean_return"]) for r in rows)


def test_normalization_is_json_and_pickles_load_only_on_request(run, tmp_path, monkeypatch):
    import pickle
    import shutil

    from baselines.rl.run_folder import Normalization, convert_pickled_normalization

    assert not list(run.rglob("*.pkl"))
    stats = load_normalization(run / "vecnormalize.json")
    vn = stats.to_vec_normalize(PTCVecEnv(env_config_from_kwargs(load_run_config(run)["env"]["kwargs"]), n_envs=1))
    obs = np.random.default_rng(0).normal(scale=5.0, size=(7, vn.observation_space.shape[0]))
    assert np.array_equal(stats.normalize_obs(obs), vn.normalize_obs(obs))  # VecNormalize's own formula
    assert Normalization.from_vec_normalize(vn).to_json() == stats.to_json()

    # An older run folder: the statistics only as a pickled VecNormalize.
    old = tmp_path / "old"
    shutil.copytree(run, old, ignore=shutil.ignore_patterns("checkpoints", "*vecnormalize*"))
    vn.venv = None  # what VecNormalize.save pickles
    (old / "vecnormalize.pkl").write_bytes(pickle.dumps(vn))
    env = tiny_env()
    with pytest.raises(ValueError, match="pickle"):
        LearnedPolicy(env, old)
    with pytest.raises(ValueError, match="pickle"):
        train(resume=old, timesteps=10**6, progress=False, verbose=0)
    with pytest.warns(UserWarning, match="arbitrary code"):
        legacy = LearnedPolicy(env, old, allow_pickle=True)
    assert np.array_equal(legacy.act(obs), LearnedPolicy(env, run).act(obs))
    with pytest.warns(UserWarning):
        assert convert_pickled_normalization(old) == [old / "vecnormalize.json"]
    monkeypatch.setattr(pickle, "load", lambda *a, **k: pytest.fail("pickle.load called"))
    assert np.array_equal(LearnedPolicy(env, old).act(obs), legacy.act(obs))


def test_atomic_writes_leave_the_old_file_on_failure(tmp_path):
    from baselines.rl.run_folder import atomic_open, save_model

    target = tmp_path / "model.zip"
    target.write_bytes(b"old")

    class Broken:
        def save(self, fh):
            fh.write(b"partial")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        save_model(Broken(), target)
    with pytest.raises(RuntimeError):
        with atomic_open(target, "wb") as fh:
            fh.write(b"partial")
            raise RuntimeError
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]


def test_keyboard_interrupt_in_train_saves_a_checkpoint_and_reraises(tmp_path, capsys):
    calls = []

    def ctrl_c():
        calls.append(1)
        if len(calls) > 20:
            raise KeyboardInterrupt
        return False

    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(
            "ppo",
            scenario="ring",
            timesteps=10**6,
            out=out,
            hyperparams=SMALL,
            progress=False,
            verbose=0,
            stop_requested=ctrl_c,
            **TINY,
        )
    assert f"continue to {10**6} with: ptc-env train --resume {out}" in capsys.readouterr().err
    ((steps, ckpt),) = [(int(p.stem.split("_")[2]), p) for p in (out / "checkpoints").glob("rl_model_*_steps.zip")]
    assert steps == 20 * 24 and algo_class("ppo").load(ckpt, device="cpu").num_timesteps == steps
    assert algo_class("ppo").load(out / "model.zip", device="cpu").num_timesteps == steps
    assert not (out / "eval.json").exists() and not list(out.rglob("*.tmp"))
    LearnedPolicy(tiny_env(), out)  # the interrupted run's model.zip and statistics work as a policy


def test_train_runs_off_the_main_thread(tmp_path):
    import threading

    result = {}

    def work():
        try:
            result["out"] = _small(tmp_path / "thread")
        except BaseException as exc:  # reported below
            result["error"] = exc

    t = threading.Thread(target=work)
    t.start()
    t.join(120)
    assert "error" not in result, result.get("error")
    assert (result["out"] / "eval.json").exists() and (result["out"] / "model.zip").exists()


def test_the_float32_learning_path_has_float32_spaces_and_no_sb3_dtype_warning(run):
    import warnings

    from stable_baselines3 import PPO

    model = PPO.load(str(run / "model.zip"), device="cpu")
    assert model.observation_space.dtype == np.float32 and model.action_space.dtype == np.float32
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3 warns on a float64 action Box; none here
        PPO("MlpPolicy", PTCVecEnv(scenario="ring", **TINY, obs_dtype="float32", normalize_actions=True,
                                   action_bound=10.0), n_steps=8, batch_size=8, device="cpu")  # fmt: skip
    env64 = ptc_env.parallel_env(scenario="ring", **TINY)
    assert env64.action_space("follower_0").dtype == np.float64  # the exact configuration keeps float64


def test_the_training_evaluation_is_the_harness_evaluation(run):
    """eval.json's final evaluation (the model and statistics in memory) and the harness's evaluation of the
    saved run folder on the same seeds agree episode for episode, bit for bit."""
    import json

    from baselines.harness.evaluate import evaluate

    final = json.loads((run / "eval.json").read_text())["final_eval"]
    scenario = {**load_run_config(run)["env"]["kwargs"], "label": "training"}
    res = evaluate([str(run)], scenario=scenario, episodes=final["episodes"], seed=final["seed"], progress=False)
    assert [e["return"] for e in res.episodes] == final["returns"]
    assert [e["e_tf"] for e in res.episodes] == final["e_tf"]
