"""Certificates for a candidate NE: KKT residuals, exploitability, monotonicity, convexity.

:func:`certify` works on any point (the oracle's answer, the closed loop's final state, a
user's guess). It measures, in float64:

- **KKT residuals** of the NE conditions (constraint_ija-ijf of the paper's KKT lemma), each
  named: stationarity ``||F(x) + A^T y||``, primal infeasibility ``||max(A x - c, 0)||`` and
  complementarity ``sum_k |y_k (c - A x)_k|``, absolute and relative (scales below). When no
  multipliers are given they are estimated as those of the projection
  ``P_K(x - F(x)/l)``, which are exact at an NE.
- **Exploitability** ``sum_i [J_i(x) - min_{z_i in K_i} J_i(z_i, x_-i)]``, each best response
  solved as a QP for quadratic costs, a sequential QP for smooth convex ones (each QP by
  :func:`jaxne.equilibrium._qp.box_qp_min`: the active-set method, kept when its KKT conditions hold to
  rounding, else clarabel), or a stated reason why it cannot be (the coalition cost is not
  convex in its own actions). For a quadratic game ``F`` and ``dF/dx`` are its exact affine
  model (:meth:`CoalitionGame.quadratic_model`), not autodiff at ``x``.
- The **strong-monotonicity margin** ``lambda_min(sym dF/dx(x))`` (exact for quadratic games),
  a **Lipschitz estimate** ``||dF/dx||_2`` and per-coalition **convexity** margins
  ``lambda_min(d^2 J_i / dx_i^2)``.
- The **scope** of these claims. ``"global"``: they hold on the whole feasible set, so an
  exploitability of 0 proves an NE; for a quadratic game (constant Hessian, detected by
  :meth:`CoalitionGame.is_quadratic`) whose coalition costs are convex in their own actions
  this is exact; for other costs it needs a proof that each coalition cost is convex in its own
  actions, read off its jaxpr (:mod:`jaxne.equilibrium._convexity`), and sampled evidence
  (:mod:`jaxne.equilibrium._scope`: convexity at hit-and-run samples of each bounded feasible
  set, none of them cheaper than the best response computed). ``"local"``: the numbers describe
  ``x``'s neighbourhood only; an exploitability is then given only as a proven lower bound (a
  cheaper feasible point found by a multi-start search), never as 0.

Relative scales: stationarity over ``max(||F||, ||A^T y||, l ||x||)``; infeasibility over
``max(||c||, ||A|| ||x||)``; complementarity over ``sum_k y_k (|c_k| + |A_k| |x|)``;
exploitability over ``sum_i max(|J_i(x)|, ||grad_i J_i|| ||x_i||, lambda_max(H_ii) ||x_i||^2)``.
"""

from __future__ import annotations

import dataclasses
import json
from typing import cast

import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .. import _quadratic as quadratic
from .._game import CoalitionGame
from ..errors import JaxneError, SolverError, fail
from ._qp import Projector, box_qp_min
from ._scope import sample_coalitions

__all__ = ["Certificate", "certify", "join_multipliers", "split_multipliers"]

_TINY = 1e-300


