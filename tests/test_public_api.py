"""The public API after the list was cut to what a user needs: the batch layer as one object
that composes to what Monte Carlo computes, the scoring keywords checked in one place, the
simulate forms, and the names that left the list still working where they were."""

import pathlib
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne.montecarlo import montecarlo
from jaxne.scenarios import load

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"


def test_batch_of_a_problem_rolls_out_what_montecarlo_does():
    """``Batch.of`` + ``sample_batch`` + ``Batch.rollout`` (the public batch layer) give Monte
    Carlo's per-sample errors and efforts on the same samples: the verb is that composition."""
    pr = load(TINY)
    res = montecarlo(pr, 3, 7, t1=0.3, progress=False)
    b = jaxne.batch.Batch.of(pr, 0.3)
    assert b.t1 == 0.3 and np.allclose(np.asarray(b.ts), res.ts)
    dists, mus = jaxne.batch.sample_batch(pr, jax.random.PRNGKey(7), np.arange(3), 0.3)
    out = b.rollout(pr.gains, dists, mus, streams=jnp.arange(3, dtype=jnp.uint32))
    np.testing.assert_allclose(np.asarray(out["error"]), res.error, rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.asarray(out["effort"]), res.effort, rtol=1e-12, atol=0)
    # a different gain set changes the batch's result (the check can fail)
    other = b.rollout(jaxne.Gains(alpha=2 * float(pr.gains.alpha)), dists, mus,
                      streams=jnp.arange(3, dtype=jnp.uint32))
    assert not np.allclose(np.asarray(other["error"]), res.error)


@pytest.mark.parametrize("field, value, match", [
    ("t1", -1.0, "t1"), ("samples", 0, "samples"), ("first", -3, "first"),
    ("sign", "soft", "sign"), ("effort_weight", float("nan"), "effort_weight"),
    ("peak_limit", 0.0, "peak_limit"), ("key", "seven", "key"), ("horizon", 1.0, "horizon: unknown keyword"),
    ("key", np.array([1, 2, 3]), "key"), ("key", np.float64(1.5), "key"), ("t1", None, "t1"),
])
def test_scoring_keywords_are_checked_before_any_rollout(field, value, match):
    pr = load(TINY)
    kw = {"t1": 0.2, field: value}
    with pytest.raises(jaxne.errors.ValidationError, match=match):
        jaxne.tune.evaluate_gains(pr, pr.gains, **kw)
    with pytest.raises(jaxne.errors.ValidationError, match=match):
        jaxne.tune.sensitivity(pr, **kw)


def test_peak_slack_is_an_option_checked_like_the_others():
    assert jaxne.tune.TuneOptions().peak_slack == 1e-3 == jaxne.tune.PEAK_SLACK
    with pytest.raises(jaxne.errors.ValidationError, match="tune.peak_slack"):
        jaxne.tune.TuneOptions(peak_slack=-0.1)


def test_simulate_forms_and_their_errors():
    pr = load(TINY)
    a = jaxne.simulate(pr, 0.2, progress=False)
    b = jaxne.simulate(pr, t1=0.2, progress=False)
    c = jaxne.simulate(pr.game, pr.plants, pr.coalition_graphs, pr.global_graph, pr.x0, 0.2,
                       gains=pr.gains, disturbance=pr.disturbance, loop=pr.loop, options=pr.options,
                       progress=False)
    d = jaxne.simulate(pr.game, pr.plants, pr.coalition_graphs, global_graph=pr.global_graph,
                       x0=pr.x0, t1=0.2, gains=pr.gains, disturbance=pr.disturbance, loop=pr.loop,
                       options=pr.options, progress=False)
    for t in (b, c, d):
        np.testing.assert_array_equal(np.asarray(t.x), np.asarray(a.x))
    with pytest.raises(jaxne.errors.ValidationError, match="t1: given twice"):
        jaxne.simulate(pr, 0.2, t1=0.3, progress=False)
    with pytest.raises(jaxne.errors.ValidationError, match="positional arguments"):
        jaxne.simulate(pr, 0.2, 0.3, progress=False)
    with pytest.raises(jaxne.errors.ValidationError, match="sgin"):
        jaxne.simulate(pr, 0.2, sgin="tanh", progress=False)


