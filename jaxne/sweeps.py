"""Sweeps: a Monte Carlo study at every value of one setting, batched in one call per chunk.

:func:`sweep` runs every value of a numeric setting (a gain, or a setting of the loop beyond
the ideal model: :mod:`jaxne.dynamics.realism`) on the same samples, with the values vmapped
alongside the samples, so one compiled program serves the whole study;
:meth:`SweepResult.rows` summarises each value and :func:`sweep_table` writes the rows of
several sweeps as a Markdown table (README "Beyond the ideal model").
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np

from ._options import with_fields
from ._progress import progress_bar
from .batch._options import StudyOptions
from .batch._stats import aggregate
from .batch._study import prepare
from .batch._sweep import sweep_chunk, variants
from .batch._tasks import run_sweep_task, sweep_tasks
from .errors import JaxneError, fail
from .io._files import atomic_write_json, output_folder
from .io._lock import folder_lock
from .metrics import time_to

__all__ = ["SweepResult", "sweep", "sweep_table", "write"]

#: The files :func:`write` puts into its folder; ``sweep.json`` says whose they are.
SWEEP_FILES = ("sweep.json", "sweep.png")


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


def sweep(problem, setting: str, values, n_samples: int, key,
          options: StudyOptions | None = None, *, out=None, executor=None, **fields) -> SweepResult:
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
    ``executor``: any executor (``submit(fn, arg)`` returning futures, as for
    :func:`jaxne.montecarlo.montecarlo`): each chunk is then one task that rebuilds the problem
    on its worker and returns its arrays (no shared folder needed); results are identical.
    """
    opts = with_fields(options, fields, StudyOptions, "sweep",
                       'sweep(problem, "gains.alpha", [1, 3], 8, 0, t1=5.0)')
    values = list(values)
    probs, stacked = variants(problem, setting, values)
    if opts.gains is not None:
        fail("sweep.gains", "a sweep runs on the problem's own gains (and the swept one)",
             "pass problem.replace(gains=...) instead")
    if out is not None:  # before any work: a folder that cannot take the files
        check_folder(output_folder(out, "out", create=False), problem.name, setting)
    study = prepare(probs[0], n_samples, key, opts, values=len(values))
    per_value: list[list[dict]] = [[] for _ in values]
    bar = progress_bar(study.n_chunks, f"sweep {setting}", "chunk", opts.progress)
    if executor is None:
        chunks = (sweep_chunk(study, k, stacked, len(values)) for k in range(study.n_chunks))
    else:
        chunks = _tasks_results(executor, study, problem, setting, values, opts)
    for per_chunk in chunks:
        for v, arrays in enumerate(per_chunk):
            per_value[v].append(arrays)
        bar.update(1)
    bar.close()
    results = [aggregate(dict(enumerate(chunks)), study.n_chunks, study.ts) for chunks in per_value]
    result = SweepResult(setting=setting, values=values, results=results, scenario=problem.name,
                         samples=study.n_samples, seed=study.seed)
    if out is not None:
        write(result, out)
    return result


def check_folder(out, scenario: str, setting: str, *, replace: bool = False, flag: str = "out") -> None:
    """Refuse (one line naming the folder and the fix) to overwrite another sweep's files in
    ``out``: a ``sweep.json`` of another scenario or setting, or a ``sweep.json`` / ``sweep.png``
    that is no sweep's. A sweep of the same ``setting`` on the same ``scenario`` is a rerun and
    replaces them; ``replace`` replaces any."""
    out = pathlib.Path(out)
    present = [f for f in SWEEP_FILES if (out / f).exists()]
    if replace or not present:
        return
    try:
        old = json.loads((out / "sweep.json").read_text())
    except (OSError, ValueError):
        old = None
    if isinstance(old, dict) and "setting" in old and "scenario" in old:
        if old["scenario"] == scenario and old["setting"] == setting:
            return  # a rerun of the same sweep
        what = f"the sweep of {old['setting']} on {old['scenario']!r}"
    else:
        what = f"{' and '.join(present)} that jaxne cannot read as a sweep's"
    fail(flag, f"{out} already holds {what}; this sweep of {setting} on {scenario!r} would "
         "overwrite its sweep.json and sweep.png", "choose another --out, or delete "
         f"{out / 'sweep.json'} and {out / 'sweep.png'} yourself if they may go")


def write(result: SweepResult, out, *, provenance: dict | None = None, replace: bool = False) -> list[str]:
    """Write a sweep's ``result`` into the folder ``out``: ``sweep.json`` (the scenario, the
    setting, samples and seed, :meth:`SweepResult.rows` and ``provenance``) and ``sweep.png``
    (:func:`jaxne.figures.sweep_figure`). Returns the file names.

    Another sweep's files in ``out`` are never overwritten (:func:`check_folder`; ``replace``
    overwrites them), and the files are written under the folder's lock
    (:mod:`jaxne.io._lock`), as Monte Carlo writes its own: a run writing into ``out`` at the
    same time is refused."""
    from .figures._plots import sweep_figure

    out = output_folder(out, "out")
    config = f"sweep {result.scenario} {result.setting}"
    with folder_lock(out, config=config):
        check_folder(out, result.scenario, result.setting, replace=replace)
        atomic_write_json(out / "sweep.json", {"written_by": "jaxne sweep", "scenario": result.scenario,
                                               "setting": result.setting, "samples": result.samples,
                                               "seed": result.seed, "rows": result.rows(),
                                               "provenance": provenance})
        sweep_figure([result], out / "sweep.png", name=result.scenario)
    return list(SWEEP_FILES)


def _tasks_results(executor, study, problem, setting: str, values: list, opts: StudyOptions):
    """Each chunk's per-value arrays, computed as tasks of ``executor``, in chunk order."""
    futures = [executor.submit(run_sweep_task, task)
               for task in sweep_tasks(study, problem, setting, values, opts)]
    try:
        for k, future in enumerate(futures):
            try:
                yield future.result()
            except JaxneError:
                raise
            except Exception as exc:
                fail("executor", f"the task of chunk {k} failed ({type(exc).__name__}: {exc})",
                     "run the sweep again (a sweep keeps no chunk files)")
    finally:
        for future in futures:
            future.cancel()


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
