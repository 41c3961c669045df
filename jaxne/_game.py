"""The coalition game (Section III): agents, coalitions, costs and linear constraints.

``n`` agents with actions ``x_a in R^r`` are split into ``N`` coalitions of consecutive
indices (the paper's renumbering: agent ``j`` of coalition ``i`` is ``sum_{l<i} m_l + j``).
Agent ``a`` has a local cost ``J_a(x)``; coalition ``i`` minimises the mean
``J_i = (1/m_i) sum_{j in V_i} J_ij`` over its own actions ``x_i`` subject to

- local constraints ``B_ij x_ij <= b_ij`` (``local_A``, ``local_b``: ``(n, q, r)``, ``(n, q)``),
- one coupling constraint per coalition ``sum_j G_ij x_ij <= sum_j g_ij``
  (``coupling_A``, ``coupling_b``: ``(n, p, r)``, ``(n, p)``).

Everything here is a pure function of ``x`` and jit-compiled; float64 is enabled by
``import jaxne`` (see ``jaxne/__init__.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _memo as memo
from . import _quadratic as quadratic
from .errors import ValidationError, fail

__all__ = ["CoalitionGame", "StackedConstraints"]

CostFn = Callable[[Float[Array, "n r"]], Float[Array, " n"]]


def _check_coalitions(coalitions) -> tuple[tuple[int, ...], ...]:
    try:
        groups = tuple(tuple(int(a) for a in c) for c in coalitions)
    except TypeError:
        fail("coalitions", f"expected a list of lists of agent indices, got {coalitions!r}",
             "pass e.g. coalitions=[[0, 1, 2], [3, 4]]")
    if len(groups) == 0 or any(len(c) == 0 for c in groups):
        fail("coalitions", f"every coalition needs at least one agent, got {list(map(list, groups))}",
             "remove empty coalitions")
    flat = [a for c in groups for a in c]
    n = len(flat)
    if sorted(flat) != list(range(n)):
        dup = sorted({a for a in flat if flat.count(a) > 1})
        missing = sorted(set(range(n)) - set(flat))
        extra = sorted(a for a in set(flat) if a < 0 or a >= n)
        fail("coalitions", f"must partition 0..{n - 1}; duplicated {dup}, missing {missing}, "
             f"out of range {extra}", "list every agent index exactly once")
    if flat != list(range(n)):
        fail("coalitions", f"coalitions must hold consecutive indices in order, got "
             f"{list(map(list, groups))}",
             "renumber agents so coalition i holds sum_{l<i} m_l .. sum_{l<=i} m_l - 1 "
             "(the paper's renumbering)")
    return groups


def _real(value, name: str) -> np.ndarray:
    """``value`` as a float64 array; complex numbers (which ``np.asarray(..., dtype=float)``
    would silently cut to their real parts), and what is not a number, are refused."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged lists
        fail(name, f"expected an array of real numbers ({type(exc).__name__}: "
             f"{' '.join(str(exc).split())[:120]})", "pass a numeric array")
    if np.iscomplexobj(arr):
        idx = np.argwhere(np.imag(arr) != 0)
        where = (f"e.g. {arr[tuple(idx[0])]!r} at index {idx[0].tolist()}" if len(idx)
                 else "with zero imaginary parts")
        fail(name, f"has complex entries ({arr.dtype}, {where}); jaxne would otherwise keep only "
             "their real parts", f"pass real numbers (np.real({name}) if the imaginary parts are "
             "meant to be dropped)")
    if arr.dtype.kind not in "biuf":
        fail(name, f"expected an array of real numbers, got dtype {arr.dtype}", "pass a numeric array")
    return arr.astype(float)


def _check_pair(A, b, n, r, nameA, nameb, rows):
    """Validate one (A, b) constraint pair; returns float64 jnp arrays or (None, None)."""
    if A is None and b is None:
        return None, None
    if A is None or b is None:
        fail(nameb if A is None else nameA, "given without its partner",
             f"pass both {nameA} and {nameb}, or neither")
    A, b = _real(A, nameA), _real(b, nameb)
    if A.ndim != 3 or A.shape[0] != n or (r is not None and A.shape[2] != r):
        fail(nameA, f"expected shape (n={n}, {rows}, r{'' if r is None else '=' + str(r)}), "
             f"got {A.shape}", f"give one ({rows}, r) matrix per agent")
    if b.shape != A.shape[:2]:
        fail(nameb, f"expected shape {A.shape[:2]} to match {nameA} {A.shape}, got {b.shape}",
             f"give one {rows}-vector per agent")
    for arr, nm in ((A, nameA), (b, nameb)):
        if not np.all(np.isfinite(arr)):
            idx = np.argwhere(~np.isfinite(arr))[0].tolist()
            fail(nm, f"non-finite entry {arr[tuple(idx)]} at index {idx}",
                 "use finite numbers; drop a bound instead of setting it to inf (pad with a zero "
                 "row and b = 0)")
    return jax.device_put(A), jax.device_put(b)  # jnp.asarray compiles a copy per shape


