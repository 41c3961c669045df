"""The closed loop: agreement with an independent scipy implementation, invariants, convergence."""

import jax
import numpy as np
import pytest
from conftest import point_mass_problem

import jaxne
from benchmarks.baseline import NumpyClosedLoop, NumpyUSV, numpy_disturbance, quadratic_model
from jaxne.disturbances import NoDisturbance, Sinusoids, SquareWaves, paper_disturbance
from jaxne.dynamics import ClosedLoop, Gains
from jaxne.plants import USV3DOF, TwoLinkArm
from jaxne.plants.usv import USV_PARAM_NAMES
from jaxne.random_games import random_quadratic_game


def _setup(r=3, seed=0):
    game = random_quadratic_game(seed, 4, r, 2, p=1, margin=1.0)
    cg = [jaxne.Graph.from_edges(2, [(0, 1)], directed=False)] * 2
    gg = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)], directed=True)
    ne = jaxne.solve_ne(game)
    return game, cg, gg, ne


def test_matches_independent_scipy_implementation():
    """Smooth sign, short horizon: jaxne (Tsit5) and numpy + solve_ivp (RK45) agree to 1e-6."""
    game, cg, gg, ne = _setup()
    x0 = np.asarray(ne.x) + np.random.default_rng(0).normal(size=(4, 3)) * 0.5
    gains = Gains(3.0, 13.0, 3.0, 19.0)
    dist = paper_disturbance(4)
    t1, eps, c = 2.0, 0.1, 0.7
    ts = np.linspace(0, t1, 9)[1:]
    opts = jaxne.SimulationOptions(solver="tsit5", dt=1e-3, rtol=1e-11, atol=1e-11, save_every=t1 / 8,
                                   chunks=1)
    traj = jaxne.simulate(game, USV3DOF(), cg, gg, x0, t1, gains=gains, disturbance=dist, sign="tanh",
                          epsilon=eps, cost_scale=c, options=opts, progress=False)
    assert traj.status == "ok"
    H, h0 = quadratic_model(game)
    mu = [jaxne.plants.TABLE_I[k] for k in USV_PARAM_NAMES]
    Lc = np.kron(np.eye(2), cg[0].laplacian())
    base = NumpyClosedLoop(H, h0, game.coalitions, Lc, gg.laplacian(), game.local_A, game.local_b,
                           game.coupling_A, game.coupling_b, NumpyUSV(mu), (3.0, 13.0, 3.0, 19.0),
                           numpy_disturbance(dist), epsilon=eps, cost_scale=c)
    z = np.zeros
    y0 = base.pack(dict(x=x0, xd=z((4, 3)), mu=z((4, 10)), dh=z(4), eta=z((4, 3)), th=z((4, 3)),
                        om=z((4, 6)), lam=z((4, 1)), rho=z((4, 1)), xi=z((4, 4, 3)), zeta=z((4, 4, 3)),
                        s=z((4, 4, 3))))
    sol = base.solve(y0, t1, ts, rtol=1e-11, atol=1e-11)
    assert sol.success
    xs = np.stack([base.unpack(sol.y[:, k])["x"] for k in range(len(ts))])
    mus = np.stack([base.unpack(sol.y[:, k])["mu"] for k in range(len(ts))])
    order = [USV_PARAM_NAMES.index(k) for k in USV3DOF().param_names]  # jaxne: sorted names
    mus = mus[..., order]
    assert np.allclose(traj.ts[1:], ts)
    scale = np.abs(xs).max()
    assert np.abs(np.asarray(traj.x[1:]) - xs).max() <= 1e-6 * scale
    assert np.abs(np.asarray(traj.states.mu_hat[1:]) - mus).max() <= 1e-6 * max(1, np.abs(mus).max())
    # jaxne's padded tracker equals the baseline's full one on each coalition's members
    lam_b = np.stack([base.unpack(sol.y[:, k])["lam"] for k in range(len(ts))])
    assert np.abs(np.asarray(traj.states.lam[1:]) - lam_b).max() <= 1e-6 * max(1, np.abs(lam_b).max())


