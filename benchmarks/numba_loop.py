"""The anchor a strong user would write for one fast rollout: the 12-USV closed loop in numba.

The same equations as :class:`benchmarks.baseline.NumpyClosedLoop` (the plant of Section V-A,
(EL_controller), (AuxSys), (LagMulti), (TrackGrad), (EstAct)), on the same flat state and built
from the same arrays (:func:`from_baseline` reads them off a ``NumpyClosedLoop``: the game's
quadratic Hessian and offsets, both Laplacians, the constraints, the plant's matrices, the gains,
the disturbance's parameters), float64, written the way a strong user writes a hot loop
(``numba.njit``, ``fastmath=False``, explicit loops over agents on 2-D views of the state's
blocks, no allocation per call):

- (TrackGrad)'s input forms only the rows of agent ``a``'s cost gradient that tracking uses
  (its own coalition's), from the nonzero entries of the Hessian only (a CSR list per agent);
- every Laplacian (``Lg`` for (EstAct), ``Lc`` for (TrackGrad) and (LagMulti)) is applied as a
  neighbour list (diagonal plus the off-diagonal entries), never as a dense product;
- the plant runs in its body frame: the heading's cos and sin once per agent and evaluation,
  the regressor written out once by hand (its ten columns in the body frame, rotated once), and
  the acceleration through a precomputed inverse body inertia;
- Heun's method (:func:`NumbaClosedLoop.heun`) runs inside numba with preallocated stages.

``python -m benchmarks.numba_loop`` prints microseconds per Heun step on ``usv-monotone``.
numba is imported lazily (``import benchmarks`` works without it); :func:`available` says
whether it is installed. ``tests/test_numba_baseline.py`` checks the field against the numpy
baseline's at random states, and the Heun trajectories over 1,500 and 2,000 steps.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["NumbaClosedLoop", "available", "batch_versus_numba", "from_baseline",
           "heun_seconds_per_step"]

_KERNELS = None


def available() -> bool:
    """Whether numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _kernels():
    """The jitted field and Heun stepper (compiled on first use; numba imported here)."""
    global _KERNELS
    if _KERNELS is not None:
        return _KERNELS
    import numba

    njit = numba.njit(cache=False, fastmath=False)

    @njit
    def field(t, y, out, S, pl, P):
        (n, q, p, off, gains, eps, exact, lg_diag, lg_ptr, lg_idx, lg_w, lc_diag, lc_ptr, lc_idx,
         lc_w, gr_ptr, gr_row, gr_h, gh_ptr, gh_col, gh_val, B, b, G, g, plant, M, Phi, Kc, Minv,
         dkind, dA, dw, dphi) = P
        al, be, ga, ka = gains[0], gains[1], gains[2], gains[3]
        nr = 3 * n
        m, xg, Iz = plant[0], plant[1], plant[2]
        # the state's blocks as 2-D views, in and out (views, not copies: indexing them by loop
        # counters is what lets LLVM vectorise the Laplacians' rows)
        X, dX = y[off[0]:off[0] + nr].reshape(n, 3), out[off[0]:off[0] + nr].reshape(n, 3)
        V, dV = y[off[1]:off[1] + nr].reshape(n, 3), out[off[1]:off[1] + nr].reshape(n, 3)
        MU, dMU = y[off[2]:off[2] + 10 * n].reshape(n, 10), out[off[2]:off[2] + 10 * n].reshape(n, 10)
        DH, dDH = y[off[3]:off[3] + n], out[off[3]:off[3] + n]
        ETA, dETA = y[off[4]:off[4] + nr].reshape(n, 3), out[off[4]:off[4] + nr].reshape(n, 3)
        TH, dTH = y[off[5]:off[5] + nr].reshape(n, 3), out[off[5]:off[5] + nr].reshape(n, 3)
        OM, dOM = y[off[6]:off[6] + q * n].reshape(n, q), out[off[6]:off[6] + q * n].reshape(n, q)
        LAM, dLAM = y[off[7]:off[7] + p * n].reshape(n, p), out[off[7]:off[7] + p * n].reshape(n, p)
        RHO, dRHO = y[off[8]:off[8] + p * n].reshape(n, p), out[off[8]:off[8] + p * n].reshape(n, p)
        XI, dXI = y[off[9]:off[9] + n * nr].reshape(n, nr), out[off[9]:off[9] + n * nr].reshape(n, nr)
        ZE, dZE = y[off[10]:off[10] + n * nr].reshape(n, nr), out[off[10]:off[10] + n * nr].reshape(n, nr)
        SS, dSS = y[off[11]:off[11] + n * nr].reshape(n, nr), out[off[11]:off[11] + n * nr].reshape(n, nr)
        # (EstAct): agent a's estimates with its own action on the diagonal, consensus over Lg
        for a in range(n):
            for k in range(nr):
                S[a, k] = SS[a, k]
            for i in range(3):
                S[a, 3 * a + i] = ETA[a, i]
        for a in range(n):
            d = lg_diag[a]
            for k in range(nr):
                dSS[a, k] = d * S[a, k]
            for e in range(lg_ptr[a], lg_ptr[a + 1]):
                w, j = lg_w[e], lg_idx[e]
                for k in range(nr):
                    dSS[a, k] += w * S[j, k]
            for k in range(nr):
                dSS[a, k] *= -ka
            for i in range(3):
                dSS[a, 3 * a + i] = 0.0
        # (TrackGrad): xi + Lc xi + Lc zeta - gamma, gamma only on the coalition's rows
        for a in range(n):
            d = lc_diag[a]
            for k in range(nr):
                dXI[a, k] = d * XI[a, k]
                dZE[a, k] = d * ZE[a, k]
            for e in range(lc_ptr[a], lc_ptr[a + 1]):
                w, j = lc_w[e], lc_idx[e]
                for k in range(nr):
                    dXI[a, k] += w * XI[j, k]
                    dZE[a, k] += w * ZE[j, k]
            for k in range(nr):  # dXI holds Lc xi, dZE Lc zeta
                lxi = dXI[a, k]
                dXI[a, k] = XI[a, k] + lxi + dZE[a, k]
                dZE[a, k] = be * lxi
            for rr in range(gr_ptr[a], gr_ptr[a + 1]):
                acc = gr_h[rr]
                for e in range(gh_ptr[rr], gh_ptr[rr + 1]):
                    acc += gh_val[e] * S[a, gh_col[e]]
                dXI[a, gr_row[rr]] -= acc
            for k in range(nr):
                dXI[a, k] *= -be
        # (LagMulti): the multipliers' positive parts first (their consensus needs the neighbours')
        for a in range(n):
            for k in range(p):
                pl[a, k] = max(LAM[a, k], 0.0)
        for a in range(n):
            for k in range(p):
                pk = pl[a, k]
                cons = lc_diag[a] * (RHO[a, k] + pk)
                lpl = lc_diag[a] * pk
                for e in range(lc_ptr[a], lc_ptr[a + 1]):
                    j = lc_idx[e]
                    cons += lc_w[e] * (RHO[j, k] + pl[j, k])
                    lpl += lc_w[e] * pl[j, k]
                ge = G[a, k, 0] * ETA[a, 0] + G[a, k, 1] * ETA[a, 1] + G[a, k, 2] * ETA[a, 2]
                dLAM[a, k] = -LAM[a, k] + pk + ge - g[a, k] - cons
                dRHO[a, k] = lpl
        # per agent: (AuxSys), the local constraints' multipliers, (EL_controller) on (EL_Sys)
        for a in range(n):
            th0, th1, th2 = TH[a, 0], TH[a, 1], TH[a, 2]
            et0, et1, et2 = ETA[a, 0], ETA[a, 1], ETA[a, 2]
            # (AuxSys): theta' = -alpha theta - (xi_aa + G^T [lam]+ + B^T [om + B eta - b]+)
            dth0 = -al * th0 - XI[a, 3 * a]
            dth1 = -al * th1 - XI[a, 3 * a + 1]
            dth2 = -al * th2 - XI[a, 3 * a + 2]
            for k in range(p):
                pk = pl[a, k]
                dth0 -= G[a, k, 0] * pk
                dth1 -= G[a, k, 1] * pk
                dth2 -= G[a, k, 2] * pk
            for j in range(q):
                om = OM[a, j]
                po = max(om + B[a, j, 0] * et0 + B[a, j, 1] * et1 + B[a, j, 2] * et2 - b[a, j], 0.0)
                dth0 -= B[a, j, 0] * po
                dth1 -= B[a, j, 1] * po
                dth2 -= B[a, j, 2] * po
                dOM[a, j] = (B[a, j, 0] * th0 + B[a, j, 1] * th1 + B[a, j, 2] * th2) - om + po
            dTH[a, 0], dTH[a, 1], dTH[a, 2] = dth0, dth1, dth2
            dETA[a, 0], dETA[a, 1], dETA[a, 2] = th0, th1, th2
            # (EL_controller): reference velocity and acceleration, tracking error
            x0, x1, x2 = X[a, 0], X[a, 1], X[a, 2]
            v0, v1, v2 = V[a, 0], V[a, 1], V[a, 2]
            yt0, yt1, yt2 = th0 - (x0 - et0), th1 - (x1 - et1), th2 - (x2 - et2)
            yh0, yh1, yh2 = dth0 - v0 + th0, dth1 - v1 + th1, dth2 - v2 + th2
            e0, e1, e2 = v0 - yt0, v1 - yt1, v2 - yt2
            c, s = np.cos(x2), np.sin(x2)
            # body frame: nu = P^T xd, bt = P^T ytilde, bh = P^T yhat - turn(bt)
            nu0, nu1, nu2 = c * v0 + s * v1, -s * v0 + c * v1, v2
            bt0, bt1, bt2 = c * yt0 + s * yt1, -s * yt0 + c * yt1, yt2
            bh0 = c * yh0 + s * yh1 + v2 * bt1
            bh1 = -s * yh0 + c * yh1 - v2 * bt0
            bh2 = yh2
            # the regressor in the body frame: M bh + Pi(nu) bt + Phi bt, affine in mu
            # (Table I's order X_rho, Y_delta, Y_theta, N_delta, N_theta, then the five added masses)
            mxg = m * xg
            c0, a0 = -m * nu1 - mxg * nu2, m * nu0
            k0 = m * bh0 + c0 * bt2
            k1 = m * bh1 + mxg * bh2 + a0 * bt2
            k2 = mxg * bh1 + Iz * bh2 - c0 * bt0 - a0 * bt1
            # the ten columns (f0, f1, f2), one per parameter
            f0 = (-bt0, 0.0, 0.0, 0.0, 0.0, -bh0, nu1 * bt2, nu2 * bt2, 0.0, 0.0)
            f1 = (0.0, -bt1, -bt2, 0.0, 0.0, -nu0 * bt2, -bh1, -bh2, 0.0, 0.0)
            f2 = (0.0, 0.0, 0.0, -bt1, -bt2, nu0 * bt1, -nu1 * bt0, -nu2 * bt0, -bh1, -bh2)
            # sign of the tracking error
            if exact:
                sg0 = 1.0 if e0 > 0 else (-1.0 if e0 < 0 else 0.0 * e0)
                sg1 = 1.0 if e1 > 0 else (-1.0 if e1 < 0 else 0.0 * e1)
                sg2 = 1.0 if e2 > 0 else (-1.0 if e2 < 0 else 0.0 * e2)
            else:
                sg0, sg1, sg2 = np.tanh(e0 / eps), np.tanh(e1 / eps), np.tanh(e2 / eps)
            # u = Upsilon mu_hat + known - gamma e - sgn(e) dh, with Upsilon = P (body columns),
            # and mu_hat' = -Upsilon^T e = -(body columns)^T (P^T e)
            be0, be1 = c * e0 + s * e1, -s * e0 + c * e1
            w0, w1, w2 = k0, k1, k2
            for kk in range(10):
                mk = MU[a, kk]
                w0 += f0[kk] * mk
                w1 += f1[kk] * mk
                w2 += f2[kk] * mk
                dMU[a, kk] = -(f0[kk] * be0 + f1[kk] * be1 + f2[kk] * e2)
            dh = DH[a]
            dDH[a] = e0 * sg0 + e1 * sg1 + e2 * sg2
            # (EL_Sys) in the body frame: nu' + turn(nu) = M^-1 (P^T u + d - Pi(nu) nu - Phi nu)
            # with P^T u = (body expression) - gamma P^T e - dh P^T sgn(e)
            d0, d1, d2 = 0.0, 0.0, 0.0
            if dkind == 1:
                for kk in range(dA.shape[2]):
                    d0 += dA[a, 0, kk] * np.sin(dw[a, 0, kk] * t + dphi[a, 0, kk])
                    d1 += dA[a, 1, kk] * np.sin(dw[a, 1, kk] * t + dphi[a, 1, kk])
                    d2 += dA[a, 2, kk] * np.sin(dw[a, 2, kk] * t + dphi[a, 2, kk])
            elif dkind == 2:
                d0 = dA[a, 0, 0] * np.sign(np.sin(dw[a, 0, 0] * t + dphi[a, 0, 0]))
                d1 = dA[a, 1, 0] * np.sign(np.sin(dw[a, 1, 0] * t + dphi[a, 1, 0]))
                d2 = dA[a, 2, 0] * np.sign(np.sin(dw[a, 2, 0] * t + dphi[a, 2, 0]))
            u0 = w0 - ga * be0 - dh * (c * sg0 + s * sg1)
            u1 = w1 - ga * be1 - dh * (-s * sg0 + c * sg1)
            u2 = w2 - ga * e2 - dh * sg2
            # the drag: M (-turn(nu)) + Pi(nu) nu + Phi nu
            tn0, tn1 = nu2 * nu1, -nu2 * nu0
            cc = Kc[0, 0] * nu0 + Kc[0, 1] * nu1 + Kc[0, 2] * nu2
            aa = Kc[1, 0] * nu0 + Kc[1, 1] * nu1 + Kc[1, 2] * nu2
            r0 = u0 + d0 - (M[0, 0] * tn0 + M[0, 1] * tn1 + cc * nu2
                            + Phi[0, 0] * nu0 + Phi[0, 1] * nu1 + Phi[0, 2] * nu2)
            r1 = u1 + d1 - (M[1, 0] * tn0 + M[1, 1] * tn1 + aa * nu2
                            + Phi[1, 0] * nu0 + Phi[1, 1] * nu1 + Phi[1, 2] * nu2)
            r2 = u2 + d2 - (M[2, 0] * tn0 + M[2, 1] * tn1 - cc * nu0 - aa * nu1
                            + Phi[2, 0] * nu0 + Phi[2, 1] * nu1 + Phi[2, 2] * nu2)
            q0 = Minv[0, 0] * r0 + Minv[0, 1] * r1 + Minv[0, 2] * r2
            q1 = Minv[1, 0] * r0 + Minv[1, 1] * r1 + Minv[1, 2] * r2
            q2 = Minv[2, 0] * r0 + Minv[2, 1] * r1 + Minv[2, 2] * r2
            dX[a, 0], dX[a, 1], dX[a, 2] = v0, v1, v2
            dV[a, 0], dV[a, 1], dV[a, 2] = c * q0 - s * q1, s * q0 + c * q1, q2

    @njit
    def heun(y, t0, dt, steps, P, k1, k2, ys, S, pl):
        t, h = t0, 0.5 * dt
        size = y.shape[0]
        for _ in range(steps):
            field(t, y, k1, S, pl, P)
            for i in range(size):
                ys[i] = y[i] + dt * k1[i]
            field(t + dt, ys, k2, S, pl, P)
            for i in range(size):
                y[i] = y[i] + h * (k1[i] + k2[i])
            t += dt
        return t

    _KERNELS = (field, heun)
    return _KERNELS


