"""The benchmark: scripted and learned policies on a frozen task's seeded episodes, with confidence intervals.

    ptc-env evaluate --task consensus_disturbed_v0 --policy tbg_sampled \\
        --policy benchmarks/results/runs/consensus_disturbed_v0/ppo_residual_tbg_sampled --out DIR

or ``run_benchmark("consensus_disturbed_v0", ["tbg_sampled", "runs/ppo_res"], out="DIR")``.

Every policy runs the task's episodes (``task.seeds()``: the same x(0), disturbance draws and graph), at
the task's control period, as :func:`ptc_env.rollouts` batches. A policy spec is a registered scripted
name (optionally with gains of its own: ``tbg_sampled_delay:min_horizon=50``), ``zero``, a run folder
written by ``ptc-env train``, or a folder of such run folders: the independent training seeds of one
learned method, evaluated each and aggregated across runs. A leaderless
protocol is judged on its own objective (agreement), as in ``compare``.

Per policy the table holds, with :mod:`baselines.harness.stats`' 95 % bootstrap intervals (resampled by
training run for a learned method, by episode for a scripted one): success(eps) for the task's eps
(the rate), median T_s(eps_1), the IQM of ||e^f(t_f)||, the hold error, int v^2, max|v| and int u^2 (the
physical input), and the mean total variation, the fraction of inputs at the actuator bound (clipping)
and the divergence rate. Metric definitions: :mod:`ptc_env.metrics`. Files under ``out``: summary.md
(with a caption), summary.csv, summary.json, episodes.csv, and figures/<task>.png (the median relative
error over time, and accuracy against effort).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import ptc_env
from ptc_env import metrics
from ptc_env.tasks import Task, get_task
from ptc_env.trajectory import Trajectory

from .._jsonable import json_default
from ..registry import POLICIES, parse_policy_spec
from .compare import objective_error
from .evaluate import check_gains, make_eval_policy, policy_fields
from .io import csv_text
from .stats import ScoreCI, aggregate

__all__ = ["run_benchmark", "BenchmarkResult", "resolve_policy", "default_policies", "plot_learning_curves"]

#: The TBG protocols (the paper's and the sampled-data ones) that exist in this installation, in order.
TBG_PROTOCOLS = ("tbg_linear", "tbg_robust", "tbg_continuous", "tbg_sampled", "tbg_sampled_robust", "tbg_sampled_delay")


def default_policies() -> list[str]:
    """Every TBG protocol and every comparator that runs on local information (no leader state), in order."""
    tbg = [p for p in TBG_PROTOCOLS if p in POLICIES]
    local = [
        name for name, cls in POLICIES.items() if name not in tbg and "leader_relative_state" not in cls.required_fields
    ]
    return tbg + local


def _is_run(path: Path) -> bool:
    return (path / "config.yaml").is_file() and (path / "model.zip").is_file()


def resolve_policy(spec: str) -> tuple[str, list[str]]:
    """``(label, runs)``: a scripted name is one run of itself; a run folder is one run; a folder of run
    folders is the training seeds of one method (sorted by name)."""
    if parse_policy_spec(spec) is not None or spec == "zero":
        return spec, [spec]
    p = Path(spec)
    if p.is_dir() and not _is_run(p):
        runs = sorted(str(c) for c in p.iterdir() if c.is_dir() and _is_run(c))
        if not runs:
            raise ValueError(f"policy {spec!r}: a folder with neither a run (config.yaml + model.zip) nor run folders")
        return p.name, runs
    policy_fields(spec)  # a clear error for a missing path
    return (p.name if p.is_dir() else p.stem), [spec]


@dataclass
class BenchmarkResult:
    """``rows``: one per policy; ``episodes``: one per (policy, run, episode); ``curves``: the median over
    episodes of ||e^f(t_k)|| / ||e^f(0)|| per policy (its first run); ``t``: their sample times."""

    task: Task
    rows: list[dict[str, Any]] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    t: np.ndarray | None = None
    files: list[Path] = field(default_factory=list)

    def caption(self) -> str:
        t = self.task
        c = t.config
        e1 = metrics.eps_name(t.eps[0])
        return (
            f"Task `{t.name}` ({t.description}): {t.episodes} episodes, seeds {t.seed}..{t.seed + t.episodes - 1}, "
            f"t_f = {c['t_f']:g} s, horizon {c['horizon']:g} s, control period {c['dt']:g} s, "
            f"|v| <= {c['action_bound']:g}. success(eps): ||e^f|| <= eps ||e^f(0)|| from the first sample at or "
            f"after t_f to the horizon; T_s(eps): the first sample time after which that holds (inf: never). "
            f"Point estimates: rate for success, median for T_s({e1}), IQM (interquartile mean) otherwise; "
            f"[low, high]: 95 % percentile-bootstrap interval over training runs (learned, `runs` > 1) or "
            f"episodes (scripted). hold = max ||e^f|| on [t_f, horizon]; sat = fraction of inputs at the "
            f"bound; times in s, efforts in (input units)^2 s."
        )

    def markdown(self) -> str:
        e = [metrics.eps_name(x) for x in self.task.eps]
        head = ["policy", "runs", "trained on"] + [f"success({x})" for x in e] + [
            f"median T_s({e[0]})", "IQM ‖e^f(t_f)‖", "IQM hold", "IQM ∫v²", "IQM max|v|", "IQM ∫u²", "TV", "sat",
            "diverged",
        ]  # fmt: skip
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * 3 + ["---:"] * (len(head) - 3)) + "|"]
        for r in self.rows:
            cells = [r["policy"], str(r["runs"]), r["trained_on"] or "—"]
            cells += [ScoreCI(*r[f"success_{x}"]).format(".2f") for x in e]
            cells += [ScoreCI(*r[f"T_s_{e[0]}"]).format(".3g")]
            cells += [ScoreCI(*r[k]).format(".2e") for k in ("e_tf", "hold_error")]
            cells += [ScoreCI(*r[k]).format(".3g") for k in ("int_v2", "max_abs_v", "int_u2")]
            cells += [f"{r['total_variation']:.3g}", f"{r['saturation']:.3f}", f"{r['diverged']:.2f}"]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        return "\n".join(lines)

    def flat_rows(self) -> list[dict[str, Any]]:
        out = []
        for r in self.rows:
            flat: dict[str, Any] = {}
            for k, v in r.items():
                if k == "runs_paths":
                    flat[k] = ";".join(v)
                elif isinstance(v, tuple) and len(v) == 3:
                    flat[k], flat[f"{k}_low"], flat[f"{k}_high"] = v
                else:
                    flat[k] = v
            out.append(flat)
        return out

    def write(self, out: str | Path, figures: bool = True) -> list[Path]:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "summary.md", out / "summary.csv", out / "summary.json", out / "episodes.csv"]
        files[0].write_text(self.caption() + "\n\n" + self.markdown() + "\n")
        files[1].write_text(csv_text(self.flat_rows()))
        files[2].write_text(
            json.dumps({"task": self.task.as_dict(), "rows": self.flat_rows()}, indent=2, default=json_default)
        )
        files[3].write_text(csv_text(self.episodes))
        if figures:
            fig = plot_task(self, out / "figures" / f"{self.task.name}.png")
            if fig is not None:
                files.append(fig)
            for r in self.rows:
                if r["kind"] == "learned" and all((Path(x) / "evaluations.csv").is_file() for x in r["runs_paths"]):
                    fig = plot_learning_curves(r["spec"], out / "figures" / f"learning_{r['policy']}.png")
                    if fig is not None:
                        files.append(fig)
        self.files = files
        return files


def _saturation(traj: Trajectory, bound: float) -> float:
    """The fraction of (step, agent) inputs at the actuator bound: where the core clipped."""
    if not math.isfinite(bound) or traj.v.size == 0:
        return 0.0
    return float(np.mean(np.abs(traj.v) >= bound * (1 - 1e-12)))


def _run_episodes(
    task: Task, spec: str, label: str, allow_pickle: bool
) -> tuple[list[dict], np.ndarray, np.ndarray, Any]:
    """One policy run on every episode of the task: per-episode metrics, the median relative-error curve,
    its times, and the policy's training task (None for a scripted policy)."""
    env = task.parallel_env(observation_fields=policy_fields(spec))
    policy = make_eval_policy(spec, env, allow_pickle=allow_pickle)
    scripted = parse_policy_spec(spec)
    adjacency = env.sim.graph.adjacency
    bound = float(task.config["action_bound"])
    rows: list[dict] = []
    rel: list[np.ndarray] = []
    t_ref: list[np.ndarray] = []

    def reduce(traj: Trajectory) -> None:
        judged = objective_error(traj, scripted[0], adjacency) if scripted is not None else traj
        m = metrics.summarize(judged)
        m["saturation"] = _saturation(traj, bound)
        rows.append(m)
        norms = metrics.overall_error_norm(judged)
        curve = np.full(env.config.max_steps + 1, np.inf)
        curve[: norms.size] = norms / max(norms[0], 1e-300)
        rel.append(curve)
        if not t_ref:
            t_ref.append(np.arange(env.config.max_steps + 1) * env.config.dt)

    ptc_env.rollouts(env, policy, task.seeds(), reduce=reduce, max_batch=25)
    trained = None
    run_cfg = getattr(policy, "run_config", None)
    if run_cfg is not None:
        trained = (run_cfg.get("task") or {}).get("name") or f"scenario {run_cfg['env']['resolved']['scenario']}"
    with np.errstate(invalid="ignore"):
        curve = np.median(np.stack(rel), axis=0)
    return rows, curve, t_ref[0], trained


