"""The 3-DOF USV of Section V-A (ch5_USV_dyn, TransMartixUSV, USV_EL_Sys) with Table I.

Body frame: ``x' = Psi(phi) nu``, ``M nu' = -Pi(nu) nu - Phi nu + tau + d``. EL form:
``E = Psi M Psi^T``, ``C = Psi (Pi(nu) - M Psi^T Psi') Psi^T``, ``D = Psi Phi Psi^T`` with
``nu = Psi^T x'``; then ``E x'' + C x' + D x' = Psi (tau + d)``.

Errata (NOTES.md), both named here and in ``examples/usv-paper.toml``:

- **Erratum 1.** ``M[2, 1] = m x_g - N_deltadot`` (Fossen's model), not the printed
  ``m x_g - N_thetadot``, so that ``M`` is symmetric (1.0948 off-diagonal with Table I) and
  ``E`` a valid inertia matrix.
- **Erratum 8.** Table I is CyberShip II, whose yaw damping derivative is ``N_r = -1.900``;
  the printed ``N_theta = +1.900`` gives negative yaw damping. :data:`TABLE_I` uses -1.900;
  :data:`TABLE_I_PRINTED` keeps the printed value reachable.

Known constants: mass ``m``, ``x_g``, ``I_z``. Unknown ``mu`` (the paper's order):
``X_rho, Y_delta, Y_theta, N_delta, N_theta, X_rhodot, Y_deltadot, Y_thetadot, N_deltadot,
N_thetadot``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .base import ELPlant

__all__ = ["USV3DOF", "TABLE_I", "TABLE_I_PRINTED", "USV_PARAM_NAMES", "rotation"]

USV_PARAM_NAMES = ("X_rho", "Y_delta", "Y_theta", "N_delta", "N_theta", "X_rhodot",
                   "Y_deltadot", "Y_thetadot", "N_deltadot", "N_thetadot")

#: Table I with erratum 8 applied (N_theta = -1.900, CyberShip II's N_r).
TABLE_I = dict(X_rho=-0.723, Y_delta=-0.861, Y_theta=0.108, N_delta=0.105, N_theta=-1.900,
               X_rhodot=-2.0, Y_deltadot=-10.0, Y_thetadot=0.0, N_deltadot=0.0, N_thetadot=-1.0)
#: Table I exactly as printed (N_theta = +1.900: an unstable open-loop yaw mode).
TABLE_I_PRINTED = {**TABLE_I, "N_theta": 1.900}


def rotation(phi):
    """``Psi(phi)``, body to inertial frame."""
    c, s = jnp.cos(phi), jnp.sin(phi)
    z, o = jnp.zeros_like(phi), jnp.ones_like(phi)
    return jnp.array([[c, -s, z], [s, c, z], [z, z, o]])


def _rotation_dot(phi, phid):
    c, s = jnp.cos(phi), jnp.sin(phi)
    z = jnp.zeros_like(phi)
    return phid * jnp.array([[-s, -c, z], [c, -s, z], [z, z, z]])


class USV3DOF(ELPlant):
    """CyberShip II-like USV; ``x = (x, y, phi)`` in the inertial frame.

    **Arguments:** ``mu`` (a dict with the ten names of :data:`USV_PARAM_NAMES`, default
    :data:`TABLE_I`), and the known ``mass`` (23.8 kg), ``x_g`` (0.046 m), ``I_z`` (1.76).
    """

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
        self.mu = {k: jnp.asarray(float(mu[k])) for k in USV_PARAM_NAMES}
        self.mass, self.x_g, self.I_z = float(mass), float(x_g), float(I_z)

    @property
    def dof(self) -> int:
        return 3

    def mass_matrix(self, mu):
        """``M`` of (ch5_USV_dyn) with erratum 1 (``M[2,1] = m x_g - N_deltadot``)."""
        m, xg = self.mass, self.x_g
        z = jnp.zeros_like(mu["X_rhodot"])
        return jnp.array([
            [m - mu["X_rhodot"], z, z],
            [z, m - mu["Y_deltadot"], m * xg - mu["Y_thetadot"]],
            [z, m * xg - mu["N_deltadot"], self.I_z - mu["N_thetadot"]],
        ])

    def damping_matrix(self, mu):
        """``Phi = -[[X_rho, 0, 0], [0, Y_delta, Y_theta], [0, N_delta, N_theta]]``."""
        z = jnp.zeros_like(mu["X_rho"])
        return -jnp.array([[mu["X_rho"], z, z], [z, mu["Y_delta"], mu["Y_theta"]],
                           [z, mu["N_delta"], mu["N_theta"]]])

    def coriolis_body(self, nu, mu):
        """``Pi(nu)`` of (ch5_USV_dyn)."""
        m, xg = self.mass, self.x_g
        rho, delta, theta = nu
        cpi = -(m - mu["Y_deltadot"]) * delta - (m * xg - mu["Y_thetadot"]) * theta
        a = (m - mu["X_rhodot"]) * rho
        z = jnp.zeros_like(rho)
        return jnp.array([[z, z, cpi], [z, z, a], [-cpi, -a, z]])

    def inertia(self, x, mu):
        P = rotation(x[2])
        return P @ self.mass_matrix(mu) @ P.T

    def coriolis(self, x, xd, mu):
        P = rotation(x[2])
        nu = P.T @ xd
        H = self.mass_matrix(mu) @ P.T @ _rotation_dot(x[2], xd[2])
        return P @ (self.coriolis_body(nu, mu) - H) @ P.T

    def d_term(self, x, xd, y, mu):
        P = rotation(x[2])
        return P @ self.damping_matrix(mu) @ P.T @ y

    def input_map(self, x):
        return rotation(x[2])

    def body_acceleration(self, nu, tau, d, mu=None):
        """``nu' = M^{-1} (-Pi(nu) nu - Phi nu + tau + d)`` (the body-frame model, for checks)."""
        mu = self.mu if mu is None else mu
        rhs = -self.coriolis_body(nu, mu) @ nu - self.damping_matrix(mu) @ nu + tau + d
        return jnp.linalg.solve(self.mass_matrix(mu), rhs)
