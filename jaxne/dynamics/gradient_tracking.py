"""(TrackGrad): dynamic average consensus of each coalition's gradient."""

from __future__ import annotations

from jaxtyping import Array, Float

__all__ = ["track_coalition_gradient"]


def track_coalition_gradient(xi: Float[Array, "n m r"], zeta: Float[Array, "n m r"],
                             grad_inputs: Float[Array, "n m r"], coalition_graph, beta,
                             received=None):
    """(TrackGrad): ``xi' = -beta (xi + L xi + L zeta - dJ_ij(chi_ij)/dx_ik)``,
    ``zeta' = beta L xi``, for every agent ``ij`` and coalition member ``k`` at once.

    ``grad_inputs[a, k]`` is ``dJ_a(chi_a)/dx_k`` for the ``k``-th member of ``a``'s coalition
    (zero on padding). ``sum_j zeta_ijk`` is invariant, so the coalition mean of ``xi``
    tracks the mean of the inputs: the coalition gradient. ``received``: ``(xi, zeta)`` of the
    senders as the receivers hold them, one row per arrow (:class:`jaxne.Communication`; the
    invariant then holds only approximately).

    **Returns:** ``(xi', zeta')``.
    """
    xi_in, zeta_in = (None, None) if received is None else received
    L_xi = coalition_graph.laplacian_apply(xi, xi_in)
    L_zeta = coalition_graph.laplacian_apply(zeta, zeta_in)
    return -beta * (xi + L_xi + L_zeta - grad_inputs), beta * L_xi
