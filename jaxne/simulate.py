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

import dataclasses
import math
import numbers
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .dynamics import ClosedLoop, Gains, LoopOptions, LoopOutputs, LoopState
from .errors import fail
from .integrate import Substepped, rollout
from .metrics import norm, relative_error
from .progress import progress_bar

__all__ = ["SAVES_PER_CALL", "SimulationOptions", "Trajectory", "as_gains", "as_options",
           "check_horizon", "check_saved_size", "phase_step", "save_grid", "simulate",
           "simulate_loop", "stepping", "stopped_message"]

#: Save points per compiled call: chunks never hold more, so every horizon reuses one compilation.
SAVES_PER_CALL = 64
#: ... and never fewer (unless the horizon has fewer): each call's fixed cost stays small.
MIN_SAVES_PER_CALL = 16


class SimulationOptions(eqx.Module):
    """Numerical choices of a rollout (each reported in ``summary.json``).

    ``solver``: ``"heun"`` (fixed step, default for exact sgn), ``"euler"``, or ``"tsit5"``
    (adaptive, default for tanh); ``dt``: the fixed step or the initial adaptive step;
    ``rtol``/``atol`` for adaptive steps; ``save_every``: seconds between saved states;
    ``chunks``: segments of the horizon for the progress bar and the fault checks (at most this
    many; each holds 16 to 64 save points, fewer only when the horizon has fewer);
    ``max_steps``: per chunk for adaptive solves;
    ``divergence_factor``: stop when ``||x - x*||`` (or ``||x||``) exceeds this times its
    initial value (plus the box scale);
    ``dt_after``: a step schedule for fixed steps, ``((t_1, dt_1), (t_2, dt_2), ...)``: steps of
    ``dt`` until ``t_1`` seconds, of ``dt_1`` from ``t_1`` to ``t_2``, and so on (default
    ``()``: ``dt`` throughout). Each ``t_i`` lies on the save grid (a multiple of
    ``save_every``), the ``t_i`` increase, and ``save_every`` is a whole number of every step,
    so each phase is the plain fixed-step solution at its own step. What it is for: a loop
    whose stability limits the step only while it is fast (``usv-monotone``: 1e-3 s while the
    ships reach 60 m/s, 2.5e-3 s from 10 s, 1e-2 s from 250 s, measured by ``python -m
    benchmarks.schedule``). Used by :func:`simulate` (every chunk ends at the schedule's
    times); Monte Carlo, sweeps and tuning step at ``dt`` and refuse a schedule.
    """

    solver: str = "heun"
    dt: float = 1e-3
    rtol: float = 1e-6
    atol: float = 1e-8
    save_every: float = 0.5
    chunks: int = 20
    max_steps: int = 1_000_000
    divergence_factor: float = 1e3
    dt_after: tuple = eqx.field(default=(), converter=lambda v: _as_pairs(v))

    def __check_init__(self):
        check_options(self, "options")


def _as_pairs(v):
    """``dt_after`` as a tuple of float pairs when it reads as one (else as given, for the check)."""
    try:
        return tuple((float(t), float(h)) for t, h in v)
    except (TypeError, ValueError):
        return v


_POSITIVE = ("dt", "rtol", "atol", "save_every")
_COUNTS = ("chunks", "max_steps")


