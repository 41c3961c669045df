"""Tuning: forward-mode gradients and sensitivities match finite differences; the loss is fair
to the problem's own gains; a diverged candidate is skipped, the gains revert and later steps
are halved; the result never breaks its peak limit on the held-out samples."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxne
from jaxne.batch._draws import MCConfig, sample_batch
from jaxne.scenarios import load
from jaxne.tune import tune
from jaxne.tune._loss import loss_and_gradient, training_loss

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"
CALM = MCConfig(amplitude=0.0, square_amplitude=0.0, noise_amplitude=0.0, mu_spread=0.0)  # samples alike


@pytest.mark.slow  # the same forward-mode identity as the sensitivity test, which stays in the default suite
def test_gradient_matches_central_differences():
    """Forward-mode d loss / d log-gains through tune's own compiled program equals central
    differences of its loss, to 1e-4 relative."""
    sc = load(TINY).replace(sign="tanh", epsilon=0.05)
    refs = {"effort": 1e4, "peak": 30.0, "tracking": 1.0}
    f = training_loss(sc, t1=0.2, config=MCConfig(), refs=refs, effort_weight=1.0, peak_weight=1.0)
    dists, mus = sample_batch(sc, jax.random.PRNGKey(0), [0], 0.2, MCConfig())
    theta = jnp.log(jnp.array([3.0, 13.0, 3.0, 19.0, 1.0]))  # the five gains (tune's program)
    grad, (val, _) = loss_and_gradient(f, theta, dists, mus)
    loss = lambda th: float(loss_and_gradient(f, th, dists, mus)[1][0])
    h = 1e-5
    fd = np.array([(loss(theta.at[k].add(h)) - loss(theta.at[k].add(-h))) / (2 * h) for k in range(5)])
    assert np.all(np.abs(fd[:4]) > 1e-8)  # every gain of the paper moves the loss (sigma: no
    assert abs(fd[4]) < 1e-12 and float(grad[4]) == 0.0  # coupling multiplier is positive yet)
    assert np.allclose(np.asarray(grad), fd, rtol=1e-4, atol=0.0), (grad, fd)
    # other references and weights: the same compiled program (nothing compiles)
    compiles = []
    listener = lambda event, duration, **kw: compiles.append(event) if "backend_compile" in event else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        g = training_loss(sc, t1=0.2, config=MCConfig(), refs={"effort": 2e4, "peak": 10.0,
                          "tracking": 3.0}, effort_weight=0.5, peak_weight=3.0)
        other = loss_and_gradient(g, theta, dists, mus)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert not compiles and float(other[1][0]) != float(val)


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


@pytest.mark.slow  # a 20-s guard run; the projection and guard logic are tested in test_tune_projection.py
def test_diverged_candidate_is_skipped_reverted_and_the_step_halved():
    sc = load(TINY)
    opt = _OneNaNStep(0.1)
    res = tune(sc, steps=5, batch=1, t1=0.2, heldout=2, progress=False, optimizer=opt, config=CALM,
               guard=False)  # this test is about the non-finite rule alone
    h = res.history
    logg = [np.log([r["gains"][k] for k in jaxne.dynamics.GAIN_NAMES]) for r in h]
    assert [r["skipped"] is None for r in h] == [True, True, False, True, True]
    assert "x0.5" in h[2]["skipped"] and np.all(np.isnan(logg[2]))  # the NaN candidate, skipped
    assert np.allclose(logg[3], logg[1], rtol=0, atol=1e-12)        # reverted to the last good one
    assert np.allclose(opt.clean[2], opt.clean[1], rtol=1e-10)      # same state, same gradient
    assert np.allclose(logg[4] - logg[3], 0.5 * opt.clean[2], rtol=1e-8, atol=1e-12)  # half a step
    assert np.allclose(logg[1] - logg[0], opt.clean[0], rtol=1e-8, atol=1e-12)        # a full step
    accepted = [r for r in h if r["skipped"] is None]
    assert len({r["loss"] for r in accepted}) > 1  # the choice was not trivial
    # the start and every finite result of an accepted step are candidates, scored on
    # validation samples (step 1's result is the NaN candidate: not one)
    cands = res.settings["candidates"]
    assert [c["step"] for c in cands] == [-1, 0, 3, 4]
    feasible = [c for c in cands if c["validation_peak"] <= res.settings["validation_peak_limit"]]
    best = min(feasible, key=lambda c: c["validation_loss"])
    assert res.settings["selected_step"] == best["step"] and res.gains.to_dict() == best["gains"]
    assert res.evaluation["tuned"]["peak_control"] <= res.peak_limit  # confirmed on held-out
    lo, hi = res.settings["heldout_sample_indices"]  # held out: two samples, never trained on
    vlo, vhi = res.settings["validation_sample_indices"]
    assert hi - lo == 2 and lo >= 5 * 1 and vhi - vlo == 2 and vlo >= hi


def test_default_loss_is_the_documented_formula():
    """(1/t1) int (t/t1) err^2 dt + w_e T_ref E(t1)/E_ref + w_p relu(peak/U - 1)^2, by hand."""
    from jaxne.tune._loss import DefaultLoss, default_loss, loss_parts

    ts = np.linspace(0.0, 2.0, 201)
    out = {"error": jnp.asarray(np.exp(-ts)), "effort": jnp.asarray(3.0 * ts), "peak_u": jnp.asarray(45.0)}
    refs = {"effort": 4.0, "peak": 30.0, "tracking": 0.5}
    track = np.sum(np.diff(ts) * 0.5 * ((ts * np.exp(-2 * ts))[1:] + (ts * np.exp(-2 * ts))[:-1])) / 2.0 / 2.0
    parts = [track, 0.1 * 0.5 * 6.0 / 4.0, 10.0 * (45.0 / 30.0 - 1.0) ** 2]
    got = np.asarray(loss_parts(out, jnp.asarray(ts), 2.0, refs, 0.1, 10.0))
    assert np.allclose(got, parts, rtol=1e-12)
    assert np.isclose(float(default_loss(out, jnp.asarray(ts), 2.0, refs, 0.1, 10.0)), sum(parts), rtol=1e-12)
    module = DefaultLoss(2.0, jnp.asarray(4.0), jnp.asarray(30.0), jnp.asarray(0.1), jnp.asarray(10.0),
                         jnp.asarray(0.5))
    assert np.isclose(float(module(out, jnp.asarray(ts))), sum(parts), rtol=1e-12)
    under = dict(out, peak_u=jnp.asarray(29.0))  # below the limit: no peak penalty
    assert np.isclose(float(default_loss(under, jnp.asarray(ts), 2.0, refs, 0.1, 10.0)),
                      track + 0.1 * 0.5 * 6.0 / 4.0, rtol=1e-12)


def test_the_problems_own_gains_pay_no_peak_penalty_on_any_heldout_sample():
    """The fair loss: the references come from the problem's gains on the held-out samples
    (mean effort and tracking, the largest peak), never from one sample applied to the others."""
    from jaxne.tune import evaluate_gains

    sc = load(TINY)
    # 2 samples at t1 = 0.5: the programs the sensitivity and peak-limit tests compile too
    ev, refs = evaluate_gains(sc, sc.gains, t1=0.5, samples=2, key=0)
    peaks = ev["peak_control_per_sample"]
    assert len(set(peaks)) == 2 and refs["peak"] == max(peaks)  # samples differ; the limit is the max
    assert ev["loss_parts"]["peak"] == 0.0 and ev["within_peak_limit"]
    track = ev["loss_parts"]["tracking"]
    assert np.isclose(refs["tracking"], track, rtol=1e-12)
    assert np.isclose(ev["loss_parts"]["effort"], 1e-2 * track, rtol=1e-12)  # 1 % of its own tracking
    # a limit below the problem's own peak charges it, sample by sample
    ev2, _ = evaluate_gains(sc, sc.gains, t1=0.5, samples=2, key=0, peak_limit=min(peaks))
    assert ev2["loss_parts"]["peak"] > 0 and not ev2["within_peak_limit"]


def test_sensitivities_match_central_differences_of_the_smooth_loss():
    """d q / d log p by forward mode equals central differences of the same smooth-sign loss,
    to 1e-3 relative, for every gain, sigma and loop parameter and every part of the loss."""
    from jaxne.tune import sensitivity
    from jaxne.tune._sensitivity import COLUMNS, PARAMETER_NAMES

    sc = load(TINY)
    _, refs = jaxne.tune.evaluate_gains(sc, sc.gains, t1=0.5, samples=2, key=0)
    refs = dict(refs, peak=0.8 * refs["peak"])  # an active hinge: the peak part is smooth, not 0
    s = sensitivity(sc, t1=0.5, samples=2, key=0, refs=refs, central="tanh", step=1e-4)
    assert s["parameters"] == list(PARAMETER_NAMES)
    for p in PARAMETER_NAMES:
        fwd, fd = s["forward_smooth"][p], s["central_tanh"][p]
        for q in COLUMNS:
            assert np.isclose(fwd[q], fd[q], rtol=1e-3, atol=1e-9 * max(1.0, abs(s["at"][q]))), (p, q, fwd[q], fd[q])
    moved = [p for p in PARAMETER_NAMES if abs(s["forward_smooth"][p]["loss"]) > 1e-6]
    assert set(moved) >= {"alpha", "beta", "gamma", "cost_scale"}, moved  # sigma: no active coupling yet


@pytest.mark.slow  # 36 s of compiling; the peak model's projection is tested in test_tune_projection.py, the held-out peak check below
def test_tuning_never_reports_gains_over_the_peak_limit():
    """A limit below the problem's own peak: the result is within it on the held-out samples,
    or there is no result and the note says why; never gains that break it."""
    sc = load(TINY)
    paper, _ = jaxne.tune.evaluate_gains(sc, sc.gains, t1=0.5, samples=2, key=0)
    for factor in (0.98, 0.3):
        limit = factor * paper["peak_control"]
        res = tune(sc, steps=3, batch=1, t1=0.5, heldout=2, progress=False, peak_limit=limit,
                   learning_rate=0.3, gains=("alpha", "sigma"))  # two gains: a cheaper peak model
        assert res.peak_limit == limit
        if res.gains is None:
            assert "peak control within" in res.evaluation["tuned"]["note"]
        else:
            assert res.evaluation["tuned"]["peak_control"] <= limit
    assert res.gains is None  # 0.3x the paper's peak: out of reach in 3 steps


class _UphillOnce:
    """The default optimizer, except that its second update is reversed and tripled: a long
    step uphill, which the guard must reject."""

    def __init__(self, lr):
        self.inner, self.calls = jaxne.tune._train.default_optimizer(lr), 0

    def init(self, params):
        return self.inner.init(params)

    def update(self, updates, state, params):
        out, state = self.inner.update(updates, state, params)
        self.calls += 1
        return (-3.0 * out if self.calls == 2 else out), state


@pytest.mark.slow  # a 16-s guard run; the limit and the projection stay in the default suite
def test_the_validation_guard_accepts_only_steps_the_exact_loop_agrees_with():
    """With the guard, a step stands only if the exact-sgn validation loss does not rise and
    the validation peak stays within the limit; a rejected step keeps the gains and halves the
    next step; the accepted candidates' validation losses never rise."""
    sc = load(TINY)
    paper, _ = jaxne.tune.evaluate_gains(sc, sc.gains, t1=0.2, samples=2, key=0)
    res = tune(sc, steps=5, batch=1, t1=0.2, heldout=2, progress=False, optimizer=_UphillOnce(0.3),
               peak_limit=1.3 * paper["peak_control"])
    h, cands = res.history, res.settings["candidates"]
    losses = [c["validation_loss"] for c in cands]
    assert all(b <= a for a, b in zip(losses, losses[1:])), losses
    assert all(c["validation_peak"] <= res.settings["validation_peak_limit"] for c in cands)
    rejected = [r for r in h if r.get("rejected")]
    assert rejected and rejected[0]["step"] == 1 and len(cands) >= 2  # the uphill step, and only it
    for r in rejected:
        nxt = next((q for q in h if q["step"] == r["step"] + 1), None)
        if nxt is not None:
            assert nxt["gains"] == r["gains"]  # gains kept
        assert "step length now x" in r["rejected"]
    assert res.settings["selected_step"] == cands[-1]["step"]  # the last accepted is the best


