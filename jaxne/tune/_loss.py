"""The tuning loss, its references, and the held-out scoring of any gain set.

Per sample, on the save grid ``ts`` of ``[0, t1]`` (three parts, each unitless):

``L = (1/t1) int (t/t1) ||x - x*||^2 / ||x(0) - x*||^2 dt``   (tracking)
``  + w_e T_ref E(t1) / E_ref``                                (effort)
``  + w_p relu(peak / U - 1)^2``                               (peak)

with ``E = int sum_a ||u_a||^2 dt`` the integrated control effort and ``peak`` the largest
``||u_a||`` on the save grid. The references are fair to the problem's own gains:

- ``E_ref`` and ``T_ref`` are the problem's gains' **mean** effort and mean tracking part over
  the held-out samples, units: the effort part is linear, so a common unit ranks gain sets as
  per-sample effort would up to a constant weight, and penalises none. ``T_ref`` makes the
  effort part a fraction ``w_e`` of the problem's own tracking loss (1 % by default) on every
  problem: for arms holding against gravity most effort is irreducible, and an effort part of
  fixed size would swamp a tracking part of 0.004 (sparse-arms) while it is noise next to
  0.27 (usv-monotone).
- ``U`` is the **peak limit**: given by the user, or by default the problem's gains' largest
  peak over the held-out samples, so that those gains pay no peak penalty on any held-out
  sample (a test checks it). The peak part is a hinge: a reference taken from one sample and
  applied to the others (the first release did this) charges the problem's own gains on every
  sample that peaks higher (1.8 of a held-out loss of 2.09 on usv-monotone).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, cast

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._memo import shared
from .._options import as_gains
from ..batch._chunks import as_key
from ..batch._draws import config_of, sample_batch
from ..batch._rollout import Batch, batch_rollout
from ..dynamics import GAIN_NAMES, LOOP_FACTOR_NAMES, FactoredGains, Gains
from ..equilibrium._oracle import solve_ne
from ..errors import fail
from ..metrics import time_to
from ._options import HELDOUT_OFFSET, VALIDATION_OFFSET, Scoring, scoring_from

__all__ = ["PART_NAMES", "HELDOUT_OFFSET", "VALIDATION_OFFSET", "loss_parts", "default_loss",
           "DefaultLoss", "LOSS_OUTPUTS", "BatchLoss", "loss_and_gradient", "training_loss", "evaluate_gains",
           "with_parameters", "fixed_step", "reference_ne", "evaluate_many"]

#: The three parts of the default loss, in the order :func:`loss_parts` returns them.
PART_NAMES = ("tracking", "effort", "peak")


def reference_ne(game):
    """The oracle's NE of ``game`` (:func:`jaxne.solve_ne`), computed once per game (tuning
    scores many gain sets on one game) through the package's one cache, :func:`jaxne._memo.shared`."""
    return shared(game, "reference NE", lambda: solve_ne(game).x)


def loss_parts(out, ts, t1, refs, effort_weight, peak_weight):
    """``[tracking, effort, peak]`` of one sample (see the module docstring), weights applied."""
    w = ts / t1
    track = jnp.trapezoid(w * out["error"] ** 2, ts) / t1
    eff = effort_weight * refs.get("tracking", 1.0) * out["effort"][-1] / refs["effort"]
    peak = peak_weight * jax.nn.relu(out["peak_u"] / refs["peak"] - 1.0) ** 2
    return jnp.stack([track, eff, peak])


def default_loss(out, ts, t1, refs, effort_weight, peak_weight):
    """The default per-sample loss: the sum of :func:`loss_parts`."""
    return jnp.sum(loss_parts(out, ts, t1, refs, effort_weight, peak_weight))


