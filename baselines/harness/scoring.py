"""The metrics row of one episode, the one rule every table of the harness is made of.

A row is :func:`ptc_env.metrics.summarize` of the error a policy is judged on (:func:`objective_error`):
the paper's ||e^f(t)|| for a leader-following protocol, the followers' disagreement
d_i = sum_j a_ij (x_j - x_i) for a leaderless one (``Policy.leaderless``: it agrees on some x*, not on the
leader), so that settling and success mean the same for both; with an actuator bound it also holds the
fraction of inputs at that bound (:func:`ptc_env.metrics.saturation`). ``compare``, ``sweep``, the
benchmark, ``evaluate`` and the measurements all score their episodes with :class:`EpisodeScorer`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from ptc_env import metrics
from ptc_env.trajectory import Trajectory

from ..policy import Policy
from ..registry import POLICIES

__all__ = ["Objective", "objective", "judge", "objective_error", "EpisodeScorer"]

#: What an episode is judged on: the error to the leader, or the followers' agreement among themselves.
Objective = Literal["leader", "agreement"]


def objective(policy: str | Policy | type[Policy]) -> Objective:
    """``"agreement"`` for a leaderless policy (a registered name, a policy or its class), ``"leader"`` otherwise."""
    cls = POLICIES[policy] if isinstance(policy, str) else policy
    return "agreement" if cls.leaderless else "leader"


def judge(traj: Trajectory, judged_on: Objective, adjacency: Any) -> Trajectory:
    """The trajectory with ``e`` replaced by the error of the objective ``judged_on``: itself for
    ``"leader"``, the disagreement on the graph of ``adjacency`` for ``"agreement"``."""
    return metrics.as_agreement(traj, adjacency) if judged_on == "agreement" else traj


def objective_error(traj: Trajectory, policy: str | Policy | type[Policy], adjacency: Any) -> Trajectory:
    """The trajectory with ``e`` replaced by the error ``policy`` is designed to null (module docstring)."""
    return judge(traj, objective(policy), adjacency)


@dataclass(frozen=True)
class EpisodeScorer:
    """How an episode becomes a metrics row: on which error (``objective``, with the graph's ``adjacency``
    for ``"agreement"``), to which absolute tolerance ``tol`` (settling time, consensus at t_f) and, when
    ``action_bound`` is given, with the fraction of inputs at that bound. Picklable, so a worker can score
    the episodes it simulates (``rollouts(reduce=scorer)``)."""

    objective: Objective = "leader"
    adjacency: Any = None
    tol: float = 1e-4
    action_bound: float | None = None

    @classmethod
    def of(cls, policy: str | Policy | type[Policy], adjacency: Any, **options: Any) -> EpisodeScorer:
        """The scorer of ``policy``'s episodes on its own objective (``options``: ``tol``, ``action_bound``)."""
        return cls(objective(policy), adjacency, **options)

    def judged(self, traj: Trajectory) -> Trajectory:
        """``traj`` with ``e`` the error it is judged on (:func:`judge`)."""
        return judge(traj, self.objective, self.adjacency)

    def __call__(self, traj: Trajectory, judged: Trajectory | None = None) -> dict[str, float]:
        """The row of ``traj`` (``judged``: its :meth:`judged` trajectory, where the caller has it already).

        Every error metric is on the judged error; the inputs, the return and the divergence are the
        episode's own, whatever the objective."""
        row = metrics.summarize(self.judged(traj) if judged is None else judged, tol=self.tol)
        if self.action_bound is not None:
            row["saturation"] = metrics.saturation(traj, self.action_bound)
        return row
