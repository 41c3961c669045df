"""jaxne.rollout composes with jit, vmap, jacfwd and grad; simulate compiles once per problem."""


import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne._integrate import stepping
from jaxne.disturbances import paper_disturbance
from jaxne.plants import USV3DOF
from jaxne.random_games import random_quadratic_game


def _problem(sign="tanh"):
    """Four USVs in two coalitions of a random strongly monotone game (small: fast to compile)."""
    game = random_quadratic_game(3, 4, 3, 2, margin=1.0)
    pair = jaxne.Graph.from_edges(2, [(0, 1)], directed=False)
    ring = jaxne.Graph.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 0)], directed=True)
    x0 = np.random.default_rng(0).normal(size=(4, 3))
    return jaxne.Problem(game, USV3DOF(), [pair, pair], ring, x0, disturbance=paper_disturbance(4),
                         loop=jaxne.LoopOptions(sign=sign, eta0="x0", estimates0="eta0"), t1=2.0)


PROBLEM = _problem()
LOOP, Y0 = PROBLEM.build()
X_STAR = jnp.asarray(jaxne.solve_ne(PROBLEM.game).x)
FIXED = dict(t1=2.0, dt=0.5, solver=jaxne.Substepped(diffrax.Heun(), 500))  # Heun, dt = 1e-3


def _final_x(gains, **kw):
    return jaxne.rollout(LOOP, Y0, gains, **{**FIXED, **kw}).ys.x[-1]


@pytest.mark.slow  # 18 s of compiling three programs; rollout under jit and vmap is checked by the vmap tests below
def test_rollout_under_jit_equals_eager_and_matches_simulate():
    eager = _final_x(jaxne.Gains())
    jitted = jax.jit(lambda g: _final_x(g))(jaxne.Gains())
    assert np.abs(np.asarray(eager) - np.asarray(jitted)).max() < 1e-12  # one compilation vs another
    traj = PROBLEM.simulate(progress=False, options=jaxne.SimulationOptions(solver="heun", dt=1e-3))
    assert np.abs(np.asarray(traj.x[-1]) - np.asarray(eager)).max() < 1e-9


def test_vmap_over_eight_gain_sets_equals_one_at_a_time():
    alphas = jnp.linspace(2.0, 6.0, 8)
    batch = jaxne.Gains(alphas, 13.0 * jnp.ones(8), 3.0 * jnp.ones(8), jnp.linspace(10, 30, 8))
    xs = jax.jit(jax.vmap(_final_x))(batch)
    for k in (0, 3, 7):
        one = _final_x(jaxne.Gains(alphas[k], 13.0, 3.0, batch.kappa[k]))
        assert np.abs(np.asarray(xs[k]) - np.asarray(one)).max() < 1e-9
    assert np.abs(np.asarray(xs[0]) - np.asarray(xs[7])).max() > 1e-3  # the gains matter


def _shifted(s):
    return eqx.tree_at(lambda y: (y.x, y.eta, y.s), Y0, (Y0.x + s, Y0.eta + s, Y0.s + s))


def test_vmap_over_initial_states_plants_and_disturbances():
    """One vmapped program over initial states, plant parameters and disturbances at once:
    each batch element changes one of them, and equals its own unbatched rollout."""
    g = jaxne.Gains()
    mu, dist = LOOP.plant.mu, LOOP.disturbance
    stack = lambda *trees: jax.tree.map(lambda *a: jnp.stack(a), *trees)
    y0s = stack(Y0, _shifted(0.5), Y0, Y0)
    mus = stack(mu, mu, jax.tree.map(lambda a: 1.1 * a, mu), mu)
    dists = stack(dist, dist, dist, jax.tree.map(lambda a: 0.0 * a, dist))
    one = lambda y, m, d: jaxne.rollout(LOOP.with_plant_parameters(m).with_disturbance(d), y, g,
                                        **FIXED).ys.x[-1]
    batch = np.asarray(jax.jit(jax.vmap(one))(y0s, mus, dists))
    base = np.asarray(_final_x(g))
    assert np.abs(batch[0] - base).max() < 1e-9
    for k in (1, 2, 3):
        alone = np.asarray(one(*jax.tree.map(lambda a, k=k: a[k], (y0s, mus, dists))))
        assert np.abs(batch[k] - alone).max() < 1e-9, k
        assert np.abs(batch[k] - base).max() > 1e-6, k  # the change matters


