"""Throughput of the ParallelEnv and of the batched core (medians of several runs).

    python benchmarks/bench_env.py [--repeats 5] [--out results/bench]

1. ParallelEnv, paper scenario (N = 8, n = 3), one physics step per control step, prebuilt action dict.
2. BatchSim, n = 3, no disturbance, B x N >= 100,000 agents, a TBG-like linear feedback computed in
   numpy outside the core: agent-steps per second; and the core's step alone (a fixed action, no
   feedback), on the compiled path and on numpy's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

import ptc_env
from ptc_env import graphs
from ptc_env.core import BatchSim
from ptc_env.tbg import TBG


def bench_parallel_env(steps: int = 20_000) -> float:
    env = ptc_env.parallel_env(scenario="paper_g2")
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.possible_agents}
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return steps / (time.perf_counter() - t0)


def bench_core(graph: graphs.Graph, n_envs: int, steps: int = 200) -> float:
    """Agent-steps/s of the core closed by eq. controller_lin, computed in numpy outside the core.

    With xi = e - H e0, v = (nbr - K_t e0 + K_fr xi_{2:n}) / beta = (nbr + sum_k c_k(t) e0_k
    + sum_{k>=2} K_fr,k e_k) / beta with c(t) = -(K_t + K_fr H_{2:n}) (b u_l = 0 here): elementwise
    operations on the core's read-outs, which keep the core's memory layout.
    """
    n, dt = 3, 1e-3
    sim = BatchSim(graph=graph, order=n, dt=dt, n_envs=n_envs)
    sim.seed(0)
    sim.reset()
    tbg = TBG(n, 5.0)
    K_fr = np.array([1.0, 2.0])
    inv_beta = 1.0 / sim.beta
    e0 = [sim.e0[..., k].copy() for k in range(n)]
    t0 = time.perf_counter()
    for _ in range(steps):
        t = float(sim.t[0])
        c = -(tbg.K_t(t) + K_fr @ tbg.H(t)[1:])
        e = sim.e
        v = sim.neighbour_input + c[0] * e0[0]
        for k in range(1, n):
            v += c[k] * e0[k]
            v += K_fr[k - 1] * e[..., k]
        v *= inv_beta
        sim.step(v)
    elapsed = time.perf_counter() - t0
    return steps * n_envs * graph.n_followers / elapsed


def bench_core_step(graph: graphs.Graph, n_envs: int, backend: str = "auto", steps: int = 200) -> float:
    """Agent-steps/s of ``BatchSim.step`` alone under a fixed action: the core without a policy around it."""
    sim = BatchSim(graph=graph, order=3, dt=1e-3, n_envs=n_envs, backend=backend)
    sim.seed(0)
    sim.reset()
    v = np.zeros((n_envs, graph.n_followers))
    sim.step(v)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(v)
    return steps * n_envs * graph.n_followers / (time.perf_counter() - t0)


def core_memory(graph: graphs.Graph, n_envs: int, steps: int = 20) -> dict[str, float]:
    """Bytes the core allocates (construction, reset, steps; tracemalloc peak) relative to its state x."""
    import tracemalloc

    tracemalloc.start()
    sim = BatchSim(graph=graph, order=3, dt=1e-3, n_envs=n_envs)
    sim.reset()
    v = np.zeros((n_envs, graph.n_followers))
    tracemalloc.reset_peak()
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(steps):
        sim.step(v)
    step_peak = tracemalloc.get_traced_memory()[1] - before
    held = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    state = sim.x.nbytes
    return {
        "state_MB": state / 1e6,
        "held_MB": held / 1e6,
        "held_over_state": held / state,
        "step_peak_over_state": step_peak / state,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    results: dict[str, dict[str, float]] = {}

    runs = [bench_parallel_env() for _ in range(args.repeats)]
    results["parallel_env paper_g2 (env.step/s)"] = {
        "median": statistics.median(runs),
        "min": min(runs),
        "max": max(runs),
    }

    cases = {
        "core paper_g2 N=8 x B=12500": (graphs.paper_g2(), 12_500),
        "core ring N=1000 x B=100": (graphs.ring(1000), 100),
        "core ring N=10000 x B=10": (graphs.ring(10_000), 10),
    }
    for name, (graph, B) in cases.items():
        runs = [bench_core(graph, B) for _ in range(args.repeats)]
        results[f"{name} (agent-steps/s)"] = {"median": statistics.median(runs), "min": min(runs), "max": max(runs)}

    for backend in ("auto", "numpy"):
        runs = [bench_core_step(graphs.paper_g2(), 12_500, backend) for _ in range(args.repeats)]
        path = "compiled" if backend == "auto" else "numpy"
        name = f"core step alone, paper_g2 N=8 x B=12500, {path} (agent-steps/s)"
        results[name] = {"median": statistics.median(runs), "min": min(runs), "max": max(runs)}

    memory = core_memory(graphs.paper_g2(), 12_500)
    width = max(len(k) for k in results)
    for name, r in results.items():
        print(f"{name:<{width}}  median {r['median']:>14,.0f}   [{r['min']:,.0f} .. {r['max']:,.0f}]")
    print(
        f"core memory, N=8 x B=12500: state x {memory['state_MB']:.1f} MB, core holds {memory['held_MB']:.1f} MB "
        f"({memory['held_over_state']:.1f}x), transient per step {memory['step_peak_over_state']:.2f}x"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_env.json"
    path.write_text(json.dumps({"throughput": results, "core_memory": memory}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
