"""Figures of a rollout: the plane (the paper's Fig. 3(a)), headings (3(b)), multipliers (4(a),
4(b)), the distance to the NE; and Monte Carlo's and a sweep's.

Every figure comes from one style (:mod:`jaxne.figures._style`: ``"screen"``, the default, or
``"paper"``, one IEEE column) and says what it shows: axis labels with the plant's own
coordinate names and units (:meth:`jaxne.plants.ELPlant.labels`, or a saved trajectory's
``coord``, ``coord_units`` and ``force_units``), a legend outside the data, one colour per
coalition, and, where many lines share an axis, one colour per constraint still active at the
end. What is drawn besides the trajectories (a box, centres, lines, coalition names, roles)
comes from the problem's :class:`jaxne.Scene`; nothing USV-specific appears without it. The
plane plot of a scene with a box (the USV battlefield) is ``battlefield``, any other
``configurations`` (as ``jaxne animate`` names its GIF). The backend is matplotlib's own choice
(the CLI selects Agg).
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
from typing import Any, cast

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.ticker import FormatStrFormatter, MaxNLocator

from ..io._files import atomic_savefig
from ..metrics import time_to
from ._style import SCREEN_COLOURS, Style, get_style, save, using

#: Resolution of the screen style's files (dots per inch); docs/make_gallery.py lowers it.
DPI = 110

__all__ = ["COALITION_COLOURS", "FigureLabels", "battlefield", "error_plot", "finish",
           "montecarlo_figures", "plane_name", "plot_all", "sweep_figure"]

#: The screen style's coalition colours (kept under their first name).
COALITION_COLOURS = list(SCREEN_COLOURS)
#: Grey of the constraints that are inactive at the end.
INACTIVE = "#a8a8a8"
_GREEK = {"alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa",
          "lambda", "mu", "nu", "xi", "pi", "rho", "sigma", "tau", "phi", "chi", "psi", "omega"}


@dataclasses.dataclass(frozen=True)
class FigureLabels:
    """What the axes call the plant's numbers: one name and unit per coordinate, one unit per
    entry of a generalised force (a :class:`jaxne.plants.PlantLabels` serves as well)."""

    coordinates: tuple
    units: tuple
    force_units: tuple
    plant: str = ""

    @classmethod
    def default(cls, r: int) -> FigureLabels:
        """``x[0]``, ``x[1]``, ... with no units (a plant that declares none)."""
        return cls(tuple(f"x[{k}]" for k in range(r)), ("1",) * r, ("1",) * r)


def _labels(labels, r: int):
    return FigureLabels.default(r) if labels is None else labels


def _style(style, format=None, dpi=None) -> Style:
    st = get_style(style or "screen", format=format, dpi=dpi)
    if st.name == "screen" and dpi is None and not isinstance(style, Style):
        st = dataclasses.replace(st, dpi=float(DPI))  # read when drawn (docs/make_gallery.py)
    return st


def _save(fig, path, st: Style) -> None:
    save(fig, path, st, lambda *a, **kw: atomic_savefig(*a, **kw))  # looked up when called


def symbol(name: str, st: Style) -> str:
    """A coordinate's name as the axes print it: ``psi`` -> ``$\\psi$``, ``q1`` -> ``$q_1$``,
    ``x[0]`` -> ``$x_0$`` in the paper style; as written on screen."""
    if not st.math:
        return name
    base = re.fullmatch(r"([A-Za-z]+)(?:\[(\d+)\]|_?(\d+))?", name)
    if base is None:
        return name
    head, idx = base.group(1), base.group(2) or base.group(3)
    head = f"\\{head}" if head.lower() in _GREEK and head.islower() else head
    if len(base.group(1)) > 1 and head[0] != "\\":
        return name  # a word ("surge"), not a symbol
    return f"${head}_{{{idx}}}$" if idx else f"${head}$"


def _with_unit(text: str, unit: str) -> str:
    return text if unit in ("1", "") else f"{text} ({unit})"


def coordinate_label(labels, k: int, st: Style) -> str:
    """``"x (m)"``, ``"$q_1$ (rad)"``: coordinate ``k``'s name and unit."""
    return _with_unit(symbol(labels.coordinates[k], st), labels.units[k])


def _colour(game, a, st: Style):
    return st.colour(game.coalition_index[a])


def _team(names, i):
    return names[i] if names and i < len(names) else f"coalition {i + 1}"


def _team_handles(game, names, st: Style):
    return [Line2D([], [], color=st.colour(i), label=_team(names, i)) for i in range(game.num_coalitions)]


