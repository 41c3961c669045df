"""How a rollout is integrated: :class:`SimulationOptions`, its validators, the step schedule,
and the one rule that picks the solver from the sign (:func:`default_solver_name`).

The rule, and why: with the exact ``sgn`` of (EL_controller) the vector field is discontinuous
on ``e = 0``, where the loop slides, and adaptive steppers collapse their step; so the exact
sign gets fixed-step Heun and the smooth ``tanh`` sign adaptive Tsit5 (``docs/architecture.md``;
:mod:`jaxne.rollout`'s docstring has the measurements). Every default solver in the package
comes from :func:`default_solver_name`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import equinox as eqx
import jax
import numpy as np

from .dynamics import Gains, LoopOptions

__all__ = ["SimulationOptions", "as_gains", "as_options", "check_fixed_step", "check_horizon",
           "check_options", "check_saved_size", "check_schedule", "default_options", "default_solver_name",
           "phase_step", "save_grid", "stopped_message", "with_fields"]
from .errors import fail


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
        if not whole_multiple(t, o.save_every) or not whole_multiple(o.save_every, h):
            fail(name, f"the switch at t = {t:g} s to dt = {h:g} s is off the save grid (save_every "
                 f"= {o.save_every:g} s)", fix)
        prev = t
    return pairs



def whole_multiple(a: float, b: float) -> bool:
    """Whether ``a`` is a whole multiple (>= 1) of ``b``, to rounding."""
    k = round(a / b)
    return k >= 1 and abs(k * b - a) <= 1e-9 * a



def phase_step(o: SimulationOptions, t: float) -> float:
    """The fixed step of ``o``'s schedule (``dt``, then ``dt_after``) in force at time ``t``."""
    h = o.dt
    for ts, hs in o.dt_after:
        if t >= ts - 1e-9 * ts:
            h = hs
    return h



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



def check_fixed_step(o, t1: float, field: str = "simulation.dt") -> None:
    """Refuse a fixed step (``heun``, ``euler``) longer than ``o.save_every`` or the horizon
    ``t1``: the solver would clip it to the interval and take one step where the run asks for
    steps of ``dt`` (a state that barely moves, reported as ``ok``). An adaptive ``dt`` is only
    the first step and is not checked. Made where the horizon is known (``jaxne run`` and the
    command line's verbs), after the memory check."""
    if o.solver not in ("heun", "euler"):
        return
    for limit, what in ((float(o.save_every), f"save_every = {float(o.save_every):g} s"),
                        (float(t1), f"the horizon t1 = {float(t1):g} s")):
        if o.dt > limit * (1 + 1e-9):
            fail(field, f"the fixed step dt = {o.dt:g} s is longer than {what}: the {o.solver} "
                 "solve would clip it and take one step per interval, not steps of dt",
                 "set dt at most save_every and t1 ([simulation] dt in a scenario, "
                 "SimulationOptions(dt=...) in Python), or raise save_every")


def check_saved_size(t1: float, every: float, floats_per_save: int) -> None:
    """Refuse a horizon whose saved points (``floats_per_save`` float64 numbers each, every
    ``every`` seconds over ``t1``) cannot fit in memory (:func:`jaxne._memory.check_fits`)."""
    from ._memory import check_fits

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



def with_fields(options, fields: dict, cls, prefix: str, example: str):
    """``options`` (default ``cls()``) with the keyword ``fields`` replaced: how a verb reads
    ``verb(problem, steps=2, t1=1.0)`` beside ``verb(problem, options)``. Anything but a ``cls``
    or ``None`` as ``options``, and an unknown field name, are refused naming ``prefix.name``;
    the field values are checked by ``cls`` itself (its ``__check_init__``)."""
    if options is not None and not isinstance(options, cls):
        fail(f"{prefix}.options", f"expected a {cls.__module__.split('._')[0]}.{cls.__name__} or "
             f"None, got {type(options).__name__}",
             f"pass {cls.__name__}(...), or the settings as keywords ({example})")
    names = tuple(f.name for f in dataclasses.fields(cls))
    unknown = sorted(set(fields) - set(names))
    if unknown:
        fail(f"{prefix}.{unknown[0]}", f"unknown setting (given: {sorted(fields)})",
             f"use the fields of {cls.__module__.split('._')[0]}.{cls.__name__}: {', '.join(names)}")
    if options is None:
        return cls(**fields)
    return dataclasses.replace(options, **fields) if fields else options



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


def default_options(loop: LoopOptions, base: SimulationOptions | None = None) -> SimulationOptions:
    """``base`` (default :class:`SimulationOptions`) with the solver that suits ``loop.sign``:
    Heun for the exact sgn, Tsit5 for tanh."""
    base = SimulationOptions() if base is None else base
    return dataclasses.replace(base, solver=default_solver_name(loop.sign))


def default_solver_name(sign: str) -> str:
    """The one sign -> solver rule: ``"heun"`` (fixed steps) for the exact ``sgn``, ``"tsit5"``
    (adaptive) for the smooth ``tanh`` (this module's docstring says why)."""
    return "heun" if sign == "exact" else "tsit5"
