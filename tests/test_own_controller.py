"""A controller of your own on a frozen task: the CLI row is the Python row, the spec forms, the errors."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from baselines import cli
from baselines.harness.benchmark import run_benchmark
from baselines.harness.evaluate import evaluate
from baselines.harness.own_policy import OwnPolicyError, is_own_spec
from baselines.harness.specs import make_eval_policy, policy_fields, resolve_policy
from baselines.registry import parse_policy_spec
from ptc_env.observations import DEFAULT_FIELDS
from ptc_env.tasks import get_task

pytestmark = pytest.mark.xdist_group("own_controller")

ROOT = Path(__file__).resolve().parents[1]
TASK = "consensus_nominal_v0"
SPEC = "examples.my_controller:make_policy"
QUICK = {"dt": 0.05, "integrator": "exact", "comm_delay": 0}  # the task's numerics, on the plain scenario path

BAD = """
import numpy as np
from baselines.policy import Policy

NOT_CALLABLE = 3


def raises(spec):
    raise RuntimeError("no gains\\nfor this graph")


def not_policy(spec):
    return 42


class _Rows:
    def __init__(self, out):
        self.out = out

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.out(len(observation)), state


def shape(spec):
    return _Rows(lambda m: np.zeros(m + 1))


def nan(spec):
    return _Rows(lambda m: np.r_[np.zeros(m - 1), np.nan])


class _Late(Policy):
    def act(self, obs):
        if self.field(obs, "t")[0] > 1.0:
            raise ZeroDivisionError("late")
        return np.zeros(len(obs))


def late(spec):
    return _Late(spec)


def zeros(spec):
    return _Rows(np.zeros)


def weighted(spec):
    return _Rows(np.zeros)


def unknown_field(spec):
    return _Rows(np.zeros)


