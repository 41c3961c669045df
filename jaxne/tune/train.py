"""``tune``: the gains by gradient through rollouts, under a peak-control limit.

**Method.** Minimise the mean loss (:mod:`jaxne.tune.loss`) over the log-gains subject to
``peak control <= U`` on every sample:

1. *Training* by a quadratic exterior penalty: the loss's peak part,
   ``w_p relu(peak / U - 1)^2`` with a large weight (each training sample's peak taken
   relative to the problem's gains on the same sample, :class:`jaxne.tune.BatchLoss`), on a
   fresh minibatch of random disturbances and plants each step, with the smooth sign
   ``tanh(e/epsilon)`` and forward-mode derivatives (``jax.jacfwd`` through
   ``diffrax.ForwardMode``: with five parameters the cheapest mode, about 5x a forward pass
   against 6-7x for checkpointed reverse mode, ``docs/architecture.md``), by optax: normalised
   gradient descent with momentum (:func:`default_optimizer`; why not adam is said there). A
   penalty needs no projection (the feasible set in gain space is not known in closed form)
   and its gradient is the derivative of the peak itself, so the optimiser learns which gains move the peak.
2. *Acceptance on validation samples*, exact sgn: every proposed step is scored on a fixed
   validation set (sample indices disjoint from training and held-out) with the exact sgn
   the evaluation uses; the step is accepted only if the validation loss does not rise and
   every validation sample's peak is within its limit, else the gains stay and the next
   step is half as long (an accepted step doubles it back, up to 1). The smooth sign is
   only a model of the exact loop: on sparse-arms the smooth loss kept falling (0.0035 to
   0.0003) along a path (lower alpha, higher beta, gamma, kappa) on which the exact loop's
   validation loss rose from 0.004 to 796 and then diverged; this guard is what keeps the
   gradient's proposals honest, and it enforces the limit, which a penalty only
   discourages. A validation sample's limit is its own peak under the problem's gains
   times ``U / U0`` (``U0`` the problem's largest held-out peak; with the default limit,
   its own peak plus :data:`PEAK_SLACK`), and never above ``U``: the per-sample reference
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
import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._options import check_horizon, check_saved_size
from .._progress import progress_bar
from ..batch._draws import MCConfig, sample_batch
from ..dynamics import GAIN_NAMES, Gains
from ..errors import fail
from .loss import (
    HELDOUT_OFFSET,
    VALIDATION_OFFSET,
    check_names,
    evaluate_gains,
    fixed_step,
    loss_and_gradient,
    training_loss,
)

__all__ = ["PEAK_SLACK", "PEAK_MARGIN", "PEAK_PROBE_STEP", "TuneResult", "tune",
           "default_optimizer", "normalise_by_global_norm", "project_step", "secant_update"]

#: The default peak limit is the problem's own largest held-out peak times ``1 + PEAK_SLACK``.
#: A peak is the largest ``||u_a||`` on the save grid (every ``save_every``, 0.5 s on the
#: shipped scenarios): a sampled maximum whose own resolution is far coarser than 0.1 %, while
#: a limit of exactly the problem's peak rejected every step of sparse-arms (seed 5) because
#: sigma = 1.1 moved one validation sample's peak from 16.2442 to 16.2479 (+0.02 %).
PEAK_SLACK = 1e-3
#: The projected step aims this far inside the limit (relative, in the linearised peak): the
#: linear model of the peak is exact only to first order, and a step aimed at the limit
#: itself would be rejected whenever the curvature points outward.
PEAK_MARGIN = 1e-4
#: At most this many samples' limits enter one projection (those nearest to binding): it
#: is solved by trying active sets, ``2**MAX_BINDING`` at worst.
MAX_BINDING = 10
#: One-sided difference step in log-gain space for the peak model (:func:`peak_model`).
PEAK_PROBE_STEP = 0.05


def project_step(step, c, G, margin: float = PEAK_MARGIN, radius: float | None = None):
    """The step closest to ``step`` that keeps every linearised peak inside the limit.

    Solves ``min ||d - step||`` subject to ``c_i + G_i . d <= -margin`` for every sample
    ``i`` (``c_i = log(peak_i / limit_i)`` at the current gains, ``G_i`` its gradient in
    log-gain space): where the constraints are slack ``step`` comes back unchanged; where one binds,
    the component of ``step`` that would raise that peak is removed (a gradient-projection
    step along the limit); where the current gains are over the limit (``c_i > -margin``)
    the result also moves back inside (a restoration step). ``radius`` caps the length of
    the result (default ``||step||``, the trust region the validation guard sets; none for
    a zero step). Constraints that cannot bind within the radius are dropped, and a row of
    ``G`` that is zero cannot be helped and is left out. The rest (a handful: one per
    validation sample near its limit; the :data:`MAX_BINDING` nearest if more) is solved
    exactly, by trying active sets smallest first until one meets the KKT conditions (the
    projection onto a convex set is unique); if none does (no step meets every linearised
    limit), ``step`` comes back unchanged, ``active`` is ``None`` and the guard decides.

    **Returns:** ``(d, info)`` with ``info`` = ``{"active": samples whose constraint binds,
    "removed": ||step - d|| before the cap, "predicted": max_i (c_i + G_i . d)}``.
    """
    d0 = np.asarray(step, dtype=float)
    c, G = np.asarray(c, dtype=float), np.atleast_2d(np.asarray(G, dtype=float))
    r = float(np.linalg.norm(d0)) if radius is None else float(radius)
    b = -margin - c
    norms = np.linalg.norm(G, axis=1)
    rows = [i for i in range(len(c)) if np.isfinite(c[i]) and norms[i] > 1e-300
            and (r == 0 or norms[i] * r > b[i])]  # else slack for every d with ||d|| <= r
    rows = sorted(rows, key=lambda i: b[i] - norms[i] * r)[:MAX_BINDING]
    d, active = d0.copy(), []
    if any(G[i] @ d0 > b[i] for i in rows):
        best = None
        for size in range(1, len(rows) + 1):
            for S in itertools.combinations(rows, size):
                A = G[list(S)]
                lam = np.linalg.pinv(A @ A.T) @ (A @ d0 - b[list(S)])
                x = d0 - A.T @ lam
                tol = 1e-12 * (1.0 + float(np.abs(b[list(S)]).max()))
                if np.all(lam >= -1e-12) and all(G[i] @ x - b[i] <= tol for i in rows):
                    best = x, [i for i, v in zip(S, lam) if v > 0]
                    break
            if best is not None:
                break
        if best is not None:
            d, active = best
        else:  # no step meets every linearised limit: the guard alone decides
            active = None
    removed = float(np.linalg.norm(d - d0))
    n = float(np.linalg.norm(d))
    if n > r > 0:
        d *= r / n
    pred = [float(c[i] + G[i] @ d) for i in range(len(c)) if np.isfinite(c[i])]
    return d, {"active": None if active is None else [int(i) for i in active], "removed": removed,
               "predicted": max(pred) if pred else None}


def secant_update(G, step, dc):
    """Broyden's rank-one update of the peak model ``G`` (rows: samples) from one scored
    step: the new ``G`` predicts the measured change ``dc`` (per sample) along ``step`` and
    is unchanged across it. Rows whose change is not finite are kept."""
    G = np.array(G, dtype=float)
    s = np.asarray(step, dtype=float)
    ss = float(s @ s)
    if ss <= 1e-300:
        return G
    for i, v in enumerate(np.asarray(dc, dtype=float)):
        if np.isfinite(v):
            G[i] += (v - G[i] @ s) / ss * s
    return G


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """``gains`` (tuned, or ``None`` when no candidate met the peak limit), ``history`` (per
    step: minibatch loss, gains, validation loss and peak, skipped), ``evaluation`` (per gain
    set, on the held-out samples), ``peak_limit``, ``rollouts_used`` (sample-rollouts per
    phase) and the settings used."""

    gains: Gains | None
    history: list
    evaluation: dict
    settings: dict
    peak_limit: float = math.nan
    rollouts_used: dict = dataclasses.field(default_factory=dict)


def normalise_by_global_norm() -> optax.GradientTransformation:
    """Updates divided by their global norm: a step of fixed length along the gradient."""
    def f(updates, params=None):
        n = optax.tree.norm(updates)
        return jax.tree.map(lambda u: u / jnp.maximum(n, 1e-300), updates)
    return optax.stateless(f)


def default_optimizer(learning_rate: float = 0.1, momentum: float = 0.5):
    """Normalised gradient descent with momentum in log-gain space: each step has length
    ``learning_rate`` along the (momentum-averaged) gradient's direction.

    Not adam: adam scales every coordinate to a unit step, so a gain whose derivative is noise
    moves as fast as the one that matters. On sparse-arms the derivatives of the loss with
    respect to log sigma, alpha, beta, kappa are -4.3e-3, 7e-4, -5e-4, -3e-5 (README): adam
    moved all four by 10 % a step, into gains the exact loop rejects; the normalised step goes
    where the gradient points. Scale-free like adam (a step's length does not depend on the
    loss's units), which plain SGD is not."""
    return optax.chain(normalise_by_global_norm(), optax.sgd(learning_rate, momentum=momentum))


def _check(steps, batch, t1, learning_rate, heldout, validation, peak_limit):
    for name, v, ok in (("steps", steps, isinstance(steps, int) and steps >= 0),
                        ("batch", batch, isinstance(batch, int) and batch >= 1),
                        ("t1", t1, isinstance(t1, (int, float)) and math.isfinite(t1) and t1 > 0),
                        ("learning_rate", learning_rate, learning_rate > 0),
                        ("heldout", heldout, isinstance(heldout, int) and heldout >= 1),
                        ("validation", validation, isinstance(validation, int) and validation >= 1),
                        ("peak_limit", peak_limit, peak_limit is None or (
                            isinstance(peak_limit, (int, float)) and math.isfinite(peak_limit)
                            and peak_limit > 0))):
        if not ok:
            fail(name, f"invalid value {v!r}", f"pass a positive {name}")


def peak_model(problem, theta, to_gains, c0, *, samples: int, refs: dict, score: dict, limits):
    """``d log(peak_i) / d theta`` on the ``samples`` validation samples, by one-sided
    differences of the **exact-sgn** loop (step :data:`PEAK_PROBE_STEP` in each log-gain):
    the peak that binds is the exact loop's, and the smooth sign's is not a model of it (on
    sparse-arms, seed 5, the exact peak is the control at ``t1``, grown by the chattering
    sgn's adaptation; under ``tanh`` every sample peaks at ``t = 0``, with zero derivative).
    ``c0`` is ``log(peak_i / limits_i)`` at ``theta``. A sample non-finite at a probe gets 0."""
    G = np.zeros((len(c0), len(theta)))
    for j in range(len(theta)):
        g = to_gains(jnp.asarray(theta).at[j].add(PEAK_PROBE_STEP))
        ev, _ = evaluate_gains(problem, Gains(**g), samples=samples, first=VALIDATION_OFFSET,
                               refs=refs, **score)
        c = np.array([math.nan if v is None else math.log(v / lim)
                      for v, lim in zip(ev["peak_control_per_sample"], limits)])
        G[:, j] = np.nan_to_num((c - c0) / PEAK_PROBE_STEP, nan=0.0)
    return G


def tune(problem, loss=None, steps: int = 25, batch: int = 4, key=0, *, t1: float = 30.0,
         learning_rate: float = 0.1, clip: float = 1.0, epsilon: float = 0.05,
         effort_weight: float = 1e-2, peak_weight: float = 100.0, heldout: int = 4,
         validation: int | None = None, gains=GAIN_NAMES, peak_limit: float | None = None,
         guard: bool = True, projection: bool = True,
         optimizer=None, config: MCConfig | None = None, progress: bool = True,
         theory_gains: Gains | None = None) -> TuneResult:
    """Tune the gains of ``problem`` by gradient through its rollouts, within a peak limit.

    **Arguments:** ``problem`` (a :class:`jaxne.Problem`); ``loss`` (``loss(out, ts) -> scalar``
    per sample, default :func:`jaxne.tune.default_loss`); ``steps``; ``batch`` (fresh samples
    per step); ``key`` (seed); ``t1`` (horizon); ``learning_rate``, the step length in
    log-gain space of :func:`default_optimizer` (or pass any optax ``optimizer``; ``clip`` is
    recorded for old callers and unused by the default); ``epsilon`` of the
    smooth sign used in training; ``effort_weight``, ``peak_weight``; ``heldout`` and
    ``validation`` (default ``heldout``) sample counts; ``gains``: which to tune (default all
    five, ``alpha, beta, gamma, kappa, sigma``; e.g. ``"alpha,sigma"``); ``peak_limit`` ``U``
    (default the problem's gains' largest held-out peak control, plus :data:`PEAK_SLACK`);
    ``config``
    (:class:`jaxne.montecarlo.MCConfig`); ``theory_gains`` (Theorem 1's, scored alongside);
    ``guard``: accept a step only when the exact-sgn validation loss does not rise (see the
    module docstring; ``False`` accepts every finite step); ``projection``: with the guard,
    once a step is rejected for the peak, project later steps along the limit (the module
    docstring's point 2; ``False`` leaves only the guard's halving).

    **Returns:** a :class:`TuneResult` (see the module docstring for the method). A step whose
    loss or gradient is not finite is skipped (reported in ``history``), never fed to the
    optimiser: the gains go back to the previous candidate and later steps are halved.
    """
    validation = heldout if validation is None else validation
    t1 = check_horizon(t1)
    _check(steps, batch, t1, learning_rate, heldout, validation, peak_limit)
    # the saved outputs of a training batch: error, effort, peak per save point and sample
    check_saved_size(t1, float(problem.options.save_every), 3 * max(batch, heldout, validation))
    names = check_names(gains, GAIN_NAMES)
    cfg = config or problem.sampling or MCConfig()
    seed = int(key)
    score = dict(t1=t1, key=seed, config=cfg, effort_weight=effort_weight,
                 peak_weight=peak_weight, loss=loss)
    paper_eval, refs = evaluate_gains(problem, problem.gains, samples=heldout, peak_limit=peak_limit,
                                      **score)
    if peak_limit is None:  # the problem's own peak, to the resolution of a sampled peak
        refs["peak"] *= 1.0 + PEAK_SLACK
    limit = refs["peak"]
    # the limit on the validation set: the user's U, or the problem's own peak on those samples
    val0, val_refs = evaluate_gains(problem, problem.gains, samples=validation,
                                    first=VALIDATION_OFFSET, peak_limit=peak_limit,
                                    refs={"effort": refs["effort"], "tracking": refs["tracking"],
                                          "peak": None}, **score)
    if peak_limit is None:
        val_refs["peak"] *= 1.0 + PEAK_SLACK
    # ... and each validation sample's own share of it: its peak under the problem's gains
    # times U / U0 (U0 the problem's largest held-out peak), the per-sample reference of the
    # training penalty (module docstring, point 2)
    u0 = max(v for v in paper_eval["peak_control_per_sample"] if v is not None)
    sample_limits = np.array([val_refs["peak"] if v is None else min(val_refs["peak"], v * limit / u0)
                              for v in val0["peak_control_per_sample"]])

    def within(ev):
        peaks = ev["peak_control_per_sample"]
        return bool(ev["finite"]) and all(v <= lim for v, lim in zip(peaks, sample_limits))

    def over_by(ev):
        return max((v / lim, i, v, lim) for i, (v, lim) in
                   enumerate(zip(ev["peak_control_per_sample"], sample_limits)) if v is not None)

    val0["within_peak_limit"] = within(val0)
    used = {"heldout": heldout, "validation": validation, "training": 0}

    sc = fixed_step(problem, sign="tanh", epsilon=epsilon)
    batch_loss = training_loss(sc, t1=t1, config=cfg, refs=refs, loss=loss, names=names,
                               effort_weight=effort_weight, peak_weight=peak_weight,
                               peak_unit=None if loss is not None else u0)
    opt = optimizer or default_optimizer(learning_rate)
    theta = jnp.log(jnp.array([float(getattr(problem.gains, k)) for k in names]))
    state = opt.init(theta)
    to_gains = lambda th: problem.gains.to_dict() | dict(zip(names, np.exp(np.asarray(th)).tolist()))
    # the start is the problem's own gains, exactly (exp(log(3.0)) is not 3.0)
    candidates = [{"step": -1, "gains": problem.gains.to_dict(), "validation": val0,
                   "heldout": paper_eval}]
    good0 = val0["heldout_loss"] is not None and val0["within_peak_limit"]
    best_val = val0["heldout_loss"] if good0 else math.inf
    history = []
    k = jax.random.PRNGKey(seed)
    bar = progress_bar(steps, "tuning", "step", progress)
    log_ratio = lambda ev: np.array([math.nan if v is None else math.log(v / lim) for v, lim
                                     in zip(ev["peak_control_per_sample"], sample_limits)])
    current = val0  # the validation scores of the gains theta stands at
    G = None  # the exact-sgn peak model: d log(peak_i) / d theta per validation sample
    previous, scale = (theta, state, current), 1.0
    for step in range(steps):
        dists, mus = sample_batch(sc, k, range(step * batch, (step + 1) * batch), t1, cfg)
        grad, (val, peak) = loss_and_gradient(batch_loss, theta, dists, mus)
        used["training"] += batch
        val, peak = float(val), float(peak)
        rec = {"step": step, "loss": val, "peak_control": peak, "gains": to_gains(theta)}
        if not (np.isfinite(val) and np.all(np.isfinite(np.asarray(grad)))):
            theta, state, current = previous  # back to the gains before the step that led here
            scale *= 0.5
            rec["skipped"] = (f"non-finite loss or gradient at gains {rec['gains']}: the candidate "
                              "diverged; step skipped, gains reverted to the previous candidate, "
                              f"step length now x{scale:g}")
            history.append(rec)
            bar.update(1)
            continue
        updates, new_state = opt.update(grad, state, theta)
        delta = scale * np.asarray(updates, dtype=float)
        if G is not None:  # along the limit: the part of the step that raises a peak removed
            delta, info = project_step(delta, log_ratio(current), G)
            if info["active"] != []:
                rec["projected"] = info
        proposal = theta + jnp.asarray(delta)
        new, ev = to_gains(proposal), None
        rec["skipped"], rec["rejected"] = None, None
        if all(np.isfinite(list(new.values()))) and all(v > 0 for v in new.values()):
            ev, _ = evaluate_gains(problem, Gains(**new), samples=validation,
                                   first=VALIDATION_OFFSET, refs=val_refs, **score)
            ev["within_peak_limit"] = within(ev)
            used["validation"] += validation
            rec["validation_loss"] = ev["heldout_loss"]
            rec["validation_peak"] = ev["peak_control"]
        good = ev is not None and ev["heldout_loss"] is not None and ev["within_peak_limit"]
        over = ev is not None and ev["heldout_loss"] is not None and not ev["within_peak_limit"]
        if guard and projection and over and G is None:
            # the first step the limit stops: measure the exact loop's peak gradient here
            G = peak_model(problem, theta, to_gains, log_ratio(current), samples=validation,
                           refs=val_refs, score=score, limits=sample_limits)
            used["validation"] += validation * len(names)
            rec["peak_model"] = (f"d log peak / d log gain measured by one-sided differences "
                                 f"(step {PEAK_PROBE_STEP:g}) on the validation samples: "
                                 f"{len(names)} evaluations")
        if G is not None and ev is not None:  # every scored step refines the model (free)
            G = secant_update(G, delta, log_ratio(ev) - log_ratio(current))
        if guard and not (good and ev["heldout_loss"] <= best_val):
            scale *= 0.5  # the exact loop disagrees with the smooth model's step: a shorter one
            if ev is None or ev["heldout_loss"] is None:
                why = "non-finite on the validation samples"
            elif not ev["within_peak_limit"]:
                _, i, v, lim = over_by(ev)
                why = f"validation sample {i}'s peak {v:.6g} over its limit {lim:.6g}"
            else:
                why = f"validation loss {ev['heldout_loss']:.6g} above the best so far {best_val:.6g}"
            rec["rejected"] = f"{why}; step rejected, gains kept, step length now x{scale:g}"
        else:
            previous = (theta, state, current)
            theta, state = proposal, new_state
            current = ev if ev is not None else current
            if guard:
                scale = min(1.0, 2.0 * scale)
            if ev is not None and ev["heldout_loss"] is not None:
                candidates.append({"step": step, "gains": new, "validation": ev})
            if good:
                best_val = min(best_val, ev["heldout_loss"])
        history.append(rec)
        bar.update(1)
        bar.set_postfix(loss=f"{val:.4g}", validation=f"{best_val:.4g}")
    bar.close()

    # feasible candidates (finite, within the limit on validation), best validation loss first
    ranked = sorted((c for c in candidates if c["validation"]["within_peak_limit"]
                     and c["validation"]["heldout_loss"] is not None),
                    key=lambda c: c["validation"]["heldout_loss"])
    tuned, tuned_eval, chosen, rejected = None, None, None, []
    for c in ranked:
        ev = c.get("heldout")
        if ev is None:
            ev, _ = evaluate_gains(problem, Gains(**c["gains"]), samples=heldout, refs=refs, **score)
            used["heldout"] += heldout
        if ev["within_peak_limit"]:
            tuned, tuned_eval, chosen = Gains(**c["gains"]), ev, c
            break
        rejected.append({"step": c["step"], "heldout_peak": ev["peak_control"]})
    evaluation = {"paper": paper_eval}
    if theory_gains is not None:
        evaluation["theory"] = evaluate_gains(problem, theory_gains, samples=heldout, refs=refs,
                                              **score)[0]
        used["heldout"] += heldout
    evaluation["tuned"] = tuned_eval if tuned is not None else {
        "heldout_loss": None, "time_to_1e-3": None, "peak_control": None,
        "note": f"no candidate kept the peak control within {limit:.6g} on the validation and "
                f"held-out samples (rejected on held-out: {rejected}); raise the peak limit or "
                "lower the learning rate"}
    used["total"] = used["training"] + used["validation"] + used["heldout"]
    settings = {"steps": steps, "batch": batch, "seed": seed, "t1": t1, "epsilon": epsilon,
                "learning_rate": learning_rate, "clip": clip, "effort_weight": effort_weight,
                "peak_weight": peak_weight, "heldout_samples": heldout,
                "validation_samples": validation, "tuned_gains": list(names),
                "heldout_sample_indices": [HELDOUT_OFFSET, HELDOUT_OFFSET + heldout],
                "validation_sample_indices": [VALIDATION_OFFSET, VALIDATION_OFFSET + validation],
                "peak_limit_default": peak_limit is None,
                "validation_peak_limit": val_refs["peak"],
                "validation_peak_limits_per_sample": sample_limits.tolist(),
                "effort_unit": refs["effort"],
                "adjoint": "ForwardMode + jax.jacfwd", "training_sign": f"tanh(e/{epsilon})",
                "evaluation_sign": "exact",
                "guard": guard, "projection": guard and projection,
                "peak_margin": PEAK_MARGIN,
                "peak_model": None if G is None else {"names": list(names),
                                                       "d_log_peak_d_log_gain": G.tolist()},
                "selection": "lowest validation loss among candidates within the peak limit on "
                             "the validation samples, confirmed on the held-out samples",
                "selected_step": None if chosen is None else chosen["step"],
                "candidates": [{"step": c["step"], "gains": c["gains"],
                                "validation_loss": c["validation"]["heldout_loss"],
                                "validation_peak": c["validation"]["peak_control"],
                                "within_peak_limit": c["validation"]["within_peak_limit"]}
                               for c in candidates],
                "rejected_on_heldout": rejected}
    return TuneResult(gains=tuned, history=history, evaluation=evaluation, settings=settings,
                      peak_limit=limit, rollouts_used=used)
