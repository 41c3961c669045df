"""Beyond the ideal model (jaxne.Realism): off is the ideal loop bit for bit; limits hold;
sampled control converges to the continuous loop as its period shrinks; dropouts, delays and
noise follow their laws and do not depend on chunking or sharding; a sweep is the one-by-one runs."""

import json
import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxne
from jaxne.errors import ValidationError
from jaxne.montecarlo import montecarlo
from jaxne.scenarios import load
from jaxne.sweeps import sweep

DATA = pathlib.Path(__file__).with_name("data")
TINY = DATA / "tiny.toml"
FIELDS = ("x", "xdot", "mu_hat", "d_hat", "eta", "theta", "omega", "lam", "rho", "xi", "zeta", "s")


_SAMPLE = eqx.filter_jit(jaxne.ClosedLoop.sample)


def _sampler(loop):
    """``loop.sample`` compiled once (the time traced, not a static Python float)."""
    return lambda t, y, gains, h: _SAMPLE(loop, jnp.asarray(t), y, gains, h)


@eqx.filter_jit
def _period(loop, gains, y, k):
    """One communication period ``k``: new messages (``eta`` shifted by ``k + 1``), then the
    sample; returns the state before and after and what each arrow's sender sent."""
    y1 = eqx.tree_at(lambda s: s.eta, y, y.eta + (k + 1.0))
    y2 = loop.sample(k * 1e-3, y1, gains, 1e-3)
    return y1, y2, loop.messages(y1)["s"][loop.global_graph.senders]


def _final(problem, t1=0.5, **kw):
    return problem.simulate(t1=t1, progress=False, **kw)


def final_states(problem) -> dict:
    """Every state field and the controls of the ideal loop over [0, 0.5], as numpy arrays."""
    traj = _final(problem)
    assert traj.loop.realism.ideal and traj.states.held is None
    return {k: np.asarray(getattr(traj.states, k)) for k in FIELDS} | {"u": np.asarray(traj.controls()[0])}


def test_every_effect_off_is_the_plain_field_bit_for_bit_and_the_independent_baseline():
    """With every effect off the loop is the plain field of the paper's loop: a problem whose
    effects are switched off again (``Realism()``) gives the same states and controls bit for
    bit, and a loop with effects on, switched off with ``with_realism``, the same field bit for
    bit at random states. The plain loop itself follows the independent numpy baseline
    (benchmarks/baseline.py) over the same 500 Heun steps to 1e-9 of each field.

    This replaces the check against tests/data/ideal_loop_before_realism*.npz (files written by
    the commit before jaxne.Realism existed): issue 29 reorganised the field's arithmetic (only
    the nonzero entries of the gradient rows, neighbour lists, a written-out regressor), so its
    rounding is no longer the first release's; tests/test_field_structure.py checks every block
    against the baseline at random states and the trajectories over 1.5 s (exact sgn) and 2 s
    (tanh)."""
    from benchmarks.usv12 import baseline  # the numpy baseline, built for a problem

    plain = load(TINY)
    now = final_states(plain)
    on = plain.replace(realism=jaxne.Realism(actuators=jaxne.Actuators([15.0, 15.0, 1.5]),
                                             sensing=jaxne.Sensing([0.01, 0.01, 0.001])))
    off = final_states(on.replace(realism=jaxne.Realism()))
    assert all(np.array_equal(off[k], now[k]) for k in now)
    loop, y0 = plain.build()
    loop_on, _ = on.build()
    field = eqx.filter_jit(lambda lp, t, y: lp(t, y, plain.gains))
    rng = np.random.default_rng(11)
    for _ in range(3):
        y = jax.tree.map(lambda a: a + rng.normal(size=a.shape), y0)
        a, b = field(loop, jnp.asarray(0.3), y), field(loop_on.with_realism(jaxne.Realism()), jnp.asarray(0.3), y)
        assert all(np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k))) for k in FIELDS)
    base, yb = baseline(plain, "exact")
    dt = float(plain.options.dt)
    t = 0.0
    for _ in range(int(round(0.5 / dt))):
        k1 = base.rhs(t, yb)
        k2 = base.rhs(t + dt, yb + dt * k1)
        yb, t = yb + 0.5 * dt * (k1 + k2), t + dt
    ref = base.unpack(yb)
    order = [jaxne.plants.usv.USV_PARAM_NAMES.index(k) for k in loop.plant.param_names]
    pairs = {"x": "x", "xdot": "xd", "d_hat": "dh", "eta": "eta", "theta": "th", "omega": "om",
             "lam": "lam", "rho": "rho", "s": "s"}
    for k, kb in pairs.items():
        got, want = now[k][-1], ref[kb]
        if k == "s":
            got, want = [np.where(np.eye(4, dtype=bool)[..., None], 0.0, v) for v in (got, want)]
        assert np.abs(got - want).max() <= 1e-9 * max(np.abs(want).max(), 1e-300), k
    assert np.abs(now["mu_hat"][-1] - ref["mu"][:, order]).max() <= 1e-9 * np.abs(ref["mu"]).max()