def test_vectorised_baseline_equals_the_loop_reference():
    """benchmarks.baseline's array right-hand side computes what the first release's Python loop over
    agents (tests/baseline_loop_reference.py) computes, to 1e-12, at random states, times, games
    (3 coalitions of unequal sizes, box and coupling constraints), graphs and plants, both signs."""
    from baseline_loop_reference import LoopClosedLoop, LoopUSV

    rng = np.random.default_rng(7)
    n, r, q, p = 7, 3, 2, 2
    coalitions = [[0, 1], [2, 3, 4], [5, 6]]
    H, h0 = rng.normal(size=(n, n * r, n * r)), rng.normal(size=(n, n * r))
    Lc = np.zeros((n, n))
    for members in coalitions:
        W = np.triu(rng.uniform(0.5, 2.0, (len(members),) * 2), 1)
        W = W + W.T
        Lc[np.ix_(members, members)] = np.diag(W.sum(1)) - W
    A = rng.uniform(size=(n, n)) * (rng.uniform(size=(n, n)) < 0.4)
    np.fill_diagonal(A, 0.0)
    Lg = np.diag(A.sum(1)) - A
    B, b = rng.normal(size=(n, q, r)), rng.normal(size=(n, q))
    G, g = rng.normal(size=(n, p, r)), rng.normal(size=(n, p))
    mu = np.array([jaxne.plants.TABLE_I[k] for k in USV_PARAM_NAMES]) * rng.uniform(0.5, 1.5, 10)
    gains = tuple(rng.uniform(1.0, 20.0, 4))
    dist = Sinusoids(*(rng.uniform(0.1, 2.0, (n, r, 2)) for _ in range(3)))
    for t in (0.0, 3.7, 400.0):
        assert np.allclose(numpy_disturbance(dist)(t), np.asarray(dist(t)), rtol=1e-12, atol=1e-12)
    for sign in ("tanh", "exact"):
        kw = dict(epsilon=0.07, cost_scale=0.3, sign=sign)
        new = NumpyClosedLoop(H, h0, coalitions, Lc, Lg, B, b, G, g, NumpyUSV(mu), gains,
                              numpy_disturbance(dist), **kw)
        old = LoopClosedLoop(H, h0, coalitions, Lc, Lg, B, b, G, g, LoopUSV(mu), gains,
                             lambda t: np.asarray(dist(t)), **kw)
        size = sum(int(np.prod(shape)) for _, shape in new.shapes)
        for _ in range(4):
            y, t = rng.normal(size=size) * 2.0, rng.uniform(0, 50)
            ref = old.rhs(t, y)
            assert np.abs(new.rhs(t, y) - ref).max() <= 1e-12 * np.abs(ref).max()
    # the plant alone, on a stack of agents: the regressor's expression and the acceleration
    usv, ref = NumpyUSV(mu), LoopUSV(mu)
    x, xd, yh, yt, u, d = rng.normal(size=(6, n, 3)) * 3.0
    U, known = usv.regressor(x, xd, yh, yt)
    acc = usv.acceleration(x, xd, u, d)
    for a in range(n):
        Ua, ka = ref.regressor(x[a], xd[a], yh[a], yt[a])
        assert np.allclose(U[a], Ua, rtol=0, atol=1e-12 * np.abs(Ua).max())
        assert np.allclose(known[a], ka, rtol=0, atol=1e-12 * np.abs(ka).max())
        assert np.allclose(acc[a], ref.acceleration(x[a], xd[a], u[a], d[a]), rtol=1e-12, atol=1e-14)
        assert np.allclose(usv.expression(mu, x, xd, yh, yt)[a], ref.expression(mu, x[a], xd[a], yh[a], yt[a]),
                           rtol=1e-12, atol=1e-12)


def test_numpy_disturbance_equals_jaxnes():
    """The baseline's numpy square waves and zero disturbance take jaxne's values (sinusoids:
    in the test above), and any other callable is used as it is."""
    rng = np.random.default_rng(2)
    cases = [SquareWaves(*(rng.uniform(0.1, 2.0, (3, 2)) for _ in range(3))), NoDisturbance(3, 2),
             lambda t: np.full((3, 2), t)]
    for dist in cases:
        f = numpy_disturbance(dist)
        for t in (0.0, 0.37, 12.5, 400.0):
            want = np.asarray(dist(t))
            assert f(t).shape == want.shape and np.allclose(f(t), want, rtol=1e-12, atol=1e-12)


