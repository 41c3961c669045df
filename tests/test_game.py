"""CoalitionGame: coalition costs, pseudo-gradient, tracker inputs, quadratic detection."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxne import CoalitionGame
from jaxne.random_games import random_quadratic_game


def _game():
    def J(x):  # 3 agents, r = 2, coalitions {0, 1}, {2}
        return jnp.array([
            jnp.sum(x[0] ** 2) + x[0] @ x[2] + 0.1 * jnp.sum(x[1] ** 4),
            jnp.sum((x[1] - 1.0) ** 2) + 2.0 * x[0] @ x[1],
            jnp.sum(x[2] ** 2) - x[2] @ (x[0] + x[1]),
        ])
    return CoalitionGame([[0, 1], [2]], J, action_dim=2)


def test_coalition_costs_are_means():
    g = _game()
    x = jnp.asarray(np.random.default_rng(0).normal(size=(3, 2)))
    Jx = g.agent_costs(x)
    assert np.allclose(g.coalition_costs(x), [(Jx[0] + Jx[1]) / 2, Jx[2]])


def test_pseudo_gradient_is_own_coalition_gradient():
    g = _game()
    x = jnp.asarray(np.random.default_rng(1).normal(size=(3, 2)))
    full = jax.jacrev(g.coalition_costs)(x)  # (N, n, r)
    F = g.pseudo_gradient(x)
    assert np.allclose(F[0], full[0, 0]) and np.allclose(F[1], full[0, 1])
    assert np.allclose(F[2], full[1, 2])
    # central finite differences
    eps = 1e-6
    for a, i in [(0, 0), (1, 0), (2, 1)]:
        for k in range(2):
            e = jnp.zeros((3, 2)).at[a, k].set(eps)
            fd = (g.coalition_costs(x + e)[i] - g.coalition_costs(x - e)[i]) / (2 * eps)
            assert abs(fd - F[a, k]) < 1e-7


def test_partial_gradients_mask_and_values():
    g = _game()
    rng = np.random.default_rng(2)
    chi = jnp.asarray(rng.normal(size=(3, 3, 2)))
    P = g.partial_gradients(chi)
    for a in range(3):
        grad = jax.grad(lambda y, a=a: g.cost(y)[a])(chi[a])
        for k in range(3):
            same = g.same_coalition[a, k]
            assert np.allclose(P[a, k], grad[k] if same else 0.0)
    # at consensus, the coalition mean of the tracker inputs is the pseudo-gradient
    x = chi[0]
    Pc = g.partial_gradients(jnp.broadcast_to(x, (3, 3, 2)))
    mean0 = (Pc[0] + Pc[1]) / 2
    F = g.pseudo_gradient(x)
    assert np.allclose(mean0[0], F[0]) and np.allclose(mean0[1], F[1]) and np.allclose(Pc[2, 2], F[2])


def test_quadratic_detection():
    assert not _game().is_quadratic()
    assert random_quadratic_game(0, 5, 2, 2).is_quadratic()
    assert not random_quadratic_game(0, 5, 2, 2, nonquadratic=0.3).is_quadratic()


def test_affine_model_exact_for_quadratic():
    g = random_quadratic_game(3, 6, 2, 3)
    M, q = g.affine_model(np.zeros((6, 2)))
    x = np.random.default_rng(0).normal(size=(6, 2))
    assert np.allclose(M @ x.reshape(-1) + q, np.asarray(g.pseudo_gradient(jnp.asarray(x))).reshape(-1))


def test_stacked_constraints_layout():
    g = random_quadratic_game(4, 5, 2, 2, p=2)
    sc = g.stacked_constraints()
    x = np.random.default_rng(1).normal(size=(5, 2))
    lhs = sc.A @ x.reshape(-1)
    B = np.asarray(g.local_A)
    assert np.allclose(lhs[: 5 * 4], np.einsum("aqr,ar->aq", B, x).reshape(-1))
    G = np.asarray(g.coupling_A)
    for i, members in enumerate(g.coalitions):
        assert np.allclose(lhs[20 + 2 * i: 22 + 2 * i], np.einsum("apr,ar->p", G[list(members)], x[list(members)]))
        assert np.allclose(sc.c[20 + 2 * i: 22 + 2 * i], np.asarray(g.coupling_b)[list(members)].sum(0))


def test_content_key_is_equal_for_equal_games_and_only_for_them():
    """The key of the caches of game-only results (is_quadratic, the affine tracker model): two
    games built alike share it, other numbers do not, and a closure cost keys by identity."""
    a, b = random_quadratic_game(3, 6, 2, 2), random_quadratic_game(3, 6, 2, 2)
    assert a is not b and a.content_key() == b.content_key()
    assert a.content_key() != random_quadratic_game(4, 6, 2, 2).content_key()
    g1, g2 = _game(), _game()  # each with a fresh Python closure as its cost
    assert g1.content_key() != g2.content_key() and g1.content_key() == g1.content_key()
    assert a.is_quadratic() and b.is_quadratic() and not g1.is_quadratic()
    import equinox as eqx

    from jaxne.random_games import QuadraticCost

    class Undeclared(QuadraticCost):  # no quadratic_form: the model comes from autodiff
        def quadratic_form(self):
            return None

    a, b = (eqx.tree_at(lambda g: g.cost, g, Undeclared(g.cost.P, g.cost.p, g.cost.own, 0.0))
            for g in (a, b))
    assert a.is_quadratic() and a.declared_quadratic() is None
    M, _ = b.quadratic_model()  # from the cache entry a filled
    assert np.array_equal(M, np.asarray(a.pseudo_gradient_jacobian(jnp.zeros((6, 2)))))


def test_content_key_sees_weak_types_and_typed_keys_and_refuses_tracers():
    """Arrays that behave differently (weak against strong float64, which promote differently)
    key differently; a typed PRNG key is keyed by its bits; inside jit there is no key."""
    import equinox as eqx

    class W(eqx.Module):
        a: jax.Array

        def __call__(self, x):
            return jnp.sum(x ** 2, axis=1) * jnp.ones(()) if self.a.ndim == 0 else jnp.sum(x, axis=1)

    strong = CoalitionGame([[0, 1]], W(jnp.array(1.0, dtype=jnp.float64)), action_dim=1)
    weak = CoalitionGame([[0, 1]], W(jnp.asarray(1.0)), action_dim=1)
    assert strong.content_key() != weak.content_key()
    keyed = CoalitionGame([[0, 1]], W(jax.random.key(0)), action_dim=1)
    assert keyed.content_key() == CoalitionGame([[0, 1]], W(jax.random.key(0)), action_dim=1).content_key()
    assert keyed.content_key() != CoalitionGame([[0, 1]], W(jax.random.key(1)), action_dim=1).content_key()
    seen = []
    jax.jit(lambda g: seen.append(g.content_key()) or 0.0)(strong)
    assert seen == [None]
