"""A run folder is one run, and one writer at a time writes an output folder.

``--resume`` continues exactly the run its folder describes (to its own target, or to a new ``--timesteps``
recorded in config.yaml); an option that would change the run is a one-line error naming it. The lock of
:mod:`baselines.outlock` refuses a second writer (another process) naming the holder, and takes over the
lock of a process that is gone. Runs are the tiny ring of ``tests/test_rl.py``.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.xdist_group("rl")
pytest.importorskip("stable_baselines3")
yaml = pytest.importorskip("yaml")

from conftest import TINY  # noqa: E402

from baselines.cli import main  # noqa: E402
from baselines.outlock import LOCK_NAME, OutFolderLocked, out_lock, read_lock  # noqa: E402
from baselines.rl.run_folder import load_run_config  # noqa: E402
from baselines.rl.train import train  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = {
    "n_envs": 8,
    "n_steps": 12,
    "batch_size": 144,
    "n_epochs": 1,
    "eval.every": 144,
    "eval.episodes": 4,
    "checkpoint_every": 0,
    "policy_kwargs": {"net_arch": {"pi": [16], "vf": [16]}},
}  # 12 steps x 8 envs x 3 followers = 288 timesteps per rollout


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A finished run at its target (288)."""
    out = tmp_path_factory.mktemp("runs") / "ring"
    return train("ppo", scenario="ring", timesteps=288, out=out, hyperparams=SMALL, progress=False, verbose=0, **TINY)


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    "extra, named",
    [
        (["--task", "consensus_delayed_v0"], "--task consensus_delayed_v0"),
        (["--scenario", "paper_g2"], "--scenario paper_g2"),
        (["--algo", "sac"], "--algo sac"),
        (["--n-envs", "3"], "--n-envs 3"),
        (["--seed", "5"], "--seed 5"),
        (["--hp", "n_steps=24"], "--hp n_steps=24"),
        (["--dt", "0.2"], "--dt 0.2"),
        (["--residual", "tbg_linear"], "--residual tbg_linear"),
    ],
)
def test_an_option_that_would_change_the_run_is_refused_on_resume(done, capsys, extra, named):
    before = {f: (done / f).read_text() for f in ("config.yaml", "command.txt")}
    assert main(["train", "--resume", str(done), *extra, "--no-progress"]) == 2
    err = _error(capsys)
    assert named in err and f"--resume {done}" in err and "fixed when it was created" in err
    assert {f: (done / f).read_text() for f in before} == before


def test_another_out_is_refused_on_resume_and_nothing_is_written_there(done, tmp_path, capsys):
    other = tmp_path / "elsewhere"
    assert main(["train", "--resume", str(done), "--out", str(other), "--no-progress"]) == 2
    assert f"--out {other}" in _error(capsys) and not other.exists()


def test_a_task_run_refuses_another_task_and_a_scenario(done, tmp_path, capsys):
    run = tmp_path / "nominal"
    shutil.copytree(done, run)
    cfg = load_run_config(run)
    cfg["task"] = {"name": "consensus_nominal_v0"}
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    assert main(["train", "--task", "consensus_delayed_v0", "--resume", str(run), "--no-progress"]) == 2
    assert "--task consensus_delayed_v0" in (err := _error(capsys)) and "task consensus_nominal_v0" in err
    assert main(["train", "--scenario", "ring", "--resume", str(run), "--no-progress"]) == 2
    assert "--scenario ring" in _error(capsys)
    # the run's own task is no conflict: at its target, nothing to train
    assert main(["train", "--task", "consensus_nominal_v0", "--resume", str(run), "--no-progress"]) == 0


def test_options_equal_to_the_runs_own_are_accepted(done, capsys):
    argv = ["train", "--resume", str(done), "--scenario", "ring", "--algo", "ppo", "--seed", "0", "--out", str(done)]
    assert main([*argv, "--n-envs", "8", "--dt", "0.1", "--hp", "n_steps=12", "--no-progress"]) == 0
    assert "nothing to train" in capsys.readouterr().out


