"""compare(): the same rows and files on one process and on two; run_episodes() equals run_policy()."""

from __future__ import annotations

import math

import numpy as np

from baselines.harness.compare import compare, parallel_map, run_episodes, run_policy

COARSE = dict(dt=1e-2, integrator="euler", comm_delay=1)


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(a.values(), b.values())
    )


def test_compare_rows_do_not_depend_on_the_workers(tmp_path):
    names = ["tbg_robust", "specified_time_mp", "tbg_linear"]  # three policies: batches of 2 and 1
    kw = dict(scenario="paper_g2", disturbances=("none", "paper"), progress=False, **COARSE)
    one = compare(names, out=tmp_path / "one", workers=1, **kw)
    two = compare(names, out=tmp_path / "two", workers=2, keep_trajectories=True, **kw)
    assert list(one.rows) == list(two.rows) == [f"{p} [{d}]" for d in ("none", "paper") for p in names]
    for key in one.rows:
        assert _same(one.rows[key], two.rows[key]), key
    assert [f.relative_to(tmp_path / "one") for f in one.files] == [f.relative_to(tmp_path / "two") for f in two.files]
    assert (tmp_path / "one" / "summary.csv").read_text() == (tmp_path / "two" / "summary.csv").read_text()
    assert not one.trajectories and set(two.trajectories) == set(two.rows)
    assert two.trajectories["tbg_robust [none]"].v.shape[0] == 600
    assert not (tmp_path / "one" / "trajectories").exists()  # opt-in
    # the policies share a simulator; each run still equals its own single run
    for d in ("none", "paper"):
        for p in names:
            single = run_policy(p, seed=0, scenario="paper_g2", disturbance=d, **COARSE)
            for name in ("x", "e", "v", "rewards"):
                assert np.array_equal(getattr(two.trajectories[f"{p} [{d}]"], name), getattr(single, name)), (p, d)


