"""Evaluate scripted, trivial and learned policies on exactly the same seeded episodes.

    ptc-env evaluate --policy tbg_robust --policy runs/ppo_x --policy zero --scenario paper_g2 \\
        --scenario ring:n_followers=200,order=3 --disturbance none --disturbance paper --episodes 20 --out DIR

or ``evaluate(["tbg_linear", "runs/ppo_x", "zero"], scenario="paper_g2", episodes=20, seed=0, dt=0.1)``.

Episode k of every policy is ``rollout(env, policy, seed=seed + k)`` on an env built from the same
configuration (all episodes of one policy run as :func:`ptc_env.rollouts` batches, which replay exactly
these episodes): the same initial states, disturbance parameters and graph (the observation fields may
differ per policy - opt-in fields a comparator needs, or a learned policy's training layout - but they
do not touch the episode's random stream; the result records every policy's initial states so that this
is checked, not assumed). Policy specs (:mod:`.specs`): a registered scripted name (with gains of its own:
``tbg_sampled_delay:min_horizon=50``), the reference policies ``zero`` (v = 0) and ``random`` (v uniform in
the action box, seeded with the episode's seed; [-10, 10] when the box is unbounded), a run folder /
model.zip written by ``ptc-env train`` (:class:`~baselines.rl.learned.LearnedPolicy`; its row also gets a
``trained_dt`` column, and a warning says so when the evaluation's dt differs), or a controller of your
own: ``my_pkg.my_module:make_policy``, ``path/to/file.py:make_policy`` or, in Python, the factory itself
(:mod:`.own_policy`, whose ``make_own_policy`` states the contract).

A scenario spec is a scenario name with optional overrides: ``ring:n_followers=200,order=3,t_f=3`` (values
parsed as YAML). Learned policies see only local observation rows, so one trained on 8 followers runs
on 200; the order n (observation size) must match.

Per policy x scenario x disturbance the table holds the mean and std of ||e^f(t_f)||, the median settling
time to ``tol`` (inf when some episodes never settle; the fraction settled is reported next to it),
the success rate (``metrics.consensus_reached``: below ``tol`` from t_f on), the divergence rate, max|v|,
int v^2, total variation and the return. Files under ``out``: summary.csv / summary.md (a caption with
each scenario's numerics, the tolerance, the disturbances and the columns, then the table) /
summary.json, episodes.csv (one row per episode) and figures/<scenario>__<disturbance>.png (episode 0:
||e^f(t)|| on a log axis with the labelled tolerance and the TBG reference, and max_i |v_i(t)|, one line
per policy: :func:`.figures.plot_overlay`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import ptc_env
from ptc_env import metrics
from ptc_env.trajectory import Trajectory

from .. import limits
from .._overrides import parse_overrides
from ..outlock import out_lock_if
from ..policy import Policy
from .compare import describe_disturbance, describe_numerics
from .figures import figure_stem, format_number, overlay_curve, plot_overlay
from .io import csv_text
from .report import checked_out, have_matplotlib, json_text, save_figures, write_report
from .scoring import EpisodeScorer
from .specs import PolicyLike, check_gains, make_eval_policy, policy_fields, spec_label, spec_text

__all__ = [
    "EvalResult",
    "evaluate",
    "estimate",
    "parse_scenario",
    "plot_overlays",
    "overlay_figures",
]

_MEAN_STD = ("e_tf", "max_abs_v", "int_v2", "total_variation", "return")


def parse_scenario(spec: str | Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """``"ring:n_followers=200,order=3"`` -> (label, {"scenario": "ring", "n_followers": 200, "order": 3})."""
    if isinstance(spec, Mapping):
        d = dict(spec)
        label = d.pop("label", None) or ",".join(f"{k}={v}" for k, v in d.items() if k != "scenario")
        label = d["scenario"] + (f":{label}" if label else "")
        return label, d
    name, over = parse_overrides(str(spec), "scenario")
    return str(spec), {"scenario": name, **over}


@dataclass
class EvalResult:
    """``rows``: one aggregated row per (scenario, disturbance, policy), in run order; ``episodes``: one row
    per episode; ``trajectories``: episode 0 of each combination; ``initial_states``: x(0) of every episode."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    trajectories: dict[tuple[str, str, str], Trajectory] = field(default_factory=dict)
    initial_states: dict[tuple[str, str, str], list[np.ndarray]] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    tol: float = 1e-2
    numerics: dict[str, str] = field(default_factory=dict)
    disturbances: dict[str, str] = field(default_factory=dict)

    def caption(self, figures: bool = True) -> str:
        """summary.md's caption: the episodes, each scenario's numerics, the disturbances, units, the columns
        (and the figures, when ``figures``)."""
        tol = format_number(self.tol)
        first = self.rows[0] if self.rows else {"episodes": 0, "seed": 0}
        k, s0 = int(first["episodes"]), int(first["seed"])
        seeds = f"seed {s0}" if k == 1 else f"seeds {s0} to {s0 + k - 1}"
        lines = [
            f"**{len({r['policy'] for r in self.rows})} policies on the same seeded episodes**: {k} episode"
            f"{'s' if k != 1 else ''} per policy, scenario and disturbance ({seeds}), the same initial states and "
            "disturbance draws for every policy.",
            "",
        ]
        lines += [f"- **Numerics** of `{label}`: {text}." for label, text in self.numerics.items()]
        if self.disturbances:
            lines.append(
                "- **`disturbance`**: " + "; ".join(f"`{d}`: {text}" for d, text in self.disturbances.items()) + "."
            )
        lines += [
            "- **Units**: time in seconds; states, errors and inputs in the model's own units (the paper gives none).",
            "- `‖e(t_f)‖ mean ± std`: ‖e^f(t_f)‖, the stacked consensus error to the leader at t = t_f, over the "
            "episodes (every policy is judged on the leader here, a leaderless one included).",
            f"- `settling median` [s]: the median over episodes of the first sample time from which ‖e^f‖ stays "
            f"below the tolerance {tol} (inf once half the episodes never settle); `settled`: the fraction that "
            "settle.",
            f"- `success`: the fraction of episodes with ‖e^f‖ below the tolerance {tol} at t_f and at every "
            "later sample; `diverged`: the fraction that diverged.",
            "- `max|v|`, `∫v²`, `TV`: means over episodes of max_i,k |v_i|, Σ_i ∫ v_i² dt and the total variation "
            "Σ_i Σ_k |v_i(t_k+1) − v_i(t_k)|; `return mean ± std`: the env's reward summed over steps and "
            "followers.",
        ]
        if figures:
            lines.append(
                "- **Figures**: `figures/<scenario>__<disturbance>.png`, episode 0 of every policy: ‖e^f(t)‖ (log "
                "axis) with the tolerance and the TBG reference, and max_i |v_i(t)|."
            )
        return "\n".join(lines)

    def markdown(self) -> str:
        head = [
            "scenario",
            "disturbance",
            "policy",
            "‖e(t_f)‖ mean ± std",
            "settling median",
            "settled",
            "success",
            "diverged",
            "max|v|",
            "∫v²",
            "TV",
            "return mean ± std",
        ]
        body = []
        for r in self.rows:
            cells = [
                r["scenario"],
                r["disturbance"],
                r["policy"],
                f"{r['e_tf_mean']:.3g} ± {r['e_tf_std']:.2g}",
                f"{r['settling_median']:.3g}",
                f"{r['settled_frac']:.2f}",
                f"{r['success_rate']:.2f}",
                f"{r['diverged_frac']:.2f}",
                f"{r['max_abs_v_mean']:.3g}",
                f"{r['int_v2_mean']:.3g}",
                f"{r['total_variation_mean']:.3g}",
                f"{r['return_mean']:.4g} ± {r['return_std']:.2g}",
            ]
            body.append(cells)
        return metrics.markdown_table(head, body, left=3)

    def csv(self) -> str:
        return csv_text(self.rows)

    def write(self, out: str | Path, figures: bool = True) -> list[Path]:
        """The tables and figures under ``out`` (:func:`.report.write_report`: locked while they are written)."""
        summary = {"tol": self.tol, "numerics": self.numerics, "caption": self.caption(figures), "rows": self.rows}
        texts = {
            "summary.md": self.caption(figures) + "\n\n" + self.markdown() + "\n",
            "summary.csv": self.csv(),
            "summary.json": json_text(summary),
            "episodes.csv": csv_text(self.episodes),
        }
        draw = (lambda folder: plot_overlays(self, folder / "figures")) if figures else None
        self.files = write_report(out, texts, draw, writer="python: EvalResult.write()")
        return self.files


