"""Up-front memory estimates: refuse a run whose saved output cannot fit before computing it.

A horizon of ``1e12`` s, a save interval of ``1e-9`` s or ``1e12`` Monte Carlo samples would
otherwise fail after minutes with a ``MemoryError`` (or take the machine down with it). The
verbs estimate the bytes their saved results need (:func:`check_fits`) and refuse, with the
number and the fix, any estimate above :data:`SHARE` of this machine's physical memory.
"""

from __future__ import annotations

import os

from .errors import fail

__all__ = ["SHARE", "check_fits", "check_saved_points", "gib", "physical_memory"]

#: the share of physical memory an estimate may take
SHARE = 0.5


def physical_memory() -> int | None:
    """This machine's physical memory in bytes (``None`` where the OS does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def gib(nbytes: float) -> str:
    """``nbytes`` as ``"373 GiB"`` (3 significant digits, the unit that suits)."""
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if nbytes >= size:
            return f"{nbytes / size:.3g} {unit}"
    return f"{nbytes / 2**10:.3g} KiB"


def check_fits(nbytes: float, field: str, what: str, fix: str, *, least: float | None = None,
               least_field: str = "problem size", least_what: str = "the least it must keep would",
               least_fix: str = "use a smaller problem, or a machine with more memory") -> None:
    """Raise a :class:`jaxne.errors.ValidationError` naming ``field`` when ``nbytes`` (the
    estimate for ``what``) exceeds :data:`SHARE` of :func:`physical_memory`, with ``fix``.

    ``least``: the bytes no change of what ``fix`` names can go below (``least_what``: e.g. the
    two save points every run keeps). When even that exceeds the share, ``fix`` would not help
    (a shorter horizon cannot shrink one save point of 100,000 agents' state, 320 GB): the
    error then names ``least_field`` and ``least_fix`` instead."""
    total = physical_memory()
    if total is None or nbytes <= SHARE * total:
        return
    if least is not None and least > SHARE * total:
        fail(least_field, f"{least_what} take about {gib(least)} of memory, more than {SHARE:.0%} "
             f"of this machine's {gib(total)}, whatever the horizon or the save interval ({what}: "
             f"{gib(nbytes)})", least_fix)
    fail(field, f"{what} needs about {gib(nbytes)} of memory, more than {SHARE:.0%} of this "
         f"machine's {gib(total)}", fix)


def check_saved_points(t1: float, every: float, floats_per_save: int) -> None:
    """Refuse a horizon whose saved points (``floats_per_save`` float64 numbers each, every
    ``every`` seconds over ``t1``) cannot fit in memory; when even the two points every run
    keeps (its start and its end) cannot, the error names the size of the state, not the
    horizon (``jaxne._options.check_saved_size`` with the right fix for a state too large)."""
    n = t1 / every + 1
    point = 8 * floats_per_save
    check_fits(8.0 * n * floats_per_save, "t1 / save_every",
               f"a horizon of {t1:g} s saved every {every:g} s ({n:.3g} save points of "
               f"{point} bytes)",
               "shorten t1, or save less often: raise save_every ([simulation] save_every in a "
               "scenario, SimulationOptions(save_every=...) in Python)",
               least=2.0 * point, least_field="problem size",
               least_what=f"the two save points every run keeps (its start and its end) of this "
               f"problem's state ({point} bytes each)",
               least_fix="simulate fewer agents (the loop keeps every agent's estimate of every "
               "action: n^2 r numbers per save point, 2.4e11 bytes for 100,000 agents of r = 3), "
               "or use a machine with more memory")
