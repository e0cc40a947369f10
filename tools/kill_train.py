"""Stop ``python -m baselines.cli train`` at random moments, resume it, and check what is left.

    python tools/kill_train.py --tries 10 [--seed 0] [--parallel 2] [--keep DIR] [--json PATH]

Each try trains a tiny PPO run (a ring of 3 single integrators, dt = 0.1, B = 2, 12-step rollouts of 72
slot-steps, a checkpoint every 288 slot-steps, that is at the end of every fourth rollout) into a fresh
folder and stops it one of four ways:

* ``setup``: SIGINT as soon as the run folder exists (during the imports and the set-up);
* ``learning``: SIGINT or SIGTERM a random delay after config.yaml appears (learning, evaluating or saving);
* ``gap``: a hard exit between a checkpoint and its log row: ``PTC_ENV_FAULT=exit_after_checkpoint:K``
  (:data:`baselines.rl.callbacks.FAULT_ENV`) ends the process with ``os._exit`` right after its K-th
  checkpoint is saved and before that rollout's row reaches logs/progress.csv;
* ``hard``: SIGKILL a random delay after the first checkpoint appears (nothing is saved on the way out).

Then it checks the exit status (130 / 143 for the signals, the fault's code, -9), that the newest
checkpoint loads (with statistics of the same step count; for the signals also model.zip, and no
temporary file), and that ``--resume`` continues the run: num_timesteps grows, the earlier complete rows
of progress.csv are kept, and the log has no silent hole: every row follows the one before by one rollout,
unless a ``resume/*`` marker row between them says where the run continued from (a gap of steps trained
but not logged, or steps redone from an older checkpoint); evaluations.csv keeps its rows before that
step, has the later ones set aside in evaluations.discarded.csv, and evaluates no step count twice. No
temporary file and no lock is left after the resume. Prints one line per try and the totals, and writes
them as JSON with ``--json``. ``tests/test_train_interrupt.py`` runs three tries.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # this checkout's baselines, also when run as a script
    sys.path.insert(0, str(ROOT))
N_STEPS, N_ENVS, N_FOLLOWERS, CHECKPOINT_EVERY = 12, 2, 3, 288
ROLLOUT = N_STEPS * N_ENVS * N_FOLLOWERS  # slot-steps between two rows of progress.csv
TRAIN_ARGS = [
    "--scenario", "ring", "--n-followers", str(N_FOLLOWERS), "--order", "1", "--dt", "0.1", "--t-f", "1",
    "--horizon", "1.2", "--integrator", "exact", "--n-envs", str(N_ENVS), "--hp", f"n_steps={N_STEPS}",
    "--hp", "batch_size=72", "--hp", "n_epochs=1", "--hp", "eval.every=600", "--hp", "eval.episodes=2",
    "--hp", f"checkpoint_every={CHECKPOINT_EVERY}", "--hp", "policy_kwargs={net_arch: [16]}", "--no-progress",
]  # fmt: skip
SIGNALS = {"INT": signal.SIGINT, "TERM": signal.SIGTERM, "KILL": signal.SIGKILL}
KINDS = ("setup", "learning", "gap", "hard")


def cli(*args: str, log: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT), **(env or {})}
    with open(log, "ab") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", "baselines.cli", *args], cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT
        )


def _wait_for(found: Any, proc: subprocess.Popen, what: str, timeout: float = 120.0) -> None:
    t0 = time.time()
    while not found():
        if proc.poll() is not None:
            raise RuntimeError(f"train exited ({proc.returncode}) before {what}")
        if time.time() - t0 > timeout:
            raise TimeoutError(what)
        time.sleep(0.01)


def _rows(path: Path) -> list[list[str]]:
    if not path.exists():
        return []
    with open(path) as fh:
        return list(csv.reader(fh))


def _complete(rows: list[list[str]]) -> list[list[str]]:
    """The rows with the header's number of fields (a last row cut off by a hard kill is not one)."""
    return [r for r in rows if rows and len(r) == len(rows[0])]


def newest_checkpoint(out: Path) -> tuple[int, Path] | None:
    from baselines.rl.run_folder import list_checkpoints

    ckpts = list_checkpoints(out)
    return ckpts[-1] if ckpts else None


def check_loadable(out: Path, saved_on_exit: bool = True) -> dict[str, Any]:
    """The newest checkpoint loads, with statistics of the same step count; where the run saved on its way
    out (``saved_on_exit``: a signal), model.zip loads too and no temporary file is left."""
    from baselines.rl.hyperparams import algo_class
    from baselines.rl.run_folder import find_run_files, load_normalization

    leftovers = [p.name for p in out.rglob("*.tmp")]
    newest = newest_checkpoint(out)
    assert newest is not None, "no complete checkpoint"
    steps, path = newest
    zips = sorted((out / "checkpoints").glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[2]))
    assert zips[-1] == path, f"the newest checkpoint {zips[-1].name} has no statistics"
    ppo = algo_class("ppo")
    for model_path in (path, out / "model.zip") if saved_on_exit else (path,):
        m, stats, _ = find_run_files(model_path)
        model = ppo.load(m, device="cpu")
        norm = load_normalization(stats)
        assert norm.obs_count > 0 and norm.obs_mean.shape == model.observation_space.shape
    assert ppo.load(path, device="cpu").num_timesteps == steps
    assert not saved_on_exit or not leftovers, f"temporary files left: {leftovers}"
    return {"steps": steps, "loadable": True, "leftovers": len(leftovers)}


