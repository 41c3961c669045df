"""Graphs: arrow convention, segment-sum Laplacian against the dense one, connectivity."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxne import Graph
from jaxne.errors import GraphError


def test_arrow_convention_receiver_listens():
    g = Graph.from_edges(3, [(0, 1), (1, 2), (2, 0)], directed=True)
    L = g.laplacian()
    # node 1 receives from node 0: row 1 is e1 - e0
    assert L[1].tolist() == [-1.0, 1.0, 0.0]
    v = jnp.array([1.0, 5.0, 7.0])
    assert np.allclose(g.laplacian_apply(v), [1 - 7, 5 - 1, 7 - 5])


def test_undirected_stores_both_arrows():
    g = Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)
    assert g.num_arrows == 4
    L = g.laplacian()
    assert np.allclose(L, L.T) and np.allclose(L.sum(1), 0)
    assert np.all(np.linalg.eigvalsh(L) >= -1e-12)


@settings(max_examples=examples(60), deadline=None)
@given(st.integers(2, 9), st.data())
def test_laplacian_apply_matches_dense(n, data):
    pairs = [(p, q) for p in range(n) for q in range(n) if p != q]
    edges = data.draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs)))
    w = data.draw(st.lists(st.floats(0.1, 3.0), min_size=len(edges), max_size=len(edges)))
    g = Graph.from_edges(n, edges, directed=True, weights=w)
    v = np.random.default_rng(n).normal(size=(n, 2, 3))
    dense = np.einsum("qp,p...->q...", g.laplacian(), v)
    assert np.allclose(g.laplacian_apply(jnp.asarray(v)), dense)
    assert np.allclose(g.laplacian().sum(axis=1), 0)


def test_connectivity_checks():
    path = Graph.from_edges(4, [(0, 1), (1, 2), (2, 3)], directed=False)
    assert path.is_connected() and path.is_strongly_connected()
    split = Graph.from_edges(4, [(0, 1), (2, 3)], directed=False)
    assert not split.is_connected()
    chain = Graph.from_edges(3, [(0, 1), (1, 2)], directed=True)
    assert chain.is_connected() and not chain.is_strongly_connected()
    cycle = Graph.from_edges(3, [(0, 1), (1, 2), (2, 0)], directed=True)
    assert cycle.is_strongly_connected() and cycle.is_weight_balanced()
    with pytest.raises(GraphError, match="not strongly connected"):
        chain.require_strongly_connected("global_graph")
    with pytest.raises(GraphError, match="not connected"):
        split.require_connected("coalition_graphs[0]")


def test_disjoint_union_offsets():
    a = Graph.from_edges(2, [(0, 1)], directed=False)
    b = Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)
    u = Graph.disjoint_union([a, b])
    L = u.laplacian()
    assert u.n == 5 and np.allclose(L[:2, 2:], 0) and np.allclose(L[2:, 2:], b.laplacian())


@st.composite
def edge_lists(draw):
    """``(n, edges)``: distinct in-range non-loop arrows half of the time, else anything."""
    n = draw(st.integers(1, 6))
    if draw(st.booleans()) and n > 1:
        pairs = [(p, q) for p in range(n) for q in range(n) if p != q]
        return n, draw(st.lists(st.sampled_from(pairs), unique=True, max_size=6))
    return n, draw(st.lists(st.tuples(st.integers(-3, 9), st.integers(-3, 9)), max_size=6))


@settings(max_examples=examples(50, 30), deadline=None)
@given(edge_lists())
def test_bad_edges_raise_graph_error(case):
    n, edges = case
    bad = any(p == q or min(p, q) < 0 or max(p, q) >= n for p, q in edges) or len(set(edges)) < len(edges)
    if bad:
        with pytest.raises(GraphError):
            Graph.from_edges(n, edges, directed=True)
    else:
        g = Graph.from_edges(n, edges, directed=True)
        assert g.num_arrows == len(edges)
        assert sorted(zip(np.asarray(g.senders).tolist(), np.asarray(g.receivers).tolist())) == sorted(edges)


def test_nonpositive_weight_named():
    with pytest.raises(GraphError, match="weights"):
        Graph.from_edges(2, [(0, 1)], directed=True, weights=[0.0])


def test_edges_must_be_integer_node_numbers():
    """(0.9, 1.9) used to be truncated to (0, 1); NaN and strings gave a bare ValueError."""
    for edges, shown in (([(0.9, 1.9)], r"\(0.9, 1.9\) has the index 0.9"), ([(np.nan, 1)], "index nan"),
                         ([("0", "1")], "index '0'"), ([("a", "b")], "index 'a'"), ([(True, 1)], "index True"),
                         (["01"], "must be a pair"), (5, "expected a list of pairs"), ("01", "expected a list")):
        with pytest.raises(GraphError, match=rf"^graphs.red: .*{shown}.*Fix: "):
            Graph.from_edges(3, edges, directed=True, name="graphs.red")
    with pytest.raises(GraphError, match=r"^weights: expected one number per edge"):
        Graph.from_edges(3, [(0, 1)], directed=True, weights=["x"])
    for ok in ([(1.0, 2.0)], np.array([[1, 2]]), np.array([[1.0, 2.0]]), [(np.int32(1), np.int64(2))]):
        g = Graph.from_edges(3, ok, directed=True)
        assert np.asarray(g.senders).tolist() == [1] and np.asarray(g.receivers).tolist() == [2]
