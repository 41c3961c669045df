"""Pluggable disturbances ``d(t) -> (n, r)`` (physical frame: the USV's body frame).

The paper's disturbance is bounded with an unknown bound and may be discontinuous; the
adaptive sign term of (EL_controller) rejects any of these.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .trig import sin

__all__ = ["NoDisturbance", "Sinusoids", "SquareWaves"]


class Sinusoids(eqx.Module):
    """``d_a,k(t) = sum_m A[a,k,m] sin(w[a,k,m] t + phi[a,k,m])``; arrays ``(n, r, M)``."""

    amplitude: Float[Array, "n r M"]
    frequency: Float[Array, "n r M"]
    phase: Float[Array, "n r M"]

    def __call__(self, t) -> Float[Array, "n r"]:
        return jnp.sum(self.amplitude * sin(self.frequency * t + self.phase), axis=-1)

    def bound(self) -> Float[Array, "n r"]:
        """A bound on ``|d|`` per channel (the sum of amplitudes)."""
        return jnp.sum(jnp.abs(self.amplitude), axis=-1)

    @classmethod
    def paper(cls, n: int) -> Sinusoids:
        """Section VI's disturbance of ``n`` USVs (three channels: surge, sway, yaw):
        ``d_ij = col(2 sin(0.5 t), 3 sin(0.3 t), 0.1 sin(0.1 t))`` for every agent.
        (``jaxne.disturbances.paper_disturbance(n)``, the earlier spelling, still works.)"""
        amp = np.tile(np.array([2.0, 3.0, 0.1])[:, None], (n, 1, 1))
        freq = np.tile(np.array([0.5, 0.3, 0.1])[:, None], (n, 1, 1))
        return cls(*jax.device_put((amp, freq, np.zeros((n, 3, 1)))))


class SquareWaves(eqx.Module):
    """``d_a,k(t) = A sgn(sin(w t + phi))``: discontinuous, bounded by ``|A|``; arrays ``(n, r)``."""

    amplitude: Float[Array, "n r"]
    frequency: Float[Array, "n r"]
    phase: Float[Array, "n r"]

    def __call__(self, t) -> Float[Array, "n r"]:
        return self.amplitude * jnp.sign(sin(self.frequency * t + self.phase))


class NoDisturbance(eqx.Module):
    """``d = 0``."""

    n: int = eqx.field(static=True)
    r: int = eqx.field(static=True)

    def __call__(self, t) -> Float[Array, "n r"]:
        return jnp.zeros((self.n, self.r))


def paper_disturbance(n: int) -> Sinusoids:
    """:meth:`Sinusoids.paper` (the first release's name)."""
    return Sinusoids.paper(n)


def random_sinusoids(key, n: int, r: int, *, amplitude: float = 3.0, max_frequency: float = 1.0,
                     components: int = 2) -> Sinusoids:
    """Random amplitudes (total per channel at most ``amplitude``), frequencies and phases."""
    k1, k2, k3 = jax.random.split(key, 3)
    shape = (n, r, components)
    amp = jax.random.dirichlet(k1, jnp.ones(components), (n, r)) * jax.random.uniform(
        k1, (n, r, 1), maxval=amplitude)
    return Sinusoids(amp, jax.random.uniform(k2, shape, maxval=max_frequency),
                     jax.random.uniform(k3, shape, maxval=2 * jnp.pi))
