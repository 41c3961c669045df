"""Scenarios: TOML files that build a :class:`jaxne.Problem`.

``jaxne.scenarios.load(name_or_path)`` reads a shipped scenario (``usv-paper``,
``usv-monotone``) or any ``.toml`` path, validates every field (errors name the field, e.g.
``red.delta``), and returns a :class:`jaxne.Problem`. A file may start from another with
``[scenario] extends = "usv-paper"``: its tables are merged over the parent's, key by key.

Two kinds:

- ``kind = "usv-confrontation"``: the paper's Section VI, every table spelled out
  (:mod:`jaxne.scenarios.usv_scenario`);
- ``kind = "python"`` with ``build = "FILE.py:FUNCTION"`` (``FILE`` relative to the TOML
  file): ``FUNCTION()`` returns a :class:`jaxne.Problem`; the same file may still override
  ``[gains]`` and ``[simulation]`` (numerical and loop options, ``t1``), key by key.
"""

from __future__ import annotations

import pathlib

from .._problem import Problem, fitted_schedule
from ..dynamics import LoopOptions, Realism
from ..errors import fail
from .python_kind import build_python
from .settings import read_gains, read_realism, read_sampling, read_simulation
from .tables import Table, apply_overrides, extend, parse, parse_overrides, read_tables
from .tables import scenario_dirs as scenario_dirs
from .usv_game import SwarmSpec as SwarmSpec
from .usv_game import usv_confrontation_game as usv_confrontation_game

__all__ = ["Scenario", "load", "loads"]

#: The first release's name for a loaded scenario; it is now a :class:`jaxne.Problem`.
Scenario = Problem

KINDS = ("usv-confrontation", "python")


def load(name_or_path, overrides=None) -> Problem:
    """Load and validate a scenario by name (``"usv-paper"``, ``"usv-monotone"``) or path.

    ``overrides``: ``{dotted key: value}`` (or ``["key=value", ...]``, the CLI's ``--set``)
    set over the resolved tables before validation, e.g. ``{"gains.alpha": 2.5}``; the
    problem's ``config`` then holds them, and errors name the field as for the file.
    ``scenario.extends`` names the parent to start from, as in the file (it replaces the file's
    own ``extends``; the parent's tables are merged first, the other overrides last).
    """
    if overrides and not isinstance(overrides, dict):
        overrides = parse_overrides(overrides)
    overrides = dict(overrides or {})
    parent = overrides.pop("scenario.extends", None)  # read before the parent's tables merge
    data, path = read_tables(name_or_path, extends=parent)
    if overrides:
        data = apply_overrides(data, overrides)
    problem = from_dict(data, default_name=path.stem, folder=path.parent, path=path)
    return fitted_schedule(problem, overrides)


def loads(text: str, *, default_name: str = "scenario") -> Problem:
    """Load a scenario from TOML text (``extends`` and ``build`` paths relative to the
    working directory)."""
    if not isinstance(text, str):
        fail("text", f"expected TOML text (str), got {type(text).__name__}", "pass the file's text")
    data = parse(text, "<text>")
    return from_dict(extend(data, pathlib.Path.cwd()), default_name=default_name)


def from_dict(data: dict, *, default_name: str = "scenario", folder=None, path=None) -> Problem:
    """Validate already-parsed TOML tables (no ``extends``) and build the :class:`Problem`.

    ``folder`` is where a ``python`` kind's ``build`` file is looked up (default: the working
    directory). Every problem raises :class:`jaxne.errors.ValidationError` (or another
    :class:`jaxne.JaxneError`) naming the field, e.g. ``red.delta``.
    """
    folder = pathlib.Path.cwd() if folder is None else pathlib.Path(folder)
    top = Table(data, "")
    meta = top.table("scenario")
    name = meta.get("name", str, None)
    description = meta.get("description", str, None)
    kind = meta.get("kind", str)
    if kind not in KINDS:
        fail("scenario.kind", f"unknown kind {kind!r}", f"use one of {list(KINDS)}")
    source = {"kind": kind, "file": None if path is None else str(path)}
    if kind == "python":
        base, info = build_python(meta.get("build", str), folder)
        source.update(info)
    meta.done()
    if kind == "usv-confrontation":
        from .usv_scenario import build_usv

        parts = build_usv(top)
        gains = read_gains(top, None)
        options, loop, t1 = read_simulation(top, options=None, loop=LoopOptions(), t1=None)
        realism = read_realism(top, Realism(), 3, options.dt)
        sampling = read_sampling(top, None)
        top.done()
        return Problem(name=name or default_name, description=description or "", gains=gains,
                       t1=t1, options=options, loop=loop, config=data, source=source,
                       realism=realism, sampling=sampling, **parts)
    gains = read_gains(top, base.gains)
    options, loop, t1 = read_simulation(top, options=base.options, loop=base.loop, t1=base.t1)
    realism = read_realism(top, base.realism, base.game.r, options.dt)
    sampling = read_sampling(top, base.sampling)
    top.done()
    if name is None:
        name = base.name if base.name != "problem" else default_name
    return base.replace(name=name, description=base.description if description is None
                        else description, gains=gains, options=options, loop=loop, t1=t1,
                        config=data, source=source, realism=realism, sampling=sampling)
