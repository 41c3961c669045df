"""The 3-DOF USV of Section V-A (ch5_USV_dyn, TransMartixUSV, USV_EL_Sys) with Table I.

Body frame: ``x' = Psi(phi) nu``, ``M nu' = -Pi(nu) nu - Phi nu + tau + d``. EL form:
``E = Psi M Psi^T``, ``C = Psi (Pi(nu) - M Psi^T Psi') Psi^T``, ``D = Psi Phi Psi^T`` with
``nu = Psi^T x'``; then ``E x'' + C x' + D x' = Psi (tau + d)``.

Errata (NOTES.md), both named here and in ``jaxne/scenarios/usv-paper.toml``:

- **Erratum 1.** ``M[2, 1] = m x_g - N_deltadot`` (Fossen's model), not the printed
  ``m x_g - N_thetadot``, so that ``M`` is symmetric (1.0948 off-diagonal with Table I) and
  ``E`` a valid inertia matrix.
- **Erratum 8.** Table I is CyberShip II, whose yaw damping derivative is ``N_r = -1.900``;
  the printed ``N_theta = +1.900`` gives negative yaw damping. :data:`TABLE_I` uses -1.900;
  :data:`TABLE_I_PRINTED` keeps the printed value reachable.

Known constants: mass ``m``, ``x_g``, ``I_z``. Unknown ``mu`` (the paper's order):
``X_rho, Y_delta, Y_theta, N_delta, N_theta, X_rhodot, Y_deltadot, Y_thetadot, N_deltadot,
N_thetadot``.

The closed loop calls :meth:`USV3DOF.expression` and :meth:`USV3DOF.acceleration` for every
agent at every evaluation. They are written matrix-free in the body frame, using
``Psi^T Psi' = phi' S`` (``S`` the planar rotation generator): ``E yhat + C ytilde + D ytilde
= Psi [M (a - phi' S b) + Pi(nu) b + Phi b]`` with ``a = Psi^T yhat``, ``b = Psi^T ytilde``,
and ``x'' = Psi [M^{-1}(Psi^T u + d - Pi(nu) nu - Phi nu) + phi' S nu]``. They equal the
generic EL formulas built from :meth:`inertia`, :meth:`coriolis`, :meth:`d_term` (a test
checks it to rounding) at a fraction of the cost (no 3 x 3 matrix products). The heading's
sine and cosine come from :func:`jaxne.trig.sincos` (vectorised in float64).
"""

from __future__ import annotations

from typing import ClassVar, cast

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ..trig import sincos
from .base import ELPlant, inertia_defects

__all__ = ["ADDED_MASS_DIAGONAL", "USV3DOF", "TABLE_I", "TABLE_I_PRINTED", "USV_PARAM_NAMES",
           "check_usv_parameters", "rotation"]

USV_PARAM_NAMES = ("X_rho", "Y_delta", "Y_theta", "N_delta", "N_theta", "X_rhodot",
                   "Y_deltadot", "Y_thetadot", "N_deltadot", "N_thetadot")

#: Table I with erratum 8 applied (N_theta = -1.900, CyberShip II's N_r).
TABLE_I = dict(X_rho=-0.723, Y_delta=-0.861, Y_theta=0.108, N_delta=0.105, N_theta=-1.900,
               X_rhodot=-2.0, Y_deltadot=-10.0, Y_thetadot=0.0, N_deltadot=0.0, N_thetadot=-1.0)
#: Table I exactly as printed (N_theta = +1.900: an unstable open-loop yaw mode).
TABLE_I_PRINTED = {**TABLE_I, "N_theta": 1.900}


#: The added-mass derivatives on the diagonal of M (surge, sway, yaw): hydrodynamic added mass is
#: positive, so these are <= 0 (Table I: -2, -10, -1).
ADDED_MASS_DIAGONAL = ("X_rhodot", "Y_deltadot", "N_thetadot")


