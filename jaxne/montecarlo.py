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
samples, chunk, horizon, and the code the loop runs: :func:`jaxne.batch._chunks.code_hash`) is
refused, and so is a chunk file whose arrays do not have the run's shapes. While a run writes
into a folder it holds its lock (:mod:`jaxne.io._lock`); a run whose saved results cannot fit in
memory is refused before it starts (:mod:`jaxne._memory`).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import TYPE_CHECKING, cast

import jax
import numpy as np

from ._options import with_fields
from ._progress import progress_bar
from .batch._chunks import FIELDS, chunk_shapes, code_hash, load_chunk, save_chunk
from .batch._draws import MCConfig, plant_draws, sized_config
from .batch._options import StudyOptions
from .batch._stats import MCResult, aggregate, montecarlo_dataset
from .batch._study import Study, prepare
from .batch._tasks import chunk_path, run_task, tasks_for
from .errors import JaxneError, fail
from .io._files import atomic_path, atomic_write_json, output_folder
from .io._lock import folder_lock
from .io._provenance import Phases, provenance

if TYPE_CHECKING:
    from ._game import CoalitionGame

__all__ = ["MCConfig", "MCResult", "StudyOptions", "montecarlo", "write"]


def montecarlo(problem, n_samples: int, key, options: StudyOptions | None = None, *, out=None,
               resume: bool = False, on_chunk=None, executor=None, **fields) -> MCResult | None:
    """Run ``n_samples`` closed-loop rollouts of ``problem`` over random disturbances and plants.

    **Arguments:** ``problem`` (a :class:`jaxne.Problem`, e.g. from :func:`jaxne.scenarios.load`;
    it runs on its own solver and options); ``n_samples``; ``key`` (a ``jax.random`` key, used
    whole, or an integer seed of up to 64 bits); ``options`` (a
    :class:`jaxne.batch.StudyOptions`: the chunk width, horizon, draws, gains, devices, progress
    bar, process index and count, ``--set`` overrides), or its fields as keywords
    (``montecarlo(problem, 64, 0, chunk=32, t1=10.0)``; keywords replace the fields of
    ``options``; an unknown name is refused); ``out`` folder for per-chunk files and the
    aggregate (:func:`write` without the figures; none: keep in memory); ``resume`` (reuse
    finished chunk files); ``on_chunk`` (called as ``on_chunk(index, arrays)`` after each chunk
    this process computes, once its file is written: progress reports, or a test that stops a
    run half-way); ``executor`` (anything whose ``submit(fn, arg)`` returns a future with
    ``.result()``: Dask's ``Client``, submitit's executor, a ``concurrent.futures`` pool, Ray's):
    each missing chunk is then one task (:mod:`jaxne.batch._tasks`) that rebuilds the problem
    on its worker and writes its file into ``out`` (a folder every worker sees), and this
    process aggregates the files; results are identical to an in-process run. The files'
    provenance records the overrides, the start and end time and the wall time of each phase.

    **Returns:** an :class:`MCResult` once every chunk exists (``None`` on a process whose
    peers have not finished yet: aggregate later with ``resume=True``).
    """
    opts = with_fields(options, fields, StudyOptions, "montecarlo",
                       "montecarlo(problem, 64, 0, chunk=32, t1=10.0)")
    phases = Phases()
    check = None if out is None else (lambda: output_folder(out, "out", create=False))
    with phases("oracle and set-up"):
        study = prepare(problem, n_samples, key, opts, check=check)
    meta = study.meta()
    pi = jax.process_index() if opts.process_index is None else opts.process_index
    pc = jax.process_count() if opts.process_count is None else opts.process_count
    if out is None:
        if executor is not None:
            fail("out", "an executor's tasks write their chunks into a folder, and none was given",
                 "pass out=FOLDER (--out), on a filesystem every worker sees")
        results = _run_chunks(study, range(study.n_chunks), None, meta, pi, opts.progress, on_chunk)
        return _with_record(aggregate(results, study.n_chunks, study.ts), study, meta)
    out = output_folder(out, "out")
    meta = {**meta, "code": code_hash(study.loop, study.y0, study.gains)}  # checked when resumed
    with folder_lock(out, config=meta["config"], process_index=pi, process_count=pc) as peers:
        cdir = _chunk_folder(out, resume, peers or pc > 1)
        with phases.compiling("samples", "compilation"):
            if executor is None:
                results = _run_chunks(study, range(pi, study.n_chunks, pc), cdir, meta, pi,
                                      opts.progress, on_chunk)
            else:
                results = _run_tasks(executor, study, cdir, meta, opts, on_chunk)
        if not _load_the_others(results, study, cdir, meta):
            return None  # another process has not written its chunks yet
        with phases("aggregate"):
            result = _with_record(aggregate(results, study.n_chunks, study.ts), study, meta)
        write(result, out, provenance=provenance(problem, phases=phases, overrides=opts.overrides),
              figures=False)
    return result