def test_resume_goes_to_the_runs_own_target_with_the_command_the_interrupt_names(tmp_path, capsys):
    calls = []
    stop = lambda: len(calls) > 13 or calls.append(1)  # noqa: E731  (stops after 14 steps of 24 slots)
    out = train("ppo", scenario="ring", timesteps=576, out=tmp_path / "r", hyperparams=SMALL, progress=False,
                verbose=0, stop_requested=stop, **TINY)  # fmt: skip
    err = capsys.readouterr().err
    assert "at 336 of 576 timesteps" in err
    command = err.split("with: ", 1)[1].strip()
    assert command == f"ptc-env train --resume {shlex.quote(str(out))}"
    assert main(shlex.split(command)[1:]) == 0  # exactly what the message says
    cfg = load_run_config(out)
    assert cfg["timesteps"] == 576 and cfg["timesteps_planned"] == 624  # 336 + one rollout of 288
    assert json.loads((out / "eval.json").read_text())["num_timesteps"] == 624  # not the file's 6,000,000
    assert cfg["timesteps_history"] == [{"timesteps": 576, "set_by": "created"}]
    assert "ptc-env train --resume .\n" in (out / "command.txt").read_text()  # relative to the run folder

    # a new target only when given, and recorded as such
    assert main(["train", "--resume", str(out), "--timesteps", "800", "--no-progress"]) == 0
    cfg = load_run_config(out)
    assert cfg["timesteps"] == 800 and json.loads((out / "eval.json").read_text())["num_timesteps"] == 912
    assert [h["timesteps"] for h in cfg["timesteps_history"]] == [576, 800]
    assert cfg["timesteps_history"][1]["set_by"] == "resume"
    assert cfg["timesteps_history"][1]["from"] == cfg["resumed_from"] == "checkpoints/rl_model_624_steps.zip"
    for name in ("command.txt", "config.yaml"):  # no location the folder was written at
        assert str(tmp_path) not in (out / name).read_text(), name

    # each resume is marked in progress.csv where the log continues from the checkpoint
    import csv

    rows = list(csv.DictReader(open(out / "logs" / "progress.csv")))
    marks = [r for r in rows if r.get("resume/from_timesteps")]
    assert [int(r["resume/from_timesteps"]) for r in marks] == [336, 624]
    assert "not logged" in marks[0]["resume/note"]  # 288 was the last row before the stop at 336
    assert not (out / LOCK_NAME).exists()


# ------------------------------------------------------------------ the output-folder lock
_HOLDER = """
import sys, time
from baselines.outlock import out_lock
with out_lock(sys.argv[1], "test holder"):
    print("held", flush=True)
    sys.stdin.read()
"""


