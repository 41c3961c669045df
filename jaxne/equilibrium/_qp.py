"""Small convex programmes, shared by the oracle and the certificate.

An affine VI (the KKT point, a best response, a projection) is tried first by a primal-dual
active-set method in numpy (:func:`active_set_vi`: a few dense solves, its answer kept only
when its own KKT error is at rounding level), then by clarabel through cvxpy; LPs go to
clarabel's own interface (:func:`linprog`).

All data here are float64 numpy arrays over ``vec(x)`` (length ``n r``) and the stacked
constraints ``A z <= c`` of :meth:`jaxne.CoalitionGame.stacked_constraints`.
"""

from __future__ import annotations

import warnings
from typing import Any, cast

import numpy as np

from ..errors import SolverError

#: Clarabel settings used everywhere: tighter than the defaults (1e-8) because the
#: certificates promise relative KKT residuals of 1e-8 and exploitability of 1e-7.
CLARABEL_SETTINGS = dict(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, max_iter=400)


_FEASIBLE = "check that the constraints are feasible (game.check_slater())"
_STATUS_FIX = {
    "infeasible": _FEASIBLE,
    "infeasible_inaccurate": _FEASIBLE,
    "unbounded": "check that the game is monotone (jaxne.certify) and the constraints bounded",
    "unbounded_inaccurate": "check that the game is monotone (jaxne.certify)",
    "user_limit": "clarabel hit its iteration limit: raise "
                  "jaxne.equilibrium.CLARABEL_SETTINGS['max_iter'] or rescale the costs and lengths "
                  "towards 1",
}


def solve(problem, what: str, *, allow_inaccurate: bool = True) -> str:
    """Solve ``problem`` with clarabel; raise :class:`SolverError` on failure, return the status.

    ``"optimal_inaccurate"`` is returned (not raised) when ``allow_inaccurate``: the callers
    certify their answers and report that status with the certificate's numbers. (cvxpy is
    imported where a programme is built, not with jaxne: its import is about half a second of
    every process's start.)
    """
    import cvxpy as cp

    try:
        with warnings.catch_warnings():  # cvxpy's generic "may be inaccurate": we report our own
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=cp.CLARABEL, **CLARABEL_SETTINGS)
    except cp.SolverError as exc:  # cvxpy.error.SolverError
        raise SolverError(f"{what}: clarabel failed ({exc}). Fix: check the problem data for "
                          "huge or tiny numbers; rescale lengths or costs") from exc
    status = problem.status
    ok = {cp.OPTIMAL} | ({cp.OPTIMAL_INACCURATE} if allow_inaccurate else set())
    if status not in ok:
        fix = _STATUS_FIX.get(status, _FEASIBLE + " and the game is monotone (jaxne.certify)")
        raise SolverError(f"{what}: clarabel reported '{status}'. Fix: {fix}")
    return status


def linprog(cost: np.ndarray, A: np.ndarray, b: np.ndarray, what: str):
    """``min cost^T x`` over ``{A x <= b}`` by clarabel's own interface, with
    :data:`CLARABEL_SETTINGS`: the same solver as :func:`solve` without cvxpy's
    canonicalisation (10 ms per small LP, most of a Slater check). Returns ``(x, status)``
    with ``status`` ``"optimal"`` or ``"optimal_inaccurate"``; raises :class:`SolverError`
    otherwise, naming ``what``."""
    import clarabel
    from scipy import sparse

    clarabel = cast(Any, clarabel)  # a compiled module without stubs: pyright sees none of its names

    nv = A.shape[1]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for k, v in CLARABEL_SETTINGS.items():
        setattr(settings, k, v)
    solver = clarabel.DefaultSolver(sparse.csc_matrix((nv, nv)), np.asarray(cost, float),
                                    sparse.csc_matrix(A), np.asarray(b, float),
                                    [clarabel.NonnegativeConeT(A.shape[0])], settings)
    sol = solver.solve()
    status = {clarabel.SolverStatus.Solved: "optimal",
              clarabel.SolverStatus.AlmostSolved: "optimal_inaccurate"}.get(sol.status)
    if status is None:
        kind = str(sol.status)
        fix = ("the programme is unbounded: check the constraint data for huge numbers"
               if "DualInfeasible" in kind else
               "check that the constraints are feasible (game.check_slater())"
               if "Infeasible" in kind else "rescale the constraint data towards 1")
        raise SolverError(f"{what}: clarabel reported '{sol.status}'. Fix: {fix}")
    return np.asarray(sol.x), status


