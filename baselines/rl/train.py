"""Train PPO / SAC / TD3 on ptc-env with one shared policy for every follower (parameter sharing).

    ptc-env train --algo ppo --scenario paper_g2 --timesteps 6e6 --n-envs 16 --seed 0 --out runs/ppo_g2
    ptc-env train --algo ppo --residual tbg_linear --out runs/ppo_res        # learn a correction to a protocol
    ptc-env train --resume runs/ppo_g2/checkpoints/rl_model_1000000_steps.zip --timesteps 8e6

or ``train("ppo", scenario="paper_g2", timesteps=..., out="runs/x", **env_config) -> Path``.

The training env is a :class:`~baselines.rl.PTCVecEnv` (B environments x N followers = B N slots), under
``VecMonitor`` and ``VecNormalize`` (observations and rewards). Actions are normalized by the env itself
(``normalize_actions=True``, v = action_bound * a) with the finite ``action_bound`` of the hyperparameter
file's ``env`` section (the physical default is inf: no saturation, as in the paper).

Hyperparameters come from the versioned ``hyperparams/<algo>.yaml`` (``default`` section, then the
scenario's section, then ``hyperparams=...``, then the env keyword arguments); the resolved values, the
rebuildable env keyword arguments, the observation layout and the package versions go into the run's
``config.yaml``. Every run folder holds model.zip, vecnormalize.pkl, config.yaml, command.txt,
evaluations.csv / eval.json (periodic and final deterministic evaluations on fixed seeds), logs/ (SB3's
progress.csv, TensorBoard if requested and installed), checkpoints/ and best_model.zip.

Torch runs on one thread by default: the simulator and the learner each want a core, and for these
small networks a second torch thread does not pay for the core it takes from the simulator (see
docs/measurements.md; ``torch_threads`` in the hyperparameter file changes it).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import shlex
import sys
import time
from collections.abc import Mapping
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ALGOS",
    "train",
    "load_hyperparams",
    "algo_class",
    "make_train_env",
    "env_config_from_kwargs",
    "evaluate_model",
    "add_subcommand",
]

ALGOS = ("ppo", "sac", "td3")
HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
_SECTIONS = (
    "default_scenario",
    "timesteps",
    "n_envs",
    "torch_threads",
    "env",
    "normalize",
    "residual_scale",
    "eval",
    "checkpoint_every",
    "algo",
)


# ------------------------------------------------------------------ hyperparameters
def _deep_merge(base: dict, extra: Mapping) -> dict:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _nest(flat: Mapping[str, Any]) -> dict:
    """``{"algo.n_steps": 64, "learning_rate": 1e-3, "eval": {...}}`` -> nested sections; names that are not
    a section go to ``algo`` (the SB3 constructor's keyword arguments)."""
    out: dict = {}
    for key, value in flat.items():
        parts = key.split(".")
        if parts[0] not in _SECTIONS:
            parts = ["algo"] + parts
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if isinstance(value, Mapping) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]] = _deep_merge(node[parts[-1]], value)
        else:
            node[parts[-1]] = value
    return out


def load_hyperparams(
    algo: str, scenario: str | None = None, overrides: Mapping[str, Any] | None = None, path: str | Path | None = None
) -> dict[str, Any]:
    """Resolved hyperparameters: ``default`` <- ``scenarios[scenario]`` <- ``overrides`` (see :func:`_nest`).

    The result holds ``version`` and ``file`` besides the sections, and ``scenario`` (the given one or the
    file's ``default_scenario``)."""
    import yaml

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
    file = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yaml"
    with open(file) as fh:
        doc = yaml.safe_load(fh)
    if "version" not in doc or "default" not in doc:
        raise ValueError(f"{file}: a hyperparameter file needs 'version' and 'default' keys")
    hp = copy.deepcopy(doc["default"])
    scenario = scenario or hp.get("default_scenario", "paper_g2")
    hp = _deep_merge(hp, (doc.get("scenarios") or {}).get(scenario) or {})
    if overrides:
        hp = _deep_merge(hp, _nest(overrides))
    hp["version"] = doc["version"]
    hp["file"] = file.name
    hp["scenario"] = scenario
    return hp