def test_names_that_left_the_list_still_work():
    pr = load(TINY)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # unlisted, not deprecated
        assert jaxne.load_trajectory.__name__ == "load_trajectory"
        s1, s2 = jaxne.disturbances.paper_disturbance(4), jaxne.disturbances.Sinusoids.paper(4)
        for f in ("amplitude", "frequency", "phase"):
            np.testing.assert_array_equal(np.asarray(getattr(s1, f)), np.asarray(getattr(s2, f)))
        study = jaxne.tune.TuneStudy(sensitivity={"parameters": [], "values": {},
                                                  "forward_smooth": {}})
        assert jaxne.tune.table(study) == study.table()
        margins = jaxne.equilibrium.slater_margins(pr.game)
        got = jaxne.check_assumptions(pr.game, pr.x0)["assumption_3_slater"]["margins"]
        assert margins == pytest.approx(got)
        assert isinstance(jaxne.equilibrium.CLARABEL_SETTINGS, dict)
    for gone in ("load_trajectory", "slater_margins", "paper_disturbance", "CLARABEL_SETTINGS",
                 "PEAK_SLACK", "table", "setup", "batch_rollout"):
        assert all(gone not in m.__all__ for m in (jaxne, jaxne.equilibrium,
                                                                 jaxne.disturbances, jaxne.tune,
                                                                 jaxne.batch))


def test_trajectory_load_reads_what_save_wrote(tmp_path):
    pr = load(TINY)
    traj = jaxne.simulate(pr, 0.2, progress=False)
    traj.save(tmp_path / "t.nc", pr.game)
    back = jaxne.Trajectory.load(tmp_path / "t.nc")
    np.testing.assert_array_equal(np.asarray(back.x), np.asarray(traj.x))
    with pytest.raises(jaxne.errors.ValidationError, match="t.nc"):
        jaxne.Trajectory.load(tmp_path / "missing" / "t.nc")


def test_sensitivity_refuses_what_it_would_not_use():
    pr = load(TINY)
    for kw, match in (({"central": "soft"}, "central"), ({"step": 0.0}, "step"),
                      ({"epsilon": -1.0}, "epsilon"), ({"sign": "tanh"}, "sign")):
        with pytest.raises(jaxne.errors.ValidationError, match=match):
            jaxne.tune.sensitivity(pr, t1=0.2, samples=1, **kw)


def test_batch_of_checks_its_inputs():
    pr = load(TINY)
    for kw, match in (({"t1": -1.0}, "t1"), ({"t1": "1"}, "t1"), ({"t1": 0.3, "config": {}}, "config"),
                      ({"t1": 0.3, "x_star": np.zeros((2, 2))}, "x_star")):
        with pytest.raises(jaxne.errors.ValidationError, match=match):
            jaxne.batch.Batch.of(pr, **kw)


def test_simulate_misuse_is_one_line_each():
    pr = load(TINY)
    parts = dict(plants=pr.plants, coalition_graphs=pr.coalition_graphs,
                 global_graph=pr.global_graph, x0=pr.x0)
    by_name = jaxne.simulate(game=pr.game, **parts, t1=0.1, options=pr.options, loop=pr.loop,
                             disturbance=pr.disturbance, progress=False)
    np.testing.assert_array_equal(np.asarray(by_name.x),
                                  np.asarray(jaxne.simulate(pr, 0.1, progress=False).x))
    cases = [((), {}, "nothing to simulate"), ((None, 0.2), {}, "nothing to simulate"),
             ((pr, 0.2), {"x0": pr.x0}, "x0: is a part"),
             ((pr.game, None, pr.coalition_graphs, pr.global_graph, pr.x0, 0.1), {}, "plants: missing"),
             ((pr.game,), {"game": pr.game}, "game: given twice"),
             ((pr, 0.2), {"progres": False}, "progres: unknown keyword argument.*progress")]
    for args, kw, match in cases:
        with pytest.raises(jaxne.errors.ValidationError, match=match):
            jaxne.simulate(*args, **kw)


def test_trajectory_load_of_a_folder_names_the_file_in_it(tmp_path):
    with pytest.raises(jaxne.errors.ValidationError, match="trajectory.nc"):
        jaxne.Trajectory.load(tmp_path)