@dataclasses.dataclass(frozen=True)
class Certificate:
    """What :func:`certify` measured at a point ``x``. All numbers are Python floats.

    ``ok(...)`` tells whether the point passes given tolerances; ``to_dict()`` is JSON-ready;
    ``str(cert)`` is a short report.

    The scope fields (module docstring): ``scope`` (``"global"`` or ``"local"``) and
    ``scope_reason`` (what was proved, or why not); per coalition ``coalition_scopes``, and for
    non-quadratic games the sampled evidence: ``feasible_set_bounded``, ``sampled_points``,
    ``sampled_convexity`` (the smallest own-action Hessian eigenvalue over the samples) and
    ``better_responses`` (a cheaper feasible action of the coalition found by the search, as a
    list, or ``None``).
    """

    stationarity: float
    primal_infeasibility: float
    complementarity: float
    relative_stationarity: float
    relative_primal_infeasibility: float
    relative_complementarity: float
    exploitability: float | None
    relative_exploitability: float | None
    exploitability_per_coalition: tuple[float | None, ...]
    exploitability_reasons: tuple[str | None, ...]
    monotonicity_margin: float
    lipschitz: float
    lipschitz_exact: bool
    coalition_convexity: tuple[float, ...]
    is_quadratic: bool
    natural_residual: float
    local_multipliers: np.ndarray = dataclasses.field(repr=False)
    coupling_multipliers: np.ndarray = dataclasses.field(repr=False)
    scope: str = "local"
    scope_reason: str = ""
    coalition_scopes: tuple[str, ...] = ()
    feasible_set_bounded: tuple[bool, ...] = ()
    sampled_points: tuple[int, ...] = ()
    sampled_convexity: tuple[float | None, ...] = ()
    better_responses: tuple[list | None, ...] = ()

    @property
    def kkt_residual(self) -> float:
        """The largest relative KKT residual."""
        return max(self.relative_stationarity, self.relative_primal_infeasibility,
                   self.relative_complementarity)

    @property
    def strongly_monotone(self) -> bool:
        """Whether ``sym dF/dx`` is positive definite at ``x`` (Assumption 1, read as in the proof)."""
        return self.monotonicity_margin > 0

    @property
    def coalition_convex(self) -> tuple[bool, ...]:
        """Per coalition: whether ``J_i`` is convex in its own actions at ``x``."""
        tol = 1e-10 * max(self.lipschitz, _TINY)
        return tuple(m >= -tol for m in self.coalition_convexity)

    def ok(self, kkt_tol: float = 1e-6, exploit_tol: float = 1e-6) -> bool:
        """Whether the relative KKT residual and relative exploitability are within tolerance
        and the certificate's ``scope`` is ``"global"`` (a local one proves no NE)."""
        if self.kkt_residual > kkt_tol or self.scope != "global":
            return False
        return self.relative_exploitability is not None and self.relative_exploitability <= exploit_tol

    def to_dict(self) -> dict:
        """JSON-ready dictionary of every field (multipliers as nested lists)."""
        d = dataclasses.asdict(self)
        d["local_multipliers"] = np.asarray(self.local_multipliers).tolist()
        d["coupling_multipliers"] = np.asarray(self.coupling_multipliers).tolist()
        d["kkt_residual"] = self.kkt_residual
        d["strongly_monotone"] = self.strongly_monotone
        d["coalition_convex"] = list(self.coalition_convex)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return json.loads(json.dumps(d, default=float))

    def __str__(self) -> str:
        ex = ("n/a: " + "; ".join(r for r in self.exploitability_reasons if r)
              if self.exploitability is None else
              f"{self.exploitability:.3e} (relative {self.relative_exploitability:.3e})")
        conv = ", ".join(f"{m:+.4g}" for m in self.coalition_convexity)
        return "\n".join([
            "NE certificate",
            f"  stationarity          {self.stationarity:.3e} (relative {self.relative_stationarity:.3e})",
            f"  primal infeasibility  {self.primal_infeasibility:.3e} "
            f"(relative {self.relative_primal_infeasibility:.3e})",
            f"  complementarity       {self.complementarity:.3e} "
            f"(relative {self.relative_complementarity:.3e})",
            f"  exploitability        {ex}",
            f"  monotonicity margin   {self.monotonicity_margin:+.6g}"
            f" ({'strongly monotone' if self.strongly_monotone else 'NOT strongly monotone'}"
            f"{'' if self.is_quadratic else ', local'})",
            f"  Lipschitz {'constant' if self.lipschitz_exact else 'estimate'}    {self.lipschitz:.6g}",
            f"  own-action convexity  [{conv}] per coalition",
            f"  scope                 {self.scope}: {self.scope_reason}",
        ])


def _norm2(X: np.ndarray) -> float:
    """``||X||_2``, as the square root of the largest eigenvalue of ``X^T X`` (or ``X X^T``,
    the smaller): exact to rounding, and 2-4x quicker than the SVD of ``np.linalg.norm``."""
    if X.size == 0:
        return 0.0
    G = X.T @ X if X.shape[0] >= X.shape[1] else X @ X.T
    return float(np.sqrt(max(np.linalg.eigvalsh(G)[-1], 0.0)))


def split_multipliers(game: CoalitionGame, y: np.ndarray):
    """A stacked multiplier vector (local rows, then coupling rows, as in
    :meth:`CoalitionGame.stacked_constraints`) as ``(local (n, q), coupling (N, p))``."""
    nl = game.n * game.q
    return y[:nl].reshape(game.n, game.q), y[nl:].reshape(game.num_coalitions, game.p)