def _outside_legend(ax, handles, st: Style, *, below: bool | None = None):
    """A legend beside (screen) or below (paper) the axes, never on the data."""
    below = st.name == "paper" if below is None else below
    if below:  # the figure's legend under everything (constrained layout leaves room for it)
        return ax.figure.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)),
                                fontsize=st.small, columnspacing=1.0, handletextpad=0.4)
    return ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=st.small)


def finish(fig, ax, path, *, xlabel, ylabel, title, legend=True, style=None):
    """Label, grid, legend, save atomically, close: the common end of every figure here.
    ``style`` (a :class:`~jaxne.figures._style.Style` or its name, default screen) decides the
    title (none in the paper style) and the file's format and resolution."""
    st = _style(style)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if st.titles and title:
        ax.set_title(title)
    ax.grid(alpha=0.3, which="both", lw=0.5)
    if legend:
        ax.legend(fontsize=st.small)
    if fig.get_layout_engine() is None:
        fig.tight_layout(pad=0.3 if st.name == "paper" else 1.08)
    _save(fig, path, st)


def _readable_log(ax, st: Style | None = None) -> None:
    """A log y axis whose limits span less than a decade has no labelled major tick: label the
    minor ones (call it once everything is drawn, reference lines included)."""
    lo, hi = ax.get_ylim()
    if lo > 0 and hi / lo < 10.0:
        ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%.3g"))
        ax.tick_params(axis="y", which="minor", labelsize=st.font if st and st.name == "paper" else 7)


def _name(game, a):
    return game.names[a] if game.names else f"agent {a}"


# ------------------------------------------------------------------ labels that do not collide
def _spread_labels(points, ax, *, near: float = 0.03, step: float = 7.0):
    """Offsets (points) for one label per point so that labels of points closer than ``near``
    of the plot's span do not sit on one another: each such neighbour moves one ``step`` up
    (a first guess; :func:`place_labels` then moves every label where it overlaps nothing)."""
    pts = np.asarray(points, dtype=float).reshape(len(points), -1)  # one coordinate (r = 1) too
    span = max(float(np.ptp(pts, axis=0).max(initial=0.0)), 1e-12)
    offsets, placed = [], []
    for p in pts:
        k = sum(1 for q in placed if np.linalg.norm(p - q) < near * span)
        offsets.append((3.0, 3.0 + step * k))
        placed.append(p)
    return offsets


def _overlap(a, b, pad: float = 0.0) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0) + pad
    h = min(a.y1, b.y1) - max(a.y0, b.y0) + pad
    return w * h if w > 0 and h > 0 else 0.0


_DIRECTIONS = [(1, 1), (1, -1), (-1, 1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1),
               (2, 1), (-2, 1), (2, -1), (-2, -1), (1, 2), (-1, 2), (1, -2), (-1, -2)]
_RADII = (3.0, 7.0, 12.0, 18.0, 26.0, 36.0, 48.0, 62.0)


def freeze_layout(fig, tries: int = 4) -> None:
    """Run the figure's layout engine until the axes stop moving (constrained layout with a
    fixed aspect takes two or three passes), then switch it off, so that what is placed in
    pixels afterwards (labels, animation frames) stays where it was put."""
    before = None
    for _ in range(tries):
        fig.canvas.draw()
        now = [tuple(np.round(a.get_position().bounds, 6)) for a in fig.axes]
        if now == before:
            break
        before = now
    fig.set_layout_engine("none")


def text_box(ann, renderer):
    """The box of an annotation's text alone (without its leader line), in pixels."""
    from matplotlib.text import Text

    ann.update_positions(renderer)
    return Text.get_window_extent(ann, renderer)


