"""The ``ptc-env`` command: simulate one policy, compare all scripted policies, reproduce the paper, train
and evaluate learned policies.

Thin: every subcommand and flag is defined here; each command function parses nothing more and calls the
library. Heavy dependencies (torch / SB3, matplotlib) and the harness are imported inside the command
functions, so ``ptc-env --help`` starts fast. Nothing in ``baselines`` imports this module.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shlex
import sys
import zipfile
from pathlib import Path
from typing import Any

import ptc_env
from ptc_env import metrics
from ptc_env.disturbances import DISTURBANCE_NAMES
from ptc_env.tasks import list_tasks
from ptc_env.validation import INTEGRATORS

from .extras import missing_dependency
from .registry import list_policies, parse_policy_spec
from .rl.residual import FEATURES

DISTURBANCES = list(DISTURBANCE_NAMES)
_SCENARIO_OPTIONS = (
    "dt", "integrator", "t_f", "n_followers", "order", "comm_delay", "comm_dropout", "comm_recovery", "substeps",
    "measurement_noise", "input_hold",
)  # fmt: skip


# ------------------------------------------------------------------ errors and option types
class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``ptc-env compare: error: argument --tol: ...`` and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind: type, lo: float, *, open_lo: bool = False, what: str = "") -> Any:
    """An argparse type: a ``kind`` number >= lo (> lo if ``open_lo``); the error names the range."""
    rng = f"{'>' if open_lo else '>='} {lo:g}"

    def parse(text: str) -> Any:
        try:
            value = kind(float(text)) if kind is int and "e" in text.lower() else kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what or 'a number'} {rng}; got {text!r}") from None
        if kind is int and float(text) != value:
            raise argparse.ArgumentTypeError(f"must be an integer {rng}; got {text!r}")
        if not (value > lo if open_lo else value >= lo) or value != value:
            raise argparse.ArgumentTypeError(f"must be {what or 'a number'} {rng}; got {text!r}")
        return value

    parse.__name__ = kind.__name__
    return parse


_POSITIVE = _number(float, 0.0, open_lo=True, what="a number")
_COUNT = _number(int, 1, what="an integer")
_SEED = _number(int, 0, what="an integer")


def _check_out(args: argparse.Namespace) -> None:
    """A results folder: refused if it is a file, not writable, or not empty (unless --overwrite); then
    locked for this command (:mod:`baselines.outlock`) until :func:`main` returns, so that a second command
    writing there is refused instead of mixing its files with these."""
    from .harness.report import OutFolderError, check_out_folder
    from .outlock import out_lock

    try:
        out = check_out_folder(args.out, overwrite=args.overwrite)
    except OutFolderError as exc:
        raise _OptionError(str(exc)) from None
    locks = getattr(args, "out_locks", None)
    if locks is not None:
        locks.enter_context(out_lock(out, f"ptc-env {args.command}"))


class _OptionError(Exception):
    """A bad command-line value found after parsing: printed as one line, exit code 2."""


# Configuration fields as their options, so an error from the library names the flag the user typed.
_FLAGS = {
    "t_f": "--t-f",
    "dt": "--dt",
    "n_followers": "--n-followers",
    "order": "--order",
    "comm_delay": "--comm-delay",
    "substeps": "--substeps",
    "integrator": "--integrator",
    "horizon": "--horizon",
    "action_bound": "--action-bound",
    "scenario": "--scenario",
    "policy": "--policy",
    "episodes": "--episodes",
    "timesteps": "--timesteps",
    "n_envs": "--n-envs",
}


def _one_line(exc: BaseException) -> str:
    from .rl.run_folder import RunFileError

    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, RunFileError):  # already names its file and what it should be
        return text
    first = text.split(" ", 1)[0]
    if first.endswith(":") and first[:-1] in _FLAGS:  # "episodes: at most ..." -> "--episodes: at most ..."
        text = _FLAGS[first[:-1]] + text[len(first) - 1 :]
    elif first in _FLAGS:
        text = f"{_FLAGS[first]}: {text}"
    elif "unexpected keyword argument" in text:
        text = f"--hp: {text}"
    elif "zip" in text.lower() and "file" in text.lower():
        text = f"--policy / --resume: not a model .zip of ptc-env train ({text})"
    return text


# ------------------------------------------------------------------ shared options
def _scenario_spec(text: str) -> str:
    """An argparse type: ``NAME`` or ``NAME:key=value,...`` (the spec ``evaluate`` takes) with a known NAME."""
    name = text.partition(":")[0]
    if name not in ptc_env.list_scenarios():
        raise argparse.ArgumentTypeError(f"must be one of {ptc_env.list_scenarios()} (optionally NAME:key=value,...); "
                                         f"got {text!r}")  # fmt: skip
    return text


def scenario_config(args: argparse.Namespace) -> dict:
    """The env keyword arguments of :func:`add_scenario_args`' options that were given: the scenario spec's
    overrides (``ring:n_followers=200``), then the explicit options, which win."""
    from .harness.evaluate import parse_scenario

    cfg: dict = {"scenario": None} if args.scenario is None else dict(parse_scenario(args.scenario)[1])
    for name in _SCENARIO_OPTIONS:
        value = getattr(args, name, None)
        if value is not None:
            cfg[name] = value
    return cfg


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        default="paper_g2",
        type=_scenario_spec,
        help=f"a scenario {ptc_env.list_scenarios()}, optionally with overrides: ring:n_followers=200,order=3 "
        "(default paper_g2; explicit options below win over the spec's)",
    )
    p.add_argument("--dt", type=_POSITIVE, help="control period [s], > 0 (paper presets: 1e-4)")
    _add_time_args(p)
    _add_chain_args(p)
    p.add_argument("--substeps", type=int, help="physics steps per control step (default 1)")
    p.add_argument("--seed", type=_SEED, default=0, help="episode seed, an integer >= 0 (default 0)")
    p.add_argument("--tol", type=_POSITIVE, default=1e-4, help="consensus tolerance on ||e^f||, > 0 (default 1e-4)")


def _add_time_args(p: argparse.ArgumentParser) -> None:
    """The integrator and the prescribed time: options of every command that builds an env."""
    p.add_argument(
        "--integrator",
        choices=list(INTEGRATORS),
        help="physics integrator (default: the scenario's; exact = zero-order hold of the nominal chain)",
    )
    p.add_argument("--t-f", dest="t_f", type=_POSITIVE, help="prescribed time [s], > 0 (default 5)")


def _add_chain_args(p: argparse.ArgumentParser) -> None:
    """The size of the system and its communication: options of every command that builds an env."""
    p.add_argument("--n-followers", type=int, help="N (the scenario's by default)")
    p.add_argument("--order", type=int, help="n, the chain length (the scenario's by default)")
    p.add_argument("--comm-delay", type=int, help="control steps of delay: 1 = the paper's buffer, 0 = instantaneous")
    _add_imperfection_args(p)


def _add_imperfection_args(p: argparse.ArgumentParser) -> None:
    """Link losses, sensor noise and the actuator's hold: the options of the EnvConfig fields of the same names."""
    p.add_argument("--comm-dropout", type=float, help="probability in [0, 1) that a link loses its message at a step")
    p.add_argument(
        "--comm-recovery", type=float, help="persistent outages: probability in (0, 1] that a failed link recovers"
    )
    p.add_argument("--measurement-noise", type=float, help="std >= 0 of the noise on every measured channel")
    p.add_argument("--input-hold", choices=["v", "u"], help="what the actuator holds over a period (default v)")


