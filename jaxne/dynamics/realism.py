"""Beyond the ideal loop: actuator limits, sampled-data control, sampled and lossy
communication, noisy sensing (README, "Beyond the ideal model").

The paper's guarantees hold for an ideal loop: unbounded inputs, continuous lossless
communication, exact measurements. :class:`Realism` groups four departures from it, each
``None`` (off) by default; with all four off the closed loop is the ideal one, bit for bit
(the field takes the very code path it took before these options existed).

- :class:`Actuators`: a limit on each coordinate of the **physical** input (the plant's own
  input coordinates, :meth:`jaxne.plants.ELPlant.physical_input`: the USV's body-frame surge
  force, sway force and yaw moment; an arm's joint torques), a hard clip or the smooth
  saturation ``limit tanh(tau / limit)``. The adaptive laws (EL_controller b, c) see the
  commanded input, not the applied one: while an input saturates, the tracking error they
  integrate is one the controller cannot remove, so ``mu_hat`` and ``d_hat`` wind up.
  ``anti_windup=True`` is conditional integration, the standard remedy: an agent's ``mu_hat'``
  and ``d_hat'`` are zero while any of its input coordinates saturates.
- :class:`Control` (sampled-data control): (EL_controller) runs at the instants ``k T_c`` on
  the state it measures then; the physical command and the adaptive laws' derivatives are
  held in between (zero-order hold: ``mu_hat`` and ``d_hat`` integrate the held rates).
- :class:`Communication`: what agents send over the graphs (the rows of ``s`` over the
  global digraph for (EstAct); ``xi``, ``zeta``, ``P_+(lambda)`` and ``rho`` over the coalition
  graphs for (TrackGrad) and (LagMulti)) is sampled at ``k T_comm`` and held by each receiver
  until the next packet arrives. Each arrow of each graph (each direction of an undirected
  edge) loses its packet with probability ``dropout`` per period, independently; a lost packet
  leaves the receiver with the last value it got. ``delay = d`` delivers the packet sent ``d``
  periods earlier (a ring buffer of ``d + 1`` messages per agent in the state). A receiver uses
  its own current value and its neighbours' held ones: ``sum_j a_ij (v_i(t) - v_j(t_k))``.
  At ``t = 0`` every receiver holds its neighbours' initial values.
- :class:`Sensing`: Gaussian noise on the ``x`` and ``x'`` the controller sees, standard
  deviations ``noise`` (one per coordinate of ``x``) and ``noise_rate`` (of ``x'``), drawn anew
  every ``period`` (default: the control period when control is sampled, else every step) and
  held in between. The auxiliary NE-seeking dynamics never measure the plant, so only the
  controller is affected.

Sample instants are ``k T`` from ``t = 0``; a rollout takes sample ``k`` at the step whose
start is nearest ``k T`` (so ``T`` is best a whole number of steps; it must be at least one).
Random draws use ``fold_in(fold_in(PRNGKey(seed), stream), k)``: the same for a period however
the horizon is chunked, and per Monte Carlo sample (``stream`` is the sample's index), the
same in sharded and unsharded runs. Sampled effects need a fixed-step solver (Heun or Euler).

The numbers (limits, periods, dropout probability, noise levels) are pytree leaves, so one
compiled program serves every value and a batch can ``vmap`` over a swept setting; what is
switched on, the saturation's form, anti-windup and the delay are static.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..errors import fail

__all__ = ["SETTINGS", "Actuators", "Communication", "Control", "Held", "Realism", "Sensing",
           "saturate", "with_setting"]


def _number(v, name: str, *, lo: float = 0.0, strict: bool = True, hi: float | None = None):
    """``v`` as a float64 array after checking it (traced values pass)."""
    if isinstance(v, jax.core.Tracer):
        return v
    arr = np.asarray(v, dtype=float) if not isinstance(v, (str, bytes, bool)) else None
    ok = (arr is not None and arr.dtype != object and np.all(np.isfinite(arr))
          and (np.all(arr > lo) if strict else np.all(arr >= lo))
          and (hi is None or np.all(arr < hi)))
    if not ok:
        want = f"> {lo:g}" if strict else f">= {lo:g}"
        want += "" if hi is None else f" and < {hi:g}"
        fail(name, f"must be finite and {want}, got {v!r}", f"set {name.split('.')[-1]} {want}")
    return jnp.asarray(arr)


def _seed(v, name: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) < 2**32:
        fail(name, f"must be an integer in [0, 2**32), got {v!r}", f"set {name} = 0")
    return int(v)


class Actuators(eqx.Module):
    """Per-coordinate limits on the physical input (``(r,)``, > 0), ``mode`` ``"clip"`` or
    ``"smooth"`` (``limit tanh(tau / limit)``), ``anti_windup`` (conditional integration)."""

    limit: Float[Array, " r"]
    mode: str = eqx.field(default="clip", static=True)
    anti_windup: bool = eqx.field(default=False, static=True)

    def __init__(self, limit, mode: str = "clip", anti_windup: bool = False):
        self.limit = _number(limit, "actuators.limit")
        if mode not in ("clip", "smooth"):
            fail("actuators.mode", f"unknown mode {mode!r}", "use 'clip' or 'smooth'")
        if not isinstance(anti_windup, bool):
            fail("actuators.anti_windup", f"must be true or false, got {anti_windup!r}",
                 "write anti_windup = true")
        self.mode, self.anti_windup = mode, anti_windup


class Control(eqx.Module):
    """Sampled-data control: (EL_controller) at period ``period`` (s), zero-order hold."""

    period: Float[Array, ""]

    def __init__(self, period):
        self.period = _number(period, "control.period")


class Communication(eqx.Module):
    """Sampled, lossy, delayed communication: ``period`` (s), ``dropout`` probability per arrow
    and period in ``[0, 1)``, ``delay`` in periods (an integer >= 0), ``seed``."""

    period: Float[Array, ""]
    dropout: Float[Array, ""]
    delay: int = eqx.field(default=0, static=True)
    seed: int = eqx.field(default=0, static=True)

    def __init__(self, period, dropout=0.0, delay: int = 0, seed: int = 0):
        self.period = _number(period, "communication.period")
        self.dropout = _number(dropout, "communication.dropout", strict=False, hi=1.0)
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 1000:
            fail("communication.delay", f"must be a whole number of periods in [0, 1000], got "
                 f"{delay!r}", "set delay = 0 (no delay) or a small integer")
        self.delay, self.seed = int(delay), _seed(seed, "communication.seed")


class Sensing(eqx.Module):
    """Gaussian measurement noise: ``noise`` ``(r,)`` std of ``x``, ``noise_rate`` ``(r,)`` of
    ``x'`` (default 0), redrawn every ``period`` s (``None``: the control period, else every
    step), ``seed``."""

    noise: Float[Array, " r"]
    noise_rate: Float[Array, " r"]
    period: Float[Array, ""] | None
    seed: int = eqx.field(default=0, static=True)

    def __init__(self, noise, noise_rate=None, period=None, seed: int = 0):
        self.noise = _number(noise, "sensing.noise", strict=False)
        self.noise_rate = (jnp.zeros_like(self.noise) if noise_rate is None
                           else _number(noise_rate, "sensing.noise_rate", strict=False))
        self.period = None if period is None else _number(period, "sensing.period")
        self.seed = _seed(seed, "sensing.seed")


class Realism(eqx.Module):
    """The departures from the ideal loop (module docstring), each ``None`` when off.

    ``stream`` is mixed into every random draw: Monte Carlo sets it to the sample's index.
    """

    actuators: Actuators | None = None
    control: Control | None = None
    communication: Communication | None = None
    sensing: Sensing | None = None
    stream: Array = eqx.field(default_factory=lambda: jnp.zeros((), jnp.uint32))

    def __check_init__(self):
        for name, cls in (("actuators", Actuators), ("control", Control),
                          ("communication", Communication), ("sensing", Sensing)):
            v = getattr(self, name)
            if v is not None and not isinstance(v, cls):
                fail(f"realism.{name}", f"expected a jaxne.{cls.__name__} or None, got "
                     f"{type(v).__name__}", f"pass {name}=jaxne.{cls.__name__}(...)")

    @property
    def ideal(self) -> bool:
        """Every effect off: the paper's loop."""
        return all(getattr(self, k) is None for k in ("actuators", "control", "communication",
                                                      "sensing"))

    @property
    def sampled(self) -> bool:
        """Some effect acts at sample instants (needs :meth:`ClosedLoop.sample` between steps)."""
        return any(getattr(self, k) is not None for k in ("control", "communication", "sensing"))

    def check(self, r: int, dt: float | None = None) -> None:
        """Shapes against the plant's ``r`` input coordinates; periods against the step ``dt``."""
        for name, arr in (("actuators.limit", None if self.actuators is None else self.actuators.limit),
                          ("sensing.noise", None if self.sensing is None else self.sensing.noise),
                          ("sensing.noise_rate", None if self.sensing is None else self.sensing.noise_rate)):
            if arr is not None and not isinstance(arr, jax.core.Tracer) and jnp.shape(arr)[-1:] != (r,):
                fail(name, f"expected one value per input coordinate, r = {r}, got shape "
                     f"{jnp.shape(arr)}", f"write a list of {r} numbers")
        if dt is None:
            return
        for name, eff in (("control", self.control), ("communication", self.communication),
                          ("sensing", self.sensing)):
            per = None if eff is None else eff.period
            if per is not None and not isinstance(per, jax.core.Tracer) and np.any(
                    np.asarray(per) < dt * (1 - 1e-9)):
                fail(f"{name}.period", f"{float(np.min(per)):g} s is shorter than the step dt = "
                     f"{dt:g} s", f"set {name}.period >= dt (a whole number of steps is best)")

    def to_dict(self) -> dict:
        """Every effect as plain values (``None`` when off), for ``summary.json``."""
        def plain(v):
            a = np.asarray(v)
            return a.tolist() if a.ndim else float(a)
        out = {}
        if self.actuators is not None:
            a = self.actuators
            out["actuators"] = {"limit": plain(a.limit), "mode": a.mode, "anti_windup": a.anti_windup}
        if self.control is not None:
            out["control"] = {"period": plain(self.control.period)}
        if self.communication is not None:
            c = self.communication
            out["communication"] = {"period": plain(c.period), "dropout": plain(c.dropout),
                                    "delay": c.delay, "seed": c.seed}
        if self.sensing is not None:
            s = self.sensing
            out["sensing"] = {"noise": plain(s.noise), "noise_rate": plain(s.noise_rate),
                              "period": None if s.period is None else plain(s.period), "seed": s.seed}
        return out