def algo_class(algo: str) -> type:
    import stable_baselines3 as sb3

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {algo!r}")
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def _algo_kwargs(algo_hp: Mapping[str, Any], num_envs: int) -> dict[str, Any]:
    """SB3 constructor arguments from the YAML's ``algo`` section (strings -> torch / SB3 objects)."""
    import torch.nn as nn

    kw = copy.deepcopy(dict(algo_hp))
    kw.pop("policy", None)
    pk = kw.get("policy_kwargs") or {}
    act = pk.get("activation_fn")
    if isinstance(act, str):
        acts = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU, "gelu": nn.GELU}
        if act.lower() not in acts:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {list(acts)}; got {act!r}")
        pk["activation_fn"] = acts[act.lower()]
    if pk:
        kw["policy_kwargs"] = pk
    noise = kw.pop("action_noise", None)
    if noise:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        cls = {"normal": NormalActionNoise, "ou": OrnsteinUhlenbeckActionNoise}[noise.get("type", "normal")]
        kw["action_noise"] = cls(mean=np.zeros(1), sigma=float(noise.get("sigma", 0.1)) * np.ones(1))
    if "batch_size" in kw and "n_steps" in kw:  # PPO: a minibatch no larger than the rollout
        kw["batch_size"] = int(min(kw["batch_size"], kw["n_steps"] * num_envs))
    return kw


# ------------------------------------------------------------------ env config (YAML round trip)
def _plain(value: Any) -> Any:
    """A YAML-safe copy (numpy -> lists, tuples -> lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def _kwargs_for_yaml(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Env keyword arguments that ``ptc_env.make_config`` can rebuild from YAML (names, numbers, lists)."""
    from ptc_env.disturbances import Disturbance
    from ptc_env.reward import RewardConfig

    out: dict[str, Any] = {}
    for k, v in kwargs.items():
        if k == "reward" and isinstance(v, RewardConfig):
            if v.fn is not None:
                raise ValueError("a reward with a custom fn cannot be saved in config.yaml; use the weights")
            v = {f.name: getattr(v, f.name) for f in fields(v) if f.name != "fn"}
        elif k == "disturbance" and isinstance(v, Disturbance):
            if not is_dataclass(v):
                raise ValueError(f"disturbance {v!r} cannot be saved in config.yaml; use a name or a dataclass one")
            v = {"name": v.name, **asdict(v)}
        elif callable(v) and not isinstance(v, (str, bytes)):
            raise ValueError(f"env option {k}={v!r} (a callable) cannot be saved in config.yaml")
        elif hasattr(v, "adjacency"):
            raise ValueError(f"env option {k}: pass a graph preset name, not a Graph object, to train()")
        out[k] = _plain(v)
    return out


def env_config_from_kwargs(kwargs: Mapping[str, Any]):
    """``ptc_env.make_config`` of saved (YAML) env keyword arguments: reward and disturbance dicts rebuilt."""
    import ptc_env
    from ptc_env.disturbances import _NAMED
    from ptc_env.reward import RewardConfig

    kw = dict(kwargs)
    if isinstance(kw.get("reward"), Mapping):
        kw["reward"] = RewardConfig(**kw["reward"])
    dist = kw.get("disturbance")
    if isinstance(dist, Mapping):
        d = dict(dist)
        kw["disturbance"] = _NAMED[d.pop("name")](**d)
    for key in ("initial_range",):
        if isinstance(kw.get(key), list):
            kw[key] = tuple(kw[key])
    if isinstance(kw.get("initial_state"), list):
        kw["initial_state"] = np.asarray(kw["initial_state"], dtype=float)
    if isinstance(kw.get("leader_state"), list):
        kw["leader_state"] = np.asarray(kw["leader_state"], dtype=float)
    return ptc_env.make_config(**kw)


def _resolved(cfg) -> dict[str, Any]:
    """What the env actually is (informational; the rebuild uses the keyword arguments)."""
    return _plain(
        {
            "scenario": cfg.scenario,
            "n_followers": cfg.n_followers,
            "order": cfg.order,
            "t_f": cfg.t_f,
            "dt": cfg.dt,
            "substeps": cfg.substeps,
            "integrator": cfg.integrator,
            "horizon": cfg.horizon,
            "max_steps": cfg.max_steps,
            "comm_delay": cfg.comm_delay,
            "disturbance": cfg.disturbance.name,
            "initial_state": cfg.initial_state if isinstance(cfg.initial_state, str) else "array/callable",
            "initial_range": list(cfg.initial_range),
            "action_mode": cfg.action_mode,
            "action_bound": cfg.action_bound,
            "normalize_actions": cfg.normalize_actions,
            "observation_fields": list(cfg.observation_fields),
            "obs_dtype": cfg.obs_dtype,
            "reward": {f.name: getattr(cfg.reward, f.name) for f in fields(cfg.reward) if f.name != "fn"},
            "graph": {"adjacency": cfg.graph.adjacency, "leader_weights": cfg.graph.leader_weights},
            "divergence_bound": cfg.divergence_bound,
        }
    )


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import ptc_env

    return {
        "ptc_env": ptc_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": str(torch.__version__),
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "python": sys.version.split()[0],
    }


