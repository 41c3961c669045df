"""``simulate``: a rollout in chunks, with fault detection, a progress bar and a Trajectory.

A layer on :func:`jaxne.rollout` (see there for the default solvers and why). The horizon is
integrated in segments of a fixed number of save points, so one compiled solve serves every
chunk and every horizon of a problem (a new ``t1`` does not recompile). Between chunks the
saved states are checked: a non-finite state, ``max_steps`` exhausted, or divergence (the
state, or the error to ``x_star`` when given, growing past a bound) ends the run with a
flagged :class:`Trajectory` that says when and at which agents, never silent NaNs.

With fixed steps (Heun or Euler) and a save interval that is a whole number ``k`` of steps,
each diffrax step is :class:`jaxne.Substepped` over ``k`` steps of ``dt``: the same
fixed-step solution at the cost of a hand-written loop (``python -m benchmarks`` measures it).
"""

from __future__ import annotations

import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._integrate import Substepped, rollout, stepping
from ._memory import check_saved_points
from ._options import (
    SimulationOptions,
    as_gains,
    as_options,
    check_horizon,
    default_options,
    phase_step,
    save_grid,
    stopped_message,
)
from ._progress import progress_bar
from ._trajectory import Trajectory
from .dynamics import ClosedLoop, Gains, LoopState
from .errors import fail
from .metrics import error_note, norm

__all__ = ["SAVES_PER_CALL", "simulate_loop"]

#: Save points per compiled call: chunks never hold more, so every horizon reuses one compilation.
SAVES_PER_CALL = 64
#: ... and never fewer (unless the horizon has fewer): each call's fixed cost stays small.
MIN_SAVES_PER_CALL = 16


@eqx.filter_jit
def _solve_chunk(loop, gains, y0, t0, t1, ts, ref, steps):
    """One compiled solve; its shapes depend on the problem and SAVES_PER_CALL only. ``steps``:
    ``(solver, controller, dt0, max_steps)``, as :func:`jaxne._integrate.stepping` gives them.

    Returns the saved states, the state at ``t1`` (kept on the device for the next chunk),
    per saved time whether every leaf is finite and ``||x - ref||``, and success.
    """
    solver, controller, dt0, max_steps = steps
    sol = rollout(loop, y0, gains, t1=t1, t0=t0, dt=dt0, solver=solver,
                  stepsize_controller=controller, max_steps=max_steps,
                  saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(t1=True)]))
    assert sol.ys is not None  # saveat asks for saved states
    ys, y_end = sol.ys
    leaves = jax.tree.leaves(ys)
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(a.reshape(a.shape[0], -1)), axis=1)
                                for a in leaves]), axis=0)
    dist = jnp.where(finite, norm(ys.x - ref, axis=(-2, -1)), jnp.inf)
    return ys, jax.tree.map(lambda a: a[-1], y_end), finite, dist, sol.result == diffrax.RESULTS.successful


def simulate_loop(loop: ClosedLoop, y0: LoopState, gains: Gains, t1: float, *,
                  options: SimulationOptions | None = None, x_star=None,
                  progress: bool = True) -> Trajectory:
    """Simulate a built loop from ``y0`` (what :func:`jaxne.simulate`, :meth:`jaxne.Problem.simulate`
    and ``jaxne run`` call).

    **Arguments:** ``loop`` (:class:`jaxne.dynamics.ClosedLoop`), ``y0``, ``gains``, ``t1``;
    ``options`` (:class:`SimulationOptions`, default Heun for the exact sgn, Tsit5 for tanh);
    ``x_star`` (enables the divergence test on the error); ``progress`` (a bar over chunks).

    **Returns:** a :class:`Trajectory`.
    """
    t1 = check_horizon(t1)
    gains = as_gains(gains)
    opts = as_options(options, default_options(loop.options))
    # kept: the saved states twice (chunks, then joined) and the controls u, e re-evaluated
    check_saved_points(t1, opts.save_every, 2 * sum(np.size(a) for a in jax.tree.leaves(y0))
                       + 2 * np.size(y0.x))  # a state too large names the state, not t1
    if opts.dt_after and loop.realism.sampled:
        fail("options.dt_after", "a step schedule with sampled effects (control, communication, "
             "sensing) is not supported: their instants are counted in steps of dt",
             "drop dt_after, or the sampled effects")
    grid = save_grid(t1, opts.save_every)
    ref = None if x_star is None else np.asarray(loop.game.check_point(x_star, "x_star"))
    ref_arr = np.zeros(np.shape(y0.x)) if ref is None else ref
    bound = opts.divergence_factor * (np.linalg.norm(np.asarray(y0.x) - ref_arr) + 1.0)
    ts_all, ys_all = [grid[:1]], [jax.tree.map(lambda a: np.asarray(a)[None], y0)]
    note = None if ref is None else error_note(y0.x, ref)  # a start at the NE: absolute error
    fault = ("ok", "completed" if note is None else f"completed; {note}", None, ())
    spans = _spans(opts, grid)
    bar = progress_bar(len(spans), "simulating", "chunk", progress)
    start = time.perf_counter()
    for ts, ys, bad, ok, dist in _chunks(loop, gains, y0, opts, grid, spans, ref_arr, bound):
        if bad.any() or not ok:
            i = int(np.argmax(bad)) if bad.any() else len(ts)
            ts_all.append(ts[:i])
            ys_all.append(jax.tree.map(lambda a, i=i: a[:i], ys))
            fault = _fault(opts, ts, ys, i, ok, bad, dist, ref, bound)
            break
        ts_all.append(ts)
        ys_all.append(ys)
        bar.update(1)
    bar.close()
    wall = time.perf_counter() - start
    status, message, t_fault, agents = fault
    states = jax.tree.map(lambda *a: np.concatenate(a), *ys_all)
    return Trajectory(ts=np.concatenate(ts_all), states=states, status=status, message=message,
                      t_fault=t_fault, fault_agents=tuple(agents), wall_time=wall, loop=loop,
                      gains=gains)


