"""Why a game with feasible constraints can have no NE: it is unbounded.

On a bounded feasible set every game with continuous pseudo-gradient has an NE (a variational
inequality on a compact convex set has a solution). So when the oracle finds no NE although
the constraints are feasible, and some coalition's feasible set ``K_i`` is unbounded, the
game has no NE because of that unboundedness; :func:`unbounded_game_error` says so, with the
evidence: a recession direction ``d`` of ``K_i`` (``A_i d <= 0``) along which coalition
``i``'s cost decreases without limit (its own-action Hessian annihilates ``d`` and the slope
``F_i . d`` is negative, or, for other costs, the cost keeps falling at ``t = 1, 10, ..., 1e4``),
or, when no such direction exists, best responses that each exist but run off together.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.optimize import linprog

from ..errors import JaxneError, NoEquilibriumError
from ._qp import Projector
from ._scope import feasible_set_bounded

__all__ = ["unbounded_game_error"]


def _coalition_rows(game, A, c, i):
    cols = game.coalition_columns(i)
    Ai, ci = A[game.coalition_rows(i)][:, cols], c[game.coalition_rows(i)]
    keep = np.abs(Ai).sum(axis=1) > 0
    return cols, Ai[keep], ci[keep]


def _descent_direction(g, Ai, H=None):
    """``argmin g.d`` over ``{A_i d <= 0, |d|_inf <= 1}`` (and ``H d = 0`` when given), or None."""
    k = len(g)
    A_eq = None if H is None else H
    res = linprog(g, A_ub=Ai if len(Ai) else None, b_ub=np.zeros(len(Ai)) if len(Ai) else None,
                  A_eq=A_eq, b_eq=None if H is None else np.zeros(k), bounds=[(-1, 1)] * k,
                  method="highs")
    if res.status != 0 or res.fun >= -1e-6 * max(np.abs(g).max(), 1e-300):
        return None
    return res.x


def unbounded_game_error(game, A: np.ndarray, c: np.ndarray, x, quadratic: bool, found: str,
                         *, gross: bool = True) -> NoEquilibriumError | None:
    """A :class:`NoEquilibriumError` explaining ``found`` (what the oracle saw) when some
    coalition's feasible set is unbounded, evaluated at the point ``x`` (flat: the oracle's
    answer or last iterate; ``None``: the projection of 0).

    ``None`` when every feasible set is bounded (then an NE exists and the failure is
    numerical), or when no direction of decrease is found and the failure is not ``gross``."""
    unbounded = [i for i in range(game.num_coalitions)
                 if not feasible_set_bounded(*_coalition_rows(game, A, c, i)[1:])]
    if not unbounded:
        return None
    if x is None:
        try:
            x = Projector(A, c)(np.zeros(A.shape[1]))[0]
        except JaxneError:  # infeasible constraints: the oracle's own error says so
            return None
    xv = np.asarray(x, dtype=float).reshape(-1)
    xj = jnp.asarray(xv.reshape(game.n, game.r))
    F = np.asarray(game.pseudo_gradient(xj)).reshape(-1)
    M = np.asarray(game.pseudo_gradient_jacobian(xj))
    detail = None
    for i in unbounded:
        cols, Ai, _ = _coalition_rows(game, A, c, i)
        g, H = F[cols], 0.5 * (M[np.ix_(cols, cols)] + M[np.ix_(cols, cols)].T)
        detail = (_linear_decrease(i, g, H, Ai) if quadratic
                  else _sampled_decrease(game, i, xv, cols, g, Ai))
        if detail is not None:
            break
    if detail is None and not gross:
        return None
    if detail is None:
        detail = (f"the feasible sets of coalitions {unbounded} are unbounded and the best "
                  "responses run off along them together")
    return NoEquilibriumError(
        f"game: no NE: the game is unbounded: {detail}; the oracle found {found}. Fix: bound "
        "the actions (local_A/local_b or coupling_A/coupling_b), or make each cost grow in every "
        "direction its constraints leave open (e.g. a quadratic term)")


def _linear_decrease(i, g, H, Ai) -> str | None:
    """A quadratic cost's direction of unbounded decrease, in words (``H d = 0``, ``g . d < 0``), or None."""
    Hn = np.where(np.abs(H) > 1e-12 * max(np.abs(H).max(), 1e-300), H, 0.0)
    d = _descent_direction(g, Ai, Hn)
    if d is None:
        return None
    return (f"coalition {i}'s cost decreases without limit along d = "
            f"{np.round(d, 6).tolist()} (its feasible set is unbounded that way and "
            f"its cost is linear along it, slope {g @ d:.4g})")


def _sampled_decrease(game, i, xv, cols, g, Ai) -> str | None:
    """A recession direction along which coalition ``i``'s cost keeps falling at ``t = 1, 10,
    ..., 1e4``, in words, or None."""
    d = _descent_direction(g, Ai)
    if d is None:
        return None
    Jt = []
    for t in (1.0, 10.0, 100.0, 1e3, 1e4):
        v = xv.copy()
        v[cols] += t * d
        Jt.append(float(np.asarray(game.coalition_costs(jnp.asarray(v.reshape(game.n, game.r))))[i]))
    if all(b <= a for a, b in zip(Jt, Jt[1:])) and Jt[-1] < Jt[0]:
        return (f"coalition {i}'s cost keeps decreasing along d = {np.round(d, 6).tolist()} "
                f"(an unbounded direction of its feasible set): "
                f"{', '.join(f'{v:.4g}' for v in Jt)} at t = 1, 10, 100, 1e3, 1e4")
    return None