def run_benchmark(
    task: str | Task,
    policies: Sequence[str] | None = None,
    *,
    out: str | Path | None = None,
    figures: bool = True,
    progress: bool = True,
    allow_pickle: bool = False,
    n_resamples: int = 2000,
) -> BenchmarkResult:
    """Evaluate ``policies`` (default: :func:`default_policies`) on ``task``; write the files to ``out`` if given."""
    from tqdm.auto import tqdm

    task = get_task(task) if isinstance(task, str) else task
    specs = [str(p) for p in (policies or default_policies())]
    resolved = [resolve_policy(p) for p in specs]  # errors before any episode
    for p in specs:  # ... a wrong gain too
        check_gains(p, lambda fields: task.parallel_env(observation_fields=fields))
    spec_of = {label: p for (label, _), p in zip(resolved, specs, strict=True)}
    result = BenchmarkResult(task=task)
    eps_names = [metrics.eps_name(x) for x in task.eps]
    bar = tqdm(total=sum(len(r) for _, r in resolved), desc=task.name, unit="run", disable=not progress)
    for label, runs in resolved:
        per_run: list[list[dict]] = []
        trained_on = None
        for k, spec in enumerate(runs):
            rows, curve, t, trained_on = _run_episodes(task, spec, label, allow_pickle)
            per_run.append(rows)
            if k == 0:
                result.curves[label], result.t = curve, t
            for j, m in enumerate(rows):
                result.episodes.append(
                    {"policy": label, "run": Path(spec).name, "episode": j, "seed": task.seed + j, **m}
                )
            bar.update()

        def scores(key: str) -> np.ndarray:
            return np.array([[m[key] for m in rows] for rows in per_run], dtype=float)

        def ci(key: str, stat: str) -> tuple[float, float, float]:
            return tuple(aggregate(scores(key), stat, n_resamples=n_resamples))  # type: ignore[return-value]

        row: dict[str, Any] = {
            "policy": label,
            "kind": "scripted" if parse_policy_spec(runs[0]) is not None or runs[0] == "zero" else "learned",
            "runs": len(runs),
            "spec": spec_of[label],
            "runs_paths": list(runs),
            "episodes": task.episodes,
            "trained_on": trained_on,
        }
        for x in eps_names:
            row[f"success_{x}"] = ci(f"success_{x}", "mean")
        row[f"T_s_{eps_names[0]}"] = ci(f"T_s_{eps_names[0]}", "median")
        for key in ("e_tf", "hold_error", "int_v2", "max_abs_v", "int_u2"):
            row[key] = ci(key, "iqm")
        row["total_variation"] = float(np.mean(scores("total_variation")))
        row["saturation"] = float(np.mean(scores("saturation")))
        row["diverged"] = float(np.mean(scores("diverged")))
        result.rows.append(row)
    bar.close()
    if out is not None:
        result.write(out, figures=figures)
    return result


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib not installed: no figures; pip install 'ptc-env[plots]')")
        return None
    return plt