def check_options(o, prefix: str) -> None:
    """Raise a :class:`ValidationError` naming ``prefix.field`` for a bad option value."""
    if o.solver not in ("heun", "euler", "tsit5"):
        fail(f"{prefix}.solver", f"unknown solver {o.solver!r}", "use 'heun', 'euler' or 'tsit5'")
    for key in _POSITIVE + ("divergence_factor",):
        v = getattr(o, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            fail(f"{prefix}.{key}", f"must be a finite positive number, got {v!r}", f"set {key} > 0")
    for key in _COUNTS:
        v = getattr(o, key)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 2**31 - 1:
            fail(f"{prefix}.{key}", f"must be an integer between 1 and 2**31 - 1, got {v!r}",
                 f"set {key} to a positive integer")
    check_schedule(getattr(o, "dt_after", ()), o, prefix)


def check_schedule(schedule, o, prefix: str) -> tuple[tuple[float, float], ...]:
    """``schedule`` (``dt_after`` of :class:`SimulationOptions`) as a tuple of ``(t, dt)``
    float pairs, or a :class:`ValidationError` naming ``prefix.dt_after``."""
    name = f"{prefix}.dt_after"
    fix = ("write ((t_1, dt_1), ...) with increasing t_i on multiples of save_every and dt_i "
           "dividing save_every")
    try:
        pairs = tuple((float(t), float(h)) for t, h in schedule)
    except (TypeError, ValueError):
        fail(name, f"expected pairs (t, dt), got {schedule!r}", fix)
    if pairs and o.solver == "tsit5":
        fail(name, "a step schedule is for fixed steps, the solver is 'tsit5'",
             "use solver = 'heun' (or 'euler'), or drop dt_after")
    prev = 0.0
    for t, h in pairs:
        if not (math.isfinite(t) and math.isfinite(h) and h > 0 and t > prev):
            fail(name, f"needs increasing times t > 0 and steps dt > 0, got {pairs!r}", fix)
        if not _whole(t, o.save_every) or not _whole(o.save_every, h):
            fail(name, f"the switch at t = {t:g} s to dt = {h:g} s is off the save grid (save_every "
                 f"= {o.save_every:g} s)", fix)
        prev = t
    return pairs


def _whole(a: float, b: float) -> bool:
    """Whether ``a`` is a whole multiple (>= 1) of ``b``, to rounding."""
    k = round(a / b)
    return k >= 1 and abs(k * b - a) <= 1e-9 * a


class Trajectory(eqx.Module):
    """A saved rollout: ``ts`` ``(T,)`` and ``states`` (a :class:`LoopState` with a time axis).

    ``status`` is ``"ok"``, ``"diverged"``, ``"non-finite"`` or ``"max_steps"``; ``message``
    says what happened, ``t_fault`` when and ``fault_agents`` where. Saved times after a fault
    are dropped.
    """

    ts: np.ndarray
    states: LoopState
    status: str
    message: str
    t_fault: float | None
    fault_agents: tuple[int, ...]
    wall_time: float
    loop: ClosedLoop | None
    gains: Gains
    saved_outputs: LoopOutputs | None = None

    @property
    def x(self) -> Float[Array, "T n r"]:
        """Plant configurations ``x(t)``."""
        return self.states.x

    @property
    def positions(self) -> Float[Array, "T n 2"]:
        """The first two coordinates of ``x`` (a USV's position)."""
        return self.states.x[..., :2]

    @property
    def headings(self) -> Float[Array, "T n"]:
        """The third coordinate of ``x`` (a USV's heading, radians)."""
        return self.states.x[..., 2]

    @property
    def local_multipliers(self) -> Float[Array, "T n q"]:
        """``omega(t)``, the local-constraint multipliers (LagMulti)."""
        return self.states.omega

    @property
    def coupling_multipliers(self) -> Float[Array, "T n p"]:
        """``P_+(lambda(t))``, the coupling-constraint multipliers (LagMulti)."""
        return jax.nn.relu(self.states.lam)

    @property
    def estimates(self) -> Float[Array, "T n n r"]:
        """``s(t)`` with ``s_pp = eta_p``: every agent's estimate of every action (EstAct)."""
        return self.states.estimates()

    @property
    def eta(self) -> Float[Array, "T n r"]:
        """The auxiliary NE-seeking states ``eta(t)``."""
        return self.states.eta

    def error_to(self, x_star) -> Float[Array, " T"]:
        """``||x(t) - x*|| / ||x(0) - x*||`` (:func:`jaxne.metrics.relative_error`)."""
        return relative_error(self.states.x, x_star)

    def controls(self) -> tuple[Float[Array, "T n r"], Float[Array, "T n r"]]:
        """``(u(t), e(t))`` re-evaluated at the saved states (EL coordinates); a trajectory read
        from a file (:func:`jaxne.load_trajectory`) returns the saved ones."""
        if self.saved_outputs is not None:
            return self.saved_outputs.u, self.saved_outputs.e
        out = _outputs(self.loop, jnp.asarray(self.ts), self.states, self.gains)
        return out.u, out.e

    def inputs(self) -> Float[Array, "T n r"]:
        """The physical input applied to each plant at the saved times, after the actuator
        limits (:class:`jaxne.Actuators`), in the plant's own input coordinates
        (:meth:`jaxne.plants.ELPlant.physical_input`: the USV's body-frame surge force, sway
        force and yaw moment; an arm's joint torques). With sampled control it is the command
        held over the step that ends at the saved time. A trajectory read from a file returns
        the saved ones."""
        if self.saved_outputs is not None and self.saved_outputs.tau is not None:
            return self.saved_outputs.tau
        if self.loop is None:
            fail("trajectory", "this trajectory has no loop and no saved inputs",
                 "re-run it with this jaxne (its files store the inputs as 'tau')")
        return _inputs(self.loop, jnp.asarray(self.ts), self.states, self.gains)

    def save(self, path, game, *, x_star=None, attrs: dict | None = None):
        """Write this trajectory of ``game`` to a netCDF file (:func:`jaxne.results.save_trajectory`)."""
        from .results import save_trajectory

        return save_trajectory(self, path, game, x_star=x_star, attrs=attrs)


@eqx.filter_jit
def _outputs(loop, ts, states, gains):
    return jax.vmap(loop.outputs, in_axes=(0, 0, None))(ts, states, gains)


@eqx.filter_jit
def _inputs(loop, ts, states, gains):
    out = jax.vmap(loop.outputs, in_axes=(0, 0, None))(ts, states, gains)
    if out.tau is not None:
        return out.tau
    phys = lambda p, x, u: p.physical_input(x, u)
    return jax.vmap(lambda x, u: jax.vmap(phys)(loop.plant, x, u))(states.x, out.u)


def stepping(o: SimulationOptions, span: float, *, schedule: bool = False):
    """``(solver, controller, dt0, max_steps)`` for solves of at most ``span`` seconds whose
    save times lie on multiples of ``o.save_every``.

    Adaptive (``tsit5``): Tsit5 with a PID controller at ``o.rtol``/``o.atol``, ``o.max_steps``.
    Fixed (``heun``, ``euler``): when ``save_every`` is a whole number ``k`` of steps,
    :class:`jaxne.Substepped` over ``k`` steps (diffrax steps of ``k dt``), else the
    plain diffrax solver at ``dt``. With a step schedule (``o.dt_after``; only a caller that
    passes ``schedule=True`` and each solve's own ``dt0`` from :func:`phase_step` handles one),
    ``k`` is the largest number of steps that every phase's save interval holds a whole number
    of times, and ``max_steps`` suits the smallest step: one compilation serves every phase.
    """
    if o.dt_after and not schedule:
        fail("options.dt_after", "a step schedule is used by simulate only (its chunks end at the "
             "schedule's times); this run steps at dt throughout",
             "drop dt_after (SimulationOptions(dt_after=()), [simulation] dt_after) for this run")
    if o.solver == "tsit5":
        return diffrax.Tsit5(), diffrax.PIDController(rtol=o.rtol, atol=o.atol), o.dt, o.max_steps
    inner = diffrax.Heun() if o.solver == "heun" else diffrax.Euler()
    if o.dt_after:  # every dt divides save_every (checked): k = gcd of the steps per save
        counts = [int(round(o.save_every / h)) for h in (o.dt, *(h for _, h in o.dt_after))]
        if not _whole(o.save_every, o.dt):
            fail("options.dt", f"with a step schedule save_every = {o.save_every:g} s must be a "
                 f"whole number of steps dt = {o.dt:g} s", "choose dt dividing save_every")
        k = math.gcd(*counts)
        small = min(h for h in (o.dt, *(h for _, h in o.dt_after)))
        return (Substepped(inner, k), diffrax.ConstantStepSize(), k * o.dt,
                int(math.ceil(span / (k * small))) + 16)
    k = int(round(o.save_every / o.dt))
    if k >= 1 and abs(k * o.dt - o.save_every) <= 1e-9 * o.save_every:
        return (Substepped(inner, k), diffrax.ConstantStepSize(), k * o.dt,
                int(math.ceil(span / (k * o.dt))) + 16)
    return inner, diffrax.ConstantStepSize(), o.dt, int(math.ceil(span / o.dt)) + 16


def phase_step(o: SimulationOptions, t: float) -> float:
    """The fixed step of ``o``'s schedule (``dt``, then ``dt_after``) in force at time ``t``."""
    h = o.dt
    for ts, hs in o.dt_after:
        if t >= ts - 1e-9 * ts:
            h = hs
    return h


@eqx.filter_jit
def _solve_chunk(loop, gains, y0, t0, t1, ts, ref, solver, controller, dt0, max_steps: int):
    """One compiled solve; its shapes depend on the problem and SAVES_PER_CALL only.

    Returns the saved states, the state at ``t1`` (kept on the device for the next chunk),
    per saved time whether every leaf is finite and ``||x - ref||``, and success.
    """
    sol = rollout(loop, y0, gains, t1=t1, t0=t0, dt=dt0, solver=solver,
                  stepsize_controller=controller, max_steps=max_steps,
                  saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(t1=True)]))
    ys, y_end = sol.ys
    leaves = jax.tree.leaves(ys)
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(a.reshape(a.shape[0], -1)), axis=1)
                                for a in leaves]), axis=0)
    dist = jnp.where(finite, norm(ys.x - ref, axis=(-2, -1)), jnp.inf)
    return ys, jax.tree.map(lambda a: a[-1], y_end), finite, dist, sol.result == diffrax.RESULTS.successful