def write(result: MCResult, out, *, provenance: dict | None = None, figures: bool = True) -> list[str]:
    """Write a Monte Carlo ``result`` (from :func:`montecarlo`) into the folder ``out``:
    ``montecarlo.npz`` (the per-sample arrays and the run's key, samples, chunk, horizon and
    configuration hash), ``montecarlo.nc`` (the same series for xarray), ``montecarlo_summary.json``
    (statistics, sampling bounds, gains, ``provenance``) and, with ``figures``, the fan chart
    and histograms. Returns the file names."""
    out = output_folder(out, "out")
    rec = result.record or {}
    meta = {k: rec[k] for k in ("seed", "key", "n_samples", "chunk", "t1", "config") if k in rec}
    save_chunk(out / "montecarlo.npz", {"ts": result.ts, **{f: getattr(result, f) for f in FIELDS}},
               meta)
    with atomic_path(out / "montecarlo.nc") as tmp:  # the per-sample series, for xarray
        montecarlo_dataset(result, names=rec.get("names"),
                           attrs={"scenario": rec.get("scenario"), "provenance": provenance}).to_netcdf(tmp)
    atomic_write_json(out / "montecarlo_summary.json",
                      {"scenario": rec.get("scenario"), **meta, "mc_config": rec.get("mc_config"),
                       "draws_sized_to_plant": rec.get("draws_sized_to_plant"),
                       "draws_check": rec.get("draws_check"),
                       "gains": rec.get("gains"), "stats": result.stats, "provenance": provenance})
    files = ["montecarlo.npz", "montecarlo.nc", "montecarlo_summary.json"]
    if figures:
        from .figures._plots import montecarlo_figures

        files += montecarlo_figures(result, out, name=rec.get("scenario") or "")
    return files


def _with_record(result: MCResult, study: Study, meta: dict) -> MCResult:
    """``result`` with what :func:`write` records beside its arrays: the draws as drawn (each
    field the plant sized, and how: :func:`jaxne.batch._draws.plant_draws`), the plant's force
    units (the figures' peak-control axis) and the pre-study check of the draws."""
    cfg = sized_config(study.problem, study.cfg)
    sizes = plant_draws(study.problem) if cfg.plant_sized else None
    game = cast("CoalitionGame", study.problem.game)  # Problem.game is annotated object
    record = {"scenario": study.problem.name, "names": game.names, **meta,
              "mc_config": {**dataclasses.asdict(cfg), "plant_sized": list(cfg.plant_sized)},
              "gains": study.gains.to_dict(),
              "draws_sized_to_plant": sizes, "force_units": list(_force_units(study.problem)),
              "draws_check": draws_check(result.finite[: min(PRECHECK, len(result.finite))], cfg)}
    return dataclasses.replace(result, record=record)


#: How many of a study's first draws :func:`draws_check` reports on (the first chunk's).
PRECHECK = 64


def _force_units(problem) -> tuple:
    plants = problem.plants
    first = plants if hasattr(plants, "labels") else list(plants)[0]
    return first.labels().force_units


def draws_check(finite, cfg: MCConfig) -> dict:
    """The pre-study check of the draws: how many of the first samples (their ``finite`` flags,
    the problem's own gains rolled out on them) turned non-finite, and, when any did, the
    sampling settings to change (``message``). The gains are not the cause a rerun with
    ``jaxne run`` would find: it rolls them out on the nominal plant without these draws."""
    finite = [bool(f) for f in finite]
    bad = [i for i, f in enumerate(finite) if not f]
    out = {"samples": len(finite), "non_finite": len(bad), "message": None}
    if bad:
        sized = f" (sized to the plant: {', '.join(cfg.plant_sized)})" if cfg.plant_sized else ""
        out["message"] = (
            f"the problem's gains turn non-finite on {len(bad)} of the first {len(finite)} "
            f"draws (samples {bad[:5]}{' ...' if len(bad) > 5 else ''}): the draws, not the gains "
            f"alone, are what diverges: disturbance up to {cfg.bound():.3g} per channel "
            f"(amplitude {cfg.amplitude:g}, square_amplitude {cfg.square_amplitude:g}, "
            f"noise_amplitude {cfg.noise_amplitude:g}) and plant parameters within "
            f"+-{cfg.mu_spread:.0%}{sized}. Fix: draw gentler samples, e.g. --set "
            f"sampling.mu_spread={cfg.mu_spread / 2:g} or --set sampling.amplitude="
            f"{cfg.amplitude / 2:g} (a [sampling] table in the scenario file, or "
            "Problem(sampling=MCConfig(...)))")
    return out


