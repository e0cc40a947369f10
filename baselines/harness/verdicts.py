"""Paired verdicts of the benchmark tables: each learned row against the strongest scripted row, and its time to solve.

The comparison a reader wants from a table row is "is this learned method better than what a script
already does?". Two intervals that overlap do not answer it: the rows run the *same* episodes, and most of
an episode's difficulty is shared by every policy on it. Pairing the episodes removes that shared part.

- **Which scripted row.** The strongest scripted row (kind ``scripted``) by the primary metric: the
  highest success(eps_1), then the smallest IQM ||e^f(t_f)||; chosen on the task's *validation* split
  (:func:`strongest_scripted`, from validation.csv), so that the choice is not fitted to the test
  episodes the comparison then reports.
- **Paired differences**, on the test split: per episode, the learned method's value (its runs averaged)
  minus the scripted row's, for ||e^f(t_f)|| and int v^2 (an episode that diverged before t_f counts as
  infinitely far, two that both did as a tie); the mean difference and its 95 % percentile
  bootstrap interval over the episodes (:func:`paired_difference`).
- **Probability of improvement** (Agarwal et al. 2021, rliable): P(the learned score is better than the
  scripted one), ties counted half, over every (run, episode) pair against the scripted row on that
  episode (:func:`probability_of_improvement`); lower ||e^f(t_f)|| is better.
- **Relative to the tolerance**: an episode's tolerance is eps_1 ||e^f(0)||, what success(eps_1) asks of
  it; the e_tf difference over it, median over episodes, says whether a difference matters against what
  the task asks.
- **The rule** (:func:`verdict`, the one place it is applied; :data:`VERDICT_RULE` words it):
  ``wins`` if the Delta||e^f(t_f)|| interval lies below 0 with its upper end below -1 % of the tolerance
  and the learned int v^2 is at most 1.5 x the scripted one; ``loses`` if the interval lies above 0 with
  its lower end above +1 % of the tolerance, or the effort exceeds 1.5 x; ``ties`` otherwise. The
  tolerance of the rule is the median over the episodes of eps_1 ||e^f(0)||; the effort ratio is the
  learned mean int v^2 over the scripted mean on the same episodes.

**Time to solve**: the environment steps and wall seconds until a training run's evaluations
(evaluations.csv) first reach success(eps_1) >= 0.9, the median over the method's runs
(:func:`time_to_solve`); "not reached" when fewer than half of the runs reach it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as sps

from .stats import ScoreCI

__all__ = [
    "MARGIN",
    "EFFORT_RATIO",
    "SOLVED",
    "VERDICT_RULE",
    "verdict",
    "strongest_scripted",
    "paired_difference",
    "probability_of_improvement",
    "time_to_solve",
    "method_time_to_solve",
    "compare_learned",
    "runs_of",
]

#: The part of the tolerance eps_1 ||e^f(0)|| a difference in ||e^f(t_f)|| must clear to count.
MARGIN = 0.01
#: How much more int v^2 than the scripted row a learned method may spend and still win.
EFFORT_RATIO = 1.5
#: The training-time success(eps_1) at which a task counts as solved for :func:`time_to_solve`.
SOLVED = 0.9

VERDICT_RULE = (
    f"verdict (learned row against `vs`, the strongest scripted row on the validation split by success(eps_1), "
    f"then IQM ‖e^f(t_f)‖; compared on the test episodes, paired): wins if the Δ‖e^f(t_f)‖ interval lies below 0 "
    f"with its upper end below −{MARGIN:.0%} of the tolerance (eps_1 ‖e^f(0)‖, median over episodes) and the "
    f"learned ∫v² is at most {EFFORT_RATIO:g}× the scripted one; loses if the interval lies above 0 with its lower "
    f"end above +{MARGIN:.0%} of the tolerance, or the effort exceeds {EFFORT_RATIO:g}×; ties otherwise."
)


def verdict(delta_e_tf: Sequence[float], tolerance: float, effort_ratio: float) -> str:
    """``"wins" | "ties" | "loses"`` (:data:`VERDICT_RULE`) from the Delta||e^f(t_f)|| ``(point, low, high)``
    (learned minus scripted), the tolerance it is judged against and the learned / scripted effort."""
    _, low, high = delta_e_tf
    margin = MARGIN * tolerance
    if effort_ratio > EFFORT_RATIO or (low > 0 and low > margin):
        return "loses"
    if high < 0 and high < -margin:
        return "wins"
    return "ties"


def _rank_key(row: Mapping[str, Any], eps_name: str) -> tuple[float, float]:
    """The primary metric as a sort key: the highest success(eps_1) first, then the smallest IQM e_tf."""
    return -float(row[f"success_{eps_name}"]), float(row["e_tf"])


def strongest_scripted(rows: Sequence[Mapping[str, Any]], eps_name: str) -> Mapping[str, Any]:
    """The strongest of ``rows`` (scripted rows' statistics, validation.csv's) by the primary metric; the
    first in order among equals."""
    if not rows:
        raise ValueError("no scripted rows to compare with")
    return min(rows, key=lambda r: _rank_key(r, eps_name))


def paired_difference(diffs: np.ndarray, n_resamples: int = 2000, seed: int = 0) -> ScoreCI:
    """The mean of per-episode differences and its 95 % percentile bootstrap interval over the episodes
    (:func:`scipy.stats.bootstrap`); a non-finite or constant sample has no spread to resample."""
    d = np.asarray(diffs, dtype=float).ravel()
    point = float(np.mean(d))
    if d.size < 2 or not np.all(np.isfinite(d)) or np.all(d == d[0]):
        return ScoreCI(point, point, point)
    res = sps.bootstrap(
        (d,), np.mean, n_resamples=n_resamples, method="percentile", vectorized=True,
        random_state=np.random.default_rng(seed),
    )  # fmt: skip
    return ScoreCI(point, *np.asarray(res.confidence_interval, dtype=float))


def probability_of_improvement(learned: np.ndarray, scripted: np.ndarray) -> float:
    """P(learned < scripted) + P(tie) / 2 over every (run, episode) of ``learned`` ``(runs, episodes)``
    against ``scripted`` ``(episodes,)`` on the same episode (lower is better)."""
    x = np.atleast_2d(np.asarray(learned, dtype=float))
    y = np.asarray(scripted, dtype=float)[None, :]
    return float(np.mean((x < y) + 0.5 * (x == y)))


def _scores(episodes: Sequence[Mapping[str, Any]], policy: str, key: str) -> np.ndarray:
    """``policy``'s ``key`` from episodes.csv rows as ``(runs, episodes)``, runs in the order written."""
    return np.array([[float(e[key]) for e in run] for run in runs_of(episodes, policy)], dtype=float)


