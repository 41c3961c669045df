"""Scenarios: TOML files that fix a game, plants, graphs, gains, initial state and options.

``jaxne.scenarios.load(name_or_path)`` reads ``examples/NAME.toml`` (or any path), validates
every field (errors name the field, e.g. ``red.delta``), and returns a :class:`Scenario`.
A file may start from another with ``[scenario] extends = "usv-paper"``: its tables are
merged over the parent's, key by key.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import tomllib
import types

import numpy as np

from ..dynamics import Gains
from ..errors import ValidationError, fail
from ..game import CoalitionGame
from ..graphs import Graph
from ..simulate import SimulationOptions, check_options
from .usv_game import SwarmSpec as SwarmSpec
from .usv_game import usv_confrontation_game as usv_confrontation_game

__all__ = ["Scenario", "from_dict", "load", "loads", "scenario_dirs"]


def scenario_dirs() -> list[pathlib.Path]:
    """Where scenario names are looked up: the repository's ``examples/``, then ``./examples``."""
    here = pathlib.Path(__file__).resolve().parents[2] / "examples"
    return [here, pathlib.Path.cwd() / "examples"]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A loaded scenario. ``raw`` keeps the merged TOML tables for reports."""

    name: str
    description: str
    game: CoalitionGame
    plants: object
    coalition_graphs: list
    global_graph: Graph
    gains: Gains
    x0: np.ndarray
    t1: float
    disturbance: object
    sign: str
    epsilon: float
    eta0: str
    estimates0: str
    cost_scale: float
    adaptation_gain: float
    mu_hat0: str
    d_hat0: float
    options: SimulationOptions
    raw: dict

    def simulation_choices(self) -> dict:
        """The numerical options of this scenario, as reported in ``summary.json``."""
        o = self.options
        return {"solver": o.solver, "dt": o.dt, "rtol": o.rtol, "atol": o.atol,
                "save_every": o.save_every, "chunks": o.chunks, "sign": self.sign,
                "epsilon": self.epsilon if self.sign == "tanh" else None, "eta0": self.eta0,
                "estimates0": self.estimates0, "cost_scale": self.cost_scale,
                "adaptation_gain": self.adaptation_gain, "mu_hat0": self.mu_hat0,
                "d_hat0": self.d_hat0, "t1": self.t1}

    def simulate(self, *, t1: float | None = None, gains: Gains | None = None, x_star=None,
                 progress: bool = True, **overrides):
        """Run :func:`jaxne.simulate` with this scenario's settings (keyword overrides allowed)."""
        from ..simulate import simulate

        kw = dict(disturbance=self.disturbance, eta0=self.eta0, estimates0=self.estimates0,
                  sign=self.sign, epsilon=self.epsilon, adaptation_gain=self.adaptation_gain,
                  cost_scale=self.cost_scale, mu_hat0=self.mu_hat0, d_hat0=self.d_hat0,
                  options=self.options)
        kw.update(overrides)
        return simulate(self.game, self.plants, self.coalition_graphs, self.global_graph,
                        self.x0, self.t1 if t1 is None else t1, gains=gains or self.gains,
                        x_star=x_star, progress=progress, **kw)