def _first_chunk_check(study: Study, arrays: dict) -> None:
    """Warn, as soon as the first chunk is done, when its draws turn non-finite."""
    check = draws_check(np.asarray(arrays["finite"])[:PRECHECK], sized_config(study.problem, study.cfg))
    if check["message"]:
        warnings.warn(check["message"], RuntimeWarning, stacklevel=3)


def _expect(meta: dict, k: int) -> dict:
    """What chunk ``k``'s file must record to belong to this run (an int seed or its key: one run)."""
    return {**{key: v for key, v in meta.items() if key != "seed"}, "chunk_index": k}


def _shapes(study: Study, k: int) -> dict:
    """The shapes of chunk ``k``'s arrays in this run: its samples, save times and agents."""
    lo, hi = study.span(k)
    return chunk_shapes(hi - lo, len(study.ts), cast("CoalitionGame", study.problem.game).n)


def _chunk_folder(out, resume: bool, peers):
    """``out/chunks``, created; refuse a folder holding another run's chunks unless resuming
    or sharing the run with ``peers`` (live processes of it, or ``True`` for a run split over
    processes: their chunks are checked against this run's when loaded)."""
    cdir = out / "chunks"
    try:
        cdir.mkdir(exist_ok=True)
    except OSError as exc:
        fail("out", f"cannot create {cdir} ({exc.strerror})", "pass a folder you can write to")
    existing = sorted(cdir.glob("chunk_*.npz"))
    if existing and not resume and not peers:  # a peer process of this run may write first
        fail("out", f"{out} already holds {len(existing)} chunk files",
             "pass --resume to continue that run, or choose another --out")
    return cdir


def _run_chunks(study: Study, mine, cdir, meta: dict, pi: int, progress: bool, on_chunk) -> dict:
    """Compute (or, with a chunk folder, load when written) the chunks ``mine``."""
    results: dict[int, dict] = {}
    bar = progress_bar(len(mine), "Monte Carlo", "chunk", progress)
    start, done_samples = time.perf_counter(), 0
    for k in mine:
        path = None if cdir is None else cdir / f"chunk_{k:05d}.npz"
        if path is not None and path.exists():
            results[k] = load_chunk(path, _expect(meta, k), _shapes(study, k))
            bar.update(1)
            continue
        lo, hi = study.span(k)
        results[k] = arrays = study.run(k)
        if k == 0:
            _first_chunk_check(study, arrays)  # before the other chunks: the draws' check
        if path is not None:
            save_chunk(path, arrays, {**meta, "chunk_index": k, "samples": [lo, hi], "process": pi})
        if on_chunk is not None:
            on_chunk(k, arrays)
        done_samples += hi - lo
        bar.update(1)
        bar.set_postfix(samples_per_s=f"{done_samples / (time.perf_counter() - start):.2f}")
    bar.close()
    return results


def _run_tasks(executor, study: Study, cdir, meta: dict, opts: StudyOptions, on_chunk) -> dict:
    """Submit one task per missing chunk to ``executor``, wait for each, and load every chunk
    (those written before included): the results of :func:`_run_chunks`, computed elsewhere."""
    missing = [k for k in range(study.n_chunks) if not chunk_path(cdir, k).exists()]
    futures = [executor.submit(run_task, task) for task in tasks_for(study, missing, cdir, meta, opts)]
    bar = progress_bar(study.n_chunks, "Monte Carlo (tasks)", "chunk", opts.progress)
    bar.update(study.n_chunks - len(missing))
    results: dict[int, dict] = {}
    try:
        for k, future in zip(missing, futures):
            try:
                future.result()
            except JaxneError:
                raise
            except Exception as exc:
                fail("executor", f"the task of chunk {k} failed ({type(exc).__name__}: {exc})",
                     "run the same command with --resume: the chunks written are kept")
            results[k] = load_chunk(chunk_path(cdir, k), _expect(meta, k), _shapes(study, k))
            if on_chunk is not None:
                on_chunk(k, results[k])
            bar.update(1)
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    finally:
        bar.close()
    return results


def _load_the_others(results: dict, study: Study, cdir, meta: dict) -> bool:
    """Add the chunks other processes wrote to ``results``; ``False`` if one is missing."""
    for k in range(study.n_chunks):
        if k not in results:
            path = cdir / f"chunk_{k:05d}.npz"
            if not path.exists():
                return False
            results[k] = load_chunk(path, _expect(meta, k), _shapes(study, k))
    return True
