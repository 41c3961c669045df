"""(EL_controller) a-e: the adaptive controller with sign-function disturbance rejection."""

from __future__ import annotations

import jax
from jaxtyping import Array, Float

from ..plants.base import ELPlant
from .contractions import columns_times, rows_times
from .kernels import once

__all__ = ["adaptive_el_controller", "written_out_regressor"]


def written_out_regressor(plant) -> bool:
    """Whether ``plant``'s class writes its regressor out (overrides
    :meth:`jaxne.plants.ELPlant.regressor`, as the USV and the two-link arm do); the controller
    then uses it instead of differentiating the expression."""
    return type(plant).regressor is not ELPlant.regressor


def adaptive_el_controller(plant, x: Float[Array, " r"], xdot: Float[Array, " r"],
                           eta: Float[Array, " r"], theta: Float[Array, " r"],
                           theta_dot: Float[Array, " r"], mu_hat: Float[Array, " v"],
                           d_hat: Float[Array, ""], gamma, sign, adaptation_gain, frame=None):
    """One agent's (EL_controller), exactly as printed:

    ``xhat' = vartheta - (x - eta)`` (e), ``e = x' - xhat'`` (d),
    ``u = Upsilon(x, x', xhat'', xhat') mu_hat - gamma e - sgn(e) d_hat`` (a),
    ``mu_hat' = -Upsilon^T e`` (b), ``d_hat' = e^T sgn(e)`` (c),
    with ``xhat'' = vartheta' - x' + vartheta`` (NOTES.md: ``xhat`` itself is never needed).

    ``Upsilon mu_hat`` includes the regressor's known part (the value at ``mu = 0``, from known
    constants such as the USV's mass; see :mod:`jaxne.plants.base`). ``adaptation_gain``
    multiplies (b); the paper's value is 1. ``sign`` is ``jnp.sign`` or a smooth surrogate.

    A plant that writes its regressor out (:func:`written_out_regressor`) gives ``Upsilon`` and
    ``known`` directly. Otherwise, because ``E yhat + C ytilde + D`` is affine in ``mu`` (Lemma
    2(3)), ``Upsilon mu_hat + known`` is that expression at ``mu_hat`` and ``Upsilon^T e`` its
    gradient in ``mu`` against ``e``: one evaluation and one reverse-mode pass, without
    materialising the ``r x v`` regressor (a test checks both forms against the autodiff
    regressor). ``frame``: what the plant's methods share of the configuration
    (:meth:`jaxne.plants.ELPlant.frame`), computed once by the closed loop.

    **Returns:** ``(u, mu_hat', d_hat', e)``.
    """
    xhat_d = theta - (x - eta)
    xhat_dd = theta_dot - xdot + theta
    e = xdot - xhat_d
    if written_out_regressor(plant):
        ups, known = once(plant.regressor(x, xdot, xhat_dd, xhat_d, frame=frame))
        model, grad = rows_times(ups, mu_hat) + known, columns_times(ups, e)
    else:
        model, pullback = jax.vjp(lambda m: plant.expression(x, xdot, xhat_dd, xhat_d, m), mu_hat)
        grad = pullback(e)[0]
    sg = sign(e)
    u = once(model - gamma * e - sg * d_hat)
    return u, -adaptation_gain * grad, columns_times(e, sg), e