def test_consensus_invariants_along_trajectory():
    game, cg, gg, ne = _setup()
    x0 = np.asarray(ne.x) + 1.0
    traj = jaxne.simulate(game, USV3DOF(), cg, gg, x0, 5.0, disturbance=paper_disturbance(4),
                          options=jaxne.SimulationOptions(dt=1e-3, save_every=0.25, chunks=2),
                          progress=False)
    st = traj.states
    rho = np.asarray(st.rho)  # (T, n, p): sum over each coalition's agents is invariant
    zeta = np.asarray(st.zeta)
    for members in game.coalitions:
        idx = list(members)
        assert np.abs(rho[:, idx].sum(1) - rho[0, idx].sum(0)).max() < 1e-10
        assert np.abs(zeta[:, idx].sum(1) - zeta[0, idx].sum(0)).max() < 1e-10
    assert np.abs(rho).max() > 1e-3 and np.abs(zeta).max() > 1e-3  # not trivially zero


@pytest.mark.parametrize("case", [
    pytest.param("usv-no-disturbance", marks=pytest.mark.slow),  # a sub-case of the next one
    "usv-paper-disturbance", "arm"])
def test_converges_to_certified_ne(case):
    """Exact sgn, fixed-step Heun, the paper's gains: the full loop reaches and stays below 1e-3."""
    r = 2 if case == "arm" else 3
    game, cg, gg, ne = _setup(r=r)
    assert ne.certificate.ok(1e-8, 1e-7)
    x0 = np.asarray(ne.x) + 0.5
    kw = dict(eta0="x0", estimates0="eta0")
    if case == "usv-paper-disturbance":
        kw.update(disturbance=paper_disturbance(4), d_hat0=4.0)  # d_hat(0) above the bound |d| = 3.6
    if case == "arm":
        kw.update(mu_hat0="plant")  # a correct prior: the light arm's gravity is not relearned here
    plant = TwoLinkArm() if case == "arm" else USV3DOF()
    traj = jaxne.simulate(game, plant, cg, gg, x0, 30.0, x_star=ne.x, progress=False,
                          options=jaxne.SimulationOptions(dt=1e-3, save_every=0.25, chunks=2), **kw)
    assert traj.status == "ok", traj.message
    err = np.asarray(traj.error_to(ne.x))
    late = traj.ts >= 25.0
    assert err[late].max() < 1e-3, err[late].max()
    final = jaxne.certify(game, np.asarray(traj.x[-1]))
    assert final.relative_exploitability < 1e-5
    # at the end eta ~ x and every agent's estimates agree with eta
    assert np.abs(np.asarray(traj.eta[-1]) - np.asarray(traj.x[-1])).max() < 1e-3
    est = np.asarray(traj.estimates[-1])
    assert np.abs(est - np.asarray(traj.eta[-1])[None]).max() < 1e-3


@pytest.mark.parametrize("scenario", ["usv-monotone", None])
def test_affine_tracker_fast_path_equals_autodiff(scenario):
    """Quadratic games read the tracker inputs off a precomputed Hessian: same numbers."""
    if scenario:
        from jaxne.scenarios import load

        sc = load(scenario)
        loop = ClosedLoop(sc.game, sc.plants, sc.coalition_graphs, sc.global_graph, NoDisturbance(12, 3),
                          jaxne.LoopOptions(cost_scale=0.03))
        n = 12
    else:
        game, cg, gg, _ = _setup()
        loop = ClosedLoop(game, USV3DOF(), cg, gg, NoDisturbance(4, 3))
        n = 4
    assert loop.quad_H is not None
    S = jax.random.normal(jax.random.PRNGKey(1), (n, n, 3)) * 100
    fast = loop.tracker_inputs(S)
    slow = loop.tracker_inputs(S, exact_autodiff=True)
    assert np.allclose(fast, slow, rtol=1e-10, atol=1e-8 * float(np.abs(slow).max()))