@pytest.mark.parametrize("kw, field", [({"learning_rate": 0.0}, "learning_rate"), ({"steps": -1}, "steps"),
                                       ({"batch": 0}, "batch"), ({"t1": 0.0}, "t1"),
                                       ({"t1": True}, "t1"), ({"t1": 1e12}, "t1 / save_every"),
                                       ({"gains": "alpha,omega"}, "gains"),
                                       ({"peak_limit": -1.0}, "peak_limit")])
def test_tune_refuses_bad_settings_naming_the_field(kw, field):
    with pytest.raises(jaxne.errors.ValidationError, match=field):
        tune(load(TINY), **kw)


@pytest.mark.slow  # the CLI tune verb runs in test_problem's every-verb test
def test_cli_tune_writes_gains_sensitivity_and_pareto(tmp_path, capsys):
    """`jaxne tune` with --gains, --set gains.sigma, --sensitivity and --pareto: every promised
    field and file, sigma read from TOML overrides, untuned gains kept, bad names refused."""
    import json

    from jaxne.cli import main

    out = tmp_path / "t"
    rc = main(["tune", str(TINY), "--steps", "0", "--batch", "1", "--t1", "0.5", "--heldout", "2",
               "--gains", "alpha,sigma", "--set", "gains.sigma=2.0", "--sensitivity",
               "--pareto", "2", "--quiet", "--out", str(out)])
    assert rc == 0
    doc = json.loads((out / "tuned_gains.json").read_text())
    assert set(doc["gains"]) == set(jaxne.dynamics.GAIN_NAMES)
    assert doc["gains"]["beta"] == 13.0 and doc["gains"]["kappa"] == 19.0  # not tuned
    for k in ("paper", "theory", "tuned"):
        assert {"heldout_loss", "time_to_1e-3", "peak_control"} <= set(doc["evaluation"][k])
    assert doc["evaluation"]["paper"]["gains"]["sigma"] == 2.0  # the --set value is the start
    paper_peak = doc["evaluation"]["paper"]["peak_control"]  # the default limit, + 0.1 %
    assert doc["peak_limit"] == paper_peak * (1 + jaxne.tune.PEAK_SLACK)
    assert doc["evaluation"]["tuned"]["peak_control"] <= doc["peak_limit"]
    assert doc["rollouts_used"]["total"] == sum(doc["rollouts_used"][k] for k in
                                                ("training", "validation", "heldout"))
    assert {"t1", "seed", "heldout_samples"} <= set(doc["settings"])
    sens = doc["sensitivity"]
    assert sens["parameters"] == list(jaxne.tune._sensitivity.PARAMETER_NAMES) and "central_exact" in sens
    front = json.loads((out / "pareto.json").read_text())
    assert [round(p["factor"], 6) for p in front["points"]] == [0.5, 3.0]
    for p in front["points"]:
        assert p["gains"] is None or p["peak_control"] <= p["peak_limit"]
    for f in ("tune_loss.png", "tune_gains.png", "sensitivity.png", "pareto.png", "sensitivity.json"):
        assert (out / f).stat().st_size > 0, f
    assert "| alpha |" in capsys.readouterr().out  # the sensitivity table
    assert main(["tune", str(TINY), "--gains", "alpha,omega", "--quiet", "--out", str(out)]) == 2
    assert "omega" in capsys.readouterr().err
