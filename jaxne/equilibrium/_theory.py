"""Theorem 1's sufficient gain bounds, with every constant they use.

Theorem 1 (proof, Step 1 and Step 2) asks for

- ``alpha > 2 + ||B||^2 + 2 l^2 / h + n / 2``,
- ``kappa > (2 / lambda_L) (1/2 + l c_p + l^2 / h + l^2 / 2)``,
- ``beta  > (1 / min_i lambda_min(Q_i)) (l c_p + 8 l^2 c_p^2 / h + 1 / h + 1/2)``,
- ``gamma > 1/4``,

with ``h`` (hbar) the strong-monotonicity constant, ``l`` the Lipschitz constant, ``||B||``
the norm of the block-diagonal local constraint matrix, ``lambda_L`` the smallest eigenvalue
of ``Xi (L + L^T) Xi^T`` with ``L = Lbar (x) I_{nr}`` (the global digraph), and ``(P_i, Q_i)``
a Lyapunov pair of the gradient tracker's matrix ``M_i``, ``c_p = max_i lambda_max(P_i)``.

Two facts the paper does not say are checked here (NOTES.md, erratum 9):

- ``Xi (L + L^T) Xi^T`` is block-diagonal with blocks ``Lbar_{-l} + Lbar_{-l}^T`` (the
  Laplacian with row and column ``l`` removed), one per agent ``l``; its smallest eigenvalue
  is positive for undirected or weight-balanced digraphs but can be negative for a merely
  strongly connected one (Fig. 2(c): -0.098), where the kappa bound has no meaning. The
  action estimator still converges when every ``-Lbar_{-l}`` is Hurwitz, which is reported.
- With ``h <= 0`` (a game that is not strongly monotone, as the printed USV example) none of
  the alpha, beta, kappa bounds exists.

The consensus gain ``sigma`` (:class:`jaxne.Gains`, jaxne's extension of (LagMulti)) is **not
covered**: the proof is written for ``sigma = 1``, and these bounds say nothing about a loop
with ``sigma != 1`` unless you extend the proof (Step 1's Lyapunov function weighs the coupling
multipliers' consensus error with the Laplacian, which ``sigma`` rescales). The gains
:func:`sufficient_gains` returns have ``sigma = 1``.

Choice of ``l``: the proof uses one ``l`` both for ``F`` (ch5_vvv2) and for the tracker
inputs ``H = Gamma`` (ch5_vvv4: each ``dJ_ij/dx_ik``, undivided by ``m_i``), so the bounds use
``l = max(l_F, l_Gamma)``; both constants are returned, and ``with_ell_F`` repeats the bounds
with ``l = l_F`` alone (the reading of NOTES.md erratum 9: alpha > 709, beta > 8185 on
``usv-monotone``), which is not sufficient by the proof when ``l_Gamma > l_F``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from .._game import CoalitionGame
from .._graphs import Graph, validate_graphs
from ..errors import fail

__all__ = ["gain_bounds", "sufficient_gains", "tracker_matrix", "estimator_lambda"]


def tracker_matrix(L: np.ndarray) -> np.ndarray:
    """The small factor of ``M_i`` (TrackGrad's error system) for Laplacian ``L`` of size m.

    ``M_i = [[-I - L, -L U], [U^T L, 0]] (x) I_{r m}`` with ``U`` an orthonormal basis of
    ``1^perp``; the Kronecker factor changes neither Hurwitz-ness nor the Lyapunov pair's
    eigenvalues (with ``Q = I``), so the ``(2m-1)``-square factor is returned.
    """
    m = L.shape[0]
    basis = np.linalg.svd(np.ones((1, m)))[2]  # first row is 1/sqrt(m)
    U = basis[1:].T  # (m, m-1)
    return np.block([[-np.eye(m) - L, -L @ U], [U.T @ L, np.zeros((m - 1, m - 1))]])


def estimator_lambda(Lbar: np.ndarray) -> tuple[float, float]:
    """``(lambda_min(Xi (L+L^T) Xi^T), max Re eig(-Xi L Xi^T))`` from grounded Laplacians."""
    n = Lbar.shape[0]
    lam, hur = np.inf, -np.inf
    for l in range(n):
        keep = np.delete(np.arange(n), l)
        Lg = Lbar[np.ix_(keep, keep)]
        if len(keep):
            lam = min(lam, float(np.linalg.eigvalsh(Lg + Lg.T).min()))
            hur = max(hur, float(np.linalg.eigvals(-Lg).real.max()))
    return lam, hur


def _lipschitz_gamma(game: CoalitionGame, x) -> float:
    """``|| d Gamma / d x ||_2`` with every estimate equal to ``x`` (exact for quadratic costs)."""
    def gamma(y):
        chi = jnp.broadcast_to(y, (game.n,) + y.shape)
        return game.partial_gradients(chi).reshape(-1)

    Jg = np.asarray(jax.jit(jax.jacfwd(gamma))(jnp.asarray(x))).reshape(-1, game.n * game.r)
    return float(np.linalg.norm(Jg, 2))


def gain_bounds(game: CoalitionGame, coalition_graphs: Sequence[Graph], global_graph: Graph,
                B=None, *, x=None) -> dict:
    """Theorem 1's sufficient lower bounds on the gains, and every constant they use.

    **Arguments:**

    - ``game``: the :class:`jaxne.CoalitionGame`.
    - ``coalition_graphs``: one undirected connected :class:`jaxne.Graph` per coalition.
    - ``global_graph``: the strongly connected digraph for action estimation.
    - ``B``: the local constraint matrix: ``None`` (use ``game.local_A``), an ``(n, q, r)``
      array of blocks ``B_ij``, a 2-D matrix, or the number ``||B||`` itself.
    - ``x``: where ``h`` and ``l`` are evaluated for non-quadratic games (default ``0``).

    **Returns:** a dict with ``alpha``, ``beta``, ``kappa``, ``gamma`` (each a bound or
    ``None``), ``reasons`` (why a bound is ``None``), and ``constants``: ``hbar``, ``ell``,
    ``ell_F``, ``ell_Gamma``, ``norm_B``, ``n``, ``lambda_L``, ``estimator_hurwitz_abscissa``,
    ``lambda_min_Q`` (``Q_i = I``), ``c_p``, ``c_p_per_coalition``, ``exact``.
    """
    validate_graphs(game, coalition_graphs, global_graph)
    x = jnp.zeros((game.n, game.r)) if x is None else game.check_point(x)
    Jac = np.asarray(game.pseudo_gradient_jacobian(x))
    hbar = float(np.linalg.eigvalsh(0.5 * (Jac + Jac.T)).min())
    ell_F = float(np.linalg.norm(Jac, 2))
    ell_G = _lipschitz_gamma(game, x)
    ell = max(ell_F, ell_G)
    norm_B = _norm_B(game, B)
    lam_L, hurwitz = estimator_lambda(global_graph.laplacian())
    cps, lamQ = _lyapunov_c_p(coalition_graphs), 1.0
    c_p = max(cps)
    n = game.n
    out, reasons = _bounds(hbar, ell, norm_B, n, lam_L, hurwitz, c_p, lamQ)
    out["with_ell_F"] = _bounds(hbar, ell_F, norm_B, n, lam_L, hurwitz, c_p, lamQ)[0]
    out["reasons"] = reasons
    out["constants"] = {
        "hbar": hbar, "ell": ell, "ell_F": ell_F, "ell_Gamma": ell_G, "norm_B": norm_B,
        "n": n, "lambda_L": lam_L, "estimator_hurwitz_abscissa": hurwitz,
        "lambda_min_Q": lamQ, "c_p": c_p, "c_p_per_coalition": cps,
        "exact": game.is_quadratic(),
    }
    return out


def _norm_B(game: CoalitionGame, B) -> float:
    """``||B||`` from :func:`gain_bounds`'s ``B`` argument (``None``: ``game.local_A``)."""
    if B is None:
        return 0.0 if game.local_A is None else float(
            max(np.linalg.norm(np.asarray(b), 2) for b in game.local_A))
    if np.ndim(B) == 0:
        norm_B = float(B)
        if not np.isfinite(norm_B) or norm_B < 0:
            fail("B", f"a norm must be finite and >= 0, got {B!r}", "pass ||B|| or the matrix")
        return norm_B
    if np.ndim(B) == 3:
        return float(max(np.linalg.norm(b, 2) for b in np.asarray(B, dtype=float)))
    if np.ndim(B) == 2:
        return float(np.linalg.norm(np.asarray(B, dtype=float), 2))
    fail("B", f"expected a number, a matrix or (n, q, r) blocks, got ndim {np.ndim(B)}",
         "pass game.local_A or its norm")


def _lyapunov_c_p(coalition_graphs: Sequence[Graph]) -> list[float]:
    """Per coalition: ``lambda_max(P_i)`` of the Lyapunov pair ``(P_i, Q_i = I)`` of ``M_i``."""
    cps = []
    for g in coalition_graphs:
        Ms = tracker_matrix(g.laplacian())
        if Ms.shape[0] == 1:  # a one-agent coalition: M_i = -I
            cps.append(0.5)
            continue
        P = scipy.linalg.solve_continuous_lyapunov(Ms.T, -np.eye(Ms.shape[0]))
        cps.append(float(np.linalg.eigvalsh(0.5 * (P + P.T)).max()))
    return cps


def _bounds(hbar, ell, norm_B, n, lam_L, hurwitz, c_p, lamQ):
    reasons = {}
    out: dict[str, Any] = {"gamma": 0.25}  # each bound a float or None; gain_bounds adds dicts
    if hbar <= 0:
        why = (f"the game is not strongly monotone (hbar = {hbar:+.6g} <= 0): Theorem 1 does "
               "not apply and no gains are known to suffice")
        out.update(alpha=None, beta=None, kappa=None)
        reasons.update(alpha=why, beta=why, kappa=why)
    else:
        out["alpha"] = 2 + norm_B**2 + 2 * ell**2 / hbar + n / 2
        out["beta"] = (ell * c_p + 8 * ell**2 * c_p**2 / hbar + 1 / hbar + 0.5) / lamQ
        if lam_L > 0:
            out["kappa"] = 2 / lam_L * (0.5 + ell * c_p + ell**2 / hbar + ell**2 / 2)
        else:
            out["kappa"] = None
            reasons["kappa"] = (
                f"lambda_min(Xi (L + L^T) Xi^T) = {lam_L:+.4g} <= 0 for this digraph (it is "
                "strongly connected but not weight-balanced; the Gadjov-Pavel lemma the proof "
                "cites needs that), so the kappa bound has no meaning; the estimator itself "
                f"{'converges' if hurwitz < 0 else 'may not converge'} (max Re eig of "
                f"-Xi L Xi^T = {hurwitz:+.4g})")
    return out, reasons


def sufficient_gains(bounds: dict, gains, factor: float = 1.01):
    """Gains just above Theorem 1's sufficient bounds: ``(Gains, note)``, or ``(None, reason)``.

    ``bounds`` is :func:`gain_bounds`'s result; each of alpha, beta, kappa becomes ``factor``
    times its bound, gamma ``max(gamma, factor / 4)``. A gain whose bound has no meaning (the
    kappa bound on a digraph that is not weight-balanced) keeps its value in ``gains``, and
    the note says so. No alpha bound (a game that is not strongly monotone): ``None``.
    """
    from ..dynamics import Gains

    if bounds.get("alpha") is None:
        return None, f"no sufficient gains: {bounds['reasons'].get('alpha')}"
    g = gains.to_dict()
    vals = {k: (factor * bounds[k] if bounds.get(k) else g[k]) for k in ("alpha", "beta", "kappa")}
    vals["gamma"] = max(g["gamma"], factor * bounds["gamma"])
    vals["sigma"] = 1.0  # Theorem 1 is proved for the printed (LagMulti) only
    missing = [k for k in ("alpha", "beta", "kappa") if not bounds.get(k)]
    note = f"{factor:g} x Theorem 1's sufficient bounds" + (
        f"; no bound for {missing}, the given value is kept ({bounds['reasons']})" if missing else "")
    return Gains(**vals), note