# ---------------------------------------------------------------- reading helpers
class _Table:
    """A TOML table that records which keys were read, to reject unknown ones."""

    def __init__(self, data, path: str):
        if not isinstance(data, dict):
            fail(path, f"expected a table, got {type(data).__name__}", f"write [{path}] as a table")
        self.data, self.path, self.used = data, path, set()

    def get(self, key, kind, default=dataclasses.MISSING):
        name = f"{self.path}.{key}" if self.path else key
        if key not in self.data:
            if default is dataclasses.MISSING:
                fail(name, "is missing", f"add {key} = ... to [{self.path}]")
            return default
        self.used.add(key)
        return _convert(self.data[key], kind, name)

    def table(self, key, required=True):
        name = f"{self.path}.{key}" if self.path else key
        if key not in self.data:
            if required:
                fail(name, "table is missing", f"add a [{name}] table")
            return _Table({}, name)
        self.used.add(key)
        return _Table(self.data[key], name)

    def done(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            fail(f"{self.path}.{extra[0]}" if self.path else extra[0], "unknown key",
                 f"remove it or check the spelling; [{self.path or 'top level'}] accepts "
                 f"{sorted(self.used)}")


def _convert(value, kind, name):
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


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _parse(text: str, where) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError(f"scenario file {where}: malformed TOML ({exc}). Fix: correct the "
                              "syntax at that line") from exc


def _extend(data: dict, folder: pathlib.Path, seen) -> dict:
    """Merge ``data`` over the scenario its ``[scenario] extends`` names, if any."""
    meta = data.get("scenario")
    parent = meta.get("extends") if isinstance(meta, dict) else None
    if parent is None:
        return data
    if not isinstance(parent, str) or not parent or parent in seen:
        fail("scenario.extends", f"bad or circular parent {parent!r}", "name another scenario")
    sibling = folder / f"{parent}.toml"
    base, _ = _read(sibling if sibling.exists() else parent, seen + (parent,))
    data = dict(data, scenario={k: v for k, v in meta.items() if k != "extends"})
    return _merge(base, data)


def _read(name_or_path, seen=()) -> tuple[dict, pathlib.Path]:
    p = pathlib.Path(str(name_or_path))
    if p.suffix != ".toml" or not p.exists():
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
    return _extend(_parse(text, p), p.parent, seen), p


def load(name_or_path) -> Scenario:
    """Load and validate a scenario by name (``"usv-paper"``, ``"usv-monotone"``) or path."""
    data, path = _read(name_or_path)
    return from_dict(data, default_name=path.stem)


def loads(text: str, *, default_name: str = "scenario") -> Scenario:
    """Load a scenario from TOML text (``extends`` names are looked up as in :func:`load`)."""
    if not isinstance(text, str):
        fail("text", f"expected TOML text (str), got {type(text).__name__}", "pass the file's text")
    data = _parse(text, "<text>")
    return from_dict(_extend(data, pathlib.Path.cwd(), ()), default_name=default_name)


def from_dict(data: dict, *, default_name: str = "scenario") -> Scenario:
    """Validate already-parsed TOML tables (no ``extends``) and build the :class:`Scenario`.

    Every problem raises :class:`jaxne.errors.ValidationError` (or another
    :class:`jaxne.JaxneError`) naming the field, e.g. ``red.delta``.
    """
    top = _Table(data, "")
    meta = top.table("scenario")
    name = meta.get("name", str, default_name)
    description = meta.get("description", str, "")
    kind = meta.get("kind", str)
    meta.done()
    if kind != "usv-confrontation":
        fail("scenario.kind", f"unknown kind {kind!r}", "use 'usv-confrontation'")
    from .usv_scenario import build_usv

    parts = build_usv(top)
    gains_t = top.table("gains")
    gains = Gains(**{k: gains_t.get(k, float) for k in ("alpha", "beta", "gamma", "kappa")})
    gains_t.done()
    sim = top.table("simulation")
    sign = sim.get("sign", str, "exact")
    solver = sim.get("solver", str, "heun" if sign == "exact" else "tsit5")
    values = dict(solver=solver, dt=sim.get("dt", float, 1e-3),
                  rtol=sim.get("rtol", float, 1e-6), atol=sim.get("atol", float, 1e-8),
                  save_every=sim.get("save_every", float, 0.5), chunks=sim.get("chunks", int, 20),
                  max_steps=sim.get("max_steps", int, 1_000_000),
                  divergence_factor=sim.get("divergence_factor", float, 1e3))
    check_options(types.SimpleNamespace(**values), "simulation")
    opts = SimulationOptions(**values)
    t1 = sim.get("t1", float)
    if t1 <= 0:
        fail("simulation.t1", f"must be positive, got {t1}", "set t1 > 0 seconds")
    choice = dict(sign=sign, epsilon=sim.get("epsilon", float, 0.05),
                  eta0=sim.get("eta0", str, "zero"), estimates0=sim.get("estimates0", str, "zero"),
                  cost_scale=sim.get("cost_scale", float, 1.0),
                  adaptation_gain=sim.get("adaptation_gain", float, 1.0),
                  mu_hat0=sim.get("mu_hat0", str, "zero"), d_hat0=sim.get("d_hat0", float, 0.0))
    sim.done()
    for key, allowed in (("sign", ("exact", "tanh")), ("eta0", ("zero", "x0")),
                         ("estimates0", ("zero", "eta0")), ("mu_hat0", ("zero", "plant"))):
        if choice[key] not in allowed:
            fail(f"simulation.{key}", f"unknown choice {choice[key]!r}", f"use one of {allowed}")
    if choice["d_hat0"] < 0:
        fail("simulation.d_hat0", f"must be >= 0, got {choice['d_hat0']}", "set d_hat0 >= 0")
    for key in ("epsilon", "cost_scale", "adaptation_gain"):
        if not choice[key] > 0:
            fail(f"simulation.{key}", f"must be positive, got {choice[key]}", f"set {key} > 0")
    top.done()
    return Scenario(name=name, description=description, gains=gains, t1=t1, options=opts,
                    raw=data, **parts, **choice)
