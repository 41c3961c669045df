"""Results that outlast the process: trajectories and Monte Carlo series as netCDF files.

A run's trajectory is an :class:`xarray.Dataset` with named dimensions (``time``, ``agent``,
``coord``, ``local``, ``coupling``, ``member``, ``other``, ``parameter``), one variable per
:class:`jaxne.LoopState` field plus the controls ``u``, the tracking errors ``e`` and (when the
reference NE is known) the relative error ``error`` to it, each with ``long_name`` and
``units``. The file describes itself (CF-1.10, the global attribute ``Conventions``):

- every dimension has a coordinate variable: ``time`` (s), ``agent`` and ``other`` (the agents'
  names), ``coord`` (the plant's coordinate names, e.g. ``x, y, psi``), ``parameter``
  (``plant.param_names``), ``local``, ``coupling`` and ``member`` (row and member indices);
  ``coalition`` (each agent's coalition index, CF ``flag_values`` / ``flag_meanings``) and
  ``coalition_name`` label the agents;
- units are UDUNITS strings from the plant's declarations (:meth:`jaxne.plants.ELPlant.labels`).
  One array per quantity, as before: ``ds.x.sel(coord="psi")`` is the heading. Where the
  entries of an array have different units (the USV's ``x``: m, m, rad), its ``units`` lists
  one per entry of ``coord`` (``"m, m, rad"``, a comment says so) and the string coordinate
  variables ``coord_units``, ``force_units`` and ``parameter_units`` give each entry's unit, so
  a selection carries its own (``ds.x.sel(coord="psi").coord_units`` is ``"rad"``). Splitting
  arrays by coordinate would break ``ds.x`` for every reader and triple ``xi``, ``zeta`` and
  ``s``. A plant that declares nothing gets ``x[0], x[1], ...`` and units ``1``, with a comment
  saying so; the game's costs declare no unit, so multipliers are ``1`` (a comment says so);
- ``t_fault`` (s) is written only when there was a fault; no attribute is an empty string.

Written as netCDF
(:meth:`xarray.Dataset.to_netcdf`: netCDF4 when the ``netCDF4`` package is installed, netCDF3
through scipy otherwise), so ``xarray.open_dataset(path)`` reads it with no jaxne installed,
and so does any netCDF tool (ncdump, Panoply, MATLAB, R). The run's provenance is in the
attributes (JSON text). Why netCDF: self-describing named dimensions and units, a standard
that outlives this package, lazy reading of long runs; ``.npz`` has none of these.

:func:`load_trajectory` reads a file back as a :class:`jaxne.Trajectory` (its
``loop`` is ``None``; ``controls()`` returns the saved ones), enough to re-draw every figure.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
from typing import Any, NoReturn, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .dynamics import ClosedLoop, Gains, LoopOutputs, LoopState
from .errors import fail
from .io._files import atomic_path
from .metrics import relative_error

__all__ = ["Trajectory", "load_trajectory", "save_trajectory", "trajectory_dataset"]

#: LoopState field -> (dimensions after time, long name, kind of unit: see :func:`_units`)
_FIELDS = {
    "x": (("agent", "coord"), "configuration x (EL coordinates)", "coordinate"),
    "xdot": (("agent", "coord"), "velocity dx/dt", "rate"),
    "mu_hat": (("agent", "parameter"), "parameter estimate mu_hat (EL_controller b)", "parameter"),
    "d_hat": (("agent",), "disturbance-bound estimate d_hat (EL_controller c)", "bound"),
    "eta": (("agent", "coord"), "auxiliary NE-seeking state eta (AuxSys)", "coordinate"),
    "theta": (("agent", "coord"), "auxiliary velocity theta (AuxSys)", "rate"),
    "omega": (("agent", "local"), "local-constraint multiplier omega (LagMulti)", "multiplier"),
    "lam": (("agent", "coupling"), "coupling multiplier lambda (LagMulti)", "multiplier"),
    "rho": (("agent", "coupling"), "coupling consensus state rho (LagMulti)", "multiplier"),
    "xi": (("agent", "member", "coord"), "coalition gradient tracker xi (GradTrack)", "gradient"),
    "zeta": (("agent", "member", "coord"), "gradient tracking state zeta (GradTrack)", "gradient"),
    "s": (("agent", "other", "coord"), "estimate s_ij of agent j's action (EstAct)", "coordinate"),
}
#: the other variables: name -> (dimensions, long name, kind of unit, whether a file must have it)
_OUTPUTS = {
    "u": (("time", "agent", "coord"), "control input u (EL_controller a)", "force", True),
    "e": (("time", "agent", "coord"), "tracking error e = xdot - theta + (x - eta)", "rate", True),
    "tau": (("time", "agent", "coord"), "applied physical input tau (plant input coordinates, "
            "after the actuator limits)", "input", False),
    "x_star": (("agent", "coord"), "reference NE x* (oracle)", "coordinate", False),
    "error": (("time",), "relative error ||x - x*|| / ||x(0) - x*||", "ratio", False),
}
#: every variable a trajectory file has (or may have) -> its dimensions
_DIMS = {**{k: ("time",) + v[0] for k, v in _FIELDS.items()}, **{k: v[0] for k, v in _OUTPUTS.items()}}
#: what a file's ``status`` attribute may say (:attr:`Trajectory.status`)
STATUSES = ("ok", "diverged", "non-finite", "max_steps")
#: the CF version the files follow (global attribute ``Conventions``)
CONVENTIONS = "CF-1.10"

# ------------------------------------------------------------------------------ units
_FACTOR = re.compile(r"([A-Za-z]+)(-?[0-9]+)?")


def _factors(unit: str) -> dict | None:
    """A UDUNITS product such as ``"kg m2 s-1"`` as ``{"kg": 1, "m": 2, "s": -1}``; ``None``
    for any other form (a quotient, parentheses, a number)."""
    if unit == "1":
        return {}
    out = {}
    for part in unit.split():
        m = _FACTOR.fullmatch(part)
        if m is None:
            return None
        out[m[1]] = out.get(m[1], 0) + (int(m[2]) if m[2] else 1)
    return out


def _product(f: dict) -> str:
    text = " ".join(k if e == 1 else f"{k}{e}" for k, e in f.items() if e)
    return text or "1"


def _per_second(unit: str) -> str:
    """``unit / s``: ``"m"`` -> ``"m s-1"``, ``"1"`` -> ``"s-1"``."""
    f = _factors(unit)
    if f is None:
        return f"({unit}) s-1"
    f["s"] = f.get("s", 0) - 1
    return _product(f)


def _inverse(unit: str) -> str:
    """``1 / unit``: ``"m"`` -> ``"m-1"``, ``"N m"`` -> ``"N-1 m-1"``, ``"1"`` -> ``"1"``."""
    f = _factors(unit)
    return f"1/({unit})" if f is None else _product({k: -e for k, e in f.items()})


_NO_PLANT = "unknown plant"


def _default_labels(r: int, v: int):
    """The labels of a trajectory without its plant (a file read back and saved again)."""
    from .plants.base import PlantLabels

    one = ("1",) * r
    return PlantLabels(_NO_PLANT, tuple(f"x[{k}]" for k in range(r)), one, one, one,
                       tuple(f"mu[{k}]" for k in range(v)), ("1",) * v,
                       ("coordinates", "units", "force_units", "parameter_units", "input_units"))


def _units(kind: str, labels) -> tuple[str, dict]:
    """``(units, attrs)`` of a variable whose unit is of ``kind``: one UDUNITS string when its
    entries share a unit, else one per entry of ``coord`` (or ``parameter``) joined by ``", "``,
    with a ``comment`` saying so (and why a unit is ``1``)."""
    notes, along = [], None
    if kind == "coordinate":
        per, along, family = labels.units, "coord", "coord_units"
    elif kind == "rate":
        per, along, family = tuple(_per_second(u) for u in labels.units), "coord", None
    elif kind == "gradient":
        per, along, family = tuple(_inverse(u) for u in labels.units), "coord", None
        notes.append("the gradient of the coalition's cost (times loop.cost_scale) in each "
                     "coordinate: 1 / the coordinate's unit, the game's cost being a pure number "
                     "(a game declares no unit)")
    elif kind in ("force", "bound"):
        per, along, family = labels.force_units, "coord", "force_units"
    elif kind == "input":
        per, along = labels.input_units, "coord"
        family = "force_units" if labels.input_units == labels.force_units else "input_units"
    elif kind == "parameter":
        per, along, family = labels.parameter_units, "parameter", "parameter_units"
    elif kind == "multiplier":
        per, family = ("1",), None
        notes.append("the game's cost (times loop.cost_scale) per unit of the constraint row; a "
                     "game declares no units for its costs and constraints, so jaxne writes 1")
    else:  # "ratio"
        per, family = ("1",), None
    source = {"coordinate": "units", "rate": "units", "gradient": "units", "force": "force_units",
              "bound": "force_units", "input": "input_units", "parameter": "parameter_units"}.get(kind)
    if source in labels.undeclared:
        who = f"{labels.plant} declares" if labels.plant != _NO_PLANT else \
            "this trajectory has no plant (it was read from a file), so it has"
        notes.append(f"{who} no {source} (jaxne.plants.ELPlant.{source}), so jaxne writes 1")
    if len(set(per)) <= 1:
        return (per[0] if per else "1"), ({"comment": "; ".join(notes)} if notes else {})
    names = labels.coordinates if along == "coord" else labels.parameter_names
    if kind == "bound":
        notes.insert(0, f"one bound on every entry of the generalised force u, in that entry's "
                     f"unit: units lists one unit per entry of {along} ({', '.join(names)})")
    else:
        where = f"; also the coordinate variable {family}" if family else ""
        notes.insert(0, f"units lists one unit per entry of {along} ({', '.join(names)}), in "
                     f"order{where}: no single unit fits the whole array")
    return ", ".join(per), {"comment": "; ".join(notes)}


def _coords(game, ts, labels, coalition_names, members: int) -> dict:
    """The coordinate variables: a label (and where it helps a unit) for every dimension."""
    names = list(game.names) if game.names else [f"agent {a}" for a in range(game.n)]
    index = np.asarray(game.coalition_index, dtype=np.int32)
    given = list(coalition_names or ())
    cnames = [str(given[i]) if i < len(given) else f"coalition {i + 1}"
              for i in range(game.num_coalitions)]
    count = lambda k: np.arange(k, dtype=np.int32)
    coords = {
        "time": ("time", ts, {"standard_name": "time", "long_name": "time", "units": "s", "axis": "T"}),
        "agent": ("agent", names, {"long_name": "agent"}),
        "coalition": ("agent", index, {
            "long_name": "the agent's coalition (index from 0; its name in coalition_name)",
            "flag_values": count(game.num_coalitions),
            "flag_meanings": " ".join("_".join(c.split()) or "unnamed" for c in cnames)}),
        "coalition_name": ("agent", [cnames[i] for i in index],
                           {"long_name": "name of the agent's coalition"}),
        "coord": ("coord", list(labels.coordinates),
                  {"long_name": f"generalised coordinate of the plant ({labels.plant})"}),
        "coord_units": ("coord", list(labels.units), {"long_name": "unit of each generalised coordinate"}),
        "force_units": ("coord", list(labels.force_units),
                        {"long_name": "unit of each entry of a generalised force (u, d_hat)"}),
        "parameter": ("parameter", list(labels.parameter_names),
                      {"long_name": "entry of the plant's parameter vector mu (mu_hat's columns)"}),
        "parameter_units": ("parameter", list(labels.parameter_units),
                            {"long_name": "unit of each plant parameter"}),
        "local": ("local", count(game.q), {"long_name": "row of the agent's local constraint "
                                                        "B_a x_a <= b_a", "units": "1"}),
        "coupling": ("coupling", count(game.p), {
            "long_name": "row of the coalition's coupling constraint sum_j G_ij x_ij <= sum_j g_ij "
                         "(each agent's copy of its multiplier)", "units": "1"}),
        "member": ("member", count(members), {
            "long_name": "j-th member of the agent's coalition (xi[a, j]: the coalition's gradient "
                         "in that member's action; unused past the coalition's size)", "units": "1"}),
        "other": ("other", names, {"long_name": "the agent j whose action s[a, j] estimates"}),
    }
    if labels.input_units != labels.force_units:
        coords["input_units"] = ("coord", list(labels.input_units),
                                 {"long_name": "unit of each entry of the physical input tau"})
    return coords


def trajectory_dataset(traj, game, *, x_star=None, attrs: dict | None = None,
                       coalition_names=None):
    """The :class:`xarray.Dataset` of a :class:`jaxne.Trajectory` of ``game``
    (``x_star``: the reference NE, adds ``error`` and ``x_star``; ``attrs``: JSON-ready
    metadata, stored as JSON text; ``coalition_names``: one per coalition, default
    ``coalition 1``, ... as in the figures).

    Every variable has ``long_name`` and ``units`` (UDUNITS, from the plant's declarations,
    :meth:`jaxne.plants.ELPlant.labels`), every dimension a coordinate variable, and the
    global attributes follow CF (``Conventions``); no attribute is an empty string."""
    import xarray as xr

    from ._version import __version__

    ts = np.asarray(traj.ts, dtype=float)
    n, r = game.n, game.r
    states = {name: np.asarray(getattr(traj.states, name), dtype=float) for name in _FIELDS}
    labels = traj.loop.plant.labels() if traj.loop is not None else _default_labels(
        r, states["mu_hat"].shape[-1])
    values = dict(states)
    u, e = traj.controls()
    values["u"], values["e"] = np.asarray(u, dtype=float), np.asarray(e, dtype=float)
    if traj.loop is not None or (traj.saved_outputs is not None and traj.saved_outputs.tau is not None):
        values["tau"] = np.asarray(traj.inputs(), dtype=float)
    if x_star is not None:
        values["x_star"] = np.asarray(x_star, dtype=float).reshape(n, r)
        values["error"] = np.asarray(traj.error_to(values["x_star"]), dtype=float)
    data, empty = {}, []
    for name, v in values.items():
        if v.size == 0:  # netCDF3 has no empty fixed dimension (0 means unlimited): left out
            empty.append(name)
            continue
        long_name, kind = _FIELDS[name][1:] if name in _FIELDS else _OUTPUTS[name][1:3]
        units, extra = _units(kind, labels)
        data[name] = (_DIMS[name], v, {"long_name": long_name, "units": units, **extra})
    meta = {"Conventions": CONVENTIONS,
            "title": f"jaxne trajectory of {(attrs or {}).get('scenario') or 'a run'}",
            "source": f"jaxne {__version__} (Trajectory.save)", "plant": labels.plant,
            "status": traj.status, "message": traj.message, "wall_time_s": float(traj.wall_time),
            "fault_agents": json.dumps(list(traj.fault_agents)),
            "gains": json.dumps(traj.gains.to_dict()),
            "jaxne": json.dumps(attrs or {}, default=str)}
    if traj.t_fault is not None:  # seconds; no attribute at all when there was no fault
        meta["t_fault"] = float(traj.t_fault)
    if empty:
        meta["comment"] = (f"{', '.join(empty)} not written: empty (a game without local or "
                           "coupling constraints has no multipliers); read back as empty arrays")
    meta = {k: v for k, v in meta.items() if not (isinstance(v, str) and not v.strip())}
    coords = _coords(game, ts, labels, coalition_names, states["xi"].shape[2])
    coords = {k: v for k, v in coords.items() if len(v[1])}  # a dimension of size 0 is left out
    ds = xr.Dataset(data, coords=coords, attrs=meta)
    for name in ds.coords:  # CF: no fill value on a coordinate variable
        ds[name].encoding["_FillValue"] = None
    return ds


def save_trajectory(traj, path, game, *, x_star=None, attrs: dict | None = None,
                    coalition_names=None) -> pathlib.Path:
    """Write :func:`trajectory_dataset` to ``path`` (netCDF), atomically (temporary name, then
    rename): an interrupted write leaves no half file."""

    path = pathlib.Path(path)
    ds = trajectory_dataset(traj, game, x_star=x_star, attrs=attrs, coalition_names=coalition_names)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp)
    return path


_FIX = "pass a trajectory.nc written by jaxne run (or Trajectory.save); re-run to make a new one"


def _one_line(text, limit: int = 200) -> str:
    return " ".join(str(text).split())[:limit]


def _shown(value, limit: int = 60) -> str:
    """An attribute's value as an error message shows it: text quoted, numbers plain."""
    return repr(_one_line(value, limit)) if isinstance(value, str) else _one_line(value, limit)


