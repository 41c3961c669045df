"""Closed-loop rollouts on diffrax, in chunks, with fault detection and a progress bar.

**Default solver, and why.** With the exact ``sgn`` of (EL_controller) the vector field is
discontinuous on ``e = 0``, where the loop slides; adaptive steppers then collapse their step
(DESIGN.md: Tsit5 + PID needed 15,055 steps where tanh needed 90; diffrax treats a
discontinuous field as invalid input unless the jump times are known). So:

- ``sign="exact"`` (default): fixed-step Heun (``diffrax.Heun`` + ``ConstantStepSize``); the
  chattering amplitude is proportional to ``dt``;
- ``sign="tanh"``: the boundary layer ``tanh(e/epsilon)`` makes the field smooth, and adaptive
  Tsit5 with a PID controller is the default.

The horizon is integrated in ``chunks`` segments (one compiled solve reused for each), which
gives a progress bar, bounded memory (states saved every ``save_every`` seconds only) and
early stops: a non-finite state, ``max_steps`` exhausted, or divergence (the state, or the
error to ``x_star`` when given, growing past a bound) ends the run with a flagged
:class:`Trajectory` that says when and at which agents it started, never silent NaNs.
"""

from __future__ import annotations

import math
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._progress import progress_bar
from .dynamics import ClosedLoop, Gains, LoopState
from .errors import fail

__all__ = ["Trajectory", "simulate", "SimulationOptions"]


class SimulationOptions(eqx.Module):
    """Numerical choices of a rollout (each reported in ``summary.json``).

    ``solver``: ``"heun"`` (fixed step, default for exact sgn), ``"euler"``, or ``"tsit5"``
    (adaptive, default for tanh); ``dt``: the fixed step or the initial adaptive step;
    ``rtol``/``atol`` for adaptive steps; ``save_every``: seconds between saved states;
    ``chunks``: segments of the horizon; ``max_steps``: per chunk for adaptive solves;
    ``divergence_factor``: stop when ``||x - x*||`` (or ``||x||``) exceeds this times its
    initial value (plus the box scale).
    """

    solver: str = "heun"
    dt: float = 1e-3
    rtol: float = 1e-6
    atol: float = 1e-8
    save_every: float = 0.5
    chunks: int = 20
    max_steps: int = 1_000_000
    divergence_factor: float = 1e3

    def __check_init__(self):
        check_options(self, "options")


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
    loop: ClosedLoop
    gains: Gains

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
        """``||x(t) - x*|| / ||x(0) - x*||`` (Frobenius over agents and coordinates)."""
        x_star = jnp.asarray(x_star)
        err = jnp.sqrt(jnp.sum((self.states.x - x_star) ** 2, axis=(-2, -1)))
        return err / jnp.maximum(err[0], 1e-300)

    def controls(self) -> tuple[Float[Array, "T n r"], Float[Array, "T n r"]]:
        """``(u(t), e(t))`` re-evaluated at the saved states (EL coordinates)."""
        f = jax.jit(jax.vmap(self.loop.controls, in_axes=(0, 0, None)))
        return f(jnp.asarray(self.ts), self.states, self.gains)


def _solver(name: str):
    table = {"heun": diffrax.Heun, "euler": diffrax.Euler, "tsit5": diffrax.Tsit5}
    if name not in table:
        fail("solver", f"unknown solver {name!r}", f"use one of {sorted(table)}")
    return table[name]()


@eqx.filter_jit
def _solve_chunk(loop, gains, y0, t0, t1, ts, solver: str, dt: float, rtol: float, atol: float,
                 max_steps: int):
    """One compiled solve; only the options that shape it are static (not save_every, chunks)."""
    fixed = solver in ("heun", "euler")
    controller = (diffrax.ConstantStepSize() if fixed
                  else diffrax.PIDController(rtol=rtol, atol=atol))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(loop), _solver(solver), t0, t1, dt, y0, args=gains,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller,
        max_steps=max_steps, throw=False)
    return sol.ys, sol.result == diffrax.RESULTS.successful, sol.stats["num_steps"]


