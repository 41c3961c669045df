"""Figures of a rollout: battlefield, headings, multipliers (the paper's Figs. 3-4), error.

Every figure has a title, axis labels with units, a legend, and one colour per swarm
(coalition): red and blue for the USV confrontation, a colour cycle otherwise. What is drawn
besides the trajectories (a box, centres, lines, coalition names) comes from the problem's
:class:`jaxne.Scene`. The backend is matplotlib's own choice (the CLI selects Agg).
"""

from __future__ import annotations

import pathlib

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import FormatStrFormatter, MaxNLocator

from ..io._files import atomic_savefig
from ..metrics import time_to

#: Resolution of every saved figure (dots per inch); docs/make_gallery.py lowers it.
DPI = 110

__all__ = ["COALITION_COLOURS", "battlefield", "error_plot", "finish", "montecarlo_figures", "plot_all",
           "sweep_figure"]

COALITION_COLOURS = ["#be1e2d", "#003366", "#316745", "#d08c00", "#6a3d9a"]


def _colour(game, a):
    return COALITION_COLOURS[int(game.coalition_index[a]) % len(COALITION_COLOURS)]


def _team(names, i):
    return names[i] if names and i < len(names) else f"coalition {i + 1}"


def _team_legend(ax, game, extra=(), names=None):
    handles = [Line2D([], [], color=COALITION_COLOURS[i % 5], label=_team(names, i))
               for i in range(game.num_coalitions)]
    ax.legend(handles=handles + list(extra), loc="best", fontsize=8)


def finish(fig, ax, path, *, xlabel, ylabel, title, legend=True):
    """Label, grid, legend, save atomically, close: the common end of every figure here."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    if legend:
        ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=DPI)
    plt.close(fig)


def _spread_labels(points, ax, *, near: float = 0.03, step: float = 7.0):
    """Offsets (points) for one label per point so that labels of points closer than ``near``
    of the plot's span do not sit on one another: each such neighbour moves one ``step`` up."""
    pts = np.asarray(points, dtype=float).reshape(len(points), -1)  # one coordinate (r = 1) too
    span = max(float(np.ptp(pts, axis=0).max(initial=0.0)), 1e-12)
    offsets, placed = [], []
    for p in pts:
        k = sum(1 for q in placed if np.linalg.norm(p - q) < near * span)
        offsets.append((3.0, 3.0 + step * k))
        placed.append(p)
    return offsets


def _readable_log(ax) -> None:
    """A log y axis whose limits span less than a decade has no labelled major tick: label the
    minor ones (call it once everything is drawn, reference lines included)."""
    lo, hi = ax.get_ylim()
    if lo > 0 and hi / lo < 10.0:
        ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%.3g"))
        ax.tick_params(axis="y", which="minor", labelsize=7)


def _name(game, a):
    return game.names[a] if game.names else f"agent {a}"


