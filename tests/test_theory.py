"""Theorem 1's constants and bounds, against hand computations."""

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxne
from jaxne import Graph
from jaxne.equilibrium._theory import estimator_lambda, gain_bounds
from jaxne.errors import GraphError
from jaxne.random_games import random_quadratic_game


def _hand_game():
    """2 coalitions of 2 agents, r = 1, J_a = h_a x_a^2 / 2 with h = (2, 4, 6, 8), box |x| <= 1."""
    h = jnp.array([2.0, 4.0, 6.0, 8.0])
    B = np.broadcast_to(np.array([[1.0], [-1.0]]), (4, 2, 1))
    return jaxne.CoalitionGame([[0, 1], [2, 3]], lambda x: 0.5 * h * x[:, 0] ** 2, B, np.ones((4, 2)))


def _hand_graphs():
    edge = Graph.from_edges(2, [(0, 1)], directed=False)
    cycle = Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    return [edge, edge], cycle


def test_gain_bounds_hand_computation():
    """By hand: F = diag(1, 2, 3, 4) x (h / m_i), so hbar = 1, l_F = 4; Gamma's Jacobian has
    entries h_a, so l = 8. ||B||^2 = 2, n = 4. The directed 4-cycle with one node removed is a
    3-path: L_-l + L_-l^T = tridiag(-1, 2, -1), lambda_L = 2 - 2 cos(pi/4) = 2 - sqrt(2).
    For one edge, in the basis (1, 1)/sqrt2, (1, -1)/sqrt2, zeta: M = diag(-1, [[-3, -2], [2, 0]]);
    the Lyapunov pair with Q = I is P = diag(1/2, [[1/3, 1/4], [1/4, 17/24]]), eigenvalues
    1/2, 5/6, 5/24, so c_p = 5/6."""
    cg, gg = _hand_graphs()
    out = gain_bounds(_hand_game(), cg, gg, None)
    k = out["constants"]
    hbar, ell, nB2, n, lamL, cp = 1.0, 8.0, 2.0, 4, 2 - np.sqrt(2), 5 / 6
    assert np.isclose(k["hbar"], hbar) and np.isclose(k["ell_F"], 4.0) and np.isclose(k["ell"], ell)
    assert np.isclose(k["norm_B"] ** 2, nB2) and k["n"] == n
    assert np.isclose(k["lambda_L"], lamL) and np.isclose(k["c_p"], cp)
    assert k["lambda_min_Q"] == 1.0 and k["exact"]
    assert np.isclose(out["alpha"], 2 + nB2 + 2 * ell**2 / hbar + n / 2)  # = 134
    assert np.isclose(out["alpha"], 134.0)
    assert np.isclose(out["beta"], ell * cp + 8 * ell**2 * cp**2 / hbar + 1 / hbar + 0.5)
    assert np.isclose(out["kappa"], 2 / lamL * (0.5 + ell * cp + ell**2 / hbar + ell**2 / 2))
    assert out["gamma"] == 0.25 and out["reasons"] == {}


def test_B_argument_forms_agree():
    cg, gg = _hand_graphs()
    game = _hand_game()
    a = gain_bounds(game, cg, gg, None)["alpha"]
    assert np.isclose(gain_bounds(game, cg, gg, np.sqrt(2.0))["alpha"], a)
    assert np.isclose(gain_bounds(game, cg, gg, np.asarray(game.local_A))["alpha"], a)
    assert np.isclose(gain_bounds(game, cg, gg, np.kron(np.eye(4), [[1.0], [-1.0]]))["alpha"], a)


def _xi(n, r=1):
    """The paper's Xi = diag(Xi_1..Xi_n), Xi_p = [[I_{p-1}, 0, 0], [0, 0, I_{n-p}]] (x) I_r."""
    blocks = []
    for p in range(n):
        keep = np.delete(np.eye(n), p, axis=0)
        blocks.append(np.kron(keep, np.eye(r)))
    return scipy.linalg.block_diag(*blocks)


def _fig2c():
    red = [(k, k + 1) for k in range(5)]
    blue = [(6 + k, 7 + k) for k in range(5)]
    cross = [(11, 0), (5, 6), (11, 2), (9, 4)]  # M6->N1, N6->M1, M6->N3, M4->N5
    return red + blue + cross