def _neighbours(L):
    """A Laplacian as its diagonal and a CSR list of its off-diagonal nonzeros."""
    L = np.asarray(L, float)
    n = len(L)
    ptr, idx, w = [0], [], []
    for a in range(n):
        for j in np.flatnonzero(L[a]):
            if j != a:
                idx.append(j)
                w.append(L[a, j])
        ptr.append(len(idx))
    return (np.ascontiguousarray(np.diag(L)), np.asarray(ptr, np.int64), np.asarray(idx, np.int64),
            np.asarray(w, float))


def _gradient_rows(H_track, h_track):
    """Each agent's rows of its (scaled) cost gradient that (TrackGrad) uses, as CSR lists:
    ``(row_ptr, row, offset, entry_ptr, column, value)``; row ``rr`` of agent ``a``
    (``row_ptr[a] <= rr < row_ptr[a + 1]``) is ``offset[rr] + sum value[e] S_a[column[e]]``."""
    row_ptr, rows, offs, ent_ptr, cols, vals = [0], [], [], [0], [], []
    for a in range(len(H_track)):
        used = np.flatnonzero(np.any(H_track[a] != 0, axis=1) | (h_track[a] != 0))
        for i in used:
            nz = np.flatnonzero(H_track[a, i])
            rows.append(i)
            offs.append(h_track[a, i])
            cols.extend(nz)
            vals.extend(H_track[a, i, nz])
            ent_ptr.append(len(cols))
        row_ptr.append(len(rows))
    ints = lambda v: np.asarray(v, np.int64)
    return (ints(row_ptr), ints(rows), np.asarray(offs, float), ints(ent_ptr), ints(cols),
            np.asarray(vals, float))