def _spans(opts: SimulationOptions, grid) -> list[tuple[int, int]]:
    """The chunks of the save ``grid``: 16 to 64 save points each (fewer only when the horizon
    has fewer), at most ``opts.chunks`` of them, each ending at the step schedule's switches."""
    n_save = len(grid) - 1
    per = min(max(-(-n_save // opts.chunks), min(MIN_SAVES_PER_CALL, n_save)), SAVES_PER_CALL)
    return _chunk_spans(n_save, per, [int(round(t / opts.save_every)) for t, _ in opts.dt_after])


def _chunks(loop, gains, y, opts, grid, spans, ref, bound):
    """Solve chunk after chunk, each from the last one's end: yields the chunk's save times,
    saved states, which saved times are bad (non-finite, or ``||x - ref||`` past
    ``bound``), whether the solve succeeded, and ``||x - ref||``."""
    solver, controller, dt0, max_steps = stepping(opts, SAVES_PER_CALL * opts.save_every,
                                                  schedule=True)
    k_sub = solver.substeps if isinstance(solver, Substepped) else 1
    for lo, hi in spans:
        t0c, t1c = float(grid[lo]), float(grid[hi])
        if opts.dt_after:
            dt0 = k_sub * phase_step(opts, t0c)
        ts = grid[lo + 1: hi + 1]
        padded = np.concatenate([ts, np.full(SAVES_PER_CALL - len(ts), t1c)])
        out = _solve_chunk(loop, gains, y, np.asarray(t0c), np.asarray(t1c), padded, ref,
                           (solver, controller, np.asarray(float(dt0)), int(max_steps)))
        m = len(ts)
        ys, finite, dist, ok = jax.device_get((out[0], out[2], out[3], out[4]))
        ys = jax.tree.map(lambda a, m=m: a[:m], ys)
        finite, dist = finite[:m], dist[:m]
        yield ts, ys, (~finite) | (dist > bound), bool(ok), (finite, dist, t0c, t1c)
        y = out[1]


def _fault(opts, ts, ys, i: int, ok: bool, bad, info, ref, bound) -> tuple:
    """``(status, message, t_fault, agents)`` of a chunk that stopped at save index ``i``."""
    finite, dist, t0c, t1c = info
    xs = ys.x
    t_fault = float(ts[i]) if i < len(ts) else t0c
    if not ok and (not bad.any() or not np.isfinite(np.asarray(xs[i])).any()):
        return "max_steps", stopped_message(opts, t0c, t1c), t_fault, ()
    if not finite[i]:
        agents = _bad_agents(jax.tree.map(lambda a: a[i], ys))
        return ("non-finite", f"the state became non-finite by t = {ts[i]:.4g} s at agents "
                f"{list(agents)}", t_fault, agents)
    dev = np.linalg.norm(xs[i] - (ref if ref is not None else 0), axis=1)
    agents = tuple(int(a) for a in np.argsort(-dev)[:3])
    return ("diverged", f"diverged: ||x - {'x*' if ref is not None else '0'}|| = {dist[i]:.3e} "
            f"exceeded {bound:.3e} at t = {ts[i]:.4g} s (agents farthest out: {list(agents)})",
            t_fault, agents)


def _chunk_spans(n_save: int, per: int, cuts) -> list[tuple[int, int]]:
    """Save-index ranges ``(lo, hi)`` of at most ``per`` saves covering ``0..n_save``, each
    also ending at every cut (a step schedule's switch, in save intervals) inside the range."""
    spans, lo = [], 0
    while lo < n_save:
        hi = min(lo + per, n_save, *(c for c in cuts if c > lo))
        spans.append((lo, hi))
        lo = hi
    return spans


def _bad_agents(state: LoopState) -> tuple[int, ...]:
    bad = np.zeros(state.x.shape[0], dtype=bool)
    for a in jax.tree.leaves(eqx.tree_at(lambda s: s.held, state, None,
                                         is_leaf=lambda v: v is None)):  # agents' own states
        a = np.asarray(a)
        bad |= ~np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    return tuple(int(i) for i in np.flatnonzero(bad))
