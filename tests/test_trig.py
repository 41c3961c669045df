"""jaxne.trig: the vectorised float64 sin/cos agree with numpy to rounding, with exact derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxne import trig

ULP1 = 2.0**-52  # one unit in the last place of 1.0


@pytest.mark.parametrize("bound", [1.0, 10.0, 1e3, 1e6, 2e8])
def test_matches_numpy_to_one_ulp(bound):
    x = np.random.default_rng(int(bound) % 97).uniform(-bound, bound, 100_000)
    x = np.concatenate([x, np.arange(-64, 65) * np.pi / 4])  # quadrant edges
    s, c = jax.jit(trig.sincos)(x)
    assert np.abs(np.asarray(s) - np.sin(x)).max() <= ULP1
    assert np.abs(np.asarray(c) - np.cos(x)).max() <= ULP1


_sincos = jax.jit(trig.sincos)


@settings(deadline=None, max_examples=examples(300))
@given(st.floats(-1e8, 1e8, allow_nan=False))
def test_pythagoras_and_numpy(x):
    s, c = (float(v) for v in _sincos(jnp.float64(x)))
    assert abs(s - np.sin(x)) <= ULP1 and abs(c - np.cos(x)) <= ULP1
    assert abs(s * s + c * c - 1.0) <= 4 * ULP1


def test_special_values():
    s, c = trig.sincos(jnp.array([0.0, np.nan, np.inf, -np.inf, 2.0**50, -1e300]))
    assert float(s[0]) == 0.0 and float(c[0]) == 1.0
    assert np.all(np.isnan(np.asarray(s[1:]))) and np.all(np.isnan(np.asarray(c[1:])))
    assert np.isfinite(float(trig.sin(2.0**50 - 1)))


def test_derivatives_are_exact_in_both_modes():
    x = jnp.linspace(-7.0, 7.0, 29)
    _, ds = jax.jvp(trig.sin, (x,), (jnp.ones_like(x),))
    np.testing.assert_array_equal(np.asarray(ds), np.asarray(trig.cos(x)))
    g = jax.vmap(jax.grad(trig.cos))(x)
    np.testing.assert_array_equal(np.asarray(g), -np.asarray(trig.sin(x)))
    h = jax.vmap(jax.grad(jax.grad(trig.sin)))(x)  # second derivative -sin
    np.testing.assert_allclose(np.asarray(h), -np.sin(np.asarray(x)), atol=ULP1)


def test_other_dtypes_use_jnp():
    x32 = jnp.linspace(0, 3, 7, dtype=jnp.float32)
    assert trig.sin(x32).dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(trig.cos(x32)), np.asarray(jnp.cos(x32)))
    assert abs(float(trig.sin(1)) - np.sin(1.0)) <= ULP1  # a Python int


def test_readme_counts_the_angles_a_monte_carlo_sample_evaluates():
    """docs/benchmarks.md ("Sine and cosine"): the angles one Monte Carlo sample of usv-monotone
    passes to jaxne.trig per evaluation of the field, counted in its jaxpr; no jnp.sin/cos left."""
    import pathlib
    import re

    import jax.extend.core as jc
    import jax.numpy as jnp

    import jaxne
    from jaxne.batch._draws import MCConfig
    from jaxne.batch._rollout import setup

    problem = jaxne.scenarios.load("usv-monotone")
    loop, y0, _ = setup(problem, 2.0, problem.sampling or MCConfig(), np.asarray(problem.x0))
    jaxpr = jax.make_jaxpr(lambda t, y, g: loop(t, y, g))(jnp.asarray(0.5), y0, problem.gains)
    angles, plain = [], []

    def walk(jx):
        for eqn in jx.eqns:
            if eqn.params.get("name") == "_sincos_f64":
                angles.append(int(np.prod(eqn.invars[0].aval.shape)))
                continue
            if eqn.primitive.name in ("sin", "cos"):
                plain.append(eqn)
            for v in eqn.params.values():
                for u in (v if isinstance(v, (tuple, list)) else (v,)):
                    if isinstance(u, (jc.ClosedJaxpr, jc.Jaxpr)):
                        walk(u.jaxpr if isinstance(u, jc.ClosedJaxpr) else u)

    walk(jaxpr.jaxpr)
    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md").read_text()
    quoted = int(re.search(r"evaluates them at (\d+) angles per sample and evaluation", text).group(1))
    assert sum(angles) == quoted and not plain, (angles, plain)
