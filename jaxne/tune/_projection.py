"""Steps along the peak limit: the projection of a proposed step onto the linearised limits,
Broyden's update of the peak model, and the model itself (the module docstring of
:mod:`jaxne.tune._train`, point 2, says why and what was measured)."""

from __future__ import annotations

import itertools
import math

import jax.numpy as jnp
import numpy as np

from ..dynamics import Gains
from ._loss import VALIDATION_OFFSET, evaluate_gains

__all__ = ["PEAK_MARGIN", "MAX_BINDING", "PEAK_PROBE_STEP", "project_step", "secant_update", "peak_model"]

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
