"""Communication graphs of N followers and one leader.

A graph is given by the follower adjacency ``A = [a_ij]`` and the leader weights ``b = [b_i]``
(``b_i = a_il`` in eq. follower_error). The convention throughout is the paper's:

* ``a_ij > 0`` means follower *i receives from* follower *j* (``j`` is in ``N_i``), so row ``i`` of ``A``
  lists what follower ``i`` hears and an edge is written ``i <- j``;
* ``b_i > 0`` means follower ``i`` hears the leader.

Every :class:`Graph` satisfies the paper's Assumption 1 (the leader is the root of a directed spanning
tree): construction fails otherwise, naming the followers the leader does not reach. Assumption 1 is
what makes ``L + M`` nonsingular, which the paper's Lemma needs to turn ``e^f = 0`` into consensus.

Large graphs are stored as ``scipy.sparse.csr_array`` and every derived matrix (``laplacian``,
``pinned_laplacian``) keeps the storage kind of ``adjacency``, so ``N = 10,000`` followers stay cheap.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

if TYPE_CHECKING:  # networkx is optional: imported lazily where it is needed.
    import networkx

try:  # scipy's CSR kernel Y += A X; the public ``A @ X`` allocates a result that would then be copied
    from scipy.sparse._sparsetools import csr_matvecs as _csr_matvecs
except ImportError:  # pragma: no cover - a scipy without the private module falls back to A @ X
    _csr_matvecs = None

__all__ = [
    "Graph",
    "MAX_WEIGHT",
    "PRESETS",
    "make_graph",
    "paper_g1",
    "paper_g2",
    "path",
    "product",
    "random_spanning_tree",
    "ring",
    "star",
]

Matrix = np.ndarray | sp.csr_array
Edge = tuple[int, int] | tuple[int, int, float]
LeaderSpec = Iterable[int] | Mapping[int, float]

#: The largest weight a_ij or b_i a Graph accepts: e = (L + M) x grows with the weights and its square
#: must stay finite (1e100 * 1e100 = 1e200 < 1.8e308), so larger weights would overflow the errors.
MAX_WEIGHT = 1e100

#: Above this many followers the constructors that choose the storage kind use CSR.
SPARSE_THRESHOLD = 256

# Error messages list at most this many followers, so a graph of 10,000 unreachable followers
# still gives a readable message.
_MAX_LISTED = 20


def _agent_name(i: int) -> str:
    """The agent name of follower ``i`` (0-based), as the environment spells it."""
    return f"follower_{i}"


def _describe_followers(indices: Iterable[int]) -> str:
    """``"[3, 5] (follower_3, follower_5)"``, truncated after ``_MAX_LISTED`` followers."""
    idx = [int(i) for i in indices]
    shown = idx[:_MAX_LISTED]
    rest = len(idx) - len(shown)
    more = f", ... +{rest} more ({len(idx)} in total)" if rest else ""
    names = ", ".join(_agent_name(i) for i in shown) + (", ..." if rest else "")
    return f"[{', '.join(map(str, shown))}{more}] ({names})"


def _freeze(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _freeze_matrix(matrix: Matrix) -> Matrix:
    """Make a dense or CSR matrix read-only, so a frozen Graph cannot be mutated through it."""
    if isinstance(matrix, np.ndarray):
        return _freeze(matrix)
    for part in (matrix.data, matrix.indices, matrix.indptr):
        part.setflags(write=False)
    return matrix


def _unreachable(adjacency: Matrix, leader_weights: np.ndarray) -> list[int]:
    """Followers with no directed path from the leader, by breadth-first search in O(N + E).

    The search runs on the "sender" graph, where an edge u -> v means v receives from u, with the
    leader as an extra vertex of index N: so ``a_ij`` becomes j -> i and ``b_i`` becomes N -> i.
    """
    n = leader_weights.shape[0]
    coo = sp.coo_array(adjacency)
    pinned = np.flatnonzero(leader_weights)
    rows = np.concatenate([coo.col, np.full(pinned.size, n)])  # senders: j for a_ij, the leader for b_i
    cols = np.concatenate([coo.row, pinned])
    senders = sp.csr_array((np.ones(rows.size), (rows, cols)), shape=(n + 1, n + 1))
    reached = breadth_first_order(senders, n, directed=True, return_predecessors=False)
    seen = np.zeros(n + 1, dtype=bool)
    seen[reached] = True
    return np.flatnonzero(~seen[:n]).tolist()


def _import_networkx(what: str) -> Any:
    try:
        import networkx as nx
    except ImportError as exc:  # pragma: no cover - networkx is installed in the test environment
        raise ImportError(
            f"{what} needs networkx, which is not installed; install it with `pip install networkx`"
        ) from exc
    return nx


@dataclass(frozen=True, eq=False)
class Graph:
    """The communication graph of ``N`` followers and one leader.

    Attributes:
        adjacency: ``A = [a_ij]``, shape ``(N, N)``, float64, dense ``np.ndarray`` or
            ``scipy.sparse.csr_array``. ``a_ij > 0`` means follower ``i`` receives from follower ``j``.
            Zero diagonal (the paper's graphs have no self-loops).
        leader_weights: ``b = [b_i]``, shape ``(N,)``, float64; ``b_i > 0`` means follower ``i`` hears
            the leader. ``M = diag(b)`` in the proof of the paper's Lemma.
        name: a label for reports and figures.

    Construction copies the inputs, converts them to float64 (any scipy sparse format becomes CSR
    with sorted, summed indices and no stored zeros), makes the stored arrays read-only and
    validates them. It raises ``ValueError`` when a shape is wrong, an entry is not finite, is
    negative or exceeds :data:`MAX_WEIGHT` (1e100), a follower has a self-loop, or the leader does
    not reach every follower (Assumption 1).
    """

    adjacency: Matrix
    leader_weights: np.ndarray
    name: str = "custom"

    def __post_init__(self) -> None:
        adjacency = self._normalize_adjacency(self.adjacency)
        leader_weights = np.array(_real(self.leader_weights, "leader_weights"), dtype=np.float64, copy=True)
        n = adjacency.shape[0]
        if leader_weights.shape != (n,):
            raise ValueError(
                f"leader_weights must have shape (N,) = ({n},), one b_i per follower; got shape {leader_weights.shape}"
            )
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a str; got {type(self.name).__name__}")
        self._check_entries(adjacency, leader_weights)
        unreachable = _unreachable(adjacency, leader_weights)
        if unreachable:
            raise ValueError(
                f"Assumption 1 violated: the leader does not reach followers {_describe_followers(unreachable)}; "
                "every follower needs a directed path from the leader (add leader_weights or edges)"
            )
        object.__setattr__(self, "adjacency", _freeze_matrix(adjacency))
        object.__setattr__(self, "leader_weights", _freeze(leader_weights))

    @staticmethod
    def _normalize_adjacency(adjacency: Any) -> Matrix:
        if sp.issparse(adjacency):
            _real(adjacency.data, "adjacency")
            if adjacency.ndim != 2 or adjacency.shape[0] != adjacency.shape[1]:
                raise ValueError(f"adjacency must be square (N, N); got shape {adjacency.shape}")
            matrix = sp.csr_array(adjacency, dtype=np.float64, copy=True)
            matrix.sum_duplicates()  # canonical CSR: one sorted entry per (i, j)
            matrix.eliminate_zeros()  # a stored zero is not an edge; edges() must not report it
            matrix.sort_indices()
        else:
            matrix = np.array(_real(adjacency, "adjacency"), dtype=np.float64, copy=True)
            if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
                raise ValueError(f"adjacency must be square (N, N); got shape {matrix.shape}")
        if matrix.shape[0] < 1:
            raise ValueError(f"the graph needs N >= 1 followers; got adjacency of shape {matrix.shape}")
        return matrix

    @staticmethod
    def _check_entries(adjacency: Matrix, leader_weights: np.ndarray) -> None:
        if isinstance(adjacency, np.ndarray):
            rows, cols = np.nonzero(adjacency)
            values = adjacency[rows, cols]
        else:
            coo = adjacency.tocoo()
            rows, cols, values = coo.row, coo.col, coo.data
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"adjacency entries must be finite; got a_ij = {values[k]} at (i={rows[k]}, j={cols[k]})")
        bad_b = ~np.isfinite(leader_weights)
        if bad_b.any():
            i = int(np.argmax(bad_b))
            raise ValueError(f"leader_weights must be finite; got b_i = {leader_weights[i]} at i={i}")
        negative = values < 0
        if negative.any():
            k = int(np.argmax(negative))
            raise ValueError(f"adjacency weights must be >= 0; got a_ij = {values[k]} at (i={rows[k]}, j={cols[k]})")
        if (leader_weights < 0).any():
            i = int(np.argmax(leader_weights < 0))
            raise ValueError(f"leader_weights must be >= 0; got b_i = {leader_weights[i]} at i={i}")
        huge = values > MAX_WEIGHT
        if huge.any():
            k = int(np.argmax(huge))
            raise ValueError(
                f"adjacency weights must be <= {MAX_WEIGHT:g} (larger ones overflow the consensus errors); "
                f"got a_ij = {values[k]} at (i={rows[k]}, j={cols[k]})"
            )
        if (leader_weights > MAX_WEIGHT).any():
            i = int(np.argmax(leader_weights > MAX_WEIGHT))
            raise ValueError(
                f"leader_weights must be <= {MAX_WEIGHT:g} (larger ones overflow the consensus errors); "
                f"got b_i = {leader_weights[i]} at i={i}"
            )
        loops = np.unique(rows[rows == cols])
        if loops.size:
            raise ValueError(
                "adjacency must have a zero diagonal (no self-loops); "
                f"followers {_describe_followers(loops)} have a_ii != 0"
            )

    # ------------------------------------------------------------------ derived quantities

    @property
    def n_followers(self) -> int:
        """``N``, the number of followers (the leader is not counted)."""
        return int(self.leader_weights.shape[0])

    @property
    def is_sparse(self) -> bool:
        """Whether ``adjacency`` (and so every derived matrix) is a CSR array."""
        return sp.issparse(self.adjacency)

    @cached_property
    def in_degree(self) -> np.ndarray:
        """``sum_j a_ij``: the total weight follower ``i`` receives from other followers, shape ``(N,)``."""
        return _freeze(np.asarray(self.adjacency.sum(axis=1), dtype=np.float64).ravel())

    @cached_property
    def beta(self) -> np.ndarray:
        """``beta_i = b_i + sum_j a_ij`` (Theorem 1), the normalisation of each follower's protocol.

        Positive for every follower: one that hears nobody could not be reached from the leader.
        """
        return _freeze(self.leader_weights + self.in_degree)

    @cached_property
    def laplacian(self) -> Matrix:
        """``L = D - A`` with ``D = diag(sum_j a_ij)`` (eq. laplacian_matrix); dense or CSR like ``adjacency``."""
        if isinstance(self.adjacency, np.ndarray):
            return _freeze(np.diag(self.in_degree) - self.adjacency)
        return _freeze_matrix(sp.csr_array(sp.diags_array(self.in_degree, format="csr") - self.adjacency))

    @cached_property
    def pinned_laplacian(self) -> Matrix:
        """``L + M`` with ``M = diag(b)``, so that ``e^f = -((L + M) ⊗ I_n) x + (b ⊗ I_n) x_l``.

        That identity is eq. eq-aux in the proof of the paper's Lemma; Assumption 1 makes ``L + M``
        nonsingular with ``(L + M)^{-1} b = 1_N`` (Lemma 1 of Shao et al. 2018). It equals
        ``diag(beta) - A``. Dense or CSR like ``adjacency``.
        """
        if isinstance(self.adjacency, np.ndarray):
            return _freeze(np.diag(self.beta) - self.adjacency)
        return _freeze_matrix(sp.csr_array(sp.diags_array(self.beta, format="csr") - self.adjacency))

    @property
    def is_undirected(self) -> bool:
        """Whether ``a_ij == a_ji`` for all follower pairs (exact equality; leader edges are ignored).

        The leader never receives, so its edges are one-way in every graph; "undirected" is about the
        follower subgraph only, as for the paper's G1.
        """
        if isinstance(self.adjacency, np.ndarray):
            return bool(np.array_equal(self.adjacency, self.adjacency.T))
        return (self.adjacency != self.adjacency.T).nnz == 0

    def edges(self) -> list[tuple[int, int, float]]:
        """The follower edges as ``(i, j, a_ij)`` with ``a_ij > 0`` ("i <- j"), sorted by ``(i, j)``.

        Leader edges are not included; they are ``leader_weights``.
        """
        if isinstance(self.adjacency, np.ndarray):
            rows, cols = np.nonzero(self.adjacency)
            values = self.adjacency[rows, cols]
        else:
            coo = self.adjacency.tocoo()
            rows, cols, values = coo.row, coo.col, coo.data
        order = np.lexsort((cols, rows))
        return [(int(rows[k]), int(cols[k]), float(values[k])) for k in order]

    def unreachable_followers(self) -> list[int]:
        """Followers (0-based) with no directed path from the leader.

        Always empty for a constructed Graph, since construction enforces Assumption 1; it is the
        check that construction runs, exposed so callers and tests can state the property directly.
        """
        return _unreachable(self.adjacency, self.leader_weights)

    def to_dense(self) -> np.ndarray:
        """A writable dense copy of ``adjacency``."""
        if isinstance(self.adjacency, np.ndarray):
            return self.adjacency.copy()
        return self.adjacency.toarray()

    def to_networkx(self) -> networkx.DiGraph:
        """The graph as a ``networkx.DiGraph`` in the "sender" direction networkx users expect.

        Nodes are ``"leader"`` and ``0 .. N-1``; each ``a_ij`` becomes the edge ``j -> i`` and each
        ``b_i`` the edge ``"leader" -> i``, with the weight in the ``"weight"`` attribute. The graph's
        ``name`` is kept in ``G.graph["name"]``. Inverse of :meth:`from_networkx`.
        """
        nx = _import_networkx("Graph.to_networkx")
        graph = nx.DiGraph(name=self.name)
        graph.add_node("leader")
        graph.add_nodes_from(range(self.n_followers))
        graph.add_weighted_edges_from((j, i, w) for i, j, w in self.edges())
        graph.add_weighted_edges_from(
            ("leader", int(i), float(self.leader_weights[i])) for i in np.flatnonzero(self.leader_weights)
        )
        return graph

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_adjacency(cls, adjacency: Any, leader_weights: Any, name: str = "custom") -> Graph:
        """A Graph from an array-like or any scipy sparse ``adjacency`` and array-like ``leader_weights``.

        Sparse input (any format, matrix or array) is stored as CSR, anything else as a dense array.
        """
        return cls(adjacency, leader_weights, name)

    @classmethod
    def from_edges(
        cls,
        n_followers: int,
        edges: Iterable[Edge],
        leader: LeaderSpec,
        *,
        undirected: bool = False,
        name: str = "custom",
        sparse: bool | None = None,
    ) -> Graph:
        """A Graph from follower edges and the followers that hear the leader.

        Args:
            n_followers: ``N >= 1``.
            edges: ``(i, j)`` or ``(i, j, a_ij)`` with 0-based indices, meaning ``i <- j`` (follower
                ``i`` receives from ``j``); the weight defaults to 1 and must be finite and ``> 0``.
                Each ordered pair may appear once.
            leader: the followers that hear the leader, each with ``b_i = 1``, or a mapping
                ``i -> b_i``.
            undirected: also add ``j <- i`` with the same weight for every edge. Listing both
                directions as well is then a duplicate and an error.
            name: the graph's label.
            sparse: store CSR (True) or dense (False); None picks CSR above 256 followers.
        """
        n = cls._check_n_followers(n_followers)
        rows, cols, weights = cls._parse_edges(n, edges)
        if undirected:
            rows, cols = np.concatenate([rows, cols]), np.concatenate([cols, rows])
            weights = np.concatenate([weights, weights])
        keys = rows.astype(np.int64) * n + cols
        unique, counts = np.unique(keys, return_counts=True)
        if (counts > 1).any():
            key = int(unique[np.argmax(counts > 1)])
            hint = " (undirected=True adds the reverse direction itself)" if undirected else ""
            raise ValueError(
                f"edges must list each ordered pair once; got edge ({key // n}, {key % n}) more than once{hint}"
            )
        leader_weights = cls._parse_leader(n, leader)
        use_sparse = n > SPARSE_THRESHOLD if sparse is None else bool(sparse)
        adjacency: Matrix = sp.csr_array((weights, (rows, cols)), shape=(n, n))
        if not use_sparse:
            adjacency = adjacency.toarray()
        return cls(adjacency, leader_weights, name)

    @classmethod
    def from_networkx(
        cls,
        G: networkx.Graph,
        leader: Any = "leader",
        weight: str = "weight",
        name: str | None = None,
    ) -> Graph:
        """A Graph from a networkx graph in the "sender" direction: edge ``u -> v`` means ``v`` receives from ``u``.

        An undirected ``nx.Graph`` links followers both ways; its leader edges still only go out of
        the leader. Follower nodes are numbered by their labels if those are exactly ``0 .. N-1``
        (as :meth:`to_networkx` writes them), otherwise in ``G``'s node order. Missing weights count
        as 1; parallel edges of a multigraph add up. ``name=None`` takes ``G.graph["name"]`` if set.

        Raises:
            ImportError: networkx is not installed.
            ValueError: the leader node is missing, the leader receives an edge in a directed graph,
                or the resulting graph is invalid (see :class:`Graph`).
        """
        _import_networkx("Graph.from_networkx")
        if leader not in G:
            raise ValueError(
                f"leader node {leader!r} is not in the networkx graph; pass leader=<the leader's node label>"
            )
        followers = [node for node in G.nodes if node != leader]
        if set(followers) == set(range(len(followers))):
            index = {node: node for node in followers}
        else:
            index = {node: k for k, node in enumerate(followers)}
        n = len(followers)
        directed = G.is_directed()
        rows: list[int] = []
        cols: list[int] = []
        weights: list[float] = []
        leader_weights = np.zeros(n)
        for u, v, w in G.edges(data=weight, default=1.0):
            if directed and v == leader:
                raise ValueError(
                    f"the leader receives from no one in this model; got networkx edge {u!r} -> {leader!r}"
                )
            if u == leader or v == leader:
                follower = v if u == leader else u
                leader_weights[index[follower]] += w
                continue
            rows.append(index[v])  # u -> v: v receives from u, so a_vu
            cols.append(index[u])
            weights.append(w)
            if not directed and u != v:
                rows.append(index[u])
                cols.append(index[v])
                weights.append(w)
        if name is None:
            name = G.graph.get("name") or "custom"
        adjacency: Matrix = sp.csr_array((np.asarray(weights, dtype=np.float64), (rows, cols)), shape=(n, n))
        if n <= SPARSE_THRESHOLD:
            adjacency = adjacency.toarray()
        return cls(adjacency, leader_weights, name)

    @staticmethod
    def _check_n_followers(n_followers: int) -> int:
        try:
            n = operator.index(n_followers)
        except TypeError:
            raise ValueError(f"n_followers must be an integer >= 1; got {n_followers!r}") from None
        if n < 1:
            raise ValueError(f"n_followers must be an integer >= 1; got {n}")
        return n

    @staticmethod
    def _parse_edges(n: int, edges: Iterable[Edge]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows: list[int] = []
        cols: list[int] = []
        weights: list[float] = []
        if isinstance(edges, (str, bytes)) or not isinstance(edges, Iterable):
            raise ValueError(f"edges must be an iterable of (i, j) or (i, j, a_ij) pairs; got {edges!r}")
        for edge in edges:
            if isinstance(edge, (str, bytes)) or not hasattr(edge, "__len__") or len(edge) not in (2, 3):
                raise ValueError(f"each edge must be (i, j) or (i, j, a_ij); got {edge!r}")
            try:
                i, j = operator.index(edge[0]), operator.index(edge[1])
            except TypeError:
                raise ValueError(f"edge indices must be integers in [0, {n - 1}]; got {edge!r}") from None
            if not (0 <= i < n and 0 <= j < n):
                raise ValueError(f"edge indices must be in [0, {n - 1}] for n_followers={n}; got edge {edge!r}")
            w = float(_real(edge[2], f"the weight of edge {edge!r}")) if len(edge) == 3 else 1.0
            if not (np.isfinite(w) and w > 0):
                raise ValueError(f"edge weights a_ij must be finite and > 0; got {w} for edge ({i}, {j})")
            rows.append(i)
            cols.append(j)
            weights.append(w)
        return np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64), np.asarray(weights, dtype=np.float64)

    @staticmethod
    def _parse_leader(n: int, leader: LeaderSpec) -> np.ndarray:
        items = leader.items() if isinstance(leader, Mapping) else ((i, 1.0) for i in leader)
        b = np.zeros(n)
        for i, w in items:
            try:
                i = operator.index(i)
            except TypeError:
                raise ValueError(f"leader followers must be integers in [0, {n - 1}]; got {i!r}") from None
            if not 0 <= i < n:
                raise ValueError(f"leader followers must be in [0, {n - 1}] for n_followers={n}; got {i}")
            w = float(w)
            if not (np.isfinite(w) and w > 0):
                raise ValueError(f"leader weights b_i must be finite and > 0; got b_{i} = {w}")
            b[i] = w
        return b


# ---------------------------------------------------------------------- presets


def paper_g2() -> Graph:
    """The paper's directed graph G2, as a stand-in consistent with the paper's numbers.

    Edges (1-based, "i <- j"): 3<-1, 7<-3, 1<-7, 2<-1, 4<-3, 5<-4, 6<-7, 8<-2, and leader -> 1
    (``b_1 = 1``); unit weights. Stored 0-based.

    The paper shows G1 and G2 only as a figure taken from C. Yong et al.; the edge lists are not in
    its text. What the paper does pin down is the specified-time comparator's agreement point
    ``x* = [3.01, 1.32, 0.23]`` on G2, and that number is matched only if followers {1, 3, 7} form the
    root strongly connected group, with equal weights and no follower edge pointing into it. This
    graph has that root group (the cycle 1 -> 3 -> 7 -> 1); the rest of its edges are a consistent
    stand-in, not the paper's figure.
    """
    one_based = [(3, 1), (7, 3), (1, 7), (2, 1), (4, 3), (5, 4), (6, 7), (8, 2)]
    return Graph.from_edges(8, [(i - 1, j - 1) for i, j in one_based], leader=[0], name="paper_g2")


def paper_g1() -> Graph:
    """A documented stand-in for the paper's undirected graph G1: 8 followers, leader -> 1.

    The ring 1-2-3-4-5-6-7-8-1 plus the chords 1-5 and 3-7 (1-based), unit weights. The paper only
    shows G1 as a figure (from C. Yong et al.) and says it is undirected and connected; this edge
    list is ours, not the paper's.
    """
    ring_edges = [(k, k % 8 + 1) for k in range(1, 9)]
    chords = [(1, 5), (3, 7)]
    edges = [(i - 1, j - 1) for i, j in ring_edges + chords]
    return Graph.from_edges(8, edges, leader=[0], undirected=True, name="paper_g1")


def ring(n_followers: int, *, leader: LeaderSpec = (0,), weight: float = 1.0) -> Graph:
    """An undirected ring: follower ``i`` linked to ``i - 1`` and ``i + 1`` (mod N), all with ``weight``.

    The paper's scaling experiment (N = 10 ... 200 second-order agents). ``leader`` is as in
    :meth:`Graph.from_edges` (follower 0 hears the leader by default). ``N = 1`` has no follower
    edges and ``N = 2`` a single undirected edge. CSR above 256 followers.
    """
    n = Graph._check_n_followers(n_followers)
    if n == 1:
        edges: list[Edge] = []
    elif n == 2:
        edges = [(0, 1, weight)]  # i + 1 and i - 1 coincide: one edge, not a doubled one
    else:
        edges = [(i, (i + 1) % n, weight) for i in range(n)]
    return Graph.from_edges(n, edges, leader=leader, undirected=True, name="ring")


def path(n_followers: int, *, undirected: bool = False) -> Graph:
    """A chain leader -> 0 -> 1 -> ... -> N-1 (``i <- i-1``), unit weights; the deepest graph for its size."""
    n = Graph._check_n_followers(n_followers)
    return Graph.from_edges(n, [(i, i - 1) for i in range(1, n)], leader=[0], undirected=undirected, name="path")


def star(n_followers: int, *, undirected: bool = False) -> Graph:
    """A hub: leader -> 0 and every other follower ``i <- 0``, unit weights."""
    n = Graph._check_n_followers(n_followers)
    return Graph.from_edges(n, [(i, 0) for i in range(1, n)], leader=[0], undirected=undirected, name="star")


def random_spanning_tree(
    n_followers: int, extra_edges: int = 0, seed: int | np.random.Generator | None = None
) -> Graph:
    """A random directed spanning tree rooted at the leader, plus ``extra_edges`` random follower edges.

    Followers are visited in a random permutation; each receives from a node chosen uniformly among
    the leader and the followers visited before it (so the first always hears the leader), which
    makes the result satisfy Assumption 1 by construction. Then ``extra_edges`` distinct follower
    edges ``i <- j`` (``i != j``, not already present) are added uniformly at random, capped at the
    number of such edges that exist. Unit weights; ``np.random.default_rng(seed)``, so a given seed
    always gives the same graph. CSR above 256 followers.
    """
    n = Graph._check_n_followers(n_followers)
    extra = operator.index(extra_edges)
    if extra < 0:
        raise ValueError(f"extra_edges must be >= 0; got {extra}")
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    leader: list[int] = []
    tree: list[tuple[int, int]] = []
    for k, i in enumerate(order):
        parent = int(rng.integers(0, k + 1))  # 0 is the leader, r >= 1 the r-th visited follower
        if parent == 0:
            leader.append(int(i))
        else:
            tree.append((int(i), int(order[parent - 1])))
    edges = tree + _random_extra_edges(n, set(tree), extra, rng)
    return Graph.from_edges(n, edges, leader=leader, name="random_spanning_tree")


def _random_extra_edges(
    n: int, present: set[tuple[int, int]], count: int, rng: np.random.Generator
) -> list[tuple[int, int]]:
    """``count`` distinct edges ``(i, j)``, ``i != j``, not in ``present``, capped at how many exist."""
    available = n * (n - 1) - len(present)
    count = min(count, available)
    if count == 0:
        return []
    if n * n <= 100_000 or 2 * count >= available:
        # Enumerating the candidates is cheap here, and rejection sampling would stall near saturation.
        candidates = [(i, j) for i in range(n) for j in range(n) if i != j and (i, j) not in present]
        picked = rng.choice(len(candidates), size=count, replace=False)
        return [candidates[k] for k in sorted(picked)]
    chosen: list[tuple[int, int]] = []
    taken = set(present)
    while len(chosen) < count:
        i, j = (int(v) for v in rng.integers(0, n, size=2))
        if i != j and (i, j) not in taken:
            taken.add((i, j))
            chosen.append((i, j))
    return chosen


PRESETS: dict[str, Callable[..., Graph]] = {
    "paper_g1": paper_g1,
    "paper_g2": paper_g2,
    "ring": ring,
    "path": path,
    "star": star,
    "random_spanning_tree": random_spanning_tree,
}


def make_graph(name: str, **kwargs: Any) -> Graph:
    """The preset ``name`` from :data:`PRESETS` called with ``kwargs``, e.g. ``make_graph("ring", n_followers=10)``."""
    try:
        factory = PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown graph preset {name!r}; known presets: {sorted(PRESETS)}") from None
    return factory(**kwargs)


def product(M: np.ndarray | sp.csr_array, X: np.ndarray, out: np.ndarray) -> None:
    """out = M X into a preallocated buffer (a graph matrix times stacked states or inputs); sparse products
    accumulate row by row in a fixed order."""
    if isinstance(M, np.ndarray):
        np.matmul(M, X, out=out)
    elif _csr_matvecs is not None:  # no temporary, no copy
        out.fill(0.0)
        _csr_matvecs(M.shape[0], M.shape[1], X.shape[1], M.indptr, M.indices, M.data, X.reshape(-1), out.reshape(-1))
    else:
        out[...] = M @ X


def disagreement(adjacency: np.ndarray | sp.csr_array, x: np.ndarray) -> np.ndarray:
    """The leaderless error d_i = sum_j a_ij (x_j - x_i) for states ``x`` ``(N, ...)`` (any trailing axes).

    What a leaderless protocol (agreement on some x*, not on the leader) drives to zero; the leader's
    edge is excluded. ``adjacency`` is a_ij, dense or sparse.
    """
    x = np.asarray(x, dtype=float)
    N = x.shape[0]
    flat = x.reshape(N, -1)
    deg = np.asarray(adjacency.sum(axis=1), dtype=float).reshape(N, 1)
    return (adjacency @ flat - deg * flat).reshape(x.shape)


def _real(value: Any, name: str) -> np.ndarray:
    """``value`` as an array of real numbers, or a ``ValueError`` naming it: a complex, boolean or string entry
    is a mistake that a cast to float would hide (``1+5j`` kept as 1, ``"7.5"`` or ``True`` read as numbers)."""
    arr = np.asarray(value)
    if arr.dtype.kind == "O":  # mixed entries: check each
        bad = [x for x in arr.ravel() if isinstance(x, (str, bytes, bool, np.bool_, complex, np.complexfloating))]
        if bad:
            raise ValueError(f"{name} must hold real numbers; got {bad[0]!r}")
    elif arr.dtype.kind not in "fiu":
        raise ValueError(f"{name} must hold real numbers; got an array of {arr.dtype} ({arr.ravel()[:3].tolist()}...)")
    return arr
