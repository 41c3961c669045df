"""The executors ``jaxne montecarlo --executor SPEC`` names: a local process pool, a Dask
cluster on this machine, or a running Dask scheduler (``docs/architecture.md``).

From Python, pass any executor to :func:`jaxne.montecarlo.montecarlo` (``executor=``): these
specs only save a command-line user the few lines that start one.
"""

from __future__ import annotations

import contextlib
import multiprocessing

from ..errors import fail

__all__ = ["SPECS", "open_executor"]

#: the forms of ``--executor``
SPECS = ("processes:K", "dask-local:K", "dask://HOST:PORT")


def _workers(spec: str, text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 1024:
        fail("--executor", f"{spec!r}: the worker count must be an integer from 1 to 1024",
             f"pass {spec.split(':')[0]}:2")
    return int(text)


def _dask():
    try:
        import distributed
    except ImportError:
        fail("--executor", "Dask's distributed is not installed", "pip install 'jaxne[cluster]' "
             "(dask and distributed), or use --executor processes:K")
    return distributed


@contextlib.contextmanager
def open_executor(spec: str):
    """The executor ``spec`` names (one of :data:`SPECS`), closed (its workers stopped, a
    remote scheduler left running) when the block ends."""
    kind, _, rest = spec.partition(":")
    if kind == "processes":
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: a forked child inherits JAX's threads in whatever state they are
        with ProcessPoolExecutor(_workers(spec, rest),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
    elif kind == "dask-local":
        distributed = _dask()
        with distributed.LocalCluster(
                n_workers=_workers(spec, rest), threads_per_worker=1, processes=True,
                dashboard_address=None,  # pyright: ignore[reportArgumentType] - None: no dashboard
        ) as cluster, distributed.Client(cluster) as client:
            yield client
    elif kind in ("dask", "tcp") and rest.startswith("//"):
        distributed = _dask()
        address = "tcp:" + rest
        try:
            client = distributed.Client(address, timeout="30s")
        except OSError as exc:
            fail("--executor", f"cannot reach the Dask scheduler at {address} ({exc})",
                 "start it (dask scheduler; dask worker ADDRESS on each machine) or check the address")
        with client:
            yield client
    else:
        fail("--executor", f"unknown executor {spec!r}", f"use one of {', '.join(SPECS)}")
