"""The numbers behind the protocols' design choices (docs/measurements.md) and the project's report.

``python research/measurements.py [paper|dt|sampled|keep_linear|all]`` prints Markdown
tables. Every run builds the policy from the env's public :class:`~baselines.policy.PolicySpec`
and uses :func:`ptc_env.rollout`; ``e_tf`` is ||e^f(t_f)|| (:func:`ptc_env.metrics.summarize`, through
:class:`baselines.harness.scoring.EpisodeScorer`).
The paper's numerics are Euler, dt = 1e-4, one-step buffer (comm_delay = 1), Table 1 states.
"""

from __future__ import annotations

import sys
from typing import Any

from baselines.harness.compare import run_policy
from baselines.harness.scoring import EpisodeScorer
from ptc_env import metrics

__all__ = ["run", "paper_table", "dt_table", "sampled_table", "keep_linear_study", "main"]

#: the paper's own protocols: Theorem 1, Theorem 2 and the continuous robust variant
PAPER_TBG = ("tbg_linear", "tbg_robust", "tbg_continuous")


def run(
    name: str, scenario: str = "paper_g2", seed: int = 0, gains: dict[str, Any] | None = None, **config: Any
) -> dict[str, float]:
    """The metrics of one episode of policy ``name`` on ``scenario`` with ``config`` overrides, on the leader
    (:class:`baselines.harness.scoring.EpisodeScorer`)."""
    return EpisodeScorer()(run_policy(name, seed=seed, gains=gains, scenario=scenario, **config))


def paper_table(protocols: tuple[str, ...] = PAPER_TBG) -> dict[str, dict[str, float]]:
    """e_tf and max|v| on paper_g1 / paper_g2, the paper's numerics, with and without the paper's disturbance."""
    rows: dict[str, dict[str, float]] = {}
    for name in protocols:
        for graph in ("paper_g1", "paper_g2"):
            row: dict[str, float] = {}
            for dist in ("none", "paper"):
                m = run(name, graph, disturbance=dist)
                row[f"e_tf ({dist})"] = m["e_tf"]
                row[f"max|v| ({dist})"] = m["max_abs_v"]
            rows[f"{name} / {graph}"] = row
    return rows


def dt_table(
    protocols: tuple[str, ...] = PAPER_TBG + ("tbg_sampled",), dts: tuple[float, ...] = (1e-2, 1e-3, 1e-4)
) -> dict[str, dict[str, float]]:
    """e_tf versus dt, integrator (euler / exact) and comm_delay (1 / 0), no disturbance, paper_g2."""
    rows: dict[str, dict[str, float]] = {}
    for name in protocols:
        for integrator in ("euler", "exact"):
            for delay in (1, 0):
                rows[f"{name} / {integrator} / delay {delay}"] = {
                    f"dt={dt:g}": run(name, "paper_g2", dt=dt, integrator=integrator, comm_delay=delay)["e_tf"]
                    for dt in dts
                }
    return rows


def sampled_table(dts: tuple[float, ...] = (1e-2, 1e-3, 1e-4)) -> dict[str, dict[str, float]]:
    """tbg_sampled on paper_g2 (no disturbance): e_tf and max|v| per dt, its design case and the others."""
    cases = {
        "exact, delay 0 (design case)": dict(integrator="exact", comm_delay=0),
        "exact, delay 1 (buffer)": dict(integrator="exact", comm_delay=1),
        "euler, delay 0": dict(integrator="euler", comm_delay=0),
        "euler, delay 1": dict(integrator="euler", comm_delay=1),
        "euler, delay 0, discretization=euler": dict(
            integrator="euler", comm_delay=0, gains={"discretization": "euler"}
        ),
    }
    rows: dict[str, dict[str, float]] = {}
    for label, cfg in cases.items():
        row: dict[str, float] = {}
        for dt in dts:
            m = run("tbg_sampled", "paper_g2", dt=dt, **cfg)
            row[f"e_tf dt={dt:g}"] = m["e_tf"]
            row[f"max|v| dt={dt:g}"] = m["max_abs_v"]
        rows[label] = row
    return rows


def keep_linear_study() -> dict[str, dict[str, float]]:
    """tbg_continuous with and without K_fr xi_{2:n} in mu_i (the paper leaves it open)."""
    rows: dict[str, dict[str, float]] = {}
    for keep in (False, True):
        for graph in ("paper_g1", "paper_g2"):
            row: dict[str, float] = {}
            for dist in ("none", "paper"):
                m = run("tbg_continuous", graph, disturbance=dist, gains={"keep_linear_feedback": keep})
                row[f"e_tf ({dist})"] = m["e_tf"]
                row[f"max|v| ({dist})"] = m["max_abs_v"]
            rows[f"keep_linear_feedback={keep} / {graph}"] = row
    return rows


def main(argv: list[str] | None = None) -> None:
    which = (argv if argv is not None else sys.argv[1:]) or ["all"]
    tables = {"paper": paper_table, "dt": dt_table, "sampled": sampled_table, "keep_linear": keep_linear_study}
    for key, fn in tables.items():
        if key in which or "all" in which:
            print(f"## {key}\n\n{metrics.format_table(fn(), floatfmt='.3g')}\n", flush=True)


if __name__ == "__main__":
    main()
