"""Interrupt ``python -m baselines.cli train`` with SIGINT / SIGTERM at random times and check what is left.

    python benchmarks/kill_train.py --tries 10 [--seed 0] [--parallel 2] [--keep DIR]

Each try trains a tiny PPO run (a ring of 3 single integrators, dt = 0.1, B = 2, 12-step rollouts,
checkpoints every 300 slot-steps) into a fresh folder and sends the signal at a random time: as soon as
the run folder exists (during the imports and the set-up), or a random delay after its config.yaml
appears (while learning, evaluating or saving). Then it checks the exit status (130 for SIGINT, 143 for
SIGTERM), that no temporary file is left, that the newest checkpoint and model.zip load (the SB3 model
and the JSON normalization statistics, which have the same step count), and that ``--resume`` continues
the run: num_timesteps grows, and logs/progress.csv and evaluations.csv keep their earlier rows. Prints
one line per try and the totals. ``tests/test_train_interrupt.py`` runs three tries.
"""

from __future__ import annotations

import argparse
import csv
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # this checkout's baselines, also when run as a script
    sys.path.insert(0, str(ROOT))
TRAIN_ARGS = [
    "--scenario", "ring", "--n-followers", "3", "--order", "1", "--dt", "0.1", "--t-f", "1", "--horizon", "1.2",
    "--integrator", "exact", "--n-envs", "2", "--hp", "n_steps=12", "--hp", "batch_size=72", "--hp", "n_epochs=1",
    "--hp", "eval.every=600", "--hp", "eval.episodes=2", "--hp", "checkpoint_every=300",
    "--hp", "policy_kwargs={net_arch: [16]}", "--no-progress",
]  # fmt: skip
SIGNALS = {"INT": signal.SIGINT, "TERM": signal.SIGTERM}


def cli(*args: str, log: Path) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    with open(log, "ab") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", "baselines.cli", *args], cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT
        )


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.time()
    while not path.exists():
        if proc.poll() is not None:
            raise RuntimeError(f"train exited ({proc.returncode}) before {path} appeared")
        if time.time() - t0 > timeout:
            raise TimeoutError(path)
        time.sleep(0.01)


def _rows(path: Path) -> list[list[str]]:
    if not path.exists():
        return []
    with open(path) as fh:
        return list(csv.reader(fh))


def newest_checkpoint(out: Path) -> tuple[int, Path] | None:
    from baselines.rl.runs import list_checkpoints

    ckpts = list_checkpoints(out)
    return ckpts[-1] if ckpts else None


def check_loadable(out: Path) -> dict[str, Any]:
    """The newest checkpoint and model.zip load, with statistics of the same step count; no temporary file."""
    from baselines.rl.hyperparams import algo_class
    from baselines.rl.runs import find_run_files, load_normalization

    leftovers = [p.name for p in out.rglob("*.tmp")]
    newest = newest_checkpoint(out)
    assert newest is not None, "no complete checkpoint"
    steps, path = newest
    zips = sorted((out / "checkpoints").glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[2]))
    assert zips[-1] == path, f"the newest checkpoint {zips[-1].name} has no statistics"
    ppo = algo_class("ppo")
    for model_path in (path, out / "model.zip"):
        m, stats, _ = find_run_files(model_path)
        model = ppo.load(m, device="cpu")
        norm = load_normalization(stats)
        assert norm.obs_count > 0 and norm.obs_mean.shape == model.observation_space.shape
    assert ppo.load(path, device="cpu").num_timesteps == steps
    assert not leftovers, f"temporary files left: {leftovers}"
    return {"steps": steps, "loadable": True}


def interrupt(out: Path, phase: str, delay: float, sig: str, log: Path) -> dict[str, Any]:
    """Start training into ``out`` and send ``sig`` at ``phase`` (``setup``: when the folder exists;
    ``learning``: ``delay`` s after config.yaml appears); the exit status and the wall time."""
    t0 = time.time()
    proc = cli("train", *TRAIN_ARGS, "--timesteps", "1e7", "--out", str(out), log=log)
    try:
        if phase == "setup":
            _wait_for(out, proc)
        else:
            _wait_for(out / "config.yaml", proc)
            time.sleep(delay)
        proc.send_signal(SIGNALS[sig])
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return {"rc": rc, "wall_s": round(time.time() - t0, 2)}


