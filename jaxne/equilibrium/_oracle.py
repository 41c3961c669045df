"""The reference NE oracle: convex KKT programmes on cvxpy + clarabel, then a certificate.

For a quadratic game (proved by :meth:`CoalitionGame.is_quadratic` from the cost's jaxpr) the
pseudo-gradient is affine, ``F(x) = M x + q``, and the NE conditions (the paper's KKT lemma,
constraint_ija-ijf) are one convex QP when ``M + M^T >= 0``
(:func:`jaxne.equilibrium._qp.affine_vi_kkt`, which tries a primal-dual active-set method first
and keeps its answer only at rounding-level KKT error;
``M`` and ``q`` come from the cost's declared matrices when it has them,
:meth:`CoalitionGame.declared_quadratic`). For smooth
non-quadratic costs the oracle runs a Josephy-Newton sequence of such QPs on the game
linearised at the current point, safeguarded by a backtracking line search on the natural
residual ``||x - P_K(x - F(x)/l)||`` and, should Newton stall, projected pseudo-gradient
steps. It stops when the natural residual or the Newton step is below ``tol (1 + ||x||)``; the
step test matters because the residual is measured through a clarabel projection, whose
accuracy (about 1e-11) can sit above ``tol`` while Newton has converged.
"""

from __future__ import annotations

import dataclasses
import warnings

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _quadratic as quadratic
from .._game import CoalitionGame
from ..errors import AccuracyWarning, NotMonotoneError, SolverError
from ._assumptions import slater_margins
from ._certificate import Certificate, certify, split_multipliers
from ._existence import unbounded_game_error
from ._qp import Projector, affine_vi_kkt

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
    - ``solver_status``: ``"optimal"``, or ``"optimal_inaccurate"`` when clarabel said so for
      any of those QPs (an :class:`jaxne.errors.AccuracyWarning` then carries the certificate).
    """

    x: np.ndarray
    local_multipliers: np.ndarray
    coupling_multipliers: np.ndarray
    certificate: Certificate
    method: str
    iterations: int
    solver_status: str = "optimal"

    def to_dict(self) -> dict:
        """JSON-ready summary (actions, multipliers, certificate)."""
        return {"x": self.x.tolist(), "local_multipliers": self.local_multipliers.tolist(),
                "coupling_multipliers": self.coupling_multipliers.tolist(),
                "method": self.method, "iterations": self.iterations,
                "solver_status": self.solver_status,
                "certificate": self.certificate.to_dict()}


def _require_monotone(M: np.ndarray, where: str, margin: float | None = None) -> float:
    """``lambda_min(sym M)`` (``margin`` when already known), or :class:`NotMonotoneError`."""
    if margin is None:
        margin = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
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
    kkt_tol: float = 1e-6,
    exploit_tol: float = 1e-6,
) -> NEResult:
    """Compute and certify the NE of ``game``.

    **Arguments:**

    - ``game``: a :class:`jaxne.CoalitionGame` whose pseudo-gradient is monotone.
    - ``x0``: start of the Josephy-Newton iteration (non-quadratic games); default ``0``.
    - ``tol``: relative natural-residual tolerance of the Josephy-Newton iteration.
    - ``max_iter``: most QPs in that iteration.
    - ``check_slater``: check Assumption 3 first (raises on infeasible constraints).
    - ``kkt_tol``, ``exploit_tol``: the answer is refused (``SolverError`` with the numbers)
      unless its relative KKT residual and relative exploitability are within these.

    **Returns:** an :class:`NEResult` whose certificate says its ``scope`` (global, or local
    for a non-quadratic game whose convexity the samples cannot establish). Raises
    :class:`jaxne.errors.NotMonotoneError` for a non-monotone game, or when the certificate's
    sampled search finds a cheaper response than the KKT point (a local NE only);
    :class:`jaxne.errors.NoEquilibriumError` when no NE exists because the game is unbounded;
    :class:`jaxne.errors.ValidationError` naming ``cost`` when it is not finite at a point
    the oracle needs; :class:`jaxne.errors.InfeasibleError` for infeasible constraints and
    :class:`jaxne.errors.SolverError` when clarabel fails, the iteration does not converge, or
    the certificate fails; warns :class:`jaxne.errors.AccuracyWarning` when clarabel reports an
    inaccurate solution that the certificate still accepts.
    """
    if check_slater:
        slater_margins(game)
    sc = game.stacked_constraints()
    A, c = sc.A, sc.c
    if game.is_quadratic():
        z, y, method, its, statuses = _solve_quadratic(game, A, c)
    else:
        z, y, method, its, statuses = _solve_nonquadratic(game, A, c, x0, tol, max_iter)
    x = z.reshape(game.n, game.r)
    loc, cpl = split_multipliers(game, y)
    cert = certify(game, x, local_multipliers=loc, coupling_multipliers=cpl)
    _refuse_local_ne(game, x, cert)
    numbers = _refuse_failed_certificate(game, A, c, z, cert, statuses, kkt_tol, exploit_tol)
    inaccurate = [s for s in statuses if s != "optimal"]
    if inaccurate:
        warnings.warn(AccuracyWarning(
            f"solve_ne: clarabel reported '{inaccurate[0]}' for {len(inaccurate)} of "
            f"{len(statuses)} KKT programmes; the certificate accepts the point ({numbers})"),
            stacklevel=2)
    return NEResult(x=x, local_multipliers=loc, coupling_multipliers=cpl, certificate=cert,
                    method=method, iterations=its,
                    solver_status="optimal_inaccurate" if inaccurate else "optimal")


def _solve_quadratic(game, A, c):
    """A quadratic game's NE as one convex KKT QP: ``(z, y, method, QPs, statuses)``."""
    M, q = game.quadratic_model()
    _require_monotone(M, "", quadratic.monotonicity_margin(game))
    try:
        z, y, status = affine_vi_kkt(M, q, A, c)
    except SolverError as exc:
        _raise_if_unbounded(game, A, c, None, True, "no KKT point (clarabel: the KKT "
                            "programme is infeasible)", exc)
        raise
    return z, y, "qp", 1, [status]


