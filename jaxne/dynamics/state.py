"""The closed loop's state and gains as pytrees with named fields."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..errors import fail
from .realism import Held

__all__ = ["GAIN_NAMES", "PAPER_GAIN_NAMES", "LOOP_FACTOR_NAMES", "Gains", "FactoredGains", "LoopState"]

#: The gains in the order of :class:`Gains`'s fields: the paper's four, then ``sigma``.
GAIN_NAMES = ("alpha", "beta", "gamma", "kappa", "sigma")
#: The paper's four gains (``sigma`` is jaxne's extension; 1 is the paper).
PAPER_GAIN_NAMES = GAIN_NAMES[:4]
#: The loop options :class:`FactoredGains` scales by traced factors (for sensitivities).
LOOP_FACTOR_NAMES = ("cost_scale", "epsilon", "adaptation_gain")


def _as_gain(v) -> Any:  # an array, or the bad input itself (rejected by __check_init__)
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
    """The algorithm's gains, a differentiable pytree (paper: gamma=3, alpha=3, beta=13, kappa=19).

    - ``alpha``: auxiliary damping (AuxSys);
    - ``beta``: gradient tracking (TrackGrad);
    - ``gamma``: the EL controller's feedback gain (EL_controller), Theorem 1 needs > 1/4;
    - ``kappa``: action estimation (EstAct);
    - ``sigma``: **jaxne's extension, not in the paper**: the consensus gain on the coalition
      Laplacian terms of the coupling multipliers (LagMulti),
      ``lambda' = ... - sigma (L rho + L P_+(lambda))``, ``rho' = sigma L P_+(lambda)``.
      ``sigma = 1`` (the default) is the paper's loop bit for bit. On sparse coalition graphs
      this consensus is what sets the pace (README, "Tuning the gains"); Theorem 1's proof
      covers only ``sigma = 1`` (:mod:`jaxne.equilibrium`).

    Gains given as arrays (one entry per batch member, to ``vmap`` over) get a ``sigma`` of the
    same shape when it is not given.
    """

    alpha: Float[Array, "*batch"]
    beta: Float[Array, "*batch"]
    gamma: Float[Array, "*batch"]
    kappa: Float[Array, "*batch"]
    sigma: Float[Array, "*batch"]

    def __init__(self, alpha=3.0, beta=13.0, gamma=3.0, kappa=19.0, sigma=None):
        self.alpha, self.beta = _as_gain(alpha), _as_gain(beta)
        self.gamma, self.kappa = _as_gain(gamma), _as_gain(kappa)
        if sigma is None:
            shapes = [jnp.shape(v) for v in (self.alpha, self.beta, self.gamma, self.kappa)
                      if hasattr(v, "shape")]
            try:
                shape = jnp.broadcast_shapes(*shapes) if shapes else ()
            except ValueError:
                shape = ()
            sigma = jnp.ones(shape) if shape else 1.0
        self.sigma = _as_gain(sigma)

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
                     f"pass {k} > 0 (the paper uses alpha=3, beta=13, gamma=3, kappa=19; sigma=1)")

    def loop_factor(self, name: str):
        """The traced factor on loop option ``name`` (:class:`FactoredGains`), or ``None``."""
        return None

    def to_dict(self) -> dict:
        """``{"alpha": ..., "beta": ..., "gamma": ..., "kappa": ..., "sigma": ...}`` as floats."""
        return {k: float(getattr(self, k)) for k in GAIN_NAMES}


class FactoredGains(Gains):
    """:class:`Gains` plus traced multiplicative factors on three :class:`LoopOptions` fields.

    ``cost_scale``, ``epsilon`` and ``adaptation_gain`` are static options of a compiled loop
    (each value compiles its own program); this pytree carries a factor for each, so that a
    derivative with respect to them (:func:`jaxne.tune.sensitivity`) or a sweep over them
    runs one program: the loop uses ``options.cost_scale * factors["cost_scale"]`` and so on.
    Factors of 1 give the plain loop (each product by 1.0 is exact).
    """

    factors: dict

    def __init__(self, gains: Gains | None = None, **factors):
        g = Gains() if gains is None else gains
        for k in GAIN_NAMES:
            setattr(self, k, getattr(g, k))
        unknown = set(factors) - set(LOOP_FACTOR_NAMES)
        if unknown:
            fail("factors", f"unknown loop factors {sorted(unknown)}", f"use {LOOP_FACTOR_NAMES}")
        self.factors = {k: _as_gain(factors.get(k, 1.0)) for k in LOOP_FACTOR_NAMES}

    def loop_factor(self, name: str):
        return self.factors[name]

    def to_dict(self) -> dict:
        """The gains, then each factor as ``"<option>_factor"``."""
        return super().to_dict() | {f"{k}_factor": float(v) for k, v in self.factors.items()}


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
      ``eta_l``; the diagonal is unused (``s_{p,p} = eta_p``, see :meth:`estimates`);
    - ``held``: what sampled effects hold between sample instants
      (:class:`jaxne.dynamics.realism.Held`), ``None`` for the ideal loop.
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
    held: Held | None = None

    def estimates(self) -> Float[Array, "... n n r"]:
        """``s`` with its diagonal set to ``eta`` (``chi_p`` of (TrackGrad) is row ``p``)."""
        n = self.eta.shape[-2]
        eye = np.eye(n, dtype=bool)[..., None]  # a constant: no program of its own outside jit
        return jnp.where(eye, self.eta[..., None, :, :], self.s)
