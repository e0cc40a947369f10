"""The robustness table: every TBG protocol under disturbances, model mismatch, delays and packet dropouts.

    python research/robustness.py --out research/results/robustness     # about 5 min on 2 cores
    python research/robustness.py --episodes 4 --out /tmp/rob             # a quick look

paper_g2 with the paper's agents, x(0) ~ U(-2, 2) (episodes seeded 0, 1, ...), t_f = 5 s, horizon 1.2 t_f,
RK4 physics at h = 1 ms, at control periods 0.05 and 0.01 s; each protocol is run as `ptc_env.rollouts` of
all episodes of one setting. Settings: nominal (`comm_delay=0`), the paper's disturbance, a constant one,
the plant's input gain g x 0.9, the buffer of 1 and 2 control steps, and packet dropouts of 0.1 and 0.3
(`comm_dropout`, with `comm_delay=0`). Per cell: the IQM over episodes of ||e^f(t_f)||, of the hold
error (max ||e^f|| on [t_f, horizon]), of int v^2 and of the total variation, and the success(1e-2)
rate (:mod:`ptc_env.metrics`); a cell where most episodes diverged says so instead. Writes robustness.csv,
robustness.md and robustness.png (log10 IQM ||e^f(t_f)|| per protocol and setting) under --out.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

import ptc_env
from baselines.harness.benchmark import TBG_PROTOCOLS
from baselines.harness.io import write_csv
from baselines.harness.stats import iqm
from baselines.registry import POLICIES, make_policy
from ptc_env import metrics
from ptc_env.dynamics import with_mismatch

SETTINGS: dict[str, dict[str, Any]] = {
    "nominal": {},
    "paper disturbance": {"disturbance": "paper"},
    "constant disturbance": {"disturbance": "constant"},
    "g x 0.9": {"plant": "g0.9"},
    "comm_delay 1": {"comm_delay": 1},
    "comm_delay 2": {"comm_delay": 2},
    "dropout 0.1": {"comm_dropout": 0.1},
    "dropout 0.3": {"comm_dropout": 0.3},
}
PERIODS = (0.05, 0.01)
PHYSICS_STEP = 1e-3


def make_env(dt: float, setting: str) -> Any:
    """The env of one cell (module docstring)."""
    extra = dict(SETTINGS[setting])
    plant = extra.pop("plant", None)
    kw: dict[str, Any] = dict(
        scenario="paper_g2",
        dt=dt,
        integrator="rk4",
        substeps=max(1, round(dt / PHYSICS_STEP)),
        comm_delay=0,
        t_f=5.0,
        horizon=6.0,
        initial_state="uniform",
        initial_range=(-2.0, 2.0),
    )
    kw.update(extra)  # fmt: skip
    env = ptc_env.parallel_env(**kw)
    if plant == "g0.9":
        env = ptc_env.parallel_env(**kw, plant=with_mismatch(env.config.agents, g_scale=0.9))
    return env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes per cell (default 20)")
    ap.add_argument("--out", default="research/results/robustness", help="output folder")
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1; got {args.episodes}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    protocols = [p for p in TBG_PROTOCOLS if p in POLICIES]
    rows = []
    cells = [(dt, s, p) for dt in PERIODS for s in SETTINGS for p in protocols]
    for dt, setting, name in tqdm(cells, desc="robustness", unit="cell"):
        env = make_env(dt, setting)
        summaries = ptc_env.rollouts(env, make_policy(name, env), range(args.episodes), reduce=metrics.summarize)
        col = {k: np.array([m[k] for m in summaries]) for k in summaries[0]}
        rows.append(
            {
                "dt": dt,
                "setting": setting,
                "policy": name,
                "episodes": args.episodes,
                "e_tf_iqm": iqm(col["e_tf"]),
                "hold_error_iqm": iqm(col["hold_error"]),
                "success_1e-2": float(col["success_1e-2"].mean()),
                "int_v2_iqm": iqm(col["int_v2"]),
                "total_variation_iqm": iqm(col["total_variation"]),
                "diverged": float(col["diverged"].mean()),
            }
        )
    write_csv(out / "robustness.csv", rows)
    lines = []
    for dt in PERIODS:
        lines += [
            f"\n**Δ = {dt:g} s** (IQM over {args.episodes} episodes: ‖e^f(t_f)‖ / hold error / success(1e-2) / "
            "∫v² / total variation)\n",
            "| setting | " + " | ".join(protocols) + " |",
            "|---|" + "---:|" * len(protocols),
        ]
        for setting in SETTINGS:
            cells_ = []
            for name in protocols:
                (r,) = [r for r in rows if r["dt"] == dt and r["setting"] == setting and r["policy"] == name]
                if r["diverged"] >= 0.5:  # the IQM of a mostly diverged cell is not a number worth printing
                    cells_.append(f"diverged in {r['diverged']:.0%} of episodes")
                    continue
                cells_.append(
                    f"{r['e_tf_iqm']:.1e} / {r['hold_error_iqm']:.1e} / {r['success_1e-2']:.2f} / "
                    f"{r['int_v2_iqm']:.3g} / {r['total_variation_iqm']:.3g}"
                    + (f" ({r['diverged']:.0%} diverged)" if r["diverged"] > 0 else "")
                )
            lines.append(f"| {setting} | " + " | ".join(cells_) + " |")
    (out / "robustness.md").write_text(__doc__.split("\n\n")[2] + "\n" + "\n".join(lines) + "\n")
    _figure(rows, protocols, out / "robustness.png")
    print("\n".join(lines))
    print(f"\nwrote {out / 'robustness.csv'}, {out / 'robustness.md'}, {out / 'robustness.png'}")


def _figure(rows: list[dict], protocols: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PERIODS), figsize=(7 * len(PERIODS), 4.8), sharey=True)
    for ax, dt in zip(np.atleast_1d(axes), PERIODS):
        grid = np.array(
            [
                [
                    next(r["e_tf_iqm"] for r in rows if r["dt"] == dt and r["setting"] == s and r["policy"] == p)
                    for s in SETTINGS
                ]
                for p in protocols
            ]  # fmt: skip
        )
        im = ax.imshow(np.log10(np.maximum(grid, 1e-16)), vmin=-16, vmax=2, cmap="viridis_r", aspect="auto")
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                label = f"{grid[i, j]:.0e}" if np.isfinite(grid[i, j]) else "diverged"
                ax.text(
                    j, i, label, ha="center", va="center", fontsize=7, color="w" if np.isfinite(grid[i, j]) else "k"
                )
        ax.set_xticks(range(len(SETTINGS)), list(SETTINGS), rotation=35, ha="right", fontsize=8)
        ax.set_yticks(range(len(protocols)), protocols, fontsize=8)
        ax.set_title(f"IQM ‖e^f(t_f)‖, Δ = {dt:g} s")
    fig.colorbar(im, ax=axes, label="log10 IQM ‖e^f(t_f)‖")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