def battlefield(traj, game, path, *, x_star=None, scene=None, title="Battlefield"):
    """Trajectories in the plane, start (circle), end (square), NE (cross), and the scene's box,
    centres and lines (:class:`jaxne.Scene`). Agents of one coordinate (``r = 1``) are drawn
    against time instead (the NE's crosses at the last time)."""
    box = None if scene is None else scene.box
    centres = None if scene is None else scene.centres
    supply = None if scene is None else scene.lines
    names = None if scene is None else scene.coalition_names
    pos = np.asarray(traj.positions)
    line = pos.shape[-1] == 1  # one coordinate per agent: x[0] against time
    if line:
        ts = np.asarray(traj.ts, dtype=float)
        pos = np.stack([np.broadcast_to(ts[:, None], pos.shape[:2]), pos[..., 0]], axis=-1)
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    if box is not None:
        x0, x1, y0, y1 = box
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="-", lw=1.2,
                                   ec="0.4"))
    roles = None if scene is None else getattr(scene, "roles", None)
    marker = {"intruder": "^", "defender": "s"}
    ends = _spread_labels(pos[-1], ax)
    for a in range(game.n):
        c = _colour(game, a)
        m = marker.get(roles[a], "D") if roles else "s"
        ax.plot(pos[:, a, 0], pos[:, a, 1], color=c, lw=1.1, alpha=0.85)
        ax.plot(*pos[0, a], m if roles else "o", color=c, ms=5, mfc="white")
        ax.plot(*pos[-1, a], m, color=c, ms=6 if roles else 5)
        ax.annotate(_name(game, a), pos[-1, a], fontsize=6, xytext=ends[a], textcoords="offset points")
    if roles:
        extra = [Line2D([], [], ls="", marker=marker.get(r, "D"), color="k", label=f"{r} (end)")
                 for r in dict.fromkeys(roles)]
        extra.append(Line2D([], [], ls="", marker=marker.get(roles[0], "D"), mfc="white", mec="k",
                            label="start (hollow)"))
    else:
        extra = [Line2D([], [], ls="", marker="o", mfc="white", mec="k", label="start"),
                 Line2D([], [], ls="", marker="s", color="k", label="end")]
    if x_star is not None:
        xs = np.asarray(x_star)
        ax.plot(*((np.full(len(xs), pos[-1, 0, 0]), xs[:, 0]) if line else (xs[:, 0], xs[:, 1])),
                "x", color="k", ms=7, mew=1.5)
        extra.append(Line2D([], [], ls="", marker="x", color="k", label="NE (oracle)"))
    if centres is not None:
        for i, c in enumerate(centres):
            ax.plot(*c, "*", ms=15, color=COALITION_COLOURS[i], mec="k")
        extra.append(Line2D([], [], ls="", marker="*", ms=10, color="0.5", mec="k",
                            label="command centre"))
    if supply is not None:
        for i, (line, front) in enumerate(supply):
            ax.axvline(line, color=COALITION_COLOURS[i], ls="--", lw=1)
            ax.axvline(front, color=COALITION_COLOURS[i], ls=":", lw=1)
        extra += [Line2D([], [], color="0.3", ls="--", label="supply line"),
                  Line2D([], [], color="0.3", ls=":", label="limit on the swarm's mean x (coupling)")]
    if line:
        ax.set_xlabel("time (s)")
        ax.set_ylabel("x[0] (the one coordinate)")
    else:
        ax.set_xlabel("x (m)" if box is not None else "x[0] (first coordinate)")
        ax.set_ylabel("y (m)" if box is not None else "x[1] (second coordinate)")
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    _team_legend(ax, game, extra, names)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=DPI)
    plt.close(fig)


def _time_series(ts, values, game, path, *, ylabel, title, log=False, hlines=(), names=None):
    fig, ax = plt.subplots(figsize=(8, 4.5))
    v = np.asarray(values).reshape(len(ts), game.n, -1)
    for a in range(game.n):
        for k in range(v.shape[2]):
            ax.plot(ts, v[:, a, k], color=_colour(game, a), lw=0.9, alpha=0.8)
    for y, lab in hlines:
        ax.axhline(y, color="0.4", ls=":", lw=1)
        ax.annotate(lab, (ts[0], y), fontsize=7, xytext=(2, 2), textcoords="offset points")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    _team_legend(ax, game, names=names)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=DPI)
    plt.close(fig)


