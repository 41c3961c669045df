"""Tuning: forward-mode gradients match finite differences; divergent steps are skipped."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxne.montecarlo import MCConfig, sample_batch
from jaxne.scenarios import load
from jaxne.tune import training_loss, tune


def test_gradient_matches_central_differences():
    sc = load("usv-monotone").replace(sign="tanh", epsilon=0.05)
    cfg = MCConfig()
    refs = {"effort": 1e8, "peak": 3000.0}
    f = training_loss(sc, t1=0.4, config=cfg, refs=refs, effort_weight=1.0, peak_weight=1.0)
    dists, mus = sample_batch(sc, jax.random.PRNGKey(0), [0], 0.4, cfg)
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


def test_cli_tune_writes_tuned_gains_and_run_uses_them(tmp_path):
    import json

    from jaxne.cli import main

    rc = main(["tune", "usv-monotone", "--steps", "1", "--batch", "1", "--t1", "0.2",
               "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    doc = json.loads((tmp_path / "tuned_gains.json").read_text())
    assert set(doc["gains"]) == {"alpha", "beta", "gamma", "kappa"}
    for k in ("paper", "theory", "tuned"):
        for field in ("heldout_loss", "time_to_1e-3", "peak_control"):
            assert field in doc["evaluation"][k]
    assert (tmp_path / "tune_loss.png").exists() and (tmp_path / "tune_gains.png").exists()
    run_out = tmp_path / "run"
    assert main(["run", "usv-monotone", "--t1", "0.5", "--out", str(run_out), "--quiet",
                 "--gains", str(tmp_path / "tuned_gains.json")]) == 0
    summary = json.loads((run_out / "summary.json").read_text())
    assert np.allclose([summary["gains"][k] for k in "alpha beta gamma kappa".split()],
                       [doc["gains"][k] for k in "alpha beta gamma kappa".split()])
    bad = tmp_path / "bad.json"
    bad.write_text('{"gains": {"alpha": 1}}')
    assert main(["run", "usv-monotone", "--t1", "0.5", "--gains", str(bad), "--quiet"]) == 2
