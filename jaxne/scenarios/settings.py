"""The ``[gains]`` and ``[simulation]`` tables of a scenario file, over any Problem's values.

``[simulation]`` holds the numerical options (:class:`jaxne.SimulationOptions`: ``solver``,
``dt``, ``rtol``, ``atol``, ``save_every``, ``chunks``, ``max_steps``, ``divergence_factor``,
``dt_after``: a step schedule, a list of ``[t, dt]`` pairs),
the horizon ``t1`` and the loop options (:class:`jaxne.LoopOptions`: ``sign``, ``epsilon``,
``eta0``, ``estimates0``, ``cost_scale``, ``adaptation_gain``, ``mu_hat0``, ``d_hat0``).
A key that is absent keeps the base value (the Problem's own, or the defaults).

``[actuators]``, ``[control]``, ``[communication]`` and ``[sensing]`` switch on the loop's
departures from the ideal model (:class:`jaxne.Realism`); a table that is absent keeps the
base's effect (off by default).

``[sampling]`` (alias ``[montecarlo]``) holds how Monte Carlo, sweeps and tuning draw the
random disturbances and plants (:class:`MCConfig`, re-exported as ``jaxne.montecarlo.MCConfig``
and ``jaxne.batch.MCConfig``; it lives on this floor so that a scenario file can set it): one
key per field; a key that is absent keeps the base problem's value, and a field no one sets is
sized to the plant when the draws are made (:func:`jaxne.batch._draws.sized_config`).
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
from typing import cast

import equinox as eqx
import numpy as np

from .._options import SimulationOptions, check_options, default_solver_name
from ..dynamics import GAIN_NAMES, Actuators, Communication, Control, Gains, LoopOptions, Realism, Sensing
from ..errors import JaxneError, fail
from .tables import Table

__all__ = ["MCConfig", "SAMPLING_FIELDS", "read_gains", "read_realism", "read_sampling",
           "read_simulation"]

_NUMERIC = {"solver": str, "dt": float, "rtol": float, "atol": float, "save_every": float,
            "chunks": int, "max_steps": int, "divergence_factor": float}
_LOOP = {"sign": str, "epsilon": float, "eta0": str, "estimates0": str, "cost_scale": float,
         "adaptation_gain": float, "mu_hat0": str, "d_hat0": float}


#: MCConfig's fields, their kinds and today's (the Table-I USV's) defaults; the fields of
#: ``PLANT_SIZED`` are sized to each problem's plant when left out (jaxne.batch._draws.sized_config).
SAMPLING_FIELDS = {"amplitude": (float, 3.0), "max_frequency": (float, 1.0), "components": (int, 2),
                   "square_amplitude": (float, 0.5), "square_max_frequency": (float, 0.5),
                   "noise_amplitude": (float, 0.2), "noise_interval": (float, 1.0),
                   "mu_spread": (float, 0.2)}
PLANT_SIZED = ("amplitude", "square_amplitude", "noise_amplitude", "mu_spread")


class MCConfig(eqx.Module):
    """Bounds of the random inputs that Monte Carlo, sweeps and tuning draw (physical units of
    the plant's frame: ``force_units``), checked when made (a bad value names its field,
    ``config.NAME``).

    ``amplitude``: total sinusoid amplitude per channel; ``max_frequency`` (rad/s);
    ``components``: sinusoids per channel; ``square_amplitude``, ``square_max_frequency``;
    ``noise_amplitude`` and ``noise_interval`` (s) of the piecewise-constant noise;
    ``mu_spread``: relative spread of the true plant parameters around the nominal ones.

    **Sized to the plant.** A field left out reads as the Table-I USV's default (3, 1, 2, 0.5,
    0.5, 0.2, 1, 0.2: what every release drew), and the four that depend on the plant
    (``amplitude``, ``square_amplitude``, ``noise_amplitude``, ``mu_spread``; listed in
    ``plant_sized``) are replaced by the plant's own when the draws are made
    (:func:`jaxne.batch._draws.sized_config`, which :func:`jaxne.batch.sample_batch` applies): the
    disturbance gives the plant the acceleration the USV defaults give the 23.8 kg ship, and
    the spread is the largest of 20 %, 10 %, 5 %, ... that keeps every drawn plant's inertia
    above half the nominal's. On the USV both are exactly the defaults. A field given is used
    as given (``MCConfig(amplitude=0.1)``: 0.1 on any plant). ``plant_sized`` may be passed to
    choose the sized fields explicitly (``plant_sized=()``: every number as written); a sized
    config keeps it, as the record of which numbers came from the plant.
    """

    amplitude: float
    max_frequency: float
    components: int
    square_amplitude: float
    square_max_frequency: float
    noise_amplitude: float
    noise_interval: float
    mu_spread: float
    plant_sized: tuple = eqx.field(static=True)

    def __init__(self, amplitude=None, max_frequency=None, components=None, square_amplitude=None,
                 square_max_frequency=None, noise_amplitude=None, noise_interval=None,
                 mu_spread=None, plant_sized=None):
        given = dict(amplitude=amplitude, max_frequency=max_frequency, components=components,
                     square_amplitude=square_amplitude, square_max_frequency=square_max_frequency,
                     noise_amplitude=noise_amplitude, noise_interval=noise_interval,
                     mu_spread=mu_spread)
        for name, value in given.items():
            setattr(self, name, SAMPLING_FIELDS[name][1] if value is None else value)
        if plant_sized is None:
            plant_sized = tuple(k for k in PLANT_SIZED if given[k] is None)
        elif isinstance(plant_sized, str) or not all(k in PLANT_SIZED for k in plant_sized):
            fail("config.plant_sized", f"must list some of {list(PLANT_SIZED)}, got "
                 f"{plant_sized!r}", "pass plant_sized=() or a tuple of those names")
        self.plant_sized = tuple(k for k in PLANT_SIZED if k in plant_sized)

    def __check_init__(self):
        for name in ("amplitude", "max_frequency", "square_amplitude", "square_max_frequency",
                     "noise_amplitude", "noise_interval", "mu_spread"):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
            ok = ok and math.isfinite(v) and (v > 0 if name == "noise_interval" else v >= 0)
            want = "> 0" if name == "noise_interval" else ">= 0"
            if name == "mu_spread":  # a relative spread of 1 or more allows zero or negative masses
                ok, want = ok and v < 1, "in [0, 1)"
            if not ok:
                fail(f"config.{name}", f"must be a finite number {want}, got {v!r}",
                     f"pass MCConfig({name}=...) {want}")
        c = self.components
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 1:
            fail("config.components", f"must be a positive integer, got {c!r}",
                 "pass MCConfig(components=1) or more")

    def bound(self) -> float:
        """A bound on ``|d|`` per channel: the sum of the three parts' amplitudes."""
        return self.amplitude + self.square_amplitude + self.noise_amplitude

    def given(self) -> dict:
        """The fields set by hand (not sized to the plant), ``{name: value}``."""
        return {k: getattr(self, k) for k in SAMPLING_FIELDS if k not in self.plant_sized}


