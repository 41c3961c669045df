"""An independent numpy implementation of the closed loop, integrated by scipy's solve_ivp.

It re-implements, from the paper and without any of jaxne's dynamics code, the USV plant
(Section V-A with NOTES.md errata 1 and 8), (EL_controller), (AuxSys), (LagMulti), (TrackGrad)
and (EstAct), the way a competent numpy user writes them: each block is a few array operations
over all agents and all estimates at once (batched ``matmul`` and ``einsum``, dense Laplacian
products on ``(n, n r)`` arrays), with no Python loop in the right-hand side. Costs enter as a
quadratic gradient model ``dJ_a/dv = H_a v + h_a`` (``v = vec(x)``), taken from a quadratic game
by finite differences of its cost values (no autodiff). The plant's body-frame matrices are
affine in its ten parameters; their coefficients are read off once, at unit parameter vectors,
which gives the regressor without differentiating anything. Disturbances are evaluated in numpy
from their parameters (:func:`numpy_disturbance`).

The first release looped over agents in Python; that version is kept as a reference in
``tests/baseline_loop_reference.py``, and a test checks that both right-hand sides agree to
1e-12. Used by the tests (trajectories agree with jaxne's to 1e-6, smooth sign) and as the
baseline of ``python -m benchmarks``. It lives with the benchmarks, which the tests import too;
nothing in jaxne's own code path does.
"""

from __future__ import annotations

import jax
import numpy as np
from scipy.integrate import solve_ivp

from jaxne.disturbances import NoDisturbance, Sinusoids, SquareWaves

__all__ = ["NumpyUSV", "NumpyClosedLoop", "numpy_disturbance", "quadratic_model"]


def quadratic_model(game, h: float = 1.0):
    """``(H, g0)`` with ``grad J_a(v) = H[a] v + g0[a]`` for a quadratic game, by finite differences.

    The cost values at all the difference points are computed in one batched call of
    ``game.cost``; second differences with step ``h`` are exact for a quadratic.
    """
    n, r = game.n, game.r
    nr = n * r
    eye = h * np.eye(nr)
    k, m = np.triu_indices(nr, 1)
    points = np.concatenate([np.zeros((1, nr)), eye, -eye, eye[k] + eye[m]])
    J = np.asarray(jax.vmap(game.cost)(points.reshape(-1, n, r)), dtype=float)  # (points, n)
    J0, Je, Jm, Jkm = J[0], J[1:nr + 1], J[nr + 1:2 * nr + 1], J[2 * nr + 1:]
    g0 = ((Je - Jm) / (2 * h)).T  # (n, nr)
    H = np.zeros((n, nr, nr))
    diag = np.arange(nr)
    H[:, diag, diag] = ((Je - 2 * J0 + Jm) / h**2).T
    H[:, k, m] = H[:, m, k] = ((Jkm - Je[k] - Je[m] + J0) / h**2).T
    return H, g0


def numpy_disturbance(disturbance):
    """``t -> d(t)`` as a numpy function of a jaxne disturbance's parameters.

    Sinusoids, square waves and no disturbance are rewritten in numpy; any other callable is
    called as it is and its value converted (correct, but it pays JAX's dispatch per call).
    """
    if isinstance(disturbance, NoDisturbance):
        shape = (disturbance.n, disturbance.r)
        return lambda t: np.zeros(shape)
    if isinstance(disturbance, (Sinusoids, SquareWaves)):
        A, w, phi = (np.asarray(a, float) for a in
                     (disturbance.amplitude, disturbance.frequency, disturbance.phase))
        if isinstance(disturbance, Sinusoids):
            return lambda t: np.sum(A * np.sin(w * t + phi), axis=-1)
        return lambda t: A * np.sign(np.sin(w * t + phi))
    return lambda t: np.asarray(disturbance(t), dtype=float)


def _mv(A, v):
    """``A[a] @ v[a]`` for every agent ``a``."""
    return np.einsum("aij,aj->ai", A, v)


def _to_body(P, z):
    """``P^T z`` along the last axis (EL coordinates to the body frame)."""
    return np.einsum("...ji,...j->...i", P, z)


