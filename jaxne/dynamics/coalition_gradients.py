"""(TrackGrad)'s input ``Gamma_i(chi_i)``: each agent's cost gradient in its coalition's actions,
at its own estimate, with only the arithmetic it needs.

Agent ``a`` of coalition ``i`` tracks ``dJ_a(chi_a)/dx_k`` for the members ``k`` of its own
coalition only (``m_i r`` numbers, not the ``n r`` of the whole gradient), at its estimate
``chi_a`` (row ``a`` of :meth:`jaxne.dynamics.LoopState.estimates`). Three ways, chosen once per
game when the loop is built (:func:`tracker_model`):

- :class:`QuadraticRows`, for a game with a known quadratic model (a declared
  ``quadratic_form`` or one proved from the jaxpr, :meth:`jaxne.CoalitionGame.is_quadratic`):
  the gradient rows are affine in ``chi_a``, ``H_a chi_a + h_a``, and only the nonzero entries of
  ``H_a``'s coalition rows are kept, padded per row to the longest (each row one gather and one
  short sum, fused by XLA into one loop); a dense product where the rows are mostly nonzero;
- :class:`ColouredGradients`, for any other game whose costs each read a few agents' actions
  (:func:`jaxne.dynamics.cost_reads.agents_read`, proved from the jaxpr): agents whose reads
  are disjoint are given one colour, and one reverse pass through ``J`` per colour, at a point
  that holds each such agent's estimate on its reads, gives every one of their gradients (a
  cost does not depend on the others' reads); ``C`` colours instead of ``n`` passes;
- :func:`full_autodiff` otherwise (costs that read everyone): one reverse pass per agent.

The result is on the tracker's padded member axis ``(n, m_max, r)``, zero on padding, and is
scaled by ``cost_scale`` in :meth:`jaxne.dynamics.ClosedLoop.tracker_inputs`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._memo import shared
from .cost_reads import agents_read

__all__ = ["ColouredGradients", "QuadraticRows", "full_autodiff", "tracker_model"]

#: Entries of the (n, m_max r, n r) Hessian rows computed for a quadratic game; beyond, the
#: game's gradient is taken by (coloured) reverse passes instead.
AFFINE_LIMIT = 20_000_000
#: The written-out sum of :class:`QuadraticRows` up to this many entries per row; beyond, one
#: gather of all of them and a sum over the minor axis (also one fused loop, with a loop inside).
WRITTEN_OUT = 16


@eqx.filter_jit
def _cost_derivatives(game, v):
    """Every agent's cost gradient and Hessian in ``vec(x)`` at ``v``: ``(n, nr)``, ``(n, nr, nr)``."""
    flat = lambda w: game.cost(w.reshape(game.n, game.r))
    return jax.jacrev(flat)(v), jax.jacfwd(jax.jacrev(flat))(v)


def affine_rows(game, idx: np.ndarray, mask: np.ndarray):
    """``(H, h)`` numpy with ``dJ_a/dx_{member j}(chi) = H[a, j] vec(chi) + h[a, j]``,
    ``(n, m r, n r)`` and ``(n, m r)`` (zero on padding), for a quadratic game; ``None`` when
    the game is not quadratic or the rows would be too many (:data:`AFFINE_LIMIT`)."""
    n, r = game.n, game.r
    m = idx.shape[1]
    if n * m * r * n * r > AFFINE_LIMIT or not game.is_quadratic():
        return None
    h_full, H_full = _cost_derivatives(game, jnp.zeros(n * r))  # one compiled call
    h_full = np.asarray(h_full).reshape(n, n, r)
    H_full = np.asarray(H_full).reshape(n, n, r, n * r)
    rows = np.take_along_axis(H_full, idx[:, :, None, None], axis=1)  # (n, m, r, nr)
    hs = np.take_along_axis(h_full, idx[:, :, None], axis=1)  # (n, m, r)
    rows = np.where(mask[:, :, None, None], rows, 0.0).reshape(n, m * r, n * r)
    hs = np.where(mask[:, :, None], hs, 0.0).reshape(n, m * r)
    return rows, hs