#: What :class:`DefaultLoss` returns per sample: ``"loss"`` the sum of the parts (a scalar),
#: ``"parts"`` :func:`loss_parts`, ``"parts_and_peak"`` ``[loss, tracking, effort, peak part,
#: log peak control]`` (what :func:`jaxne.tune.sensitivity` differentiates).
LOSS_OUTPUTS = ("loss", "parts", "parts_and_peak")


class DefaultLoss(eqx.Module):
    """:func:`default_loss` with references and weights as arrays: a new ``refs`` or weight
    reuses the compiled program. ``output`` (one of :data:`LOSS_OUTPUTS`) chooses what it
    returns: the loss (default), its parts, or the loss, its parts and ``log peak``."""

    t1: float
    effort_ref: jax.Array
    peak_ref: jax.Array
    effort_weight: jax.Array
    peak_weight: jax.Array
    tracking_ref: jax.Array | float = 1.0
    output: str = eqx.field(static=True, default="loss")

    def __check_init__(self):
        if self.output not in LOSS_OUTPUTS:
            fail("DefaultLoss.output", f"unknown output {self.output!r}", f"use one of {list(LOSS_OUTPUTS)}")

    def __call__(self, out, ts):
        refs = {"effort": self.effort_ref, "peak": self.peak_ref, "tracking": self.tracking_ref}
        p = loss_parts(out, ts, self.t1, refs, self.effort_weight, self.peak_weight)
        if self.output == "parts":
            return p
        if self.output == "parts_and_peak":
            return jnp.concatenate([jnp.sum(p)[None], p, jnp.log(out["peak_u"])[None]])
        return jnp.sum(p)

    @classmethod
    def from_refs(cls, t1, refs: dict, effort_weight, peak_weight, output: str = "loss") -> DefaultLoss:
        """The loss over ``t1`` with ``refs`` (``{"effort", "peak", "tracking"}``; ``tracking``
        default 1) and the two weights, each as a float64 array."""
        arrays = (jnp.asarray(float(v)) for v in (refs["effort"], refs["peak"], effort_weight,
                                                    peak_weight, refs.get("tracking", 1.0)))
        return cls(float(t1), *arrays, output=output)


def with_parameters(base: Gains, names: tuple, log_values) -> Gains:
    """``base`` with the parameters ``names`` set to ``exp(log_values)``: gains by name, and
    loop factors (``cost_scale``, ``epsilon``, ``adaptation_gain``) as a
    :class:`jaxne.dynamics.FactoredGains` when any is named."""
    vals = {k: getattr(base, k) for k in GAIN_NAMES}
    factors = {}
    for i, k in enumerate(names):
        (vals if k in GAIN_NAMES else factors)[k] = jnp.exp(log_values[i])
    g = Gains(**vals)
    if factors or isinstance(base, FactoredGains):
        old = base.factors if isinstance(base, FactoredGains) else {}
        g = FactoredGains(g, **(old | factors))
    return g


def check_names(names, allowed=GAIN_NAMES + LOOP_FACTOR_NAMES, field="gains") -> tuple:
    """``names`` as a tuple of known parameter names (an error names the unknown ones)."""
    if isinstance(names, str):
        names = tuple(s.strip() for s in names.split(",") if s.strip())
    names = tuple(names)
    bad = [k for k in names if k not in allowed]
    if bad or not names or len(set(names)) != len(names):
        fail(field, f"unknown, repeated or no parameter names {list(names)} (unknown: {bad})",
             f"choose among {list(allowed)}, e.g. alpha,beta,sigma")
    return names


