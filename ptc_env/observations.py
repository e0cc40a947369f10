"""What an agent observes: a flat vector of named, local fields.

The layout starts with the local consensus error e_i^f(t) and adds only what a distributed protocol may
use (Section 4): e_i^f(0), the clock, the buffered sum of neighbours' inputs sum_j a_ij v_j, the leader
feed-forward b_i u_l and beta_i. Fields that carry non-local information (the state relative to the
leader, needed by some comparators) exist only as explicit opt-ins.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .core import BatchSim
from .time_grid import common_time

__all__ = ["FIELDS", "DEFAULT_FIELDS", "ObservationLayout", "ObservationWriter", "field_value"]

# name -> (size in units of n or absolute, description)
FIELDS: dict[str, tuple[str, str]] = {
    "e": ("n", "consensus error e_i^f(t), eq. follower_error"),
    "e0": ("n", "initial consensus error e_i^f(0)"),
    "t": ("1", "clock t [s]"),
    "tau": ("1", "normalized clock t / t_f"),
    "neighbour_input": (
        "1",
        "sum_j a_ij v_j of the neighbours' buffered inputs (with comm_dropout: of the last values received on"
        " each link); 0 with comm_delay=0, where the env adds the coupling itself",
    ),
    "leader_feedforward": ("1", "b_i u_l(t), nonzero only for the leader's neighbours"),
    "beta": ("1", "beta_i = b_i + sum_j a_ij"),
    "leader_weight": ("1", "b_i"),
    "disagreement": ("n", "sum_j a_ij (x_j - x_i): leaderless error (opt-in, for leaderless comparators)"),
    "leader_relative_state": ("n", "x_i - x_l: NOT local; opt-in for comparators that assume the leader state"),
}
DEFAULT_FIELDS: tuple[str, ...] = ("e", "e0", "t", "tau", "neighbour_input", "leader_feedforward", "beta")


class ObservationLayout:
    """Maps field names to slices of the flat observation vector; ``e`` always comes first."""

    def __init__(self, fields: Sequence[str], order: int, t_f: float) -> None:
        fields = tuple(fields)
        unknown = [f for f in fields if f not in FIELDS]
        if unknown:
            raise ValueError(f"observation_fields: unknown field(s) {unknown}; choose from {list(FIELDS)}")
        if len(set(fields)) != len(fields):
            raise ValueError(f"observation_fields must not repeat a field; got {list(fields)}")
        if "e" not in fields:
            raise ValueError("observation_fields must include 'e' (the local consensus error)")
        self.fields = ("e",) + tuple(f for f in fields if f != "e")
        self.order = order
        self.t_f = t_f
        self.inv_t_f = 1.0 / t_f  # multiplied, never divided, so every batch size rounds the same way
        self.slices: dict[str, slice] = {}
        start = 0
        for f in self.fields:
            size = order if FIELDS[f][0] == "n" else 1
            self.slices[f] = slice(start, start + size)
            start += size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    def __contains__(self, name: str) -> bool:
        return name in self.slices

    def fill(self, sim: BatchSim, out: np.ndarray) -> np.ndarray:
        """Write every agent's observation into ``out`` ``(B, N, size)`` from the simulator's read-outs."""
        for name, sl in self.slices.items():
            _assign(out, sl, field_value(sim, name, self.inv_t_f))
        return out


def field_value(sim: BatchSim, name: str, inv_t_f: float) -> np.ndarray | float:
    """The value of field ``name`` for every agent of every environment (broadcastable to ``(B, N[, n])``)."""
    if name == "e":
        return sim.e
    if name == "t":
        return sim.t[:, None]
    if name == "tau":
        return sim.t[:, None] * inv_t_f
    if name == "neighbour_input":
        return sim.neighbour_input
    if name == "leader_feedforward":
        return sim.leader_feedforward
    if name == "e0":
        return sim.e0
    if name == "beta":
        return sim.beta
    if name == "leader_weight":
        return sim.graph.leader_weights
    if name == "disagreement":
        return sim.disagreement()
    if name == "leader_relative_state":
        return sim.leader_relative_state()
    raise KeyError(name)


def _assign(out: np.ndarray, sl: slice, value: np.ndarray | float) -> None:
    if sl.stop - sl.start == 1 and np.ndim(value) <= 2:
        out[..., sl.start] = value
    else:
        out[..., sl] = value


class ObservationWriter:
    """Fast observation assembly: fields that only change at reset are kept in a template, so a step
    copies the template and writes only what moved. Holds no reference to the simulator (it is passed
    to every call), so a copy of its owner stays consistent."""

    def __init__(self, layout: ObservationLayout, sim: BatchSim) -> None:
        self.layout = layout
        static = {"e0", "beta", "leader_weight"}
        if sim.leader.u_l is None:
            static.add("leader_feedforward")
        # (index, name): a scalar field is written through an int index, a vector field through its slice.
        self._dynamic = [
            (sl.start if FIELDS[name][0] == "1" else sl, name)
            for name, sl in layout.slices.items()
            if name not in static
        ]
        # The clock fields, written as plain floats while every environment is at one time (one
        # environment, or a batch in lockstep), else through the general path.
        self._clock = [(index, name) for index, name in self._dynamic if name in ("t", "tau")]
        self._moving = [(index, name) for index, name in self._dynamic if name not in ("t", "tau")]
        self._template = np.zeros((sim.n_envs, sim.n_followers, layout.size))

    def refresh(self, sim: BatchSim, e0: np.ndarray | None = None) -> None:
        """Call after every reset of the simulator; ``e0`` ``(B, N, n)``: the e(0) the agents read, where it is not
        the simulator's (a noisy reading)."""
        self.layout.fill(sim, self._template)
        if e0 is not None and "e0" in self.layout:
            _assign(self._template, self.layout["e0"], e0)

    def write(self, sim: BatchSim, dtype: np.dtype) -> np.ndarray:
        """Every agent's observation, a fresh ``(B, N, size)`` array of ``dtype``."""
        out = self._template.copy() if dtype == self._template.dtype else self._template.astype(dtype)
        inv = self.layout.inv_t_f
        t = common_time(sim.t) if self._clock else None
        if t is None:
            fields = self._dynamic
        else:
            fields = self._moving
            for index, name in self._clock:
                out[..., index] = t if name == "t" else t * inv
        for index, name in fields:
            out[..., index] = field_value(sim, name, inv)
        return out
