"""The first release's numpy baseline, kept verbatim as a reference for its vectorised rewrite.

``benchmarks.baseline`` replaced these Python loops over agents by array operations; the test
``tests/test_closed_loop.py::test_vectorised_baseline_equals_the_loop_reference`` checks that
the two right-hand sides agree to 1e-12 at random states. Not used anywhere else.
"""

from __future__ import annotations

import numpy as np


class LoopUSV:
    """The 3-DOF USV in numpy; ``mu`` in the paper's order (X_rho ... N_thetadot)."""

    def __init__(self, mu, mass=23.8, x_g=0.046, I_z=1.76):
        self.mu, self.m, self.xg, self.Iz = np.asarray(mu, float), mass, x_g, I_z

    def _mats(self, mu, phi, xd):
        Xr, Yd, Yt, Nd, Nt, Xrd, Ydd, Ytd, Ndd, Ntd = mu
        m, xg = self.m, self.xg
        M = np.array([[m - Xrd, 0, 0], [0, m - Ydd, m * xg - Ytd], [0, m * xg - Ndd, self.Iz - Ntd]])
        Phi = -np.array([[Xr, 0, 0], [0, Yd, Yt], [0, Nd, Nt]])
        c, s = np.cos(phi), np.sin(phi)
        P = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        Pd = xd[2] * np.array([[-s, -c, 0], [c, -s, 0], [0, 0, 0.0]])
        nu = P.T @ xd
        cpi = -(m - Ydd) * nu[1] - (m * xg - Ytd) * nu[2]
        a = (m - Xrd) * nu[0]
        Pi = np.array([[0, 0, cpi], [0, 0, a], [-cpi, -a, 0]])
        E = P @ M @ P.T
        C = P @ (Pi - M @ P.T @ Pd) @ P.T
        D = P @ Phi @ P.T
        return E, C, D, P

    def expression(self, mu, x, xd, yh, yt):
        """``E yhat + C ytilde + D ytilde`` at parameters ``mu`` (the regressor's expression)."""
        E, C, D, _ = self._mats(mu, x[2], xd)
        return E @ yh + C @ yt + D @ yt

    def regressor(self, x, xd, yh, yt):
        """``(Upsilon, known)``, read off the affine expression at unit parameter vectors."""
        known = self.expression(np.zeros(10), x, xd, yh, yt)
        U = np.stack([self.expression(np.eye(10)[k], x, xd, yh, yt) - known for k in range(10)], 1)
        return U, known

    def acceleration(self, x, xd, u, d):
        """``xdd`` of the USV in EL coordinates under input ``u`` and body-frame disturbance ``d``."""
        E, C, D, P = self._mats(self.mu, x[2], xd)
        return np.linalg.solve(E, u + P @ d - C @ xd - D @ xd)


class LoopClosedLoop:
    """The whole loop as one numpy right-hand side over a flat state (smooth or exact sign)."""

    def __init__(self, H, h0, coalitions, Lc, Lg, B, b, G, g, plant, gains, disturbance,
                 *, epsilon=0.05, cost_scale=1.0, sign="tanh"):
        self.H, self.h0 = np.asarray(H), np.asarray(h0)
        self.n = len(h0)
        self.r = self.H.shape[1] // self.n
        self.coal = np.repeat(np.arange(len(coalitions)), [len(c) for c in coalitions])
        self.Lc, self.Lg = np.asarray(Lc), np.asarray(Lg)
        self.B, self.b, self.G, self.g = (np.asarray(a, float) for a in (B, b, G, g))
        self.plant, self.gains, self.dist = plant, gains, disturbance
        self.eps, self.c, self.sign = epsilon, cost_scale, sign
        n, r = self.n, self.r
        self.q, self.p = self.B.shape[1], self.G.shape[1]
        self.shapes = [("x", (n, r)), ("xd", (n, r)), ("mu", (n, 10)), ("dh", (n,)),
                       ("eta", (n, r)), ("th", (n, r)), ("om", (n, self.q)), ("lam", (n, self.p)),
                       ("rho", (n, self.p)), ("xi", (n, n, r)), ("zeta", (n, n, r)), ("s", (n, n, r))]

    def pack(self, d):
        """The state dict as one flat vector (in the order of ``shapes``)."""
        return np.concatenate([np.asarray(d[k], float).reshape(-1) for k, _ in self.shapes])

    def unpack(self, y):
        """A flat state vector as the state dict."""
        out, i = {}, 0
        for k, shp in self.shapes:
            size = int(np.prod(shp))
            out[k] = y[i:i + size].reshape(shp)
            i += size
        return out

    def rhs(self, t, y):
        """The closed loop's right-hand side at ``(t, y)``, flat in and out."""
        st = self.unpack(y)
        n, r = self.n, self.r
        al, be, ga, ka = self.gains
        relu = lambda z: np.maximum(z, 0.0)
        S = st["s"].copy()
        for a in range(n):
            S[a, a] = st["eta"][a]
        Gam = np.zeros((n, n, r))
        for a in range(n):
            grad = (self.H[a] @ S[a].reshape(-1) + self.h0[a]).reshape(n, r)
            mask = self.coal == self.coal[a]
            Gam[a, mask] = self.c * grad[mask]
        dth = np.zeros((n, r))
        dom = np.zeros((n, self.q))
        dlam = np.zeros((n, self.p))
        for a in range(n):
            Ba, ba, Ga = self.B[a], self.b[a], self.G[a]
            po = relu(st["om"][a] + Ba @ st["eta"][a] - ba)
            dth[a] = -al * st["th"][a] - (st["xi"][a, a] + Ga.T @ relu(st["lam"][a]) + Ba.T @ po)
            dom[a] = Ba @ st["th"][a] - st["om"][a] + po
        pl = relu(st["lam"])
        for a in range(n):
            dlam[a] = (-st["lam"][a] + pl[a] + self.G[a] @ st["eta"][a] - self.g[a]
                       - self.Lc[a] @ st["rho"] - self.Lc[a] @ pl)
        drho = self.Lc @ pl
        Lxi = np.einsum("ab,bkr->akr", self.Lc, st["xi"])
        dxi = -be * (st["xi"] + Lxi + np.einsum("ab,bkr->akr", self.Lc, st["zeta"]) - Gam)
        dzeta = be * Lxi
        ds = -ka * np.einsum("pq,qlr->plr", self.Lg, S)
        for a in range(n):
            ds[a, a] = 0.0
        d = self.dist(t)
        xdd, dmu, ddh = np.zeros((n, r)), np.zeros((n, 10)), np.zeros(n)
        for a in range(n):
            x, xd, eta, th = st["x"][a], st["xd"][a], st["eta"][a], st["th"][a]
            xh_d = th - (x - eta)
            xh_dd = dth[a] - xd + th
            e = xd - xh_d
            U, known = self.plant.regressor(x, xd, xh_dd, xh_d)
            sg = np.tanh(e / self.eps) if self.sign == "tanh" else np.sign(e)
            u = U @ st["mu"][a] + known - ga * e - sg * st["dh"][a]
            dmu[a] = -U.T @ e
            ddh[a] = e @ sg
            xdd[a] = self.plant.acceleration(x, xd, u, d[a])
        return self.pack(dict(x=st["xd"], xd=xdd, mu=dmu, dh=ddh, eta=st["th"], th=dth, om=dom,
                              lam=dlam, rho=drho, xi=dxi, zeta=dzeta, s=ds))