LIMITS = {"actuators.limit": [15.0, 15.0, 1.5]}


@pytest.mark.slow  # compiles a 4-USV loop with realism on (CI's 5-minute budget)
def test_applied_inputs_never_exceed_the_limits_and_the_limits_bind():
    traj = _final(load(TINY, LIMITS))
    tau = np.asarray(traj.inputs())  # body-frame surge force, sway force, yaw moment
    lim = np.array([15.0, 15.0, 1.5])
    assert np.all(np.abs(tau) <= lim * (1 + 1e-12))
    assert np.abs(tau).max(axis=(0, 1))[0] > 0.9 * lim[0]  # the surge limit is reached
    ideal = np.asarray(_final(load(TINY)).inputs())
    assert np.all(np.abs(ideal).max(axis=(0, 1)) > 1.5 * lim)  # without limits: larger commands
    # the applied EL input is S(x) tau: the rotation of the body-frame input
    u = np.asarray(traj.controls()[0])
    phi = np.asarray(traj.x)[..., 2]
    c, s = np.cos(phi), np.sin(phi)
    assert np.allclose(u[..., 0], c * tau[..., 0] - s * tau[..., 1], atol=1e-9)
    assert np.allclose(u[..., 2], tau[..., 2], atol=1e-12)


def test_smooth_saturation_is_odd_monotone_below_the_limit_and_the_identity_near_zero():
    a = jaxne.Actuators([2.0, 0.5], mode="smooth")
    tau = jnp.linspace(-50, 50, 2001)[:, None] * jnp.ones(2)
    out = np.asarray(jaxne.dynamics.realism.saturate(tau, a))
    assert np.all(np.abs(out) <= [2.0, 0.5]) and np.all(np.diff(out, axis=0) >= -1e-15)  # XLA's tanh: ulps
    assert np.all(np.abs(out[900:1101]) < [2.0, 0.5])  # |tau| <= 5: strictly inside the limit
    assert np.allclose(out, -out[::-1]) and np.allclose(out[1000:1001] , 0.0)
    small = jnp.array([[1e-4, 1e-4]])
    assert np.allclose(jaxne.dynamics.realism.saturate(small, a), small, rtol=1e-7)


@pytest.mark.slow  # one more compiled program (anti_windup is static)
def test_anti_windup_stops_the_adaptive_laws_while_saturated():
    """Conditional integration: with the limit binding, d_hat and mu_hat integrate less."""
    wind = _final(load(TINY, LIMITS))
    aw = _final(load(TINY, LIMITS | {"actuators.anti_windup": True}))
    assert float(aw.states.d_hat[-1].sum()) < float(wind.states.d_hat[-1].sum())
    assert float(jnp.abs(aw.states.mu_hat[-1]).sum()) < float(jnp.abs(wind.states.mu_hat[-1]).sum())


