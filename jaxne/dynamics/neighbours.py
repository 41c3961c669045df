"""The Laplacian terms of (LagMulti), (TrackGrad) and (EstAct) as neighbour lists, or dense.

Every consensus term of the paper's loop is ``(L (x) I) v``: row ``q`` is
``sum_p a_qp (v_q - v_p)`` over the arrows ``p -> q`` of a graph (:class:`jaxne.Graph`'s
convention). :class:`NeighbourSums` computes it in the form that suits the graph, chosen once
when the loop is built (:func:`choose_form`):

- ``"lists"``: each receiver's in-arrows padded to the largest in-degree ``K``: one gather of
  every slot's sender, and the sum written out over the ``K`` slots, ``sum_k w_qk (v_q -
  v_{p_qk})`` (a padded slot has weight 0 and points at ``q`` itself, so ``v_q - v_q`` adds an
  exact 0). XLA:CPU runs the gather as one kernel (a gather is never fused into two readers)
  and fuses the products and the sum into the loops that read the term: no scatter (a
  segment sum is one, run as a loop of its own), no dense product.
- ``"dense"``: ``L`` as an ``(n, n)`` array and one contraction, for graphs with so many arrows
  per node that the lists are as long as the rows (``K > n / 2``).

Beyond the ideal loop (:class:`jaxne.Communication`), ``received`` holds per arrow (in the
graph's arrow order) the sender's value as its receiver holds it; both forms read it through
the same slots (the dense form then falls back to the lists: what arrives differs per arrow).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

__all__ = ["NeighbourSums", "choose_form"]


def choose_form(in_degree_max: int, n: int) -> str:
    """``"dense"`` when the padded lists would be longer than half a row (``K > n / 2``), else
    ``"lists"``. Measured on this machine's class (2 cores, XLA:CPU, float64; a ring plus
    chords, ``v`` of ``n x 3 n`` entries as (EstAct)'s): the lists are faster up to ``K`` of
    about ``n / 2``; beyond, the dense contraction's regular loop wins."""
    return "dense" if 2 * in_degree_max > n else "lists"


class NeighbourSums(eqx.Module):
    """``(L (x) I) v`` of one graph (module docstring), built by :meth:`of`.

    **Fields:** ``index`` ``(n, K)`` senders per receiver (padding: the receiver), ``weight``
    ``(n, K)`` (padding: 0), ``arrow`` ``(n, K)`` the arrow of each slot in the graph's order
    (padding: ``E + q``, which reads the receiver's own value), ``dense`` the ``(n, n)``
    Laplacian or ``None`` (the lists form); ``unit``: every arrow's weight is 1, so the lists
    form multiplies by no weight (a padded slot's ``v_q - v_q`` is an exact 0 without one).
    """

    index: Int[Array, "n K"]
    weight: Float[Array, "n K"]
    arrow: Int[Array, "n K"]
    dense: Float[Array, "n n"] | None
    n: int = eqx.field(static=True)
    arrows: int = eqx.field(static=True)
    unit: bool = eqx.field(static=True, default=False)

    @classmethod
    def of(cls, graph, form: str | None = None) -> NeighbourSums:
        """The neighbour lists of ``graph`` (a :class:`jaxne.Graph`), in ``form`` (default:
        :func:`choose_form`)."""
        n = graph.n
        send, recv = np.asarray(graph.senders), np.asarray(graph.receivers)
        w = np.asarray(graph.weights, dtype=float)
        E = len(send)
        slots = [np.flatnonzero(recv == q) for q in range(n)]
        K = max([len(s) for s in slots] + [1])
        index = np.tile(np.arange(n)[:, None], (1, K))
        arrow = E + index
        weight = np.zeros((n, K))
        for q, s in enumerate(slots):
            s = s[np.argsort(send[s], kind="stable")]  # senders in increasing order
            index[q, :len(s)], arrow[q, :len(s)], weight[q, :len(s)] = send[s], s, w[s]
        form = choose_form(K, n) if form is None else form
        dense = None
        if form == "dense":
            dense = np.zeros((n, n))
            np.add.at(dense, (recv, send), -w)
            dense[np.arange(n), np.arange(n)] += np.bincount(recv, weights=w, minlength=n)
        as_int = lambda a: jnp.asarray(a, dtype=jnp.uint32)  # unsigned: no wrap of negatives
        return cls(as_int(index), jnp.asarray(weight), as_int(arrow),
                   None if dense is None else jnp.asarray(dense), int(n), int(E),
                   bool(np.all(w == 1.0)))

    @property
    def slots(self) -> int:
        """``K``, the padded number of in-arrows per receiver."""
        return int(self.index.shape[1])

    def laplacian_apply(self, v: Float[Array, "n ..."],
                        received: Float[Array, "E ..."] | None = None) -> Float[Array, "n ..."]:
        """``(L (x) I) v``, the same as :meth:`jaxne.Graph.laplacian_apply` up to the order of
        the sums; ``received`` (one row per arrow, the graph's order): the senders' values as
        their receivers hold them."""
        if self.dense is not None and received is None:
            flat = v.reshape(self.n, -1)
            return jnp.einsum("qp,pf->qf", self.dense, flat).reshape(v.shape)
        feature = (1,) * (v.ndim - 1)
        if received is None:
            sent = v[self.index]  # (n, K, ...): one gather of every slot
        else:
            sent = jnp.concatenate([received, v], axis=0)[self.arrow]
        out = None
        for k in range(self.slots):  # the sum written out: fused into the readers' loops
            term = v - sent[:, k]
            if not self.unit:
                term = self.weight[:, k].reshape((-1,) + feature) * term
            out = term if out is None else out + term
        assert out is not None  # slots >= 1: NeighbourSums.of pads every receiver to K >= 1
        return out
