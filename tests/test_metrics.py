"""One convention per measure (jaxne.metrics), the same in run, Monte Carlo, tuning and plots."""

import jax.numpy as jnp
import numpy as np

from jaxne import metrics, run

TS = np.arange(6.0)


def test_time_to_is_the_first_time_after_which_the_error_stays_below():
    err = np.array([[1.0, 0.5, 1e-4, 1e-4, 1e-4, 1e-4],     # reached at t = 2 and stays
                    [1.0, 1e-4, 1e-4, 0.5, 1e-4, 1e-4],     # dips, leaves, comes back: t = 4
                    [1.0, 1e-4, 1e-4, 1e-4, 1e-4, 0.5],     # reached and left at the end: never
                    [1e-4] * 6,                              # below from the start: t = 0
                    [1.0, np.nan, 1e-4, 1e-4, 1e-4, np.nan]])  # non-finite at the end: never
    got = metrics.time_to(TS, err, 1e-3)
    assert np.array_equal(got[:2], [2.0, 4.0]) and np.isnan(got[2]) and got[3] == 0.0 and np.isnan(got[4])
    assert float(metrics.time_to(TS, err[1], 1e-3)) == 4.0  # one curve: a 0-d array
    assert run.time_to(TS, err[0], 1e-3) == 2.0 and run.time_to(TS, err[2], 1e-3) is None


def test_relative_error_norm_and_peak_control():
    x = jnp.stack([jnp.full((2, 3), 2.0), jnp.full((2, 3), 1.5), jnp.ones((2, 3))])
    assert np.allclose(metrics.relative_error(x, jnp.ones((2, 3))), [1.0, 0.5, 0.0])
    u = jnp.array([[[3.0, 4.0], [0.0, 1.0]], [[0.0, 0.0], [6.0, 8.0]]])
    assert float(metrics.peak_control(u)) == 10.0
    assert np.isnan(float(metrics.peak_control(u.at[0, 1, 0].set(jnp.nan))))  # NaN is never a peak of 10
    assert np.isnan(float(metrics.norm(jnp.array([jnp.nan, 1.0]))))
    out = type("O", (), {"u": u[0]})()
    assert float(metrics.effort_rate(0.0, None, out, None)) == 26.0