weighted.required_fields = ("leader_weight",)
unknown_field.required_fields = ("no_such_field",)
"""


@pytest.fixture(scope="module")
def bad_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("own") / "bad_controllers.py"
    path.write_text(BAD)
    return path


@pytest.fixture(scope="module")
def python_row():
    """The example on the task from Python, alone: a row does not depend on the rows beside it."""
    return run_benchmark(TASK, [SPEC], figures=False, progress=False)


@pytest.fixture(scope="module")
def cli_out(tmp_path_factory) -> tuple[Path, str]:
    """The installed console script from the repository root, which it does not put on sys.path itself."""
    exe = shutil.which("ptc-env", path=str(Path(sys.executable).parent))
    assert exe is not None
    out = tmp_path_factory.mktemp("cli") / "own"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    argv = [exe, "evaluate", "--task", TASK, "--policy", SPEC, "--policy", "tbg_sampled", "--out", str(out)]
    proc = subprocess.run(argv + ["--no-figures"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def test_cli_row_is_the_python_row(cli_out, python_row):
    out, stdout = cli_out
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert [r["policy"] for r in rows] == [SPEC, "tbg_sampled"]
    assert f"| {SPEC} | 1 |" in stdout and "| tbg_sampled | 1 |" in stdout
    mine, ref = rows[0], python_row.flat_rows()[0]
    assert mine.keys() == ref.keys() and mine["kind"] == "own" and mine["spec"] == SPEC
    assert all(_same(mine[k], ref[k]) for k in ref), {k: (mine[k], ref[k]) for k in ref if not _same(mine[k], ref[k])}
    # the example is a real controller: it meets the looser tolerance on every episode of the task
    assert mine["success_1e-2"] == 1.0 and 0 < mine["e_tf"] < 1e-2 and mine["diverged"] == 0.0
    with open(out / "episodes.csv") as fh:
        eps = [r for r in csv.DictReader(fh) if r["policy"] == SPEC]
    assert len(eps) == get_task(TASK).episodes == len(python_row.episodes)
    for got, want in zip(eps, python_row.episodes):
        assert int(got["seed"]) == want["seed"]
        assert float(got["e_tf"]) == want["e_tf"] and float(got["int_v2"]) == want["int_v2"]


def test_file_path_form_and_factory_object_give_the_same_episodes(bad_file, monkeypatch):
    monkeypatch.chdir(ROOT)
    from examples.my_controller import make_policy

    res = evaluate(
        [SPEC, "examples/my_controller.py:make_policy", make_policy, f"{bad_file}:zeros", "zero"],
        scenario="paper_g2",
        episodes=2,
        figures=False,
        progress=False,
        **QUICK,
    )
    labels = [r["policy"] for r in res.rows]
    assert labels == [SPEC, "examples/my_controller.py:make_policy", "make_policy", f"{bad_file}:zeros", "zero"]
    assert res.rows[2]["spec"] == "examples.my_controller:make_policy"
    e_tf = [[e["e_tf"] for e in res.episodes if e["policy"] == p] for p in labels]
    assert e_tf[0] == e_tf[1] == e_tf[2] and e_tf[0][0] < 1e-3
    assert e_tf[3] == e_tf[4] and e_tf[3][0] > 10  # an SB3-style predict object returning v = 0 is the open loop


def test_file_path_form_on_the_command_line(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    argv = ["evaluate", "--scenario", "paper_g2", "--episodes", "2", "--no-figures"]
    argv += ["--dt", "0.05", "--integrator", "exact", "--comm-delay", "0"]
    code = cli.main(argv + ["--policy", "examples/my_controller.py:make_policy", "--out", str(tmp_path / "o")])
    assert code == 0, capsys.readouterr().err
    row = json.loads((tmp_path / "o" / "summary.json").read_text())["rows"][0]
    ref = evaluate([SPEC], scenario="paper_g2", episodes=2, figures=False, progress=False, **QUICK).rows[0]
    assert row["policy"] == "examples/my_controller.py:make_policy"
    assert row["e_tf_mean"] == ref["e_tf_mean"] and row["int_v2_mean"] == ref["int_v2_mean"]


@pytest.mark.parametrize(
    "attr,words",
    [
        ("no_such_factory", "has no attribute 'no_such_factory'"),
        ("NOT_CALLABLE", "not a callable factory"),
        ("raises", "the factory raised RuntimeError: no gains for this graph"),
        ("not_policy", "type int, not a policy"),
        ("shape", "actions of shape (201,) for 200 observation rows"),
        ("nan", "non-finite action nan in row 199"),
        ("late", "at t = 1.05 s: predict() raised ZeroDivisionError: late"),
    ],
)
def test_a_broken_controller_is_one_line_naming_the_spec(attr, words, bad_file, capsys, tmp_path):
    spec = f"{bad_file}:{attr}"
    with pytest.raises(OwnPolicyError) as info:  # a ValueError
        run_benchmark(TASK, [spec], figures=False, progress=False)
    msg = str(info.value)
    assert isinstance(info.value, ValueError) and "\n" not in msg and repr(spec) in msg and words in msg
    code = cli.main(["evaluate", "--task", TASK, "--policy", spec, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if "error:" in line]
    assert code == 2 and len(errors) == 1 and errors[0] == err[-1], err
    assert errors[0].startswith("ptc-env evaluate: error: --policy: ") and words in errors[0] and spec in errors[0]
    assert "Traceback" not in "".join(err)


def test_a_module_that_does_not_import_is_one_line(capsys, tmp_path):
    spec = "no_such_package.controllers:make_policy"
    with pytest.raises(ValueError, match=r"cannot import module 'no_such_package.controllers'"):
        run_benchmark(TASK, ["tbg_sampled", spec], figures=False, progress=False)
    code = cli.main(["evaluate", "--task", TASK, "--policy", "tbg_sampled", "--policy", spec, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and spec in err[0] and "No module named 'no_such_package'" in err[0], err


def test_the_rule_tells_factories_from_gained_scripted_specs(tmp_path):
    gained = "tbg_sampled_delay:min_horizon=50"
    assert parse_policy_spec(gained) == ("tbg_sampled_delay", {"min_horizon": 50})
    assert not is_own_spec(gained) and resolve_policy(gained) == (gained, [gained])
    env = get_task("consensus_delayed_v0").parallel_env(observation_fields=policy_fields(gained))
    assert make_eval_policy(gained, env).min_horizon == 50
    assert is_own_spec(SPEC) and is_own_spec("pkg/ctrl.py:Controller.build") and is_own_spec(print)
    for spec in ("tbg_sampled:foo", "tbg_sampled", "zero", "runs/a:b", "pkg.mod:x=1", "pkg.mod:", ":make"):
        assert not is_own_spec(spec), spec
    with pytest.raises(ValueError, match="gain=value"):  # a registered name before the colon stays scripted
        policy_fields("tbg_sampled_delay:min_horizon")
    run = ROOT / "benchmarks/results/runs/consensus_delayed_v0/ppo_residual_tbg_sampled_delay_mh50/seed0"
    if run.is_dir():  # run folders still resolve as learned runs
        assert not is_own_spec(str(run)) and resolve_policy(str(run))[1] == [str(run)]
    script = tmp_path / "ctrl.py"
    script.write_text("def make_policy(spec): ...\n")
    with pytest.raises(ValueError, match=r"name the factory in the file too, as .*ctrl.py:make_policy"):
        policy_fields(str(script))
    assert policy_fields(SPEC) == DEFAULT_FIELDS  # the example reads only the default, local fields


def test_a_factory_asks_for_opt_in_fields(bad_file):
    assert policy_fields(f"{bad_file}:weighted") == DEFAULT_FIELDS + ("leader_weight",)
    with pytest.raises(OwnPolicyError, match=r"required_fields \['no_such_field'\] are no observation fields"):
        policy_fields(f"{bad_file}:unknown_field")


def test_the_documented_example_is_the_shipped_file():
    page = (ROOT / "docs" / "own-controller.md").read_text()
    block = page.split("## A 15-line example", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    source = (ROOT / "examples" / "my_controller.py").read_text()
    code = source.split('"""', 2)[2].strip()  # without the module docstring
    assert block.strip() == code
    assert len([line for line in code.splitlines() if line.strip()]) <= 16