def join_multipliers(game: CoalitionGame, local, coupling) -> np.ndarray:
    """The inverse of :func:`split_multipliers`, checking the shapes."""
    parts = []
    if game.q:
        loc = np.asarray(local, dtype=float)
        if loc.shape != (game.n, game.q):
            fail("local_multipliers", f"expected shape ({game.n}, {game.q}), got {loc.shape}",
                 "pass one multiplier per local constraint row and agent")
        parts.append(loc.reshape(-1))
    if game.p:
        cpl = np.asarray(coupling, dtype=float)
        if cpl.shape != (game.num_coalitions, game.p):
            fail("coupling_multipliers", f"expected shape ({game.num_coalitions}, {game.p}), got "
                 f"{cpl.shape}", "pass one multiplier per coupling row and coalition")
        parts.append(cpl.reshape(-1))
    return np.concatenate(parts) if parts else np.zeros(0)


@dataclasses.dataclass(frozen=True)
class _Point:
    """The certified point, flat, with ``F`` and ``dF/dx`` there and the stacked constraints
    ``A x <= c`` (``slack = c - A x``; ``row_scale = |c_k| + |A_k| |x|`` per row)."""

    xv: np.ndarray
    Fv: np.ndarray
    Jac: np.ndarray
    A: np.ndarray
    c: np.ndarray
    slack: np.ndarray
    row_scale: np.ndarray


def _own_constraints(game, i, A, c):
    """Coalition ``i``'s columns and its rows of ``A z <= c`` restricted to them (zero rows dropped)."""
    cols = game.coalition_columns(i)
    rows = game.coalition_rows(i)
    Ai, ci = A[rows][:, cols], c[rows]
    Ai_nz = np.abs(Ai).sum(axis=1) > 0
    return cols, Ai[Ai_nz], ci[Ai_nz]


def _best_response(game, i, pt: _Point, tol, max_iter=30):
    """Exploitability of coalition ``i`` at ``pt.xv``: ``J_i(x) - min_{z_i} J_i(z_i, x_-i)``."""
    cols, Ai, ci = _own_constraints(game, i, pt.A, pt.c)
    if game.is_quadratic():
        H = pt.Jac[np.ix_(cols, cols)]
        return _qp_best_response(i, pt.Fv[cols], H, Ai, ci, pt.xv[cols])
    return _sqp_best_response(game, i, pt.xv, cols, Ai, ci, tol, max_iter)


def _qp_best_response(i, g, H, Ai, ci, x0):
    """A quadratic game's best-response gain: one QP in the coalition's own actions."""
    try:
        _, val = box_qp_min(g, H, Ai, ci, x0, f"best response of coalition {i}")
    except SolverError as exc:
        if "'unbounded" not in str(exc):
            raise
        raise JaxneError("its best response is unbounded: its cost decreases without limit on "
                         "its feasible set (the exploitability is infinite at this "
                         "point)") from exc
    return -val


def _sqp_best_response(game, i, xv, cols, Ai, ci, tol, max_iter):
    """A smooth convex cost's best-response gain, by a sequential QP over ``A_i z <= c_i``."""

    def full(z):
        v = xv.copy()
        v[cols] = z
        return jnp.asarray(v.reshape(game.n, game.r))

    def Ji(z):
        return float(game.coalition_costs(full(z))[i])

    # sequential QP with an Armijo line search on J_i itself (smooth convex costs)
    J0 = Ji(xv[cols])
    z = xv[cols].copy()
    for _ in range(max_iter):
        fz = full(z)
        gz = np.asarray(game.pseudo_gradient(fz)).reshape(-1)[cols]
        Hz = np.asarray(game.pseudo_gradient_jacobian(fz))[np.ix_(cols, cols)]
        if np.linalg.eigvalsh(0.5 * (Hz + Hz.T)).min() < -1e-10 * max(np.abs(Hz).max(), _TINY):
            raise JaxneError(f"coalition cost {i} is not convex in its own actions along the "
                             "best-response path")
        zn, model = box_qp_min(gz, Hz, Ai, ci, z, f"best response of coalition {i}")
        if -model <= tol:
            break
        t, Jz = 1.0, Ji(z)
        while t > 1e-8 and Ji(z + t * (zn - z)) > Jz + 1e-4 * t * model:
            t *= 0.5
        z = z + t * (zn - z)
    return J0 - Ji(z)


