"""Sweeps: plain configurations, one row per episode plus an aggregate, the same rows on every executor."""

from __future__ import annotations

import json
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import ptc_env
from baselines.harness import sweep as sw
from baselines.harness.scoring import objective_error
from baselines.registry import fields_for, make_policy
from ptc_env import metrics

# Coarse and short: ring (uniform initial states, so seeds differ), 6 followers, 60 control steps.
BASE = {
    "scenario": "ring",
    "env": {"dt": 0.05, "n_followers": 6, "t_f": 2.5},
    "policy": "tbg_linear",
    "seeds": {"start": 0, "count": 3},
    "tol": 1e-2,
}


def _same(a: list[dict], b: list[dict]) -> None:
    """Rows equal key for key, floats exactly (nan equal to nan)."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert list(ra) == list(rb)
        for k in ra:
            va, vb = ra[k], rb[k]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), k
            else:
                assert va == vb and type(va) is type(vb), (k, va, vb)


def test_run_config_rows_are_the_episodes_metrics():
    rows = sw.run_config({**BASE, "tags": {"note": "x"}})
    assert [r["episode"] for r in rows] == [0, 1, 2, "all"]
    assert [r.get("seed") for r in rows[:3]] == [0, 1, 2]
    env = ptc_env.parallel_env(scenario="ring", observation_fields=fields_for(["tbg_linear"]), **BASE["env"])
    for k in range(3):
        traj = ptc_env.rollout(env, make_policy("tbg_linear", env), seed=k)
        expected = metrics.summarize(traj, tol=1e-2)
        assert {m: rows[k][m] for m in metrics.SUMMARY_KEYS} == expected
        assert rows[k]["scenario"] == "ring" and rows[k]["policy"] == "tbg_linear" and rows[k]["note"] == "x"
        assert rows[k]["objective"] == "leader" and rows[k]["tol"] == 1e-2
    assert rows[0]["e_tf"] != rows[1]["e_tf"]  # the seeds give different episodes
    assert len({r["config_id"] for r in rows}) == 1


def test_aggregate_row():
    rows = sw.run_config({**BASE, "seeds": [0, 1, 2, 3, 4]})
    eps, agg = rows[:-1], rows[-1]
    assert agg["episode"] == "all" and agg["n_episodes"] == 5 and "seed" not in agg
    x = np.array([r["e_tf"] for r in eps])
    assert agg["e_tf.mean"] == pytest.approx(x.mean())
    assert agg["e_tf.median"] == pytest.approx(np.median(x))
    assert agg["e_tf.min"] == x.min() and agg["e_tf.max"] == x.max()
    mid = np.sort(x)[1:4]  # trim_mean(x, 0.25) of 5 values drops int(1.25) = 1 at each end
    assert agg["e_tf.iqm"] == pytest.approx(mid.mean())
    assert agg["success_rate"] == np.mean([r["consensus_at_tf"] for r in eps])
    assert agg["divergence_rate"] == np.mean([r["diverged"] for r in eps])
    for m in sw.AGGREGATE_METRICS:
        assert {f"{m}.{s}" for s in ("mean", "median", "iqm", "min", "max")} <= set(agg)


def test_leaderless_policy_is_judged_on_its_disagreement():
    cfg = {**BASE, "policy": "specified_time_mp", "seeds": [0]}
    with pytest.warns(UserWarning):
        row = sw.run_config(cfg)[0]
    env = ptc_env.parallel_env(scenario="ring", observation_fields=fields_for(["specified_time_mp"]), **BASE["env"])
    with pytest.warns(UserWarning):
        traj = ptc_env.rollout(env, make_policy("specified_time_mp", env), seed=0)
    own = metrics.summarize(objective_error(traj, "specified_time_mp", env.config.graph.adjacency), tol=1e-2)
    assert row["objective"] == "agreement" and row["e_tf"] == own["e_tf"]


def test_json_round_trip_gives_the_same_rows():
    cfg = {**BASE, "gains": {}, "tags": {"k": 1.5, "name": "a"}}
    again = json.loads(json.dumps(cfg))
    _same(sw.run_config(cfg), sw.run_config(again))
    assert sw.config_id(cfg) == sw.config_id(again)


def test_grid_expansion():
    cfgs = sw.grid(BASE, {"env.t_f": [2.0, 2.5], "gains.pole": [1.0, 2.0, 3.0]}, policy=["linear_consensus"])
    assert len(cfgs) == 6
    assert [(c["env"]["t_f"], c["gains"]["pole"]) for c in cfgs] == [
        (t, g) for t in (2.0, 2.5) for g in (1.0, 2.0, 3.0)
    ]
    assert all(c["policy"] == "linear_consensus" for c in cfgs)
    assert cfgs[0]["tags"] == {"env.t_f": 2.0, "gains.pole": 1.0}  # the policy is a column already
    rows = sw.run_config(cfgs[-1])
    assert rows[0]["env.t_f"] == 2.5 and rows[0]["gains.pole"] == 3.0
    assert cfgs[0]["env"]["dt"] == 0.05 and cfgs[0]["env"]["n_followers"] == 6  # the base is kept
    assert "gains" not in BASE and BASE["env"]["t_f"] == 2.5  # and not modified
    seeds = sw.grid(BASE, seeds=[[0], {"start": 3, "count": 2}])
    assert seeds[1]["tags"]["seeds"] == json.dumps({"count": 2, "start": 3}, sort_keys=True)
    assert sw.expand is sw.grid
    with pytest.raises(ValueError, match="axis 'envv.t_f': unknown config key 'envv'"):
        sw.grid(BASE, {"envv.t_f": [1]})
    with pytest.raises(ValueError, match="axis 'policy': needs a non-empty list"):
        sw.grid(BASE, policy=[])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"polcy": "x"}, r"config: unknown key\(s\) \['polcy'\]"),
        ({"policy": "nope"}, "policy: unknown policy 'nope'"),
        ({"scenario": "moon"}, "scenario: unknown scenario 'moon'"),
        ({"env": {"dtt": 0.1}}, "env.dtt: not an EnvConfig field"),
        ({"env": {"render_mode": "human"}}, "env.render_mode: not an EnvConfig field"),
        ({"env": {"dt": 0.05, "disturbance": object()}}, "config.env.disturbance: must be a plain value"),
        ({"seeds": []}, "seeds: must not be empty"),
        ({"seeds": [0, -1]}, "seeds: must be integers >= 0"),
        ({"seeds": {"start": 0}}, "seeds.count: must be an integer >= 1"),
        ({"seeds": {"begin": 0, "count": 2}}, r"seeds: unknown key\(s\) \['begin'\]"),
        ({"tol": 0}, "tol: must be a finite number > 0"),
        ({"max_steps": 0}, "max_steps: must be None or an integer >= 1"),
        ({"tags": {"seed": 1}}, "tags.seed: clashes with a row column"),
        ({"tags": {"x": [1]}}, "tags.x: must be a scalar"),
    ],
)
def test_schema_errors_name_the_key(change, message):
    with pytest.raises(ValueError, match=message):
        sw.run_config({**BASE, **change})


def test_errors_from_building_name_the_part():
    with pytest.raises(ValueError, match="^policy: required"):
        sw.validate({"scenario": "ring"})
    with pytest.raises(ValueError, match="^env: .*dt"):
        sw.run_config({**BASE, "env": {**BASE["env"], "dt": -1.0}})
    with pytest.raises(ValueError, match="^gains: "):
        sw.run_config({**BASE, "gains": {"no_such_gain": 1.0}})
    with pytest.raises(ValueError, match=r"^configs\[1\]: tol: "):
        sw.sweep([BASE, {**BASE, "tol": "x"}], progress=False)


def test_sweep_serial_equals_process_pool():
    cfgs = sw.grid(BASE, {"env.t_f": [2.0, 2.5]}, policy=["tbg_linear", "linear_consensus"])
    serial = sw.sweep(cfgs, progress=False)
    assert len(serial) == 4 * 4
    assert serial == [row for c in cfgs for row in sw.run_config(c)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        _same(serial, sw.sweep(cfgs, pool, progress=False))


class _MapOnly:
    """An executor with only ``map`` (results in order)."""

    def map(self, fn, items):
        return list(map(fn, reversed(list(items))))[::-1]


def test_sweep_with_a_map_only_executor():
    cfgs = sw.grid(BASE, policy=["tbg_linear", "linear_consensus"])
    _same(sw.sweep(cfgs, progress=False), sw.sweep(cfgs, _MapOnly(), progress=False))


def test_write_rows_csv(tmp_path):
    rows = sw.run_config(BASE)
    path = sw.write_rows(rows, tmp_path / "out" / "rows.csv")
    lines = path.read_text().splitlines()
    assert len(lines) == 1 + len(rows)
    assert lines[0].startswith("config_id,scenario,policy,objective,tol,episode,seed,e_tf")
    assert lines[-1].split(",")[5] == "all"


def test_rows_load_into_pandas(tmp_path):
    pd = pytest.importorskip("pandas")
    rows = sw.run_config(BASE)
    frame = sw.to_frame(rows)
    assert len(frame) == 4 and frame["e_tf"].iloc[:3].tolist() == [r["e_tf"] for r in rows[:3]]
    back = pd.read_csv(sw.write_rows(rows, tmp_path / "rows.csv"))
    assert back["e_tf"].iloc[:3].tolist() == [r["e_tf"] for r in rows[:3]]
    pytest.importorskip("pyarrow")
    parquet = pd.read_parquet(sw.write_rows(rows, tmp_path / "rows.parquet"))
    assert parquet["episode"].tolist() == ["0", "1", "2", "all"]


def test_to_frame_without_pandas(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("no pandas")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"to_frame needs pandas: pip install 'ptc-env\[sweep\]'"):
        sw.to_frame([{"a": 1}])


def test_ray_executor_matches_serial():
    ray = pytest.importorskip("ray")
    cfgs = sw.grid(BASE, policy=["tbg_linear", "linear_consensus"])
    serial = sw.sweep(cfgs, progress=False)
    ex = sw.RayExecutor(num_cpus=1, init_kwargs={"num_cpus": 2, "include_dashboard": False})
    try:
        _same(serial, sw.sweep(cfgs, ex, progress=False))
        assert ex.submit(sum, [1, 2]).result() == 3
    finally:
        ex.shutdown()
    assert not ray.is_initialized()
    with pytest.raises(RuntimeError, match="after shutdown"):
        ex.submit(sum, [1])


def test_dask_executor_matches_serial():
    distributed = pytest.importorskip("distributed")
    cfgs = sw.grid(BASE, policy=["tbg_linear", "linear_consensus"])
    serial = sw.sweep(cfgs, progress=False)
    with distributed.Client(processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None) as client:
        _same(serial, sw.sweep(cfgs, client.get_executor(), progress=False))


# ------------------------------------------------------------------ limits
@pytest.mark.parametrize(
    "seeds, named",
    [
        ({"count": 10**12}, "seeds.count: at most 100000 episodes per configuration"),
        ({"count": 10**9}, "seeds.count: at most 100000 episodes per configuration"),
        ({"count": 1e9}, "seeds.count: must be an integer >= 1"),
        ({"start": 5, "count": sw.MAX_SEEDS + 1}, "seeds.count: at most 100000"),
        (list(range(sw.MAX_SEEDS + 1)), "seeds: at most 100000 seeds per configuration; got a list of 100001"),
    ],
)
def test_a_seed_count_past_the_cap_is_refused_before_anything_runs(seeds, named):
    import time

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=named.replace(".", r"\.").replace(";", r".*")):
        sw.run_config({"policy": "tbg_linear", "seeds": seeds})
    assert time.perf_counter() - t0 < 1.0


def test_a_count_at_the_cap_is_accepted_and_estimated_without_running():
    cfg = {"policy": "tbg_linear", "seeds": {"count": sw.MAX_SEEDS}, "max_steps": 50}
    assert sw.validate(cfg)["seeds"] == {"count": sw.MAX_SEEDS}
    size = sw.estimate(cfg)
    assert size["episodes"] == sw.MAX_SEEDS and size["control_steps"] == 50 * sw.MAX_SEEDS
    assert size["approx_bytes"] == sw.MAX_SEEDS * sw._ROW_BYTES


def test_a_large_configuration_prints_its_estimate_first(monkeypatch, capsys):
    monkeypatch.setattr(sw, "LARGE_EPISODES", 2)
    rows = sw.run_config({"policy": "tbg_linear", "seeds": [0, 1, 2], "max_steps": 3})
    assert len(rows) == 4
    err = capsys.readouterr().err
    assert "sweep: a large configuration: 3 episodes, 9 control steps" in err
