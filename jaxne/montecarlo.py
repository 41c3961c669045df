"""Batched Monte Carlo over disturbances and plant uncertainty, sharded across devices.

Each sample draws, from ``jax.random.fold_in(key, sample_index)`` (so a sample's inputs do not
depend on chunking, sharding or the number of processes):

- a disturbance: random sinusoids (amplitude, frequency, phase per channel), a discontinuous
  square wave, and bounded piecewise-constant noise, all within ``MCConfig``'s bounds;
- the true plant parameters ``mu = mu_nominal (1 + delta)``, ``delta ~ U(-mu_spread, mu_spread)``
  per parameter and agent (the controller never sees them: ``mu_hat`` starts at 0, or at the
  nominal ``mu`` when the problem says ``mu_hat0 = "plant"``).

A chunk of samples is one ``vmap``-ed, jitted :func:`jaxne.rollout` on the problem's own
solver (fixed-step Heun for the exact sgn; its solver and tolerances for tanh), whose sample
axis is sharded over every local device (``jax.sharding.NamedSharding`` on a 1-D mesh). Several
processes (``jax.distributed.initialize``) split the chunks between them, chunk ``k`` going to
process ``k mod process_count``. Every chunk is written to ``out/chunks/chunk_KKKKK.npz`` with
its key, index and configuration hash as soon as it is done, so an interrupted run resumes
where it stopped (``resume=True``) and ends with files identical to an uninterrupted one; a
resume with anything that changes the results (problem, gains, options, sampling bounds, key,
samples, chunk, horizon) is refused. While a run writes into a folder it holds its lock
(:mod:`jaxne.io._lock`); a run whose saved results cannot fit in memory is refused before it starts
(:mod:`jaxne._memory`).
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from ._memory import check_fits
from ._options import check_horizon, save_grid
from ._progress import progress_bar
from .batch._chunks import FIELDS, as_key, config_hash, load_chunk, save_chunk
from .batch._draws import MCConfig, check_sampled_plants, sample_batch
from .batch._rollout import batch_rollout, sample_mesh, setup
from .batch._stats import MCResult, aggregate, montecarlo_dataset
from .errors import fail
from .io._files import atomic_path, atomic_write_json, output_folder
from .io._lock import folder_lock
from .io._provenance import Phases, provenance

__all__ = ["MCConfig", "MCResult", "montecarlo"]


def montecarlo(problem, n_samples: int, key, *, chunk: int = 64, t1: float | None = None,
               out=None, resume: bool = False, config: MCConfig | None = None, gains=None,
               devices=None, progress: bool = True, process_index: int | None = None,
               process_count: int | None = None, on_chunk=None,
               overrides: dict | None = None) -> MCResult | None:
    """Run ``n_samples`` closed-loop rollouts of ``problem`` over random disturbances and plants.

    **Arguments:** ``problem`` (a :class:`jaxne.Problem`, e.g. from :func:`jaxne.scenarios.load`;
    it runs on its own solver and options); ``n_samples``; ``key``
    (a ``jax.random`` key, used whole, or an integer seed of up to 64 bits); ``chunk`` samples
    per vmapped rollout (at most ``n_samples``: a wider chunk is cut to it);
    ``t1`` horizon (default the problem's); ``out`` folder for per-chunk files and the
    aggregate (none: keep in memory); ``resume`` (reuse finished chunk files); ``config``
    (:class:`MCConfig`); ``gains``; ``devices`` (default every local device: the sample axis
    is sharded over them); ``progress`` (a bar over chunks with samples per second);
    ``process_index``/``process_count`` (default from ``jax.process_index()`` /
    ``jax.process_count()``: with several processes each runs its own chunks); ``on_chunk``
    (called as ``on_chunk(index, arrays)`` after each chunk this process computes, once its
    file is written: progress reports, or a test that stops a run half-way); ``overrides``
    (the ``--set`` values ``problem`` was loaded with: recorded in the files' provenance, as
    are the start and end time and the wall time of each phase).

    **Returns:** an :class:`MCResult` once every chunk exists (``None`` on a process whose
    peers have not finished yet: aggregate later with ``resume=True``).
    """
    from .equilibrium._oracle import solve_ne

    phases = Phases()
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        fail("n_samples", f"must be a positive integer, got {n_samples!r}", "pass --samples N >= 1")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        fail("chunk", f"must be a positive integer, got {chunk!r}", "pass --chunk C >= 1")
    n_samples = int(n_samples)
    chunk = min(int(chunk), n_samples)  # a chunk wider than the run would only compute padding
    key, seed, key_words = as_key(key)
    t1 = check_horizon(problem.t1 if t1 is None else t1, "t1", "pass --t1 T > 0")
    if problem.options.solver == "tsit5" and problem.sign == "exact":
        fail("simulation.solver", "adaptive steps collapse on the exact sgn (see jaxne.rollout)",
             "use solver = 'heun' with sign = 'exact', or sign = 'tanh'")
    cfg = config or problem.sampling or MCConfig()
    gains = gains or problem.gains
    options = problem.options
    devices = list(devices or jax.local_devices())
    per_dev = -(-chunk // len(devices))
    width = per_dev * len(devices)  # padded chunk width, divisible by the devices
    _check_memory(problem, n_samples, width, t1, float(options.save_every), cfg)
    out = None if out is None else output_folder(out, "out", create=False)
    ts = jnp.asarray(save_grid(t1, float(options.save_every)))
    with phases("oracle and set-up"):
        x_star = solve_ne(problem.game).x
        loop, y0, xs = setup(problem, t1, cfg, x_star)
    sharding = NamedSharding(sample_mesh(devices), PartitionSpec("samples"))
    n_chunks = -(-n_samples // chunk)
    pi = jax.process_index() if process_index is None else process_index
    pc = jax.process_count() if process_count is None else process_count
    meta_common = {"seed": seed, "key": key_words, "n_samples": n_samples, "chunk": chunk, "t1": t1,
                   "config": config_hash(problem, n_samples, key_words, t1, chunk, cfg, gains)}
    expect = {k: v for k, v in meta_common.items() if k != "seed"}  # an int seed or its key: one run
    if out is None:
        return _run_chunks(problem, key, loop, y0, xs, gains, ts, t1, options, cfg, sharding, width,
                           range(n_chunks), n_samples, chunk, None, expect, meta_common, pi,
                           progress, on_chunk)
    output_folder(out, "out")
    with folder_lock(out, config=meta_common["config"], process_index=pi, process_count=pc) as peers:
        cdir = out / "chunks"
        try:
            cdir.mkdir(exist_ok=True)
        except OSError as exc:
            fail("out", f"cannot create {cdir} ({exc.strerror})", "pass a folder you can write to")
        existing = sorted(cdir.glob("chunk_*.npz"))
        if existing and not resume and not peers:  # a peer process of this run may write first
            fail("out", f"{out} already holds {len(existing)} chunk files",
                 "pass --resume to continue that run, or choose another --out")
        with phases.compiling("samples", "compilation"):
            results = _run_chunks(problem, key, loop, y0, xs, gains, ts, t1, options, cfg, sharding,
                                  width, range(pi, n_chunks, pc), n_samples, chunk, cdir, expect,
                                  meta_common, pi, progress, on_chunk)
        for k in range(n_chunks):
            if k not in results:
                path = cdir / f"chunk_{k:05d}.npz"
                if not path.exists():
                    return None  # another process has not written it yet
                results[k] = load_chunk(path, {**expect, "chunk_index": k})
        with phases("aggregate"):
            result = aggregate(results, n_chunks, ts)
            save_chunk(out / "montecarlo.npz", {"ts": result.ts, **{f: getattr(result, f) for f in FIELDS}},
                       meta_common)
        prov = provenance(problem, phases=phases, overrides=overrides)
        with atomic_path(out / "montecarlo.nc") as tmp:  # the per-sample series, for xarray
            montecarlo_dataset(result, names=problem.game.names,
                               attrs={"scenario": problem.name, "provenance": prov}).to_netcdf(tmp)
        atomic_write_json(out / "montecarlo_summary.json",
                          {"scenario": problem.name, **meta_common, "mc_config": dataclasses.asdict(cfg),
                           "gains": gains.to_dict(), "stats": result.stats, "provenance": prov})
    return result


def _check_memory(problem, n_samples, width, t1, every, cfg) -> None:
    """Refuse a run whose results cannot fit in memory: every sample's saved series (kept per
    chunk, joined, and written: three copies) and one chunk's inputs and outputs."""
    n, r = problem.game.n, problem.game.r
    T = t1 / every + 2
    per_sample = 2 * T + 2 * n + 2  # error, effort, peak_u, d_hat, mu_error, finite
    noise = (t1 / cfg.noise_interval + 2) * n * r  # the piecewise-constant noise of one sample
    chunk = width * (noise + 3 * T + n * n * r + 6 * n * r)
    check_fits(8.0 * (3 * n_samples * per_sample + chunk), "n_samples / t1",
               f"{n_samples} samples over {t1:g} s saved every {every:g} s",
               "run fewer samples per --out folder (--samples), a shorter --t1, or save less often "
               "(a larger save_every)")


