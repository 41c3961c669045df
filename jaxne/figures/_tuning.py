"""Figures of tuning: loss and gains over the steps, sensitivities, the Pareto front."""

from __future__ import annotations

import pathlib

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..dynamics import GAIN_NAMES
from ._plots import COALITION_COLOURS, finish

__all__ = ["tuning_figures", "sensitivity_figure", "pareto_figure"]


def tuning_figures(history, out, *, name="", peak_limit=None) -> list[str]:
    """``tune_loss.png`` (minibatch loss, smooth sign; validation loss, exact sgn) and
    ``tune_gains.png`` (each gain over the steps, log axis)."""
    out = pathlib.Path(out)
    steps = [h["step"] for h in history]
    loss = [h["loss"] if np.isfinite(h["loss"]) else np.nan for h in history]
    skipped = [h["step"] for h in history if h.get("skipped")]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, loss, "o-", color="#003366", ms=3, label="minibatch loss (smooth sign)")
    val = [(h["step"], h["validation_loss"]) for h in history
           if h.get("validation_loss") and not h.get("rejected")]
    if val:
        ax.plot(*zip(*val), "s--", color="#316745", ms=3,
                label="validation loss after an accepted step (exact sgn)")
    bad = [(h["step"], h["validation_loss"]) for h in history
           if h.get("validation_loss") and h.get("rejected")]
    if bad:
        ax.plot(*zip(*bad), "x", color="#be1e2d", ms=6, ls="none",
                label="rejected proposal (validation loss rose or peak over the limit)")
    for s in skipped:
        ax.axvline(s, color="#be1e2d", ls=":", lw=1)
    if skipped:
        ax.plot([], [], color="#be1e2d", ls=":", label="skipped (non-finite)")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # steps are whole numbers
    finish(fig, ax, out / "tune_loss.png", xlabel="optimiser step", ylabel="loss (unitless)",
           title=f"{name}: tuning loss")
    fig, ax = plt.subplots(figsize=(7, 4))
    styles = ("o-", "s-", "^--", "d-", "v-")  # dashed gamma: it starts on top of alpha (both 3)
    for k, c, style in zip(GAIN_NAMES, COALITION_COLOURS, styles):
        ax.plot(steps, [h["gains"].get(k, 1.0) for h in history], style, ms=3, color=c, label=k)
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    finish(fig, ax, out / "tune_gains.png", xlabel="optimiser step", ylabel="gain value",
           title=f"{name}: gains during tuning (before each step)")
    return ["tune_loss.png", "tune_gains.png"]


def sensitivity_figure(sens: dict, path, *, name="") -> str:
    """Bars of ``d loss / d log p`` per parameter: forward mode (smooth sign) per part, and the
    exact-sgn central difference of the whole loss; a second panel with ``d log peak / d log p``."""
    params = sens["parameters"]
    central = next((k for k in sens if k.startswith("central_")), None)
    x = np.arange(len(params))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    w = 0.2
    for j, (part, colour) in enumerate(zip(("tracking", "effort", "peak"), COALITION_COLOURS)):
        ax.bar(x + (j - 1.5) * w, [sens["forward_smooth"][p][part] for p in params], w,
               color=colour, label=f"{part} (forward, smooth sign)")
    if central:
        ax.bar(x + 1.5 * w, [sens[central][p]["loss"] for p in params], w, color="#888888",
               label=f"whole loss ({central.replace('_', ' ')} difference)")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(x, params, rotation=30)
    ax.set_xlabel("parameter p")
    ax.set_ylabel("d loss / d log p")
    ax.set_title(f"{name}: loss sensitivity")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    bx.bar(x - 0.2, [sens["forward_smooth"][p]["log_peak"] for p in params], 0.4,
           color="#003366", label="forward, smooth sign")
    if central:
        bx.bar(x + 0.2, [sens[central][p]["log_peak"] for p in params], 0.4, color="#888888",
               label=central.replace("_", " ") + " difference")
    bx.axhline(0, color="k", lw=0.6)
    bx.set_xticks(x, params, rotation=30)
    finish(fig, bx, path, xlabel="parameter p", ylabel="d log(peak control) / d log p",
           title="peak-control elasticity")
    return pathlib.Path(path).name


def pareto_figure(front: dict, path, *, name="") -> str:
    """Held-out loss (tracking + effort) against held-out peak control: the tuned points (one
    per limit), each limit, the problem's gains and Theorem 1's (or why they are missing)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    pts = [p for p in front["points"] if p["heldout_loss"] is not None]
    if pts:
        ax.plot([p["peak_control"] for p in pts], [p["heldout_loss"] for p in pts], "o-",
                color="#003366", label="tuned under each limit", zorder=4)  # above the star
    for p in front["points"]:
        ax.axvline(p["peak_limit"], color="#003366", ls=":", lw=0.7)
    ax.plot([], [], color="#003366", ls=":", lw=0.7, label="peak limits")
    pa = front["paper"]
    ax.plot([pa["peak_control"]], [pa["heldout_loss"]], "*", ms=16, color="#be1e2d", alpha=0.6,
            label="problem's gains (paper)", zorder=3)
    th = front.get("theory")
    notes = []
    if th and th.get("heldout_loss") is not None:
        ax.plot([th["peak_control"]], [th["heldout_loss"]], "D", ms=8, color="#316745",
                label="Theorem 1's gains")
    else:
        notes.append("Theorem 1's gains not shown: " + ((th or {}).get("note") or
                                                         "no sufficient gains for this game"))
    missing = [p["factor"] for p in front["points"] if p["heldout_loss"] is None]
    if missing:
        notes.append(f"no gains met the limits x{', x'.join(f'{m:.2g}' for m in missing)}")
    if notes:
        ax.text(0.01, 0.01, "\n".join(notes), transform=ax.transAxes, fontsize=7, va="bottom",
                wrap=True)
    ax.set_xscale("log")
    ax.set_yscale("log")
    finish(fig, ax, path, xlabel="held-out peak control (largest ||u_a||, plant units)",
           ylabel="held-out loss (tracking + effort)", title=f"{name}: loss against peak control")
    return pathlib.Path(path).name