# ------------------------------------------------------------------ envs
def make_train_env(config, n_envs: int, seed: int | None, residual: Mapping[str, Any] | None = None):
    """The raw (unnormalized) training env: a PTCVecEnv, wrapped in ResidualVecEnv for residual runs."""
    from .learned import ResidualVecEnv
    from .vec_env import PTCVecEnv

    venv = PTCVecEnv(config, n_envs=n_envs, seed=seed)
    if residual:
        venv = ResidualVecEnv(venv, residual["base"], float(residual["scale"]), residual.get("gains") or None)
    return venv


def evaluate_model(model: Any, raw_env: Any, vecnorm: Any | None, seed: int) -> dict[str, Any]:
    """Deterministic episodes of ``model`` on ``raw_env`` (B = episodes environments, replayed from ``seed``).

    Observations are normalized with ``vecnorm``'s current statistics (not updated). Per episode: the
    return summed over agents (as :func:`ptc_env.metrics.episode_return`), ||e^f(t_f)|| and divergence."""
    N = raw_env.config.n_followers
    B = raw_env.num_envs // N
    cfg = raw_env.config
    k_f = int(round(cfg.t_f / cfg.dt))
    raw_env.seed(seed)
    obs = raw_env.reset()
    ret = np.zeros(B)
    alive = np.ones(B, dtype=bool)
    e_tf = np.full(B, np.nan)
    for k in range(cfg.max_steps):
        o = vecnorm.normalize_obs(obs) if vecnorm is not None and vecnorm.norm_obs else obs
        a, _ = model.predict(o, deterministic=True)
        obs, r, done, infos = raw_env.step(a)
        ret += np.where(alive, r.reshape(B, N).sum(axis=1), 0.0)
        done_env = done.reshape(B, N)[:, 0]
        if k + 1 == k_f:  # ||e^f(t_f)||: the simulator's error, or the episode-end infos of a finished env
            e = raw_env.sim.e
            e_tf = np.sqrt((e * e).sum(axis=(1, 2)))
            for b in np.flatnonzero(done_env):
                e_tf[b] = math.sqrt(sum(infos[b * N + i]["error_norm"] ** 2 for i in range(N)))
        alive &= ~(done_env & (k + 1 < cfg.max_steps))  # done before the horizon: diverged
    diverged = ~alive
    e_tf[diverged] = np.inf
    return {
        "episodes": B,
        "seed": seed,
        "mean_return": float(ret.mean()),
        "std_return": float(ret.std()),
        "mean_e_tf": float(np.mean(e_tf)),
        "median_e_tf": float(np.median(e_tf)),
        "diverged": float(diverged.mean()),
        "returns": ret.tolist(),
        "e_tf": e_tf.tolist(),
    }