def _run_chunks(problem, key, loop, y0, xs, gains, ts, t1, options, cfg, sharding, width, mine,
                n_samples, chunk, cdir, expect, meta_common, pi, progress, on_chunk) -> dict:
    """Compute (or, with a chunk folder, load when written) the chunks ``mine``."""
    results: dict[int, dict] = {}
    bar = progress_bar(len(mine), "Monte Carlo", "chunk", progress)
    start, done_samples = time.perf_counter(), 0
    for k in mine:
        path = None if cdir is None else cdir / f"chunk_{k:05d}.npz"
        lo, hi = k * chunk, min((k + 1) * chunk, n_samples)
        if path is not None and path.exists():
            results[k] = load_chunk(path, {**expect, "chunk_index": k})
            bar.update(1)
            continue
        idx = list(range(lo, hi)) + [hi - 1] * (width - (hi - lo))  # pad by repeating the last
        dists, mus = sample_batch(problem, key, idx, t1, cfg)
        check_sampled_plants(loop, y0.x, mus, idx)
        streams = jnp.asarray(idx, jnp.uint32)
        dists, mus, streams = jax.device_put((dists, mus, streams), sharding)
        res = batch_rollout(loop, y0, xs, gains, dists, mus, ts, t1, options, streams=streams)
        arrays = {f: np.asarray(res[f])[: hi - lo] for f in FIELDS}
        results[k] = arrays
        if path is not None:
            save_chunk(path, arrays, {**meta_common, "chunk_index": k,
                                       "samples": [lo, hi], "process": pi})
        if on_chunk is not None:
            on_chunk(k, arrays)
        done_samples += hi - lo
        bar.update(1)
        bar.set_postfix(samples_per_s=f"{done_samples / (time.perf_counter() - start):.2f}")
    bar.close()
    if cdir is None:
        return aggregate(results, len(mine), ts)
    return results