def read_sampling(top: Table, base):
    """``[sampling]`` (or its alias ``[montecarlo]``, not both) over ``base`` (the problem's
    :class:`MCConfig` or ``None``): one key per :class:`MCConfig` field, each optional; the
    fields neither the table nor ``base`` sets stay sized to the plant. Returns ``base`` when
    no table is given; errors name the table's key (``sampling.mu_spread``)."""
    names = [k for k in ("sampling", "montecarlo") if k in top.data]
    top.asked.update(("sampling", "montecarlo"))
    if not names:
        return base
    if len(names) == 2:
        fail("montecarlo", "both [sampling] and its alias [montecarlo] are given",
             "keep one of the two tables (they mean the same)")
    t = top.table(names[0])
    values = base.given() if base is not None else {}
    for k, (kind, _) in SAMPLING_FIELDS.items():
        if k in t.data:
            values[k] = t.get(k, kind)
        else:
            t.asked.add(k)
    t.done()
    try:
        return MCConfig(**values)
    except JaxneError as exc:  # name the file's table and key, not the Python field
        text = re.sub(r"pass MCConfig\((\w+)=\.\.\.\)", rf"set {names[0]}.\1 to a value",
                      str(exc).replace("config.", f"{names[0]}.", 1))
        raise type(exc)(text) from exc