def _disturbance(disturbance, n):
    """``(kind, A, w, phi)``: 0 none, 1 sinusoids ``(n, 3, K)``, 2 square waves ``(n, 3, 1)``."""
    from jaxne.disturbances import NoDisturbance, Sinusoids, SquareWaves

    arrays = lambda d: tuple(np.ascontiguousarray(np.asarray(v, float).reshape(n, 3, -1))
                             for v in (d.amplitude, d.frequency, d.phase))
    if isinstance(disturbance, Sinusoids):
        return (1, *arrays(disturbance))
    if isinstance(disturbance, SquareWaves):
        return (2, *arrays(disturbance))
    if isinstance(disturbance, NoDisturbance):
        z = np.zeros((n, 3, 1))
        return (0, z, z, z)
    raise TypeError(f"numba loop: disturbance {type(disturbance).__name__} is not written in numba "
                    "(sinusoids, square waves or none)")


class NumbaClosedLoop:
    """The closed loop of a ``NumpyClosedLoop`` in numba: same flat state, same equations.

    ``rhs(t, y)`` is one evaluation (a fresh array); ``heun(y0, t0, dt, steps)`` integrates
    ``steps`` Heun steps inside numba and returns the final state.
    """

    def __init__(self, base, disturbance):
        from .baseline import NumpyUSV

        if base.r != 3 or not isinstance(base.plant, NumpyUSV):
            raise TypeError("the numba loop is written for the 3-DOF USV (r = 3)")
        n, nr = base.n, base.n * base.r
        off = np.asarray([sl.start for sl, _ in base.slices], np.int64)
        self.size = int(base.slices[-1][0].stop)
        self.n, self.q, self.p = n, base.q, base.p
        M, Phi, Kc = (np.ascontiguousarray(a[0]) for a in base.plant.true)
        c = lambda a: np.ascontiguousarray(np.asarray(a, float))
        rows = _gradient_rows(base.H_track.reshape(n, nr, nr), base.h_track.reshape(n, nr))
        #: the Hessian's nonzero entries that the tracker's input uses (all agents)
        self.nnz = int(rows[-1].shape[0])
        self.params = (n, base.q, base.p, off, c(base.gains), float(base.eps), base.sign != "tanh",
                       *_neighbours(base.Lg), *_neighbours(base.Lc), *rows,
                       c(base.B), c(base.b), c(base.G), c(base.g),
                       np.asarray([base.plant.m, base.plant.xg, base.plant.Iz], float),
                       M, Phi, Kc, c(base.plant.M_inv), *_disturbance(disturbance, n))
        self._S, self._pl = np.empty((n, nr)), np.empty((n, base.p))
        self._k1, self._k2, self._ys = np.empty(self.size), np.empty(self.size), np.empty(self.size)

    def rhs(self, t, y):
        """The field at ``(t, y)`` (flat, the baseline's layout)."""
        field, _ = _kernels()
        out = np.empty(self.size)
        field(float(t), np.ascontiguousarray(y, dtype=float), out, self._S, self._pl, self.params)
        return out

    def heun(self, y0, t0: float, dt: float, steps: int):
        """``steps`` Heun steps of ``dt`` from ``(t0, y0)``; the final state (a new array)."""
        _, heun = _kernels()
        y = np.array(y0, dtype=float)
        heun(y, float(t0), float(dt), int(steps), self.params, self._k1, self._k2, self._ys,
             self._S, self._pl)
        return y


