"""A quadratic verdict that is a proof, not sampled (issue 30, item 1).

``is_quadratic`` reads the cost's jaxpr (``jaxne._polynomial.degree``); a kink, a step or a narrow
well that the sampled Jacobians miss is not quadratic, and no certificate of such a game claims
``scope = "global"`` for a point that is not an NE: checked against a brute-force best response
on a fine grid of the box (``_gains``).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxne
from jaxne._polynomial import degree
from jaxne.equilibrium._qp import affine_vi_kkt
from jaxne.errors import JaxneError
from jaxne.random_games import random_quadratic_game

BOX = 2.0
GRID = np.linspace(-BOX, BOX, 40_001)  # a step of 1e-4: the well below is 0.01 wide


def _game(cost):
    """Two agents, one per coalition, scalar actions in ``[-2, 2]``."""
    B = np.broadcast_to(np.array([[1.0], [-1.0]]), (2, 2, 1))
    return jaxne.CoalitionGame([[0], [1]], cost, B, np.full((2, 2), BOX))


def _other(x):
    return x[::-1, 0]


#: The issue's four games that the sampled verdict called quadratic, each with the point the
#: affine model then returned, certified "global" with exploitability 0.
FOUR = {
    "kink": (lambda x: (x[:, 0] - 1.8) ** 2 + 50 * jnp.maximum(x[:, 0] - 1.5, 0) ** 2
             + 0.1 * x[:, 0] * _other(x), 1.8 / 1.05),
    "abs": (lambda x: 3 * jnp.abs(x[:, 0] - 0.5) + 0.7 * x[:, 0], 2.0),
    "step": (lambda x: jnp.sum(x < 0.5, axis=1).astype(jnp.float64), 0.0),
    "well": (lambda x: -100 * jnp.exp(-((x[:, 0] + 1.9) / 0.01) ** 2), 0.0),
}


def _gains(game, x) -> np.ndarray:
    """Each agent's cost decrease from its best action on ``GRID``, the other's fixed at ``x``."""
    x = np.asarray(x, dtype=float).reshape(2, 1)
    costs = jax.jit(jax.vmap(game.cost))
    out = []
    for i in range(2):
        pts = np.repeat(x[None], len(GRID), axis=0)
        pts[:, i, 0] = GRID
        out.append(float(game.cost(jnp.asarray(x))[i]) - float(np.asarray(costs(jnp.asarray(pts)))[:, i].min()))
    return np.array(out)


def _no_false_global(game, cert, x, claims_ne: bool) -> None:
    """A "global" certificate is true: at a claimed NE no agent gains 1e-6 on the grid; anywhere,
    no agent gains more than the certificate's exploitability says."""
    if cert.scope != "global":
        return
    gains = _gains(game, x)
    if claims_ne:
        assert gains.max() < 1e-6, (gains, str(cert))
    per = np.array(cert.exploitability_per_coalition, dtype=float)
    assert np.all(gains <= per + 1e-6), (gains, per, str(cert))


def _solved(game):
    """``solve_ne``'s point and certificate, or ``(None, None)`` when it refuses the game."""
    try:
        res = jaxne.solve_ne(game)
    except JaxneError:
        return None, None
    return res.x, res.certificate


@pytest.mark.parametrize("name", list(FOUR))
def test_kinks_steps_and_wells_are_not_quadratic_and_never_certified_global(name):
    cost, old = FOUR[name]
    game = _game(cost)
    # the sampled verdict's evidence: dF/dx agrees at the origin and at points below the kink,
    # away from the step and the well; the jaxpr proof does not take it
    jac = [np.asarray(game.pseudo_gradient_jacobian(jnp.asarray(z))) for z in
           ([[0.0], [0.0]], [[-1.0], [0.7]], [[0.3], [-0.6]])]
    assert np.allclose(jac[0], jac[1]) and np.allclose(jac[0], jac[2])
    assert degree(game.cost, jnp.zeros((2, 1))) == np.inf
    assert not game.is_quadratic()
    with pytest.raises(ValueError, match="not quadratic"):
        game.quadratic_model()
    # what the affine model at 0 would have returned (the old answer) is not an NE ...
    M, q = game.affine_model(np.zeros((2, 1)))
    sc = game.stacked_constraints()
    z = affine_vi_kkt(M, q, sc.A, sc.c)[0].reshape(2, 1)
    assert np.allclose(z, old, atol=1e-6)
    assert _gains(game, z).max() > 0.1
    # ... and no certificate calls it, or what solve_ne returns, an NE on the whole box
    cert = jaxne.certify(game, z)
    assert cert.scope == "local" and not cert.ok(), str(cert)
    _no_false_global(game, cert, z, claims_ne=True)
    x, cert = _solved(game)
    if x is not None:
        _no_false_global(game, cert, x, claims_ne=True)
    if name == "kink":  # Josephy-Newton on the cost's own gradient finds the true NE
        assert np.allclose(x, 153.6 / 102.1, atol=1e-8) and _gains(game, x).max() < 1e-6