def read_gains(top: Table, base: Gains | None) -> Gains:
    """``[gains]``: the paper's four required when ``base`` is None, else each optional;
    ``sigma`` (jaxne's consensus gain, not in the paper) optional, default 1 (the paper)."""
    t = top.table("gains", required=base is None)
    old = base.to_dict() if base is not None else {"sigma": 1.0}
    vals = {k: t.get(k, float, old.get(k, dataclasses.MISSING)) for k in GAIN_NAMES}
    t.done()
    return Gains(**vals)


def read_simulation(top: Table, *, options: SimulationOptions | None, loop: LoopOptions,
                    t1: float | None) -> tuple[SimulationOptions, LoopOptions, float]:
    """``[simulation]`` over the base ``options``, ``loop`` and ``t1`` (``t1`` required when
    the base has none). The solver defaults to Heun for the exact sgn and Tsit5 for tanh."""
    sim = top.table("simulation", required=t1 is None)
    lo = {k: sim.get(k, kind, getattr(loop, k)) for k, kind in _LOOP.items()}
    sign_changed = lo["sign"] != loop.sign
    if options is None or sign_changed:  # the solver that suits the sign, the rest kept
        options = dataclasses.replace(options or SimulationOptions(),
                                      solver=default_solver_name(lo["sign"]))
    values = {k: sim.get(k, kind, getattr(options, k)) for k, kind in _NUMERIC.items()}
    after = sim.get("dt_after", ("array", (None, 2)), None)
    values["dt_after"] = options.dt_after if after is None else tuple(map(tuple, after.tolist()))
    t1 = cast(float, sim.get("t1", float, dataclasses.MISSING if t1 is None else t1))  # given or base
    sim.done()
    check_options(types.SimpleNamespace(**values), "simulation")
    if not t1 > 0:
        fail("simulation.t1", f"must be positive, got {t1}", "set t1 > 0 seconds")
    try:
        new_loop = LoopOptions(**lo)
    except JaxneError as exc:  # name the file's table, not the Python field
        raise type(exc)(str(exc).replace("loop.", "simulation.", 1)) from exc
    return SimulationOptions(**values), new_loop, t1


def _per_coordinate(t: Table, key: str, r: int, default=dataclasses.MISSING):
    """One number per input coordinate (a single number is used for every coordinate)."""
    v = t.data.get(key, None)
    if key in t.data and not isinstance(v, list):
        return [t.get(key, float)] * r
    out = t.get(key, ("array", (r,)), default)
    return out if out is None or out is dataclasses.MISSING else out.tolist()


def read_realism(top: Table, base: Realism, r: int, dt: float) -> Realism:
    """``[actuators]`` (``limit`` one per input coordinate, ``mode``, ``anti_windup``),
    ``[control]`` (``period``), ``[communication]`` (``period``, default ``dt``; ``dropout``,
    ``delay``, ``seed``) and ``[sensing]`` (``noise`` one per coordinate of ``x``,
    ``noise_rate``, ``period``, ``seed``) over ``base``; errors name the table's key."""
    parts = {}
    for name in ("actuators", "control", "communication", "sensing"):
        if name not in top.data:
            top.asked.add(name)
            parts[name] = getattr(base, name)
            continue
        t = top.table(name)
        if name == "actuators":
            mode = t.get("mode", str, "clip")
            parts[name] = Actuators(_per_coordinate(t, "limit", r), mode,
                                    t.get("anti_windup", bool, False))
        elif name == "control":
            parts[name] = Control(t.get("period", float))
        elif name == "communication":
            parts[name] = Communication(t.get("period", float, dt), t.get("dropout", float, 0.0),
                                        t.get("delay", int, 0), t.get("seed", int, 0))
        else:
            parts[name] = Sensing(_per_coordinate(t, "noise", r, [0.0] * r),
                                  _per_coordinate(t, "noise_rate", r, None),
                                  t.get("period", float, None), t.get("seed", int, 0))
        t.done()
    realism = Realism(**parts)
    realism.check(r, dt)
    return realism