def check_horizon(t1, field: str = "t1", fix: str = "pass t1 > 0 (seconds)") -> float:
    """``t1`` as a float when it is one finite positive real number (a Python or numpy number,
    or a 0-d array); ``True``, strings, ``nan``, ``inf`` and arrays of several values are refused
    naming ``field``."""
    ok = not isinstance(t1, (bool, np.bool_)) and isinstance(t1, (numbers.Real, np.ndarray, jax.Array))
    if ok:
        arr = np.asarray(t1)
        ok = arr.shape == () and arr.dtype != bool and np.issubdtype(arr.dtype, np.number) and (
            not np.issubdtype(arr.dtype, np.complexfloating))
    if ok:
        value = float(np.asarray(t1))
        ok = math.isfinite(value) and value > 0
    if not ok:
        fail(field, f"must be a finite positive number of seconds, got {t1!r}", fix)
    return value


def check_saved_size(t1: float, every: float, floats_per_save: int) -> None:
    """Refuse a horizon whose saved points (``floats_per_save`` float64 numbers each, every
    ``every`` seconds over ``t1``) cannot fit in memory (:func:`jaxne.memory.check_fits`)."""
    from .memory import check_fits

    n = t1 / every + 1
    check_fits(8.0 * n * floats_per_save, "t1 / save_every",
               f"a horizon of {t1:g} s saved every {every:g} s ({n:.3g} save points of "
               f"{8 * floats_per_save} bytes)",
               "shorten t1, or save less often: raise save_every ([simulation] save_every in a "
               "scenario, SimulationOptions(save_every=...) in Python)")


