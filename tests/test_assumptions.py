"""Assumptions 1-4 as `jaxne run` reports them, against computations that share no code with
jaxne: a finite-difference Jacobian, scipy's LP solver, scipy's connected components."""

import numpy as np
from conftest import fd_pseudo_jacobian
from scipy.optimize import linprog
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

import jaxne


def _slater_by_linprog(game, i):
    """max t s.t. some z has A_k z + t ||A_k|| <= c_k for coalition i's local and coupling rows,
    the rows written out from the game's arrays (capped as jaxne caps it)."""
    members = list(game.coalitions[i])
    n_i, r = len(members), game.r
    rows, rhs = [], []
    for j, a in enumerate(members):
        for Bk, bk in zip(np.asarray(game.local_A[a]), np.asarray(game.local_b[a])):
            row = np.zeros(n_i * r)
            row[j * r:(j + 1) * r] = Bk
            rows.append(row)
            rhs.append(bk)
    for k in range(game.p):
        row = np.concatenate([np.asarray(game.coupling_A[a][k]) for a in members])
        rows.append(row)
        rhs.append(sum(float(game.coupling_b[a][k]) for a in members))
    A, c = np.array(rows), np.array(rhs)
    norms = np.linalg.norm(A, axis=1)
    cap = 1.0 + float(np.max(np.abs(c) / norms))
    res = linprog(np.r_[np.zeros(n_i * r), -1.0], A_ub=np.c_[A, norms], b_ub=c,
                  bounds=[(None, None)] * (n_i * r) + [(None, cap)], method="highs")
    assert res.status == 0
    return -res.fun


def _strong(n, senders, receivers):
    A = csr_matrix((np.ones(len(senders)), (senders, receivers)), shape=(n, n))
    return connected_components(A, directed=True, connection="strong")[0] == 1


def test_assumption_numbers_of_usv_monotone():
    sc = jaxne.scenarios.load("usv-monotone")
    x_star = jaxne.solve_ne(sc.game).x
    out = jaxne.check_assumptions(sc.game, x_star, sc.coalition_graphs, sc.global_graph)
    J = fd_pseudo_jacobian(sc.game, x_star)
    a1, a2 = out["assumption_1_strong_monotonicity"], out["assumption_2_lipschitz"]
    assert a1["holds"] and np.isclose(a1["monotonicity_margin"], np.linalg.eigvalsh(0.5 * (J + J.T)).min(),
                                      rtol=1e-6)
    assert a2["holds"] and np.isclose(a2["lipschitz"], np.linalg.norm(J, 2), rtol=1e-6)
    a3 = out["assumption_3_slater"]
    lp = [_slater_by_linprog(sc.game, i) for i in range(sc.game.num_coalitions)]
    assert a3["holds"] and np.allclose(a3["margins"], lp, rtol=1e-6)
    a4 = out["assumption_4_graphs"]
    g = sc.global_graph
    s, r = np.asarray(g.senders), np.asarray(g.receivers)
    balanced = np.array_equal(np.bincount(s, minlength=g.n), np.bincount(r, minlength=g.n))
    assert a4["global_graph_strongly_connected"] == _strong(g.n, s, r) is True
    assert a4["global_graph_weight_balanced"] == balanced is False  # Fig. 2(c): NOTES.md erratum 9
    comps = [connected_components(csr_matrix((np.ones(c.num_arrows), (np.asarray(c.senders),
                                                                       np.asarray(c.receivers))),
                                             shape=(c.n, c.n)), directed=False)[0]
             for c in sc.coalition_graphs]
    assert a4["coalition_graphs_connected"] == [k == 1 for k in comps] == [True, True] and a4["holds"]
