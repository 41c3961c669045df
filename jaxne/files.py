"""Atomic file output: write to a temporary file in the same folder, then rename.

An interrupted run therefore never leaves a half-written file that looks complete.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import tempfile

from .errors import fail

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_json", "atomic_savefig", "json_ready",
           "output_folder", "readable"]


def readable(tmp) -> None:
    """Give a ``mkstemp`` file (created 0600) the usual permissions ``0666 & ~umask``."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        readable(tmp)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (non-finite floats become null)."""
    atomic_write_text(path, json.dumps(json_ready(obj), indent=2) + "\n")


def json_ready(obj):
    """``obj`` with arrays and numpy scalars as lists and floats, non-finite floats as ``None``."""
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if hasattr(obj, "tolist"):
        return json_ready(obj.tolist())
    if hasattr(obj, "item"):
        return json_ready(obj.item())
    return obj


@contextlib.contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` (same suffix) to write to; renamed onto ``path`` when
    the block ends without an exception, removed otherwise."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield tmp
        readable(tmp)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def atomic_savefig(fig, path, **kw) -> None:
    """``fig.savefig`` to a temporary file, then rename onto ``path``."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kw)


def output_folder(path, flag: str = "--out", *, create: bool = True) -> pathlib.Path:
    """``path`` as an output folder (created when ``create``; else only checked that it can be),
    or a one-line error naming ``flag``."""
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        fail(flag, f"{path} is a file, not a folder", "pass a folder (it is created if missing)")
    if not create:
        base = next((q for q in (path, *path.parents) if q.exists()), pathlib.Path("."))
        if not (base.is_dir() and os.access(base, os.W_OK | os.X_OK)):
            fail(flag, f"cannot create {path} ({base} is not a writable folder)",
                 "pass a folder you can write to")
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(flag, f"cannot create {path} ({exc.strerror})", "pass a folder you can write to")
    return path
