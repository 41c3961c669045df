"""The vector field that does only the arithmetic it needs (issue 29) against independent
references: every block against the numpy baseline (benchmarks/baseline.py) at random states and
times, short exact-sgn and longer tanh Heun trajectories against the baseline's own Heun loop,
and each structural piece against the plain computation it replaces (the quadratic model's
nonzero rows, the coloured reverse passes, the neighbour lists, the written-out regressors,
the jaxpr's reads)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import benchmarks.usv12
import jaxne
from jaxne.dynamics.coalition_gradients import ColouredGradients, QuadraticRows, affine_rows, buckets, colours
from jaxne.dynamics.cost_reads import agents_read
from jaxne.dynamics.neighbours import NeighbourSums
from jaxne.plants import USV3DOF, ELPlant, TwoLinkArm
from jaxne.plants.usv import USV_PARAM_NAMES
from jaxne.random_games import random_connected_graph, random_sparse_game, random_strong_digraph
from jaxne.scenarios import load

FIELDS = ("x", "xdot", "mu_hat", "d_hat", "eta", "theta", "omega", "lam", "rho", "xi", "zeta", "s")


@pytest.fixture(scope="module")
def usv():
    sc = load("usv-monotone")
    return sc, sc.build()[0]


def baseline(sc, sign):
    """benchmarks.usv12's numpy baseline, its quadratic model by second differences with a step
    of 1,000 m: exact to rounding (with the default 1 m step, the differences of costs of order
    1e6 leave 1e-10 of the Hessian's entries, more than the field's own rounding)."""
    from benchmarks.baseline import quadratic_model

    original = benchmarks.usv12.quadratic_model
    benchmarks.usv12.quadratic_model = lambda game: quadratic_model(game, 1e3)
    try:
        return benchmarks.usv12.baseline(sc, sign)
    finally:
        benchmarks.usv12.quadratic_model = original


def _order(loop):
    """Columns of the baseline's ``mu`` (the paper's order) in jaxne's (sorted names)."""
    names = loop.plant.param_names
    return np.array([USV_PARAM_NAMES.index(k) for k in names])


def to_baseline(loop, base, y) -> np.ndarray:
    """A jaxne state as the baseline's flat state (``xi``, ``zeta`` on the full agent axis)."""
    idx, mask = np.asarray(loop.member_index), np.asarray(loop.member_mask)
    n, r = loop.game.n, loop.game.r
    d = {k: np.asarray(getattr(y, k)) for k in FIELDS}
    full = {}
    for k in ("xi", "zeta"):
        f = np.zeros((n, n, r))
        for a in range(n):
            f[a, idx[a, mask[a]]] = d[k][a, mask[a]]
        full[k] = f
    mu = np.zeros_like(d["mu_hat"])
    mu[:, _order(loop)] = d["mu_hat"]
    return base.pack(dict(x=d["x"], xd=d["xdot"], mu=mu, dh=d["d_hat"], eta=d["eta"], th=d["theta"],
                          om=d["omega"], lam=d["lam"], rho=d["rho"], xi=full["xi"], zeta=full["zeta"],
                          s=d["s"]))


def from_baseline(loop, base, flat) -> dict:
    """The baseline's flat state (or derivative) as jaxne's fields."""
    st = base.unpack(flat)
    idx, mask = np.asarray(loop.member_index), np.asarray(loop.member_mask)
    out = {"x": st["x"], "xdot": st["xd"], "mu_hat": st["mu"][:, _order(loop)], "d_hat": st["dh"],
           "eta": st["eta"], "theta": st["th"], "omega": st["om"], "lam": st["lam"], "rho": st["rho"],
           "s": st["s"]}
    for k in ("xi", "zeta"):
        v = np.take_along_axis(st[k], idx[:, :, None], axis=1)
        out[k] = np.where(mask[:, :, None], v, 0.0)
    return out


def _random_state(y0, rng, scale):
    return jax.tree.map(lambda a: a + rng.normal(size=a.shape) * scale * (1 + np.abs(np.asarray(a))), y0)


@pytest.mark.parametrize("sign", ["exact", "tanh"])
def test_every_block_equals_the_numpy_baseline_at_random_states(usv, sign):
    """Each block of one evaluation, at the initial state and at random states and times
    (multipliers on both sides of 0, local constraints active in some), to 1e-9 of the block's
    size (measured: at most 6e-16)."""
    sc, _ = usv
    loop, y0 = sc.replace(sign=sign).build()
    base, _ = baseline(sc, sign)
    field = eqx.filter_jit(lambda lp, t, y: lp(t, y, sc.gains))
    rng = np.random.default_rng(29)
    for k in range(7):
        t = float(rng.uniform(0.0, 60.0)) if k else 0.0
        y = y0 if k == 0 else _random_state(y0, rng, (0.3, 3.0, 30.0)[k % 3])
        if k:
            y = eqx.tree_at(lambda s: s.omega, y, jnp.asarray(rng.uniform(-3000, 3000, y.omega.shape)))
        got = field(loop, jnp.asarray(t), y)
        want = from_baseline(loop, base, base.rhs(t, to_baseline(loop, base, y)))
        for name in FIELDS:
            a, b = np.asarray(getattr(got, name)), want[name]
            assert np.abs(a - b).max() <= 1e-9 * max(np.abs(b).max(), 1e-300), (sign, k, name)


