"""(AuxSys): the second-order NE-seeking auxiliary ("virtual") agent."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .contractions import WRITTEN_OUT, columns_times, rows_times

__all__ = ["ne_seeking_auxiliary", "own_block"]


def own_block(xi: Float[Array, "n m r"], own_slot) -> Float[Array, "n r"]:
    """``R_ij xi_ij = xi_ijj`` of (AuxSys) for every agent: its own member's block of its
    tracked gradient (``own_slot[a]``: agent ``a``'s place among its coalition's members).
    Selected slot by slot for small coalitions (no gather: XLA fuses the selects into the
    readers), by one gather beyond :data:`~jaxne.dynamics.contractions.WRITTEN_OUT` members."""
    m = xi.shape[1]
    if m > WRITTEN_OUT:
        return jnp.take_along_axis(xi, own_slot[:, None, None], axis=1)[:, 0]
    out = xi[:, 0]
    for j in range(1, m):
        out = jnp.where((own_slot == j)[:, None], xi[:, j], out)
    return out


def ne_seeking_auxiliary(eta: Float[Array, " r"], theta: Float[Array, " r"],
                         xi_own: Float[Array, " r"], lam: Float[Array, " p"],
                         omega: Float[Array, " q"], B: Float[Array, "q r"], b: Float[Array, " q"],
                         G: Float[Array, "p r"], alpha):
    """One agent's (AuxSys): ``eta' = vartheta``,
    ``vartheta' = -alpha vartheta - (R xi + G^T P_+(lambda) + B^T P_+(omega + B eta - b))``,
    where ``R_ij xi_ij = xi_ijj`` is the agent's own block of its tracked coalition gradient.

    **Returns:** ``(eta', vartheta')``.
    """
    push = (xi_own + columns_times(G, jax.nn.relu(lam))
            + columns_times(B, jax.nn.relu(omega + rows_times(B, eta) - b)))
    return theta, -alpha * theta - push
