"""Bad input is refused with an error that names the parameter and its allowed range: configuration fields,
callables and models, step() and reset() arguments; on the command line a one-line message, exit code 2."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ptc_env
from baselines import cli
from ptc_env import graphs
from ptc_env.config import (
    MAX_COMM_DELAY,
    MAX_DIVERGENCE_BOUND,
    MAX_ORDER,
    MAX_STEPS,
    MAX_SUBSTEPS,
    EnvConfig,
    make_config,
)
from ptc_env.disturbances import Constant, Disturbance
from ptc_env.validation import (
    ConfigTypeError,
    check_bool,
    check_choice,
    check_int,
    check_range,
    check_real,
)

ERRORS = (ValueError, TypeError)


def raises_named(name: str, **kwargs):
    scenario = kwargs.pop("scenario", "ring")
    with pytest.raises(ERRORS, match=name):
        make_config(scenario, **kwargs)


# --- the validators: one rule each, a bad value a named error


def test_check_int_rules():
    assert check_int("k", np.int64(3), 1) == 3 and type(check_int("k", np.int64(3), 1)) is int
    assert check_int("k", None, 1, allow_none=True) is None
    for bad in (True, np.bool_(True), 3.0, "3", None, [3], np.array([3])):
        with pytest.raises(ConfigTypeError, match="k must be an integer"):
            check_int("k", bad, 1)
    with pytest.raises(ValueError, match=r"k must be an integer >= 1 and <= 5; got 6"):
        check_int("k", 6, 1, 5)


def test_check_real_rules():
    assert check_real("x", np.int64(5), 0.0, lo_open=True) == 5.0
    assert type(check_real("x", np.float32(0.5))) is float
    assert check_real("x", float("inf"), 0.0, lo_open=True, finite=False) == float("inf")
    for bad in (True, np.bool_(False), "1", None, [1.0], np.array([1.0])):
        with pytest.raises(ConfigTypeError, match="x must be"):
            check_real("x", bad)
    for bad in (float("nan"), float("inf"), 10**400, 0.0):
        with pytest.raises(ValueError, match="x must be"):
            check_real("x", bad, 0.0, lo_open=True)
    with pytest.raises(ValueError, match="x must be a number"):
        check_real("x", float("nan"), finite=False)


def test_check_bool_and_choice():
    assert check_bool("b", np.bool_(True)) is True
    for bad in ("no", 0, 1, None, 1.0):
        with pytest.raises(ConfigTypeError, match="b must be True or False"):
            check_bool("b", bad)
    assert check_choice("c", np.str_("euler"), ("euler", "rk4")) == "euler"
    assert check_choice("c", None, (None, "human")) is None
    with pytest.raises(ValueError, match="c must be one of 'euler', 'rk4'"):
        check_choice("c", "leapfrog", ("euler", "rk4"))
    with pytest.raises(ConfigTypeError, match="c must be one of"):
        check_choice("c", np.zeros(3), ("euler", "rk4"))  # no "truth value is ambiguous"


def test_check_range():
    assert check_range("r", [1, 2]) == (1.0, 2.0)
    assert check_range("r", np.array([-1.0, 1.0])) == (-1.0, 1.0)
    for bad in (5, "ab", (1, 2, 3), (2, 1), (0, np.inf), (-1e308, 1e308), (np.nan, 1)):
        with pytest.raises(ERRORS, match="r"):
            check_range("r", bad)


def test_config_type_errors_are_value_errors_too():
    with pytest.raises(ValueError):
        make_config("ring", order=True)
    with pytest.raises(TypeError):
        make_config("ring", order=True)


# --- configuration fields: a bad value names the parameter


@pytest.mark.parametrize(
    "name,value",
    [
        # bool is not a number
        ("order", True),
        ("t_f", True),
        ("dt", True),
        ("substeps", True),
        ("horizon", True),
        ("max_cycles", True),
        ("comm_delay", True),
        ("comm_dropout", True),
        ("comm_dropout", "0.1"),
        ("comm_dropout", None),
        ("n_followers", np.bool_(True)),
        # strings, None, containers are not numbers
        ("horizon", "5"),
        ("action_bound", "10"),
        ("divergence_bound", "x"),
        ("action_bound", None),
        ("t_f", None),
        ("dt", [1e-3]),
        # only real booleans for boolean fields
        ("normalize_actions", "no"),
        ("normalize_actions", 1),
        # names and sequences
        ("observation_fields", None),
        ("observation_fields", 5),
        ("observation_fields", "e"),
        ("observation_fields", ("e", 5)),
        ("initial_range", 5),
        ("initial_range", (1, 2, 3)),
        ("initial_range", (-1e308, 1e308)),  # width overflows: OverflowError at reset before
        ("initial_range", ("a", "b")),
        ("leader_state", "abc"),
        ("leader_state", [1.0, np.nan]),
        ("leader_state", [1.0, 2.0, 3.0]),
        ("graph_seed", -1),
        ("graph_seed", 1.5),
        ("graph", np.eye(10)),  # "truth value of an array is ambiguous" before
        ("graph", [(0, 1)]),
        ("graph", "torus"),
        ("graph", 5),
        ("agents", 5),
        ("agents", "nonlinear"),
        ("plant", "nonlinear"),
        ("plant", 3),
        ("disturbance", 5),
        ("disturbance", "gaussian"),
        ("initial_state", "table1"),
        ("initial_state", np.zeros((3, 3))),
        ("initial_state", np.full((10, 2), np.inf)),
        ("initial_state", 7),
        ("integrator", 1),
        ("action_mode", None),
        ("obs_dtype", np.float64),
        ("render_mode", "ansi"),
        ("reward", {"w_post": 1.0}),
        ("scenario", 3),
        # ranges where there were none
        ("order", 200),  # OverflowError in chain.zoh before
        ("substeps", 10**7),  # 110 s per step before
        ("comm_delay", 10**9),  # MemoryError (59.6 GiB) before
        ("comm_dropout", 1.0),  # every message lost: not a dropout probability
        ("comm_dropout", float("nan")),
        ("divergence_bound", float("inf")),  # an inf state was never flagged
        ("divergence_bound", 1e300),  # NaN rewards
        ("divergence_bound", 0.0),
        ("max_cycles", 0),
        ("n_followers", 10**7),
    ],
)
def test_bad_value_names_the_parameter(name, value):
    if name == "scenario":
        with pytest.raises(ERRORS, match="scenario"):
            EnvConfig(scenario=value, n_followers=2, order=1, graph="path", agents="integrator")
        return
    raises_named(name, **{name: value})


@pytest.mark.parametrize("t_f", [5e-324, 1e-310])
def test_subnormal_t_f_is_rejected(t_f):
    """1 / t_f was inf: tau = 0 * inf = NaN at reset and every step ended as diverged."""
    with pytest.raises(ValueError, match=r"t_f must be .*1 / t_f is finite"):
        make_config("ring", t_f=t_f, dt=t_f)


def test_long_episode_is_rejected_with_the_step_count():
    with pytest.raises(ValueError, match=r"t_f / dt gives 1.2e\+10 control steps"):
        make_config("ring", t_f=1e6, dt=1e-4)  # MemoryError later before
    with pytest.raises(ValueError, match="horizon / dt"):
        make_config("ring", horizon=1e6, dt=1e-3)
    assert make_config("ring", t_f=1e6, dt=1e-4, max_cycles=100).max_steps == 100


def test_delay_buffer_memory_is_checked():
    # 8192 x 16384 float64 = exactly 1 GiB: accepted; one more follower is not.
    assert make_config("path", n_followers=16384, comm_delay=8192).comm_delay == 8192
    with pytest.raises(ValueError, match=r"comm_delay is too large.*1 GiB"):
        make_config("path", n_followers=16385, comm_delay=8192)


def test_graph_weights_are_capped():
    ok = graphs.Graph.from_edges(2, [(1, 0, graphs.MAX_WEIGHT)], leader={0: graphs.MAX_WEIGHT})
    assert ok.adjacency[1, 0] == 1e100
    above = np.nextafter(graphs.MAX_WEIGHT, np.inf)
    with pytest.raises(ValueError, match=r"adjacency weights must be <= 1e\+100"):
        graphs.Graph.from_edges(2, [(1, 0, above)], leader=[0])
    with pytest.raises(ValueError, match=r"leader_weights must be <= 1e\+100"):
        graphs.Graph.from_adjacency(np.zeros((1, 1)), [above])


def test_comm_delay_zero_needs_v_actions():
    with pytest.raises(ValueError, match="comm_delay=0"):
        make_config("ring", comm_delay=0, action_mode="u")


# --- callables and models: probed at construction, a failure named


class _NaNDisturbance(Disturbance):
    def value(self, t, params):
        return np.full_like(t, np.nan)


def test_callables_are_probed():
    with pytest.raises(ValueError, match="leader_input"):
        make_config("ring", leader_input=lambda t: np.full_like(t, np.nan))  # NaN observations before
    with pytest.raises(ValueError, match="leader_input"):
        make_config("ring", leader_input=lambda t: np.zeros(3))
    with pytest.raises(ValueError, match="leader_input.*ZeroDivisionError"):
        make_config("ring", leader_input=lambda t: 1 / 0)
    with pytest.raises(ERRORS, match="leader_input"):
        make_config("ring", leader_input=3.0)
    with pytest.raises(ValueError, match="disturbance"):
        make_config("ring", disturbance=lambda t: np.full((t.size, 10), np.inf))
    with pytest.raises(ValueError, match="disturbance"):
        make_config("ring", disturbance=lambda t: np.zeros((t.size, 3)))
    with pytest.raises(ValueError, match="disturbance"):
        make_config("ring", disturbance=_NaNDisturbance())
    with pytest.raises(ValueError, match="c must be a finite number"):
        Constant(c=float("inf"))  # the built-in disturbances check their own parameters
    with pytest.raises(ValueError, match="initial_state"):
        make_config("ring", initial_state=lambda rng: np.zeros(3))
    with pytest.raises(ValueError, match="initial_state"):
        make_config("ring", initial_state=lambda rng: np.full((10, 2), np.nan))
    cfg = make_config(
        "ring",
        leader_input=lambda t: np.sin(t),
        disturbance=lambda t: np.cos(t)[:, None] * np.ones(10),
        initial_state=lambda rng: rng.normal(size=(10, 2)),
    )
    env = ptc_env.parallel_env(config=cfg)
    obs, _ = env.reset(seed=0)
    assert all(np.all(np.isfinite(o)) for o in obs.values())


@pytest.mark.parametrize(
    "fn,match",
    [
        (lambda e, v, t, t_f: 0.0, "shape"),
        (lambda e, v, t, t_f: np.zeros(3), "shape"),
        (lambda e, v, t, t_f: 1 / 0, "failed"),
    ],
)
def test_reward_function_is_probed_at_construction(fn, match):
    from ptc_env.reward import RewardConfig

    with pytest.raises(ValueError, match=f"reward.fn.*{match}"):
        ptc_env.parallel_env(scenario="ring", n_followers=3, reward=RewardConfig(fn=fn))


@pytest.mark.parametrize(
    "model,named",
    [
        (dict(g=lambda x: 0.0 * x[0]), "at x = \\[0.0, 0.0, 0.0\\] has f = 0.0, g = 0.0"),
        (dict(f=lambda x: np.nan * x[0]), "has f = nan"),
        (dict(g=lambda x: x[0] - 1.0), "at x = \\[1.0, 1.0, 1.0\\] has f = 0.0, g = 0.0"),  # vanishes off 0 only
        (dict(f=lambda x: np.ones(7)), "one value per state column"),
    ],
)
def test_agent_models_are_probed_on_a_few_states_at_construction(model, named) -> None:
    from ptc_env.dynamics import AgentModels, NormalForm

    agents = AgentModels((NormalForm(**model),), np.zeros(4, dtype=int))
    with pytest.raises(ValueError, match=named):
        ptc_env.parallel_env(scenario="path", n_followers=4, agents=agents)
    good = AgentModels((NormalForm(f=lambda x: x[0] * x[1], g=lambda x: 2.0 + 0 * x[0]),), np.zeros(4, dtype=int))
    assert ptc_env.parallel_env(scenario="path", n_followers=4, agents=good).config.agents is good


# --- the range edges: the last value accepted, the next one refused by name


@pytest.mark.parametrize(
    "name,ok,bad",
    [
        ("order", MAX_ORDER, MAX_ORDER + 1),
        ("order", 1, 0),
        ("substeps", MAX_SUBSTEPS, MAX_SUBSTEPS + 1),
        ("substeps", 1, 0),
        ("comm_delay", MAX_COMM_DELAY, MAX_COMM_DELAY + 1),
        ("comm_delay", 0, -1),
        ("comm_dropout", 0.0, -5e-324),
        ("comm_dropout", float(np.nextafter(1.0, 0.0)), 1.0),
        ("max_cycles", MAX_STEPS, MAX_STEPS + 1),
        ("max_cycles", 1, 0),
        ("divergence_bound", MAX_DIVERGENCE_BOUND, float(np.nextafter(MAX_DIVERGENCE_BOUND, np.inf))),
        ("divergence_bound", 5e-324, 0.0),
        ("graph_seed", 0, -1),
        ("dt", 5.0, float(np.nextafter(5.0, np.inf))),  # dt <= t_f = 5
        ("horizon", 1e-3, float(np.nextafter(1e-3, 0.0))),  # horizon >= dt
    ],
)
def test_range_edges(name, ok, bad):
    kwargs = dict(t_f=5.0, dt=1e-3) if name not in ("dt",) else dict(t_f=5.0)
    assert getattr(make_config("ring", **kwargs, **{name: ok}), name) == ok
    raises_named(name, **kwargs, **{name: bad})


def test_max_steps_edge():
    dt = 2.0**-10  # exact, so horizon / dt is exactly the step count
    assert make_config("ring", dt=dt, horizon=MAX_STEPS * dt).max_steps == MAX_STEPS
    with pytest.raises(ValueError, match="horizon / dt"):
        make_config("ring", dt=dt, horizon=(MAX_STEPS + 1) * dt)


# --- any value of a numeric field: a config or a named error, no other exception


NUMERIC_FIELDS = [
    "n_followers",
    "order",
    "graph_seed",
    "t_f",
    "dt",
    "substeps",
    "horizon",
    "max_cycles",
    "comm_delay",
    "comm_dropout",
    "action_bound",
    "divergence_bound",
    "normalize_actions",
    "initial_range",
    "leader_state",
]
_FLOATS = st.floats(allow_nan=True, allow_infinity=True)
VALUES = st.one_of(
    st.integers(-3, 40),
    st.sampled_from([10**7, 10**12, 2**63, 10**400, -(10**9), 1 << 31]),
    _FLOATS,
    st.sampled_from([1e-300, 5e-324, 1e300, 1e150, 1e-3, 0.5, 2.0, -0.0]),
    st.booleans(),
    st.sampled_from([np.bool_(True), np.int64(3), np.float32(0.25), np.float64(np.nan), np.uint8(2)]),
    st.text(max_size=3),
    st.none(),
    st.lists(st.one_of(_FLOATS, st.integers(-3, 3), st.text(max_size=1)), max_size=3),
    st.tuples(_FLOATS, _FLOATS),
    st.builds(np.asarray, st.lists(_FLOATS, max_size=3)),
    st.sampled_from([np.zeros((2, 2)), np.array(1.0), np.array(["a", "b"]), {"a": 1}, object()]),
)


@settings(derandomize=True, max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(NUMERIC_FIELDS), value=VALUES)
def test_any_value_gives_a_config_or_a_named_error(name, value):
    try:
        cfg = make_config("ring", dt=1e-3, **{name: value})
    except (ValueError, TypeError) as exc:
        assert name in str(exc), (name, value, str(exc))
        return
    assert isinstance(cfg, EnvConfig)
    assert 1 <= cfg.max_steps <= MAX_STEPS
    assert np.isfinite(cfg.divergence_bound) and cfg.divergence_bound**2 < np.inf


# --- step() and reset(): a bad action, action container or seed names it; an unknown option warns


@pytest.mark.parametrize(
    "value,match",
    [
        (0.5, None),  # a scalar is one value: accepted
        (np.array([[0.5]]), None),  # so is (1, 1)
        (np.zeros(2), "follower_1"),
        ("0.1", "follower_1"),
        (np.array([True]), "follower_1"),
        (np.bool_(True), "follower_1"),
        (np.array([1 + 1j]), "follower_1"),
        (np.array(["2020-01-01"], dtype="datetime64[D]"), "follower_1"),
        (np.array([np.nan]), "follower_1"),
        (None, "follower_1"),
        pytest.param(10**400, "follower_1", id="int-beyond-float"),  # a ValueError, no OverflowError
        pytest.param(-(10**400), "follower_1", id="negative-int-beyond-float"),
    ],
)
def test_one_bad_action_names_its_agent_only(value, match):
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.agents}
    actions["follower_1"] = value
    if match is None:
        env.step(actions)
        return
    with pytest.raises(ValueError, match=match) as exc:
        env.step(actions)
    assert "follower_0" not in str(exc.value) and "follower_2" not in str(exc.value)


def test_action_containers_are_checked():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="dict"):
        env.step(np.zeros((3, 1)))
    actions = {a: np.zeros(1) for a in env.agents}
    with pytest.raises(ValueError, match="unknown or finished agent.*follower_9"):
        env.step({**actions, "follower_9": np.zeros(1)})
    with pytest.raises(ValueError, match="missing 'follower_2'"):
        env.step({a: np.zeros(1) for a in env.agents[:2]})


@pytest.mark.parametrize("seed", [-1, 1.5, "abc", True])
def test_bad_seed_names_seed(seed):
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=seed)


def test_unknown_reset_options_warn():
    env = ptc_env.parallel_env(scenario="ring", n_followers=3)
    with pytest.warns(UserWarning, match="initial_stat"):
        env.reset(seed=0, options={"initial_stat": np.zeros((3, 2))})


# --- the command line: one line on stderr naming the option and its range, exit code 2


def _run(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize(
    "argv,option",
    [
        (["simulate", "--t-f", "-5"], "--t-f"),
        (["simulate", "--dt", "0"], "--dt"),
        (["simulate", "--order", "200", "--dt", "1e-2"], "--order"),
        (["simulate", "--n-followers", "0", "--scenario", "ring"], "--n-followers"),
        (["compare", "--tol", "-1"], "--tol"),
        (["compare", "--workers", "0"], "--workers"),
        (["train", "--timesteps", "-5"], "--timesteps"),
        (["train", "--n-envs", "1.5"], "--n-envs"),
        (["evaluate", "--policy", "tbg_linear", "--episodes", "0"], "--episodes"),
        (["evaluate", "--policy", "tbg_linear", "--seed", "-1"], "--seed"),
        (["evaluate", "--policy", "no_such_policy", "--dt", "0.1"], "no_such_policy"),
        (["evaluate", "--policy", "tbg_sampled_delay:no_such_gain=1", "--dt", "0.1"], "no_such_gain"),
        (["evaluate", "--task", "consensus_delayed_v0", "--policy", "tbg_sampled_delay:min_horizon=0"], "min_horizon"),
        (["evaluate", "--task", "consensus_delayed_v0", "--policy", "tbg_sampled_delay:min_horizon"], "gain=value"),
        (["simulate", "--policy", "tbg_linear", "--scenario", "nope"], "--scenario"),
        (["benchmark", "--train", "--methods", "no_such_method"], "--methods"),
        (["benchmark", "--seeds", "1"], "--train"),
        (["benchmark", "--tasks", "no_such_task"], "--tasks"),
        (["benchmark", "--train", "--seeds", "-1"], "--seeds"),
        # a spec value that is no YAML value, or no real number where a gain must be one
        (["evaluate", "--policy", "tbg_sampled:K_fr=[1,2", "--dt", "0.1"], "K_fr='[1,2'"),
        (["simulate", "--scenario", "ring:initial_range=[1,2"], "initial_range='[1,2'"),
        (["evaluate", "--policy", "tbg_sampled:K_fr=abc", "--dt", "0.1"], "K_fr must be real"),
        (["evaluate", "--policy", "tbg_robust:k1=abc", "--dt", "0.1"], "k1 must be real"),
        (["evaluate", "--policy", "tbg_robust:k1=true", "--dt", "0.1"], "k1 must be real"),
        (["evaluate", "--policy", "fixed_time:l=[1,2,x]", "--dt", "0.1"], "l must be real"),
        (["evaluate", "--policy", "linear_consensus:pole=1+5j", "--dt", "0.1"], "pole must be real"),
    ],
)
def test_bad_options_are_one_line_naming_the_option(argv, option, capsys, tmp_path):
    code, err = _run(argv + ["--out", str(tmp_path / "o")] if argv[0] != "train" else argv, capsys)
    assert code == 2
    assert len(err) == 1 and option in err[0] and "Traceback" not in err[0], err


def test_the_command_line_names_the_flag_of_a_cap(tmp_path, capsys):
    from baselines.cli import main

    assert main(["evaluate", "--policy", "zero", "--episodes", "200000", "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --episodes: at most 100000 episode rows" in err[0], err
    assert main(["train", "--scenario", "ring", "--timesteps", "1e11", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error: --timesteps: at most 10000000000 slot-steps per run" in err[0], err
    assert not (tmp_path / "e").exists() and not (tmp_path / "t").exists()  # refused before anything is written


def test_out_is_checked_before_any_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    code, err = _run(["simulate", "--out", str(f)], capsys)
    assert code == 2 and "--out" in err[0] and "is a file" in err[0]
    full = tmp_path / "full"
    full.mkdir()
    (full / "old.csv").write_text("x")
    for cmd in (["simulate"], ["compare"], ["reproduce"], ["evaluate", "--policy", "zero"]):
        code, err = _run(cmd + ["--out", str(full)], capsys)
        assert code == 2 and "--out" in err[0] and "--overwrite" in err[0], (cmd, err)
    code, _ = _run(["simulate", "--out", str(full), "--overwrite", "--scenario", "ring", "--dt", "0.1"], capsys)
    assert code == 0 and (full / "trajectory.npz").exists() and (full / "old.csv").exists()


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="order"):
        cli.main(["--debug", "simulate", "--order", "200", "--dt", "1e-2", "--out", str(tmp_path / "o")])


def test_a_malformed_model_zip_is_one_line(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from baselines.rl.train import train

    hp = {"n_envs": 2, "n_steps": 12, "batch_size": 48, "n_epochs": 1, "eval.every": 10**6, "eval.episodes": 2}
    tiny = dict(n_followers=3, order=2, dt=0.1, t_f=1.0, horizon=1.2)
    run = train(
        "ppo", scenario="ring", timesteps=48, out=tmp_path / "run", hyperparams=hp, progress=False, verbose=0, **tiny
    )
    (run / "model.zip").write_bytes(b"not a zip")
    argv = ["evaluate", "--policy", str(run), "--scenario", "ring", "--dt", "0.1", "--out", str(tmp_path / "o")]
    code, err = _run(argv, capsys)
    err = [line for line in err if "error" in line]
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert f"{run / 'model.zip'}: not an SB3 model archive" in err[0]  # the file, not only the option


def test_a_long_scenario_spec_gets_a_short_file_name(tmp_path, capsys):
    spec = "ring:dt=0.1" + "0" * 300 + ",t_f=5"  # a spec of 300 characters (a key may be given once)
    code, err = _run(
        ["evaluate", "--policy", "zero", "--scenario", spec, "--episodes", "1", "--out", str(tmp_path / "o")], capsys
    )
    assert code == 0, err
    assert all(len(p.name) < 200 for p in (tmp_path / "o" / "figures").iterdir())


def test_scenario_spec_is_the_same_in_every_subcommand(tmp_path, capsys):
    import json

    from baselines.cli import main

    out = tmp_path / "sim"
    args = ["simulate", "--scenario", "ring:n_followers=4,order=2", "--dt", "0.05", "--policy", "tbg_linear"]
    assert main(args + ["--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert sorted(k for k in metrics["per_agent"] if k.startswith("follower_")) == [f"follower_{i}" for i in range(4)]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--scenario", "nope:n_followers=3", "--out", str(tmp_path / "c")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--scenario" in err and "ring" in err


def test_hp_values_are_numbers_lists_and_strings(capsys, tmp_path):
    # YAML 1.1 reads 1e-3 as a string, which SB3 then rejects as a learning rate
    got = cli._parse_hp(["learning_rate=1e-3", "n_steps=64", "residual_network_fields=[tau]", "policy=MlpPolicy"])
    assert got == {"learning_rate": 0.001, "n_steps": 64, "residual_network_fields": ["tau"], "policy": "MlpPolicy"}
    assert isinstance(got["n_steps"], int)
    code, err = _run(["train", "--hp", "oops", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err) == 1 and "--hp" in err[0]


@pytest.mark.parametrize("module,extra", [("torch", "rl"), ("stable_baselines3", "rl")])
def test_a_missing_extra_is_one_line_naming_it_and_leaves_no_folder(module, extra, capsys, tmp_path, monkeypatch):
    # None in sys.modules makes ``import module`` fail as if it were not installed
    if module != "torch":
        pytest.importorskip("torch")  # installed: the next import that fails is ``module``'s
    monkeypatch.setitem(sys.modules, module, None)
    out = tmp_path / "new" / "run"
    code, err = _run(["train", "--task", "consensus_nominal_v0", "--timesteps", "10", "--out", str(out)], capsys)
    assert code == 2
    assert err == [f"ptc-env train: error: this needs {module}, which is not installed: pip install 'ptc-env[{extra}]'"]
    assert not (tmp_path / "new").exists()


def test_an_import_error_of_something_else_is_not_blamed_on_an_extra() -> None:
    from baselines.extras import missing_dependency

    assert missing_dependency(ModuleNotFoundError("No module named 'my_pkg'", name="my_pkg")) is None
    assert "ptc-env[plots]" in missing_dependency(ModuleNotFoundError("x", name="matplotlib.pyplot"))


# --- results folders given to a library call: a non-empty one is refused before any work, unless overwrite
@pytest.mark.parametrize("name", ["compare", "evaluate", "reproduce", "run_benchmark"])
def test_a_library_writer_refuses_a_folder_with_results_before_it_runs(name, tmp_path):
    import time

    from baselines.harness import benchmark, compare, evaluate, reproduce

    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.md").write_text("earlier results")
    calls = {
        "compare": lambda **kw: compare.compare(["tbg_linear"], scenario="ring", disturbances=["none"], out=out,
                                                dt=0.1, workers=1, progress=False, figures=False, **kw),
        "evaluate": lambda **kw: evaluate.evaluate(["zero"], scenario="ring", episodes=1, out=out, dt=0.1,
                                                   progress=False, figures=False, **kw),
        "reproduce": lambda **kw: reproduce.reproduce(out, quick=True, only=["f"], progress=False, workers=1, **kw),
        "run_benchmark": lambda **kw: benchmark.run_benchmark("consensus_nominal_v0", ["zero"], out=out,
                                                              progress=False, figures=False, **kw),
    }  # fmt: skip
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=f"out {out} is not empty; pass overwrite=True to replace its results"):
        calls[name]()
    assert time.perf_counter() - t0 < 1.0 and [p.name for p in out.iterdir()] == ["summary.md"]
    assert (out / "summary.md").read_text() == "earlier results"
    calls[name](overwrite=True)
    assert len(list(out.iterdir())) > 1