@pytest.mark.slow  # a program of its own (control alone)
def test_sampled_control_approaches_the_continuous_loop_as_its_period_shrinks():
    base = load(TINY)
    ideal = np.asarray(_final(base, t1=1.0).x[-1])
    x0 = np.asarray(base.x0)
    diffs = []
    for period in (4e-3, 2e-3, 1e-3):  # dt = 1e-3
        x = np.asarray(_final(load(TINY, {"control.period": period}), t1=1.0).x[-1])
        diffs.append(np.linalg.norm(x - ideal) / np.linalg.norm(ideal - x0))
    assert diffs[0] > diffs[1] > diffs[2] and diffs[2] < 1e-3, diffs


#: control, communication and sensing on: one compiled program for the next two tests
SAMPLED = {"control.period": 1e-3, "communication.period": 1e-3, "sensing.noise": [0.0, 0.0, 0.0]}


def test_sampled_control_measures_with_the_noise_drawn_at_the_same_instant():
    """At a sample instant sensing draws first, then (EL_controller) runs on the state plus that
    draw, not the one held since the last instant: the held command is the controller's command
    on the state the jump map leaves."""
    pr = load(TINY, SAMPLED | {"sensing.noise": [0.05, 0.05, 0.01]})
    loop, y0 = pr.build()
    sample = _sampler(loop)
    y1 = sample(0.0, y0, pr.gains, 1e-3)
    y2 = sample(1e-3, y1, pr.gains, 1e-3)
    assert np.abs(np.asarray(y2.held.noise_x) - np.asarray(y1.held.noise_x)).max() > 1e-3  # fresh
    command = eqx.filter_jit(lambda lp, y, g: lp._command(y, lp._auxiliary(y, g)[1], g)[0])
    np.testing.assert_allclose(y2.held.tau, command(loop, y2, pr.gains), rtol=1e-10, atol=1e-10)


@pytest.mark.slow  # compiles a 4-USV loop with realism on (CI's 5-minute budget)
def test_sampling_every_step_without_loss_or_noise_stays_close_to_the_ideal_loop():
    ideal = np.asarray(_final(load(TINY), t1=1.0).x[-1])
    x = np.asarray(_final(load(TINY, SAMPLED), t1=1.0).x[-1])
    assert np.linalg.norm(x - ideal) / np.linalg.norm(ideal) < 1e-3


@pytest.mark.slow  # a program of its own (a direct rollout); draws are keyed by period index
def test_dropouts_and_noise_do_not_depend_on_where_a_horizon_is_cut():
    """What simulate's chunks do: one rollout over [0, 0.4] equals [0, 0.2] then [0.2, 0.4]."""
    import diffrax

    pr = load(TINY, SAMPLED | {"communication.dropout": 0.4, "sensing.noise": [0.05, 0.05, 0.01],
                               "control.period": 2e-3})
    loop, y0 = pr.build()
    solver = jaxne.Substepped(diffrax.Heun(), 100)
    go = lambda y, a, b: jax.tree.map(lambda v: v[-1], jaxne.rollout(  # noqa: E731
        loop, y, pr.gains, t0=jnp.asarray(a), t1=jnp.asarray(b), dt=0.1, solver=solver,
        max_steps=16).ys)
    whole = go(y0, 0.0, 0.4)
    cut = go(go(y0, 0.0, 0.2), 0.2, 0.4)
    for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(cut)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert float(whole.held.clock["communication"]) == 399.0  # a sample every step


def _comm_loop(dropout=0.0, delay=0):
    pr = load(TINY, {"communication.period": 1e-3, "communication.dropout": dropout,
                     "communication.delay": delay})
    loop, y0 = pr.build()
    return pr, loop, y0


