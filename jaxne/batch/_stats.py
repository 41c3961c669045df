"""A batch's results: per-sample series and scalars (:class:`MCResult`), their statistics, and
the netCDF dataset of a study."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from ..metrics import time_to
from ._chunks import FIELDS

__all__ = ["MCResult", "aggregate", "montecarlo_dataset", "statistics"]


@dataclasses.dataclass(frozen=True)
class MCResult:
    """Per-sample results (numpy, sample axis first) and their statistics.

    ``ts`` ``(T,)`` save times; ``error`` ``(S, T)`` relative error ``||x - x*|| / ||x(0) - x*||``;
    ``effort`` ``(S, T)`` integrated control effort ``int sum_a ||u_a||^2 dt``; ``peak_u``
    ``(S,)`` the largest ``||u_a||`` over agents and save times; ``d_hat`` ``(S, n)`` final
    disturbance-bound estimates; ``mu_error`` ``(S, n)`` final ``||mu_hat - mu||``;
    ``finite`` ``(S,)``; ``stats``: quantiles and shares (see :func:`statistics`); ``record``:
    what a written result records beside its arrays (the scenario, key, samples, chunk,
    horizon, configuration hash, sampling bounds and gains), ``None`` for a sweep's values.
    """

    ts: np.ndarray
    error: np.ndarray
    effort: np.ndarray
    peak_u: np.ndarray
    d_hat: np.ndarray
    mu_error: np.ndarray
    finite: np.ndarray
    stats: dict
    record: dict | None = None



def statistics(ts, error, effort, peak_u, d_hat, mu_error, finite) -> dict:
    """Quantiles of the final error, time-to-1e-3 (and the share that never got there),
    peak and integrated control effort, final ``d_hat`` and ``||mu_hat - mu||``."""
    q = [0.05, 0.25, 0.5, 0.75, 0.95]

    def quant(v):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return {f"q{int(100 * p):02d}": (float(np.quantile(v, p)) if v.size else None) for p in q}

    t3 = time_to(ts, error, 1e-3)
    return {
        "samples": int(len(error)),
        "non_finite": int((~finite).sum()),
        "final_relative_error": quant(error[:, -1]),
        "time_to_1e-3": quant(t3),
        "never_below_1e-3_share": float(np.mean(~np.isfinite(t3))),
        "peak_control": quant(peak_u),
        "integrated_control_effort": quant(effort[:, -1]),
        "d_hat_final": quant(d_hat.max(axis=1)),
        "mu_error_final": quant(mu_error.max(axis=1)),
    }



def aggregate(results: dict, n_chunks: int, ts) -> MCResult:
    """The :class:`MCResult` of chunks ``0 .. n_chunks - 1`` (``results[k]``: chunk ``k``'s
    per-sample arrays), joined in order, with their statistics."""
    arrays: dict[str, Any] = {f: np.concatenate([results[k][f] for k in range(n_chunks)]) for f in FIELDS}
    tsn = np.asarray(ts)
    arrays["finite"] = arrays["finite"].astype(bool)
    stats = statistics(tsn, arrays["error"], arrays["effort"], arrays["peak_u"].reshape(-1),
                       arrays["d_hat"], arrays["mu_error"], arrays["finite"])
    return MCResult(ts=tsn, stats=stats, **arrays)


def montecarlo_dataset(result, *, names=None, attrs: dict | None = None):
    """The per-sample series of a :class:`jaxne.montecarlo.MCResult` as a Dataset with a
    ``sample`` dimension (``error`` and ``effort`` over ``time``; ``peak_u``, ``finite``;
    ``d_hat`` and ``mu_error`` per agent at ``t1``)."""
    import xarray as xr

    n = np.asarray(result.d_hat).shape[1]
    data = {
        "error": (("sample", "time"), np.asarray(result.error, dtype=float),
                  {"long_name": "relative error ||x - x*|| / ||x(0) - x*||", "units": "1"}),
        "effort": (("sample", "time"), np.asarray(result.effort, dtype=float),
                   {"long_name": "integrated control effort int sum ||u||^2 dt", "units": "plant units^2 s"}),
        "peak_u": (("sample",), np.asarray(result.peak_u, dtype=float),
                   {"long_name": "peak ||u_a|| over agents and saved times", "units": "plant units"}),
        "finite": (("sample",), np.asarray(result.finite, dtype=np.int8),
                   {"long_name": "1 when every output is finite and the solve succeeded", "units": "1"}),
        "d_hat": (("sample", "agent"), np.asarray(result.d_hat, dtype=float),
                  {"long_name": "final disturbance-bound estimate d_hat", "units": "plant units"}),
        "mu_error": (("sample", "agent"), np.asarray(result.mu_error, dtype=float),
                     {"long_name": "final ||mu_hat - mu||", "units": "plant units"}),
    }
    agents = list(names) if names else [f"agent {a}" for a in range(n)]
    return xr.Dataset(data, coords={"time": ("time", np.asarray(result.ts, dtype=float), {"units": "s"}),
                                    "sample": np.arange(len(result.error)), "agent": agents},
                      attrs={"stats": json.dumps(result.stats),
                             "jaxne": json.dumps(attrs or {}, default=str)})
