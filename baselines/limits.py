"""The caps on what one command may be asked to hold or run, and the estimate each is checked against.

One home for these rules: a sweep's seeds, an evaluation's or benchmark's episodes, the trajectories a
comparison holds, a training run's timesteps and its learner's buffer. Each caller computes its
:class:`Estimate` (episodes, control steps, bytes) before it allocates anything, refuses a request past
a cap with :class:`LimitError` (a ``ValueError`` whose message starts with the option and gives the
cap), and prints the estimate on stderr (:func:`announce`) when the work is large. docs/reliability.md
lists the caps and why each is where it is.

Layer 0: no import of the harness or of ``baselines.rl``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

__all__ = [
    "MAX_EPISODES",
    "LARGE_EPISODES",
    "ROW_BYTES",
    "MAX_BYTES",
    "BATCH_BYTES",
    "MAX_TIMESTEPS",
    "LARGE_TIMESTEPS",
    "LimitError",
    "Estimate",
    "check_at_most",
    "check_memory",
    "announce",
    "trajectory_bytes",
    "learner_buffer_bytes",
    "control_steps",
    "fit_batch",
]

#: Episodes whose metrics rows one configuration (a sweep's) or one evaluation keeps until it returns:
#: a row is a dict of about 25 numbers and strings, about ROW_BYTES as Python objects.
MAX_EPISODES = 100_000
ROW_BYTES = 2_000
#: Above this many episodes the estimate is printed before the episodes run.
LARGE_EPISODES = 10_000
#: The memory one command may plan to hold at once: rows, simulated trajectories, a learner's buffer.
MAX_BYTES = 4 * 10**9
#: The trajectories of one batch of simulated episodes, when the batch size is left to the caller's default.
BATCH_BYTES = 5 * 10**8
#: Slot-steps of one training run (days of learning at the simulator's speed on one core).
MAX_TIMESTEPS = 10**10
#: Above this many slot-steps a training run prints its estimate before it starts.
LARGE_TIMESTEPS = 10**8

_ON_POLICY = ("ppo", "recurrent_ppo")


class LimitError(ValueError):
    """A request past a documented cap; the message starts with the option and names the cap."""


@dataclass(frozen=True)
class Estimate:
    """What a piece of work costs before it runs: ``episodes`` (0 for training), ``control_steps`` (all
    episodes or slots together), ``approx_bytes`` of ``memory`` (what the bytes are), and ``timesteps``
    (slot-steps; training only)."""

    episodes: int = 0
    control_steps: int = 0
    approx_bytes: int = 0
    memory: str = "rows"
    timesteps: int = 0

    def as_dict(self) -> dict[str, int]:
        out = {"episodes": self.episodes, "control_steps": self.control_steps, "approx_bytes": self.approx_bytes}
        if self.timesteps:
            out["timesteps"] = self.timesteps
        return out

    def describe(self) -> str:
        parts = [f"{self.episodes} episodes"] if self.episodes else []
        if self.timesteps:
            parts.append(f"{self.timesteps} timesteps")
        parts.append(f"{self.control_steps} control steps")
        parts.append(f"about {self.approx_bytes / 1e6:.0f} MB of {self.memory}")
        return ", ".join(parts)


def check_at_most(value: int, cap: int, option: str, unit: str, why: str, hint: str, shown: str | None = None) -> None:
    """Raise :class:`LimitError` ``"<option>: at most <cap> <unit> (<why>); got <shown>; <hint>"`` if
    ``value > cap`` (``shown`` defaults to ``value``)."""
    if value > cap:
        raise LimitError(f"{option}: at most {cap} {unit} ({why}); got {value if shown is None else shown}; {hint}")


def check_memory(estimate: Estimate, option: str, what: str, hint: str) -> None:
    """Raise :class:`LimitError` if ``estimate`` plans to hold more than :data:`MAX_BYTES`; ``what`` says
    what makes the bytes (``"8 policies x 2 disturbances of 60001 steps"``)."""
    if estimate.approx_bytes > MAX_BYTES:
        raise LimitError(
            f"{option}: {what} hold about {estimate.approx_bytes / 1e9:.1f} GB of {estimate.memory}; at most "
            f"{MAX_BYTES / 1e9:g} GB at once; {hint}"
        )


def announce(what: str, estimate: Estimate) -> None:
    """``<what>: <the estimate>`` on stderr, before large work starts."""
    print(f"{what}: {estimate.describe()}", file=sys.stderr, flush=True)


def trajectory_bytes(steps: int, n_followers: int, order: int) -> int:
    """The bytes of one recorded episode of ``steps`` control steps: t, x, x_leader, e, v, rho and the
    rewards as float64 (8 (2 N n + n + 1 + 4 N) bytes a step)."""
    return 8 * (steps + 1) * (2 * n_followers * order + order + 1 + 4 * n_followers)


def learner_buffer_bytes(algo: str, algo_hp: dict, slots: int, obs_size: int, obs_itemsize: int = 4) -> int:
    """The bytes of an SB3 learner's buffer: PPO's rollout buffer (``n_steps`` x slots transitions of the
    observation, the action and six float32 numbers; RecurrentPPO's also the LSTM states), or SAC's / TD3's
    replay buffer (``buffer_size`` transitions of two observations, the action and three numbers)."""
    if algo in _ON_POLICY:
        transitions = int(float(algo_hp.get("n_steps", 2048))) * slots
        per = obs_itemsize * obs_size + 4 * 7
        if algo == "recurrent_ppo":  # the LSTM states of actor and critic (h and c) at every transition
            pk = algo_hp.get("policy_kwargs") or {}
            per += 4 * 4 * int(pk.get("lstm_hidden_size", 256)) * int(pk.get("n_lstm_layers", 1))
        return transitions * per
    transitions = max(int(float(algo_hp.get("buffer_size", 1_000_000))), slots)
    return transitions * (2 * obs_itemsize * obs_size + 4 * 4)


def control_steps(timesteps: int, slots: int) -> int:
    """The control steps of every environment that ``timesteps`` slot-steps take."""
    return math.ceil(timesteps / max(slots, 1))


def fit_batch(episode_bytes: int, requested: int | None, option: str, steps_option: str, default: int = 16) -> int:
    """How many episodes to simulate at once when each records ``episode_bytes`` (:func:`trajectory_bytes`):
    ``requested``, or ``default`` lowered until the batch fits in :data:`BATCH_BYTES`. An episode larger
    than :data:`MAX_BYTES` is refused naming ``steps_option`` (what makes it long), and a ``requested``
    batch larger than :data:`MAX_BYTES` naming ``option``."""
    if episode_bytes > MAX_BYTES:
        raise LimitError(
            f"{steps_option}: one episode records about {episode_bytes / 1e9:.1f} GB of trajectory; at most "
            f"{MAX_BYTES / 1e9:g} GB; raise dt or shorten the horizon (or the episodes with max_steps)"
        )
    if requested is None:
        return int(max(1, min(default, BATCH_BYTES // max(episode_bytes, 1))))
    fits = MAX_BYTES // max(episode_bytes, 1)
    check_at_most(requested, fits, option, "episodes at once", f"each records about {episode_bytes / 1e6:.0f} MB "
                  f"of trajectory; {MAX_BYTES / 1e9:g} GB at most", "lower it, or leave it unset to fit")  # fmt: skip
    return requested
