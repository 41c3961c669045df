"""How a batched study runs: :class:`StudyOptions`, what Monte Carlo and sweeps share beside
the problem, the sample count and the key (``docs/architecture.md``, the batch floor).

:func:`jaxne.montecarlo.montecarlo` and :func:`jaxne.sweeps.sweep` take a ``StudyOptions``,
or its field names as keywords (``montecarlo(problem, 64, 0, chunk=32, t1=10.0)``); the fields
are checked here, once, naming the field, the value and the fix.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import equinox as eqx
import numpy as np

from .._options import check_horizon
from ..errors import fail
from ._draws import MCConfig

if TYPE_CHECKING:
    from ..dynamics import Gains

__all__ = ["StudyOptions", "count"]


def count(value, field: str, fix: str) -> int:
    """``value`` as an int when it is a positive integer (not a bool); else refused naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        fail(field, f"must be a positive integer, got {value!r}", fix)
    return int(value)


def _horizon(t1):
    return None if t1 is None else check_horizon(t1, "t1", "pass --t1 T > 0")


def _process(value, field: str):
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))
                              or value < 0):
        fail(field, f"must be a non-negative integer or None, got {value!r}",
             f"pass {field}=None (from jax.process_{field.split('_')[1]}()) or an integer >= 0")


class StudyOptions(eqx.Module):
    """The settings of a batched study (Monte Carlo, sweeps), each checked on construction.

    ``chunk`` samples per vmapped rollout (cut to the sample count when wider); ``t1`` horizon
    (s; default the problem's); ``config`` the draws (:class:`jaxne.batch.MCConfig`, default the
    problem's ``sampling`` or ``MCConfig()``); ``gains`` (a :class:`jaxne.Gains`, default the
    problem's); ``devices`` (default every local device: the sample axis is sharded over them);
    ``progress`` (a bar over chunks with samples per second); ``process_index`` /
    ``process_count`` (Monte Carlo: default from ``jax.process_index()`` /
    ``jax.process_count()``: with several processes each runs its own chunks); ``overrides``
    (the ``--set`` values the problem was loaded with, recorded in the files' provenance).
    """

    chunk: int = 64
    t1: float | None = eqx.field(default=None, converter=_horizon)
    config: MCConfig | None = None
    gains: Gains | None = None
    devices: Iterable | None = None  # of jax devices
    progress: bool = True
    process_index: int | None = None
    process_count: int | None = None
    overrides: dict | None = None

    def __check_init__(self):
        count(self.chunk, "chunk", "pass --chunk C >= 1")
        if self.config is not None and not isinstance(self.config, MCConfig):
            fail("config", f"expected a jaxne.batch.MCConfig or None, got {type(self.config).__name__}",
                 "pass config=MCConfig(...)")
        if not isinstance(self.progress, bool):
            fail("progress", f"must be True or False, got {self.progress!r}", "pass progress=False")
        _process(self.process_index, "process_index")
        _process(self.process_count, "process_count")
        if self.overrides is not None and not isinstance(self.overrides, dict):
            fail("overrides", f"expected a dict or None, got {type(self.overrides).__name__}",
                 "pass the --set values as {key: value}")
