"""The record of one rollout: what the metrics, the figures and the files are computed from."""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Entries of the largest temporary a pass over a long record makes (u, the overall error norm): it works
#: in blocks of samples, so that post-processing allocates nothing large.
BLOCK_ENTRIES = 1 << 16


@dataclass(frozen=True)
class Trajectory:
    """One episode of the multi-agent system, sampled at the control period.

    Attributes:
        t: sample times, shape ``(T+1,)``; ``t[0] = 0``.
        x: follower states, shape ``(T+1, N, n)``.
        x_leader: leader state, shape ``(T+1, n)``.
        e: consensus errors e_i^f (eq. follower_error), shape ``(T+1, N, n)``.
        v: applied auxiliary inputs (after clipping), shape ``(T, N)``; ``v[k]`` acts on ``[t[k], t[k+1])``.
        rho: matched disturbance at the start of each control step, shape ``(T, N)``.
        rewards: per-agent rewards, shape ``(T, N)``.
        t_f: the prescribed time.
        dt: the control period.
        agents: agent names, length N.
        diverged: whether the episode ended on a diverging or non-finite state.
        u: the physical input u_i = (v_i - f_i(x_i))/g_i(x_i) (eq. CLtransformation) at the start of each
            control step, shape ``(T, N)``; ``None`` when not recorded (the metrics then read u = v, which
            is exact for the integrator-chain agents).
    """

    t: np.ndarray
    x: np.ndarray
    x_leader: np.ndarray
    e: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    rewards: np.ndarray
    t_f: float
    dt: float
    agents: tuple[str, ...]
    diverged: bool = False
    u: np.ndarray | None = None

    @property
    def n_followers(self) -> int:
        return self.x.shape[1]

    @property
    def order(self) -> int:
        return self.x.shape[2]

    @property
    def n_steps(self) -> int:
        return self.v.shape[0]

    def save_npz(self, path: str | Path) -> Path:
        """All arrays and the scalars in one ``.npz`` (``np.load`` reads it), written atomically (a temporary
        file, then a rename). Stored uncompressed: float64 states deflate by only about a fifth, at a cost
        that would dominate writing a long episode."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {
            "t": self.t,
            "x": self.x,
            "x_leader": self.x_leader,
            "e": self.e,
            "v": self.v,
            "rho": self.rho,
            "rewards": self.rewards,
            "t_f": np.asarray(self.t_f),
            "dt": np.asarray(self.dt),
            "agents": np.array(self.agents),
            "diverged": np.asarray(self.diverged),
        }
        if self.u is not None:
            arrays["u"] = self.u
        tmp = path.with_name(path.name + ".tmp")
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
            for name, arr in arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                    np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
        os.replace(tmp, path)
        return path

    @classmethod
    def load_npz(cls, path: str | Path) -> Trajectory:
        with np.load(path) as d:
            return cls(
                t=d["t"],
                x=d["x"],
                x_leader=d["x_leader"],
                e=d["e"],
                v=d["v"],
                rho=d["rho"],
                rewards=d["rewards"],
                t_f=float(d["t_f"]),
                dt=float(d["dt"]),
                agents=tuple(str(a) for a in d["agents"]),
                diverged=bool(d["diverged"]),
                u=d["u"] if "u" in d.files else None,
            )

    def save_csv(self, path: str | Path, every: int = 1) -> Path:
        """One row per (decimated) sample: t, then x_ik, e_ik and v_i of every agent, then x_lk."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        idx = np.arange(0, len(self.t), max(1, int(every)))
        N, n = self.n_followers, self.order
        v = np.vstack([self.v, np.full((1, N), np.nan)])  # v has one sample fewer than the states
        cols = [self.t[idx, None]]
        header = ["t"]
        for i, a in enumerate(self.agents):
            cols += [self.x[idx, i, :], self.e[idx, i, :], v[idx, i, None]]
            header += [f"{a}.x{k + 1}" for k in range(n)] + [f"{a}.e{k + 1}" for k in range(n)] + [f"{a}.v"]
        cols.append(self.x_leader[idx])
        header += [f"leader.x{k + 1}" for k in range(n)]
        np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.10g")
        return path