def _loss(log_gains, adjoint):
    g = jaxne.Gains(*jnp.exp(log_gains))
    x = jaxne.rollout(LOOP, Y0, g, adjoint=adjoint, **FIXED).ys.x[-1]  # 2 s of Heun, dt = 1e-3
    return jnp.sum((x - X_STAR) ** 2)


_THETA = jnp.log(jnp.array([3.0, 13.0, 3.0, 19.0]))
#: jax.jacfwd of the 2-s loss (ForwardMode adjoint), the loss itself as auxiliary output
_FORWARD = jax.jit(jax.jacfwd(lambda t: (_loss(t, diffrax.ForwardMode()),) * 2, has_aux=True))


@pytest.mark.slow  # the default suite checks forward mode through rollouts in test_tune's sensitivity test
def test_jacfwd_matches_central_differences():
    """d loss / d log-gains of a 2-s smooth-sign rollout by forward mode (jax.jacfwd with
    diffrax.ForwardMode) agrees with central differences to 1e-4 relative (the differences
    use the same program's primal values: one compilation)."""
    fwd = np.asarray(_FORWARD(_THETA)[0])
    value = lambda t: float(_FORWARD(t)[1])
    h = 1e-5
    fd = np.array([(value(_THETA.at[k].add(h)) - value(_THETA.at[k].add(-h))) / (2 * h)
                   for k in range(4)])
    scale = np.abs(fd).max()
    assert scale > 0 and np.all(np.abs(fd) > 1e-6 * scale)  # every gain moves the loss
    assert np.allclose(fwd, fd, rtol=1e-4, atol=1e-4 * scale), (fwd, fd)


@pytest.mark.slow  # reverse mode through the loop compiles for 20 s (tuning uses forward mode)
def test_grad_with_checkpointed_adjoint_equals_jacfwd():
    """Reverse mode (jax.grad, diffrax.RecursiveCheckpointAdjoint) equals forward mode."""
    rev = np.asarray(jax.jit(jax.grad(lambda t: _loss(t, diffrax.RecursiveCheckpointAdjoint())))(_THETA))
    fwd = np.asarray(_FORWARD(_THETA)[0])
    assert np.allclose(rev, fwd, rtol=1e-8, atol=1e-10 * np.abs(fwd).max())


def test_running_cost_integrates_the_effort():
    """The integrated effort from running_cost equals a trapezoid of sum ||u||^2 on a fine grid."""
    ts = jnp.linspace(0.0, 0.5, 501)
    sol = jaxne.rollout(LOOP, Y0, jaxne.Gains(), t1=0.5, dt=1e-3, solver=diffrax.Heun(),
                        saveat=diffrax.SaveAt(ts=ts), running_cost=jaxne.metrics.effort_rate)
    y, effort = sol.ys
    u = jax.jit(jax.vmap(lambda t, s: LOOP.outputs(t, s, jaxne.Gains()).u))(ts, y)
    trap = np.trapezoid(np.sum(np.asarray(u) ** 2, axis=(1, 2)), np.asarray(ts))
    assert abs(float(effort[-1]) - trap) <= 1e-3 * trap


def test_substepped_equals_plain_fixed_steps():
    """k Heun steps inside one diffrax step: the same solution as k diffrax Heun steps."""
    ts = jnp.array([0.5, 1.0])
    plain = jaxne.rollout(LOOP, Y0, jaxne.Gains(), t1=1.0, dt=1e-3, saveat=diffrax.SaveAt(ts=ts),
                          solver=diffrax.Heun())
    sub = jaxne.rollout(LOOP, Y0, jaxne.Gains(), t1=1.0, dt=0.5, saveat=diffrax.SaveAt(ts=ts),
                        solver=jaxne.Substepped(diffrax.Heun(), 500))
    assert np.abs(np.asarray(plain.ys.x) - np.asarray(sub.ys.x)).max() < 1e-9
    # fixed steps: max_steps is the step count plus a margin, not diffrax's generic bound
    assert 1000 < int(plain.stats["max_steps"]) <= 1000 + 17 and 2 < int(sub.stats["max_steps"]) <= 2 + 17
    with pytest.raises(TypeError, match="Heun"):
        jaxne.Substepped(diffrax.Tsit5(), 3)


