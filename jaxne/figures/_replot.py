"""Figures and animations from a saved run (``jaxne plot``, ``jaxne animate``): no simulation,
no scenario file, only what ``jaxne run`` wrote (``summary.json`` and ``trajectory.nc``)."""

from __future__ import annotations

import dataclasses
import json
import pathlib
from typing import Any

import numpy as np

from .._problem import Scene
from .._trajectory import _read
from ..errors import fail
from ..io._files import atomic_path, output_folder

__all__ = ["MAX_FRAMES", "SavedGame", "animate", "load_result", "replot"]

#: the most frames :func:`animate` draws (a GIF of 2000 frames is already tens of MB)
MAX_FRAMES = 2000


@dataclasses.dataclass(frozen=True)
class SavedGame:
    """What the figures need of a game, read from a trajectory file: agent names, coalitions,
    the numbers of local and coupling constraints, and the plant's coordinate names and units
    (``labels``, a :class:`jaxne.figures._plots.FigureLabels`; a file older than the units
    reads as ``x[k]`` with no unit)."""

    names: tuple
    coalition_index: np.ndarray
    num_coalitions: int
    n: int
    r: int
    q: int
    p: int
    labels: object = None


def _saved_labels(ds, r: int):
    """The coordinate names and units a trajectory file records (``coord``, ``coord_units``,
    ``force_units``, the ``plant`` attribute), or the defaults for what it lacks."""
    from ._plots import FigureLabels

    default = FigureLabels.default(r)
    coords = tuple(str(v) for v in ds["coord"].values) if "coord" in ds.coords else default.coordinates
    if len(coords) != r or not all(coords):
        coords = default.coordinates
    get = lambda k: (tuple(str(v) for v in ds[k].values) if k in ds.variables
                     and ds[k].dims == ("coord",) else ("1",) * r)
    return FigureLabels(coords, get("coord_units"), get("force_units"), str(ds.attrs.get("plant", "")))


def load_result(folder):
    """``(trajectory, game, x_star, scene, name, cost_scale)`` of a folder ``jaxne run`` wrote.

    Raises :class:`jaxne.errors.ValidationError` (one line: the file, what is wrong, the fix)
    for a missing or damaged folder, ``summary.json`` or ``trajectory.nc``
    (:meth:`jaxne.Trajectory.load`'s checks)."""
    folder = pathlib.Path(folder)
    how = "pass a folder written by jaxne run (jaxne run SCENARIO --out DIR writes DIR/NAME/)"
    if not folder.exists():
        fail("result", f"{folder} does not exist", how)
    if not folder.is_dir():
        fail("result", f"{folder} is a file, not a folder", how)
    summary_path, traj_path = folder / "summary.json", folder / "trajectory.nc"
    for p in (summary_path, traj_path):
        if not p.is_file():
            fail("result", f"{folder} has no {p.name}", how)
    again = "re-run jaxne run to write it again"
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError) as exc:
        fail("result", f"{summary_path} is not readable JSON ({' '.join(str(exc).split())})", again)
    if not isinstance(summary, dict):
        fail("result", f"{summary_path} holds a JSON {type(summary).__name__}, not a run's summary "
             "(an object)", again)
    traj, ds = _read(traj_path)  # checked: one line naming the file for anything it lacks
    coalition = np.asarray(ds["coalition"].values, dtype=int)
    game = SavedGame(names=tuple(str(v) for v in ds["agent"].values), coalition_index=coalition,
                     num_coalitions=int(coalition.max()) + 1, n=ds.sizes["agent"],
                     r=ds.sizes["coord"], q=ds.sizes.get("local", 0), p=ds.sizes.get("coupling", 0),
                     labels=_saved_labels(ds, ds.sizes["coord"]))
    x_star = np.asarray(ds["x_star"].values) if "x_star" in ds else None
    scene = _scene(summary.get("scene"), summary_path, again)
    cost_scale = (summary.get("simulation") or {}).get("cost_scale", 1.0) \
        if isinstance(summary.get("simulation") or {}, dict) else None
    if isinstance(cost_scale, bool) or not isinstance(cost_scale, (int, float)) \
            or not np.isfinite(cost_scale) or cost_scale <= 0:
        fail("result", f"{summary_path}: simulation.cost_scale = {cost_scale!r} is not a positive "
             "number", again)
    name = summary.get("scenario", folder.name)
    return traj, game, x_star, scene, str(name), float(cost_scale)


