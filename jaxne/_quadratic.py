"""Whether a game is quadratic, and its exact affine model ``F(z) = M vec(z) + q``.

A game whose every cost is quadratic has an affine pseudo-gradient ``F``; the oracle then
solves one affine VI (:func:`jaxne.solve_ne`) and the certificate reads ``F`` and ``dF/dx``
off the model (:func:`jaxne.certify`). Quadratic means proved so, in one of two ways:

- **a declaration**: a cost with a method ``quadratic_form() -> (P, p)`` (as
  :class:`jaxne.random_games.QuadraticCost`) gives its matrices; the model is a few numpy
  means (:func:`model_of_form`), checked once against ``J`` itself at a random point
  (:func:`check_declaration`: a wrong declaration is refused, naming ``cost.quadratic_form``);
- **the jaxpr**: :func:`jaxne._polynomial.degree` reads ``J``'s jaxpr and proves every cost a
  polynomial of degree at most 2 in the actions; the origin's Jacobian is then the exact ``M``
  and ``q = F(0)``. ``dF/dx`` at two random points must agree with it to ``rtol`` (a check of the
  proof's rules and of custom derivative rules, which the jaxpr does not show).

Agreement at sampled points is never enough: a kink, a step or a narrow well that the points
miss would make the model a different game. A cost the jaxpr does not prove quadratic goes the
non-quadratic way (Josephy-Newton, a local or sampled certificate, the loop on its own gradient).

Every function takes the :class:`jaxne.CoalitionGame`; its methods ``is_quadratic``,
``declared_quadratic`` and ``quadratic_model`` call them. Results are kept per game object
(:func:`jaxne._memo.memo`) and, for the jaxpr verdict, per content key, so that a scenario
loaded again does not pay the proof and the Jacobians again.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._memo import memo, shared
from ._polynomial import degree
from .errors import fail

__all__ = ["check_declaration", "declared_form", "declared_model", "exact_model",
           "model_of_form", "monotonicity_margin", "verdict"]

def verdict(game, rtol: float = 1e-9, seed: int = 0) -> tuple:
    """``(is_quadratic, dF/dx at 0 or the declared M, the declared q or None)`` (``M`` is
    ``None`` for a game that is not quadratic), computed on the first call for this game (later
    calls return it, whatever their ``rtol`` and ``seed``).

    The random points of the checks are spread over the scale of the constraint data (the
    largest ``|b|``).
    """
    kept = memo(game)
    if "quadratic" in kept:
        return kept["quadratic"]
    scale = 1.0
    for b in (game.local_b, game.coupling_b):
        if b is not None and b.size:
            scale = max(scale, float(np.max(np.abs(np.asarray(b)))))
    rng = np.random.default_rng(seed)
    form = declared_form(game)
    if form is not None:  # no content key: hashing the matrices costs more than this
        check_declaration(game, *form, rng.normal(size=(game.n, game.r)) * scale, rtol)
        kept["quadratic"] = (True, *model_of_form(game, *form))
        return kept["quadratic"]
    kept["quadratic"] = shared(game, "quadratic verdict",
                               lambda: _proved_verdict(game, rng, scale, rtol))
    return kept["quadratic"]


def _proved_verdict(game, rng, scale: float, rtol: float) -> tuple:
    """``(is_quadratic, dF/dx at 0, None)``: quadratic when the jaxpr proves every cost of
    degree <= 2 in the actions and ``dF/dx`` at two random points agrees with the origin's."""
    if degree(game.cost, jax.ShapeDtypeStruct((game.n, game.r), jnp.float64)) > 2:
        return (False, None, None)
    J0 = np.asarray(game.pseudo_gradient_jacobian(jnp.zeros((game.n, game.r))))
    result = bool(np.all(np.isfinite(J0)))  # a cost undefined at 0 is not quadratic
    for _ in range(2 if result else 0):
        x = jnp.asarray(rng.normal(size=(game.n, game.r)) * scale)
        J1 = np.asarray(game.pseudo_gradient_jacobian(x))
        if not np.all(np.isfinite(J1)) or np.max(np.abs(J1 - J0)) > rtol * max(
                np.max(np.abs(J0)), np.max(np.abs(J1)), 1e-300):
            result = False
            break
    return (result, J0, None)


def declared_model(game) -> tuple[np.ndarray, np.ndarray] | None:
    """``(M, q)`` from the cost's ``quadratic_form()``, or ``None`` when it declares none
    (:meth:`jaxne.CoalitionGame.declared_quadratic`)."""
    form = declared_form(game)
    return None if form is None else model_of_form(game, *form)


