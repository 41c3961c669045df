"""(AuxSys): the second-order NE-seeking auxiliary ("virtual") agent."""

from __future__ import annotations

import jax
from jaxtyping import Array, Float

__all__ = ["ne_seeking_auxiliary"]


def ne_seeking_auxiliary(eta: Float[Array, " r"], theta: Float[Array, " r"],
                         xi_own: Float[Array, " r"], lam: Float[Array, " p"],
                         omega: Float[Array, " q"], B: Float[Array, "q r"], b: Float[Array, " q"],
                         G: Float[Array, "p r"], alpha):
    """One agent's (AuxSys): ``eta' = vartheta``,
    ``vartheta' = -alpha vartheta - (R xi + G^T P_+(lambda) + B^T P_+(omega + B eta - b))``,
    where ``R_ij xi_ij = xi_ijj`` is the agent's own block of its tracked coalition gradient.

    **Returns:** ``(eta', vartheta')``.
    """
    push = xi_own + G.T @ jax.nn.relu(lam) + B.T @ jax.nn.relu(omega + B @ eta - b)
    return theta, -alpha * theta - push
