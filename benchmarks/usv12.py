"""jaxne against the plain numpy + scipy implementation on the 12-USV scenario, in one run.

- adaptive, smooth sign (tanh): diffrax Tsit5 + PID against scipy RK45, the same tolerances,
  the same horizon; the final states must agree;
- fixed step, exact sgn: Heun steps per second, jaxne against a plain numpy loop of Heun on
  the baseline's right-hand side (vectorised over agents, disturbance in numpy);
- compile time, measured separately (first call minus a second, compiled, call);
- fixed step, exact sgn, per Heun step: ``simulate`` against the numba loop a strong user writes
  for one fast rollout (:mod:`benchmarks.numba_loop`, one thread), the same horizon, ``dt`` and
  number of steps, both compiled first, timed alternately, best of each
  (:func:`versus_numba`; ``python -m benchmarks.usv12`` prints it).
"""

from __future__ import annotations

import time

import numpy as np

import jaxne
from jaxne.scenarios import load

from .baseline import NumpyClosedLoop, NumpyUSV, numpy_disturbance, quadratic_model


def baseline(sc, sign):
    game = sc.game
    H, h0 = quadratic_model(game)
    mu = [float(sc.plants.mu[k]) for k in jaxne.plants.TABLE_I]  # Table I's order
    Lc = np.zeros((game.n, game.n))
    for i, g in enumerate(sc.coalition_graphs):
        s = game.coalition_starts[i]
        Lc[s:s + g.n, s:s + g.n] = g.laplacian()
    base = NumpyClosedLoop(H, h0, game.coalitions, Lc, sc.global_graph.laplacian(), game.local_A,
                           game.local_b, game.coupling_A, game.coupling_b, NumpyUSV(mu),
                           tuple(sc.gains.to_dict()[k] for k in ("alpha", "beta", "gamma", "kappa")),
                           numpy_disturbance(sc.disturbance), epsilon=sc.epsilon,
                           cost_scale=sc.cost_scale, sign=sign)
    n, z = game.n, np.zeros
    x0 = np.asarray(sc.x0)
    eta0 = x0 if sc.eta0 == "x0" else z((n, 3))
    s0 = np.broadcast_to(eta0, (n, n, 3)) if sc.estimates0 == "eta0" else z((n, n, 3))
    y0 = base.pack(dict(x=x0, xd=z((n, 3)), mu=z((n, 10)), dh=z(n), eta=eta0, th=z((n, 3)),
                        om=z((n, game.q)), lam=z((n, game.p)), rho=z((n, game.p)),
                        xi=z((n, n, 3)), zeta=z((n, n, 3)), s=s0))
    return base, y0


def numpy_heun_seconds(sc, steps: int, dt: float) -> float:
    """Wall time of ``steps`` plain Heun steps of the numpy baseline (exact sgn) from ``x0``."""
    base, y = baseline(sc, "exact")
    t = time.perf_counter()
    tt = 0.0
    for _ in range(steps):
        k1 = base.rhs(tt, y)
        k2 = base.rhs(tt + dt, y + dt * k1)
        y = y + 0.5 * dt * (k1 + k2)
        tt += dt
    return time.perf_counter() - t


def adaptive(t1: float = 1.0, rtol: float = 1e-6, atol: float = 1e-8) -> dict:
    """Tsit5 (jaxne) against RK45 (scipy) with the tanh sign over ``t1`` seconds."""
    sc = load("usv-monotone")
    opts = jaxne.SimulationOptions(solver="tsit5", dt=1e-3, rtol=rtol, atol=atol, save_every=t1,
                                   chunks=1, max_steps=1_000_000)
    t = time.perf_counter()
    sc.simulate(t1=t1, sign="tanh", options=opts, progress=False)
    first = time.perf_counter() - t
    t = time.perf_counter()
    tr = sc.simulate(t1=t1, sign="tanh", options=opts, progress=False)
    t_jax = time.perf_counter() - t
    base, y0 = baseline(sc, "tanh")
    t = time.perf_counter()
    sol = base.solve(y0, t1, [t1], rtol=rtol, atol=atol)
    t_scipy = time.perf_counter() - t
    x_scipy = base.unpack(sol.y[:, -1])["x"]
    x_jax = np.asarray(tr.x[-1])
    return {"t1": t1, "rtol": rtol, "atol": atol, "jaxne_s": t_jax, "scipy_s": t_scipy,
            "compile_s": first - t_jax, "speedup_vs_scipy": t_scipy / t_jax,
            "scipy_rhs_evaluations": int(sol.nfev),
            "final_state_max_rel_difference": float(np.abs(x_jax - x_scipy).max() / np.abs(x_scipy).max())}


def fixed_step(steps_jax: int = 20_000, steps_numpy: int = 2_000, dt: float = 1e-3) -> dict:
    """Heun steps per second with the exact sgn: jaxne against a plain numpy loop."""
    sc = load("usv-monotone")
    t1 = steps_jax * dt
    opts = jaxne.SimulationOptions(solver="heun", dt=dt, save_every=t1, chunks=1)
    sc.simulate(t1=10 * dt, options=opts, progress=False)  # compiles the same solve (one save)
    t = time.perf_counter()
    sc.simulate(t1=t1, options=opts, progress=False)
    t_jax = time.perf_counter() - t
    t_np = numpy_heun_seconds(sc, steps_numpy, dt)
    return {"dt": dt, "jaxne_steps_per_s": steps_jax / t_jax, "numpy_steps_per_s": steps_numpy / t_np,
            "speedup_fixed_step": (steps_jax / t_jax) / (steps_numpy / t_np)}