def _empty(ds, name) -> bool:
    """Whether state field ``name`` is left out of ``ds`` because it is empty: one of its
    dimensions (``local``, ``coupling``, ``parameter``) is absent, of size 0."""
    return name in _FIELDS and any(d not in ds.sizes for d in _DIMS[name]) and all(
        d in ds.sizes for d in ("time", "agent", "coord"))


def _field(ds, name) -> np.ndarray:
    if name in ds.variables:
        return np.asarray(ds[name].values)
    return np.zeros(tuple(ds.sizes.get(d, 0) for d in _DIMS[name]))


def _check_dataset(ds, path) -> tuple:
    """Refuse, with one line naming ``path`` and what is wrong, a dataset that is not a
    trajectory as jaxne writes it (now or before issue 32: files without the dimension labels,
    with ``t_fault = ""``, still load); return ``(t_fault, fault_agents, gains)`` parsed."""

    def bad(problem) -> NoReturn:
        fail("trajectory", f"{path}: {problem}", _FIX)

    missing = [k for k in ("time", *_FIELDS, "u", "e") if k not in ds.variables
               and not _empty(ds, k)]
    if missing:
        bad(f"has no variable {', '.join(missing)} (a jaxne trajectory has time, every LoopState "
            "field, u and e)")
    for name, dims in {"time": ("time",), **_DIMS}.items():
        if name not in ds.variables:
            continue
        var = ds[name]
        if var.dims != dims:
            bad(f"variable {name!r} has dimensions {var.dims}, expected {dims}")
        if not np.issubdtype(var.dtype, np.number) or np.issubdtype(var.dtype, np.complexfloating):
            bad(f"variable {name!r} holds {var.dtype}, not real numbers")
    t = np.asarray(ds["time"].values, dtype=float)
    if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        bad("its time coordinate is empty, not finite or not increasing")
    if "agent" not in ds.variables:
        bad("has no agent coordinate (the agents' names)")
    if ds.sizes["other"] != ds.sizes["agent"]:
        bad(f"dimension other has {ds.sizes['other']} entries and agent {ds.sizes['agent']}; "
            "both count the agents")
    if "coalition" not in ds.variables:
        bad("has no coalition coordinate (each agent's coalition index, which the figures colour by)")
    c = ds["coalition"]
    if c.dims != ("agent",) or not np.issubdtype(c.dtype, np.integer):
        bad(f"its coalition coordinate has dimensions {c.dims} and type {c.dtype}, expected "
            "integers over ('agent',)")
    index = np.asarray(c.values)
    if index.min() < 0 or np.any(np.diff(index) < 0) or len(np.unique(index)) != index.max() + 1:
        bad(f"its coalition indices {index.tolist()} do not number the coalitions 0, 1, ... in "
            "agent order")
    a, n = ds.attrs, ds.sizes["agent"]
    for key in ("status", "gains"):
        if key not in a:
            bad(f"has no {key!r} attribute")
    if str(a["status"]) not in STATUSES:
        bad(f"attribute status = {_shown(a['status'])} is not one of {list(STATUSES)}")
    try:
        gains = Gains(**json.loads(a["gains"]))
    except (TypeError, ValueError) as exc:  # ValidationError is a ValueError
        bad(f"attribute gains = {_shown(a['gains'], 80)} is not the JSON of a jaxne.Gains "
            f"({_one_line(exc, 120)})")
    t_fault = a.get("t_fault", "")
    if isinstance(t_fault, str) and t_fault == "":  # no fault, as files before issue 32 said it
        t_fault = None
    else:
        try:
            if isinstance(t_fault, (bool, np.bool_)):
                raise TypeError
            t_fault = float(t_fault)
        except (TypeError, ValueError):
            t_fault = math.nan
        if not math.isfinite(t_fault):
            bad(f"attribute t_fault = {_shown(a['t_fault'])} is not a finite time in "
                "seconds (it is absent when the run had no fault)")
    raw = a.get("fault_agents", "[]")
    try:
        agents = json.loads(raw)
    except (TypeError, ValueError):
        agents = None
    if not (isinstance(agents, list) and all(isinstance(k, int) and not isinstance(k, bool)
                                             and 0 <= k < n for k in agents)):
        bad(f"attribute fault_agents = {_shown(raw)} is not a JSON list of agent indices "
            f"0..{n - 1}")
    try:
        wall = float(a.get("wall_time_s", 0.0))
    except (TypeError, ValueError):
        bad(f"attribute wall_time_s = {_shown(a['wall_time_s'])} is not a number of seconds")
    return t_fault, tuple(agents), gains, wall