def resume(out: Path, steps: int, log: Path, more: int = 300, via: str = "cli") -> dict[str, Any]:
    """Resume ``out`` to ``steps + more`` (``via``: ``cli``, ``python -m baselines.cli train --resume``, or
    ``python``, ``train(resume=...)`` in this process): exit 0, more timesteps, the earlier log rows kept."""
    from baselines.rl.hyperparams import algo_class

    progress, evals = _rows(out / "logs" / "progress.csv"), _rows(out / "evaluations.csv")
    if via == "cli":
        proc = cli("train", "--resume", str(out), "--timesteps", str(steps + more), "--no-progress", log=log)
        rc = proc.wait(timeout=300)
        assert rc == 0, f"--resume exited {rc} (see {log})"
    else:
        from baselines.rl.train import train

        train(resume=out, timesteps=steps + more, progress=False, verbose=0)
    n = algo_class("ppo").load(out / "model.zip", device="cpu").num_timesteps
    assert n >= steps + more > steps, (n, steps)
    p2, e2 = _rows(out / "logs" / "progress.csv"), _rows(out / "evaluations.csv")
    assert len(p2) > len(progress) and len(e2) > len(evals), "no rows appended"
    # The header may have widened (new keys at its end, earlier rows padded): the earlier cells are unchanged.
    assert all(new[: len(old)] == old for new, old in zip(p2, progress)), "progress.csv lost or changed rows"
    assert all(len(r) == len(p2[0]) for r in p2), "ragged progress.csv"
    assert e2[: len(evals)] == evals
    return {"resumed_to": n, "resumed_via": via, "resumable": True}


def interrupt_and_check(out: Path, phase: str, delay: float, sig: str) -> dict[str, Any]:
    res: dict[str, Any] = {"phase": phase, "delay_s": round(delay, 2), "signal": sig}
    try:
        res.update(interrupt(out, phase, delay, sig, out.with_suffix(".log")))
        res["exit_ok"] = res["rc"] == 128 + SIGNALS[sig]
        res.update(check_loadable(out))
    except Exception as exc:  # reported, and counted as a failure
        res["error"] = f"{type(exc).__name__}: {exc}"
    return res


def resume_and_check(out: Path, res: dict[str, Any], via: str) -> None:
    if "steps" not in res:
        return
    try:
        res.update(resume(out, res["steps"], out.with_suffix(".log"), via=via))
    except Exception as exc:
        res["error"] = f"{type(exc).__name__}: {exc}"


def plan(tries: int, seed: int, max_delay: float = 3.0) -> list[tuple[str, float, str]]:
    """(phase, delay, signal) per try: the first in the set-up, the rest at random delays in [0, max_delay];
    SIGTERM every third."""
    rng = random.Random(seed)
    return [
        (
            "setup" if k == 0 else "learning",
            0.0 if k == 0 else rng.uniform(0.0, max_delay),
            "TERM" if k % 3 == 2 else "INT",
        )
        for k in range(tries)
    ]


def run(
    tries: int, seed: int, parallel: int, root: Path, python_resumes: int = 0, max_delay: float = 3.0
) -> list[dict[str, Any]]:
    """The tries, ``parallel`` at a time; then their resumptions, the last ``python_resumes`` of them
    through ``train(resume=...)`` in this process (while the command-line ones run)."""
    outs = [root / f"try{k:02d}" for k in range(tries)]
    jobs = [(out, *p) for out, p in zip(outs, plan(tries, seed, max_delay))]
    with ThreadPoolExecutor(parallel) as pool:
        results = list(pool.map(lambda j: interrupt_and_check(*j), jobs))
        n_cli = tries - python_resumes
        pending = [pool.submit(resume_and_check, outs[k], results[k], "cli") for k in range(n_cli)]
        for k in range(n_cli, tries):
            resume_and_check(outs[k], results[k], "python")
        for f in pending:
            f.result()
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parallel", type=int, default=2)
    ap.add_argument("--max-delay", type=float, default=3.0, help="longest delay after config.yaml [s]")
    ap.add_argument("--keep", help="run folders here (default: a temporary folder, removed)")
    args = ap.parse_args()
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        root.mkdir(parents=True, exist_ok=True)
        results = run(args.tries, args.seed, args.parallel, root, max_delay=args.max_delay)
    for k, r in enumerate(results):
        print(f"try {k:2d}: " + ", ".join(f"{key}={val}" for key, val in r.items()))
    ok = [r for r in results if r.get("exit_ok")]
    loadable = [r for r in results if r.get("loadable")]
    resumable = [r for r in results if r.get("resumable")]
    print(
        f"\n{len(results)} tries (seed {args.seed}): exit status right {len(ok)}, newest checkpoint and model "
        f"loadable {len(loadable)}, resumable {len(resumable)}; {time.time() - t0:.0f} s"
    )
    return 0 if len(resumable) == len(loadable) == len(ok) == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
