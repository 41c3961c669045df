"""certify on arbitrary points: concavity flagged, exploitability positive off the NE."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import fd_pseudo_jacobian

import jaxne
from jaxne.random_games import random_quadratic_game


def _concave_game():
    def J(x):
        return jnp.array([-5.0 * jnp.sum((x[0] - x[2]) ** 2), jnp.sum(x[1] ** 2) + x[0] @ x[1],
                          jnp.sum((x[2] - 1.0) ** 2)])
    B = np.broadcast_to(np.vstack([np.eye(2), -np.eye(2)]), (3, 4, 2))
    return jaxne.CoalitionGame([[0, 1], [2]], J, B, np.ones((3, 4)))


def test_concave_coalition_flagged_with_margin():
    game = _concave_game()
    cert = jaxne.certify(game, np.zeros((3, 2)))
    # coalition 0's own Hessian per coordinate: mean of [[-10, 0], [0, 0]] and [[0, 1], [1, 2]]
    assert np.isclose(cert.coalition_convexity[0], (-4 - np.sqrt(37)) / 2)
    assert cert.coalition_convex == (False, True)
    assert cert.exploitability is None
    assert "not convex in its own actions" in cert.exploitability_reasons[0]
    assert "-5" in cert.exploitability_reasons[0]
    assert cert.exploitability_per_coalition[1] is not None
    assert not cert.strongly_monotone and cert.monotonicity_margin < 0
    assert "NOT strongly monotone" in str(cert)


def test_exploitability_of_perturbed_point_is_quadratic_in_distance():
    game = random_quadratic_game(11, 6, 2, 2, box=False, coupling=False)
    x_star = jaxne.solve_ne(game).x
    d = np.random.default_rng(0).normal(size=x_star.shape)
    e1 = jaxne.certify(game, x_star + 1e-2 * d).exploitability
    e2 = jaxne.certify(game, x_star + 2e-2 * d).exploitability
    assert e1 > 0 and np.isclose(e2 / e1, 4.0, rtol=1e-6)


def test_exploitability_matches_closed_form_unconstrained():
    # unconstrained quadratic: J_i(x) - min = 1/2 g_i^T H_ii^{-1} g_i
    game = random_quadratic_game(12, 6, 2, 3, box=False, coupling=False)
    x = np.random.default_rng(1).normal(size=(6, 2))
    cert = jaxne.certify(game, x)
    F = np.asarray(game.pseudo_gradient(jnp.asarray(x))).reshape(-1)
    Jac = np.asarray(game.pseudo_gradient_jacobian(jnp.asarray(x)))
    expect = 0.0
    for i in range(3):
        cols = game.coalition_columns(i)
        expect += 0.5 * F[cols] @ np.linalg.solve(Jac[np.ix_(cols, cols)], F[cols])
    assert np.isclose(cert.exploitability, expect, rtol=1e-8)
    # relative to sum_i max(|J_i|, ||grad_i J_i|| ||x_i||, lambda_max(H_ii) ||x_i||^2) (the
    # documented scale), with H from finite differences of the costs
    H = fd_pseudo_jacobian(game, x)
    J = np.asarray(game.coalition_costs(jnp.asarray(x)))
    xv = x.reshape(-1)
    scale = sum(max(abs(J[i]), np.linalg.norm(F[c]) * np.linalg.norm(xv[c]),
                    max(np.linalg.eigvalsh(0.5 * (H[np.ix_(c, c)] + H[np.ix_(c, c)].T)).max(), 0) * xv[c] @ xv[c])
                for i, c in enumerate(game.coalition_columns(k) for k in range(3)))
    assert np.isclose(cert.relative_exploitability, expect / scale, rtol=1e-6)


def test_estimated_multipliers_certify_the_oracle_point():
    game = random_quadratic_game(13, 12, 2, 3, p=2)
    res = jaxne.solve_ne(game)
    cert = jaxne.certify(game, res.x)  # multipliers estimated, not given
    assert cert.kkt_residual <= 1e-7
    assert np.allclose(cert.coupling_multipliers, res.coupling_multipliers, atol=1e-6)


def test_monotonicity_and_lipschitz_exact_for_quadratic():
    game = random_quadratic_game(14, 5, 2, 2, margin=0.7)
    cert = jaxne.certify(game, np.zeros((5, 2)), exploitability=False)
    assert np.isclose(cert.monotonicity_margin, 0.7) and cert.lipschitz_exact  # 0.7 by construction
    M = fd_pseudo_jacobian(game, np.zeros((5, 2)))  # from cost values, not jaxne's Jacobian
    assert np.isclose(cert.lipschitz, np.linalg.norm(M, 2), rtol=1e-8)


def test_report_and_json():
    game = random_quadratic_game(15, 4, 1, 2)
    cert = jaxne.solve_ne(game).certificate
    d = cert.to_dict()
    json.dumps(d)
    for key in ("stationarity", "primal_infeasibility", "complementarity", "exploitability",
                "monotonicity_margin", "lipschitz", "coalition_convexity", "kkt_residual"):
        assert key in d
    text = str(cert)
    assert "stationarity" in text and "exploitability" in text and "strongly monotone" in text


def test_exploitability_of_a_non_quadratic_game_matches_scipy_best_responses():
    """Smooth convex, non-quadratic costs on boxes: each coalition's exploitability equals
    J_i(x) - min over its own box of J_i, the minimum found by scipy's L-BFGS-B."""
    from scipy.optimize import minimize

    def J(x):
        own = jnp.sum(jnp.exp(0.7 * x) + 0.2 * x**4, axis=1)
        return own + 0.3 * x[:, 0] * jnp.roll(x[:, 1], 1) - jnp.array([1.0, -0.5, 0.8, 0.2])
    B = np.broadcast_to(np.vstack([np.eye(2), -np.eye(2)]), (4, 4, 2))
    game = jaxne.CoalitionGame([[0, 1], [2, 3]], J, B, 1.5 * np.ones((4, 4)))
    assert not game.is_quadratic()
    x = np.random.default_rng(3).uniform(-1, 1, size=(4, 2))
    cert = jaxne.certify(game, x)
    for i in range(2):
        cols = game.coalition_columns(i)

        def Ji(z, i=i, cols=cols):
            full = x.reshape(-1).copy()
            full[cols] = z
            return float(game.coalition_costs(jnp.asarray(full.reshape(4, 2)))[i])

        best = minimize(Ji, x.reshape(-1)[cols], method="L-BFGS-B", bounds=[(-1.5, 1.5)] * len(cols),
                        options={"ftol": 1e-15, "gtol": 1e-12})
        expect = Ji(x.reshape(-1)[cols]) - best.fun
        assert expect > 1e-3  # x is not a best response
        assert np.isclose(cert.exploitability_per_coalition[i], expect, rtol=1e-6, atol=1e-10), (i, expect)


