"""How far a certificate reaches: sampled own-action convexity and multi-start best responses.

A KKT point is a Nash equilibrium when every coalition's cost is convex in its own actions on
its feasible set ``K_i`` (``B_ij x_ij <= b_ij`` of its agents and its own coupling rows; ``K_i``
does not depend on the other coalitions' actions). For a quadratic game the own-action Hessian
is constant, so :func:`jaxne.certify` checks it exactly. For any other cost this module gathers
evidence over ``K_i`` (:func:`sample_coalitions`):

- whether ``K_i`` is bounded (its rows positively span the space: a rank test and one LP);
- ``samples`` points of ``K_i`` by hit-and-run from its Chebyshev centre (of ``K_i`` within
  ``radius`` of ``x_i`` per coordinate when ``K_i`` is unbounded), plus ``x_i`` itself;
- at each, the smallest eigenvalue of the own-action Hessian ``d^2 J_i / dx_i^2`` and the cost
  ``J_i(z_i, x_-i)``;
- when some sample is not convex or beats ``x_i``: local descents (a sequential QP on the
  convexified model, line search on ``J_i``) from the best samples, inside the sampled region.

A sampled check proves nothing on its own: Hessians at samples miss a narrow well between them
and say nothing of a kink or a step. So a coalition is given ``scope = "global"`` only when its
cost is also *proved* convex in its own actions (:func:`unproved`: the jaxpr splits it into a
quadratic and a convex part, :mod:`jaxne.equilibrium._convexity`, and the quadratic part's own
Hessian is positive semidefinite), ``K_i`` is bounded, every sample is convex and nothing beats
``x_i``; otherwise its samples and descents are searched for a better response. A better
response found is a proof that ``x`` is not an NE (a feasible point with a lower cost), reported
with its gap; so is a sample cheaper than the best response :func:`jaxne.certify` computes,
which then makes the coalition local too (``cheapest``).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import linprog

from .._memo import memo
from ..errors import JaxneError, ValidationError
from ._convexity import split
from ._qp import box_qp_min, psd_part

__all__ = ["CoalitionEvidence", "feasible_set_bounded", "hit_and_run", "sample_coalitions",
           "unproved"]

_TINY = 1e-300


@dataclasses.dataclass(frozen=True)
class CoalitionEvidence:
    """What :func:`sample_coalitions` found for one coalition.

    ``bounded``: ``K_i`` is bounded; ``region``: the sampled region in words; ``samples``: points
    drawn; ``min_convexity``: the smallest own-action Hessian eigenvalue over them (``None``
    when nothing could be sampled); ``better_response``: ``(z_i, J_i(z_i, x_-i))`` of a feasible
    point cheaper than ``x_i`` by more than the tolerance, else ``None``; ``gap``: ``J_i(x)``
    minus that cost (0 when none); ``tolerance``: the least decrease that counts; ``scope``:
    ``"global"`` or ``"local"``; ``reason``: why; ``cheapest``: ``(z_i, J_i(z_i, x_-i))`` of the
    cheapest sample (``None`` when nothing could be sampled).
    """

    bounded: bool
    region: str
    samples: int
    min_convexity: float | None
    better_response: tuple[np.ndarray, float] | None
    gap: float
    tolerance: float
    scope: str
    reason: str
    cheapest: tuple[np.ndarray, float] | None = None


def feasible_set_bounded(A: np.ndarray, c: np.ndarray) -> bool:
    """Whether the non-empty polyhedron ``{z: A z <= c}`` is bounded: its recession cone
    ``{d: A d <= 0}`` is ``{0}``, i.e. the rows of ``A`` span the space and some strictly
    positive combination of them is zero (one LP)."""
    k = A.shape[1]
    if A.shape[0] == 0 or np.linalg.matrix_rank(A) < k:
        return False
    m = A.shape[0]
    # max t s.t. A^T y = 0, y >= t, y <= 1 (variables y (m), t)
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    A_eq = np.hstack([A.T, np.zeros((k, 1))])
    A_ub = np.hstack([-np.eye(m), np.ones((m, 1))])
    res = linprog(cost, A_ub=A_ub, b_ub=np.zeros(m), A_eq=A_eq, b_eq=np.zeros(k),
                  bounds=[(0, 1)] * m + [(None, 1)], method="highs")
    return bool(res.status == 0 and -res.fun > 1e-9)


def _chebyshev_centre(A, c):
    """Centre and radius of the largest ball in ``{A z <= c}`` (radius <= 0: no interior)."""
    norms = np.linalg.norm(A, axis=1)
    k = A.shape[1]
    cost = np.zeros(k + 1)
    cost[-1] = -1.0
    res = linprog(cost, A_ub=np.hstack([A, norms[:, None]]), b_ub=c,
                  bounds=[(None, None)] * k + [(None, None)], method="highs")
    if res.status != 0:
        return None, 0.0
    return res.x[:k], float(res.x[-1])


def hit_and_run(A: np.ndarray, c: np.ndarray, z0: np.ndarray, count: int,
                rng: np.random.Generator, thin: int | None = None) -> np.ndarray:
    """``count`` points of the bounded polytope ``{A z <= c}`` by hit-and-run from the interior
    point ``z0`` (``thin`` steps between points, default the dimension, at least 3)."""
    k = len(z0)
    thin = max(3, k) if thin is None else thin
    z = z0.copy()
    out = []
    for step in range(count * thin + thin):
        d = rng.normal(size=k)
        d /= max(np.linalg.norm(d), _TINY)
        Ad = A @ d
        slack = np.maximum(c - A @ z, 0.0)
        with np.errstate(divide="ignore"):
            ratio = slack / Ad
        hi = ratio[Ad > 1e-14].min(initial=np.inf)
        lo = ratio[Ad < -1e-14].max(initial=-np.inf)
        if np.isfinite(hi) and np.isfinite(lo) and hi > lo:
            z = z + rng.uniform(lo, hi) * d
        if step >= thin and (step - thin) % thin == thin - 1:
            out.append(z.copy())
    return np.array(out[:count]).reshape(-1, k)


class _Coalition:
    """Coalition ``i``'s cost and derivatives as functions of its own actions, others at ``x``."""

    def __init__(self, game, i, xv):
        self.game, self.i, self.xv = game, i, xv
        self.cols = game.coalition_columns(i)

    def full(self, z):
        v = self.xv.copy()
        v[self.cols] = z
        return jnp.asarray(v.reshape(self.game.n, self.game.r))

    def costs(self, Z):
        pts = np.repeat(self.xv[None], len(Z), axis=0)
        pts[:, self.cols] = Z
        pts = jnp.asarray(pts.reshape(len(Z), self.game.n, self.game.r))
        return np.asarray(_batched_costs(self.game, pts))[:, self.i]

    def hessian(self, z):
        p = self.full(z)
        return np.asarray(self.game.pseudo_gradient_jacobian(p))[np.ix_(self.cols, self.cols)]

    def derivatives(self, z):
        g = np.asarray(self.game.pseudo_gradient(self.full(z))).reshape(-1)[self.cols]
        return g, self.hessian(z)


