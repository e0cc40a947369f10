"""Throughput of the native parameter-sharing VecEnv against SuperSuit, and SB3 PPO training fps on it.

    python benchmarks/bench_vec_env.py [--repeats 5] [--out results/bench] [--ppo-timesteps 32768] [--no-ppo]

1. Raw SB3-VecEnv agent-steps/s (one slot = one follower) on paper_g2 (N = 8, n = 3) at dt = 1e-3 with
   B = 128 environments, i.e. 1,024 slots, random actions prepared in advance: ``PTCVecEnv`` and, measured
   side by side in the same process with interleaved repeats, SuperSuit's
   ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(num_vec_envs=128, num_cpus=0,
   base_class="stable_baselines3")`` over the ParallelEnv. Medians over repeats; runs long enough to
   include a truncation and its 1,024 auto-resets (6,000 steps per episode) count toward the native number.
   A second native point at B = 1,250 (10,000 slots) shows the scaling.
2. SB3 PPO (MlpPolicy, CPU) on the native 1,024-slot VecEnv, n_steps = 16 (16,384 samples per rollout):
   minibatch 64 (SB3's default) vs 1,024; fps = model.num_timesteps / elapsed wall time of learn(),
   with ``torch.set_num_threads(--torch-threads)`` (default 1).

Before timing, the SuperSuit path is checked against the native one (``check``): the same seeds
(SuperSuit's ``ConcatVecEnv.reset(seed=s)`` gives copy b the seed s + b, as ``PTCVecEnv(seed=s)`` does)
and the same actions must give bit-identical observations and dones, and rewards equal up to SuperSuit's
float32 cast, on the benchmark's scenario and on one with 5-step episodes, uniform initial states and a
random disturbance (auto-resets and per-copy random streams). A mismatch is reported in the notes.

SuperSuit is a benchmark-only dependency (``pip install supersuit==3.11.0``); without it that half is
skipped with a message. Breakage met on the SuperSuit path (e.g. ``seed``) is reported, not raised.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

import ptc_env
from baselines.rl import PTCVecEnv

SCENARIO = dict(scenario="paper_g2", dt=1e-3, obs_dtype="float64")  # the ParallelEnv's dtype, for SuperSuit
N_ENVS = 128
BIG_ENVS = 1250  # a scaling point: 10,000 slots


def _stats(runs: list[float]) -> dict[str, Any]:
    return {"median": statistics.median(runs), "min": min(runs), "max": max(runs), "runs": runs}


def _time_steps(venv, actions: np.ndarray, steps: int) -> float:
    """Agent-steps/s of ``steps`` VecEnv steps (``actions`` cycled)."""
    t0 = time.perf_counter()
    for k in range(steps):
        venv.step(actions[k % len(actions)])
    return steps * venv.num_envs / (time.perf_counter() - t0)


def make_native() -> PTCVecEnv:
    venv = PTCVecEnv(n_envs=N_ENVS, seed=0, **SCENARIO)
    venv.reset()
    return venv


def make_supersuit(notes: list[str], scenario: dict[str, Any] = SCENARIO):
    """The SuperSuit path, or None (with a note) if SuperSuit is missing or breaks."""
    try:
        import supersuit as ss
    except ImportError:
        notes.append("supersuit not installed: SuperSuit half skipped (pip install supersuit==3.11.0)")
        return None
    try:
        vec = ss.pettingzoo_env_to_vec_env_v1(ptc_env.parallel_env(**scenario))
        venv = ss.concat_vec_envs_v1(vec, num_vec_envs=N_ENVS, num_cpus=0, base_class="stable_baselines3")
    except Exception as exc:  # noqa: BLE001 - a benchmark reports, it does not crash
        notes.append(f"supersuit: building the vec env failed: {type(exc).__name__}: {exc}")
        return None
    try:
        venv.seed(0)
    except Exception as exc:  # noqa: BLE001
        notes.append(
            f"supersuit: venv.seed(0) fails ({type(exc).__name__}: {exc}); SB3's PPO(seed=...) hits the "
            "same call; seeded through ConcatVecEnv.reset(seed=0) instead"
        )
        try:
            venv.venv.reset(seed=0)
        except Exception as exc2:  # noqa: BLE001
            notes.append(f"supersuit: ConcatVecEnv.reset(seed=0) fails too: {type(exc2).__name__}: {exc2}")
    try:
        venv.reset()
    except Exception as exc:  # noqa: BLE001
        notes.append(f"supersuit: reset() failed: {type(exc).__name__}: {exc}")
        return None
    return venv


CHECK_SCENARIOS = {
    "benchmark": SCENARIO,
    "5-step episodes": dict(
        scenario="paper_g2",
        dt=1e-3,
        max_cycles=5,
        initial_state="uniform",
        disturbance="bounded_random",
        obs_dtype="float64",
    ),
}


def check_supersuit(steps: int, notes: list[str]) -> dict[str, Any]:
    """SuperSuit against the native VecEnv on the same seeds and actions (module docstring)."""
    out: dict[str, Any] = {}
    rng = np.random.default_rng(1)
    for label, scenario in CHECK_SCENARIOS.items():
        native = PTCVecEnv(n_envs=N_ENVS, seed=0, **scenario)
        ss = make_supersuit([], scenario)
        if ss is None:
            return out
        # SB3VecEnvWrapper.reset() drops the seed: seed the ConcatVecEnv beneath it (copy b gets 0 + b).
        ok_obs = np.array_equal(native.reset(), ss.venv.reset(seed=0)[0])
        ok_done = ok_rew = True
        resets = 0
        for _ in range(steps):
            a = rng.uniform(-1.0, 1.0, (native.num_envs, 1))
            o1, r1, d1, _ = native.step(a)
            o2, r2, d2, _ = ss.step(a)
            ok_obs &= np.array_equal(o1, o2)
            ok_done &= np.array_equal(d1, d2)
            ok_rew &= np.array_equal(r1.astype(np.float32), r2)
            resets += int(d1.sum()) // 8
        out[label] = {
            "steps": steps,
            "episode resets": resets,
            "observations bit-identical": bool(ok_obs),
            "dones identical": bool(ok_done),
            "rewards equal as float32": bool(ok_rew),
        }
        if not (ok_obs and ok_done and ok_rew):
            notes.append(f"supersuit: differs from the native VecEnv on {label}: {out[label]}")
    return out


def bench_raw(repeats: int, native_steps: int, ss_steps: int, notes: list[str]) -> dict[str, Any]:
    native = make_native()
    ss = make_supersuit(notes)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (64, native.num_envs, 1))
    _time_steps(native, actions, 50)  # warm-up
    if ss is not None:
        _time_steps(ss, actions, 10)
    runs_native, runs_ss = [], []
    for _ in range(repeats):  # interleaved, so that both see the same machine load
        runs_native.append(_time_steps(native, actions, native_steps))
        if ss is not None:
            try:
                runs_ss.append(_time_steps(ss, actions, ss_steps))
            except Exception as exc:  # noqa: BLE001
                notes.append(f"supersuit: step failed: {type(exc).__name__}: {exc}")
                ss = None
    out: dict[str, Any] = {"PTCVecEnv (agent-steps/s)": _stats(runs_native)}
    big = PTCVecEnv(n_envs=BIG_ENVS, seed=0, **SCENARIO)
    big.reset()
    big_actions = rng.uniform(-1.0, 1.0, (8, big.num_envs, 1))
    _time_steps(big, big_actions, 10)
    out[f"PTCVecEnv B={BIG_ENVS} ({BIG_ENVS * 8} slots) (agent-steps/s)"] = _stats(
        [_time_steps(big, big_actions, max(1, native_steps // 8)) for _ in range(repeats)]
    )
    if runs_ss:
        out["SuperSuit concat_vec_envs_v1 (agent-steps/s)"] = _stats(runs_ss)
        out["speed-up (median ratio)"] = statistics.median(runs_native) / statistics.median(runs_ss)
    return out


def bench_ppo(timesteps: int, batch_sizes: tuple[int, ...], torch_threads: int, notes: list[str]) -> dict[str, Any]:
    try:
        import torch
        from stable_baselines3 import PPO
    except ImportError as exc:
        notes.append(f"PPO skipped: {exc}")
        return {}
    if torch_threads > 0:
        # Small MLPs gain nothing from intra-op threads, and spinning OpenMP threads on a loaded machine
        # made minibatch-64 PPO 12x slower here (163 vs 2,018 fps with 2 threads vs 1 on 2 busy cores).
        torch.set_num_threads(torch_threads)
    out: dict[str, Any] = {"torch_threads": torch.get_num_threads()}
    for batch_size in batch_sizes:
        venv = PTCVecEnv(n_envs=N_ENVS, **SCENARIO, normalize_actions=True, action_bound=10.0)
        model = PPO("MlpPolicy", venv, n_steps=16, batch_size=batch_size, seed=0, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(timesteps)
        elapsed = time.perf_counter() - t0
        out[f"PPO batch_size={batch_size} (fps)"] = {
            "fps": model.num_timesteps / elapsed,
            "timesteps": model.num_timesteps,
            "seconds": elapsed,
        }
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, dict):
        if "median" in value:
            return f"{value['median']:,.0f} (min {value['min']:,.0f}, max {value['max']:,.0f})"
        if "fps" in value:
            return f"{value['fps']:,.0f} ({value['timesteps']} steps in {value['seconds']:.1f} s)"
    if isinstance(value, float):
        return f"{value:,.1f}"
    return str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--native-steps", type=int, default=2000, help="VecEnv steps per native run (x 1,024 slots)")
    parser.add_argument("--supersuit-steps", type=int, default=200, help="VecEnv steps per SuperSuit run")
    parser.add_argument("--check-steps", type=int, default=50, help="steps of the SuperSuit/native comparison")
    parser.add_argument("--ppo-timesteps", type=int, default=32_768)
    parser.add_argument("--no-ppo", action="store_true")
    parser.add_argument(
        "--torch-threads", type=int, default=1, help="torch.set_num_threads for PPO (0: keep torch's default)"
    )
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    notes: list[str] = []
    results: dict[str, Any] = {
        "setup": {
            "scenario": SCENARIO,
            "n_envs": N_ENVS,
            "slots": N_ENVS * 8,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "numpy": np.__version__,
        },
    }
    results["check"] = check_supersuit(args.check_steps, notes)
    results["raw"] = bench_raw(args.repeats, args.native_steps, args.supersuit_steps, notes)
    if not args.no_ppo:
        results["ppo"] = bench_ppo(args.ppo_timesteps, (64, 1024), args.torch_threads, notes)
    results["notes"] = notes

    rows = [(k, v) for section in ("raw", "ppo") for k, v in results.get(section, {}).items()]
    width = max(len(k) for k, _ in rows)
    print(f"paper_g2, N = 8, dt = 1e-3, B = {N_ENVS} ({N_ENVS * 8} slots), medians of {args.repeats} runs")
    print(f"| {'case':<{width}} | value |")
    print(f"|{'-' * (width + 2)}|-------|")
    for k, v in rows:
        print(f"| {k:<{width}} | {_fmt(v)} |")
    for label, check in results["check"].items():
        print(f"check against SuperSuit ({label}): {check}")
    for note in notes:
        print(f"note: {note}")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_vec_env.json"
    path.write_text(json.dumps(results, indent=2, default=str))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