def _sextic_game():
    """The issue's false certificate: x = 0 is a KKT point (J'' = 2 there) of
    J = x^2 - 0.1 x^4 + 0.001 x^6 per agent, but each best response is |x| = 7.82 (J = -84.1)."""
    return jaxne.CoalitionGame([[0], [1]], lambda x: x[:, 0] ** 2 - 0.1 * x[:, 0] ** 4 + 0.001 * x[:, 0] ** 6,
                               action_dim=1)


def test_local_minimum_is_not_certified_as_a_global_ne():
    game = _sextic_game()
    with pytest.raises(jaxne.errors.NotMonotoneError, match=r"is not an NE: coalition 0 lowers its cost "
                                                           r"from 0 to -84.12\d* at its actions \[-?7.82"):
        jaxne.solve_ne(game)
    cert = jaxne.certify(game, np.zeros((2, 1)))
    assert cert.scope == "local" and not cert.ok()
    assert cert.kkt_residual == 0 and cert.coalition_convexity == (2.0, 2.0)  # locally all is well
    z = np.linspace(-10, 10, 200_001)  # the best responses, on a grid
    J = z**2 - 0.1 * z**4 + 0.001 * z**6
    for i in range(2):
        assert np.isclose(abs(cert.better_responses[i][0]), abs(z[J.argmin()]), atol=1e-4)
        assert np.isclose(cert.exploitability_per_coalition[i], -J.min(), rtol=1e-8)  # a lower bound, here exact
        assert cert.sampled_convexity[i] < 0 and "lower bound (scope local)" in cert.exploitability_reasons[i]
    assert cert.exploitability > 168 and "scope                 local" in str(cert)
    d = cert.to_dict()
    assert d["scope"] == "local" and d["better_responses"][0] is not None
    json.dumps(d)


def test_scope_says_what_each_certificate_proved():
    quad = jaxne.certify(random_quadratic_game(16, 4, 1, 2), np.zeros((4, 1)))
    assert quad.scope == "global" and "quadratic game" in quad.scope_reason
    concave = jaxne.certify(_concave_game(), np.zeros((3, 2)))
    assert concave.scope == "local" and concave.coalition_scopes == ("local", "global")
    # smooth convex non-quadratic costs on boxes: sampled evidence, global
    game = random_quadratic_game(17, 4, 1, 2, nonquadratic=0.5)
    res = jaxne.solve_ne(game)
    cert = res.certificate
    assert cert.scope == "global" and cert.ok(1e-8, 1e-7), str(cert)
    assert cert.feasible_set_bounded == (True, True) and min(cert.sampled_points) >= 16
    assert min(cert.sampled_convexity) > 0 and cert.better_responses == (None, None)
    assert "sampled" in cert.scope_reason
    # the same convex costs with no constraints: nothing bounded to sample, so local, and no 0 claimed
    free = jaxne.CoalitionGame(game.coalitions, game.cost, action_dim=1)
    local = jaxne.certify(free, np.zeros((4, 1)) + 0.1)
    assert local.scope == "local" and local.feasible_set_bounded == (False, False)
    for value, why in zip(local.exploitability_per_coalition, local.exploitability_reasons):
        assert value is None or value > 0
        assert "scope local" in why and "unbounded" in why
    assert not jaxne.certify(game, res.x, exploitability=False).scope == "global"  # nothing sampled
    assert jaxne.certify(game, res.x, samples=0).sampled_points == (2, 2)  # x and the centre only
    for kw, field in ((dict(samples=-1), "samples"), (dict(samples=2.5), "samples"),
                      (dict(sample_radius=0.0), "sample_radius")):
        with pytest.raises(jaxne.errors.ValidationError, match=rf"^{field}: must"):
            jaxne.certify(free, np.zeros((4, 1)), **kw)
