"""(LagMulti): local multipliers by primal-dual flow, coupling multipliers with consensus."""

from __future__ import annotations

import jax
from jaxtyping import Array, Float

from .contractions import rows_times

__all__ = ["local_multiplier_flow", "coupling_multiplier_consensus"]


def local_multiplier_flow(eta: Float[Array, "n r"], theta: Float[Array, "n r"],
                          omega: Float[Array, "n q"], B: Float[Array, "n q r"],
                          b: Float[Array, "n q"]) -> Float[Array, "n q"]:
    """(LagMulti) first line: ``omega' = B vartheta - omega + P_+(omega + B eta - b)``."""
    Beta = rows_times(B, eta)
    Btheta = rows_times(B, theta)
    return Btheta - omega + jax.nn.relu(omega + Beta - b)


def coupling_multiplier_consensus(eta: Float[Array, "n r"], lam: Float[Array, "n p"],
                                  rho: Float[Array, "n p"], G: Float[Array, "n p r"],
                                  g: Float[Array, "n p"], coalition_graph, sigma: float | Array = 1.0,
                                  received=None):
    """(LagMulti) second and third lines, over each coalition's graph ``G_i``:

    ``lambda' = -lambda + P_+(lambda) + G eta - g - sigma L rho - sigma L P_+(lambda)``,
    ``rho' = sigma L P_+(lambda)``, with ``L`` the coalition Laplacian applied by segment sums
    (``coalition_graph`` is the disjoint union of the ``G_i``). ``sum_j rho_ij`` is invariant.

    ``sigma`` is jaxne's consensus gain (:class:`jaxne.Gains`, not in the paper): 1 is the
    printed law, bit for bit (each product by 1.0 is exact and the sums keep their order).
    ``received``: ``(P_+(lambda), rho)`` of the senders as the receivers hold them, one row per
    arrow (:class:`jaxne.Communication`).

    **Returns:** ``(lambda', rho')``.
    """
    pl_in, rho_in = (None, None) if received is None else received
    pl = jax.nn.relu(lam)
    L_pl = coalition_graph.laplacian_apply(pl, pl_in)
    Geta = rows_times(G, eta)
    L_pl = sigma * L_pl
    L_rho = coalition_graph.laplacian_apply(rho, rho_in)
    return -lam + pl + Geta - g - sigma * L_rho - L_pl, L_pl
