"""Gain tuning by gradient through differentiable rollouts (optax), validated on held-out seeds.

The four gains are optimised as log-gains (so they stay positive) with optax (adam after
global-norm clipping by default). Each step draws a fresh minibatch of random disturbances and
plants (:func:`jaxne.montecarlo.sample_inputs`, sample indices never reused), runs the closed
loop with the smooth sign ``tanh(e/epsilon)`` (``jnp.sign`` has zero derivative and a jump's
effect on a trajectory is missing from autodiff, diffrax issue 363), and differentiates the
minibatch loss in **forward mode** (``jax.jacfwd`` with ``diffrax.ForwardMode``): with four
parameters it was the cheapest in DESIGN.md's measurement (about 5x a forward pass, against
6-7x for checkpointed reverse mode). Evaluation always uses the exact sgn, on held-out seeds.

Default loss, per sample, on the save grid ``ts`` of ``[0, t1]``:

``L = (1/t1) int (t/t1) ||x - x*||^2 / ||x(0) - x*||^2 dt + w_e E(t1)/E_ref
      + w_p relu(peak/peak_ref - 1)^2``

with ``E = int sum_a ||u_a||^2 dt`` the integrated control effort and ``E_ref``, ``peak_ref``
those of the problem's gains on the first held-out sample (so the weights are unitless).
A user loss ``loss(out) -> scalar`` receives the rollout's dict (``error``, ``effort``,
``peak_u``, ``d_hat``, ``mu_error``, ``finite``) and ``ts``.
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .dynamics import GAIN_NAMES, Gains
from .errors import fail
from .metrics import time_to
from .montecarlo import MCConfig, batch_rollout, sample_batch, setup
from .oracle import solve_ne
from .progress import progress_bar
from .simulate import save_grid

__all__ = ["TuneResult", "tune", "evaluate_gains", "default_loss", "DefaultLoss", "BatchLoss",
           "training_loss", "loss_and_gradient"]

_HELDOUT_OFFSET = 1_000_000  # held-out sample indices start here; training never reaches them


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """``gains`` (tuned), ``history`` (per step: loss, gains, skipped), ``evaluation`` (per gain
    set: held-out loss, time to 1e-3, peak control), and the settings used."""

    gains: Gains
    history: list
    evaluation: dict
    settings: dict


def default_loss(out, ts, t1, refs, effort_weight, peak_weight):
    """The default per-sample loss (see the module docstring)."""
    w = ts / t1
    track = jnp.trapezoid(w * out["error"] ** 2, ts) / t1
    eff = out["effort"][-1] / refs["effort"]
    peak = jax.nn.relu(out["peak_u"] / refs["peak"] - 1.0) ** 2
    return track + effort_weight * eff + peak_weight * peak


def _fixed_step(problem, **loop_changes):
    """The problem on fixed Heun steps at its own ``dt`` (both training and evaluation)."""
    opts = dataclasses.replace(problem.options, solver="heun")
    return problem.replace(options=opts, **loop_changes)


def evaluate_gains(problem, gains: Gains, *, t1: float, samples: int = 4, key=0,
                   config: MCConfig | None = None, refs=None, effort_weight=1e-2, peak_weight=10.0,
                   loss=None):
    """Held-out evaluation with the **exact** sgn: mean loss, median time to 1e-3, peak control."""
    sc = _fixed_step(problem, sign="exact")
    cfg = config or MCConfig()
    x_star = solve_ne(sc.game).x
    loop, y0, xs = setup(sc, t1, cfg, x_star)
    ts = jnp.asarray(save_grid(t1, float(sc.options.save_every)))
    k = jax.random.PRNGKey(int(key))
    dists, mus = sample_batch(sc, k, range(_HELDOUT_OFFSET, _HELDOUT_OFFSET + samples), t1, cfg)
    out = batch_rollout(loop, y0, xs, gains, dists, mus, ts, t1, sc.options)
    out = jax.tree.map(np.asarray, out)
    if refs is None:
        refs = {"effort": float(out["effort"][0, -1]), "peak": float(out["peak_u"][0])}
    lf = loss or (lambda o, t: default_loss(o, t, t1, refs, effort_weight, peak_weight))
    losses = np.array([float(lf(jax.tree.map(lambda a, i=i: a[i], out), ts)) for i in range(samples)])
    ok = np.asarray(out["finite"], dtype=bool) & np.all(np.isfinite(out["error"]), axis=1)
    t3 = [None if not (ok[i] and np.isfinite(v)) else float(v)
          for i, v in enumerate(time_to(np.asarray(ts), out["error"], 1e-3))]
    finite = bool(np.all(ok))
    reached = [v for v in t3 if v is not None]
    return {"heldout_loss": float(np.mean(losses)) if finite else None,
            "time_to_1e-3": float(np.median(reached)) if len(reached) == samples else None,
            "time_to_1e-3_per_sample": t3,
            "peak_control": float(np.max(out["peak_u"][ok])) if finite else None,
            "final_relative_error": float(np.median(out["error"][:, -1])) if finite else None,
            "finite": finite, "non_finite_samples": int((~ok).sum()),
            "gains": gains.to_dict()}, refs


class DefaultLoss(eqx.Module):
    """:func:`default_loss` with its references and weights as arrays: a new ``refs`` or weight
    reuses the compiled training program (a Python float would be baked into it)."""

    t1: float
    effort_ref: jax.Array
    peak_ref: jax.Array
    effort_weight: jax.Array
    peak_weight: jax.Array

    def __call__(self, out, ts):
        refs = {"effort": self.effort_ref, "peak": self.peak_ref}
        return default_loss(out, ts, self.t1, refs, self.effort_weight, self.peak_weight)


class BatchLoss(eqx.Module):
    """``batch_loss(log_gains, dists, mus) -> (mean loss, mean loss)``: the mean per-sample
    loss of a minibatch of sampled rollouts (:func:`jaxne.montecarlo.batch_rollout`), in
    forward mode (``diffrax.ForwardMode``). A module, not a closure, so that two tuning runs
    of the same problem and horizon share one compiled program (:func:`loss_and_gradient`)."""

    loop: eqx.Module
    y0: eqx.Module
    x_star: jax.Array
    ts: jax.Array
    t1: float = eqx.field(static=True)
    options: object = eqx.field(static=True)
    loss: object

    def __call__(self, theta, dists, mus):
        g = Gains(*jnp.exp(theta))
        out = batch_rollout(self.loop, self.y0, self.x_star, g, dists, mus, self.ts, self.t1,
                            self.options, adjoint=diffrax.ForwardMode())
        val = jnp.mean(jax.vmap(lambda o: self.loss(o, self.ts))(out))
        return val, val


@eqx.filter_jit
def loss_and_gradient(batch_loss: BatchLoss, theta, dists, mus):
    """``(d loss / d theta, loss)`` of a :class:`BatchLoss` at log-gains ``theta``, by
    ``jax.jacfwd``: one compiled program per problem structure, horizon and batch size."""
    return jax.jacfwd(batch_loss, has_aux=True)(theta, dists, mus)


def training_loss(problem, *, t1: float, config: MCConfig, refs: dict, loss=None,
                  effort_weight: float = 1e-2, peak_weight: float = 10.0) -> BatchLoss:
    """The :class:`BatchLoss` of ``problem`` on its own sign, fixed Heun steps at its ``dt``.

    ``loss(out, ts)`` is the per-sample loss (default :class:`DefaultLoss` with ``refs`` and
    the weights). Differentiate it with :func:`loss_and_gradient`.
    """
    problem = _fixed_step(problem)
    x_star = solve_ne(problem.game).x
    loop, y0, xs = setup(problem, t1, config, x_star)
    ts = jnp.asarray(save_grid(t1, float(problem.options.save_every)))
    lf = loss or DefaultLoss(float(t1), *(jnp.asarray(float(v)) for v in
                                          (refs["effort"], refs["peak"], effort_weight, peak_weight)))
    return BatchLoss(loop, y0, xs, ts, float(t1), problem.options, lf)


def tune(problem, loss=None, steps: int = 30, batch: int = 4, key=0, *, t1: float = 20.0,
         learning_rate: float = 0.1, clip: float = 1.0, epsilon: float = 0.05,
         effort_weight: float = 1e-2, peak_weight: float = 10.0, heldout: int = 4,
         optimizer=None, config: MCConfig | None = None, progress: bool = True,
         theory_gains: Gains | None = None) -> TuneResult:
    """Tune ``alpha, beta, gamma, kappa`` on ``problem`` by gradient through its rollouts.

    **Arguments:** ``problem`` (a :class:`jaxne.Problem`); ``loss`` (``loss(out, ts) ->
    scalar`` per sample, default :func:`default_loss`); ``steps``; ``batch`` (fresh random
    samples per step); ``key`` (seed);
    ``t1`` (training and evaluation horizon); ``learning_rate``/``clip`` of the default
    ``optax.chain(clip_by_global_norm, adam)`` (or pass ``optimizer``); ``epsilon`` of the
    smooth sign used in training; ``effort_weight``, ``peak_weight``; ``heldout`` evaluation
    samples; ``config`` (:class:`jaxne.montecarlo.MCConfig`); ``theory_gains`` (Theorem 1's,
    evaluated alongside when given).

    **Returns:** a :class:`TuneResult` whose gains are the candidate with the lowest minibatch
    loss over the accepted steps. A step whose loss or gradient is not finite is skipped
    (reported in ``history``), never fed to the optimiser: the gains go back to the previous
    candidate and later steps are halved in length.
    """
    for name, v, ok in (("steps", steps, isinstance(steps, int) and steps >= 0),
                        ("batch", batch, isinstance(batch, int) and batch >= 1),
                        ("t1", t1, isinstance(t1, (int, float)) and math.isfinite(t1) and t1 > 0),
                        ("learning_rate", learning_rate, learning_rate > 0)):
        if not ok:
            fail(name, f"invalid value {v!r}", f"pass a positive {name}")
    cfg = config or MCConfig()
    seed = int(key)
    base_eval, refs = evaluate_gains(problem, problem.gains, t1=t1, samples=heldout, key=seed,
                                     config=cfg, effort_weight=effort_weight, peak_weight=peak_weight,
                                     loss=loss)
    sc = _fixed_step(problem, sign="tanh", epsilon=epsilon)
    batch_loss = training_loss(sc, t1=t1, config=cfg, refs=refs, loss=loss,
                               effort_weight=effort_weight, peak_weight=peak_weight)
    opt = optimizer or optax.chain(optax.clip_by_global_norm(clip), optax.adam(learning_rate))
    g0 = problem.gains
    theta = jnp.log(jnp.array([g0.alpha, g0.beta, g0.gamma, g0.kappa]))
    state = opt.init(theta)
    history = []
    k = jax.random.PRNGKey(seed)
    bar = progress_bar(steps, "tuning", "step", progress)
    previous, scale = (theta, state), 1.0
    for step in range(steps):
        dists, mus = sample_batch(sc, k, range(step * batch, (step + 1) * batch), t1, cfg)
        grad, val = loss_and_gradient(batch_loss, theta, dists, mus)
        val = float(val)
        rec = {"step": step, "loss": val, "gains": dict(zip(GAIN_NAMES,
                                                            np.exp(np.asarray(theta)).tolist()))}
        if not (np.isfinite(val) and np.all(np.isfinite(np.asarray(grad)))):
            # back to the gains before the step that led here, with half the step length
            theta, state = previous
            scale *= 0.5
            rec["skipped"] = (f"non-finite loss or gradient at gains {rec['gains']}: the candidate "
                              "diverged; step skipped, gains reverted to the previous candidate, "
                              f"step length now x{scale:g}")
            history.append(rec)
            bar.update(1)
            continue
        updates, new_state = opt.update(grad, state, theta)
        previous = (theta, state)
        theta = optax.apply_updates(theta, scale * updates)  # theta is one array
        state = new_state
        rec["skipped"] = None
        history.append(rec)
        bar.update(1)
        bar.set_postfix(loss=f"{val:.4g}")
    bar.close()
    accepted = [h for h in history if not h["skipped"]]
    best = min(accepted, key=lambda h: h["loss"]) if accepted else None
    # the candidate with the lowest minibatch loss (the last one may have been pushed astray)
    tuned = Gains(**best["gains"]) if best else problem.gains
    evaluation = {"paper": base_eval}
    if theory_gains is not None:
        evaluation["theory"] = evaluate_gains(problem, theory_gains, t1=t1, samples=heldout,
                                              key=seed, config=cfg, refs=refs, loss=loss,
                                              effort_weight=effort_weight, peak_weight=peak_weight)[0]
    evaluation["tuned"] = evaluate_gains(problem, tuned, t1=t1, samples=heldout, key=seed,
                                         config=cfg, refs=refs, loss=loss,
                                         effort_weight=effort_weight, peak_weight=peak_weight)[0]
    settings = {"steps": steps, "batch": batch, "seed": seed, "t1": t1, "epsilon": epsilon,
                "learning_rate": learning_rate, "clip": clip, "effort_weight": effort_weight,
                "peak_weight": peak_weight, "heldout_samples": heldout,
                "heldout_sample_indices": [_HELDOUT_OFFSET, _HELDOUT_OFFSET + heldout],
                "adjoint": "ForwardMode + jax.jacfwd", "training_sign": f"tanh(e/{epsilon})",
                "evaluation_sign": "exact",
                "selection": "lowest minibatch loss among accepted steps",
                "selected_step": None if best is None else best["step"]}
    return TuneResult(gains=tuned, history=history, evaluation=evaluation, settings=settings)
