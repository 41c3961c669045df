"""The coarse global phase of tuning (``jaxne.tune._global``) and the trust region of the
gradient phase: on a synthetic loss whose minimum lies far from the start, where the smooth
model's gradient points elsewhere, the global phase finds it and the gradient phase alone
does not; the batched validation scoring is ``evaluate_gains`` candidate by candidate; a
run records every proposal (``steps``) with its verdict."""

import math
import pathlib
import sys
import types

import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne.tune import TuneOptions, _global, _train
from jaxne.tune._global import DESIGN_FACTORS, PER_CALL, POLL_STEP, design, poll

NAMES = ("alpha", "beta", "gamma", "kappa", "sigma")
THETA0 = np.log([3.0, 13.0, 3.0, 19.0, 1.0])  # the paper's gains
FAR = THETA0 + np.log([12.0, 4.0, 1.0, 1.0, 1.0])  # alpha 36, beta 52: far from the start
NEAR = THETA0 + np.array([-0.2, 0.2, 0.0, 0.0, 0.0])  # where the smooth model's minimum is


def _smooth(th):
    """The training model: a bowl around NEAR; it does not see the far basin (as the smooth
    sign's loss need not see what the exact loop does)."""
    return 0.5 + 0.02 * float(np.sum((np.asarray(th) - NEAR) ** 2))


def _exact(th):
    """The validation loss: the bowl, and a wide basin around FAR that is nearly flat at the
    start (its share of the loss there is 0.45 exp(-4.0) = 0.008)."""
    r2 = float(np.sum((np.asarray(th) - FAR) ** 2))
    return _smooth(th) - 0.45 * math.exp(-r2 / 2.0)


def _ev(gains: dict) -> dict:
    th = np.log([gains[k] for k in NAMES])
    return {"heldout_loss": _exact(th), "peak_control": 1.0, "peak_control_per_sample": [1.0, 1.0],
            "finite": True, "within_peak_limit": True, "gains": dict(gains)}


class _Synthetic(_train._Tuning):
    def validate(self, gains):
        self.used["validation"] += self.validation
        return _ev(gains)


def _walk(monkeypatch, global_budget: int, steps: int = 25):
    """The real walk of ``jaxne.tune.tune`` (global phase, gradient steps, guard, trust region)
    on the synthetic losses: the minibatch gradient is the smooth model's, every validation
    score (the global phase's batched ones included) the exact loss's."""
    grad = lambda th: 0.04 * (np.asarray(th) - NEAR)
    monkeypatch.setattr(_train, "sample_batch", lambda *a, **k: (None, None))
    monkeypatch.setattr(_train, "loss_and_gradient",
                        lambda f, th, d, m: (jnp.asarray(grad(th)), (_smooth(th), 1.0)))
    monkeypatch.setattr(_global, "evaluate_many",
                        lambda problem, gains, **kw: [_ev(g.to_dict()) for g in gains])
    opts = TuneOptions(steps=steps, heldout=2, global_budget=global_budget)
    problem = types.SimpleNamespace(gains=jaxne.Gains())
    start = _ev(problem.gains.to_dict())
    run = _Synthetic(problem, opts, {"key": 0, "t1": 1.0, "config": None}, {"peak": 2.0},
                     {"peak": 2.0}, start, start, np.array([2.0, 2.0]), 1.0,
                     used={"heldout": 2, "validation": 2, "training": 0})
    return run, _train._walk(run, _train.default_optimizer(opts.learning_rate), progress=False)


