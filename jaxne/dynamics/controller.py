"""(EL_controller) a-e: the adaptive controller with sign-function disturbance rejection."""

from __future__ import annotations

import jax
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

    Because ``E yhat + C ytilde + D`` is affine in ``mu`` (Lemma 2(3)), ``Upsilon mu_hat +
    known`` is that expression at ``mu_hat`` and ``Upsilon^T e`` its gradient in ``mu`` against
    ``e``: one evaluation and one reverse-mode pass, without materialising the ``r x v``
    regressor (``plant.regressor`` gives it explicitly; a test checks the two agree).

    **Returns:** ``(u, mu_hat', d_hat', e)``.
    """
    xhat_d = theta - (x - eta)
    xhat_dd = theta_dot - xdot + theta
    e = xdot - xhat_d
    model, pullback = jax.vjp(lambda m: plant.expression(x, xdot, xhat_dd, xhat_d, m), mu_hat)
    sg = sign(e)
    u = model - gamma * e - sg * d_hat
    return u, -adaptation_gain * pullback(e)[0], jnp.dot(e, sg), e