def place_labels(fig, ax, annotations, points, *, pad: float = 1.5) -> None:
    """Move each annotation (text at ``points``, in data coordinates, offset in points) to the
    first of a ring of offsets, nearest first, where its box overlaps no label placed before,
    no other point's marker and nothing outside the axes; a label moved far keeps a thin leader
    line (made with ``arrowprops``; hidden when the label sits by its point). Call it once the
    layout is final (it freezes the figure's layout engine)."""
    if not annotations:
        return
    from matplotlib.transforms import Bbox

    freeze_layout(fig)
    renderer = fig.canvas.get_renderer()
    pix = ax.transData.transform(np.asarray(points, dtype=float))
    frame = ax.get_window_extent(renderer)
    half = 2.5 * fig.dpi / 72.0
    dots = [Bbox.from_extents(x - half, y - half, x + half, y + half) for x, y in pix]
    placed = []
    for i, ann in enumerate(annotations):
        best, best_cost = None, np.inf
        for r in _RADII:
            for dx, dy in _DIRECTIONS:
                norm = np.hypot(dx, dy)
                off = (r * dx / norm, r * dy / norm)
                ann.xyann = off
                ann.set_ha("left" if dx > 0 else "right" if dx < 0 else "center")
                ann.set_va("bottom" if dy > 0 else "top" if dy < 0 else "center")
                box = text_box(ann, renderer)
                cost = sum(_overlap(box, q, pad) for q in placed)
                cost += 0.5 * sum(_overlap(box, d) for j, d in enumerate(dots) if j != i)
                out = (max(frame.x0 - box.x0, 0) + max(box.x1 - frame.x1, 0)
                       + max(frame.y0 - box.y0, 0) + max(box.y1 - frame.y1, 0))
                cost += 50.0 * out * box.height
                if cost < best_cost:
                    best, best_cost = (off, ann.get_ha(), ann.get_va(), box), cost
                if cost == 0:
                    break
            if best_cost == 0:
                break
        off, ha, va, box = cast(tuple, best)  # set by the first finite cost
        ann.xyann = off
        ann.set_ha(ha)
        ann.set_va(va)
        if ann.arrow_patch is not None:
            ann.arrow_patch.set_visible(bool(np.hypot(*off) > 10))
        placed.append(box)


# ------------------------------------------------------------------ the plane
def plane_name(scene) -> str:
    """The plane plot's file stem: ``"battlefield"`` for a scene with a box (the USV
    confrontation: a contract), else ``"configurations"``."""
    boxed = scene is not None and getattr(scene, "box", None) is not None
    return "battlefield" if boxed else "configurations"


def battlefield(traj, game, path, *, x_star=None, scene=None, title="Battlefield", labels=None,
                style=None):
    """Trajectories in the plane of the first two coordinates: start (hollow), end (filled),
    NE (cross), and the scene's box, centres and lines (:class:`jaxne.Scene`); each agent's
    name beside its end point, where it overlaps no other. Agents of one coordinate
    (``r = 1``) are drawn against time instead (the NE's crosses at the last time). The legend
    sits beside the axes (screen) or below them (paper)."""
    st = _style(style)
    lab = _labels(labels, game.r)
    with using(st):
        return _battlefield(traj, game, path, x_star, scene, title, lab, st)


def plane_positions(traj) -> tuple[np.ndarray, bool]:
    """``(positions (T, n, 2), one_coordinate)``: the first two coordinates, or for agents of one
    coordinate that coordinate against time."""
    pos = np.asarray(traj.positions, dtype=float)
    if pos.shape[-1] != 1:
        return pos, False
    ts = np.asarray(traj.ts, dtype=float)
    return np.stack([np.broadcast_to(ts[:, None], pos.shape[:2]), pos[..., 0]], axis=-1), True


def draw_plane(ax, pos, game, st: Style, *, x_star=None, scene=None, one_coordinate=False,
               short=None) -> list:
    """Draw the trajectories ``pos`` ``(T, n, 2)`` and the scene on ``ax``; returns the legend
    handles beyond the coalitions' (``short``: the paper style's fewer words)."""
    box = None if scene is None else scene.box
    centres = None if scene is None else scene.centres
    supply = None if scene is None else scene.lines
    roles = None if scene is None else getattr(scene, "roles", None)
    short = st.name == "paper" if short is None else short
    if box is not None and not one_coordinate:
        x0, x1, y0, y1 = box
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="-", lw=st.line,
                               ec="0.4"))
    marker = {"intruder": "^", "defender": "s"}
    ms = st.marker
    for a in range(game.n):
        c = _colour(game, a, st)
        m = marker.get(roles[a], "D") if roles else "s"
        ax.plot(pos[:, a, 0], pos[:, a, 1], color=c, lw=st.line, alpha=0.85)
        ax.plot(*pos[0, a], m if roles else "o", color=c, ms=ms, mfc="white", mew=0.8)
        ax.plot(*pos[-1, a], m, color=c, ms=ms + (1 if roles else 0))
    extra = []
    if roles:
        extra += [Line2D([], [], ls="", marker=marker.get(r, "D"), color="k", ms=ms,
                         label=r if short else f"{r} (end)") for r in dict.fromkeys(roles)]
        extra.append(Line2D([], [], ls="", marker=marker.get(roles[0], "D"), mfc="white", mec="k",
                            ms=ms, label="start" if short else "start (hollow)"))
    else:
        extra += [Line2D([], [], ls="", marker="o", mfc="white", mec="k", ms=ms, label="start"),
                  Line2D([], [], ls="", marker="s", color="k", ms=ms, label="end")]
    if x_star is not None:
        xs = np.asarray(x_star, dtype=float)
        ax.plot(*((np.full(len(xs), pos[-1, 0, 0]), xs[:, 0]) if one_coordinate else (xs[:, 0], xs[:, 1])),
                "x", color="k", ms=ms + 2, mew=1.0, zorder=4)
        extra.append(Line2D([], [], ls="", marker="x", color="k", ms=ms + 1,
                            label="NE" if short else "NE (oracle)"))
    if centres is not None and not one_coordinate:
        for i, c in enumerate(centres):
            ax.plot(*c, "*", ms=ms + 6, color=st.colour(i), mec="k", mew=0.5, zorder=5)
        extra.append(Line2D([], [], ls="", marker="*", ms=ms + 3, color="0.5", mec="k", mew=0.5,
                            label="centre" if short else "command centre"))
    if supply is not None and not one_coordinate:
        for i, (x_line, front) in enumerate(supply):
            ax.axvline(x_line, color=st.colour(i), ls="--", lw=st.line)
            ax.axvline(front, color=st.colour(i), ls=":", lw=st.line)
        extra += [Line2D([], [], color="0.3", ls="--", label="supply line"),
                  Line2D([], [], color="0.3", ls=":", label="mean-x limit" if short else
                         "limit on the swarm's mean x (coupling)")]
    return extra