def interrupt(out: Path, kind: str, delay: float, sig: str, log: Path) -> dict[str, Any]:
    """Start training into ``out`` and stop it as ``kind`` says (module docstring; ``delay``: seconds, or
    for ``gap`` the checkpoint K); the exit status and the wall time."""
    from baselines.rl.callbacks import FAULT_ENV

    t0 = time.time()
    fault = {FAULT_ENV: f"exit_after_checkpoint:{int(delay)}"} if kind == "gap" else None
    proc = cli("train", *TRAIN_ARGS, "--timesteps", "1e7", "--out", str(out), log=log, env=fault)
    try:
        if kind == "setup":
            _wait_for(out.exists, proc, f"{out} appeared")
        elif kind == "learning":
            _wait_for((out / "config.yaml").exists, proc, "config.yaml appeared")
            time.sleep(delay)
        elif kind == "hard":
            _wait_for(lambda: newest_checkpoint(out) is not None, proc, "a checkpoint appeared")
            time.sleep(delay)
        if kind != "gap":
            proc.send_signal(SIGNALS[sig])
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return {"rc": rc, "wall_s": round(time.time() - t0, 2)}


def log_problems(out: Path) -> tuple[list[str], Counter, list[int]]:
    """The rows of logs/progress.csv that follow the one before by anything but one rollout without a
    ``resume/*`` marker row saying why (a missing or a repeated row), the markers by what they say, and the
    steps the resumed runs started from, in order."""
    from baselines.rl.run_folder import read_csv

    rows = read_csv(out / "logs" / "progress.csv", "the training log", columns=("time/total_timesteps",))
    problems: list[str] = []
    marks: Counter = Counter()
    starts: list[int] = []
    prev = 0
    for line, r in enumerate(rows, start=2):
        t = int(float(r["time/total_timesteps"]))
        if r.get("resume/from_timesteps", "") != "":
            said = r.get("resume/last_logged_timesteps", "")
            logged = int(float(said)) if said != "" else 0
            if logged != prev:
                problems.append(f"line {line}: the marker says the last row was at {said or 'none'}, it was at {prev}")
            frm = int(float(r["resume/from_timesteps"]))
            marks["continued" if frm == logged else "gap marked" if frm > logged else "redo marked"] += 1
            prev = frm
            starts.append(frm)
            continue
        if t != prev + ROLLOUT:
            problems.append(f"line {line}: {t} after {prev}, unmarked ({'repeated' if t <= prev else 'missing'} row)")
        prev = t
    return problems, marks, starts


def resume(out: Path, steps: int, log: Path, more: int = 300, via: str = "cli") -> dict[str, Any]:
    """Resume ``out`` to ``steps + more`` (``via``: ``cli``, ``python -m baselines.cli train --resume``, or
    ``python``, ``train(resume=...)`` in this process): exit 0, more timesteps, the earlier complete rows
    kept, no silent hole in the log, and nothing left of the interrupted writer."""
    from baselines.outlock import LOCK_NAME
    from baselines.rl.hyperparams import algo_class

    progress, evals = _complete(_rows(out / "logs" / "progress.csv")), _complete(_rows(out / "evaluations.csv"))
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
    assert len(p2) > len(progress), "no rows appended to progress.csv"
    # The header may have widened (new keys at its end, earlier rows padded): the earlier cells are unchanged.
    assert all(new[: len(old)] == old for new, old in zip(p2, progress)), "progress.csv lost or changed rows"
    assert all(len(r) == len(p2[0]) for r in p2), "ragged progress.csv"
    problems, marks, resumed_at = log_problems(out)
    assert not problems, f"progress.csv: {problems}"
    # The rows at or after the step this resume started from moved to evaluations.discarded.csv (those steps
    # were redone); the earlier ones are kept as they were, and no step count is evaluated twice.
    start = resumed_at[-1]
    kept = [r for r in evals[1:] if int(float(r[0])) < start]
    aside = [r for r in evals[1:] if int(float(r[0])) >= start]
    assert e2[1 : 1 + len(kept)] == kept and all(len(r) == len(e2[0]) for r in e2), "evaluations.csv lost rows"
    discarded = _rows(out / "evaluations.discarded.csv")[1:] if aside else []
    assert all(r in discarded for r in aside), "evaluation rows of redone steps were not set aside"
    steps_evaluated = [int(float(r[0])) for r in e2[1:]]
    assert steps_evaluated and steps_evaluated[-1] >= start, "the resumed run appended no evaluation"
    back = [b for a, b in zip(steps_evaluated, steps_evaluated[1:]) if b <= a]
    assert not back, f"evaluations.csv repeats or goes back to step counts {back}"
    assert int(float(p2[-1][p2[0].index("time/total_timesteps")])) == n, "the last row is not the final step"
    assert not list(out.rglob("*.tmp")) and not (out / LOCK_NAME).exists(), "a temporary file or the lock is left"
    return {"resumed_to": n, "resumed_via": via, "resumable": True, "log_rows": len(p2) - 1, **marks}


