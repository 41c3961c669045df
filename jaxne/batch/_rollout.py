"""The batched rollout the verbs share: what every sampled rollout of one problem shares
(:class:`Batch`), one sample on the problem's own solver, a ``vmap`` of them, and the 1-D
device mesh a batch is sharded over."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh
from jaxtyping import Array, Float

from .._integrate import batch_stepping, rollout, stepping
from .._options import SimulationOptions, check_horizon, save_grid
from ..dynamics import ClosedLoop, LoopState
from ..errors import fail
from ..metrics import effort_rate, norm, peak_control, relative_error
from ._draws import MCConfig, config_of, nominal_mu, sample_inputs

__all__ = ["Batch", "batch_rollout", "sample_mesh", "sample_rollout", "setup"]


def setup(problem, t1: float, cfg: MCConfig, x_star):
    """``(loop, y0, x_star)`` for sampled rollouts of ``problem``: the loop carries a template
    disturbance of the sampled kind (each sample swaps in its own, and its own plant ``mu``)."""
    game = problem.game
    template, _ = sample_inputs(jax.random.PRNGKey(0), 0, game.n, game.r, nominal_mu(problem), t1, cfg)
    loop, y0 = problem.build(disturbance=template)
    return loop, y0, jnp.asarray(x_star)


class Batch(eqx.Module):
    """What every sampled rollout of one problem shares, and the batched rollout itself
    (:meth:`rollout`): Monte Carlo, sweeps and tuning are built on it.

    The fields: the closed ``loop`` (carrying a template disturbance of the sampled kind; each
    sample swaps in its own disturbance and true plant parameters), its initial state ``y0``,
    the reference NE ``x_star`` the error is measured against, the save times ``ts`` over
    ``[0, t1]``, and the problem's :class:`jaxne.SimulationOptions` (a batch steps at their
    ``dt`` throughout, a step schedule apart). A user's own study::

        b = jaxne.batch.Batch.of(problem, t1=10.0)
        dists, mus = jaxne.batch.sample_batch(problem, jax.random.PRNGKey(0), np.arange(64), 10.0)
        out = b.rollout(problem.gains, dists, mus)   # error, effort, peak_u, ... per sample

    Make one with :meth:`of`, from the problem as it should run: for other effects beyond the
    ideal loop, ``Batch.of(problem.replace(realism=...), t1)`` (the state ``y0`` carries what
    sampled effects hold, so the loop and its state are made together)."""

    loop: ClosedLoop
    y0: LoopState
    x_star: Float[Array, "n r"]
    ts: Float[Array, " T"]
    t1: float = eqx.field(static=True)
    options: SimulationOptions = eqx.field(static=True)

    @classmethod
    def of(cls, problem, t1: float, config: MCConfig | None = None, x_star=None) -> Batch:
        """The batch of ``problem`` over ``[0, t1]``, saved on the problem's grid
        (``save_every``), with draws of the kind ``config`` makes (default the problem's own
        ``sampling``, else :class:`MCConfig`'s defaults) and the error measured against
        ``x_star`` (default the reference NE, :func:`jaxne.solve_ne`)."""
        t1 = check_horizon(t1, "t1", "pass t1 > 0 (seconds)")
        if config is not None and not isinstance(config, MCConfig):
            fail("config", f"must be a jaxne.batch.MCConfig or None, got {type(config).__name__}",
                 "pass config=jaxne.batch.MCConfig(...), or None for the problem's own sampling")
        if x_star is None:
            from ..equilibrium._oracle import solve_ne

            x_star = solve_ne(problem.game).x
        x_star = problem.game.check_point(x_star, "x_star")
        loop, y0, xs = setup(problem, t1, config_of(problem, config), x_star)
        ts = jnp.asarray(save_grid(t1, float(problem.options.save_every)))
        return cls(loop, y0, xs, ts, float(t1), problem.options)

    def rollout(self, gains, dists, mus, *, streams=None, settings=None, adjoint=None) -> dict:
        """One rollout per sample of ``dists`` and ``mus`` (a leading sample axis, from
        :func:`jaxne.batch.sample_batch`) with ``gains``, ``vmap``-ed in one compiled call.
        ``streams``: the samples' indices (the random draws of the loop's sampled effects);
        ``settings``: a swept ``(gains, realism)`` pair with a leading axis (either half
        ``None``: not swept); ``adjoint``: diffrax's, default checkpointed reverse mode.
        **Returns:** per sample, ``error`` ``(S, T)`` (relative error at ``ts``), ``effort``
        ``(S, T)``, ``peak_u`` ``(S,)`` (the largest control norm), ``d_hat`` and ``mu_error``
        ``(S, n)`` at ``t1``, and ``finite`` ``(S,)``."""
        return batch_rollout(self, gains, dists, mus, adjoint=adjoint, streams=streams,
                             settings=settings)


def sample_rollout(batch: Batch, gains, dist, mu, *, adjoint=None, stream=None,
                   realism=None) -> dict:
    """One sample of ``batch`` on the problem's own solver (:func:`jaxne._integrate.stepping`,
    at the options' ``dt`` throughout: :func:`jaxne._integrate.batch_stepping`): the loop with
    disturbance ``dist`` and true parameters ``mu``, the integrated effort accumulated along it.
    ``stream``: the sample's index, mixed into the random draws of the loop's sampled effects
    (dropouts, sensing noise: :class:`jaxne.Realism`); ``realism``: other values of the
    loop's :class:`jaxne.Realism` (a swept setting, :func:`sweep`).

    **Returns:** ``error`` ``(T,)`` relative error at ``ts``, ``effort`` ``(T,)``, ``peak_u``,
    ``d_hat`` ``(n,)`` and ``mu_error`` ``(n,)`` at ``t1``, and ``finite`` (every output finite
    and the solve successful). ``adjoint`` defaults to diffrax's checkpointed reverse mode;
    tuning passes ``ForwardMode``.
    """
    y0, x_star, t1 = batch.y0, batch.x_star, batch.t1
    lp = batch.loop.with_plant_parameters(mu).with_disturbance(dist)
    if realism is not None:
        lp = lp.with_realism(realism)
    if stream is not None:
        lp = lp.with_realism(eqx.tree_at(lambda R: R.stream, lp.realism,
                                         jnp.asarray(stream, jnp.uint32)))

    def save(t, z, args):
        y, eff = z
        return relative_error(y.x, x_star, y0.x), eff, peak_control(lp.outputs(t, y, args).u)

    solver, controller, dt0, max_steps = stepping(batch_stepping(batch.options), t1)
    sol = rollout(lp, y0, gains, t1=t1, dt=dt0, solver=solver, stepsize_controller=controller,
                  saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=batch.ts, fn=save),
                                              diffrax.SubSaveAt(t1=True)]),
                  adjoint=adjoint, max_steps=max_steps, running_cost=effort_rate)
    assert sol.ys is not None  # saveat asks for saved values
    (err, eff, peak), (yT, _) = sol.ys
    yT = jax.tree.map(lambda a: a[-1], yT)
    mu_true = jax.vmap(lambda p: p.mu_vector())(lp.plant)
    finite = (jnp.all(jnp.isfinite(err)) & jnp.all(jnp.isfinite(eff)) & jnp.all(jnp.isfinite(peak))
              & jnp.all(jnp.isfinite(yT.d_hat)) & jnp.all(jnp.isfinite(yT.mu_hat))
              & (sol.result == diffrax.RESULTS.successful))
    return dict(error=err, effort=eff, peak_u=jnp.max(peak), d_hat=yT.d_hat,
                mu_error=norm(yT.mu_hat - mu_true, axis=-1), finite=finite)



@eqx.filter_jit
def batch_rollout(batch: Batch, gains, dists, mus, *, adjoint=None, streams=None, settings=None):
    """:func:`sample_rollout` vmapped over a leading sample axis of ``dists`` and ``mus`` (and
    of ``streams``, the samples' indices, and ``settings``, a ``(gains, realism)`` pair with a
    leading axis, when given: a swept setting). Either half of ``settings`` may be ``None``:
    not swept, ``gains`` and the loop's own realism apply to every sample unbatched. That
    matters for speed: what does not vary stays one computation for the whole batch (the
    NE-seeking dynamics never see the plant, so with the gains unbatched and no per-sample
    packet losses ``vmap`` computes them once)."""
    if settings is None:
        f = lambda d, m, s: sample_rollout(batch, gains, d, m, adjoint=adjoint, stream=s)
        return jax.vmap(f)(dists, mus, streams)
    g_swept, r_swept = settings
    f = lambda d, m, s, g, r: sample_rollout(batch, gains if g is None else g, d, m,
                                             adjoint=adjoint, stream=s, realism=r)
    axes = (0, 0, 0, None if g_swept is None else 0, None if r_swept is None else 0)
    return jax.vmap(f, in_axes=axes)(dists, mus, streams, g_swept, r_swept)


def sample_mesh(devices):
    """A 1-D mesh named ``samples`` over ``devices`` (auto axis types: diffrax needs them)."""
    try:
        from jax.sharding import AxisType
        return Mesh(np.array(devices), ("samples",), axis_types=(AxisType.Auto,))
    except (ImportError, TypeError):  # older jax: Auto is the default
        return Mesh(np.array(devices), ("samples",))
