"""Communication graphs as edge arrays, for segment-sum consensus.

**Arrow convention.** An edge ``(p, q)`` means *information flows from p to q*: agent ``q``
receives ``p``'s state and uses it in its consensus term. In the paper's notation
(Section II-A, (LagMulti), (TrackGrad), (EstAct)) that is ``a_qp = 1``: the consensus term of
agent ``q`` is ``sum_p a_qp (s_q - s_p)``, and the Laplacian's row ``q`` carries ``q``'s
in-degree. An undirected edge ``{p, q}`` is stored as both arrows. For the paper's digraph
of Fig. 2(c), whose convention the paper does not state (NOTES.md, erratum 4), the shipped
scenario reads an arrow ``p -> q`` as "q listens to p", the same as here.

The vector field never builds a dense ``n x n`` matrix: :meth:`Graph.laplacian_apply`
computes ``(L (x) I) v`` with one gather and one ``segment_sum`` over the edge list. The dense
:meth:`Graph.laplacian` is for analysis (Theorem 1's constants, tests).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .errors import GraphError, fail

__all__ = ["Graph", "validate_graphs"]


def _index(v, e, name) -> int:
    """A node index: an integer, or a float with an integer value (from a float array)."""
    ok = isinstance(v, (int, np.integer, float, np.floating)) and not isinstance(v, (bool, np.bool_))
    if ok and isinstance(v, (float, np.floating)):
        ok = bool(np.isfinite(v)) and float(v).is_integer()
    if not ok:
        fail(name, f"edge {e!r} has the index {v!r}, which is not an integer node number",
             "write each edge as a pair of integers (p, q) between 0 and n - 1", GraphError)
    return int(v)


def _edge_array(edges, name) -> np.ndarray:
    """``(E, 2)`` int64 array of the pairs in ``edges``, every index checked by :func:`_index`."""
    if isinstance(edges, (str, bytes)) or not isinstance(edges, Iterable):
        fail(name, f"expected a list of pairs (p, q), got {edges!r}", "write edges as [(p, q), ...]",
             GraphError)
    out = []
    for e in edges:
        if isinstance(e, (str, bytes)) or not isinstance(e, Iterable):
            fail(name, f"each edge must be a pair (p, q), got {e!r}", "write edges as [p, q]",
                 GraphError)
        e = tuple(np.asarray(e).tolist() if hasattr(e, "shape") else e)  # numpy or JAX rows
        if len(e) != 2:
            fail(name, f"each edge must be a pair (p, q), got {e!r}", "write edges as [p, q]",
                 GraphError)
        out.append([_index(v, e, name) for v in e])
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def _weight_array(weights, count) -> np.ndarray:
    try:
        w = np.asarray(list(weights), dtype=float)
    except (TypeError, ValueError):
        fail("weights", f"expected one number per edge ({count} edges), got {weights!r}",
             "pass one positive weight per edge", GraphError)
    return w


class Graph(eqx.Module):
    """A weighted graph on nodes ``0..n-1`` stored as arrays of arrows ``senders -> receivers``.

    Build one with :meth:`Graph.from_edges`. Undirected graphs store each edge in both
    directions and remember ``directed=False``.

    **Fields:**

    - ``n``: number of nodes (static).
    - ``senders``, ``receivers``: ``(E,)`` integer arrays; arrow ``e`` carries information
      from ``senders[e]`` to ``receivers[e]``.
    - ``weights``: ``(E,)`` positive weights ``a_{receiver, sender}``.
    - ``directed``: whether the graph was given as directed (static).
    """

    n: int = eqx.field(static=True)
    senders: Int[Array, " E"]
    receivers: Int[Array, " E"]
    weights: Float[Array, " E"]
    directed: bool = eqx.field(static=True)

    @classmethod
    def from_edges(
        cls,
        n: int,
        edges: Iterable[Sequence[int]],
        *,
        directed: bool,
        weights: Iterable[float] | None = None,
        name: str = "edges",
    ) -> Graph:
        """Build a graph from a list of pairs ``(p, q)``.

        **Arguments:**

        - ``n``: number of nodes; every index must lie in ``0..n-1``.
        - ``edges``: pairs ``(p, q)``; for a directed graph, ``q`` listens to ``p``.
        - ``directed``: ``True`` for arrows, ``False`` for undirected edges.
        - ``weights``: optional positive weight per pair (default 1).
        - ``name``: the argument name used in error messages.

        **Returns:** a :class:`Graph`. Self-loops, duplicate pairs, out-of-range indices and
        non-positive weights raise :class:`jaxne.errors.GraphError`.
        """
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            fail("n", f"must be a positive integer, got {n!r}", "pass the number of nodes")
        n = int(n)
        arr = _edge_array(edges, name)
        if arr.size and (arr.min() < 0 or arr.max() >= n):
            bad = arr[(arr < 0).any(1) | (arr >= n).any(1)][0].tolist()
            fail(name, f"edge {bad} has an index outside 0..{n - 1}",
                 f"use node indices between 0 and {n - 1}", GraphError)
        loops = arr[arr[:, 0] == arr[:, 1]]
        if len(loops):
            fail(name, f"self-loop {loops[0].tolist()}", "remove edges from a node to itself",
                 GraphError)
        w = np.ones(len(arr)) if weights is None else _weight_array(weights, len(arr))
        if w.shape != (len(arr),):
            fail("weights", f"expected {len(arr)} weights (one per edge), got shape {w.shape}",
                 "pass one weight per edge", GraphError)
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            fail("weights", f"weights must be finite and positive, got {w.tolist()}",
                 "use positive weights or drop the edge", GraphError)
        if not directed:
            keys = {tuple(sorted(e)) for e in arr.tolist()}
            if len(keys) != len(arr):
                fail(name, "an undirected edge is listed twice",
                     "list each undirected edge once", GraphError)
            arr = np.concatenate([arr, arr[:, ::-1]], axis=0)
            w = np.concatenate([w, w])
        else:
            if len({tuple(e) for e in arr.tolist()}) != len(arr):
                fail(name, "an arrow is listed twice", "list each arrow once", GraphError)
        return cls(
            n=n,
            senders=jnp.asarray(arr[:, 0], dtype=jnp.int32),
            receivers=jnp.asarray(arr[:, 1], dtype=jnp.int32),
            weights=jnp.asarray(w, dtype=float),
            directed=bool(directed),
        )

    @classmethod
    def disjoint_union(cls, graphs: Sequence[Graph]) -> Graph:
        """Place ``graphs`` side by side, node blocks numbered consecutively.

        Used to run every coalition's consensus (on its own graph ``G_i``) in one segment sum
        over all ``n`` agents, with the paper's renumbering ``sum_{l<i} m_l + j``.
        """
        offsets = np.cumsum([0] + [g.n for g in graphs])
        return cls(
            n=int(offsets[-1]),
            senders=jnp.concatenate([g.senders + o for g, o in zip(graphs, offsets)]),
            receivers=jnp.concatenate([g.receivers + o for g, o in zip(graphs, offsets)]),
            weights=jnp.concatenate([g.weights for g in graphs]),
            directed=any(g.directed for g in graphs),
        )

    @property
    def num_arrows(self) -> int:
        """Number of stored arrows (an undirected edge counts twice)."""
        return int(self.senders.shape[0])

    def laplacian_apply(self, v: Float[Array, "n ..."],
                        received: Float[Array, "E ..."] | None = None) -> Float[Array, "n ..."]:
        """``(L (x) I) v``: row ``q`` is ``sum_p a_qp (v_q - v_p)`` over arrows ``p -> q``.

        ``v`` has the node axis first and any trailing shape. One gather and one segment sum;
        no dense matrix. ``received`` (one row per arrow): the sender's value as its receiver
        holds it, used instead of ``v_p`` (sampled, lossy communication,
        :class:`jaxne.Communication`); ``None``: the current values.
        """
        w = self.weights.reshape((-1,) + (1,) * (v.ndim - 1)).astype(v.dtype)
        sent = v[self.senders] if received is None else received
        diff = w * (v[self.receivers] - sent)
        return jax.ops.segment_sum(diff, self.receivers, num_segments=self.n)

    def adjacency(self) -> np.ndarray:
        """Dense ``(n, n)`` adjacency ``A[q, p] = a_qp`` (for analysis only)."""
        a = np.zeros((self.n, self.n))
        np.add.at(a, (np.asarray(self.receivers), np.asarray(self.senders)),
                  np.asarray(self.weights))
        return a

    def laplacian(self) -> np.ndarray:
        """Dense Laplacian ``L = D - A`` with ``D`` the in-degrees (for analysis only)."""
        a = self.adjacency()
        return np.diag(a.sum(axis=1)) - a

    def _reach(self, start: int, forward: bool) -> set[int]:
        src = np.asarray(self.senders if forward else self.receivers).tolist()
        dst = np.asarray(self.receivers if forward else self.senders).tolist()
        nbrs: dict[int, list[int]] = {}
        for s, d in zip(src, dst):
            nbrs.setdefault(s, []).append(d)
        seen, stack = {start}, [start]
        while stack:
            for d in nbrs.get(stack.pop(), []):
                if d not in seen:
                    seen.add(d)
                    stack.append(d)
        return seen

    def is_connected(self) -> bool:
        """Whether the graph, with arrows read as undirected edges, is connected."""
        if self.n == 1:
            return True
        sym = Graph(self.n, jnp.concatenate([self.senders, self.receivers]),
                    jnp.concatenate([self.receivers, self.senders]),
                    jnp.concatenate([self.weights, self.weights]), False)
        return len(sym._reach(0, True)) == self.n

    def is_strongly_connected(self) -> bool:
        """Whether every node reaches every other along arrows."""
        if self.n == 1:
            return True
        return len(self._reach(0, True)) == self.n and len(self._reach(0, False)) == self.n

    def is_weight_balanced(self) -> bool:
        """Whether every node's weighted in-degree equals its out-degree."""
        a = self.adjacency()
        return bool(np.allclose(a.sum(axis=0), a.sum(axis=1)))

    def require_connected(self, name: str) -> None:
        """Raise :class:`GraphError` unless the graph is undirected and connected (Assumption 4)."""
        if self.directed:
            fail(name, "a coalition graph must be undirected (Assumption 4)",
                 "build it with Graph.from_edges(..., directed=False)", GraphError)
        if not self.is_connected():
            comp = sorted(self._reach(0, True))
            fail(name, f"the graph is not connected: node 0 reaches only {comp} of {self.n} nodes",
                 "add edges joining every agent of the coalition (Assumption 4)", GraphError)

    def require_strongly_connected(self, name: str) -> None:
        """Raise :class:`GraphError` unless the graph is strongly connected (Assumption 4)."""
        if not self.is_strongly_connected():
            fwd, bwd = self._reach(0, True), self._reach(0, False)
            missing = sorted(set(range(self.n)) - (fwd & bwd))
            fail(name, f"the graph is not strongly connected: nodes {missing} are not on a "
                 "directed cycle through node 0",
                 "add arrows so that every agent reaches every other (Assumption 4)", GraphError)


