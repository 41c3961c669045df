"""What ``jaxne tune`` prints (:meth:`jaxne.tune.TuneStudy.table`): the sensitivity table,
the peak-control limit and the held-out scores of the paper's, Theorem 1's and the tuned gains,
and why a gain set that diverged on the fixed step may be too stiff for it."""

from __future__ import annotations

__all__ = ["table", "sensitivity_table", "stiffness_note"]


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


def table(study) -> str:
    """What ``jaxne tune`` prints of ``study``: the sensitivity table (when it holds one), then
    the peak-control limit and the held-out loss, time to 1e-3 and peak control of the paper's,
    Theorem 1's and the tuned gains (when it holds a tuning result), in markdown."""
    lines = [] if study.sensitivity is None else [sensitivity_table(study.sensitivity)]
    if study.result is not None:
        lines += _gains_table(study.result, study)
    return "\n".join(lines)
