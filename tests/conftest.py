"""Shared test set-up: float64 (via import jaxne), hypothesis profiles, an independent NE solver.

Hypothesis runs derandomised by default, so the suite (and CI) sees the same cases every run,
and with a tenth of the examples (:func:`examples`); ``HYPOTHESIS_PROFILE=explore python -m
pytest`` draws the full counts of fresh random cases to hunt for new counterexamples; add any
it finds as an ``@example`` of the test.
"""

import atexit
import os
import shutil
import tempfile

# XLA's LLVM optimisation passes off for the suite (set before JAX starts its backend): the
# tests are bound by compilation, and this cuts the suite's CPU time by 14 % (measured on 2
# cores) while compiling the same programs. The one test against files written at the default
# level (test_realism's bit-for-bit check) runs that loop in a fresh process without it.
# JAXNE_TEST_XLA_OPT=default keeps XLA's default level everywhere.
if (os.environ.get("JAXNE_TEST_XLA_OPT") != "default"
        and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", "")):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()

import numpy as np
import pytest
from hypothesis import settings

import jaxne  # noqa: F401  (enables float64)
from jaxne.runtime import enable_compilation_cache

# One persistent compilation cache for the session and the processes its tests start (the CLI,
# the Monte Carlo workers): a program compiled once is not compiled again. A fresh folder per
# run unless JAXNE_CACHE_DIR is set, so a green run never depends on an earlier one.
if not os.environ.get("JAXNE_CACHE_DIR"):
    os.environ["JAXNE_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxne-test-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXNE_CACHE_DIR"], ignore_errors=True)
enable_compilation_cache()

settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "default")
settings.load_profile(PROFILE)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``--dist loadgroup``) each test file runs on one worker, so its tests
    share compiled programs; a test marked ``xdist_group("test_other")`` joins that file's
    worker instead (it compiles the same programs: same problem, horizon and batch)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.stem))


