"""Monte Carlo chunks as tasks for any executor (issue 34): a process pool, a Dask cluster, Slurm
array-style shares with no coordinator; and the folder lock on a shared filesystem.

Each study is compared with the in-process run bit for bit: a chunk is a pure function of the
problem, the settings, the key and its index, wherever it is computed."""

import concurrent.futures
import multiprocessing
import os
import pathlib
import signal
import socket
import time

import numpy as np
import pytest

import jaxne
from jaxne.batch._chunks import FIELDS
from jaxne.montecarlo import montecarlo
from jaxne.scenarios import load

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"
ROOT = str(pathlib.Path(__file__).resolve().parents[1])
ARGS = dict(chunk=1, t1=0.3, progress=False)  # 8 samples: 8 chunks, 8 tasks


@pytest.fixture(scope="module")
def reference():
    """The in-process run every executor must reproduce."""
    return montecarlo(load(TINY), 8, 5, **ARGS)


def _identical(a, b):
    for f in FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    assert a.stats == b.stats


def test_process_pool_executor_is_identical_to_the_in_process_run(reference, tmp_path):
    """8 chunks as tasks of a spawned process pool (one worker: another process, which is what
    matters; the slow Dask test runs two); the tasks rebuild the problem from its scenario file,
    and the aggregate equals the in-process run bit for bit. A task whose chunk file exists is
    not run again (a retry or a straggler writes nothing new)."""
    sc = load(TINY)
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        res = montecarlo(sc, 8, 5, out=tmp_path, executor=pool, **ARGS)
        _identical(reference, res)
        first = tmp_path / "chunks" / "chunk_00000.npz"
        before = first.stat()
        from jaxne.batch._options import StudyOptions
        from jaxne.batch._study import prepare
        from jaxne.batch._tasks import run_task, tasks_for

        study = prepare(sc, 8, 5, StudyOptions(**ARGS))
        task = tasks_for(study, [0], tmp_path / "chunks", study.meta(), StudyOptions(**ARGS))[0]
        assert pool.submit(run_task, task).result() == str(first)
        assert first.stat().st_mtime_ns == before.st_mtime_ns
    with pytest.raises(jaxne.JaxneError, match="out: an executor's tasks write their chunks"):
        montecarlo(sc, 8, 5, executor=pool, **ARGS)


def test_a_worker_with_another_problem_refuses_to_write(tmp_path):
    """A task whose rebuilt study hashes differently from the caller's (here: the problem was
    changed after loading) is refused on the worker, naming both hashes; nothing is written."""
    sc = load(TINY)
    changed = sc.replace(x0=sc.x0 + 0.01)
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        with pytest.raises(jaxne.JaxneError, match="executor: the study rebuilt on this worker"):
            montecarlo(changed, 2, 5, out=tmp_path, executor=pool, **ARGS)
    assert list((tmp_path / "chunks").glob("chunk_*.npz")) == []