@pytest.mark.parametrize("edges,n", [([(0, 1), (1, 2), (2, 0), (0, 2)], 3),
                                     ([(0, 1), (1, 2), (2, 3), (3, 0), (1, 3)], 4)])
def test_estimator_lambda_matches_explicit_xi(edges, n):
    Lbar = Graph.from_edges(n, edges, directed=True).laplacian()
    L = np.kron(Lbar, np.eye(n))  # Lbar (x) I_{nr}, r = 1
    Xi = _xi(n)
    explicit = np.linalg.eigvalsh(Xi @ (L + L.T) @ Xi.T).min()
    lam, hur = estimator_lambda(Lbar)
    assert np.isclose(lam, explicit)
    assert np.isclose(hur, np.linalg.eigvals(-Xi @ L @ Xi.T).real.max())


def test_fig2c_digraph_lambda_is_negative_under_either_convention():
    """Erratum 9 of NOTES.md from the matrices themselves: the paper's Xi (L + L^T) Xi^T built
    explicitly (144 x 132 blocks), its smallest eigenvalue negative, -Xi L Xi^T Hurwitz."""
    Xi = _xi(12)
    for edges in (_fig2c(), [(q, p) for p, q in _fig2c()]):
        g = Graph.from_edges(12, edges, directed=True)
        assert g.is_strongly_connected() and not g.is_weight_balanced()
        L = np.kron(g.laplacian(), np.eye(12))
        explicit_lam = np.linalg.eigvalsh(Xi @ (L + L.T) @ Xi.T).min()
        explicit_hur = np.linalg.eigvals(-Xi @ L @ Xi.T).real.max()
        lam, hur = estimator_lambda(g.laplacian())
        assert np.isclose(lam, explicit_lam, atol=1e-12) and np.isclose(hur, explicit_hur, atol=1e-12)
        assert explicit_lam < -0.05 and explicit_hur < -0.01
        assert round(explicit_lam, 3) == -0.098 and round(explicit_hur, 3) == -0.042  # NOTES.md


def _lyapunov(A, Q):
    """P with A^T P + P A = -Q, by the Kronecker-sum linear system (no Lyapunov solver)."""
    k = A.shape[0]
    K = np.kron(np.eye(k), A.T) + np.kron(A.T, np.eye(k))
    return np.linalg.solve(K, -Q.reshape(-1)).reshape(k, k)


def test_c_p_is_the_lyapunov_constant_of_the_papers_tracker_matrix():
    """c_p from gain_bounds against M_i = [[-I - L, -L U], [U^T L, 0]] (x) I_{r m} built in full
    from the paper's definition, its Lyapunov pair with Q = I solved as a linear system."""
    r = 2
    path = Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)
    pair = Graph.from_edges(2, [(0, 1)], directed=False)
    game = random_quadratic_game(1, 5, r, 2, margin=1.0)  # coalitions of 3, 2
    ring = Graph.from_edges(5, [(k, (k + 1) % 5) for k in range(5)], directed=True)
    cps = gain_bounds(game, [path, pair], ring)["constants"]["c_p_per_coalition"]
    for g, cp in zip((path, pair), cps):
        m, L = g.n, g.laplacian()
        U = scipy.linalg.null_space(np.ones((1, m)))
        small = np.block([[-np.eye(m) - L, -L @ U], [U.T @ L, np.zeros((m - 1, m - 1))]])
        M = np.kron(small, np.eye(r * m))
        assert np.linalg.eigvals(M).real.max() < 0
        P = _lyapunov(M, np.eye(M.shape[0]))
        assert np.allclose(M.T @ P + P @ M, -np.eye(M.shape[0]), atol=1e-10)
        assert np.isclose(cp, np.linalg.eigvalsh(0.5 * (P + P.T)).max(), rtol=1e-10)