def check_usv_parameters(mu: dict, mass, x_g, I_z, *, prefix: str = "") -> None:
    """Raise :class:`jaxne.errors.ValidationError` naming the field (``mass``, ``I_z``,
    ``mu['X_rhodot']``, or ``plant.mass``, ``plant.mu.X_rhodot`` with ``prefix="plant"``)
    unless the parameters are physical: finite, ``mass > 0``, ``I_z > mass x_g^2`` (a rigid body
    whose inertia about the body origin exceeds the parallel-axis term; so ``I_z > 0``), the
    diagonal added-mass derivatives ``X_rhodot, Y_deltadot, N_thetadot <= 0``, and ``M``
    (rigid body plus added mass) positive definite."""
    from ..errors import fail

    def name(k, in_mu=False):
        if in_mu:
            return f"{prefix}.mu.{k}" if prefix else f"mu[{k!r}]"
        return f"{prefix}.{k}" if prefix else k

    for k, v in (("mass", mass), ("x_g", x_g), ("I_z", I_z)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not np.isfinite(v):
            fail(name(k), f"must be a finite number, got {v!r}", f"give the USV's {k}")
    for k, v in mu.items():
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            fail(name(k, True), f"must be finite, got {v!r}", "give a finite hydrodynamic derivative")
    if mass <= 0:
        fail(name("mass"), f"must be positive, got {mass!r} kg (a negative mass is not physical, even "
             "when the added mass keeps E positive definite)", "give the USV's mass in kg, e.g. 23.8")
    if I_z <= mass * x_g**2:
        fail(name("I_z"), f"must exceed mass * x_g^2 = {mass * x_g**2:.4g} (the rigid body's inertia "
             f"about the body origin includes the parallel-axis term), got {I_z!r}",
             "give the moment of inertia about the body origin in kg m^2, e.g. 1.76")
    for k in ADDED_MASS_DIAGONAL:
        if float(mu[k]) > 0:
            fail(name(k, True), f"must be <= 0 (the added mass -{k} is positive), got {float(mu[k])!r}",
                 f"give the derivative with its sign, e.g. {TABLE_I[k]!r} as in Table I")
    m11, m22, m23, m32, m33 = (mass - mu["X_rhodot"], mass - mu["Y_deltadot"],
                               mass * x_g - mu["Y_thetadot"], mass * x_g - mu["N_deltadot"],
                               I_z - mu["N_thetadot"])
    M = np.array([[m11, 0, 0], [0, m22, m23], [0, m32, m33]], dtype=float)
    defective, low = inertia_defects(M)
    if defective:
        fail(name("mu"), f"the mass matrix M (rigid body plus added mass) is not positive definite "
             f"(smallest eigenvalue {low:.4g}; m23 = {m23:.4g}, m32 = {m32:.4g})",
             "make the cross terms Y_thetadot, N_deltadot smaller (Table I: 0)")


def rotation(phi):
    """``Psi(phi)``, body to inertial frame."""
    s, c = sincos(phi)
    z, o = jnp.zeros_like(phi), jnp.ones_like(phi)
    return jnp.array([[c, -s, z], [s, c, z], [z, z, o]])


def _rot(c, s, v):
    """``Psi v`` from ``c = cos phi``, ``s = sin phi``."""
    return jnp.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def _rot_T(c, s, v):
    """``Psi^T v``."""
    return jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


def _body(c, s, v):
    """``Psi^T v`` as three scalars."""
    return c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]


def _inertial(c, s, f):
    """``Psi f`` as three scalars, for ``f`` with ``None`` where it is structurally 0."""
    f0, f1, f2 = f
    if f0 is None and f1 is None:
        return None, None, f2
    if f1 is None:
        return c * f0, s * f0, f2
    if f0 is None:
        return -s * f1, c * f1, f2
    return c * f0 - s * f1, s * f0 + c * f1, f2


def _gen(v):
    """``S v`` with ``S = [[0, -1, 0], [1, 0, 0], [0, 0, 0]]`` (``Psi^T dPsi/dphi = S``)."""
    return jnp.stack([-v[1], v[0], jnp.zeros_like(v[2])])


def _rotation_dot(phi, phid):
    s, c = sincos(phi)
    z = jnp.zeros_like(phi)
    return phid * jnp.array([[-s, -c, z], [c, -s, z], [z, z, z]])