class StackedConstraints(eqx.Module):
    """All constraints of the game as one polyhedron ``A vec(x) <= c`` (numpy, for solvers).

    Rows ``0 .. n*q-1`` are the local rows (agent-major), then ``N*p`` coupling rows
    (coalition-major). ``local_rows[a]`` and ``coupling_rows[i]`` index them.
    """

    A: np.ndarray
    c: np.ndarray
    n_local: int = eqx.field(static=True)
    q: int = eqx.field(static=True)
    p: int = eqx.field(static=True)


class CoalitionGame(eqx.Module):
    """An ``N``-coalition game with local and coupling linear constraints (Section III).

    **Arguments:**

    - ``coalitions``: lists of agent indices partitioning ``0..n-1``, consecutive and in order.
    - ``cost``: ``J(x: (n, r)) -> (n,)``, every agent's local cost ``J_ij`` (a JAX function;
      an ``eqx.Module`` with parameters works too).
    - ``local_A``, ``local_b``: ``(n, q, r)``, ``(n, q)``; ``B_ij x_ij <= b_ij``. Optional.
    - ``coupling_A``, ``coupling_b``: ``(n, p, r)``, ``(n, p)``;
      ``sum_j G_ij x_ij <= sum_j g_ij`` within each coalition. Optional.
    - ``action_dim``: ``r``; needed only when no constraint gives it.
    - ``names``: optional agent names for reports.

    The constructor checks shapes, the partition, and that ``cost`` returns shape ``(n,)``;
    each failure raises :class:`jaxne.errors.ValidationError` naming the argument and the fix.
    Feasibility and Slater's condition (Assumption 3) are checked by
    :func:`jaxne.equilibrium._assumptions.slater_margins`.
    """

    coalitions: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    cost: CostFn
    local_A: Float[Array, "n q r"] | None
    local_b: Float[Array, "n q"] | None
    coupling_A: Float[Array, "n p r"] | None
    coupling_b: Float[Array, "n p"] | None
    n: int = eqx.field(static=True)
    r: int = eqx.field(static=True)
    names: tuple[str, ...] | None = eqx.field(static=True)

    def __init__(self, coalitions, cost, local_A=None, local_b=None, coupling_A=None,
                 coupling_b=None, *, action_dim: int | None = None,
                 names: Sequence[str] | None = None):
        self.coalitions = _check_coalitions(coalitions)
        n = sum(len(c) for c in self.coalitions)
        r = action_dim
        if r is not None and (not isinstance(r, (int, np.integer)) or r < 1):
            fail("action_dim", f"must be a positive integer, got {r!r}", "pass r, e.g. 3")
        for arr in (local_A, coupling_A):
            if r is None and arr is not None and np.ndim(arr) == 3:
                r = int(np.shape(arr)[2])
        if r is None:
            fail("action_dim", "cannot infer the action dimension r without constraints",
                 "pass action_dim=r")
        self.n, self.r = n, int(r)
        self.local_A, self.local_b = _check_pair(local_A, local_b, n, self.r, "local_A",
                                                 "local_b", "q")
        self.coupling_A, self.coupling_b = _check_pair(coupling_A, coupling_b, n, self.r,
                                                       "coupling_A", "coupling_b", "p")
        if not callable(cost):
            fail("cost", f"must be callable J(x: (n, r)) -> (n,), got {type(cost).__name__}",
                 "pass a JAX function of the (n, r) action array")
        self.cost = cast(CostFn, cost)  # its output shape is checked just below
        try:
            out = jax.eval_shape(cost, jax.ShapeDtypeStruct((n, self.r), jnp.float64))
        except Exception as exc:  # noqa: BLE001 - report any tracing failure as bad input
            raise ValidationError(
                f"cost: calling J on an array of shape ({n}, {self.r}) failed with "
                f"{type(exc).__name__}: {exc}. Fix: J must take the (n, r) action array and be "
                "written with jax.numpy") from exc
        if not hasattr(out, "shape") or tuple(out.shape) != (n,):
            fail("cost", f"J(x) must return shape (n,) = ({n},), one cost per agent, got "
                 f"{getattr(out, 'shape', type(out).__name__)}",
                 "return the vector of every agent's local cost J_ij")
        if jnp.issubdtype(out.dtype, jnp.complexfloating):
            fail("cost", f"J(x) returns complex values ({out.dtype}); a cost is a real number per "
                 "agent (jax.grad of a complex cost raises, and no order compares complex costs)",
                 "return real costs, e.g. jnp.real(...) or jnp.abs(...) ** 2 of a complex "
                 "expression")
        if names is not None:
            names = tuple(str(s) for s in names)
            if len(names) != n:
                fail("names", f"expected {n} names, got {len(names)}", "name every agent")
        self.names = names

    # ----------------------------------------------------------------- structure
    @property
    def num_coalitions(self) -> int:
        """``N``, the number of coalitions."""
        return len(self.coalitions)

    @property
    def coalition_sizes(self) -> tuple[int, ...]:
        """``(m_1, ..., m_N)``."""
        return tuple(len(c) for c in self.coalitions)

    @property
    def coalition_starts(self) -> tuple[int, ...]:
        """Index of each coalition's first agent."""
        return tuple(c[0] for c in self.coalitions)

    @property
    def coalition_index(self) -> np.ndarray:
        """``(n,)`` integer array: the coalition of each agent."""
        return np.repeat(np.arange(self.num_coalitions), self.coalition_sizes)

    @property
    def same_coalition(self) -> np.ndarray:
        """``(n, n)`` boolean mask: ``[a, b]`` is true when agents ``a``, ``b`` share a coalition."""
        c = self.coalition_index
        return c[:, None] == c[None, :]

    @property
    def q(self) -> int:
        """Rows of each local constraint (0 if none)."""
        return 0 if self.local_A is None else int(self.local_A.shape[1])

    @property
    def p(self) -> int:
        """Rows of each coalition's coupling constraint (0 if none)."""
        return 0 if self.coupling_A is None else int(self.coupling_A.shape[1])

    def check_point(self, x, name: str = "x") -> jnp.ndarray:
        """Return ``x`` as a float64 ``(n, r)`` array, or raise a clear error (complex entries
        included: they are never cut to their real parts)."""
        arr = _real(x, name)
        if arr.shape != (self.n, self.r):
            fail(name, f"expected shape (n, r) = ({self.n}, {self.r}), got {arr.shape}",
                 "pass one r-vector per agent")
        if not np.all(np.isfinite(arr)):
            bad = np.unique(np.argwhere(~np.isfinite(arr))[:, 0]).tolist()
            fail(name, f"non-finite entries at agents {bad}",
                 "pass finite actions")
        return jax.device_put(arr)

    # --------------------------------------------------------------- cost maps
    @eqx.filter_jit
    def agent_costs(self, x: Float[Array, "n r"]) -> Float[Array, " n"]:
        """Every agent's local cost ``J_ij(x)``."""
        return self.cost(x)

    @eqx.filter_jit
    def coalition_costs(self, x: Float[Array, "n r"]) -> Float[Array, " N"]:
        """Coalition costs ``J_i(x) = (1/m_i) sum_j J_ij(x)`` (Section III); compiled, like
        every cost map here (a cost run op by op compiles each of its operations)."""
        idx = jnp.asarray(self.coalition_index)
        sums = jax.ops.segment_sum(self.cost(x), idx, num_segments=self.num_coalitions)
        return sums / jnp.asarray(self.coalition_sizes, dtype=sums.dtype)

    @eqx.filter_jit
    def pseudo_gradient(self, x: Float[Array, "n r"]) -> Float[Array, "n r"]:
        """``F(x) = col(grad_{x_1} J_1, ..., grad_{x_N} J_N)`` as an ``(n, r)`` array.

        Row ``a`` is ``dJ_{c(a)}/dx_a`` with ``c(a)`` the coalition of agent ``a``; one
        reverse pass per coalition, all inside one jitted call.
        """
        jac = jax.jacrev(self.coalition_costs)(x)  # (N, n, r)
        return jac[jnp.asarray(self.coalition_index), jnp.arange(self.n)]

    @eqx.filter_jit
    def pseudo_gradient_jacobian(self, x: Float[Array, "n r"]) -> Float[Array, "nr nr"]:
        """``dF/dx`` at ``x`` as an ``(n r, n r)`` matrix (row-major over ``(agent, coord)``)."""
        nr = self.n * self.r
        jac = jax.jacfwd(self.pseudo_gradient)(x)
        return jac.reshape(nr, nr)

    @eqx.filter_jit
    def partial_gradients(self, chi: Float[Array, "n n r"]) -> Float[Array, "n n r"]:
        """Gradient-tracker inputs ``dJ_ij(chi_ij)/dx_ik`` (TrackGrad, Gamma_i(chi_i)).

        ``chi[a]`` is agent ``a``'s estimate of all actions. Entry ``[a, k]`` is the gradient
        of ``J_a`` at ``chi[a]`` with respect to ``x_k`` when ``k`` is in ``a``'s coalition, and
        zero otherwise (an agent only tracks its own coalition's gradient).
        """
        def one(a, xa):
            return jax.grad(lambda y: self.cost(y)[a])(xa)

        g = jax.vmap(one)(jnp.arange(self.n), chi)
        return jnp.where(jnp.asarray(self.same_coalition)[:, :, None], g, 0.0)

    def affine_model(self, x, where: str = "x") -> tuple[np.ndarray, np.ndarray]:
        """Linearise ``F`` at ``x``: ``F(z) ~ M vec(z) + q`` with ``M = dF/dx(x)`` (numpy float64).

        Exact for quadratic costs; the Josephy-Newton step of :func:`jaxne.solve_ne` otherwise.
        A cost that is not finite there raises :meth:`require_finite`'s error (``where`` names
        the point).
        """
        x = jnp.asarray(x, dtype=jnp.float64)
        M = np.asarray(self.pseudo_gradient_jacobian(x))
        F = np.asarray(self.pseudo_gradient(x)).reshape(-1)
        self.require_finite(x, where, F, M)
        return M, F - M @ np.asarray(x).reshape(-1)

    def require_finite(self, x, where: str, F=None, jac=None) -> None:
        """Raise a :class:`ValidationError` naming ``cost`` when ``J``, its pseudo-gradient ``F``
        or its Jacobian ``jac`` (both computed here when not given) is not finite at ``x``."""
        if F is not None and jac is not None and np.all(np.isfinite(F)) and np.all(np.isfinite(jac)):
            return
        x = jnp.asarray(x, dtype=jnp.float64)
        J = np.asarray(self.cost(x))
        xs = np.round(np.asarray(x).reshape(self.n, self.r), 6)
        shown = str(xs.tolist()) if self.n <= 8 else f"(n = {self.n} agents; x[0] = {xs[0].tolist()})"
        fix = ("make J finite and twice differentiable on the whole feasible set (bound the actions "
               "with local_A/local_b away from where it is not), or start elsewhere (x0)")
        if not np.all(np.isfinite(J)):
            bad = np.flatnonzero(~np.isfinite(J)).tolist()
            fail("cost", f"J returned {J[bad[0]]} (agents {bad}) at {where} = {shown}", fix)
        F = self.pseudo_gradient(x) if F is None else F
        jac = self.pseudo_gradient_jacobian(x) if jac is None else jac
        for what, arr in (("its pseudo-gradient F", F), ("its Jacobian dF/dx", jac)):
            arr = np.asarray(arr).reshape(-1)
            if not np.all(np.isfinite(arr)):
                fail("cost", f"J is finite at {where} = {shown} but {what} contains "
                     f"{arr[np.flatnonzero(~np.isfinite(arr))[0]]}", fix)

    def is_quadratic(self, *, rtol: float = 1e-9, seed: int = 0) -> bool:
        """Whether every cost is quadratic, i.e. ``F`` is affine.

        A proof, never a sample: a cost that declares its matrices (:meth:`declared_quadratic`)
        is checked against ``J`` itself at a random point and its declaration is believed;
        otherwise the cost's jaxpr is read and a polynomial degree propagated through its
        primitives (:mod:`jaxne._polynomial`: anything but a polynomial of degree <= 2 in the
        actions, an ``abs``, a ``maximum``, a comparison, an ``exp``, is not quadratic). A
        proved model is also compared with ``dF/dx`` at two random points to ``rtol`` (a guard
        against custom derivative rules, which the proof does not read). Cached on first
        call (:func:`jaxne._quadratic.verdict`).
        """
        return quadratic.verdict(self, rtol, seed)[0]

    def declared_quadratic(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(M, q)`` with ``F(z) = M vec(z) + q``, read off the cost's own matrices, or ``None``.

        A cost may declare that it is quadratic with a method ``quadratic_form() -> (P, p)``,
        ``P: (n, n r, n r)`` and ``p: (n, n r)``, meaning ``J_a(x) = 1/2 v^T P_a v + p_a^T v +
        const`` with ``v = vec(x)`` (or ``None``: not quadratic), as
        :class:`jaxne.random_games.QuadraticCost` does. Coalition ``i``'s rows of ``M`` are then
        the mean over its members of ``sym(P_a)``'s rows, and of ``q`` the mean of ``p_a``: a
        few numpy means, where the autodiff Jacobian costs ``n r`` passes through ``J`` (14 of
        the oracle's 18 s at 120 agents, measured). Raises :class:`ValidationError` naming
        ``cost.quadratic_form`` for matrices of the wrong shape or not finite.
        """
        return quadratic.declared_model(self)

    def content_key(self):
        """A hashable key, equal for two games of the same structure (the same cost objects'
        types and static fields) and the same numbers (shape, dtype, weak type and bytes of
        every array): what the caches of results that depend only on the game use
        (:meth:`is_quadratic`, the loop's affine tracker model), so that loading a scenario
        again does not recompute them. A game with an unhashable static part is keyed by its
        identity; a game holding tracers (inside ``jit``) has no key: ``None``, do not cache.
        Computed once per game object, unless the game holds numpy arrays (which can be
        written in place: then on every call, see :func:`jaxne._memo.memo`)."""
        kept = memo.memo(self)
        if "key" not in kept:
            kept["key"] = memo.content_key(self)
        return kept["key"]

    def quadratic_model(self) -> tuple[np.ndarray, np.ndarray]:
        """``(M, q)`` with ``F(z) = M vec(z) + q`` exactly, for a quadratic game.

        ``M`` is ``dF/dx`` at the origin, the very matrix :meth:`is_quadratic` computed and
        compared with two other points (reused, not recomputed: a Jacobian costs ``n r``
        reverse passes), or the declared one; ``q = F(0)``. Raises ``ValueError`` for a game
        that is not quadratic, and :meth:`require_finite`'s error when ``F(0)`` is not finite.
        """
        return quadratic.exact_model(self)

    # ---------------------------------------------------------- constraints
    def stacked_constraints(self) -> StackedConstraints:
        """All constraints as ``A vec(x) <= c`` in float64 numpy (for the oracle); built once
        per game object (do not write into its arrays)."""
        kept = memo.memo(self)
        if "stacked" not in kept:
            kept["stacked"] = self._stacked_constraints()
        return kept["stacked"]

    def _stacked_constraints(self) -> StackedConstraints:
        n, r = self.n, self.r
        blocks, rhs = [], []
        if self.local_A is not None:
            B, b = np.asarray(self.local_A), np.asarray(self.local_b)
            q = B.shape[1]
            Al = np.zeros((n * q, n * r))
            for a in range(n):
                Al[a * q:(a + 1) * q, a * r:(a + 1) * r] = B[a]
            blocks.append(Al)
            rhs.append(b.reshape(-1))
        if self.coupling_A is not None:
            G, g = np.asarray(self.coupling_A), np.asarray(self.coupling_b)
            p = G.shape[1]
            Ac = np.zeros((self.num_coalitions * p, n * r))
            cc = np.zeros(self.num_coalitions * p)
            for i, members in enumerate(self.coalitions):
                for a in members:
                    Ac[i * p:(i + 1) * p, a * r:(a + 1) * r] = G[a]
                cc[i * p:(i + 1) * p] = g[list(members)].sum(axis=0)
            blocks.append(Ac)
            rhs.append(cc)
        A = np.concatenate(blocks, axis=0) if blocks else np.zeros((0, n * r))
        c = np.concatenate(rhs) if rhs else np.zeros(0)
        return StackedConstraints(A=A, c=c, n_local=n * self.q, q=self.q, p=self.p)

    def coalition_columns(self, i: int) -> np.ndarray:
        """Indices into ``vec(x)`` (length ``n r``) of coalition ``i``'s actions."""
        members = self.coalitions[i]
        return np.arange(members[0] * self.r, (members[-1] + 1) * self.r)

    def coalition_rows(self, i: int) -> np.ndarray:
        """Rows of :meth:`stacked_constraints` that involve coalition ``i`` (local, then coupling)."""
        rows = [np.arange(a * self.q, (a + 1) * self.q) for a in self.coalitions[i]]
        if self.p:
            rows.append(self.n * self.q + np.arange(i * self.p, (i + 1) * self.p))
        return np.concatenate(rows).astype(int)
