"""Which knob sets the pace: d(held-out loss) / d(log p) for every continuous parameter.

For the five gains and the loop's other continuous parameters (``cost_scale``, ``epsilon``,
``adaptation_gain``, through :class:`jaxne.dynamics.FactoredGains` so one program serves
them all), per part of the loss (tracking, effort, peak) and for the peak control itself
(``d log peak / d log p``, the elasticity: the peak part of the loss is a hinge and is flat
wherever the peak is within its limit):

- **forward mode** (``jax.jacfwd`` through ``diffrax.ForwardMode``) through the smooth-sign
  rollout ``tanh(e/epsilon)``, the derivative tuning follows;
- **central differences of the exact-sgn loss** beside it (step ``h`` in ``log p``), what
  the evaluation scores: where the two disagree, the smooth sign is a poor model of the
  exact loop for that parameter.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..batch._chunks import as_key
from ..batch._draws import config_of, sample_batch
from ..dynamics import GAIN_NAMES, LOOP_FACTOR_NAMES
from ..errors import fail
from ._loss import (
    PART_NAMES,
    BatchLoss,
    DefaultLoss,
    check_names,
    evaluate_gains,
    fixed_step,
    loss_and_gradient,
    training_loss,
    with_parameters,
)
from ._options import Scoring, _positive, scoring_from

__all__ = ["PARAMETER_NAMES", "COLUMNS", "sensitivity"]

#: Every parameter :func:`sensitivity` can differentiate by.
PARAMETER_NAMES = GAIN_NAMES + LOOP_FACTOR_NAMES
#: The quantities differentiated, per parameter: the loss, its parts, ``log peak``.
COLUMNS = ("loss",) + PART_NAMES + ("log_peak",)


def _row(ev, refs) -> np.ndarray:
    """``COLUMNS`` of an evaluation (means over its samples)."""
    parts = ev["loss_parts"] or {k: np.nan for k in PART_NAMES}
    peaks = [np.nan if v is None else v for v in ev["peak_control_per_sample"]]
    loss = np.nan if ev["heldout_loss"] is None else ev["heldout_loss"]
    return np.array([loss] + [parts[k] for k in PART_NAMES] + [float(np.mean(np.log(peaks)))])


def sensitivity(problem, *, params=PARAMETER_NAMES, refs: dict | None = None, epsilon: float = 0.05,
                step: float = 0.05, central: str | None = "exact", **scoring) -> dict:
    """``d q / d log p`` at the problem's own gains for each parameter ``p`` in ``params`` and
    each quantity ``q`` in :data:`COLUMNS`, over held-out samples.

    **Arguments:** ``scoring``, the keywords of :func:`jaxne.tune.evaluate_gains` (``t1``, here
    default 10 s; ``samples``, ``key``, ``first``: the held-out samples; ``config``; the loss
    weights; ``peak_limit``); ``params`` (names, or ``"alpha,sigma"``); ``refs`` (the loss
    references; default from the problem's gains on these samples, with ``peak_limit``);
    ``epsilon`` of the smooth sign; ``step`` ``h`` of the central differences in ``log p``;
    ``central``: ``"exact"`` (default), ``"tanh"`` (the smooth loss itself: a check of the
    forward-mode derivative) or ``None`` (skip).

    **Returns:** ``{"parameters", "values", "columns", "forward_smooth": {p: {q: d}},
    "central_<central>": {p: {q: d}}, "at": {q: value}, "refs", "settings"}``.
    """
    if "sign" in scoring:
        fail("sign", "is not a keyword of sensitivity (the forward derivative is of the smooth "
             "sign, the central differences of the sign central names)",
             "pass central='exact' or central='tanh'")
    if central not in ("exact", "tanh", None):
        fail("central", f"must be 'exact', 'tanh' or None, got {central!r}", "pass central='exact'")
    for name, v in (("step", step), ("epsilon", epsilon)):
        if not _positive(v):
            fail(name, f"must be a finite positive number, got {v!r}", f"pass {name}=0.05")
    sc = scoring_from(scoring, t1=10.0)
    t1, samples, key, first = sc.t1, sc.samples, sc.key, sc.first
    effort_weight, peak_weight = sc.effort_weight, sc.peak_weight
    names = check_names(params, PARAMETER_NAMES, field="params")
    cfg = config_of(problem, sc.config)
    k, seed, _ = as_key(key)
    if refs is None:
        _, refs = evaluate_gains(problem, problem.gains, t1=t1, samples=samples, key=k, config=cfg,
                                 peak_limit=sc.peak_limit, first=first)
    smooth = problem.replace(sign="tanh", epsilon=epsilon) if problem.loop.sign == "exact" else problem
    lf = DefaultLoss.from_refs(t1, refs, effort_weight, peak_weight, output="parts_and_peak")
    bl: BatchLoss = training_loss(smooth, Scoring(t1, config=cfg), refs=refs, loss=lf, names=names)
    theta = jnp.array([np.log(float(getattr(problem.gains, p))) if p in GAIN_NAMES else 0.0
                       for p in names])
    dists, mus = sample_batch(fixed_step(smooth), k, range(first, first + samples), t1, cfg)
    jac, (at, _) = loss_and_gradient(bl, theta, dists, mus)  # (columns, params)
    jac, at = np.asarray(jac), np.asarray(at)
    result = {"parameters": list(names),
              "values": {p: float(np.exp(theta[i])) * (1.0 if p in GAIN_NAMES else
                                                       float(getattr(problem.loop, p)))
                         for i, p in enumerate(names)},
              "columns": list(COLUMNS),
              "forward_smooth": {p: dict(zip(COLUMNS, jac[:, i].tolist())) for i, p in enumerate(names)},
              "at": dict(zip(COLUMNS, at.tolist())), "refs": dict(refs),
              "settings": {"t1": t1, "samples": samples, "sample_indices": [first, first + samples],
                           "seed": seed, "epsilon": epsilon, "step": step,
                           "central": central,
                           "effort_weight": effort_weight, "peak_weight": peak_weight,
                           "derivative": "d quantity / d log parameter"}}
    if central:
        target = smooth if central == "tanh" else problem
        sign = "tanh" if central == "tanh" else "exact"
        rows = {}
        for i, p in enumerate(names):
            ends = []
            for s in (+1.0, -1.0):
                g = with_parameters(problem.gains, names, theta.at[i].add(s * step))
                ev, _ = evaluate_gains(target, g, t1=t1, samples=samples, key=k, config=cfg,
                                       refs=refs, effort_weight=effort_weight,
                                       peak_weight=peak_weight, first=first, sign=sign)
                ends.append(_row(ev, refs))
            rows[p] = dict(zip(COLUMNS, ((ends[0] - ends[1]) / (2 * step)).tolist()))
        result[f"central_{central}"] = rows
    return result
