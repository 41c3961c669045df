"""Tuning along the peak limit: the projected step's mathematics (it never raises a
linearised peak past the limit, it is the closest such step, it restores an infeasible
start), Broyden's secant update of the peak model, and, on a synthetic problem built like
sparse-arms seed 5 (the loss falls along a direction that raises the peak a little), that
the guard with projection keeps lowering the loss where halving alone stalls."""

import math

import numpy as np

from jaxne.tune._projection import PEAK_MARGIN, project_step, secant_update


def _kkt(d0, d, c, G, margin):
    """``d`` is the projection of ``d0`` onto ``{d: c + G d <= -margin}``: feasible, and
    ``d0 - d = G_A^T lam`` with ``lam >= 0`` on the constraints that bind."""
    slack = c + G @ d + margin
    assert np.all(slack <= 1e-10), slack
    active = np.abs(slack) <= 1e-9
    if not active.any():
        assert np.allclose(d, d0, atol=1e-12)
        return
    A = G[active]
    lam, *_ = np.linalg.lstsq(A.T, d0 - d, rcond=None)
    assert np.allclose(A.T @ lam, d0 - d, atol=1e-9)
    assert np.all(lam >= -1e-9), lam


def test_projected_step_is_the_closest_step_within_every_linearised_limit():
    rng = np.random.default_rng(0)
    for _ in range(200):
        m, k = rng.integers(1, 6), rng.integers(2, 6)
        G = rng.normal(size=(m, k))
        inside = 0.05 * rng.normal(size=k)  # a step that meets every limit: a feasible set
        c = -G @ inside - PEAK_MARGIN - rng.uniform(0.0, 2e-3, size=m)
        d0 = 0.1 * rng.normal(size=k)
        d, info = project_step(d0, c, G, radius=1e9)
        _kkt(d0, d, c, G, PEAK_MARGIN)
        assert info["predicted"] <= -PEAK_MARGIN + 1e-10


def test_slack_limits_leave_the_step_alone_and_one_binding_limit_removes_its_component():
    G = np.array([[0.5, 0.0, 0.002], [0.0, -0.01, 0.0]])  # d log peak_i / d log gain
    d0 = np.array([0.0, 0.0, 0.1])                        # the descent step: raise the third
    far = np.array([-0.5, -0.5])                          # both peaks far inside
    d, info = project_step(d0, far, G)
    assert np.array_equal(d, d0) and info["active"] == []
    near = np.array([-1e-4, -0.5])                        # the first peak nearly at the limit
    d, info = project_step(d0, near, G)
    g = G[0]
    want = d0 - (near[0] + g @ d0 + PEAK_MARGIN) / (g @ g) * g  # onto the one hyperplane
    assert info["active"] == [0]
    assert np.allclose(d, want * min(1.0, np.linalg.norm(d0) / np.linalg.norm(want)), rtol=1e-12)
    assert near[0] + g @ d <= -PEAK_MARGIN + 1e-15        # the linearised peak did not rise past
    assert d[2] > 0.099 and d[0] < 0                      # still mostly the descent step


def test_over_the_limit_the_step_restores_and_its_length_is_capped():
    G = np.array([[0.5, 0.1]])
    c = np.array([0.01])                                  # 1 % over the limit
    d, _ = project_step(np.zeros(2), c, G)                # no descent step: restoration alone
    assert np.isclose(c[0] + G[0] @ d, -PEAK_MARGIN, rtol=0, atol=1e-15)
    assert np.allclose(d / np.linalg.norm(d), -G[0] / np.linalg.norm(G[0]))  # along -grad peak
    d, _ = project_step(np.array([1e-3, 0.0]), c, G)      # a short step: capped at its length
    assert math.isclose(np.linalg.norm(d), 1e-3, rel_tol=1e-12) and G[0] @ d < 0
    d, _ = project_step(np.array([0.1, 0.0]), np.array([0.0]), np.zeros((1, 2)))
    assert np.array_equal(d, [0.1, 0.0])                  # a zero gradient row: nothing to do


def test_secant_update_matches_the_measured_change_and_nothing_across():
    rng = np.random.default_rng(1)
    G = rng.normal(size=(3, 4))
    s = rng.normal(size=4)
    dc = np.array([0.3, -0.2, np.nan])
    H = secant_update(G, s, dc)
    assert np.allclose(H[:2] @ s, dc[:2], rtol=1e-12) and np.array_equal(H[2], G[2])
    t = rng.normal(size=4)
    t -= (t @ s) / (s @ s) * s                            # orthogonal to the step
    assert np.allclose(H @ t, G @ t, rtol=1e-10)
    assert np.array_equal(secant_update(G, np.zeros(4), dc), G)


def _descend(project: bool, steps: int = 25):
    """The guard of :func:`jaxne.tune.tune` on a synthetic problem like sparse-arms seed 5:
    the loss falls along the fifth log-gain (sigma), which also raises the peak slightly,
    while the first (gamma) lowers the peak strongly at a small cost in loss; the start sits
    0.1 % inside the limit. A proposal stands only if the loss does not rise and the peak is
    within the limit; otherwise the next step is halved. With ``project``, the peak model is
    measured by one-sided differences at the first peak rejection and every scored step
    refines it by the secant update, as in ``tune``."""
    loss = lambda th: 1.0 / (1.0 + math.exp(th[4])) + 0.05 * th[0] ** 2 + 0.01 * np.sum(th[1:4] ** 2)
    grad = lambda th: np.array([0.1 * th[0], *(0.02 * th[1:4]),
                                -math.exp(th[4]) / (1.0 + math.exp(th[4])) ** 2])
    logpeak = lambda th: np.array([math.log(1 - 1e-3) + 0.45 * th[0] + 0.0025 * th[4]
                                   + 0.002 * th[4] ** 2])  # one sample, the limit at 0
    th, scale, best, G = np.zeros(5), 1.0, loss(np.zeros(5)), None
    for _ in range(steps):
        g = grad(th)
        d = -0.1 * scale * g / np.linalg.norm(g)
        if G is not None:
            d, _ = project_step(d, logpeak(th), G)
        new = th + d
        over = logpeak(new)[0] > 0
        if project and over and G is None:
            G = np.array([[(logpeak(th + 0.05 * e)[0] - logpeak(th)[0]) / 0.05 for e in np.eye(5)]])
        if G is not None:
            G = secant_update(G, d, logpeak(new) - logpeak(th))
        if over or loss(new) > best:
            scale *= 0.5
        else:
            th, best, scale = new, loss(new), min(1.0, 2 * scale)
    return best, th


def test_projection_keeps_lowering_the_loss_where_halving_alone_stalls():
    stalled, th0 = _descend(project=False)                # the start's loss is 0.5
    moved, th1 = _descend(project=True)
    assert stalled > 0.4 and th0[4] < 0.35                # the old guard stops at the limit
    assert moved < 0.2 and th1[4] > 2.0                   # along the limit: sigma keeps rising
    assert 0.45 * th1[0] + 0.0025 * th1[4] + 0.002 * th1[4] ** 2 <= -math.log(1 - 1e-3)  # within it
    assert th1[0] < 0                                     # paid for by lowering gamma's peak
