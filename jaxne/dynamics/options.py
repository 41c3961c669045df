"""The closed loop's modelling choices as one validated object, :class:`LoopOptions`."""

from __future__ import annotations

import math

import equinox as eqx
import numpy as np

from ..errors import fail

__all__ = ["LoopOptions"]

_CHOICES = {"sign": ("exact", "tanh"), "eta0": ("zero", "x0"), "estimates0": ("zero", "eta0")}
#: The paper's set-up (Section IV, Theorem 1's initial conditions), for reports of what differs.
PRINTED = {"sign": "exact", "eta0": "zero", "estimates0": "zero", "mu_hat0": "zero", "d_hat0": 0.0,
           "adaptation_gain": 1.0, "cost_scale": 1.0}


def _hashable(v):
    """``mu_hat0`` as a string, or an array frozen to nested tuples (LoopOptions is static)."""
    if isinstance(v, str):
        return v
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return v  # reported by __check_init__
    return tuple(tuple(float(c) for c in row) for row in arr) if arr.ndim == 2 else v


class LoopOptions(eqx.Module):
    """How the paper's algorithm is set up, beyond its gains (each reported in ``summary.json``).

    - ``sign``: ``"exact"`` (the paper's ``sgn`` in (EL_controller a, c)) or ``"tanh"``, the
      boundary layer ``tanh(e / epsilon)`` (a smooth field: adaptive steps, gradients);
    - ``epsilon``: the boundary-layer width of ``"tanh"``;
    - ``eta0``: ``"zero"`` (the paper) or ``"x0"`` (start the auxiliary agents at the plants);
    - ``estimates0``: ``"zero"`` (the paper) or ``"eta0"`` (every agent starts knowing the
      others' initial ``eta``);
    - ``mu_hat0``: ``"zero"`` (the paper), ``"plant"`` (the simulated plant's own parameters,
      a correct prior) or an ``(n, v)`` array (a nominal model);
    - ``d_hat0``: the initial disturbance-bound estimate (paper: 0);
    - ``adaptation_gain``: multiplies (EL_controller b) (paper: 1);
    - ``cost_scale``: every cost times ``c > 0``: the same NE, a slower loop (paper: 1).

    Every field is hashable (an ``mu_hat0`` array is frozen to nested tuples), so a
    :class:`jaxne.dynamics.ClosedLoop` carries these options as static data and compiles once
    per choice. Values are checked when the object is built; errors name ``loop.FIELD``.
    """

    sign: str = eqx.field(default="exact", static=True)
    epsilon: float = eqx.field(default=0.05, static=True)
    eta0: str = eqx.field(default="zero", static=True)
    estimates0: str = eqx.field(default="zero", static=True)
    mu_hat0: object = eqx.field(default="zero", converter=_hashable)  # str, or nested tuples
    d_hat0: float = eqx.field(default=0.0, static=True)
    adaptation_gain: float = eqx.field(default=1.0, static=True)
    cost_scale: float = eqx.field(default=1.0, static=True)

    def __check_init__(self):
        for key, allowed in _CHOICES.items():
            v = getattr(self, key)
            if v not in allowed:
                fail(f"loop.{key}", f"unknown choice {v!r}", f"use one of {allowed}")
        if isinstance(self.mu_hat0, str):
            if self.mu_hat0 not in ("zero", "plant"):
                fail("loop.mu_hat0", f"unknown choice {self.mu_hat0!r}",
                     "use 'zero', 'plant' or an (n, v) array")
        elif not (isinstance(self.mu_hat0, tuple) and np.all(np.isfinite(np.asarray(self.mu_hat0)))):
            fail("loop.mu_hat0", f"expected 'zero', 'plant' or a finite (n, v) array, got "
                 f"{self.mu_hat0!r}", "give one parameter vector per agent")
        for key, lo in (("epsilon", None), ("adaptation_gain", None), ("cost_scale", None),
                        ("d_hat0", 0.0)):
            v = getattr(self, key)
            ok = (not isinstance(v, bool) and isinstance(v, (int, float, np.floating))
                  and math.isfinite(v) and (v >= lo if lo is not None else v > 0))
            if not ok:
                need = f"{key} >= 0" if lo is not None else f"{key} > 0"
                fail(f"loop.{key}", f"must be a finite number with {need}, got {v!r}", f"set {need}")

    def changed_from_printed(self) -> dict:
        """The options that differ from the paper's set-up (``{name: value}``)."""
        out = {}
        for k, v in PRINTED.items():
            mine = getattr(self, k)
            if isinstance(mine, tuple) or mine != v:
                out[k] = "array" if isinstance(mine, tuple) else mine
        return out

    def to_dict(self) -> dict:
        """Every option as plain values (``mu_hat0`` arrays as nested lists)."""
        d = {k: getattr(self, k) for k in ("sign", "epsilon", "eta0", "estimates0", "mu_hat0",
                                           "d_hat0", "adaptation_gain", "cost_scale")}
        if isinstance(d["mu_hat0"], tuple):
            d["mu_hat0"] = [list(r) for r in d["mu_hat0"]]
        return d