class BatchLoss(eqx.Module):
    """``batch_loss(theta, dists, mus) -> (mean loss, (mean loss, peak))``: the mean per-sample
    loss of a minibatch of sampled rollouts at the parameters ``names = exp(theta)`` (the rest
    from ``base``), in forward mode (``diffrax.ForwardMode``), and the batch's largest peak
    control. A module, not a closure: two tuning runs of the same problem and horizon share
    one compiled program (:func:`loss_and_gradient`). A loss returning a vector (the parts)
    gives a vector mean.

    ``peak_unit`` ``U0`` (tuning sets it to the base gains' largest held-out peak): each
    sample's peak is measured against the base gains' peak on that same sample, rescaled to
    ``U0``, so that the hinge ``relu(peak / U - 1)`` reads ``relu(peak_i / base_i * U0 / U -
    1)``: training samples peak up to 2x apart on usv-monotone, and a common ``U`` would charge
    the base gains on every sample that peaks above the held-out ones. It costs one more
    forward rollout of the minibatch per step."""

    batch: Batch
    loss: Callable[[dict, jax.Array], jax.Array]
    base: Gains
    names: tuple = eqx.field(static=True)
    peak_unit: jax.Array | None = None

    def __call__(self, theta, dists, mus):
        g = with_parameters(self.base, self.names, theta)
        out = batch_rollout(self.batch, g, dists, mus, adjoint=diffrax.ForwardMode())
        if self.peak_unit is not None:
            # each sample's peak against the base gains' peak on the same sample (no tangent)
            ref = batch_rollout(self.batch, self.base, dists, mus)["peak_u"]
            out = dict(out, peak_u=out["peak_u"] * self.peak_unit / jax.lax.stop_gradient(ref))
        val = jnp.mean(jax.vmap(lambda o: self.loss(o, self.batch.ts))(out), axis=0)
        return val, (val, jnp.max(out["peak_u"]))


@eqx.filter_jit
def loss_and_gradient(batch_loss: BatchLoss, theta, dists, mus):
    """``(d loss / d theta, (loss, peak))`` of a :class:`BatchLoss` at ``theta`` by
    ``jax.jacfwd``: one compiled program per problem structure, horizon and batch size."""
    return jax.jacfwd(batch_loss, has_aux=True)(theta, dists, mus)


def fixed_step(problem, **loop_changes):
    """The problem on fixed Heun steps at its own ``dt`` (both training and evaluation)."""
    opts = dataclasses.replace(problem.options, solver="heun")
    return problem.replace(options=opts, **loop_changes)


def training_loss(problem, scoring: Scoring | None = None, *, refs: dict, loss=None,
                  names: tuple = GAIN_NAMES, peak_unit: float | None = None, **fields) -> BatchLoss:
    """The :class:`BatchLoss` of ``problem`` on its own sign, fixed Heun steps at its ``dt``,
    over ``[0, scoring.t1]`` with draws within ``scoring.config``, over the parameters
    ``names`` (default the five gains; loop factors allowed). ``fields``: the scoring's as
    keywords instead (``t1=0.2, config=..., effort_weight=...``).

    ``loss(out, ts)`` is the per-sample loss (default :class:`DefaultLoss` with ``refs`` and the
    scoring's weights; ``DefaultLoss.from_refs(..., output="parts")`` returns the three parts).
    Differentiate with :func:`loss_and_gradient`.
    """
    scoring = scoring_from(fields) if scoring is None else scoring
    problem, t1 = fixed_step(problem), scoring.t1
    x_star = reference_ne(problem.game)
    lf = loss or DefaultLoss.from_refs(t1, refs, scoring.effort_weight, scoring.peak_weight)
    return BatchLoss(Batch.of(problem, t1, scoring.config, x_star), lf, problem.gains, check_names(names),
                     None if peak_unit is None else jnp.asarray(float(peak_unit)))


def _sampled(problem, s: Scoring):
    """``(problem on fixed steps with the scoring's sign, its Batch, dists, mus)``: what
    scoring on the samples ``s.first, ..., s.first + s.samples - 1`` rolls out."""
    sc = fixed_step(problem, sign=s.sign)
    cfg = config_of(problem, s.config)
    x_star = reference_ne(sc.game)
    batch = Batch.of(sc, s.t1, cfg, x_star)
    k = as_key(s.key)[0]
    dists, mus = sample_batch(sc, k, range(s.first, s.first + s.samples), s.t1, cfg)
    return sc, batch, dists, mus


