"""The reference NE oracle: convex KKT programmes on cvxpy + clarabel, then a certificate.

For a quadratic game (detected by :meth:`CoalitionGame.is_quadratic`) the pseudo-gradient is
affine, ``F(x) = M x + q``, and the NE conditions (the paper's KKT lemma, constraint_ija-ijf)
are one convex QP when ``M + M^T >= 0`` (:func:`jaxne._qp.affine_vi_kkt`). For smooth
non-quadratic costs the oracle runs a Josephy-Newton sequence of such QPs on the game
linearised at the current point, safeguarded by a backtracking line search on the natural
residual ``||x - P_K(x - F(x)/l)||`` and, should Newton stall, projected pseudo-gradient
steps.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._qp import Projector, affine_vi_kkt
from .certificate import Certificate, _split_multipliers, certify
from .errors import NotMonotoneError, SolverError
from .game import CoalitionGame

__all__ = ["NEResult", "solve_ne"]


@dataclasses.dataclass(frozen=True)
class NEResult:
    """The oracle's answer.

    - ``x``: ``(n, r)`` NE actions.
    - ``local_multipliers``: ``(n, q)`` multipliers ``omega*`` of ``B_ij x_ij <= b_ij``.
    - ``coupling_multipliers``: ``(N, p)`` multipliers ``P_+(lambda_i*)``, one per coalition.
    - ``certificate``: :class:`jaxne.Certificate` of ``x`` with these multipliers.
    - ``method``: ``"qp"`` (quadratic game) or ``"josephy-newton"``.
    - ``iterations``: QPs solved.
    """

    x: np.ndarray
    local_multipliers: np.ndarray
    coupling_multipliers: np.ndarray
    certificate: Certificate
    method: str
    iterations: int

    def to_dict(self) -> dict:
        """JSON-ready summary (actions, multipliers, certificate)."""
        return {"x": self.x.tolist(), "local_multipliers": self.local_multipliers.tolist(),
                "coupling_multipliers": self.coupling_multipliers.tolist(),
                "method": self.method, "iterations": self.iterations,
                "certificate": self.certificate.to_dict()}


def _require_monotone(M: np.ndarray, where: str) -> float:
    S = 0.5 * (M + M.T)
    margin = float(np.linalg.eigvalsh(S).min())
    tol = 1e-10 * max(np.abs(M).max(), 1e-300)
    if margin < -tol:
        raise NotMonotoneError(
            f"game: the pseudo-gradient is not monotone {where} (min eigenvalue of the symmetric "
            f"part of dF/dx is {margin:+.6g}), so the NE conditions are not a convex programme "
            "and the NE may not exist or be unique. Fix: make the costs convex in each "
            "coalition's own actions and the coupling between coalitions weaker (see "
            "jaxne.certify(game, x) for the per-coalition convexity margins)")
    return margin


def solve_ne(
    game: CoalitionGame,
    *,
    x0: Float[Array, "n r"] | None = None,
    tol: float = 1e-11,
    max_iter: int = 50,
    check_slater: bool = True,
) -> NEResult:
    """Compute and certify the NE of ``game``.

    **Arguments:**

    - ``game``: a :class:`jaxne.CoalitionGame` whose pseudo-gradient is monotone.
    - ``x0``: start of the Josephy-Newton iteration (non-quadratic games); default ``0``.
    - ``tol``: relative natural-residual tolerance of the Josephy-Newton iteration.
    - ``max_iter``: most QPs in that iteration.
    - ``check_slater``: check Assumption 3 first (raises on infeasible constraints).

    **Returns:** an :class:`NEResult`. Raises :class:`jaxne.errors.NotMonotoneError` for a
    non-monotone game, :class:`jaxne.errors.InfeasibleError` for infeasible constraints and
    :class:`jaxne.errors.SolverError` when clarabel fails or the iteration does not converge.
    """
    if check_slater:
        game.check_slater()
    sc = game.stacked_constraints()
    A, c = sc.A, sc.c
    if game.is_quadratic():
        M, q = game.affine_model(jnp.zeros((game.n, game.r)))
        _require_monotone(M, "")
        z, y, _ = affine_vi_kkt(M, q, A, c)
        method, its = "qp", 1
    else:
        z, y, its = _josephy_newton(game, A, c, x0, tol, max_iter)
        method = "josephy-newton"
    x = z.reshape(game.n, game.r)
    loc, cpl = _split_multipliers(game, y)
    cert = certify(game, x, local_multipliers=loc, coupling_multipliers=cpl)
    return NEResult(x=x, local_multipliers=loc, coupling_multipliers=cpl, certificate=cert,
                    method=method, iterations=its)


def _josephy_newton(game, A, c, x0, tol, max_iter):
    proj = Projector(A, c)
    x = np.zeros(game.n * game.r) if x0 is None else np.asarray(game.check_point(x0, "x0")).reshape(-1)
    x = proj(x)[0]

    def F(v):
        return np.asarray(game.pseudo_gradient(jnp.asarray(v.reshape(game.n, game.r)))).reshape(-1)

    def residual(v, step):
        return float(np.linalg.norm(v - proj(v - step * F(v))[0]))

    M, q = game.affine_model(jnp.asarray(x.reshape(game.n, game.r)))
    lip = max(float(np.linalg.norm(M, 2)), 1e-300)
    step = 1.0 / lip
    scale = 1.0 + np.linalg.norm(x)
    res = residual(x, step)
    y = np.zeros(A.shape[0])
    for it in range(1, max_iter + 1):
        M, q = game.affine_model(jnp.asarray(x.reshape(game.n, game.r)))
        margin = _require_monotone(M, f"at iterate {it}")
        z, y, _ = affine_vi_kkt(M, q, A, c)
        t = 1.0
        while t >= 1.0 / 1024:
            cand = x + t * (z - x)
            rc = residual(cand, step)
            if rc <= (1 - 1e-4 * t) * res or rc <= tol * scale:
                break
            t *= 0.5
        else:  # safeguard: projected pseudo-gradient step, contractive when strongly monotone
            tau = max(margin, 1e-12 * lip) / lip**2
            cand = proj(x - tau * F(x))[0]
            rc = residual(cand, step)
        x, res = cand, rc
        scale = 1.0 + np.linalg.norm(x)
        if res <= tol * scale:
            M, q = game.affine_model(jnp.asarray(x.reshape(game.n, game.r)))
            z, y, _ = affine_vi_kkt(M, q, A, c)
            return z, y, it + 1
    raise SolverError(
        f"solve_ne: Josephy-Newton did not converge in {max_iter} QPs (natural residual "
        f"{res:.3e}, tolerance {tol * scale:.3e}). Fix: raise max_iter, start nearer with x0, "
        "or check that the game is strongly monotone (jaxne.certify)")