@eqx.filter_jit
def _batched_costs(game, pts):
    """``J_i`` at each of ``pts`` (``(k, n, r)``), compiled once per game structure: an eager
    ``vmap`` costs 8 ms a call in its debug information alone, and a line search makes
    hundreds of calls."""
    return jax.vmap(game.coalition_costs)(pts)


def _not_finite(game, i, z, what):
    shown = np.array2string(np.asarray(z), precision=6, separator=", ")
    raise ValidationError(
        f"cost: coalition {i}'s {what} is not finite at its actions {shown} (a point of its "
        "feasible set that jaxne.certify sampled, the other coalitions at x). Fix: make J finite "
        "and twice differentiable on the whole feasible set, or tighten local_A/local_b to where "
        "it is")


def _descend(co: _Coalition, z0, A, c, J0, tol, iters=25):
    """Local minimum of ``J_i`` from ``z0`` over ``{A z <= c}`` (sequential QP on the
    convexified model, Armijo line search on ``J_i``); returns ``(z, J_i(z))``."""
    z, Jz = z0.copy(), J0
    for _ in range(iters):
        g, H = co.derivatives(z)
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(H))):
            break
        Hc = psd_part(H) + 1e-9 * max(np.abs(H).max(), 1.0) * np.eye(len(z))
        try:
            zn, model = box_qp_min(g, Hc, A, c, z, f"best-response search of coalition {co.i}")
        except JaxneError:
            break
        if -model <= tol:
            break
        t = 1.0
        while t > 1e-8:
            cand = z + t * (zn - z)
            Jc = float(co.costs([cand])[0])
            if np.isfinite(Jc) and Jc <= Jz + 1e-4 * t * model:
                break
            t *= 0.5
        else:
            break
        z, Jz = cand, Jc
    return z, Jz


