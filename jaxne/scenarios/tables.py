"""Reading scenario files: TOML tables that record which keys were read, value conversion with
errors that name the dotted field, ``extends`` merging, and where scenario names are found.

Scenario names resolve, in order: an existing path; the scenarios shipped with the package
(``usv-paper``, ``usv-monotone``: package data, read with ``importlib.resources``); a file
``NAME.toml`` in ``./examples``.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import pathlib
import tomllib
from typing import Any

import numpy as np

from ..errors import ValidationError, fail

__all__ = ["Table", "apply_overrides", "convert", "merge", "parse", "parse_overrides", "read_tables",
           "scenario_dirs"]


def scenario_dirs() -> list[pathlib.Path]:
    """Where scenario names are looked up: the package's shipped scenarios, then ``./examples``."""
    shipped = pathlib.Path(str(importlib.resources.files("jaxne.scenarios")))
    return [shipped, pathlib.Path.cwd() / "examples"]


class Table:
    """A TOML table that records which keys were read, to reject unknown ones."""

    def __init__(self, data, path: str):
        if not isinstance(data, dict):
            fail(path, f"expected a table, got {type(data).__name__}", f"write [{path}] as a table")
        self.data, self.path, self.used, self.asked = data, path, set(), set()

    def name(self, key: str) -> str:
        """The dotted name of ``key`` in this table (``simulation.dt``)."""
        return f"{self.path}.{key}" if self.path else key

    def get(self, key, kind, default=dataclasses.MISSING) -> Any:  # of the type kind names
        """The value of ``key`` converted to ``kind`` (float, int, str, ("array", shape))."""
        self.asked.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                fail(self.name(key), "is missing", f"add {key} = ... to [{self.path}]")
            return default
        self.used.add(key)
        return convert(self.data[key], kind, self.name(key))

    def table(self, key, required=True) -> Table:
        """The sub-table ``key`` (an empty one when absent and not ``required``)."""
        self.asked.add(key)
        if key not in self.data:
            if required:
                fail(self.name(key), "table is missing", f"add a [{self.name(key)}] table")
            return Table({}, self.name(key))
        self.used.add(key)
        return Table(self.data[key], self.name(key))

    def done(self):
        """Reject every key that was not read."""
        extra = sorted(set(self.data) - self.used)
        if extra:
            fail(self.name(extra[0]), "unknown key",
                 f"remove it or check the spelling; [{self.path or 'top level'}] accepts "
                 f"{sorted(self.asked)}")


def convert(value, kind, name) -> Any:
    """``value`` as ``kind`` or a :class:`ValidationError` naming ``name``."""
    if kind is bool:
        if not isinstance(value, bool):
            fail(name, f"expected true or false, got {value!r}", "write true or false")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(name, f"expected a number, got {value!r}", "write a number")
        if not math.isfinite(value):
            fail(name, f"must be finite, got {value!r}", "write a finite number")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(name, f"expected an integer, got {value!r}", "write an integer")
        return value
    if kind is str:
        if not isinstance(value, str):
            fail(name, f"expected a string, got {value!r}", "write a quoted string")
        return value
    if isinstance(kind, tuple) and kind[0] == "array":
        shape = kind[1]
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            fail(name, f"expected a numeric array of shape {shape}, got {value!r}",
                 "write a list of numbers")
        if arr.dtype == object or arr.ndim != len(shape) or any(
                s is not None and s != d for s, d in zip(shape, arr.shape)):
            fail(name, f"expected shape {tuple('any' if s is None else s for s in shape)}, got "
                 f"{arr.shape}", "fix the list's length")
        if not np.all(np.isfinite(arr)):
            fail(name, "has non-finite entries", "write finite numbers")
        return arr
    raise AssertionError(kind)


