"""solve_ne on random strongly monotone games: certified, and equal to an independent solver."""

import re

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne.errors import NotMonotoneError
from jaxne.random_games import random_quadratic_game

CASES = [  # seed, n, r, coalitions, coupling rows
    (0, 4, 1, 2, 1),
    (1, 9, 2, 3, 2),
    (2, 24, 3, 4, 2),
    (3, 60, 3, 4, 2),
    (4, 60, 2, 4, 1),
]


@pytest.mark.parametrize("seed,n,r,N,p", CASES)
def test_quadratic_games_certified_and_match_independent_solver(seed, n, r, N, p, independent_solver):
    game = random_quadratic_game(seed, n, r, N, p=p)
    res = jaxne.solve_ne(game)
    cert = res.certificate
    assert res.method == "qp"
    assert cert.kkt_residual <= 1e-8, str(cert)
    assert cert.relative_exploitability is not None and cert.relative_exploitability <= 1e-7, str(cert)
    assert cert.exploitability >= 0
    # the game has both active and inactive local and coupling constraints
    sc = game.stacked_constraints()
    slack = sc.c - sc.A @ res.x.reshape(-1)
    local_active = slack[: sc.n_local] < 1e-9
    assert local_active.any() and (~local_active).any()
    x_ind, lam_ind, _ = independent_solver(game)
    scale = max(1.0, np.abs(res.x).max())
    assert np.abs(res.x - x_ind).max() <= 1e-6 * scale
    assert np.allclose(res.coupling_multipliers.reshape(-1), lam_ind, atol=1e-6 * max(1, lam_ind.max()))


def test_some_coupling_constraints_active_across_cases():
    active = inactive = 0
    for seed, n, r, N, p in CASES:
        res = jaxne.solve_ne(random_quadratic_game(seed, n, r, N, p=p))
        mult = res.coupling_multipliers.reshape(-1)
        active += int((mult > 1e-9).sum())
        inactive += int((mult <= 1e-9).sum())
    assert active > 0 and inactive > 0


def test_unconstrained_game_is_linear_solve():
    game = random_quadratic_game(5, 6, 2, 2, box=False, coupling=False)
    res = jaxne.solve_ne(game)
    F = np.asarray(game.pseudo_gradient(jnp.asarray(res.x)))
    assert np.abs(F).max() < 1e-12
    assert res.certificate.exploitability <= 1e-12


def _own_gradient(game):
    """F(vec x) from the costs alone (not jaxne's pseudo_gradient): each agent's row is the
    gradient of its coalition's mean cost in its own action."""
    import jax

    n, r = game.n, game.r
    owner = np.repeat(np.arange(len(game.coalitions)), [len(c) for c in game.coalitions])

    def coalition_means(v):
        J = game.cost(v.reshape(n, r))
        return jnp.stack([J[jnp.asarray(c)].mean() for c in game.coalitions])

    jac = jax.jit(jax.jacrev(coalition_means))
    rows = np.repeat(owner, r)
    return lambda v: np.asarray(jac(jnp.asarray(v)))[rows, np.arange(n * r)]


def test_nonquadratic_game_by_josephy_newton(independent_solver):
    game = random_quadratic_game(6, 10, 2, 2, p=1, nonquadratic=0.8)
    assert not game.is_quadratic()
    res = jaxne.solve_ne(game)
    assert res.method == "josephy-newton" and res.iterations < 20
    assert res.certificate.kkt_residual <= 1e-8
    assert res.certificate.relative_exploitability <= 1e-7
    # fixed point of the natural map, checked by a projection done independently of the oracle
    assert res.certificate.natural_residual <= 1e-8 * (1 + np.abs(res.x).max())
    x_ind, lam_ind, _ = independent_solver(game, F=_own_gradient(game), tol=1e-11)
    assert np.abs(res.x - x_ind).max() <= 1e-6 * max(1.0, np.abs(res.x).max())
    assert np.allclose(res.coupling_multipliers.reshape(-1), lam_ind, atol=1e-6 * max(1, lam_ind.max()))
    warm = jaxne.solve_ne(game, x0=x_ind + 0.01)  # a warm start (Josephy-Newton): the same NE, in fewer steps
    assert np.abs(warm.x - res.x).max() <= 1e-8 * max(1.0, np.abs(res.x).max())
    assert warm.iterations <= res.iterations