def _check_sampling(samples, sample_radius) -> None:
    """Validate :func:`certify`'s ``samples`` and ``sample_radius``."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 0:
        fail("samples", f"must be a non-negative integer, got {samples!r}", "pass e.g. samples=16")
    if sample_radius is not None and (isinstance(sample_radius, bool) or not isinstance(
            sample_radius, (int, float, np.number)) or not np.isfinite(sample_radius) or sample_radius <= 0):
        fail("sample_radius", f"must be a finite positive number or None, got {sample_radius!r}",
             "pass e.g. sample_radius=100.0, or None for 10 (1 + ||x||_inf)")


def _point(game, x, sc, quad) -> _Point:
    """``F`` and ``dF/dx`` at ``x``, with the constraints' slack and row scales there."""
    xv = np.asarray(x).reshape(-1)
    if quad:  # F is affine: its exact model, no Jacobian at x (n r passes through J)
        Jac, q = game.quadratic_model()
        Fv = Jac @ xv + q
    else:
        Fv = np.asarray(game.pseudo_gradient(x)).reshape(-1)
        Jac = np.asarray(game.pseudo_gradient_jacobian(x))
        game.require_finite(x, "the certified point x", Fv, Jac)
    A, c = sc.A, sc.c
    row_scale = np.abs(c) + np.abs(A) @ np.abs(xv)  # |c_k| + |A_k| |x|, per row
    return _Point(xv=xv, Fv=Fv, Jac=Jac, A=A, c=c, slack=c - A @ xv, row_scale=row_scale)


def _lipschitz(game, pt: _Point, quad, seed) -> float:
    """``||dF/dx||_2`` at ``x``; for a non-quadratic game raised to the largest at four random
    points near ``x`` (an estimate)."""
    lip = _norm2(pt.Jac)
    if not quad:
        xv = pt.xv
        rng = np.random.default_rng(seed)
        rad = 0.1 * (1.0 + np.linalg.norm(xv) / np.sqrt(len(xv)))
        for _ in range(4):
            xp = jnp.asarray((xv + rad * rng.normal(size=xv.shape)).reshape(game.n, game.r))
            lip = max(lip, float(np.linalg.norm(np.asarray(game.pseudo_gradient_jacobian(xp)), 2)))
    return lip


def _own_hessian_extremes(game, sym):
    """Per coalition: the smallest and largest eigenvalues of its own block of ``sym``."""
    conv, top = [], []  # per coalition: the smallest and largest own-Hessian eigenvalues
    for i in range(game.num_coalitions):
        cols = game.coalition_columns(i)
        w = np.linalg.eigvalsh(sym[np.ix_(cols, cols)])
        conv.append(float(w[0]))
        top.append(float(w[-1]))
    return conv, top


def _multipliers(game, pt: _Point, lip, local, coupling):
    """``(y, natural residual)``: the stacked multipliers, given or estimated, and
    ``||x - P_K(x - F(x)/l)||``."""
    # multipliers: given, or those of the projection P_K(x - F(x)/l), exact at an NE
    step = 1.0 / lip if lip > 0 else 1.0  # lip = 0: F is constant
    near = pt.slack <= 1e-9 * (pt.row_scale + _TINY)  # rows active at x
    z, y_proj = Projector(pt.A, pt.c)(pt.xv - step * pt.Fv, active=near)
    nat = float(np.linalg.norm(pt.xv - z))
    if local is None and coupling is None:
        return y_proj / step, nat
    y = join_multipliers(game, local if local is not None else np.zeros((game.n, game.q)),
                         coupling if coupling is not None
                         else np.zeros((game.num_coalitions, game.p)))
    return y, nat


def _kkt_residuals(pt: _Point, y, lip) -> dict:
    """The certificate's absolute and relative KKT residual fields (module docstring's scales)."""
    xv, Fv, A, c = pt.xv, pt.Fv, pt.A, pt.c
    Aty = A.T @ y if len(y) else np.zeros_like(Fv)
    st = float(np.linalg.norm(Fv + Aty))
    pi = float(np.linalg.norm(np.clip(-pt.slack, 0, None)))
    comp = float(np.abs(y * pt.slack).sum())
    st_scale = max(np.linalg.norm(Fv), np.linalg.norm(Aty), lip * np.linalg.norm(xv), _TINY)
    pi_scale = max(np.linalg.norm(c), _norm2(A) * np.linalg.norm(xv) if len(c) else 0,
                   _TINY)
    comp_scale = max(float(y @ pt.row_scale) if len(y) else 0, _TINY)
    return dict(stationarity=st, primal_infeasibility=pi, complementarity=comp,
                relative_stationarity=st / st_scale, relative_primal_infeasibility=pi / pi_scale,
                relative_complementarity=comp / comp_scale)