def interrupt_and_check(out: Path, kind: str, delay: float, sig: str) -> dict[str, Any]:
    res: dict[str, Any] = {"kind": kind, "delay_s" if kind != "gap" else "checkpoint": round(delay, 2), "signal": sig}
    try:
        res.update(interrupt(out, kind, delay, sig, out.with_suffix(".log")))
        from baselines.rl.callbacks import FAULT_EXIT

        expected = {"gap": FAULT_EXIT, "hard": -signal.SIGKILL}.get(kind) or 128 + SIGNALS[sig]
        res["exit_ok"] = res["rc"] == expected
        res.update(check_loadable(out, saved_on_exit=kind in ("setup", "learning")))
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


def plan(tries: int, seed: int, max_delay: float = 3.0, kinds: tuple[str, ...] | None = None) -> list[tuple]:
    """(kind, delay, signal) per try: ``kinds`` in turn (default: ``setup`` first, then ``learning``,
    ``gap`` and ``hard`` in turn); delays drawn in [0, max_delay] s, a ``gap`` at checkpoint 1 to 3;
    ``learning`` alternates SIGINT and SIGTERM."""
    rng = random.Random(seed)
    kinds = kinds or ("setup",) + tuple(KINDS[1 + (k % 3)] for k in range(tries - 1))
    out = []
    for k in range(tries):
        kind = kinds[k % len(kinds)]
        delay = {"setup": 0.0, "gap": float(rng.randint(1, 3))}.get(kind, rng.uniform(0.0, max_delay))
        sig = {"hard": "KILL", "gap": "-"}.get(kind, "TERM" if sum(x == "learning" for x in kinds[:k]) % 2 else "INT")
        out.append((kind, delay, sig))
    return out


def run(
    tries: int,
    seed: int,
    parallel: int,
    root: Path,
    python_resumes: int = 0,
    max_delay: float = 3.0,
    kinds: tuple[str, ...] | None = None,
) -> list[dict[str, Any]]:
    """The tries, ``parallel`` at a time; then their resumptions, the last ``python_resumes`` of them
    through ``train(resume=...)`` in this process (while the command-line ones run)."""
    outs = [root / f"try{k:02d}" for k in range(tries)]
    jobs = [(out, *p) for out, p in zip(outs, plan(tries, seed, max_delay, kinds))]
    with ThreadPoolExecutor(parallel) as pool:
        results = list(pool.map(lambda j: interrupt_and_check(*j), jobs))
        n_cli = tries - python_resumes
        pending = [pool.submit(resume_and_check, outs[k], results[k], "cli") for k in range(n_cli)]
        for k in range(n_cli, tries):
            resume_and_check(outs[k], results[k], "python")
        for f in pending:
            f.result()
    return results


def totals(results: list[dict[str, Any]]) -> dict[str, Any]:
    """How many tries exited as expected, left a loadable checkpoint, resumed with a whole log; per kind."""
    out: dict[str, Any] = {"tries": len(results)}
    for key in ("exit_ok", "loadable", "resumable"):
        out[key] = sum(bool(r.get(key)) for r in results)
    out["by_kind"] = dict(Counter(r["kind"] for r in results))
    out["markers"] = dict(sum((Counter({k: r.get(k, 0) for k in ("continued", "gap marked", "redo marked")})
                               for r in results), Counter()))  # fmt: skip
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parallel", type=int, default=2)
    ap.add_argument("--max-delay", type=float, default=3.0, help="longest random delay [s]")
    ap.add_argument("--keep", help="run folders here (default: a temporary folder, removed)")
    ap.add_argument("--json", help="also write the tries and the totals to this JSON file")
    args = ap.parse_args()
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        root.mkdir(parents=True, exist_ok=True)
        results = run(args.tries, args.seed, args.parallel, root, max_delay=args.max_delay)
    for k, r in enumerate(results):
        print(f"try {k:2d}: " + ", ".join(f"{key}={val}" for key, val in r.items()))
    summary = {**totals(results), "seed": args.seed, "wall_s": round(time.time() - t0)}
    print(
        f"\n{summary['tries']} tries (seed {args.seed}; {summary['by_kind']}): exit status right {summary['exit_ok']}, "
        f"newest checkpoint loadable {summary['loadable']}, resumed with no missing or repeated row "
        f"{summary['resumable']} (marker rows: {summary['markers']}); {summary['wall_s']} s"
    )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"totals": summary, "tries": results}, indent=1) + "\n")
    ok = summary["resumable"] == summary["loadable"] == summary["exit_ok"] == len(results)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
