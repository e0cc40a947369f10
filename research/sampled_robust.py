"""Measurements behind docs/sampled_robust.md: tbg_sampled_robust and tbg_sampled_delay against tbg_sampled.

    python research/sampled_robust.py --out research/results/sampled_robust   # everything (~25 min, 2 cores)
    python research/sampled_robust.py --out /tmp/sr --episodes 20 --parts cells,scaling

Parts (``--parts``, comma-separated; default all):

* ``cells``: paper_g2, Table 1 states, seed 3, ``comm_delay=0``, RK4 at h = 1e-3, t_f = 5, horizon 1.2 t_f:
  ||e^f(t_f)||, the hold error max ||e^f|| on [t_f, 1.2 t_f], total variation and int v^2 of both protocols
  under the paper's disturbance, a constant one, an input-gain mismatch (plant g x 0.9) and none, at
  Delta = 0.05 and 0.01.
* ``episodes``: the same at ``--episodes`` seeded episodes, x(0) ~ U(-2, 2) and alpha drawn per episode,
  per episode relative to ||e^f(0)||, against the targets (``TARGETS``).
* ``scaling``: seed 3, paper disturbance: ||e^f(t_f)|| and the hold error against Delta, the predictor's
  order (``slopes``) and the disturbance's frequency omega.
* ``delay``: ``comm_delay`` 1 and 2 (the buffer), Delta = 0.05 and 0.01, no disturbance and the paper's:
  tbg_sampled, tbg_sampled_robust and tbg_sampled_delay on ``--episodes`` seeded episodes (and seed 3
  with Table 1 states).

Writes ``<part>.csv`` (one row per episode or configuration) and ``summary.json`` (aggregates and
the target checks) under ``--out``, and prints a Markdown summary and where the files are.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import ptc_env  # noqa: E402
from baselines import make_policy  # noqa: E402
from ptc_env import metrics  # noqa: E402
from ptc_env.disturbances import PaperDisturbance  # noqa: E402
from ptc_env.dynamics import with_mismatch  # noqa: E402

PHYSICS_STEP = 1e-3
#: Relative slack of the total-variation check (equal inputs differ by rounding only).
TV_RTOL = 1e-9
SETTINGS = ("paper", "constant", "g0.9", "none")
#: The design's per-episode targets for tbg_sampled_robust (relative to ||e^f(0)||; absolute for none/constant).
TARGETS = {
    ("paper", 0.05): {"e_tf_rel": 1e-4, "hold_rel": 1e-3},
    ("paper", 0.01): {"e_tf_rel": 1e-6, "hold_rel": 1e-5},
    ("none", 0.05): {"e_tf": 1e-12, "hold": 1e-12},
    ("none", 0.01): {"e_tf": 1e-12, "hold": 1e-12},
    ("constant", 0.05): {"e_tf": 1e-12, "hold": 1e-12},
    ("constant", 0.01): {"e_tf": 1e-12, "hold": 1e-12},
}


def make_env(
    dt: float,
    setting: str = "none",
    *,
    comm_delay: int = 0,
    table1: bool = True,
    omega: float | None = None,
) -> Any:
    """paper_g2 at control period ``dt`` with RK4 at h = 1e-3; ``setting`` in :data:`SETTINGS`."""
    substeps = max(1, round(dt / PHYSICS_STEP))
    disturbance: Any = {"g0.9": "none"}.get(setting, setting)
    if omega is not None:
        disturbance = PaperDisturbance(omega=omega)
    kw: dict[str, Any] = dict(
        scenario="paper_g2",
        dt=dt,
        integrator="rk4",
        substeps=substeps,
        comm_delay=comm_delay,
        t_f=5.0,
        disturbance=disturbance,
        initial_state="paper" if table1 else "uniform",
        initial_range=(-2.0, 2.0),
    )
    env = ptc_env.parallel_env(**kw)
    if setting == "g0.9":
        env = ptc_env.parallel_env(**kw, plant=with_mismatch(env.config.agents, g_scale=0.9))
    return env


def episode_metrics(traj: Any) -> dict[str, float]:
    """The numbers one episode contributes (absolute; the relative ones are divided by e0 later)."""
    diverged = bool(traj.diverged)
    e_tf = math.inf if diverged else float(metrics.error_at(traj)[1])
    return {
        "e0": float(metrics.overall_error_norm(traj)[0]),
        "e_tf": e_tf,
        "hold": metrics.hold_error(traj),
        "tv": float(metrics.total_variation(traj)),
        "int_v2": float(metrics.input_energy(traj)),
        "max_v": float(metrics.max_abs_input(traj)),
        "diverged": float(diverged),
    }


Entry = str | tuple[str, str, dict]


def run(env: Any, entries: Sequence[Entry], seeds: Sequence[int]) -> dict[str, list]:
    """Every policy of ``entries`` (a registered name, or ``(label, name, gains)``) on the same seeded episodes
    of ``env``, in one simulator: metrics per seed, keyed by label."""
    specs = [(e, e, {}) if isinstance(e, str) else e for e in entries]
    policies = {label: make_policy(name, env, **gains) for label, name, gains in specs}
    batch_policies = [policies[label] for label, _, _ in specs for _ in seeds]
    batch_seeds = [s for _ in specs for s in seeds]
    rows = ptc_env.rollouts(env, batch_policies, batch_seeds, reduce=episode_metrics, max_batch=100)
    return {label: rows[i * len(seeds) : (i + 1) * len(seeds)] for i, (label, _, _) in enumerate(specs)}


def write_csv(path: Path, rows: Iterable[dict[str, Any]]) -> None:
    rows = list(rows)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _g(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{x:.2g}"


# ---------------------------------------------------------------------------- parts


def part_cells(out: Path, bar: tqdm) -> dict[str, Any]:
    rows = []
    for dt in (0.05, 0.01):
        for setting in SETTINGS:
            res = run(make_env(dt, setting), ["tbg_sampled_robust", "tbg_sampled"], [3])
            for name, ms in res.items():
                rows.append({"dt": dt, "setting": setting, "policy": name, **ms[0]})
            bar.update()
    write_csv(out / "cells.csv", rows)
    return {"rows": rows}


def part_episodes(out: Path, bar: tqdm, episodes: int) -> dict[str, Any]:
    seeds = list(range(episodes))
    rows, summary = [], {}
    for dt in (0.05, 0.01):
        for setting in SETTINGS:
            res = run(make_env(dt, setting, table1=False), ["tbg_sampled_robust", "tbg_sampled"], seeds)
            rob, ref = res["tbg_sampled_robust"], res["tbg_sampled"]
            for s, a, b in zip(seeds, rob, ref, strict=True):
                rows.append({"dt": dt, "setting": setting, "seed": s, **{f"robust_{k}": v for k, v in a.items()},
                             **{f"sampled_{k}": v for k, v in b.items()}})  # fmt: skip
            e0 = np.array([m["e0"] for m in rob])
            e_tf = np.array([m["e_tf"] for m in rob])
            hold = np.array([m["hold"] for m in rob])
            tv = np.array([m["tv"] for m in rob])
            tv_ref = np.array([m["tv"] for m in ref])
            cell = {
                "episodes": len(seeds),
                "e_tf_rel_max": float(np.max(e_tf / e0)),
                "e_tf_rel_median": float(np.median(e_tf / e0)),
                "hold_rel_max": float(np.max(hold / e0)),
                "hold_rel_median": float(np.median(hold / e0)),
                "e_tf_max": float(np.max(e_tf)),
                "hold_max": float(np.max(hold)),
                "tv_ratio_max": float(np.max(tv / tv_ref)),
                "tv_ratio_median": float(np.median(tv / tv_ref)),
                "sampled_e_tf_rel_median": float(np.median([m["e_tf"] / m["e0"] for m in ref])),
                "sampled_hold_rel_median": float(np.median([m["hold"] / m["e0"] for m in ref])),
                "diverged": int(sum(m["diverged"] for m in rob)),
            }
            target = TARGETS.get((setting, dt))
            if target is not None:
                # Without a disturbance both inputs are the same to rounding: compare with a relative slack.
                checks = {"tv<=sampled": bool(np.all(tv <= tv_ref * (1.0 + TV_RTOL)))}
                for key, bound in target.items():
                    val = {"e_tf_rel": e_tf / e0, "hold_rel": hold / e0, "e_tf": e_tf, "hold": hold}[key]
                    checks[f"{key}<={bound:g}"] = bool(np.all(val <= bound))
                    cell[f"margin_{key}"] = float(bound / np.max(val)) if np.max(val) > 0 else math.inf
                cell["checks"] = checks
            summary[f"{setting}@{dt}"] = cell
            bar.update()
    write_csv(out / "episodes.csv", rows)
    return summary


def part_scaling(out: Path, bar: tqdm) -> dict[str, Any]:
    rows = []
    for dt in (0.1, 0.05, 0.04, 0.025, 0.02, 0.01, 0.005):
        env = make_env(dt, "paper")
        for slopes in (0, 1, 2, 3, 4):
            m = ptc_env.rollout(env, make_policy("tbg_sampled_robust", env, slopes=slopes), seed=3)
            rows.append({"sweep": "dt", "dt": dt, "slopes": slopes, "omega": 5.0, **episode_metrics(m)})
        bar.update()
    for omega in (1.25, 2.5, 5.0, 10.0):
        for dt in (0.05, 0.01):
            env = make_env(dt, "paper", omega=omega)
            m = ptc_env.rollout(env, make_policy("tbg_sampled_robust", env), seed=3)
            rows.append({"sweep": "omega", "dt": dt, "slopes": 3, "omega": omega, **episode_metrics(m)})
        bar.update()
    write_csv(out / "scaling.csv", rows)
    fits = {}
    for slopes in (0, 1, 2, 3, 4):
        sel = [r for r in rows if r["sweep"] == "dt" and r["slopes"] == slopes and 0.01 <= r["dt"] <= 0.05]
        x, y = np.log([r["dt"] for r in sel]), np.log([r["e_tf"] for r in sel])
        fits[f"e_tf_order_slopes{slopes}"] = float(np.polyfit(x, y, 1)[0])
        y = np.log([r["hold"] for r in sel])
        fits[f"hold_order_slopes{slopes}"] = float(np.polyfit(x, y, 1)[0])
    for dt in (0.05, 0.01):
        sel = [r for r in rows if r["sweep"] == "omega" and r["dt"] == dt and r["omega"] <= 5.0]
        fits[f"e_tf_omega_order_dt{dt}"] = float(
            np.polyfit(np.log([r["omega"] for r in sel]), np.log([r["e_tf"] for r in sel]), 1)[0]
        )
    return {"fits": fits}


def part_delay(out: Path, bar: tqdm, episodes: int) -> dict[str, Any]:
    names: list[Entry] = [
        "tbg_sampled",
        "tbg_sampled_robust",
        "tbg_sampled_delay",
        ("tbg_sampled_delay(min_horizon=3)", "tbg_sampled_delay", {"min_horizon": 3}),
    ]
    rows, summary = [], {}
    for D in (1, 2):
        for dt in (0.05, 0.01):
            for setting in ("none", "paper"):
                seed3 = run(make_env(dt, setting, comm_delay=D, table1=True), names, [3])
                res = run(make_env(dt, setting, comm_delay=D, table1=False), names, list(range(episodes)))
                for label, ms in res.items():
                    for table1, seeds, got in ((True, [3], seed3[label]), (False, list(range(episodes)), ms)):
                        for s, m in zip(seeds, got, strict=True):
                            rows.append({"comm_delay": D, "dt": dt, "setting": setting, "table1": table1,
                                         "seed": s, "policy": label, **m})  # fmt: skip
                    e_tf = np.array([m["e_tf"] for m in ms])
                    summary[f"{label}@D{D}/{dt}/{setting}"] = {
                        "seed3_e_tf": seed3[label][0]["e_tf"],
                        "seed3_hold": seed3[label][0]["hold"],
                        "e_tf_median": float(np.median(e_tf)),
                        "e_tf_max": float(np.max(e_tf)),
                        "hold_median": float(np.median([m["hold"] for m in ms])),
                        "diverged": int(sum(m["diverged"] for m in ms)),
                    }
                bar.update()
    write_csv(out / "delay.csv", rows)
    return summary


# ------------------------------------------------------------------------------ report


def report(summary: dict[str, Any]) -> str:
    lines = []
    if "cells" in summary:
        lines += ["## seed 3, Table 1 states (robust / tbg_sampled)", ""]
        lines += ["| Delta | setting | e_tf | hold | total variation | int v^2 |", "|---|---|---|---|---|---|"]
        rows = summary["cells"]["rows"]
        for dt in (0.05, 0.01):
            for setting in SETTINGS:
                a = next(
                    r for r in rows if r["dt"] == dt and r["setting"] == setting and r["policy"] == "tbg_sampled_robust"
                )
                b = next(r for r in rows if r["dt"] == dt and r["setting"] == setting and r["policy"] == "tbg_sampled")
                lines.append(
                    f"| {dt} | {setting} | {_g(a['e_tf'])} / {_g(b['e_tf'])} | {_g(a['hold'])} / {_g(b['hold'])} | "
                    f"{a['tv']:.0f} / {b['tv']:.0f} | {a['int_v2']:.1f} / {b['int_v2']:.1f} |"
                )
        lines.append("")
    if "episodes" in summary:
        lines += ["## seeded episodes (robust; relative to ||e^f(0)||)", "",
                  "| cell | max e_tf/e0 | max hold/e0 | max e_tf | max hold | max TV ratio | checks |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for key, c in summary["episodes"].items():
            checks = ", ".join(f"{k}: {'ok' if v else 'FAIL'}" for k, v in c.get("checks", {}).items())
            lines.append(
                f"| {key} | {_g(c['e_tf_rel_max'])} | {_g(c['hold_rel_max'])} | {_g(c['e_tf_max'])} | "
                f"{_g(c['hold_max'])} | {c['tv_ratio_max']:.2f} | {checks} |"
            )
        lines.append("")
    if "scaling" in summary:
        lines += ["## orders (log-log slope over Delta in [0.01, 0.05], seed 3)", ""]
        lines += [f"- {k}: {v:.2f}" for k, v in summary["scaling"]["fits"].items()]
        lines.append("")
    if "delay" in summary:
        lines += ["## through the buffer (seed 3 with Table 1 states; median / max over the episodes)", "",
                  "| cell | seed 3 e_tf | seed 3 hold | e_tf median | e_tf max | hold median | diverged |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for key, c in summary["delay"].items():
            lines.append(
                f"| {key} | {_g(c['seed3_e_tf'])} | {_g(c['seed3_hold'])} | {_g(c['e_tf_median'])} | "
                f"{_g(c['e_tf_max'])} | {_g(c['hold_median'])} | {c['diverged']} |"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--out", type=Path, default=Path("research/results/sampled_robust"), help="folder for the CSV/JSON files"
    )
    parser.add_argument("--episodes", type=int, default=100, help="seeded episodes per cell (default 100)")
    parser.add_argument("--parts", default="cells,episodes,scaling,delay", help="comma-separated parts to run")
    args = parser.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    unknown = sorted(set(parts) - {"cells", "episodes", "scaling", "delay"})
    if unknown or args.episodes < 1:
        parser.error(f"--parts: unknown {unknown}" if unknown else "--episodes must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = {"cells": 8, "episodes": 8, "scaling": 11, "delay": 8}
    summary: dict[str, Any] = {"episodes_per_cell": args.episodes, "physics_step": PHYSICS_STEP}
    t0 = time.time()
    with tqdm(total=sum(jobs[p] for p in parts), desc="sampled_robust") as bar:
        runners: dict[str, Callable[[], Any]] = {
            "cells": lambda: part_cells(args.out, bar),
            "episodes": lambda: part_episodes(args.out, bar, args.episodes),
            "scaling": lambda: part_scaling(args.out, bar),
            "delay": lambda: part_delay(args.out, bar, args.episodes),
        }
        for p in parts:
            summary[p] = runners[p]()
    summary["seconds"] = round(time.time() - t0, 1)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print(report(summary))
    print(f"\nwrote {', '.join(sorted(f.name for f in args.out.iterdir()))} under {args.out.resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