def save_grid(t1: float, every: float) -> np.ndarray:
    """``0, every, 2 every, ..., t1`` (the last interval may be shorter)."""
    n = max(1, int(math.ceil(t1 / every - 1e-9)))
    return np.append(np.arange(n) * every, t1)


def as_gains(gains, base: Gains | None = None, name: str = "gains") -> Gains:
    """``gains`` as :class:`Gains`: a ``Gains`` as is, ``None`` as ``base`` (default the
    paper's), or a dict of gain names whose entries replace ``base``'s; anything else, or an
    unknown name, raises a :class:`ValidationError` naming ``name``."""
    base = Gains() if base is None else base
    return _replaced(gains, base, Gains, name, "jaxne.Gains(alpha=3, ...) or {'alpha': 3, ...}")


def as_options(options, base: SimulationOptions, name: str = "options") -> SimulationOptions:
    """``options`` as :class:`SimulationOptions`, as :func:`as_gains` does for gains (a dict
    replaces fields of ``base``)."""
    return _replaced(options, base, SimulationOptions, name,
                     "jaxne.SimulationOptions(dt=1e-3, ...) or {'dt': 1e-3, ...}")


def _replaced(value, base, cls, name, example):
    if value is None:
        return base
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        fail(name, f"expected a jaxne.{cls.__name__} or a dict of its fields, got "
             f"{type(value).__name__}", f"pass {name}={example}")
    keys = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in value if k not in keys]
    if unknown:
        fail(f"{name}[{unknown[0]!r}]", "unknown name", f"use some of {keys}")
    return dataclasses.replace(base, **value)


