"""Packet dropouts on the communication links: what each link last delivered, which messages are lost, and
the loop of Remark 3 solved with what arrived (the model: docs/simulator.md).

Losses are independent over steps (each message lost with probability p), or, with a recovery probability
r, persistent outages: a two-state (Gilbert) chain per link, a working link failing with probability p at a
step and a failed one coming back with probability r, so an outage lasts 1/r steps on average and a link is
down a share p / (p + r) of the time. Every link starts an episode working. ``r = 1 - p`` is the
independent model in distribution, not in its draws.

A link is an ordered pair j -> i with a_ij != 0, in CSR order (by receiver, then sender); a sparse graph has
O(nnz) links and O(nnz) per-link state. :class:`LinkChannel` holds that state for B environments, with the
batch axis innermost as in the simulator; :class:`ptc_env.core.BatchSim` makes one only when
``comm_dropout > 0`` and the graph has links, so ``p = 0`` adds nothing to a step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .graphs import Graph, product

__all__ = ["LinkChannel", "link_matrix"]

# The lost-message draws are made ahead, in blocks of at most this many booleans (and 1024 steps): one
# generator call per environment and block, and a block small enough to travel with a copy.
_DROP_BLOCK_BOOLS = 1 << 22
# A batched dense loop solve with losses factorizes at most this many matrix entries at once.
_SOLVE_GROUP_ENTRIES = 1 << 22


def link_matrix(graph: Graph) -> sp.csr_array:
    """The adjacency as a canonical CSR copy (sorted, no stored zeros): its entries are the links j -> i."""
    A = sp.csr_array(graph.adjacency, dtype=float, copy=True)
    A.eliminate_zeros()
    A.sort_indices()
    return A


class LinkChannel:
    """The per-link state of lost messages for ``n_envs`` environments of one graph (module docstring).

    Args:
        graph: the communication graph; its links are its nonzero a_ij.
        p: the probability that a link loses its message at a control step, in (0, 1) (with ``recovery``: that a
            working link fails).
        n_envs: B.
        comm_delay: 0 prepares the loop solve with losses (:meth:`solve_loop`).
        recovery: None (losses independent over steps) or the probability r in (0, 1] that a failed link
            delivers again at the next step (module docstring).
    """

    def __init__(self, graph: Graph, p: float, n_envs: int, comm_delay: int, recovery: float | None = None) -> None:
        N, B = graph.n_followers, n_envs
        A = link_matrix(graph)
        n_links = int(A.nnz)
        self.graph, self.p, self.n_envs = graph, float(p), B
        self.recovery = None if recovery is None else float(recovery)
        indptr = A.indptr
        # Link l is senders[l] -> receivers[l] with weight a_l.
        self.ptr = np.asarray(indptr, dtype=np.intp)
        self.send = np.asarray(A.indices, dtype=np.intp)
        self.recv = np.repeat(np.arange(N, dtype=np.intp), np.diff(self.ptr))
        self.rows = np.flatnonzero(np.diff(self.ptr))  # followers with incoming links
        # (R h)_i = sum over the links into i of a_l h_l, accumulated in the order of A's row i.
        entries = (A.data.copy(), np.arange(n_links, dtype=indptr.dtype), indptr.copy())
        self.R = sp.csr_array(entries, shape=(N, n_links))
        cols = max(B, 2)  # padded like the neighbours' buffer; the padding column stays 0
        self.held = np.zeros((n_links, cols))  # h_l: the last value received on link l
        self._held_new = np.zeros((n_links, cols))
        self.count = np.zeros((n_links, B), dtype=np.int64)  # messages lost on link l this episode
        self.last = np.zeros((n_links, B), dtype=bool)  # which links lost the last step's message
        chunk = int(min(1024, max(1, _DROP_BLOCK_BOOLS // (n_links * B))))
        self._block = np.zeros((chunk, n_links, B), dtype=bool)  # True: lost; row = step
        self._pos = chunk  # the row the next step uses; chunk: refill first
        self._rngs = [np.random.default_rng() for _ in range(B)]
        self._down = np.zeros((n_links, B), dtype=bool)  # the outage chain after the last row drawn
        if comm_delay == 0:
            self._w = np.zeros((n_links, cols))
            self._c = np.zeros((N, cols))
            if graph.is_sparse:  # diag(beta) - A in CSC, and where each link's entry sits in its data
                M0 = sp.csc_matrix(graph.pinned_laplacian, dtype=float)
                M0.sort_indices()
                col_of = np.repeat(np.arange(N, dtype=np.int64), np.diff(M0.indptr))
                keys = col_of * N + M0.indices.astype(np.int64)
                self._loop_csc = M0
                self._csc_pos = np.searchsorted(keys, self.send.astype(np.int64) * N + self.recv)
            else:
                self._loop_dense = np.ascontiguousarray(graph.pinned_laplacian, dtype=float)
                self._loop_mats = None  # allocated at the first solve

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        if state.get("_loop_mats") is not None:  # scratch of the loop solve with losses: rebuilt when needed
            state["_loop_mats"] = None
        return state

    def seed(self, b: int, rng: np.random.Generator) -> None:
        """Environment b's losses this episode are drawn from ``rng`` (its own, :meth:`BatchSim.episode_generator`)."""
        self._rngs[b] = rng

    def reset(self, ids: Sequence[int] | np.ndarray) -> None:
        """Nothing received, nothing lost yet in environments ``ids``; their next draws from their generators."""
        self.held[:, ids] = 0.0
        self.count[:, ids] = 0
        self.last[:, ids] = False
        self._down[:, ids] = False  # an outage chain begins its episode with every link working
        self._refill(ids, self._pos)

    def _refill(self, ids: Sequence[int] | np.ndarray, start: int) -> None:
        """Rows ``start:`` of the draw block for environments ``ids``, each from its own generator in order."""
        block = self._block
        rows, n_links = block.shape[0] - start, block.shape[1]
        if rows <= 0:
            return
        u = np.empty((rows, n_links))
        if self.recovery is None:
            for b in ids:
                self._rngs[b].random(out=u)
                np.less(u, self.p, out=block[start:, :, b])
            return
        ids = list(ids)
        draws = np.empty((rows, n_links, len(ids)))
        for j, b in enumerate(ids):
            self._rngs[b].random(out=u)
            draws[:, :, j] = u
        self._outages(draws, block, start, ids)

    def _outages(self, u: np.ndarray, block: np.ndarray, start: int, ids: list[int]) -> None:
        """Rows ``start:`` of environments ``ids``' losses as the two-state chain, from their draws ``u``
        ``(rows, links, len(ids))``: a working link fails if u < p, a failed one stays down unless u < r. Each
        chain goes on from the last row drawn for its environment (all working after its reset)."""
        p, r = self.p, self.recovery
        prev = self._down[:, ids]
        for m in range(u.shape[0]):  # sequential in time, vectorized over links and environments
            prev = np.where(prev, u[m] >= r, u[m] < p)
            block[start + m][:, ids] = prev
        self._down[:, ids] = prev

    def next_drops(self) -> np.ndarray:
        """This step's losses ``(links, B)`` bool (True: lost), counted per link."""
        if self._pos == self._block.shape[0]:
            self._refill(range(self.n_envs), 0)
            self._pos = 0
        dropped = self._block[self._pos]
        self._pos += 1
        np.add(self.count, dropped, out=self.count)
        np.copyto(self.last, dropped)
        return dropped

    def deliver(self, values: np.ndarray, dropped: np.ndarray) -> None:
        """h_l <- values[sender(l)] on the delivered links; ``values`` ``(N, cols)`` or ``(N, B)``."""
        B = self.n_envs
        new = self._held_new
        np.take(values, self.send, axis=0, out=new[:, : values.shape[1]], mode="clip")
        np.copyto(new[:, :B], self.held[:, :B], where=dropped)
        self.held, self._held_new = new, self.held

    def received_sum(self, out: np.ndarray) -> None:
        """out = sum_j a_ij h_ij, what each follower received, ``(N, cols)``."""
        product(self.R, self.held, out)

    def messages_lost(self) -> np.ndarray:
        """Messages lost on each follower's incoming links since its episode began, ``(N, B)`` int."""
        out = np.zeros((self.graph.n_followers, self.n_envs), dtype=np.int64)
        out[self.rows] = np.add.reduceat(self.count, self.ptr[self.rows], axis=0)  # non-empty segments only
        return out

    def solve_loop(self, dropped: np.ndarray, local: np.ndarray) -> np.ndarray:
        """v of (diag(beta) - A_delta) v = diag(beta) a + c for ``local`` = diag(beta) a ``(N, B)`` (the core's
        docstring): the lost links' held values on the right, one factorization per environment."""
        B, N = self.n_envs, self.graph.n_followers
        W = self._w
        W.fill(0.0)
        np.copyto(W[:, :B], self.held[:, :B], where=dropped)
        product(self.R, W, self._c)  # c_i = sum over lost links into i of a_l h_l
        rhs = local + self._c[:, :B]
        out = np.empty((N, B))
        if self.graph.is_sparse:
            M0 = self._loop_csc
            for b in range(B):
                data = M0.data.copy()
                data[self._csc_pos[dropped[:, b]]] = 0.0
                lu = spla.splu(sp.csc_matrix((data, M0.indices, M0.indptr), shape=(N, N)))
                out[:, b] = lu.solve(np.ascontiguousarray(rhs[:, b]))
            return out
        lost, env = np.nonzero(dropped)
        if self._loop_mats is None:  # scratch: copies of diag(beta) - A, one per environment of a group
            group = min(B, max(1, _SOLVE_GROUP_ENTRIES // (N * N)))
            self._loop_mats = np.repeat(self._loop_dense[None], group, axis=0)
        mats = self._loop_mats
        group = mats.shape[0]
        rows, cols = self.recv[lost], self.send[lost]
        rhs = np.ascontiguousarray(rhs.T)[:, :, None]  # (B, N, 1): one right-hand side per matrix
        for start in range(0, B, group):
            stop = min(B, start + group)
            if group >= B:
                at = (env, rows, cols)
            else:
                sel = (env >= start) & (env < stop)
                at = (env[sel] - start, rows[sel], cols[sel])
            mats[at] = 0.0  # the lost links' entries of A_delta
            try:
                sol = np.linalg.solve(mats[: stop - start], rhs[start:stop])
            finally:
                mats[at] = self._loop_dense[at[1:]]  # back to diag(beta) - A for the next step
            out[:, start:stop] = sol[:, :, 0].T
        return out
