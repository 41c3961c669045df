"""The numba loop of ``benchmarks.numba_loop`` (issue 29: the anchor a strong user writes for one
fast rollout) computes what the numpy baseline ``benchmarks.baseline`` computes: the same field
to rounding at random states, and the same Heun trajectory. Skipped without numba."""

import copy

import numpy as np
import pytest

pytest.importorskip("numba")

from benchmarks.baseline import numpy_disturbance  # noqa: E402
from benchmarks.numba_loop import NumbaClosedLoop, from_baseline  # noqa: E402
from jaxne.disturbances import NoDisturbance, SquareWaves  # noqa: E402

DT = 1e-3


@pytest.fixture(scope="module")
def loops():
    from jaxne.scenarios import load

    sc = load("usv-monotone")
    loop, base, y0 = from_baseline(sc, "exact")
    return sc, loop, base, y0


def _variant(base, disturbance, sign):
    """The baseline with another disturbance or sign, and its numba loop."""
    other = copy.copy(base)
    other.dist, other.sign = numpy_disturbance(disturbance), sign
    return other, NumbaClosedLoop(other, disturbance)


def _by_block(base, got, want):
    """Each block's largest difference, relative to the block's largest entry."""
    return {k: float(np.abs(got[sl] - want[sl]).max() / max(np.abs(want[sl]).max(), 1e-300))
            for (k, _), (sl, _) in zip(base.shapes, base.slices)}


def _states(base, y0, rng, count):
    """``y0`` (its tracking errors exactly 0: sgn(0)) and random states and times, with the
    multipliers on both sides of 0 and the local constraints (``b = 1000``) active in some."""
    out = [(0.0, y0)]
    for k in range(count):
        y = y0 + rng.normal(size=y0.size) * (0.3, 3.0, 30.0)[k % 3]
        om = base.slices[[n for n, _ in base.shapes].index("om")][0]
        y[om] = rng.uniform(-3000.0, 3000.0, om.stop - om.start)
        out.append((float(rng.uniform(0.0, 60.0)), y))
    return out


def _numpy_heun(base, y, t, steps):
    for _ in range(steps):
        k1 = base.rhs(t, y)
        k2 = base.rhs(t + DT, y + DT * k1)
        y = y + 0.5 * DT * (k1 + k2)
        t += DT
    return y, t


def test_numba_field_equals_the_numpy_baselines(loops):
    """Exact sgn and tanh, sinusoids, square waves and no disturbance: every block of the field
    to 1e-13 of the block's size at the initial state and at random states and times."""
    sc, loop, base, y0 = loops
    rng = np.random.default_rng(29)
    square = SquareWaves(*(rng.uniform(0.1, 3.0, (base.n, 3)) for _ in range(3)))
    cases = [(base, loop), _variant(base, sc.disturbance, "tanh"), _variant(base, square, "exact"),
             _variant(base, NoDisturbance(base.n, 3), "exact")]
    for b, nb in cases:
        for t, y in _states(b, y0, rng, 6):
            want = b.rhs(t, y)
            worst = _by_block(b, nb.rhs(t, y), want)
            assert max(worst.values()) <= 1e-13, (b.sign, t, worst)


def test_numba_heun_follows_the_numpy_heun_loop(loops):
    """Heun at dt = 1e-3 from the scenario's initial state, the same steps on both sides.

    Exact sgn, 1,500 steps: to 1e-13 of the state (each block to 1e-12). tanh, 2,000 steps: to
    1e-10. Exact sgn, 2,000 steps: from t = 1.7 s the loop's fast oscillation nears Heun's
    stability edge (benchmarks/schedule.py's docstring) and rounding grows fast, far faster under
    the exact sgn than under tanh: 1-ulp perturbations of the initial state alone move the state
    at 2 s by about 1e-5 of its size (tanh: 3e-11; numba against itself), so there numba against
    numpy is held to what rounding does (30 times the spread of three such perturbations).
    """
    sc, loop, base, y0 = loops
    y, t = _numpy_heun(base, y0, 0.0, 1500)
    got = loop.heun(y0, 0.0, DT, 1500)
    assert np.abs(got - y).max() <= 1e-13 * np.abs(y).max()
    assert max(_by_block(base, got, y).values()) <= 1e-12
    y, t = _numpy_heun(base, y, t, 500)
    got = loop.heun(y0, 0.0, DT, 2000)
    rng = np.random.default_rng(0)
    spread = max(np.abs(loop.heun(y0 * (1 + rng.choice([-1.0, 1.0], y0.size) * 2.0**-52), 0.0, DT,
                                  2000) - got).max() for _ in range(3))
    assert np.abs(got - y).max() <= min(30 * spread, 1e-3 * np.abs(y).max())
    smooth, nb = _variant(base, sc.disturbance, "tanh")
    y, _ = _numpy_heun(smooth, y0, 0.0, 2000)
    assert np.abs(nb.heun(y0, 0.0, DT, 2000) - y).max() <= 1e-10 * np.abs(y).max()