@pytest.fixture
def holder(tmp_path):
    """Another process holding the lock of ``tmp_path / "out"`` until the test ends."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out)], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        yield out, proc.pid
    finally:
        proc.stdin.close()
        proc.wait(10)
    assert not (out / LOCK_NAME).exists()  # released when the holder's block ends


def test_a_second_writer_is_refused_naming_the_holder(holder, capsys):
    out, pid = holder
    with pytest.raises(OutFolderLocked, match=f"pid {pid} on {socket.gethostname()}"):
        with out_lock(out):
            pass
    # the commands: a one-line error naming --out and the holder; the lock is not "a non-empty folder"
    assert main(["simulate", "--out", str(out), "--scenario", "ring"]) == 2
    assert f"--out {out} is being written" in (err := _error(capsys)) and f"pid {pid}" in err and "test holder" in err
    assert main(["train", "--scenario", "ring", "--out", str(out), "--no-progress"]) == 2
    assert f"pid {pid}" in _error(capsys)
    proc = subprocess.run(
        [sys.executable, "-m", "baselines.cli", "compare", "--out", str(out)], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 2 and f"pid {pid}" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written by the refused ones


def test_a_stale_lock_is_taken_over_with_a_warning_and_released_on_errors(tmp_path):
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    out = tmp_path / "out"
    out.mkdir()
    stale = {"pid": gone.pid, "host": socket.gethostname(), "command": "ptc-env train", "started": time.time() - 60}
    (out / LOCK_NAME).write_text(json.dumps(stale))
    with pytest.warns(UserWarning, match=f"took over .* pid {gone.pid}"):
        with pytest.raises(RuntimeError):
            with out_lock(out, "mine"):
                assert read_lock(out)["pid"] == os.getpid()
                with out_lock(out):  # re-entrant in the holding thread
                    pass
                assert read_lock(out)["pid"] == os.getpid()
                raise RuntimeError
    assert read_lock(out) is None


# ------------------------------------------------------------------ paths recorded relative to the run folder
def test_a_run_folder_records_no_absolute_path_of_itself(done, tmp_path):
    for name in ("command.txt", "config.yaml"):
        text = (done / name).read_text()
        assert str(done.parent) not in text, name
    assert "out='.'" in (done / "command.txt").read_text()
    from baselines.rl.run_folder import relative_command

    run = tmp_path / "run"
    other = tmp_path / "hp.yaml"  # outside the run folder: kept as given
    line = f"ptc-env train --out {run} --resume={run / 'checkpoints' / 'x.zip'} --hp-file {other}"
    assert relative_command(line, run) == f"ptc-env train --out . --resume=checkpoints/x.zip --hp-file {other}"


# ------------------------------------------------------------------ damaged files of a run folder
SHIPPED = ROOT / "benchmarks/results/runs/consensus_disturbed_v0/ppo_gain_tbg_sampled/seed0"


def _foreign_zip(path: Path) -> None:
    import zipfile

    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("readme.txt", "not a model")


def _without_observation(path: Path) -> None:
    cfg = yaml.safe_load(path.read_text())
    del cfg["observation"]
    path.write_text(yaml.safe_dump(cfg))


@pytest.mark.parametrize(
    "name, damage, expected",
    [
        ("model.zip", lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "not an SB3 model archive"),
        ("model.zip", lambda p: p.write_bytes(p.read_bytes()[:100]), "not an SB3 model archive"),
        ("model.zip", _foreign_zip, "not an SB3 model archive of ptc-env train (a zip with data and policy.pth)"),
        ("config.yaml", lambda p: p.write_text("env: [unclosed\n  a: b: c\n"), "not valid YAML; expected a run"),
        ("config.yaml", _without_observation, "the run configuration has no 'observation.fields' section"),
        ("vecnormalize.json", lambda p: p.write_text(p.read_text()[:300]), "not valid JSON; expected normalization"),
        ("vecnormalize.json", lambda p: p.write_text('{"format": "ptc-env/vecnormalize"}'), "not normalization stat"),
    ],
)  # fmt: skip
def test_a_damaged_run_file_is_a_one_line_error_naming_it(tmp_path, capsys, name, damage, expected):
    run = tmp_path / "seed0"
    shutil.copytree(SHIPPED, run)
    damage(run / name)
    out = tmp_path / "out"
    assert main(["evaluate", "--task", "consensus_disturbed_v0", "--policy", str(run), "--out", str(out)]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]  # after tqdm's bar
    assert len(lines) == 1 and lines[0].startswith(f"ptc-env evaluate: error: {run / name}: {expected}"), lines
    assert not out.exists()  # nothing left behind


def test_the_readers_raise_a_value_error_naming_the_file(tmp_path):
    import ptc_env
    from baselines.rl.learned import LearnedPolicy
    from baselines.rl.run_folder import RunFileError, check_model_archive, load_normalization, read_json

    (tmp_path / "eval.json").write_text('{"final_eval": {"mean_return": 1.0,')
    with pytest.raises(RunFileError, match=r"eval\.json: not valid JSON; expected a final evaluation") as info:
        read_json(tmp_path / "eval.json", "a final evaluation of ptc-env train")
    assert isinstance(info.value, ValueError)
    assert check_model_archive(SHIPPED / "model.zip") == SHIPPED / "model.zip"
    assert load_normalization(SHIPPED / "vecnormalize.json").norm_obs in (True, False)
    run = tmp_path / "seed0"
    shutil.copytree(SHIPPED, run)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    del cfg["env"]["resolved"]["order"]
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    env = ptc_env.parallel_env(config=ptc_env.make_config("paper_g2"))
    with pytest.raises(RunFileError, match=r"config\.yaml: the run configuration has no 'env\.resolved\.order'"):
        LearnedPolicy(env, run)


# ------------------------------------------------------------------ the library writers take the lock too
def _writer(name: str, out: Path):
    """One library writer into ``out``, as small as it gets."""
    from baselines.harness.benchmark import run_benchmark
    from baselines.harness.compare import compare
    from baselines.harness.evaluate import evaluate
    from baselines.harness.reproduce import reproduce

    quiet = dict(progress=False, figures=False, overwrite=True)  # the folder rule is tests/test_errors.py's
    return {
        "compare": lambda: compare(["tbg_linear"], scenario="ring", disturbances=["none"], out=out, dt=0.1,
                                   workers=1, **quiet),
        "evaluate": lambda: evaluate(["zero"], scenario="ring", episodes=1, out=out, dt=0.1, **quiet),
        "reproduce": lambda: reproduce(out, quick=True, only=["f"], progress=False, workers=1, overwrite=True),
        "run_benchmark": lambda: run_benchmark("consensus_nominal_v0", ["zero"], out=out, **quiet),
    }[name]  # fmt: skip


@pytest.mark.parametrize("name", ["compare", "evaluate", "reproduce", "run_benchmark"])
def test_a_library_writer_is_refused_while_another_process_writes_its_folder(holder, name):
    out, pid = holder
    t0 = time.perf_counter()
    with pytest.raises(OutFolderLocked, match=f"pid {pid} on {socket.gethostname()} \\(test holder") as exc:
        _writer(name, out)()
    assert isinstance(exc.value, ValueError) and len(str(exc.value).splitlines()) == 1
    assert time.perf_counter() - t0 < 10  # refused before its runs, not after
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing of it was written


def test_a_library_writer_reenters_the_lock_of_its_command_and_another_thread_is_refused(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    out = tmp_path / "out"
    with out_lock(out, "ptc-env compare"):  # what the command line holds while it calls compare()
        _writer("compare", out)()
        assert read_lock(out)["command"] == "ptc-env compare" and (out / "summary.json").exists()
        with ThreadPoolExecutor(1) as pool:  # another writer in this process: refused as another process is
            with pytest.raises(OutFolderLocked, match=f"pid {os.getpid()}"):
                pool.submit(_writer("evaluate", out)).result()
    assert read_lock(out) is None
    _writer("evaluate", out)()  # released: the next writer goes ahead
    assert read_lock(out) is None and (out / "episodes.csv").exists()


# ------------------------------------------------------------------ every file read is checked where it is read
def _cut(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:-7])


def _set(path: Path, key: str, value) -> None:
    doc = (json.loads if path.suffix == ".json" else yaml.safe_load)(path.read_text())
    *parents, last = key.split(".")
    node = doc
    for part in parents:
        node = node[part]
    if value is _DROP:
        del node[last]
    else:
        node[last] = value
    path.write_text(json.dumps(doc) if path.suffix == ".json" else yaml.safe_dump(doc, sort_keys=False))


_DROP = object()
BENCHMARK = ROOT / "benchmarks/results/headline/consensus_nominal_v0"


def _read_evaluations(run: Path):
    from baselines.harness.verdicts import time_to_solve

    return time_to_solve(run / "evaluations.csv")


def _read_learned(run: Path):
    from baselines.rl.learned import read_learned_config

    return read_learned_config(run)


def _read_statistics(run: Path):
    from baselines.rl.run_folder import load_normalization

    return load_normalization(run / "vecnormalize.json")


@pytest.mark.parametrize(
    "name, damage, read, expected",
    [
        ("evaluations.csv", _cut, _read_evaluations, "cut off (its last line has no line end); expected the periodic"),
        ("evaluations.csv", lambda p: p.write_text("a,b\n1,2\n"), _read_evaluations,
         "the periodic evaluations of ptc-env train has no 'success_1e-2' column"),
        ("evaluations.csv", lambda p: p.write_text(p.read_text().replace("\n0,", "\nzero,", 1)), _read_evaluations,
         "line 2, column 'timesteps' is 'zero'; expected a number"),
        ("evaluations.csv", lambda p: p.write_text(""), _read_evaluations, "empty; expected the periodic evaluations"),
        ("config.yaml", _cut, _read_learned, "cut off (its last line has no line end); expected a run configuration"),
        ("config.yaml", lambda p: _set(p, "env.resolved.order", "three"), _read_learned,
         "the run configuration's 'env.resolved.order' is 'three'; expected an integer >= 1"),
        ("config.yaml", lambda p: _set(p, "algo", "dqn"), _read_learned, "'algo' is 'dqn'; expected one of"),
        ("vecnormalize.json", lambda p: _set(p, "norm_obs", "yes"), _read_statistics, "norm_obs is 'yes': of the"),
        ("vecnormalize.json", lambda p: _set(p, "obs_rms.var", [1.0] * 99), _read_statistics, "obs_rms.mean has"),
    ],
)  # fmt: skip
def test_a_damaged_run_file_raises_a_value_error_naming_it(tmp_path, name, damage, read, expected):
    from baselines.rl.run_folder import RunFileError

    run = tmp_path / "seed0"
    shutil.copytree(SHIPPED, run)
    damage(run / name)
    with pytest.raises(RunFileError) as exc:
        read(run)
    assert str(exc.value).startswith(f"{run / name}: ") and expected in str(exc.value), str(exc.value)


@pytest.mark.parametrize(
    "name, damage, expected",
    [
        ("summary.json", lambda p: p.write_text(p.read_text()[:500]), "not valid JSON; expected a benchmark summary"),
        ("summary.json", lambda p: _set(p, "rows", _DROP), "the benchmark summary has no 'rows' section"),
        ("summary.json", lambda p: _set(p, "task.eps", "1e-2"), "'task.eps' is '1e-2'; expected a list of tolerances"),
        ("episodes.csv", _cut, "cut off (its last line has no line end); expected the episodes of a benchmark"),
        ("episodes.csv", lambda p: p.write_text("x\n1\n"), "the episodes of a benchmark has no 'policy' column"),
    ],
)
def test_a_damaged_benchmark_folder_raises_a_value_error_naming_the_file(tmp_path, name, damage, expected):
    from baselines.harness.benchmark import load_result, reaggregate
    from baselines.rl.run_folder import RunFileError

    out = tmp_path / "bench"
    shutil.copytree(BENCHMARK, out, ignore=shutil.ignore_patterns("figures"))
    damage(out / name)
    for read in (load_result, reaggregate):
        with pytest.raises(RunFileError) as exc:
            read(out)
        assert str(exc.value).startswith(f"{out / name}: ") and expected in str(exc.value), str(exc.value)
    assert read_lock(out) is None  # reaggregate, a writer, released its lock on the error


def test_a_damaged_hyperparameter_or_search_space_file_is_one_line(tmp_path, capsys):
    from baselines.rl.hyperparams import load_hyperparams
    from baselines.rl.run_folder import RunFileError

    hp = tmp_path / "ppo.yaml"
    hp.write_text("version: 1\nscenarios: {}\n")
    with pytest.raises(RunFileError, match=f"^{hp}: the hyperparameter file has no 'default' section"):
        load_hyperparams("ppo", path=hp)
    hp.write_text("version: 1\ndefault: [1, 2]\n")
    with pytest.raises(RunFileError, match=f"^{hp}: its 'default' section is not a mapping"):
        load_hyperparams("ppo", path=hp)
    space = tmp_path / "space.yaml"
    space.write_text("algo: {choice: [ppo, sac]\n")  # unclosed
    assert main(["tune", "--space", str(space), "--out", str(tmp_path / "t")]) == 2
    assert _error(capsys).startswith(f"ptc-env tune: error: {space}: not valid YAML; expected a search space")
    space.write_text("- algo\n")
    assert main(["tune", "--space", str(space), "--out", str(tmp_path / "t")]) == 2
    assert f"{space}: not a search space: a mapping of train() arguments" in _error(capsys)


def test_a_resume_mends_what_a_hard_kill_left_and_marks_it(tmp_path):
    """A row cut off in progress.csv and evaluations.csv and a temporary file of an atomic write, as SIGKILL
    leaves them: the resume drops the cut rows, removes the temporary file, and marks where it continues."""
    import csv

    calls = []
    stop = lambda: len(calls) > 13 or calls.append(1)  # noqa: E731  (stops after 14 steps of 24 slots)
    out = train("ppo", scenario="ring", timesteps=576, out=tmp_path / "r", hyperparams=SMALL, progress=False,
                verbose=0, stop_requested=stop, **TINY)  # fmt: skip
    with open(out / "logs" / "progress.csv", "a") as fh:
        fh.write("1.5,2")  # a row being written when the process was killed
    with open(out / "evaluations.csv", "a") as fh:
        fh.write("999,1.0,-3")
    (out / "checkpoints" / ".rl_model_999_steps.zip.abcd.tmp").write_bytes(b"half a model")
    train(resume=out, progress=False, verbose=0)
    rows = list(csv.reader(open(out / "logs" / "progress.csv")))
    assert all(len(r) == len(rows[0]) for r in rows) and not any("1.5" == r[0] for r in rows)
    assert "999" not in (out / "evaluations.csv").read_text() and not list(out.rglob("*.tmp"))
    marks = [r for r in csv.DictReader(open(out / "logs" / "progress.csv")) if r.get("resume/from_timesteps")]
    assert [m["resume/from_timesteps"] for m in marks] == ["336"] and "not logged" in marks[0]["resume/note"]


def test_a_resume_of_a_config_with_wrong_sections_names_the_file(done, tmp_path):
    from baselines.rl.run_folder import RunFileError

    run = tmp_path / "run"
    shutil.copytree(done, run)
    for key, value, expected in [
        ("n_envs", _DROP, "the run configuration has no 'n_envs' section"),
        ("seed", "zero", "the run configuration's 'seed' is 'zero'; expected an integer"),
        ("hyperparams.eval.every", "often", "hyperparameter eval.every is 'often'; expected a number >= 1"),
    ]:
        shutil.copy(done / "config.yaml", run / "config.yaml")
        _set(run / "config.yaml", key, value)
        with pytest.raises(RunFileError, match=f"^{run / 'config.yaml'}: ") as exc:
            train(resume=run, progress=False, verbose=0)
        assert expected in str(exc.value), str(exc.value)


def test_a_resume_sets_the_evaluations_of_redone_steps_aside(tmp_path):
    from baselines.rl.train import set_aside_evaluations

    header = "timesteps,wall_s,mean_return\n"
    rows = ["0,0.1,-5.0\n", "288,1.5,-4.0\n", "576,3.0,-3.5\n", "864,4.4,-3.0\n"]
    (tmp_path / "evaluations.csv").write_text(header + "".join(rows))
    assert set_aside_evaluations(tmp_path, 576) == 2  # resumed from the checkpoint of step 576
    assert (tmp_path / "evaluations.csv").read_text() == header + "".join(rows[:2])
    assert (tmp_path / "evaluations.discarded.csv").read_text() == header + "".join(rows[2:])
    assert set_aside_evaluations(tmp_path, 576) == 0  # nothing left at or after it
    (tmp_path / "evaluations.csv").write_text(header + "".join(rows[:2]) + "576,9.9,-2.0\n")
    assert set_aside_evaluations(tmp_path, 288) == 2  # a second resume appends to the discarded rows
    discarded = (tmp_path / "evaluations.discarded.csv").read_text().splitlines()
    assert discarded == [header.strip(), *(r.strip() for r in rows[2:]), "288,1.5,-4.0", "576,9.9,-2.0"]
    (tmp_path / "evaluations.csv").write_text(header + rows[0] + "\n" + rows[1] + rows[2])  # a blank line between
    assert set_aside_evaluations(tmp_path, 576) == 1
    assert (tmp_path / "evaluations.csv").read_text() == header + "".join(rows[:2])
    assert (tmp_path / "evaluations.discarded.csv").read_text().splitlines()[-1] == rows[2].strip()
    (tmp_path / "evaluations.csv").write_text(header + "0,0.1\n")  # a torn file is named, not rewritten
    with pytest.raises(ValueError, match="evaluations.csv"):
        set_aside_evaluations(tmp_path, 0)
