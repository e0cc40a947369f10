"""Tests of baselines.harness.reproduce (the reproduction of the paper's Section 5) with coarse numerics.

One reduced reproduction (dt = 1e-3, two points per sweep, every experiment (a)-(f)) runs once per
module; the tests check the files, the CSV columns, and numbers against the paper's claims that hold
at this step (x* on G2, fixed-time settling moving with x(0), TBG max|v| flat in N, inputs starting at 0)
and against an independent recomputation of the sliding surface.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.xdist_group("reproduce")  # one worker builds the module fixture (pyproject addopts)
pytest.importorskip("matplotlib")

from baselines.harness import reproduce as R  # noqa: E402

NUM = R.Numerics(
    dt_paper=1e-3, dt_sweep=1e-3, dt_ring=1e-3, x0_norms=(1.0, 10.0), t_fs=(4.0, 6.0), ring_sizes=(10, 50), quick=True
)


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    d = tmp_path_factory.mktemp("reproduce")
    files = R.reproduce(d, numerics=NUM, progress=False, figures_dir=d / "docs_figures")
    return d, files


def rows(d: Path, name: str) -> list[dict[str, str]]:
    with (d / name).open() as fh:
        return list(csv.DictReader(fh))


def pick(rs: list[dict[str, str]], **match: str) -> list[dict[str, str]]:
    return [r for r in rs if all(r[k] == v for k, v in match.items())]


def test_files_and_columns(out: tuple[Path, list[Path]]) -> None:
    d, files = out
    expected = [
        "README.md",
        "numerics.json",
        "a_trajectories.csv",
        "b_comparators.csv",
        "c_max_v_vs_x0.csv",
        "c_initial_states.csv",
        "d_max_v_vs_tf.csv",
        "e_max_v_vs_N.csv",
        "f_summary.csv",
        "f_summary.md",
        "c_max_v_vs_x0.png",
        "d_max_v_vs_tf.png",
        "e_max_v_vs_N.png",
        "b_specified_time_mp_paper_g2.png",
    ]
    expected += [
        f"a_{p}_{g}_{k}"
        for p in ("tbg_robust", "tbg_continuous")
        for g in ("paper_g1", "paper_g2")
        for k in ("trajectory.png", "surfaces.png", "surfaces.csv")
    ]
    for name in expected:
        assert (d / name).is_file() and (d / name).stat().st_size > 0, name
        assert d / name in files
    for name in R.KEY_FIGURES:  # the docs copies exist and stay small
        f = d / "docs_figures" / name
        assert f.is_file() and f.stat().st_size < 250_000, name
    header = rows(d, "f_summary.csv")[0].keys()
    for col in (
        "policy",
        "scenario",
        "disturbance",
        "dt",
        "integrator",
        "comm_delay",
        "e_tf",
        "objective_err_tf",
        "settling_time",
        "max_abs_v",
        "int_v2",
        "total_variation",
        "consensus_at_tf",
        "objective",
    ):
        assert col in header, col
    f = rows(d, "f_summary.csv")
    # the paper's protocols with and without disturbance, the comparators without, on both graphs
    assert len(f) == 2 * (len(R.PAPER_PROTOCOLS) * 2 + len(R.COMPARATORS))
    assert {r["dt"] for r in f} == {"0.001"} and {r["integrator"] for r in f} == {"euler"}
    assert "| tbg_robust / paper_g1 [paper] |" in (d / "f_summary.md").read_text()


def test_specified_time_agreement_point_on_g2(out: tuple[Path, list[Path]]) -> None:
    """The paper's x* = [3.01, 1.32, 0.23] (Fig. fig_Specified_DiGraph): measured 6e-3 away at dt = 1e-3."""
    (r,) = pick(rows(out[0], "b_comparators.csv"), policy="specified_time_mp")
    mean = np.array([float(r[f"mean_x{j}_tf"]) for j in (1, 2, 3)])
    assert np.linalg.norm(mean - np.array(R.X_STAR)) < 2e-2
    assert float(r["dist_mean_to_x_star"]) == pytest.approx(np.linalg.norm(mean - np.array(R.X_STAR)))
    assert float(r["objective_err_tf"]) < 1e-4 and r["objective"] == "agreement"


def test_fixed_time_settling_moves_with_x0(out: tuple[Path, list[Path]]) -> None:
    """The paper: 5.1-5.8 s for ||x(0)|| = 1..10; here ~5.26 s at norm 1 and ~6 s at norm 10 (dt = 1e-3)."""
    c = pick(rows(out[0], "c_max_v_vs_x0.csv"), policy="fixed_time")
    settle = {float(r["x0_norm"]): float(r["settling_time"]) for r in c}
    assert 5.0 < settle[1.0] < settle[10.0] < 6.5
    # prescribed-time protocols do not move: prescribed_time_tvg settles just before t_f for both norms
    for r in pick(rows(out[0], "c_max_v_vs_x0.csv"), policy="prescribed_time_tvg"):
        assert 4.95 < float(r["settling_time"]) <= 5.0