def examples(full: int, default: int | None = None) -> int:
    """``max_examples`` of a hypothesis test: ``full`` under the explore profile, else
    ``default`` (a tenth of ``full``, at least 5): the derandomised default run stays quick."""
    if PROFILE == "explore":
        return full
    return default if default is not None else max(5, full // 10)


def axis_box(game):
    """``(lower, upper)`` bounds on ``vec(x)`` from local constraints whose every row is a signed
    unit vector (``B = [I; -I]``, or the USV's 4 x 3 box on the position only); ``inf`` where a
    coordinate has no bound. Raises for any other polyhedron."""
    n, r = game.n, game.r
    lower, upper = np.full((n, r), -np.inf), np.full((n, r), np.inf)
    if game.q:
        B, b = np.asarray(game.local_A), np.asarray(game.local_b)
        for a in range(n):
            for row, rhs in zip(B[a], b[a]):
                k = np.flatnonzero(row)
                if len(k) != 1 or abs(abs(row[k[0]]) - 1.0) > 0:
                    raise NotImplementedError("extragradient_ne needs axis-aligned local rows")
                if row[k[0]] > 0:
                    upper[a, k[0]] = min(upper[a, k[0]], rhs)
                else:
                    lower[a, k[0]] = max(lower[a, k[0]], -rhs)
    return lower.reshape(-1), upper.reshape(-1)


def extragradient_ne(game, *, F=None, tol=1e-12, max_iter=200_000):
    """Independent NE solver: Korpelevich extragradient on the primal-dual VI.

    ``F`` is the pseudo-gradient as a function of ``vec(x)`` (default: the game's affine model
    at 0, exact for quadratic costs); pass one derived from the costs for non-quadratic games.

    Works for games whose local constraints are boxes with any rows missing (see
    :func:`axis_box`) and linear coupling constraints: the operator T(x, lam) = (F(x) + Ac^T
    lam, cc - Ac x) is monotone on box x R_+, and both projections are closed-form clips. Uses
    only numpy and the game's affine model, none of the oracle's code paths (cvxpy, clarabel,
    KKT QP, polishing).
    """
    n, r = game.n, game.r
    M, q = game.affine_model(np.zeros((n, r)))
    if F is None:
        F = lambda v: M @ v + q  # noqa: E731
    sc = game.stacked_constraints()
    lower, upper = axis_box(game)
    Ac, cc = sc.A[sc.n_local:], sc.c[sc.n_local:]
    L = np.linalg.norm(np.block([[M, Ac.T], [-Ac, np.zeros((len(cc), len(cc)))]]), 2)
    tau = 0.9 / L
    x, lam = np.clip(np.zeros(n * r), lower, upper), np.zeros(len(cc))
    for it in range(max_iter):
        xh = np.clip(x - tau * (F(x) + Ac.T @ lam), lower, upper)
        lh = np.maximum(lam - tau * (cc - Ac @ x), 0.0)
        xn = np.clip(x - tau * (F(xh) + Ac.T @ lh), lower, upper)
        ln = np.maximum(lam - tau * (cc - Ac @ xh), 0.0)
        step = np.linalg.norm(xn - x) + np.linalg.norm(ln - lam)
        x, lam = xn, ln
        if step < tol * (1 + np.linalg.norm(x)):
            return x.reshape(n, r), lam, it
    raise RuntimeError(f"extragradient did not converge (last step {step:.2e})")


@pytest.fixture
def independent_solver():
    return extragradient_ne


def fd_pseudo_jacobian(game, x, h=1.0):
    """``dF/dx`` at ``x`` from cost values alone (no autodiff): mixed central second differences
    of each coalition's mean cost, ``(J(+,+) - J(+,-) - J(-,+) + J(-,-)) / 4h^2``. Exact (to
    rounding) for quadratic costs at any ``h``; an independent check of jaxne's certificates."""
    import jax
    import jax.numpy as jnp

    n, r = game.n, game.r
    nr = n * r
    v = np.asarray(x, dtype=float).reshape(-1)
    owner = np.repeat(np.repeat(np.arange(len(game.coalitions)), [len(c) for c in game.coalitions]), r)
    E = np.eye(nr) * h
    a, b = np.meshgrid(np.arange(nr), np.arange(nr), indexing="ij")
    pts = np.stack([v + E[a] + E[b], v + E[a] - E[b], v - E[a] + E[b], v - E[a] - E[b]], axis=2)

    def means(w):
        J = game.cost(w.reshape(n, r))
        return jnp.stack([J[jnp.asarray(c)].mean() for c in game.coalitions])

    vals = np.asarray(jax.jit(jax.vmap(means))(jnp.asarray(pts.reshape(-1, nr)))).reshape(nr, nr, 4, -1)
    mixed = (vals[:, :, 0] - vals[:, :, 1] - vals[:, :, 2] + vals[:, :, 3]) / (4 * h * h)
    return mixed[np.arange(nr), :, owner]  # row k: the coalition that owns coordinate k


class PointMass(jaxne.plants.ELPlant):
    """``m x'' = u + d`` in one coordinate (``E = m``, ``C = 0``, ``D = 0``): a linear plant, so
    a growing reference grows the state without the plant itself failing numerically."""

    def __init__(self, m=1.0):
        import jax.numpy as jnp

        self.mu = {"m": jnp.asarray(float(m))}

    @property
    def dof(self) -> int:
        return 1

    def inertia(self, x, mu):
        import jax.numpy as jnp

        return mu["m"] * jnp.eye(1)

    def coriolis(self, x, xd, mu):
        import jax.numpy as jnp

        return jnp.zeros((1, 1))

    def d_term(self, x, xd, y, mu):
        import jax.numpy as jnp

        return jnp.zeros(1)


def point_mass_problem(weight: float, t1: float = 60.0):
    """Four point masses in two coalitions, every cost ``weight ||x_a||^2``: ``weight > 0`` is
    strongly monotone (NE at 0), ``weight < 0`` concave (the loop diverges exponentially)."""
    import jax.numpy as jnp

    game = jaxne.CoalitionGame([[0, 1], [2, 3]], lambda x: weight * jnp.sum(x ** 2, axis=1), action_dim=1)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    return jaxne.Problem(game, PointMass(), [pair, pair], ring, np.array([[1.0], [-0.5], [0.3], [0.8]]),
                         loop=jaxne.LoopOptions(eta0="x0", estimates0="eta0", mu_hat0="plant"),
                         options=jaxne.SimulationOptions(save_every=0.5), t1=t1)
