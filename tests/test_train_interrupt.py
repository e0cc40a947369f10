"""Stopping ``python -m baselines.cli train``: the newest checkpoint loads and ``--resume`` continues the run
with a log that has no silent hole (three tries in parallel; ``tools/kill_train.py --tries 10`` runs
more, SIGKILL included).

The tries are those of ``tools/kill_train.py``: SIGINT during the imports and set-up, SIGINT at a random
delay while learning, and a hard exit between a checkpoint and its progress.csv row (the fault the
script injects through ``PTC_ENV_FAULT``); the random delay is drawn from a fresh seed per test run,
printed on failure. The first run resumes through ``--resume``, the other two through
``train(resume=...)`` in this process (the same code; it saves two start-ups of torch).
"""

from __future__ import annotations

import random

import pytest
from conftest import load_script

pytest.importorskip("stable_baselines3")

kill_train = load_script("tools/kill_train.py")


def test_interrupted_training_leaves_loadable_resumable_runs(tmp_path):
    seed = random.randrange(10**6)
    kinds = ("setup", "learning", "gap")
    results = kill_train.run(3, seed, 3, tmp_path, python_resumes=2, max_delay=1.5, kinds=kinds)
    for k, r in enumerate(results):
        log = tmp_path / f"try{k:02d}.log"
        assert "error" not in r, (seed, r, log.read_text() if log.exists() else "")
        assert r["exit_ok"] and r["loadable"] and r["resumable"], (seed, r)
    assert [r["kind"] for r in results] == list(kinds)
    assert results[0]["steps"] == 0  # stopped before learning: the untrained model is saved
    assert all(r["resumed_to"] > r["steps"] for r in results)
    assert [r["resumed_via"] for r in results] == ["cli", "python", "python"]
    # the hard exit came right after checkpoint K, before its row: the resumed log marks the gap
    gap = results[2]
    assert gap["steps"] == kill_train.CHECKPOINT_EVERY * gap["checkpoint"] and gap["gap marked"] == 1, gap


def test_the_log_check_finds_a_missing_and_a_repeated_row(tmp_path):
    """kill_train's own check: a row missing or repeated without a marker is found, a marked gap is not."""
    logs = tmp_path / "logs"
    logs.mkdir()
    step = kill_train.ROLLOUT
    head = "time/total_timesteps,resume/from_timesteps,resume/last_logged_timesteps\n"
    cases = {
        f"{step},,\n{3 * step},,\n": ["missing"],
        f"{step},,\n{step},,\n": ["repeated"],
        f"{step},,\n{3 * step},{3 * step},{step}\n{4 * step},,\n": [],
    }
    for body, found in cases.items():
        (logs / "progress.csv").write_text(head + body)
        problems, _, _ = kill_train.log_problems(tmp_path)
        assert [w for w in ("missing", "repeated") if any(w in p for p in problems)] == found, (body, problems)