def _trained_dt(policy: Policy, env: Any, label: str) -> dict[str, float]:
    """``{"trained_dt": dt}`` for a learned policy (warning when the evaluation runs at another dt), else {}."""
    train_dt = getattr(policy, "train_dt", None)
    if train_dt is None:
        return {}
    if train_dt != env.config.dt:
        warnings.warn(
            f"policy {label!r} was trained at dt = {train_dt:g} and is evaluated at dt = {env.config.dt:g}",
            stacklevel=3,
        )
    return {"trained_dt": train_dt}


def _aggregate(eps: list[dict[str, float]]) -> dict[str, float]:
    agg: dict[str, float] = {}
    for k in _MEAN_STD:
        x = np.array([e[k] for e in eps], dtype=float)
        with np.errstate(invalid="ignore"):
            agg[f"{k}_mean"] = float(np.mean(x))
            agg[f"{k}_std"] = float(np.std(x))
    st = np.array([e["settling_time"] for e in eps], dtype=float)
    agg["settling_median"] = float(np.median(st))  # inf once half the episodes never settle
    agg["settled_frac"] = float(np.isfinite(st).mean())
    agg["success_rate"] = float(np.mean([e["consensus_at_tf"] for e in eps]))
    agg["diverged_frac"] = float(np.mean([e["diverged"] for e in eps]))
    return agg