def _callbacks():
    """SB3 callback classes (defined lazily: SB3 is imported only when training)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ProgressBar(BaseCallback):
        """tqdm progress over timesteps (SB3's own bar needs rich, which may be missing)."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = total
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=self.total,
                initial=self.num_timesteps,
                unit="step",
                unit_scale=True,
                dynamic_ncols=True,
                desc="train",
            )
            self._last = self.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self._last)
            self._last = self.num_timesteps
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class PTCEval(BaseCallback):
        """Every ``every`` timesteps (and at the start): deterministic episodes on fixed seeds, with the
        training normalization statistics; rows appended to evaluations.csv; best model kept."""

        def __init__(self, raw_env: Any, seed: int, every: int, out: Path, verbose: int = 1) -> None:
            super().__init__(verbose)
            self.raw_env, self.seed, self.every, self.out = raw_env, seed, max(int(every), 1), out
            self.best = -math.inf
            self._next = 0
            self.history: list[dict[str, Any]] = []

        def _evaluate(self) -> None:
            vecnorm = self.model.get_vec_normalize_env()
            res = evaluate_model(self.model, self.raw_env, vecnorm, self.seed)
            row = {
                "timesteps": int(self.num_timesteps),
                "wall_s": round(time.time() - self._t0, 2),
                **{k: res[k] for k in ("mean_return", "std_return", "mean_e_tf", "median_e_tf", "diverged")},
            }
            self.history.append(row)
            csv = self.out / "evaluations.csv"
            new = not csv.exists()
            with open(csv, "a") as fh:
                if new:
                    fh.write(",".join(row) + "\n")
                fh.write(",".join(repr(v) if isinstance(v, float) else str(v) for v in row.values()) + "\n")
            for k in ("mean_return", "mean_e_tf", "diverged"):
                self.logger.record(f"eval/{k}", row[k])
            if row["mean_return"] > self.best:
                self.best = row["mean_return"]
                self.model.save(self.out / "best_model.zip")
                if vecnorm is not None:
                    vecnorm.save(str(self.out / "best_vecnormalize.pkl"))
            if self.verbose:
                from tqdm.auto import tqdm

                tqdm.write(
                    f"[eval] t={row['timesteps']:>9d}  return {row['mean_return']:10.3f} +- "
                    f"{row['std_return']:.3f}   ||e(t_f)|| median {row['median_e_tf']:.3g}   "
                    f"diverged {row['diverged']:.2f}"
                )

        def _on_training_start(self) -> None:
            self._t0 = time.time()
            self._next = self.num_timesteps
            if self.out.joinpath("evaluations.csv").exists():  # resumed: keep the best so far
                try:
                    import csv as _csv

                    with open(self.out / "evaluations.csv") as fh:
                        self.best = max(float(r["mean_return"]) for r in _csv.DictReader(fh))
                except (ValueError, KeyError):
                    pass
            self._evaluate()
            self._next = self.num_timesteps + self.every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._evaluate()
                self._next += self.every * max(1, (self.num_timesteps - self._next) // self.every + 1)
            return True

    return ProgressBar, PTCEval


# ------------------------------------------------------------------ train
def train(
    algo: str = "ppo",
    scenario: str | None = None,
    timesteps: int | None = None,
    n_envs: int | None = None,
    seed: int = 0,
    out: str | Path | None = None,
    residual: str | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    *,
    resume: str | Path | None = None,
    tensorboard: bool = False,
    progress: bool = True,
    verbose: int = 1,
    command: str | None = None,
    residual_gains: Mapping[str, Any] | None = None,
    **env_config: Any,
) -> Path:
    """Train ``algo`` on ``scenario`` and write the run folder ``out``; returns ``out``.

    Args:
        algo: ``ppo``, ``sac`` or ``td3``.
        scenario: a ptc-env scenario (default: the hyperparameter file's ``default_scenario``).
        timesteps: total slot-steps (SB3 timesteps = control steps x B x N); when resuming, the total to
            reach (the run continues from the checkpoint's count).
        n_envs: B (default from the file).
        seed: seeds torch / numpy / SB3 (``set_random_seed``) and the envs (env b gets seed + b).
        out: the run folder (default ``runs/<algo>_<scenario>``; the checkpoint's run when resuming).
        residual: a scripted policy name: learn a correction to it (see :mod:`baselines.rl.learned`).
        hyperparams: overrides, nested (``{"algo": {"n_steps": 64}}``) or flat / dotted
            (``{"n_steps": 64, "eval.every": 1000}``); plain names go to the SB3 constructor.
        resume: a checkpoint (``checkpoints/rl_model_X_steps.zip``) or run folder: load the model and its
            normalization and continue ``learn(reset_num_timesteps=False)``; algo, env and hyperparameters
            come from the saved config.yaml.
        tensorboard: also log to ``out/logs`` for TensorBoard (skipped with a message if not installed).
        env_config: env options on top of the file's ``env`` section (``dt``, ``action_bound``,
            ``disturbance``, ``reward`` (a RewardConfig or a dict of weights), ...).
    """
    import torch
    import yaml
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from .learned import find_run_files, load_run_config

    t_start = time.time()
    resume_files = None
    if resume is not None:
        resume_files = find_run_files(resume)
        saved = load_run_config(resume_files[2])
        if algo != saved["algo"] and algo != "ppo":
            raise ValueError(f"--resume: the checkpoint is a {saved['algo']} run, not {algo}")
        algo = saved["algo"]
        hp = saved["hyperparams"]
        if hyperparams:
            hp = _deep_merge(hp, _nest(hyperparams))
        env_kwargs = (
            _deep_merge(saved["env"]["kwargs"], _kwargs_for_yaml(env_config)) if env_config else saved["env"]["kwargs"]
        )
        res_cfg = saved.get("residual")
        seed = saved["seed"] if seed == 0 else seed
        n_envs = n_envs or saved["n_envs"]
        run_dir = resume_files[2].parent
        out = Path(out) if out is not None else run_dir
    else:
        hp = load_hyperparams(algo, scenario, hyperparams)
        env_kwargs = {
            "scenario": hp["scenario"],
            **_kwargs_for_yaml(hp.get("env") or {}),
            **_kwargs_for_yaml(env_config),
        }
        res_cfg = None
        if residual:
            res_cfg = {
                "base": residual,
                "scale": float(hp.get("residual_scale", 2.0)),
                "gains": _plain(dict(residual_gains or {})),
            }
        out = Path(out) if out is not None else Path("runs") / f"{algo}_{hp['scenario']}"
    if res_cfg:
        from ..registry import fields_for

        fields_needed = fields_for([res_cfg["base"]], tuple(env_kwargs.get("observation_fields") or ()) or None)
        env_kwargs["observation_fields"] = list(fields_needed)
    timesteps = int(float(timesteps if timesteps is not None else hp["timesteps"]))
    n_envs = int(n_envs or hp["n_envs"])
    cfg = env_config_from_kwargs(env_kwargs)
    if not (cfg.normalize_actions and math.isfinite(cfg.action_bound)):
        raise ValueError("training needs normalize_actions=True and a finite action_bound (e.g. action_bound=10)")

    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(hp.get("torch_threads", 1)))
    set_random_seed(seed)

    raw = make_train_env(cfg, n_envs, seed, res_cfg)
    venv = VecMonitor(raw)
    norm = dict(hp.get("normalize") or {})
    cls = algo_class(algo)
    algo_hp = dict(hp["algo"])
    if resume_files is not None:
        venv = VecNormalize.load(str(resume_files[1]), venv)
        venv.training = True
        model = cls.load(str(resume_files[0]), env=venv, device="cpu")
    else:
        venv = VecNormalize(
            venv,
            norm_obs=norm.get("norm_obs", True),
            norm_reward=norm.get("norm_reward", True),
            clip_obs=float(norm.get("clip_obs", 10.0)),
            clip_reward=float(norm.get("clip_reward", 10.0)),
            gamma=float(algo_hp.get("gamma", 0.99)),
        )
        model = cls(
            algo_hp.get("policy", "MlpPolicy"),
            venv,
            seed=seed,
            device="cpu",
            verbose=0,
            **_algo_kwargs(algo_hp, venv.num_envs),
        )
    formats = ["csv"]
    if tensorboard:
        try:
            import torch.utils.tensorboard  # noqa: F401

            formats.append("tensorboard")
        except ImportError:
            print("(tensorboard is not installed: no TensorBoard logs; pip install tensorboard)")
    model.set_logger(configure(str(out / "logs"), formats))

    layout = raw.observation_layout if hasattr(raw, "observation_layout") else raw.venv.observation_layout
    run_config = {
        "algo": algo,
        "seed": seed,
        "timesteps": timesteps,
        "n_envs": n_envs,
        "num_slots": venv.num_envs,
        "residual": res_cfg,
        "env": {"kwargs": env_kwargs, "resolved": _resolved(cfg)},
        "observation": {
            "fields": list(layout.fields),
            "size": layout.size,
            "slices": {k: [s.start, s.stop] for k, s in layout.slices.items()},
        },
        "hyperparams": hp,
        "hyperparams_file": hp.get("file"),
        "hyperparams_version": hp.get("version"),
        "versions": _versions(),
        "resumed_from": str(resume) if resume is not None else None,
    }
    (out / "config.yaml").write_text(yaml.safe_dump(_plain(run_config), sort_keys=False))
    if command is None:
        command = (
            shlex.join(sys.argv)
            if Path(sys.argv[0]).name in ("ptc-env", "cli.py")
            else (
                f"# python API ({shlex.join(sys.argv)})\n"
                f"train({algo!r}, scenario={cfg.scenario!r}, timesteps={timesteps}, "
                f"n_envs={n_envs}, seed={seed}, out={str(out)!r}, residual={residual!r}, "
                f"hyperparams={dict(hyperparams or {})!r}"
                + "".join(f", {k}={v!r}" for k, v in env_config.items())
                + ")"
            )
        )
    with open(out / "command.txt", "a" if resume is not None else "w") as fh:
        fh.write(command + "\n")

    ev = dict(hp.get("eval") or {})
    eval_raw = make_train_env(cfg, int(ev.get("episodes", 16)), None, res_cfg)
    ProgressBar, PTCEval = _callbacks()
    evaluator = PTCEval(eval_raw, int(ev.get("seed", 10_000)), int(float(ev.get("every", 250_000))), out, verbose)
    callbacks = [evaluator]
    ckpt_every = int(float(hp.get("checkpoint_every", 0) or 0))
    if ckpt_every > 0:
        from stable_baselines3.common.callbacks import CheckpointCallback

        callbacks.append(
            CheckpointCallback(
                max(ckpt_every // venv.num_envs, 1),
                str(out / "checkpoints"),
                name_prefix="rl_model",
                save_vecnormalize=True,
            )
        )
    remaining = timesteps - model.num_timesteps if resume_files is not None else timesteps
    if progress:
        callbacks.append(ProgressBar(timesteps))
    t0 = time.time()
    start_steps = model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=resume_files is None)
    train_s = time.time() - t0
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    final = evaluate_model(model, eval_raw, venv, int(ev.get("seed", 10_000)))
    summary = {
        "final_eval": final,
        "history": evaluator.history,
        "num_timesteps": int(model.num_timesteps),
        "train_seconds": round(train_s, 2),
        "total_seconds": round(time.time() - t_start, 2),
        "fps": round((model.num_timesteps - start_steps) / max(train_s, 1e-9), 1),
    }
    (out / "eval.json").write_text(json.dumps(summary, indent=2))
    if verbose:
        print(
            f"trained {algo} for {model.num_timesteps} timesteps in {train_s:.0f} s ({summary['fps']:.0f} steps/s); "
            f"final eval return {final['mean_return']:.3f}, median ||e(t_f)|| {final['median_e_tf']:.3g}\n"
            f"run folder: {out}"
        )
    venv.close()
    return out


