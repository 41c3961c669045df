"""``TuneOptions``: the numerical choices of one tuning run, checked once when they are made.

:func:`jaxne.tune.tune` (and :func:`jaxne.tune.compute`, :func:`jaxne.tune.pareto`) take a
:class:`TuneOptions`, or its field names as keywords (``tune(problem, steps=2, t1=1.0)``):
:func:`options_from` turns either into one checked object. The old keyword ``gains=`` (the
names to tune, which everywhere else in jaxne means a :class:`jaxne.Gains`) still works with
a ``DeprecationWarning`` and means ``params=``.

``Scoring``: how a gain set is scored on held-out samples (:func:`jaxne.tune.evaluate_gains`,
:func:`jaxne.tune.sensitivity`), given as keywords and checked the same way.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from typing import Any

import equinox as eqx
import numpy as np

from .._options import check_horizon, with_fields
from ..batch._chunks import as_key
from ..batch._draws import MCConfig
from ..dynamics import GAIN_NAMES
from ..errors import ValidationError, fail

__all__ = ["TuneOptions", "FIELDS", "options_from", "as_names", "check_tune_options", "Scoring",
           "SCORING_FIELDS", "scoring_from", "HELDOUT_OFFSET", "VALIDATION_OFFSET"]

#: Held-out sample indices start here, validation indices at ``VALIDATION_OFFSET``; training
#: indices count from 0 and never reach either.
HELDOUT_OFFSET = 1_000_000
VALIDATION_OFFSET = 2_000_000


# Any, not ``tuple | object``: it converts ``TuneOptions.params`` (a tuple once checked), and a
# converter's return type must be the field's
def as_names(names) -> Any:
    """``"alpha, sigma"`` or a list of names as a tuple of names (anything else as given, for
    the check to refuse)."""
    if isinstance(names, str):
        return tuple(s.strip() for s in names.split(",") if s.strip())
    if isinstance(names, (list, tuple)):
        return tuple(names)
    return names


def _as_seconds(t1):
    """``t1`` as a float when it is a valid horizon (else as given, for the check to name it)."""
    try:
        return check_horizon(t1)
    except ValidationError:
        return t1


class TuneOptions(eqx.Module):
    """The numerical choices of :func:`jaxne.tune.tune` (each recorded in ``settings``).

    ``steps`` optimiser steps; ``batch`` fresh random samples per step; ``t1`` the training and
    evaluation horizon (seconds); ``learning_rate`` the step length in log-gain space of
    :func:`jaxne.tune._train.default_optimizer`; ``clip`` (recorded for old callers, unused by
    the default optimiser); ``epsilon`` of the smooth sign ``tanh(e/epsilon)`` used in training;
    ``effort_weight``, ``peak_weight`` of the loss (:mod:`jaxne.tune._loss`); ``heldout`` and
    ``validation`` (``None``: as many as ``heldout``) sample counts; ``params`` the gains to
    tune (names, or ``"alpha,sigma"``; default all five); ``peak_limit`` ``U`` (``None``: the
    problem's gains' largest held-out peak control times ``1 + peak_slack``: a peak is a maximum
    sampled on the save grid, whose own resolution is far coarser than the default 0.1 %; a
    limit of exactly the problem's peak rejected every step of sparse-arms, seed 5, where sigma
    = 1.1 moved one validation sample's peak by +0.02 %); ``guard`` accept a step only when the
    exact-sgn validation loss does not rise; ``projection`` with the guard, project steps along
    the limit once one is rejected for the peak; ``global_budget`` with the guard, at most this
    many candidates for the coarse global phase before the gradient steps
    (:mod:`jaxne.tune._global`; 0: none). A bad value raises a
    :class:`jaxne.errors.ValidationError` naming ``tune.FIELD``, the value and the fix.
    """

    steps: int = 25
    batch: int = 4
    t1: float = eqx.field(default=30.0, converter=_as_seconds)
    learning_rate: float = 0.1
    clip: float = 1.0
    epsilon: float = 0.05
    effort_weight: float = 1e-2
    peak_weight: float = 100.0
    heldout: int = 4
    validation: int | None = None
    params: tuple = eqx.field(default=GAIN_NAMES, converter=as_names)
    peak_limit: float | None = None
    peak_slack: float = 1e-3
    guard: bool = True
    projection: bool = True
    global_budget: int = 40

    def __check_init__(self):
        check_tune_options(self)

    @property
    def validation_samples(self) -> int:
        """``validation``, or ``heldout`` when it is ``None``."""
        return self.heldout if self.validation is None else self.validation


def _count(v, low: int) -> bool:
    return bool(not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, np.integer)) and v >= low)


def _positive(v) -> bool:
    return (not isinstance(v, (bool, np.bool_)) and isinstance(v, numbers.Real)
            and math.isfinite(v) and float(v) > 0)


def _weight(v) -> bool:
    return (not isinstance(v, (bool, np.bool_)) and isinstance(v, numbers.Real)
            and math.isfinite(v) and float(v) >= 0)


def check_tune_options(o: TuneOptions, prefix: str = "tune") -> None:
    """Raise a :class:`jaxne.errors.ValidationError` naming ``prefix.field`` for a bad value."""
    check_horizon(o.t1, f"{prefix}.t1", "pass t1 > 0 (seconds)")
    for key, low in (("steps", 0), ("batch", 1), ("heldout", 1), ("global_budget", 0)):
        if not _count(getattr(o, key), low):
            fail(f"{prefix}.{key}", f"must be an integer of at least {low}, got {getattr(o, key)!r}",
                 f"pass an integer {key} >= {low}")
    if o.validation is not None and not _count(o.validation, 1):
        fail(f"{prefix}.validation", f"must be an integer of at least 1 or None, got {o.validation!r}",
             "pass validation=4, or None for as many as heldout")
    for key in ("learning_rate", "clip", "epsilon"):
        if not _positive(getattr(o, key)):
            fail(f"{prefix}.{key}", f"must be a finite positive number, got {getattr(o, key)!r}",
                 f"pass {key} > 0 (default {getattr(TuneOptions, key)})")
    for key in ("effort_weight", "peak_weight", "peak_slack"):
        if not _weight(getattr(o, key)):
            fail(f"{prefix}.{key}", f"must be a finite number >= 0, got {getattr(o, key)!r}",
                 f"pass {key} >= 0 (default {getattr(TuneOptions, key)})")
    if o.peak_limit is not None and not _positive(o.peak_limit):
        fail(f"{prefix}.peak_limit", f"must be a finite positive number or None, got {o.peak_limit!r}",
             "pass a positive peak_limit, or None for the problem's own held-out peak")
    for key in ("guard", "projection"):
        if not isinstance(getattr(o, key), (bool, np.bool_)):
            fail(f"{prefix}.{key}", f"must be True or False, got {getattr(o, key)!r}", f"pass {key}=True")
    names = o.params if isinstance(o.params, tuple) else ()
    bad = [k for k in names if k not in GAIN_NAMES]
    if bad or not names or len(set(names)) != len(names):
        given = list(o.params) if isinstance(o.params, tuple) else repr(o.params)
        fail(f"{prefix}.params", f"unknown, repeated or no parameter names {given} (unknown: {bad})",
             f"choose among the gains {list(GAIN_NAMES)}, e.g. params='alpha,beta,sigma'")


#: The field names of :class:`TuneOptions`, which tune and its callers accept as keywords.
FIELDS = tuple(f.name for f in dataclasses.fields(TuneOptions))


def options_from(options: TuneOptions | None, fields: dict, *, stacklevel: int = 3) -> TuneOptions:
    """``options`` (default :class:`TuneOptions`) with ``fields`` (TuneOptions field names)
    replaced (:func:`jaxne._options.with_fields`): how :func:`jaxne.tune.tune` reads
    ``tune(problem, steps=2, t1=1.0)``. ``gains=`` (the names to tune, the first release's
    spelling) warns and means ``params=``."""
    fields = dict(fields)
    if "gains" in fields:
        if "params" in fields:
            fail("tune.gains", "given together with params (gains= is the old name of params=)",
                 "pass params= only")
        warnings.warn("tune(gains=...) is deprecated: use params=... (the names of the gains to "
                      "tune; gains= means a jaxne.Gains elsewhere in jaxne)", DeprecationWarning,
                      stacklevel=stacklevel)
        fields["params"] = fields.pop("gains")
    return with_fields(options, fields, TuneOptions, "tune",
                       "tune(problem, steps=10, t1=20.0); a custom loss goes in loss=")


class Scoring(eqx.Module):
    """How gains are scored (:func:`jaxne.tune.evaluate_gains`): over ``[0, t1]`` (seconds), on
    ``samples`` samples with indices ``first, first + 1, ...`` (default the held-out ones, which
    training never draws) from the PRNG ``key`` (an int seed or a key) within ``config`` (an
    :class:`jaxne.batch.MCConfig`; ``None``: the problem's own ``sampling``), with the sgn
    ``sign`` (``"exact"``, or ``"tanh"``: the problem's smooth sign), the loss weights
    ``effort_weight`` and ``peak_weight``, and the peak limit ``peak_limit`` (``None``: the
    gains' own largest peak on these samples). A bad value raises a
    :class:`jaxne.errors.ValidationError` naming the field, the value and the fix."""

    t1: float = eqx.field(default=None, converter=_as_seconds)
    samples: int = 4
    key: Any = 0
    config: Any = None
    first: int = HELDOUT_OFFSET
    sign: str = "exact"
    effort_weight: float = 1e-2
    peak_weight: float = 100.0
    peak_limit: float | None = None

    def __check_init__(self):
        check_horizon(self.t1, "t1", "pass t1 > 0 (seconds)")
        if not _count(self.samples, 1):
            fail("samples", f"must be an integer of at least 1, got {self.samples!r}", "pass samples=4")
        if not _count(self.first, 0):
            fail("first", f"must be a sample index >= 0, got {self.first!r}",
                 f"pass first={HELDOUT_OFFSET} (the held-out samples)")
        if self.sign not in ("exact", "tanh"):
            fail("sign", f"must be 'exact' or 'tanh', got {self.sign!r}", "pass sign='exact'")
        for key in ("effort_weight", "peak_weight"):
            if not _weight(getattr(self, key)):
                fail(key, f"must be a finite number >= 0, got {getattr(self, key)!r}",
                     f"pass {key} >= 0 (default {getattr(Scoring, key)})")
        if self.peak_limit is not None and not _positive(self.peak_limit):
            fail("peak_limit", f"must be a finite positive number or None, got {self.peak_limit!r}",
                 "pass a positive peak_limit, or None for the gains' own largest peak")
        as_key(self.key)  # an integer seed or one PRNG key, else a line naming key
        if self.config is not None and not isinstance(self.config, MCConfig):
            fail("config", f"must be a jaxne.batch.MCConfig or None, got {type(self.config).__name__}",
                 "pass config=jaxne.batch.MCConfig(...), or None for the problem's own sampling")


#: The scoring keywords, as :func:`jaxne.tune.evaluate_gains` documents them.
SCORING_FIELDS = tuple(f.name for f in dataclasses.fields(Scoring))


def scoring_from(fields: dict, **defaults) -> Scoring:
    """The :class:`Scoring` of the keyword ``fields`` (``defaults`` fill what they leave out):
    an unknown name is refused naming it and the keywords there are, the values are checked
    by :class:`Scoring`."""
    unknown = sorted(set(fields) - set(SCORING_FIELDS))
    if unknown:
        fail(unknown[0], f"unknown keyword (given: {sorted(fields)})",
             f"use the scoring keywords {list(SCORING_FIELDS)}")
    return Scoring(**{**defaults, **fields})

