"""(EstAct): leader-following estimation of every agent's auxiliary action over the digraph."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["estimate_actions"]


def estimate_actions(estimates: Float[Array, "n n r"], global_graph, kappa,
                     received=None) -> Float[Array, "n n r"]:
    """(EstAct): ``s_{p,-p}' = -kappa sum_l abar_pl (s_{p,-p} - s_{l,-p})`` with ``s_{l,l} = eta_l``.

    ``estimates`` is ``s`` with its diagonal already set to ``eta``; the returned derivative has
    a zero diagonal (agent ``p``'s own entry is ``eta_p``, driven by (AuxSys)). One segment sum
    over the digraph's arrows: an arrow ``l -> p`` makes ``p`` listen to ``l``. ``received``
    ``(E, n, r)``: the rows ``s_l`` as the receivers hold them (:class:`jaxne.Communication`).
    """
    ds = -kappa * global_graph.laplacian_apply(estimates, received)
    n = estimates.shape[0]
    return jnp.where(jnp.eye(n, dtype=bool)[..., None], 0.0, ds)