def _finite_mask(out) -> np.ndarray:
    return np.asarray(out["finite"], dtype=bool) & np.all(np.isfinite(out["error"]), axis=1)


def _own_refs(out, ts, t1, gains, samples, refs, peak_limit) -> dict:
    """The references made from ``gains``' own rollouts ``out`` (entries of ``refs`` kept)."""
    ok = _finite_mask(out)
    given = dict(refs or {})
    if not ok.any():
        fail("gains", f"the reference gains {gains.to_dict()} turn non-finite on every one of "
             f"the {samples} evaluation samples, so the loss has no reference",
             "start from gains whose rollouts stay finite (try jaxne run with them first)")
    track = [float(loss_parts(jax.tree.map(lambda a, i=i: a[i], out), ts, t1,
                              {"effort": 1.0, "peak": 1.0, "tracking": 0.0}, 0.0, 0.0)[0])
             for i in range(samples) if ok[i]]
    new = {"effort": float(np.mean(out["effort"][ok, -1])), "tracking": float(np.mean(track)),
           "peak": float(peak_limit) if peak_limit is not None else float(np.max(out["peak_u"][ok]))}
    return new | {k: v for k, v in given.items() if v is not None}


def _summary(out, ts, s: Scoring, refs, gains, loss) -> dict:
    """The evaluation dict of :func:`evaluate_gains` from one gain set's rollouts ``out`` at
    the save times ``ts``."""
    t1, samples, first = s.t1, s.samples, s.first
    effort_weight, peak_weight = s.effort_weight, s.peak_weight
    ok = _finite_mask(out)
    one = lambda i: jax.tree.map(lambda a: a[i], out)
    if loss is None:
        parts = np.array([np.asarray(loss_parts(one(i), ts, t1, refs, effort_weight, peak_weight))
                          for i in range(samples)])
        losses = parts.sum(axis=1)
    else:
        losses = np.array([float(loss(one(i), ts)) for i in range(samples)])
        parts = None
    t3 = [None if not (ok[i] and np.isfinite(v)) else float(v)
          for i, v in enumerate(time_to(np.asarray(ts), out["error"], 1e-3))]
    finite = bool(np.all(ok))
    reached = [v for v in t3 if v is not None]
    peaks = [float(v) if ok[i] else None for i, v in enumerate(out["peak_u"])]
    return {"heldout_loss": float(np.mean(losses)) if finite else None,
            "loss_parts": (dict(zip(PART_NAMES, parts.mean(axis=0).tolist()))
                           if finite and parts is not None else None),
            "loss_per_sample": [float(v) if ok[i] else None for i, v in enumerate(losses)],
            "time_to_1e-3": float(np.median(reached)) if len(reached) == samples else None,
            "time_to_1e-3_per_sample": t3,
            "peak_control": float(np.max(out["peak_u"][ok])) if finite else None,
            "peak_control_per_sample": peaks,
            "within_peak_limit": bool(finite and np.max(out["peak_u"]) <= refs["peak"]),
            "final_relative_error": float(np.median(out["error"][:, -1])) if finite else None,
            "finite": finite, "non_finite_samples": int((~ok).sum()),
            "samples": [first, first + samples], "gains": gains.to_dict()}