class NumpyUSV:
    """The 3-DOF USV in numpy; ``mu`` in the paper's order (X_rho ... N_thetadot).

    In EL coordinates ``x = (x, y, psi)``: ``E = P M P^T``, ``C = P (Pi(nu) - M P^T Pdot) P^T``,
    ``D = P Phi P^T`` with the rotation ``P(psi)``, the body velocity ``nu = P^T xdot`` and the
    body-frame inertia ``M``, Coriolis ``Pi`` and damping ``Phi``. ``P^T Pdot`` is
    ``psidot`` times the planar rotation generator, so everything is computed in the body
    frame and rotated once. Methods take ``(..., 3)`` arrays (leading axes: agents).
    """

    def __init__(self, mu, mass=23.8, x_g=0.046, I_z=1.76):
        self.mu, self.m, self.xg, self.Iz = np.asarray(mu, float), mass, x_g, I_z
        at = self._body_matrices(np.vstack([np.zeros(10), np.eye(10)]))  # (11, ...) each
        self.coefficients = tuple(np.concatenate([a[:1], a[1:] - a[:1]]) for a in at)
        self.true = self._body_matrices(self.mu[None])
        self.M_inv = np.linalg.inv(self.true[0][0])

    def _body_matrices(self, mu):
        """``M``, ``Phi`` (each ``(K, 3, 3)``) and ``K_c`` (``(K, 2, 3)``) at ``K`` parameter
        vectors; ``Pi(nu) = [[0, 0, c], [0, 0, a], [-c, -a, 0]]`` with ``(c, a) = K_c nu``."""
        Xr, Yd, Yt, Nd, Nt, Xrd, Ydd, Ytd, Ndd, Ntd = mu.T
        m, xg, z = self.m, self.xg, np.zeros(len(mu))

        def mat(*rows):
            return np.stack([np.stack(row, -1) for row in rows], -2)

        M = mat([m - Xrd, z, z], [z, m - Ydd, m * xg - Ytd], [z, m * xg - Ndd, self.Iz - Ntd])
        Phi = -mat([Xr, z, z], [z, Yd, Yt], [z, Nd, Nt])
        Kc = mat([z, -(m - Ydd), -(m * xg - Ytd)], [m - Xrd, z, z])
        return M, Phi, Kc

    @staticmethod
    def _body(coefficients, v, b, nu):
        """``M v + Pi(nu) b + Phi b`` for each of the ``K`` matrix sets: ``(..., 3, K)``."""
        M, Phi, Kc = coefficients
        out = np.einsum("kij,...j->...ik", M, v) + np.einsum("kij,...j->...ik", Phi, b)
        ca = np.einsum("kcj,...j->c...k", Kc, nu)  # (2, ..., K): Pi's two entries
        c, a = ca[0], ca[1]
        b0, b1, b2 = b[..., 0:1], b[..., 1:2], b[..., 2:3]
        out[..., 0, :] += c * b2
        out[..., 1, :] += a * b2
        out[..., 2, :] -= c * b0 + a * b1
        return out

    @staticmethod
    def _frame(x, xd):
        """The rotation ``P(psi)`` and ``P^T Pdot`` applied to a body vector, as a function."""
        c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
        P = np.zeros(x.shape + (3,))
        P[..., 0, 0], P[..., 0, 1], P[..., 1, 0], P[..., 1, 1], P[..., 2, 2] = c, -s, s, c, 1.0
        rate = xd[..., 2:3]

        def turn(z):
            return rate * np.stack([-z[..., 1], z[..., 0], np.zeros_like(z[..., 0])], -1)
        return P, turn

    def regressor(self, x, xd, yh, yt):
        """``(Upsilon, known)`` with ``E yh + C yt + D yt = Upsilon mu + known``:
        ``(..., 3, 10)`` and ``(..., 3)``."""
        P, turn = self._frame(x, xd)
        nu, b = _to_body(P, xd), _to_body(P, yt)
        cols = P @ self._body(self.coefficients, _to_body(P, yh) - turn(b), b, nu)  # (..., 3, 11)
        return cols[..., 1:], cols[..., 0]

    def expression(self, mu, x, xd, yh, yt):
        """``E yhat + C ytilde + D ytilde`` at parameters ``mu`` (the regressor's expression)."""
        U, known = self.regressor(x, xd, yh, yt)
        return np.einsum("...ik,...k->...i", U, mu) + known

    def acceleration(self, x, xd, u, d):
        """``xdd`` of the USV in EL coordinates under input ``u`` and body-frame disturbance ``d``:
        ``E^-1 (u + P d - C xd - D xd) = P M^-1 (P^T u + d - body((C + D) xd))``."""
        P, turn = self._frame(x, xd)
        nu = _to_body(P, xd)
        drag = self._body(self.true, -turn(nu), nu, nu)[..., 0]
        return np.einsum("...ij,...j->...i", P, (_to_body(P, u) + d - drag) @ self.M_inv.T)


