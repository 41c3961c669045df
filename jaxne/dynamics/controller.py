"""(EL_controller) a-e: the adaptive controller with sign-function disturbance rejection."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["adaptive_el_controller"]


def adaptive_el_controller(plant, x: Float[Array, " r"], xdot: Float[Array, " r"],
                           eta: Float[Array, " r"], theta: Float[Array, " r"],
                           theta_dot: Float[Array, " r"], mu_hat: Float[Array, " v"],
                           d_hat: Float[Array, ""], gamma, sign, adaptation_gain):
    """One agent's (EL_controller), exactly as printed:

    ``xhat' = vartheta - (x - eta)`` (e), ``e = x' - xhat'`` (d),
    ``u = Upsilon(x, x', xhat'', xhat') mu_hat - gamma e - sgn(e) d_hat`` (a),
    ``mu_hat' = -Upsilon^T e`` (b), ``d_hat' = e^T sgn(e)`` (c),
    with ``xhat'' = vartheta' - x' + vartheta`` (NOTES.md: ``xhat`` itself is never needed).

    ``Upsilon mu_hat`` includes the regressor's known part (the value at ``mu = 0``, from known
    constants such as the USV's mass; see :mod:`jaxne.plants.base`). ``adaptation_gain``
    multiplies (b); the paper's value is 1. ``sign`` is ``jnp.sign`` or a smooth surrogate.

    **Returns:** ``(u, mu_hat', d_hat', e)``.
    """
    xhat_d = theta - (x - eta)
    xhat_dd = theta_dot - xdot + theta
    e = xdot - xhat_d
    ups, known = plant.regressor(x, xdot, xhat_dd, xhat_d)
    sg = sign(e)
    u = ups @ mu_hat + known - gamma * e - sg * d_hat
    return u, -adaptation_gain * (ups.T @ e), jnp.dot(e, sg), e
