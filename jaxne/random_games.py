"""Random strongly monotone coalition games with box and coupling constraints.

For tests, benchmarks and Monte Carlo studies: every agent's cost is a random quadratic
``J_a(x) = 1/2 x^T P_a x + p_a^T x`` over all actions, shifted on each coalition's own block so
that the symmetric part of ``dF/dx`` has smallest eigenvalue ``margin``; an optional
``nonquadratic`` weight adds ``w sum log cosh`` of each coalition's own actions (convex,
keeping strong monotonicity). Boxes and coupling constraints are placed around the
unconstrained equilibrium so that some are active and some are not, and always leave a
strictly feasible point (Assumption 3).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._game import CoalitionGame
from ._graphs import Graph
from .errors import fail

__all__ = ["QuadraticCost", "random_connected_graph", "random_quadratic_game",
           "random_sparse_game", "random_strong_digraph"]


def _check_sizes(seed, n, r, num_coalitions, counts=(), reals=()) -> None:
    """Refuse bad generator arguments, naming the argument: ``seed >= 0`` (or ``None``: fresh
    entropy, as numpy's), ``n, r >= 1``,
    ``1 <= num_coalitions <= n``; ``counts`` ``(name, value, least)``; ``reals`` ``(name,
    value, positive, example)`` finite numbers."""
    ints = [("seed", 0 if seed is None else seed, 0), ("n", n, 1), ("r", r, 1),
            ("num_coalitions", num_coalitions, 1), *counts]
    for name, v, least in ints:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < least:
            fail(name, f"must be an integer >= {least}, got {v!r}", f"pass e.g. {name}={max(least, 2)}")
    if num_coalitions > n:
        fail("num_coalitions", f"{num_coalitions} coalitions cannot be made of n = {n} agents",
             "give every coalition at least one agent: num_coalitions <= n")
    for name, v, positive, example in reals:
        if isinstance(v, (bool, np.bool_)) or np.ndim(v) != 0 or not np.issubdtype(
                np.asarray(v).dtype, np.number) or not np.isfinite(v) or (positive and v <= 0):
            fail(name, f"must be a finite{' positive' if positive else ''} number, got {v!r}",
                 f"pass e.g. {name}={example}")


def split_coalitions(n: int, num_coalitions: int) -> list[list[int]]:
    """Consecutive coalitions of near-equal size covering ``0..n-1``."""
    sizes = [n // num_coalitions + (i < n % num_coalitions) for i in range(num_coalitions)]
    starts = np.cumsum([0] + sizes)
    return [list(range(starts[i], starts[i + 1])) for i in range(num_coalitions)]


class QuadraticCost(eqx.Module):
    """``J_a(x) = 1/2 v^T P_a v + p_a^T v + w sum_{k in own coalition} log cosh(v_k)``, ``v = vec(x)``."""

    P: Float[Array, "n nr nr"]
    p: Float[Array, "n nr"]
    own: Float[Array, "n nr"]
    weight: float

    def __call__(self, x: Float[Array, "n r"]) -> Float[Array, " n"]:
        v = x.reshape(-1)
        quad = 0.5 * ((self.P @ v) @ v) + self.p @ v  # two matrix products (XLA's einsum: 8x slower)
        if self.weight == 0.0:
            return quad
        lc = jnp.logaddexp(v, -v) - jnp.log(2.0)
        return quad + self.weight * self.own @ lc

    def quadratic_form(self):
        """``(P, p)`` when the ``log cosh`` weight is 0 (the cost is then exactly quadratic),
        else ``None``: see :meth:`jaxne.CoalitionGame.declared_quadratic`."""
        return (self.P, self.p) if self.weight == 0.0 else None


def random_quadratic_game(
    seed: int, n: int, r: int, num_coalitions: int, *, p: int = 1, margin: float = 0.5,
    coupling_strength: float = 1.0, box: bool = True, coupling: bool = True,
    nonquadratic: float = 0.0,
) -> CoalitionGame:
    """A random strongly monotone game with ``n`` agents in ``num_coalitions`` coalitions.

    **Arguments:** ``seed``; sizes ``n``, ``r``, ``num_coalitions``; ``p`` coupling rows per
    coalition; ``margin``, the smallest eigenvalue of ``sym dF/dx`` (for the quadratic part);
    ``coupling_strength``, the scale of cross-agent terms; ``box`` / ``coupling`` to include
    those constraints; ``nonquadratic``, the ``log cosh`` weight. A ``margin <= 0`` gives a
    game that is not strongly monotone (for testing what refuses one); its boxes are then
    placed around a least-squares point (``dF/dx`` may be singular).
    """
    _check_sizes(seed, n, r, num_coalitions, counts=[("p", p, 0)],
                 reals=[("margin", margin, False, 0.5), ("coupling_strength", coupling_strength, False, 1.0),
                        ("nonquadratic", nonquadratic, False, 0.1)])
    rng = np.random.default_rng(seed)
    nr = n * r
    coal = split_coalitions(n, num_coalitions)
    cidx = np.repeat(np.arange(num_coalitions), [len(c) for c in coal])
    P = np.empty((n, nr, nr))
    for a in range(n):
        Z = rng.normal(size=(nr, nr)) * coupling_strength / np.sqrt(nr)
        P[a] = 0.5 * (Z + Z.T)
    lin = rng.normal(size=(n, nr))
    own = np.zeros((n, nr))
    for a in range(n):
        i = cidx[a]
        own[a, coal[i][0] * r:(coal[i][-1] + 1) * r] = 1.0
    M = np.zeros((nr, nr))
    q = np.zeros(nr)
    for members in coal:
        rows = slice(members[0] * r, (members[-1] + 1) * r)
        M[rows] = P[members][:, rows, :].mean(axis=0)
        q[rows] = lin[members][:, rows].mean(axis=0)
    shift = margin - np.linalg.eigvalsh(0.5 * (M + M.T)).min()
    for a in range(n):
        P[a] += shift * np.diag(own[a])
    M += shift * np.eye(nr)
    if margin > 1e-8 * np.abs(M).max():  # strongly monotone: M v . v >= margin |v|^2, M invertible
        xu = np.linalg.solve(M, -q).reshape(n, r)
    else:  # margin <= 0 can make dF/dx (nearly) singular: a least-squares centre will do
        xu = np.linalg.lstsq(M, -q, rcond=1e-10)[0].reshape(n, r)
    spread = max(float(np.std(xu)), 1e-3)
    kw = {}
    if box:
        centre = xu + rng.normal(size=(n, r)) * spread
        half = rng.uniform(0.4, 1.2, size=(n, r)) * spread
        B = np.concatenate([np.eye(r), -np.eye(r)])
        kw["local_A"] = np.broadcast_to(B, (n, 2 * r, r)).copy()
        kw["local_b"] = np.concatenate([centre + half, -(centre - half)], axis=1)
        inner = centre
    else:
        inner = xu
    if coupling:
        G = rng.normal(size=(n, p, r))
        g = np.zeros((n, p))
        for members in coal:
            at_xu = np.einsum("apr,ar->p", G[members], xu[members])
            at_inner = np.einsum("apr,ar->p", G[members], inner[members])
            total = at_xu + rng.uniform(-1.0, 1.0, size=p) * spread * np.sqrt(len(members))
            total = np.maximum(total, at_inner + 0.1 * spread * np.sqrt(len(members)))
            g[members] = total / len(members)
        kw["coupling_A"], kw["coupling_b"] = G, g
    cost = QuadraticCost(jax.device_put(P), jax.device_put(lin), jax.device_put(own), float(nonquadratic))
    return CoalitionGame(coal, cost, action_dim=r, **kw)


class NeighbourCost(eqx.Module):
    """``J_a(x) = w/2 ||x_a - t_a||^2 + x_a^T sum_k C_ak x_{nbr[a, k]} + c sum log cosh(x_a)``.

    Each cost reads ``k`` other agents, so evaluating all ``n`` costs is ``O(n k r^2)``: the
    game for scaling studies, where :class:`QuadraticCost`'s ``(n, nr, nr)`` array is too big.
    """

    weight: Float[Array, " n"]
    target: Float[Array, "n r"]
    neighbours: Array
    C: Float[Array, "n k r r"]
    curvature: float

    def __call__(self, x: Float[Array, "n r"]) -> Float[Array, " n"]:
        own = 0.5 * self.weight * jnp.sum((x - self.target) ** 2, axis=1)
        cross = jnp.einsum("ar,akrs,aks->a", x, self.C, x[self.neighbours])
        lc = jnp.sum(jnp.logaddexp(x, -x) - jnp.log(2.0), axis=1)
        return own + cross + self.curvature * lc


def random_sparse_game(seed: int, n: int, r: int, num_coalitions: int, *, degree: int = 3,
                       coupling_strength: float = 0.2, box: float = 50.0) -> CoalitionGame:
    """A random game whose costs each couple an agent to ``degree`` random others.

    Each agent's own curvature is 1 and its cross terms total about ``coupling_strength``, so
    the pseudo-gradient is strongly monotone by diagonal dominance for the default (margin
    0.31 at 12 agents, 0.07 at 48, checked by ``jaxne.certify`` in the tests). Boxes
    ``|x| <= box`` per coordinate and one coupling row per coalition (the members' first
    coordinates sum to at most ``m box / 2``) keep Assumption 3. Not quadratic (a ``log cosh``
    term), so the closed loop uses autodiff gradients at every size.
    """
    _check_sizes(seed, n, r, num_coalitions, counts=[("degree", degree, 1)],
                 reals=[("coupling_strength", coupling_strength, False, 0.2), ("box", box, True, 50.0)])
    if n < 2:
        fail("n", f"a sparse game couples each agent to others; n = {n} has none", "pass n >= 2")
    if degree > n - 1:
        fail("degree", f"each cost reads {degree} other agents, but there are only n - 1 = {n - 1}",
             f"pass degree <= {n - 1}")
    rng = np.random.default_rng(seed)
    coal = split_coalitions(n, num_coalitions)
    nbr = np.stack([rng.choice(np.delete(np.arange(n), a), size=degree, replace=False)
                    for a in range(n)])
    C = rng.uniform(-1, 1, size=(n, degree, r, r)) * coupling_strength / degree
    cost = NeighbourCost(jnp.ones(n), jax.device_put(rng.uniform(-box, box, (n, r)) * 0.5),
                         jax.device_put(nbr), jax.device_put(C), 0.1)
    B = np.concatenate([np.eye(r), -np.eye(r)])
    G = np.zeros((n, 1, r))
    G[:, 0, 0] = 1.0
    g = np.zeros((n, 1))
    for members in coal:
        g[members, 0] = box / 2
    return CoalitionGame(coal, cost, np.broadcast_to(B, (n, 2 * r, r)).copy(), np.full((n, 2 * r), box),
                         G, g)


def random_connected_graph(n: int, extra_edges: int, seed: int) -> Graph:
    """An undirected connected graph: a random spanning tree plus ``extra_edges`` random edges."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    edges = {tuple(sorted((int(order[k]), int(order[rng.integers(k)])))) for k in range(1, n)}
    while len(edges) < min(n - 1 + extra_edges, n * (n - 1) // 2):
        p, q = rng.choice(n, 2, replace=False)
        edges.add((int(min(p, q)), int(max(p, q))))
    return Graph.from_edges(n, sorted(edges), directed=False)


def random_strong_digraph(n: int, extra_arcs: int, seed: int) -> Graph:
    """A sparse strongly connected digraph: a directed cycle in random order plus random arcs."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    arcs = {(int(order[k]), int(order[(k + 1) % n])) for k in range(n)}
    while len(arcs) < min(n + extra_arcs, n * (n - 1)):
        p, q = rng.choice(n, 2, replace=False)
        arcs.add((int(p), int(q)))
    return Graph.from_edges(n, sorted(arcs), directed=True)