def test_bounds_refused_for_non_monotone_and_unbalanced():
    cg, gg = _hand_graphs()
    h = jnp.array([2.0, -4.0, 6.0, 8.0])
    bad = jaxne.CoalitionGame([[0, 1], [2, 3]], lambda x: 0.5 * h * x[:, 0] ** 2, action_dim=1)
    out = gain_bounds(bad, cg, gg)
    assert out["alpha"] is None and out["beta"] is None and out["kappa"] is None
    hbar = np.linalg.eigvalsh(np.diag([1.0, -2.0, 3.0, 4.0])).min()  # F = diag(h / m_i) x
    assert "not strongly monotone" in out["reasons"]["alpha"] and f"{hbar:+.6g}" in out["reasons"]["alpha"]
    # the paper's Fig. 2(c) digraph (lambda_min < 0, above) under a strongly monotone 12-agent game
    game = random_quadratic_game(2, 12, 1, 2, margin=1.0)
    path = Graph.from_edges(6, [(k, k + 1) for k in range(5)], directed=False)
    out = gain_bounds(game, [path, path], Graph.from_edges(12, _fig2c(), directed=True))
    assert out["alpha"] is not None and out["beta"] is not None
    assert out["kappa"] is None and "weight-balanced" in out["reasons"]["kappa"]
    assert "-0.09" in out["reasons"]["kappa"] and "converges" in out["reasons"]["kappa"]


def test_graph_assumption_errors_name_the_graph():
    cg, gg = _hand_graphs()
    game = _hand_game()
    split = Graph.from_edges(2, [], directed=False)
    with pytest.raises(GraphError, match=r"coalition_graphs\[1\].*not connected"):
        gain_bounds(game, [cg[0], split], gg)
    chain = Graph.from_edges(4, [(0, 1), (1, 2), (2, 3)], directed=True)
    with pytest.raises(GraphError, match="global_graph.*not strongly connected"):
        gain_bounds(game, cg, chain)
    with pytest.raises(GraphError, match="coalition_graphs.*one graph per coalition"):
        gain_bounds(game, cg[:1], gg)
    with pytest.raises(GraphError, match=r"coalition_graphs\[0\].*3 nodes"):
        gain_bounds(game, [Graph.from_edges(3, [(0, 1), (1, 2)], directed=False), cg[1]], gg)


def _components(n, pairs, strong):
    """Number of (strongly) connected components by scipy.sparse.csgraph: an oracle that shares
    no code with jaxne.graphs."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    rows = [p for p, _ in pairs]
    cols = [q for _, q in pairs]
    A = csr_matrix((np.ones(len(pairs)), (rows, cols)), shape=(n, n))
    return connected_components(A, directed=strong, connection="strong" if strong else "weak")[0]


@st.composite
def _edges(draw, m, directed, connected=None):
    """Connected (a random spanning tree, or a ring for arrows, plus extras) when ``connected``,
    else (or half of the time when ``None``) any subset of the possible edges."""
    pairs = [(p, q) for p in range(m) for q in range(m) if p != q and (directed or p < q)]
    if connected or (connected is None and draw(st.booleans())):
        order = draw(st.permutations(range(m)))
        if directed:
            base = [(order[k], order[(k + 1) % m]) for k in range(m)]
        else:
            base = [tuple(sorted((order[k], order[draw(st.integers(0, k - 1))]))) for k in range(1, m)]
        extra = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=3))
        return sorted(set(base) | set(extra))
    return draw(st.lists(st.sampled_from(pairs), unique=True))


@settings(max_examples=examples(80, 30), deadline=None)
@given(st.integers(2, 5), st.integers(2, 5), st.data())
def test_graph_validation_matches_connectivity(m1, m2, data):
    """validate_graphs raises GraphError exactly when a graph breaks Assumption 4 (scipy's
    connected components decide which)."""
    from jaxne._graphs import validate_graphs

    n = m1 + m2
    every = True if data.draw(st.booleans()) else None  # all three connected half of the time
    red, blue = data.draw(_edges(m1, False, every)), data.draw(_edges(m2, False, every))
    arrows = data.draw(_edges(n, True, every))
    cg = [Graph.from_edges(m1, red, directed=False), Graph.from_edges(m2, blue, directed=False)]
    gg = Graph.from_edges(n, arrows, directed=True)
    h = jnp.arange(1.0, n + 1)
    game = jaxne.CoalitionGame([list(range(m1)), list(range(m1, n))], lambda x: h * x[:, 0] ** 2, action_dim=1)
    good = (_components(m1, red, False) == 1 and _components(m2, blue, False) == 1
            and _components(n, arrows, True) == 1)
    if good:
        validate_graphs(game, cg, gg)
    else:
        with pytest.raises(GraphError, match="coalition_graphs|global_graph"):
            validate_graphs(game, cg, gg)
