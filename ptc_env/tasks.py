"""Named, versioned benchmark tasks: a frozen environment configuration plus its evaluation protocol.

A task is what a benchmark number refers to. ``get_task("consensus_disturbed_v0")`` gives the env
configuration every policy is evaluated on, the evaluation episodes (seeds ``seed .. seed + episodes - 1``,
disjoint from any training seed a run uses by default) and the tolerances eps of the metrics
T_s(eps) and success(eps) (:mod:`ptc_env.metrics`). Tasks are frozen: the physics cannot be overridden
(``make_config`` accepts only what a policy chooses about its own view: the observation fields and dtype,
the render mode, the action convention (``normalize_actions``) and the reward a learner is trained on,
none of which changes an episode's dynamics or its metrics); changing a task means a new name with the
next version number.

Two seed sets, two uses. The ``test`` split (``seed``, ``episodes``) is what a task's numbers report; the
``validation`` split (``validation_seed``, ``validation_episodes``) is for every choice made before
reporting: tuning a gain, selecting a model, picking the strongest scripted row a learned one is compared
with. A choice made on the test episodes would fit them and make the reported number optimistic. The
validation seeds start at 500,000, clear of the small seeds training environments draw from, of the seeds
0-99 the delay-horizon tuning used and of the fresh checks from 2,000,000 and 3,000,000. Adding a
validation set to the ``_v0`` tasks does not change what they report: it was never used for a reported
number, and their test episodes are the ones they always had.

The headline tasks (trained on) share one base: the paper's graph G2 and its eight third-order agents
(nonlinear f_i, g_i), x(0) ~ U(-2, 2) per episode, t_f = 5 s, horizon 1.2 t_f, control period 0.05 s with
zero-order hold, instantaneous communication (``comm_delay=0``: the loop of Remark 3 solved exactly) and
an actuator bound of 50, loose enough that the TBG protocols do not saturate on these states (clipping
is counted in the metrics regardless):

* ``consensus_nominal_v0``: no disturbance, exact zero-order-hold physics;
* ``consensus_disturbed_v0``: the paper's disturbance rho_i = alpha_i (1 + sin 5t), alpha_i ~ U(0, 1) per
  episode, RK4 physics at h = 1 ms (exact ZOH is exact only for a piecewise-constant input);
* ``consensus_delayed_v0``: nominal, with neighbours' inputs one control step late (``comm_delay=1``).

Generalization tasks reuse the models trained on their ``train_task``: the disturbed task on G1, on rings
of 50 and 200 third-order integrator agents, and with t_f = 3 s; two assumptions of the planned protocols
broken, still with the disturbed task's models: a plant that differs from the model every policy uses
(input gain 0.8 g_i, drift 1.2 f_i, no disturbance) and a disturbance class none of them was designed or
trained for (a random multisine, four components per agent at frequencies up to 10 rad/s, |rho_i| <= 1);
and, for the delayed task's models, two steps of delay and packet dropouts (each link loses its message
with probability 0.3 at each step, the receiver keeping the last value it got; ``comm_dropout``).

Four more headline tasks break an assumption every planned protocol is built on (exact measurements, an
actuator that delivers any input, an input transformation applied continuously, links that work), each
hard enough that the strongest existing protocol fails a share of the episodes (why each number: the
task's page, docs/tasks/<name>.md):

* ``consensus_noisy_v0``: the nominal task with every measured channel noisy (``measurement_noise`` 0.01,
  :mod:`ptc_env.sensors`);
* ``consensus_saturated_v0``: the nominal task with the actuator bound |v| <= 3, below what the TBG plans
  ask for on the upper part of the initial-state range;
* ``consensus_held_input_v0``: the disturbed task with the physical input u_i computed at the sample and
  held (``input_hold="u"``) at a control period of 0.1 s;
* ``consensus_outage_v0``: the nominal task with persistent link outages (a working link fails with
  probability 0.05 per step, a failed one recovers with probability 0.1: outages of 0.5 s on average, each
  link down a third of the time; ``comm_recovery``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from .config import EnvConfig, make_config
from .disturbances import BoundedRandom
from .dynamics import AgentModels, paper_agents, with_mismatch
from .metrics import BENCHMARK_EPS
from .validation import check_int

__all__ = ["Task", "TASKS", "FREE_KEYS", "SPLITS", "get_task", "list_tasks", "register_task"]

#: The seed sets of a task: ``test`` (reported) and ``validation`` (tuning and selection).
SPLITS: tuple[str, ...] = ("test", "validation")

#: What a policy or a learner may choose on a task: its own view and its training signal, not the physics.
FREE_KEYS: tuple[str, ...] = ("observation_fields", "obs_dtype", "render_mode", "reward", "normalize_actions")

_NAME = re.compile(r"^[a-z][a-z0-9_]*_v(\d+)$")


@dataclass(frozen=True)
class Task:
    """One benchmark task (see the module docstring).

    Attributes:
        name: ``<family>_v<version>``; a changed task gets the next version.
        description: one line for ``ptc-env tasks``.
        config: the :func:`ptc_env.make_config` keyword arguments of the env (``scenario`` included).
        episodes: evaluation episodes of the reported (``test``) split.
        seed: the first test seed; episode k is ``reset(seed=seed + k)``.
        validation_episodes: episodes of the ``validation`` split (tuning and selection, never reported).
        validation_seed: its first seed (the module docstring says why there).
        eps: the relative tolerances of T_s(eps) and success(eps); the first is the headline one.
        train_task: the task whose trained models are evaluated here (itself for a headline task).
    """

    name: str
    description: str
    config: Mapping[str, Any]
    episodes: int = 100
    seed: int = 1_000_000
    eps: tuple[float, ...] = BENCHMARK_EPS
    train_task: str | None = None
    validation_episodes: int = 100
    validation_seed: int = 500_000

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise ValueError(f"task name must look like 'family_v0' (lower case, a version suffix); got {self.name!r}")
        free = sorted(set(self.config) & set(FREE_KEYS))
        if free:
            raise ValueError(f"task {self.name!r}: {free} are chosen by the policy, not fixed by the task")
        object.__setattr__(self, "config", MappingProxyType(dict(self.config)))
        object.__setattr__(self, "train_task", self.train_task or self.name)
        for key in ("episodes", "seed", "validation_episodes", "validation_seed"):
            value = check_int(f"task {self.name!r} {key}", getattr(self, key), 0 if "seed" in key else 1)
            object.__setattr__(self, key, value)
        (a, n), (b, m) = self.split_range("test"), self.split_range("validation")
        if a < b + m and b < a + n:  # the ranges [a, a + n) and [b, b + m) meet
            raise ValueError(f"task {self.name!r}: the validation seeds overlap the test seeds")
        make_config(**self.config)  # a task that cannot be built fails when it is defined

    @property
    def version(self) -> int:
        return int(_NAME.match(self.name).group(1))  # type: ignore[union-attr]

    @property
    def headline(self) -> bool:
        """Whether learned methods are trained on this task (else they are evaluated with ``train_task``'s)."""
        return self.train_task == self.name

    def seeds(self, split: str = "test") -> list[int]:
        """The seeds of ``split`` (:data:`SPLITS`), one per episode: ``test`` for reported numbers,
        ``validation`` for choices made before reporting."""
        first, n = self.split_range(split)
        return list(range(first, first + n))

    def split_range(self, split: str = "test") -> tuple[int, int]:
        """``(first seed, episodes)`` of ``split``."""
        if split == "test":
            return self.seed, self.episodes
        if split == "validation":
            return self.validation_seed, self.validation_episodes
        raise ValueError(f"split must be one of {list(SPLITS)}; got {split!r}")

    def make_config(self, **choices: Any) -> EnvConfig:
        """The task's :class:`EnvConfig`, with a policy's own choices among :data:`FREE_KEYS`."""
        fixed = sorted(set(choices) - set(FREE_KEYS))
        if fixed:
            raise ValueError(
                f"task {self.name!r} is frozen: {fixed} cannot be changed (only {list(FREE_KEYS)}); "
                f"a changed task is a new task (register_task) with its own name"
            )
        return make_config(**{**self.config, **choices})

    def parallel_env(self, **choices: Any):
        """The task's PettingZoo ParallelEnv (see :meth:`make_config`)."""
        from .env import PrescribedTimeConsensusEnv

        return PrescribedTimeConsensusEnv(self.make_config(**choices))

    def as_dict(self) -> dict[str, Any]:
        """A plain, JSON-ready description (what a run folder and a result file record)."""
        return {
            "name": self.name,
            "version": self.version,
            "description": self.description,
            "config": {k: _plain(v) for k, v in self.config.items()},
            "episodes": self.episodes,
            "seed": self.seed,
            "validation_episodes": self.validation_episodes,
            "validation_seed": self.validation_seed,
            "eps": list(self.eps),
            "train_task": self.train_task,
        }


def _plain(value: Any) -> Any:
    """A configuration value as a file records it: agent models by their name, tuples as lists."""
    if isinstance(value, AgentModels):
        return value.name
    return list(value) if isinstance(value, tuple) else value


TASKS: dict[str, Task] = {}


def register_task(task: Task) -> Task:
    """Add ``task`` to :data:`TASKS`; a name is registered once (a changed task needs a new version)."""
    if task.name in TASKS:
        raise ValueError(f"task {task.name!r} is already registered; give the changed task the next version")
    TASKS[task.name] = task
    return task


def get_task(name: str) -> Task:
    if not isinstance(name, str) or name not in TASKS:
        raise ValueError(f"task must be one of {list(TASKS)}; got {name!r}")
    return TASKS[name]


def list_tasks() -> list[str]:
    return list(TASKS)


_BASE: dict[str, Any] = dict(
    scenario="paper_g2",
    t_f=5.0,
    horizon=6.0,
    dt=0.05,
    initial_state="uniform",
    initial_range=(-2.0, 2.0),
    comm_delay=0,
    action_bound=50.0,
    integrator="exact",
    disturbance="none",
)
_DISTURBED: dict[str, Any] = dict(_BASE, disturbance="paper", integrator="rk4", substeps=50)
_RING: dict[str, Any] = dict(_DISTURBED, scenario="ring", order=3, initial_range=(-2.0, 2.0))

register_task(Task("consensus_nominal_v0", "paper G2 and agents, x0 ~ U(-2,2), dt 0.05 ZOH, exact physics", _BASE))
register_task(
    Task(
        "consensus_disturbed_v0", "as nominal, with the paper's disturbance alpha_i (1 + sin 5t); RK4 1 ms", _DISTURBED
    )
)
register_task(Task("consensus_delayed_v0", "as nominal, neighbours' inputs one step late (comm_delay=1)",
                   dict(_BASE, comm_delay=1)))  # fmt: skip
register_task(
    Task("consensus_disturbed_g1_v0", "the disturbed task on the paper's graph G1",
         dict(_DISTURBED, scenario="paper_g1"), train_task="consensus_disturbed_v0")
)  # fmt: skip
register_task(
    Task("consensus_disturbed_ring50_v0", "the disturbed task on a ring of 50 third-order integrators",
         dict(_RING, n_followers=50), train_task="consensus_disturbed_v0")
)  # fmt: skip
register_task(
    Task("consensus_disturbed_ring200_v0", "the disturbed task on a ring of 200 third-order integrators",
         dict(_RING, n_followers=200), train_task="consensus_disturbed_v0")
)  # fmt: skip
register_task(
    Task("consensus_disturbed_tf3_v0", "the disturbed task with t_f = 3 s (horizon 3.6 s)",
         dict(_DISTURBED, t_f=3.0, horizon=3.6), train_task="consensus_disturbed_v0")
)  # fmt: skip
register_task(
    Task("consensus_mismatch_v0", "as nominal, the plant's input gain 0.8 g_i, drift 1.2 f_i (policies keep the model)",
         dict(_DISTURBED, disturbance="none", plant=with_mismatch(paper_agents(8), g_scale=0.8, f_scale=1.2)),
         train_task="consensus_disturbed_v0")
)  # fmt: skip
register_task(
    Task("consensus_multisine_v0", "the disturbed task, rho a random multisine (4 sines <= 10 rad/s, |rho| <= 1)",
         dict(_DISTURBED, disturbance=BoundedRandom(bound_=1.0, components=4, omega_max=10.0)),
         train_task="consensus_disturbed_v0")
)  # fmt: skip
register_task(
    Task("consensus_delayed2_v0", "as delayed, two control steps (100 ms) late", dict(_BASE, comm_delay=2),
         train_task="consensus_delayed_v0")
)  # fmt: skip
register_task(
    Task("consensus_dropout_v0", "as nominal, each link losing its message with probability 0.3 per step",
         dict(_BASE, comm_dropout=0.3), train_task="consensus_delayed_v0")
)  # fmt: skip
register_task(
    Task("consensus_noisy_v0", "as nominal, every measured channel with Gaussian noise of std 0.01 (sensors)",
         dict(_BASE, measurement_noise=0.01))
)  # fmt: skip
register_task(
    Task("consensus_saturated_v0", "as nominal, the actuator bound |v| <= 3 (the TBG plans ask up to ~3.6)",
         dict(_BASE, action_bound=3.0))
)  # fmt: skip
register_task(
    Task("consensus_held_input_v0", "as disturbed, u computed at the sample and held, control period 0.1 s",
         dict(_DISTURBED, input_hold="u", dt=0.1, substeps=100))
)  # fmt: skip
register_task(
    Task("consensus_outage_v0", "as nominal, links failing (p 0.05/step) and recovering (p 0.1/step): outages",
         dict(_BASE, comm_dropout=0.05, comm_recovery=0.1))
)  # fmt: skip