def from_baseline(sc, sign: str = "exact"):
    """``(numba loop, numpy baseline, y0)`` of a problem (the arrays of ``benchmarks.usv12.baseline``)."""
    from .usv12 import baseline

    base, y0 = baseline(sc, sign)
    return NumbaClosedLoop(base, sc.disturbance), base, y0


def heun_seconds_per_step(sc=None, steps: int = 20_000, dt: float = 1e-3, repeats: int = 5):
    """Best seconds per Heun step of the numba loop (exact sgn) over ``steps`` steps from ``x0``
    (compiled first), or ``None`` without numba."""
    if not available():
        return None
    if sc is None:
        from jaxne.scenarios import load

        sc = load("usv-monotone")
    loop, _, y0 = from_baseline(sc, "exact")
    loop.heun(y0, 0.0, dt, 2)  # compiles
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        loop.heun(y0, 0.0, dt, steps)
        best = min(best, time.perf_counter() - t)
    return best / steps


def batch_versus_numba(batch: dict, steps: int = 20_000, repeats: int = 5) -> dict:
    """The fields a batch section gets from the numba loop, timed now (in the batch's run).

    ``batch`` is :func:`benchmarks.batch.batch_vs_sequential`'s result on ``usv-monotone``;
    its time per sample is divided by the sample's Heun steps (``t1 / dt``) and compared with
    the numba loop's single-thread time per step (``None`` without numba).
    """
    from jaxne.scenarios import load

    sc = load("usv-monotone")
    dt = float(sc.options.dt)
    per_step = batch["per_sample_batch_s"] / int(round(batch["t1"] / dt))
    nb = heun_seconds_per_step(sc, steps, dt, repeats)
    out = {"per_sample_step_s": per_step, "numba_s_per_step": nb,
           "per_sample_step_ratio_vs_numba": None if nb is None else per_step / nb,
           "per_sample_step_note": f"jaxne's batch of {batch['samples']} on {batch['devices']} "
                                   f"{batch['backend']} device(s), per sample and Heun step "
                                   f"(dt {dt:g} s), against the numba loop on one thread"}
    if nb is None:
        out["per_sample_step_note"] += ": numba is not installed (pip install numba)"
    return out


if __name__ == "__main__":
    print(f"{1e6 * heun_seconds_per_step():.2f} us per Heun step (numba, usv-monotone, exact sgn)")