class NumpyClosedLoop:
    """The whole loop as one numpy right-hand side over a flat state (smooth or exact sign)."""

    def __init__(self, H, h0, coalitions, Lc, Lg, B, b, G, g, plant, gains, disturbance,
                 *, epsilon=0.05, cost_scale=1.0, sign="tanh"):
        self.H, self.h0 = np.asarray(H, float), np.asarray(h0, float)
        self.n = len(h0)
        self.r = self.H.shape[1] // self.n
        self.coal = np.repeat(np.arange(len(coalitions)), [len(c) for c in coalitions])
        self.Lc, self.Lg = np.asarray(Lc, float), np.asarray(Lg, float)
        self.B, self.b, self.G, self.g = (np.asarray(a, float) for a in (B, b, G, g))
        self.plant, self.gains, self.dist = plant, gains, disturbance
        self.eps, self.c, self.sign = epsilon, cost_scale, sign
        n, r = self.n, self.r
        self.q, self.p = self.B.shape[1], self.G.shape[1]
        self.shapes = [("x", (n, r)), ("xd", (n, r)), ("mu", (n, 10)), ("dh", (n,)),
                       ("eta", (n, r)), ("th", (n, r)), ("om", (n, self.q)), ("lam", (n, self.p)),
                       ("rho", (n, self.p)), ("xi", (n, n, r)), ("zeta", (n, n, r)), ("s", (n, n, r))]
        ends = np.cumsum([int(np.prod(s)) for _, s in self.shapes])
        self.slices = [(slice(e - int(np.prod(s)), e), s) for e, (_, s) in zip(ends, self.shapes)]
        # (TrackGrad)'s input: agent a's coalition's rows of the gradient, scaled, others zero
        rows = np.repeat(self.coal[:, None] == self.coal[None, :], r, axis=1)  # (n, n r)
        self.H_track = self.c * self.H * rows[:, :, None]
        self.h_track = self.c * self.h0 * rows
        self.Bt, self.Gt = self.B.transpose(0, 2, 1).copy(), self.G.transpose(0, 2, 1).copy()

    def pack(self, d):
        """The state dict as one flat vector (in the order of ``shapes``)."""
        return np.concatenate([np.asarray(d[k], float).reshape(-1) for k, _ in self.shapes])

    def unpack(self, y):
        """A flat state vector as the state dict."""
        return {k: y[sl].reshape(shp) for (k, _), (sl, shp) in zip(self.shapes, self.slices)}

    def rhs(self, t, y):
        """The closed loop's right-hand side at ``(t, y)``, flat in and out."""
        x, xd, mu, dh, eta, th, om, lam, rho, xi, zeta, s = (y[sl].reshape(shp) for sl, shp in self.slices)
        n, r = self.n, self.r
        al, be, ga, ka = self.gains
        ii = np.arange(n)
        # (EstAct): agent a's estimates of every action, its own action eta_a on the diagonal
        S = s.copy()
        S[ii, ii] = eta
        S = S.reshape(n, n * r)
        ds = -ka * (self.Lg @ S)
        ds.reshape(n, n, r)[ii, ii] = 0.0
        # (TrackGrad): coalition gradients at each agent's estimates, tracked over Lc
        xi2, zeta2 = xi.reshape(n, n * r), zeta.reshape(n, n * r)
        Lxi = self.Lc @ xi2
        gam = np.einsum("aij,aj->ai", self.H_track, S) + self.h_track
        dxi = -be * (xi2 + Lxi + self.Lc @ zeta2 - gam)
        dzeta = be * Lxi
        # (AuxSys) and (LagMulti)
        pl = np.maximum(lam, 0.0)
        po = np.maximum(om + _mv(self.B, eta) - self.b, 0.0)
        dth = -al * th - (xi[ii, ii] + _mv(self.Gt, pl) + _mv(self.Bt, po))
        dom = _mv(self.B, th) - om + po
        dlam = -lam + pl + _mv(self.G, eta) - self.g - self.Lc @ (rho + pl)
        drho = self.Lc @ pl
        # (EL_controller) on (EL_Sys), every agent at once
        xh_d = th - (x - eta)
        xh_dd = dth - xd + th
        e = xd - xh_d
        U, known = self.plant.regressor(x, xd, xh_dd, xh_d)
        sg = np.tanh(e / self.eps) if self.sign == "tanh" else np.sign(e)
        u = _mv(U, mu) + known - ga * e - sg * dh[:, None]
        dmu = -np.einsum("aik,ai->ak", U, e)
        ddh = np.sum(e * sg, axis=1)
        xdd = self.plant.acceleration(x, xd, u, self.dist(t))
        return np.concatenate([a.reshape(-1) for a in
                               (xd, xdd, dmu, ddh, th, dth, dom, dlam, drho, dxi, dzeta, ds)])

    def solve(self, y0, t1, t_eval, rtol=1e-10, atol=1e-10, method="RK45"):
        """``solve_ivp`` of the loop from flat ``y0``; returns the scipy solution."""
        return solve_ivp(self.rhs, (0.0, t1), y0, t_eval=t_eval, rtol=rtol, atol=atol, method=method)
