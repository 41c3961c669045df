"""Results that outlast the process: trajectories and Monte Carlo series as netCDF files.

A run's trajectory is an :class:`xarray.Dataset` with named dimensions (``time``, ``agent``,
``coord``, ``local``, ``coupling``, ``member``, ``other``, ``parameter``), one variable per
:class:`jaxne.LoopState` field plus the controls ``u``, the tracking errors ``e`` and (when the
reference NE is known) the relative error ``error`` to it, each with ``long_name`` and
``units``; agent names and coalitions are coordinates. Written as netCDF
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
import pathlib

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

#: LoopState field -> (dimensions after time, long name, units)
_FIELDS = {
    "x": (("agent", "coord"), "configuration x (EL coordinates)", "plant units"),
    "xdot": (("agent", "coord"), "velocity dx/dt", "plant units / s"),
    "mu_hat": (("agent", "parameter"), "parameter estimate mu_hat (EL_controller b)", "plant units"),
    "d_hat": (("agent",), "disturbance-bound estimate d_hat (EL_controller c)", "plant units"),
    "eta": (("agent", "coord"), "auxiliary NE-seeking state eta (AuxSys)", "plant units"),
    "theta": (("agent", "coord"), "auxiliary velocity theta (AuxSys)", "plant units / s"),
    "omega": (("agent", "local"), "local-constraint multiplier omega (LagMulti)", "cost units"),
    "lam": (("agent", "coupling"), "coupling multiplier lambda (LagMulti)", "cost units"),
    "rho": (("agent", "coupling"), "coupling consensus state rho (LagMulti)", "cost units"),
    "xi": (("agent", "member", "coord"), "coalition gradient tracker xi (GradTrack)", "cost units"),
    "zeta": (("agent", "member", "coord"), "gradient tracking state zeta (GradTrack)", "cost units"),
    "s": (("agent", "other", "coord"), "estimate s_ij of agent j's action (EstAct)", "plant units"),
}


def _coords(game, r: int, plant) -> dict:
    names = list(game.names) if game.names else [f"agent {a}" for a in range(game.n)]
    labels = getattr(type(plant), "COORDINATES", None) if plant is not None else None
    coords = {"agent": names, "coalition": ("agent", np.asarray(game.coalition_index, dtype=np.int32)),
              "coord": list(labels) if labels and len(labels) == r else [f"x{k}" for k in range(r)],
              "other": names}
    return coords


def trajectory_dataset(traj, game, *, x_star=None, attrs: dict | None = None):
    """The :class:`xarray.Dataset` of a :class:`jaxne.Trajectory` of ``game``
    (``x_star``: the reference NE, adds ``error`` and ``x_star``; ``attrs``: JSON-ready
    metadata, stored as JSON text)."""
    import xarray as xr

    ts = np.asarray(traj.ts, dtype=float)
    n, r = game.n, game.r
    plant = None if traj.loop is None else traj.loop.plant
    data = {}
    for name, (dims, long_name, units) in _FIELDS.items():
        v = np.asarray(getattr(traj.states, name), dtype=float)
        data[name] = (("time",) + dims, v, {"long_name": long_name, "units": units})
    u, e = traj.controls()
    data["u"] = (("time", "agent", "coord"), np.asarray(u, dtype=float),
                 {"long_name": "control input u (EL_controller a)", "units": "plant units"})
    data["e"] = (("time", "agent", "coord"), np.asarray(e, dtype=float),
                 {"long_name": "tracking error e = xdot - theta + (x - eta)", "units": "plant units / s"})
    if traj.loop is not None or (traj.saved_outputs is not None and traj.saved_outputs.tau is not None):
        data["tau"] = (("time", "agent", "coord"), np.asarray(traj.inputs(), dtype=float),
                       {"long_name": "applied physical input tau (plant input coordinates, after "
                        "the actuator limits)", "units": "plant units"})
    if x_star is not None:
        xs = np.asarray(x_star, dtype=float).reshape(n, r)
        data["x_star"] = (("agent", "coord"), xs, {"long_name": "reference NE x* (oracle)",
                                                   "units": "plant units"})
        data["error"] = (("time",), np.asarray(traj.error_to(xs), dtype=float),
                         {"long_name": "relative error ||x - x*|| / ||x(0) - x*||", "units": "1"})
    meta = {"status": traj.status, "message": traj.message, "wall_time_s": float(traj.wall_time),
            "t_fault": "" if traj.t_fault is None else float(traj.t_fault),
            "fault_agents": json.dumps(list(traj.fault_agents)),
            "gains": json.dumps(traj.gains.to_dict()),
            "jaxne": json.dumps(attrs or {}, default=str)}
    ds = xr.Dataset(data, coords={"time": ("time", ts, {"units": "s", "long_name": "time"}),
                                  **_coords(game, r, plant)}, attrs=meta)
    return ds


def save_trajectory(traj, path, game, *, x_star=None, attrs: dict | None = None) -> pathlib.Path:
    """Write :func:`trajectory_dataset` to ``path`` (netCDF), atomically (temporary name, then
    rename): an interrupted write leaves no half file."""

    path = pathlib.Path(path)
    ds = trajectory_dataset(traj, game, x_star=x_star, attrs=attrs)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp)
    return path


def load_trajectory(path):
    """Read a trajectory file back as a :class:`jaxne.Trajectory`.

    The loop is not stored (``loop`` is ``None``): ``controls()`` returns the saved ``u`` and
    ``e``. The file's provenance is in its attributes: ``xarray.open_dataset(p).attrs``.
    Raises :class:`jaxne.errors.ValidationError` for a missing, damaged or foreign file.
    """
    import xarray as xr


    fix = "pass a trajectory.nc written by jaxne run (or Trajectory.save); re-run to make a new one"
    if not pathlib.Path(path).is_file():
        fail("trajectory", f"no file {path}", fix)
    try:
        with xr.open_dataset(path) as ds:
            ds = ds.load()
        states = LoopState(**{name: np.asarray(ds[name].values) for name in _FIELDS})
        a = ds.attrs
        saved = LoopOutputs(u=np.asarray(ds["u"].values), e=np.asarray(ds["e"].values),
                            tau=np.asarray(ds["tau"].values) if "tau" in ds else None)
        gains = Gains(**json.loads(a["gains"]))
        status, message = str(a["status"]), str(a["message"])
    except Exception as exc:  # noqa: BLE001 - any reader failure means the same to the user
        fail("trajectory", f"{path} is not a readable jaxne trajectory ({type(exc).__name__}: "
             f"{str(exc)[:200]})", fix)
    t_fault = a.get("t_fault", "")
    return Trajectory(ts=np.asarray(ds["time"].values), states=states, status=status, message=message,
                      t_fault=None if t_fault == "" else float(t_fault),
                      fault_agents=tuple(json.loads(a.get("fault_agents", "[]"))),
                      wall_time=float(a.get("wall_time_s", 0.0)), loop=None, gains=gains,
                      saved_outputs=saved)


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
        from a file (:func:`jaxne.load_trajectory`) returns the saved ones."""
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

    def save(self, path, game, *, x_star=None, attrs: dict | None = None):
        """Write this trajectory of ``game`` to a netCDF file (:func:`jaxne._trajectory.save_trajectory`)."""
        return save_trajectory(self, path, game, x_star=x_star, attrs=attrs)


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
