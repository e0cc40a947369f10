"""Tests of ptc_env.graphs: the paper's graphs, the matrices built from them and Assumption 1."""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.linalg import spsolve

from ptc_env.graphs import (
    PRESETS,
    Graph,
    make_graph,
    paper_g1,
    paper_g2,
    path,
    random_spanning_tree,
    ring,
    star,
)

# paper_g2 in 0-based "i <- j" form: 3<-1, 7<-3, 1<-7, 2<-1, 4<-3, 5<-4, 6<-7, 8<-2 (1-based).
G2_EDGES = {(2, 0), (6, 2), (0, 6), (1, 0), (3, 2), (4, 3), (5, 6), (7, 1)}
G2_ROOT = [0, 2, 6]


def small_presets() -> list[Graph]:
    return [
        paper_g1(),
        paper_g2(),
        ring(1),
        ring(2),
        ring(7),
        ring(6, leader={2: 0.5, 4: 3.0}, weight=2.5),
        path(5),
        path(5, undirected=True),
        star(6),
        star(6, undirected=True),
        random_spanning_tree(12, extra_edges=10, seed=3),
    ]


def best_of(runs: int, fn) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


# ---------------------------------------------------------------------- the paper's graphs


def test_paper_g2_adjacency_and_leader_exact():
    g = paper_g2()
    expected = np.zeros((8, 8))
    for i, j in G2_EDGES:
        expected[i, j] = 1.0
    np.testing.assert_array_equal(g.adjacency, expected)
    np.testing.assert_array_equal(g.leader_weights, [1, 0, 0, 0, 0, 0, 0, 0])
    assert {(i, j) for i, j, _ in g.edges()} == G2_EDGES
    assert not g.is_undirected and not g.is_sparse
    assert g.n_followers == 8 and g.name == "paper_g2"