def plot_task(result: BenchmarkResult, path: Path) -> Path | None:
    """Left: the median over episodes of ||e^f(t)|| / ||e^f(0)|| (semilog), eps lines and t_f marked. Right: IQM
    ||e^f(t_f)|| against IQM int v^2 with their 95 % intervals, one point per policy."""
    plt = _plt()
    if plt is None:
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    floor = 1e-17
    for r in result.rows:
        style = "-" if r["kind"] == "learned" else "--"
        ax1.semilogy(result.t, np.maximum(result.curves[r["policy"]], floor), style, label=r["policy"], lw=1.4)
        e, v = r["e_tf"], r["int_v2"]
        ax2.errorbar(
            v[0],
            max(e[0], floor),
            xerr=[[v[0] - v[1]], [v[2] - v[0]]] if np.isfinite(v).all() else None,
            yerr=[[max(e[0] - e[1], 0)], [e[2] - e[0]]] if np.isfinite(e).all() else None,
            fmt="o" if r["kind"] == "learned" else "s",
            capsize=3,
            label=r["policy"],
        )
    t_f = result.task.config["t_f"]
    for x in result.task.eps:
        ax1.axhline(x, color="gray", ls=":", lw=1)
        ax1.text(result.t[0], x, f" eps = {metrics.eps_name(x)}", va="bottom", fontsize=8, color="gray")
    ax1.axvline(t_f, color="k", ls=":", lw=1)
    ax1.text(t_f, ax1.get_ylim()[1], " t_f", va="top", fontsize=8)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("median over episodes of ‖e^f(t)‖ / ‖e^f(0)‖")
    ax1.grid(True, which="both", alpha=0.25)
    ax1.legend(fontsize=7, ncol=2)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("IQM ∫Σv² dt")
    ax2.set_ylabel("IQM ‖e^f(t_f)‖ (95 % CI)")
    ax2.grid(True, which="both", alpha=0.25)
    ax2.legend(fontsize=7)
    fig.suptitle(f"{result.task.name}: {result.task.episodes} episodes; dashed/squares scripted, solid/dots learned")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_learning_curves(method_folder: str | Path, path: str | Path, eps: float = 1e-2) -> Path | None:
    """success(eps) and median T_s(eps) of the training-time evaluations against environment steps, one line
    per training run (seed) of ``method_folder`` (a folder of run folders, or one run folder)."""
    import csv

    plt = _plt()
    if plt is None:
        return None
    folder = Path(method_folder)
    runs = [folder] if _is_run(folder) else sorted(c for c in folder.iterdir() if c.is_dir() and _is_run(c))
    name = metrics.eps_name(eps)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for run in runs:
        with open(run / "evaluations.csv") as fh:
            rows = list(csv.DictReader(fh))
        steps = [int(r["timesteps"]) for r in rows]
        ax1.plot(steps, [float(r.get(f"success_{name}", "nan") or "nan") for r in rows], marker=".", label=run.name)
        ax2.plot(steps, [float(r.get(f"median_T_s_{name}", "nan") or "nan") for r in rows], marker=".", label=run.name)
    ax1.set_ylabel(f"success({name}) (training-time evaluation episodes)")
    ax2.set_ylabel(f"median T_s({name}) [s] (inf not drawn)")
    for ax in (ax1, ax2):
        ax.set_xlabel("environment steps (slot-steps)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    ax1.set_ylim(-0.05, 1.05)
    fig.suptitle(f"learning curves: {folder.name}")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