def _battlefield(traj, game, path, x_star, scene, title, lab, st):
    names = None if scene is None else scene.coalition_names
    pos, one_coordinate = plane_positions(traj)
    if st.name == "paper":
        size = (st.width, st.width * (1.04 if not one_coordinate else 0.85))
    else:  # wide enough for a square plane, its labels and the legend beside it (at 9 in,
        size = (10.0, 6.5)  # constrained layout pushed the y label and the legend off the page)
    fig, ax = plt.subplots(figsize=size, layout="constrained")
    extra = draw_plane(ax, pos, game, st, x_star=x_star, scene=scene, one_coordinate=one_coordinate)
    if one_coordinate:
        ax.set_xlabel("time (s)")
        ax.set_ylabel(coordinate_label(lab, 0, st))
    else:
        ax.set_xlabel(coordinate_label(lab, 0, st))
        ax.set_ylabel(coordinate_label(lab, 1, st))
        ax.set_aspect("equal", adjustable="box")
    if st.titles and title:
        ax.set_title(title)
    _outside_legend(ax, _team_handles(game, names, st) + extra, st)
    ends = _spread_labels(pos[-1], ax)
    lead = dict(arrowstyle="-", lw=0.4, color="0.45", shrinkA=0, shrinkB=1.5)
    anns = [ax.annotate(_name(game, a), pos[-1, a], fontsize=st.small, xytext=ends[a],
                        textcoords="offset points", zorder=6, arrowprops=lead) for a in range(game.n)]
    place_labels(fig, ax, anns, pos[-1])
    _save(fig, path, st)


# ------------------------------------------------------------------ time series
def _figure(st: Style, height: float | None = None):
    size = (st.width, height or st.height) if st.name == "paper" else (8.0, height or 4.5)
    return plt.subplots(figsize=size, layout="constrained")


def _end(fig, ax, path, st: Style, *, xlabel, ylabel, title, handles=None):
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if st.titles and title:
        ax.set_title(title)
    ax.grid(alpha=0.3, lw=0.5)
    if handles:
        _outside_legend(ax, handles, st)
    _save(fig, path, st)


def wrap_degrees(rad) -> np.ndarray:
    """Angles (radians) in degrees wrapped to ``(-180, 180]``, with ``NaN`` between two saved
    times where the wrapped angle jumps (so a line never crosses the plot at the wrap)."""
    deg = np.rad2deg(np.asarray(rad, dtype=float))
    w = 180.0 - np.mod(180.0 - deg, 360.0)
    jump = np.abs(np.diff(w, axis=0)) > 180.0
    out = w.copy()
    out[1:][jump] = np.nan
    return out


def headings(ts, x, game, path, *, index: int, labels=None, names=None, title="", style=None):
    """The heading coordinate ``index`` of every agent over time, in degrees wrapped to
    ``(-180, 180]`` (said on the axis), named as the plant names it (the USV's ``psi``)."""
    st = _style(style)
    lab = _labels(labels, game.r)
    name = symbol(lab.coordinates[index], st)
    ylabel = (f"{name} (deg, wrapped)" if st.name == "paper" else
              f"heading {name} (deg, wrapped to (-180, 180])")
    with using(st):
        fig, ax = _figure(st)
        draw_headings(ax, ts, x, game, index, st)
        _end(fig, ax, path, st, xlabel="time (s)", ylabel=ylabel, title=title,
             handles=_team_handles(game, names, st))