def merge(base: dict, over: dict) -> dict:
    """``over`` merged into ``base`` table by table, key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_overrides(items) -> dict:
    """``["gains.alpha=2.5", "simulation.dt=5e-4"]`` (the CLI's ``--set``) as ``{dotted key:
    value}``; a value is read as a TOML value (``2.5``, ``"heun"``, ``[1, 2]``, ``true``), else
    kept as the string it is."""
    out = {}
    for item in items or ():
        key, sep, text = str(item).partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            fail("--set", f"bad override {item!r}", "write KEY=VALUE with a dotted TOML key, "
                 "e.g. --set gains.alpha=2.5")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except (tomllib.TOMLDecodeError, ValueError):  # ValueError: e.g. a 5000-digit integer
            value = text.strip()
        out[key] = value
    return out


def apply_overrides(data: dict, overrides: dict) -> dict:
    """``data`` with each ``{dotted key: value}`` of ``overrides`` set (tables created as
    needed); the result is validated like the file itself."""
    out = merge(data, {})
    for key, value in (overrides or {}).items():
        parts = key.split(".")
        table = out
        for depth, part in enumerate(parts[:-1]):
            nxt = table.get(part)
            if nxt is None:
                nxt = table[part] = {}
            elif not isinstance(nxt, dict):
                fail(".".join(parts[:depth + 1]), f"is a value ({nxt!r}), not a table",
                     f"set {'.'.join(parts[:depth + 1])}=VALUE instead of {key}")
            else:
                nxt = table[part] = dict(nxt)
            table = nxt
        table[parts[-1]] = value
    return out


def parse(text: str, where) -> dict:
    """TOML text as tables, or a :class:`ValidationError` with the line and column."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError(f"scenario file {where}: malformed TOML ({exc}). Fix: correct the "
                              "syntax at that line") from exc


def extend(data: dict, folder: pathlib.Path, seen=()) -> dict:
    """Merge ``data`` over the scenario its ``[scenario] extends`` names, if any."""
    meta = data.get("scenario")
    parent = meta.get("extends") if isinstance(meta, dict) else None
    if parent is None:
        return data
    if not isinstance(parent, str) or not parent or parent in seen:
        fail("scenario.extends", f"bad or circular parent {parent!r}", "name another scenario")
    assert isinstance(meta, dict)  # parent came from it
    sibling = folder / f"{parent}.toml"
    base, base_path = read_tables(sibling if sibling.exists() else parent, seen + (parent,))
    data = dict(data, scenario={k: v for k, v in meta.items() if k != "extends"})
    return merge(_anchored_build(base, base_path.parent), data)


def _anchored_build(data: dict, folder: pathlib.Path) -> dict:
    """``data`` with its ``[scenario] build = "FILE.py:FUNCTION"`` made absolute against
    ``folder`` (the file that wrote it): a parent's build file is the parent's neighbour, not
    the extending child's (a child that sets its own ``build`` replaces it, relative to itself)."""
    meta = data.get("scenario")
    build = meta.get("build") if isinstance(meta, dict) else None
    if not isinstance(build, str) or ":" not in build:
        return data  # absent or malformed: the loader names it
    file, _, func = build.rpartition(":")
    if pathlib.Path(file).is_absolute():
        return data
    assert isinstance(meta, dict)  # build came from it
    return dict(data, scenario=dict(meta, build=f"{pathlib.Path(folder) / file}:{func}"))


def read_tables(name_or_path, seen=(), extends=None) -> tuple[dict, pathlib.Path]:
    """The merged tables of a scenario (``extends`` resolved) and the file they came from;
    ``extends`` (``--set scenario.extends=PARENT``) replaces the file's own parent."""
    p = pathlib.Path(str(name_or_path))
    if p.suffix != ".toml" or not p.is_file():
        cands = [d / f"{name_or_path}.toml" for d in scenario_dirs()] + [p]
        found = [c for c in cands if c.is_file()]
        if not found:
            names = sorted({f.stem for d in scenario_dirs() if d.is_dir() for f in d.glob("*.toml")})
            fail("scenario", f"no scenario named or at {str(name_or_path)!r}",
                 f"pass a path to a .toml file or one of {names}")
        p = found[0]
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        fail("scenario", f"cannot read {p} ({exc})", "pass a readable UTF-8 TOML file")
    data = parse(text, p)
    if extends is not None:
        meta = data.get("scenario", {})
        if isinstance(meta, dict):  # else the loader names [scenario]
            data = dict(data, scenario=dict(meta, extends=extends))
    return extend(data, p.parent, seen), p.resolve()
