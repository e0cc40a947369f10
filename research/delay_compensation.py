"""Can a gain on the received neighbour inputs' change compensate the buffer? A probe on the delayed task.

    python research/delay_compensation.py [--episodes 100] [--gains -0.25 0.1 0.25 0.5] [--tau0 0 0.6 0.9]
        [--out research/results/delay_compensation]

Through ``comm_delay=1`` agent i receives s_i(k-1) = sum_j a_ij v_j(k-1) where its chain needs s_i(k).
The simplest learned compensator a residual network could represent is a gain schedule on the change it
received, v_i = v_i^base + c(tau) (s_i(k-1) - s_i(k-2)) / beta_i (a linear extrapolation of the neighbours'
sum, local information only). This script evaluates the fixed schedules c(tau) = c for tau >= tau0 (0
before) on top of ``tbg_sampled_delay`` on the frozen episodes of ``consensus_delayed_v0``, next to the
base itself: if no fixed schedule improves on the base, a learner of that form has nothing to find.
docs/sampled_robust.md (section 6) predicts why: every such predictor feeds back through the neighbours,
and on paper_g2 a fifth of a linear extrapolation already makes that loop unstable.

Writes ``delay_compensation.csv`` (one row per schedule: success(1e-2), IQM ||e^f(t_f)||, median int v^2)
under ``--out`` and prints the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import ptc_env
from baselines.harness.io import write_csv
from baselines.harness.stats import iqm
from baselines.policy import Policy
from baselines.registry import fields_for, make_policy
from ptc_env import metrics
from ptc_env.tasks import get_task

BASE = "tbg_sampled_delay"


class IncrementGain(Policy):
    """``BASE`` plus c (s_i(k-1) - s_i(k-2)) / beta_i from tau >= tau0 on: the received sum's last change."""

    required_fields = ("neighbour_input", "tau", "beta")

    def __init__(self, env: Any, c: float, tau0: float) -> None:
        super().__init__(env)
        self.base = make_policy(BASE, env)
        self.c, self.tau0 = float(c), float(tau0)
        sl = self.spec.slices
        self._s, self._tau, self._beta = sl["neighbour_input"].start, sl["tau"].start, sl["beta"].start
        self._prev: np.ndarray | None = None  # the sum each row received at the previous step (nan: none yet)

    def reset(self, rows: np.ndarray | None = None) -> None:
        self.base.reset(rows)
        if rows is None or self._prev is None:
            self._prev = None
        else:
            self._prev[rows] = np.nan

    def act(self, obs: np.ndarray) -> np.ndarray:
        v = np.asarray(self.base.act(obs), dtype=float).reshape(-1)
        s = obs[:, self._s]
        if self._prev is None or self._prev.shape != s.shape:
            self._prev = np.full(s.shape, np.nan)
        change = np.where(np.isnan(self._prev), 0.0, s - self._prev)
        self._prev = np.array(s, dtype=float)
        return v + (obs[:, self._tau] >= self.tau0) * self.c * change / obs[:, self._beta]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100, help="the task's first episodes (default: its 100)")
    ap.add_argument("--gains", type=float, nargs="+", default=[-0.25, 0.1, 0.25, 0.5])
    ap.add_argument("--tau0", type=float, nargs="+", default=[0.0, 0.6, 0.9])
    ap.add_argument("--out", type=Path, default=Path("research/results/delay_compensation"))
    args = ap.parse_args()
    task = get_task("consensus_delayed_v0")
    if not 1 <= args.episodes <= task.episodes:
        ap.error(f"--episodes must be in [1, {task.episodes}]; got {args.episodes}")
    fields = tuple(dict.fromkeys(fields_for([BASE]) + IncrementGain.required_fields))
    env = ptc_env.parallel_env(**dict(task.config), observation_fields=fields)
    seeds = [task.seed + k for k in range(args.episodes)]
    schedules: list[tuple[str, float, float, Any]] = [(BASE, 0.0, 0.0, make_policy(BASE, env))]  # c = 0: the base
    schedules += [
        (f"{BASE} + increment gain", c, t0, IncrementGain(env, c, t0)) for c in args.gains for t0 in args.tau0
    ]
    rows = []
    for name, c, t0, policy in schedules:
        found = ptc_env.rollouts(env, policy, seeds, reduce=metrics.summarize)
        rows.append(
            {
                "policy": name,
                "c": c,
                "tau0": t0,
                "success_1e-2": float(np.mean([r["success_1e-2"] for r in found])),
                "iqm_e_tf": float(iqm(np.array([r["e_tf"] for r in found]))),
                "median_int_v2": float(np.median([r["int_v2"] for r in found])),
            }
        )
        r = rows[-1]
        print(
            f"{name:<36} c {c:>6g}  tau0 {t0:>4g}  success(1e-2) {r['success_1e-2']:.2f}  "
            f"IQM e_tf {r['iqm_e_tf']:.3g}  median int v^2 {r['median_int_v2']:.4g}",
            flush=True,
        )
    print(f"wrote {write_csv(args.out / 'delay_compensation.csv', rows)}")


if __name__ == "__main__":
    main()
