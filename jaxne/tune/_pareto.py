"""The trade-off between pace and thrust: tuned gains under K peak-control limits.

Each point is a full :func:`jaxne.tune.tune` run with ``peak_limit = f U0``, ``f`` log-spaced
from 0.5 to 3 and ``U0`` the problem's gains' held-out peak control. Points are compared on
the held-out loss without its peak part (tracking + effort): every reported point is within
its limit on the held-out samples, so its peak part is zero, and the problem's own gains
(marked, at ``f = 1``) pay none either.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import fail
from ._loss import evaluate_gains
from ._options import FIELDS, TuneOptions, options_from
from ._train import tune

__all__ = ["check_count", "pareto", "front_loss"]


def front_loss(ev: dict) -> float | None:
    """Tracking + effort parts of an evaluation (``None`` when it diverged)."""
    parts = ev.get("loss_parts") if ev else None
    return None if not parts else float(parts["tracking"] + parts["effort"])


def check_count(k, field: str = "pareto") -> int:
    """``k`` when it is a number of limits :func:`pareto` takes (an integer from 1 to 50), else
    a :class:`jaxne.errors.ValidationError` naming ``field``: checked before any rollout."""
    if not isinstance(k, int) or isinstance(k, bool) or k < 1 or k > 50:
        fail(field, f"invalid number of limits {k!r}", "pass an integer between 1 and 50 (each "
             "is a full tuning run), or leave it out for no Pareto front")
    return k


def pareto(problem, k: int = 5, *, options: TuneOptions | None = None, factors=None,
           theory_gains=None, progress: bool = True, **tune_kwargs) -> dict:
    """``k`` tuning runs under limits ``factors x U0`` (default ``geomspace(0.5, 3, k)``).

    ``options`` (a :class:`jaxne.tune.TuneOptions`; its ``peak_limit`` is replaced by each
    point's) and ``tune_kwargs`` go to every :func:`jaxne.tune.tune` run (TuneOptions fields
    such as ``steps``, ``batch``, ``t1``, ``heldout``, and tune's ``key``, ``config``, ...).
    **Returns:** ``{"points": [...], "paper": {...}, "theory": {...}, "peak_limit_reference":
    U0}``: per point the limit, the tuned gains (or ``None``), held-out loss (tracking +
    effort), peak control and time to 1e-3.
    """
    check_count(k)
    factors = np.geomspace(0.5, 3.0, k) if factors is None else np.asarray(factors, float)
    fields = {key: tune_kwargs.pop(key) for key in list(tune_kwargs) if key in FIELDS + ("gains",)}
    opts = options_from(options, fields)
    # how both reference sets are scored (no config given: evaluate_gains' default, None)
    t1, effort_weight, config = float(opts.t1), opts.effort_weight, tune_kwargs.get("config")
    heldout, seed = opts.heldout, int(tune_kwargs.get("key", 0))
    paper, refs = evaluate_gains(problem, problem.gains, samples=heldout, key=seed, t1=t1,
                                 effort_weight=effort_weight, config=config)
    u0 = refs["peak"]
    points = []
    for f in factors:
        res = tune(problem, dataclasses.replace(opts, peak_limit=float(f * u0)), progress=progress,
                   **tune_kwargs)
        points.append(_point(f, u0, res))
    out = {"points": points, "peak_limit_reference": u0,
           "paper": {"heldout_loss": front_loss(paper), "peak_control": paper["peak_control"],
                     "time_to_1e-3": paper["time_to_1e-3"], "gains": problem.gains.to_dict()},
           "loss": "held-out tracking + effort parts (the peak part is zero within each limit)"}
    if theory_gains is not None:
        th, _ = evaluate_gains(problem, theory_gains, samples=heldout, key=seed, refs=refs, t1=t1,
                               effort_weight=effort_weight, config=config)
        out["theory"] = {"heldout_loss": front_loss(th), "peak_control": th["peak_control"],
                         "gains": theory_gains.to_dict(),
                         "note": None if th["finite"] else
                         f"Theorem 1's gains turn non-finite on {th['non_finite_samples']} of "
                         f"{heldout} held-out samples at this step size: not on the plot"}
    return out


def _point(f: float, u0: float, res) -> dict:
    """One point of the front: the run under the limit ``f U0``."""
    ev = res.evaluation["tuned"]
    return {"factor": float(f), "peak_limit": float(f * u0),
            "gains": None if res.gains is None else res.gains.to_dict(),
            "heldout_loss": front_loss(ev), "peak_control": ev.get("peak_control"),
            "time_to_1e-3": ev.get("time_to_1e-3"),
            "rollouts_used": res.rollouts_used, "note": ev.get("note")}