def psd_part(S: np.ndarray) -> np.ndarray:
    """The symmetric matrix ``S`` with eigenvalues clipped at 0 (removes rounding noise)."""
    S = 0.5 * (S + S.T)
    w, V = np.linalg.eigh(S)
    return (V * np.clip(w, 0.0, None)) @ V.T


def affine_vi_kkt(M: np.ndarray, q: np.ndarray, A: np.ndarray, c: np.ndarray):
    """Solve the affine VI ``M z + q`` over ``{A z <= c}`` as one convex QP (the oracle's core).

    With stationarity ``M z + q + A^T y = 0`` imposed as a constraint, the complementarity gap
    ``y^T (c - A z)`` equals ``z^T M z + q^T z + c^T y``, convex when ``M + M^T >= 0``;
    minimising it over feasible ``(z, y >= 0)`` gives 0 exactly at a KKT point. The QP
    solution is then polished on its active set (one least-squares KKT solve), which brings
    the residuals to rounding level. Returns ``(z, y, status)``.
    """
    nv, m = M.shape[0], A.shape[0]
    if m == 0:
        z = np.linalg.lstsq(M, -q, rcond=None)[0]
        return z, np.zeros(0), "optimal"
    fast = active_set_vi(M, q, A, c)
    if fast is not None:
        return fast[0], fast[1], "optimal"
    import cvxpy as cp

    z, y = cp.Variable(nv), cp.Variable(m)
    H = psd_part(M + M.T)
    obj = 0.5 * cp.quad_form(z, cp.psd_wrap(H)) + q @ z + c @ y
    prob = cp.Problem(cp.Minimize(obj), [M @ z + q + A.T @ y == 0, A @ z <= c, y >= 0])
    status = solve(prob, "solve_ne (KKT programme)")
    zv, yv = np.asarray(z.value), np.clip(np.asarray(y.value), 0.0, None)
    zp, yp = polish(M, q, A, c, zv, yv)
    if kkt_error(M @ zp + q, A, c, zp, yp) <= kkt_error(M @ zv + q, A, c, zv, yv):
        zv, yv = zp, yp
    return zv, yv, status


def polish(M, q, A, c, z, y):
    """Refine a KKT pair on its active set ``{k: y_k > slack_k}`` by one linear solve."""
    slack = c - A @ z
    act = np.flatnonzero(y > slack)
    zp, ya = _on_active_set(M, q, A, c, act)
    yp = np.zeros_like(y)
    yp[act] = np.clip(ya, 0.0, None)
    return zp, yp


def _on_active_set(M, q, A, c, act):
    """``(z, y_act)`` solving ``M z + q + A_act^T y_act = 0``, ``A_act z = c_act``.

    Active rows with one nonzero (bounds, most rows of a boxed game) fix their variable: the
    system is solved on the free variables and the other active rows only, and each bound's
    multiplier is read off its variable's stationarity row (at 120 agents a 190-row system
    instead of 540: 0.5 ms instead of 4 ms per solve, measured). Two active bounds on one
    variable, or dependent rows, go to the whole system (least squares where it is singular).
    """
    act = np.asarray(act, dtype=int)
    Aa = A[act]
    nz = Aa != 0
    single = nz.sum(axis=1) == 1
    cols = np.argmax(nz[single], axis=1)
    if single.any() and len(np.unique(cols)) == len(cols):
        sol = _on_bounds(M, q, A, c, act, Aa, single, cols)
        if sol is not None:
            return sol
    return _kkt_solve(M, q, Aa, c[act])


def _kkt_solve(M, q, G, g):
    """``(z, y)`` with ``M z + q + G^T y = 0``, ``G z = g``: an LU solve, or least squares where
    the system is singular (or the LU's residual is not at rounding level)."""
    nv, k = M.shape[0], G.shape[0]
    K = np.block([[M, G.T], [G, np.zeros((k, k))]])
    rhs = np.concatenate([-q, g])
    try:
        sol = np.linalg.solve(K, rhs)
        good = np.all(np.isfinite(sol)) and np.linalg.norm(K @ sol - rhs) <= 1e-10 * (
            np.abs(K).max() * np.abs(sol).sum() + np.linalg.norm(rhs) + 1e-300)
    except np.linalg.LinAlgError:
        good = False
    if not good:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    return sol[:nv], sol[nv:]