def evaluate_gains(problem, gains: Gains | dict, *, refs: dict | None = None, loss=None,
                   **scoring) -> tuple[dict, dict]:
    """Score ``gains`` (a :class:`jaxne.Gains`, or a dict of some gains replacing the
    problem's) on held-out samples with the **exact** sgn on fixed Heun steps: mean loss and
    its parts, median time to 1e-3, peak control, per-sample values.

    ``scoring`` (keywords, checked together): ``t1`` the horizon in seconds (required);
    ``samples`` (default 4) with indices ``first, first + 1, ...`` (default the held-out ones)
    drawn from ``key`` (an int seed or a PRNG key, default 0) within ``config`` (an
    :class:`jaxne.batch.MCConfig`, default the problem's own ``sampling``); ``sign``
    (``"exact"``, or ``"tanh"``); the loss weights ``effort_weight`` (1e-2) and
    ``peak_weight`` (100); ``peak_limit`` (default: the gains' own largest peak). ``loss``
    (``loss(out, ts)`` per sample) replaces the default loss.

    ``refs`` (``{"effort": E_ref, "tracking": T_ref, "peak": U}``): when ``None`` (or an entry
    is ``None``) they are made from these gains on these samples (mean effort, mean tracking
    part; ``peak_limit`` or the largest peak), which is how the problem's own gains set the
    references; pass the returned ``refs`` to score other gains on the same footing.
    **Returns:** ``(evaluation, refs)``.
    """
    s = scoring_from(scoring)
    gains = as_gains(gains, problem.gains)
    _, batch, dists, mus = _sampled(problem, s)
    out = batch_rollout(batch, gains, dists, mus)
    out = jax.tree.map(np.asarray, out)
    if refs is None or refs.get("effort") is None or refs.get("peak") is None:
        refs = _own_refs(out, batch.ts, s.t1, gains, s.samples, refs, s.peak_limit)
    return _summary(out, batch.ts, s, refs, gains, loss), refs


def evaluate_many(problem, gains: list, *, refs: dict, loss=None, per_call: int = 8,
                  **scoring) -> list[dict]:
    """:func:`evaluate_gains` of every gain set in ``gains`` (a list of :class:`jaxne.Gains`)
    on the same samples (``scoring``: the keywords of :func:`evaluate_gains`) and references,
    batched: ``per_call`` gain sets times ``samples`` samples are one ``vmap``-ed rollout (the
    gains swept along the batch axis, as ``jaxne montecarlo --sweep`` does), the last call
    padded with the first gain set so that every call runs one compiled program. ``refs`` must
    be complete (``effort``, ``tracking``, ``peak``): make them with :func:`evaluate_gains`
    first. **Returns:** one evaluation per gain set, in order, each as :func:`evaluate_gains`
    would return it (to rounding: a vmapped rollout may round differently)."""
    if refs is None or any(refs.get(k) is None for k in ("effort", "peak")):
        fail("refs", f"evaluate_many needs complete references, got {refs!r}",
             "make them with evaluate_gains(problem, problem.gains, ...) and pass its refs")
    if not isinstance(per_call, int) or isinstance(per_call, bool) or per_call < 1:
        fail("per_call", f"must be a positive integer, got {per_call!r}", "pass per_call=8")
    s = scoring_from(scoring)
    gains = list(gains)
    if not gains:
        return []
    sc, batch, dists, mus = _sampled(problem, s)
    tile = lambda tree: jax.tree.map(lambda a: jnp.concatenate([a] * per_call), tree)
    dists_k, mus_k = tile(dists), tile(mus)
    evs = []
    for lo in range(0, len(gains), per_call):
        chunk = gains[lo:lo + per_call]
        chunk = chunk + [gains[0]] * (per_call - len(chunk))
        # one entry per rollout of the call (Gains takes arrays to vmap over; its __init__'s
        # float defaults make pyright read its parameters as float)
        stacked = Gains(**{k: cast(Any, np.repeat([float(getattr(g, k)) for g in chunk], s.samples))
                           for k in GAIN_NAMES})
        out = batch_rollout(batch, sc.gains, dists_k, mus_k, settings=(stacked, None))
        out = jax.tree.map(np.asarray, out)
        for j, g in enumerate(gains[lo:lo + per_call]):
            part = jax.tree.map(lambda a, j=j: a[j * s.samples:(j + 1) * s.samples], out)
            evs.append(_summary(part, batch.ts, s, refs, g, loss))
    return evs
