"""The polynomial degree of a function in its inputs, read off its jaxpr: a proof, not a sample.

:func:`degree` traces ``fn`` with :func:`jax.make_jaxpr` and gives every value a degree in the
inputs (each of its elements is a polynomial of at most that degree), ``inf`` for a value not
shown to be a polynomial:

- inputs have degree 1; constants, literals and anything computed from constants alone, 0;
- moves, sums and linear maps keep the largest degree of their operands (``add``, ``neg``,
  ``reshape``, ``slice``, ``reduce_sum``, ``concatenate``, ``gather`` and ``scatter`` with
  constant indices, ``select_n`` with a constant predicate, a float ``convert_element_type``, ...);
- ``mul`` and ``dot_general`` add degrees, ``integer_pow`` and ``square`` multiply, ``div`` by a
  constant keeps, ``reduce_prod`` multiplies by the number of factors;
- ``jit``, ``closed_call``, ``remat``, ``custom_jvp_call``, ``custom_vjp_call`` and a ``cond``
  on a constant index are read inside;
- anything else (``abs``, ``max``, comparisons, ``exp``, ``sign``, ``floor``, an integer
  conversion, ``while``, ``scan``, a ``select_n`` or ``cond`` on a non-constant, ...) is ``inf``
  unless all its operands are constants.

A custom derivative rule is not read (its primal is): :mod:`jaxne._quadratic` checks a proved
model against autodiff at random points. :func:`call_jaxpr` and :func:`polynomial_rule` are the
rules themselves, which :mod:`jaxne.equilibrium._convexity` reads the same way.
"""

from __future__ import annotations

import math

import jax
import numpy as np
from jax.extend.core import Literal

__all__ = ["call_jaxpr", "degree", "polynomial_rule"]

INF = math.inf

#: Each output element a copy or a linear combination of operand elements (and constants).
_LINEAR = {
    "add", "add_any", "sub", "neg", "reduce_sum", "cumsum", "reduce_window_sum", "reshape",
    "broadcast_in_dim", "squeeze", "expand_dims", "transpose", "rev", "slice", "concatenate",
    "stack", "unstack", "tile", "pad", "copy", "copy_p", "real", "imag", "conj", "complex",
    "reduce_precision", "sharding_constraint", "mesh_cast", "optimization_barrier", "split",
    "stop_gradient",
}
#: The operands that must be constants (indices, a predicate) for the degree to be kept.
_CONSTANT_OPERANDS = {"select_n": slice(0, 1), "gather": slice(1, 2), "dynamic_slice": slice(1, None),
                      "dynamic_update_slice": slice(2, None), "scatter": slice(1, 2),
                      "scatter-add": slice(1, 2), "scatter_add": slice(1, 2),
                      "scatter-sub": slice(1, 2), "scatter_sub": slice(1, 2)}
#: Sub-jaxpr parameters, by primitive, read with the operands as their inputs.
_CALLS = {"jit": "jaxpr", "pjit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
          "remat": "jaxpr", "remat2": "jaxpr", "checkpoint": "jaxpr",
          "custom_jvp_call": "call_jaxpr", "custom_vjp_call": "call_jaxpr",
          "custom_vjp_call_jaxpr": "fun_jaxpr"}


def degree(fn, *args) -> float:
    """The largest polynomial degree of ``fn``'s outputs in its (array) arguments ``args``
    (arrays or :class:`jax.ShapeDtypeStruct`), as a float: ``inf`` when not proved finite."""
    closed = jax.make_jaxpr(fn)(*args)
    return max(_degrees(closed.jaxpr, [1.0] * len(closed.jaxpr.invars)), default=0.0)


def _degrees(jaxpr, inputs: list[float]) -> list[float]:
    """The degree of each output of ``jaxpr`` (a ``Jaxpr``) given its inputs' degrees."""
    env = {v: 0.0 for v in jaxpr.constvars} | dict(zip(jaxpr.invars, inputs))

    def read(v):
        return 0.0 if isinstance(v, Literal) else env[v]

    for eqn in jaxpr.eqns:
        outs = _rule(eqn, [read(v) for v in eqn.invars])
        env.update(zip(eqn.outvars, outs if isinstance(outs, list) else [outs] * len(eqn.outvars)))
    return [read(v) for v in jaxpr.outvars]


def _rule(eqn, d: list[float]) -> float | list[float]:
    """The degree(s) of ``eqn``'s outputs from its operands' degrees ``d``."""
    name, params = eqn.primitive.name, eqn.params
    sub = call_jaxpr(eqn)
    if sub is not None:
        return _degrees(sub[0], d)
    if name == "cond" and d[0] == 0:
        branches = [_degrees(b.jaxpr, d[1:]) for b in params["branches"]]
        return [max(outs) for outs in zip(*branches)]
    if max(d, default=0.0) == 0.0:
        return 0.0  # constants in, constants out (whatever the primitive)
    out = polynomial_rule(eqn, d)
    return INF if out is None else out


def call_jaxpr(eqn) -> tuple | None:
    """``(jaxpr, consts)`` that a call primitive (:data:`_CALLS`) runs on its operands, or
    ``None`` for any other primitive."""
    sub = eqn.params.get(_CALLS.get(eqn.primitive.name, ""))
    if sub is None:
        return None
    jaxpr, consts = (sub.jaxpr, sub.consts) if hasattr(sub, "jaxpr") else (sub, ())
    ok = len(jaxpr.invars) == len(eqn.invars) and len(jaxpr.constvars) == len(consts)
    return (jaxpr, consts) if ok else None


def polynomial_rule(eqn, d: list[float]) -> float | list[float] | None:
    """The degree of a primitive's outputs, for operands not all constants (``inf`` where an
    operand's is), or ``None`` when the primitive is not a polynomial map of them."""
    name, params = eqn.primitive.name, eqn.params
    if name in _CONSTANT_OPERANDS:
        fixed = range(len(d))[_CONSTANT_OPERANDS[name]]
        return None if any(d[k] > 0 for k in fixed) else max(
            x for k, x in enumerate(d) if k not in fixed)
    if name in _LINEAR:
        return list(d) if name == "optimization_barrier" else max(d)
    if name == "convert_element_type":
        return d[0] if np.issubdtype(params["new_dtype"], np.inexact) else None
    if name in ("mul", "dot_general", "conv_general_dilated"):
        return sum(d)
    if name == "div":
        return d[0] if d[1] == 0 else None
    if name in ("integer_pow", "square"):
        y = params.get("y", 2)
        return d[0] * y if y >= 0 else None
    if name == "pow":
        y = eqn.invars[1]  # a literal exponent that is a non-negative integer
        k = float(y.val) if isinstance(y, Literal) and np.ndim(y.val) == 0 else -1.0
        return d[0] * k if d[1] == 0 and k >= 0 and k == int(k) else None
    if name == "reduce_prod":
        return d[0] * math.prod(eqn.invars[0].aval.shape[a] for a in params["axes"])
    return None