class QuadraticRows(eqx.Module):
    """The coalition rows of every agent's affine gradient, nonzero entries only.

    Only the rows with a nonzero entry or offset are kept (``R`` of the ``n m_max r``), and
    each row's entries are read from the state as it holds the estimates: ``s`` for the other
    agents' actions (columns into ``s`` flattened; agent ``a``'s row reads ``s_a``) and ``eta``
    for the agent's own (columns into ``eta`` flattened), so that no select on ``s``'s diagonal
    and no concatenation is computed. The kept rows are sorted by their number of entries and
    cut into :func:`buckets`, each padded with zeros (reading entry 0) to its own longest row:
    ``bucket`` holds per bucket ``(s_column, s_value, eta_column, eta_value)``, each ``(R_b, K)``.
    ``offset[R + 1]``: the constants in that order (and a 0); ``place``: for each of the
    ``n m_max r`` rows the kept row it is (``R``: an exact 0). Or ``dense`` ``(n, m r, n r)``
    when most entries are nonzero.
    """

    bucket: tuple
    offset: Float[Array, " R1"]
    place: Int[Array, " nmr"] | None
    dense: Float[Array, "n mr nr"] | None
    shape: tuple = eqx.field(static=True)

    @classmethod
    def of(cls, H: np.ndarray, h: np.ndarray, m: int, r: int) -> QuadraticRows:
        """From the rows ``H`` ``(n, m r, n r)`` and offsets ``h`` ``(n, m r)`` of :func:`affine_rows`."""
        n = H.shape[0]
        flat, offsets = H.reshape(n * m * r, n * r), h.reshape(-1)
        if (flat != 0).mean() > 0.5:
            return cls((), jnp.asarray(offsets), None, jnp.asarray(H), (n, m, r))
        kept = np.flatnonzero((flat != 0).any(axis=1) | (offsets != 0))
        own, other = [], []
        for row in kept:
            a = row // (m * r)
            cols = np.flatnonzero(flat[row])
            agent, coord = np.divmod(cols, r)
            mine = agent == a
            own.append((a * r + coord[mine], flat[row, cols[mine]]))
            other.append((a * n * r + cols[~mine], flat[row, cols[~mine]]))
        order = np.argsort([len(c) for c, _ in other], kind="stable")
        kept, own, other = kept[order], [own[i] for i in order], [other[i] for i in order]
        place = np.full(n * m * r, len(kept), dtype=np.int64)
        place[kept] = np.arange(len(kept))
        as_int = lambda v: jnp.asarray(v, dtype=jnp.uint32)  # unsigned: no wrap of negatives
        parts = []
        for lo, hi in buckets([len(c) for c, _ in other]):
            sc, sv = _padded(other[lo:hi])
            ec, ev = _padded(own[lo:hi])
            parts.append((as_int(sc), jnp.asarray(sv), as_int(ec), jnp.asarray(ev)))
        return cls(tuple(parts), jnp.asarray(np.append(offsets[kept], 0.0)), as_int(place), None,
                   (n, m, r))

    @property
    def entries(self) -> int:
        """The number of stored entries (padded)."""
        if self.dense is not None:
            return int(np.prod(self.dense.shape))
        return sum(int(np.prod(sv.shape) + np.prod(ev.shape)) for _, sv, _, ev in self.bucket)

    def __call__(self, s: Float[Array, "n n r"], eta: Float[Array, "n r"]) -> Float[Array, "n m r"]:
        """``H_a vec(chi_a) + h_a`` on the coalition rows of every agent ``a``, with ``chi_a``
        row ``a`` of ``s`` except its own entry ``eta_a`` (``s``'s diagonal is not read)."""
        n, m, r = self.shape
        if self.dense is not None:
            chi = jnp.where(jnp.eye(n, dtype=bool)[..., None], eta[None], s)
            g = jnp.einsum("akl,al->ak", self.dense, chi.reshape(n, n * r))
            return (g.reshape(-1) + self.offset).reshape(n, m, r)
        parts = []
        for s_column, s_value, eta_column, eta_value in self.bucket:
            g = None
            for src, column, value in ((s.reshape(-1), s_column, s_value),
                                       (eta.reshape(-1), eta_column, eta_value)):
                if column.shape[1] > WRITTEN_OUT:
                    term = jnp.sum(value * src[column], axis=-1)
                    g = term if g is None else g + term
                    continue
                for k in range(column.shape[1]):  # written out: one fused loop of gathers
                    term = value[:, k] * src[column[:, k]]
                    g = term if g is None else g + term
            parts.append(jnp.zeros(s_value.shape[0], s.dtype) if g is None else g)
        g = jnp.concatenate(parts + [jnp.zeros((1,), s.dtype)]) + self.offset
        return g[self.place].reshape(n, m, r)


def buckets(lengths, most: int = 4) -> list[tuple[int, int]]:
    """Cut rows of ``lengths`` entries (sorted, increasing) into at most ``most`` contiguous
    ranges ``[lo, hi)``, each padded to its longest row, with the fewest padded entries in all
    (dynamic programming over the cut points; every range is one more short loop for XLA to
    fuse, so a cut must save entries). On ``usv-monotone`` (88 kept rows of 0 to 8 entries of
    ``s``): 704 padded entries in one range, 282 in four."""
    L = list(lengths)
    R = len(L)
    if R == 0:
        return []
    cost = lambda lo, hi: (hi - lo) * max(L[hi - 1], 1)
    best = {(0, 0): (0, [])}
    for b in range(1, most + 1):
        for hi in range(1, R + 1):
            options = [(best[(b - 1, lo)][0] + cost(lo, hi), best[(b - 1, lo)][1] + [(lo, hi)])
                       for lo in range(hi) if (b - 1, lo) in best and (lo > 0 or b == 1)]
            if options:
                best[(b, hi)] = min(options, key=lambda o: o[0])
    return min((best[(b, R)] for b in range(1, most + 1) if (b, R) in best), key=lambda o: o[0])[1]