def _numpy_heun(base, y, steps, dt):
    t = 0.0
    for _ in range(steps):
        k1 = base.rhs(t, y)
        k2 = base.rhs(t + dt, y + dt * k1)
        y = y + 0.5 * dt * (k1 + k2)
        t += dt
    return y


@pytest.mark.parametrize("sign, steps", [("exact", 1500), ("tanh", 2000)])
def test_heun_trajectory_equals_the_numpy_baselines(usv, sign, steps):
    """Heun at dt = 1e-3 from usv-monotone's initial state, the same steps on both sides: every
    state field to 1e-9 of its size (measured: 2.5e-14 at 1.5 s, exact sgn; 6.6e-10 at 2 s,
    tanh). Exact sgn over 1.5 s only: from about 1.7 s the loop's fast oscillation amplifies
    1-ulp differences to 1e-5 of the state by 2 s (tests/test_numba_baseline.py); under tanh
    they grow from 1.8 s too, more slowly (1.5e-9 at 2.25 s, 2e-8 at 2.5 s)."""
    from benchmarks.rollout import scan_heun

    sc, _ = usv
    loop, y0 = sc.replace(sign=sign).build()
    base, yb = baseline(sc, sign)
    dt, k = 1e-3, steps // 4
    ys = eqx.filter_jit(scan_heun)(loop, y0, sc.gains, dt, k, 4)
    got = jax.tree.map(lambda a: np.asarray(a[-1]), ys)
    want = from_baseline(loop, base, _numpy_heun(base, yb, steps, dt))
    for name in FIELDS:
        a, b = np.asarray(getattr(got, name)), want[name]
        assert np.abs(a - b).max() <= 1e-9 * max(np.abs(b).max(), 1e-300), (sign, name)


@pytest.mark.parametrize("plant", [USV3DOF(), TwoLinkArm()], ids=["usv", "arm"])
def test_written_out_regressors_equal_the_autodiff_one(plant):
    """The USV's and the arm's regressors, written out (and with the frame the loop hands
    them), equal ELPlant's autodiff regressor; the arm has no known part."""
    rng = np.random.default_rng(3)
    r = plant.dof
    for _ in range(6):
        x, xd, yh, yt = (jnp.asarray(rng.normal(size=r) * 3.0) for _ in range(4))
        want_U, want_k = ELPlant.regressor(plant, x, xd, yh, yt)
        for frame in (None, plant.frame(x)):
            U, known = plant.regressor(x, xd, yh, yt, frame=frame)
            scale = float(np.abs(want_U).max())
            assert np.allclose(U, want_U, rtol=0, atol=1e-12 * scale)
            assert np.allclose(known, want_k, rtol=0, atol=1e-12 * max(scale, 1.0))
        assert np.allclose(plant.acceleration(x, xd, yh, yt, frame=plant.frame(x)),
                           ELPlant.acceleration(plant, x, xd, yh, yt), atol=1e-10)


def test_buckets_pad_the_fewest_entries():
    """:func:`buckets` against every way of cutting sorted row lengths into at most 3 ranges."""
    import itertools

    rng = np.random.default_rng(5)
    for _ in range(30):
        L = sorted(rng.integers(0, 9, size=int(rng.integers(1, 9))).tolist())
        padded = lambda cuts, L=L: sum((hi - lo) * max(L[hi - 1], 1) for lo, hi in cuts)
        best = min(padded(list(zip((0,) + c, c + (len(L),))))
                   for k in range(3) for c in itertools.combinations(range(1, len(L)), k))
        got = buckets(L, most=3)
        assert padded(got) == best and got[0][0] == 0 and got[-1][1] == len(L)
        assert all(a[1] == b[0] for a, b in zip(got, got[1:]))