def _solve_nonquadratic(game, A, c, x0, tol, max_iter):
    """A smooth game's KKT point by Josephy-Newton: ``(z, y, method, QPs, statuses)``."""
    statuses = []
    try:
        z, y, its = _josephy_newton(game, A, c, x0, tol, max_iter, statuses)
    except SolverError as exc:
        _raise_if_unbounded(game, A, c, getattr(exc, "last_iterate", None), False,
                            str(exc).split(". Fix:")[0].removeprefix("solve_ne: "), exc,
                            gross=False)
        raise
    return z, y, "josephy-newton", its, statuses


def _refuse_failed_certificate(game, A, c, z, cert, statuses, kkt_tol, exploit_tol) -> str:
    """Raise when the certificate exceeds the tolerances (an unboundedness error when one
    explains it, else :class:`SolverError`); returns the certificate's numbers in words."""
    rel = cert.relative_exploitability
    numbers = (f"relative KKT residual {cert.kkt_residual:.2e}, relative exploitability "
               f"{'n/a' if rel is None else format(rel, '.2e')}")
    bad_exploit = rel is not None and rel > exploit_tol
    if cert.kkt_residual > kkt_tol or bad_exploit:
        _raise_if_unbounded(game, A, c, z, game.is_quadratic(),
                            f"a point that fails its certificate ({numbers})", None,
                            gross=cert.kkt_residual > 1e-3 or (rel is not None and rel > 1e-3))
        raise SolverError(f"solve_ne: the computed point fails its certificate ({numbers}; "
                          f"tolerances {kkt_tol:g}, {exploit_tol:g}; clarabel status "
                          f"{sorted(set(statuses))}). Fix: rescale the costs and constraints "
                          "towards 1, or check strong monotonicity (jaxne.certify)")
    return numbers


def _raise_if_unbounded(game, A, c, x, quadratic, found, cause, gross=True) -> None:
    """Raise :func:`jaxne.equilibrium._existence.unbounded_game_error`'s error when it has one (an
    unbounded feasible set explains why no NE was found)."""
    err = unbounded_game_error(game, A, c, x, quadratic, found, gross=gross)
    if err is not None:
        raise err from cause