def test_usv_monotone_ne_matches_the_independent_solver(independent_solver):
    """The shipped scenario's NE (boxes on the position only, supply lines active) from clarabel's
    KKT programme and from extragradient agree."""
    game = jaxne.scenarios.load("usv-monotone").game
    res = jaxne.solve_ne(game)
    x_ind, lam_ind, _ = independent_solver(game, tol=1e-13, max_iter=400_000)
    assert np.abs(res.x - x_ind).max() <= 1e-6 * np.abs(res.x).max()
    assert np.allclose(res.coupling_multipliers.reshape(-1), lam_ind, rtol=1e-5)
    assert np.all(lam_ind > 0)  # both supply lines active, as docs/getting-started.md says


def test_non_monotone_game_refused_with_margin():
    def J(x):  # coalition 0 maximises its distance from agent 2: concave in its own actions
        return jnp.array([-jnp.sum((x[0] - x[2]) ** 2), jnp.sum(x[1] ** 2), jnp.sum(x[2] ** 2)])
    B = np.broadcast_to(np.array([[1.0], [-1.0]]), (3, 2, 1))
    game = jaxne.CoalitionGame([[0, 1], [2]], J, B, np.ones((3, 2)))
    # by hand: F = (-(x0 - x2), x1, 2 x2) (coalition means), so dF/dx is this matrix
    jac = np.array([[-1.0, 0, 1], [0, 1, 0], [0, 0, 2]])
    margin = np.linalg.eigvalsh(0.5 * (jac + jac.T)).min()
    with pytest.raises(NotMonotoneError, match=re.escape(f"is {margin:+.6g})")):
        jaxne.solve_ne(game)


