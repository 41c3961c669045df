"""``tune``: the gains by gradient through rollouts, under a peak-control limit.

**Method.** Minimise the mean loss (:mod:`jaxne.tune._loss`) over the log-gains subject to
``peak control <= U`` on every sample:

0. *A coarse global phase* (with the guard, ``TuneOptions.global_budget`` candidates at most,
   :mod:`jaxne.tune._global`): a log-spaced design (each gain alone at 3x, 1/3x, 10x, and all
   at 3x), then a batched pattern search, all scored like the gradient steps' proposals on
   the validation samples with the exact sgn, each batch of 8 candidates one vmapped
   rollout. The gradient phase starts from its best point. Why: the gradient phase is a
   local method with steps of ``learning_rate`` in log-gain space, and where the problem's
   gains are several times too small it does not get there. On ``examples/coupled-arms.toml``
   (Theorem 1 asks alpha > 809; the paper's alpha = 3) with a peak limit 1.4x the paper's,
   alpha = 10 alone or beta = kappa = 60 lowers the held-out loss about 30x, and the gradient
   phase alone (docs/tuning/coupled-arms.md has the numbers and the diagnosis) ended
   within a few percent of the paper's gains. Where the start is close to the front the design finds nothing
   :data:`jaxne.tune._global.MIN_IMPROVEMENT` better and the phase ends after it
   (``3 d + 1`` candidates, 16 for five gains).
1. *Training* by a quadratic exterior penalty: the loss's peak part,
   ``w_p relu(peak / U - 1)^2`` with a large weight (each training sample's peak taken
   relative to the problem's gains on the same sample, :class:`jaxne.tune.BatchLoss`), on a
   fresh minibatch of random disturbances and plants each step, with the smooth sign
   ``tanh(e/epsilon)`` and forward-mode derivatives (``jax.jacfwd`` through
   ``diffrax.ForwardMode``: with five parameters the cheapest mode, about 5x a forward pass
   against 6-7x for checkpointed reverse mode, measured when the design was set), by optax:
   normalised gradient descent with momentum (:func:`default_optimizer`; why not adam is said there). A
   penalty needs no projection (the feasible set in gain space is not known in closed form)
   and its gradient is the derivative of the peak itself, so the optimiser learns which gains move the peak.
2. *Acceptance on validation samples*, exact sgn: every proposed step is scored on a fixed
   validation set (sample indices disjoint from training and held-out) with the exact sgn
   the evaluation uses; the step is accepted only if the validation loss does not rise and
   every validation sample's peak is within its limit, else the gains stay and the next
   step is half as long; an accepted step doubles the next one, up to :data:`MAX_STEP_SCALE`
   times ``learning_rate`` (a trust region in log-gain space: before, it doubled back only to
   ``learning_rate``, so 25 steps could move a gain at most e^2.5 even when every step was
   accepted, and a run that had been halved never made up the lost length). The smooth sign is
   only a model of the exact loop: on sparse-arms the smooth loss kept falling (0.0035 to
   0.0003) along a path (lower alpha, higher beta, gamma, kappa) on which the exact loop's
   validation loss rose from 0.004 to 796 and then diverged; this guard is what keeps the
   gradient's proposals honest, and it enforces the limit, which a penalty only
   discourages. A validation sample's limit is its own peak under the problem's gains
   times ``U / U0`` (``U0`` the problem's largest held-out peak; with the default limit,
   its own peak plus ``TuneOptions.peak_slack``), and never above ``U``: the per-sample reference
   the training penalty uses. One limit for the validation set's largest peak let the
   other samples' peaks rise freely, and on sparse-arms (seed 5) the held-out sample that
   peaks highest behaves like one of those, not like the validation sample that peaks
   highest: every candidate after the first step broke the held-out limit.

   *Along the limit.* A guard that only halves stalls where the limit binds: on sparse-arms
   (seed 5) raising sigma, which lowers the loss, raises one sample's peak by 0.02 % per
   tenth of a unit, and 19 of 25 steps were rejected within 1.2x of the paper's loss. The
   first time a step is rejected for the peak, the exact loop's peak gradient
   ``G_i = d log peak_i / d theta`` is measured on the validation samples by one-sided
   differences (:func:`peak_model`, one validation evaluation per tuned gain: the smooth
   sign is no model of it, since there every sample peaks at ``t = 0`` with zero
   derivative, while the exact loop's peak is the control at ``t1``, grown by the
   chattering sgn's adaptation), and every later step is projected
   (:func:`project_step`): the step closest to the optimiser's whose linearised peaks
   ``log(peak_i / limit_i) + G_i . d`` stay :data:`PEAK_MARGIN` inside, which removes the
   component that raises a binding peak (gradient projection; Rosen's method with one
   linear model per sample) and, from gains over the limit, moves back inside
   (restoration). Every scored step, accepted or not, refines ``G`` by Broyden's secant
   update (:func:`secant_update`): it costs nothing, the proposal is scored anyway. Why
   this and not a Lagrangian (primal-dual) weight on the training penalty: the training
   loss runs the smooth sign, whose peak has no gradient here, so no weight on it would
   move the exact peak; and a feasible-direction step keeps every accepted candidate
   within the limit, so the guard's halving is left for the smooth model's errors.
3. *Held-out check*: the chosen gains are scored on the held-out samples; if their held-out
   peak exceeds the limit, the next candidate in the validation ranking is tried. The result
   never reports gains that violate the limit on the held-out samples; when none complies,
   ``gains`` is ``None`` and the evaluation says why.

With the default limit (the problem's own gains' held-out peak) the problem's gains are a
feasible candidate, so tuning never ends worse than where it started on the validation loss.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, cast

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._options import check_saved_size
from .._progress import progress_bar
from ..batch._draws import MCConfig, config_of, sample_batch
from ..dynamics import Gains
from ._global import MIN_IMPROVEMENT, PER_CALL, global_phase
from ._loss import (
    HELDOUT_OFFSET,
    VALIDATION_OFFSET,
    BatchLoss,
    evaluate_gains,
    fixed_step,
    loss_and_gradient,
    training_loss,
)
from ._options import Scoring, TuneOptions, options_from
from ._projection import PEAK_MARGIN, PEAK_PROBE_STEP, peak_model, project_step, secant_update

if TYPE_CHECKING:
    from .._problem import Problem

__all__ = ["PEAK_SLACK", "MAX_STEP_SCALE", "TuneResult", "tune", "default_optimizer"]

#: :class:`TuneOptions`'s default ``peak_slack`` (the first release's name for it). A peak is
#: the largest ``||u_a||`` on the save grid (every ``save_every``, 0.5 s on the shipped
#: scenarios): a sampled maximum whose own resolution is far coarser than 0.1 %, while a limit
#: of exactly the problem's peak rejected every step of sparse-arms (seed 5) because sigma =
#: 1.1 moved one validation sample's peak from 16.2442 to 16.2479 (+0.02 %).
PEAK_SLACK = TuneOptions.peak_slack
#: With the guard, each accepted step doubles the next one's length and each rejected step
#: halves it, between ``learning_rate / 2**k`` and ``MAX_STEP_SCALE * learning_rate`` (0.8 in
#: log-gain space at the default 0.1, a factor 2.2 per step): a trust region in log-gain space
#: (point 2 of the module docstring says why it may grow past ``learning_rate``).
MAX_STEP_SCALE = 8.0


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """``gains`` (tuned, or ``None`` when no candidate met the peak limit), ``history`` (per
    step: minibatch loss, gains, validation loss and peak, skipped), ``evaluation`` (per gain
    set, on the held-out samples), ``peak_limit``, ``rollouts_used`` (sample-rollouts per
    phase), the settings used and ``steps`` (every proposal of the global and the gradient
    phase: proposed gains, accepted or not, and why)."""

    gains: Gains | None
    history: list
    evaluation: dict
    settings: dict
    peak_limit: float = math.nan
    rollouts_used: dict = dataclasses.field(default_factory=dict)
    steps: list = dataclasses.field(default_factory=list)


def default_optimizer(learning_rate: float = 0.1, momentum: float = 0.5):
    """Normalised gradient descent with momentum in log-gain space: each step has length
    ``learning_rate`` along the (momentum-averaged) gradient's direction.

    Not adam: adam scales every coordinate to a unit step, so a gain whose derivative is noise
    moves as fast as the one that matters. On sparse-arms the derivatives of the loss with
    respect to log sigma, alpha, beta, kappa are -4.3e-3, 7e-4, -5e-4, -3e-5 (README): adam
    moved all four by 10 % a step, into gains the exact loop rejects; the normalised step goes
    where the gradient points. Scale-free like adam (a step's length does not depend on the
    loss's units), which plain SGD is not."""
    # optax's u / (||u|| + eps) with eps = 1e-300 gives, bit for bit, the u / max(||u||, 1e-300)
    # this replaced (25 momentum steps at gradient norms 1e-12 to 1e3, and a zero gradient: a
    # zero step). Its default eps = 1e-6 does not: at tuning's gradient norms (1e-5 to 4e-3) it
    # shortens the steps by 0.02 % to 50 %, and the step would depend on the loss's units.
    normalise = optax.normalize_by_update_norm(eps=1e-300)
    return optax.chain(normalise, optax.sgd(learning_rate, momentum=momentum))


def tune(problem, options: TuneOptions | None = None, *, loss=None, key=0, optimizer=None,
         config: MCConfig | None = None, progress: bool = True, theory_gains: Gains | None = None,
         **fields) -> TuneResult:
    """Tune the gains of ``problem`` by gradient through its rollouts, within a peak limit.

    **Arguments:** ``problem`` (a :class:`jaxne.Problem`); ``options`` (a
    :class:`jaxne.tune.TuneOptions`: steps, batch, horizon, step length, sample counts, the
    gains to tune, the peak limit, the guard), or its fields as keywords (``tune(problem,
    steps=10, t1=20.0, params="alpha,sigma")``; keywords replace the fields of ``options``; an
    unknown name is refused; the old ``gains=`` for ``params=`` warns); ``loss`` (``loss(out,
    ts) -> scalar`` per sample, default :class:`jaxne.tune._loss.DefaultLoss`); ``key`` (seed);
    ``optimizer`` (any optax optimizer; default :func:`default_optimizer` with the options'
    ``learning_rate``); ``config`` (:class:`jaxne.montecarlo.MCConfig`, default the problem's
    sampling); ``progress`` (a progress bar); ``theory_gains`` (Theorem 1's, scored alongside).

    **Returns:** a :class:`TuneResult` (see the module docstring for the method). A step whose
    loss or gradient is not finite is skipped (reported in ``history``), never fed to the
    optimiser: the gains go back to the previous candidate and later steps are halved.
    """
    opts = options_from(options, fields)
    run = _prepare(problem, opts, loss=loss, key=key, config=config)
    walk = _walk(run, optimizer or default_optimizer(opts.learning_rate), progress)
    return _result(run, walk, theory_gains)


@dataclasses.dataclass
class _Tuning:
    """What every step of one tuning run reads: the problem, its options, the scoring settings
    (``score``: every :func:`evaluate_gains` call's), the held-out and validation references
    and limits, the training program; and ``used``, the sample-rollouts spent so far."""

    problem: Problem
    options: TuneOptions
    score: dict
    refs: dict
    val_refs: dict
    paper: dict  # the problem's gains on the held-out samples
    start: dict  # ... and on the validation samples
    sample_limits: np.ndarray
    u0: float
    used: dict
    smooth: Problem | None = None  # the problem on the smooth sign, fixed steps: what training rolls out
    batch_loss: BatchLoss | None = None

    @property
    def names(self) -> tuple:
        return self.options.params

    @property
    def limit(self) -> float:
        return self.refs["peak"]

    @property
    def validation(self) -> int:
        return self.options.validation_samples

    def to_gains(self, theta) -> dict:
        return self.problem.gains.to_dict() | dict(zip(self.names, np.exp(np.asarray(theta)).tolist()))

    def within(self, ev) -> bool:
        peaks = ev["peak_control_per_sample"]
        return bool(ev["finite"]) and all(v <= lim for v, lim in zip(peaks, self.sample_limits))

    def over_by(self, ev):
        return max((v / lim, i, v, lim) for i, (v, lim) in
                   enumerate(zip(ev["peak_control_per_sample"], self.sample_limits)) if v is not None)

    def log_ratio(self, ev) -> np.ndarray:
        return np.array([math.nan if v is None else math.log(v / lim) for v, lim
                         in zip(ev["peak_control_per_sample"], self.sample_limits)])

    def validate(self, gains: dict) -> dict:
        """``gains`` scored on the validation samples (exact sgn), within their limits or not."""
        ev, _ = evaluate_gains(self.problem, Gains(**gains), samples=self.validation,
                               first=VALIDATION_OFFSET, refs=self.val_refs, **self.score)
        ev["within_peak_limit"] = self.within(ev)
        self.used["validation"] += self.validation
        return ev


def _prepare(problem, opts: TuneOptions, *, loss, key, config) -> _Tuning:
    """The checks that need the problem, the references and limits, the training program."""
    t1 = float(opts.t1)
    # the saved outputs of a training batch: error, effort, peak per save point and sample
    check_saved_size(t1, float(problem.options.save_every),
                     3 * max(opts.batch, opts.heldout, opts.validation_samples))
    cfg = config_of(problem, config)
    score = dict(t1=t1, key=int(key), config=cfg, effort_weight=opts.effort_weight,
                 peak_weight=opts.peak_weight, loss=loss)
    run = _references(problem, opts, score)
    run.smooth = fixed_step(problem, sign="tanh", epsilon=opts.epsilon)
    scoring = Scoring(t1, config=cfg, effort_weight=opts.effort_weight, peak_weight=opts.peak_weight)
    run.batch_loss = training_loss(run.smooth, scoring, refs=run.refs, loss=loss, names=opts.params,
                                   peak_unit=None if loss is not None else run.u0)
    return run


def _references(problem, opts: TuneOptions, score: dict) -> _Tuning:
    """The problem's own gains on the held-out and validation samples: the loss's references,
    the limit ``U`` and each validation sample's own share of it."""
    heldout, validation, peak_limit = opts.heldout, opts.validation_samples, opts.peak_limit
    paper, refs = evaluate_gains(problem, problem.gains, samples=heldout, peak_limit=peak_limit, **score)
    if peak_limit is None:  # the problem's own peak, to the resolution of a sampled peak
        refs["peak"] *= 1.0 + opts.peak_slack
    limit = refs["peak"]
    # the limit on the validation set: the user's U, or the problem's own peak on those samples
    start, val_refs = evaluate_gains(problem, problem.gains, samples=validation,
                                     first=VALIDATION_OFFSET, peak_limit=peak_limit,
                                     refs={"effort": refs["effort"], "tracking": refs["tracking"],
                                           "peak": None}, **score)
    if peak_limit is None:
        val_refs["peak"] *= 1.0 + opts.peak_slack
    # ... and each validation sample's own share of it: its peak under the problem's gains
    # times U / U0 (U0 the problem's largest held-out peak), the per-sample reference of the
    # training penalty (module docstring, point 2)
    u0 = max(v for v in paper["peak_control_per_sample"] if v is not None)
    sample_limits = np.array([val_refs["peak"] if v is None else min(val_refs["peak"], v * limit / u0)
                              for v in start["peak_control_per_sample"]])
    run = _Tuning(problem, opts, score, refs, val_refs, paper, start, sample_limits, u0,
                  used={"heldout": heldout, "validation": validation, "training": 0})
    start["within_peak_limit"] = run.within(start)
    return run


@dataclasses.dataclass
class _Walk:
    """The optimiser's walk: where ``theta`` (log-gains) stands, its optimiser ``state`` and
    validation scores (``current``), the step before (``previous``), the step-length ``scale``,
    the exact loop's peak model ``G`` (``d log peak_i / d theta``, once measured), the best
    validation loss, the candidates and the history."""

    theta: jax.Array
    state: object
    current: dict
    previous: tuple
    best_val: float
    candidates: list
    scale: float = 1.0
    G: np.ndarray | None = None
    history: list = dataclasses.field(default_factory=list)
    steps: list = dataclasses.field(default_factory=list)
    global_summary: dict | None = None


def _walk(run: _Tuning, opt, progress: bool) -> _Walk:
    """``steps`` optimiser steps from the problem's own gains (the first candidate)."""
    theta = jnp.log(jnp.array([float(getattr(run.problem.gains, k)) for k in run.names]))
    state = opt.init(theta)
    start_loss = run.start["heldout_loss"]
    # the start is the problem's own gains, exactly (exp(log(3.0)) is not 3.0)
    w = _Walk(theta, state, run.start, (theta, state, run.start),
              best_val=(start_loss if start_loss is not None and run.start["within_peak_limit"]
                        else math.inf),
              candidates=[{"step": -1, "gains": run.problem.gains.to_dict(), "validation": run.start,
                           "heldout": run.paper}])
    if run.options.guard and run.options.global_budget > 0:
        _global(run, w, opt)
    key = jax.random.PRNGKey(run.score["key"])
    bar = progress_bar(run.options.steps, "tuning", "step", progress)
    for step in range(run.options.steps):
        rec = _step(run, w, opt, key, step)
        w.history.append(rec)
        bar.update(1)
        if rec["skipped"] is None:
            bar.set_postfix(loss=f"{rec['loss']:.4g}", validation=f"{w.best_val:.4g}")
    bar.close()
    return w


def _global(run: _Tuning, w: _Walk, opt) -> None:
    """The coarse global phase (:mod:`jaxne.tune._global`); the walk starts at its best point,
    which becomes a candidate (step ``"global-G"``, G its generation) as every point it moved
    through does."""
    gp = global_phase(run, run.options.global_budget, seed=run.score["key"])
    w.steps.extend(gp.records)
    run.used["global_phase"] = gp.rollouts  # a part of run.used["validation"], not added twice
    for mv in gp.moves:  # (a move over the limit, from a start over it, is no candidate)
        if mv["feasible"]:
            w.candidates.append({"step": f"global-{mv['generation']}",
                                 "gains": run.to_gains(mv["theta"]), "validation": mv["ev"]})
    gens = 1 + max((r["generation"] for r in gp.records), default=-1)
    w.global_summary = {"budget": run.options.global_budget, "scored": gp.scored,
                        "rollouts": gp.rollouts, "generations": gens, "moves": len(gp.moves),
                        "per_call": PER_CALL, "min_improvement": MIN_IMPROVEMENT,
                        "start_validation_loss": w.current["heldout_loss"],
                        "best_validation_loss": None if gp.ev is None else gp.ev["heldout_loss"],
                        "best_within_peak_limit": gp.feasible,
                        "best_gains": None if gp.theta is None else run.to_gains(gp.theta)}
    if gp.theta is not None:
        assert gp.ev is not None  # global_phase sets theta and ev together
        w.theta = jnp.asarray(gp.theta)
        w.state = opt.init(w.theta)
        w.current = gp.ev
        w.previous = (w.theta, w.state, w.current)
        w.best_val = gp.ev["heldout_loss"] if gp.feasible else math.inf


def _step(run: _Tuning, w: _Walk, opt, key, step: int) -> dict:
    """One step: the minibatch gradient (smooth sign), the proposal (projected along the limit
    once the peak model exists), its validation score (exact sgn) and the guard's verdict.
    **Returns:** the step's history record."""
    b, t1, cfg = run.options.batch, run.score["t1"], run.score["config"]
    dists, mus = sample_batch(run.smooth, key, range(step * b, (step + 1) * b), t1, cfg)
    # set by _prepare (a cast, not an assert: tests that replace loss_and_gradient leave it None)
    batch_loss = cast(BatchLoss, run.batch_loss)
    grad, (val, peak) = loss_and_gradient(batch_loss, w.theta, dists, mus)
    run.used["training"] += b
    val, peak = float(val), float(peak)
    rec = {"step": step, "loss": val, "peak_control": peak, "gains": run.to_gains(w.theta)}
    if not (np.isfinite(val) and np.all(np.isfinite(np.asarray(grad)))):
        _skip(w, rec)
        w.steps.append({"phase": "gradient", "step": step, "proposed": None, "accepted": False,
                        "verdict": "skipped", "reason": rec["skipped"], "length": None,
                        "projected": False, "validation_loss": None, "validation_peak": None})
        return rec
    updates, new_state = opt.update(grad, w.state, w.theta)
    delta = _along_the_limit(run, w, w.scale * np.asarray(updates, dtype=float), rec)
    proposal = w.theta + jnp.asarray(delta)
    new = run.to_gains(proposal)
    ev = _score_proposal(run, new, rec)
    _update_peak_model(run, w, delta, ev, rec)
    length = float(np.linalg.norm(delta))
    _accept_or_reject(run, w, (proposal, new_state, new), ev, rec)
    w.steps.append(_step_record(rec, new, length, ev))
    return rec


def _step_record(rec: dict, proposed: dict, length: float, ev: dict | None) -> dict:
    """One gradient step as ``tuned_gains.json``'s ``steps`` lists it: the proposal, whether
    it was taken and why (``verdict``: accepted, loss_rose, peak_over_limit, non_finite)."""
    why = rec.get("rejected")
    if why is None:
        verdict, reason = "accepted", "validation loss not above the best so far, every peak within its limit"
    elif why.startswith("non-finite"):
        verdict, reason = "non_finite", why
    elif "peak" in why.split(";")[0]:
        verdict, reason = "peak_over_limit", why
    else:
        verdict, reason = "loss_rose", why
    return {"phase": "gradient", "step": rec["step"], "proposed": proposed, "accepted": why is None,
            "verdict": verdict, "reason": reason, "length": length,
            "projected": "projected" in rec,
            "validation_loss": None if ev is None else ev["heldout_loss"],
            "validation_peak": None if ev is None else ev["peak_control"]}


def _skip(w: _Walk, rec: dict) -> dict:
    """A non-finite loss or gradient: back to the gains before the step that led here."""
    w.theta, w.state, w.current = w.previous
    w.scale *= 0.5
    rec["skipped"] = (f"non-finite loss or gradient at gains {rec['gains']}: the candidate "
                      "diverged; step skipped, gains reverted to the previous candidate, "
                      f"step length now x{w.scale:g}")
    return rec


def _along_the_limit(run: _Tuning, w: _Walk, delta, rec: dict):
    """``delta`` with the part that raises a peak removed, once the peak model exists. From
    gains over the limit, the projected step may be as long as the linearised restoration
    needs (up to :data:`MAX_STEP_SCALE` times ``learning_rate``), not only as long as the
    optimiser's: on coupled-arms the paper's gains break one validation sample's limit by
    3.2 %, restoring it takes at least 0.057 in log-gain space, and with the radius halved
    after every rejection (0.05, 0.025, ...) the projected step never got there (25 of 25
    steps rejected, docs/tuning/coupled-arms.md)."""
    if w.G is not None:
        c = run.log_ratio(w.current)
        over = np.any(c[np.isfinite(c)] > 0.0)  # over the limit, not only inside the margin
        radius = MAX_STEP_SCALE * run.options.learning_rate if over else None
        delta, info = project_step(delta, c, w.G, radius=radius)
        if info["active"] != []:
            rec["projected"] = info
    return delta


def _score_proposal(run: _Tuning, new: dict, rec: dict) -> dict | None:
    """The proposal's validation scores (``None`` for gains that are not finite and positive)."""
    rec["skipped"], rec["rejected"] = None, None
    if not (all(np.isfinite(list(new.values()))) and all(v > 0 for v in new.values())):
        return None
    ev = run.validate(new)
    rec["validation_loss"] = ev["heldout_loss"]
    rec["validation_peak"] = ev["peak_control"]
    return ev


def _update_peak_model(run: _Tuning, w: _Walk, delta, ev: dict | None, rec: dict) -> None:
    """Measure the exact loop's peak model the first time the limit stops a step (with the
    guard and the projection on); refine it by the secant update from every scored step."""
    over = ev is not None and ev["heldout_loss"] is not None and not ev["within_peak_limit"]
    if run.options.guard and run.options.projection and over and w.G is None:
        w.G = peak_model(run.problem, w.theta, run.to_gains, run.log_ratio(w.current),
                         samples=run.validation, refs=run.val_refs, score=run.score,
                         limits=run.sample_limits)
        run.used["validation"] += run.validation * len(run.names)
        rec["peak_model"] = (f"d log peak / d log gain measured by one-sided differences "
                             f"(step {PEAK_PROBE_STEP:g}) on the validation samples: "
                             f"{len(run.names)} evaluations")
    if w.G is not None and ev is not None:  # every scored step refines the model (free)
        w.G = secant_update(w.G, delta, run.log_ratio(ev) - run.log_ratio(w.current))


def _accept_or_reject(run: _Tuning, w: _Walk, proposed: tuple, ev: dict | None, rec: dict) -> None:
    """The guard's verdict on ``proposed`` (``(theta, optimiser state, gains)``): a step the
    exact loop disagrees with is rejected (gains kept, next step half as long); else taken."""
    proposal, new_state, new = proposed
    # the validation loss of a finite proposal within its limits; None for any other
    good_loss = ev["heldout_loss"] if ev is not None and ev["within_peak_limit"] else None
    if run.options.guard and not (good_loss is not None and good_loss <= w.best_val):
        w.scale *= 0.5  # the exact loop disagrees with the smooth model's step: a shorter one
        why = _why_rejected(run, w, ev)
        rec["rejected"] = f"{why}; step rejected, gains kept, step length now x{w.scale:g}"
        return
    w.previous = (w.theta, w.state, w.current)
    w.theta, w.state = proposal, new_state
    w.current = ev if ev is not None else w.current
    if run.options.guard:
        w.scale = min(MAX_STEP_SCALE, 2.0 * w.scale)
    if ev is not None and ev["heldout_loss"] is not None:
        w.candidates.append({"step": rec["step"], "gains": new, "validation": ev})
    if good_loss is not None:
        w.best_val = min(w.best_val, good_loss)


def _why_rejected(run: _Tuning, w: _Walk, ev: dict | None) -> str:
    if ev is None or ev["heldout_loss"] is None:
        return "non-finite on the validation samples"
    if not ev["within_peak_limit"]:
        _, i, v, lim = run.over_by(ev)
        return f"validation sample {i}'s peak {v:.6g} over its limit {lim:.6g}"
    return f"validation loss {ev['heldout_loss']:.6g} above the best so far {w.best_val:.6g}"


def _result(run: _Tuning, w: _Walk, theory_gains: Gains | None) -> TuneResult:
    """The best feasible candidate confirmed on the held-out samples, the evaluations, settings."""
    tuned, tuned_eval, chosen, rejected = _choose(run, w.candidates)
    evaluation = {"paper": run.paper}
    if theory_gains is not None:
        evaluation["theory"] = evaluate_gains(run.problem, theory_gains, samples=run.options.heldout,
                                              refs=run.refs, **run.score)[0]
        run.used["heldout"] += run.options.heldout
    # (_choose returns tuned_eval None exactly when tuned is None)
    evaluation["tuned"] = tuned_eval if tuned_eval is not None else {
        "heldout_loss": None, "time_to_1e-3": None, "peak_control": None,
        "note": f"no candidate kept the peak control within {run.limit:.6g} on the validation and "
                f"held-out samples (rejected on held-out: {rejected}); raise the peak limit or "
                "lower the learning rate"}
    used = run.used
    used["total"] = used["training"] + used["validation"] + used["heldout"]
    return TuneResult(gains=tuned, history=w.history, evaluation=evaluation,
                      settings=_settings(run, w, chosen, rejected), peak_limit=run.limit,
                      rollouts_used=used, steps=w.steps)


def _choose(run: _Tuning, candidates: list):
    """``(gains, held-out evaluation, candidate, rejected)`` of the feasible candidate (finite,
    within the limit on validation) with the best validation loss that is also within the limit
    on the held-out samples; ``(None, None, None, rejected)`` when none is."""
    ranked = sorted((c for c in candidates if c["validation"]["within_peak_limit"]
                     and c["validation"]["heldout_loss"] is not None),
                    key=lambda c: c["validation"]["heldout_loss"])
    rejected = []
    for c in ranked:
        ev = c.get("heldout")
        if ev is None:
            ev, _ = evaluate_gains(run.problem, Gains(**c["gains"]), samples=run.options.heldout,
                                   refs=run.refs, **run.score)
            run.used["heldout"] += run.options.heldout
        if ev["within_peak_limit"]:
            return Gains(**c["gains"]), ev, c, rejected
        rejected.append({"step": c["step"], "heldout_peak": ev["peak_control"]})
    return None, None, None, rejected


def _settings(run: _Tuning, w: _Walk, chosen: dict | None, rejected: list) -> dict:
    """What ``TuneResult.settings`` records (``tuned_gains.json``'s ``settings``: a contract)."""
    o, heldout, validation = run.options, run.options.heldout, run.validation
    return {"steps": o.steps, "batch": o.batch, "seed": run.score["key"], "t1": run.score["t1"],
            "epsilon": o.epsilon, "learning_rate": o.learning_rate, "clip": o.clip,
            "effort_weight": o.effort_weight, "peak_weight": o.peak_weight, "heldout_samples": heldout,
            "validation_samples": validation, "tuned_gains": list(run.names),
            "heldout_sample_indices": [HELDOUT_OFFSET, HELDOUT_OFFSET + heldout],
            "validation_sample_indices": [VALIDATION_OFFSET, VALIDATION_OFFSET + validation],
            "peak_limit_default": o.peak_limit is None,
            "validation_peak_limit": run.val_refs["peak"],
            "validation_peak_limits_per_sample": run.sample_limits.tolist(),
            "effort_unit": run.refs["effort"],
            "adjoint": "ForwardMode + jax.jacfwd", "training_sign": f"tanh(e/{o.epsilon})",
            "evaluation_sign": "exact",
            "guard": o.guard, "projection": o.guard and o.projection,
            "global_budget": o.global_budget, "global_phase": w.global_summary,
            "max_step_scale": MAX_STEP_SCALE if o.guard else 1.0,
            "peak_margin": PEAK_MARGIN, "peak_slack": o.peak_slack,
            "peak_model": None if w.G is None else {"names": list(run.names),
                                                     "d_log_peak_d_log_gain": w.G.tolist()},
            "selection": "lowest validation loss among candidates within the peak limit on "
                         "the validation samples, confirmed on the held-out samples",
            "selected_step": None if chosen is None else chosen["step"],
            "candidates": [{"step": c["step"], "gains": c["gains"],
                            "validation_loss": c["validation"]["heldout_loss"],
                            "validation_peak": c["validation"]["peak_control"],
                            "within_peak_limit": c["validation"]["within_peak_limit"]}
                           for c in w.candidates],
            "rejected_on_heldout": rejected}
