"""Process-wide JAX settings the command line applies (a library import changes none of them).

- :func:`use_all_cpu_cores`: one CPU device per core, so Monte Carlo shards its samples;
- :func:`enable_compilation_cache`: JAX's persistent compilation cache on disk, so a second
  ``jaxne run`` of the same problem skips most of XLA's compilation (measured on 2 cores: a
  one-second ``jaxne run usv-monotone`` from 17.8 s to 13.6-14.0 s of wall time, the rest
  being tracing, the oracle and the figures). The rollout itself is not kept: diffrax checks
  ``SaveAt(ts)`` with ``eqx.error_if``, a host callback, and JAX does not cache programs with
  host callbacks (``EQX_ON_ERROR=nan`` lifts that, at the price of equinox's error semantics:
  measured 11.4 s instead of 14.5 s). The folder is ``$JAXNE_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxne/xla``,
  else ``~/.cache/jaxne/xla``; ``JAXNE_NO_COMPILATION_CACHE=1`` turns it off.
"""

from __future__ import annotations

import os
import pathlib

import jax

__all__ = ["use_all_cpu_cores"]


def use_all_cpu_cores(count: int | None = None) -> None:
    """Expose ``count`` (default: one per core) CPU devices; a no-op when the user set
    ``XLA_FLAGS=--xla_force_host_platform_device_count`` or JAX has started."""
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    try:
        jax.config.update("jax_num_cpu_devices", int(count or os.cpu_count() or 1))
    except Exception:  # noqa: BLE001 - older JAX, or backends already initialised
        pass


def cache_dir() -> pathlib.Path:
    """Where compiled programs are kept (see the module docstring)."""
    if os.environ.get("JAXNE_CACHE_DIR"):
        return pathlib.Path(os.environ["JAXNE_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
    return pathlib.Path(base) / "jaxne" / "xla"


def enable_compilation_cache(path=None) -> pathlib.Path | None:
    """Turn on JAX's persistent compilation cache in ``path`` (default :func:`cache_dir`).

    Every compiled program is kept, however quick its compilation. Returns the folder, or
    ``None`` when ``JAXNE_NO_COMPILATION_CACHE`` is set or the folder cannot be created
    (the run then simply compiles as usual).
    """
    if os.environ.get("JAXNE_NO_COMPILATION_CACHE"):
        return None
    folder = pathlib.Path(path) if path is not None else cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