def _padded(rows):
    """``(columns, values)`` ``(R, K)`` from per-row ``(columns, values)``, padded with 0s."""
    K = max([len(c) for c, _ in rows] + [0])
    column, value = np.zeros((len(rows), K), dtype=np.int64), np.zeros((len(rows), K))
    for j, (c, v) in enumerate(rows):
        column[j, :len(c)], value[j, :len(c)] = c, v
    return column, value


def colours(reads: np.ndarray) -> np.ndarray:
    """A greedy colouring of the agents in which no two of one colour read a common agent
    (``reads`` from :func:`~jaxne.dynamics.cost_reads.agents_read`): ``(n,)`` colours."""
    conflict = (reads.astype(np.int32) @ reads.T.astype(np.int32)) > 0
    out = -np.ones(len(reads), dtype=np.int64)
    for a in range(len(reads)):
        used = set(out[conflict[a]].tolist())
        c = 0
        while c in used:
            c += 1
        out[a] = c
    return out


class ColouredGradients(eqx.Module):
    """One reverse pass through ``J`` per colour of agents with disjoint reads (module docstring).

    ``owner[c, k]``: the agent of colour ``c`` whose estimate of ``x_k`` the pass uses (for a
    ``k`` that no agent of the colour reads, ``k`` itself: ``chi_kk = eta_k``); ``weight[c, b]``:
    1 for the agents of colour ``c``; ``pick`` ``(n, m)``: where agent ``a``'s ``j``-th member's
    gradient is read in the passes' result (flat index ``c n + k``), ``keep`` where that member
    is one of ``a``'s reads (elsewhere the gradient is exactly 0).
    """

    owner: Int[Array, "C n"]
    weight: Float[Array, "C n"]
    pick: Int[Array, "n m"]
    keep: Float[Array, "n m"]

    @classmethod
    def of(cls, reads: np.ndarray, idx: np.ndarray, mask: np.ndarray) -> ColouredGradients:
        n = len(reads)
        col = colours(reads)
        C = int(col.max()) + 1
        owner = np.tile(np.arange(n), (C, 1))
        weight = np.zeros((C, n))
        for b in range(n):
            owner[col[b], reads[b]] = b
            weight[col[b], b] = 1.0
        pick = col[:, None] * n + idx
        keep = mask & np.take_along_axis(reads, idx, axis=1)
        return cls(jnp.asarray(owner, jnp.uint32), jnp.asarray(weight), jnp.asarray(pick, jnp.uint32),
                   jnp.asarray(keep, dtype=float))

    @property
    def passes(self) -> int:
        """``C``, the reverse passes per evaluation."""
        return int(self.owner.shape[0])

    def __call__(self, cost, estimates: Float[Array, "n n r"]) -> Float[Array, "n m r"]:
        """``dJ_a(chi_a)/dx_k`` for every agent ``a`` and member ``k`` of its coalition."""
        n, r = estimates.shape[1], estimates.shape[2]
        points = estimates[self.owner, jnp.arange(n)[None, :]]  # (C, n, r)
        grads = jax.vmap(lambda x, w: jax.vjp(cost, x)[1](w)[0])(points, self.weight)
        picked = grads.reshape(-1, r)[self.pick]  # (n, m, r)
        return self.keep[:, :, None] * picked


def full_autodiff(cost, estimates: Float[Array, "n n r"], idx, mask) -> Float[Array, "n m r"]:
    """``dJ_a(chi_a)/dx_k`` by one reverse pass through ``J`` per agent (every cost at every
    estimate), read at the coalition's members."""
    n = estimates.shape[0]
    grads = jax.vmap(lambda a, x: jax.grad(lambda z: cost(z)[a])(x))(jnp.arange(n), estimates)
    picked = jnp.take_along_axis(grads, jnp.asarray(idx)[:, :, None], axis=1)
    return jnp.where(jnp.asarray(mask)[:, :, None], picked, 0.0)


def tracker_model(game, idx: np.ndarray, mask: np.ndarray):
    """The way this game's (TrackGrad) input is computed (module docstring): a
    :class:`QuadraticRows`, a :class:`ColouredGradients`, or ``None`` (:func:`full_autodiff`).
    Computed once per game (:func:`jaxne._memo.shared`)."""
    return shared(game, "tracker model", lambda: _tracker_model(game, idx, mask))


def _tracker_model(game, idx, mask):
    m, r = idx.shape[1], game.r
    rows = affine_rows(game, idx, mask)
    if rows is not None:
        return QuadraticRows.of(*rows, m, r)
    reads = agents_read(game.cost, game.n, r)
    coloured = ColouredGradients.of(reads, idx, mask)
    return coloured if coloured.passes < game.n else None