def test_dropout_rate_and_a_lost_packet_keeps_the_last_value():
    """Each arrow delivers with probability 1 - p per period; a lost packet leaves the held value."""
    pr, loop, y = _comm_loop(dropout=0.3)
    arrived = arrows = 0
    for k in range(200):
        y1, y, sent = _period(loop, pr.gains, y, jnp.asarray(k, float))
        now, before = np.asarray(y.held.received["s"]), np.asarray(y1.held.received["s"])
        got = np.all(now == np.asarray(sent), axis=(1, 2))
        assert np.all(got | np.all(now == before, axis=(1, 2)))
        arrived, arrows = arrived + got.sum(), arrows + got.size
    assert abs(arrived / arrows - 0.7) < 0.05


def test_delay_delivers_the_message_sent_d_periods_earlier():
    pr, loop, y = _comm_loop(delay=3)
    sent = []
    for k in range(10):
        _, y, s = _period(loop, pr.gains, y, jnp.asarray(k, float))
        sent.append(np.asarray(s))
        if k >= 3:
            assert np.array_equal(np.asarray(y.held.received["s"]), sent[k - 3]), k


def test_noise_has_its_standard_deviation_and_is_reproducible():
    pr = load(TINY, {"sensing.noise": [0.5, 0.5, 0.1], "sensing.noise_rate": [2.0, 2.0, 1.0]})
    loop, y0 = pr.build()
    sample = _sampler(loop)
    draws = np.stack([np.asarray(sample(k * 1e-3, y0, pr.gains, 1e-3).held.noise_xd)
                      for k in range(150)])
    assert np.allclose(draws.reshape(-1, 3).std(axis=0), [2.0, 2.0, 1.0], rtol=0.1)
    again = np.asarray(_sampler(pr.build()[0])(7e-3, y0, pr.gains, 1e-3).held.noise_xd)
    assert np.array_equal(again, draws[7])
    other = load(TINY, {"sensing.noise": [0.5, 0.5, 0.1], "sensing.noise_rate": [2.0, 2.0, 1.0],
                        "sensing.seed": 1}).build()[0]
    assert not np.array_equal(np.asarray(_sampler(other)(7e-3, y0, pr.gains, 1e-3).held.noise_xd),
                              draws[7])


@pytest.mark.slow  # two Monte Carlo programs; the refusal is checked in test_bad_settings_name_the_field
def test_a_sweep_is_the_settings_run_one_by_one_on_the_same_samples():
    base = load(TINY)
    res = sweep(base, "communication.dropout", [0.0, 0.5], 2, 3, t1=0.2, progress=False)
    for v, got in zip(res.values, res.results):
        one = montecarlo(load(TINY, {"communication.dropout": v}), 2, 3, chunk=2, t1=0.2,
                         progress=False)
        assert np.allclose(got.error, one.error, rtol=1e-12, atol=1e-14)
        assert np.allclose(got.peak_u, one.peak_u, rtol=1e-12)
    assert not np.allclose(res.results[0].error, res.results[1].error)
    assert [r["value"] for r in res.rows()] == [0.0, 0.5]
    with pytest.raises(ValidationError, match="communication.delay"):
        sweep(base, "communication.delay", [0, 2], 1, 0, t1=0.1, progress=False)
    # a gain swept (the realism half unbatched) equals its values run one by one too
    res = sweep(base, "gains.alpha", [1.0, 2.0], 2, 3, t1=0.2, progress=False)
    for v, got in zip(res.values, res.results):
        one = montecarlo(load(TINY, {"gains.alpha": v}), 2, 3, chunk=2, t1=0.2, progress=False)
        assert np.allclose(got.error, one.error, rtol=1e-12, atol=1e-14)
    assert not np.allclose(res.results[0].error, res.results[1].error)