def test_quadratic_rows_keep_only_the_nonzero_entries(usv):
    """usv-monotone's tracker rows: the kept entries are the Hessian's nonzeros (345 of the
    7,776 of the dense rows) and little padding (rows cut into buckets by length), and the
    rows, sparse and dense, equal the dense product."""
    sc, loop = usv
    idx, mask = np.asarray(loop.member_index), np.asarray(loop.member_mask)
    H, h = affine_rows(sc.game, idx, mask)
    rows = loop.tracker
    assert isinstance(rows, QuadraticRows) and rows.dense is None
    nnz = int((H != 0).sum())
    assert nnz == 345 and rows.entries <= 1.1 * nnz and len(rows.bucket) > 1
    dense = QuadraticRows((), jnp.asarray(h.reshape(-1)), None, jnp.asarray(H), rows.shape)
    rng = np.random.default_rng(1)
    n = sc.game.n
    s, eta = jnp.asarray(rng.normal(size=(n, n, 3)) * 100), jnp.asarray(rng.normal(size=(n, 3)) * 100)
    chi = np.where(np.eye(n, dtype=bool)[..., None], np.asarray(eta)[None], np.asarray(s))
    want = (np.einsum("akl,al->ak", H, chi.reshape(n, -1)) + h).reshape(n, -1, 3)
    for model in (rows, dense):
        got = np.asarray(model(s, eta))
        assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_the_jaxpr_reads_of_each_cost():
    """agents_read: exactly each cost's own agent and its neighbours for the sparse game; for
    usv-monotone the pattern of its Jacobian (the swarm structure); conservative on what it
    cannot read (a loop, a sort: every agent the operands touch)."""
    n = 24
    game = random_sparse_game(0, n, 3, 4)
    want = np.eye(n, dtype=bool)
    nb = np.asarray(game.cost.neighbours)
    for a in range(n):
        want[a, nb[a]] = True
    assert np.array_equal(agents_read(game.cost, n, 3), want)
    sc = load("usv-monotone")
    x = jnp.asarray(np.random.default_rng(0).normal(size=(12, 3)))
    jac = np.abs(np.asarray(jax.jacfwd(sc.game.cost)(x))).sum(-1) > 0
    assert np.array_equal(agents_read(sc.game.cost, 12, 3), jac)
    loop_cost = lambda x: jax.lax.fori_loop(0, 2, lambda i, v: v * 1.0, x).sum(1)
    assert agents_read(loop_cost, 5, 2).all()  # while: conservative
    sort_cost = lambda x: jnp.sort(x[:, 0]) + x[:, 1]
    got = agents_read(sort_cost, 5, 2)
    assert got.all()
    assert np.array_equal(agents_read(lambda x: (x ** 2).sum(1), 5, 2), np.eye(5, dtype=bool))


def test_coloured_passes_equal_one_reverse_pass_per_agent():
    """The sparse game at 48 agents: a colouring with no two agents of one colour reading a
    common agent, far fewer passes than agents, and the tracker inputs bit for bit those of
    one reverse pass per agent."""
    n = 48
    game = random_sparse_game(0, n, 3, 4)
    cg = [random_connected_graph(len(m), max(1, len(m) // 8), 1 + i) for i, m in enumerate(game.coalitions)]
    loop = jaxne.ClosedLoop(game, USV3DOF(), cg, random_strong_digraph(n, n // 2, 7))
    assert isinstance(loop.tracker, ColouredGradients) and loop.quad_H is None
    reads = agents_read(game.cost, n, 3)
    col = colours(reads)
    for c in range(col.max() + 1):
        members = reads[col == c]
        assert (members.sum(0) <= 1).all()  # disjoint reads within a colour
    assert loop.tracker.passes <= n // 3
    S = jax.random.normal(jax.random.PRNGKey(0), (n, n, 3)) * 10
    fast = np.asarray(loop.tracker_inputs(S))
    slow = np.asarray(loop.tracker_inputs(S, exact_autodiff=True))
    assert np.array_equal(fast, slow)


@pytest.mark.parametrize("form", ["lists", "dense"])
def test_neighbour_sums_equal_the_graphs_segment_sums(form):
    """Both forms of the Laplacian terms equal jaxne.Graph.laplacian_apply (to rounding), with
    the live values and with values held per arrow (lossy communication; lists form)."""
    rng = np.random.default_rng(5)
    for graph in (random_strong_digraph(9, 6, 2), random_connected_graph(7, 3, 4),
                  jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True,
                                         weights=[0.5, 2.0, 1.5, 3.0])):
        sums = NeighbourSums.of(graph, form)
        v = jnp.asarray(rng.normal(size=(graph.n, 4, 3)))
        want = np.asarray(graph.laplacian_apply(v))
        assert np.allclose(sums.laplacian_apply(v), want, rtol=1e-13, atol=1e-13)
        held = jnp.asarray(rng.normal(size=(graph.num_arrows, 4, 3)))
        want = np.asarray(graph.laplacian_apply(v, held))
        assert np.allclose(sums.laplacian_apply(v, held), want, rtol=1e-13, atol=1e-13)
