"""The loop's small matrix products (``B eta``, ``B^T P_+(.)``, ``G^T P_+(lambda)``, ``Upsilon
mu_hat``, ``Upsilon^T e``) as products and sums that XLA fuses with their neighbours.

On XLA:CPU a ``dot_general`` is a kernel of its own (a call into Eigen), and a reduction over
an axis other than the minor one is kept out of fused loops; for matrices of a few rows both
cost more than the arithmetic. :func:`rows_times` and :func:`columns_times` write the sums out
(up to :data:`WRITTEN_OUT` terms).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["WRITTEN_OUT", "columns_times", "rows_times"]

#: The most rows :func:`columns_times` writes out; beyond, one reduction.
WRITTEN_OUT = 32


def rows_times(A: Float[Array, "*batch q r"], v: Float[Array, "*batch r"]) -> Float[Array, "*batch q"]:
    """``A v`` (batched over leading axes): the sum over the ``r`` columns written out (a
    reduction is a kernel XLA will not copy into two readers; these products it fuses into
    each), one reduction over the minor axis beyond :data:`WRITTEN_OUT` columns."""
    r = A.shape[-1]
    if r > WRITTEN_OUT or r == 0:
        return (A * v[..., None, :]).sum(axis=-1)
    out = A[..., 0] * v[..., None, 0]
    for k in range(1, r):
        out = out + A[..., k] * v[..., None, k]
    return out


def columns_times(A: Float[Array, "q r"], e: Float[Array, " q"]) -> Float[Array, " r"]:
    """``A^T e`` for one agent (``e^T A`` for a vector ``A``: the dot product), the sum over the
    ``q`` rows written out; zeros for ``q = 0``."""
    q = A.shape[0]
    if q == 0:
        return jnp.zeros(A.shape[1:], dtype=A.dtype)
    if q > WRITTEN_OUT:
        return jnp.tensordot(e, A, axes=(0, 0))
    out = A[0] * e[0]
    for k in range(1, q):
        out = out + A[k] * e[k]
    return out