def test_the_global_phase_reaches_a_far_minimum_the_gradient_phase_alone_misses(monkeypatch):
    start = _exact(THETA0)
    run, w = _walk(monkeypatch, global_budget=40)
    assert w.best_val < 0.3 < 0.45 < start               # into the far basin
    assert np.linalg.norm(np.asarray(w.theta) - FAR) < 1.0
    g = [r for r in w.steps if r["phase"] == "global"]
    assert 0 < len(g) <= 40 and any(r["accepted"] for r in g)
    assert run.used["global_phase"] == run.used["global_phase"] // (PER_CALL * 2) * PER_CALL * 2
    # the start and every point the search moved through are candidates, losses falling
    cands = w.candidates
    assert cands[0]["step"] == -1 and str(cands[1]["step"]).startswith("global-")
    losses = [c["validation"]["heldout_loss"] for c in cands]
    assert all(b <= a for a, b in zip(losses, losses[1:]))
    # the gradient phase alone (same steps, same guard, same trust region) stays near the
    # smooth model's minimum: the far basin is out of its sight
    _, alone = _walk(monkeypatch, global_budget=0)
    assert alone.best_val > 0.45 and np.linalg.norm(np.asarray(alone.theta) - NEAR) < 0.3
    assert not [r for r in alone.steps if r["phase"] == "global"]


def test_where_the_design_finds_nothing_the_phase_costs_one_design(monkeypatch):
    """A start at the exact loss's minimum: generation 0 (3 d + 1 = 16 candidates, two calls)
    and nothing else; the walk starts where it was."""
    monkeypatch.setattr(sys.modules[__name__], "FAR", THETA0)
    monkeypatch.setattr(sys.modules[__name__], "NEAR", THETA0)
    run, w = _walk(monkeypatch, global_budget=40, steps=0)
    g = [r for r in w.steps if r["phase"] == "global"]
    assert len(g) == 3 * 5 + 1 and not any(r["accepted"] for r in g)
    assert {r["verdict"] for r in g} == {"loss_not_lower"}
    assert run.used["global_phase"] == 2 * PER_CALL * 2 and np.allclose(w.theta, THETA0)
    assert [c["step"] for c in w.candidates] == [-1]


def test_design_and_poll_are_the_documented_candidates():
    th = np.log([3.0, 13.0])
    d = design(th)
    assert len(d) == 3 * 2 + 1 and np.allclose(d[-1], th + math.log(3.0))
    assert np.allclose(np.exp(d[1] - th), [1.0, DESIGN_FACTORS[0]])
    rng = np.random.default_rng(0)
    g = poll(th, POLL_STEP, [1, 0], rng, first=th + 1.0)  # 1 + 4 axis points, 3 more: 8
    assert len(g) == PER_CALL and np.allclose(g[0], th + 1.0)
    assert np.allclose(g[1] - th, [0.0, POLL_STEP]) and np.allclose(g[4] - th, [-POLL_STEP, 0.0])
    assert np.allclose(np.linalg.norm(np.array(g[5:]) - th, axis=1), POLL_STEP)
    assert np.allclose(g[5] + g[6], 2 * th)  # mirrored


def test_batched_validation_scores_are_evaluate_gains_candidate_by_candidate():
    from jaxne.scenarios import load
    from jaxne.tune._loss import evaluate_gains, evaluate_many

    sc = load(pathlib.Path(__file__).with_name("data") / "tiny.toml")
    _, refs = evaluate_gains(sc, sc.gains, t1=0.5, samples=2, key=0)
    gains = [jaxne.Gains(alpha=a, beta=b) for a, b in ((3.0, 13.0), (1.0, 13.0), (9.0, 40.0))]
    many = evaluate_many(sc, gains, t1=0.5, refs=refs, samples=2, key=0, per_call=2)  # padded
    for g, m in zip(gains, many):
        one, _ = evaluate_gains(sc, g, t1=0.5, samples=2, key=0, refs=refs)
        assert m["gains"] == one["gains"]
        assert np.allclose(m["loss_per_sample"], one["loss_per_sample"], rtol=1e-9, atol=0)
        assert np.allclose(m["peak_control_per_sample"], one["peak_control_per_sample"], rtol=1e-9)
    with pytest.raises(jaxne.errors.ValidationError, match="refs"):
        evaluate_many(sc, gains, t1=0.5, refs={"effort": None, "peak": 1.0})


@pytest.mark.parametrize("bad", [-1, 2.5, True, "40"])
def test_a_bad_global_budget_is_refused_naming_the_field(bad):
    with pytest.raises(jaxne.errors.ValidationError, match="tune.global_budget"):
        TuneOptions(global_budget=bad)