def test_paper_g2_beta_and_laplacian():
    g = paper_g2()
    # Follower 1 hears the leader and follower 7; every other follower hears exactly one follower.
    np.testing.assert_array_equal(g.beta, [2, 1, 1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(g.in_degree, np.ones(8))
    L = g.laplacian
    np.testing.assert_array_equal(L.sum(axis=1), np.zeros(8))
    np.testing.assert_array_equal(np.diag(L), np.ones(8))
    assert L[2, 0] == -1.0 and L[0, 6] == -1.0 and L[0, 2] == 0.0
    np.testing.assert_array_equal(g.pinned_laplacian, L + np.diag([1, 0, 0, 0, 0, 0, 0, 0]))


def test_paper_g2_root_group_has_no_incoming_follower_edges():
    g = paper_g2()
    others = [k for k in range(8) if k not in G2_ROOT]
    assert np.all(g.adjacency[np.ix_(G2_ROOT, others)] == 0)
    # The root group is one strongly connected cycle 1 -> 3 -> 7 -> 1 (1-based).
    assert g.adjacency[2, 0] == g.adjacency[6, 2] == g.adjacency[0, 6] == 1.0


def test_paper_g2_left_null_vector_is_uniform_on_root_group():
    # This is what makes the leaderless comparator agree on the average of followers {1, 3, 7}.
    null = scipy.linalg.null_space(paper_g2().laplacian.T)
    assert null.shape == (8, 1)
    w = null[:, 0] / null[:, 0].sum()
    expected = np.zeros(8)
    expected[G2_ROOT] = 1 / 3
    np.testing.assert_allclose(w, expected, atol=1e-12)


def test_paper_g1_symmetric_connected_exact():
    g = paper_g1()
    assert g.is_undirected
    np.testing.assert_array_equal(g.adjacency, g.adjacency.T)
    np.testing.assert_array_equal(g.leader_weights, np.eye(8)[0])
    # Ring degree 2, plus one chord at followers 1, 5, 3, 7 (1-based).
    np.testing.assert_array_equal(g.in_degree, [3, 2, 3, 2, 3, 2, 3, 2])
    assert g.adjacency[0, 4] == g.adjacency[2, 6] == g.adjacency[7, 0] == 1.0
    assert len(g.edges()) == 2 * 10
    # Connected: the graph Laplacian of an undirected graph has exactly one zero eigenvalue.
    eig = np.linalg.eigvalsh(g.laplacian)
    assert abs(eig[0]) < 1e-12 and eig[1] > 1e-6


# ---------------------------------------------------------------------- Lemma 1 of shao2018


@pytest.mark.parametrize("g", small_presets(), ids=lambda g: g.name)
def test_pinned_laplacian_inverse_maps_b_to_ones(g: Graph):
    LM = g.pinned_laplacian.toarray() if g.is_sparse else g.pinned_laplacian
    np.testing.assert_allclose(np.linalg.solve(LM, g.leader_weights), np.ones(g.n_followers), atol=1e-10)
    np.testing.assert_array_equal(LM, np.diag(g.beta) - g.to_dense())


@settings(max_examples=150, deadline=None)
@given(n=st.integers(1, 30), extra=st.integers(0, 20), seed=st.integers(0, 2**32 - 1))
def test_random_spanning_tree_satisfies_lemma(n: int, extra: int, seed: int):
    g = random_spanning_tree(n, extra_edges=extra, seed=seed)
    LM = g.pinned_laplacian
    # Assumption 1 makes L + M a nonsingular M-matrix: every eigenvalue in the open right half-plane.
    assert np.linalg.eigvals(LM).real.min() > 1e-9
    np.testing.assert_allclose(np.linalg.solve(LM, g.leader_weights), np.ones(n), atol=1e-8)
    np.testing.assert_allclose(np.asarray(g.laplacian).sum(axis=1), 0.0, atol=1e-12)
    assert g.unreachable_followers() == []
    assert np.all(g.beta > 0)
    tree_edges = n - int(np.count_nonzero(g.leader_weights))
    assert len(g.edges()) == tree_edges + min(extra, n * (n - 1) - tree_edges)


# ---------------------------------------------------------------------- ring and other presets


def test_ring5_exact_adjacency():
    expected = np.array(
        [
            [0, 1, 0, 0, 1],
            [1, 0, 1, 0, 0],
            [0, 1, 0, 1, 0],
            [0, 0, 1, 0, 1],
            [1, 0, 0, 1, 0],
        ],
        dtype=float,
    )
    g = ring(5)
    np.testing.assert_array_equal(g.adjacency, expected)
    np.testing.assert_array_equal(g.leader_weights, [1, 0, 0, 0, 0])
    np.testing.assert_array_equal(g.beta, [3, 2, 2, 2, 2])


def test_ring_degenerate_sizes_and_weights():
    one = ring(1)
    assert one.edges() == [] and one.beta.tolist() == [1.0]
    two = ring(2)
    assert two.edges() == [(0, 1, 1.0), (1, 0, 1.0)]
    np.testing.assert_array_equal(two.beta, [2, 1])
    weighted = ring(4, leader={1: 0.5}, weight=2.0)
    np.testing.assert_array_equal(weighted.beta, [4, 4.5, 4, 4])


def test_ring_10000_sparse_fast_and_exact():
    n = 10_000
    assert best_of(3, lambda: ring(n)) < 0.2
    g = ring(n)
    assert g.is_sparse and isinstance(g.adjacency, sp.csr_array)
    assert sp.issparse(g.laplacian) and sp.issparse(g.pinned_laplacian)
    assert isinstance(g.beta, np.ndarray) and g.beta.shape == (n,)
    assert g.beta[0] == 3.0  # two ring neighbours plus the leader
    np.testing.assert_array_equal(g.beta[1:], np.full(n - 1, 2.0))
    assert g.adjacency.nnz == 2 * n
    np.testing.assert_array_equal(g.laplacian.sum(axis=1), np.zeros(n))
    assert g.unreachable_followers() == []
    assert g.is_undirected
    np.testing.assert_allclose(spsolve(sp.csc_array(g.pinned_laplacian), g.leader_weights), np.ones(n), atol=1e-8)


def test_assumption_check_is_fast_for_10000_followers():
    A = ring(10_000).adjacency
    b = np.zeros(10_000)
    b[0] = 1.0
    assert best_of(3, lambda: Graph(A, b)) < 0.05


def test_path_and_star_exact():
    p = path(4)
    assert p.edges() == [(1, 0, 1.0), (2, 1, 1.0), (3, 2, 1.0)]
    np.testing.assert_array_equal(p.leader_weights, [1, 0, 0, 0])
    assert len(path(4, undirected=True).edges()) == 6
    s = star(4)
    assert s.edges() == [(1, 0, 1.0), (2, 0, 1.0), (3, 0, 1.0)]
    np.testing.assert_array_equal(s.beta, [1, 1, 1, 1])
    np.testing.assert_array_equal(star(4, undirected=True).beta, [4, 1, 1, 1])


def test_presets_choose_csr_above_256():
    assert not ring(256).is_sparse and ring(257).is_sparse
    assert path(300).is_sparse and star(300).is_sparse
    assert random_spanning_tree(300, 50, seed=0).is_sparse


def test_make_graph_and_presets_registry():
    assert set(PRESETS) == {"paper_g1", "paper_g2", "ring", "path", "star", "random_spanning_tree"}
    np.testing.assert_array_equal(make_graph("ring", n_followers=5).adjacency, ring(5).adjacency)
    np.testing.assert_array_equal(make_graph("paper_g2").adjacency, paper_g2().adjacency)
    with pytest.raises(ValueError, match="unknown graph preset 'torus'.*paper_g2"):
        make_graph("torus")


# ---------------------------------------------------------------------- random spanning trees


def test_random_spanning_tree_deterministic_for_a_seed():
    a = random_spanning_tree(40, extra_edges=15, seed=1234)
    b = random_spanning_tree(40, extra_edges=15, seed=1234)
    c = random_spanning_tree(40, extra_edges=15, seed=1235)
    assert a.edges() == b.edges()
    np.testing.assert_array_equal(a.leader_weights, b.leader_weights)
    assert a.edges() != c.edges() or not np.array_equal(a.leader_weights, c.leader_weights)


@pytest.mark.parametrize("seed", range(50))
def test_random_spanning_tree_valid_for_many_seeds(seed: int):
    n = 25
    g = random_spanning_tree(n, seed=seed)
    # A spanning tree rooted at the leader: every follower has exactly one parent.
    np.testing.assert_array_equal(g.beta, np.ones(n))
    assert g.leader_weights.sum() >= 1
    assert len(g.edges()) == n - int(g.leader_weights.sum())
    assert g.unreachable_followers() == []


def test_random_spanning_tree_extra_edges_capped_and_distinct():
    g = random_spanning_tree(5, extra_edges=1000, seed=0)
    # Capped at the complete digraph on 5 followers.
    assert len(g.edges()) == 5 * 4
    assert len({(i, j) for i, j, _ in g.edges()}) == 20
    assert all(i != j for i, j, _ in g.edges())
    big = random_spanning_tree(2000, extra_edges=500, seed=7)
    assert len(big.edges()) == 2000 - int(big.leader_weights.sum()) + 500
    with pytest.raises(ValueError, match="extra_edges must be >= 0"):
        random_spanning_tree(5, extra_edges=-1)


# ---------------------------------------------------------------------- validation


def test_negative_weight_names_the_entry():
    A = np.array([[0.0, 1.0], [-2.0, 0.0]])
    with pytest.raises(ValueError, match=r"adjacency weights must be >= 0; got a_ij = -2.0 at \(i=1, j=0\)"):
        Graph(A, [1.0, 0.0])
    with pytest.raises(ValueError, match=r"leader_weights must be >= 0; got b_i = -1.0 at i=1"):
        Graph(np.array([[0.0, 1.0], [1.0, 0.0]]), [1.0, -1.0])


def test_self_loop_names_the_followers():
    A = np.zeros((4, 4))
    A[2, 2] = 1.0
    A[3, 3] = 0.5
    with pytest.raises(ValueError, match=r"no self-loops.*\[2, 3\] \(follower_2, follower_3\)"):
        Graph(A, np.ones(4))
    with pytest.raises(ValueError, match="self-loops"):
        Graph.from_edges(3, [(1, 1)], leader=[0, 1, 2])


def test_non_square_and_wrong_b_shape():
    with pytest.raises(ValueError, match=r"adjacency must be square \(N, N\); got shape \(3, 4\)"):
        Graph(np.zeros((3, 4)), np.ones(3))
    with pytest.raises(ValueError, match=r"adjacency must be square.*\(3,\)"):
        Graph(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match=r"adjacency must be square"):
        Graph(sp.csr_array(np.zeros((2, 3))), np.ones(2))
    with pytest.raises(ValueError, match=r"leader_weights must have shape \(N,\) = \(3,\).*got shape \(2,\)"):
        Graph(np.zeros((3, 3)), np.ones(2))
    with pytest.raises(ValueError, match=r"N >= 1"):
        Graph(np.zeros((0, 0)), np.ones(0))
    with pytest.raises(ValueError, match="n_followers must be an integer >= 1; got 0"):
        ring(0)


def test_non_finite_entries():
    A = np.zeros((3, 3))
    A[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"adjacency entries must be finite; got a_ij = nan at \(i=1, j=0\)"):
        Graph(A, np.ones(3))
    with pytest.raises(ValueError, match=r"leader_weights must be finite.*i=2"):
        Graph(np.zeros((3, 3)), [1.0, 1.0, np.inf])
    with pytest.raises(ValueError, match="finite"):
        Graph(sp.coo_array(([np.inf], ([0], [1])), shape=(2, 2)), np.ones(2))


def test_from_edges_rejects_bad_edges():
    with pytest.raises(ValueError, match=r"edge indices must be in \[0, 2\] for n_followers=3; got edge \(1, 3\)"):
        Graph.from_edges(3, [(1, 3)], leader=[0])
    with pytest.raises(ValueError, match=r"edge indices must be in \[0, 2\]"):
        Graph.from_edges(3, [(-1, 0)], leader=[0])
    with pytest.raises(ValueError, match=r"leader followers must be in \[0, 2\].*got 5"):
        Graph.from_edges(3, [(1, 0), (2, 0)], leader=[5])
    with pytest.raises(ValueError, match=r"edge \(0, 1\) more than once.*reverse direction"):
        Graph.from_edges(2, [(0, 1), (1, 0)], leader=[0], undirected=True)
    with pytest.raises(ValueError, match=r"a_ij must be finite and > 0; got 0.0 for edge \(1, 0\)"):
        Graph.from_edges(2, [(1, 0, 0.0)], leader=[0])
    with pytest.raises(ValueError, match=r"\(i, j\) or \(i, j, a_ij\)"):
        Graph.from_edges(2, [(1,)], leader=[0])


def test_unreachable_followers_named_by_index_and_agent_name():
    # Follower 3 and 5 hear only each other; nobody on the leader's side talks to them.
    edges = [(1, 0), (2, 1), (4, 2), (3, 5), (5, 3)]
    with pytest.raises(ValueError) as info:
        Graph.from_edges(6, edges, leader=[0])
    msg = str(info.value)
    assert msg.startswith("Assumption 1 violated")
    assert "[3, 5]" in msg and "follower_3" in msg and "follower_5" in msg
    assert "follower_4" not in msg
    # Reversing one edge makes it valid: 3 <- 4 connects the pair to the tree.
    assert Graph.from_edges(6, edges + [(3, 4)], leader=[0]).unreachable_followers() == []


def test_direction_matters_for_reachability():
    # 0 <- 1 with the leader at 0: follower 1 hears nobody, so it is not reached.
    with pytest.raises(ValueError, match=r"\[1\] \(follower_1\)"):
        Graph.from_edges(2, [(0, 1)], leader=[0])
    assert Graph.from_edges(2, [(1, 0)], leader=[0]).n_followers == 2


def test_all_zero_leader_weights_fail_like_unreachable():
    with pytest.raises(
        ValueError, match=r"Assumption 1 violated.*\[0, 1, 2, 3\] \(follower_0, follower_1, follower_2, follower_3\)"
    ):
        Graph(ring(4).adjacency, np.zeros(4))
    with pytest.raises(ValueError, match=r"Assumption 1 violated.*10000 in total"):
        Graph(ring(10_000).adjacency, np.zeros(10_000))
    with pytest.raises(ValueError, match="Assumption 1 violated"):
        Graph.from_edges(3, [(1, 0), (2, 1)], leader={})


# ---------------------------------------------------------------------- storage and round trips


def test_inputs_are_copied_and_stored_read_only():
    A = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([1.0, 0.0])
    g = Graph(A, b)
    A[1, 0] = 5.0
    b[0] = 7.0
    assert g.adjacency[1, 0] == 1.0 and g.leader_weights[0] == 1.0
    with pytest.raises(ValueError):
        g.adjacency[0, 1] = 1.0
    with pytest.raises(ValueError):
        g.beta[0] = 0.0
    with pytest.raises(ValueError):
        ring(300).adjacency.data[0] = 9.0
    dense = g.to_dense()
    dense[0, 1] = 3.0  # to_dense is a writable copy
    assert g.adjacency[0, 1] == 0.0
    assert g.adjacency.dtype == np.float64


def test_sparse_input_is_canonical_csr():
    # Duplicates sum, stored zeros vanish, indices come out sorted.
    coo = sp.coo_matrix(([0.5, 0.5, 0.0, 1.0], ([1, 1, 2, 2], [0, 0, 0, 1])), shape=(3, 3))
    g = Graph.from_adjacency(coo, [1, 0, 0])
    assert isinstance(g.adjacency, sp.csr_array) and g.adjacency.has_canonical_format
    assert g.edges() == [(1, 0, 1.0), (2, 1, 1.0)]
    assert g.adjacency.nnz == 2


def test_from_adjacency_roundtrip_dense_and_sparse():
    g = paper_g2()
    for adjacency in (
        g.to_dense().tolist(),
        sp.coo_array(g.to_dense()),
        sp.csc_matrix(g.to_dense()),
        sp.lil_array(g.to_dense()),
    ):
        h = Graph.from_adjacency(adjacency, g.leader_weights.tolist(), name="again")
        np.testing.assert_array_equal(h.to_dense(), g.to_dense())
        np.testing.assert_array_equal(h.leader_weights, g.leader_weights)
        assert h.is_sparse == sp.issparse(adjacency)
        assert h.name == "again"


@pytest.mark.parametrize("g", small_presets() + [ring(300)], ids=lambda g: f"{g.name}-{g.n_followers}")
def test_from_edges_roundtrip(g: Graph):
    b = {i: float(g.leader_weights[i]) for i in np.flatnonzero(g.leader_weights)}
    h = Graph.from_edges(g.n_followers, g.edges(), leader=b, name=g.name)
    assert h.is_sparse == g.is_sparse
    np.testing.assert_array_equal(h.to_dense(), g.to_dense())
    np.testing.assert_array_equal(h.leader_weights, g.leader_weights)
    forced = Graph.from_edges(g.n_followers, g.edges(), leader=b, sparse=not g.is_sparse)
    assert forced.is_sparse != g.is_sparse
    np.testing.assert_array_equal(forced.to_dense(), g.to_dense())


@pytest.mark.parametrize("g", small_presets() + [ring(300)], ids=lambda g: f"{g.name}-{g.n_followers}")
def test_networkx_roundtrip(g: Graph):
    pytest.importorskip("networkx")
    G = g.to_networkx()
    assert G.number_of_nodes() == g.n_followers + 1
    assert G.number_of_edges() == len(g.edges()) + int(np.count_nonzero(g.leader_weights))
    h = Graph.from_networkx(G)
    assert h.name == g.name
    np.testing.assert_array_equal(h.to_dense(), g.to_dense())
    np.testing.assert_array_equal(h.leader_weights, g.leader_weights)


def test_to_networkx_edge_direction_is_sender_to_receiver():
    pytest.importorskip("networkx")
    G = paper_g2().to_networkx()
    assert G.has_edge("leader", 0) and not G.has_edge(0, "leader")
    assert G.has_edge(0, 2) and not G.has_edge(2, 0)  # 3 <- 1 (1-based): follower 1 sends to 3
    assert G[6][0]["weight"] == 1.0


def test_from_networkx_undirected_and_labels():
    nx = pytest.importorskip("networkx")
    G = nx.Graph()
    G.add_edge("L", "a", w=2.0)
    G.add_edge("a", "b", w=3.0)
    G.add_edge("b", "c")
    g = Graph.from_networkx(G, leader="L", weight="w", name="labels")
    # Followers in node order a, b, c; undirected follower edges both ways; leader edge one way.
    np.testing.assert_array_equal(g.to_dense(), [[0, 3, 0], [3, 0, 1], [0, 1, 0]])
    np.testing.assert_array_equal(g.leader_weights, [2, 0, 0])
    assert g.is_undirected and g.name == "labels"
    D = nx.DiGraph([("leader", 0), (1, "leader")])
    with pytest.raises(ValueError, match="leader receives from no one"):
        Graph.from_networkx(D)
    with pytest.raises(ValueError, match="leader node 'boss' is not in the networkx graph"):
        Graph.from_networkx(D, leader="boss")
    # networkx u -> v means v receives from u, so 1 -> 0 with the leader at 0 leaves 1 unreached.
    with pytest.raises(ValueError, match=r"\[1\] \(follower_1\)"):
        Graph.from_networkx(nx.DiGraph([("leader", 0), (1, 0)]))


@pytest.mark.parametrize(
    "build,named",
    [
        (lambda: Graph(np.array([[0, 0], [1 + 5j, 0]]), [1, 0]), "adjacency"),
        (lambda: Graph(np.array([["0", "0"], ["1", "0"]]), [1, 0]), "adjacency"),
        (lambda: Graph(np.array([[0, 0], [1, 0]]), [True, False]), "leader_weights"),
        (lambda: Graph.from_edges(2, [(1, 0, "2")], leader=[0]), "weight of edge"),
        (lambda: Graph.from_edges(3, None, leader=[0]), "edges must be an iterable"),
        (lambda: Graph.from_edges(3, ["ab"], leader=[0]), "each edge must be"),
    ],
)
def test_complex_string_and_boolean_entries_are_refused_not_cast(build, named) -> None:
    with pytest.raises(ValueError, match=named):
        build()


def test_a_task_name_that_is_not_a_string_is_a_named_error() -> None:
    from ptc_env import get_task

    with pytest.raises(ValueError, match="task must be one of"):
        get_task(["x"])
