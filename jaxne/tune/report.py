"""What ``jaxne tune`` writes: ``tuned_gains.json``, figures, and the console table."""

from __future__ import annotations

import pathlib

from ..equilibrium import _theory as theory
from ..figures._tuning import pareto_figure, sensitivity_figure, tuning_figures
from ..io._files import atomic_write_json
from ..io._provenance import Phases
from .pareto import pareto
from .sensitivity import sensitivity
from .train import tune

__all__ = ["tune_and_report"]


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


def tune_and_report(sc, out, *, steps, batch, t1, lr, heldout, seed, gains, peak_limit,
                    with_sensitivity: bool, pareto_k: int | None, progress: bool,
                    provenance: dict, phases: Phases | None = None) -> dict:
    """Tune ``sc`` (a :class:`jaxne.Problem`) and write everything ``jaxne tune`` promises;
    ``phases`` (started by the caller) adds the start and end time and the wall time of each
    phase to ``provenance``."""
    phases = Phases() if phases is None else phases
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bounds = theory.gain_bounds(sc.game, sc.coalition_graphs, sc.global_graph)
    theory_gains, theory_note = theory.sufficient_gains(bounds, sc.gains)
    figs, sens, front = [], None, None
    if with_sensitivity:
        with phases("sensitivity"):
            sens = sensitivity(sc, t1=t1, samples=heldout, key=seed, peak_limit=peak_limit)
        atomic_write_json(out / "sensitivity.json", sens)
        figs.append(sensitivity_figure(sens, out / "sensitivity.png", name=sc.name))
        print(sensitivity_table(sens))
    kw = dict(steps=steps, batch=batch, key=seed, t1=t1, learning_rate=lr, heldout=heldout,
              gains=gains, progress=progress)
    with phases.compiling("tuning", "compilation"):
        res = tune(sc, peak_limit=peak_limit, theory_gains=theory_gains, **kw)
    if theory_gains is None:
        res.evaluation["theory"] = {"heldout_loss": None, "time_to_1e-3": None,
                                    "peak_control": None, "note": theory_note}
    else:
        res.evaluation["theory"]["note"] = theory_note
    if pareto_k:
        with phases("pareto"):
            front = pareto(sc, pareto_k, theory_gains=theory_gains, **kw)
        atomic_write_json(out / "pareto.json", front)
        figs.append(pareto_figure(front, out / "pareto.png", name=sc.name))
    doc = {"scenario": sc.name, "gains": None if res.gains is None else res.gains.to_dict(),
           "evaluation": res.evaluation, "peak_limit": res.peak_limit, "sensitivity": sens,
           "rollouts_used": res.rollouts_used, "pareto": None if front is None else "pareto.json",
           "settings": res.settings, "history": res.history,
           "provenance": {**provenance, **phases.to_dict()}}
    atomic_write_json(out / "tuned_gains.json", doc)
    figs = tuning_figures(res.history, out, name=sc.name, peak_limit=res.peak_limit) + figs
    how = "the scenario gains' held-out peak" if peak_limit is None else "given"
    print(f"peak-control limit {res.peak_limit:.4g} ({how})")
    print("| gains | held-out loss | time to 1e-3 (s) | peak control |")
    print("|---|---|---|---|")
    for k in ("paper", "theory", "tuned"):
        ev = res.evaluation[k]
        none = "diverged" if ev.get("finite") is False else "n/a"
        print(f"| {k} | {_fmt(ev.get('heldout_loss'), none)} | {_fmt(ev.get('time_to_1e-3'), none)} | "
              f"{_fmt(ev.get('peak_control'), none)} |")
    if res.gains is None:
        print(f"no tuned gains: {res.evaluation['tuned']['note']}")
    else:
        print(f"tuned gains: {res.gains.to_dict()}")
    print(f"wrote {out / 'tuned_gains.json'}, " + ", ".join(figs))
    return doc
