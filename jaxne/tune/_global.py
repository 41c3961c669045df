"""The coarse global phase of :func:`jaxne.tune.tune`: a log-spaced design, then a batched
pattern search, over the exact-sgn validation loss, before the gradient phase (the module
docstring of :mod:`jaxne.tune._train`, point 0, says why and what was measured).

Every candidate is scored as the gradient phase's proposals are: on the validation samples,
with the exact sgn, within each sample's share of the peak limit; ``PER_CALL`` candidates times
the validation samples are one batched rollout (:func:`jaxne.tune._loss.evaluate_many`). The
search moves only to a candidate that is finite, within every validation sample's limit and at
least :data:`MIN_IMPROVEMENT` below the best validation loss so far (from a start over the
limit, also to one whose worst excess over its limit is that much smaller: restoration first):
it ends where the gradient phase starts, or at the start itself.

1. *Design* (generation 0): each tuned gain alone at :data:`DESIGN_FACTORS` times its value,
   and all of them at 3x together (``3 d + 1`` candidates for ``d`` tuned gains). When none
   improves, the phase ends here: that is its whole cost where the start is near the front.
2. *Pattern search* (generations 1, 2, ...; Hooke and Jeeves' method, polled in parallel):
   around the best point ``m``, the *pattern move* first (in generation 1 the start plus every
   design move that improved on its own, the combination a one-gain-at-a-time design cannot
   see; later ``m + (m - m_before)``, the last move repeated), then each log-gain alone up and
   down by the poll step ``s`` (the gains whose design moves did best first), the batch filled
   with mirrored random directions of length ``s``. A generation that moves keeps ``s``, one
   that does not halves it; ``s`` starts at :data:`POLL_STEP` and the phase ends below
   :data:`MIN_POLL_STEP` (the gradient phase's own step) or when the budget is spent. The
   gains are the coordinates that matter (each is one knob of one equation block), which is
   why polling them one by one beats random directions here: on the synthetic far-minimum
   test a mirrored Gaussian (1 + 8) strategy after the same design, with the same 40
   candidates, ended at 0.24-0.39 (median 0.34, ten seeds) where this search ends at 0.217 for
   every seed (the basin's floor: 0.208; ``tests/test_tune_global.py``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..dynamics import Gains
from ._loss import VALIDATION_OFFSET, evaluate_many

__all__ = ["DESIGN_FACTORS", "PER_CALL", "MIN_IMPROVEMENT", "POLL_STEP", "MIN_POLL_STEP",
           "GlobalPhase", "global_phase", "design", "poll"]

#: Each tuned gain alone at these multiples of its starting value (generation 0).
DESIGN_FACTORS = (3.0, 1.0 / 3.0, 10.0)
#: Candidates per batched rollout (each times the validation samples).
PER_CALL = 8
#: A move needs a validation loss this much (relative) below the best so far: the exact-sgn
#: loss of a chattering loop moves by a fraction of a percent between neighbouring gains
#: (usv-monotone's best 3^4 grid point is 0.07 % below the paper's), and chasing that is the
#: gradient phase's work, not a coarse search's.
MIN_IMPROVEMENT = 0.02
#: The pattern search's first poll step in log-gain space (half the design's log 3).
POLL_STEP = 0.5 * math.log(3.0)
#: ... and the step below which the phase ends (the gradient phase's learning rate).
MIN_POLL_STEP = 0.1


@dataclasses.dataclass
class GlobalPhase:
    """What the phase found: ``theta`` (log-gains) and ``ev`` (its validation evaluation) of
    the best point, ``None`` when nothing beat the start, and whether it is ``feasible``
    (within every validation sample's limit); ``moves`` (the accepted points, in
    order: the best is the last); ``records`` (every candidate: generation, proposed gains,
    accepted, reason); ``scored`` (candidates scored) and ``rollouts`` (sample-rollouts, the
    padding of the last batch included)."""

    theta: np.ndarray | None = None
    ev: dict | None = None
    feasible: bool = False
    moves: list = dataclasses.field(default_factory=list)
    records: list = dataclasses.field(default_factory=list)
    scored: int = 0
    rollouts: int = 0


def design(theta0, factors=DESIGN_FACTORS) -> list[np.ndarray]:
    """Generation 0: each coordinate of ``theta0`` alone moved by ``log f`` for ``f`` in
    ``factors`` (ordered by factor, then coordinate), then every coordinate by ``log 3``."""
    theta0 = np.asarray(theta0, dtype=float)
    out = [theta0 + math.log(f) * e for f in factors for e in np.eye(len(theta0))]
    return out + [theta0 + math.log(3.0)] if len(theta0) > 1 else out


def poll(m, step: float, order, rng: np.random.Generator, *, first=None,
         multiple: int = PER_CALL) -> list[np.ndarray]:
    """One generation of the pattern search around ``m``: ``first`` (the pattern move, when
    given), then ``m +- step e_i`` for the coordinates ``i`` in ``order``, then mirrored
    random directions of length ``step`` up to a multiple of ``multiple`` candidates."""
    m = np.asarray(m, dtype=float)
    out = [] if first is None else [np.asarray(first, dtype=float)]
    for i in order:
        e = np.eye(len(m))[i]
        out += [c for c in (m + step * e, m - step * e)  # not the pattern move twice
                if first is None or not np.allclose(c, first, rtol=0, atol=1e-12)]
    size = -(-len(out) // multiple) * multiple
    while len(out) < size:
        z = rng.standard_normal(len(m))
        z *= step / max(float(np.linalg.norm(z)), 1e-300)
        out += [m + z, m - z]
    return out[:size]


def global_phase(run, budget: int, *, seed: int = 0) -> GlobalPhase:
    """The coarse global phase on the tuning run ``run`` (a :class:`jaxne.tune._train._Tuning`)
    from the problem's own gains: at most ``budget`` candidates, in batches of
    :data:`PER_CALL`. ``seed`` seeds the random directions that fill a batch.

    Candidates are compared by :func:`_key`: within every validation sample's limit first (by
    loss), then over it (by how far), then non-finite. From a start over the limit (the
    problem's gains may break a user's limit on some validation sample) a move that brings
    the worst peak closer to its limit counts (restoration) until one candidate is within."""
    res = GlobalPhase()
    theta0 = np.log([float(getattr(run.problem.gains, k)) for k in run.names])
    best = _key(run, run.start)
    m, gen, step = theta0, 0, POLL_STEP
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 31])
    cands, order = design(theta0), list(range(len(theta0)))
    while cands and res.scored < budget:
        cands = cands[:budget - res.scored]
        evs = _score(run, cands, res)
        keys = [_key(run, e) for e in evs]
        i = min(range(len(cands)), key=lambda j: keys[j])
        moved = _better(keys[i], best)
        for j, (c, e) in enumerate(zip(cands, evs)):
            res.records.append(_record(run, gen, c, m, e, keys[j], best, accepted=moved and j == i,
                                       best_of_generation=j == i))
        if gen == 0:
            if not moved:
                break  # nothing within reach of the design: the gradient phase starts here
            first, order = _from_design(theta0, cands, keys, best)
        else:
            first = cands[i] + (cands[i] - m) if moved else None
            step = step if moved else 0.5 * step
        if moved:
            m, best = cands[i], keys[i]
            res.theta, res.ev, res.feasible = m, evs[i], keys[i][0] == 0
            res.moves.append({"generation": gen, "theta": m, "ev": evs[i], "feasible": res.feasible})
        if step < MIN_POLL_STEP:
            break
        gen += 1
        cands = poll(m, step, order, rng, first=first)
    return res


def _key(run, ev) -> tuple:
    """``(0, loss)`` within every validation sample's limit, ``(1, worst peak / its limit)``
    finite but over it, ``(2, 0)`` non-finite: smaller is better."""
    if ev is not None and ev.get("heldout_loss") is not None:
        return (0, ev["heldout_loss"]) if ev["within_peak_limit"] else (1, run.over_by(ev)[0])
    return (2, 0.0)


def _better(k: tuple, best: tuple) -> bool:
    """``k`` is a move from ``best``: a better class, or in the same class a loss (or, over
    the limit, an excess over it) at least :data:`MIN_IMPROVEMENT` lower."""
    if k[0] != best[0]:
        return k[0] < best[0]
    if k[0] == 0:
        return k[1] < (1.0 - MIN_IMPROVEMENT) * best[1]
    return k[0] == 1 and k[1] - 1.0 < (1.0 - MIN_IMPROVEMENT) * (best[1] - 1.0)


def _from_design(theta0, cands, keys, best):
    """The pattern move of generation 1 (the start plus, for each gain, its best design move
    when that was a move on its own; only when more than one gain has one) and the order of
    the coordinates, the gain with the best design move first."""
    d = len(theta0)
    alone = [(c - theta0, k) for c, k in zip(cands, keys) if np.count_nonzero(c - theta0) == 1]
    per = [min(((k, dc[i]) for dc, k in alone if dc[i] != 0), default=((3, 0.0), 0.0))
           for i in range(d)]
    order = sorted(range(d), key=lambda i: per[i][0])
    good = [i for i in range(d) if _better(per[i][0], best)]
    pattern = theta0 + np.array([per[i][1] if i in good else 0.0 for i in range(d)])
    return (pattern if len(good) > 1 else None), order


def _score(run, thetas, res: GlobalPhase) -> list[dict]:
    """Each candidate's validation evaluation (exact sgn), in batches of :data:`PER_CALL`."""
    gains = [Gains(**run.to_gains(t)) for t in thetas]
    ok = [i for i, g in enumerate(gains) if _positive(g)]
    evs = evaluate_many(run.problem, [gains[i] for i in ok], refs=run.val_refs,
                        samples=run.validation, first=VALIDATION_OFFSET, per_call=PER_CALL,
                        **run.score)
    calls = math.ceil(len(ok) / PER_CALL)
    res.scored += len(thetas)
    res.rollouts += calls * PER_CALL * run.validation
    run.used["validation"] += calls * PER_CALL * run.validation
    out: list[dict | None] = [None] * len(thetas)
    for i, ev in zip(ok, evs):
        ev["within_peak_limit"] = run.within(ev)
        out[i] = ev
    return [ev if ev is not None else {"heldout_loss": None, "finite": False,
                                       "peak_control": None, "within_peak_limit": False}
            for ev in out]