@pytest.mark.slow
def test_step_schedule_is_plain_fixed_steps_on_each_phase():
    """dt_after: Heun at dt = 1e-3 up to 1 s, then at 2.5e-3 s: on each phase the plain diffrax
    Heun solution at that step, from the state saved at the switch (and not the solution at
    1e-3 continued)."""
    problem = _problem(sign="exact")
    loop, y0 = problem.build()
    opts = jaxne.SimulationOptions(solver="heun", dt=1e-3, dt_after=[[1.0, 2.5e-3]], save_every=0.5)
    traj = problem.simulate(t1=2.0, options=opts, progress=False)
    assert traj.status == "ok" and np.allclose(traj.ts, [0, 0.5, 1.0, 1.5, 2.0])
    f = jnp.asarray

    def plain(y, t0, dt):  # one compiled program for all three: times and step traced
        return jaxne.rollout(loop, y, problem.gains, t0=f(t0), t1=f(t0 + 1.0), dt=f(dt),
                             solver=diffrax.Heun(), max_steps=1016,
                             saveat=diffrax.SaveAt(ts=f([t0 + 0.5, t0 + 1.0]))).ys.x

    y1 = jax.tree.map(lambda a: f(a[2]), traj.states)
    phases = np.concatenate([plain(y0, 0.0, 1e-3), plain(y1, 1.0, 2.5e-3)])
    assert np.abs(np.asarray(traj.x[1:]) - phases).max() < 1e-9
    assert np.abs(np.asarray(traj.x[3:]) - np.asarray(plain(y1, 1.0, 1e-3))).max() > 1e-9


def test_step_schedule_is_checked_and_refused_where_it_would_be_ignored():
    opts = jaxne.SimulationOptions(solver="heun", dt=1e-3, dt_after=[[1.0, 2.5e-3]], save_every=0.5)
    assert opts.dt_after == ((1.0, 2.5e-3),)
    assert stepping(opts, 32.0, schedule=True)[0].substeps == 100  # gcd of 500 and 200 steps per save
    for bad in ([[0.7, 1e-3]], [[1.0, 3e-3]], [[1.0, 1e-3], [1.0, 2e-3]], [[1.0, -1e-3]], [1.0]):
        with pytest.raises(jaxne.errors.ValidationError, match="dt_after"):
            jaxne.SimulationOptions(dt_after=bad)  # off the grid, not dividing 0.5 s, not increasing, ...
    with pytest.raises(jaxne.errors.ValidationError, match="dt_after"):
        jaxne.SimulationOptions(solver="tsit5", dt_after=[[1.0, 2e-3]])
    with pytest.raises(jaxne.errors.ValidationError, match="dt_after"):
        stepping(opts, 1.0)  # Monte Carlo, sweeps, tuning: dt throughout


def test_simulate_compiles_once_across_horizons():
    """A new t1 reuses the compiled solve: no backend compilation on the second horizon."""
    problem = _problem(sign="exact")
    compiles = []
    listener = lambda event, duration, **kw: compiles.append(event) if "backend_compile" in event else None
    problem.simulate(t1=1.0, progress=False)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        for t1 in (3.0, 7.25):
            traj = problem.simulate(t1=t1, progress=False)
            assert traj.status == "ok" and traj.ts[-1] == t1
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert compiles == []


def test_gains_validate_concrete_values_and_skip_tracers():
    with pytest.raises(jaxne.errors.ValidationError, match="gains.kappa"):
        jaxne.Gains(kappa=jnp.array([1.0, -1.0]))
    with pytest.raises(jaxne.errors.ValidationError, match="gains.alpha"):
        jaxne.Gains(alpha="fast")
    assert float(jax.jit(lambda a: jaxne.Gains(alpha=a).alpha)(-1.0)) == -1.0  # traced: not checked


