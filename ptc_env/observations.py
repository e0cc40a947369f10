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

__all__ = ["FIELDS", "DEFAULT_FIELDS", "LOCAL_FIELDS", "ObservationLayout", "ObservationWriter"]

# name -> (size in units of n or absolute, description)
FIELDS: dict[str, tuple[str, str]] = {
    "e": ("n", "consensus error e_i^f(t), eq. follower_error"),
    "e0": ("n", "initial consensus error e_i^f(0)"),
    "t": ("1", "clock t [s]"),
    "tau": ("1", "normalized clock t / t_f"),
    "neighbour_input": ("1", "sum_j a_ij v_j of the neighbours' buffered inputs"),
    "leader_feedforward": ("1", "b_i u_l(t), nonzero only for the leader's neighbours"),
    "beta": ("1", "beta_i = b_i + sum_j a_ij"),
    "leader_weight": ("1", "b_i"),
    "disagreement": ("n", "sum_j a_ij (x_j - x_i): leaderless error (opt-in, for leaderless comparators)"),
    "leader_relative_state": ("n", "x_i - x_l: NOT local; opt-in for comparators that assume the leader state"),
}
DEFAULT_FIELDS: tuple[str, ...] = ("e", "e0", "t", "tau", "neighbour_input", "leader_feedforward", "beta")
LOCAL_FIELDS = frozenset(FIELDS) - {"leader_relative_state"}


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

    def _getter(self, name: str, sim: BatchSim):
        return {
            "e": lambda: sim.e,
            "e0": lambda: sim.e0,
            "t": lambda: sim.t[:, None],
            "tau": lambda: sim.t[:, None] * self.inv_t_f,
            "neighbour_input": lambda: sim.neighbour_input,
            "leader_feedforward": lambda: sim.leader_feedforward,
            "beta": lambda: sim.beta,
            "leader_weight": lambda: sim.graph.leader_weights,
            "disagreement": sim.disagreement,
            "leader_relative_state": sim.leader_relative_state,
        }[name]

    def _is_static(self, name: str, sim: BatchSim) -> bool:
        """Fields that only change at reset: written once into a template, then copied."""
        return name in ("e0", "beta", "leader_weight") or (name == "leader_feedforward" and sim.leader.u_l is None)

    def writer(self, sim: BatchSim) -> ObservationWriter:
        return ObservationWriter(self, sim)

    def fill(self, sim: BatchSim, out: np.ndarray) -> np.ndarray:
        """Write every agent's observation into ``out`` ``(B, N, size)`` from the simulator's read-outs."""
        for name, sl in self.slices.items():
            _assign(out, sl, self._getter(name, sim)())
        return out

    def describe(self) -> dict[str, str]:
        return {f: FIELDS[f][1] for f in self.fields}


def _assign(out: np.ndarray, sl: slice, value: np.ndarray) -> None:
    if sl.stop - sl.start == 1 and np.ndim(value) <= 2:
        out[..., sl.start] = value
    else:
        out[..., sl] = value


class ObservationWriter:
    """Fast observation assembly for one simulator: static fields are kept in a template refreshed at
    reset, so a step copies the template and writes only what moved."""

    def __init__(self, layout: ObservationLayout, sim: BatchSim) -> None:
        self.layout = layout
        self.sim = sim
        # (index, getter): a scalar field is written through an int index, a vector field through its slice.
        # The clock fields are the same for every agent: with one environment they are plain floats.
        if sim.n_envs == 1:
            getters = {"t": lambda: float(sim.t[0]), "tau": lambda: float(sim.t[0]) * layout.inv_t_f}
        else:
            getters = {}
        self._dynamic = [
            (sl.start if FIELDS[name][0] == "1" else sl, getters.get(name) or layout._getter(name, sim))
            for name, sl in layout.slices.items()
            if not layout._is_static(name, sim)
        ]
        self._template = np.zeros((sim.n_envs, sim.n_followers, layout.size))

    def refresh(self) -> None:
        """Call after every reset of the simulator."""
        self.layout.fill(self.sim, self._template)

    def write(self, out: np.ndarray) -> np.ndarray:
        out[...] = self._template
        for index, get in self._dynamic:
            out[..., index] = get()
        return out
