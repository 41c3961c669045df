"""The paper's three figures of Section V, drawn in its layout from a saved run of the USV
confrontation (``jaxne plot RUN --paper``; ``docs/figures/paper_figures.py``).

``coalition-ne-el-usv.tex`` has three figures there, all one IEEE column (3.5 in) wide, each
with sub-figures side by side; its ``\\includegraphics`` are empty, so this is what they would
hold. This project numbers them as the published version does (NOTES.md: the graphs are
Fig. 2):

- ``paper_fig2_graphs`` (``\\label{ch5_USV_graphs}``): (a) the red swarm's graph
  ``G_1``, (b) the blue swarm's ``G_2`` (undirected, nodes 1 2 3 over 6 5 4), (c) the digraph
  ``G_bar`` of all twelve (red 1..6 over blue 6..1, arrows as the file reads them);
- ``paper_fig3_results`` (``ch5_USVResults``): (a) the position trajectories of all USVs,
  (b) their heading angles;
- ``paper_fig4_multipliers`` (``ch5_Constraints``): (a) the multipliers of the local
  constraints, (b) those of the coupling constraints (in the paper's units, over ``cost_scale``).

Everything comes from the run's files: the trajectory, the scene, the resolved scenario that
``summary.json`` records (the graphs); nothing is simulated. The style is the ``paper`` one
(:mod:`jaxne.figures._style`): 8-pt text, Okabe-Ito colours, no titles (the caption is LaTeX's).
"""

from __future__ import annotations

import json
import pathlib
import tomllib
from typing import cast

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from ..errors import fail
from ..io._files import atomic_savefig, output_folder
from ._style import get_style, save, using

__all__ = ["PAPER_FIGURES", "paper_figures"]

#: The file stems, in the paper's order.
PAPER_FIGURES = ("paper_fig2_graphs", "paper_fig3_results", "paper_fig4_multipliers")


def _save(fig, path, st) -> None:
    save(fig, path, st, lambda *a, **kw: atomic_savefig(*a, **kw))


def _graphs(folder: pathlib.Path) -> dict:
    """The ``[graphs]`` table of the run's resolved scenario (``summary.json``'s provenance)."""
    fix = "re-run jaxne run on a usv-confrontation scenario (usv-paper, usv-monotone) to record it"
    try:
        summary = json.loads((folder / "summary.json").read_text())
        text = summary["provenance"]["resolved_scenario"]
        tables = tomllib.loads(text)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        fail("result", f"{folder}/summary.json records no resolved scenario ({type(exc).__name__})", fix)
    graphs = tables.get("graphs")
    if not isinstance(graphs, dict) or not {"red", "blue", "global"} <= set(graphs):
        fail("result", f"{folder}: the resolved scenario has no [graphs] table with red, blue and "
             "global (not a USV confrontation)", fix)
    return graphs


def _node(ax, xy, text, colour, st, r=0.32):
    ax.add_patch(Circle(xy, r, color=colour, zorder=3))
    ax.text(*xy, text, ha="center", va="center", color="white", fontsize=st.font,
            fontweight="bold", zorder=4)


def _edge(ax, p, q, colour, st, arrow=False, r=0.32):
    p, q = np.asarray(p, float), np.asarray(q, float)
    d = (q - p) / max(np.linalg.norm(q - p), 1e-9)
    a, b = p + r * d, q - r * d
    if arrow:
        ax.annotate("", xy=b, xytext=a, arrowprops=dict(arrowstyle="-|>", color=colour,
                                                        lw=st.line * 1.2, mutation_scale=7,
                                                        shrinkA=0, shrinkB=0), zorder=2)
    else:
        ax.plot(*zip(a, b), color=colour, lw=st.line * 1.4, zorder=2)


