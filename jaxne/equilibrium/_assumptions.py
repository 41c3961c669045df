"""Checks of the paper's Assumptions 1-4, each with the numbers behind its verdict.

- Assumption 1 (strong convexity / monotonicity): the margin
  ``lambda_min(sym dF/dx)`` and each coalition's own-action convexity margin.
- Assumption 2 (Lipschitz gradients): ``||dF/dx||_2``.
- Assumption 3 (Slater): one LP per coalition, :func:`slater_margins`.
- Assumption 4 (graphs): coalition graphs undirected and connected, the global graph
  strongly connected, :func:`jaxne._graphs.validate_graphs`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._game import CoalitionGame
from .._graphs import Graph
from ..errors import InfeasibleError, SolverError, fail
from ._qp import linprog

__all__ = ["slater_margins", "check_assumptions"]


def slater_margins(game: CoalitionGame, *, raise_on_failure: bool = True,
                   require_strict: bool = True) -> list[float]:
    """Largest ``t`` such that some point satisfies every row ``A_k z + t ||A_k|| <= c_k``.

    One LP per coalition over its local rows and its coupling rows (rows of zeros are
    checked directly). ``t > 0`` is the Euclidean distance of a strictly feasible point from
    every constraint plane: Slater's condition (Assumption 3) holds. ``t = 0``: feasible but
    not strictly; ``t < 0``: infeasible. ``t`` is capped at a length scale of the data, so an
    unbounded feasible set reports the cap. With ``raise_on_failure`` an infeasible coalition
    raises :class:`InfeasibleError` (saying whether its local rows alone are feasible, so that
    the coupling rows are the culprit), and so does ``t = 0`` unless ``require_strict=False``.
    """
    sc = game.stacked_constraints()
    margins = []
    for i in range(game.num_coalitions):
        rows = game.coalition_rows(i)
        cols = game.coalition_columns(i)
        A, c = sc.A[rows][:, cols], sc.c[rows]
        norms = np.linalg.norm(A, axis=1)
        zero = norms == 0
        if np.any(zero & (c < 0)):
            k = int(rows[np.flatnonzero(zero & (c < 0))[0]])
            _report(game, i, f"constraint row {k} reads 0 <= {sc.c[k]:g}, which no point satisfies",
                    -np.inf, raise_on_failure)
        A, c, norms = A[~zero], c[~zero], norms[~zero]
        if len(c) == 0:
            margins.append(np.inf)
            continue
        cap = 1.0 + float(np.max(np.abs(c) / norms))
        # max t over (z, t): A z + t ||A_k|| <= c, t <= cap
        lhs = np.block([[A, norms[:, None]], [np.zeros((1, len(cols))), np.ones((1, 1))]])
        zt, _ = linprog(np.r_[np.zeros(len(cols)), -1.0], lhs, np.r_[c, cap],
                        f"Slater LP of coalition {i}")
        tv = float(zt[-1])
        margins.append(tv)
        if tv < -1e-9 * cap:
            _report(game, i, _infeasible(game, i, sc, rows, cols, tv), tv, raise_on_failure)
        elif tv <= 1e-9 * cap and require_strict:
            _report(game, i, f"the constraints have no strictly feasible point (Slater margin "
                    f"{tv:.3g}); Assumption 3 fails", tv, raise_on_failure)
    return margins


def _infeasible(game, i, sc, rows, cols, tv) -> str:
    """Say which rows of coalition ``i`` conflict: its coupling rows with its local ones, or
    the local rows of its agents already."""
    local = rows[rows < sc.n_local]
    A, c = sc.A[local][:, cols], sc.c[local]
    if game.p and len(local):
        try:
            linprog(np.zeros(len(cols)), A, c, "feasibility LP of the local rows")
            feasible = True
        except SolverError:
            feasible = False
        if feasible:
            return (f"the coupling constraint sum_j G_ij x_ij <= sum_j g_ij (coupling_A, coupling_b) "
                    f"cannot hold inside the local constraints B_ij x_ij <= b_ij (local_A, local_b) "
                    f"of its agents: the most feasible point violates some row by {-tv:.4g}")
    return f"the constraints are infeasible (the most feasible point violates some row by {-tv:.4g})"


def _report(game, i, problem, value, raise_on_failure):
    if raise_on_failure:
        fail(f"constraints of coalition {i} (agents {list(game.coalitions[i])})", problem,
             "loosen local_b / coupling_b so that some point satisfies every row strictly",
             InfeasibleError)


def check_assumptions(game: CoalitionGame, x, coalition_graphs: Sequence[Graph] | None = None,
                      global_graph: Graph | None = None) -> dict:
    """Check Assumptions 1-4 at ``x`` and return a JSON-ready dict of verdicts and numbers."""
    from ._certificate import certify

    cert = certify(game, x, exploitability=False)
    slater = slater_margins(game, raise_on_failure=False)
    out = {
        "assumption_1_strong_monotonicity": {
            "holds": cert.strongly_monotone and all(cert.coalition_convex),
            "monotonicity_margin": cert.monotonicity_margin,
            "coalition_convexity": list(cert.coalition_convexity),
            "exact": cert.is_quadratic,
        },
        "assumption_2_lipschitz": {"holds": bool(np.isfinite(cert.lipschitz)),
                                   "lipschitz": cert.lipschitz, "exact": cert.lipschitz_exact},
        "assumption_3_slater": {"holds": all(m > 0 for m in slater),
                                "margins": [float(m) for m in slater]},
    }
    if coalition_graphs is not None and global_graph is not None:
        a4 = {"coalition_graphs_connected": [g.is_connected() and not g.directed
                                              for g in coalition_graphs],
              "global_graph_strongly_connected": global_graph.is_strongly_connected(),
              "global_graph_weight_balanced": global_graph.is_weight_balanced()}
        a4["holds"] = all(a4["coalition_graphs_connected"]) and a4["global_graph_strongly_connected"]
        out["assumption_4_graphs"] = a4
    return out
