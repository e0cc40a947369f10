"""What a reader of the harness's output trips on: series that share a look, Markdown tables that break,
figures that say nothing where a value is inf, and shipped files that the code would not write again."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from baselines.harness.benchmark import (  # noqa: E402
    BenchmarkResult,
    distinct_labels,
    learning_figure,
    load_result,
    replot,
    run_benchmark,
    task_figure,
)
from baselines.harness.compare import compare, overlay_figure  # noqa: E402
from baselines.harness.evaluate import evaluate, overlay_figures  # noqa: E402
from baselines.harness.figures import PALETTE, series_styles  # noqa: E402
from baselines.registry import POLICIES  # noqa: E402
from ptc_env import metrics  # noqa: E402
from ptc_env.tasks import TASKS, get_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HEADLINE = ROOT / "benchmarks" / "results" / "headline"
COARSE = dict(dt=1e-2, integrator="euler", comm_delay=1)
FAST = dict(dt=0.1, t_f=1.0, horizon=1.2, integrator="exact", action_bound=10.0)
NOMINAL = "consensus_nominal_v0"


def _looks(lines) -> list[tuple]:
    return [(ln.get_color(), ln.get_marker(), ln.get_linestyle()) for ln in lines]


def _assert_legend_below_the_axes(fig) -> None:
    """One figure legend, drawn under every axes (it covers no curve), in several columns."""
    assert all(ax.get_legend() is None for ax in fig.axes)
    fig.canvas.draw()
    (legend,) = fig.legends
    box = legend.get_window_extent()
    assert box.y1 <= min(ax.get_window_extent().y0 for ax in fig.axes)
    assert box.height < 7 * legend.get_texts()[0].get_window_extent().height * 1.5  # rows, not a long column


def _unescaped_pipes(line: str) -> int:
    return len(re.findall(r"(?<!\\)\|", line))


def _tables(text: str) -> list[list[str]]:
    """The Markdown tables of ``text``: runs of consecutive lines that start with ``|``."""
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append(current)
            current = []
    return tables


def _assert_valid_tables(text: str, where: str) -> int:
    tables = _tables(text)
    for table in tables:
        counts = {_unescaped_pipes(line) for line in table}
        assert len(counts) == 1, f"{where}: rows with {sorted(counts)} cell separators:\n" + "\n".join(table)
        assert len(table) >= 2 and set(table[1]) <= set("|-:"), f"{where}: no alignment row"
    return len(tables)


@pytest.fixture(scope="module")
def every_protocol(tmp_path_factory):
    """compare() of every registered protocol: the overlay that once drew 11 protocols in 10 colours."""
    out = tmp_path_factory.mktemp("compare")
    return compare(None, scenario="paper_g2", disturbances=["none"], out=out, workers=1, progress=False, **COARSE)


@pytest.fixture(scope="module")
def every_evaluated(tmp_path_factory):
    """evaluate() of every registered policy (every protocol, zero, random) on one short episode."""
    names = [*POLICIES]
    out = tmp_path_factory.mktemp("evaluate")
    return evaluate(names, scenario="ring:n_followers=4,order=2", episodes=1, progress=False, out=out, **FAST)


# ------------------------------------------------------------------------------------------------ styles


@pytest.mark.parametrize("n", [13, 20, 21, 180])
def test_series_styles_tell_every_label_apart(n):
    labels = [f"policy_{k}" for k in range(n)]
    styles = series_styles(labels + labels[:3])  # a label given twice keeps its style and takes no other's
    assert list(styles) == labels
    looks = [(s.color, s.marker, s.linestyle) for s in styles.values()]
    assert len(set(looks)) == n
    assert len({(s.color, s.marker) for s in styles.values()}) == n  # apart even where a figure sets the dash
    assert len({s.color for s in list(styles.values())[: len(PALETTE)]}) == min(n, len(PALETTE))
    kinds = [k % 2 for k in range(n)]
    dashed = series_styles(labels, kinds=kinds)
    assert [s.linestyle for s in dashed.values()] == ["-" if k == 0 else "--" for k in kinds]
    assert len({(s.color, s.marker) for s in dashed.values()}) == n
    with pytest.raises(ValueError, match="kinds"):
        series_styles(labels, kinds=kinds[:-1])


def test_the_compare_overlay_gives_every_protocol_its_own_colour(every_protocol):
    fig = overlay_figure(every_protocol, "none")
    ax_e, ax_v = fig.axes
    errors = [ln for ln in ax_e.get_lines() if ln.get_gid().startswith("error:")]
    inputs = {ln.get_gid().split(":", 1)[1]: ln for ln in ax_v.get_lines() if ln.get_gid().startswith("max_v:")}
    names = [n for n, cls in POLICIES.items() if not cls.specialized and not cls.reference]
    assert len(errors) == len(names) >= 11
    assert len({ln.get_color() for ln in errors}) == len(names)
    for ln in errors:  # a protocol looks the same in both panels
        assert _looks([ln]) == _looks([inputs[ln.get_gid().split(":", 1)[1]]])
    (legend,) = fig.legends
    assert len(legend.get_texts()) == len(names) + 2  # the protocols, the TBG reference, the tolerance
    _assert_legend_below_the_axes(fig)


def test_evaluate_overlays_of_every_policy_share_no_colour(every_evaluated):
    (fig,) = overlay_figures(every_evaluated).values()
    errors = [ln for ln in fig.axes[0].get_lines() if ln.get_gid().startswith("error:")]
    assert len(errors) == len(POLICIES) and len({ln.get_color() for ln in errors}) == len(errors)
    assert len(set(_looks(errors))) == len(errors)


def test_the_headline_figure_draws_each_policy_alike_in_both_panels():
    result = load_result(HEADLINE / "consensus_delayed_v0")
    assert len(result.rows) >= 13
    fig = task_figure(result)
    ax1, ax2 = fig.axes
    curves = {ln.get_gid().split(":", 1)[1]: ln for ln in ax1.get_lines() if (ln.get_gid() or "").startswith("curve:")}
    points = {  # the errorbars' points, not their caps
        ln.get_gid().split(":", 1)[1]: ln
        for ln in ax2.get_lines()
        if (ln.get_gid() or "").startswith("point:") and ln.get_marker() not in ("_", "|")
    }
    policies = [r["policy"] for r in result.rows]
    assert sorted(curves) == sorted(points) == sorted(policies)
    assert len({curves[p].get_color() for p in policies}) == len(policies)
    for r in result.rows:
        c, p = curves[r["policy"]], points[r["policy"]]
        assert (c.get_color(), c.get_marker()) == (p.get_color(), p.get_marker())
        assert c.get_linestyle() == ("-" if r["kind"] == "learned" else "--")
        np.testing.assert_array_equal(c.get_ydata(), np.maximum(result.curves[r["policy"]], 1e-17))
    assert [t.get_text() for t in fig.legends[0].get_texts()] == policies
    _assert_legend_below_the_axes(fig)


# ------------------------------------------------------------------------------------------ learning curves


def _fake_run(folder: Path, t_s: list[float]) -> Path:
    """A run folder as the benchmark finds it (config.yaml, model.zip) with an evaluations.csv."""
    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text("env:\n  resolved:\n    t_f: 5.0\n    horizon: 6.0\n")
    (folder / "model.zip").write_bytes(b"")
    rows = ["timesteps,wall_s,mean_return,std_return,success_1e-2,median_T_s_1e-2"]
    rows += [f"{1000 * k},1.0,{-10.0 + k},0.5,{0.25 * k},{x!r}" for k, x in enumerate(t_s)]
    (folder / "evaluations.csv").write_text("\n".join(rows) + "\n")
    return folder


def _text_gids(ax) -> list[str]:
    return [t.get_gid() for t in ax.texts]


def test_learning_curves_show_return_success_and_settling_and_say_never_settled(tmp_path):
    never = tmp_path / "never"
    _fake_run(never / "seed0", [float("inf")] * 4)
    _fake_run(never / "seed1", [float("inf")] * 4)
    fig = learning_figure(never, eps=1e-2, label="never")
    ax_r, ax_s, ax_t = fig.axes
    assert "return" in ax_r.get_ylabel() and "success" in ax_s.get_ylabel() and "T$_s$" in ax_t.get_ylabel()
    np.testing.assert_array_equal(ax_r.get_lines()[0].get_ydata(), [-10.0, -9.0, -8.0, -7.0])
    np.testing.assert_array_equal(ax_s.get_lines()[1].get_ydata(), [0.0, 0.25, 0.5, 0.75])
    assert "never_settled_text" in _text_gids(ax_t)  # words, not an empty axis
    tops = [ln for ln in ax_t.get_lines() if ln.get_gid() == "never_settled"]
    assert len(tops) == 2 and all(np.all(ln.get_ydata() == 1.0) for ln in tops)  # on the top edge, per run
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["seed0", "seed1"]

    some = tmp_path / "some"
    _fake_run(some / "seed0", [float("inf"), 5.5, 4.9, 4.9])
    ax_t = learning_figure(some, eps=1e-2).axes[2]
    assert "never_settled_text" not in _text_gids(ax_t)
    drawn = ax_t.get_lines()[0].get_ydata()
    assert np.isnan(drawn[0]) and list(drawn[1:]) == [5.5, 4.9, 4.9]
    assert ax_t.get_ylim()[0] == 0.0 and ax_t.get_ylim()[1] >= 6.0  # the scale is 0 to the horizon


# ----------------------------------------------------------------------------------------------- labels


def test_run_folders_named_alike_are_labelled_by_their_paths(tmp_path):
    a, b = tmp_path / "method" / "a" / "seed0", tmp_path / "method" / "b" / "seed0"
    a.mkdir(parents=True), b.mkdir(parents=True)
    (a / "model.zip").write_bytes(b""), (b / "model.zip").write_bytes(b"")
    assert distinct_labels(["seed0", "seed0", "tbg_linear"], [str(a), str(b), "tbg_linear"]) == [
        "a/seed0",
        "b/seed0",
        "tbg_linear",
    ]
    assert distinct_labels(["model", "model"], [str(a / "model.zip"), str(b / "model.zip")]) == ["a/seed0", "b/seed0"]
    assert distinct_labels(["seed0", "seed0"], [str(a), str(a)]) == ["seed0", "seed0 #2"]
    assert distinct_labels(["tbg_linear", "tbg_linear"], ["tbg_linear"] * 2) == ["tbg_linear", "tbg_linear #2"]
    assert distinct_labels(["x", "y"], ["x", "y"]) == ["x", "y"]


# ------------------------------------------------------------------------------------------------ tables


def test_markdown_table_escapes_every_cell_once_and_refuses_a_ragged_row():
    text = metrics.markdown_table(["a|b", "c"], [["1|2", "3"]], left=1)
    assert text.splitlines() == ["| a\\|b | c |", "|---|---:|", "| 1\\|2 | 3 |"]
    with pytest.raises(ValueError, match="a row has 1 of the header's 2 cells"):
        metrics.markdown_table(["a", "b"], [["1"]])
    table = metrics.format_table({"p|q": {"max|v|": 1.0, "note": "x|y"}}, index_name="policy")
    assert _assert_valid_tables(table, "format_table") == 1 and "max\\|v\\|" in table and "x\\|y" in table


def test_every_markdown_table_the_harness_writes_is_valid(every_protocol, every_evaluated, tmp_path):
    from baselines.harness.reproduce import Numerics, _readme

    assert _assert_valid_tables(every_protocol.markdown(), "compare") == 1
    table = every_evaluated.markdown()
    assert _assert_valid_tables(table, "evaluate") == 1 and "max\\|v\\|" in table
    info = {"runs": 1, "wall_s": 1.0, "cpus": 1, "loadavg_start": None}
    assert _assert_valid_tables(_readme(Numerics(), info), "reproduce README") == 1
    bench = load_result(HEADLINE / NOMINAL).markdown()
    assert _assert_valid_tables(bench, "benchmark") == 1 and "IQM max\\|v\\|" in bench.splitlines()[0]
    n = sum(_assert_valid_tables(p.read_text(), str(p)) for p in HEADLINE.glob("*/summary.md"))
    assert n == len(list(HEADLINE.glob("*/summary.md"))) >= 11
    assert _assert_valid_tables((HEADLINE / "headline.md").read_text(), "headline.md") == n


# ----------------------------------------------------------------------------------- files, round trip


def test_the_shipped_headline_is_what_the_code_writes_from_its_files(tmp_path):
    """Every shipped task folder rebuilt (load_result) and written again gives its files byte for byte, and
    headline.md is its tables in the registry's order: the tables and the figure's curves are current."""
    folders = sorted(p for p in HEADLINE.iterdir() if (p / "summary.json").is_file())
    assert len(folders) >= 11
    for folder in folders:
        load_result(folder).write(tmp_path / folder.name, figures=False)
        for name in ("summary.md", "summary.csv", "summary.json", "episodes.csv", "curves.csv"):
            assert (tmp_path / folder.name / name).read_bytes() == (folder / name).read_bytes(), (folder.name, name)
    assert all(f.name in TASKS for f in folders)
    from baselines.harness.headline import write_headline

    assert write_headline(tmp_path).read_text() == (HEADLINE / "headline.md").read_text()


def test_every_shipped_learned_row_has_its_verdict_against_a_scripted_row_chosen_on_validation():
    import json

    from baselines.harness.verdicts import strongest_scripted

    folders = sorted(p for p in HEADLINE.iterdir() if (p / "summary.json").is_file())
    learned = 0
    for folder in folders:
        data = json.loads((folder / "summary.json").read_text())
        validation = load_result(folder).validation
        assert {v["first_seed"] for v in validation} == {500_000} and {v["episodes"] for v in validation} == {100}
        scripted = [r["policy"] for r in data["rows"] if r["kind"] == "scripted"]
        assert [v["policy"] for v in validation] == scripted, folder.name
        chosen = strongest_scripted(validation, "1e-2")["policy"]
        for r in (r for r in data["rows"] if r["kind"] == "learned"):
            learned += 1
            assert r["verdict"] in ("wins", "ties", "loses") and r["vs"] == chosen, (folder.name, r["policy"])
            assert r["d_e_tf_low"] <= r["d_e_tf"] <= r["d_e_tf_high"] and 0.0 <= r["p_improve"] <= 1.0
    assert learned >= 40  # four learned methods on each of the eleven tasks


def test_a_benchmark_is_rebuilt_from_its_files_and_replotted_without_evaluating(tmp_path, monkeypatch):
    task = dataclasses.replace(get_task(NOMINAL), episodes=4)
    first = run_benchmark(task, ["tbg_sampled", "zero", "specified_time_mp"], out=tmp_path / "a", progress=False,
                          n_resamples=50)  # fmt: skip
    again = load_result(tmp_path / "a")
    assert again.task == task and again.rows == first.rows and again.episodes == first.episodes
    assert sorted(again.curves) == sorted(first.curves)
    for p, c in first.curves.items():
        np.testing.assert_array_equal(again.curves[p], c)
    again.write(tmp_path / "b", figures=False)
    for name in ("summary.md", "summary.csv", "summary.json", "episodes.csv", "curves.csv"):
        assert (tmp_path / "b" / name).read_bytes() == (tmp_path / "a" / name).read_bytes(), name

    import baselines.harness.benchmark as bm

    def no_episodes(*args, **kwargs):
        raise AssertionError("replot evaluated a policy although curves.csv has its curve")

    monkeypatch.setattr(bm, "_run_episodes", no_episodes)
    files = replot(tmp_path / "a", progress=False).files
    assert tmp_path / "a" / "figures" / f"{NOMINAL}.png" in files
    monkeypatch.undo()

    # a folder without curves.csv: each row's first run again, checked against episodes.csv
    curves = (tmp_path / "a" / "curves.csv").read_bytes()
    (tmp_path / "a" / "curves.csv").unlink()
    replot(tmp_path / "a", progress=False)
    assert (tmp_path / "a" / "curves.csv").read_bytes() == curves
    # ... refused where they are other episodes, and said where the policy's errors are not the table's
    (tmp_path / "a" / "curves.csv").unlink()
    text = (tmp_path / "a" / "episodes.csv").read_text()
    (tmp_path / "a" / "episodes.csv").write_text(_scaled(text, "zero", "e0", 1, 1.5))
    with pytest.raises(ValueError, match="zero: episode 0 run again starts at e0"):
        replot(tmp_path / "a", progress=False)
    (tmp_path / "a" / "episodes.csv").write_text(_scaled(text, "zero", "e_tf", 4, 1.5))
    with pytest.warns(UserWarning, match=r"zero: run again, the median e_tf is .* \(33.3% apart\)"):
        replot(tmp_path / "a", progress=False)


def _scaled(csv_text: str, policy: str, key: str, episodes: int, factor: float) -> str:
    """episodes.csv with ``key`` of the first ``episodes`` rows of ``policy`` multiplied by ``factor``."""
    lines = csv_text.splitlines()
    col = lines[0].split(",").index(key)
    done = 0
    for i, line in enumerate(lines[1:], start=1):
        cells = line.split(",")
        if cells[0] == policy and done < episodes:
            cells[col] = repr(float(cells[col]) * factor)
            lines[i], done = ",".join(cells), done + 1
    return "\n".join(lines) + "\n"


def test_two_learned_rows_from_runs_named_alike_get_two_learning_figures(tmp_path):
    a = _fake_run(tmp_path / "method" / "a" / "seed0", [5.0, 4.9])
    b = _fake_run(tmp_path / "method" / "b" / "seed0", [float("inf")] * 2)
    labels = distinct_labels(["seed0", "seed0"], [str(a), str(b)])
    ci = (1.0, 1.0, 1.0)
    rows = [
        {"policy": label, "kind": "learned", "spec": str(run), "runs_paths": [str(run)], "e_tf": ci, "int_v2": ci}
        for label, run in zip(labels, (a, b), strict=True)
    ]
    result = BenchmarkResult(task=get_task(NOMINAL), rows=rows)
    names = sorted(f.name for f in result.write_figures(tmp_path / "out"))
    assert names == [f"{NOMINAL}.png", "learning_a_seed0.png", "learning_b_seed0.png"]
