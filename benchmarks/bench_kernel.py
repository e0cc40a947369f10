"""The compiled substep loop against the numpy path, per task, and what compiling it costs.

    python benchmarks/bench_kernel.py [--repeats 5] [--out results/bench]

1. ``BatchSim.step`` of each task's physics on both paths (``backend="numpy"`` and the compiled one) at
   B = 16 (the training batch; 100 steps) and B = 1,024 (20 steps), a local linear feedback computed outside
   the timing: the median of ``--repeats`` runs, in us per control step, and whether the two paths' states
   after those steps are bit-equal.
2. A bare numpy RK4 loop of the disturbed task's size (50 substeps, 16 x 8, no project code around it): what
   restructuring the numpy loop could reach at best.
3. Compilation: a fresh process's first compiled step with an empty numba cache (``NUMBA_CACHE_DIR`` a new
   folder: the compile) and with the cache that compile wrote (the load a later process pays).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ptc_env.config import build_sim
from ptc_env.core import BatchSim
from ptc_env.tasks import get_task

TASKS = ("consensus_nominal_v0", "consensus_disturbed_v0", "consensus_mismatch_v0", "consensus_multisine_v0",
         "consensus_delayed_v0", "consensus_dropout_v0")  # fmt: skip

FIRST_STEP = r"""
import time, numpy as np
from ptc_env.config import build_sim
from ptc_env.tasks import get_task
sim = build_sim(get_task("consensus_disturbed_v0").make_config(), n_envs=16)
sim.reset()
t0 = time.perf_counter()
sim.step(np.zeros((16, 8)))
print((time.perf_counter() - t0) * 1e3)
"""


def _sim(task: str, B: int, backend: str) -> BatchSim:
    sim = build_sim(get_task(task).make_config(), n_envs=B)
    if backend == "numpy":
        sim._plan = None  # the same simulator on the reference path
    sim.seed(0)
    sim.reset()
    return sim


def step_us(task: str, B: int, backend: str, steps: int = 100) -> tuple[float, np.ndarray]:
    """us per ``BatchSim.step`` (the feedback outside the clock) and the final state."""
    sim = _sim(task, B, backend)
    elapsed = 0.0
    for _ in range(steps):
        e = sim.e
        v = (sim.neighbour_input + 2.0 * e[..., 0] + 3.0 * e[..., 1] + 2.0 * e[..., 2]) / sim.beta
        t0 = time.perf_counter()
        sim.step(v)
        elapsed += time.perf_counter() - t0
    return elapsed / steps * 1e6, sim.x.copy()


def bare_numpy_rk4(N: int = 8, n: int = 3, B: int = 16, substeps: int = 50, h: float = 1e-3) -> float:
    """us per control step of a minimal numpy RK4 loop with the paper's disturbance, no simulator around it."""
    rng = np.random.default_rng(0)
    X, V, alpha = rng.random((N, n, B)), rng.random((N, B)), rng.random((N, B))

    def deriv(Y: np.ndarray, t: float) -> np.ndarray:
        out = np.empty_like(Y)
        out[:, : n - 1] = Y[:, 1:]
        out[:, n - 1] = V + alpha * (1.0 + np.sin(5.0 * t))
        return out

    t0 = time.perf_counter()
    for _ in range(100):
        t = 0.0
        for _ in range(substeps):
            k1 = deriv(X, t)
            k2 = deriv(X + 0.5 * h * k1, t + 0.5 * h)
            k3 = deriv(X + 0.5 * h * k2, t + 0.5 * h)
            k4 = deriv(X + h * k3, t + h)
            X += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            t += h
    return (time.perf_counter() - t0) / 100 * 1e6


def first_step_ms(cache_dir: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", FIRST_STEP], capture_output=True, text=True, check=True, env=env)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default="results/bench")
    args = p.parse_args(argv)
    rows = []
    print("| task | B | numpy, us/step | compiled, us/step | speed-up | bit-equal |\n|---|---:|---:|---:|---:|---|")
    for task in TASKS:
        for B in (16, 1024):
            steps = 100 if B <= 16 else 20
            runs = {be: [step_us(task, B, be, steps) for _ in range(args.repeats)] for be in ("numpy", "auto")}
            med = {be: statistics.median(r[0] for r in rs) for be, rs in runs.items()}
            equal = bool(np.array_equal(runs["numpy"][0][1], runs["auto"][0][1]))
            rows.append(dict(task=task, B=B, numpy_us=med["numpy"], compiled_us=med["auto"], bit_equal=equal))
            print(f"| {task} | {B} | {med['numpy']:,.1f} | {med['auto']:,.1f} | {med['numpy'] / med['auto']:.1f} | "
                  f"{'yes' if equal else 'no'} |", flush=True)  # fmt: skip
    bare = statistics.median(bare_numpy_rk4() for _ in range(args.repeats))
    print(f"\nbare numpy RK4 loop (50 substeps, 16 x 8, the paper's disturbance): {bare:,.1f} us per control step")
    with tempfile.TemporaryDirectory() as tmp:
        cold = first_step_ms(tmp)
        warm = statistics.median(first_step_ms(tmp) for _ in range(3))
    print(f"first compiled step of a process: {cold:,.0f} ms with an empty cache (compiling), {warm:,.0f} ms with it")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "kernel.json"
    path.write_text(json.dumps({"steps": rows, "bare_numpy_rk4_us": bare, "first_step_cold_ms": cold,
                                "first_step_cached_ms": warm}, indent=2))  # fmt: skip
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