def test_proof_rules_cover_the_primitives_quadratic_costs_use():
    """Degrees read off the jaxpr: moves, sums, products, powers, indexing with constant
    indices, calls and a constant cond keep a polynomial a polynomial; the rest is inf."""
    x = jax.ShapeDtypeStruct((3, 2), jnp.float64)
    P = jnp.asarray(np.random.default_rng(0).normal(size=(6, 6)))

    @jax.custom_jvp
    def sq(v):
        return v * v

    sq.defjvp(lambda p, t: (sq(p[0]), 2 * p[0] * t[0]))
    polynomial = {
        0: lambda x: jnp.exp(2.0) * jnp.ones(3) + jnp.abs(jnp.array([-1.0, 2.0, 3.0])),
        1: lambda x: x.sum(1) + jnp.cumsum(x[:, 0]) + x[jnp.array([2, 0, 1]), 1] - x.mean() / 3,
        2: lambda x: (x.reshape(-1) @ P @ x.reshape(-1)) * jnp.ones(3) + jnp.stack([x[0, 0] ** 2,
                     jnp.square(x[1, 1]), x[2, 0] ** 2.0]) + x.at[0].set(x[1])[:, 0] * x[:, 1],
        3: lambda x: jax.jit(lambda y: y[:, 0] ** 3)(x) + jax.checkpoint(lambda y: sq(y[:, 1]))(x)
        + jax.lax.cond(True, lambda y: y[:, 0] * 2, lambda y: y[:, 0] ** 2, x)
        + jnp.where(jnp.array([True, False, True]), x[:, 0] ** 2, x[:, 1])
        + jax.lax.stop_gradient(x[:, 0]) * x[:, 1] + jnp.prod(x[:, :1], axis=1) + jnp.prod(x[0]),
    }
    for d, f in polynomial.items():
        assert degree(f, x) == (d if d < 3 else 3), d
    not_polynomial = [
        lambda x: jnp.abs(x[:, 0]), lambda x: jnp.maximum(x[:, 0], 0.0), lambda x: jax.nn.relu(x[:, 0]),
        lambda x: jnp.where(x[:, 0] > 0, x[:, 0], 0.0), lambda x: (x[:, 0] < 0.5) * 1.0,
        lambda x: jnp.floor(x[:, 0]), lambda x: x[:, 0].astype(int) * 1.0, lambda x: jnp.exp(x[:, 0]),
        lambda x: x[:, 0] / x[:, 1], lambda x: x[:, 0] ** -1, lambda x: jnp.sqrt(x[:, 0] ** 2),
        lambda x: jnp.sign(x[:, 0]) * x[:, 0], lambda x: x[jnp.argmax(x[:, 0]), :2].sum() * jnp.ones(3),
        lambda x: jax.lax.cond(x[0, 0] > 0, lambda y: y[:, 0], lambda y: -y[:, 0], x),
        lambda x: jnp.logaddexp(x[:, 0], -x[:, 0]), lambda x: jnp.linalg.norm(x) * jnp.ones(3),
    ]
    for k, f in enumerate(not_polynomial):
        assert degree(f, x) == np.inf, k


def test_shipped_quadratic_games_are_still_proved_quadratic():
    """Every game that was quadratic before is proved so (the same model, so the same
    behaviour): the scenarios, the examples' games and random games through the jaxpr (a plain
    function, not the declared matrices)."""
    games = [jaxne.scenarios.load(name).game for name in ("usv-monotone", "usv-paper",
                                                         "examples/custom_game.toml")]
    for seed in range(3):
        declared = random_quadratic_game(seed, 6, 2, 3)
        cost = declared.cost
        assert declared.is_quadratic()  # a declaration is a proof too
        games.append(jaxne.CoalitionGame(declared.coalitions, lambda x, cost=cost: cost(x),
                                         declared.local_A, declared.local_b, declared.coupling_A,
                                         declared.coupling_b))
    for game in games:
        assert game.declared_quadratic() is None
        assert degree(game.cost, jnp.zeros((game.n, game.r))) <= 2 and game.is_quadratic()
        M, q = game.quadratic_model()
        M0, q0 = game.affine_model(np.zeros((game.n, game.r)))
        assert np.array_equal(M, M0) and np.array_equal(q, q0)
    assert not random_quadratic_game(0, 6, 2, 3, nonquadratic=0.3).is_quadratic()