def _parse_hp(items: list[str] | None) -> dict[str, Any]:
    """``--hp key=value`` overrides (values as in a spec: :func:`baselines._overrides.parse_value`)."""
    import yaml

    from ._overrides import parse_value

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise _OptionError(f"--hp expects KEY=VALUE; got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = parse_value(v)
        except yaml.YAMLError as exc:
            raise _OptionError(
                f"--hp {item}: {v!r} is not a number, string or [list] ({exc.__class__.__name__})"
            ) from None
    return out


# ------------------------------------------------------------------ commands
def cmd_simulate(args: argparse.Namespace) -> int:
    from .harness.compare import run_policy, yes_no
    from .harness.report import json_text, write_report
    from .harness.scoring import EpisodeScorer

    _check_out(args)
    if args.animate is not None:  # refused before the episode runs, not after
        try:
            import matplotlib  # noqa: F401

            from ptc_env.animation import check_animation_path

            check_animation_path(args.animate)
        except ImportError:
            raise _OptionError("--animate needs matplotlib: pip install 'ptc-env[plots]'") from None
        except ValueError as exc:
            raise _OptionError(f"--animate: {exc}") from None
    cfg = scenario_config(args)
    traj = run_policy(args.policy, seed=args.seed, disturbance=args.disturbance, **cfg)
    summary = EpisodeScorer(tol=args.tol)(traj)  # on the leader, whatever the policy's objective
    per_agent = metrics.per_agent_table(traj, tol=args.tol)
    rows = {a: {k: float(v[i]) for k, v in per_agent.items()} for i, a in enumerate(traj.agents)}
    rows["overall"] = summary
    print(f"{args.policy} on {args.scenario} (disturbance: {args.disturbance}, seed {args.seed})\n")
    print(metrics.format_table(yes_no(rows), index_name="agent"))  # verdicts as yes / no; metrics.json keeps 1 / 0
    out = Path(args.out)
    files = [
        traj.save_npz(out / "trajectory.npz"),
        traj.save_csv(out / "trajectory.csv", every=max(1, len(traj.t) // 5000)),
    ]
    files += write_report(out, {"metrics.json": json_text({"overall": summary, "per_agent": rows})}, writer="simulate")
    title = f"{args.policy} on {args.scenario}"
    try:
        from ptc_env.render import animate, plot_trajectory, save_figure

        files.append(save_figure(plot_trajectory(traj, title=title), out / "trajectory.png"))
        if args.animate is not None:
            files.append(animate(traj, args.animate, title=title))
    except ImportError:
        print("(matplotlib not installed: no figure; pip install 'ptc-env[plots]')")
    print("\nwrote:\n" + "\n".join(f"  {f}" for f in files))
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .harness.compare import compare

    _check_out(args)
    result = compare(
        args.policies or None,
        disturbances=args.disturbances,
        seed=args.seed,
        tol=args.tol,
        out=Path(args.out),
        workers=args.workers,
        figures=not args.no_figures,
        per_run_figures=args.per_run_figures,
        save_trajectories=args.trajectories,
        overwrite=args.overwrite,
        **scenario_config(args),
    )
    print(result.table())
    parts = (f.relative_to(args.out).parts for f in result.files)
    written = dict.fromkeys(p[0] + "/" * (len(p) > 1) for p in parts)  # files and folders, in order
    print(f"\nwrote {len(result.files)} files under {args.out} ({', '.join(written)})")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .harness.reproduce import reproduce

    _check_out(args)
    files = reproduce(
        Path(args.out),
        quick=args.quick,
        progress=not args.no_progress,
        only=args.only,
        figures_dir=None if args.figures_dir is None else Path(args.figures_dir),
        workers=args.workers,
        overwrite=args.overwrite,
    )
    if args.no_progress:  # with progress on, reproduce() has already listed the files
        print(f"wrote {len(files)} files under {args.out}/ (f_summary.md, numerics.json, README.md, *.csv, *.png)")
    return 0


def _train_env(args: argparse.Namespace) -> tuple[str | None, dict[str, Any]]:
    """The scenario and env keyword arguments of ``train``'s options. A frozen ``--task`` refuses every one of
    them, so a run that says it trained on a task trained on exactly that task."""
    env = scenario_config(args)
    scenario = env.pop("scenario")
    if args.task is not None:
        given = [f"--{k.replace('_', '-')}" for k in ("scenario", *_SCENARIO_OPTIONS, "action_bound", "disturbance",
                                                     "horizon") if getattr(args, k, None) is not None]  # fmt: skip
        if given:
            raise _OptionError(f"--task {args.task} is frozen: {', '.join(given)} cannot be given with it")
    for name in ("action_bound", "disturbance", "horizon"):
        value = getattr(args, name)
        if value is not None:
            env[name] = value
    return scenario, env


def _residual_spec(residual: str | None) -> tuple[str | None, dict[str, Any] | None]:
    """``--residual NAME[:gains]`` as the policy name and its gains (None: the policy's defaults), so that an
    unknown name is refused before any training starts."""
    if residual is None or ":" not in residual:  # a spec with gains: tbg_sampled_delay:min_horizon=50
        return residual, None
    parsed = parse_policy_spec(residual)
    if parsed is None:
        raise _OptionError(f"--residual {residual}: {residual.partition(':')[0]!r} is not a registered policy")
    return parsed[0], parsed[1] or None


def _out_exists_error(exc: FileExistsError, out: str | None) -> int:
    """A refused ``--out`` as one line that says how to continue or replace the run there (exit code 2)."""
    where = getattr(exc, "out", None) or out
    why = (
        "is a file"
        if Path(where).is_file()
        else f"is not empty: pass --resume {where} to continue its run, or --overwrite to replace it"
    )
    print(f"ptc-env train: error: --out {where} {why}", file=sys.stderr)
    return 2


def cmd_train(args: argparse.Namespace) -> int:
    """Train; SIGINT / SIGTERM stop learning at the next step, save a checkpoint and exit 130 / 143 (a second
    signal stops at once; every file is written atomically either way)."""
    import signal

    received: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        if received:
            raise KeyboardInterrupt
        received.append(signum)
        print(
            f"\n{signal.Signals(signum).name}: stopping at the next step and saving (send it again to stop now)",
            file=sys.stderr,
            flush=True,
        )

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        from .rl.train import train

        scenario, env = _train_env(args)
        hp = _parse_hp(args.hp)
        residual, residual_gains = _residual_spec(args.residual)
        try:
            train(
                args.algo,
                scenario=scenario,
                timesteps=None if args.timesteps is None else int(float(args.timesteps)),
                n_envs=args.n_envs,
                seed=args.seed,
                out=args.out,
                residual=residual,
                residual_gains=residual_gains,
                hyperparams=hp,
                resume=args.resume,
                overwrite=args.overwrite,
                allow_pickle=args.trust_pickle,
                stop_requested=lambda: bool(received),
                tensorboard=args.tensorboard,
                progress=not args.no_progress,
                command=shlex.join(["ptc-env", *getattr(args, "argv", sys.argv[1:])]),
                task=args.task,
                features=args.features,
                **env,
            )
        except FileExistsError as exc:
            return _out_exists_error(exc, args.out)
    except KeyboardInterrupt:
        return 128 + (received[0] if received else signal.SIGINT)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    return 128 + received[0] if received else 0


def cmd_tune(args: argparse.Namespace) -> int:
    from .rl.tune import load_space, tune_train

    try:
        tune_train(
            load_space(Path(args.space)),
            out=Path(args.out),
            num_samples=args.samples,
            metric=args.metric,
            mode=args.mode,
            address=args.address,
            num_cpus=args.cpus,
            cpus_per_trial=args.cpus_per_trial,
            overwrite=args.overwrite,
        )
    except ModuleNotFoundError as exc:  # the rllib extra is optional
        if exc.name is None or not exc.name.startswith("ray"):
            raise
        raise _OptionError(f"ptc-env tune needs Ray Tune: pip install 'ptc-env[rl,rllib]' ({exc})") from None
    return 0


def _links_cell(c: Any) -> str:
    """A task's link losses in a few characters: none, i.i.d. p, or outages (fail p, recover r)."""
    p, r = c.get("comm_dropout", 0.0), c.get("comm_recovery")
    if not p:
        return "-"
    return f"drop {p:g}" if r is None else f"outage {p:g}/{r:g}"


def cmd_tasks(args: argparse.Namespace) -> int:
    from ptc_env.tasks import get_task

    if args.json:
        print(json.dumps([get_task(n).as_dict() for n in list_tasks()], indent=2))
        return 0
    rows = {}
    for name in list_tasks():
        t = get_task(name)
        c = t.config
        rows[name] = {
            "trained on": t.train_task if not t.headline else "(itself)",
            "test seeds": f"{t.seed}..{t.seed + t.episodes - 1}",
            "validation seeds": f"{t.validation_seed}..{t.validation_seed + t.validation_episodes - 1}",
            "graph": c["scenario"] + (f" N={c['n_followers']}" if "n_followers" in c else ""),
            "t_f": f"{c['t_f']:g}",
            "dt": f"{c['dt']:g}",
            "physics": f"{c['integrator']}" + (f" x{c['substeps']}" if c.get("substeps", 1) > 1 else ""),
            "comm_delay": str(c["comm_delay"]),
            "links": _links_cell(c),
            "noise": f"{c.get('measurement_noise', 0.0):g}",
            "hold": c.get("input_hold", "v"),
            "disturbance": str(c["disturbance"]),
            "|v| bound": f"{c['action_bound']:g}",
            "description": t.description,
        }
    print(metrics.format_table(rows, index_name="task"))
    return 0


def cmd_evaluate_task(args: argparse.Namespace, tasks: list[str]) -> int:
    """Evaluate on frozen benchmark tasks ``tasks``: a task fixes its env and episodes, so any option that would
    change them is refused rather than silently ignored."""
    from .harness.benchmark import run_benchmark

    given = [f"--{k.replace('_', '-')}" for k in _EVAL_PHYSICS if getattr(args, k, None) is not None]
    if given:
        raise _OptionError(f"--task fixes the environment: {', '.join(given)} cannot be given with it")
    if args.episodes is not None or args.seed is not None:
        raise _OptionError("--task fixes the evaluation episodes: --episodes / --seed cannot be given with it")
    out = Path(args.out)
    for name in tasks:
        where = out / name if len(tasks) > 1 else out
        result = run_benchmark(
            name, args.policy, out=where, figures=not args.no_figures, allow_pickle=args.trust_pickle,
            split=args.split, overwrite=args.overwrite,
        )  # fmt: skip
        print(result.caption() + "\n\n" + result.markdown() + "\n")
        print(
            f"wrote {len(result.files)} files under {where} "
            "(summary.md, summary.csv, summary.json, episodes.csv, figures/)"
        )
    return 0


_EVAL_PHYSICS = _SCENARIO_OPTIONS + ("scenario", "disturbance", "action_bound", "horizon")


def _training_task(args: argparse.Namespace) -> list[str] | None:
    """The task to evaluate learned runs on when neither ``--task`` nor an env option is given: their common
    training task, so that a learned run is evaluated on what it was trained for, never on a silent preset."""
    if args.scenario or not args.policy:
        return None
    from .harness.specs import training_task

    tasks = {t for t in map(training_task, args.policy) if t is not None}
    if len(tasks) > 1:
        raise _OptionError(f"--policy: the runs were trained on different tasks {sorted(tasks)}; pass --task")
    if not tasks or any(getattr(args, k, None) is not None for k in _EVAL_PHYSICS):
        return None
    found = sorted(tasks)
    print(f"(evaluating on the runs' training task {found[0]})")
    return found


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate on tasks (given, or the learned runs' own) or else on scenarios; ``args`` is only read, so the
    parsed command line stays what the user typed."""
    _check_out(args)
    tasks = args.task if args.task is not None else _training_task(args)
    if tasks is not None:
        return cmd_evaluate_task(args, tasks)
    if args.split != "test":
        raise _OptionError("--split chooses a task's seed set: it needs --task")
    if not args.policy:
        raise _OptionError("--policy is required without --task")
    episodes = 20 if args.episodes is None else args.episodes
    seed = 0 if args.seed is None else args.seed
    return _evaluate_scenarios(args, episodes=episodes, seed=seed)


def _evaluate_scenarios(args: argparse.Namespace, *, episodes: int, seed: int) -> int:
    """Evaluate ``--policy`` on ``--scenario`` x ``--disturbance``: ``episodes`` seeded episodes from ``seed``
    (their defaults resolved by :func:`cmd_evaluate`, which leaves ``args`` as parsed)."""
    from .harness.evaluate import evaluate

    cfg: dict[str, Any] = {}
    for name in _SCENARIO_OPTIONS + ("action_bound", "horizon"):
        value = getattr(args, name, None)
        if value is not None:
            cfg[name] = value
    if args.action_bound is not None:
        cfg["normalize_actions"] = False  # scripted policies act in v; the bound is the actuator limit
    result = evaluate(
        args.policy,
        scenario=args.scenario or ["paper_g2"],
        episodes=episodes,
        seed=seed,
        disturbances=args.disturbance or ["none"],
        tol=args.tol,
        out=Path(args.out),
        figures=not args.no_figures,
        allow_pickle=args.trust_pickle,
        overwrite=args.overwrite,
        **cfg,
    )
    print(result.markdown())
    print(
        f"\nwrote {len(result.files)} files under {args.out} "
        "(summary.md, summary.csv, summary.json, episodes.csv, figures/)"
    )
    return 0


# ------------------------------------------------------------------ parser
def _add_workers(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=_COUNT,
        help="processes running independent runs, >= 1 (default: 2, or 1 on one core; 1: in-process)",
    )


def _add_overwrite(p: argparse.ArgumentParser) -> None:
    p.add_argument("--overwrite", action="store_true", help="write into a non-empty --out (else refused, exit 2)")


def _add_simulate_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env simulate``: one scripted policy, one episode, every file of it."""
    p = sub.add_parser("simulate", help="run one policy on a scenario; print metrics, write trajectory + figure")
    add_scenario_args(p)
    p.add_argument(
        "--policy", default="tbg_linear", choices=list_policies(), help="scripted policy (default: tbg_linear)"
    )
    p.add_argument("--disturbance", default="none", choices=DISTURBANCES, help="matched disturbance (default none)")
    p.add_argument("--out", default="results/simulate", help="results folder (default results/simulate)")
    p.add_argument(
        "--animate",
        metavar="PATH",
        help="also write an animation of the episode to PATH: .gif, or .mp4 where ffmpeg is installed",
    )
    _add_overwrite(p)
    p.set_defaults(func=cmd_simulate)


def _add_compare_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env compare``: every scripted policy under each disturbance, on one scenario."""
    p = sub.add_parser("compare", help="every scripted policy on one scenario, with and without disturbance")
    add_scenario_args(p)
    p.add_argument("--policies", nargs="*", choices=list_policies(), help="default: all")
    p.add_argument(
        "--disturbances", nargs="+", default=["none", "paper"], choices=DISTURBANCES,
        help="run every policy under each of these (default: none paper)",
    )  # fmt: skip
    p.add_argument("--out", default="results/compare", help="results folder (default results/compare)")
    p.add_argument("--per-run-figures", action="store_true", help="also one figure per run (policy x disturbance)")
    p.add_argument("--no-figures", action="store_true", help="no figures (tables only)")
    p.add_argument(
        "--trajectories", action="store_true",
        help="also write every run's whole record, trajectories/<policy>__<disturbance>.npz (large at a small dt)",
    )  # fmt: skip
    _add_workers(p)
    _add_overwrite(p)
    p.set_defaults(func=cmd_compare)


def _add_reproduce_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env reproduce``: the paper's simulation section, whole or by experiment."""
    from .harness.reproduce import EXPERIMENTS  # light: the experiments' names

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's simulation section (CSV + PNG)",
        description="The paper's Section 5 (Simulations), reproduced: ``ptc-env reproduce --out DIR [--quick]``.",
    )
    p.add_argument("--out", default="results/reproduce", help="output folder, created (default results/reproduce)")
    p.add_argument("--quick", action="store_true", help="dt = 1e-3 and three points per sweep (a smoke test)")
    p.add_argument("--only", nargs="+", choices=[e[0] for e in EXPERIMENTS], help="run only these experiments")
    p.add_argument("--figures-dir", help="also write the key figures here (e.g. docs/figures)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar and no file list")
    _add_workers(p)
    _add_overwrite(p)
    p.set_defaults(func=cmd_reproduce)


def _add_train_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env train``: the scenario options plus what a run needs; unset values come from the
    hyperparameter file, or with ``--resume`` from the run itself."""
    from .rl.hyperparams import ALGOS  # light: the algorithm names

    p = sub.add_parser(
        "train",
        help="train PPO / SAC / TD3 (shared policy over all followers); writes a run folder",
        description="Train PPO / SAC / TD3 with one policy shared by all followers; writes a run folder. "
        "Ctrl-C (SIGINT) or SIGTERM saves a checkpoint and exits 130 / 143; --resume continues it. "
        "--resume loads an SB3 model.zip, which contains cloudpickle data (loading it can run arbitrary "
        "code): resume only runs from a trusted source.",
    )
    add_scenario_args(p)
    p.set_defaults(scenario=None)  # the hyperparameter file's default_scenario, unless --task
    p.add_argument(
        "--task",
        choices=list_tasks(),
        help="train on this frozen benchmark task (ptc-env tasks) instead of a scenario; no physics options then",
    )
    p.add_argument(
        "--features",
        action="append",
        choices=list(FEATURES),
        help="with --residual: a feature of the agent's own history for the network (repeatable; default from the "
        "hyperparameter file)",
    )
    p.add_argument("--algo", choices=ALGOS, help="SB3 algorithm (default ppo; with --resume, the run's)")
    p.add_argument(
        "--timesteps",
        type=_COUNT,
        help="total slot-steps, >= 1 (default from the hyperparameter file; with --resume, the run's own target); "
        "accepts 6e6",
    )
    p.set_defaults(seed=None)  # 0 for a new run; with --resume, the run's own (a different one is refused)
    p.add_argument("--n-envs", type=_COUNT, help="B simultaneous environments, >= 1 (num_envs = B * N slots)")
    p.add_argument("--out", help="run folder (default runs/<algo>_<scenario>)")
    p.add_argument(
        "--residual",
        help="learn a correction to this scripted policy, with gains if any (tbg_sampled_delay:min_horizon=50)",
    )
    p.add_argument(
        "--action-bound",
        type=_POSITIVE,
        help="actuator bound |v| <= b of the training env, > 0 (default from the file: 10)",
    )
    p.add_argument("--disturbance", choices=DISTURBANCES, help="matched disturbance (default: the scenario's)")
    p.add_argument("--horizon", type=_POSITIVE, help="episode length [s], > 0 (default 1.2 t_f)")
    _add_train_run_args(p)
    p.set_defaults(func=cmd_train)


def _add_train_run_args(p: argparse.ArgumentParser) -> None:
    """``train``'s options about the run rather than its env: overrides, logs, resuming and its safety."""
    p.add_argument(
        "--hp",
        action="append",
        metavar="KEY=VALUE",
        help="hyperparameter override, e.g. --hp n_steps=64 --hp eval.every=1e5 (repeatable)",
    )
    p.add_argument("--tensorboard", action="store_true", help="TensorBoard logs under OUT/logs (needs tensorboard)")
    p.add_argument(
        "--resume",
        help="continue a run in its folder, to its own target (or a new --timesteps): its folder (the newest "
        "checkpoint) or a checkpoint .zip; appends to its logs; its setup is fixed, so --task, --scenario, physics "
        "options, --algo, --residual, --features, --hp, --n-envs, --seed or another --out that differ are refused",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace the run in a non-empty --out (else refused, exit 2)"
    )
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="with --resume: also read an older run's vecnormalize.pkl (a pickle: it can run arbitrary code)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar (evaluations are still printed)")


def _add_evaluate_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env evaluate``: repeatable tasks, policies, scenarios and disturbances (evaluate takes several
    of each, unlike :func:`add_scenario_args`), then the env options."""
    p = sub.add_parser(
        "evaluate",
        help="scripted / zero / random / learned policies on the same seeded episodes",
        description="Scripted / zero / random / learned policies on the same seeded episodes. A learned policy "
        "is a run folder or model.zip of `ptc-env train`: an SB3 model.zip contains cloudpickle data "
        "(loading it can run arbitrary code), so evaluate only runs from a trusted source.",
    )
    p.add_argument(
        "--task",
        action="append",
        choices=list_tasks(),
        help="a frozen benchmark task (ptc-env tasks): its env and episodes, IQM and bootstrap CIs (repeatable; "
        "default: the learned runs' training task, if they have one)",
    )
    p.add_argument(
        "--split",
        choices=ptc_env.tasks.SPLITS,
        default="test",
        help="with --task: the task's seed set: test (what is reported; default) or validation (for tuning and "
        "choosing, never reported)",
    )
    p.add_argument(
        "--policy",
        action="append",
        help="a registered policy (with gains: tbg_sampled_delay:min_horizon=50), 'zero', 'random', a run folder / "
        "model.zip, (with --task) a folder of run folders = the training seeds of one method, or your own "
        "controller's factory MODULE:NAME or FILE.py:NAME (NAME an identifier, no '='; MODULE imported from the "
        "current directory, e.g. examples.my_controller:make_policy; docs/own-controller.md) (repeatable; with "
        "--task the default is every TBG protocol and local comparator; trusted sources only: model.zip holds "
        "cloudpickle data, a factory is your code)",
    )
    p.add_argument(
        "--scenario",
        action="append",
        help="scenario spec, e.g. paper_g2 or ring:n_followers=200,order=3 (repeatable; default paper_g2)",
    )
    p.add_argument(
        "--disturbance",
        action="append",
        help="none | paper | constant | sinusoid | bounded_random (repeatable; default none)",
    )
    p.add_argument("--episodes", type=_COUNT, help="episodes per policy, >= 1 (default 20; a task fixes its own)")
    p.add_argument(
        "--seed", type=_SEED, help="episode k uses seed + k, an integer >= 0 (default 0; a task fixes its own)"
    )
    p.add_argument(
        "--tol", type=_POSITIVE, default=1e-2, help="settling / success tolerance on ||e^f||, > 0 (default 1e-2)"
    )
    _add_evaluate_env_args(p)
    p.add_argument("--no-figures", action="store_true", help="no figures (tables and episode metrics only)")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="load older run folders whose normalization statistics are pickled (trusted runs only)",
    )
    p.add_argument("--out", default="results/evaluate", help="results folder (default results/evaluate)")
    _add_overwrite(p)
    p.set_defaults(func=cmd_evaluate)


def _add_evaluate_env_args(p: argparse.ArgumentParser) -> None:
    """``evaluate``'s env options: those of :func:`add_scenario_args` with no defaults (a learned run's own
    config.yaml fills what is not given), plus the horizon and the actuator bound."""
    p.add_argument(
        "--dt", type=_POSITIVE, help="control period [s], > 0 (paper presets: 1e-4; learned runs: their config.yaml)"
    )
    _add_time_args(p)
    p.add_argument("--horizon", type=_POSITIVE, help="episode length [s], > 0 (default 1.2 t_f)")
    _add_chain_args(p)
    p.add_argument("--substeps", type=int, help="physics steps per control step (default 1)")
    p.add_argument("--action-bound", type=_POSITIVE, help="actuator bound |v| <= b for every policy, > 0")


def _add_tune_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env tune``: a search space over train() and how Ray runs its trials."""
    p = sub.add_parser(
        "tune",
        help="Ray Tune over train(): one run folder per trial (needs ptc-env[rl,rllib])",
        description="Ray Tune over train(): each trial is one run folder <out>/trial_<id>/run; trials run on this "
        "machine unless --address names a Ray cluster. See docs/ecosystem.md.",
    )
    p.add_argument(
        "--space",
        required=True,
        help="YAML/JSON search space over train() arguments (algo, scenario or task, timesteps, n_envs, seed, "
        "residual, features, hyperparams, env); a leaf {grid_search: [...]}, {choice: [...]}, {uniform: [lo, hi]}, "
        "{loguniform: [lo, hi]} or {randint: [lo, hi]} is sampled",
    )
    p.add_argument("--out", default="runs/tune", help="experiment folder (default: %(default)s)")
    p.add_argument("--samples", type=_COUNT, default=1, help="Tune's num_samples, >= 1 (default: %(default)s)")
    p.add_argument(
        "--metric", default="mean_return", help="final-evaluation metric ranking trials (default: %(default)s)"
    )
    p.add_argument("--mode", choices=("max", "min"), default="max", help="maximize or minimize --metric (default: max)")
    p.add_argument("--address", help="a running Ray cluster ('auto', 'ray://head:10001'); default: Ray on this machine")
    p.add_argument("--cpus", type=_COUNT, help="CPUs of the local Ray, >= 1 (default: all; ignored with --address)")
    p.add_argument("--cpus-per-trial", type=_POSITIVE, default=1.0, help="CPUs per trial, > 0 (default: %(default)s)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier experiment in --out")
    p.set_defaults(func=cmd_tune)


def _add_tasks_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env tasks``: the frozen benchmark tasks, as a table or as JSON."""
    p = sub.add_parser(
        "tasks", help="list the frozen benchmark tasks", description="The benchmark tasks (ptc_env.tasks)."
    )
    p.add_argument("--json", action="store_true", help="the full definitions as JSON")
    p.set_defaults(func=cmd_tasks)


def _add_benchmark_parser(sub: argparse._SubParsersAction[_Parser]) -> None:
    """``ptc-env benchmark``: the headline pipeline (:mod:`baselines.harness.headline`)."""
    p = sub.add_parser(
        "benchmark",
        help="the headline benchmark: every task, scripted and learned rows (train first with --train)",
        description="Evaluate the shipped runs (or retrain them) and every scripted row on every task's test "
        "episodes; tables, figures, and in the shipped results folder the docs pages and the README's results.",
    )
    p.add_argument(
        "--tasks", nargs="+", choices=list_tasks(), metavar="TASK", help="only these tasks (default: every task)"
    )
    p.add_argument("--train", action="store_true", help="(re)train the methods of the training plan first")
    p.add_argument("--methods", nargs="+", help="with --train: only these methods of the training plan")
    p.add_argument("--seeds", nargs="+", type=_SEED, help="with --train: only these seeds (default 0 1 2)")
    p.add_argument("--no-eval", action="store_true", help="with --train: train only, evaluate nothing")
    p.add_argument("--quick", action="store_true", help="one seed, small budgets, 20 episodes, the disturbed task")
    p.add_argument("--runs", default="benchmarks/results/runs", help="the run folders (default: the shipped ones)")
    p.add_argument("--out", default="results/benchmark", help="results folder (default results/benchmark)")
    p.add_argument("--overwrite", action="store_true", help="replace the results in a non-empty --out")
    p.add_argument("--replot", action="store_true", help="only draw the figures and write the tables of --out again")
    p.set_defaults(func=cmd_benchmark)


def cmd_benchmark(args: argparse.Namespace) -> int:
    from .harness import headline

    try:
        headline.check_methods(args.methods)  # the library's one check, in the option's name
    except ValueError as exc:
        raise _OptionError(f"--{exc}") from None
    if (args.methods or args.seeds or args.no_eval) and not args.train:
        raise _OptionError("--methods, --seeds and --no-eval choose what --train trains: give --train too")
    if not args.replot and not args.no_eval:  # --replot rewrites the folder's own files
        _check_out(args)
    headline.run(
        tasks=args.tasks, out=Path(args.out), runs=Path(args.runs), train=args.train, methods=args.methods,
        seeds=args.seeds, evaluate=not args.no_eval, quick=args.quick, replot_only=args.replot,
        overwrite=args.overwrite,
    )  # fmt: skip
    return 0


# The subcommands in the order ``ptc-env --help`` lists them.
_SUBCOMMANDS = (
    _add_simulate_parser,
    _add_compare_parser,
    _add_reproduce_parser,
    _add_train_parser,
    _add_evaluate_parser,
    _add_benchmark_parser,
    _add_tune_parser,
    _add_tasks_parser,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``ptc-env`` parser: every subcommand and flag; ``args.func(args)`` runs the command."""
    parser = _Parser(prog="ptc-env", description=__doc__.split("\n\n")[0])
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand. An error is one line on stderr naming the option (exit code 2); ``--debug``
    shows the traceback instead."""
    args = build_parser().parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)  # what command.txt records
    new_out = _new_folders(getattr(args, "out", None))
    try:
        with contextlib.ExitStack() as args.out_locks:  # the --out locks that _check_out takes, released here
            return args.func(args)
    except KeyboardInterrupt:
        print(f"ptc-env {args.command}: interrupted", file=sys.stderr)
        return 130
    except ImportError as exc:
        hint = missing_dependency(exc)
        if args.debug or hint is None:
            raise
        _remove_if_empty(new_out)
        print(f"ptc-env {args.command}: error: {hint}", file=sys.stderr)
        return 2
    except (_OptionError, ValueError, TypeError, OSError, zipfile.BadZipFile, KeyError) as exc:
        if args.debug:
            raise
        _remove_if_empty(new_out)
        print(f"ptc-env {args.command}: error: {_one_line(exc)} (--debug shows the traceback)", file=sys.stderr)
        return 2


def _new_folders(out: str | None) -> list[Path]:
    """The folders that writing ``out`` would create, deepest first: a failed command removes those it left
    empty, so an error leaves nothing behind."""
    if out is None:
        return []
    path, new = Path(out).absolute(), []
    while not path.exists() and path != path.parent:
        new.append(path)
        path = path.parent
    return new


def _remove_if_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            folder.rmdir()  # only an empty folder: results written before the error stay
        except OSError:
            return


if __name__ == "__main__":
    sys.exit(main())
