"""Up-front memory estimates: refuse a run whose saved output cannot fit before computing it.

A horizon of ``1e12`` s, a save interval of ``1e-9`` s or ``1e12`` Monte Carlo samples would
otherwise fail after minutes with a ``MemoryError`` (or take the machine down with it). The
verbs estimate the bytes their saved results need (:func:`check_fits`) and refuse, with the
number and the fix, any estimate above :data:`SHARE` of this machine's physical memory.
"""

from __future__ import annotations

import os

from .errors import fail

__all__ = ["SHARE", "check_fits", "gib", "physical_memory"]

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


def check_fits(nbytes: float, field: str, what: str, fix: str) -> None:
    """Raise a :class:`jaxne.errors.ValidationError` naming ``field`` when ``nbytes`` (the
    estimate for ``what``) exceeds :data:`SHARE` of :func:`physical_memory`."""
    total = physical_memory()
    if total is None or nbytes <= SHARE * total:
        return
    fail(field, f"{what} needs about {gib(nbytes)} of memory, more than {SHARE:.0%} of this "
         f"machine's {gib(total)}", fix)
