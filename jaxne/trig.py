"""Vectorised float64 sine and cosine for the vector field's hot paths.

XLA:CPU evaluates float64 ``sin`` and ``cos`` one element at a time through a libm-style
routine: measured here (``python -m benchmarks.trig``) about 9 ns per element against about
1 ns for this module's version, which XLA vectorises like any other polynomial. A Monte Carlo
batch of the 12-USV swarm evaluates them at 132 angles per sample and evaluation (the random
disturbances' ``sin(w t + phi)`` and the ships' headings; ``tests/test_trig.py`` counts them),
so in float64 they were nearly half of the batch's time (``python -m benchmarks``: 16.6
against 8.5 ms per sample).

The method is textbook: Cody-Waite reduction ``r = x - k pi/2`` with ``pi/2`` split into three
parts (``k pi/2`` is exact in the first two for ``|x| < 2e8``), then the Taylor polynomials of
``sin`` and ``cos`` on ``|r| <= pi/4`` to degree 17 and 16 (truncation below 3e-18), and the
quadrant ``k mod 4``. Against numpy the difference is at most ``2^-52`` (measured 1.1e-16) for
``|x| < 2e8`` (tests/test_trig.py; up to 1e15 where XLA contracts the reduction into fused
multiply-adds, as on x86-64). Beyond that, the reduction loses about ``|x| 1e-16`` absolute,
the size of ``x``'s own rounding, so the digits lost carry no information anyway. From
``|x| = 2^50`` (1.1e15) on, where ``x``'s rounding step is a quarter radian and ``sin x`` says
nothing, the result is NaN (``jnp.sin`` would return a number; a simulation whose angles reach
1e15 has failed long before). NaN and inf give NaN, as ``jnp.sin`` does. Other dtypes use
``jnp.sin`` and ``jnp.cos``.

Derivatives are exact (``d sin = cos dx``, ``d cos = -sin dx``, a ``custom_jvp``), in forward
and reverse mode.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["sin", "cos"]

_HALF_PI = Fraction("1.5707963267948966192313216916397514420985846996875529104874722961")


def _leading(value: Fraction, bits: int) -> Fraction:
    """``value`` truncated to its leading ``bits`` significant bits (exactly representable)."""
    _, e = math.frexp(float(value))
    scale = Fraction(2) ** (bits - e)
    return Fraction(math.floor(value * scale)) / scale


# pi/2 = _P1 + _P2 + _P3 with _P1, _P2 of 26 bits: k * _P1 and k * _P2 are exact for |k| < 2^27.
_P1_F = _leading(_HALF_PI, 26)
_P2_F = _leading(_HALF_PI - _P1_F, 26)
_P1, _P2, _P3 = float(_P1_F), float(_P2_F), float(_HALF_PI - _P1_F - _P2_F)
_LIMIT = 2.0**50  # ulp(x) = 0.25 there: sin x carries no information; NaN beyond
_SIN = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(1, 9))  # x^3 .. x^17
_COS = tuple((-1) ** k / math.factorial(2 * k) for k in range(1, 9))  # x^2 .. x^16


def _horner(coeffs, z):
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = acc * z + c
    return acc


@jax.jit  # traced once per shape: a rollout calls it hundreds of times while tracing
def _sincos_f64(x):
    k = jnp.round(x * (2.0 / math.pi))
    r = ((x - k * _P1) - k * _P2) - k * _P3
    z = r * r
    s = r + r * z * _horner(_SIN, z)
    c = 1.0 + z * _horner(_COS, z)
    q = k.astype(jnp.int64) & 3  # NaN and inf: any quadrant, s and c are NaN already
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    big = jnp.abs(x) >= _LIMIT  # also NaN in, NaN out (inf: r is NaN already)
    return jnp.where(big, jnp.nan, sin), jnp.where(big, jnp.nan, cos)


@jax.custom_jvp
def sincos(x: Float[Array, "*shape"]) -> tuple[Float[Array, "*shape"], Float[Array, "*shape"]]:
    """``(sin x, cos x)`` with one shared range reduction (see the module docstring)."""
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jnp.sin(x), jnp.cos(x)
    return _sincos_f64(x)


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


def sin(x: Float[Array, "*shape"]) -> Float[Array, "*shape"]:
    """``sin x`` (see :func:`sincos`)."""
    return sincos(x)[0]


def cos(x: Float[Array, "*shape"]) -> Float[Array, "*shape"]:
    """``cos x`` (see :func:`sincos`)."""
    return sincos(x)[1]
