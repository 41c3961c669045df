"""The exact-sgn loop to relative error 1e-3: jaxne with a step schedule against a hand-written
``lax.scan`` Heun loop at dt = 1e-3, side by side, and the speed-up at the full horizon.

What limits the step on ``usv-monotone`` (measured while writing this: the Jacobian of the
field along the dt = 1e-3 trajectory, and Heun runs at larger steps from its saved states): the
field's largest eigenvalues are an oscillation of the adaptive law (``mu_hat`` against ``x'``,
70 % / 30 % of the eigenvector), near the imaginary axis, whose frequency grows with the square
of the ship speed (|lambda| = 150 at 20 m/s at t = 0.5 s, 1,500 at 59 m/s at t = 3 s, 360 at
29 m/s at t = 30 s). Heun holds up to |lambda| dt of about 1.5: from t = 0, 1.5e-3 s turns
non-finite at t = 2.7 s and 2e-3 s at 2 s; from t = 10 s (speeds below 35 m/s) 4e-3 s is stable
to 110 s and 5e-3 s turns non-finite at 29 s; from t = 250 s (below 0.5 m/s) 1e-2 s is stable
and 2e-2 s at the edge (once non-finite, once 25 % off the error curve). The schedule used
here, ``dt = 1e-3`` then ``dt_after = ((10, 2.5e-3), (250, 1e-2))``, keeps a factor 2 from
those limits after the transient (the transient's own 1e-3 s is the shipped step). A
higher-order explicit method buys no more step per evaluation: RK4 is stable at 5e-3 s from
t = 10 s and not at 1e-2 s, 0.8 evaluations per ms of simulated time against Heun's 0.5 at
its 4e-3 s (SSP RK3 at 5e-3 s: 0.6). Nor does the sgn's chattering limit the accuracy: the
error at 600 s is set by the loop's convergence, the same within 2 % at the larger steps.

- ``to_1e3``: the same problem run to its own time of relative error 1e-3 by ``simulate``
  (schedule) and by :func:`benchmarks.rollout.scan_heun` at dt = 1e-3 (save every 0.5 s, one
  jitted call), both compiled first, timed alternately; also the plain ``simulate`` at dt =
  1e-3 (the configuration before the schedule, which the check must fail);
- ``full_horizon``: 600 s, per fixed Heun step (exact sgn) against the numpy baseline's Heun
  loop (:mod:`benchmarks.baseline`), with jaxne's fixed cost per call apart from its cost per step.

``python -m benchmarks.schedule`` prints the numbers.
"""

from __future__ import annotations

import dataclasses
import time

import equinox as eqx
import jax
import numpy as np

import jaxne
from jaxne.metrics import relative_error, time_to
from jaxne.scenarios import load

from .rollout import scan_heun
from .timing import timed

SCHEDULE = ((10.0, 2.5e-3), (250.0, 1e-2))
THRESHOLD = 1e-3


def _curve(x, ne):
    return np.asarray(relative_error(np.asarray(x), ne))