def test_sparse_scaling_game_is_certified():
    from jaxne.random_games import random_connected_graph, random_sparse_game, random_strong_digraph

    for n in (12, 48):
        res = jaxne.solve_ne(random_sparse_game(0, n, 3, 4))
        assert res.certificate.monotonicity_margin > 0 and res.certificate.kkt_residual <= 1e-8
        assert random_connected_graph(n // 4, n // 8, 1).is_connected()
        assert random_strong_digraph(n, n // 2, 2).is_strongly_connected()


def test_quadratic_model_is_the_linearisation_at_the_origin():
    """solve_ne takes a quadratic game's model from is_quadratic's own Jacobian at 0 instead of
    differentiating again: the same matrix, hence the same NE and certificate verdicts as the
    model computed afresh."""
    from jaxne.equilibrium._certificate import certify, split_multipliers
    from jaxne.equilibrium._qp import affine_vi_kkt

    declared = random_quadratic_game(1, 9, 2, 3, p=2)
    cost = declared.cost
    game = jaxne.CoalitionGame(declared.coalitions, lambda x: cost(x), declared.local_A,
                               declared.local_b, declared.coupling_A, declared.coupling_b)
    assert game.declared_quadratic() is None  # a plain function: the autodiff path
    M, q = game.quadratic_model()
    M0, q0 = game.affine_model(jnp.zeros((game.n, game.r)))
    assert np.array_equal(M, M0) and np.array_equal(q, q0)
    res = jaxne.solve_ne(game)
    sc = game.stacked_constraints()
    z, y, _ = affine_vi_kkt(M0, q0, sc.A, sc.c)
    assert np.array_equal(res.x.reshape(-1), z)
    loc, cpl = split_multipliers(game, y)
    ref = certify(game, z.reshape(game.n, game.r), local_multipliers=loc, coupling_multipliers=cpl)
    assert res.certificate.ok() and ref.ok() and res.certificate.scope == ref.scope == "global"
    assert res.certificate.to_dict() == ref.to_dict()
    with pytest.raises(ValueError, match="not quadratic"):
        random_quadratic_game(6, 4, 1, 2, nonquadratic=0.8).quadratic_model()


def test_declared_quadratic_form_is_the_autodiff_model_and_a_wrong_one_is_refused():
    """A cost's quadratic_form() gives the model by numpy means instead of n r autodiff passes:
    the same M and q to rounding, the same NE and verdicts; a declaration that disagrees with J
    (a wrong P) is refused, naming cost.quadratic_form."""
    import equinox as eqx

    from jaxne.random_games import QuadraticCost

    game = random_quadratic_game(1, 9, 2, 3, p=2)
    cost = game.cost
    plain = jaxne.CoalitionGame(game.coalitions, lambda x: cost(x), game.local_A, game.local_b,
                                game.coupling_A, game.coupling_b)
    M, q = game.quadratic_model()
    M0, q0 = plain.quadratic_model()
    assert np.abs(M - M0).max() <= 1e-13 * np.abs(M0).max() and np.abs(q - q0).max() <= 1e-13 * np.abs(q0).max()
    a, b = jaxne.solve_ne(game), jaxne.solve_ne(plain)
    assert np.abs(a.x - b.x).max() <= 1e-10 * (1 + np.abs(b.x).max())
    assert a.certificate.ok() and b.certificate.ok() and a.certificate.scope == "global"
    assert np.isclose(a.certificate.monotonicity_margin, b.certificate.monotonicity_margin, rtol=1e-10)
    assert np.isclose(a.certificate.lipschitz, b.certificate.lipschitz, rtol=1e-10)
    assert QuadraticCost(cost.P, cost.p, cost.own, 0.5).quadratic_form() is None  # log cosh on

    class Wrong(QuadraticCost):
        def quadratic_form(self):
            return 1.01 * self.P, self.p

    bad = eqx.tree_at(lambda g: g.cost, game, Wrong(cost.P, cost.p, cost.own, 0.0))
    with pytest.raises(jaxne.errors.ValidationError, match=r"cost\.quadratic_form: its matrices give"):
        bad.is_quadratic()
    short = eqx.tree_at(lambda g: g.cost, game, type("Short", (QuadraticCost,), {
        "quadratic_form": lambda self: (self.P[:, :2], self.p)})(cost.P, cost.p, cost.own, 0.0))
    with pytest.raises(jaxne.errors.ValidationError, match=r"cost\.quadratic_form: returned P of shape"):
        short.is_quadratic()
    for where, bad_value in (((1, 2, 3), np.inf), ((0, 5, 1), np.nan)):
        P = np.array(cost.P)
        P[where] = bad_value
        nonfinite = eqx.tree_at(lambda g: g.cost, game, QuadraticCost(jnp.asarray(P), cost.p, cost.own, 0.0))
        with pytest.raises(jaxne.errors.ValidationError, match=r"cost\.quadratic_form: returned non-finite"):
            nonfinite.declared_quadratic()
    P = np.array(cost.P)
    P[0, 0, 0] = P[1, 2, 3] = 1e308  # finite entries whose sum overflows: checked one by one
    huge = eqx.tree_at(lambda g: g.cost, game, QuadraticCost(jnp.asarray(P), cost.p, cost.own, 0.0))
    assert np.all(np.isfinite(huge.declared_quadratic()[0]))


def test_active_set_answers_equal_the_interior_point_qp(monkeypatch):
    """The active-set KKT point, best responses and projection equal clarabel's QPs (the path
    taken when the active set does not settle) to 1e-9, on a game with active boxes and
    coupling rows."""
    import cvxpy as cp

    from jaxne.equilibrium import _qp as qp

    game = random_quadratic_game(3, 24, 3, 4, p=2)
    calls, real = [], cp.Problem.solve
    monkeypatch.setattr(cp.Problem, "solve", lambda self, *a, **k: calls.append(1) or real(self, *a, **k))
    fast = jaxne.solve_ne(game)
    assert not calls  # KKT point, projection and best responses all by the active set
    monkeypatch.setattr(qp, "active_set_vi", lambda *a, **k: None)
    slow = jaxne.solve_ne(random_quadratic_game(3, 24, 3, 4, p=2))
    assert np.abs(fast.x - slow.x).max() <= 1e-9 * (1 + np.abs(slow.x).max())
    cf, cs = fast.certificate, slow.certificate
    assert cf.ok() and cs.ok()
    assert np.isclose(cf.natural_residual, cs.natural_residual, rtol=1e-3, atol=1e-12)
    for a, b in zip(cf.exploitability_per_coalition, cs.exploitability_per_coalition):
        assert abs(a - b) <= 1e-9 * (1 + sum(abs(v) for v in cs.exploitability_per_coalition))
    sc = game.stacked_constraints()
    assert (sc.c - sc.A @ fast.x.reshape(-1) <= 1e-9).sum() >= 10  # active rows: not a trivial case


def test_fast_paths_keep_the_old_answers_where_they_do_not_apply():
    """Review findings, kept as regressions: (1) a rank-deficient game with no NE is still
    refused (the active-set method runs only for strongly monotone M: with a singular M a point
    of size 1e16 passed its KKT test); (2) a game whose numpy arrays are written in place is
    solved afresh, not from a memo; (3) a correct declaration with a large constant in J is
    accepted (the check's scale includes |J(0)|)."""
    from jaxne.equilibrium import _qp as qp
    from jaxne.errors import NoEquilibriumError
    from jaxne.random_games import QuadraticCost

    rng = np.random.default_rng(0)
    B = rng.normal(size=(4, 2))
    M, q = B @ B.T, -np.abs(rng.normal(size=4))  # PSD of rank 2; x >= 0, M x + q >= 0 infeasible
    Mj, qj = jnp.asarray(M), jnp.asarray(q)

    def J(x):
        v = x[:, 0]
        return 0.5 * jnp.diag(Mj) * v ** 2 + v * (Mj @ v - jnp.diag(Mj) * v) + qj * v

    assert qp.active_set_vi(M, q, -np.eye(4), np.zeros(4)) is None and not qp.strongly_monotone(M)
    with pytest.raises(NoEquilibriumError, match="unbounded"):
        jaxne.solve_ne(jaxne.CoalitionGame([[0], [1], [2], [3]], J, -np.ones((4, 1, 1)), np.zeros((4, 1))))

    g0 = random_quadratic_game(0, 4, 1, 2, p=1)
    P, p = np.array(g0.cost.P), np.array(g0.cost.p)
    game = jaxne.CoalitionGame(g0.coalitions, QuadraticCost(P, p, np.array(g0.cost.own), 0.0), g0.local_A,
                               g0.local_b, g0.coupling_A, g0.coupling_b, action_dim=1)
    before = jaxne.solve_ne(game).x
    p += 5.0 * np.random.default_rng(1).normal(size=p.shape)  # the cost written in place
    after = jaxne.solve_ne(game)
    F = np.asarray(game.pseudo_gradient(jnp.asarray(after.x))).reshape(-1)
    assert np.abs(after.x - before).max() > 0.1 and after.certificate.ok()
    assert np.allclose(game.quadratic_model()[0] @ after.x.reshape(-1) + game.quadratic_model()[1], F)

    class Offset(QuadraticCost):
        def __call__(self, x):
            return super().__call__(x) + 1e10

    big = eqx.tree_at(lambda g: g.cost, g0, Offset(g0.cost.P, g0.cost.p, g0.cost.own, 0.0))
    assert big.is_quadratic() and big.declared_quadratic() is not None


def test_active_set_solves_bounds_as_fixed_variables_and_degenerate_boxes_whole(monkeypatch):
    """Active single-entry rows (bounds) are solved as fixed variables: the answers equal the
    interior-point QP's where every variable sits on a bound, where a box has lo = hi (two
    active bounds on one variable, solved whole) and with a general row active too."""
    from jaxne.equilibrium import _qp as qp

    rng = np.random.default_rng(4)
    n = 8
    Z = rng.normal(size=(n, n))
    M = Z @ Z.T / n + np.eye(n) + 0.3 * (Z - Z.T)  # strongly monotone, not symmetric
    E = np.eye(n)
    cases = {
        "all on their upper bound": (-100.0 * np.ones(n), -np.ones(n), np.ones(n), None),
        "lo = hi for two variables": (rng.normal(size=n) * 5, np.r_[0.3, -0.2, -np.ones(n - 2)],
                                      np.r_[0.3, -0.2, np.ones(n - 2)], None),
        "bounds and a coupling row": (rng.normal(size=n) * 5 - 3, -np.ones(n), np.ones(n),
                                      (np.ones(n), 0.5)),
    }
    for name, (q, lo, hi, row) in cases.items():
        A, c = np.vstack([E, -E]), np.r_[hi, -lo]
        if row is not None:
            A, c = np.vstack([A, row[0]]), np.r_[c, row[1]]
        fast = qp.active_set_vi(M, q, A, c)
        assert fast is not None, name
        z, y = fast
        assert qp.kkt_error(M @ z + q, A, c, z, y) <= 1e-11 * (1 + np.abs(q).max()), name
        with monkeypatch.context() as m:
            m.setattr(qp, "active_set_vi", lambda *a, **k: None)
            zs, _, _ = qp.affine_vi_kkt(M, q, A, c)
        assert np.abs(z - zs).max() <= 1e-7 * (1 + np.abs(zs).max()), name
        assert (c - A @ z <= 1e-12).sum() >= 2, name  # bounds are active: not a trivial case
