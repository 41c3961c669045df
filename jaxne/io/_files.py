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
import time
from typing import Any

from ..errors import fail

__all__ = ["RUN_MARKER", "atomic_path", "atomic_write_text", "atomic_write_json", "atomic_savefig",
           "check_replaceable", "folder_name", "json_ready", "output_folder", "readable",
           "staged_folder", "writable"]

#: The file every ``jaxne run`` writes into its folder: what says that the folder may be replaced
#: whole by a rerun (:func:`check_replaceable`).
RUN_MARKER = ".jaxne-run"

#: What a run folder may hold besides its figures: the files ``jaxne run`` writes, and the GIFs
#: ``jaxne animate`` writes beside them by default.
RUN_FILES = frozenset({RUN_MARKER, "summary.json", "trajectory.nc", "battlefield.gif",
                       "configurations.gif", "battlefield.png", "headings.png",
                       "local_multipliers.png", "coupling_multipliers.png", "error.png"})

#: What :func:`staged_folder` appends to a folder's name for its temporary folders, at most
#: (``.NAME.partial-XXXXXXXX``): a name must leave room for it within the file system's 255 bytes.
STAGED_EXTRA = len(".") + len(".partial-") + 8
NAME_BYTES = 255 - STAGED_EXTRA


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


def json_ready(obj) -> Any:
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
    folders), no control characters, at most :data:`NAME_BYTES` (237) bytes in UTF-8 (a
    file name's 255 bytes less what :func:`staged_folder` appends; counted in bytes, not
    characters: 80 three-byte characters are 240 bytes)."""
    bad = None
    if not isinstance(name, str) or not name:
        bad = "is empty"
    elif "/" in name or "\\" in name:
        bad = "contains a path separator (it would write outside --out)"
    elif name.startswith("."):
        bad = "starts with a dot ('..' would write outside --out; '.x' is hidden)"
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        bad = "contains control characters"
    elif _name_bytes(name) > NAME_BYTES:
        size = _name_bytes(name)
        bad = ("cannot be encoded as a file name" if size == float("inf") else
               f"is {size} bytes long in UTF-8 ({len(name)} characters); a folder's name may have "
               f"at most {NAME_BYTES} (the file system's 255, less the {STAGED_EXTRA} of jaxne's "
               "temporary '.NAME.partial-XXXXXXXX')")
    if bad:
        fail(field, f"{name!r} {bad}; each run is written to OUT/NAME/",
             "give the scenario a plain name, e.g. name = \"my-scenario\" (letters, digits, '-', '_', '.')")
    return name


def _name_bytes(name: str) -> float:
    """The length of ``name`` as the file system sees it (``inf`` when it cannot be encoded)."""
    try:
        return len(os.fsencode(name))
    except UnicodeError:
        return float("inf")


def _lock_holder(folder: pathlib.Path) -> tuple[pathlib.Path, dict] | None:
    """A lock file of :mod:`jaxne.io._lock` in ``folder`` whose holder may still run (an
    unreadable one counts while it is young, as the lock itself counts it), and its record."""
    from ._lock import PREFIX, holder_alive

    for path in sorted(folder.glob(PREFIX + "*")):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            record = None
        if not isinstance(record, dict):
            try:
                young = time.time() - path.stat().st_mtime <= 60
            except OSError:
                continue  # removed meanwhile: released
            if young:
                return path, {}
            continue
        if holder_alive(record):
            return path, record
    return None


def _run_summary(folder: pathlib.Path) -> dict | None:
    """``folder/summary.json`` when it is the summary of a ``jaxne run`` (its provenance names
    jaxne's version, or its ``trajectory_file`` is ``trajectory.nc``: folders written before
    :data:`RUN_MARKER` existed), else ``None``."""
    try:
        doc = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    prov = doc.get("provenance")
    if (isinstance(prov, dict) and "jaxne_version" in prov) or doc.get("trajectory_file") == "trajectory.nc":
        return doc
    return None


def _own_leftover(name: str, known) -> bool:
    """Whether ``name`` is a temporary of jaxne's own atomic writes of one of the ``known``
    files (``.summary.json.XXXX.tmp``, ``.error.XXXX.png``) or a released lock file."""
    from ._lock import PREFIX

    if name.startswith(PREFIX):
        return True
    return name.startswith(".") and any(name.startswith(f".{k}.") or name.startswith(
        f".{pathlib.Path(k).stem}.") for k in known)


def check_replaceable(folder, flag: str = "out") -> None:
    """Refuse, with one line naming ``folder`` and the fix, unless a run may replace ``folder``
    whole (:func:`staged_folder`): it is absent or empty, or a jaxne run folder (it holds
    :data:`RUN_MARKER`, or the ``summary.json`` of a ``jaxne run``) that no live jaxne process
    holds locked (:mod:`jaxne.io._lock`) and that holds only what jaxne writes there (its
    summary, trajectory, figures and GIFs). Anything else (a Monte Carlo study, a user's notes)
    would be deleted by the replacement, so it is never replaced."""
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        return  # absent (a file there is output_folder's refusal)
    fix = ("choose another --out, or another scenario name (--set scenario.name=NEW), or delete "
           f"{folder} yourself if what it holds may go")
    held = _lock_holder(folder)
    if held is not None:
        path, rec = held
        who = f"pid {rec.get('pid')} on {rec.get('host')}" if rec else "a process that has just started"
        fail(flag, f"{folder} is locked by a running jaxne process ({who}: {path.name}); a run "
             "would replace the folder whole", "wait for it to finish, or " + fix)
    entries = sorted(p.name for p in folder.iterdir())
    if not entries:
        return
    summary = _run_summary(folder)
    if RUN_MARKER not in entries and summary is None:
        fail(flag, f"{folder} exists and is not a jaxne run folder (no {RUN_MARKER} and no "
             "summary.json of a jaxne run in it); a run would replace it whole, deleting "
             f"{_listed(entries)}", fix)
    figures = (summary or {}).get("figures")
    known = set(RUN_FILES) | {f for f in (figures if isinstance(figures, list) else [])
                              if isinstance(f, str)}
    foreign = [n for n in entries if not ((n in known and (folder / n).is_file()
                                           and not (folder / n).is_symlink())
                                          or _own_leftover(n, known))]
    if foreign:
        fail(flag, f"{folder} is a jaxne run folder that also holds {_listed(foreign)}, which "
             "jaxne did not write; a rerun would replace the folder whole, deleting it",
             f"move {foreign[0]!r} out of {folder}, or " + fix)


def _listed(names) -> str:
    shown = ", ".join(repr(n) for n in names[:3])
    return shown + (f" and {len(names) - 3} more" if len(names) > 3 else "")


@contextlib.contextmanager
def staged_folder(final, check=None):
    """A fresh temporary folder beside ``final`` to write a whole result into; when the block
    ends without an exception it replaces ``final`` (an older ``final`` is moved aside, then
    deleted), otherwise it is deleted and ``final`` is left as it was. A reader therefore sees
    either the old result or the new one, never a mix. ``check`` (no arguments) is called just
    before ``final`` is replaced: it may refuse (raise), and ``final`` is left as it was."""
    final = pathlib.Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.partial-"))
    try:
        yield tmp
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp's folder is private (0700)
        if check is not None:
            check()  # e.g. a Monte Carlo run that started in final meanwhile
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
