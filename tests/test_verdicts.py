"""The paired verdicts of learned rows against the strongest scripted row, on hand-made per-episode data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.harness.verdicts import (
    compare_learned,
    method_time_to_solve,
    probability_of_improvement,
    strongest_scripted,
    time_to_solve,
    verdict,
)

N = 40


def _episodes(scripted_e: np.ndarray, learned_e: list[np.ndarray], learned_v: float = 10.0) -> list[dict]:
    """episodes.csv rows: ``script`` (one run, int v^2 = 10) and ``learn`` (a run per array), e0 = 1 on every
    episode, so that the tolerance at eps = 1e-2 is 0.01."""
    rows = [{"policy": "script", "run": "script", "episode": j, "e0": 1.0, "e_tf": float(e), "int_v2": 10.0}
            for j, e in enumerate(scripted_e)]  # fmt: skip
    for k, run in enumerate(learned_e):
        rows += [{"policy": "learn", "run": f"seed{k}", "episode": j, "e0": 1.0, "e_tf": float(e),
                  "int_v2": learned_v} for j, e in enumerate(run)]  # fmt: skip
    return rows


def _compare(rows: list[dict]) -> dict:
    return compare_learned({"policy": "learn", "runs_paths": []}, "script", rows, 1e-2, "1e-2", n_resamples=500)


SCRIPTED = 0.02 + 0.001 * np.sin(np.arange(N))


def test_a_clear_win_is_below_zero_by_more_than_the_margin():
    c = _compare(_episodes(SCRIPTED, [SCRIPTED - 0.004, SCRIPTED - 0.006]))  # the runs average to -0.005
    assert c["d_e_tf"] == pytest.approx((-0.005, -0.005, -0.005))
    assert c["d_e_tf_rel_tol"] == pytest.approx(-0.5) and c["tolerance"] == pytest.approx(0.01)
    assert c["p_improve"] == 1.0 and c["effort_ratio"] == 1.0 and c["d_int_v2"] == (0.0, 0.0, 0.0)
    assert c["verdict"] == "wins" and c["vs"] == "script"
    assert math.isnan(c["steps_to_0.9"])  # no run folders: no evaluations.csv


def test_a_difference_inside_one_percent_of_the_tolerance_ties():
    jitter = 1e-5 * np.where(np.arange(N) % 2, 1.0, -1.0)
    c = _compare(_episodes(SCRIPTED, [SCRIPTED - 5e-5 + jitter]))  # below 0, but by 0.5 % of the tolerance
    _, low, high = c["d_e_tf"]
    assert -6e-5 <= low < high < 0 and high > -1e-4
    assert c["d_e_tf_rel_tol"] == pytest.approx(-0.005, abs=1e-3)
    assert c["verdict"] == "ties"


def test_a_more_accurate_method_loses_on_effort():
    c = _compare(_episodes(SCRIPTED, [SCRIPTED - 0.005], learned_v=16.0))
    assert c["effort_ratio"] == pytest.approx(1.6) and c["d_int_v2"] == pytest.approx((6.0, 6.0, 6.0))
    assert c["verdict"] == "loses"


def test_the_rule_at_its_edges():
    assert verdict((-1.0, -2e-4, -1e-4 - 1e-12), 0.01, 1.5) == "wins"  # effort exactly 1.5x still wins
    assert verdict((-1.0, -2e-4, -1e-4), 0.01, 1.5) == "ties"  # upper end at -1 %: not below it
    assert verdict((1.0, 1e-4 + 1e-12, 1.0), 0.01, 1.0) == "loses"
    assert verdict((1.0, 5e-5, 1.0), 0.01, 1.0) == "ties"
    assert verdict((-1.0, -2.0, -1.0), 0.01, 1.5 + 1e-9) == "loses"


def test_probability_of_improvement_against_its_closed_form():
    x = np.array([[0.1, 0.2, 0.3, 0.4]])
    assert probability_of_improvement(x, x[0]) == 0.5  # identical scores: every pair a tie
    assert probability_of_improvement(x, x[0] + 1) == 1.0 and probability_of_improvement(x, x[0] - 1) == 0.0
    runs = np.array([[1.0, 1.0, 3.0], [2.0, 0.0, 5.0]])
    # pairs against (2, 2, 2): 1<2, 1<2, 3>2 | 2=2, 0<2, 5>2 -> (3 + 0.5) / 6
    assert probability_of_improvement(runs, np.full(3, 2.0)) == pytest.approx(3.5 / 6)


def test_the_strongest_scripted_row_by_success_then_e_tf():
    table = [("a", 0.9, 1e-3), ("b", 1.0, 1e-2), ("c", 1.0, 1e-4), ("d", 1.0, 1e-4)]
    rows = [{"policy": p, "success_1e-2": s, "e_tf": e} for p, s, e in table]
    assert strongest_scripted(rows, "1e-2")["policy"] == "c"


def _run(folder, successes, walls):
    folder.mkdir(parents=True)
    lines = ["timesteps,wall_s,success_1e-2"] + [
        f"{1000 * (k + 1)},{w},{s}" for k, (s, w) in enumerate(zip(successes, walls, strict=True))
    ]
    (folder / "evaluations.csv").write_text("\n".join(lines) + "\n")
    return folder


def test_time_to_solve_is_the_first_evaluation_at_0_9_median_over_runs(tmp_path):
    a = _run(tmp_path / "seed0", [0.1, 0.95, 0.5, 1.0], [5.0, 10.5, 16.0, 21.0])  # first at 2000 steps
    b = _run(tmp_path / "seed1", [0.2, 0.6, 0.8, 0.9], [4.0, 9.0, 14.0, 30.0])  # exactly 0.9 at 4000
    c = _run(tmp_path / "seed2", [0.0, 0.1, 0.89, 0.3], [6.0, 12.0, 18.0, 24.0])  # never
    assert time_to_solve(a / "evaluations.csv") == (2000.0, 10.5)
    assert time_to_solve(c / "evaluations.csv") == (math.inf, math.inf)
    assert method_time_to_solve([a, b, c]) == (4000.0, 30.0)  # two of three reach it: the median of 2000, 4000, inf
    d = _run(tmp_path / "seed3", [0.0] * 4, [1.0] * 4)
    assert method_time_to_solve([a, c, d]) == (math.inf, math.inf)  # one of three: not reached
    assert method_time_to_solve([a, b, c, d]) == (4000.0, 30.0)  # two of four: half reach it
    assert method_time_to_solve([a, tmp_path / "missing"]) is None