def simulate_loop(loop: ClosedLoop, y0: LoopState, gains: Gains, t1: float, *,
                  options: SimulationOptions | None = None, x_star=None,
                  progress: bool = True) -> Trajectory:
    """Simulate a built loop from ``y0`` (what :func:`simulate` and :meth:`Problem.simulate` call).

    **Arguments:** ``loop`` (:class:`jaxne.dynamics.ClosedLoop`), ``y0``, ``gains``, ``t1``;
    ``options`` (:class:`SimulationOptions`, default Heun for the exact sgn, Tsit5 for tanh);
    ``x_star`` (enables the divergence test on the error); ``progress`` (a bar over chunks).

    **Returns:** a :class:`Trajectory`.
    """
    t1 = check_horizon(t1)
    gains = as_gains(gains)
    opts = as_options(options, SimulationOptions(solver="heun" if loop.options.sign == "exact"
                                                 else "tsit5"))
    # kept: the saved states twice (chunks, then joined) and the controls u, e re-evaluated
    check_saved_size(t1, opts.save_every, 2 * sum(np.size(a) for a in jax.tree.leaves(y0))
                     + 2 * np.size(y0.x))
    if opts.dt_after and loop.realism.sampled:
        fail("options.dt_after", "a step schedule with sampled effects (control, communication, "
             "sensing) is not supported: their instants are counted in steps of dt",
             "drop dt_after, or the sampled effects")
    solver, controller, dt0, max_steps = stepping(opts, SAVES_PER_CALL * opts.save_every,
                                                  schedule=True)
    grid = save_grid(t1, opts.save_every)
    n_save = len(grid) - 1
    per = min(max(-(-n_save // opts.chunks), min(MIN_SAVES_PER_CALL, n_save)), SAVES_PER_CALL)
    spans = _chunk_spans(n_save, per, [int(round(t / opts.save_every)) for t, _ in opts.dt_after])
    n_chunks = len(spans)
    k_sub = solver.substeps if isinstance(solver, Substepped) else 1
    ref = None if x_star is None else np.asarray(loop.game.check_point(x_star, "x_star"))
    ref_arr = np.zeros(np.shape(y0.x)) if ref is None else ref
    y = y0
    x0v = np.asarray(y.x)
    base = np.linalg.norm(x0v - ref_arr)
    bound = opts.divergence_factor * (base + 1.0)
    ts_all, ys_all = [grid[:1]], [jax.tree.map(lambda a: np.asarray(a)[None], y)]
    status, message, t_fault, agents = "ok", "completed", None, ()
    bar = progress_bar(n_chunks, "simulating", "chunk", progress)
    start = time.perf_counter()
    for lo, hi in spans:
        t0c, t1c = float(grid[lo]), float(grid[hi])
        if opts.dt_after:
            dt0 = k_sub * phase_step(opts, t0c)
        ts = grid[lo + 1: hi + 1]
        padded = np.concatenate([ts, np.full(SAVES_PER_CALL - len(ts), t1c)])
        out = _solve_chunk(loop, gains, y, np.asarray(t0c), np.asarray(t1c), padded, ref_arr,
                           solver, controller, np.asarray(float(dt0)), int(max_steps))
        y_end = out[1]
        m = len(ts)
        ys, finite, dist, ok = jax.device_get((out[0], out[2], out[3], out[4]))
        ys = jax.tree.map(lambda a, m=m: a[:m], ys)
        finite, dist, ok = finite[:m], dist[:m], bool(ok)
        xs = ys.x
        bad = (~finite) | (dist > bound)
        if bad.any() or not ok:
            i = int(np.argmax(bad)) if bad.any() else len(ts)
            ts_all.append(ts[:i])
            ys_all.append(jax.tree.map(lambda a, i=i: a[:i], ys))
            if not ok and (not bad.any() or not np.isfinite(np.asarray(xs[i])).any()):
                status = "max_steps"
                message = stopped_message(opts, t0c, t1c)
            elif not finite[i]:
                status = "non-finite"
                agents = _bad_agents(jax.tree.map(lambda a, i=i: a[i], ys))
                message = f"the state became non-finite by t = {ts[i]:.4g} s at agents {list(agents)}"
            else:
                status = "diverged"
                dev = np.linalg.norm(xs[i] - (ref if ref is not None else 0), axis=1)
                agents = tuple(int(a) for a in np.argsort(-dev)[:3])
                message = (f"diverged: ||x - {'x*' if ref is not None else '0'}|| = {dist[i]:.3e} "
                           f"exceeded {bound:.3e} at t = {ts[i]:.4g} s (agents farthest out: "
                           f"{list(agents)})")
            t_fault = float(ts[i]) if i < len(ts) else t0c
            break
        ts_all.append(ts)
        ys_all.append(ys)
        y = y_end
        bar.update(1)
    bar.close()
    wall = time.perf_counter() - start
    states = jax.tree.map(lambda *a: np.concatenate(a), *ys_all)
    return Trajectory(ts=np.concatenate(ts_all), states=states, status=status, message=message,
                      t_fault=t_fault, fault_agents=tuple(agents), wall_time=wall, loop=loop,
                      gains=gains)


def _chunk_spans(n_save: int, per: int, cuts) -> list[tuple[int, int]]:
    """Save-index ranges ``(lo, hi)`` of at most ``per`` saves covering ``0..n_save``, each
    also ending at every cut (a step schedule's switch, in save intervals) inside the range."""
    spans, lo = [], 0
    while lo < n_save:
        hi = min(lo + per, n_save, *(c for c in cuts if c > lo))
        spans.append((lo, hi))
        lo = hi
    return spans


def stopped_message(opts: SimulationOptions, t0: float, t1: float) -> str:
    """Why a chunk's solve stopped before its end, and the fix that suits the solver."""
    if opts.solver == "tsit5":
        return (f"max_steps = {opts.max_steps} exhausted in [{t0:.4g}, {t1:.4g}] s (adaptive "
                "tsit5); raise max_steps ([simulation] max_steps in a scenario, "
                "SimulationOptions(max_steps=...) in Python), loosen rtol/atol, or use the "
                "fixed-step solver = 'heun'")
    return (f"the fixed-step {opts.solver} solve stopped before the end of [{t0:.4g}, {t1:.4g}] s "
            "(max_steps does not limit fixed steps: each chunk gets every step it needs); "
            "lower dt ([simulation] dt, SimulationOptions(dt=...)) or look at the state "
            "before this time")


_LOOP_KEYS = tuple(f.name for f in dataclasses.fields(LoopOptions))


def simulate(game, plants=None, coalition_graphs=None, global_graph=None, x0=None, t1=None, *,
             gains: Gains | None = None, disturbance=None, loop: LoopOptions | None = None,
             options: SimulationOptions | None = None, saveat: float | None = None, xdot0=None,
             x_star=None, progress: bool = True, **loop_options) -> Trajectory:
    """Simulate the paper's distributed algorithm.

    Either ``simulate(problem, t1=None, ...)`` with a :class:`jaxne.Problem`, or the parts:
    ``simulate(game, plants, coalition_graphs, global_graph, x0, t1, ...)``.

    **Arguments:** ``game``; ``plants`` (one ELPlant or one per agent); ``coalition_graphs``;
    ``global_graph``; ``x0`` ``(n, r)`` initial configurations; ``t1`` horizon (s);
    ``gains`` (:class:`jaxne.Gains`, or a dict of some gains replacing the problem's or the
    paper's); ``disturbance`` (``d(t) -> (n, r)``, default none; its shape is checked);
    ``loop`` (:class:`jaxne.LoopOptions`); ``options`` (:class:`SimulationOptions`, or a dict
    of some of its fields replacing the defaults); ``saveat``
    seconds between saved states (overrides ``options.save_every``); ``xdot0``; ``x_star``
    (``(n, r)``, checked; enables the divergence test on the error); ``progress`` (a tqdm bar
    over chunks). ``loop_options``: :class:`LoopOptions` fields as keywords (``sign="tanh"``,
    ``eta0="x0"``, ...; the first release's way, still accepted).

    **Returns:** a :class:`Trajectory`.
    """
    from .problem import Problem, default_options

    unknown = sorted(set(loop_options) - set(_LOOP_KEYS))
    if unknown:
        fail(unknown[0], "unknown keyword argument",
             f"use one of {list(_LOOP_KEYS)} or pass loop=LoopOptions(...)")
    if saveat is not None and (isinstance(saveat, bool) or not isinstance(saveat, (int, float))
                               or not (math.isfinite(saveat) and saveat > 0)):
        fail("saveat", f"must be a finite positive number of seconds, got {saveat!r}",
             "pass saveat > 0")
    if isinstance(game, Problem):
        pr = game.replace(**loop_options) if loop_options else game
        if loop is not None:
            pr = pr.replace(loop=loop)
        t1 = pr.t1 if (t1 is None and plants is None) else (t1 if t1 is not None else plants)
        opts = as_options(options, default_options(pr.loop, pr.options) if "sign" in loop_options
                          else pr.options)
        if saveat is not None:
            opts = dataclasses.replace(opts, save_every=float(saveat))
        lp, y = pr.build(disturbance=disturbance)
        if xdot0 is not None:
            y = lp.initial_state(pr.x0, xdot0)
        return simulate_loop(lp, y, as_gains(gains, pr.gains), t1, options=opts,
                             x_star=x_star, progress=progress)
    t1 = check_horizon(t1)
    lo = dataclasses.replace(loop or LoopOptions(), **loop_options)
    opts = as_options(options, default_options(lo))
    if saveat is not None:
        opts = dataclasses.replace(opts, save_every=float(saveat))
    lp = ClosedLoop(game, plants, coalition_graphs, global_graph, disturbance, lo)
    y = lp.initial_state(x0, xdot0)
    return simulate_loop(lp, y, as_gains(gains), t1, options=opts, x_star=x_star,
                         progress=progress)


def _bad_agents(state: LoopState) -> tuple[int, ...]:
    bad = np.zeros(state.x.shape[0], dtype=bool)
    for a in jax.tree.leaves(eqx.tree_at(lambda s: s.held, state, None,
                                         is_leaf=lambda v: v is None)):  # agents' own states
        a = np.asarray(a)
        bad |= ~np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    return tuple(int(i) for i in np.flatnonzero(bad))