def _scene(raw, path, fix):
    """The :class:`jaxne.Scene` a summary records (``None``: none), or a one-line error."""
    if not raw:
        return None
    fields = {f.name for f in dataclasses.fields(Scene)}
    if not isinstance(raw, dict) or not set(raw) <= fields:
        extra = sorted(set(raw) - fields) if isinstance(raw, dict) else type(raw).__name__
        fail("result", f"{path}: scene is not a jaxne.Scene's fields ({extra})", fix)
    return Scene(**{k: _tuples(v) for k, v in raw.items()})


def _tuples(v) -> Any:
    return tuple(_tuples(u) for u in v) if isinstance(v, list) else v


def replot(folder, out=None, *, style="screen", format: str | None = None,
           dpi: float | None = None, paper: bool = False) -> list[str]:
    """Re-draw every figure of a saved run into ``out`` (default: the run's folder), in
    ``style`` (``"screen"``, the run's own PNGs, or ``"paper"``: one IEEE column, 8-pt text,
    PDF), ``format`` (png, pdf, svg; default the style's) and ``dpi``
    (:mod:`jaxne.figures._style`). ``paper``: draw instead the paper's Figs. 2-4 in its layout
    (a USV confrontation's run only; :mod:`jaxne.figures._paper`), as ``format`` (default pdf).
    **Returns:** the file names."""
    from ._plots import plot_all
    from ._style import get_style

    st = get_style(style, format=format, dpi=dpi)  # checked before anything is read
    loaded = load_result(folder)
    if paper:
        from ._paper import paper_figures

        return paper_figures(loaded, folder, out, format=format or "pdf", dpi=dpi)
    traj, game, x_star, scene, name, cost_scale = loaded
    return plot_all(traj, game, output_folder(out or folder), x_star=x_star, scene=scene, name=name,
                    cost_scale=cost_scale, labels=game.labels, style=st if (format or dpi) else style)


