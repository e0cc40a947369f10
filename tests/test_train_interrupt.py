"""SIGINT / SIGTERM during ``python -m baselines.cli train``: the newest checkpoint and model.zip load and
``--resume`` continues the run (three tries in parallel; ``benchmarks/kill_train.py --tries 10`` runs more).

The tries are those of the benchmark script: one signal during the imports and set-up, two at random
delays while learning (SIGINT, then SIGTERM); the random delays are drawn from a fresh seed per session,
printed on failure. The first run resumes through ``--resume``, the other two through
``train(resume=...)`` in this process (the same code; it saves two start-ups of torch).
"""

from __future__ import annotations

import importlib.util
import random
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

_spec = importlib.util.spec_from_file_location(
    "kill_train", Path(__file__).resolve().parents[1] / "benchmarks" / "kill_train.py"
)
kill_train = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(kill_train)


def test_interrupted_training_leaves_loadable_resumable_runs(tmp_path):
    seed = random.randrange(10**6)
    results = kill_train.run(3, seed, 3, tmp_path, python_resumes=2, max_delay=1.5)
    for k, r in enumerate(results):
        log = tmp_path / f"try{k:02d}.log"
        assert "error" not in r, (seed, r, log.read_text() if log.exists() else "")
        assert r["exit_ok"] and r["loadable"] and r["resumable"], (seed, r)
    assert results[0]["steps"] == 0  # stopped before learning: the untrained model is saved
    assert all(r["resumed_to"] > r["steps"] for r in results)
    assert [r["resumed_via"] for r in results] == ["cli", "python", "python"]