def _refuse_local_ne(game, x, cert) -> None:
    """Raise :class:`NotMonotoneError` when the certificate found a coalition with a cheaper
    feasible response: the KKT point is then a local NE only, and the game not monotone."""
    found = [(i, z) for i, z in enumerate(cert.better_responses) if z is not None]
    if not found:
        return
    i, z = found[0]
    gap = cert.exploitability_per_coalition[i]
    Jx = float(np.asarray(game.coalition_costs(jnp.asarray(x)))[i])
    conv = cert.sampled_convexity[i]
    shown = str(np.round(np.asarray(x), 6).tolist()) if game.n <= 8 else f"{game.n} agents"
    raise NotMonotoneError(
        f"game: the KKT point found (x = {shown}) is not an NE: coalition {i} lowers its cost from "
        f"{Jx:.6g} to {Jx - gap:.6g} at its actions {np.round(np.asarray(z), 6).tolist()} (found "
        "by jaxne.certify's sampled best-response search)"
        + ("" if conv is None or conv >= 0 else
           f"; its cost is not convex in its own actions on its feasible set (own-Hessian "
           f"eigenvalue {conv:+.4g} at a sampled point)")
        + ", so the KKT conditions, and the convex programmes that solve them, find local NEs "
        "only. Fix: make each coalition's cost convex in its own actions on its feasible set, or "
        "bound the actions (local_A/local_b) to a region where it is")


def _natural_residual(game, proj, step):
    """``(F, residual)``: the flat pseudo-gradient and ``v -> ||v - P_K(v - step F(v))||``."""
    def F(v):
        return np.asarray(game.pseudo_gradient(jnp.asarray(v.reshape(game.n, game.r)))).reshape(-1)

    def residual(v):
        Fv = F(v)
        if not np.all(np.isfinite(Fv)):  # the line search backs off from where J is undefined
            return np.inf
        return float(np.linalg.norm(v - proj(v - step * Fv)[0]))

    return F, residual


def _backtrack(residual, x, z, res, target):
    """Backtracking on the natural residual along ``z - x``: ``(point, residual)``, or
    ``(None, None)`` when no step down to 1/1024 decreases it enough."""
    t = 1.0
    while t >= 1.0 / 1024:
        cand = x + t * (z - x)
        rc = residual(cand)
        if rc <= (1 - 1e-4 * t) * res or rc <= target:
            return cand, rc
        t *= 0.5
    return None, None


def _josephy_newton(game, A, c, x0, tol, max_iter, statuses):
    """Josephy-Newton on the game's linearisations (module docstring): ``(z, y, QPs solved)``,
    each QP's clarabel status appended to ``statuses``."""
    proj = Projector(A, c)
    x = np.zeros(game.n * game.r) if x0 is None else np.asarray(game.check_point(x0, "x0")).reshape(-1)
    x = proj(x)[0]
    start = "x0" if x0 is not None else "the Josephy-Newton start (0 projected onto the feasible set)"
    M, q = game.affine_model(jnp.asarray(x.reshape(game.n, game.r)), start)
    lip = float(np.linalg.norm(M, 2)) or 1.0  # a zero linearisation (dF/dx = 0 at the start): unit steps
    F, residual = _natural_residual(game, proj, 1.0 / lip)
    scale = 1.0 + np.linalg.norm(x)
    res = residual(x)
    for it in range(1, max_iter + 1):
        M, q = game.affine_model(jnp.asarray(x.reshape(game.n, game.r)),
                                 start if it == 1 else f"Josephy-Newton iterate {it}")
        margin = _require_monotone(M, f"at iterate {it}")
        z, y, status = affine_vi_kkt(M, q, A, c)
        statuses.append(status)
        if np.linalg.norm(z - x) <= tol * scale:  # x solves its own linearisation: a KKT point
            return z, y, it
        cand, rc = _backtrack(residual, x, z, res, tol * scale)
        if cand is None:  # safeguard: projected pseudo-gradient step, contractive when strongly monotone
            tau = max(margin, 1e-12 * lip) / lip**2
            cand = proj(x - tau * F(x))[0]
            rc = residual(cand)
        x, res = cand, rc
        scale = 1.0 + np.linalg.norm(x)
        if res <= tol * scale:
            M, q = game.affine_model(jnp.asarray(x.reshape(game.n, game.r)))
            z, y, status = affine_vi_kkt(M, q, A, c)
            statuses.append(status)
            return z, y, it + 1
    exc = SolverError(
        f"solve_ne: Josephy-Newton did not converge in {max_iter} QPs (natural residual "
        f"{res:.3e}, tolerance {tol * scale:.3e}). Fix: raise max_iter, start nearer with x0, "
        "or check that the game is strongly monotone (jaxne.certify)")
    exc.last_iterate = x  # pyright: ignore[reportAttributeAccessIssue] - read back by getattr
    raise exc
