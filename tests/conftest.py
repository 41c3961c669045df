"""Shared test set-up: float64 (via import jaxne), hypothesis profiles, an independent NE solver.

Hypothesis runs derandomised by default, so the suite (and CI) sees the same cases every run;
``HYPOTHESIS_PROFILE=explore python -m pytest`` draws fresh random cases to hunt for new
counterexamples; add any it finds as an ``@example`` of the test.
"""

import os

import numpy as np
import pytest
from hypothesis import settings

import jaxne  # noqa: F401  (enables float64)

settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


def extragradient_ne(game, *, tol=1e-12, max_iter=200_000):
    """Independent NE solver: Korpelevich extragradient on the primal-dual VI.

    Works for games with box local constraints (B = [I; -I]) and linear coupling
    constraints: the operator T(x, lam) = (F(x) + Ac^T lam, cc - Ac x) is monotone on
    box x R_+, and both projections are closed-form clips. Uses only numpy and the game's
    affine model, none of the oracle's code paths (cvxpy, clarabel, KKT QP, polishing).
    """
    n, r = game.n, game.r
    M, q = game.affine_model(np.zeros((n, r)))
    sc = game.stacked_constraints()
    if game.q:
        b = np.asarray(game.local_b)
        upper, lower = b[:, :r].reshape(-1), -b[:, r:].reshape(-1)
    else:
        upper, lower = np.full(n * r, np.inf), np.full(n * r, -np.inf)
    Ac, cc = sc.A[sc.n_local:], sc.c[sc.n_local:]
    L = np.linalg.norm(np.block([[M, Ac.T], [-Ac, np.zeros((len(cc), len(cc)))]]), 2)
    tau = 0.9 / L
    x, lam = np.clip(np.zeros(n * r), lower, upper), np.zeros(len(cc))
    for it in range(max_iter):
        xh = np.clip(x - tau * (M @ x + q + Ac.T @ lam), lower, upper)
        lh = np.maximum(lam - tau * (cc - Ac @ x), 0.0)
        xn = np.clip(x - tau * (M @ xh + q + Ac.T @ lh), lower, upper)
        ln = np.maximum(lam - tau * (cc - Ac @ xh), 0.0)
        step = np.linalg.norm(xn - x) + np.linalg.norm(ln - lam)
        x, lam = xn, ln
        if step < tol * (1 + np.linalg.norm(x)):
            return x.reshape(n, r), lam, it
    raise RuntimeError(f"extragradient did not converge (last step {step:.2e})")


@pytest.fixture
def independent_solver():
    return extragradient_ne