def test_loop_options_are_checked_once_and_name_the_field():
    for kw, field in ((dict(sign="sgn"), "loop.sign"), (dict(epsilon=0.0), "loop.epsilon"),
                      (dict(mu_hat0="nominal"), "loop.mu_hat0"), (dict(d_hat0=-1.0), "loop.d_hat0"),
                      (dict(cost_scale=float("nan")), "loop.cost_scale")):
        with pytest.raises(jaxne.errors.ValidationError, match=field):
            jaxne.LoopOptions(**kw)
    lo = jaxne.LoopOptions(mu_hat0=np.ones((4, 10)), cost_scale=0.5)
    assert hash(lo) == hash(jaxne.LoopOptions(mu_hat0=np.ones((4, 10)), cost_scale=0.5))
    assert lo.changed_from_printed() == {"mu_hat0": "array", "cost_scale": 0.5}
    y = jaxne.ClosedLoop(PROBLEM.game, USV3DOF(), PROBLEM.coalition_graphs, PROBLEM.global_graph,
                         options=lo).initial_state(PROBLEM.x0)
    assert np.array_equal(np.asarray(y.mu_hat), np.ones((4, 10)))


def test_simulate_refuses_an_unknown_keyword_by_name():
    """The first release's keyword form: a misspelt loop option is named, nothing runs."""
    with pytest.raises(jaxne.errors.ValidationError, match="sgn: unknown keyword argument"):
        jaxne.simulate(PROBLEM.game, PROBLEM.plants, PROBLEM.coalition_graphs, PROBLEM.global_graph,
                       PROBLEM.x0, 1.0, sgn="tanh")


def test_simulate_arguments_checked_at_the_boundary():
    """Dicts for gains and options are accepted (their entries replace the problem's); a wrong
    type, an unknown name, an x_star or a disturbance of the wrong shape is named before any
    compilation (before: AttributeError, a numpy broadcast error, an XLA dot_general error)."""
    from jaxne.disturbances import NoDisturbance

    problem = _problem(sign="exact")  # the program test_simulate_compiles_once_across_horizons compiled
    ref = problem.simulate(t1=1.0, progress=False, gains=jaxne.Gains(alpha=5.0))
    for tr in (problem.simulate(t1=1.0, progress=False, gains={"alpha": 5.0}, options={"dt": 1e-3}),
               jaxne.simulate(problem, 1.0, gains={"alpha": 5.0}, progress=False),
               problem.replace(gains={"alpha": 5.0}).simulate(t1=1.0, progress=False),
               jaxne.Problem(problem.game, problem.plants, problem.coalition_graphs, problem.global_graph,
                             problem.x0, gains={"alpha": 5.0}, loop=problem.loop, options={"dt": 1e-3},
                             disturbance=problem.disturbance).simulate(t1=1.0, progress=False)):
        assert tr.status == "ok" and np.array_equal(np.asarray(tr.x), np.asarray(ref.x))
    V = jaxne.errors.ValidationError
    for kw, match in ((dict(gains={"alfa": 1.0}), r"^gains\['alfa'\]: unknown name.*'alpha'"),
                      (dict(gains={"alpha": -1.0}), r"^gains.alpha: must be a finite positive number"),
                      (dict(gains=[3, 13, 3, 19]), r"^gains: expected a jaxne.Gains or a dict"),
                      (dict(options={"dtt": 1e-3}), r"^options\['dtt'\]: unknown name"),
                      (dict(options={"dt": -1.0}), r"^options.dt: must be a finite positive"),
                      (dict(options="fast"), r"^options: expected a jaxne.SimulationOptions"),
                      (dict(x_star=np.zeros(3)), r"^x_star: expected shape \(n, r\) = \(4, 3\), got \(3,\)"),
                      (dict(x_star=np.full((4, 3), np.nan)), r"^x_star: non-finite"),
                      (dict(disturbance=NoDisturbance(4, 2)), r"^disturbance: d\(t\) must return .* \(n, r\) = "
                                                              r"\(4, 3\), got \(4, 2\)"),
                      (dict(disturbance=lambda t: jnp.zeros(3)), r"^disturbance: .* got \(3,\)"),
                      (dict(disturbance="paper"), r"^disturbance: must be a callable d\(t\), got str")):
        with pytest.raises(V, match=match):
            problem.simulate(t1=1.0, progress=False, **kw)
    with pytest.raises(V, match=r"^problem.options\['dtt'\]: unknown name"):
        problem.replace(options={"dtt": 1.0})
