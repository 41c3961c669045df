"""Tuning: forward-mode gradients match finite differences; a diverged candidate is skipped, the
gains revert and later steps are halved; the best accepted candidate is returned."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxne
from jaxne.montecarlo import MCConfig, sample_batch
from jaxne.scenarios import load
from jaxne.tune import loss_and_gradient, training_loss, tune

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"
CALM = MCConfig(amplitude=0.0, square_amplitude=0.0, noise_amplitude=0.0, mu_spread=0.0)  # samples alike


def test_gradient_matches_central_differences():
    """Forward-mode d loss / d log-gains through tune's own compiled program equals central
    differences of its loss, to 1e-4 relative."""
    sc = load(TINY).replace(sign="tanh", epsilon=0.05)
    refs = {"effort": 1e4, "peak": 30.0}
    f = training_loss(sc, t1=0.2, config=MCConfig(), refs=refs, effort_weight=1.0, peak_weight=1.0)
    dists, mus = sample_batch(sc, jax.random.PRNGKey(0), [0], 0.2, MCConfig())
    theta = jnp.log(jnp.array([3.0, 13.0, 3.0, 19.0]))
    grad, val = loss_and_gradient(f, theta, dists, mus)
    loss = lambda th: float(loss_and_gradient(f, th, dists, mus)[1])
    h = 1e-5
    fd = np.array([(loss(theta.at[k].add(h)) - loss(theta.at[k].add(-h))) / (2 * h) for k in range(4)])
    assert np.all(np.abs(fd) > 1e-8)  # every gain moves the loss
    assert np.allclose(np.asarray(grad), fd, rtol=1e-4, atol=0.0), (grad, fd)
    # other references and weights: the same compiled program (nothing compiles)
    compiles = []
    listener = lambda event, duration, **kw: compiles.append(event) if "backend_compile" in event else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        g = training_loss(sc, t1=0.2, config=MCConfig(), refs={"effort": 2e4, "peak": 10.0},
                          effort_weight=0.5, peak_weight=3.0)
        other = loss_and_gradient(g, theta, dists, mus)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert not compiles and float(other[1]) != float(val)


class _OneNaNStep:
    """adam, except that the first update it makes from the second parameter vector it sees is
    NaN: the candidate after that step diverges. Records every clean update."""

    def __init__(self, lr):
        self.inner, self.seen, self.clean, self.poisoned = optax.adam(lr), [], [], False

    def init(self, params):
        return self.inner.init(params)

    def update(self, updates, state, params):
        out, state = self.inner.update(updates, state, params)
        self.clean.append(np.asarray(out))
        if not any(np.array_equal(np.asarray(params), s) for s in self.seen):
            self.seen.append(np.asarray(params))
        if len(self.seen) == 2 and not self.poisoned:
            self.poisoned = True
            return out * jnp.nan, state
        return out, state


def test_diverged_candidate_is_skipped_reverted_and_the_step_halved():
    sc = load(TINY)
    opt = _OneNaNStep(0.1)
    res = tune(sc, steps=5, batch=1, t1=0.2, heldout=2, progress=False, optimizer=opt, config=CALM)
    h = res.history
    logg = [np.log([r["gains"][k] for k in ("alpha", "beta", "gamma", "kappa")]) for r in h]
    assert [r["skipped"] is None for r in h] == [True, True, False, True, True]
    assert "x0.5" in h[2]["skipped"] and np.all(np.isnan(logg[2]))  # the NaN candidate, skipped
    assert np.allclose(logg[3], logg[1], rtol=0, atol=1e-12)        # reverted to the last good one
    assert np.allclose(opt.clean[2], opt.clean[1], rtol=1e-10)      # same state, same gradient
    assert np.allclose(logg[4] - logg[3], 0.5 * opt.clean[2], rtol=1e-8, atol=1e-12)  # half a step
    assert np.allclose(logg[1] - logg[0], opt.clean[0], rtol=1e-8, atol=1e-12)        # a full step
    accepted = [r for r in h if r["skipped"] is None]
    best = min(accepted, key=lambda r: r["loss"])
    assert res.gains.to_dict() == best["gains"] and res.settings["selected_step"] == best["step"]
    assert len({r["loss"] for r in accepted}) > 1  # the choice was not trivial
    lo, hi = res.settings["heldout_sample_indices"]  # held out: two samples, never trained on
    assert hi - lo == 2 and lo >= 5 * 1



def test_default_loss_is_the_documented_formula():
    """(1/t1) int (t/t1) err^2 dt + w_e E(t1)/E_ref + w_p relu(peak/peak_ref - 1)^2, by hand."""
    from jaxne.tune import DefaultLoss, default_loss

    ts = np.linspace(0.0, 2.0, 201)
    out = {"error": jnp.asarray(np.exp(-ts)), "effort": jnp.asarray(3.0 * ts), "peak_u": jnp.asarray(45.0)}
    refs = {"effort": 4.0, "peak": 30.0}
    track = np.sum(np.diff(ts) * 0.5 * ((ts * np.exp(-2 * ts))[1:] + (ts * np.exp(-2 * ts))[:-1])) / 2.0 / 2.0
    expect = track + 0.1 * 6.0 / 4.0 + 10.0 * (45.0 / 30.0 - 1.0) ** 2
    assert np.isclose(float(default_loss(out, jnp.asarray(ts), 2.0, refs, 0.1, 10.0)), expect, rtol=1e-12)
    module = DefaultLoss(2.0, jnp.asarray(4.0), jnp.asarray(30.0), jnp.asarray(0.1), jnp.asarray(10.0))
    assert np.isclose(float(module(out, jnp.asarray(ts))), expect, rtol=1e-12)
    under = dict(out, peak_u=jnp.asarray(29.0))  # below the reference peak: no peak penalty
    assert np.isclose(float(default_loss(under, jnp.asarray(ts), 2.0, refs, 0.1, 10.0)),
                      track + 0.1 * 6.0 / 4.0, rtol=1e-12)


@pytest.mark.parametrize("kw, field", [({"learning_rate": 0.0}, "learning_rate"), ({"steps": -1}, "steps"),
                                       ({"batch": 0}, "batch"), ({"t1": 0.0}, "t1")])
def test_tune_refuses_bad_settings_naming_the_field(kw, field):
    with pytest.raises(jaxne.errors.ValidationError, match=field):
        tune(load(TINY), **kw)