#: The settings :meth:`Realism.with_setting` changes, by table: ``(field, constructor)``.
SETTINGS = {
    "actuators": ("limit", "mode", "anti_windup"),
    "control": ("period",),
    "communication": ("period", "dropout", "delay", "seed"),
    "sensing": ("noise", "noise_rate", "period", "seed"),
}


def with_setting(realism: Realism, key: str, value: Any, *, r: int, dt: float) -> Realism:
    """``realism`` with ``TABLE.FIELD`` (a key of :data:`SETTINGS`, as in the TOML tables)
    set to ``value``; an effect that is off is switched on with its other fields at their
    defaults (``communication.period = dt``, no noise). A number for a per-coordinate field
    (``actuators.limit``, ``sensing.noise``) is used for every coordinate."""
    table, _, field = key.partition(".")
    if table not in SETTINGS or field not in SETTINGS[table]:
        known = [f"{t}.{f}" for t, fs in SETTINGS.items() for f in fs]
        fail(key, "is not a setting of the loop beyond the ideal model", f"use one of {known}")
    if field in ("limit", "noise", "noise_rate") and np.ndim(value) == 0:
        value = [float(value)] * r
    old = getattr(realism, table)
    kw: dict[str, Any]  # the new effect's arguments
    if table == "actuators":
        kw = {} if old is None else {"limit": old.limit, "mode": old.mode, "anti_windup": old.anti_windup}
        if old is None and field != "limit":
            fail(key, "the actuators have no limit yet", "set actuators.limit first")
        new = Actuators(**(kw | {field: value}))
    elif table == "control":
        new = Control(value)
    elif table == "communication":
        kw = ({"period": dt} if old is None else
              {"period": old.period, "dropout": old.dropout, "delay": old.delay, "seed": old.seed})
        new = Communication(**(kw | {field: value}))
    else:
        kw = ({"noise": [0.0] * r} if old is None else
              {"noise": old.noise, "noise_rate": old.noise_rate, "period": old.period, "seed": old.seed})
        new = Sensing(**(kw | {field: value}))
    out = eqx.tree_at(lambda R: getattr(R, table), realism, new, is_leaf=lambda v: v is None)
    out.check(r, dt)
    return out