def _exploitability_scales(game, x, pt: _Point, top):
    """``(J(x), scales)``: the coalition costs and each coalition's exploitability scale."""
    Jc = np.asarray(game.coalition_costs(x))
    scales = []
    for i in range(game.num_coalitions):
        cols = game.coalition_columns(i)
        xi = pt.xv[cols]
        scales.append(max(abs(Jc[i]), np.linalg.norm(pt.Fv[cols]) * np.linalg.norm(xi),
                          max(top[i], 0.0) * xi @ xi))
    return Jc, scales


def _exploitabilities(game, pt: _Point, conv, conv_tol, evidence, scales, Jc):
    """``(per, reasons, scales)``: each coalition's exploitability (or ``None``) and why it is
    ``None`` or a bound; a scale is raised to a sampled cheaper point's cost. A coalition whose
    ``evidence`` a sample undercuts (:func:`_undercut`) is made local there, in place."""
    tol = 1e-13 * max(np.abs(pt.Fv).max() * (1 + np.abs(pt.xv).max()), _TINY)
    per, reasons, scales = [], [], list(scales)
    for i in range(game.num_coalitions):
        val, why = _convex_gap(game, i, pt, tol, conv[i], conv_tol)
        ev = None if evidence is None else evidence[i]
        if ev is not None and ev.scope == "global" and val is not None:
            assert evidence is not None  # ev is evidence[i]
            ev = evidence[i] = _undercut(ev, val, float(Jc[i]))
        if ev is not None and ev.scope == "local":  # only a proven gap (a cheaper point) is kept
            val, why, scales[i] = _local_bound(i, ev, val, scales[i], Jc[i])
        per.append(val)
        reasons.append(why)
    return per, reasons, scales


def _convex_gap(game, i, pt: _Point, tol, conv_i, conv_tol):
    """``(gap, None)`` from coalition ``i``'s best response, or ``(None, reason)``."""
    if conv_i < -conv_tol:
        return None, (f"coalition {i}: its cost is not convex in its own actions (min eigenvalue "
                      f"of its own Hessian {conv_i:+.4g}), so the best response is not a convex "
                      "programme")
    try:
        val = float(_best_response(game, i, pt, tol))
        rows = game.coalition_rows(i)
        feas_tol = 1e-10 * (pt.row_scale[rows] + _TINY)
        if np.all(pt.slack[rows] >= -feas_tol):  # x_i is feasible, so the gap is >= 0
            val = max(val, 0.0)
    except JaxneError as exc:
        return None, f"coalition {i}: {exc}"
    return val, None


def _undercut(ev, val, Jc_i):
    """``ev``, made local when its cheapest sample costs less than the best response computed
    from the derivatives (``J_i(x) - val``) by more than its tolerance: a feature the sampled
    Hessians missed (a narrow well, a steep step), so the computed gap is not the whole story."""
    if ev.cheapest is None or Jc_i - ev.cheapest[1] <= val + ev.tolerance:
        return ev
    z, cost = ev.cheapest
    return dataclasses.replace(ev, scope="local", better_response=(z, cost), gap=Jc_i - cost, reason=(
        f"a sampled point of {ev.region} costs {cost:.6g} against {Jc_i:.6g} at x, less than the "
        f"best response computed from its derivatives ({Jc_i - val:.6g}), so its cost is not "
        "convex there whatever its Hessians at the samples"))


def _local_bound(i, ev, val, scale, Jc_i):
    """``(value, reason, scale)`` for a coalition whose sampled scope is local: a proven lower
    bound when the search found a cheaper point, else nothing."""
    lower = max(ev.gap, val or 0.0)
    if lower > ev.tolerance:
        return (lower, f"coalition {i}: a lower bound (scope local): {ev.reason}",
                max(scale, abs(Jc_i - lower)))  # the cheaper point's cost
    return (None, f"coalition {i}: not computed beyond a local search (scope local): {ev.reason}",
            scale)


