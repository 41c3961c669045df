"""``simulate`` per fixed step against a hand-written ``lax.scan`` Heun loop, side by side.

Both integrate the same :class:`jaxne.ClosedLoop` field of ``usv-monotone`` (exact sgn,
Heun, the scenario's ``dt``) and save on the same grid (every ``save_every`` seconds). The
hand-written loop is what a competent JAX user would write: an outer ``lax.scan`` over save
points, an inner ``fori_loop`` of Heun steps, one jitted call. ``simulate`` is timed as a user
calls it (chunks, progress checks, transfers to numpy), after a warm-up on a shorter horizon
(which shares its compilation). The two are timed alternately ``repeats`` times; the ratio is
that of the best runs (the median ratio of the pairs is reported too). ``simulate``'s fixed
cost per call (checks, set-up, transfers: a run of one save interval, less that interval's
steps at the scan's rate) is reported apart.
``python -m benchmarks.rollout`` prints the numbers.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxne.scenarios import load

from .timing import timed


def scan_heun(loop, y0, gains, dt: float, steps_per_save: int, saves: int):
    """Heun's method by hand: ``saves`` states, one every ``steps_per_save`` steps of ``dt``
    (step ``i`` of save interval ``k`` starts at ``t = k T + i dt``, ``T = steps_per_save dt``)."""
    every = steps_per_save * dt

    def save(y, k):
        def step(i, y):
            t = k * every + i * dt
            k1 = loop(t, y, gains)
            k2 = loop(t + dt, jax.tree.map(lambda a, b: a + dt * b, y, k1), gains)
            return jax.tree.map(lambda a, b, c: a + 0.5 * dt * (b + c), y, k1, k2)

        y = jax.lax.fori_loop(0, steps_per_save, step, y)
        return y, y

    return jax.lax.scan(save, y0, jnp.arange(saves, dtype=float))[1]


def per_step(t1: float = 20.0, scenario: str = "usv-monotone", repeats: int = 5) -> dict:
    """Microseconds per Heun step of ``simulate`` and of the hand-written scan, and their ratio."""
    sc = load(scenario)
    loop, y0 = sc.build()
    dt, every = sc.options.dt, sc.options.save_every
    k = int(round(every / dt))
    saves = int(round(t1 / every))
    steps = saves * k
    scan = eqx.filter_jit(scan_heun)
    run_scan = lambda: jax.block_until_ready(scan(loop, y0, sc.gains, dt, k, saves))
    # per step at one dt: the scenario's step schedule (usv-monotone's longer steps from 10 s)
    # is left out, so both take the same steps
    plain = dataclasses.replace(sc.options, dt_after=())
    run_sim = lambda: sc.simulate(t1=t1, options=plain, progress=False)
    run_scan()
    sc.simulate(t1=min(t1, 4 * every), options=plain, progress=False)  # compiles what the full run uses
    t_scan, t_sim = [], []
    for _ in range(repeats):  # interleaved, best of each: the machine is shared and noisy
        t_scan.append(timed(run_scan))
        t_sim.append(timed(run_sim))
    pairs = [a / b for a, b in zip(t_sim, t_scan)]
    one = min(timed(lambda: sc.simulate(t1=every, options=plain, progress=False)) for _ in range(repeats))
    scan_step = min(t_scan) / steps
    traj = run_sim()
    diff = float(np.abs(np.asarray(traj.x[1:]) - np.asarray(run_scan().x)).max())
    return {"scenario": scenario, "t1": t1, "dt": dt, "save_every": every, "steps": steps,
            "simulate_us_per_step": 1e6 * min(t_sim) / steps, "scan_us_per_step": 1e6 * scan_step,
            "per_step_ratio_vs_scan": min(t_sim) / min(t_scan),
            "per_step_ratio_median_of_pairs": float(np.median(pairs)),
            "simulate_runs_s": t_sim, "scan_runs_s": t_scan,
            "fixed_cost_per_call_s": max(one - k * scan_step, 0.0),
            "max_abs_difference_m": diff}


if __name__ == "__main__":
    import json

    print(json.dumps(per_step(), indent=2))