def _read(path):
    """``(trajectory, dataset)`` of a trajectory file, checked (:func:`_check_dataset`)."""
    import xarray as xr

    if pathlib.Path(path).is_dir():
        fail("trajectory", f"{path} is a folder, not a trajectory file",
             f"pass the file in it: {pathlib.Path(path) / 'trajectory.nc'}")
    if not pathlib.Path(path).is_file():
        fail("trajectory", f"no file {path}", _FIX)
    try:
        with xr.open_dataset(path, decode_times=False, decode_timedelta=False) as ds:
            ds = ds.load()
    except Exception as exc:  # noqa: BLE001 - any reader failure means the same to the user
        fail("trajectory", f"{path} is not a readable jaxne trajectory ({type(exc).__name__}: "
             f"{_one_line(exc)})", _FIX)
    t_fault, agents, gains, wall = _check_dataset(ds, path)
    # a loaded trajectory holds numpy arrays in the fields a live one fills with JAX arrays
    host = lambda a: cast(Array, np.asarray(a))
    fields: dict[str, Any] = {name: _field(ds, name) for name in _FIELDS}
    states = LoopState(**fields)
    saved = LoopOutputs(u=host(ds["u"].values), e=host(ds["e"].values),
                        tau=host(ds["tau"].values) if "tau" in ds else None)
    traj = Trajectory(ts=np.asarray(ds["time"].values), states=states, status=str(ds.attrs["status"]),
                      message=str(ds.attrs.get("message", "")), t_fault=t_fault, fault_agents=agents,
                      wall_time=wall, loop=None, gains=gains, saved_outputs=saved)
    return traj, ds