def certify(
    game: CoalitionGame,
    x: Float[ArrayLike, "n r"],
    *,
    local_multipliers: Float[ArrayLike, "n q"] | None = None,
    coupling_multipliers: Float[ArrayLike, "N p"] | None = None,
    exploitability: bool = True,
    seed: int = 0,
    samples: int = 16,
    sample_radius: float | None = None,
) -> Certificate:
    """Certify how far ``x`` is from a Nash equilibrium of ``game``.

    **Arguments:**

    - ``game``: the :class:`jaxne.CoalitionGame`.
    - ``x``: candidate actions, shape ``(n, r)``.
    - ``local_multipliers``, ``coupling_multipliers``: optional ``(n, q)`` and ``(N, p)``
      multipliers (``omega``, ``P_+(lambda)``); estimated from a projection when omitted.
    - ``exploitability``: set ``False`` to skip the best-response programmes (and the sampled
      scope evidence: a non-quadratic game's certificate is then local).
    - ``seed``: for the Lipschitz estimate and the samples of non-quadratic games.
    - ``samples``: hit-and-run points per coalition for the scope evidence (non-quadratic games).
    - ``sample_radius``: half-width of the sampled box around ``x`` where a coalition's feasible
      set is unbounded (default ``10 (1 + ||x||_inf)``).

    **Returns:** a :class:`Certificate`.
    """
    x = game.check_point(x)
    _check_sampling(samples, sample_radius)
    sc = game.stacked_constraints()
    quad = game.is_quadratic()
    pt = _point(game, x, sc, quad)
    sym = 0.5 * (pt.Jac + pt.Jac.T)
    margin = quadratic.monotonicity_margin(game) if quad else float(np.linalg.eigvalsh(sym).min())
    lip = _lipschitz(game, pt, quad, seed)
    conv, top = _own_hessian_extremes(game, sym)
    y, nat = _multipliers(game, pt, lip, local_multipliers, coupling_multipliers)
    kkt = _kkt_residuals(pt, y, lip)
    Jc, scales = _exploitability_scales(game, x, pt, top)
    conv_tol = 1e-10 * max(lip, _TINY)
    evidence = None
    if exploitability and not quad:
        evidence = sample_coalitions(game, pt.xv, pt.A, pt.c, [1e-9 * s for s in scales], 1e2 * conv_tol,
                                     samples=samples, radius=sample_radius, seed=seed)
    per: list[float | None] = [None] * game.num_coalitions
    reasons = ["not computed (exploitability=False)"] * game.num_coalitions
    if exploitability:
        per, reasons, scales = _exploitabilities(game, pt, conv, conv_tol, evidence, scales, Jc)
    total = None if any(v is None for v in per) else float(sum(cast(list[float], per)))
    rel = None if total is None else total / max(sum(scales), _TINY)
    scope = _scope(game, quad, conv, conv_tol, evidence, exploitability)
    loc, cpl = split_multipliers(game, y)
    return Certificate(
        **kkt, exploitability=total, relative_exploitability=rel,
        exploitability_per_coalition=tuple(per), exploitability_reasons=tuple(reasons),
        monotonicity_margin=margin, lipschitz=lip, lipschitz_exact=quad,
        coalition_convexity=tuple(conv), is_quadratic=quad, natural_residual=nat,
        local_multipliers=loc, coupling_multipliers=cpl, **scope,
    )


def _scope(game, quad, conv, conv_tol, evidence, exploitability) -> dict:
    """The certificate's ``scope`` fields (see :class:`Certificate`)."""
    N = game.num_coalitions
    if quad:
        each = tuple("global" if m >= -conv_tol else "local" for m in conv)
        why = ("quadratic game: the own-action Hessians are constant and positive semidefinite, so "
               "every margin holds on the whole feasible set and each best response is a convex QP"
               if all(e == "global" for e in each) else
               "quadratic game with a coalition cost that is not convex in its own actions "
               f"(coalitions {[i for i, e in enumerate(each) if e == 'local']}): the KKT conditions "
               "do not imply an NE")
        return dict(scope="global" if "local" not in each else "local", scope_reason=why,
                    coalition_scopes=each)
    if evidence is None:
        why = ("not a quadratic game and not sampled (exploitability=False): the margins are "
               "measured at x only" if not exploitability else "not sampled")
        return dict(scope="local", scope_reason=why, coalition_scopes=("local",) * N)
    each = tuple(ev.scope for ev in evidence)
    why = "; ".join(f"coalition {i}: {ev.reason}" for i, ev in enumerate(evidence))
    return dict(scope="global" if "local" not in each else "local",
                scope_reason=f"not a quadratic game; {why}", coalition_scopes=each,
                feasible_set_bounded=tuple(ev.bounded for ev in evidence),
                sampled_points=tuple(ev.samples for ev in evidence),
                sampled_convexity=tuple(ev.min_convexity for ev in evidence),
                better_responses=tuple(None if ev.better_response is None else
                                       np.asarray(ev.better_response[0]).tolist()
                                       for ev in evidence))
