"""One rollout of the closed loop: the package's only call of ``diffrax.diffeqsolve``.

:func:`rollout` is a pure function of the loop, the initial state and the gains. It composes
with ``jax.jit``, ``jax.vmap`` (over gains, initial states, plants and disturbances: see
:meth:`jaxne.dynamics.ClosedLoop.with_plant_parameters`) and ``jax.jacfwd`` / ``jax.grad``
(pass ``adjoint=diffrax.ForwardMode()`` for forward mode), and takes diffrax's own objects
(solver, step-size controller, ``SaveAt``, adjoint, progress meter). :func:`jaxne.simulate`
(chunks, progress bar, fault flags), :func:`jaxne.montecarlo`, :func:`jaxne.tune` and the
benchmarks are layers on it.

**Default solver, and why.** With the exact ``sgn`` of (EL_controller) the vector field is
discontinuous on ``e = 0``, where the loop slides; adaptive steppers then collapse their step
(on a 60-state EL + sgn test when the design was set, Tsit5 + PID needed 15,055 steps where
tanh needed 90; ``python -m benchmarks.sign_solvers`` measures it on usv-monotone; diffrax treats
a discontinuous field as invalid input unless the jump times are known). So, by the one rule of
:func:`jaxne._options.default_solver_name`:

- ``sign = "exact"`` (the paper): fixed-step Heun (``diffrax.Heun`` + ``ConstantStepSize``);
  the chattering amplitude is proportional to ``dt``;
- ``sign = "tanh"``: the boundary layer makes the field smooth; adaptive Tsit5 with a PID
  controller (``rtol = 1e-6``, ``atol = 1e-8``).

**Fixed steps at the cost of a hand-written loop.** Each diffrax step carries bookkeeping
(step-size control, interpolation, saving, error flags) that costs about as much as one
evaluation of the 12-USV field on a CPU. :class:`Substepped` makes ``k`` plain Heun (or Euler)
steps of ``dt`` inside one diffrax step of ``k dt``, so that bookkeeping is paid once per
``k`` steps; with save times on multiples of ``k dt`` the result is the same fixed-step
solution. :func:`jaxne.simulate` uses it with ``k`` = steps per save interval.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, ClassVar, cast

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._options import SimulationOptions, default_solver_name, whole_multiple
from .dynamics import ClosedLoop, Gains, LoopState
from .errors import fail

__all__ = ["Substepped", "default_controller", "default_solver", "rollout", "stepping"]

_FIXED = (diffrax.Heun, diffrax.Euler)


def _axpy(a, x, y):
    """``y + a x`` over matching pytrees."""
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


class Substepped(diffrax.AbstractSolver):
    """``substeps`` fixed steps of ``diffrax.Heun`` or ``diffrax.Euler`` in one diffrax step.

    A step of diffrax from ``t0`` to ``t1`` makes ``substeps`` steps of ``h = (t1 - t0) /
    substeps`` with the plain explicit formula (Heun: ``y + h/2 (k1 + k2)``, ``k2 = f(t + h,
    y + h k1)``), in a ``lax.fori_loop``. Use it with ``diffrax.ConstantStepSize`` and
    ``dt0 = substeps * dt``; save at multiples of ``dt0`` (between them the dense output is
    linear). No error estimate: fixed steps only. Reverse-mode derivatives go through the
    inner loop (it has a static trip count); forward mode too.

    **Arguments:** ``solver`` (``diffrax.Heun()`` or ``diffrax.Euler()``), ``substeps`` (>= 1),
    ``jump`` (optional ``jump(t, y, args, h) -> y``, applied before every substep: the sample
    instants of a loop beyond the ideal model, :meth:`jaxne.dynamics.ClosedLoop.sample`;
    :func:`rollout` sets it).
    """

    solver: diffrax.AbstractSolver
    substeps: int = eqx.field(static=True)
    jump: Callable | None = None
    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = (
        diffrax.LocalLinearInterpolation)

    def __check_init__(self):
        if not isinstance(self.solver, _FIXED):
            raise TypeError(f"Substepped: solver must be diffrax.Heun() or diffrax.Euler(), got "
                            f"{type(self.solver).__name__}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"Substepped: substeps must be a positive integer, got {self.substeps!r}")

    def order(self, terms):
        """The order of the inner method (2 for Heun, 1 for Euler)."""
        return self.solver.order(terms)

    def init(self, terms, t0, t1, y0, args):
        """No solver state."""
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        """``substeps`` explicit steps from ``t0`` to ``t1``."""
        del solver_state, made_jump
        h = (t1 - t0) / self.substeps
        heun = isinstance(self.solver, diffrax.Heun)

        def body(i, y):
            t = t0 + i * h
            if self.jump is not None:
                y = self.jump(t, y, args, h)
            k1 = terms.vf(t, y, args)
            if not heun:
                return _axpy(h, k1, y)
            k2 = terms.vf(t + h, _axpy(h, k1, y), args)
            return jax.tree.map(lambda yi, a, b: yi + 0.5 * h * (a + b), y, k1, k2)

        y1 = jax.lax.fori_loop(0, self.substeps, body, y0)
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        """The vector field at ``(t0, y0)``."""
        return terms.vf(t0, y0, args)


def default_solver(loop: ClosedLoop) -> diffrax.AbstractSolver:
    """Heun for the exact ``sgn`` (fixed steps), Tsit5 for the smooth ``tanh`` sign."""
    return diffrax.Heun() if default_solver_name(loop.options.sign) == "heun" else diffrax.Tsit5()


def default_controller(loop: ClosedLoop, solver=None, *, rtol: float = 1e-6,
                       atol: float = 1e-8) -> diffrax.AbstractStepSizeController:
    """``ConstantStepSize`` for the exact ``sgn`` or a fixed-step solver, else a PID controller."""
    solver = default_solver(loop) if solver is None else solver
    if default_solver_name(loop.options.sign) != "tsit5" or isinstance(solver, _FIXED + (Substepped,)):
        return diffrax.ConstantStepSize()
    return diffrax.PIDController(rtol=rtol, atol=atol)


def _concrete(v) -> float | None:
    try:
        return float(v)
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None


def _with_jump(loop: ClosedLoop, solver, dt, with_cost: bool):
    """``(solver, dt0)`` that apply ``loop.sample`` before every fixed step."""
    if with_cost:
        jump = lambda t, z, args, h: (loop.sample(t, z[0], args, h), z[1])
    else:
        jump = loop.sample
    if isinstance(solver, Substepped):
        with_jump = eqx.tree_at(lambda s: s.jump, solver, jump, is_leaf=lambda v: v is None)
        return cast(Substepped, with_jump), dt  # tree_at returns its input's type (unannotated)
    if isinstance(solver, _FIXED):
        return Substepped(solver, 1, jump), dt
    fail("simulation.solver", f"sampled effects (control, communication, sensing) need a "
         f"fixed-step solver, got {type(solver).__name__}",
         "set simulation.solver = 'heun' (or 'euler'); with sign = 'tanh' too")


def rollout(loop: ClosedLoop, y0: LoopState, gains: Gains, *, t1, dt=1e-3, t0=0.0,
            solver: diffrax.AbstractSolver | None = None,
            stepsize_controller: diffrax.AbstractStepSizeController | None = None,
            saveat: diffrax.SaveAt | None = None, adjoint: diffrax.AbstractAdjoint | None = None,
            max_steps: int | None = None, running_cost: Callable | None = None,
            throw: bool = False,
            progress_meter: diffrax.AbstractProgressMeter | None = None) -> diffrax.Solution:
    """Integrate the closed loop ``loop`` from ``y0`` over ``[t0, t1]`` with ``gains``.

    **Arguments:**

    - ``loop``: a :class:`jaxne.dynamics.ClosedLoop`; ``y0``: its :class:`LoopState`
      (``loop.initial_state(x0)``); ``gains``: :class:`jaxne.Gains` (traced values welcome).
    - ``t1``, ``t0``: the interval (s); ``dt``: the fixed step, or the first adaptive step.
    - ``solver``, ``stepsize_controller``: diffrax objects (default :func:`default_solver`,
      :func:`default_controller`).
    - ``saveat``: a ``diffrax.SaveAt`` (default ``t1=True``); its ``fn`` receives ``(t, y,
      gains)``, with ``y`` as described below.
    - ``adjoint``: how derivatives are taken (default ``RecursiveCheckpointAdjoint``; pass
      ``diffrax.ForwardMode()`` under ``jax.jacfwd``).
    - ``max_steps``: default ``ceil((t1 - t0) / dt) + 16`` for fixed steps when ``t0``,
      ``t1``, ``dt`` are concrete, else 1,000,000.
    - ``running_cost``: ``c(t, y, outputs, gains) -> pytree`` integrated along the solution
      (``outputs`` is the :class:`jaxne.dynamics.LoopOutputs` of the same evaluation, e.g.
      :func:`jaxne.metrics.effort_rate`). Then the state is ``(y, integral)``: in
      ``sol.ys`` and in every ``saveat`` function.
    - ``throw``: raise on a failed solve (default ``False``: check ``sol.result``; under
      ``vmap`` unreached save slots hold ``inf``).
    - ``progress_meter``: a ``diffrax.AbstractProgressMeter``.

    **Returns:** the ``diffrax.Solution`` (``ts``, ``ys``, ``stats``, ``result``).
    """
    solver = default_solver(loop) if solver is None else solver
    if stepsize_controller is None:
        stepsize_controller = default_controller(loop, solver)
    saveat = diffrax.SaveAt(t1=True) if saveat is None else saveat
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    if max_steps is None:
        span, step = _concrete(t1), _concrete(dt)
        start = _concrete(t0)
        fixed = isinstance(stepsize_controller, diffrax.ConstantStepSize)
        if fixed and span is not None and step is not None and start is not None and step > 0:
            max_steps = int(math.ceil((span - start) / step * (1 + 1e-12))) + 16
        else:
            max_steps = 1_000_000
    if running_cost is None:
        term = diffrax.ODETerm(loop)
        state0 = y0
    else:
        def field(t, z, args):
            dy, out = loop.field_and_outputs(t, z[0], args)
            return dy, running_cost(t, z[0], out, args)

        term = diffrax.ODETerm(field)
        dt_sample = jax.eval_shape(lambda: running_cost(t0, y0, loop.outputs(t0, y0, gains), gains))
        state0 = (y0, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), dt_sample))
    if loop.realism.sampled:
        solver, dt = _with_jump(loop, solver, dt, running_cost is not None)
    kw: dict[str, Any] = {} if progress_meter is None else {"progress_meter": progress_meter}
    return diffrax.diffeqsolve(term, solver, t0, t1, dt, state0, args=gains, saveat=saveat,
                               stepsize_controller=stepsize_controller, adjoint=adjoint,
                               max_steps=max_steps, throw=throw, **kw)


def batch_stepping(o: SimulationOptions) -> SimulationOptions:
    """The options a batched rollout (Monte Carlo, sweeps, tuning) steps with: ``o`` without its
    step schedule (``dt_after``), so at ``dt`` throughout. A schedule is :func:`jaxne.simulate`'s
    (its chunks end at the schedule's times; one vmapped solve has no chunks), and the
    schedules a scenario ships (``usv-monotone``'s) are for ``jaxne run``: the batched verbs'
    results are the ones they had before the scenario shipped it."""
    return dataclasses.replace(o, dt_after=()) if o.dt_after else o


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
        if not whole_multiple(o.save_every, o.dt):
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
