"""What ran, where and how: the provenance block of ``summary.json`` and of each result file.

:func:`provenance` records the fully resolved problem (the merged scenario as TOML text, after
``extends`` and ``--set``), jaxne's version and git commit (when the package sits in a git
checkout), the versions of the libraries the numbers depend on, the devices, the command line,
the start and end time and the wall time of each phase (:class:`Phases`).
"""

from __future__ import annotations

import contextlib
import datetime
import importlib.metadata
import pathlib
import platform
import subprocess
import sys
import time

from ._files import json_ready

__all__ = ["Phases", "git_commit", "provenance", "resolved_toml"]

_LIBRARIES = ("jax", "jaxlib", "diffrax", "equinox", "optax", "cvxpy", "clarabel", "numpy", "scipy",
              "xarray", "matplotlib")


_COMPILE_SECONDS = [0.0]
_LISTENING = []


def _listen() -> None:
    """Count JAX's tracing, lowering and compilation time (once per process)."""
    if _LISTENING:
        return
    import jax.monitoring

    def on_event(event: str, duration_secs: float, **kwargs) -> None:
        if event.startswith("/jax/core/compile/"):
            _COMPILE_SECONDS[0] += duration_secs

    jax.monitoring.register_event_duration_secs_listener(on_event)
    _LISTENING.append(True)


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


class Phases:
    """Wall time per named phase: ``with phases("oracle"): ...``; ``start``/``end`` times."""

    def __init__(self):
        _listen()
        self.start, self.end, self.seconds = _now(), None, {}

    @contextlib.contextmanager
    def __call__(self, name: str):
        t = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = round(self.seconds.get(name, 0.0) + time.perf_counter() - t, 3)
            self.end = _now()

    @contextlib.contextmanager
    def compiling(self, name: str, compile_name: str):
        """Like ``phases(name)``, with JAX's tracing and compilation inside it counted apart as
        ``compile_name`` (from ``jax.monitoring``'s compile events)."""
        before = _COMPILE_SECONDS[0]
        with self(name):
            yield
        spent = _COMPILE_SECONDS[0] - before
        self.seconds[compile_name] = round(self.seconds.get(compile_name, 0.0) + spent, 3)
        self.seconds[name] = round(max(self.seconds[name] - spent, 0.0), 3)

    def to_dict(self) -> dict:
        """``start_time``, ``end_time`` (ISO 8601, UTC) and ``wall_time_s_per_phase``."""
        return {"start_time": self.start, "end_time": self.end or _now(),
                "wall_time_s_per_phase": dict(self.seconds)}


def git_commit() -> str | None:
    """The commit of the checkout jaxne is imported from (``-dirty`` when it has changes), or
    ``None`` for an installed package."""
    here = pathlib.Path(__file__).resolve().parent.parent
    if not (here / ".git").exists():
        return None
    try:
        rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return (rev + ("-dirty" if dirty else "")) or None


def resolved_toml(problem) -> str | None:
    """The problem's resolved scenario tables as TOML text (``None`` when not from TOML); a
    ``python`` kind's ``build`` path is made absolute."""
    import tomli_w

    if not problem.config:
        return None
    config = json_ready(problem.config)
    meta, src = config.get("scenario", {}), problem.source or {}
    if meta.get("kind") == "python" and src.get("file") and ":" in str(meta.get("build", "")):
        # the build file relative to the scenario file: made absolute, so that the text loads
        # from anywhere (jaxne.scenarios.loads)
        file, fn = str(meta["build"]).rsplit(":", 1)
        meta["build"] = f"{(pathlib.Path(src['file']).parent / file).resolve()}:{fn}"
    return tomli_w.dumps(config)


def provenance(problem, *, phases: Phases | None = None, overrides=None, argv=None) -> dict:
    """The provenance dict of a run of ``problem`` (JSON-ready)."""
    import jax

    from .._version import __version__

    versions = {}
    for lib in _LIBRARIES:
        try:
            versions[f"{lib}_version"] = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            versions[f"{lib}_version"] = None
    out = {
        "jaxne_version": __version__,
        "git_commit": git_commit(),
        **versions,
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "devices": [str(d) for d in jax.devices()],
        "jax_backend": jax.default_backend(),
        "command": " ".join(sys.argv if argv is None else argv),
        "overrides": dict(overrides or {}),
        "source": problem.source,
        "resolved_scenario": resolved_toml(problem),
    }
    if phases is not None:
        out.update(phases.to_dict())
    return out