# ------------------------------------------------------------------ CLI
def _parse_hp(items: list[str] | None) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"--hp expects key=value, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def cmd_train(args: argparse.Namespace) -> int:
    from ..cli import scenario_config

    env = scenario_config(args)
    scenario = env.pop("scenario")
    if args.action_bound is not None:
        env["action_bound"] = args.action_bound
    if args.disturbance is not None:
        env["disturbance"] = args.disturbance
    if args.horizon is not None:
        env["horizon"] = args.horizon
    hp = _parse_hp(args.hp)
    train(
        args.algo,
        scenario=scenario,
        timesteps=None if args.timesteps is None else int(float(args.timesteps)),
        n_envs=args.n_envs,
        seed=args.seed,
        out=args.out,
        residual=args.residual,
        hyperparams=hp,
        resume=args.resume,
        tensorboard=args.tensorboard,
        progress=not args.no_progress,
        command=shlex.join(["ptc-env"] + sys.argv[1:]),
        **env,
    )
    return 0


def add_subcommand(subparsers: Any) -> None:
    """``ptc-env train``: see the module docstring."""
    from ..cli import add_scenario_args

    p = subparsers.add_parser(
        "train", help="train PPO / SAC / TD3 (shared policy over all followers); writes a run folder"
    )
    add_scenario_args(p)
    p.add_argument("--algo", default="ppo", choices=ALGOS)
    p.add_argument("--timesteps", help="total slot-steps (default from the hyperparameter file); accepts 6e6")
    p.add_argument("--n-envs", type=int, help="B simultaneous environments (num_envs = B * N slots)")
    p.add_argument("--out", help="run folder (default runs/<algo>_<scenario>)")
    p.add_argument("--residual", help="learn a correction to this scripted policy (e.g. tbg_robust, tbg_linear)")
    p.add_argument(
        "--action-bound", type=float, help="actuator bound |v| <= b of the training env (default from the file: 10)"
    )
    p.add_argument("--disturbance", choices=["none", "paper", "constant", "sinusoid", "bounded_random"])
    p.add_argument("--horizon", type=float, help="episode length [s] (default 1.2 t_f)")
    p.add_argument(
        "--hp",
        action="append",
        metavar="KEY=VALUE",
        help="hyperparameter override, e.g. --hp n_steps=64 --hp eval.every=1e5 (repeatable)",
    )
    p.add_argument("--tensorboard", action="store_true", help="TensorBoard logs under OUT/logs (needs tensorboard)")
    p.add_argument("--resume", help="continue from a checkpoint .zip (its vecnormalize .pkl and the run's config.yaml)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train)