def sample_coalitions(game, xv: np.ndarray, A: np.ndarray, c: np.ndarray, gap_tol: list[float],
                      conv_tol: float, *, samples: int = 16, radius: float | None = None,
                      seed: int = 0) -> list[CoalitionEvidence]:
    """The evidence of the module docstring for every coalition of ``game`` at ``x`` (``xv``,
    flat); ``A z <= c`` the stacked constraints; ``gap_tol[i]`` the cost decrease that counts
    as a better response; ``conv_tol`` the eigenvalue below which a Hessian is not convex;
    ``radius`` the half-width of the sampled box around ``x`` where a ``K_i`` is unbounded
    (default ``10 (1 + ||x||_inf)``)."""
    rng = np.random.default_rng(seed)
    R = 10.0 * (1.0 + float(np.abs(xv).max(initial=0.0))) if radius is None else float(radius)
    why_not = unproved(game, conv_tol)
    out = []
    for i in range(game.num_coalitions):
        co = _Coalition(game, i, xv)
        region = _sampled_region(co, A, c, R)
        out.append(_coalition_evidence(co, region, gap_tol[i], conv_tol, samples, rng, why_not[i]))
    return out


def unproved(game, conv_tol: float) -> list[str | None]:
    """Per coalition, why its cost is not proved convex in its own actions everywhere, or
    ``None``: the cost splits into ``Q + R`` (:func:`jaxne.equilibrium._convexity.split`) and the
    own block of ``Q``'s coalition Hessian (a constant) has no eigenvalue below ``-conv_tol``.
    The split and the eigenvalues are computed once per game object."""
    kept = memo(game)
    if "convexity" not in kept:
        kept["convexity"] = _quadratic_part_margins(game)
    found = kept["convexity"]
    if isinstance(found, str):
        return [f"its convexity is not proved: {found}"] * game.num_coalitions
    return [None if m >= -conv_tol else "its convexity is not proved: the quadratic part of its "
            f"cost is not convex in its own actions (eigenvalue {m:+.4g})" for m in found]


def _quadratic_part_margins(game) -> list[float] | str:
    """The smallest own-action eigenvalue of each coalition's quadratic part, or why the cost
    does not split."""
    n, r = game.n, game.r
    try:
        found = split(game.cost, jax.ShapeDtypeStruct((n, r), jnp.float64))
    except Exception as exc:  # noqa: BLE001 - a jaxpr these rules cannot read proves nothing
        first = (str(exc).splitlines() or [""])[0]
        return f"its jaxpr could not be read ({type(exc).__name__}: {first})"
    if isinstance(found, str):
        return found
    idx = jnp.asarray(game.coalition_index)
    sizes = jnp.asarray(game.coalition_sizes, dtype=jnp.float64)

    def coalition_q(v, consts):
        q = found.quadratic(v.reshape(n, r), consts)
        return jax.ops.segment_sum(q, idx, num_segments=game.num_coalitions) / sizes

    H = np.asarray(jax.jit(jax.hessian(coalition_q))(jnp.zeros(n * r), found.consts))  # constant
    out = []
    for i in range(game.num_coalitions):
        cols = game.coalition_columns(i)
        Hi = H[i][np.ix_(cols, cols)]
        out.append(float(np.linalg.eigvalsh(0.5 * (Hi + Hi.T)).min()) if np.all(np.isfinite(Hi))
                   else -np.inf)
    return out


def _sampled_region(co: _Coalition, A, c, R):
    """``(bounded, A_r, c_r, region)``: ``K_i`` as ``A_r z <= c_r``, boxed to within ``R`` of
    ``x_i`` per coordinate when it is unbounded, and the region in words."""
    rows = co.game.coalition_rows(co.i)
    Ai, ci = A[rows][:, co.cols], c[rows]
    keep = np.abs(Ai).sum(axis=1) > 0
    Ai, ci = Ai[keep], ci[keep]
    xi = co.xv[co.cols]
    k = len(co.cols)
    if feasible_set_bounded(Ai, ci):
        return True, Ai, ci, "its feasible set (bounded)"
    Ar = np.vstack([Ai, np.eye(k), -np.eye(k)])
    cr = np.concatenate([ci, xi + R, R - xi])
    return False, Ar, cr, f"its feasible set within {R:.4g} of x per coordinate (the set is unbounded)"


