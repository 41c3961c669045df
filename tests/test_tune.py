"""Tuning: forward-mode gradients match finite differences; divergent steps are skipped."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxne.montecarlo import MCConfig
from jaxne.scenarios import load
from jaxne.tune import _inputs, training_loss, tune


def test_gradient_matches_central_differences():
    sc = dataclasses.replace(load("usv-monotone"), sign="tanh", epsilon=0.05)
    cfg = MCConfig()
    refs = {"effort": 1e8, "peak": 3000.0}
    f = training_loss(sc, t1=0.4, config=cfg, refs=refs, effort_weight=1.0, peak_weight=1.0)
    dists, mus = _inputs(sc, jax.random.PRNGKey(0), [0], 0.4, cfg)
    theta = jnp.log(jnp.array([3.0, 13.0, 3.0, 19.0]))
    grad, val = jax.jit(jax.jacfwd(f, has_aux=True))(theta, dists, mus)
    loss = jax.jit(lambda th: f(th, dists, mus)[0])
    h = 1e-4
    fd = np.array([(loss(theta.at[k].add(h)) - loss(theta.at[k].add(-h))) / (2 * h) for k in range(4)])
    assert np.all(np.isfinite(np.asarray(grad))) and np.abs(grad).max() > 0
    assert np.allclose(np.asarray(grad), fd, rtol=1e-3, atol=1e-3 * np.abs(fd).max())


def test_divergent_candidate_is_skipped_not_propagated():
    sc = load("usv-monotone")

    def exploding(out, ts):  # a user loss that is non-finite whenever kappa grows
        return jnp.where(out["effort"][-1] > 0, jnp.nan, 0.0)

    res = tune(sc, loss=exploding, steps=2, batch=1, t1=0.2, heldout=1, progress=False)
    assert all(h["skipped"] and "non-finite" in h["skipped"] for h in res.history)
    got, start = res.gains.to_dict(), sc.gains.to_dict()
    assert all(np.isclose(got[k], start[k], rtol=1e-12) for k in start)  # exp(log(g)) rounding only