def _swarm_graph(ax, edges, colour, st, label):
    """Nodes 1 2 3 over 6 5 4 (the paper's layout), undirected edges."""
    at = {1: (0, 1.5), 2: (2, 1.5), 3: (4, 1.5), 6: (0, 0), 5: (2, 0), 4: (4, 0)}
    for p, q in edges:
        _edge(ax, at[int(p)], at[int(q)], colour, st)
    for k, xy in at.items():
        _node(ax, xy, str(k), colour, st)
    ax.text(2, -0.9, label, ha="center", va="center", fontsize=st.font)
    ax.set_xlim(-0.6, 4.6)
    ax.set_ylim(-1.25, 2.0)


def _global_graph(ax, arrows, red, blue, arrow_colour, st, label):
    """Red 1..6 on top, blue 6..1 below (the paper's layout), one arrow per entry."""
    at = {f"R{k}": (2 * (k - 1), 1.5) for k in range(1, 7)}
    at.update({f"B{k}": (2 * (6 - k), 0) for k in range(1, 7)})
    for p, q in arrows:
        _edge(ax, at[str(p)], at[str(q)], arrow_colour, st, arrow=True)
    for k, xy in at.items():
        _node(ax, xy, k[1:], red if k[0] == "R" else blue, st)
    ax.text(5, -0.9, label, ha="center", va="center", fontsize=st.font)
    ax.set_xlim(-0.6, 10.6)
    ax.set_ylim(-1.25, 2.0)


def _sublabel(ax, xlabel, text):
    """The sub-figure's letter under its x label (inside the layout, unlike a free text)."""
    ax.set_xlabel(f"{xlabel}\n{text}")


def _thousands(v):
    """``(v / 10**k, k)`` with ``k`` a multiple of 3 that keeps the ticks' digits short."""
    top = float(np.nanmax(np.abs(v))) if np.size(v) else 0.0
    k = int(3 * np.floor(np.log10(top) / 3)) if top >= 1e3 else 0
    return v / 10.0**k, k


def paper_figures(loaded, folder, out=None, *, format: str = "pdf", dpi: float | None = None) -> list[str]:
    """Draw the paper's Figs. 2-4 (module docstring) of the saved USV run in ``folder``
    (``loaded``: what :func:`jaxne.figures._replot.load_result` read there) into ``out``
    (default: the run's folder) as ``format`` (pdf; png or svg also) files, each one column
    wide. **Returns:** the file names. Raises a one-line error for a run that is not a USV
    confrontation (no battlefield, headings or graphs to draw)."""
    st = get_style("paper", format=format, dpi=dpi)
    folder = pathlib.Path(folder)
    traj, game, x_star, scene, name, cost_scale = loaded
    if scene is None or scene.box is None or scene.heading is None or game.r < 3:
        fail("result", f"{folder} is not a run of the USV confrontation (its scene has no "
             "battlefield or heading): the paper's figures are of that scenario",
             "pass a folder jaxne run wrote for usv-paper or usv-monotone, or use jaxne plot "
             "--style paper for any run")
    graphs = _graphs(folder)
    target = output_folder(out or folder)
    files = [f"{stem}{st.suffix()}" for stem in PAPER_FIGURES]
    with using(st):
        _fig_graphs(graphs, target / files[0], st)
        _fig_results(traj, game, x_star, scene, target / files[1], st)
        _fig_multipliers(traj, game, scene, cost_scale, target / files[2], st)
    return files


def _fig_graphs(graphs, path, st) -> None:
    """Fig. 2: the two swarms' graphs over the digraph of all."""
    red, blue, green = st.colour(0), st.colour(1), st.colour(2)
    fig = plt.figure(figsize=(st.width, 2.5), layout="constrained")
    top, bottom = cast(np.ndarray, fig.subfigures(2, 1, height_ratios=[1.0, 1.05]))  # an array of two
    axa, axb = top.subplots(1, 2)
    _swarm_graph(axa, graphs["red"], red, st, "(a)")
    _swarm_graph(axb, graphs["blue"], blue, st, "(b)")
    axc = bottom.subplots()
    _global_graph(axc, graphs["global"], red, blue, green, st, "(c)")
    for ax in (axa, axb, axc):
        ax.set_aspect("equal")
        ax.axis("off")
    _save(fig, path, st)


