"""What ``jaxne tune`` writes (:func:`write`: ``tuned_gains.json``, figures, ``sensitivity.json``,
``pareto.json``), from a :class:`jaxne.tune.TuneStudy` (what it prints is
:mod:`jaxne.tune._table`)."""

from __future__ import annotations

import pathlib

from ..errors import fail
from ..figures._tuning import pareto_figure, sensitivity_figure, tuning_figures
from ..io._files import atomic_write_json
from ..io._provenance import Phases
from ..io._provenance import provenance as make_provenance
from ._study import TuneStudy

__all__ = ["write", "wrote_line"]


def wrote_line(out, files: list[str]) -> str:
    """The line that ends ``jaxne tune``: ``tuned_gains.json``'s path and the figures."""
    return f"wrote {pathlib.Path(out) / files[0]}, " + ", ".join(f for f in files[1:] if f.endswith(".png"))


def write(study: TuneStudy, out, *, provenance: dict | None = None,
          phases: Phases | None = None) -> list[str]:
    """Write ``study`` into the folder ``out`` (made if missing): ``tuned_gains.json`` (the
    gains, evaluations, settings, history and ``provenance``, default
    :func:`jaxne.io.provenance` of the study's problem, with the start and end time and the wall
    time per phase of ``phases``, default the study's), ``tune_loss.png``, ``tune_gains.png``,
    and ``sensitivity.json``/``.png`` and ``pareto.json``/``.png`` when the study holds them.
    Prints nothing. **Returns:** the file names, ``tuned_gains.json`` and the figures first."""
    return _write(study, out, provenance, phases)[0]


def _write(study: TuneStudy, out, provenance, phases) -> tuple[list[str], dict]:
    """:func:`write`, and the ``tuned_gains.json`` document."""
    if study.result is None:
        fail("study.result", "this study holds no tuning result, so there is no tuned_gains.json "
             "to write", "write a study from jaxne.tune.compute")
    if study.problem is None:
        fail("study.problem", "this study holds no problem, so tuned_gains.json has no name or "
             "provenance to write", "write a study from jaxne.tune.compute")
    res, name = study.result, study.problem.name
    phases = (study.phases or Phases()) if phases is None else phases
    provenance = make_provenance(study.problem) if provenance is None else provenance
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs, data = [], []
    if study.sensitivity is not None:
        atomic_write_json(out / "sensitivity.json", study.sensitivity)
        figs.append(sensitivity_figure(study.sensitivity, out / "sensitivity.png", name=name))
        data.append("sensitivity.json")
    if study.pareto is not None:
        atomic_write_json(out / "pareto.json", study.pareto)
        figs.append(pareto_figure(study.pareto, out / "pareto.png", name=name))
        data.append("pareto.json")
    doc = {"scenario": name, "gains": None if res.gains is None else res.gains.to_dict(),
           "evaluation": res.evaluation, "peak_limit": res.peak_limit, "sensitivity": study.sensitivity,
           "rollouts_used": res.rollouts_used, "pareto": None if study.pareto is None else "pareto.json",
           "settings": res.settings, "history": res.history, "steps": res.steps,
           "provenance": {**provenance, **phases.to_dict()}}
    atomic_write_json(out / "tuned_gains.json", doc)
    figs = tuning_figures(res.history, out, name=name, peak_limit=res.peak_limit) + figs
    return ["tuned_gains.json", *figs, *data], doc
