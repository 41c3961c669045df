"""The closed loop's state and gains as pytrees with named fields."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..errors import fail

__all__ = ["GAIN_NAMES", "Gains", "LoopState"]

#: The gains in the order of :class:`Gains`'s fields.
GAIN_NAMES = ("alpha", "beta", "gamma", "kappa")


def _as_gain(v):
    """A gain as a float64 array; non-numeric input is kept for __check_init__ to report."""
    if isinstance(v, jax.core.Tracer):
        return v
    if isinstance(v, (str, bytes, bool)) or v is None:
        return v
    try:
        return jnp.asarray(v, float)
    except (TypeError, ValueError):
        return v


class Gains(eqx.Module):
    """The algorithm's four gains, a differentiable pytree (paper: gamma=3, alpha=3, beta=13, kappa=19).

    - ``alpha``: auxiliary damping (AuxSys);
    - ``beta``: gradient tracking (TrackGrad);
    - ``gamma``: the EL controller's feedback gain (EL_controller), Theorem 1 needs > 1/4;
    - ``kappa``: action estimation (EstAct).
    """

    alpha: Float[Array, "*batch"]
    beta: Float[Array, "*batch"]
    gamma: Float[Array, "*batch"]
    kappa: Float[Array, "*batch"]

    def __init__(self, alpha=3.0, beta=13.0, gamma=3.0, kappa=19.0):
        self.alpha, self.beta = _as_gain(alpha), _as_gain(beta)
        self.gamma, self.kappa = _as_gain(gamma), _as_gain(kappa)

    def __check_init__(self):
        """Every concrete gain (a scalar, or an array of them to vmap over) finite and > 0;
        traced values (inside ``jit``, ``vmap``, ``grad``) are skipped."""
        for k in GAIN_NAMES:
            v = getattr(self, k)
            if isinstance(v, jax.core.Tracer):
                continue  # traced values (inside jit, vmap or grad) are not checked
            arr = np.asarray(v)
            if arr.dtype == object or not np.issubdtype(arr.dtype, np.number) or not (
                    np.all(np.isfinite(arr)) and np.all(arr > 0)):
                shown = arr.tolist() if arr.dtype != object else v
                fail(f"gains.{k}", f"must be a finite positive number, got {shown!r}",
                     f"pass {k} > 0 (the paper uses alpha=3, beta=13, gamma=3, kappa=19)")

    def to_dict(self) -> dict:
        """``{"alpha": ..., "beta": ..., "gamma": ..., "kappa": ...}`` as floats."""
        return {k: float(getattr(self, k)) for k in GAIN_NAMES}


class LoopState(eqx.Module):
    """Every agent's state, agent axis first (the paper's symbols in brackets).

    - ``x``, ``xdot``: plant configuration and velocity ``(n, r)``;
    - ``mu_hat``: parameter estimate ``(n, v)``; ``d_hat``: disturbance-bound estimate ``(n,)``;
    - ``eta``, ``theta``: the auxiliary NE-seeking system [eta, vartheta] ``(n, r)``;
    - ``omega``: local multipliers ``(n, q)``; ``lam``, ``rho``: coupling multiplier and its
      integral [lambda, rho] ``(n, p)``;
    - ``xi``, ``zeta``: gradient tracker ``(n, m_max, r)``; ``xi[a, j]`` is agent ``a``'s
      estimate of its coalition's gradient with respect to the coalition's ``j``-th member;
    - ``s``: action estimates ``(n, n, r)``; ``s[p, l]`` is agent ``p``'s estimate of
      ``eta_l``; the diagonal is unused (``s_{p,p} = eta_p``, see :meth:`estimates`).
    """

    x: Float[Array, "n r"]
    xdot: Float[Array, "n r"]
    mu_hat: Float[Array, "n v"]
    d_hat: Float[Array, " n"]
    eta: Float[Array, "n r"]
    theta: Float[Array, "n r"]
    omega: Float[Array, "n q"]
    lam: Float[Array, "n p"]
    rho: Float[Array, "n p"]
    xi: Float[Array, "n m r"]
    zeta: Float[Array, "n m r"]
    s: Float[Array, "n n r"]

    def estimates(self) -> Float[Array, "... n n r"]:
        """``s`` with its diagonal set to ``eta`` (``chi_p`` of (TrackGrad) is row ``p``)."""
        n = self.eta.shape[-2]
        eye = jnp.eye(n, dtype=bool)[..., None]
        return jnp.where(eye, self.eta[..., None, :, :], self.s)
