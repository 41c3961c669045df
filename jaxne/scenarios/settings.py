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
"""

from __future__ import annotations

import dataclasses
import types

from .._options import SimulationOptions, check_options, default_solver_name
from ..dynamics import GAIN_NAMES, Actuators, Communication, Control, Gains, LoopOptions, Realism, Sensing
from ..errors import JaxneError, fail
from .tables import Table

__all__ = ["read_gains", "read_realism", "read_simulation"]

_NUMERIC = {"solver": str, "dt": float, "rtol": float, "atol": float, "save_every": float,
            "chunks": int, "max_steps": int, "divergence_factor": float}
_LOOP = {"sign": str, "epsilon": float, "eta0": str, "estimates0": str, "cost_scale": float,
         "adaptation_gain": float, "mu_hat0": str, "d_hat0": float}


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
    t1 = sim.get("t1", float, dataclasses.MISSING if t1 is None else t1)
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