def to_1e3(repeats: int = 3, t_full: float = 600.0, schedule=SCHEDULE) -> dict:
    """Wall time to relative error 1e-3, jaxne (``dt_after = schedule``) against the scan."""
    sc = load("usv-monotone")
    ne = np.asarray(jaxne.solve_ne(sc.game).x)
    loop, y0 = sc.build()
    dt, every = 1e-3, sc.options.save_every
    k = int(round(every / dt))
    scan = eqx.filter_jit(scan_heun)
    run_scan = lambda saves: jax.block_until_ready(scan(loop, y0, sc.gains, dt, k, saves))
    plain = dataclasses.replace(sc.options, solver="heun", dt=dt, dt_after=())
    sched = dataclasses.replace(plain, dt_after=tuple(schedule))
    sim = lambda t1, o: sc.simulate(t1=t1, options=o, progress=False)
    # the full horizon once each: the times to 1e-3, the errors at t_full (and the compilations)
    t = time.perf_counter()
    xs_scan = np.asarray(run_scan(int(round(t_full / every))).x)
    scan_full_s = time.perf_counter() - t
    ts = every * np.arange(len(xs_scan) + 1)
    e_scan = _curve(np.concatenate([np.asarray(y0.x)[None], xs_scan]), ne)
    tr = sim(t_full, sched)
    e_jax = _curve(tr.x, ne)
    # not reached within t_full (a --quick run): time the whole horizon instead
    reached = lambda v: v if np.isfinite(v) else t_full
    t_scan = reached(float(time_to(ts, e_scan, THRESHOLD)))
    t_jax = reached(float(time_to(tr.ts, e_jax, THRESHOLD)))
    sim(every, plain)  # compiles the plain solve
    s_scan, s_jax = [], []
    for _ in range(repeats):  # interleaved: the machine is shared and noisy
        s_scan.append(timed(lambda: run_scan(int(round(t_scan / every)))))
        s_jax.append(timed(lambda: sim(t_jax, sched)))
    s_plain = timed(lambda: sim(t_scan, plain))  # before the schedule: the check must fail it
    steps = sum(int(round((min(b, t_jax) - a) / h)) for a, b, h in _phases(sched, t_jax)
                if min(b, t_jax) > a)
    defaults = float(sc.options.dt) == dt and tuple(sc.options.dt_after) == tuple(map(tuple, schedule))
    return {"scenario": "usv-monotone", "threshold": THRESHOLD, "dt_scan": dt,
            "dt": dt, "dt_after": [list(p) for p in schedule],
            # the schedule is usv-monotone.toml's own: what a plain `jaxne run usv-monotone` runs
            "schedule_is_the_scenarios_default": defaults,
            "time_to_1e-3_s": t_jax, "time_to_1e-3_scan_s": t_scan,
            "error_at_t_full": float(e_jax[-1]), "error_at_t_full_scan": float(e_scan[-1]),
            "t_full": t_full, "error_ratio_at_t_full": float(e_jax[-1] / e_scan[-1]),
            "steps_to_1e-3": steps, "steps_to_1e-3_scan": int(round(t_scan / dt)),
            "wall_to_1e-3_s": float(np.median(s_jax)), "wall_to_1e-3_scan_s": float(np.median(s_scan)),
            "wall_to_1e-3_ratio_vs_scan": float(np.median(s_jax) / np.median(s_scan)),
            "ratio_median_of_pairs": float(np.median([a / b for a, b in zip(s_jax, s_scan)])),
            "runs_s": s_jax, "scan_runs_s": s_scan,
            "wall_to_1e-3_plain_dt_s": s_plain,
            "wall_to_1e-3_ratio_vs_scan_plain_dt": s_plain / float(np.median(s_scan)),
            "scan_full_horizon_s": scan_full_s}


def _phases(o, t1):
    starts = [0.0] + [t for t, _ in o.dt_after]
    steps = [o.dt] + [h for _, h in o.dt_after]
    ends = starts[1:] + [t1]
    return list(zip(starts, ends, steps))


def full_horizon(t1: float = 600.0, numpy_steps: int = 2_000, repeats: int = 2) -> dict:
    """Per fixed Heun step (exact sgn, dt = 1e-3) over ``t1``: ``simulate`` against the numpy
    baseline's Heun loop; jaxne's fixed cost per call (a one-save-interval call, less its
    steps) apart from its cost per step (the slope between that call and the full one)."""
    from .usv12 import numpy_heun_seconds

    sc = load("usv-monotone")
    dt = 1e-3
    opts = dataclasses.replace(sc.options, solver="heun", dt=dt, dt_after=())
    every = opts.save_every
    sim = lambda t: sc.simulate(t1=t, options=opts, progress=False)
    sim(every)
    short = min(timed(lambda: sim(every)) for _ in range(5))
    full = min(timed(lambda: sim(t1)) for _ in range(repeats))
    n_full, n_short = int(round(t1 / dt)), int(round(every / dt))
    per_step = (full - short) / (n_full - n_short)
    np_step = numpy_heun_seconds(sc, numpy_steps, dt) / numpy_steps
    return {"t1": t1, "dt": dt, "jaxne_full_horizon_s": full,
            "jaxne_us_per_heun_step": 1e6 * per_step,
            "jaxne_fixed_cost_per_call_s": max(short - n_short * per_step, 0.0),
            "jaxne_us_per_heun_step_with_fixed_cost": 1e6 * full / n_full,
            "numpy_us_per_heun_step": 1e6 * np_step, "numpy_steps": numpy_steps,
            "numpy_full_horizon_estimate_s": np_step * n_full,
            "speedup_per_heun_step": np_step / per_step,
            "speedup_full_horizon": np_step * n_full / full}


if __name__ == "__main__":
    import json

    print(json.dumps({"to_1e3": to_1e3(), "full_horizon": full_horizon()}, indent=2))