def test_global_scope_needs_a_convexity_proof_from_the_jaxpr():
    """Sampled Hessians miss the well at most seeds; the jaxpr split ``J = Q + R`` (``Q``
    quadratic, ``R`` convex by the DCP rules) is what a non-quadratic "global" rests on: log cosh
    and ``exp`` of an affine argument are proved, the well, a concave term, a kink are not."""
    from jaxne.equilibrium._convexity import split

    x = jax.ShapeDtypeStruct((2, 1), jnp.float64)
    h = jax.jit(lambda a, b: a * jnp.exp(b))  # one jaxpr for both calls: a constant, then an atom
    proved = {
        "a jit called twice": lambda y: h(-y[:, 0] ** 2, 0.0) + 2 * y[:, 0] ** 2 + h(1.0, y[:, 0]),
        "log cosh": lambda y: y[:, 0] ** 2 + 0.3 * jnp.logaddexp(y[:, 0], -y[:, 0]) + jax.nn.softplus(_other(y)),
        "exp of affine": lambda y: (y[:, 0] - 1) ** 2 + 2 * jnp.exp(0.5 * y[:, 0] - _other(y)) - jnp.log(2.0),
        "log of affine, negated": lambda y: y[:, 0] ** 2 - jnp.log(3 + y[:, 0]) + jnp.sum(jnp.exp(y), 1) / 2,
    }
    for name, f in proved.items():
        found = split(f, x)
        assert not isinstance(found, str), (name, found)
        z = jnp.asarray([[0.7], [-1.2]])
        H = jax.hessian(lambda v, found=found: found.quadratic(v.reshape(2, 1))[0])(z.reshape(-1))
        assert np.allclose(H, [[2.0, 0.0], [0.0, 0.0]]), (name, H)  # Q's own Hessian: the x_i^2 term
    refused = {
        "well": (FOUR["well"][0], "exp of a polynomial of degree 2"),
        "concave": (lambda y: y[:, 0] ** 2 - 2 * jnp.exp(y[:, 0]), "concave part"),
        "kink": (FOUR["kink"][0], "max"), "abs": (FOUR["abs"][0], "abs"), "step": (FOUR["step"][0], "lt"),
        "convex minus convex": (lambda y: jnp.exp(y[:, 0]) - jnp.exp(_other(y)), "sub of a convex and a concave"),
        "product": (lambda y: y[:, 0] * jnp.exp(y[:, 0]), "mul of two non-constant values"),
        "cubic": (lambda y: y[:, 0] ** 3, "degree 3"),
    }
    for name, (f, why) in refused.items():
        found = split(f, x)
        assert isinstance(found, str) and why in found, (name, found)
    # the well on a convex quadratic: J'' < 0 on 0.07 of the box's 4, so the 18 samples of most
    # seeds miss it (13 of 20 seeds certified the KKT point x = 1/1.05 global, before the proof)
    game = _game(lambda y: (y[:, 0] - 1) ** 2 + 0.1 * y[:, 0] * _other(y) + FOUR["well"][0](y))
    x_kkt = np.full((2, 1), 1 / 1.05)
    for seed in range(6):
        cert = jaxne.certify(game, x_kkt, seed=seed)
        _no_false_global(game, cert, x_kkt, claims_ne=True)
        assert cert.scope == "local"


#: One optional term added to agent i's quadratic cost: (name, its function of (x_i, x_o, s, k)).
TERMS = {
    "abs": lambda xi, xo, s, k: jnp.abs(xi - s),
    "maximum": lambda xi, xo, s, k: jnp.maximum(xi - s, 0.0),
    "where": lambda xi, xo, s, k: jnp.where(xi > s, xi + k, 0.0),
    "exp": lambda xi, xo, s, k: jnp.exp(k * xi + s * xo),
    "step": lambda xi, xo, s, k: (xi < s).astype(jnp.float64),
}
reals = st.floats(-1.0, 1.0, allow_nan=False)
magnitudes = st.floats(0.3, 1.5, allow_nan=False)


@st.composite
def costs(draw):
    """``J_i = a_i x_i^2 + b_i x_i x_o + c_i x_i + d_i x_o^2 [+ w_i term(x_i, x_o)]``."""
    a = np.array([draw(st.floats(0.1, 2.0)) for _ in range(2)])
    b, c, d = (np.array([draw(reals) for _ in range(2)]) for _ in range(3))
    term = draw(st.sampled_from([None, *TERMS]))
    w = np.array([draw(magnitudes) * draw(st.sampled_from([-1.0, 1.0])) for _ in range(2)])
    s = np.array([draw(st.floats(-1.5, 1.5)) for _ in range(2)])
    k = np.array([draw(magnitudes) * draw(st.sampled_from([-1.0, 1.0])) for _ in range(2)])
    x = np.array([[draw(st.floats(-BOX, BOX))] for _ in range(2)])

    def J(y):
        xi, xo = y[:, 0], y[::-1, 0]
        out = a * xi**2 + b * xi * xo + c * xi + d * xo**2
        return out if term is None else out + w * TERMS[term](xi, xo, s, k)

    return term, J, x


@settings(max_examples=examples(250, 25), deadline=None)
@given(costs())
def test_random_costs_quadratic_exactly_when_polynomial_and_global_only_when_true(drawn):
    term, cost, x = drawn
    game = _game(cost)
    assert game.is_quadratic() == (term is None)
    x_ne, cert = _solved(game)
    if x_ne is not None:
        _no_false_global(game, cert, x_ne, claims_ne=True)
    _no_false_global(game, jaxne.certify(game, x), x, claims_ne=False)
