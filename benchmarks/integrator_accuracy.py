"""Accuracy of the core's integrators against solve_ivp, at dt = 1e-2, 1e-3, 1e-4.

    python benchmarks/integrator_accuracy.py [--out results/integrators] [--horizon 0.5]

The paper's agents on paper_g2, closed by a sampled state feedback held over each control period,
in three settings: the nominal plant (the input transformation cancels f, g: x_n' = v), the nominal
plant with the paper's disturbance, and a mismatched plant (f_p = 1.3 f + 0.2, g_p = 0.8 g) with the
disturbance. Reported: max |x_core(T) - x_ref(T)| over followers and components. Writes CSV + PNG.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ptc_env import graphs
from ptc_env.core import BatchSim
from ptc_env.disturbances import PaperDisturbance
from ptc_env.dynamics import paper_agents, with_mismatch
from ptc_env.reference import chain_feedback as feedback
from ptc_env.reference import solve_ivp_reference


def run(setting: str, integrator: str, dt: float, horizon: float) -> float:
    nominal = paper_agents()
    plant = (
        with_mismatch(nominal, f_scale=1.3, g_scale=0.8, f_offset=0.2) if setting == "mismatch+disturbance" else None
    )
    dist = None if setting == "nominal" else PaperDisturbance()
    x0 = np.random.default_rng(1).uniform(-1, 1, (8, 3))
    sim = BatchSim(
        graph=graphs.paper_g2(),
        order=3,
        dt=dt,
        integrator=integrator,
        agents=nominal,
        plant=plant,
        disturbance=dist,
        initial_state=x0,
    )
    sim.seed(0)
    sim.reset()
    ref = solve_ivp_reference(sim, feedback, horizon)
    for _ in range(int(round(horizon / dt))):
        sim.step(feedback(sim.x - sim.x_leader[:, None, :]))
    return float(np.abs(sim.x[0] - ref).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/integrators"))
    parser.add_argument("--horizon", type=float, default=0.5)
    args = parser.parse_args()
    settings = ["nominal", "disturbance", "mismatch+disturbance"]
    integrators = ["euler", "rk4", "exact"]
    dts = [1e-2, 1e-3, 1e-4]
    rows = []
    for s in settings:
        for integ in integrators:
            for dt in tqdm(dts, desc=f"{s} / {integ}", leave=False):
                rows.append(
                    {"setting": s, "integrator": integ, "dt": dt, "max_abs_error": run(s, integ, dt, args.horizon)}
                )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "integrator_accuracy.csv"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"| setting | integrator | {' | '.join(f'dt={dt:g}' for dt in dts)} |")
    print("|---|---|" + "---:|" * len(dts))
    for s in settings:
        for integ in integrators:
            errs = [r["max_abs_error"] for r in rows if r["setting"] == s and r["integrator"] == integ]
            print(f"| {s} | {integ} | " + " | ".join(f"{e:.2e}" for e in errs) + " |")
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 3.4))
        FigureCanvasAgg(fig)
        for ax, s in zip(fig.subplots(1, 3, sharey=True), settings):
            for integ in integrators:
                errs = [max(r["max_abs_error"], 1e-17) for r in rows if r["setting"] == s and r["integrator"] == integ]
                ax.loglog(dts, errs, "o-", label=integ)
            ax.set_title(s)
            ax.set_xlabel("dt [s]")
            ax.grid(True, which="both", alpha=0.3)
        fig.axes[0].set_ylabel("max |x - x_ref| at T")
        fig.axes[0].legend()
        fig.tight_layout()
        fig.savefig(args.out / "integrator_accuracy.png", dpi=120)
        print(f"wrote {path} and {args.out / 'integrator_accuracy.png'}")
    except ImportError:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