def adaptive_full_horizon(t1: float = 600.0, rtol: float = 1e-6, atol: float = 1e-8) -> dict:
    """Tsit5 (jaxne) against RK45 (scipy) with the tanh sign over the full horizon ``t1``, with
    jaxne's fixed cost per call (a call over 0.01 s: checks, set-up, transfers, a few steps)
    apart from the whole run."""
    import diffrax
    import equinox as eqx

    sc = load("usv-monotone")
    opts = jaxne.SimulationOptions(solver="tsit5", dt=1e-3, rtol=rtol, atol=atol, save_every=t1,
                                   chunks=1, max_steps=10_000_000)
    run = lambda t: sc.simulate(t1=t, sign="tanh", options=opts, progress=False)
    short = 0.01
    run(short)
    fixed = min(_timed(lambda: run(short)) for _ in range(5))
    t = time.perf_counter()
    tr = run(t1)
    t_jax = time.perf_counter() - t
    loop, y0 = sc.replace(sign="tanh").build()
    sol = eqx.filter_jit(lambda y: jaxne.rollout(
        loop, y, sc.gains, t1=t1, dt=1e-3, solver=diffrax.Tsit5(), max_steps=10_000_000,
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol)))(y0)
    base, y = baseline(sc, "tanh")
    t = time.perf_counter()
    ref = base.solve(y, t1, [t1], rtol=rtol, atol=atol)
    t_scipy = time.perf_counter() - t
    x_scipy = base.unpack(ref.y[:, -1])["x"]
    return {"t1": t1, "rtol": rtol, "atol": atol, "jaxne_s": t_jax, "scipy_s": t_scipy,
            "jaxne_fixed_cost_per_call_s": fixed, "jaxne_steps": int(sol.stats["num_steps"]),
            "scipy_rhs_evaluations": int(ref.nfev), "speedup_vs_scipy": t_scipy / t_jax,
            "speedup_vs_scipy_less_fixed_cost": t_scipy / max(t_jax - fixed, 1e-12),
            "final_state_max_rel_difference": float(np.abs(np.asarray(tr.x[-1]) - x_scipy).max()
                                                    / np.abs(x_scipy).max())}


def versus_numba(t1: float = 20.0, dt: float = 1e-3, repeats: int = 5) -> dict:
    """Seconds per Heun step (exact sgn), ``simulate`` against the numba loop, side by side.

    Both integrate ``usv-monotone`` from its initial state over ``t1`` at ``dt`` (the same steps);
    ``simulate`` saves once (at ``t1``, one chunk), as in :func:`fixed_step`, so what is timed is
    its steps plus its fixed cost per call. ``per_step_ratio_vs_numba`` is jaxne's best time over
    numba's (above 1: jaxne is slower). Without numba the numba fields are ``None``, with a note.
    """
    from .numba_loop import available, from_baseline

    sc = load("usv-monotone")
    steps = int(round(t1 / dt))
    opts = jaxne.SimulationOptions(solver="heun", dt=dt, save_every=t1, chunks=1)
    run_jax = lambda: sc.simulate(t1=t1, options=opts, progress=False)
    tr = run_jax()  # compiles the timed solve
    out = {"t1": t1, "dt": dt, "steps": steps, "repeats": repeats}
    if not available():
        t_jax = min(_timed(run_jax) for _ in range(repeats))
        return {**out, "jaxne_us_per_step": 1e6 * t_jax / steps, "numba_us_per_step": None,
                "per_step_ratio_vs_numba": None,
                "note": "numba is not installed (pip install numba, or the bench extra)"}
    loop, base, y0 = from_baseline(sc, "exact")
    loop.heun(y0, 0.0, dt, 2)  # compiles
    t_jax, t_nb = [], []
    for _ in range(repeats):  # interleaved, best of each: the machine is shared and noisy
        t_nb.append(_timed(lambda: loop.heun(y0, 0.0, dt, steps)))
        t_jax.append(_timed(run_jax))
    x_nb = base.unpack(loop.heun(y0, 0.0, dt, steps))["x"]
    x_jax = np.asarray(tr.x[-1])
    return {**out, "jaxne_us_per_step": 1e6 * min(t_jax) / steps,
            "numba_us_per_step": 1e6 * min(t_nb) / steps,
            "per_step_ratio_vs_numba": min(t_jax) / min(t_nb),
            "per_step_ratio_median_of_pairs": float(np.median([a / b for a, b in zip(t_jax, t_nb)])),
            "jaxne_runs_s": t_jax, "numba_runs_s": t_nb,
            "numba_hessian_entries": loop.nnz,
            # same problem: the exact sgn's loop spreads rounding differences (numba's own 1-ulp
            # perturbations of y0 reach about 1e-5 of the state by 2 s), so this is no rounding check
            "final_x_max_rel_difference_vs_jaxne": float(np.abs(x_nb - x_jax).max() / np.abs(x_jax).max())}


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    import json

    print(json.dumps(versus_numba(), indent=2))