def _heading(x, frame):
    """``(sin phi, cos phi)`` of the heading: the ``frame`` the closed loop computed once per
    evaluation (:meth:`USV3DOF.frame`), or computed here when it is ``None``."""
    return sincos(x[2]) if frame is None else frame


class USV3DOF(ELPlant):
    """CyberShip II-like USV; ``x = (x, y, phi)`` in the inertial frame.

    **Arguments:** ``mu`` (a dict with the ten names of :data:`USV_PARAM_NAMES`, default
    :data:`TABLE_I`), and the known ``mass`` (23.8 kg), ``x_g`` (0.046 m), ``I_z`` (1.76).
    """

    # What the numbers mean, for result files (ELPlant's class attributes; nothing computed
    # reads them). The heading is called psi in the files, phi in the docstrings.
    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "psi")
    units: ClassVar[tuple[str, ...]] = ("m", "m", "rad")
    #: the inertial-frame forces and yaw moment of ``u``; ``tau``'s body-frame surge and sway
    #: forces and yaw moment have the same units
    force_units: ClassVar[tuple[str, ...]] = ("N", "N", "N m")
    #: SI units of the hydrodynamic derivatives (Fossen): damping per velocity (kg s-1), per
    #: yaw rate (kg m s-1, kg m2 s-1); added mass (kg, kg m, kg m2)
    parameter_units: ClassVar[dict] = {
        "X_rho": "kg s-1", "Y_delta": "kg s-1", "Y_theta": "kg m s-1", "N_delta": "kg m s-1",
        "N_theta": "kg m2 s-1", "X_rhodot": "kg", "Y_deltadot": "kg", "Y_thetadot": "kg m",
        "N_deltadot": "kg m", "N_thetadot": "kg m2"}

    mass: float = eqx.field(static=True, default=23.8)
    x_g: float = eqx.field(static=True, default=0.046)
    I_z: float = eqx.field(static=True, default=1.76)

    def __init__(self, mu: dict | None = None, mass: float = 23.8, x_g: float = 0.046,
                 I_z: float = 1.76):
        mu = dict(TABLE_I if mu is None else mu)
        missing = set(USV_PARAM_NAMES) - set(mu)
        extra = set(mu) - set(USV_PARAM_NAMES)
        if missing or extra:
            from ..errors import fail
            fail("mu", f"USV parameters missing {sorted(missing)}, unknown {sorted(extra)}",
                 f"give exactly {list(USV_PARAM_NAMES)}")
        check_usv_parameters(mu, mass, x_g, I_z)
        self.mu = {k: jnp.asarray(float(mu[k])) for k in USV_PARAM_NAMES}
        self.mass, self.x_g, self.I_z = float(mass), float(x_g), float(I_z)

    @property
    def dof(self) -> int:
        """``r = 3``: planar position and heading ``(x, y, phi)``."""
        return 3

    def mass_entries(self, mu):
        """The nonzero entries ``(m11, m22, m23, m32, m33)`` of ``M``, erratum 1 in ``m32``."""
        m, xg = self.mass, self.x_g
        return (m - mu["X_rhodot"], m - mu["Y_deltadot"], m * xg - mu["Y_thetadot"],
                m * xg - mu["N_deltadot"], self.I_z - mu["N_thetadot"])

    def mass_matrix(self, mu):
        """``M`` of (ch5_USV_dyn) with erratum 1 (``M[2,1] = m x_g - N_deltadot``)."""
        m11, m22, m23, m32, m33 = self.mass_entries(mu)
        z = jnp.zeros_like(m11)
        return jnp.array([[m11, z, z], [z, m22, m23], [z, m32, m33]])

    def damping_matrix(self, mu):
        """``Phi = -[[X_rho, 0, 0], [0, Y_delta, Y_theta], [0, N_delta, N_theta]]``."""
        z = jnp.zeros_like(mu["X_rho"])
        return -jnp.array([[mu["X_rho"], z, z], [z, mu["Y_delta"], mu["Y_theta"]],
                           [z, mu["N_delta"], mu["N_theta"]]])

    def coriolis_body(self, nu, mu):
        """``Pi(nu)`` of (ch5_USV_dyn)."""
        cpi, a = self._coriolis_terms(mu, nu)
        z = jnp.zeros_like(a)
        return jnp.array([[z, z, cpi], [z, z, a], [-cpi, -a, z]])

    def inertia(self, x, mu):
        """``E(x) = Psi M Psi^T`` (USV_EL_Sys), ``(3, 3)``."""
        P = rotation(x[2])
        return P @ self.mass_matrix(mu) @ P.T

    def coriolis(self, x, xd, mu):
        """``C(x, x') = Psi (Pi(nu) - M Psi^T Psi') Psi^T`` with ``nu = Psi^T x'`` (USV_EL_Sys)."""
        P = rotation(x[2])
        nu = P.T @ xd
        H = self.mass_matrix(mu) @ P.T @ _rotation_dot(x[2], xd[2])
        return P @ (self.coriolis_body(nu, mu) - H) @ P.T

    def d_term(self, x, xd, y, mu):
        """``D y = Psi Phi Psi^T y``, the linear damping in the EL frame (USV_EL_Sys)."""
        P = rotation(x[2])
        return P @ self.damping_matrix(mu) @ P.T @ y

    def input_map(self, x):
        """``S(x) = Psi(phi)``: body-frame thrust and disturbance into the EL frame (TransMartixUSV)."""
        return rotation(x[2])

    def physical_input(self, x, u, frame=None):
        """``Psi(phi)^T u``: the body-frame surge force, sway force and yaw moment."""
        s, c = _heading(x, frame)
        return _rot_T(c, s, u)

    def frame(self, x):
        """``(sin phi, cos phi)`` of the heading: what every method the closed loop calls
        reads of the configuration (it computes them once per evaluation, see
        :meth:`jaxne.plants.ELPlant.frame`)."""
        return sincos(x[2])

    # ------------------------------------------------ matrix-free forms used by the closed loop
    def _coriolis_terms(self, mu, nu):
        """``Pi(nu)``'s two entries ``c_pi = -(m22 delta + m23 theta)`` and ``a = m11 rho``."""
        m11, m22, m23, _, _ = self.mass_entries(mu)
        return -m22 * nu[1] - m23 * nu[2], m11 * nu[0]

    def _M_apply(self, mu, v):
        """``M v``."""
        m11, m22, m23, m32, m33 = self.mass_entries(mu)
        return jnp.stack([m11 * v[0], m22 * v[1] + m23 * v[2], m32 * v[1] + m33 * v[2]])

    def _Pi_Phi_apply(self, mu, nu, b):
        """``(Pi(nu) + Phi) b``."""
        cpi, a = self._coriolis_terms(mu, nu)
        return jnp.stack([cpi * b[2] - mu["X_rho"] * b[0],
                          a * b[2] - mu["Y_delta"] * b[1] - mu["Y_theta"] * b[2],
                          -cpi * b[0] - a * b[1] - mu["N_delta"] * b[1] - mu["N_theta"] * b[2]])

    def expression(self, x, xd, yhat, ytilde, mu_vec):
        """``E yhat + C ytilde + D ytilde`` in body-frame, matrix-free form (module docstring)."""
        mu = ravel_pytree(self.mu)[1](mu_vec)
        s, c = sincos(x[2])
        nu, a, b = (_rot_T(c, s, v) for v in (xd, yhat, ytilde))
        body = self._M_apply(mu, a - xd[2] * _gen(b)) + self._Pi_Phi_apply(mu, nu, b)
        return _rot(c, s, body)

    def regressor(self, x, xd, yhat, ytilde, frame=None):
        """``(Upsilon, known)`` of Lemma 2(3) written out (what the closed loop uses): the
        expression's ten columns in the body frame (``a``, ``b``, ``nu`` as in
        :meth:`expression`, ``bh = a - phi' S b``), rotated once. Equal to the autodiff
        regressor of :meth:`jaxne.plants.ELPlant.regressor` to rounding (a test checks it).
        Written on scalars (no stacked intermediate vectors: XLA:CPU gives a stacked vector
        read by many kernels a kernel of its own), structural zeros as ``None``."""
        s, c = _heading(x, frame)
        n0, n1, n2 = _body(c, s, xd)
        b0, b1, b2 = _body(c, s, ytilde)
        a0, a1, a2 = _body(c, s, yhat)
        h0, h1, h2 = a0 + xd[2] * b1, a1 - xd[2] * b0, a2
        m, mxg = self.mass, self.mass * self.x_g
        col = {"X_rho": (-b0, None, None), "Y_delta": (None, -b1, None),
               "Y_theta": (None, -b2, None), "N_delta": (None, None, -b1),
               "N_theta": (None, None, -b2), "X_rhodot": (-h0, -n0 * b2, n0 * b1),
               "Y_deltadot": (n1 * b2, -h1, -n1 * b0), "Y_thetadot": (n2 * b2, -h2, -n2 * b0),
               "N_deltadot": (None, None, -h1), "N_thetadot": (None, None, -h2)}
        turn = m * n1 + mxg * n2
        known = (m * h0 - turn * b2, m * h1 + mxg * h2 + m * n0 * b2,
                 mxg * h1 + self.I_z * h2 + turn * b0 - m * n0 * b1)
        zero = jnp.zeros_like(b0)
        column = lambda f: jnp.stack([zero if v is None else v for v in _inertial(c, s, f)])
        cols = [column(col[k]) for k in self.param_names]
        # (3, v), as two stacks of five columns on a new axis: XLA:CPU fuses a concatenation
        # of at most eight parts and gives each part of a longer one a kernel of its own (and
        # merges nested concatenations along one axis into one)
        F = jnp.stack([jnp.stack(cols[:5], axis=1), jnp.stack(cols[5:], axis=1)], axis=1)
        return F.reshape(3, len(cols)), column(known)

    def inverse_mass_entries(self, mu):
        """The nonzero entries ``(i11, i22, i23, i32, i33)`` of ``M^{-1}`` (one inversion per
        evaluation: the closed loop's every use multiplies by them)."""
        m11, m22, m23, m32, m33 = self.mass_entries(mu)
        inv = 1.0 / (m22 * m33 - m23 * m32)
        return 1.0 / m11, m33 * inv, -m23 * inv, -m32 * inv, m22 * inv

    def acceleration(self, x, xd, u, d, frame=None):
        """``x''`` of (EL_Sys) through the body frame (module docstring), on scalars."""
        mu = self.mu
        s, c = _heading(x, frame)
        n0, n1, n2 = _body(c, s, xd)
        t0, t1, t2 = _body(c, s, u)
        m11, m22, m23, _, _ = self.mass_entries(mu)
        cpi, a = -m22 * n1 - m23 * n2, m11 * n0
        r0 = t0 + d[0] - (cpi * n2 - mu["X_rho"] * n0)
        r1 = t1 + d[1] - (a * n2 - mu["Y_delta"] * n1 - mu["Y_theta"] * n2)
        r2 = t2 + d[2] - (-cpi * n0 - a * n1 - mu["N_delta"] * n1 - mu["N_theta"] * n2)
        i11, i22, i23, i32, i33 = self.inverse_mass_entries(mu)
        q0, q1, q2 = i11 * r0 - n2 * n1, i22 * r1 + i23 * r2 + n2 * n0, i32 * r1 + i33 * r2
        return jnp.stack(cast(tuple, _inertial(c, s, (q0, q1, q2))))  # no None in, none out

    def body_acceleration(self, nu, tau, d, mu=None):
        """``nu' = M^{-1} (-Pi(nu) nu - Phi nu + tau + d)`` (the body-frame model, for checks)."""
        mu = self.mu if mu is None else mu
        rhs = -self.coriolis_body(nu, mu) @ nu - self.damping_matrix(mu) @ nu + tau + d
        return jnp.linalg.solve(self.mass_matrix(mu), rhs)
