"""Did the learned methods of the tasks that break an assumption train to a plateau?

    python research/contest.py [--runs benchmarks/results/runs] [--tasks ...] [--out research/results/contest]

For every run folder of the four tasks (``<runs>/<task>/<method>/seed<k>/evaluations.csv``, its
training-time evaluations on 32 of the task's validation episodes), the last fifth of training: the
evaluations at or after 80 % of the run's steps. A run is at a plateau when over that fifth its success(1e-2)
moves by at most ``--success-tol`` (default 0.05, under two of the 32 episodes) and its median
||e^f(t_f)|| and mean return by at most ``--rel-tol`` (default 10 %) of their values at its start, and the
last evaluation is no better than the fifth's best by more than that (still improving). Writes
``plateau.csv`` (one row per run) and ``plateau.json`` (per method: runs at a plateau, the median of the
last evaluations) under ``--out`` and prints the table. The curves themselves are the learning figures of
each task's page (``benchmarks/results/headline/<task>/figures/learning_<method>.png``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from baselines.harness.io import write_csv
from baselines.rl.run_folder import read_csv

TASKS = ("consensus_noisy_v0", "consensus_saturated_v0", "consensus_held_input_v0", "consensus_outage_v0")


def last_fifth(path: Path, success_tol: float, rel_tol: float) -> dict[str, float | str | bool]:
    """The last fifth of one run's evaluations and whether it is flat (module docstring)."""
    keys = ("timesteps", "success_1e-2", "median_e_tf", "mean_return")
    rows = read_csv(path, "a run's training-time evaluations", columns=keys, numbers=keys)
    steps = np.array([r["timesteps"] for r in rows])
    tail = [r for r, s in zip(rows, steps, strict=True) if s >= 0.8 * steps.max()]
    first, last = tail[0], tail[-1]

    def series(key: str) -> np.ndarray:
        return np.array([float(r[key]) for r in tail])

    success, e_tf, ret = series("success_1e-2"), series("median_e_tf"), series("mean_return")
    scale_e = max(abs(e_tf[0]), 1e-300)
    scale_r = max(abs(ret[0]), 1e-300)
    flat = np.ptp(success) <= success_tol and np.ptp(e_tf) <= rel_tol * scale_e and np.ptp(ret) <= rel_tol * scale_r
    return {
        "from_step": int(float(first["timesteps"])),
        "to_step": int(float(last["timesteps"])),
        "evaluations": len(tail),
        "success_first": float(success[0]),
        "success_last": float(success[-1]),
        "median_e_tf_first": float(e_tf[0]),
        "median_e_tf_last": float(e_tf[-1]),
        "return_first": float(ret[0]),
        "return_last": float(ret[-1]),
        "plateau": bool(flat),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, default=Path("benchmarks/results/runs"))
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--success-tol", type=float, default=0.05)
    ap.add_argument("--rel-tol", type=float, default=0.10)
    ap.add_argument("--out", type=Path, default=Path("research/results/contest"))
    args = ap.parse_args()
    rows, methods = [], {}
    for task in args.tasks:
        for method in sorted(p for p in (args.runs / task).glob("*") if p.is_dir()):
            runs = sorted(method.glob("seed*/evaluations.csv"))
            found = [{"task": task, "method": method.name, "run": f.parent.name,
                      **last_fifth(f, args.success_tol, args.rel_tol)} for f in runs]  # fmt: skip
            rows += found
            methods[f"{task}/{method.name}"] = {
                "runs": len(found),
                "at_plateau": sum(bool(r["plateau"]) for r in found),
                "median_success_last": float(np.median([r["success_last"] for r in found])),
                "median_e_tf_last": float(np.median([r["median_e_tf_last"] for r in found])),
            }
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "plateau.csv", rows)
    (args.out / "plateau.json").write_text(json.dumps(methods, indent=2) + "\n")
    for key, m in methods.items():
        print(f"{key:60s} plateau {m['at_plateau']}/{m['runs']}  success {m['median_success_last']:.2f}  "
              f"median e_tf {m['median_e_tf_last']:.3g}")  # fmt: skip
    print(f"wrote {args.out}/plateau.csv and {args.out}/plateau.json")


if __name__ == "__main__":
    main()
