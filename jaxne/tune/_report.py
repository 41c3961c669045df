"""What ``jaxne tune`` writes (:func:`write`: ``tuned_gains.json``, figures, ``sensitivity.json``,
``pareto.json``) and prints (:func:`table`), from a :class:`jaxne.tune.TuneStudy`; and
:func:`tune_and_report`, the three in one, kept for old callers."""

from __future__ import annotations

import pathlib

from ..errors import fail
from ..figures._tuning import pareto_figure, sensitivity_figure, tuning_figures
from ..io._files import atomic_write_json
from ..io._provenance import Phases
from ..io._provenance import provenance as make_provenance
from ._options import TuneOptions
from ._study import TuneStudy, compute

__all__ = ["write", "table", "wrote_line", "sensitivity_table", "stiffness_note", "tune_and_report"]


def _fmt(v, none="n/a"):
    return none if v is None else f"{v:.4g}"


def sensitivity_table(sens: dict) -> str:
    """A markdown table of :func:`jaxne.tune.sensitivity`'s result."""
    central = next((k for k in sens if k.startswith("central_")), None)
    head = ("| p | value | d loss (fwd) | d tracking | d effort | d peak part | d log peak |"
            + (f" d loss ({central[8:]} central) |" if central else ""))
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for p in sens["parameters"]:
        f = sens["forward_smooth"][p]
        row = (f"| {p} | {sens['values'][p]:.4g} | {f['loss']:+.3g} | {f['tracking']:+.3g} | "
               f"{f['effort']:+.3g} | {f['peak']:+.3g} | {f['log_peak']:+.3g} |")
        rows.append(row + (f" {sens[central][p]['loss']:+.3g} |" if central else ""))
    return "\n".join(rows)


def stiffness_note(gains, problem) -> str | None:
    """Why a gain set that diverges on the fixed step may be too stiff for it, not wrong:
    the fastest linear rate the gains set (``alpha``; ``beta`` times the largest coalition
    Laplacian eigenvalue; ``kappa`` times the global digraph's), against Heun's stability
    limit ``dt < 2 / rate`` on a real eigenvalue. ``None`` when the step is within it."""
    import numpy as np

    if gains is None or problem is None:
        return None
    dt = float(problem.options.dt)
    radius = lambda G: float(np.max(np.abs(np.linalg.eigvals(G.laplacian()))))  # noqa: E731
    lam_c = max(radius(G) for G in problem.coalition_graphs)
    rates = {"alpha": (gains.alpha, gains.alpha), "beta": (gains.beta, gains.beta * lam_c),
             "kappa": (gains.kappa, gains.kappa * radius(problem.global_graph))}
    name, (value, rate) = max(rates.items(), key=lambda kv: kv[1][1])
    limit = 2.0 / rate
    if dt <= limit:
        return None
    step = 10.0 ** np.floor(np.log10(limit / 2))
    return (f"{name} = {value:.4g} makes its block about {rate:.3g}/s fast: explicit Heun is "
            f"stable only for dt < 2/{rate:.3g} = {limit:.2g} s, and tuning evaluates every gain "
            f"set at dt = {dt:g}. The step is the cause, not the gains: these were not run at a "
            f"step they allow (try them with jaxne run --set simulation.dt={step:g})")


def _gains_table(res, study=None) -> list[str]:
    """The peak limit, the held-out scores of the paper's, Theorem 1's and the tuned gains; a
    gain set that diverged because the fixed step is too long for it says so."""
    how = "the scenario gains' held-out peak" if res.settings["peak_limit_default"] else "given"
    lines = [f"peak-control limit {res.peak_limit:.4g} ({how})",
             "| gains | held-out loss | time to 1e-3 (s) | peak control |", "|---|---|---|---|"]
    notes = []
    for k in ("paper", "theory", "tuned"):
        ev = res.evaluation[k]
        none = "diverged" if ev.get("finite") is False else "n/a"
        if none == "diverged" and study is not None:
            gains = {"paper": getattr(study.problem, "gains", None), "theory": study.theory_gains,
                     "tuned": res.gains}[k]
            stiff = stiffness_note(gains, study.problem)
            if stiff:
                none = "diverged (step too long)"
                notes.append(f"{k} gains diverged: {stiff}")
        lines.append(f"| {k} | {_fmt(ev.get('heldout_loss'), none)} | "
                     f"{_fmt(ev.get('time_to_1e-3'), none)} | {_fmt(ev.get('peak_control'), none)} |")
    lines += notes
    if res.gains is None:
        lines.append(f"no tuned gains: {res.evaluation['tuned']['note']}")
    else:
        lines.append(f"tuned gains: {res.gains.to_dict()}")
    return lines


def table(study: TuneStudy) -> str:
    """What ``jaxne tune`` prints of ``study``: the sensitivity table (when it holds one), then
    the peak-control limit and the held-out loss, time to 1e-3 and peak control of the paper's,
    Theorem 1's and the tuned gains (when it holds a tuning result), in markdown."""
    lines = [] if study.sensitivity is None else [sensitivity_table(study.sensitivity)]
    if study.result is not None:
        lines += _gains_table(study.result, study)
    return "\n".join(lines)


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


def tune_and_report(sc, out, *, steps, batch, t1, lr, heldout, seed, gains, peak_limit,
                    with_sensitivity: bool, pareto_k: int | None, progress: bool,
                    provenance: dict, phases: Phases | None = None) -> dict:
    """Tune ``sc`` (a :class:`jaxne.Problem`), write everything ``jaxne tune`` promises and
    print its table: :func:`jaxne.tune.compute`, :func:`write` and :func:`table` in one, kept
    with the first release's arguments (``lr`` is ``learning_rate``, ``seed`` the key, ``gains``
    the names to tune: ``params``). ``phases`` (started by the caller) adds the start and end
    time and the wall time of each phase to ``provenance``. **Returns:** the
    ``tuned_gains.json`` document."""
    opts = TuneOptions(steps=steps, batch=batch, t1=t1, learning_rate=lr, heldout=heldout,
                       params=gains, peak_limit=peak_limit)
    study = compute(sc, opts, key=seed, with_sensitivity=with_sensitivity, pareto_k=pareto_k,
                    progress=progress, phases=phases)
    files, doc = _write(study, out, provenance, phases)
    print(table(study))
    print(wrote_line(out, files))
    return doc