def _on_bounds(M, q, A, c, act, Aa, single, cols):
    """:func:`_on_active_set` with the single-entry active rows as fixed variables, or ``None``
    when the reduced system is not solved to rounding level (the caller then solves it whole)."""
    nv = M.shape[0]
    brows, grows = act[single], act[~single]
    fixed = np.zeros(nv, bool)
    fixed[cols] = True
    free = np.flatnonzero(~fixed)
    zfix = c[brows] / A[brows, cols]
    G = A[np.ix_(grows, free)]
    rhs_q = q[free] + M[np.ix_(free, cols)] @ zfix
    g = c[grows] - A[np.ix_(grows, cols)] @ zfix
    if len(free):
        zf, yg = _kkt_solve(M[np.ix_(free, free)], rhs_q, G, g)
    else:
        zf, yg = np.zeros(0), np.zeros(len(grows))  # every variable fixed: checked below
    z = np.empty(nv)
    z[free], z[cols] = zf, zfix
    Fz = M @ z + q
    st = Fz + A[grows].T @ yg  # the fixed variables' rows: + a_k y_k = 0
    y = np.empty(len(act))
    y[~single] = yg
    y[single] = -st[cols] / A[brows, cols]
    res = max(np.abs(Fz + Aa.T @ y).max(initial=0.0), np.abs(Aa @ z - c[act]).max(initial=0.0))
    scale = np.abs(M).max() * np.abs(z).sum() + np.abs(Aa).max(initial=0.0) * np.abs(y).sum() \
        + np.abs(q).max(initial=0.0) + np.abs(c[act]).max(initial=0.0) + 1e-300
    return (z, y) if np.all(np.isfinite(z)) and np.all(np.isfinite(y)) and res <= 1e-10 * scale else None


def strongly_monotone(M: np.ndarray, margin: float = 1e-6) -> bool:
    """Whether ``sym(M) - margin max|M| I`` is positive definite (one Cholesky factorisation):
    the condition under which :func:`active_set_vi` is used."""
    scale = float(np.abs(M).max()) if M.size else 0.0
    if not np.isfinite(scale) or scale == 0.0:
        return False
    try:
        np.linalg.cholesky(0.5 * (M + M.T) - margin * scale * np.eye(M.shape[0]))
    except np.linalg.LinAlgError:
        return False
    return True


def active_set_vi(M, q, A, c, active=None, *, max_iter: int = 60, tol: float = 1e-11):
    """The affine VI ``M z + q`` over ``{A z <= c}`` by a primal-dual active-set method (a
    semismooth Newton step on ``min(y, c - A z) = 0``), or ``None`` when it does not settle.

    Each step solves the KKT equations with the rows of ``active`` held as equalities, then
    drops the rows whose multiplier turned negative and adds those now violated; it stops when
    the set repeats. A few dense solves, where the interior-point QP of :func:`affine_vi_kkt`
    costs a canonicalisation and tens of factorisations; not always convergent for a
    non-symmetric ``M``, so the answer is returned only when its own KKT error is below ``tol``
    relative to the data (the callers certify it again), and ``None`` sends the caller to the
    interior-point QP. Used for the oracle's KKT point, best responses (``M`` the own Hessian)
    and projections (``M = I``). ``active``: a starting set (boolean, one per row).

    Only for a strongly monotone ``M`` (:func:`strongly_monotone`): then the solution is
    unique and a KKT error at rounding level puts the answer at rounding distance from it. With
    a singular ``M`` (a rank-deficient game, a linear cost) a point of size 1e16 can pass a KKT
    test relative to its own size while no solution exists, so those go to clarabel, which
    tells an unbounded problem.
    """
    nv, m = M.shape[0], A.shape[0]
    if not strongly_monotone(M):  # a singular M: approximate KKT points can lie anywhere
        return None
    act = np.zeros(m, bool) if active is None else np.asarray(active, bool).copy()
    rows = np.abs(A).sum(axis=1)
    seen = set()
    for _ in range(max_iter):
        idx = np.flatnonzero(act)
        z, ya = _on_active_set(M, q, A, c, idx)
        y = np.zeros(m)
        y[idx] = ya
        slack = c - A @ z
        feas = tol * (np.abs(c) + rows * np.abs(z).max() + 1e-300)
        new = (act & (y > 0)) | (~act & (slack < -feas))
        if np.array_equal(new, act):
            break
        key = new.tobytes()
        if key in seen:  # cycling
            return None
        seen.add(key)
        act = new
    else:
        return None
    y = np.clip(y, 0.0, None)
    scale = max(np.linalg.norm(q), np.linalg.norm(c), np.abs(M).max() * np.linalg.norm(z), 1e-300)
    return (z, y) if kkt_error(M @ z + q, A, c, z, y) <= tol * scale * (1 + np.sqrt(nv)) else None


