"""The paper's Section 5 (Simulations), reproduced: ``ptc-env reproduce --out DIR [--quick]``.

Experiments (what the paper shows, and where here; numerics per experiment in :class:`Numerics`,
also written to ``numerics.json`` and ``README.md`` in the output folder and as columns of every CSV):

* (a) ``a_*``: tbg_robust (eq. stc_control) and tbg_continuous (eq. fixed-timeAuxCont) with the paper's
  disturbance rho_i = alpha_i (1 + sin 5t) on paper_g1 and paper_g2: states, errors with the TBG
  references dashed, sliding surfaces (eq. sliding_surface / eq. slidsurfFTC) and inputs.
* (b) ``b_*``: the comparators without disturbance: prescribed_time_tvg on G1, specified_time_mp on G2
  (agreement point x* = [3.01, 1.32, 0.23]), fixed_time on G1.
* (c) ``c_*``: max|v| and settling time over 10 seeded random initial states, ||x(0)|| = 1..10, G1.
* (d) ``d_*``: max|v| versus t_f, G1, Table 1 states.
* (e) ``e_*``: max|v| versus N second-order agents on the ring.
* (f) ``f_summary.*``: every scripted policy on G1 and G2, the paper's protocols with and without
  the disturbance, the comparators without.

Every episode goes through :func:`ptc_env.rollouts` (via :class:`.reproduction_runs.Runner`, which simulates each
distinct run once, batches the runs that differ only by policy, gains, seed or initial state - one
environment each on one simulator - and runs independent batches on ``workers`` processes; the figures
of (a) and (b), the only ones drawn from trajectories, are drawn where their runs are simulated, so that
no trajectory travels between processes). Module-level imports are light (the CLI reads
:data:`EXPERIMENTS` for its choices); numpy, matplotlib and the policies are loaded when
:func:`reproduce` runs.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ..outlock import out_lock, out_lock_if
from .report import checked_out

__all__ = ["Numerics", "X_STAR", "KEY_FIGURES", "EXPERIMENTS", "reproduce"]

#: The specified-time comparator's agreement point on G2 reported by the paper (Fig. fig_Specified_DiGraph).
X_STAR: tuple[float, float, float] = (3.01, 1.32, 0.23)

PAPER_PROTOCOLS = ("tbg_linear", "tbg_robust", "tbg_continuous", "tbg_sampled")
COMPARATORS = (
    "prescribed_time_tvg",
    "prescribed_time_tvg_distributed",
    "specified_time_mp",
    "fixed_time",
    "linear_consensus",
)
SWEEP_C = ("tbg_linear", "tbg_robust", "tbg_continuous", "prescribed_time_tvg", "specified_time_mp", "fixed_time")
SWEEP_DE = ("tbg_linear", "prescribed_time_tvg", "specified_time_mp")
B_RUNS = (("prescribed_time_tvg", "paper_g1"), ("specified_time_mp", "paper_g2"), ("fixed_time", "paper_g1"))

#: The experiments whose figures need the runs' trajectories (the others use only the metrics rows): what
#: they do with one run's trajectory (``post_a``, ``post_b``) runs where the run is simulated.
TRAJECTORY_EXPERIMENTS = ("a", "b")

#: Figures copied to ``figures_dir`` (the docs): at most a dozen, the paper's figures' counterparts.
KEY_FIGURES = (
    "a_tbg_continuous_paper_g2_trajectory.png",
    "a_tbg_continuous_paper_g2_surfaces.png",
    "a_tbg_robust_paper_g1_trajectory.png",
    "a_tbg_robust_paper_g1_surfaces.png",
    "a_tbg_robust_paper_g2_surfaces.png",
    "b_prescribed_time_tvg_paper_g1.png",
    "b_specified_time_mp_paper_g2.png",
    "b_fixed_time_paper_g1.png",
    "c_max_v_vs_x0.png",
    "d_max_v_vs_tf.png",
    "e_max_v_vs_N.png",
)


@dataclass(frozen=True)
class Numerics:
    """Step sizes and sweep points. The paper: forward Euler, dt = 1e-4, one-step buffer (comm_delay = 1).

    ``dt_paper`` is used by (a), (b), (f); ``dt_sweep`` by (c), (d); ``dt_ring`` by (e). Integrator
    and buffer are the paper's everywhere. Default: dt_ring = 1e-3 because the large rings dominate the
    run time at 1e-4 (timings and what the coarser step changes: docs/reproduction.md).
    """

    dt_paper: float = 1e-4
    dt_sweep: float = 1e-4
    dt_ring: float = 1e-3
    integrator: str = "euler"
    comm_delay: int = 1
    x0_norms: tuple[float, ...] = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
    x0_seed: int = 2024
    t_fs: tuple[float, ...] = (3, 4, 5, 6, 7, 8)
    ring_sizes: tuple[int, ...] = (10, 20, 50, 100, 200)
    seed: int = 0
    quick: bool = False

    @classmethod
    def quick_numerics(cls) -> Numerics:
        """For tests and smoke runs: dt = 1e-3 everywhere, three points per sweep."""
        return cls(
            dt_paper=1e-3,
            dt_sweep=1e-3,
            dt_ring=1e-3,
            x0_norms=(1, 5.5, 10),
            t_fs=(4, 5, 6),
            ring_sizes=(10, 20, 50),
            quick=True,
        )


# ----------------------------------------------------------------------------------------------- helpers


def _paper(num: Numerics, dt: float, **extra: Any) -> dict[str, Any]:
    return {"dt": dt, "integrator": num.integrator, "comm_delay": num.comm_delay, **extra}


def _gains(policy: str, scenario: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """Per-graph gains. Only the specified-time comparator needs any: its step c must satisfy
    c * in-degree < 1 (row-stochastic I - c L); the default 0.45 holds for in-degree <= 2 (G2, ring),
    G1 has in-degree 3, so there c = 0.9 / 3 = 0.3 (c = 0.45 diverges on G1, measured)."""
    if policy != "specified_time_mp":
        return {}
    from ptc_env.config import make_config

    deg = float(make_config(scenario, **overrides).graph.adjacency.sum(axis=1).max())
    return {} if 0.45 * deg < 1 else {"c": round(0.9 / deg, 6)}


def _run(
    policy: str,
    scenario: str,
    overrides: dict[str, Any],
    *,
    num: Numerics,
    tol: float = 1e-4,
    tags: dict[str, Any] | None = None,
):
    import baselines  # noqa: F401 -- registers the policies (fields_for needs them)
    from baselines.registry import fields_for

    from .reproduction_runs import Run

    if policy == "specified_time_mp":  # b_i lets it check c < 1 / in-degree exactly instead of warning
        overrides = {**overrides, "observation_fields": fields_for([policy]) + ("leader_weight",)}
    return Run(policy, scenario, overrides, _gains(policy, scenario, overrides), num.seed, tol, tags or {})


class _Out:
    """Where files go; figures also to ``figures_dir`` (smaller dpi, < 250 KB) when they are key figures."""

    def __init__(self, out: Path, figures_dir: Path | None) -> None:
        self.out, self.figures_dir, self.files = out, figures_dir, []

    def csv(self, name: str, rows: list[dict[str, Any]]) -> Path:
        from .io import write_csv

        self.files.append(write_csv(self.out / name, rows))
        return self.files[-1]

    def text(self, name: str, text: str) -> Path:
        path = self.out / name
        path.write_text(text)
        self.files.append(path)
        return path

    def figure(self, fig: Any, name: str) -> Path:
        from ptc_env.render import save_figure

        self.files.append(save_figure(fig, self.out / name))
        if self.figures_dir is not None and name in KEY_FIGURES:
            self.figures_dir.mkdir(parents=True, exist_ok=True)
            for dpi in (100, 80, 60):
                fig.savefig(self.figures_dir / name, format="png", dpi=dpi)
                if (self.figures_dir / name).stat().st_size < 250_000:
                    break
        return self.files[-1]


def _series(rows: list[dict[str, Any]], x: str, y: str, policies: Sequence[str]) -> dict[str, tuple[list, list]]:
    out: dict[str, tuple[list, list]] = {}
    for p in policies:
        pts = sorted((r[x], r[y]) for r in rows if r["policy"] == p)
        out[p] = ([a for a, _ in pts], [b for _, b in pts])
    return out


def _timeseries_rows(traj: Any, s: Any, every: int) -> list[dict[str, Any]]:
    rows = []
    for k in range(0, traj.v.shape[0], every):
        r: dict[str, Any] = {"t": float(traj.t[k])}
        r.update({f"s_{i}": float(s[k, i]) for i in range(s.shape[1])})
        r.update({f"v_{i}": float(traj.v[k, i]) for i in range(traj.v.shape[1])})
        rows.append(r)
    return rows


# ----------------------------------------------------------------------------------------------- (a)-(f)


def plan_a(num: Numerics) -> list:
    return [
        _run(p, g, _paper(num, num.dt_paper, initial_state="paper", disturbance="paper"), num=num)
        for g in ("paper_g1", "paper_g2")
        for p in ("tbg_robust", "tbg_continuous")
    ]


def post_a(run: Any, row: dict[str, Any], traj: Any, *, out: Path, figures_dir: Path | None) -> tuple[dict, list]:
    """(a) for one run, where it was simulated: the sliding surfaces' numbers, two figures, a time series."""
    import numpy as np

    import ptc_env
    from baselines.registry import fields_for, make_policy
    from ptc_env.render import plot_trajectory

    from .figures import plot_surfaces, sliding_surfaces

    sink = _Out(out, figures_dir)
    env = ptc_env.parallel_env(**run.config(), observation_fields=fields_for([run.policy]))
    s = sliding_surfaces(traj, make_policy(run.policy, env))
    t = np.asarray(traj.t)
    extra = {
        "max_abs_s": float(np.max(np.abs(s))),
        "max_abs_s_t_ge_3": float(np.max(np.abs(s[t >= 3.0]))),
        "max_abs_s_t_ge_tf": float(np.max(np.abs(s[t >= traj.t_f]))),
        "abs_s_0": float(np.max(np.abs(s[0]))),
    }
    stem = f"a_{run.policy}_{run.scenario}"
    label = f"{run.policy} on {run.scenario}, paper disturbance, dt={run.overrides['dt']:g}"
    sink.figure(plot_trajectory(traj, reference=True, title=label), f"{stem}_trajectory.png")
    sink.figure(plot_surfaces(traj, s, title=f"sliding surfaces and inputs: {label}"), f"{stem}_surfaces.png")
    sink.csv(f"{stem}_surfaces.csv", _timeseries_rows(traj, s, max(1, traj.v.shape[0] // 3000)))
    return extra, sink.files


def exp_a(runner: Any, num: Numerics, out: _Out) -> list[dict[str, Any]]:
    """Trajectories and sliding surfaces of the robust protocols with the paper's disturbance."""
    return _with_post(runner, plan_a(num), post_a, out, "a_trajectories.csv")


def _with_post(runner: Any, runs: list, post: Callable, out: _Out, name: str) -> list[dict[str, Any]]:
    """The rows of ``runs`` with the columns ``post`` added, its files listed in run order, and one CSV."""
    from functools import partial

    rows = []
    for run in runs:
        row, _ = runner.get(run, post=partial(post, out=out.out, figures_dir=out.figures_dir))
        extra, files = runner.posted(run)
        rows.append({**row, **extra})
        out.files += files
    out.csv(name, rows)
    return rows


def plan_b(num: Numerics) -> list:
    return [
        _run(p, g, _paper(num, num.dt_paper, initial_state="paper", disturbance="none"), num=num) for p, g in B_RUNS
    ]


def post_b(run: Any, row: dict[str, Any], traj: Any, *, out: Path, figures_dir: Path | None) -> tuple[dict, list]:
    """(b) for one run, where it was simulated: the trajectory figure; the distance of the specified-time
    comparator's agreement point to the paper's x*."""
    import numpy as np

    from ptc_env.render import plot_trajectory

    extra: dict[str, Any] = {}
    if run.policy == "specified_time_mp":
        mean = np.array([row[f"mean_x{j + 1}_tf"] for j in range(3)])
        extra["x_star_paper"] = json.dumps(list(X_STAR))
        extra["dist_mean_to_x_star"] = float(np.linalg.norm(mean - np.array(X_STAR)))
    sink = _Out(out, figures_dir)
    title = f"{run.policy} on {run.scenario} (reconstruction), no disturbance, dt={run.overrides['dt']:g}"
    sink.figure(plot_trajectory(traj, reference=False, title=title), f"b_{run.policy}_{run.scenario}.png")
    return extra, sink.files


def exp_b(runner: Any, num: Numerics, out: _Out) -> list[dict[str, Any]]:
    """The comparators' trajectories; the specified-time agreement point against the paper's x*."""
    return _with_post(runner, plan_b(num), post_b, out, "b_comparators.csv")


def _x0_states(num: Numerics) -> list[tuple[float, Any]]:
    """(||x(0)||, (8, 3) states): a seeded Gaussian direction per point, the stacked 24-vector scaled."""
    import numpy as np

    rng = np.random.default_rng(num.x0_seed)
    states = []
    for norm in num.x0_norms:
        d = rng.standard_normal(24)
        states.append((float(norm), (float(norm) * d / np.linalg.norm(d)).reshape(8, 3)))
    return states


def plan_c(num: Numerics) -> list:
    return [
        _run(
            p,
            "paper_g1",
            _paper(num, num.dt_sweep, initial_state=x0, disturbance="none"),
            num=num,
            tags={"x0_norm": norm, "x0_index": k},
        )
        for k, (norm, x0) in enumerate(_x0_states(num))
        for p in SWEEP_C
    ]


def exp_c(runner: Any, num: Numerics, out: _Out) -> list[dict[str, Any]]:
    """max|v| and settling time versus ||x(0)||."""
    from .figures import plot_sweep

    rows = [runner.get(r)[0] for r in plan_c(num)]
    states = [
        {"x0_index": k, "x0_norm": n, "agent": i, **{f"x{j + 1}": float(x0[i, j]) for j in range(3)}}
        for k, (n, x0) in enumerate(_x0_states(num))
        for i in range(8)
    ]
    out.csv("c_initial_states.csv", states)
    out.csv("c_max_v_vs_x0.csv", rows)
    settle = _series(rows, "x0_norm", "settling_time_1e-2", SWEEP_C)
    settle = {f"{p} (tol 1e-2)": xy for p, xy in settle.items()}
    settle["fixed_time (tol 1e-4)"] = _series(rows, "x0_norm", "settling_time", ["fixed_time"])["fixed_time"]
    dt = num.dt_sweep
    out.figure(
        plot_sweep(
            _series(rows, "x0_norm", "max_abs_v", SWEEP_C),
            xlabel="||x(0)||",
            ylabel="max |v|",
            title=f"(c) max|v| and settling time vs ||x(0)||, G1, no disturbance, Euler dt={dt:g}",
            second=settle,
            second_ylabel="settling time [s]",
        ),
        "c_max_v_vs_x0.png",
    )
    return rows


def plan_d(num: Numerics) -> list:
    return [
        _run(
            p,
            "paper_g1",
            _paper(num, num.dt_sweep, initial_state="paper", disturbance="none", t_f=float(tf)),
            num=num,
            tags={"t_f_swept": float(tf)},
        )
        for tf in num.t_fs
        for p in SWEEP_DE
    ]


def _max_v_sweep(rows: list[dict[str, Any]], out: _Out, stem: str, x: str, **labels: Any) -> list[dict[str, Any]]:
    """The sweeps (d) and (e): one CSV and one figure of max|v| (and the objective error) against ``x``."""
    from .figures import plot_sweep

    out.csv(f"{stem}.csv", rows)
    out.figure(
        plot_sweep(
            _series(rows, x, "max_abs_v", SWEEP_DE),
            ylabel="max |v|",
            second=_series(rows, x, "objective_err_tf", SWEEP_DE),
            second_ylabel="objective error at t_f",
            second_logy=True,
            **labels,
        ),
        f"{stem}.png",
    )
    return rows


def exp_d(runner: Any, num: Numerics, out: _Out) -> list[dict[str, Any]]:
    """max|v| versus the prescribed time t_f."""
    rows = [runner.get(r)[0] for r in plan_d(num)]
    title = f"(d) max|v| vs t_f, G1, Table 1 states, Euler dt={num.dt_sweep:g}"
    return _max_v_sweep(rows, out, "d_max_v_vs_tf", "t_f", xlabel="t_f [s]", title=title)


def plan_e(num: Numerics) -> list:
    return [
        _run(
            p,
            "ring",
            _paper(
                num,
                num.dt_ring,
                n_followers=int(N),
                order=2,
                initial_state="uniform",
                initial_range=(-5.0, 5.0),
                leader_state=[-1.0, 0.0],
                disturbance="none",
            ),
            num=num,
            tol=1e-2 if p == "specified_time_mp" else 1e-4,
            tags={"N_swept": int(N)},
        )
        for N in num.ring_sizes
        for p in SWEEP_DE
    ]


def exp_e(runner: Any, num: Numerics, out: _Out) -> list[dict[str, Any]]:
    """max|v| versus the number of second-order agents on the undirected ring."""
    rows = [runner.get(r)[0] for r in plan_e(num)]
    title = f"(e) max|v| vs N, ring, x(0) ~ U(-5, 5), Euler dt={num.dt_ring:g}"
    return _max_v_sweep(rows, out, "e_max_v_vs_N", "N", xlabel="N (followers, order 2, ring)", logx=True, title=title)


def plan_f(num: Numerics) -> list:
    runs = []
    for g in ("paper_g1", "paper_g2"):
        for p in PAPER_PROTOCOLS:
            for d in ("none", "paper"):
                runs.append(_run(p, g, _paper(num, num.dt_paper, initial_state="paper", disturbance=d), num=num))
        for p in COMPARATORS:
            runs.append(_run(p, g, _paper(num, num.dt_paper, initial_state="paper", disturbance="none"), num=num))
    return runs


SUMMARY_COLUMNS = (
    "objective_err_tf",
    "settling_time",
    "max_abs_v",
    "int_v2",
    "total_variation",
    "abs_v0",
    "consensus_at_tf",
    "dt",
)


def exp_f(runner: Any, num: Numerics, out: _Out) -> list[dict[str, Any]]:
    """The summary table, CSV (all columns) and Markdown (the headline ones)."""
    from ptc_env import metrics

    rows = [runner.get(r)[0] for r in plan_f(num)]
    out.csv("f_summary.csv", rows)
    table = {
        f"{r['policy']} / {r['scenario']} [{r['disturbance']}]": {
            **{c: r[c] for c in SUMMARY_COLUMNS},
            "consensus_at_tf": "yes" if r["consensus_at_tf"] else "no",
        }
        for r in rows
    }
    out.text(
        "f_summary.md",
        _f_caption(num, rows) + "\n\n" + metrics.format_table(table, index_name="policy / graph [disturbance]") + "\n",
    )
    return rows


def _f_caption(num: Numerics, rows: list[dict[str, Any]]) -> str:
    """The caption of f_summary.md: numerics, what the rows and columns are, units, the tolerance."""
    from ptc_env.config import make_config

    from .compare import describe_disturbance
    from .figures import format_number

    t_f = ", ".join(f"{t:g}" for t in sorted({r["t_f"] for r in rows}))
    tol = ", ".join(format_number(t) for t in sorted({r["tol"] for r in rows}))
    dists = "; ".join(
        f"`[{d}]`: {describe_disturbance(make_config('paper_g2', disturbance=d).disturbance)}"
        for d in dict.fromkeys(r["disturbance"] for r in rows)
    )
    integrator = {"euler": "forward Euler"}.get(num.integrator, num.integrator)
    return "\n".join(
        [
            "**(f) Every scripted policy on G1 and G2**: the paper's protocols with and without the disturbance, "
            "the comparators without; one episode each from the paper's Table 1 initial states.",
            "",
            f"- **Numerics**: {integrator} (integrator = {num.integrator}), dt = {format_number(num.dt_paper)} s, "
            f"t_f = {t_f} s, record 0 to 1.2 t_f, comm_delay = {num.comm_delay} (the paper's one-step buffer), "
            f"seed {num.seed}.",
            f"- **Rows** `policy / graph [disturbance]`: {dists}.",
            "- **Units**: time in seconds; states, errors and inputs in the model's own units (the paper gives none).",
            "- `objective_err_tf`: at t = t_f, ‖e^f(t_f)‖, the stacked consensus error to the leader, or for the "
            "leaderless specified_time_mp its disagreement ‖d(t_f)‖, d_i = Σ_j a_ij (x_j − x_i).",
            f"- `settling_time` [s]: the first sample time from which that error stays below the tolerance {tol} "
            "to the end of the record (inf: it does not).",
            "- `max_abs_v`: max over followers and steps of |v_i|; `int_v2`: Σ_i ∫ v_i² dt; `total_variation`: "
            "Σ_i Σ_k |v_i(t_k+1) − v_i(t_k)| (chattering); `abs_v0`: max_i |v_i| of the first step.",
            f"- `consensus_at_tf`: yes if that error is below the tolerance {tol} at t_f and at every later sample. "
            "`dt`: the control step of the run [s].",
        ]
    )


EXPERIMENTS: tuple[tuple[str, Callable, Callable], ...] = (
    ("a", plan_a, exp_a),
    ("b", plan_b, exp_b),
    ("c", plan_c, exp_c),
    ("d", plan_d, exp_d),
    ("e", plan_e, exp_e),
    ("f", plan_f, exp_f),
)


# ----------------------------------------------------------------------------------------------- entry points


def reproduce(
    out: Path,
    *,
    quick: bool = False,
    progress: bool = True,
    numerics: Numerics | None = None,
    only: Sequence[str] | None = None,
    figures_dir: Path | None = None,
    workers: int | None = None,
    overwrite: bool = False,
) -> list[Path]:
    """Run the experiments (a)-(f) (``only`` picks some), write CSV/Markdown/PNG under ``out``; return the files.

    ``quick`` uses :meth:`Numerics.quick_numerics` (dt = 1e-3, three sweep points) unless ``numerics``
    is given. ``figures_dir`` also receives the :data:`KEY_FIGURES` (for docs/figures). ``workers``:
    processes simulating independent runs (default two where there are two cores; 1 runs in-process);
    the files do not depend on it (but for the ``wall_s`` columns and the timings). ``out`` (and
    ``figures_dir``) are locked while the experiments run and write (:mod:`baselines.outlock`): another
    writer of them is refused. A non-empty ``out`` is refused before anything runs unless ``overwrite``.
    """
    import baselines  # noqa: F401 -- registers the policies

    num = numerics or (Numerics.quick_numerics() if quick else Numerics())
    chosen = [e for e in EXPERIMENTS if only is None or e[0] in only]
    out = checked_out(out, overwrite)
    figures_dir = None if figures_dir is None else Path(figures_dir)
    with out_lock(out, "python: reproduce()"), out_lock_if(figures_dir, "python: reproduce() key figures"):
        return _reproduce(out, num, chosen, figures_dir, workers, progress)


def _reproduce(
    out: Path, num: Numerics, chosen: list, figures_dir: Path | None, workers: int | None, progress: bool
) -> list[Path]:
    """:func:`reproduce` with its folders held: the runs, the experiments' files, numerics.json, README.md."""
    from functools import partial

    from .reproduction_runs import Runner

    sink = _Out(out, figures_dir)
    plans = {name: plan(num) for name, plan, _ in chosen}
    total = len({r.key() for runs in plans.values() for r in runs})
    posts = {"a": post_a, "b": post_b}
    post = {
        r.key(): partial(posts[name], out=out, figures_dir=sink.figures_dir)
        for name in TRAJECTORY_EXPERIMENTS
        for r in plans.get(name, ())
    }
    load0 = os.getloadavg() if hasattr(os, "getloadavg") else None
    t0 = time.perf_counter()
    runner = Runner(total, progress=progress, workers=workers)
    timings: dict[str, float] = {}
    try:
        runner.prefetch([r for runs in plans.values() for r in runs], post=post)
        timings["simulation"] = round(time.perf_counter() - t0, 1)
        for name, _, exp in chosen:
            t1 = time.perf_counter()
            exp(runner, num, sink)
            timings[name] = round(time.perf_counter() - t1, 1)
    finally:
        runner.close()
    wall = time.perf_counter() - t0
    info = {
        "numerics": asdict(num),
        "experiments": {
            "a": f"dt={num.dt_paper:g}",
            "b": f"dt={num.dt_paper:g}",
            "c": f"dt={num.dt_sweep:g}",
            "d": f"dt={num.dt_sweep:g}",
            "e": f"dt={num.dt_ring:g}",
            "f": f"dt={num.dt_paper:g}",
        },
        "integrator": num.integrator,
        "comm_delay": num.comm_delay,
        "runs": total,
        "wall_s": round(wall, 1),
        "simulation_s": round(runner.seconds, 1),
        "wall_s_per_experiment": timings,
        "loadavg_start": load0,
        "loadavg_end": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }
    sink.text("numerics.json", json.dumps(info, indent=2, default=str) + "\n")
    sink.text("README.md", _readme(num, info))
    if progress:
        print(
            f"reproduce: {total} runs in {wall:.0f} s; wrote {len(sink.files)} files under {out}/"
            + (f" (key figures also in {figures_dir}/)" if figures_dir else "")
        )
        for f in sink.files:
            if f.suffix in (".md", ".json") or f.name.endswith(("summary.csv", "vs_x0.csv", "vs_tf.csv", "vs_N.csv")):
                print(f"  {f}")
    return sink.files


def _readme(num: Numerics, info: dict[str, Any]) -> str:
    from ptc_env import metrics

    return (
        "# Reproduction of the paper's Section 5\n\n"
        f"Generated by `ptc-env reproduce`{' --quick' if num.quick else ''}: {info['runs']} runs, "
        f"{info['wall_s']} s wall ({info['cpus']} CPUs, load average at start {info['loadavg_start']}).\n\n"
        f"Numerics: integrator {num.integrator}, comm_delay {num.comm_delay} (the paper's one-step buffer), "
        f"seed {num.seed}.\n\n"
        + metrics.markdown_table(
            ["experiment", "files", "dt"],
            [
                ["(a) robust protocols, paper disturbance, G1/G2", "a_*", f"{num.dt_paper:g}"],
                ["(b) comparators, no disturbance", "b_*", f"{num.dt_paper:g}"],
                [
                    f"(c) max abs v vs norm of x(0) (norms {list(num.x0_norms)}, seed {num.x0_seed}), G1",
                    "c_*",
                    f"{num.dt_sweep:g}",
                ],  # fmt: skip
                [f"(d) max abs v vs t_f ({list(num.t_fs)}), G1", "d_*", f"{num.dt_sweep:g}"],
                [f"(e) max abs v vs N ({list(num.ring_sizes)}), ring, order 2", "e_*", f"{num.dt_ring:g}"],
                ["(f) summary", "f_summary.*", f"{num.dt_paper:g}"],
            ],
            left=2,
        )
        + "\n\nSee docs/reproduction.md for the comparison with the paper.\n"
    )