def _fig_results(traj, game, x_star, scene, path, st) -> None:
    """Fig. 3: (a) positions in the battlefield, (b) headings."""
    from ._plots import _team_handles, draw_headings, draw_plane, symbol

    ts = np.asarray(traj.ts)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(st.width, 2.05), layout="constrained")
    pos = np.asarray(traj.positions, dtype=float)
    extra = draw_plane(ax1, pos, game, st, x_star=x_star, scene=scene, short=True)
    x0, x1, y0, y1 = scene.box
    ax1.set_box_aspect((y1 - y0) / (x1 - x0))
    lab = game.labels
    if lab.units[0] == lab.units[1] == "m":  # 8-pt ticks on a 1.6-in panel: km, not "-1000"
        from matplotlib.ticker import FuncFormatter

        km = FuncFormatter(lambda v, _: f"{v / 1000:g}".replace("-", "\N{MINUS SIGN}"))
        ax1.xaxis.set_major_formatter(km)
        ax1.yaxis.set_major_formatter(km)
        units = ("km", "km")
    else:
        units = lab.units[:2]
    _sublabel(ax1, f"{symbol(lab.coordinates[0], st)} ({units[0]})", "(a)")
    ax1.set_ylabel(f"{symbol(lab.coordinates[1], st)} ({units[1]})")
    ax1.set_xticks([x0, 0.5 * (x0 + x1), x1])
    ax1.set_yticks([y0, 0.5 * (y0 + y1), y1])
    draw_headings(ax2, ts, traj.x, game, scene.heading, st)
    _sublabel(ax2, "time (s)", "(b)")
    ax2.set_ylabel(f"{symbol(lab.coordinates[scene.heading], st)} (deg)")
    keep = [h for h in extra if h.get_label() in ("start", "NE", "centre")]
    fig.legend(handles=_team_handles(game, scene.coalition_names, st) + keep,
               loc="outside upper center", ncol=5, fontsize=st.font, columnspacing=0.8,
               handletextpad=0.3, handlelength=1.2)
    _save(fig, path, st)


def _fig_multipliers(traj, game, scene, cost_scale, path, st) -> None:
    """Fig. 4: the multipliers of (a) the local, (b) the coupling constraints."""
    from ._plots import INACTIVE, _active, _team_handles, draw_multipliers, multiplier_label

    ts = np.asarray(traj.ts)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(st.width, 1.95), layout="constrained")
    local = np.asarray(traj.local_multipliers, dtype=float).reshape(len(ts), game.n, -1) / cost_scale
    coupling = np.asarray(traj.coupling_multipliers, dtype=float).reshape(len(ts), game.n, -1) / cost_scale
    for ax, kind, v, letter in ((ax1, "local", local, "(a)"), (ax2, "coupling", coupling, "(b)")):
        shown, k = _thousands(v)
        draw_multipliers(ax, ts, shown, game, kind=kind, scene=scene, st=st, by_team=True)
        unit = "" if k == 0 else f" ($10^{{{k}}}$)"
        ax.set_ylabel(multiplier_label(kind, cost_scale, st).split(",")[0] + unit)
        _sublabel(ax, "time (s)", letter)
    off = local.shape[1] * local.shape[2] - int(np.sum(_active(local)))
    handles = _team_handles(game, scene.coalition_names, st) + [
        Line2D([], [], color=INACTIVE, lw=st.line, label=f"inactive at the end ({off} local)")]
    fig.legend(handles=handles, loc="outside upper center", ncol=4, fontsize=st.font,
               columnspacing=0.8, handletextpad=0.3, handlelength=1.2)
    _save(fig, path, st)