def error_plot(ts, err, path, *, title, ylabel, levels=(1e-2, 1e-3)):
    """One curve on a log axis, with the ``levels`` (default 1e-2 and 1e-3) marked."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(ts, np.maximum(np.asarray(err), 1e-16), color="k", lw=1.2)
    for y in levels:
        ax.axhline(y, color="0.5", ls=":", lw=1)
        ax.annotate(f"{y:g}", (ts[-1], y), fontsize=8, ha="right", xytext=(0, 2),
                    textcoords="offset points")
    _readable_log(ax)
    finish(fig, ax, path, xlabel="time (s)", ylabel=ylabel, title=title, legend=False)


def plot_all(traj, game, out, *, x_star=None, scene=None, name="", cost_scale: float = 1.0) -> list[str]:
    """Write every figure of a run to ``out`` and return their file names.

    ``scene`` (:class:`jaxne.Scene`) adds the box, centres, lines and coalition names.
    The multipliers are drawn in the paper's units: the loop's ``omega`` and ``lambda`` divided
    by ``cost_scale`` (every cost is scaled by it, so are its multipliers; ``summary.json``
    reports them the same way), as the axis says.
    """
    out = pathlib.Path(out)
    ts = np.asarray(traj.ts)
    names = None if scene is None else scene.coalition_names
    files = []
    what = "trajectories in the plane" if game.r >= 2 else "the one coordinate over time"
    battlefield(traj, game, out / "battlefield.png", x_star=x_star, scene=scene,
                title=f"{name}: {what}" if name else what.capitalize())
    files.append("battlefield.png")
    if scene is not None and scene.heading is not None:
        _time_series(ts, np.rad2deg(np.asarray(traj.x[..., scene.heading])), game,
                     out / "headings.png",
                     ylabel="heading phi (deg)", title=f"{name}: heading angles", names=names)
        files.append("headings.png")
    if game.q:
        per = "" if cost_scale == 1.0 else f" / c, c = cost_scale = {cost_scale:g} (the paper's units)"
        _time_series(ts, np.asarray(traj.local_multipliers) / cost_scale, game, out / "local_multipliers.png",
                     ylabel="omega_ij" + per,
                     title=f"{name}: multipliers of the local (box) constraints", names=names)
        files.append("local_multipliers.png")
    if game.p:
        per = "" if cost_scale == 1.0 else f" / c, c = cost_scale = {cost_scale:g} (the paper's units)"
        _time_series(ts, np.asarray(traj.coupling_multipliers) / cost_scale, game,
                     out / "coupling_multipliers.png", ylabel="P+(lambda_ij)" + per,
                     title=f"{name}: multipliers of the coupling (supply-line) constraints",
                     names=names)
        files.append("coupling_multipliers.png")
    if x_star is not None:
        error_plot(ts, traj.error_to(x_star), out / "error.png",
                   title=f"{name}: distance to the oracle's NE",
                   ylabel="||x(t) - x*|| / ||x(0) - x*||")
    else:
        x = np.asarray(traj.x).reshape(len(ts), -1)
        error_plot(ts, np.linalg.norm(x, axis=1) / max(np.linalg.norm(x[0]), 1e-300),
                   out / "error.png", ylabel="||x(t)|| / ||x(0)||", levels=(),
                   title=f"{name}: state size (no NE to compare with: the game is not monotone)")
    files.append("error.png")
    return files


def montecarlo_figures(result, out, *, name="") -> list[str]:
    """Fan chart of the relative error (median, 25-75 % and 5-95 % bands) and histograms."""
    out = pathlib.Path(out)
    ts, err = np.asarray(result.ts), np.asarray(result.error)
    ok = np.asarray(result.finite)
    e = np.maximum(err[ok], 1e-16)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if len(e):
        q = np.quantile(e, [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
        ax.fill_between(ts, q[0], q[4], color="#003366", alpha=0.15, label="5-95 %")
        ax.fill_between(ts, q[1], q[3], color="#003366", alpha=0.3, label="25-75 %")
        ax.plot(ts, q[2], color="#003366", lw=1.5, label="median")
    else:
        ax.text(0.5, 0.5, "no finite sample", transform=ax.transAxes, ha="center", va="center")
    ax.set_yscale("log")
    for y in (1e-2, 1e-3):
        ax.axhline(y, color="0.5", ls=":", lw=1)
    _readable_log(ax)
    finish(fig, ax, out / "mc_fan_chart.png", xlabel="time (s)",
            ylabel="||x(t) - x*|| / ||x(0) - x*||",
            title=f"{name}: relative error over {len(err)} samples ({int((~ok).sum())} non-finite)",
           legend=bool(len(e)))

    t3 = time_to(ts, err, 1e-3)
    panels = [
        ("final relative error (log10)", np.log10(np.maximum(err[:, -1], 1e-16))),
        (f"time to 1e-3 (s); never: {np.mean(~np.isfinite(t3)):.0%}", t3[np.isfinite(t3)]),
        ("peak control ||u_a|| (N or N m)", np.asarray(result.peak_u).reshape(-1)),
        ("integrated effort int sum ||u||^2 dt (log10)", np.log10(np.maximum(result.effort[:, -1], 1e-300))),
        ("final d_hat (max over agents)", np.asarray(result.d_hat).max(axis=1)),
        ("final ||mu_hat - mu|| (max over agents)", np.asarray(result.mu_error).max(axis=1)),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, (title, v) in zip(axes.ravel(), panels):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        if len(v):
            ax.hist(v, bins=min(30, max(5, len(v) // 4)), color="#003366", alpha=0.8)
            ax.xaxis.set_major_locator(MaxNLocator(3))  # a narrow spread: few labels, no offset
            ax.xaxis.set_major_formatter(FormatStrFormatter("%.6g"))
        else:
            ax.text(0.5, 0.5, "no sample has a value\n(e.g. none reached 1e-3 by t1)", ha="center",
                    va="center", transform=ax.transAxes, fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("samples", fontsize=8)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts are whole numbers
    fig.suptitle(f"{name}: Monte Carlo over {len(err)} disturbance and plant samples")
    fig.tight_layout()
    atomic_savefig(fig, out / "mc_histograms.png", dpi=DPI)
    plt.close(fig)
    return ["mc_fan_chart.png", "mc_histograms.png"]


def sweep_figure(sweeps, path, *, name="", labels=None) -> str:
    """One column per swept setting: the final relative error (median and 10-90 % band over
    samples, log scale) and the median time to 1e-2 (none drawn where half the samples or more
    never get there) against the setting. ``sweeps``: :class:`jaxne.sweeps.SweepResult` objects,
    or ``{setting: rows}`` as :meth:`~jaxne.sweeps.SweepResult.rows` writes them (re-plotting a
    saved study)."""
    if isinstance(sweeps, dict):
        items = list(sweeps.items())
    else:
        items = [(sw.setting, sw.rows()) for sw in sweeps]
    fig, axes = plt.subplots(2, len(items), figsize=(max(3.6 * len(items), 6.0), 6.4),
                             squeeze=False)
    for j, (setting, rows) in enumerate(items):
        x = np.array([float(np.ravel(r["value"])[0]) for r in rows])
        big = lambda v: np.inf if v is None else v  # noqa: E731 - non-finite samples
        lo, med, hi = (np.array([big(r[k]) for r in rows]) for k in
                       ("final_error_q10", "final_error_median", "final_error_q90"))
        top, bottom = axes[0, j], axes[1, j]
        shown = np.isfinite(med)
        top.fill_between(x, np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, 1e3),
                         color="#003366", alpha=0.2, label="10-90 %")
        top.plot(x[shown], med[shown], "o-", color="#003366", label="median")
        for xi in x[~shown]:
            top.axvline(xi, color="#be1e2d", ls="--", lw=1)
        if not shown.any():
            top.text(0.5, 0.5, "every value: the median\nsample turned non-finite", ha="center",
                     va="center", transform=top.transAxes, fontsize=9)
        top.set_yscale("log")
        top.axhline(1e-2, color="0.5", ls=":", lw=1)
        span = (x.min() - 0.05 * np.ptp(x), x.max() + 0.05 * np.ptp(x)) if np.ptp(x) > 0 else None
        label = (labels or {}).get(setting, setting)
        top.set_title(label, fontsize=9)
        top.set_ylabel("final relative error")
        top.grid(alpha=0.3, which="both")
        if j == 0:
            top.legend(fontsize=8)
        t2 = np.array([np.nan if r["time_to_1e-2_median"] is None else r["time_to_1e-2_median"]
                       for r in rows])
        bottom.plot(x, t2, "s-", color="#316745")
        for xi, r in zip(x, rows):
            if r["time_to_1e-2_median"] is None:
                bottom.axvline(xi, color="#be1e2d", ls="--", lw=1)
        if not np.any(np.isfinite(t2)):
            bottom.text(0.5, 0.5, "no value's median\nreaches 1e-2 by t1", ha="center",
                        va="center", transform=bottom.transAxes, fontsize=9)
            bottom.set_yticks([])
        bottom.set_xlabel(label, fontsize=9)
        bottom.set_ylabel("time to 1e-2 (s, median)")
        bottom.grid(alpha=0.3)
        if x.min() > 0 and x.max() / x.min() > 20:
            top.set_xscale("log")
            bottom.set_xscale("log")
        elif span is not None:
            top.set_xlim(*span)
            bottom.set_xlim(*span)
    fig.suptitle(f"{name}: final error and time to 1e-2 against each setting\n(red dashes: "
                 "the median never gets below 1e-2, or the samples turn non-finite)", fontsize=9)
    fig.tight_layout()
    atomic_savefig(fig, pathlib.Path(path), dpi=DPI)
    plt.close(fig)
    return pathlib.Path(path).name