def animate(folder, out=None, *, frames: int = 60, fps: int = 12, style="screen") -> pathlib.Path:
    """An animated GIF of a saved run (matplotlib's pillow writer: no ffmpeg).

    Agents move in the plane of their first two coordinates (``battlefield.gif`` when the
    scene has a box, the USV case; else ``configurations.gif``), with their trails, the NE
    (crosses), the time stamp on every frame, and what the still plot carries: the scene's box,
    command centres, supply lines and the mean-x limits, the legend, and axes named and in the
    units of the plant's coordinates. One-coordinate agents are drawn as points over their
    index. The ``frames`` frames are evenly spaced in time; between saved times the positions
    are interpolated linearly (the trails pass through the saved points).
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from ._plots import _team_handles, coordinate_label, plane_name
    from ._style import get_style, using

    if not (isinstance(frames, int) and 2 <= frames <= MAX_FRAMES):
        fail("--frames", f"invalid value {frames!r}", f"pass an integer from 2 to {MAX_FRAMES}")
    if not (isinstance(fps, int) and 1 <= fps <= 100):
        fail("--fps", f"invalid value {fps!r}", "pass an integer from 1 to 100 (GIF frame times are "
             "whole hundredths of a second)")
    st = get_style(style)
    traj, game, x_star, scene, name, _ = load_result(folder)
    target = output_folder(out or folder)
    ts, x = np.asarray(traj.ts), np.asarray(traj.x)
    times = np.linspace(ts[0], ts[-1], frames)
    colours = [st.colour(c) for c in game.coalition_index]
    planar = game.r >= 2
    pts = x[..., :2] if planar else np.stack([np.broadcast_to(np.arange(game.n), x.shape[:2]), x[..., 0]], -1)
    if not np.isfinite(pts).all(axis=-1).any():
        fail(str(pathlib.Path(folder) / "trajectory.nc"), "no saved position is finite (every "
             "agent's x is NaN or inf at every saved time), so there is nothing to animate",
             "animate a run whose positions are finite (a run that faults keeps only the states "
             "before the fault: this file was damaged, or written by something else)")
    names = None if scene is None else scene.coalition_names
    with using(st):
        fig, ax = plt.subplots(figsize=(9.0, 6.5) if st.name != "paper" else (st.width + 1.5, st.width))
        fig.subplots_adjust(left=0.1, right=0.69, bottom=0.09, top=0.94)  # room for the legend
        extra = _still(ax, pts, game, x_star, scene, st, planar)
        ax.legend(handles=_team_handles(game, names, st) + extra, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), fontsize=st.small)
        trails = [ax.plot([], [], color=c, lw=0.9, alpha=0.7)[0] for c in colours]
        dots = ax.scatter(pts[0, :, 0], pts[0, :, 1], c=colours, s=18, zorder=6)
        stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=st.font)
        lab = game.labels
        if planar:
            ax.set_xlabel(coordinate_label(lab, 0, st))
            ax.set_ylabel(coordinate_label(lab, 1, st))
            if scene is not None and scene.box is not None:
                ax.set_aspect("equal", adjustable="box")
        else:
            ax.set_xlabel("agent")
            ax.set_ylabel(coordinate_label(lab, 0, st))
        if st.titles:
            ax.set_title(f"{name}: the agents' configurations")

        flat = pts.reshape(len(ts), -1)

        def draw(k):
            t = times[k]
            now = np.array([np.interp(t, ts, flat[:, j]) for j in range(flat.shape[1])]).reshape(-1, 2)
            i = int(np.searchsorted(ts, t, side="right"))
            for a, line in enumerate(trails):
                line.set_data(np.append(pts[:i, a, 0], now[a, 0]), np.append(pts[:i, a, 1], now[a, 1]))
            dots.set_offsets(now)
            stamp.set_text(f"t = {t:.3g} s")
            return [*trails, dots, stamp]

        anim = FuncAnimation(fig, draw, frames=len(times), blit=False)
        path = target / f"{plane_name(scene)}.gif"
        with atomic_path(path) as tmp:
            anim.save(tmp, writer=PillowWriter(fps=fps))
        plt.close(fig)
    return path


def _still(ax, pts, game, x_star, scene, st, planar) -> list:
    """What every frame shares with the still plot: limits, the box, the command centres, the
    supply lines and mean-x limits, the NE; returns the legend handles beyond the coalitions'."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    flat = pts.reshape(-1, 2)
    flat = flat[np.isfinite(flat).all(axis=1)]  # NaN/inf points (animate refuses all-NaN): not limits
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    extra = []
    if scene is not None and scene.box is not None and planar:
        x0, x1, y0, y1 = scene.box
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="0.4"))
        lo, hi = np.minimum(lo, [x0, y0]), np.maximum(hi, [x1, y1])
    pad = np.maximum(0.05 * hi - 0.05 * lo, 1e-9)  # no overflow to inf from hi - lo
    lo, hi = np.clip(lo - pad, -1e300, 1e300), np.clip(hi + pad, -1e300, 1e300)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if scene is not None and scene.centres is not None and planar:
        for i, c in enumerate(scene.centres):
            ax.plot(*c, "*", ms=st.marker + 6, color=st.colour(i), mec="k", mew=0.5, zorder=5)
        extra.append(Line2D([], [], ls="", marker="*", ms=st.marker + 3, color="0.5", mec="k",
                            mew=0.5, label="command centre"))
    if scene is not None and scene.lines is not None and planar:
        for i, (x_line, front) in enumerate(scene.lines):
            ax.axvline(x_line, color=st.colour(i), ls="--", lw=1)
            ax.axvline(front, color=st.colour(i), ls=":", lw=1)
        extra += [Line2D([], [], color="0.3", ls="--", label="supply line"),
                  Line2D([], [], color="0.3", ls=":", label="limit on the swarm's mean x (coupling)")]
    if x_star is not None:
        xs = np.asarray(x_star)
        ax.plot(xs[:, 0] if planar else np.arange(game.n), xs[:, 1] if planar else xs[:, 0],
                "x", color="k", ms=7, mew=1.5)
        extra.append(Line2D([], [], ls="", marker="x", color="k", label="NE (oracle)"))
    extra.append(Line2D([], [], ls="", marker="o", color="0.3", label="agent (now), with its trail"))
    return extra