def saturate(tau: Float[Array, "n r"], actuators: Actuators) -> Float[Array, "n r"]:
    """The applied physical input: ``clip(tau, -limit, limit)`` or ``limit tanh(tau / limit)``."""
    lim = actuators.limit
    if actuators.mode == "clip":
        return jnp.clip(tau, -lim, lim)
    return lim * jnp.tanh(tau / lim)


class Held(eqx.Module):
    """What the sampled effects hold between sample instants (a :class:`LoopState` field).

    ``clock``: the index of the last sample taken per effect (``-1`` before the first), as
    floats so that the state stays one dtype; ``tau``, ``dmu``, ``dd``: the held physical command
    and adaptive-law rates (control); ``noise_x``, ``noise_xd``: the held measurement noise;
    ``received``: per arrow, the message its receiver holds (``{"s": (E_g, n, r), "xi", "zeta":
    (E_c, m, r), "pl", "rho": (E_c, p)}``); ``buffer``: each agent's last ``delay + 1`` messages.
    Fields of effects that are off are ``None``. Derivatives are zero: only
    :meth:`jaxne.dynamics.ClosedLoop.sample` changes them.
    """

    clock: dict
    tau: Float[Array, "n r"] | None = None
    dmu: Float[Array, "n v"] | None = None
    dd: Float[Array, " n"] | None = None
    noise_x: Float[Array, "n r"] | None = None
    noise_xd: Float[Array, "n r"] | None = None
    received: dict | None = None
    buffer: dict | None = None


def sample_index(t, period, h):
    """The index of the sample instant nearest ``t`` among ``k period`` (``h``: the step; sample
    ``k`` is taken at the step whose start is within half a step of ``k period``)."""
    return jnp.floor(t / period + 0.5 * h / period + 1e-9)


def draw_key(seed: int, stream, k):
    """The key of sample ``k`` of stream ``stream`` for an effect seeded ``seed``."""
    base = jax.random.fold_in(jax.random.PRNGKey(seed), jnp.asarray(stream, jnp.uint32))
    return jax.random.fold_in(base, jnp.asarray(k, jnp.int32))

