"""A controller of your own, scored on a frozen task beside the shipped rows (docs/own-controller.md).

    ptc-env evaluate --task consensus_nominal_v0 --policy examples.my_controller:make_policy --policy tbg_sampled

A linear consensus law whose closed-loop poles speed up as the deadline t_f approaches: slow at first, so
the first inputs stay small, fast towards t_f, where the error has to be small. It cancels the coupling
(the neighbours' inputs and the leader feed-forward, divided by beta_i) and places the agent's own error
poles at -p(t), p rising from 5 / t_f to 40 / t_f. Each agent uses only its own observation row. The
cancellation assumes the neighbours' inputs are current: on a task with communication delay
(consensus_delayed_v0) it fights the late inputs and fails, where tbg_sampled_delay is the reference.
"""

from math import comb

import numpy as np

from baselines.policy import Policy, PolicySpec


class DeadlinePD(Policy):
    name = "deadline_pd"
    required_fields = ("e", "tau", "neighbour_input", "leader_feedforward", "beta")

    def act(self, obs: np.ndarray) -> np.ndarray:
        pole = (5.0 + 35.0 * np.clip(self.field(obs, "tau"), 0.0, 1.0)) / self.spec.t_f  # (M,), [1/s]
        K = np.stack([comb(self.n, k) * pole ** (self.n - k) for k in range(self.n)], axis=1)  # (s + pole)^n
        coupling = self.field(obs, "leader_feedforward") + self.field(obs, "neighbour_input")
        return (coupling + np.sum(K * self.field(obs, "e"), axis=1)) / self.field(obs, "beta")


def make_policy(spec: PolicySpec) -> Policy:
    """The factory ``--policy examples.my_controller:make_policy`` names: one policy for every agent."""
    return DeadlinePD(spec)