def validate_graphs(game, coalition_graphs: Sequence[Graph], global_graph: Graph) -> None:
    """Check Assumption 4 and the sizes against ``game`` (a :class:`jaxne.CoalitionGame`: its
    ``num_coalitions``, ``coalition_sizes`` and ``n``); raise :class:`jaxne.errors.GraphError`
    naming the graph."""
    if isinstance(coalition_graphs, Graph) or len(coalition_graphs) != game.num_coalitions:
        got = 1 if isinstance(coalition_graphs, Graph) else len(coalition_graphs)
        fail("coalition_graphs", f"expected one graph per coalition ({game.num_coalitions}), got "
             f"{got}", "pass a list [G_1, ..., G_N] of Graphs on each coalition's local indices",
             GraphError)
    for i, (g, m) in enumerate(zip(coalition_graphs, game.coalition_sizes)):
        if not isinstance(g, Graph):
            fail(f"coalition_graphs[{i}]", f"expected a jaxne.Graph, got {type(g).__name__}",
                 "build it with Graph.from_edges", GraphError)
        if g.n != m:
            fail(f"coalition_graphs[{i}]", f"has {g.n} nodes but coalition {i} has {m} agents",
                 "number the coalition's agents 0..m_i-1 in its graph", GraphError)
        g.require_connected(f"coalition_graphs[{i}]")
    if not isinstance(global_graph, Graph):
        fail("global_graph", f"expected a jaxne.Graph, got {type(global_graph).__name__}",
             "build it with Graph.from_edges(n, arrows, directed=True)", GraphError)
    if global_graph.n != game.n:
        fail("global_graph", f"has {global_graph.n} nodes but the game has {game.n} agents",
             "use one node per agent, in the paper's renumbering", GraphError)
    global_graph.require_strongly_connected("global_graph")