def test_a_sweep_batches_only_the_half_that_varies():
    """swept_stack: the unswept half (gains for a realism setting, realism for a gain) is None,
    so batch_rollout keeps it unbatched and vmap shares what does not vary across the batch."""
    from jaxne.batch._sweep import swept_stack

    base = load(TINY, {"actuators.limit": 10.0})
    limits = [base.with_setting("actuators.limit", v) for v in (10.0, 20.0, 40.0)]
    g, r = swept_stack([(p.gains, p.realism) for p in limits])
    assert g is None and r.actuators.limit.shape == (3, 3) and r.actuators.limit[2, 0] == 40.0
    alphas = [base.with_setting("gains.alpha", v) for v in (1.0, 2.0)]
    g, r = swept_stack([(p.gains, p.realism) for p in alphas])
    assert r is None and np.array_equal(np.asarray(g.alpha), [1.0, 2.0])


def test_bad_settings_name_the_field():
    with pytest.raises(ValidationError, match=r"communication\.dropout"):
        load(TINY, {"communication.dropout": 1.0})
    with pytest.raises(ValidationError, match=r"actuators\.limit.*shape"):
        load(TINY, {"actuators.limit": [1.0, 2.0]})
    with pytest.raises(ValidationError, match=r"control\.period.*shorter than the step"):
        load(TINY, {"control.period": 1e-4})
    with pytest.raises(ValidationError, match=r"actuators\.anti_windup"):
        load(TINY, {"actuators.limit": 1.0, "actuators.anti_windup": 1})
    with pytest.raises(ValidationError, match=r"simulation\.solver"):
        load(TINY, {"control.period": 1e-3, "simulation.solver": "tsit5"})
    with pytest.raises(ValidationError, match=r"communication\.delay"):  # before compiling
        sweep(load(TINY), "communication.delay", [0, 2], 1, 0, t1=0.1, progress=False)


@pytest.mark.slow
def test_usv_monotone_sampled_every_step_is_within_1e3_of_the_ideal_loop_at_20_s():
    """Issue 16's acceptance: T_c = T_comm = dt and p = 0 on usv-monotone, 20 s, at dt = 2.5e-4.

    At dt = 1e-3 the held command diverges (non-finite at t = 5.5 s with control and
    communication sampled every step; docs/tutorials/realism.md, "The four effects in full"):
    the hold removes Heun's second-stage evaluation of the sgn term, the chattering then feeds
    d_hat' = e^T sgn(e) faster, and the larger d_hat chatters more. At dt = 2.5e-4 both loops
    are resolved and agree."""
    dt = {"simulation.dt": 2.5e-4}
    ideal = load("usv-monotone", dt).simulate(t1=20.0, progress=False)
    over = dt | {"control.period": 2.5e-4, "communication.period": 2.5e-4}
    sampled = load("usv-monotone", over).simulate(t1=20.0, progress=False)
    assert sampled.status == "ok"
    a, b = np.asarray(ideal.x[-1]), np.asarray(sampled.x[-1])
    assert np.linalg.norm(b - a) / np.linalg.norm(a) < 1e-3


@pytest.mark.slow  # compiles a 4-USV loop with realism on (CI's 5-minute budget)
def test_a_run_that_blows_up_beyond_the_ideal_model_is_flagged_with_its_agents():
    """Absurd sensing noise makes the loop non-finite: flagged with when and where, like any
    other fault (the held values are not an agent's state)."""
    pr = load(TINY, SAMPLED | {"sensing.noise_rate": [1e5, 1e5, 1e5]})  # the same program
    traj = _final(pr)
    assert traj.status == "non-finite" and traj.fault_agents == (0, 1, 2, 3) and traj.t_fault


@pytest.mark.slow  # one more sweep program; the library sweep is tested above
def test_cli_montecarlo_sweep_writes_the_table_and_the_figure(tmp_path):
    from jaxne.cli import main

    out = tmp_path / "sw"
    assert main(["montecarlo", str(TINY), "--samples", "2", "--t1", "0.2", "--sweep",
                 "actuators.limit=10,40", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["setting"] == "actuators.limit" and [r["value"] for r in doc["rows"]] == [10, 40]
    assert all(r["samples"] == 2 and r["non_finite"] == 0 for r in doc["rows"])
    assert (out / "sweep.png").stat().st_size > 0
