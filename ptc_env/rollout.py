"""Run a policy for whole episodes and keep everything the metrics and figures need.

``rollout(env, policy, seed=s)`` runs one episode; ``rollouts(env, policy, seeds)`` runs one episode per
seed *together*, as one batch of ``len(seeds)`` environments built from ``env``'s configuration, and
returns one :class:`~ptc_env.trajectory.Trajectory` per seed. Element k equals
``rollout(env, policy, seed=seeds[k])`` bit for bit for a policy whose rows are independent (every
scripted protocol): the physics of one environment does not depend on the batch size, and the policy
sees the same observation rows.

A policy is either

* an *array policy*: it has SB3's ``predict(observation, state=None, episode_start=None,
  deterministic=True) -> (actions, state)``, mapping the stacked observation rows of all B N agents,
  ``(B N, d)`` with row ``b N + i`` = agent i of environment b, to actions ``(B N, 1)``, row by row; or
* a *dict policy*: a callable mapping the observation dict of one environment to its action dict (run
  one environment at a time, through the ParallelEnv's API; in a list of policies, the array policies
  still share one batch).

Before each episode (batch) ``policy.reset()`` is called if it exists, and ``policy.seed_episodes(seeds)``
with the batch's seeds if it exists (per-episode random streams). A policy keeps per-agent memory per row.

``rollouts`` also takes one policy per seed: ``rollouts(env, [p, q, r], [0, 0, 0])`` runs three policies on
the same seeded episode in one batch (each policy acts on its own environments' rows only), which is how a
comparison puts every policy on the same task at the cost of one simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from .batch_env import BatchEnv
from .config import EnvConfig
from .env import PrescribedTimeConsensusEnv
from .records import check_record, prefault, record
from .trajectory import BLOCK_ENTRIES, Trajectory

__all__ = ["rollout", "rollouts", "Policy"]

Policy = Callable[[Mapping[str, np.ndarray]], Mapping[str, Any]]
R = TypeVar("R")


def _is_array_policy(policy: Any) -> bool:
    return callable(getattr(policy, "predict", None))


def _x0(options: Mapping[str, Any] | None) -> np.ndarray | None:
    if not options:
        return None
    unknown = sorted(map(str, set(options) - {"initial_state"}))
    if unknown:
        raise ValueError(f"options: unknown key(s) {unknown}; allowed: ['initial_state']")
    return np.asarray(options["initial_state"], dtype=float) if "initial_state" in options else None


def rollout(
    env: PrescribedTimeConsensusEnv,
    policy: Any,
    *,
    seed: int | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
) -> Trajectory:
    """Reset ``env`` (with ``seed``), call ``policy.reset()`` if it has one, and step until the episode ends.

    An array policy runs on the env's own simulator without dicts (the env's episode is then over:
    ``env.agents`` is empty); a dict policy, or an env with a ``render_mode`` (which records its history
    step by step), goes through ``env.step``. Returns a :class:`Trajectory` sampled at every control step;
    ``max_steps`` stops early (the trajectory then ends before the horizon).
    """
    if env.render_mode is None and _is_array_policy(policy):
        env.reset(seed=seed, options=options)  # validates seed and options, seeds the generator
        traj = _run(env.batch, policy, None if seed is None else [seed], None, max_steps, already_reset=True)[0]
        env.agents = []
        return traj
    return _dict_rollout(env, policy, seed=seed, options=options, max_steps=max_steps)


def rollouts(
    env: PrescribedTimeConsensusEnv | EnvConfig,
    policy: Any,
    seeds: Sequence[int],
    *,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = None,
    max_steps: int | None = None,
    reduce: Callable[[Trajectory], R] | None = None,
    max_batch: int | None = None,
) -> list[Trajectory] | list[R]:
    """One episode per seed, run together in batches; one :class:`Trajectory` per seed (module docstring).

    Args:
        env: the env (or its :class:`EnvConfig`) whose configuration every episode uses; it is not stepped.
        policy: an array policy (or a dict policy, which is run one episode at a time).
        seeds: one seed per episode; episode k replays ``env.reset(seed=seeds[k])``.
        options: reset options for every episode (``{"initial_state": (N, n)}``), or a list with one
            dict (or None) per seed.
        max_steps: stop every episode after this many control steps.
        reduce: if given, each trajectory is mapped through it (e.g. ``ptc_env.metrics.summarize``) and
            dropped, so memory holds one batch of trajectories at a time; returns the reduced values.
        max_batch: at most this many episodes per batch (default: all at once, or 16 with ``reduce``).
    """
    config = env if isinstance(env, EnvConfig) else env.config
    seeds = [int(s) for s in seeds]
    if not seeds:
        return []
    if isinstance(policy, (list, tuple)):
        policies = list(policy)
        if len(policies) != len(seeds):
            raise ValueError(f"policy: one policy, or one per seed ({len(seeds)}); got {len(policies)}")
    else:
        policies = [policy] * len(seeds)
    if options is None or isinstance(options, Mapping):
        per_seed = [options] * len(seeds)
    else:
        per_seed = list(options)
        if len(per_seed) != len(seeds):
            raise ValueError(f"options: one entry per seed ({len(seeds)}); got {len(per_seed)}")
    x0s = [_x0(o) for o in per_seed]
    if max_batch is None:
        max_batch = 16 if reduce is not None else len(seeds)
    out: list[Any] = [None] * len(seeds)
    dict_ids = [k for k, p in enumerate(policies) if not _is_array_policy(p)]
    if dict_ids:  # dict policies run one episode at a time through the ParallelEnv
        single = PrescribedTimeConsensusEnv(config.replace(render_mode=None) if config.render_mode else config)
        for k in dict_ids:
            o = per_seed[k]
            traj = _dict_rollout(
                single, policies[k], seed=seeds[k], options=dict(o) if o else None, max_steps=max_steps
            )
            out[k] = reduce(traj) if reduce is not None else traj
    ids = [k for k in range(len(seeds)) if k not in set(dict_ids)]
    for start in range(0, len(ids), max_batch):
        chunk = ids[start : start + max_batch]
        batch = BatchEnv(config, n_envs=len(chunk))
        trajs = _run(batch, [policies[k] for k in chunk], [seeds[k] for k in chunk], [x0s[k] for k in chunk], max_steps)
        for k, traj in zip(chunk, trajs, strict=True):
            out[k] = reduce(traj) if reduce is not None else traj
    return out


def _groups(policies: Sequence[Any], N: int) -> list[tuple[Any, list[int], np.ndarray | slice | None]]:
    """``(policy, its environments, its observation rows)`` per distinct policy (rows None: all of them; a
    slice when its environments are consecutive, as one policy per environment gives)."""
    envs: dict[int, list[int]] = {}
    first: dict[int, Any] = {}
    for b, p in enumerate(policies):
        envs.setdefault(id(p), []).append(b)
        first.setdefault(id(p), p)
    if len(envs) == 1:
        return [(policies[0], list(range(len(policies))), None)]
    out: list[tuple[Any, list[int], np.ndarray | slice | None]] = []
    for key, ids in envs.items():
        if ids == list(range(ids[0], ids[-1] + 1)):
            rows: np.ndarray | slice = slice(ids[0] * N, (ids[-1] + 1) * N)
        else:
            rows = (np.asarray(ids)[:, None] * N + np.arange(N)[None, :]).reshape(-1)
        out.append((first[key], ids, rows))
    return out


class _Recorder:
    """The record of one batch of episodes, written step by step.

    Step k's values are written time-major, into a block of steps that is moved into the environment-major
    record a block at a time (one contiguous write per step instead of B scattered rows). With one
    environment both layouts are the same, and the block is the record itself. What cannot change needs
    no copy per step: the clock is k dt (a product, as the simulator's), a zero disturbance stays zero, a
    leader without input or velocity stays where it is."""

    def __init__(self, batch: BatchEnv, T: int) -> None:
        cfg, sim = batch.config, batch.sim
        B, N, n = batch.n_envs, batch.n_followers, cfg.order
        check_record(B, T, N, n)
        self.B, self.T = B, T
        self.t = record(B, T + 1)
        self.x = record(B, T + 1, N, n)
        self.xl = record(B, T + 1, n)
        self.e = record(B, T + 1, N, n)
        self.v = record(B, T, N)
        self.rho = record(B, T, N, zeros=sim.disturbance.is_zero)  # a zero disturbance's is never written
        self.rewards = record(B, T, N)
        self.u = record(B, T, N)  # written after the loop (_physical_input)
        recs = [self.x, self.e, self.v, self.rewards, self.u, self.xl, self.t]
        self.populating = prefault(recs + ([] if sim.disturbance.is_zero else [self.rho]))
        self.x[:, 0], self.xl[:, 0], self.e[:, 0] = sim.x, sim.x_leader, sim.e
        self.t[:] = np.arange(T + 1) * cfg.dt
        still = not sim.leader_moves
        if still:
            self.xl[:] = self.xl[:, :1]
        # name -> (record, offset): step k's value goes to record[:, k + offset]
        self.records = {"v": (self.v, 0), "rewards": (self.rewards, 0), "x": (self.x, 1), "e": (self.e, 1)}
        if not sim.disturbance.is_zero:
            self.records["rho"] = (self.rho, 0)
        if not still:
            self.records["xl"] = (self.xl, 1)
        if B == 1:
            self.C = max(T, 1)
            self.stages = {name: rec[:, off : off + T].swapaxes(0, 1) for name, (rec, off) in self.records.items()}
        else:
            self.C = max(1, min(T, 256, (1 << 22) // (B * N * n)))  # a block of at most 4 M state entries
            self.stages = {name: np.empty((self.C, B) + rec.shape[2:]) for name, (rec, _) in self.records.items()}
        st = self.stages
        self._sv, self._sr, self._sx, self._se = st["v"], st["rewards"], st["x"], st["e"]
        self._s_rho, self._s_xl = st.get("rho"), st.get("xl")
        self.k0 = 0  # the first step of the block

    def write(self, k: int, sim: Any, r: np.ndarray) -> None:
        """Step k's inputs, rewards and the states after it."""
        j = k - self.k0
        self._sv[j], self._sr[j], self._sx[j], self._se[j] = sim.v, r, sim.x, sim.e
        if self._s_rho is not None:
            self._s_rho[j] = sim.rho
        if self._s_xl is not None:
            self._s_xl[j] = sim.x_leader
        if j == self.C - 1:
            self.flush(k + 1)
            self.k0 = k + 1

    def flush(self, k_end: int) -> None:
        """Steps k0 .. k_end - 1 into the record."""
        if self.B > 1 and k_end > self.k0:
            for name, (rec, off) in self.records.items():
                rec[:, self.k0 + off : k_end + off] = self.stages[name][: k_end - self.k0].swapaxes(0, 1)

    def trajectories(self, sim: Any, cfg: EnvConfig, length: np.ndarray, diverged: np.ndarray) -> list[Trajectory]:
        """One :class:`Trajectory` per environment, cut at its length, with the physical inputs filled in."""
        T, N = self.T, sim.n_followers
        agents = tuple(f"follower_{i}" for i in range(N))
        _physical_input(sim, self.x[:, :T], self.v, self.u)
        if self.populating is not None:  # long done: the loop takes far longer than populating its record
            self.populating.join()
        out = []
        for b in range(self.B):
            m = int(length[b])
            out.append(
                Trajectory(
                    t=self.t[b, : m + 1],
                    x=self.x[b, : m + 1],
                    x_leader=self.xl[b, : m + 1],
                    e=self.e[b, : m + 1],
                    v=self.v[b, :m],
                    rho=self.rho[b, :m],
                    rewards=self.rewards[b, :m],
                    t_f=cfg.t_f,
                    dt=cfg.dt,
                    agents=agents,
                    diverged=bool(diverged[b]),
                    u=self.u[b, :m],
                )  # fmt: skip
            )
        return out


def _prepare_policies(policy: Any, B: int, N: int, seeds: Sequence[int] | None) -> tuple[list, Any]:
    """The policy groups of a batch (:func:`_groups`), reset and seeded per episode, and the single policy
    of the batch if there is one (None: several, each acting on its rows)."""
    groups = _groups(policy if isinstance(policy, list) else [policy] * B, N)
    for p, ids, _ in groups:
        if hasattr(p, "reset"):
            p.reset()
        if seeds is not None and hasattr(p, "seed_episodes"):
            p.seed_episodes([seeds[b] for b in ids])
    return groups, (groups[0][0] if len(groups) == 1 else None)


def _act(obs: np.ndarray, single: Any, groups: list, B: int, N: int) -> np.ndarray:
    """Every agent's action ``(B, N)`` from the observations ``(B, N, d)``."""
    flat = obs.reshape(B * N, obs.shape[-1])
    if single is not None:
        return np.asarray(single.predict(flat, deterministic=True)[0], dtype=float).reshape(B, N)
    a = np.empty(B * N)
    for p, _, rows in groups:
        a[rows] = np.asarray(p.predict(flat[rows], deterministic=True)[0], dtype=float).reshape(-1)
    return a.reshape(B, N)


def _run(
    batch: BatchEnv,
    policy: Any,
    seeds: Sequence[int] | None,
    x0s: Sequence[np.ndarray | None] | np.ndarray | None,
    max_steps: int | None,
    *,
    already_reset: bool = False,
) -> list[Trajectory]:
    """Episodes of every environment of ``batch`` under an array policy (or one per environment), recorded at
    every control step."""
    cfg, sim = batch.config, batch.sim
    B, N = batch.n_envs, batch.n_followers
    obs = batch.observe() if already_reset else _reset(batch, seeds, x0s)
    groups, single = _prepare_policies(policy, B, N, seeds)
    T = cfg.max_steps if max_steps is None else min(int(max_steps), cfg.max_steps)
    rec = _Recorder(batch, T)
    length = np.full(B, T)
    diverged = np.zeros(B, dtype=bool)
    done = np.zeros(B, dtype=bool)
    any_done = False
    last = cfg.max_steps - 1  # the step after which every episode is truncated
    k = -1
    for k in range(T):
        a = _act(obs, single, groups, B, N)
        if any_done:  # finished environments idle until the batch ends; their record is complete
            a = np.where(done[:, None], 0.0, a)
        obs, r, term, trunc = batch.step(a)
        rec.write(k, sim, r)
        if not (batch.any_diverged or k >= last):
            continue
        ends = (term | trunc) & ~done
        if ends.any():
            any_done = True
            length[ends] = k + 1
            diverged |= term & ends
            done |= ends
            if done.all():
                break
            restart = np.flatnonzero(term & ends)
            if restart.size:  # keep a diverged environment finite while the others run on
                obs = batch.reset(restart)
    rec.flush(k + 1)
    return rec.trajectories(sim, cfg, length, diverged)


def _physical_input(sim: Any, x: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """u_{k,i} = (v_{k,i} - f_i(x_{k,i})) / g_i(x_{k,i}) (eq. CLtransformation) at the start of each step,
    ``(B, T, N)`` from states ``x`` ``(B, T, N, n)`` and inputs ``v`` ``(B, T, N)``, with the controller's
    model (``sim.agents``), the one that turns v into the u the plant receives; into ``out`` ``(B, T', N)``,
    T' >= T, if given (its first T steps)."""
    B, T, N, n = x.shape
    u = record(B, T, N) if out is None else out[:, :T]
    if B * T == 0 or sim.agents.is_integrator:  # f = 0, g = 1: u is v
        u[...] = v
        return u
    rows = max(1, BLOCK_ENTRIES // (N * n))
    with np.errstate(all="ignore"):  # a diverged record holds non-finite states
        # One environment and a block of steps at a time: a single episode's layout (the same values for any
        # batch), and small temporaries.
        for b in range(B):
            for k in range(0, T, rows):
                xk = np.ascontiguousarray(x[b, k : k + rows].transpose(1, 2, 0))
                u[b, k : k + rows] = sim.agents.physical_input(xk, v[b, k : k + rows].T).T
    return u


def _reset(batch: BatchEnv, seeds: Sequence[int] | None, x0s: Sequence[np.ndarray | None] | None) -> np.ndarray:
    if x0s is None or all(x is None for x in x0s):
        return batch.reset(seeds=seeds)
    fixed = [b for b, xv in enumerate(x0s) if xv is not None]
    free = [b for b in range(batch.n_envs) if b not in fixed]
    seed_of = (lambda b: None) if seeds is None else (lambda b: seeds[b])
    if free:
        batch.reset(free, seeds=[seed_of(b) for b in free])
    return batch.reset(fixed, seeds=[seed_of(b) for b in fixed], x0=np.stack([x0s[b] for b in fixed]))


def _dict_rollout(
    env: PrescribedTimeConsensusEnv,
    policy: Policy,
    *,
    seed: int | None,
    options: dict | None,
    max_steps: int | None,
) -> Trajectory:
    """One episode through the ParallelEnv's dict API (records the render history if it has a render_mode)."""
    obs, _ = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    sim = env.sim
    T = env.config.max_steps if max_steps is None else min(max_steps, env.config.max_steps)
    N, n = env.config.n_followers, env.config.order
    check_record(1, T, N, n)
    t, x, xl, e = record(T + 1), record(T + 1, N, n), record(T + 1, n), record(T + 1, N, n)
    v, rho, rewards = record(T, N), record(T, N), record(T, N)
    t[0], x[0], xl[0], e[0] = sim.t[0], sim.x[0], sim.x_leader[0], sim.e[0]
    agents = env.possible_agents
    k = 0
    diverged = False
    while k < T:
        actions = policy(obs)
        obs, rew, term, trunc, infos = env.step(actions)
        v[k] = sim.v[0]
        rho[k] = sim.rho[0]
        rewards[k] = [rew[a] for a in agents]
        k += 1
        t[k], x[k], xl[k], e[k] = sim.t[0], sim.x[0], sim.x_leader[0], sim.e[0]
        if any(term.values()) or any(trunc.values()):
            diverged = any(info["diverged"] for info in infos.values())
            break
    return Trajectory(
        t=t[: k + 1],
        x=x[: k + 1],
        x_leader=xl[: k + 1],
        e=e[: k + 1],
        v=v[:k],
        rho=rho[:k],
        rewards=rewards[:k],
        t_f=env.config.t_f,
        dt=env.config.dt,
        agents=tuple(agents),
        diverged=diverged,
        u=_physical_input(sim, x[None, :k], v[None, :k])[0],
    )
