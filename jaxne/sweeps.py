"""Sweeps: a Monte Carlo study at every value of one setting, batched in one call per chunk.

:func:`sweep` runs every value of a numeric setting (a gain, or a setting of the loop beyond
the ideal model: :mod:`jaxne.dynamics.realism`) on the same samples, with the values vmapped
alongside the samples, so one compiled program serves the whole study;
:meth:`SweepResult.rows` summarises each value and :func:`sweep_table` writes the rows of
several sweeps as a Markdown table (README "Beyond the ideal model").
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from ._options import check_horizon, save_grid
from ._progress import progress_bar
from .batch._chunks import FIELDS, as_key
from .batch._draws import MCConfig, check_sampled_plants, sample_batch
from .batch._rollout import batch_rollout, sample_mesh, setup
from .batch._stats import aggregate
from .errors import fail
from .metrics import time_to

__all__ = ["SweepResult", "sweep", "sweep_table", "swept_stack"]


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """A Monte Carlo study at each value of one setting: ``results[i]`` (an :class:`MCResult`)
    at ``values[i]``, every value on the same samples (common random numbers)."""

    setting: str
    values: list
    results: list

    def rows(self) -> list[dict]:
        """Per value: the final relative error's median and 10-90 % band (a non-finite sample
        counts as the largest error; ``None`` where that decides the quantile), the median time
        to 1e-2 (``None`` when half the samples or more never get there) and the share that
        does."""
        out = []
        for v, res in zip(self.values, self.results):
            fin = res.error[:, -1]
            fin = np.where(res.finite, fin, np.inf)
            t2 = np.where(res.finite, time_to(res.ts, res.error, 1e-2), np.nan)
            reached = np.isfinite(t2)
            def q(a, p):  # a non-finite sample counts as the largest error
                v = float(np.quantile(np.where(np.isfinite(a), a, 1e300), p))
                return v if v < 1e299 else None

            out.append({"value": v, "samples": int(len(fin)), "non_finite": int((~res.finite).sum()),
                        "final_error_q10": q(fin, 0.1), "final_error_median": q(fin, 0.5),
                        "final_error_q90": q(fin, 0.9),
                        "time_to_1e-2_median": _finite_or_none(np.median(np.where(reached, t2,
                                                                                  np.inf))),
                        "reached_1e-2_share": float(reached.mean())})
        return out


def swept_stack(pairs):
    """``(gains, realism)`` pairs, one per value, stacked on a leading axis; a half that is the
    same at every value is ``None`` instead (:func:`jaxne.montecarlo.batch_rollout` then keeps it
    unbatched, one computation for the whole batch)."""
    def stack(parts):
        leaves = [jax.tree.leaves(p) for p in parts]
        if all(all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(leaves[0], other))
               for other in leaves[1:]):
            return None
        return jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x, float) for x in a]), *parts)

    return stack([p[0] for p in pairs]), stack([p[1] for p in pairs])


def sweep(problem, setting: str, values, n_samples: int, key, *, t1: float | None = None,
          config: MCConfig | None = None, chunk: int = 64, progress: bool = True) -> SweepResult:
    """Monte Carlo of ``problem`` at every value of one numeric setting, batched: each chunk of
    samples runs at every value in **one** vmapped rollout (values x samples wide).

    ``setting`` is a dotted key as ``--set`` names it: ``gains.NAME`` or a setting of the loop
    beyond the ideal model (:func:`jaxne.dynamics.realism.with_setting`: ``communication.dropout``,
    ``actuators.limit``, ``control.period``, ``sensing.noise``, ...). Every value runs on the same
    samples (disturbances, plants, dropout patterns and noise draws: common random numbers, so
    differences between values are the setting's). A setting that changes the compiled program
    (which effects are on, the delay, a mode, a seed) cannot be batched and is refused.
    """
    from .equilibrium._oracle import solve_ne

    values = list(values)
    if not values:
        fail("values", "the sweep has no values", f"give {setting} at least one value")
    variants = [problem.with_setting(setting, v) for v in values]
    pairs = [(p.gains, p.realism) for p in variants]
    if len({jax.tree.structure(pr) for pr in pairs}) > 1:
        fail(setting, "changes the compiled program (which effects are on, a mode, the delay or a "
             "seed), so its values cannot share one batch", "sweep a numeric setting, or run "
             "each value on its own with --set")
    base = variants[0]
    n_samples, chunk = int(n_samples), max(1, min(int(chunk), int(n_samples)))
    key, _, _ = as_key(key)
    t1 = check_horizon(base.t1 if t1 is None else t1, "t1", "pass --t1 T > 0")
    cfg = config or base.sampling or MCConfig()
    ts = jnp.asarray(save_grid(t1, float(base.options.save_every)))
    loop, y0, xs = setup(base, t1, cfg, solve_ne(base.game).x)
    stacked = swept_stack(pairs)
    V = len(values)
    per_value: list[list[dict]] = [[] for _ in values]
    n_chunks = -(-n_samples // chunk)
    bar = progress_bar(n_chunks, f"sweep {setting}", "chunk", progress)
    for k in range(n_chunks):
        lo, hi = k * chunk, min((k + 1) * chunk, n_samples)
        idx = list(range(lo, hi))
        dists, mus = sample_batch(base, key, idx, t1, cfg)
        check_sampled_plants(loop, y0.x, mus, idx)
        W = len(idx)
        tile = lambda a: jnp.concatenate([a] * V)  # value-major: value v, sample s at v W + s
        dists_t, mus_t = jax.tree.map(tile, dists), jax.tree.map(tile, mus)
        settings = jax.tree.map(lambda a, w=W: jnp.repeat(a, w, axis=0), stacked)  # None stays
        streams = tile(jnp.asarray(idx, jnp.uint32))
        devices = jax.local_devices()
        if len(devices) > 1 and (V * W) % len(devices) == 0:  # shard as montecarlo does
            spec = NamedSharding(sample_mesh(devices), PartitionSpec("samples"))
            dists_t, mus_t, streams, settings = jax.device_put((dists_t, mus_t, streams, settings),
                                                               spec)
        res = batch_rollout(loop, y0, xs, base.gains, dists_t, mus_t, ts, t1, base.options,
                            streams=streams, settings=settings)
        for v in range(V):
            per_value[v].append({f: np.asarray(res[f])[v * W:(v + 1) * W] for f in FIELDS})
        bar.update(1)
    bar.close()
    results = [aggregate(dict(enumerate(chunks)), n_chunks, ts) for chunks in per_value]
    return SweepResult(setting=setting, values=values, results=results)


def _finite_or_none(v):
    """The median time when it exists: ``None`` when half the samples or more never get there."""
    v = float(v)
    return v if np.isfinite(v) else None


def _first(v):
    return v[0] if isinstance(v, (list, tuple)) else v


def sweep_table(data: dict) -> str:
    """Markdown: one row per value of every sweep in ``data`` (``{"scenario", "t1", "samples",
    "sweeps": {setting: rows}}``), then where each sweep's median stops reaching 1e-2."""
    g = lambda v, f=".2g": "n/a" if v is None else format(v, f)  # noqa: E731
    lines = [f"On `{data['scenario']}` over {data['t1']:g} s, {data['samples']} samples per value "
             "(the same samples for every value):", "",
             "| setting | value | final relative error, median (10-90 %) | time to 1e-2 (s), median "
             "| reached 1e-2 | non-finite |", "|---|---|---|---|---|---|"]
    stops = []
    for key, rows in data["sweeps"].items():
        for r in rows:
            lines.append(f"| `{key}` | {g(_first(r['value']), 'g')} | {g(r['final_error_median'])} "
                         f"({g(r['final_error_q10'])} - {g(r['final_error_q90'])}) | "
                         f"{g(r['time_to_1e-2_median'], '.0f')} | {r['reached_1e-2_share']:.0%} | "
                         f"{r['non_finite']} |")
        stop = next((r for r in rows if r["time_to_1e-2_median"] is None), None)
        stops.append(f"`{key}`: " + ("the median reaches 1e-2 at every value tried" if stop is None
                                     else "the median no longer reaches 1e-2 at "
                                     f"{g(_first(stop['value']), 'g')}"))
    return "\n".join(lines + ["", "Where it stops: " + "; ".join(stops) + "."])
