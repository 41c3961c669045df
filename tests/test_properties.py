"""Property tests (hypothesis) of the oracle, the certificate and the closed loop's vector field.

- ``solve_ne``'s certificate holds on random strongly monotone games, quadratic or not;
- relabelling agents inside their coalitions permutes the NE (and its local multipliers) the
  same way and leaves each coalition's coupling multiplier unchanged;
- scaling every cost by ``c > 0`` leaves the NE unchanged and scales the multipliers by ``c``;
- (LagMulti) and (TrackGrad) conserve each coalition's sums of ``rho`` and ``zeta`` at any state,
  for any gains, and (EstAct) never moves an agent's estimate of its own action.
"""

import jax
import jax.numpy as jnp
import numpy as np
from conftest import examples
from hypothesis import example, given, settings
from hypothesis import strategies as st

import jaxne
from jaxne.disturbances import paper_disturbance
from jaxne.dynamics import ClosedLoop, Gains
from jaxne.plants import USV3DOF
from jaxne.random_games import random_quadratic_game

games = st.tuples(st.integers(0, 10_000), st.integers(2, 10), st.integers(1, 3), st.integers(1, 3),
                  st.integers(1, 2)).filter(lambda t: t[3] <= t[1])


def _game(seed, n, r, N, p, nonquadratic=0.0):
    return random_quadratic_game(seed, n, r, N, p=p, nonquadratic=nonquadratic)


@settings(max_examples=examples(25), deadline=None)
@given(games, st.sampled_from([0.0, 0.0, 0.3]))
@example((0, 3, 2, 1, 1), 0.3)  # found: Josephy-Newton stalled on the projection's accuracy
@example((8, 10, 3, 1, 1), 0.0)  # found: natural residual 4e-8 from an unpolished projection
def test_certificate_holds_on_random_monotone_games(spec, nonquadratic):
    res = jaxne.solve_ne(_game(*spec, nonquadratic=nonquadratic))
    cert = res.certificate
    assert cert.monotonicity_margin > 0
    assert cert.kkt_residual <= 1e-8, str(cert)
    assert cert.relative_exploitability <= 1e-7, str(cert)
    assert cert.natural_residual <= 1e-8 * (1 + np.abs(res.x).max()), str(cert)


def _relabelled(game, perm):
    """The same game with new agent ``k`` being old agent ``perm[k]`` (perm within coalitions)."""
    inv = np.argsort(perm)

    def cost(x):
        return game.cost(x[inv])[perm]

    kw = {}
    if game.local_A is not None:
        kw.update(local_A=game.local_A[perm], local_b=game.local_b[perm])
    if game.coupling_A is not None:
        kw.update(coupling_A=game.coupling_A[perm], coupling_b=game.coupling_b[perm])
    return jaxne.CoalitionGame(game.coalitions, cost, action_dim=game.r, **kw)


@settings(max_examples=examples(20), deadline=None)
@given(games, st.randoms(use_true_random=False))
def test_relabelling_agents_within_a_coalition_permutes_the_ne(spec, rnd):
    game = _game(*spec)
    perm = []
    for members in game.coalitions:
        block = list(members)
        rnd.shuffle(block)
        perm += block
    perm = np.asarray(perm)
    a, b = jaxne.solve_ne(game), jaxne.solve_ne(_relabelled(game, perm))
    scale = 1 + np.abs(a.x).max()
    assert np.abs(b.x - a.x[perm]).max() <= 1e-7 * scale
    assert np.abs(b.local_multipliers - a.local_multipliers[perm]).max() <= 1e-6 * (
        1 + np.abs(a.local_multipliers).max())
    assert np.abs(b.coupling_multipliers - a.coupling_multipliers).max() <= 1e-6 * (
        1 + np.abs(a.coupling_multipliers).max())


@settings(max_examples=examples(20), deadline=None)
@given(games, st.floats(1e-3, 1e3))
def test_scaling_costs_leaves_the_ne_unchanged(spec, c):
    game = _game(*spec)
    scaled = jaxne.CoalitionGame(game.coalitions, lambda x: c * game.cost(x), game.local_A,
                                 game.local_b, game.coupling_A, game.coupling_b)
    a, b = jaxne.solve_ne(game), jaxne.solve_ne(scaled)
    assert np.abs(a.x - b.x).max() <= 1e-7 * (1 + np.abs(a.x).max())
    mult = np.abs(a.coupling_multipliers).max() + np.abs(a.local_multipliers).max()
    assert np.abs(c * a.coupling_multipliers - b.coupling_multipliers).max() <= 1e-6 * c * (1 + mult)
    assert np.abs(c * a.local_multipliers - b.local_multipliers).max() <= 1e-6 * c * (1 + mult)


_GAME = random_quadratic_game(3, 6, 3, 2, p=2, margin=1.0)
_LOOP = ClosedLoop(_GAME, USV3DOF(), [jaxne.Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)] * 2,
                   jaxne.Graph.from_edges(6, [(k, (k + 1) % 6) for k in range(6)] + [(0, 3)], directed=True),
                   paper_disturbance(6))
_FIELD = jax.jit(_LOOP.__call__)


@settings(max_examples=examples(40), deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0, 100), st.tuples(*[st.floats(0.1, 50)] * 4),
       st.floats(1e-3, 1e3))
def test_vector_field_conserves_coalition_sums(seed, t, g, spread):
    y = _LOOP.initial_state(np.zeros((6, 3)))
    leaves, tree = jax.tree.flatten(y)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(leaves))
    y = jax.tree.unflatten(tree, [spread * jax.random.normal(k, a.shape) for k, a in zip(keys, leaves)])
    y = eqx_abs_dhat(y)
    dy = _FIELD(t, y, Gains(*g))
    for members in _GAME.coalitions:
        idx = jnp.asarray(members)
        for name in ("rho", "zeta"):
            total = np.abs(np.asarray(getattr(dy, name)[idx].sum(0))).max()
            scale = np.abs(np.asarray(getattr(dy, name)[idx])).max()
            assert total <= 1e-12 * (1 + scale), (name, total, scale)
    assert np.all(np.isfinite(np.asarray(dy.x)))
    assert np.allclose(np.diagonal(np.asarray(dy.s), axis1=0, axis2=1), 0.0)


def eqx_abs_dhat(y):
    """d_hat is a bound estimate (>= 0 along every trajectory): keep random states in that set."""
    import equinox as eqx

    return eqx.tree_at(lambda s: s.d_hat, y, jnp.abs(y.d_hat))
