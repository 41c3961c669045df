"""One chunk of a Monte Carlo study as a task for any executor (Dask, submitit, Ray,
``concurrent.futures``): :class:`ChunkTask` carries what a worker needs to rebuild the study,
:func:`run_task` computes the chunk and writes its file atomically into the shared folder.

Why this works on a task engine: a chunk is a pure function of the problem, the settings, the
key and its index (each sample is drawn from ``fold_in(key, index)``), and its file records the
run's configuration hash. A worker rebuilds the problem from its scenario (the resolved TOML
tables and, for ``kind = "python"``, the build file beside it) or, for a problem built in
Python, from the pickled problem; it refuses to write when its rebuilt study hashes
differently from the caller's (other code or files on that machine). A retried or duplicated
task writes the same arrays under the same name, so engine retries and stragglers are harmless.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any

from ..errors import fail
from ._chunks import save_chunk
from ._options import StudyOptions
from ._study import Study, prepare

__all__ = ["ChunkTask", "SweepTask", "chunk_path", "run_sweep_task", "run_task", "sweep_tasks",
           "tasks_for"]

#: studies already set up in this worker process, by configuration hash (one compilation each)
_STUDIES: dict[str, tuple[Study, Any]] = {}  # (study, what build made beside it)


def chunk_path(folder, k: int) -> pathlib.Path:
    """The file of chunk ``k`` in the chunk folder ``folder``."""
    return pathlib.Path(folder) / f"chunk_{k:05d}.npz"


@dataclasses.dataclass(frozen=True)
class ChunkTask:
    """Chunk ``index`` of a study, to be written into the folder ``chunks``: the problem as its
    scenario tables and source (``config``, ``source``, ``name``) or, when it has none, itself
    (``problem``); ``n_samples``, ``key`` (the key's words) and ``options`` (devices and the
    progress bar left to the worker); ``meta``, what every chunk file of the run records."""

    index: int
    chunks: str
    n_samples: int
    key: object
    options: StudyOptions
    meta: dict
    config: dict | None = None
    source: dict | None = None
    name: str = ""
    problem: object = None

    def __call__(self) -> str:
        """:func:`run_task` of this task."""
        return run_task(self)


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """Chunk ``index`` of a sweep of ``setting`` over ``values``: the problem carried as in
    :class:`ChunkTask`; ``config`` is the caller's configuration hash of the study at the
    first value. Its arrays come back as the task's result (a sweep keeps no chunk files)."""

    index: int
    setting: str
    values: list
    n_samples: int
    key: object
    options: StudyOptions
    config_hash: str
    scenario: dict


def _carried(pr) -> dict:
    """How a task carries the problem ``pr``: its scenario tables and source when it was loaded
    from a file (rebuilt on the worker), else the problem itself (pickled)."""
    if pr.config is not None and pr.source is not None and pr.source.get("file"):
        return {"config": pr.config, "source": pr.source, "name": pr.name, "problem": None}
    return {"config": None, "source": None, "name": pr.name, "problem": pr}


def _key(study: Study):
    return study.key if study.seed is None else study.seed  # as the caller gave it


def tasks_for(study: Study, indices, chunks, meta: dict, options: StudyOptions) -> list[ChunkTask]:
    """The tasks of the chunks ``indices`` of ``study`` (set up by the caller)."""
    opts = dataclasses.replace(options, devices=None, progress=False)
    return [ChunkTask(int(k), str(chunks), study.n_samples, _key(study), opts, meta,
                      **_carried(study.problem)) for k in indices]


def sweep_tasks(study: Study, problem, setting: str, values: list, options: StudyOptions) -> list:
    """One :class:`SweepTask` per chunk of the sweep whose first-value study is ``study``."""
    opts = dataclasses.replace(options, devices=None, progress=False)
    return [SweepTask(k, setting, list(values), study.n_samples, _key(study), opts,
                      study.meta()["config"], _carried(problem)) for k in range(study.n_chunks)]


def _problem(carried: dict):
    if carried["problem"] is not None:
        return carried["problem"]
    from ..scenarios import from_dict

    path = pathlib.Path(carried["source"]["file"])
    return from_dict(carried["config"], default_name=carried["name"], folder=path.parent, path=path)


def _study(carried: dict, config: str, build, what: str = "") -> tuple:
    """The study (and what ``build`` makes of the problem beside it) hashing to ``config``, set up
    once per worker process for each ``what`` (a sweep's setting and values); refused when this
    worker's rebuilt study hashes otherwise."""
    cache = f"{config} {what}"
    if cache not in _STUDIES:
        if not _STUDIES:  # this worker's first task: compile once per machine, as the CLI does
            from ..runtime import enable_compilation_cache

            enable_compilation_cache()
        study, extra = build(_problem(carried))
        mine = study.meta()["config"]
        if mine != config:
            where = carried["source"]["file"] if carried["source"] else "the pickled problem"
            fail("executor", f"the study rebuilt on this worker from {where} hashes to {mine}, "
                 f"the caller's to {config}: the problem was changed after loading, or the code "
                 "or files differ on this machine", "give the executor the problem as loaded "
                 "(settings through the options), with the same jaxne and files on every worker")
        _STUDIES.clear()  # one study per worker at a time: a new one frees the old
        _STUDIES[cache] = study, extra
    return _STUDIES[cache]


def run_task(task: ChunkTask) -> str:
    """Compute chunk ``task.index`` and write it (atomically) into ``task.chunks``; returns
    the file's path. A chunk file already there is left as it is (a retry, or a straggler)."""
    path = chunk_path(task.chunks, task.index)
    if path.exists():
        return str(path)
    carried = {"config": task.config, "source": task.source, "name": task.name,
               "problem": task.problem}
    study, _ = _study(carried, task.meta["config"],
                      lambda pr: (prepare(pr, task.n_samples, task.key, task.options), None))
    lo, hi = study.span(task.index)
    save_chunk(path, study.run(task.index),
               {**task.meta, "chunk_index": task.index, "samples": [lo, hi], "process": "task"})
    return str(path)


def run_sweep_task(task: SweepTask) -> list[dict]:
    """Chunk ``task.index`` of a sweep at every value: one dict of arrays per value."""
    from ._sweep import sweep_chunk, variants

    def build(pr):
        probs, stacked = variants(pr, task.setting, task.values)
        return prepare(probs[0], task.n_samples, task.key, task.options,
                       values=len(task.values)), stacked

    study, stacked = _study(task.scenario, task.config_hash, build,
                            f"sweep {task.setting} {task.values!r}")
    return sweep_chunk(study, task.index, stacked, len(task.values))