def time_to_solve(evaluations: str | Path, eps_name: str = "1e-2", level: float = SOLVED) -> tuple[float, float]:
    """``(timesteps, wall_s)`` of a run's evaluations.csv at the first evaluation whose success(eps) is at
    least ``level``; ``(inf, inf)`` if none is."""
    from ..rl.run_folder import read_csv

    keys = (f"success_{eps_name}", "timesteps", "wall_s")
    for r in read_csv(evaluations, "the periodic evaluations of ptc-env train", columns=keys, numbers=keys):
        if r[keys[0]] >= level:
            return r["timesteps"], r["wall_s"]
    return math.inf, math.inf


def method_time_to_solve(
    run_folders: Sequence[str | Path], eps_name: str = "1e-2", level: float = SOLVED
) -> tuple[float, float] | None:
    """The median over a method's runs of :func:`time_to_solve`, a run that never reached it counted as
    infinite, by the lower median (the ``(n - 1) // 2``-th smallest): finite exactly when at least half of
    the runs reached it. None when a run has no evaluations.csv."""
    files = [Path(f) / "evaluations.csv" for f in run_folders]
    if not files or not all(f.is_file() for f in files):
        return None
    times = [time_to_solve(f, eps_name, level) for f in files]
    k = (len(times) - 1) // 2
    return sorted(t[0] for t in times)[k], sorted(t[1] for t in times)[k]


def compare_learned(
    row: Mapping[str, Any],
    scripted: str,
    episodes: Sequence[Mapping[str, Any]],
    eps: float,
    eps_name: str,
    n_resamples: int = 2000,
) -> dict[str, Any]:
    """The comparison fields of one learned ``row`` against the scripted row ``scripted`` on episodes.csv's
    test episodes (module docstring), and its time to solve: the columns the tables add to learned rows."""
    # an episode that diverged before t_f has no e_tf (NaN): it counts as infinitely far from consensus
    e_l, e_s = (np.nan_to_num(_scores(episodes, p, "e_tf"), nan=np.inf) for p in (row["policy"], scripted))
    e_s = e_s[0]
    v_l, v_s = _scores(episodes, row["policy"], "int_v2"), _scores(episodes, scripted, "int_v2")[0]
    e0 = _scores(episodes, scripted, "e0")[0]
    if e_l.shape[1] != e_s.size:
        raise ValueError(f"{row['policy']}: {e_l.shape[1]} episodes, {scripted} {e_s.size}: not paired")
    tol = eps * e0
    with np.errstate(invalid="ignore"):
        diff = np.where(np.isinf(e_l.mean(axis=0)) & np.isinf(e_s), 0.0, e_l.mean(axis=0) - e_s)  # both: a tie
    d_e = paired_difference(diff, n_resamples)
    d_v = paired_difference(v_l.mean(axis=0) - v_s, n_resamples)
    tolerance = float(np.median(tol))
    ratio = float(np.mean(v_l) / np.mean(v_s)) if np.mean(v_s) > 0 else math.inf
    solved = method_time_to_solve(row.get("runs_paths") or [], eps_name)
    return {
        "vs": scripted,
        "d_e_tf": tuple(d_e),
        "d_e_tf_rel_tol": float(np.median(diff / tol)),
        "tolerance": tolerance,
        "d_int_v2": tuple(d_v),
        "effort_ratio": ratio,
        "p_improve": probability_of_improvement(e_l, e_s),
        "verdict": verdict(d_e, tolerance, ratio),
        f"steps_to_{SOLVED:g}": math.nan if solved is None else solved[0],
        f"wall_s_to_{SOLVED:g}": math.nan if solved is None else solved[1],
    }


def runs_of(episodes: Sequence[Mapping[str, Any]], policy: str) -> list[list[Mapping[str, Any]]]:
    """``policy``'s episodes.csv rows split into its runs, in the order they were written: a run ends where
    the ``run`` name changes or the episode count starts again (two runs may share a name)."""
    runs: list[list[Mapping[str, Any]]] = []
    last = None
    for e in episodes:
        if e["policy"] != policy:
            continue
        if not runs or e["run"] != last or e["episode"] == 0:
            runs.append([])
        runs[-1].append(e)
        last = e["run"]
    return [sorted(run, key=lambda e: e["episode"]) for run in runs]
