"""Command-line errors: one line on stderr that names the option and its range, exit code 2."""

from __future__ import annotations

import sys

import pytest

from baselines import cli


def _run(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize(
    "argv,option",
    [
        (["simulate", "--t-f", "-5"], "--t-f"),
        (["simulate", "--dt", "0"], "--dt"),
        (["simulate", "--order", "200", "--dt", "1e-2"], "--order"),
        (["simulate", "--n-followers", "0", "--scenario", "ring"], "--n-followers"),
        (["compare", "--tol", "-1"], "--tol"),
        (["compare", "--workers", "0"], "--workers"),
        (["train", "--timesteps", "-5"], "--timesteps"),
        (["train", "--n-envs", "1.5"], "--n-envs"),
        (["evaluate", "--policy", "tbg_linear", "--episodes", "0"], "--episodes"),
        (["evaluate", "--policy", "tbg_linear", "--seed", "-1"], "--seed"),
        (["evaluate", "--policy", "no_such_policy", "--dt", "0.1"], "no_such_policy"),
        (["evaluate", "--policy", "tbg_sampled_delay:no_such_gain=1", "--dt", "0.1"], "no_such_gain"),
        (["evaluate", "--task", "consensus_delayed_v0", "--policy", "tbg_sampled_delay:min_horizon=0"], "min_horizon"),
        (["evaluate", "--task", "consensus_delayed_v0", "--policy", "tbg_sampled_delay:min_horizon"], "gain=value"),
        (["simulate", "--policy", "tbg_linear", "--scenario", "nope"], "--scenario"),
        (["benchmark", "--train", "--methods", "no_such_method"], "--methods"),
        (["benchmark", "--seeds", "1"], "--train"),
        (["benchmark", "--tasks", "no_such_task"], "--tasks"),
        (["benchmark", "--train", "--seeds", "-1"], "--seeds"),
        # a spec value that is no YAML value, or no real number where a gain must be one
        (["evaluate", "--policy", "tbg_sampled:K_fr=[1,2", "--dt", "0.1"], "K_fr='[1,2'"),
        (["simulate", "--scenario", "ring:initial_range=[1,2"], "initial_range='[1,2'"),
        (["evaluate", "--policy", "tbg_sampled:K_fr=abc", "--dt", "0.1"], "K_fr must be real"),
        (["evaluate", "--policy", "tbg_robust:k1=abc", "--dt", "0.1"], "k1 must be real"),
        (["evaluate", "--policy", "tbg_robust:k1=true", "--dt", "0.1"], "k1 must be real"),
        (["evaluate", "--policy", "fixed_time:l=[1,2,x]", "--dt", "0.1"], "l must be real"),
        (["evaluate", "--policy", "linear_consensus:pole=1+5j", "--dt", "0.1"], "pole must be real"),
    ],
)
def test_bad_options_are_one_line_naming_the_option(argv, option, capsys, tmp_path):
    code, err = _run(argv + ["--out", str(tmp_path / "o")] if argv[0] != "train" else argv, capsys)
    assert code == 2
    assert len(err) == 1 and option in err[0] and "Traceback" not in err[0], err


def test_the_command_line_names_the_flag_of_a_cap(tmp_path, capsys):
    from baselines.cli import main

    assert main(["evaluate", "--policy", "zero", "--episodes", "200000", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --episodes: at most 100000 episode rows" in err[0], err
    assert main(["train", "--scenario", "ring", "--timesteps", "1e11", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --timesteps: at most 10000000000 slot-steps per run" in err[0], err
    assert not (tmp_path / "e").exists() and not (tmp_path / "t").exists()  # refused before anything is written


def test_out_is_checked_before_any_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    code, err = _run(["simulate", "--out", str(f)], capsys)
    assert code == 2 and "--out" in err[0] and "is a file" in err[0]
    full = tmp_path / "full"
    full.mkdir()
    (full / "old.csv").write_text("x")
    for cmd in (["simulate"], ["compare"], ["reproduce"], ["evaluate", "--policy", "zero"]):
        code, err = _run(cmd + ["--out", str(full)], capsys)
        assert code == 2 and "--out" in err[0] and "--overwrite" in err[0], (cmd, err)
    code, _ = _run(["simulate", "--out", str(full), "--overwrite", "--scenario", "ring", "--dt", "0.1"], capsys)
    assert code == 0 and (full / "trajectory.npz").exists() and (full / "old.csv").exists()


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="order"):
        cli.main(["--debug", "simulate", "--order", "200", "--dt", "1e-2", "--out", str(tmp_path / "o")])


def test_a_malformed_model_zip_is_one_line(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from baselines.rl.train import train

    hp = {"n_envs": 2, "n_steps": 12, "batch_size": 48, "n_epochs": 1, "eval.every": 10**6, "eval.episodes": 2}
    tiny = dict(n_followers=3, order=2, dt=0.1, t_f=1.0, horizon=1.2)
    run = train(
        "ppo", scenario="ring", timesteps=48, out=tmp_path / "run", hyperparams=hp, progress=False, verbose=0, **tiny
    )
    (run / "model.zip").write_bytes(b"not a zip")
    argv = ["evaluate", "--policy", str(run), "--scenario", "ring", "--dt", "0.1", "--out", str(tmp_path / "o")]
    code, err = _run(argv, capsys)
    err = [line for line in err if "error" in line]
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert f"{run / 'model.zip'}: not an SB3 model archive" in err[0]  # the file, not only the option


def test_a_long_scenario_spec_gets_a_short_file_name(tmp_path, capsys):
    spec = "ring:dt=0.1" + "0" * 300 + ",t_f=5"  # a spec of 300 characters (a key may be given once)
    code, err = _run(
        ["evaluate", "--policy", "zero", "--scenario", spec, "--episodes", "1", "--out", str(tmp_path / "o")], capsys
    )
    assert code == 0, err
    assert all(len(p.name) < 200 for p in (tmp_path / "o" / "figures").iterdir())


def test_scenario_spec_is_the_same_in_every_subcommand(tmp_path, capsys):
    import json

    from baselines.cli import main

    out = tmp_path / "sim"
    args = ["simulate", "--scenario", "ring:n_followers=4,order=2", "--dt", "0.05", "--policy", "tbg_linear"]
    assert main(args + ["--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert sorted(k for k in metrics["per_agent"] if k.startswith("follower_")) == [f"follower_{i}" for i in range(4)]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--scenario", "nope:n_followers=3", "--out", str(tmp_path / "c")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--scenario" in err and "ring" in err


def test_hp_values_are_numbers_lists_and_strings(capsys, tmp_path):
    # YAML 1.1 reads 1e-3 as a string, which SB3 then rejects as a learning rate
    got = cli._parse_hp(["learning_rate=1e-3", "n_steps=64", "residual_network_fields=[tau]", "policy=MlpPolicy"])
    assert got == {"learning_rate": 0.001, "n_steps": 64, "residual_network_fields": ["tau"], "policy": "MlpPolicy"}
    assert isinstance(got["n_steps"], int)
    code, err = _run(["train", "--hp", "oops", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err) == 1 and "--hp" in err[0]


@pytest.mark.parametrize("module,extra", [("torch", "rl"), ("stable_baselines3", "rl")])
def test_a_missing_extra_is_one_line_naming_it_and_leaves_no_folder(module, extra, capsys, tmp_path, monkeypatch):
    # None in sys.modules makes ``import module`` fail as if it were not installed
    if module != "torch":
        pytest.importorskip("torch")  # installed: the next import that fails is ``module``'s
    monkeypatch.setitem(sys.modules, module, None)
    out = tmp_path / "new" / "run"
    code, err = _run(["train", "--task", "consensus_nominal_v0", "--timesteps", "10", "--out", str(out)], capsys)
    assert code == 2
    assert err == [f"ptc-env train: error: this needs {module}, which is not installed: pip install 'ptc-env[{extra}]'"]
    assert not (tmp_path / "new").exists()


def test_an_import_error_of_something_else_is_not_blamed_on_an_extra() -> None:
    from baselines.extras import missing_dependency

    assert missing_dependency(ModuleNotFoundError("No module named 'my_pkg'", name="my_pkg")) is None
    assert "ptc-env[plots]" in missing_dependency(ModuleNotFoundError("x", name="matplotlib.pyplot"))