def draw_headings(ax, ts, x, game, index: int, st: Style) -> None:
    """Coordinate ``index`` of ``x`` ``(T, n, r)`` (radians) in wrapped degrees on ``ax``."""
    w = wrap_degrees(np.asarray(x)[..., index])
    for a in range(game.n):
        ax.plot(ts, w[:, a], color=_colour(game, a, st), lw=st.line * 0.9, alpha=0.85)
    ax.set_ylim(-190, 190)
    ax.set_yticks([-180, -90, 0, 90, 180])


def _active(v, peak_share: float = 1e-2, last_share: float = 5e-2):
    """Which series end active: a last value above ``last_share`` of the largest last value
    and above ``peak_share`` of the largest magnitude ever (a multiplier still decaying towards
    zero, or one at rounding level, is not)."""
    last = v[-1]
    peak = float(np.nanmax(np.abs(v))) if v.size else 0.0
    top = float(np.nanmax(last)) if last.size else 0.0
    if not (peak > 0 and top > 0):
        return np.zeros_like(last, bool)
    return (last > last_share * top) & (last > peak_share * peak)


def _palette(st: Style, k: int):
    cycle = st.colours if st.name == "paper" else cast(Any, plt.get_cmap("tab10")).colors  # a ListedColormap
    styles = ("-", "--", "-.", ":")
    return cycle[k % len(cycle)], styles[(k // len(cycle)) % len(styles)]


def multipliers(ts, values, game, path, *, kind: str, scene=None, cost_scale: float = 1.0,
                title="", style=None) -> None:
    """The multipliers of the local (``kind="local"``, one series per agent and row of its
    ``B_a x_a <= b_a``) or coupling (``"coupling"``, one series per agent's copy of its
    coalition's row) constraints, divided by ``cost_scale`` (the paper's units, said on the
    axis). Each constraint still active at the end (last value above 5 % of the largest last
    value and 1 % of the peak: :func:`_active`) has a
    colour of its own and a legend entry naming it (an agent and a row; a coalition's copies
    share one colour, the coalition's own when it has one row); the inactive ones are grey."""
    st = _style(style)
    v = np.asarray(values, dtype=float).reshape(len(ts), game.n, -1) / cost_scale
    with using(st):
        fig, ax = _figure(st, None if st.name != "paper" else st.height + 0.35)
        handles = draw_multipliers(ax, ts, v, game, kind=kind, scene=scene, st=st)
        _end(fig, ax, path, st, xlabel="time (s)", ylabel=multiplier_label(kind, cost_scale, st),
             title=title, handles=handles)


def multiplier_label(kind: str, cost_scale: float, st: Style) -> str:
    """The y label of a multiplier plot (divided by ``cost_scale``, and saying so)."""
    sym = r"\omega_{ij}" if kind == "local" else r"P_+(\lambda_{ij})"
    plain = "omega_ij" if kind == "local" else "P+(lambda_ij)"
    if cost_scale == 1.0:
        return f"${sym}$" if st.math else plain
    if st.math:
        return f"${sym}/c$, $c$ = {cost_scale:g}"
    return f"{plain} / c  (c = cost_scale = {cost_scale:g}, the paper's units)"


def draw_multipliers(ax, ts, v, game, *, kind: str, scene, st: Style, by_team: bool = False) -> list:
    """Draw the multipliers ``v`` ``(T, n, rows)`` on ``ax`` (see :func:`multipliers`);
    returns the legend handles (one per active constraint, one for the inactive ones).
    ``by_team``: the active constraints in their coalition's colour (a panel too small for a
    legend per constraint)."""
    names = None if scene is None else scene.coalition_names
    rows = v.shape[2]
    if kind == "local":
        groups = [((a, k), f"{_name(game, a)}, row {k + 1}") for a in range(game.n) for k in range(rows)]
        members = {g: [g] for g, _ in groups}
    else:
        groups, members = [], {}
        supply = scene is not None and scene.lines is not None and rows == 1
        for c in range(game.num_coalitions):
            who = [a for a in range(game.n) if int(game.coalition_index[a]) == c]
            for k in range(rows):
                label = _team(names, c) + (" (supply line)" if supply else
                                           f", row {k + 1}" if rows > 1 else "")
                groups.append(((c, k), label))
                members[(c, k)] = [(a, k) for a in who]
    active = _active(v)
    handles, shown, n_off = [], 0, 0
    for g, label in groups:
        on = any(bool(active[a, k]) for a, k in members[g])
        if on:
            if by_team:
                colour, ls = st.colour(game.coalition_index[members[g][0][0]]), "-"
            elif kind == "coupling" and rows == 1:
                colour, ls = st.colour(g[0]), "-"
            else:
                colour, ls = _palette(st, shown)
            shown += 1
            handles.append(Line2D([], [], color=colour, ls=ls, lw=st.line * 1.4, label=label))
        else:
            n_off += 1
        for a, k in members[g]:
            if on:
                ax.plot(ts, v[:, a, k], color=colour, ls=ls, lw=st.line * 1.2, zorder=3)
            else:
                ax.plot(ts, v[:, a, k], color=INACTIVE, lw=st.line * 0.6, alpha=0.7, zorder=2)
    if n_off:
        handles.append(Line2D([], [], color=INACTIVE, lw=st.line,
                              label=f"inactive ({n_off})" if st.name == "paper" else
                              f"inactive at the end ({n_off})"))
    return handles


def error_plot(ts, err, path, *, title, ylabel, levels=(1e-2, 1e-3), style=None):
    """One curve on a log axis, with the ``levels`` (default 1e-2 and 1e-3) marked."""
    st = _style(style)
    with using(st):
        fig, ax = _figure(st)
        ax.semilogy(ts, np.maximum(np.asarray(err), 1e-16), color="k", lw=st.line * 1.2)
        for y in levels:
            ax.axhline(y, color="0.5", ls=":", lw=st.line)
            ax.annotate(f"{y:g}", (ts[-1], y), fontsize=st.small, ha="right", xytext=(0, 2),
                        textcoords="offset points")
        _readable_log(ax, st)
        _end(fig, ax, path, st, xlabel="time (s)", ylabel=ylabel, title=title)


# ------------------------------------------------------------------ a run's figures
def plot_all(traj, game, out, *, x_star=None, scene=None, name="", cost_scale: float = 1.0,
             labels=None, style: str | Style = "screen", format: str | None = None,
             dpi: float | None = None) -> list[str]:
    """Write every figure of a run to ``out`` and return their file names.

    ``scene`` (:class:`jaxne.Scene`) adds the box, centres, lines, roles and coalition names;
    ``labels`` (:class:`FigureLabels` or the plant's :class:`jaxne.plants.PlantLabels`) names
    the coordinates and their units (default ``x[k]``, no unit). ``style`` (``"screen"`` or
    ``"paper"``), ``format`` (png, pdf, svg; default the style's) and ``dpi`` choose how the
    files look (:mod:`jaxne.figures._style`). The plane plot is ``battlefield`` when the scene
    has a box, else ``configurations``. The multipliers are drawn in the paper's units: the
    loop's ``omega`` and ``lambda`` divided by ``cost_scale`` (every cost is scaled by it, so
    are its multipliers; ``summary.json`` reports them the same way), as the axis says.
    """
    st = _style(style, format, dpi)
    lab = _labels(labels, game.r)
    out = pathlib.Path(out)
    ts = np.asarray(traj.ts)
    names = None if scene is None else scene.coalition_names
    files = []
    sfx = st.suffix()
    prefix = f"{name}: " if name else ""
    plane = plane_name(scene)
    if game.r >= 2:
        what = (f"trajectories in the ({lab.coordinates[0]}, {lab.coordinates[1]}) plane"
                + ("" if game.r == 2 else f" (of {game.r} coordinates)"))
    else:
        what = f"{lab.coordinates[0]} over time"
    battlefield(traj, game, out / f"{plane}{sfx}", x_star=x_star, scene=scene,
                title=f"{prefix}{what}" if name else what[0].upper() + what[1:], labels=lab, style=st)
    files.append(f"{plane}{sfx}")
    if scene is not None and scene.heading is not None:
        headings(ts, traj.x, game, out / f"headings{sfx}", index=scene.heading, labels=lab,
                 names=names, title=f"{prefix}heading angles", style=st)
        files.append(f"headings{sfx}")
    if game.q:
        box = " (box)" if scene is not None and scene.box is not None else ""
        multipliers(ts, traj.local_multipliers, game, out / f"local_multipliers{sfx}", kind="local",
                    scene=scene, cost_scale=cost_scale, style=st,
                    title=f"{prefix}multipliers of the local{box} constraints")
        files.append(f"local_multipliers{sfx}")
    if game.p:
        supply = " (supply-line)" if scene is not None and scene.lines is not None else ""
        multipliers(ts, traj.coupling_multipliers, game, out / f"coupling_multipliers{sfx}",
                    kind="coupling", scene=scene, cost_scale=cost_scale, style=st,
                    title=f"{prefix}multipliers of the coupling{supply} constraints")
        files.append(f"coupling_multipliers{sfx}")
    if x_star is not None:
        error_plot(ts, traj.error_to(x_star), out / f"error{sfx}", style=st,
                   title=f"{prefix}distance to the oracle's NE",
                   ylabel=(r"$\|x(t) - x^*\| / \|x(0) - x^*\|$" if st.math
                           else "||x(t) - x*|| / ||x(0) - x*||"))
    else:
        x = np.asarray(traj.x).reshape(len(ts), -1)
        error_plot(ts, np.linalg.norm(x, axis=1) / max(np.linalg.norm(x[0]), 1e-300),
                   out / f"error{sfx}", levels=(), style=st,
                   ylabel=r"$\|x(t)\| / \|x(0)\|$" if st.math else "||x(t)|| / ||x(0)||",
                   title=f"{prefix}state size (no NE to compare with: the game is not monotone)")
    files.append(f"error{sfx}")
    return files


# ------------------------------------------------------------------ Monte Carlo and sweeps
def _force_unit(units) -> str:
    """What a norm over a generalised force's entries is measured in."""
    units = tuple(units or ())
    if not units or set(units) == {"1"}:
        return "plant units"
    if len(set(units)) == 1:
        return units[0]
    return "norm over entries in " + ", ".join(units)


def montecarlo_figures(result, out, *, name="", style=None, force_units=None) -> list[str]:
    """Fan chart of the relative error (median, 25-75 % and 5-95 % bands) and histograms.
    ``force_units`` (default: what ``result.record`` holds) label the peak control."""
    st = _style(style)
    out = pathlib.Path(out)
    rec = getattr(result, "record", None) or {}
    unit = _force_unit(force_units or rec.get("force_units"))
    ts, err = np.asarray(result.ts), np.asarray(result.error)
    ok = np.asarray(result.finite)
    e = np.maximum(err[ok], 1e-16)
    sfx = st.suffix()
    with using(st):
        fig, ax = _figure(st)
        blue = st.colour(1)
        if len(e):
            q = np.quantile(e, [0.05, 0.25, 0.5, 0.75, 0.95], axis=0)
            ax.fill_between(ts, q[0], q[4], color=blue, alpha=0.15, label="5-95 %")
            ax.fill_between(ts, q[1], q[3], color=blue, alpha=0.3, label="25-75 %")
            ax.plot(ts, q[2], color=blue, lw=st.line * 1.4, label="median")
        else:
            ax.text(0.5, 0.5, "no finite sample", transform=ax.transAxes, ha="center", va="center")
            ax.set_ylim(1e-4, 1.0)  # an empty log axis: limits around the marked levels
        ax.set_yscale("log")
        for y in (1e-2, 1e-3):
            ax.axhline(y, color="0.5", ls=":", lw=st.line)
        _readable_log(ax, st)
        finish(fig, ax, out / f"mc_fan_chart{sfx}", xlabel="time (s)",
               ylabel="||x(t) - x*|| / ||x(0) - x*||", style=st,
               title=f"{name}: relative error over {len(err)} samples ({int((~ok).sum())} non-finite)",
               legend=bool(len(e)))

        t3 = time_to(ts, err, 1e-3)
        panels = [
            ("final relative error (log10)", np.log10(np.maximum(err[:, -1], 1e-16))),
            (f"time to 1e-3 (s); never: {np.mean(~np.isfinite(t3)):.0%}", t3[np.isfinite(t3)]),
            (f"peak control max ||u_a|| ({unit})", np.asarray(result.peak_u).reshape(-1)),
            ("integrated effort int sum ||u||^2 dt (log10)",
             np.log10(np.maximum(result.effort[:, -1], 1e-300))),
            ("final d_hat (max over agents)", np.asarray(result.d_hat).max(axis=1)),
            ("final ||mu_hat - mu|| (max over agents)", np.asarray(result.mu_error).max(axis=1)),
        ]
        fig, axes = plt.subplots(2, 3, figsize=(11, 6) if st.name != "paper" else (7.16, 4.2))
        for ax, (title, v) in zip(axes.ravel(), panels):
            v = np.asarray(v, dtype=float)
            v = v[np.isfinite(v)]
            if len(v):
                ax.hist(v, bins=min(30, max(5, len(v) // 4)), color=blue, alpha=0.8)
                ax.xaxis.set_major_locator(MaxNLocator(3))  # a narrow spread: few labels, no offset
                ax.xaxis.set_major_formatter(FormatStrFormatter("%.6g"))
            else:
                ax.text(0.5, 0.5, "no sample has a value\n(e.g. none reached 1e-3 by t1)", ha="center",
                        va="center", transform=ax.transAxes, fontsize=st.small)
            ax.set_title(title, fontsize=st.font - (1 if st.name != "paper" else 0))
            ax.set_ylabel("samples", fontsize=st.small)
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts are whole numbers
        if st.titles:
            fig.suptitle(f"{name}: Monte Carlo over {len(err)} disturbance and plant samples")
        fig.tight_layout()
        _save(fig, out / f"mc_histograms{sfx}", st)
    return [f"mc_fan_chart{sfx}", f"mc_histograms{sfx}"]


def sweep_figure(sweeps, path, *, name="", labels=None, style=None) -> str:
    """One column per swept setting: the final relative error (median and 10-90 % band over
    samples, log scale) and the median time to 1e-2 (none drawn where half the samples or more
    never get there) against the setting. ``sweeps``: :class:`jaxne.sweeps.SweepResult` objects,
    or ``{setting: rows}`` as :meth:`~jaxne.sweeps.SweepResult.rows` writes them (re-plotting a
    saved study)."""
    st = _style(style)
    if isinstance(sweeps, dict):
        items = list(sweeps.items())
    else:
        items = [(sw.setting, sw.rows()) for sw in sweeps]
    with using(st):
        fig, axes = plt.subplots(2, len(items), figsize=(max(3.6 * len(items), 6.0), 6.4),
                                 squeeze=False)
        blue, red, green = st.colour(1), st.colour(0), st.colour(2)
        for j, (setting, rows) in enumerate(items):
            x = np.array([float(np.ravel(r["value"])[0]) for r in rows])
            big = lambda v: np.inf if v is None else v  # noqa: E731 - non-finite samples
            lo, med, hi = (np.array([big(r[k]) for r in rows]) for k in
                           ("final_error_q10", "final_error_median", "final_error_q90"))
            top, bottom = axes[0, j], axes[1, j]
            shown = np.isfinite(med)
            top.fill_between(x, np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, 1e3),
                             color=blue, alpha=0.2, label="10-90 %")
            top.plot(x[shown], med[shown], "o-", color=blue, label="median")
            for xi in x[~shown]:
                top.axvline(xi, color=red, ls="--", lw=1)
            if not shown.any():
                top.text(0.5, 0.5, "every value: the median\nsample turned non-finite", ha="center",
                         va="center", transform=top.transAxes, fontsize=st.small)
            top.set_yscale("log")
            top.axhline(1e-2, color="0.5", ls=":", lw=1)
            span = (x.min() - 0.05 * np.ptp(x), x.max() + 0.05 * np.ptp(x)) if np.ptp(x) > 0 else None
            label = (labels or {}).get(setting, setting)
            top.set_title(label, fontsize=st.small + 1)
            top.set_ylabel("final relative error")
            top.grid(alpha=0.3, which="both")
            if j == 0:
                top.legend(fontsize=st.small)
            t2 = np.array([np.nan if r["time_to_1e-2_median"] is None else r["time_to_1e-2_median"]
                           for r in rows])
            bottom.plot(x, t2, "s-", color=green)
            for xi, r in zip(x, rows):
                if r["time_to_1e-2_median"] is None:
                    bottom.axvline(xi, color=red, ls="--", lw=1)
            if not np.any(np.isfinite(t2)):
                bottom.text(0.5, 0.5, "no value's median\nreaches 1e-2 by t1", ha="center",
                            va="center", transform=bottom.transAxes, fontsize=st.small)
                bottom.set_yticks([])
            bottom.set_xlabel(label, fontsize=st.small + 1)
            bottom.set_ylabel("time to 1e-2 (s, median)")
            bottom.grid(alpha=0.3)
            if x.min() > 0 and x.max() / x.min() > 20:
                top.set_xscale("log")
                bottom.set_xscale("log")
            elif span is not None:
                top.set_xlim(*span)
                bottom.set_xlim(*span)
        if st.titles:
            fig.suptitle(f"{name}: final error and time to 1e-2 against each setting\n(red dashes: "
                         "the median never gets below 1e-2, or the samples turn non-finite)",
                         fontsize=st.small + 1)
        fig.tight_layout()
        _save(fig, pathlib.Path(path), st)
    return pathlib.Path(path).name