def load_trajectory(path):
    """Read a trajectory file back as a :class:`jaxne.Trajectory`.

    The loop is not stored (``loop`` is ``None``): ``controls()`` returns the saved ``u`` and
    ``e``. The file's provenance is in its attributes: ``xarray.open_dataset(p).attrs``.
    Raises :class:`jaxne.errors.ValidationError` (one line naming the file, what is wrong and
    the fix) for a missing, damaged or foreign file: a variable or the ``coalition``
    coordinate missing, a variable of other dimensions, attributes (``status``, ``gains``,
    ``t_fault``, ``fault_agents``) that do not parse. Files written before the dimension labels
    and units of issue 32 load too.
    """
    return _read(path)[0]


class Trajectory(eqx.Module):
    """A saved rollout: ``ts`` ``(T,)`` and ``states`` (a :class:`LoopState` with a time axis).

    ``status`` is ``"ok"``, ``"diverged"``, ``"non-finite"`` or ``"max_steps"``; ``message``
    says what happened, ``t_fault`` when and ``fault_agents`` where. Saved times after a fault
    are dropped.
    """

    ts: np.ndarray
    states: LoopState
    status: str
    message: str
    t_fault: float | None
    fault_agents: tuple[int, ...]
    wall_time: float
    loop: ClosedLoop | None
    gains: Gains
    saved_outputs: LoopOutputs | None = None

    @property
    def x(self) -> Float[Array, "T n r"]:
        """Plant configurations ``x(t)``."""
        return self.states.x

    @property
    def positions(self) -> Float[Array, "T n 2"]:
        """The first two coordinates of ``x`` (a USV's position)."""
        return self.states.x[..., :2]

    @property
    def headings(self) -> Float[Array, "T n"]:
        """The third coordinate of ``x`` (a USV's heading, radians)."""
        return self.states.x[..., 2]

    @property
    def local_multipliers(self) -> Float[Array, "T n q"]:
        """``omega(t)``, the local-constraint multipliers (LagMulti)."""
        return self.states.omega

    @property
    def coupling_multipliers(self) -> Float[Array, "T n p"]:
        """``P_+(lambda(t))``, the coupling-constraint multipliers (LagMulti)."""
        return jax.nn.relu(self.states.lam)

    @property
    def estimates(self) -> Float[Array, "T n n r"]:
        """``s(t)`` with ``s_pp = eta_p``: every agent's estimate of every action (EstAct)."""
        return self.states.estimates()

    @property
    def eta(self) -> Float[Array, "T n r"]:
        """The auxiliary NE-seeking states ``eta(t)``."""
        return self.states.eta

    def error_to(self, x_star) -> Float[Array, " T"]:
        """``||x(t) - x*|| / ||x(0) - x*||`` (:func:`jaxne.metrics.relative_error`)."""
        return relative_error(self.states.x, x_star)

    def controls(self) -> tuple[Float[Array, "T n r"], Float[Array, "T n r"]]:
        """``(u(t), e(t))`` re-evaluated at the saved states (EL coordinates); a trajectory read
        from a file (:meth:`jaxne.Trajectory.load`) returns the saved ones."""
        if self.saved_outputs is not None:
            return self.saved_outputs.u, self.saved_outputs.e
        out = _outputs(self.loop, jnp.asarray(self.ts), self.states, self.gains)
        return out.u, out.e

    def inputs(self) -> Float[Array, "T n r"]:
        """The physical input applied to each plant at the saved times, after the actuator
        limits (:class:`jaxne.Actuators`), in the plant's own input coordinates
        (:meth:`jaxne.plants.ELPlant.physical_input`: the USV's body-frame surge force, sway
        force and yaw moment; an arm's joint torques). With sampled control it is the command
        held over the step that ends at the saved time. A trajectory read from a file returns
        the saved ones."""
        if self.saved_outputs is not None and self.saved_outputs.tau is not None:
            return self.saved_outputs.tau
        if self.loop is None:
            fail("trajectory", "this trajectory has no loop and no saved inputs",
                 "re-run it with this jaxne (its files store the inputs as 'tau')")
        return _inputs(self.loop, jnp.asarray(self.ts), self.states, self.gains)

    @staticmethod
    def load(path) -> Trajectory:
        """Read a trajectory file (``trajectory.nc``, written by :meth:`save` or ``jaxne run``)
        back as a :class:`jaxne.Trajectory`, with the checks of
        :func:`jaxne._trajectory.load_trajectory` (``jaxne.load_trajectory``, the first
        release's name, still works): one :class:`jaxne.errors.ValidationError` line naming the
        file, what is wrong and the fix for a missing, damaged or foreign file. The loop is not
        stored (``loop`` is ``None``): :meth:`controls` returns the saved ``u`` and ``e``."""
        return load_trajectory(path)

    def save(self, path, game, *, x_star=None, attrs: dict | None = None, coalition_names=None):
        """Write this trajectory of ``game`` to a netCDF file (:func:`jaxne._trajectory.save_trajectory`;
        ``coalition_names``: one per coalition, e.g. the :class:`jaxne.Scene`'s)."""
        return save_trajectory(self, path, game, x_star=x_star, attrs=attrs,
                               coalition_names=coalition_names)


@eqx.filter_jit
def _outputs(loop, ts, states, gains):
    return jax.vmap(loop.outputs, in_axes=(0, 0, None))(ts, states, gains)


@eqx.filter_jit
def _inputs(loop, ts, states, gains):
    out = jax.vmap(loop.outputs, in_axes=(0, 0, None))(ts, states, gains)
    if out.tau is not None:
        return out.tau
    phys = lambda p, x, u: p.physical_input(x, u)
    return jax.vmap(lambda x, u: jax.vmap(phys)(loop.plant, x, u))(states.x, out.u)
