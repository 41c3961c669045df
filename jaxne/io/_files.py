"""Atomic file output: write to a temporary file in the same folder, then rename.

An interrupted run therefore never leaves a half-written file that looks complete.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import shutil
import tempfile

from ..errors import fail

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_json", "atomic_savefig", "folder_name",
           "json_ready", "output_folder", "readable", "staged_folder", "writable"]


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


def writable(folder) -> bool:
    """Whether a file can be created in the existing ``folder`` (tried, not guessed from the
    permission bits: a read-only mount or an ACL says no even to root)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".jaxne-probe-")
    except OSError:
        return False
    os.close(fd)
    pathlib.Path(tmp).unlink(missing_ok=True)
    return True


def output_folder(path, flag: str = "--out", *, create: bool = True) -> pathlib.Path:
    """``path`` as an output folder (created when ``create``; else only checked that it can be),
    or a one-line error naming ``flag``."""
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        fail(flag, f"{path} is a file, not a folder", "pass a folder (it is created if missing)")
    base = next((q for q in (path, *path.parents) if q.exists()), pathlib.Path("."))
    if not base.is_dir():
        fail(flag, f"cannot create {path} ({base} is a file, not a folder)", "pass a folder path")
    if not writable(base):
        what = "cannot write to" if base == path else f"cannot create {path} in"
        fail(flag, f"{what} {base} (not writable)", "pass a folder you can write to")
    if not create:
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(flag, f"cannot create {path} ({exc.strerror})", "pass a folder you can write to")
    return path


def folder_name(name, field: str = "scenario.name") -> str:
    """``name`` if it is safe as one folder's name inside an output folder, else a one-line
    error: no path separators, not ``.`` or ``..``, no leading dot (jaxne's temporary
    folders), no control characters, at most 200 characters."""
    bad = None
    if not isinstance(name, str) or not name:
        bad = "is empty"
    elif "/" in name or "\\" in name:
        bad = "contains a path separator (it would write outside --out)"
    elif name.startswith("."):
        bad = "starts with a dot ('..' would write outside --out; '.x' is hidden)"
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        bad = "contains control characters"
    elif len(name) > 200:
        bad = f"is {len(name)} characters long"
    if bad:
        fail(field, f"{name!r} {bad}; each run is written to OUT/NAME/",
             "give the scenario a plain name, e.g. name = \"my-scenario\" (letters, digits, '-', '_', '.')")
    return name


@contextlib.contextmanager
def staged_folder(final):
    """A fresh temporary folder beside ``final`` to write a whole result into; when the block
    ends without an exception it replaces ``final`` (an older ``final`` is moved aside, then
    deleted), otherwise it is deleted and ``final`` is left as it was. A reader therefore sees
    either the old result or the new one, never a mix."""
    final = pathlib.Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.partial-"))
    try:
        yield tmp
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp's folder is private (0700)
        old = None
        if final.exists():
            old = pathlib.Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.old-"))
            os.replace(final, old / final.name)
        try:
            os.replace(tmp, final)
        except BaseException:
            if old is not None:  # put the old result back
                os.replace(old / final.name, final)
                old.rmdir()
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
