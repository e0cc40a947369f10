"""Which protocol holds prescribed-time consensus under measurement noise, and how is tbg_sampled_kf tuned?

    python research/noise.py [--sigma 0.002 0.005 0.01 0.02] [--q 0 1e-6 1e-4 1e-2 1 100] [--episodes 100]
        [--split validation] [--out research/results/noise]

The configuration is ``consensus_noisy_v0``'s (the nominal task with ``measurement_noise = sigma``: every
measured channel carries i.i.d. Gaussian noise of std sigma, :mod:`ptc_env.sensors`) at each ``--sigma``.
On the ``--split`` episodes (``validation``: seeds 500000.., where choices are made) it evaluates the
baselines (``tbg_sampled``, ``tbg_sampled_robust``, ``linear_consensus``, ``prescribed_time_tvg_distributed``,
``tbg_linear``) and ``tbg_sampled_kf`` assuming the true sigma, for every ``--q`` with the default gate
and measured e_i(0), and the ``--variants`` (gain strings added to ``sigma=..``: the gate off, the filtered
e_i(0), a white process-noise term, the gate off at a large q), through :func:`run_benchmark`, and with
its defaults (sigma = 0.01 assumed at every sensor sigma: a wrong datasheet value).

Per sigma the tbg_sampled_kf rows are ranked by success(1e-2), then the median ||e^f(t_f)||; the best is
marked. Writes ``rows.csv`` and ``rows.json`` (one row per sigma and policy: success(1e-2) and
success(1e-4) with their 95 % intervals, median and IQM ||e^f(t_f)||, median hold error, IQM int v^2,
IQM max|v|, the clipped share and the wall time) under ``--out`` and prints the table and where they are.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.harness.benchmark import run_benchmark
from baselines.harness.io import write_csv
from ptc_env.tasks import get_task

BASELINES: tuple[str, ...] = (
    "tbg_sampled",
    "tbg_sampled_robust",
    "linear_consensus",
    "prescribed_time_tvg_distributed",
    "tbg_linear",
)
KF = "tbg_sampled_kf"
SUCCESS: tuple[str, ...] = ("success_1e-2", "success_1e-4")
VARIANTS: tuple[str, ...] = ("gate=0", "gate=1e-3", "gate=1e-9", "e0=filtered", "q_state=1e-8", "q=1,gate=0")


def kf_specs(sigma: float, qs: Sequence[float], variants: Sequence[str]) -> list[str]:
    """The tbg_sampled_kf candidates at ``sigma``: one per q (default gate and e0), the variants, and the
    defaults (sigma = 0.01 assumed whatever the sensors' is)."""
    specs = [f"{KF}:sigma={sigma:g},q={q:g}" for q in qs]
    return specs + [f"{KF}:sigma={sigma:g},{v}" for v in variants] + [KF]


def evaluate(sigma: float, policies: Sequence[str], episodes: int, split: str) -> list[dict[str, Any]]:
    """One row per policy: its metrics on ``episodes`` episodes of ``split`` at noise ``sigma``."""
    noisy = get_task("consensus_noisy_v0")
    task = dataclasses.replace(
        noisy, name="noise_probe_v0", description=f"{noisy.name}'s configuration at sigma {sigma:g}",
        config={**noisy.config, "measurement_noise": sigma}, train_task="noise_probe_v0",
        episodes=episodes, validation_episodes=episodes,
    )  # fmt: skip
    rows = []
    for spec in policies:
        t0 = time.perf_counter()
        res = run_benchmark(task, [spec], progress=False, figures=False, split=split, n_resamples=1000)
        wall = time.perf_counter() - t0
        r, ep = res.rows[0], res.episodes
        rows.append(
            {
                "sigma": sigma,
                "policy": spec,
                "episodes": len(ep),
                **{f"{key}{end}": r[key][j] for key in SUCCESS for j, end in enumerate(("", "_lo", "_hi"))},
                "median_e_tf": float(np.median([e["e_tf"] for e in ep])),
                "iqm_e_tf": r["e_tf"][0],
                "median_hold_error": float(np.median([e["hold_error"] for e in ep])),
                "iqm_int_v2": r["int_v2"][0],
                "iqm_max_abs_v": r["max_abs_v"][0],
                "saturation": r["saturation"],
                "wall_s": wall,
            }
        )
    return rows


def best_kf(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The tbg_sampled_kf row with the highest success(1e-2), then the least median ||e^f(t_f)||."""
    kf = [r for r in rows if str(r["policy"]).startswith(KF)]
    return max(kf, key=lambda r: (r["success_1e-2"], -r["median_e_tf"]))


def print_table(rows: Sequence[dict[str, Any]], best: dict[str, Any]) -> None:
    print(f"\nsigma = {rows[0]['sigma']:g} ({rows[0]['episodes']} episodes)")
    for r in rows:
        mark = "  <- best tbg_sampled_kf" if r is best else ""
        print(
            f"  {r['policy']:46s} success(1e-2) {r['success_1e-2']:.2f} [{r['success_1e-2_lo']:.2f}, "
            f"{r['success_1e-2_hi']:.2f}]  median e_tf {r['median_e_tf']:.3g}  hold {r['median_hold_error']:.3g}  "
            f"IQM int v^2 {r['iqm_int_v2']:.4g}  clipped {r['saturation']:.2%}  {r['wall_s']:.1f} s{mark}",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sigma", type=float, nargs="+", default=[0.002, 0.005, 0.01, 0.02])
    ap.add_argument("--q", type=float, nargs="+", default=[0.0, 1e-6, 1e-4, 1e-2, 1.0, 100.0])
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), help="tbg_sampled_kf gain strings")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--split", default="validation", choices=["validation", "test"])
    ap.add_argument("--out", type=Path, default=Path("research/results/noise"))
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1; got {args.episodes}")
    if any(not 0.0 < s <= 1.0 for s in args.sigma):
        ap.error(f"--sigma must be in (0, 1]; got {args.sigma}")
    rows: list[dict[str, Any]] = []
    picks = {}
    t0 = time.perf_counter()
    for sigma in args.sigma:
        found = evaluate(sigma, [*BASELINES, *kf_specs(sigma, args.q, args.variants)], args.episodes, args.split)
        best = best_kf(found)
        print_table(found, best)
        for r in found:
            r["best_kf"] = r is best
        picks[f"{sigma:g}"] = best["policy"]
        rows += found
    csv_path = write_csv(args.out / "rows.csv", rows)
    json_path = args.out / "rows.json"
    meta = {"split": args.split, "episodes": args.episodes, "best_kf": picks, "wall_s": time.perf_counter() - t0}
    json_path.write_text(json.dumps({**meta, "rows": rows}, indent=2) + "\n")
    print(f"\nbest tbg_sampled_kf per sigma: {picks}")
    print(f"wrote {csv_path} and {json_path} ({meta['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