def kkt_error(Fz, A, c, z, y) -> float:
    """Unscaled KKT error: max of stationarity, infeasibility and complementarity norms."""
    st = np.linalg.norm(Fz + A.T @ y) if len(y) else np.linalg.norm(Fz)
    s = c - A @ z
    return cast(float, max(st, np.linalg.norm(np.clip(-s, 0, None)), float(np.abs(y * s).sum())))


class Projector:
    """Euclidean projection onto ``{A z <= c}``, a parametrised QP built once (cvxpy DPP).

    The QP's answer is polished on its active set (:func:`polish` with ``M = I``): clarabel's
    gap tolerance of 1e-11 alone leaves ``z`` accurate to only about ``sqrt(gap)``, which
    showed as natural residuals of 4e-8 at points whose KKT residuals were 1e-15.
    """

    def __init__(self, A: np.ndarray, c: np.ndarray):
        self.A, self.c = A, c
        self.prob = None

    def _build(self):
        import cvxpy as cp

        nv = self.A.shape[1]
        self.point = cp.Parameter(nv)
        self.z = cp.Variable(nv)
        self.cons = [self.A @ self.z <= self.c]
        self.prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(self.z - self.point)), self.cons)

    def __call__(self, v: np.ndarray, active=None):
        """Return ``(P(v), multipliers)``; multipliers are for ``A z <= c``. ``active``: a guess
        of the active rows for :func:`active_set_vi`, tried first (the QP when it fails)."""
        if not self.A.shape[0]:
            return v.copy(), np.zeros(0)
        fast = active_set_vi(np.eye(len(v)), -v, self.A, self.c, active)
        if fast is not None:
            return fast
        if self.prob is None:
            self._build()
        self.point.value = v
        solve(self.prob, "projection onto the feasible set")
        z = np.asarray(self.z.value)
        y = np.clip(np.asarray(self.cons[0].dual_value), 0, None)
        eye = np.eye(len(v))
        zp, yp = polish(eye, -v, self.A, self.c, z, y)
        if kkt_error(zp - v, self.A, self.c, zp, yp) <= kkt_error(z - v, self.A, self.c, z, y):
            z, y = zp, yp
        return z, y


def box_qp_min(g: np.ndarray, H: np.ndarray, A: np.ndarray, c: np.ndarray, z0: np.ndarray,
               what: str):
    """``min_z g^T (z - z0) + 1/2 (z - z0)^T H (z - z0)`` over ``{A z <= c}`` (H PSD).

    Returns ``(z, value)``. Used for best responses (exactly, for quadratic costs) and as the
    step of a sequential QP for smooth convex ones.
    """
    near = A @ z0 >= c - 1e-9 * (np.abs(c) + np.abs(A) @ np.abs(z0) + 1e-300)  # active at z0
    fast = active_set_vi(H, g - H @ z0, A, c, near) if A.shape[0] else None
    if fast is not None:
        dv = fast[0] - z0
        return fast[0], float(g @ dv + 0.5 * dv @ H @ dv)
    import cvxpy as cp

    z = cp.Variable(len(z0))
    d = z - z0
    obj = g @ d + 0.5 * cp.quad_form(d, cp.psd_wrap(psd_part(H)))
    cons = [A @ z <= c] if A.shape[0] else []
    prob = cp.Problem(cp.Minimize(obj), cons)
    solve(prob, what)
    zv = np.asarray(z.value)
    dv = zv - z0
    return zv, float(g @ dv + 0.5 * dv @ H @ dv)