def _positive(g: Gains) -> bool:
    vals = [float(getattr(g, k)) for k in ("alpha", "beta", "gamma", "kappa", "sigma")]
    return all(math.isfinite(v) and v > 0 for v in vals)


def _record(run, gen: int, theta, centre, ev, key: tuple, best: tuple, *, accepted: bool,
            best_of_generation: bool) -> dict:
    """One candidate as ``tuned_gains.json``'s ``steps`` lists it (``verdict``: accepted,
    loss_not_lower, not_best, peak_over_limit, non_finite)."""
    loss = ev.get("heldout_loss")
    was = (f"the best so far {best[1]:.6g}" if best[0] == 0 else
           f"the best so far over its limit by {best[1]:.6g}x" if best[0] == 1 else "a non-finite start")
    if key[0] == 2:
        verdict, reason = "non_finite", "non-finite on the validation samples"
    elif accepted:
        what = f"validation loss {loss:.6g}" if key[0] == 0 else f"worst peak over its limit by {key[1]:.6g}x"
        verdict, reason = "accepted", f"{what}, the generation's best, a move from {was}"
    elif key[0] == 1:
        _, i, v, lim = run.over_by(ev)
        verdict, reason = "peak_over_limit", f"validation sample {i}'s peak {v:.6g} over its limit {lim:.6g}"
    elif best[0] == 0 and loss >= (1.0 - MIN_IMPROVEMENT) * best[1]:
        verdict, reason = "loss_not_lower", (f"validation loss {loss:.6g} not {MIN_IMPROVEMENT:.0%} "
                                             f"below {was}")
    else:
        verdict, reason = "not_best", (f"validation loss {loss:.6g}: another candidate of the "
                                       "generation was lower")
    return {"phase": "global", "generation": gen, "proposed": run.to_gains(theta),
            "accepted": accepted, "verdict": verdict, "reason": reason,
            "best_of_generation": best_of_generation,
            "validation_loss": loss, "validation_peak": ev.get("peak_control"),
            "length": float(np.linalg.norm(np.asarray(theta) - np.asarray(centre)))}