def _owned(traj: Trajectory) -> Trajectory:
    """A copy owning its arrays (a batch's trajectories are views that keep the whole batch alive)."""
    names = ("t", "x", "x_leader", "e", "v", "rho", "rewards")
    return dataclasses.replace(traj, **{k: np.array(getattr(traj, k)) for k in names})


def _episodes(
    env: Any, policy: Policy, seed: int, episodes: int, tol: float, bar: Any
) -> tuple[list[dict[str, float]], list[np.ndarray], Trajectory | None]:
    """Episodes ``seed + k`` of ``policy`` as :func:`ptc_env.rollouts` batches: each episode's metrics (on the
    leader, whatever the policy's own objective) and x(0), and episode 0's trajectory (a copy; the others
    are dropped batch by batch)."""
    score = EpisodeScorer(tol=tol)
    eps: list[dict[str, float]] = []
    x0s: list[np.ndarray] = []
    first: list[Trajectory] = []

    def reduce(traj: Trajectory) -> None:
        if not eps:
            first.append(_owned(traj))
        eps.append(score(traj))
        x0s.append(np.array(traj.x[0]))
        bar.update()

    max_batch = _batch(env.config)
    ptc_env.rollouts(env, policy, [seed + k for k in range(episodes)], reduce=reduce, max_batch=max_batch)
    return eps, x0s, first[0] if first else None


def _batch(cfg: Any) -> int:
    """Episodes simulated at once: their trajectories within :data:`baselines.limits.BATCH_BYTES`."""
    return limits.fit_batch(limits.trajectory_bytes(cfg.max_steps, cfg.n_followers, cfg.order), None, "episodes",
                            "the episode length (dt, t_f, horizon)")  # fmt: skip


