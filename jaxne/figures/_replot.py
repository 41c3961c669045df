"""Figures and animations from a saved run (``jaxne plot``, ``jaxne animate``): no simulation,
no scenario file, only what ``jaxne run`` wrote (``summary.json`` and ``trajectory.nc``)."""

from __future__ import annotations

import dataclasses
import json
import pathlib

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
    """What the figures need of a game, read from a trajectory file: agent names, coalitions
    and the numbers of local and coupling constraints."""

    names: tuple
    coalition_index: np.ndarray
    num_coalitions: int
    n: int
    r: int
    q: int
    p: int


def load_result(folder):
    """``(trajectory, game, x_star, scene, name, cost_scale)`` of a folder ``jaxne run`` wrote.

    Raises :class:`jaxne.errors.ValidationError` (one line: the file, what is wrong, the fix)
    for a missing or damaged folder, ``summary.json`` or ``trajectory.nc``
    (:func:`jaxne.load_trajectory`'s checks)."""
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
                     r=ds.sizes["coord"], q=ds.sizes.get("local", 0), p=ds.sizes.get("coupling", 0))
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


def _tuples(v):
    return tuple(_tuples(u) for u in v) if isinstance(v, list) else v


def replot(folder, out=None) -> list[str]:
    """Re-draw every figure of a saved run into ``out`` (default: the run's folder)."""
    from ._plots import plot_all

    traj, game, x_star, scene, name, cost_scale = load_result(folder)
    return plot_all(traj, game, output_folder(out or folder), x_star=x_star, scene=scene, name=name,
                    cost_scale=cost_scale)


def animate(folder, out=None, *, frames: int = 60, fps: int = 12) -> pathlib.Path:
    """An animated GIF of a saved run (matplotlib's pillow writer: no ffmpeg).

    Agents move in the plane of their first two coordinates (``battlefield.gif`` when the
    scene has a box, the USV case; else ``configurations.gif``), with their trails, the NE
    (crosses) and the time stamp on every frame; one-coordinate agents are drawn as points
    over their index. The ``frames`` frames are evenly spaced in time; between saved times the
    positions are interpolated linearly (the trails pass through the saved points).
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    from ._plots import COALITION_COLOURS

    if not (isinstance(frames, int) and 2 <= frames <= MAX_FRAMES):
        fail("--frames", f"invalid value {frames!r}", f"pass an integer from 2 to {MAX_FRAMES}")
    if not (isinstance(fps, int) and 1 <= fps <= 100):
        fail("--fps", f"invalid value {fps!r}", "pass an integer from 1 to 100 (GIF frame times are "
             "whole hundredths of a second)")
    traj, game, x_star, scene, name, _ = load_result(folder)
    target = output_folder(out or folder)
    ts, x = np.asarray(traj.ts), np.asarray(traj.x)
    times = np.linspace(ts[0], ts[-1], frames)
    colours = [COALITION_COLOURS[int(c) % len(COALITION_COLOURS)] for c in game.coalition_index]
    planar = game.r >= 2
    pts = x[..., :2] if planar else np.stack([np.broadcast_to(np.arange(game.n), x.shape[:2]), x[..., 0]], -1)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    lo, hi = pts.reshape(-1, 2).min(axis=0), pts.reshape(-1, 2).max(axis=0)
    pad = 0.05 * np.maximum(hi - lo, 1e-9)
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    if scene is not None and scene.box is not None:
        x0, x1, y0, y1 = scene.box
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="0.4"))
    if x_star is not None:
        xs = np.asarray(x_star)
        ax.plot(xs[:, 0] if planar else np.arange(game.n), xs[:, 1] if planar else xs[:, 0],
                "x", color="k", ms=7, mew=1.5, label="NE (oracle)")
        ax.legend(loc="upper right", fontsize=8)
    trails = [ax.plot([], [], color=c, lw=0.9, alpha=0.7)[0] for c in colours]
    dots = ax.scatter(pts[0, :, 0], pts[0, :, 1], c=colours, s=18, zorder=3)
    stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=10)
    if planar:
        ax.set_xlabel("x (m)" if scene is not None and scene.box is not None else "x[0]")
        ax.set_ylabel("y (m)" if scene is not None and scene.box is not None else "x[1]")
    else:
        ax.set_xlabel("agent")
        ax.set_ylabel("x")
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
    stem = "battlefield" if scene is not None and scene.box is not None else "configurations"
    path = target / f"{stem}.gif"
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