@pytest.mark.slow
def test_usv_monotone_reaches_the_oracles_ne():
    """The claim of docs/tutorials/paper-swarm.md: the full loop on usv-monotone (the paper's gains and disturbance,
    exact sgn) reaches the certified NE, below 1e-3 from 450 s to the end of 500 s."""
    sc = jaxne.scenarios.load("usv-monotone")
    ne = jaxne.solve_ne(sc.game)
    traj = sc.simulate(t1=500.0, x_star=ne.x, progress=False)
    err = np.asarray(traj.error_to(ne.x))
    assert traj.status == "ok" and err[traj.ts >= 450.0].max() < 1e-3


def test_a_game_without_constraints_reaches_its_ne():
    """No local and no coupling constraints (q = p = 0: empty multiplier blocks): four point
    masses with costs ||x_a||^2 reach the NE x* = 0."""
    problem = point_mass_problem(1.0, t1=20.0)
    assert problem.game.q == 0 and problem.game.p == 0
    traj = problem.simulate(progress=False)
    assert traj.status == "ok" and traj.states.omega.shape[-1] == 0 and traj.states.lam.shape[-1] == 0
    err = np.asarray(traj.error_to(np.zeros((4, 1))))
    assert err[-1] < 1e-3 and err[-1] < err[len(err) // 2] < err[0]


def test_sigma_one_is_the_printed_lagmulti_bit_for_bit_and_sigma_scales_the_consensus():
    """(LagMulti) with jaxne's consensus gain: sigma = 1 gives exactly the printed
    ``-lambda + P+(lambda) + G eta - g - L rho - L P+(lambda)`` and ``rho' = L P+(lambda)``
    (the same floating-point operations: equal bits), and sigma multiplies both Laplacian
    terms; the closed loop passes Gains.sigma to it."""
    import jax.numpy as jnp

    from jaxne.dynamics import coupling_multiplier_consensus

    rng = np.random.default_rng(3)
    n, p, r = 6, 2, 3
    graph = jaxne.Graph.disjoint_union([jaxne.Graph.from_edges(3, [(0, 1), (1, 2)], directed=False)] * 2)
    eta, G = rng.normal(size=(n, r)), rng.normal(size=(n, p, r))
    lam, rho, g = rng.normal(size=(n, p)), rng.normal(size=(n, p)), rng.normal(size=(n, p))
    pl = jax.nn.relu(lam)
    printed = (-lam + pl + jnp.einsum("apr,ar->ap", G, eta) - g - graph.laplacian_apply(rho)
               - graph.laplacian_apply(pl))
    dlam, drho = coupling_multiplier_consensus(eta, lam, rho, G, g, graph, 1.0)
    assert np.array_equal(np.asarray(dlam), np.asarray(printed))
    assert np.array_equal(np.asarray(drho), np.asarray(graph.laplacian_apply(pl)))
    d5, r5 = coupling_multiplier_consensus(eta, lam, rho, G, g, graph, 5.0)
    lap = np.asarray(graph.laplacian_apply(rho) + graph.laplacian_apply(pl))
    assert np.allclose(np.asarray(d5) - np.asarray(dlam), -4.0 * lap, rtol=1e-12, atol=1e-12)
    assert np.allclose(np.asarray(r5), 5.0 * np.asarray(drho), rtol=1e-12)
    # in the assembled field: Gains() (sigma 1) equals the paper's loop; sigma moves only lam, rho
    game, cg, gg, ne = _setup()
    loop = ClosedLoop(game, USV3DOF(), cg, gg)
    y = loop.initial_state(np.asarray(ne.x) + 1.0)
    y = jax.tree.map(lambda a: a + 0.1 * rng.normal(size=np.shape(a)), y)
    base, one, five = loop(0.0, y, Gains()), loop(0.0, y, Gains(sigma=1.0)), loop(0.0, y, Gains(sigma=5.0))
    for k in ("x", "xdot", "eta", "theta", "omega", "lam", "rho", "xi", "zeta", "s", "mu_hat", "d_hat"):
        assert np.array_equal(np.asarray(getattr(base, k)), np.asarray(getattr(one, k))), k
        same = np.array_equal(np.asarray(getattr(base, k)), np.asarray(getattr(five, k)))
        assert same == (k not in ("lam", "rho")), k
