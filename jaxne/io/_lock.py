"""A lock on an output folder, so that two Monte Carlo runs never write into one at once.

:func:`folder_lock` creates ``FOLDER/.jaxne-lock.I`` (``I``: the process index of a
multi-process run, whose processes share the folder on purpose) with ``O_EXCL``, holding the
pid, host, process index and count, and the run's configuration hash. A second run is refused
with the holder's pid while the holder lives. A lock whose pid is dead on this host is stale
and taken over at once; a lock from another host (a shared filesystem: NFS, Lustre, GPFS) is
stale only when its holder has not refreshed it for :data:`TIMEOUT_S` seconds (the holder
touches it every tenth of that while it runs; set ``JAXNE_LOCK_TIMEOUT`` in seconds to change
it, on every host alike). Processes of one multi-process run (same hash and process count) share
the folder; any other live lock in it refuses the run.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import socket
import threading
import time

from ..errors import fail

__all__ = ["folder_lock", "holder_alive"]

PREFIX = ".jaxne-lock."

#: seconds after which another host's lock that its holder no longer refreshes is stale
TIMEOUT_S = 600.0


def timeout_s() -> float:
    """:data:`TIMEOUT_S`, or ``JAXNE_LOCK_TIMEOUT`` (seconds) when set."""
    try:
        value = float(os.environ.get("JAXNE_LOCK_TIMEOUT", TIMEOUT_S))
    except ValueError:
        fail("JAXNE_LOCK_TIMEOUT", f"must be a number of seconds, got "
             f"{os.environ['JAXNE_LOCK_TIMEOUT']!r}", "unset it, or set it to e.g. 600")
    return value if value > 0 else TIMEOUT_S


def holder_alive(record: dict, age: float = 0.0) -> bool:
    """Whether the process a lock record names may still run: on this host, whether a process
    with that pid exists; on another host, whether the lock was refreshed within
    :func:`timeout_s` (``age``: seconds since the lock file was last touched)."""
    if record.get("host") != socket.gethostname():
        return age < timeout_s()  # another machine: alive while it refreshes its lock
    try:
        os.kill(int(record["pid"]), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    except (KeyError, TypeError, ValueError):
        return False
    return True


def _age(path: pathlib.Path) -> float:
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return 0.0


def _refresh(path: pathlib.Path, stop: threading.Event) -> None:
    """Touch the lock ``path`` every tenth of the timeout until ``stop`` (a heartbeat that
    hosts sharing the folder read as "alive")."""
    while not stop.wait(max(1.0, timeout_s() / 10)):
        try:
            os.utime(path)
        except OSError:
            return


def _read(path: pathlib.Path) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _refuse(folder, path, record, why: str):
    who = (f"pid {record.get('pid')} on {record.get('host')}, process {record.get('process_index')} "
           f"of {record.get('process_count')}, started {record.get('started')}" if record
           else "that has just started")
    fail("out", f"{folder} is locked by another jaxne montecarlo ({who}) {why}",
         f"wait for it to finish or use another --out; if no such run is alive, delete {path}")


@contextlib.contextmanager
def folder_lock(folder, *, config: str, process_index: int = 0, process_count: int = 1):
    """Hold the lock of ``folder`` for the block (see the module docstring); yields the records
    of the live sibling processes of the same run that hold theirs."""
    folder = pathlib.Path(folder)
    me = {"pid": os.getpid(), "host": socket.gethostname(), "process_index": int(process_index),
          "process_count": int(process_count), "config": config,
          "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    path = folder / f"{PREFIX}{int(process_index)}"
    siblings = []
    for other in sorted(folder.glob(PREFIX + "*")):
        record = _read(other)
        if record is None or not holder_alive(record, _age(other)):
            if record is not None or time.time() - other.stat().st_mtime > 60:
                other.unlink(missing_ok=True)  # stale (or unreadable and old): its run is gone
            continue
        if other != path and (record.get("config") != config
                              or record.get("process_count") != me["process_count"]):
            _refuse(folder, other, record, "with other settings")
        if other != path:
            siblings.append(record)
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        record = _read(path) or {}
        _refuse(folder, path, record, f"as process {process_index}")
    with os.fdopen(fd, "w") as f:
        json.dump(me, f)
    stop = threading.Event()
    threading.Thread(target=_refresh, args=(path, stop), daemon=True).start()
    try:
        yield siblings
    finally:
        stop.set()
        record = _read(path)
        if record is not None and record.get("pid") == me["pid"] and record.get("host") == me["host"]:
            path.unlink(missing_ok=True)