def declared_form(game) -> tuple[np.ndarray, np.ndarray] | None:
    """The cost's ``quadratic_form()`` as float64 numpy ``(P, p)``, checked, or ``None``.

    Raises :class:`jaxne.errors.ValidationError` naming ``cost.quadratic_form`` for matrices
    of the wrong shape or not finite.
    """
    form = getattr(game.cost, "quadratic_form", None)
    form: Any = form() if callable(form) else None  # a pair (P, p), checked below
    if form is None:
        return None
    nr = game.n * game.r
    P, p = (np.asarray(a, dtype=np.float64) for a in form)
    if P.shape != (game.n, nr, nr) or p.shape != (game.n, nr):
        fail("cost.quadratic_form", f"returned P of shape {P.shape} and p of shape {p.shape}",
             f"return P: (n, n r, n r) = {(game.n, nr, nr)} and p: (n, n r) = {(game.n, nr)}")
    # a finite sum has no inf or NaN entry (one read of P, where isfinite writes 124 MB of
    # flags at 120 agents); a sum that overflows is checked entry by entry
    with np.errstate(over="ignore", invalid="ignore"):
        sums = np.isfinite(P.sum()) and np.isfinite(p.sum())
    if not sums and not (
            np.all(np.isfinite(P)) and np.all(np.isfinite(p))):
        fail("cost.quadratic_form", "returned non-finite entries", "return finite P and p")
    return P, p


def model_of_form(game, P: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(M, q)`` from the checked ``(P, p)``: coalition ``i``'s rows of ``M`` are the mean over
    its members of ``sym(P_a)``'s rows, and of ``q`` the mean of ``p_a`` (where autodiff would
    cost ``n r`` passes through ``J``: 14 of the oracle's 18 s at 120 agents, measured)."""
    nr = game.n * game.r
    M, q = np.empty((nr, nr)), np.empty(nr)
    for members in game.coalitions:  # consecutive agents: slices are views, not copies
        m, rows = slice(members[0], members[-1] + 1), slice(members[0] * game.r,
                                                            (members[-1] + 1) * game.r)
        M[rows] = 0.5 * (P[m, rows, :].mean(axis=0) + P[m, :, rows].mean(axis=0).T)
        q[rows] = p[m, rows].mean(axis=0)
    return M, q


def check_declaration(game, P: np.ndarray, p: np.ndarray, x: np.ndarray, rtol: float) -> None:
    """Refuse a ``quadratic_form`` ``(P, p)`` that disagrees with ``J`` at ``x`` (and the
    origin): two different quadratics agree at a random point with probability 0."""
    v = x.reshape(-1)
    quad, lin = 0.5 * ((P @ v) @ v), p @ v
    Jx, J0 = (np.asarray(game.agent_costs(a)) for a in (jnp.asarray(x), jnp.zeros(x.shape)))
    J = Jx - J0  # a constant in J cancels here, to its rounding (hence |J0| in the scale)
    gap = np.abs(J - quad - lin)
    if not np.all(gap <= rtol * (np.abs(quad) + np.abs(lin) + np.abs(Jx) + np.abs(J0) + 1e-300)):
        a = int(np.argmax(gap))
        fail("cost.quadratic_form", f"its matrices give J_{a}(x) - J_{a}(0) = "
             f"{quad[a] + lin[a]:.12g} at a random point where J itself gives {J[a]:.12g}",
             "return the P and p of J_a(x) = 1/2 v^T P_a v + p_a^T v + const, v = vec(x), or "
             "None when J is not quadratic")


def exact_model(game) -> tuple[np.ndarray, np.ndarray]:
    """``(M, q)`` with ``F(z) = M vec(z) + q`` exactly (:meth:`jaxne.CoalitionGame.quadratic_model`).

    ``M`` is the matrix :func:`verdict` computed (reused, not recomputed: a Jacobian costs
    ``n r`` reverse passes); for an autodiff model ``q = F(0)``. Raises ``ValueError`` for a
    game that is not quadratic, and ``game.require_finite``'s error when ``F(0)`` is not finite.
    """
    quadratic, M, q = verdict(game)
    if not quadratic:
        raise ValueError("quadratic_model: the game is not quadratic (its pseudo-gradient "
                         "is not affine); use affine_model(x) for a linearisation at x")
    if q is None:  # autodiff: M is dF/dx at 0, q = F(0)
        zero = jnp.zeros((game.n, game.r))
        q = np.asarray(game.pseudo_gradient(zero)).reshape(-1)
        game.require_finite(zero, "x = 0 (the quadratic model's origin)", q, M)
        memo(game)["quadratic"] = (True, M, q)
    return M, q


def monotonicity_margin(game) -> float:
    """``lambda_min(sym M)`` of the exact model (:func:`exact_model`), once per game object.

    The oracle's monotonicity check and the certificate's margin are this one number for a
    quadratic game (``dF/dx = M`` everywhere): one eigendecomposition, 6 ms at 120 agents,
    instead of one per use.
    """
    kept = memo(game)
    if "margin" not in kept:
        M, _ = exact_model(game)
        kept["margin"] = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    return kept["margin"]