def _coalition_evidence(co: _Coalition, sampled_region, gap_tol, conv_tol, samples, rng, unproved):
    """One coalition's :class:`CoalitionEvidence` over its ``sampled_region``
    (:func:`_sampled_region`); ``unproved``: why its convexity is not proved, or ``None``."""
    bounded, Ar, cr, region = sampled_region
    centre, rad = _chebyshev_centre(Ar, cr)
    if centre is None or rad <= 1e-12 * (1.0 + np.abs(cr).max()):
        return CoalitionEvidence(bounded, region, 0, None, None, 0.0, gap_tol, "local",
                                 f"{region} has no interior point to sample")
    Z = np.vstack([co.xv[co.cols][None], centre[None], hit_and_run(Ar, cr, centre, samples, rng)])
    J, mins = _sampled_costs_and_convexity(co, Z)
    worst = int(np.argmin(mins))
    J_x = float(J[0])
    thr = max(gap_tol, 1e-10 * float(np.abs(J).max()))
    convex = mins[worst] >= -conv_tol
    best_z, best_J = Z[0], J_x
    if not (bounded and convex and not unproved) and (
            not convex or unproved or J[1:].min() < J_x - thr):
        best_z, best_J = _multi_start(co, Z, J, Ar, cr, best_J)
    gap = J_x - best_J
    better = (best_z, best_J) if gap > thr else None
    scope, reason = _verdict(bounded, convex, better, region, len(Z), J_x, mins[worst], Z[worst],
                             unproved)
    k = 1 + int(np.argmin(J[1:]))
    return CoalitionEvidence(bounded, region, len(Z), float(mins[worst]), better,
                             float(gap) if better else 0.0, thr, scope, reason,
                             (Z[k], float(J[k])))


def _sampled_costs_and_convexity(co: _Coalition, Z):
    """``J_i`` and the smallest own-action Hessian eigenvalue at each sample (rows of ``Z``);
    a :class:`ValidationError` where either is not finite."""
    J = co.costs(Z)
    for z, v in zip(Z, J):
        if not np.isfinite(v):
            _not_finite(co.game, co.i, z, "cost")
    mins = []
    for z in Z:
        H = co.hessian(z)
        if not np.all(np.isfinite(H)):
            _not_finite(co.game, co.i, z, "Hessian")
        mins.append(float(np.linalg.eigvalsh(0.5 * (H + H.T)).min()))
    return J, mins


def _multi_start(co: _Coalition, Z, J, Ar, cr, best_J):
    """The cheapest of ``x_i`` (cost ``best_J``) and the local descents from the three
    cheapest samples: ``(z, J_i(z))``."""
    best_z = Z[0]
    for s in np.argsort(J)[:3]:  # multi-start: descents from the cheapest samples
        z, Jz = _descend(co, Z[s], Ar, cr, float(J[s]), 1e-12 * (1.0 + abs(float(J[s]))))
        if Jz < best_J:
            best_z, best_J = z, Jz
    return best_z, best_J


def _verdict(bounded, convex, better, region, count, J_x, min_eig, z_worst, unproved):
    """A coalition's ``(scope, reason)`` from its sampled evidence (module docstring)."""
    shown = np.array2string(z_worst, precision=4, separator=", ")
    if bounded and convex and not unproved:
        return "global", ("proved convex in its own actions (its jaxpr), and sampled: its "
                          f"own-action Hessian is positive semidefinite at {count} points of {region}")
    if better is not None:
        return "local", (f"a better response was found in {region} (cost "
                         f"{better[1]:.6g} against {J_x:.6g} at x)" + (
                             "" if convex else f"; its cost is not convex in its own "
                             f"actions there (own-Hessian eigenvalue {min_eig:+.4g} "
                             f"at {shown})"))
    if not convex:
        return "local", (f"its cost is not convex in its own actions on its feasible "
                         f"set (own-Hessian eigenvalue {min_eig:+.4g} at {shown})")
    if unproved:
        return "local", (f"{unproved}, and Hessians at samples prove none; no better response "
                         f"was found in {region}")
    return "local", (f"no better response was found in {region}, but a sampled "
                     "search cannot cover an unbounded set")
