"""``jaxne tune`` as a computation: :func:`compute` returns a :class:`TuneStudy` and writes
nothing (:func:`jaxne.tune.write` puts it on disk, :meth:`TuneStudy.table` is what the command
line prints)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from ..dynamics import Gains
from ..equilibrium import _theory as theory
from ..io._provenance import Phases
from ._options import TuneOptions, options_from
from ._pareto import check_count, pareto
from ._sensitivity import sensitivity
from ._table import table
from ._train import TuneResult, tune

if TYPE_CHECKING:
    from .._problem import Problem

__all__ = ["TuneStudy", "compute"]


@dataclasses.dataclass(frozen=True)
class TuneStudy:
    """What :func:`compute` found: the ``problem``, the :class:`jaxne.tune.TuneResult`
    (``result``; its ``evaluation["theory"]`` carries Theorem 1's note), the
    :func:`jaxne.tune.sensitivity` dict (``sensitivity``, or ``None``), the
    :func:`jaxne.tune.pareto` front (``pareto``, or ``None``), Theorem 1's sufficient gains
    (``theory_gains``, ``None`` when the bounds give none) and the note that says why
    (``theory_note``), and the wall time per phase (``phases``). A study built from a saved
    ``sensitivity.json`` alone (``TuneStudy(sensitivity=...)``) is what :meth:`table` needs to
    print that table."""

    problem: Problem | None = None
    result: TuneResult | None = None
    sensitivity: dict | None = None
    pareto: dict | None = None
    theory_gains: Gains | None = None
    theory_note: str | None = None
    phases: Phases | None = None

    def table(self) -> str:
        """What ``jaxne tune`` prints of this study, in markdown: the sensitivity table (when
        it holds one), then the peak-control limit and the held-out loss, time to 1e-3 and peak
        control of the paper's, Theorem 1's and the tuned gains (when it holds a tuning
        result). (``jaxne.tune.table(study)``, the earlier spelling, still works.)"""
        return table(self)


def compute(problem, options: TuneOptions | None = None, *, key=0, with_sensitivity: bool = False,
            pareto_k: int | None = None, progress: bool = True, phases: Phases | None = None,
            **fields) -> TuneStudy:
    """Everything ``jaxne tune`` computes, writing and printing nothing: Theorem 1's gains,
    the sensitivities (``with_sensitivity``), :func:`jaxne.tune.tune` (Theorem 1's gains scored
    alongside) and a Pareto front of ``pareto_k`` limits (when given).

    ``options`` (a :class:`jaxne.tune.TuneOptions`) or its fields as keywords, as for
    :func:`jaxne.tune.tune`; ``key`` the seed; ``phases`` (a
    :class:`jaxne.io._provenance.Phases`, default a new one) times the sensitivity, the
    tuning (its compilation apart) and the Pareto runs.
    """
    opts = options_from(options, fields)
    if pareto_k:  # every argument before the first rollout (None or 0: no front)
        check_count(pareto_k, "pareto_k")
    phases = Phases() if phases is None else phases
    bounds = theory.gain_bounds(problem.game, problem.coalition_graphs, problem.global_graph)
    theory_gains, theory_note = theory.sufficient_gains(bounds, problem.gains)
    sens, front = None, None
    if with_sensitivity:
        with phases("sensitivity"):
            sens = sensitivity(problem, t1=opts.t1, samples=opts.heldout, key=key,
                               peak_limit=opts.peak_limit)
    with phases.compiling("tuning", "compilation"):
        res = tune(problem, opts, key=key, progress=progress, theory_gains=theory_gains)
    if theory_gains is None:
        res.evaluation["theory"] = {"heldout_loss": None, "time_to_1e-3": None,
                                    "peak_control": None, "note": theory_note}
    else:
        res.evaluation["theory"]["note"] = theory_note
    if pareto_k:
        with phases("pareto"):
            front = pareto(problem, pareto_k, options=opts, theory_gains=theory_gains, key=key,
                           progress=progress)
    return TuneStudy(problem, res, sens, front, theory_gains, theory_note, phases)
