"""Bad input raises the project's own errors, naming the argument and the fix."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxne
from jaxne.equilibrium._assumptions import slater_margins
from jaxne.errors import InfeasibleError, JaxneError, ValidationError


def _cost(x):
    return jnp.sum(x**2, axis=1)


@st.composite
def partitions(draw):
    """A valid consecutive partition half of the time, else a random list of lists."""
    if draw(st.booleans()):
        sizes = draw(st.lists(st.integers(1, 3), min_size=1, max_size=4))
        starts = np.cumsum([0] + sizes)
        return [list(range(starts[i], starts[i + 1])) for i in range(len(sizes))]
    return draw(st.lists(st.lists(st.integers(-2, 8), max_size=4), max_size=4))


def _valid_partition(groups):
    """Independent of the code under test: non-empty groups whose concatenation is 0..n-1."""
    flat = [a for g in groups for a in g]
    return bool(groups) and all(len(g) > 0 for g in groups) and flat == list(range(len(flat)))


@settings(max_examples=examples(200, 40), deadline=None)
@given(partitions())
def test_coalitions_must_partition_consecutively(groups):
    if _valid_partition(groups):
        jaxne.CoalitionGame(groups, _cost, action_dim=2)
    else:
        with pytest.raises(ValidationError, match="coalitions"):
            jaxne.CoalitionGame(groups, _cost, action_dim=2)


def test_non_consecutive_coalitions_message_gives_the_fix():
    with pytest.raises(ValidationError, match="consecutive.*renumber"):
        jaxne.CoalitionGame([[0, 2], [1]], _cost, action_dim=1)


@settings(max_examples=examples(100, 30), deadline=None)
@given(st.booleans(), st.integers(1, 3), st.sampled_from(["n", "q", "r", "b_n", "b_q"]), st.booleans())
def test_constraint_shapes_checked(ok, q, wrong, local):
    """Shapes right half of the time; otherwise exactly one dimension off by one."""
    n, r = 3, 2
    dims = {"n": n, "q": q, "r": r, "b_n": n, "b_q": q}
    if not ok:
        dims[wrong] += 1
    A, b = np.zeros((dims["n"], dims["q"], dims["r"])), np.zeros((dims["b_n"], dims["b_q"]))
    kw = {"local_A": A, "local_b": b} if local else {"coupling_A": A, "coupling_b": b}
    if ok:
        jaxne.CoalitionGame([[0, 1], [2]], _cost, action_dim=r, **kw)
    else:
        names = "local_A|local_b" if local else "coupling_A|coupling_b"
        with pytest.raises(ValidationError, match=names):
            jaxne.CoalitionGame([[0, 1], [2]], _cost, action_dim=r, **kw)


def test_shape_errors_state_the_expected_shape():
    with pytest.raises(ValidationError, match=r"local_b: expected shape \(3, 4\) to match local_A \(3, 4, 2\), "
                       r"got \(3, 5\)"):
        jaxne.CoalitionGame([[0, 1], [2]], _cost, np.zeros((3, 4, 2)), np.zeros((3, 5)))


def test_half_a_constraint_pair_and_nonfinite():
    with pytest.raises(ValidationError, match="local_b.*without its partner"):
        jaxne.CoalitionGame([[0]], _cost, local_b=np.ones((1, 1)), action_dim=1)
    with pytest.raises(ValidationError, match="local_b: non-finite"):
        jaxne.CoalitionGame([[0]], _cost, np.ones((1, 1, 1)), np.array([[np.inf]]))
    with pytest.raises(ValidationError, match="action_dim"):
        jaxne.CoalitionGame([[0]], _cost)


@settings(max_examples=examples(30), deadline=None)
@given(st.sampled_from([(), (2,), (3, 1), (1, 3), (4,)]))
def test_cost_must_return_one_value_per_agent(shape):
    def J(x):
        return jnp.zeros(shape) + x.sum()
    if shape == (3,):
        jaxne.CoalitionGame([[0, 1], [2]], J, action_dim=2)
    else:
        with pytest.raises(ValidationError, match=r"cost: J\(x\) must return shape \(n,\)"):
            jaxne.CoalitionGame([[0, 1], [2]], J, action_dim=2)


def test_cost_that_fails_to_trace_is_reported():
    def J(x):
        return np.asarray(x).sum(axis=1)  # numpy on a tracer
    with pytest.raises(ValidationError, match="cost: calling J"):
        jaxne.CoalitionGame([[0]], J, action_dim=1)


def _box_game(lo, hi, coupling=None):
    B = np.array([[[1.0], [-1.0]]] * 2)
    b = np.array([[hi, -lo]] * 2)
    kw = {}
    if coupling is not None:
        kw = {"coupling_A": np.ones((2, 1, 1)), "coupling_b": np.full((2, 1), coupling / 2)}
    return jaxne.CoalitionGame([[0, 1]], _cost, B, b, **kw)


@settings(max_examples=examples(60), deadline=None)
@given(st.floats(-2, 2), st.floats(-2, 2), st.one_of(st.none(), st.floats(-6, 6)))
def test_infeasible_and_slater_violations_reported(lo, hi, total):
    game = _box_game(lo, hi, total)
    # feasible iff lo <= hi and 2 lo <= total; strictly iff lo < hi and 2 lo < total
    strict = lo < hi - 1e-6 and (total is None or 2 * lo < total - 1e-6)
    degenerate = lo <= hi + 1e-9 and (total is None or 2 * lo <= total + 1e-9)
    if strict:
        assert min(slater_margins(game)) > 0
    elif not degenerate or (hi - lo > 1e-6 and (total is None or abs(2 * lo - total) > 1e-6)):
        with pytest.raises(InfeasibleError, match="constraints of coalition 0"):
            slater_margins(game)
    else:  # a sliver (interior thinner than 1e-6) or a boundary case: refused, or a tiny margin
        try:
            margins = slater_margins(game)
        except InfeasibleError:
            return
        assert 0 < min(margins) <= 1e-6, margins  # found by hypothesis: lo = -1.2e-7, hi = 0


def test_slater_messages_distinguish_infeasible_from_no_interior():
    with pytest.raises(InfeasibleError, match="infeasible"):
        jaxne.solve_ne(_box_game(1.0, -1.0))
    with pytest.raises(InfeasibleError, match="no strictly feasible point"):
        jaxne.solve_ne(_box_game(0.5, 0.5))


def test_certify_checks_the_point():
    game = _box_game(-1, 1)
    with pytest.raises(ValidationError, match=r"x: expected shape \(n, r\) = \(2, 1\)"):
        jaxne.certify(game, np.zeros((3, 1)))
    with pytest.raises(ValidationError, match="x: non-finite"):
        jaxne.certify(game, np.array([[np.nan], [0.0]]))


def test_all_errors_are_jaxne_errors():
    for cls in (ValidationError, InfeasibleError, jaxne.errors.GraphError,
                jaxne.errors.NotMonotoneError, jaxne.errors.SolverError):
        assert issubclass(cls, JaxneError)


@pytest.mark.parametrize("kw, field", [
    (dict(seed=-1), "seed"), (dict(n=0), "n"), (dict(r=0), "r"), (dict(num_coalitions=5), "num_coalitions"),
    (dict(num_coalitions=True), "num_coalitions"), (dict(p=-1), "p"), (dict(margin=float("nan")), "margin"),
    (dict(nonquadratic=float("inf")), "nonquadratic"), (dict(n=2.0), "n")])
def test_random_game_generators_name_the_bad_argument(kw, field):
    from jaxne.random_games import random_quadratic_game, random_sparse_game
    args = {"seed": 0, "n": 4, "r": 2, "num_coalitions": 2, **kw}
    with pytest.raises(ValidationError, match=rf"^{field}: .*Fix: "):
        random_quadratic_game(**args)
    with pytest.raises(ValidationError, match=r"^degree: .*only n - 1 = 3"):
        random_sparse_game(0, 4, 2, 2, degree=4)
    with pytest.raises(ValidationError, match=r"^box: must be a finite positive number"):
        random_sparse_game(0, 4, 2, 2, box=0.0)
    with pytest.raises(ValidationError, match=r"^n: a sparse game couples each agent to others"):
        random_sparse_game(0, 1, 1, 1)


def test_random_game_with_zero_margin_is_built_even_when_dF_dx_is_singular():
    """margin = 0 with one scalar agent makes dF/dx exactly 0, with one coalition of two
    coordinates only nearly singular (cond ~ 1e16, where a plain solve put the boxes at 1e16):
    the boxes go around a least-squares point, and the oracle certifies the game's NE."""
    from jaxne.random_games import random_quadratic_game
    game = random_quadratic_game(0, 1, 1, 1, margin=0.0)
    M, _ = game.quadratic_model()
    assert np.abs(M).max() <= 1e-12 and np.all(np.isfinite(np.asarray(game.local_b)))
    assert abs(np.linalg.eigvalsh(0.5 * (M + M.T)).min()) <= 1e-12
    near = random_quadratic_game(2, 1, 2, 1, margin=0.0)
    assert np.abs(np.asarray(near.local_b)).max() < 1e3
    assert jaxne.solve_ne(near).certificate.kkt_residual < 1e-8
    # what users passed before the checks existed still works
    random_quadratic_game(None, 4, 2, 2, margin=np.asarray(0.5), p=np.int32(1))