def test_a_tuning_run_writes_every_proposal_with_its_verdict(tmp_path):
    """``tuned_gains.json`` keeps its fields and gains ``steps``: every proposal of the global
    and the gradient phase, proposed gains, accepted or not, and why."""
    import json

    from jaxne.scenarios import load
    from jaxne.tune import TuneStudy, write

    sc = load(pathlib.Path(__file__).with_name("data") / "tiny.toml")
    res = jaxne.tune.tune(sc, steps=2, batch=1, t1=0.2, heldout=2, params="alpha,sigma",
                          global_budget=8, progress=False)
    phases = [s["phase"] for s in res.steps]
    assert phases.count("global") == 7 and phases.count("gradient") == 2  # 3 d + 1 = 7 designs
    for s in res.steps:
        assert {"phase", "proposed", "accepted", "verdict", "reason"} <= set(s)
        assert s["accepted"] == (s["verdict"] == "accepted") and s["reason"]
    assert res.settings["global_phase"]["scored"] == 7 and res.settings["global_budget"] == 8
    assert res.rollouts_used["global_phase"] == PER_CALL * 2  # one padded call of 8 x 2 samples
    write(TuneStudy(sc, res), tmp_path)
    doc = json.loads((tmp_path / "tuned_gains.json").read_text())
    assert {"gains", "evaluation", "peak_limit", "rollouts_used", "settings", "history",
            "steps", "provenance"} <= set(doc) and len(doc["steps"]) == 9


def test_from_gains_over_the_limit_the_projected_step_restores_them(monkeypatch):
    """As on coupled-arms: the start breaks one validation sample's limit by 3.2 %, the loss
    falls as alpha rises, which raises that peak; gamma lowers it. Once the peak model is
    measured (at the first rejection), the projected step restores the limit although the
    optimiser's step has been halved to less than the restoration needs."""
    G = np.array([[0.28, 0.0, 0.47, 0.0, 0.0]])  # d log peak / d log gain (coupled-arms' sample 3)
    logpeak = lambda th: math.log(1.032) + float(G[0] @ (np.asarray(th) - THETA0))

    def ev(gains):
        th = np.log([gains[k] for k in NAMES])
        p = math.exp(logpeak(th))
        return {"heldout_loss": 0.5 - 0.1 * float(th[0] - THETA0[0]), "peak_control": p,
                "peak_control_per_sample": [p], "finite": True, "within_peak_limit": p <= 1.0,
                "gains": dict(gains)}

    class Run(_train._Tuning):
        def validate(self, gains):
            return ev(gains)

    monkeypatch.setattr(_train, "sample_batch", lambda *a, **k: (None, None))
    monkeypatch.setattr(_train, "loss_and_gradient", lambda f, th, d, m: (
        jnp.asarray([-0.1, 0.0, 0.0, 0.0, 0.0]), (0.5, 1.0)))
    monkeypatch.setattr(_train, "peak_model", lambda *a, **k: G.copy())
    opts = TuneOptions(steps=4, heldout=2, global_budget=0)
    problem = types.SimpleNamespace(gains=jaxne.Gains())
    start = ev(problem.gains.to_dict())
    assert not start["within_peak_limit"]
    run = Run(problem, opts, {"key": 0, "t1": 1.0, "config": None}, {"peak": 1.0}, {"peak": 1.0},
              start, start, np.array([1.0]), 1.0, used={"heldout": 2, "validation": 2, "training": 0})
    w = _train._walk(run, _train.default_optimizer(opts.learning_rate), progress=False)
    verdicts = [s["verdict"] for s in w.steps]
    assert verdicts[0] == "peak_over_limit" and "accepted" in verdicts[1:2], verdicts
    taken = [s for s in w.steps if s["accepted"]]
    assert all(s["validation_peak"] <= 1.0 for s in taken) and taken[0]["length"] > 0.05
    assert w.candidates[-1]["validation"]["within_peak_limit"]
