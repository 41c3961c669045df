"""A planar two-link arm with gravity: the EL interface on a plant with a configuration term.

``E(q) = [[p1 + 2 p3 cos q2, p2 + p3 cos q2], [p2 + p3 cos q2, p2]]``,
``C(q, qd) = p3 sin q2 [[-qd2, -(qd1 + qd2)], [qd1, 0]]``,
``D(q) = [p4 cos q1 + p5 cos(q1 + q2), p5 cos(q1 + q2)]`` (gravity), with
``p1 = m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2``, ``p2 = m2 lc2^2 + I2``, ``p3 = m2 l1 lc2``,
``p4 = (m1 lc1 + m2 l1) g``, ``p5 = m2 lc2 g``; all five are the unknown ``mu``.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from ..trig import cos, sin
from .base import ELPlant

__all__ = ["TwoLinkArm", "arm_parameters"]


def arm_parameters(m1=1.0, m2=0.8, l1=0.5, lc1=0.25, lc2=0.2, I1=0.02, I2=0.015, g=9.81) -> dict:
    """The five lumped parameters ``p1..p5`` from link masses, lengths and inertias."""
    return dict(p1=m1 * lc1**2 + m2 * (l1**2 + lc2**2) + I1 + I2, p2=m2 * lc2**2 + I2,
                p3=m2 * l1 * lc2, p4=(m1 * lc1 + m2 * l1) * g, p5=m2 * lc2 * g)


class TwoLinkArm(ELPlant):
    """Planar two-link arm, ``x = (q1, q2)`` joint angles; gravity acts along ``-y``."""

    # What the numbers mean, for result files (ELPlant's class attributes; nothing computed
    # reads them): joint angles, joint torques, and the lumped parameters' SI units.
    coordinates: ClassVar[tuple[str, ...]] = ("q1", "q2")
    units: ClassVar[tuple[str, ...]] = ("rad", "rad")
    force_units: ClassVar[tuple[str, ...]] = ("N m", "N m")
    parameter_units: ClassVar[dict] = {"p1": "kg m2", "p2": "kg m2", "p3": "kg m2",
                                       "p4": "kg m2 s-2", "p5": "kg m2 s-2"}

    def __init__(self, mu: dict | None = None):
        mu = arm_parameters() if mu is None else mu
        self.mu = {k: jnp.asarray(float(mu[k])) for k in ("p1", "p2", "p3", "p4", "p5")}

    @property
    def dof(self) -> int:
        """``r = 2`` joint angles."""
        return 2

    def parameters_valid(self, mu: dict):
        """Positive ``p_k`` and ``E(q)`` positive definite at every ``q``:
        ``det E = p1 p2 - p2^2 - p3^2 cos^2 q2 > 0`` for all ``q2`` iff ``p1 p2 - p2^2 - p3^2 > 0``
        (true for every physical arm; independent perturbations of the ``p_k`` can break it)."""
        pos = jnp.all(jnp.stack([mu[k] > 0 for k in ("p1", "p2", "p3", "p4", "p5")]), axis=0)
        return pos & (mu["p1"] * mu["p2"] - mu["p2"] ** 2 - mu["p3"] ** 2 > 0)

    def inertia(self, x, mu):
        """``E(q)`` of the module docstring, ``(2, 2)``."""
        c2 = cos(x[1])
        off = mu["p2"] + mu["p3"] * c2
        return jnp.array([[mu["p1"] + 2 * mu["p3"] * c2, off], [off, mu["p2"]]])

    def coriolis(self, x, xd, mu):
        """``C(q, q')`` (Christoffel form, so ``E' - 2C`` is skew)."""
        h = mu["p3"] * sin(x[1])
        return h * jnp.array([[-xd[1], -(xd[0] + xd[1])], [xd[0], 0.0 * xd[0]]])

    def d_term(self, x, xd, y, mu):
        """Gravity ``D(q)`` (independent of ``y``)."""
        c12 = cos(x[0] + x[1])
        return jnp.array([mu["p4"] * cos(x[0]) + mu["p5"] * c12, mu["p5"] * c12])

    def regressor(self, x, xd, yhat, ytilde, frame=None):
        """``(Upsilon, known)`` of Lemma 2(3) written out (what the closed loop uses): every
        parameter is unknown, so ``known = 0``; columns ``p1 .. p5`` of ``E yhat + C ytilde +
        D``. Equal to :meth:`jaxne.plants.ELPlant.regressor`'s autodiff one (a test checks it)."""
        c1, c2, s2, c12 = cos(x[0]), cos(x[1]), sin(x[1]), cos(x[0] + x[1])
        z = jnp.zeros_like(c2)
        p3 = (2 * c2 * yhat[0] + c2 * yhat[1] - s2 * (xd[1] * ytilde[0] + (xd[0] + xd[1]) * ytilde[1]),
              c2 * yhat[0] + s2 * xd[0] * ytilde[0])
        ups = jnp.stack([jnp.stack([yhat[0], yhat[1], p3[0], c1, c12]),
                         jnp.stack([z, yhat[0] + yhat[1], p3[1], z, c12])])
        return ups, jnp.zeros(2, dtype=ups.dtype)