def test_tbg_max_v_flat_in_n_and_below_comparators(out: tuple[Path, list[Path]]) -> None:
    e = rows(out[0], "e_max_v_vs_N.csv")
    tbg = {int(r["N"]): float(r["max_abs_v"]) for r in pick(e, policy="tbg_linear")}
    assert set(tbg) == {10, 50} and max(tbg.values()) / min(tbg.values()) < 1.5
    for N in (10, 50):
        others = [float(r["max_abs_v"]) for r in e if int(r["N"]) == N and r["policy"] != "tbg_linear"]
        assert tbg[N] < min(others)
    d = rows(out[0], "d_max_v_vs_tf.csv")
    for tf in ("4.0", "6.0"):
        v = {r["policy"]: float(r["max_abs_v"]) for r in pick(d, t_f=tf)}
        assert v["tbg_linear"] < v["prescribed_time_tvg"] < v["specified_time_mp"]


def test_tbg_inputs_start_at_zero_and_error_is_order_dt(out: tuple[Path, list[Path]]) -> None:
    """K_t(0) = 0 and xi(0) = 0 give v(0) = 0 exactly; the sampled linear protocol's ||e^f(t_f)|| is O(dt)."""
    f = rows(out[0], "f_summary.csv")
    for p in ("tbg_linear", "tbg_robust", "tbg_continuous"):
        for r in pick(f, policy=p):
            assert float(r["abs_v0"]) == 0.0
    for r in pick(f, policy="tbg_linear", disturbance="none"):
        assert 3e-3 < float(r["objective_err_tf"]) < 3e-2  # ~1e-2 at dt = 1e-3, ~1e-3 at the paper's 1e-4
    (tvg,) = pick(f, policy="prescribed_time_tvg", scenario="paper_g1")
    assert tvg["consensus_at_tf"] == "1.0" and float(tvg["objective_err_tf"]) < 1e-4
    a = pick(rows(out[0], "a_trajectories.csv"), policy="tbg_robust")
    for r in a:  # robust: s(0) = 0 exactly, then a chattering band of order k1 dt
        assert float(r["abs_s_0"]) == 0.0 and float(r["max_abs_s_t_ge_3"]) < 0.1


def test_robust_surface_matches_independent_formula() -> None:
    """s = K_fr xi_{1:2} + xi_3 with xi = e - H(t) e(0) recomputed through TBG.reference, K_fr = [1, 2]."""
    import ptc_env
    from baselines.harness.compare import run_policy
    from baselines.harness.figures import sliding_surfaces
    from baselines.registry import make_policy
    from ptc_env.tbg import TBG

    traj = run_policy("tbg_robust", scenario="paper_g2", dt=1e-3, horizon=1.0)
    s = sliding_surfaces(traj, make_policy("tbg_robust", ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)))
    xi = traj.e - TBG(3, 5.0).reference(traj.t, traj.e[0])
    np.testing.assert_allclose(s, xi[..., 0] + 2 * xi[..., 1] + xi[..., 2], atol=1e-12)
    assert math.isclose(float(np.abs(s[0]).max()), 0.0, abs_tol=1e-15)


def test_cli_subcommand_registered() -> None:
    from baselines import cli

    args = cli.build_parser().parse_args(["reproduce", "--out", "x", "--quick", "--only", "b", "f"])
    assert args.func is cli.cmd_reproduce and args.quick and args.only == ["b", "f"] and args.out == "x"
    with pytest.raises(SystemExit) as exc:
        cli.main(["reproduce", "--help"])
    assert exc.value.code == 0


def test_batched_sweep_rows_equal_single_runs_for_any_workers(tmp_path: Path) -> None:
    """(c) runs its fixed initial states as one rollouts batch per policy, on worker processes: every row
    equals the row of the run simulated alone, in this process."""
    from baselines.harness.compare import run_policy
    from baselines.harness.reproduction_runs import Runner, run_metrics
    from ptc_env.config import make_config

    num = R.Numerics(dt_sweep=1e-2, x0_norms=(1.0, 10.0), quick=True)
    got = {}
    for workers in (1, 2):
        R.reproduce(tmp_path / str(workers), numerics=num, only=["c"], progress=False, workers=workers)
        got[workers] = [
            {k: v for k, v in r.items() if k != "wall_s"} for r in rows(tmp_path / str(workers), "c_max_v_vs_x0.csv")
        ]
    assert got[1] == got[2] and len(got[1]) == len(R.SWEEP_C) * 2
    runs = R.plan_c(num)
    runner = Runner(len(runs), progress=False, workers=1)
    runner.prefetch(runs)
    assert len({r.group_key() for r in runs}) < len(R.SWEEP_C)  # policies share batches
    for run in (runs[0], runs[-1]):
        alone = run_metrics(
            run_policy(run.policy, seed=run.seed, gains=run.gains or None, **run.config()),
            run,
            make_config(**run.config()).graph.adjacency,
        )
        batched = {k: v for k, v in runner.get(run)[0].items() if k != "wall_s"}
        assert batched == {**alone, **run.tags}