def _cli(capsys, *args):
    """``jaxne montecarlo`` on the tiny scenario, in this process: (exit code, stdout, stderr)."""
    from jaxne.cli import main

    code = main(["montecarlo", str(TINY), "--samples", "8", "--seed", "5", "--chunk", "1", "--t1", "0.3",
                 "--quiet", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_chunks_of_shares_with_no_coordinator_then_resume(reference, tmp_path, capsys):
    """Two --chunks-of shares run one after the other with no coordinator (a Slurm array's
    tasks): the first writes its chunks and says to aggregate later; the second writes the rest
    and aggregates; both results equal the in-process run."""
    out = tmp_path / "mc"
    code, stdout, err = _cli(capsys, "--chunks-of", "0/2", "--out", str(out))
    assert code == 0 and "process 0: my chunks are written; run again with --resume" in stdout, err
    names = sorted(p.name for p in (out / "chunks").glob("chunk_*.npz"))
    assert names == [f"chunk_{k:05d}.npz" for k in (0, 2, 4, 6)]
    code, stdout, err = _cli(capsys, "--chunks-of", "1/2", "--out", str(out))
    assert code == 0 and "8 samples" in stdout, err
    again = montecarlo(load(TINY), 8, 5, out=out, resume=True, **ARGS)
    _identical(reference, again)
    code, _, err = _cli(capsys, "--chunks-of", "2/2", "--out", str(tmp_path / "x"))
    assert code == 2 and "--chunks-of: expected I/P with 0 <= I < P" in err
    code, _, err = _cli(capsys, "--chunks-of", "0/2", "--executor", "processes:2", "--out", str(out))
    assert code == 2 and "--chunks-of: cannot be combined with --executor" in err


def test_another_hosts_lock_is_kept_until_its_timeout(tmp_path, monkeypatch):
    """A lock from another host (a shared filesystem) is never taken over while it is fresh,
    whatever its pid; once its holder has not refreshed it for the timeout it is stale."""
    import json

    from jaxne.io._lock import PREFIX, folder_lock

    lock = tmp_path / f"{PREFIX}0"
    lock.write_text(json.dumps({"pid": 1, "host": "another-host.invalid", "process_index": 0,
                                "process_count": 1, "config": "other", "started": "then"}))
    monkeypatch.setenv("JAXNE_LOCK_TIMEOUT", "120")
    with pytest.raises(jaxne.JaxneError, match="locked by another jaxne montecarlo.*another-host"):
        with folder_lock(tmp_path, config="mine"):
            pass
    old = time.time() - 121
    os.utime(lock, (old, old))
    with folder_lock(tmp_path, config="mine"):
        assert json.loads(lock.read_text())["host"] == socket.gethostname()
    assert not lock.exists()


def test_the_lock_is_refreshed_while_held(tmp_path, monkeypatch):
    """The holder touches its lock (a heartbeat other hosts read) every tenth of the timeout."""
    from jaxne.io._lock import PREFIX, folder_lock

    monkeypatch.setenv("JAXNE_LOCK_TIMEOUT", "10")
    with folder_lock(tmp_path, config="mine"):
        lock = tmp_path / f"{PREFIX}0"
        old = time.time() - 100
        os.utime(lock, (old, old))
        time.sleep(1.5)
        assert time.time() - lock.stat().st_mtime < 5


@pytest.mark.slow
def test_dask_local_cluster_identical_and_survives_a_killed_worker(reference, tmp_path):
    """8 chunks on a Dask LocalCluster of 2 worker processes: identical to the in-process run.
    Then again with one worker's process killed by pid after the first chunk arrives: the
    engine reruns its task elsewhere, and the results are still identical."""
    distributed = pytest.importorskip("distributed")
    sc = load(TINY)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        _identical(reference, montecarlo(sc, 8, 5, out=tmp_path / "a", executor=client, **ARGS))
        pids = client.run(os.getpid)
        killed = []

        def kill_one(k, arrays):
            if not killed:
                busy = [w for w, ts in client.processing().items() if ts] or list(pids)
                killed.append(pids[busy[0]])
                os.kill(pids[busy[0]], signal.SIGKILL)

        res = montecarlo(sc, 8, 5, out=tmp_path / "b", executor=client, on_chunk=kill_one, **ARGS)
        assert killed and killed[0] not in client.run(os.getpid).values()
        _identical(reference, res)


def test_a_sweep_as_tasks_is_identical_to_the_in_process_sweep():
    """sweep(executor=...): each chunk at every value is one task returning its arrays (no
    shared folder); the rows equal the in-process sweep's."""
    from jaxne.sweeps import sweep

    sc = load(TINY)
    args = dict(chunk=2, t1=0.3, progress=False)
    here = sweep(sc, "gains.alpha", [2.0, 4.0], 4, 5, **args)
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        there = sweep(sc, "gains.alpha", [2.0, 4.0], 4, 5, executor=pool, **args)
    for a, b in zip(here.results, there.results):
        _identical(a, b)
    assert here.rows() == there.rows()