def test_run_episodes_equals_run_policy_per_seed_and_initial_state():
    x0 = np.linspace(-1.0, 1.0, 24).reshape(8, 3)
    cfg = dict(scenario="paper_g1", horizon=1.0, disturbance="paper", **COARSE)
    trajs = run_episodes("tbg_robust", [0, 1, 1], initial_states=[None, None, x0], **cfg)
    singles = [
        run_policy("tbg_robust", seed=0, **cfg),
        run_policy("tbg_robust", seed=1, **cfg),
        run_policy("tbg_robust", seed=1, **{**cfg, "initial_state": x0}),
    ]
    for a, b in zip(trajs, singles, strict=True):
        for name in ("t", "x", "e", "v", "rho", "rewards"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(trajs[2].x[0], x0)


def test_parallel_map_returns_every_index_once():
    for workers in (1, 2):
        got = dict(parallel_map(abs, [-3, 1, -2], workers))
        assert got == {0: 3, 1: 1, 2: 2}


# ----------------------------------------------------------------------------------------- what is written


def test_compare_writes_one_overlay_per_disturbance_each_protocol_on_its_own_objective(tmp_path):
    from baselines.harness.compare import overlay_figure
    from baselines.harness.figures import reference_norm
    from ptc_env import make_config, metrics

    names = ["tbg_linear", "specified_time_mp", "fixed_time"]
    res = compare(names, scenario="paper_g2", out=tmp_path, workers=1, progress=False, keep_trajectories=True, **COARSE)
    pngs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert pngs == ["overlay__none.png", "overlay__paper.png"]  # per-run figures are opt-in
    assert {tmp_path / "figures" / p for p in pngs} <= set(res.files)
    adjacency = make_config("paper_g2").graph.adjacency
    for d in ("none", "paper"):
        fig = overlay_figure(res, d)
        assert len(fig.axes) == 2
        ax_e, ax_v = fig.axes
        assert ax_e.get_yscale() == "log"
        by_gid = {ln.get_gid(): ln for ln in ax_e.get_lines()}
        assert sorted(by_gid) == sorted([f"error:{p}" for p in names] + ["tbg_reference", "tolerance", "t_f"])
        assert sorted(ln.get_gid() for ln in ax_v.get_lines()) == sorted([f"max_v:{p}" for p in names] + ["t_f"])
        # tolerance and t_f: where they should be, the tolerance labelled in the legend
        assert np.allclose(by_gid["tolerance"].get_ydata(), 1e-4)
        assert by_gid["tolerance"].get_label() == "tolerance 1e-4"
        assert "tolerance 1e-4" in [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        assert np.allclose(by_gid["t_f"].get_xdata(), 5.0)
        # every run on its own objective: the leaderless one on its disagreement, the others on e^f
        for p in names:
            traj = res.trajectories[f"{p} [{d}]"]
            line = by_gid[f"error:{p}"]
            assert np.array_equal(line.get_xdata(), traj.t)
            leader = metrics.overall_error_norm(traj)
            agreement = metrics.overall_error_norm(metrics.as_agreement(traj, adjacency))
            want, other = (agreement, leader) if p == "specified_time_mp" else (leader, agreement)
            assert np.array_equal(line.get_ydata(), want), p
            assert not np.allclose(line.get_ydata(), other), p
            assert ("agreement" in line.get_label()) == (p == "specified_time_mp")
            # and so is its row: every error metric on the same objective
            judged = metrics.as_agreement(traj, adjacency) if p == "specified_time_mp" else traj
            assert res.rows[f"{p} [{d}]"]["hold_error"] == metrics.hold_error(judged)
            assert res.rows[f"{p} [{d}]"]["e0"] == want[0]
            v_line = next(ln for ln in ax_v.get_lines() if ln.get_gid() == f"max_v:{p}")
            assert np.array_equal(v_line.get_ydata()[:-1], np.abs(traj.v).max(axis=1))
        # the TBG reference: ||H(t) e^f(0)||, dashed, over every run's curve
        ref = by_gid["tbg_reference"]
        traj = res.trajectories[f"tbg_linear [{d}]"]
        want = reference_norm(ref.get_xdata(), traj.e[0], traj.t_f)
        shown = np.isfinite(ref.get_ydata())
        assert shown.sum() > 100 and np.allclose(ref.get_ydata()[shown], want[shown])
        assert ref.get_linestyle() != "-"
        assert ref.get_zorder() > max(by_gid[f"error:{p}"].get_zorder() for p in names)


def test_compare_summary_has_a_caption_and_yes_no_verdicts(tmp_path):
    res = compare(["tbg_linear", "specified_time_mp"], out=tmp_path, workers=1, progress=False, tol=1e-1, **COARSE)
    text = (tmp_path / "summary.md").read_text()
    caption, table = text.split("\n| policy [disturbance] |")
    for needle in ("dt = 0.01 s", "t_f = 5 s", "tolerance 0.1", "forward Euler", "`[paper]`", "`[none]`", "seconds"):
        assert needle in caption, needle
    for column in ("objective", "e_tf", "settling_time", "max_abs_v", "int_v2", "total_variation", "consensus_at_tf"):
        assert f"`{column}`" in caption, column
    header = ("| policy [disturbance] |" + table).splitlines()[0].split("|")[1:-1]
    rows = [ln.split("|")[1:-1] for ln in table.splitlines()[2:] if ln.startswith("|")]
    assert len(rows) == 4
    for name in ("consensus_at_tf", "diverged", "success_1e-2", "success_1e-4"):
        k = [h.strip() for h in header].index(name)
        cells = {r[k].strip() for r in rows}
        assert cells <= {"yes", "no"}, cells
    k = [h.strip() for h in header].index("consensus_at_tf")
    assert {r[k].strip() for r in rows} == {"yes", "no"}  # at tol 0.1 some runs reach consensus, some do not
    assert res.markdown() == text
    # the machine-readable files keep the numbers
    assert all(r["consensus_at_tf"] in (0.0, 1.0) for r in res.rows.values())


def test_yes_no_changes_only_the_verdicts():
    from baselines.harness.compare import yes_no

    rows = {
        "a": {"e_tf": 1.0, "consensus_at_tf": 1.0, "diverged": 0.0, "success_1e-2": 0.0, "T_s_1e-2": 1.0},
        "b": {"consensus_at_tf": float("nan")},
    }
    out = yes_no(rows)
    assert out["a"] == {"e_tf": 1.0, "consensus_at_tf": "yes", "diverged": "no", "success_1e-2": "no", "T_s_1e-2": 1.0}
    assert math.isnan(out["b"]["consensus_at_tf"])
    assert rows["a"]["consensus_at_tf"] == 1.0  # a copy


def test_per_run_figures_are_opt_in(tmp_path):
    compare(
        ["tbg_linear"], disturbances=("none",), out=tmp_path, workers=1, progress=False, per_run_figures=True, **COARSE
    )
    assert sorted(p.name for p in (tmp_path / "figures").glob("*.png")) == ["overlay__none.png", "tbg_linear__none.png"]


def test_envelope_indices_keep_the_extremes_of_every_bucket():
    from baselines.harness.figures import envelope_indices

    rng = np.random.default_rng(0)
    y = np.abs(rng.standard_normal(60001)) * np.exp(-np.linspace(0, 20, 60001))
    y[12345] = 50.0  # a spike
    y[40000] = 1e-30  # a dip (a log axis shows it)
    y[50000] = np.nan
    idx = envelope_indices(y, 4000)
    assert idx.size <= 4002 and np.all(np.diff(idx) > 0)
    assert idx[0] == 0 and idx[-1] == y.size - 1
    assert {12345, 40000, 50000} <= set(idx.tolist())
    assert np.array_equal(envelope_indices(y[:100], 4000), np.arange(100))


def test_reproduce_summary_caption_reads_its_numerics_from_the_runs():
    from baselines.harness.reproduce import Numerics, _f_caption

    rows = [
        {"t_f": 4.0, "tol": 1e-3, "disturbance": "none"},
        {"t_f": 4.0, "tol": 1e-3, "disturbance": "paper"},
    ]
    text = _f_caption(Numerics(dt_paper=2e-4), rows)
    for needle in ("dt = 0.0002 s", "t_f = 4 s", "tolerance 1e-3", "forward Euler", "`[paper]`", "`[none]`"):
        assert needle in text, needle
    for column in ("objective_err_tf", "settling_time", "max_abs_v", "abs_v0", "consensus_at_tf", "`dt`"):
        assert column in text, column


def test_compare_writes_the_trajectories_when_asked(tmp_path):
    from ptc_env.trajectory import Trajectory

    res = compare(
        ["tbg_linear", "fixed_time"], disturbances=("paper",), out=tmp_path, workers=1, progress=False,
        keep_trajectories=True, save_trajectories=True, figures=False, **COARSE,
    )  # fmt: skip
    npz = sorted(f.name for f in (tmp_path / "trajectories").iterdir())
    assert npz == ["fixed_time__paper.npz", "tbg_linear__paper.npz"]
    assert {tmp_path / "trajectories" / f for f in npz} <= set(res.files)
    back = Trajectory.load_npz(tmp_path / "trajectories" / "tbg_linear__paper.npz")
    kept = res.trajectories["tbg_linear [paper]"]
    for name in ("t", "x", "x_leader", "e", "v", "rho", "rewards", "u"):
        np.testing.assert_array_equal(getattr(back, name), getattr(kept, name), err_msg=name)