def estimate(
    scenarios: Sequence[str | Mapping[str, Any]],
    disturbances: Sequence[str],
    n_policies: int,
    episodes: int,
    config: Mapping[str, Any] | None = None,
) -> limits.Estimate:
    """What :func:`evaluate` of ``n_policies`` policies costs, before anything runs: the episodes, their
    control steps and the bytes held (a metrics row and x(0) per episode, one batch of trajectories).
    Past :data:`baselines.limits.MAX_EPISODES` episode rows or :data:`baselines.limits.MAX_BYTES` it
    raises :class:`baselines.limits.LimitError` naming ``episodes``."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes: must be an integer >= 1; got {episodes!r}")
    per_scenario = len(disturbances) * n_policies * int(episodes)
    total = len(scenarios) * per_scenario
    limits.check_at_most(
        total, limits.MAX_EPISODES, "episodes", "episode rows per evaluation", "each keeps a metrics row in memory",
        "lower episodes, or evaluate fewer policies, scenarios or disturbances at a time",
        shown=f"{episodes} x {n_policies} policies x {len(scenarios)} scenarios x {len(disturbances)} disturbances "
        f"= {total}",
    )  # fmt: skip
    steps = held = batch = 0
    for spec in scenarios:
        cfg = ptc_env.make_config(**{**dict(config or {}), **parse_scenario(spec)[1]})
        steps += per_scenario * cfg.max_steps
        held += per_scenario * (limits.ROW_BYTES + 8 * cfg.n_followers * cfg.order)
        one = limits.trajectory_bytes(cfg.max_steps, cfg.n_followers, cfg.order)
        batch = max(batch, _batch(cfg) * one)
    size = limits.Estimate(total, steps, held + batch, memory="rows and trajectories")
    limits.check_memory(size, "episodes", f"{total} episodes", "lower episodes or evaluate fewer at a time")
    return size


def evaluate(
    policies: Sequence[PolicyLike],
    scenario: str | Mapping[str, Any] | Sequence[str | Mapping[str, Any]] = "paper_g2",
    episodes: int = 20,
    seed: int = 0,
    *,
    disturbances: Sequence[str] | None = None,
    tol: float = 1e-2,
    out: str | Path | None = None,
    figures: bool = True,
    progress: bool = True,
    allow_pickle: bool = False,
    overwrite: bool = False,
    **config: Any,
) -> EvalResult:
    """Run every policy on episodes ``seed + k``, k < ``episodes``, of every scenario (x disturbance).

    Args:
        policies: policy specs (see the module docstring).
        scenario: a scenario spec or a list of them (``"ring:n_followers=200,order=3"`` or a dict).
        episodes: per policy, scenario and disturbance; all of them together at most
            :data:`baselines.limits.MAX_EPISODES` (:func:`estimate`, checked before anything runs; the
            estimate is printed on stderr above :data:`baselines.limits.LARGE_EPISODES`).
        disturbances: disturbance names to run each scenario under (default: ``config["disturbance"]``
            or ``"none"``).
        tol: consensus / settling tolerance on ||e^f||.
        out: write the tables and figures there; the folder is locked from the first episode to the last
            file (:func:`baselines.outlock.out_lock_if`), so another writer of it is refused.
        overwrite: replace the results in a non-empty ``out`` (else refused before anything runs).
        allow_pickle: let learned runs with pickled normalization statistics (older run folders) load;
            only for runs from a trusted source.
        config: env options common to every scenario (``dt``, ``t_f``, ``action_bound``, ``integrator``, ...);
            a scenario spec's own overrides win.
    """
    from tqdm.auto import tqdm

    specs = [scenario] if isinstance(scenario, (str, Mapping)) else list(scenario)
    dists = list(disturbances) if disturbances else [config.pop("disturbance", "none")]
    config.pop("disturbance", None)
    policies = [p if callable(p) else str(p) for p in policies]
    labels: list[str] = []
    for p in policies:
        lab = spec_label(p)
        while lab in labels:
            lab += "'"
        labels.append(lab)
    for spec in specs:
        parse_scenario(spec)
    first = {**config, **parse_scenario(specs[0])[1], "disturbance": dists[0]}
    for pspec in policies:  # every spec is checked before any episode runs
        policy_fields(pspec)
        check_gains(pspec, lambda fields: ptc_env.parallel_env(**first, observation_fields=fields))
    size = estimate(specs, dists, len(policies), episodes, {**config, "disturbance": dists[0]})
    if size.episodes > limits.LARGE_EPISODES:
        limits.announce("evaluate: a large evaluation", size)
    out = checked_out(out, overwrite)
    result = EvalResult(tol=tol)
    with out_lock_if(out, "python: evaluate()"):
        with tqdm(total=size.episodes, desc="evaluate", unit="ep", disable=not progress) as bar:
            for spec in specs:
                s_label, s_cfg = parse_scenario(spec)
                for dist in dists:
                    base = {**config, **s_cfg, "disturbance": dist}
                    for pspec, plabel in zip(policies, labels, strict=True):
                        _evaluate_one(result, base, (s_label, dist, pspec, plabel), seed, episodes, tol, bar,
                                      allow_pickle)  # fmt: skip
        if out is not None:
            result.write(out, figures=figures)
    return result


def _evaluate_one(
    result: EvalResult,
    base: dict[str, Any],
    which: tuple[str, str, PolicyLike, str],
    seed: int,
    episodes: int,
    tol: float,
    bar: Any,
    allow_pickle: bool,
) -> None:
    """The episodes of one (scenario, disturbance, policy) of :func:`evaluate`, added to ``result``."""
    s_label, dist, pspec, plabel = which
    env = ptc_env.parallel_env(**{**base, "observation_fields": policy_fields(pspec)})
    result.numerics.setdefault(s_label, describe_numerics(env.config))
    result.disturbances.setdefault(dist, describe_disturbance(env.config.disturbance))
    policy = make_eval_policy(pspec, env, allow_pickle=allow_pickle)
    trained = _trained_dt(policy, env, plabel)
    eps, x0s, first = _episodes(env, policy, seed, episodes, tol, bar)
    for k, m in enumerate(eps):
        result.episodes.append(
            {"scenario": s_label, "disturbance": dist, "policy": plabel, "episode": k, "seed": seed + k, **m}
        )
    if first is not None:
        result.trajectories[(s_label, dist, plabel)] = first
    result.initial_states[(s_label, dist, plabel)] = x0s
    result.rows.append(
        {
            "scenario": s_label,
            "disturbance": dist,
            "policy": plabel,
            "spec": spec_text(pspec),
            "episodes": episodes,
            "seed": seed,
            **_aggregate(eps),
            **trained,
        }
    )


def plot_overlays(result: EvalResult, folder: Path) -> list[Path]:
    """Episode 0 per scenario x disturbance (:func:`.figures.plot_overlay`): ||e^f(t)|| on a log axis with
    the labelled tolerance and the TBG reference, and max_i |v_i(t)| (symlog), one line per policy."""
    if not have_matplotlib(announce=True):
        return []
    return save_figures(folder, ((figure_stem(f"{s}__{d}"), fig) for (s, d), fig in overlay_figures(result).items()))


def overlay_figures(result: EvalResult) -> dict[tuple[str, str], Any]:
    """The figures :func:`plot_overlays` writes, one per (scenario, disturbance), as matplotlib Figures."""
    groups: dict[tuple[str, str], list[Trajectory]] = {}
    labels: dict[tuple[str, str], list[str]] = {}
    for (s, d, p), traj in result.trajectories.items():
        groups.setdefault((s, d), []).append(traj)
        labels.setdefault((s, d), []).append(p)
    figs = {}
    for (s, d), trajs in groups.items():
        curves = [overlay_curve(traj, p) for p, traj in zip(labels[(s, d)], trajs, strict=True)]
        t0 = trajs[0]
        title = (
            f"{s}, disturbance {d} (episode 0)\n"
            f"dt = {format_number(t0.dt)} s, t_f = {t0.t_f:g} s, tolerance {format_number(result.tol)}"
        )
        figs[(s, d)] = plot_overlay(curves, tol=result.tol, title=title, error_label="‖e$^f$(t)‖")
    return figs
