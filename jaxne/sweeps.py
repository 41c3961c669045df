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

from ._options import with_fields
from ._progress import progress_bar
from .batch._chunks import FIELDS
from .batch._options import StudyOptions
from .batch._rollout import batch_rollout, sample_mesh
from .batch._stats import aggregate
from .batch._study import prepare
from .errors import fail
from .io._files import atomic_write_json, output_folder
from .metrics import time_to

__all__ = ["SweepResult", "sweep", "sweep_table", "write"]


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """A Monte Carlo study at each value of one setting: ``results[i]`` (an :class:`MCResult`)
    at ``values[i]``, every value on the same samples (common random numbers) of ``scenario``:
    ``samples`` of them, from ``seed`` (``None`` when a key was given)."""

    setting: str
    values: list
    results: list
    scenario: str = ""
    samples: int | None = None
    seed: int | None = None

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


def sweep(problem, setting: str, values, n_samples: int, key,
          options: StudyOptions | None = None, *, out=None, **fields) -> SweepResult:
    """Monte Carlo of ``problem`` at every value of one numeric setting, batched: each chunk of
    samples runs at every value in **one** vmapped rollout (values x samples wide).

    ``setting`` is a dotted key as ``--set`` names it: ``gains.NAME`` or a setting of the loop
    beyond the ideal model (:func:`jaxne.dynamics.realism.with_setting`: ``communication.dropout``,
    ``actuators.limit``, ``control.period``, ``sensing.noise``, ...). Every value runs on the same
    samples (disturbances, plants, dropout patterns and noise draws: common random numbers, so
    differences between values are the setting's). A setting that changes the compiled program
    (which effects are on, the delay, a mode, a seed) cannot be batched and is refused.
    ``options``: a :class:`jaxne.batch.StudyOptions` (its ``chunk``, ``t1``, ``config`` and
    ``progress`` apply), or its fields as keywords (``sweep(problem, "gains.alpha", [1, 3], 8,
    0, t1=5.0)``). ``out``: a folder to :func:`write` the result into (none: keep it in memory).
    """
    opts = with_fields(options, fields, StudyOptions, "sweep",
                       'sweep(problem, "gains.alpha", [1, 3], 8, 0, t1=5.0)')
    values = list(values)
    if not values:
        fail("values", "the sweep has no values", f"give {setting} at least one value")
    variants = [problem.with_setting(setting, v) for v in values]
    pairs = [(p.gains, p.realism) for p in variants]
    if len({jax.tree.structure(pr) for pr in pairs}) > 1:
        fail(setting, "changes the compiled program (which effects are on, a mode, the delay or a "
             "seed), so its values cannot share one batch", "sweep a numeric setting, or run "
             "each value on its own with --set")
    if opts.gains is not None:
        fail("sweep.gains", "a sweep runs on the problem's own gains (and the swept one)",
             "pass problem.replace(gains=...) instead")
    study = prepare(variants[0], n_samples, key, opts, values=len(values))
    stacked = swept_stack(pairs)
    per_value: list[list[dict]] = [[] for _ in values]
    bar = progress_bar(study.n_chunks, f"sweep {setting}", "chunk", opts.progress)
    for k in range(study.n_chunks):
        for v, arrays in enumerate(_sweep_chunk(study, k, stacked, len(values))):
            per_value[v].append(arrays)
        bar.update(1)
    bar.close()
    results = [aggregate(dict(enumerate(chunks)), study.n_chunks, study.ts) for chunks in per_value]
    result = SweepResult(setting=setting, values=values, results=results, scenario=problem.name,
                         samples=study.n_samples, seed=study.seed)
    if out is not None:
        write(result, out)
    return result


def write(result: SweepResult, out, *, provenance: dict | None = None) -> list[str]:
    """Write a sweep's ``result`` into the folder ``out``: ``sweep.json`` (the scenario, the
    setting, samples and seed, :meth:`SweepResult.rows` and ``provenance``) and ``sweep.png``
    (:func:`jaxne.figures.sweep_figure`). Returns the file names."""
    from .figures._plots import sweep_figure

    out = output_folder(out, "out")
    atomic_write_json(out / "sweep.json", {"scenario": result.scenario, "setting": result.setting,
                                           "samples": result.samples, "seed": result.seed,
                                           "rows": result.rows(), "provenance": provenance})
    sweep_figure([result], out / "sweep.png", name=result.scenario)
    return ["sweep.json", "sweep.png"]


def _sweep_chunk(study, k: int, stacked, V: int) -> list[dict]:
    """Chunk ``k`` of ``study`` at each of the ``V`` values of ``stacked`` in one vmapped
    rollout, value-major (value ``v``, sample ``s`` at ``v W + s``): one dict per value."""
    lo, hi = study.span(k)
    idx = list(range(lo, hi))
    dists, mus, streams = study.inputs(idx)
    W = len(idx)
    tile = lambda a: jnp.concatenate([a] * V)
    dists_t, mus_t, streams = jax.tree.map(tile, dists), jax.tree.map(tile, mus), tile(streams)
    settings = jax.tree.map(lambda a: jnp.repeat(a, W, axis=0), stacked)  # None stays
    devices = jax.local_devices()
    if len(devices) > 1 and (V * W) % len(devices) == 0:  # shard as montecarlo does
        spec = NamedSharding(sample_mesh(devices), PartitionSpec("samples"))
        dists_t, mus_t, streams, settings = jax.device_put((dists_t, mus_t, streams, settings), spec)
    base = study.problem
    res = batch_rollout(study.loop, study.y0, study.x_star, base.gains, dists_t, mus_t, study.ts,
                        study.t1, base.options, streams=streams, settings=settings)
    return [{f: np.asarray(res[f])[v * W:(v + 1) * W] for f in FIELDS} for v in range(V)]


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
