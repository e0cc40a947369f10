"""The README as a front door: its two commands (which CI runs as printed), its length, its table of
contents and its links."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
readme_commands = runpy.run_path(str(ROOT / "tools" / "readme_commands.py"))["readme_commands"]


def test_the_two_commands_are_found_as_ci_reads_them() -> None:
    cmds = readme_commands(README)
    assert cmds[1] == 'pip install -e ".[plots]" && ptc-env compare --scenario paper_g2 --out results/compare'
    assert cmds[2] == 'pip install -e ".[dev,plots,rl]" && python -m pytest'
    ci = (ROOT / ".ci" / "run").read_text()
    assert "tools/readme_commands.py 1" in ci and "tools/readme_commands.py 2" in ci


def test_the_no_gpu_note_comes_before_command_2() -> None:
    assert README.index("No GPU?") < README.index("<!-- command 2 -->")


@pytest.mark.parametrize(
    "text",
    [
        README.replace("<!-- command 2 -->", ""),  # a lost marker
        README.replace("<!-- command 1 -->", "<!-- command 2 -->"),  # two blocks claim one number
        README.replace("ptc-env compare --scenario", "\nptc-env compare --scenario"),  # two lines in a block
    ],
)
def test_a_readme_without_its_two_commands_fails_the_check(text: str) -> None:
    with pytest.raises(ValueError, match="README"):
        readme_commands(text)


def test_the_readme_is_short_with_a_table_of_contents() -> None:
    assert len(README.splitlines()) <= 300
    headings = {_anchor(h) for h in re.findall(r"^#{2,3} (.+)$", README, re.M)}
    toc = README.split("## Contents", 1)[1].split("\n## ", 1)[0]
    targets = re.findall(r"\]\(#([^)]+)\)", toc)
    assert len(targets) >= 8
    assert [t for t in targets if t not in headings] == []


def test_every_relative_link_points_at_a_file() -> None:
    links = re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", README)
    assert links, "the README links into the docs"
    assert [link for link in links if not (ROOT / link).exists()] == []


def _anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_the_own_controller_snippet_runs_on_a_task(tmp_path, monkeypatch) -> None:
    """The README's factory, copied as a reader would, scores a finite row on the nominal task's episodes."""
    import numpy as np

    import ptc_env
    from baselines.harness.own_policy import make_own_policy
    from ptc_env import metrics

    section = README.split("## Score your own controller", 1)[1]
    (tmp_path / "my_module.py").write_text(section.split("```python\n", 1)[1].split("```", 1)[0])
    monkeypatch.chdir(tmp_path)
    task = ptc_env.get_task("consensus_nominal_v0")
    env = task.parallel_env()
    policy = make_own_policy("my_module:make_policy", env)
    rows = ptc_env.rollouts(env, policy, seeds=task.seeds()[:4], reduce=metrics.summarize)
    assert [r["success_1e-2"] for r in rows] == [1.0] * 4 and all(np.isfinite(r["int_v2"]) for r in rows)


def test_the_step_and_scripted_snippets_run_as_printed() -> None:
    """The first two Python blocks (step the env; run a scripted baseline on 100 episodes) as a reader runs them."""
    pytest.importorskip("matplotlib")
    first, second = re.findall(r"```python\n(.*?)```", README, re.S)[:2]
    scope: dict = {}
    exec(compile(first, "README: step the env", "exec"), scope)
    assert scope["frame"].dtype.name == "uint8" and scope["frame"].ndim == 3 and not scope["env"].agents
    exec(compile(second, "README: scripted baselines", "exec"), scope)
    assert len(scope["rows"]) == 100 and all(r["e_tf"] < 1e-2 for r in scope["rows"])