def simulate(
    game, plants, coalition_graphs, global_graph, x0, t1: float, *,
    gains: Gains | None = None, disturbance=None, saveat: float | None = None,
    xdot0=None, eta0: str = "zero", estimates0: str = "zero", mu_hat0="zero", d_hat0=0.0,
    sign: str = "exact",
    epsilon: float = 0.05, adaptation_gain: float = 1.0, cost_scale: float = 1.0,
    options: SimulationOptions | None = None, x_star=None, progress: bool = True,
) -> Trajectory:
    """Simulate the paper's distributed algorithm on ``game`` with EL ``plants``.

    **Arguments:** ``game``; ``plants`` (one ELPlant or one per agent); ``coalition_graphs``;
    ``global_graph``; ``x0`` ``(n, r)`` initial configurations; ``t1`` horizon (s);
    ``gains`` (default the paper's); ``disturbance`` (default none); ``saveat`` seconds between
    saved states (overrides ``options.save_every``); ``xdot0``; ``eta0``/``estimates0``
    (``"zero"`` as printed, or ``"x0"``/``"eta0"``); ``mu_hat0``/``d_hat0`` (initial parameter
    and disturbance-bound estimates, see :meth:`ClosedLoop.initial_state`); ``sign``, ``epsilon``,
    ``adaptation_gain``, ``cost_scale`` (see :class:`jaxne.dynamics.ClosedLoop`); ``options``
    (:class:`SimulationOptions`); ``x_star`` (enables the divergence test on the error);
    ``progress`` (a tqdm bar over chunks).

    **Returns:** a :class:`Trajectory`.
    """
    from .disturbances import NoDisturbance

    if not (isinstance(t1, (int, float, np.floating)) and math.isfinite(t1) and t1 > 0):
        fail("t1", f"must be a finite positive number of seconds, got {t1!r}", "pass t1 > 0")
    gains = Gains() if gains is None else gains
    disturbance = NoDisturbance(game.n, game.r) if disturbance is None else disturbance
    opts = options or SimulationOptions(solver="heun" if sign == "exact" else "tsit5")
    if saveat is not None:
        if isinstance(saveat, bool) or not isinstance(saveat, (int, float)) or not (
                math.isfinite(saveat) and saveat > 0):
            fail("saveat", f"must be a finite positive number of seconds, got {saveat!r}",
                 "pass saveat > 0")
        opts = eqx.tree_at(lambda o: o.save_every, opts, float(saveat))
    loop = ClosedLoop(game, plants, coalition_graphs, global_graph, disturbance, sign=sign,
                      epsilon=epsilon, adaptation_gain=adaptation_gain, cost_scale=cost_scale)
    y = loop.initial_state(x0, xdot0, eta0=eta0, estimates0=estimates0, mu_hat0=mu_hat0,
                           d_hat0=d_hat0)
    _check_inertia(loop, y)
    y = jax.tree.map(lambda a: jnp.asarray(np.asarray(a, dtype=np.float64)), y)  # one compilation
    n_chunks = max(1, min(opts.chunks, int(math.ceil(t1 / opts.save_every))))
    per = max(1, int(round(t1 / opts.save_every / n_chunks)))
    edges = np.linspace(0.0, t1, n_chunks + 1)
    ref = None if x_star is None else np.asarray(x_star)
    x0v = np.asarray(y.x)
    base = np.linalg.norm(x0v - ref) if ref is not None else np.linalg.norm(x0v)
    bound = opts.divergence_factor * (base + 1.0)
    ts_all, ys_all = [np.array([0.0])], [jax.tree.map(lambda a: np.asarray(a)[None], y)]
    status, message, t_fault, agents = "ok", "completed", None, ()
    bar = progress_bar(n_chunks, "simulating", "chunk", progress)
    start = time.perf_counter()
    for k in range(n_chunks):
        t0c, t1c = float(edges[k]), float(edges[k + 1])
        ts = np.linspace(t0c, t1c, per + 1)[1:]
        ys, ok, _ = _solve_chunk(loop, gains, y, jnp.asarray(t0c), jnp.asarray(t1c),
                                 jnp.asarray(ts), opts.solver, float(opts.dt), float(opts.rtol),
                                 float(opts.atol), int(opts.max_steps))
        ys = jax.tree.map(np.asarray, ys)
        finite = np.all(np.stack([np.all(np.isfinite(a).reshape(a.shape[0], -1), axis=1)
                                  for a in jax.tree.leaves(ys)]), axis=0)
        xs = ys.x
        dist = np.linalg.norm((xs - ref if ref is not None else xs).reshape(len(ts), -1), axis=1)
        dist = np.where(finite, dist, np.inf)
        bad = (~finite) | (dist > bound)
        if not bool(ok) and not bad.any():
            bad = ~finite  # unreached saves hold inf
        if bad.any() or not bool(ok):
            i = int(np.argmax(bad)) if bad.any() else len(ts)
            keep = jax.tree.map(lambda a, i=i: a[:i], ys)
            ts_all.append(ts[:i])
            ys_all.append(keep)
            if not bool(ok) and (not bad.any() or not np.isfinite(np.asarray(ys.x[i])).any()):
                status = "max_steps"
                message = (f"max_steps = {opts.max_steps} exhausted in [{t0c:.4g}, {t1c:.4g}] s; "
                           "raise options.max_steps, or use the fixed-step Heun solver")
            elif bad.any() and not finite[i]:
                status = "non-finite"
                agents = _bad_agents(jax.tree.map(lambda a, i=i: a[i], ys))
                message = f"the state became non-finite by t = {ts[i]:.4g} s at agents {list(agents)}"
            elif bad.any():
                status = "diverged"
                dev = np.linalg.norm(xs[i] - (ref if ref is not None else 0), axis=1)
                agents = tuple(int(a) for a in np.argsort(-dev)[:3])
                message = (f"diverged: ||x - {'x*' if ref is not None else '0'}|| = {dist[i]:.3e} "
                           f"exceeded {bound:.3e} at t = {ts[i]:.4g} s (agents farthest out: "
                           f"{list(agents)})")
            t_fault = float(ts[i]) if i < len(ts) else t0c
            bar.close()
            break
        ts_all.append(ts)
        ys_all.append(ys)
        y = jax.tree.map(lambda a: jnp.asarray(a[-1]), ys)
        bar.update(1)
    else:
        bar.close()
    wall = time.perf_counter() - start
    states = jax.tree.map(lambda *a: np.concatenate(a), *ys_all)
    return Trajectory(ts=np.concatenate(ts_all), states=states, status=status, message=message,
                      t_fault=t_fault, fault_agents=tuple(agents), wall_time=wall, loop=loop,
                      gains=gains)


def _bad_agents(state: LoopState) -> tuple[int, ...]:
    bad = np.zeros(state.x.shape[0], dtype=bool)
    for a in jax.tree.leaves(state):
        a = np.asarray(a)
        bad |= ~np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    return tuple(int(i) for i in np.flatnonzero(bad))


def _check_inertia(loop: ClosedLoop, y: LoopState) -> None:
    E = jax.vmap(lambda p, x: p.inertia(x, p.mu))(loop.plant, y.x)
    w = np.linalg.eigvalsh(0.5 * (np.asarray(E) + np.swapaxes(np.asarray(E), 1, 2)))
    bad = np.flatnonzero(w.min(axis=1) <= 0)
    if len(bad):
        fail("plants", f"the inertia matrix E is not positive definite at x0 for agents "
             f"{bad.tolist()} (smallest eigenvalue {w.min():.4g})",
             "check the plant parameters (for the USV: erratum 1 makes M symmetric)")
