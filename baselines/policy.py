"""The policy interface shared by scripted protocols and learned policies.

A policy is built from the environment's *public* description (:class:`PolicySpec`: order, t_f,
control period, observation layout, action scaling) and sees only the agents' local observations.
Its vectorized core :meth:`Policy.act` maps a matrix of observations, one row per agent, to one
auxiliary input per row; row i may use only row i (and the policy's own memory of agent i), which
is what makes the protocol distributed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ptc_env.observations import FIELDS

__all__ = ["PolicySpec", "Policy"]

_FLOAT64 = np.dtype(np.float64)


@dataclass(frozen=True)
class PolicySpec:
    """What a policy may know about the environment: nothing that is not public or local.

    ``comm_delay`` (the buffer's length in control periods), ``integrator`` and ``substeps`` are public
    constants of the network and the plant a protocol may design for; None where not known (a spec built
    by hand), and then each protocol says what it assumes."""

    order: int
    t_f: float
    dt: float
    slices: Mapping[str, slice]
    action_bound: float
    normalize_actions: bool
    agents: tuple[str, ...]
    comm_delay: int | None = None
    integrator: str | None = None
    substeps: int = 1

    @classmethod
    def from_env(cls, env: Any) -> PolicySpec:
        cfg = env.config
        return cls(
            order=cfg.order,
            t_f=cfg.t_f,
            dt=cfg.dt,
            slices=dict(env.observation_layout.slices),
            action_bound=cfg.action_bound,
            normalize_actions=cfg.normalize_actions,
            agents=tuple(env.possible_agents),
            comm_delay=int(cfg.comm_delay),
            integrator=str(cfg.integrator),
            substeps=int(cfg.substeps),
        )


class Policy:
    """Base class: subclasses set ``name``, ``required_fields`` and implement :meth:`act`.

    Call it with the observation dict to get the action dict, or use :meth:`predict` (the
    stable-baselines3 signature) with an ``(n_agents, obs_dim)`` array.
    """

    name: ClassVar[str] = "policy"
    required_fields: ClassVar[tuple[str, ...]] = ("e",)
    # A leaderless protocol agrees on some x*, not on the leader: judge it on metrics.disagreement.
    leaderless: ClassVar[bool] = False
    # Built for one broken assumption (noisy sensors, a tight bound): a row of the tasks that break it, not a
    # default row of every comparison, where it would add nothing or assume what is not there.
    specialized: ClassVar[bool] = False
    # A yardstick, not a protocol (zero, random): a row only where asked for, never a default row of a table.
    reference: ClassVar[bool] = False

    def __init__(self, spec: PolicySpec | Any) -> None:
        self.spec = spec if isinstance(spec, PolicySpec) else PolicySpec.from_env(spec)
        missing = [f for f in self.required_fields if f not in self.spec.slices]
        if missing:
            raise ValueError(
                f"policy {self.name!r} needs observation field(s) {missing}; create the env with "
                f"observation_fields including them (it has {list(self.spec.slices)})"
            )
        self.n = self.spec.order

    # -------------------------------------------------------------- to override
    def reset(self, rows: np.ndarray | None = None) -> None:
        """Forget per-agent memory (all agents, or only ``rows``) at the start of an episode."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Auxiliary inputs v ``(M,)`` for local observations ``obs`` ``(M, obs_dim)``, one row per agent."""
        raise NotImplementedError

    def applied(self, obs: np.ndarray, v: np.ndarray) -> None:
        """The inputs ``v`` ``(M,)`` the rows of ``obs`` applied at this step, where they differ from what
        :meth:`act` returned for ``obs`` (a learned residual adds to them). A policy whose memory models its
        own past inputs updates it here; the default keeps nothing."""

    # ---------------------------------------------------------------- helpers
    def field(self, obs: np.ndarray, name: str) -> np.ndarray:
        """A field of every row: ``(M, size)`` for vector fields, ``(M,)`` for scalars."""
        sl = self.spec.slices[name]
        return obs[:, sl] if FIELDS[name][0] == "n" else obs[:, sl.start]

    def _to_action(self, v: np.ndarray) -> np.ndarray:
        return v / self.spec.action_bound if self.spec.normalize_actions else v

    # -------------------------------------------------------------- interfaces
    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents: Sequence[str] = list(observations)
        obs = np.stack([observations[a] for a in agents]).astype(float, copy=False)
        v = self._to_action(self.act(obs))
        return {a: v[i : i + 1] for i, a in enumerate(agents)}

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """stable-baselines3's signature: ``observation`` ``(n_slots, obs_dim)`` -> actions ``(n_slots, 1)``.

        The ParallelEnv's observation dict is accepted too; it returns the action dict (and ``state``)."""
        if type(observation) is np.ndarray and observation.dtype is _FLOAT64 and observation.ndim == 2:
            obs = observation  # the array path's own rows: no conversion
        elif isinstance(observation, Mapping):
            return self(observation), state
        else:
            obs = np.atleast_2d(np.asarray(observation, dtype=float))
        if episode_start is not None and np.any(episode_start):
            self.reset(np.flatnonzero(episode_start))
        return self._to_action(self.act(obs))[:, None], state
