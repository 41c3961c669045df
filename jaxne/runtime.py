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

#: CPU devices per core that ``--cpu-devices`` may ask for (at least :data:`MIN_CPU_DEVICES`,
#: at most :data:`MAX_CPU_DEVICES` on any machine): a chunk is padded to a multiple of the
#: devices, so more devices than samples only repeat rollouts (2000 devices turn a chunk of 64
#: into 2000 rollouts), and JAX's CPU client crashes with very many (100000: a segfault).
CPU_DEVICES_PER_CORE = 8
MIN_CPU_DEVICES = 64
MAX_CPU_DEVICES = 1024


def max_cpu_devices() -> int:
    """The most CPU devices :func:`check_cpu_devices` allows on this machine."""
    return min(MAX_CPU_DEVICES, max(MIN_CPU_DEVICES, CPU_DEVICES_PER_CORE * (os.cpu_count() or 1)))


def check_cpu_devices(count, flag: str = "--cpu-devices") -> None:
    """Refuse a count of CPU devices below 1 or above :func:`max_cpu_devices`, in one line
    naming ``flag`` (``None``: one per core, always allowed)."""
    from .errors import fail

    if count is None:
        return
    if count < 1:
        fail(flag, f"must be at least 1, got {count}",
             f"pass {flag} N >= 1, or leave it out (one device per core)")
    top = max_cpu_devices()
    if count > top:
        fail(flag, f"{count} CPU devices is more than {top} ({CPU_DEVICES_PER_CORE} per core on "
             f"this machine's {os.cpu_count() or 1}, at least {MIN_CPU_DEVICES}, at most "
             f"{MAX_CPU_DEVICES}): each chunk would be padded to a multiple of {count} rollouts "
             "(repeats of its last sample), and JAX crashes with very many devices",
             f"pass {flag} N with N <= {top}, or leave it out (one device per core)")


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
